//! The CEI human reacts to the ego, and its setting (type) shows in how (the simulated human of
//! the README: the one CEI driver, `src/human/cei.rs`, with the types' risk bounds of the
//! scenario files).
//!
//! Merge: every trial of seed 0 (traffic off) in which the ego starts with a real gap ahead of
//! the human (its rear bumper at least 1 m ahead of the human's front) and the two reach the merge
//! point within [-0.2, 1.0] s of each other is run with a scripted ego that commits early: it
//! accelerates at 1.5 m/s^2 for 2 s and steers into the main lane from the start. The same
//! initial conditions (positions and speeds do not depend on the type) are run with each type,
//! and with an ego that hangs back instead.
//!
//! What the numbers say (printed by the tests; 66 such trials): the cautious (cooperative)
//! setting slows down before the committing ego's centre crosses the lane line in all 66 of them
//! (mean speed change -1.11 m/s; its preferred speed is 0.5 m/s below its initial one), the
//! medium one in 14 (-0.45 m/s), the bold (aggressive) one in 11 (+0.32 m/s: it prefers 2 m/s
//! more), and the bold one never loses more speed than the cautious one from the same start.
//! The scripted ego merges ahead of all 66 cautious humans, 65 medium and 56 bold ones. The
//! cautious human is 1.88 m/s slower 1.5 s in behind a committing ego than beside one that hangs
//! back: it yields to the ego, not only to its own preference. At the intersection, against an
//! ego that holds its speed, the human enters the conflict zone before the ego has left it in
//! 43, 32 and 20 of 100 starts (bold, medium, cautious), and collides with it in 3 of 100 for
//! each setting.
//!
//! These thresholds were set from the numbers above when the humans moved onto the CEI driver;
//! the CEI-style driver they replaced yielded in nearly every such merge (mean speed change
//! below -1.5 m/s) and was 2 m/s slower behind a committing ego, and let a steady ego cross first
//! in at least 95 of 100 starts unless aggressive. What they check now is the ordering by
//! setting, with margins.

use crate::common;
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
    // Per type (aggressive, neutral, cooperative): trials in which it slowed down before the ego
    // crossed the lane line, trials in which it never braked, the mean speed change, and the ego's
    // merges.
    let mut yielded = [0u32; 3];
    let mut kept = [0u32; 3];
    let mut dv = [0.0f64; 3];
    let mut merged = [0u32; 3];
    let mut aggr_softer = 0;
    for &t in &trials {
        let mut accels: Vec<Vec<f64>> = Vec::new();
        for ty in HumanType::ALL {
            let sc = scenario_with(ScenarioKind::MERGE, ty, Some(0));
            let (trace, outcome) = run(&sc, commit_early(), t);
            let (a, d) = before_cut_in(&trace);
            let i = ty.index();
            dv[i] += d;
            if d < 0.0 && min_accel(&a) < 0.0 {
                yielded[i] += 1;
            }
            if a.iter().all(|&x| x >= 0.0) {
                kept[i] += 1;
            }
            if outcome == Outcome::Success {
                merged[i] += 1;
            }
            accels.push(a);
        }
        // Over the same window, the aggressive human lost no more speed than the cooperative.
        let (aggr, coop) = (&accels[0], &accels[2]);
        let window = aggr.len().min(coop.len());
        let lost = |a: &[f64]| a[..window].iter().sum::<f64>();
        if lost(aggr) >= lost(coop) {
            aggr_softer += 1;
        }
    }
    let n = trials.len() as f64;
    let dv = dv.map(|x| x / n);
    println!(
        "{n} trials (aggressive, neutral, cooperative): slowed down {yielded:?}, never braked {kept:?}, \
         mean dv [{:.2}, {:.2}, {:.2}] m/s, ego merged {merged:?}; the aggressive lost no more speed \
         than the cooperative in {aggr_softer}",
        dv[0], dv[1], dv[2]
    );
    // The cooperative setting yields to an ego that commits in half of these starts, the
    // aggressive one in few; the scripted ego merges ahead of nearly every cooperative human,
    // and of fewer aggressive ones (the rest collide with it).
    assert!(f64::from(yielded[2]) >= 0.4 * n, "{yielded:?}");
    assert!(
        yielded[0] < yielded[1] && yielded[1] <= yielded[2],
        "{yielded:?}"
    );
    assert!(f64::from(kept[0]) >= 0.75 * n, "{kept:?}");
    assert!(f64::from(merged[2]) >= 0.9 * n, "{merged:?}");
    assert!(
        merged[0] <= merged[1] && merged[1] <= merged[2],
        "{merged:?}"
    );
    assert!(
        f64::from(aggr_softer) >= 0.95 * n,
        "aggressive braked less in {aggr_softer} of {n}"
    );
    assert!(dv[2] < -1.0, "cooperative mean speed change {}", dv[2]);
    assert!(dv[0] > dv[1] && dv[1] > dv[2], "mean speed changes {dv:?}");
    assert!(dv[0] > dv[2] + 0.8, "mean speed changes {dv:?}");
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
    assert!(mean_diff > 1.5, "{mean_diff}");
}

/// An ego that holds its speed through the intersection: the more risk a human's setting
/// tolerates, the more often it takes the conflict zone first; whatever its setting, it avoids
/// a collision with that predictable ego in at least 95 of 100 starts.
#[test]
fn at_the_intersection_bolder_humans_take_the_right_of_way_more_often() {
    let mut first = [0usize; 3];
    let mut collided = [0usize; 3];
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
            let (trace, outcome) = run(&sc, steady, t);
            let h_in = trace.rows.iter().position(|r| r.humans[0].s > zone_in);
            let e_out = trace.rows.iter().position(|r| r.ego_path.s >= ego_out);
            if let (Some(h), Some(e)) = (h_in, e_out)
                && h < e
            {
                first[ty.index()] += 1;
            }
            if outcome == Outcome::Collision {
                collided[ty.index()] += 1;
            }
        }
    }
    println!(
        "of 100 (aggressive, neutral, cooperative): the human entered the conflict zone before the \
         ego left it in {first:?}; collisions {collided:?}"
    );
    assert!(first[0] > first[1] && first[1] > first[2], "{first:?}");
    assert!(first[0] >= first[2] + 15, "{first:?}");
    assert!(collided.iter().all(|&c| c <= 5), "{collided:?}");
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
