//! Tests of `beliefsteer::experiment::sweep`.

use beliefsteer::experiment::sweep::*;
use beliefsteer::planner::{PlannerConfig, PlannerKind};
use beliefsteer::scenario::{Scenario, ScenarioKind};
use std::path::Path;

fn parse(text: &str) -> Result<Sweep, SweepError> {
    Sweep::from_toml_str(text, "s.toml", Path::new("."), "s")
}

/// The shipped CEI-against-CEI sweep: scenario keys of `cei-merge` and the `cei` planner's.
#[test]
fn the_shipped_cei_sweep_reads() {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/sweeps/cei_vs_cei.toml"
    ));
    let s = Sweep::from_path(path).unwrap();
    assert_eq!(s.points.len(), 27);
    assert_eq!(s.scenarios, [ScenarioKind::CEI_MERGE]);
    assert_eq!(s.planners, [PlannerKind::Cei]);
    let p = &s.points[26];
    assert_eq!(p.config.cei.risk_lower, 0.3);
    let shown = format!("{:?}", p.scenario(ScenarioKind::CEI_MERGE).model);
    assert!(
        shown.contains("human_speed: Interval { lo: 11.0, hi: 11.0 }")
            && shown.contains("risk_lower: 0.3"),
        "{shown}"
    );
}

#[test]
fn a_grid_is_the_cartesian_product_in_file_order() {
    let s = parse(
        r#"
        trials = 3
        [grid]
        "planner.ours.lambda_h" = [0.0, 0.5, 1]
        "planner.ours.alpha" = [0.05, 0.1]
        "#,
    )
    .unwrap();
    assert_eq!(s.name, "s");
    assert_eq!(s.keys, ["planner.ours.lambda_h", "planner.ours.alpha"]);
    assert_eq!(s.points.len(), 6);
    assert_eq!(
        s.scenarios,
        [ScenarioKind::MERGE, ScenarioKind::INTERSECTION]
    );
    assert_eq!(s.planners, [PlannerKind::Ours]);
    assert_eq!(s.seed, 2026);
    assert_eq!(s.episodes(), 6 * 2 * 3);
    // The last key varies fastest; every point is a validated planner file.
    let got: Vec<(f64, f64)> = s
        .points
        .iter()
        .map(|p| (p.config.ours.lambda_h, p.config.ours.alpha))
        .collect();
    assert_eq!(
        got,
        [
            (0.0, 0.05),
            (0.0, 0.1),
            (0.5, 0.05),
            (0.5, 0.1),
            (1.0, 0.05),
            (1.0, 0.1)
        ]
    );
    assert_eq!(s.points[3].name(), "p003");
    assert_eq!(
        s.points[3].label(),
        "planner.ours.lambda_h = 0.5, planner.ours.alpha = 0.1"
    );
    // Everything else keeps the shipped defaults.
    let d = PlannerConfig::default();
    assert_eq!(s.points[0].config.ours.samples, d.ours.samples);
    assert_eq!(s.points[0].config.cc_mpc, d.cc_mpc);
}

#[test]
fn explicit_points_and_nested_keys() {
    let s = parse(
        r#"
        trials = 2
        scenarios = ["merge"]
        planners = ["ours", "cc-mpc", "ours"]
        seed = 7
        [[points]]
        "planner.ours.cost.safe_gap" = 3.0
        [[points]]
        "planner.ours.cost.safe_gap" = 1.5
        "planner.ours.use_cvar" = false
        "#,
    )
    .unwrap();
    assert_eq!(s.planners, [PlannerKind::Ours, PlannerKind::CcMpc]);
    assert_eq!(s.points.len(), 2);
    assert_eq!(s.points[0].config.ours.cost.safe_gap, 3.0);
    assert!(s.points[0].config.ours.use_cvar);
    assert!(!s.points[1].config.ours.use_cvar);
    assert_eq!(
        s.keys,
        ["planner.ours.cost.safe_gap", "planner.ours.use_cvar"]
    );
    assert_eq!(s.points[1].values[1].1, Value::Bool(false));
    assert_eq!(s.points[1].values[1].1.as_f64(), Some(0.0));
}

#[test]
fn scenario_keys_change_that_scenario_only() {
    let s = parse(
        r#"
        trials = 2
        [grid]
        "scenario.merge.initial.ego_speed" = [[7.0, 8.0], [9.0, 10.0]]
        "planner.ours.alpha" = [0.1]
        "#,
    )
    .unwrap();
    assert_eq!(s.points.len(), 2);
    let p = &s.points[1];
    assert_eq!(p.scenario_files.len(), 1);
    assert_eq!(p.scenario_files[0].0, ScenarioKind::MERGE);
    let merge = p.scenario(ScenarioKind::MERGE);
    let shown = format!("{:?}", merge.model);
    let set = "ego_speed: Interval { lo: 9.0, hi: 10.0 }";
    assert!(shown.contains(set), "{shown}");
    // Everything else is the built-in file.
    let builtin = Scenario::builtin(ScenarioKind::MERGE);
    assert_eq!(merge.dt, builtin.dt);
    assert_eq!(
        shown.replace(set, "ego_speed: Interval { lo: 7.0, hi: 10.0 }"),
        format!("{:?}", builtin.model)
    );
    assert_eq!(
        format!("{:?}", p.scenario(ScenarioKind::INTERSECTION).model),
        format!("{:?}", Scenario::builtin(ScenarioKind::INTERSECTION).model)
    );
    assert_eq!(p.config.ours.alpha, 0.1);
}

#[test]
fn bad_sweeps_are_refused_naming_the_key() {
    let cases: &[(&str, &[&str])] = &[
        (
            "trials = 2\n[grid]\n\"planner.ours.alhpa\" = [0.1]",
            &["s.toml", "alhpa", "unknown field"],
        ),
        (
            "trials = 2\n[grid]\n\"planner.ours.alpha\" = [\"high\"]",
            &["s.toml", "ours.alpha", "high"],
        ),
        (
            "trials = 2\n[grid]\n\"planner.ours.alpha\" = [1.5]",
            &["s.toml", "alpha", "1.5"],
        ),
        (
            "trials = 2\n[grid]\n\"ours.alpha\" = [0.1]",
            &["key `ours.alpha`", "planner."],
        ),
        (
            "trials = 2\n[grid]\n\"scenario.merge.initial.ego_sped\" = [[7.0, 9.0]]",
            &["point 0", "ego_sped"],
        ),
        (
            "trials = 2\n[grid]\n\"scenario.merge.initial.ego_speed\" = [[9.0, 7.0]]",
            &["point 0", "initial.ego_speed"],
        ),
        (
            "trials = 2\n[grid]\n\"scenario.highway.initial.ego_speed\" = [[7.0, 9.0]]",
            &["no scenario `highway`"],
        ),
        (
            "trials = 2\nscenarios = [\"merge\"]\n[grid]\n\"scenario.intersection.initial.ego_speed\" = [[4.0, 5.0]]",
            &["does not run the intersection scenario"],
        ),
        (
            "trials = 2\n[grid]\n\"planner.ours.alpha\" = 0.1",
            &["grid `planner.ours.alpha` = 0.1", "array"],
        ),
        (
            "trials = 2\n[grid]\n\"planner.ours.alpha\" = []",
            &["at least one value"],
        ),
        (
            "trials = 2\n[grid]\n\"planner.ours.alpha.x\" = [1]",
            &["`planner.ours.alpha` is a value, not a table"],
        ),
        ("trials = 2", &["nothing to sweep"]),
        (
            "trials = 0\n[grid]\n\"planner.ours.alpha\" = [0.1]",
            &["`trials` = 0"],
        ),
        (
            "trials = 2\nscenario = [\"merge\"]\n[grid]\n\"planner.ours.alpha\" = [0.1]",
            &["unknown field `scenario`"],
        ),
        (
            "trials = 2\nplanners = [\"mine\"]\n[grid]\n\"planner.ours.alpha\" = [0.1]",
            &["field `planners", "mine"],
        ),
        (
            "trials = 2\n[grid]\n\"planner.ours.alpha\" = [0.1]\n[[points]]\n\"planner.ours.alpha\" = 0.1",
            &["both `[grid]` and `[[points]]`"],
        ),
        (
            "trials = 2\nplanner_config = \"no/such.toml\"\n[grid]\n\"planner.ours.alpha\" = [0.1]",
            &["`planner_config`", "no/such.toml", "cannot read"],
        ),
        ("trials = [", &["not valid TOML"]),
    ];
    for (text, needles) in cases {
        let e = parse(text).expect_err(text).to_string();
        assert!(!e.contains('\n'), "one line: {e}");
        for n in *needles {
            assert!(e.contains(n), "{text:?}: expected {n:?} in {e:?}");
        }
    }
    let e = parse(
        "trials = 1\n[grid]\n\"planner.ours.horizon\" = [1,2,3,4,5,6,7,8,9,10]\n\
         \"planner.ours.lookahead\" = [1,2,3,4,5,6,7,8,9,10]\n\
         \"planner.ours.samples\" = [1,2,3,4,5,6,7,8,9,10]\n\
         \"planner.ours.block\" = [1,2,3,4,5,6,7,8,9,10]\n\
         \"planner.ours.gamma\" = [0.1,0.2]",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("over 10000 points"), "{e}");
}
