//! `ours` on 30 paired merge seeds: what probing and the CVaR constraint do, with numbers.
//!
//! Every planner sees the same 30 initial conditions (seed 0, trials 0..30). The test prints the
//! success rates of `ours`, `ours-noprobe` and `idm` side by side and checks that `ours`
//! succeeds in at least 90% (all three succeed in all 30), that probing lowers the belief's
//! mean entropy, that every step where the CVaR of the mixed plans exceeds J_bar records the
//! excess, and that the trace records what probing changed in the applied control. An untraced
//! episode is checked to be the traced one, step by step, without that record.

use beliefsteer::episode::{Recorder, StepRecord, TraceRecorder, run_episode};
use beliefsteer::planner::PlannerKind;
use beliefsteer::scenario::{Scenario, ScenarioKind};
use beliefsteer::sim::Outcome;

const TRIALS: u32 = 30;

struct Run {
    outcome: Outcome,
    /// The belief's entropy at each step.
    entropy: Vec<f64>,
    /// (CVaR of the mixed plans' worst mode, its recorded excess over J_bar) per step.
    cvar: Vec<(f64, f64)>,
    /// The change of u_0 (a_s, a_d) that the probing term caused, per step.
    probe_du0: Vec<(f64, f64)>,
}

fn run(kind: PlannerKind, trial: u32) -> Run {
    let sc = Scenario::builtin(ScenarioKind::MERGE);
    let mut p = kind.build();
    let mut rec = TraceRecorder::default();
    let s = run_episode(&sc, p.as_mut(), 0, trial, &mut [&mut rec]);
    let col = |name: &str| rec.trace.diagnostic_names.iter().position(|n| n == name);
    let (h, cv, ex) = (
        col("entropy"),
        col("cvar_mixed_max"),
        col("cvar_excess_max"),
    );
    let (du_s, du_d) = (col("probe_du0_s"), col("probe_du0_d"));
    let mut entropy = Vec::new();
    let mut cvar = Vec::new();
    let mut probe_du0 = Vec::new();
    for r in &rec.trace.rows {
        if let Some(a) = &r.action {
            if let Some(h) = h {
                entropy.push(a.diagnostics[h]);
            }
            if let (Some(c), Some(e)) = (cv, ex) {
                cvar.push((a.diagnostics[c], a.diagnostics[e]));
            }
            if let (Some(s), Some(d)) = (du_s, du_d) {
                probe_du0.push((a.diagnostics[s], a.diagnostics[d]));
            }
        }
    }
    Run {
        outcome: s.metrics.outcome,
        entropy,
        cvar,
        probe_du0,
    }
}

#[test]
fn probing_cvar_and_success_on_30_paired_seeds() {
    let ours: Vec<Run> = (0..TRIALS).map(|t| run(PlannerKind::Ours, t)).collect();
    let noprobe: Vec<Run> = (0..TRIALS)
        .map(|t| run(PlannerKind::OursNoprobe, t))
        .collect();
    let idm: Vec<Run> = (0..TRIALS).map(|t| run(PlannerKind::Idm, t)).collect();
    let rate = |v: &[Run]| v.iter().filter(|r| r.outcome == Outcome::Success).count();
    let (so, sn, si) = (rate(&ours), rate(&noprobe), rate(&idm));
    println!(
        "merge, seed 0, trials 0..{TRIALS}: success ours {so}/{TRIALS}, ours-noprobe {sn}/{TRIALS}, idm {si}/{TRIALS}"
    );
    for (t, (o, i)) in ours.iter().zip(&idm).enumerate() {
        if o.outcome != Outcome::Success || i.outcome != Outcome::Success {
            println!("  trial {t}: ours {:?}, idm {:?}", o.outcome, i.outcome);
        }
    }
    // Measured with the CEI driver as the human and predictions from the belief's posterior:
    // ours 30/30, ours-noprobe 30/30, idm 30/30 (29/30 and 28/30 for ours and ours-noprobe
    // when the predictions used the modes' priors). The test holds ours to the 90% it must not
    // fall below, and the README reports the comparison.
    assert!(
        10 * so >= 9 * TRIALS as usize,
        "ours succeeded in {so} of {TRIALS}, idm in {si}"
    );
    // Neither variant of ours ever collides on these seeds.
    for (name, runs) in [("ours", &ours), ("ours-noprobe", &noprobe)] {
        let collisions = runs
            .iter()
            .filter(|r| r.outcome == Outcome::Collision)
            .count();
        assert_eq!(collisions, 0, "{name} collided");
    }

    // Probing: the belief's entropy falls faster. Compare the mean entropy over the first
    // 2 s (20 steps) of each paired episode.
    let early = |r: &Run| r.entropy.iter().take(20).sum::<f64>() / r.entropy.len().min(20) as f64;
    let (mut faster, mut sum_o, mut sum_n) = (0, 0.0, 0.0);
    for (o, n) in ours.iter().zip(&noprobe) {
        let (eo, en) = (early(o), early(n));
        sum_o += eo;
        sum_n += en;
        if eo < en {
            faster += 1;
        }
    }
    let (mo, mn) = (sum_o / f64::from(TRIALS), sum_n / f64::from(TRIALS));
    println!(
        "mean entropy over the first 2 s: ours {mo:.4}, ours-noprobe {mn:.4}; lower with probing in {faster} of {TRIALS} paired episodes"
    );
    assert!(mo < mn, "probing did not lower the entropy: {mo} vs {mn}");

    // CVaR: at every step, either the mixed plans meet J_bar or the excess is recorded.
    let j_bar = beliefsteer::planner::OursParams::default().cvar_limit;
    let (mut active, mut over) = (0, 0);
    for r in &ours {
        for &(cvar, excess) in &r.cvar {
            if cvar.is_nan() {
                continue;
            }
            if cvar >= j_bar - 1e-9 {
                active += 1;
            }
            if cvar > j_bar {
                over += 1;
                assert!(
                    (excess - (cvar - j_bar)).abs() < 1e-9,
                    "excess {excess} for CVaR {cvar}"
                );
            } else {
                assert!(
                    excess <= 0.0,
                    "excess {excess} recorded for CVaR {cvar} <= {j_bar}"
                );
            }
        }
    }
    let steps: usize = ours.iter().map(|r| r.cvar.len()).sum();
    println!(
        "CVaR at or above J_bar = {j_bar} in {active} of {steps} steps; above it (excess recorded) in {over}"
    );

    // The trace records what the probing term did to the applied control: NaN without it; with
    // it, recorded at nearly every step and within twice the trust region (both solutions lie
    // within the trust region of the same plan).
    assert!(
        noprobe
            .iter()
            .flat_map(|r| &r.probe_du0)
            .all(|(s, d)| s.is_nan() && d.is_nan())
    );
    let trust = beliefsteer::planner::OursParams::default().trust_region;
    let du: Vec<(f64, f64)> = ours
        .iter()
        .flat_map(|r| r.probe_du0.iter().copied())
        .filter(|(s, _)| !s.is_nan())
        .collect();
    let total: usize = ours.iter().map(|r| r.probe_du0.len()).sum();
    assert!(10 * du.len() >= 9 * total, "{} of {total} steps", du.len());
    assert!(
        du.iter()
            .all(|(s, d)| s.abs() <= 2.0 * trust + 1e-9 && d.abs() <= 2.0 * trust + 1e-9)
    );
    let mut mags: Vec<f64> = du.iter().map(|(s, d)| s.hypot(*d)).collect();
    mags.sort_by(f64::total_cmp);
    println!(
        "probing's change of u_0: median {:.4}, 90th percentile {:.4}, max {:.4} m/s^2 over {} steps",
        mags[mags.len() / 2],
        mags[9 * mags.len() / 10],
        mags[mags.len() - 1],
        mags.len()
    );
}

/// The opt-in discrete probe manoeuvres (`probe_manoeuvres = true`): the trace names the probe
/// each step's SCP started from (-1 when the warm start scored best), never a value outside
/// the four probes, and NaN with the option off. On the tuning seed's intersection trial 16 and
/// merge trial 100, where `ours` waits out the time limit, starting from a probe completes
/// (measured: in 3.6 s and 4.2 s; with the policy belief's intents, the default since
/// 2026-12-24: with the mode library's own they were trials 14 and 37).
#[test]
fn probe_manoeuvres_are_recorded_and_break_two_stand_offs() {
    use beliefsteer::planner::{OursParams, PlannerConfig};
    let on = PlannerConfig {
        ours: OursParams {
            probe_manoeuvres: true,
            ..OursParams::default()
        },
        ..PlannerConfig::default()
    };
    for (kind, trial) in [(ScenarioKind::INTERSECTION, 16), (ScenarioKind::MERGE, 100)] {
        let sc = Scenario::builtin(kind);
        let mut choices = Vec::new();
        for (config, expect) in [
            (PlannerConfig::default(), Outcome::TimeLimit),
            (on.clone(), Outcome::Success),
        ] {
            let mut p = PlannerKind::Ours.build_with(&config);
            let mut rec = TraceRecorder::default();
            let s = run_episode(&sc, p.as_mut(), 0, trial, &mut [&mut rec]);
            assert_eq!(s.metrics.outcome, expect, "trial {trial}");
            let col = rec
                .trace
                .diagnostic_names
                .iter()
                .position(|n| n == "probe_choice")
                .expect("a probe_choice column");
            choices = rec
                .trace
                .rows
                .iter()
                .filter_map(|r| r.action.as_ref().map(|a| a.diagnostics[col]))
                .collect();
            if !config.ours.probe_manoeuvres {
                assert!(choices.iter().all(|c| c.is_nan()));
            }
        }
        assert!(
            choices
                .iter()
                .all(|c| [-1.0, 0.0, 1.0, 2.0, 3.0].contains(c))
        );
        assert!(
            choices.iter().any(|&c| c >= 0.0),
            "trial {trial}: no probe chosen"
        );
    }
}

/// `E[H]` inside the SCP: the trace's `expected_entropy` (the mixed modes' `E[H]` at their final
/// plans) is NaN without probing and recorded with it at every step that mixed a plan; and a heavy probing weight keeps plans
/// of lower `E[H]`. Over the first second of the tuning seed's trials 0..8 in both scenarios,
/// `lambda_h = 20` against `lambda_h = 1e-6` (the same merit otherwise), the mean recorded
/// `E[H]` is lower with the heavy weight (measured: 2.9039 against 2.9040 nats in the merge,
/// 2.7227 against 2.7554 at the intersection; the merge's margin is small, as the README says).
#[test]
fn a_heavy_probing_weight_keeps_plans_of_lower_expected_entropy() {
    use beliefsteer::planner::{OursParams, PlannerConfig};
    const STEPS: usize = 10;
    let config = |lambda_h: f64| PlannerConfig {
        ours: OursParams {
            lambda_h,
            ..OursParams::default()
        },
        ..PlannerConfig::default()
    };
    let mean_h = |config: &PlannerConfig, kind: ScenarioKind| -> (f64, usize) {
        // Only the first STEPS steps are read, so the episode ends just after them: the time
        // limit is read by the episode loop alone, so those steps are the same as in the full
        // episode, which would take up to fifteen times as long.
        let mut sc = Scenario::builtin(kind);
        sc.common.sim.time_limit = (STEPS + 1) as f64 * sc.dt;
        let (mut sum, mut n) = (0.0, 0);
        for trial in 0..8 {
            let mut p = PlannerKind::Ours.build_with(config);
            let mut rec = TraceRecorder::default();
            run_episode(&sc, p.as_mut(), 0, trial, &mut [&mut rec]);
            let col = rec
                .trace
                .diagnostic_names
                .iter()
                .position(|n| n == "expected_entropy")
                .expect("an expected_entropy column");
            assert!(
                rec.trace.rows.len() > STEPS,
                "{} rows",
                rec.trace.rows.len()
            );
            for r in rec.trace.rows.iter().take(STEPS) {
                // A fallback step (no mode's plan accepted) has no mixed plan and no E[H].
                if let Some(a) = r.action.as_ref().filter(|a| a.fallback.is_none()) {
                    let h = a.diagnostics[col];
                    if config.ours.lambda_h > 0.0 {
                        assert!(
                            h.is_finite() && h >= 0.0,
                            "E[H] {h} at step {} of trial {trial}",
                            r.step
                        );
                    }
                    if h.is_finite() {
                        sum += h;
                        n += 1;
                    }
                }
            }
        }
        (sum / n.max(1) as f64, n)
    };
    let none = PlannerConfig {
        ours: OursParams::default().no_probe(),
        ..PlannerConfig::default()
    };
    for kind in ScenarioKind::PAPER {
        assert_eq!(mean_h(&none, kind).1, 0, "{kind}: no E[H] without probing");
        let (heavy, n) = mean_h(&config(20.0), kind);
        let (light, _) = mean_h(&config(1e-6), kind);
        println!(
            "{kind}: mean E[H] over the first second, lambda_h 20: {heavy:.4}, 1e-6: {light:.4} ({n} steps)"
        );
        assert!(heavy < light, "{kind}: {heavy} vs {light}");
    }
}

/// The dense QP solver and clarabel (the reference) steer the planners the same way: `ours` and
/// `cc-mpc` (the most rows per QP) on three episodes of each scenario take the same outcome and
/// length with either; the ego's paths agree within a centimetre up to the first step where
/// the applied controls differ by more than 1e-3 m/s^2 (a discrete choice of the SCP tipped by
/// the solutions' differences, of the order of the solvers' tolerance).
#[test]
fn both_qp_solvers_steer_the_same_episodes() {
    use beliefsteer::planner::PlannerConfig;
    use beliefsteer::steering::qp::QpSolver;
    let (mut worst, mut flips, mut episodes) = (0.0f64, 0, 0);
    for kind in ScenarioKind::PAPER {
        let sc = Scenario::builtin(kind);
        for planner in [PlannerKind::Ours, PlannerKind::CcMpc] {
            for trial in 0..3 {
                let run = |solver: QpSolver| {
                    let config = PlannerConfig::default().with_qp_solver(solver);
                    let mut p = planner.build_with(&config);
                    let mut rec = TraceRecorder::default();
                    let s = run_episode(&sc, p.as_mut(), 0, trial, &mut [&mut rec]);
                    (s.metrics.outcome, rec.trace)
                };
                let (oa, ta) = run(QpSolver::Dense);
                let (ob, tb) = run(QpSolver::Clarabel);
                let what = format!("{kind} {planner} trial {trial}");
                assert_eq!(oa, ob, "{what}");
                assert_eq!(ta.rows.len(), tb.rows.len(), "{what}");
                episodes += 1;
                for (a, b) in ta.rows.iter().zip(&tb.rows) {
                    let d = (a.ego.x - b.ego.x).hypot(a.ego.y - b.ego.y);
                    worst = worst.max(d);
                    assert!(d < 0.01, "{what} step {}: {d} m apart", a.step);
                    let du = a.action.iter().zip(&b.action).fold(0.0f64, |m, (x, y)| {
                        m.max((x.control.a_s - y.control.a_s).abs())
                            .max((x.control.a_d - y.control.a_d).abs())
                    });
                    if du > 1e-3 {
                        flips += 1;
                        break;
                    }
                }
            }
        }
    }
    println!(
        "dense vs clarabel: paths within {worst:.1e} m before a choice tipped; {flips} of {episodes} episodes tipped one"
    );
    assert!(flips * 2 <= episodes, "{flips} of {episodes} episodes");
}

/// Every step's control, state and diagnostics (timings aside) as one episode saw them, without
/// keeping a trace.
#[derive(Default)]
struct Steps {
    names: Vec<String>,
    rows: Vec<(Vec<f64>, Vec<f64>)>,
}

impl Recorder for Steps {
    fn on_step(&mut self, s: &StepRecord<'_>) {
        self.names = s.diagnostic_names.to_vec();
        let state = vec![
            s.control.a_s,
            s.control.a_d,
            s.ego_path.s,
            s.ego_path.s_dot,
            s.ego_path.d,
            s.humans[0].s,
            s.humans[0].v,
        ];
        self.rows.push((state, s.diagnostics.to_vec()));
    }
}

/// An untraced episode skips the second solve of each mode's last QP (only the trace's
/// `probe_du0` reads it): it is the traced episode, step by step and bit for bit, with
/// `probe_du0` NaN.
#[test]
fn untraced_episodes_are_the_traced_ones_without_probe_du0() {
    for kind in [ScenarioKind::MERGE, ScenarioKind::INTERSECTION] {
        let sc = Scenario::builtin(kind);
        let run = |traced: bool| {
            let mut p = PlannerKind::Ours.build();
            let mut steps = Steps::default();
            let mut trace = TraceRecorder::default();
            let summary = if traced {
                run_episode(&sc, p.as_mut(), 0, 2, &mut [&mut steps, &mut trace])
            } else {
                run_episode(&sc, p.as_mut(), 0, 2, &mut [&mut steps])
            };
            (summary, steps)
        };
        let (s_traced, traced) = run(true);
        let (s_untraced, untraced) = run(false);
        assert_eq!(s_traced.metrics.outcome, s_untraced.metrics.outcome);
        assert_eq!(s_traced.metrics.steps, s_untraced.metrics.steps);
        assert_eq!(traced.rows.len(), untraced.rows.len());
        let skip = |n: &str| n.ends_with("_ms") || n.starts_with("probe_du0");
        let du0: Vec<usize> = (0..traced.names.len())
            .filter(|&i| traced.names[i].starts_with("probe_du0"))
            .collect();
        assert_eq!(du0.len(), 2, "{:?}", traced.names);
        let mut finite = 0;
        for (step, (a, b)) in traced.rows.iter().zip(&untraced.rows).enumerate() {
            assert_eq!(a.0, b.0, "{kind:?} step {step}: control or state");
            for (i, name) in traced.names.iter().enumerate() {
                if !skip(name) {
                    assert!(
                        a.1[i].to_bits() == b.1[i].to_bits(),
                        "{kind:?} step {step}: {name} {} against {}",
                        a.1[i],
                        b.1[i]
                    );
                }
            }
            for &i in &du0 {
                assert!(
                    b.1[i].is_nan(),
                    "{kind:?} step {step}: untraced probe_du0 {}",
                    b.1[i]
                );
                finite += usize::from(a.1[i].is_finite());
            }
        }
        assert!(
            finite > traced.rows.len(),
            "{kind:?}: the traced episode records probe_du0 at most steps ({finite} finite of {})",
            2 * traced.rows.len()
        );
    }
}
