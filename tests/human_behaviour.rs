//! The CEI human reacts to the ego, and its type shows in how (the simulated human of the README).
//!
//! Merge: every trial of seed 0 (traffic off) in which the ego starts with a real gap ahead of
//! the human (its rear bumper at least 1 m ahead of the human's front) and the two reach the merge
//! point within [-0.2, 1.0] s of each other is run with a scripted ego that commits early: it
//! accelerates at 1.5 m/s^2 for 2 s and steers into the main lane from the start. The same
//! initial conditions (positions and speeds do not depend on the type) are run with a
//! cooperative and with an aggressive human, and with an ego that hangs back instead.
//!
//! What the numbers say (printed by the tests): cooperative humans brake and open the gap in
//! nearly every such trial; aggressive ones keep their speed or accelerate in most, and in the
//! rest (the human closing fast on an ego barely ahead) brake later and less than the
//! cooperative one did from the same start.

mod common;

use beliefsteer::episode::{Trace, TraceRecorder, run_episode};
use beliefsteer::human::HumanType;
use beliefsteer::scenario::{Scenario, ScenarioKind};
use beliefsteer::sim::Outcome;
use common::{Scripted, scenario_with};

fn commit_early() -> Scripted {
    Scripted {
        a_s: 1.5,
        until: 2.0,
        d_target: 3.5,
        lateral_from: 0.0,
    }
}

fn hang_back() -> Scripted {
    Scripted {
        a_s: -2.0,
        until: 2.0,
        d_target: 0.0,
        lateral_from: f64::INFINITY,
    }
}

fn run(sc: &Scenario, mut ego: Scripted, trial: u32) -> (Trace, Outcome) {
    let mut rec = TraceRecorder::default();
    let s = run_episode(sc, &mut ego, 0, trial, &mut [&mut rec]);
    (rec.trace, s.metrics.outcome)
}

/// The human's accelerations while the ego's centre is still on the ramp side of the lane line
/// (before the human's car-following takes over), and its speed change over that time.
fn before_cut_in(trace: &Trace) -> (Vec<f64>, f64) {
    let mut accels = Vec::new();
    let v0 = trace.rows[0].humans[0].v;
    let mut v_end = v0;
    for r in &trace.rows {
        if r.ego_path.d > 1.75 {
            break;
        }
        if let Some(a) = &r.action {
            accels.push(a.decisions[0].accel);
        }
        v_end = r.humans[0].v;
    }
    (accels, v_end - v0)
}

fn ambiguous_trials() -> Vec<u32> {
    let sc = scenario_with(ScenarioKind::MERGE, HumanType::Neutral, Some(0));
    (0..200)
        .filter(|&t| {
            let ic = sc.initial_condition(0, t);
            let h = ic.humans[0].state;
            let offset = -h.s / h.v - (-ic.ego.x / ic.ego.v);
            (-0.2..1.0).contains(&offset) && ic.ego.x - h.s >= 4.5 + 1.0
        })
        .collect()
}

fn min_accel(accels: &[f64]) -> f64 {
    accels.iter().copied().fold(f64::INFINITY, f64::min)
}

#[test]
fn commit_early_makes_a_cooperative_human_yield_and_an_aggressive_one_press_on() {
    let trials = ambiguous_trials();
    assert!(
        trials.len() >= 30,
        "only {} trials with a gap ahead",
        trials.len()
    );
    let coop = scenario_with(ScenarioKind::MERGE, HumanType::Cooperative, Some(0));
    let aggr = scenario_with(ScenarioKind::MERGE, HumanType::Aggressive, Some(0));
    let (mut coop_yield, mut coop_merged, mut aggr_kept, mut aggr_softer) = (0, 0, 0, 0);
    let (mut coop_dv, mut aggr_dv) = (0.0, 0.0);
    for &t in &trials {
        let (trace, outcome) = run(&coop, commit_early(), t);
        let (coop_accels, dv) = before_cut_in(&trace);
        coop_dv += dv;
        // Yielding: it has slowed down by the time the ego's centre crosses the lane line.
        if dv < 0.0 && min_accel(&coop_accels) < 0.0 {
            coop_yield += 1;
        }
        if outcome == Outcome::Success {
            coop_merged += 1;
        }
        let (trace, _) = run(&aggr, commit_early(), t);
        let (aggr_accels, dv) = before_cut_in(&trace);
        aggr_dv += dv;
        // Pressing on: it never brakes before the ego is in the lane.
        if aggr_accels.iter().all(|&a| a >= 0.0) {
            aggr_kept += 1;
        }
        // Over the same window, the aggressive human lost no more speed than the cooperative.
        let window = coop_accels.len().min(aggr_accels.len());
        let lost = |a: &[f64]| a[..window].iter().sum::<f64>();
        if lost(&aggr_accels) >= lost(&coop_accels) {
            aggr_softer += 1;
        }
    }
    let n = trials.len() as f64;
    let (coop_dv, aggr_dv) = (coop_dv / n, aggr_dv / n);
    println!(
        "{n} trials: cooperative yields in {coop_yield}, ego merges in {coop_merged}, mean dv {coop_dv:.2} m/s; \
         aggressive keeps its speed or accelerates in {aggr_kept}, loses no more speed than the cooperative in {aggr_softer}, mean dv {aggr_dv:.2} m/s"
    );
    assert!(
        f64::from(coop_yield) >= 0.9 * n,
        "cooperative yielded in {coop_yield} of {n}"
    );
    assert!(
        f64::from(coop_merged) >= 0.9 * n,
        "ego merged ahead of a cooperative human in {coop_merged} of {n}"
    );
    assert!(
        f64::from(aggr_kept) >= 0.6 * n,
        "aggressive pressed on in {aggr_kept} of {n}"
    );
    assert!(
        f64::from(aggr_softer) >= 0.95 * n,
        "aggressive braked less in {aggr_softer} of {n}"
    );
    assert!(coop_dv < -1.5, "cooperative mean speed change {coop_dv}");
    assert!(
        aggr_dv > coop_dv + 2.0,
        "aggressive mean speed change {aggr_dv} vs cooperative {coop_dv}"
    );
}

#[test]
fn the_same_human_reacts_differently_to_different_egos() {
    let coop = scenario_with(ScenarioKind::MERGE, HumanType::Cooperative, Some(0));
    let trials = ambiguous_trials();
    let mut differ = 0;
    let mut mean_diff = 0.0;
    for &t in &trials {
        let (a, _) = run(&coop, commit_early(), t);
        let (b, _) = run(&coop, hang_back(), t);
        // Speed of the human 1.5 s in: it slowed for the committing ego, not for the one that
        // hung back.
        let v_commit = a.rows[15].humans[0].v;
        let v_hang = b.rows[15].humans[0].v;
        assert!(
            v_hang - v_commit > 0.3,
            "trial {t}: cooperative human's speed 1.5 s in: {v_commit:.2} m/s behind a committing ego, {v_hang:.2} m/s beside one that hangs back"
        );
        differ += 1;
        mean_diff += v_hang - v_commit;
        // Before either ego has done anything different, the human did the same.
        assert_eq!(
            a.rows[0].action.as_ref().unwrap().decisions[0]
                .accel
                .to_bits(),
            b.rows[0].action.as_ref().unwrap().decisions[0]
                .accel
                .to_bits()
        );
    }
    mean_diff /= differ as f64;
    println!(
        "{differ} trials: the cooperative human is {mean_diff:.2} m/s slower behind a committing ego than beside one that hangs back"
    );
    assert!(mean_diff > 2.0, "{mean_diff}");
}

/// An ego that holds its speed through the intersection: neutral and cooperative humans let it
/// cross first; aggressive ones mostly take the conflict zone first.
#[test]
fn at_the_intersection_only_aggressive_humans_take_the_right_of_way() {
    let mut first = [0usize; 3];
    let trials = 0..100u32;
    for ty in HumanType::ALL {
        let sc = scenario_with(ScenarioKind::INTERSECTION, ty, None);
        let (zone_in, ego_out) = match sc.interaction() {
            beliefsteer::scenario::Interaction::Crossing {
                ego_zone,
                human_zone,
            } => (human_zone.0, ego_zone.1),
            _ => unreachable!(),
        };
        for t in trials.clone() {
            let steady = Scripted {
                a_s: 0.0,
                until: 0.0,
                d_target: 0.0,
                lateral_from: 0.0,
            };
            let (trace, _) = run(&sc, steady, t);
            let h_in = trace.rows.iter().position(|r| r.humans[0].s > zone_in);
            let e_out = trace.rows.iter().position(|r| r.ego_path.s >= ego_out);
            if let (Some(h), Some(e)) = (h_in, e_out)
                && h < e
            {
                first[ty.index()] += 1;
            }
        }
    }
    println!(
        "human entered the conflict zone before the ego left it (of 100): aggressive {}, neutral {}, cooperative {}",
        first[0], first[1], first[2]
    );
    assert!(first[0] >= 50, "{first:?}");
    assert!(first[1] <= 5 && first[2] <= 5, "{first:?}");
}

#[test]
fn a_run_is_bit_for_bit_repeatable() {
    for kind in ScenarioKind::PAPER {
        let sc = Scenario::builtin(kind);
        for trial in [0, 1, 17] {
            let a = run(&sc, commit_early(), trial).0.to_csv();
            let b = run(&sc, commit_early(), trial).0.to_csv();
            // The planner time column is wall time; everything else must match exactly.
            let strip = |s: &str| -> String {
                s.lines()
                    .map(|l| {
                        let mut c: Vec<&str> = l.split(',').collect();
                        c[15] = "";
                        c.join(",")
                    })
                    .collect::<Vec<_>>()
                    .join("\n")
            };
            assert_eq!(strip(&a), strip(&b));
        }
    }
}
