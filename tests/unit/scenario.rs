//! Tests of `beliefsteer::scenario`.

use beliefsteer::scenario::*;

#[test]
fn registry_names_and_files() {
    for kind in ScenarioKind::ALL {
        let sc = Scenario::builtin(kind);
        assert_eq!(sc.name(), kind.name());
        assert_eq!(sc.kind(), Some(kind));
        check_starts(&sc);
    }
    assert!(ScenarioKind::MERGE < ScenarioKind::INTERSECTION);
    let e = Scenario::from_toml_str("scenario = \"roundabout\"", "x.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("roundabout") && e.contains("\"merge\", \"intersection\""),
        "{e}"
    );
}

#[test]
fn types_follow_their_weights() {
    let sc = Scenario::builtin(ScenarioKind::MERGE);
    let mut counts = [0usize; 3];
    for trial in 0..3000 {
        counts[sc.initial_condition(1, trial).human_type.index()] += 1;
    }
    for c in counts {
        // 1000 expected, binomial sd about 26.
        assert!((c as i64 - 1000).abs() < 110, "{counts:?}");
    }
}

/// Tests every scenario module runs on its model: starts are reproducible and collision-free.
pub fn check_starts(sc: &Scenario) {
    for trial in 0..200 {
        let a = sc.initial_condition(42, trial);
        assert_eq!(a, sc.initial_condition(42, trial));
        for h in &a.humans {
            assert!(!sc.collides(&a.ego, &h.lane, h.state.s));
        }
    }
    assert_ne!(sc.initial_condition(42, 0), sc.initial_condition(43, 0));
}
