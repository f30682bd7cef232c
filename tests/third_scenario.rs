//! A third scenario from a test-only module (`support/y_junction.rs`): it runs through the
//! episode loop, the world, the CEI human, three planners (`idm`, `cc-mpc`, `ours` on the CPU
//! evaluator) and the records, with nothing outside its module changed, and each piece it
//! supplies (its dynamics, its step, its rules, its metric column) is the one that is used.

#[path = "support/y_junction.rs"]
mod y_junction;

use beliefsteer::episode::{TraceRecorder, run_episode};
use beliefsteer::experiment::runner::{EpisodeRecord, Job};
use beliefsteer::planner::PlannerKind;
use beliefsteer::scenario::{Interaction, ScenarioKind};
use beliefsteer::sim::Outcome;

fn run(kind: PlannerKind, trial: u32) -> (beliefsteer::episode::Trace, f64) {
    let sc = y_junction::scenario();
    let mut planner = kind.build();
    let mut rec = TraceRecorder::default();
    let summary = run_episode(&sc, planner.as_mut(), 5, trial, &mut [&mut rec]);
    let mut trace = rec.trace;
    trace.summary = Some(summary);
    (trace, sc.dt)
}

#[test]
fn a_scenario_from_outside_the_engine_runs_every_planner() {
    let sc = y_junction::scenario();
    let Interaction::Crossing { ego_zone, .. } = sc.interaction() else {
        unreachable!()
    };
    // The zone's half-length from the module's formula: (1.75 + 2.25 cos 30 + 0.9 sin 30) / cos 30.
    let a = (1.75 + 2.25 * 0.75f64.sqrt() + 0.45) / 0.75f64.sqrt();
    assert!((ego_zone.1 - a).abs() < 1e-12 && (ego_zone.0 + a).abs() < 1e-12);
    assert_eq!(sc.dt, 0.05);
    assert_eq!(sc.kind(), None);
    for kind in [PlannerKind::Idm, PlannerKind::CcMpc, PlannerKind::Ours] {
        let (trace, dt) = run(kind, 0);
        let summary = trace.summary.as_ref().unwrap();
        let m = &summary.metrics;
        assert_eq!(summary.scenario, "y-junction");
        // The human starts 60 to 70 m out at 4 to 5 m/s: the ego, 30 m out at 8 m/s, passes
        // first and completes.
        assert_eq!(m.outcome, Outcome::Success, "{kind:?}: {m:?}");
        // The scenario's step: the episode's duration is its steps at 0.05 s.
        assert!((m.duration - f64::from(m.steps) * dt).abs() < 1e-9);
        // Completion is the scenario's rule: the first row whose ego is past the zone.
        let t_done = trace
            .rows
            .iter()
            .find(|r| r.ego_path.s >= ego_zone.1)
            .map(|r| r.t)
            .unwrap();
        assert!(
            (m.time_to_complete.unwrap() - t_done).abs() < 1e-9,
            "{kind:?}"
        );
        // The scenario's dynamics (a point mass on its lane), not the unicycle: the ego never
        // leaves x = 0 or turns, whatever lateral control the planner asked for.
        for r in &trace.rows {
            // (x is s cos(pi/2), a few ulps of s.)
            assert!(
                r.ego.x.abs() < 1e-12 * (1.0 + r.ego.y.abs()),
                "{kind:?} at {}",
                r.t
            );
            assert!(r.ego_path.d.abs() < 1e-12 * (1.0 + r.ego.y.abs()));
            assert_eq!(r.ego.heading, std::f64::consts::FRAC_PI_2);
        }
        // Its own metric column, computed by the engine through the module, equals the speed
        // of the first recorded state inside the zone.
        let entry = trace
            .rows
            .iter()
            .find(|r| r.ego_path.s > ego_zone.0)
            .map(|r| r.ego.v)
            .unwrap();
        assert_eq!(m.scenario, vec![("entry_speed".to_string(), entry)]);
    }
}

#[test]
fn its_records_carry_its_columns_and_repeat_exactly() {
    let job = Job {
        scenario: ScenarioKind::MERGE, // unused by run_episode; the record names the scenario
        planner: PlannerKind::Idm,
        seed: 5,
        trial: 3,
        point: 0,
    };
    let untimed = |t: &beliefsteer::episode::Trace| {
        let mut s = t.summary.clone().unwrap();
        s.metrics.planner_ms_mean = 0.0;
        s.metrics.planner_ms_max = 0.0;
        s
    };
    let (a, _) = run(job.planner, job.trial);
    let (b, _) = run(job.planner, job.trial);
    assert_eq!(untimed(&a), untimed(&b));
    let m = &a.summary.as_ref().unwrap().metrics;
    // The record keeps the column by name; in JSON it is there, and records of scenarios
    // without columns of their own (the merge) do not carry the keys at all.
    let json = serde_json::to_value(m).unwrap();
    assert_eq!(json["scenario"][0][0], "entry_speed");
    let rec: EpisodeRecord = serde_json::from_value(serde_json::json!({
        "scenario": "merge", "planner": "idm", "seed": 0, "trial": 0, "human_type": "neutral",
        "success": true, "outcome": "success", "time_to_complete": 1.0, "min_gap": 1.0,
        "mean_velocity": 1.0, "mean_abs_long_jerk": 0.0, "mean_abs_angular_jerk": 0.0,
        "planner_ms_mean": 0.0, "planner_ms_max": 0.0, "steps": 1, "fallback_steps": 0,
        "qp_failures": 0, "duration": 0.1, "final_belief": [], "belief_intents": [],
        "final_entropy": 0.0, "backend": "none"
    }))
    .unwrap();
    assert!(rec.scenario_metrics.is_empty());
    let back = serde_json::to_value(&rec).unwrap();
    assert!(back.get("scenario_metrics").is_none());
}

#[test]
fn its_starts_are_exact_or_sampled_as_its_file_says() {
    let sc = y_junction::scenario();
    for trial in 0..50 {
        let init = sc.initial_condition(1, trial);
        assert_eq!((init.ego.y, init.ego.v), (-30.0, 8.0));
        let h = init.humans[0].state;
        assert!((-70.0..=-60.0).contains(&h.s) && (4.0..=5.0).contains(&h.v));
        assert!(!sc.collides(&init.ego, &init.humans[0].lane, h.s));
    }
    // Both cars at the crossing collide (the default footprint test at 60 degrees); 40 m apart
    // they do not, and the gap is the footprints' distance.
    let init = sc.initial_condition(1, 0);
    let mut ego = init.ego;
    ego.y = 0.0;
    let lane = init.humans[0].lane;
    assert!(sc.collides(&ego, &lane, 0.0));
    assert_eq!(sc.gap(&ego, &lane, 0.0), Some(0.0));
    assert!(!sc.collides(&ego, &lane, -40.0));
    assert!(sc.gap(&ego, &lane, -40.0).unwrap() > 30.0);
    // A bad own section is refused with the field named.
    let e = y_junction::scenario_from(&y_junction::FILE.replace("lane_width", "lane_widht"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("lane_widht"), "{e}");
}
