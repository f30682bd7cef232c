//! Tests of `beliefsteer::belief::tracker` (the belief tracker).

use beliefsteer::belief::HierarchicalBelief;
use beliefsteer::belief::modes::{Interaction, ModeLibrary};
use beliefsteer::belief::{BeliefTracker, TrackerError};
use beliefsteer::vehicle::PathState;
use proptest::prelude::*;

fn valid(b: &HierarchicalBelief) -> bool {
    let pi = b.pi();
    let ok = |p: &[f64]| {
        p.iter().all(|x| x.is_finite() && *x >= 0.0) && (p.iter().sum::<f64>() - 1.0).abs() < 1e-9
    };
    ok(&pi) && (0..b.num_intents()).all(|i| ok(&b.w(i))) && b.entropy().is_finite()
}

proptest! {
    /// Any finite observations, however absurd (speeds of +-1e6 m/s, positions of 1e9 m),
    /// keep pi and every w finite, non-negative and normalised.
    #[test]
    fn absurd_observations_keep_the_belief_valid(
        obs in proptest::collection::vec((-1e9..1e9f64, prop_oneof![-1e6..1e6f64, 0.0..20.0f64]), 1..40),
        ego_s in -100.0..100.0f64, ego_d in -1.0..4.0f64,
    ) {
        let lib = ModeLibrary::builtin();
        for g in [Interaction::Merge {
            line_d: 1.75,
            ramp_end: 100.0,
        }, Interaction::Crossing { ego_zone: (-5.75, 2.25), human_zone: (-2.25, 5.75) }] {
            let mut t = BeliefTracker::new(&lib);
            for &(s, v) in &obs {
                let ego = PathState { s: ego_s, s_dot: 8.0, d: ego_d, d_dot: 0.0 };
                let _ = t.observe(&lib, &g, &ego, s, v, 0.1, 0.1, 0.95);
                prop_assert!(valid(&t.belief));
            }
        }
    }
}

#[test]
fn non_finite_observations_are_refused_and_change_nothing() {
    let lib = ModeLibrary::builtin();
    let g = Interaction::Merge {
        line_d: 1.75,
        ramp_end: 100.0,
    };
    let ego = PathState {
        s: 0.0,
        s_dot: 8.0,
        d: 0.5,
        d_dot: 0.2,
    };
    let mut t = BeliefTracker::new(&lib);
    t.observe(&lib, &g, &ego, -5.0, 10.0, 0.1, 0.1, 0.95)
        .unwrap();
    t.observe(&lib, &g, &ego, -4.0, 9.8, 0.1, 0.1, 0.95)
        .unwrap();
    let before = (t.belief.clone(), t.filters.clone());
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let e = t
            .observe(&lib, &g, &ego, -3.0, bad, 0.1, 0.1, 0.95)
            .unwrap_err();
        assert!(
            matches!(
                e,
                TrackerError::NonFinite {
                    field: "human_v",
                    ..
                }
            ),
            "{e}"
        );
        assert_eq!((t.belief.clone(), t.filters.clone()), before);
    }
    assert_eq!(t.refused, 3);
    // It goes on from the last good observation.
    t.observe(&lib, &g, &ego, -3.0, 9.6, 0.1, 0.1, 0.95)
        .unwrap();
    assert!(valid(&t.belief));
}
