//! The three baselines (`ap-ih`, `cc-mpc`, `ap-mp`, `src/planner/{apih,ccmpc,apmp}.rs`) on
//! paired merge and intersection seeds, with numbers: success rates at the levels measured on
//! these seeds, AP-IH's probing phase, CC-MPC's tightening factor, AP-MP's Wasserstein distance,
//! its probe blocking and its evaluation on wgpu, determinism, and the planner file's tables.
//! `step_time` (ignored) times them per step, `trace_one` (ignored) prints one episode.
//!
//! The tuning search is the `#[ignore]`d test [`tune`] (release build, about 3 minutes on two
//! cores):
//!
//! ```sh
//! cargo test --release -p beliefsteer --test integration -- --ignored --nocapture baselines::tune
//! BASELINE=cc-mpc cargo test --release -p beliefsteer --test integration -- --ignored --nocapture baselines::tune   # one planner
//! ```
//!
//! It runs every configuration of each planner's grid (at most 8) on the tuning seeds, experiment
//! seed 0, trials 0..30 of both scenarios (disjoint from the evaluation's experiment seed), and
//! prints success and mean time to merge / cross per configuration and scenario. Each planner's
//! parameters were picked by the total success rate over both scenarios, then by the mean time
//! to complete; the grids, the results and the choices are recorded in
//! `experiments/planner.toml`, whose tables hold the chosen values (the defaults in the code).

use beliefsteer::episode::{TraceRecorder, run_episode};
use beliefsteer::planner::PLANNER_TOML;
use beliefsteer::planner::apmp::w2_gaussian;
use beliefsteer::planner::baseline::gaussian_cvar_factor;
use beliefsteer::planner::{
    ApIhParams, ApMpParams, CcMpcParams, Planner, PlannerConfig, PlannerKind,
};
use beliefsteer::scenario::{Scenario, ScenarioKind};
use beliefsteer::sim::Outcome;

/// One episode's record.
struct Run {
    outcome: Outcome,
    time: Option<f64>,
    planner_ms: f64,
    fallbacks: u32,
    names: Vec<String>,
    /// Diagnostics per step.
    diag: Vec<Vec<f64>>,
    /// FNV-1a over the bits of every state, control and diagnostic.
    hash: u64,
}

fn run(planner: &mut dyn Planner, kind: ScenarioKind, seed: u64, trial: u32) -> Run {
    let sc = Scenario::builtin(kind);
    let mut rec = TraceRecorder::default();
    let s = run_episode(&sc, planner, seed, trial, &mut [&mut rec]);
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |x: f64| {
        for b in x.to_bits().to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x100_0000_01b3);
        }
    };
    let mut diag = Vec::new();
    for r in &rec.trace.rows {
        for x in [r.t, r.ego.x, r.ego.y, r.ego.heading, r.ego.v] {
            eat(x);
        }
        for hs in &r.humans {
            eat(hs.s);
            eat(hs.v);
        }
        if let Some(a) = &r.action {
            eat(a.control.a_s);
            eat(a.control.a_d);
            // Timing diagnostics differ between runs by nature; everything else must not.
            for (n, x) in rec.trace.diagnostic_names.iter().zip(&a.diagnostics) {
                if !n.ends_with("_ms") {
                    eat(*x);
                }
            }
            diag.push(a.diagnostics.clone());
        }
    }
    Run {
        outcome: s.metrics.outcome,
        time: s.metrics.time_to_complete,
        planner_ms: s.metrics.planner_ms_mean,
        fallbacks: s.metrics.fallback_steps,
        names: rec.trace.diagnostic_names.clone(),
        diag,
        hash: h,
    }
}

fn col(r: &Run, name: &str) -> usize {
    r.names
        .iter()
        .position(|n| n == name)
        .unwrap_or_else(|| panic!("no diagnostic `{name}` in {:?}", r.names))
}

/// Runs `kind` with `config` over trials, on two threads (episodes are independent and
/// deterministic, so the order does not matter).
fn runs(
    kind: PlannerKind,
    config: &PlannerConfig,
    sc: ScenarioKind,
    trials: std::ops::Range<u32>,
) -> Vec<Run> {
    let trials: Vec<u32> = trials.collect();
    let threads = 2.min(trials.len().max(1));
    let mut out: Vec<(u32, Run)> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|k| {
                let mine: Vec<u32> = trials.iter().copied().skip(k).step_by(threads).collect();
                s.spawn(move || {
                    let mut p = kind.build_with(config);
                    mine.into_iter()
                        .map(|t| (t, run(p.as_mut(), sc, 0, t)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("an episode panicked"))
            .collect()
    });
    out.sort_by_key(|(t, _)| *t);
    out.into_iter().map(|(_, r)| r).collect()
}

struct Summary {
    successes: usize,
    collisions: usize,
    episodes: usize,
    mean_time: f64,
    planner_ms: f64,
}

fn summary(v: &[Run]) -> Summary {
    let times: Vec<f64> = v
        .iter()
        .filter(|r| r.outcome == Outcome::Success)
        .filter_map(|r| r.time)
        .collect();
    Summary {
        successes: v.iter().filter(|r| r.outcome == Outcome::Success).count(),
        collisions: v.iter().filter(|r| r.outcome == Outcome::Collision).count(),
        episodes: v.len(),
        mean_time: times.iter().sum::<f64>() / times.len().max(1) as f64,
        planner_ms: v.iter().map(|r| r.planner_ms).sum::<f64>() / v.len().max(1) as f64,
    }
}

// ---------------------------------------------------------------------------------------------
// The default run (debug profile, opt-level 2).

/// Paired seeds of the default run: experiment seed 0, trials 0..8, both scenarios.
const TRIALS: std::ops::Range<u32> = 0..8;

/// Each baseline on the paired seeds: no panics, every outcome recorded, success at least the
/// level measured on these seeds less one episode (measured, release and debug alike since the
/// episodes are deterministic, with every prediction from the belief's posterior over the
/// modes' target speeds: ap-ih 6/8 merge (two ramp ends) and 8/8 intersection, cc-mpc 8/8 and
/// 8/8, ap-mp 8/8 and 7/8 (one stand-off); no collisions).
#[test]
fn baselines_succeed_on_paired_seeds() {
    let config = PlannerConfig::default();
    // (planner, merge successes of 8 at least, intersection successes of 8 at least)
    for (kind, merge_min, cross_min) in [
        (PlannerKind::ApIh, 5, 7),
        (PlannerKind::CcMpc, 7, 7),
        (PlannerKind::ApMp, 7, 6),
    ] {
        for (sc, min) in [
            (ScenarioKind::MERGE, merge_min),
            (ScenarioKind::INTERSECTION, cross_min),
        ] {
            let v = runs(kind, &config, sc, TRIALS);
            let s = summary(&v);
            println!(
                "{kind} {sc}: {}/{} successes, {} collisions, mean time {:.2} s, {:.2} ms per step",
                s.successes, s.episodes, s.collisions, s.mean_time, s.planner_ms
            );
            for (t, r) in v.iter().enumerate() {
                assert!(
                    !r.diag.is_empty(),
                    "{kind} {sc} trial {t}: no steps recorded"
                );
                if r.outcome != Outcome::Success {
                    println!(
                        "  trial {t}: {:?} ({} fallback steps)",
                        r.outcome, r.fallbacks
                    );
                }
            }
            assert_eq!(s.episodes, TRIALS.len());
            assert_eq!(s.collisions, 0, "{kind} {sc} collided");
            assert!(
                s.successes >= min,
                "{kind} {sc}: {} of {} successes, expected at least {min}",
                s.successes,
                s.episodes
            );
        }
    }
}

/// AP-IH probes while the belief is unsure and stops for good once it is confident.
#[test]
fn ap_ih_probes_early_and_stops_once_confident() {
    let p = ApIhParams::default();
    let mut planner = PlannerKind::ApIh.build();
    let (mut probed, mut confident) = (0, 0);
    for sc in [ScenarioKind::MERGE, ScenarioKind::INTERSECTION] {
        for trial in 0..4 {
            let r = run(planner.as_mut(), sc, 0, trial);
            let (probing, probe, max_pi, ir) = (
                col(&r, "probing"),
                col(&r, "probe"),
                col(&r, "max_pi"),
                col(&r, "info_radius"),
            );
            // Probing from the first step (the belief starts uniform).
            assert_eq!(r.diag[0][probing], 1.0, "{sc} trial {trial}");
            // A probe at every step of the first five while it probes (it may be confident
            // sooner).
            let probing_early = r.diag.iter().take(5).filter(|d| d[probing] == 1.0);
            let (steps, early) = probing_early.fold((0, 0), |(n, k), d| {
                (n + 1, k + usize::from(d[probe].is_finite()))
            });
            assert!(
                early + 1 >= steps,
                "{sc} trial {trial}: a probe chosen in {early} of the first {steps} probing steps"
            );
            for d in r.diag.iter().filter(|d| d[probe].is_finite()) {
                assert!(
                    d[ir] >= 0.0 && d[ir] <= 3f64.ln() + 1e-9,
                    "information radius {}",
                    d[ir]
                );
            }
            probed += 1;
            // Once it stops probing it never probes again, and it stopped because the belief
            // was confident or the probing time ran out.
            if let Some(k) = r.diag.iter().position(|d| d[probing] == 0.0) {
                assert!(
                    r.diag[k][max_pi] >= p.confidence || k as f64 * 0.1 >= p.probe_time_max - 1e-9,
                    "{sc} trial {trial}: stopped at step {k} with max pi {}",
                    r.diag[k][max_pi]
                );
                if r.diag[k][max_pi] >= p.confidence {
                    confident += 1;
                }
                for d in &r.diag[k..] {
                    assert_eq!(d[probing], 0.0);
                    assert!(d[probe].is_nan());
                }
            }
        }
    }
    // Measured: probing in all 8 episodes. With the hand-written library the probing ended by a
    // confident belief (max pi >= 0.7) in 5 of them; with the identified library and the
    // re-tuned confidence of 0.8 it ends by the probing time in all 8 (its flat belief stays
    // below 0.8 over the first 4 s: the types are hard to tell apart that early, see
    // tests/modes_confusion.rs). What is held is that every episode probes and every end of
    // probing has one of the two causes (above).
    println!("ap-ih: probed in {probed} episodes, stopped because confident in {confident}");
    assert_eq!(probed, 8);
}

/// CC-MPC's tightening `phi(Phi^-1(1 - eps)) / eps` against numbers worked by hand:
/// `Phi^-1(0.95) = 1.6448536`, `phi(1.6448536) = exp(-1.3527717) / sqrt(2 pi) = 0.1031356`, so
/// 2.0627128 at eps = 0.05; `Phi^-1(0.9) = 1.2815516`, `phi = exp(-0.8211872) / sqrt(2 pi) =
/// 0.1754983`, so 1.7549833 at eps = 0.1; and `Phi^-1(0.8) = 0.8416212`, `phi = 0.2799619`,
/// 1.3998096 at eps = 0.2.
#[test]
fn cc_mpc_tightening_factor_is_the_gaussian_cvar() {
    for (eps, want) in [(0.05, 2.062_712_8), (0.1, 1.754_983_3), (0.2, 1.399_809_6)] {
        let k = gaussian_cvar_factor(eps);
        assert!((k - want).abs() < 1e-6, "eps {eps}: {k} vs {want}");
        let p = CcMpcParams {
            eps,
            ..CcMpcParams::default()
        };
        assert_eq!(p.tightening(), k);
    }
    // The planner reports the factor it used.
    let mut planner = PlannerKind::CcMpc.build();
    let r = run(planner.as_mut(), ScenarioKind::MERGE, 0, 0);
    let c = col(&r, "tightening");
    let want = gaussian_cvar_factor(CcMpcParams::default().eps);
    assert!(r.diag.iter().all(|d| d[c] == want));
    // More risk tolerated, less tightening; outside (0, 1) there is none to be had.
    assert!(gaussian_cvar_factor(0.01) > gaussian_cvar_factor(0.05));
    assert!(gaussian_cvar_factor(0.0).is_nan() && gaussian_cvar_factor(1.0).is_nan());
}

/// AP-MP's 2-Wasserstein distance between Gaussians against the closed form worked by hand.
#[test]
fn ap_mp_wasserstein_distance_matches_the_closed_form() {
    let z = [[0.0; 2]; 2];
    // Point masses 3-4-5 apart.
    assert!((w2_gaussian([0.0, 0.0], z, [3.0, 4.0], z) - 5.0).abs() < 1e-12);
    // One dimension, sds 2 and 0.5, means 1 apart: W2^2 = 1 + 1.5^2 = 3.25.
    let a = [[4.0, 0.0], [0.0, 0.0]];
    let b = [[0.25, 0.0], [0.0, 0.0]];
    assert!((w2_gaussian([1.0, 0.0], a, [0.0, 0.0], b) - 3.25f64.sqrt()).abs() < 1e-12);
    // Same covariance: only the means count.
    let c = [[2.0, 1.0], [1.0, 2.0]];
    assert!((w2_gaussian([1.0, 1.0], c, [2.0, 3.0], c) - 5f64.sqrt()).abs() < 1e-7);
    // I against [[2, 1], [1, 2]]: sqrt([[2, 1], [1, 2]]) has eigenvalues sqrt 3 and 1, so
    // W2^2 = tr I + tr C - 2 tr C^1/2 = 2 + 4 - 2 (sqrt 3 + 1) = 0.5358984.
    let i = [[1.0, 0.0], [0.0, 1.0]];
    let w = w2_gaussian([0.0, 0.0], i, [0.0, 0.0], c);
    assert!((w * w - 0.535_898_4).abs() < 1e-7, "{}", w * w);
}

/// AP-MP blocks its probes exactly when the probing plan's risk is above the threshold: with a
/// threshold no plan can meet, every probing step is blocked; with threshold 1 (the risk's upper
/// bound) none is; the recorded risk is in [0, 1].
#[test]
fn ap_mp_blocks_probes_above_the_risk_threshold() {
    let with = |risk_limit: f64| {
        let config = PlannerConfig {
            ap_mp: ApMpParams {
                risk_limit,
                ..ApMpParams::default()
            },
            ..PlannerConfig::default()
        };
        let mut p = PlannerKind::ApMp.build_with(&config);
        run(p.as_mut(), ScenarioKind::INTERSECTION, 0, 1)
    };
    let strict = with(0.0);
    let (b, r) = (col(&strict, "probe_blocked"), col(&strict, "w2_risk"));
    let steps: Vec<&Vec<f64>> = strict.diag.iter().filter(|d| d[b].is_finite()).collect();
    assert!(steps.len() > 10);
    for d in &steps {
        assert!(d[r] >= 0.0 && d[r] <= 1.0);
        // The risk is positive everywhere (a Gaussian kernel), so above a zero threshold.
        assert_eq!(d[b], 1.0, "risk {} not blocked at threshold 0", d[r]);
    }
    let loose = with(1.0);
    let b = col(&loose, "probe_blocked");
    assert!(
        loose
            .diag
            .iter()
            .filter(|d| d[b].is_finite())
            .all(|d| d[b] == 0.0)
    );
    // At the default threshold some steps are blocked and some are not over these episodes, and
    // every blocked step's probing plan was over it (the recorded risk is the re-planned one).
    let mut p = PlannerKind::ApMp.build();
    let (mut blocked, mut free) = (0, 0);
    for trial in 0..4 {
        let r = run(p.as_mut(), ScenarioKind::INTERSECTION, 0, trial);
        let b = col(&r, "probe_blocked");
        blocked += r.diag.iter().filter(|d| d[b] == 1.0).count();
        free += r.diag.iter().filter(|d| d[b] == 0.0).count();
    }
    println!("ap-mp at the default threshold: {blocked} blocked, {free} free probing steps");
    assert!(free > 0);
}

/// The same seed and trial give the same episode, bit for bit (states, controls, diagnostics),
/// whatever ran before on the planner.
#[test]
fn baselines_are_deterministic() {
    for kind in [PlannerKind::ApIh, PlannerKind::CcMpc, PlannerKind::ApMp] {
        for sc in [ScenarioKind::MERGE, ScenarioKind::INTERSECTION] {
            let mut a = kind.build();
            let first = run(a.as_mut(), sc, 0, 5).hash;
            // The same planner after another episode, and a fresh one.
            let _ = run(a.as_mut(), sc, 0, 2);
            let again = run(a.as_mut(), sc, 0, 5).hash;
            let mut b = kind.build();
            let fresh = run(b.as_mut(), sc, 0, 5).hash;
            assert_eq!(first, again, "{kind} {sc}");
            assert_eq!(first, fresh, "{kind} {sc}");
            assert_ne!(first, run(b.as_mut(), sc, 0, 6).hash);
        }
    }
}

/// The planner file's baseline tables: the shipped file holds the defaults, partial tables keep
/// the rest, bad values are refused naming the field.
#[test]
fn planner_file_tables_for_the_baselines() {
    let c = PlannerConfig::from_toml_str(PLANNER_TOML, "experiments/planner.toml").unwrap();
    assert_eq!(c.ap_ih, ApIhParams::default());
    assert_eq!(c.cc_mpc, CcMpcParams::default());
    assert_eq!(c.ap_mp, ApMpParams::default());
    let c = PlannerConfig::from_toml_str("[cc-mpc]\neps = 0.1\n", "p.toml").unwrap();
    assert_eq!(c.cc_mpc.eps, 0.1);
    assert_eq!(c.cc_mpc.margin, CcMpcParams::default().margin);
    assert_eq!(c.ap_ih, ApIhParams::default());
    for (text, needle) in [
        ("[ap-ih]\nconfidence = 1.5\n", "ap-ih.confidence"),
        ("[ap-ih]\nprobe_window = 0\n", "ap-ih.probe_window"),
        ("[ap-ih]\nmargin = -1\n", "ap-ih.margin"),
        ("[ap-ih]\nblock = 40\n", "ap-ih.block"),
        ("[ap-ih]\nconfidance = 0.9\n", "confidance"),
        ("[cc-mpc]\neps = 0.0\n", "cc-mpc.eps"),
        ("[cc-mpc]\neps = \"low\"\n", "cc-mpc.eps"),
        ("[cc-mpc]\nmode_threshold = 1.0\n", "cc-mpc.mode_threshold"),
        (
            "[cc-mpc]\nprocess_noise = [0.1, -0.1, 0.0, 0.0]\n",
            "cc-mpc.process_noise",
        ),
        ("[ap-mp]\nrisk_limit = 2.0\n", "ap-mp.risk_limit"),
        ("[ap-mp]\nlookahead = 0\n", "ap-mp.lookahead"),
        ("[ap-mp]\nentropy_samples = 0\n", "ap-mp.entropy_samples"),
        ("[ap-mp]\nrisk_scale = 0\n", "ap-mp.risk_scale"),
        ("[ap-mp]\nsqp_iterations = 0\n", "ap-mp.sqp_iterations"),
        ("[ap_mp]\nrisk_limit = 0.2\n", "ap_mp"),
    ] {
        let e = PlannerConfig::from_toml_str(text, "p.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(needle) && e.starts_with("p.toml"),
            "{text:?}: {e}"
        );
    }
    // The names the command line and the records use.
    for (kind, name) in [
        (PlannerKind::ApIh, "ap-ih"),
        (PlannerKind::CcMpc, "cc-mpc"),
        (PlannerKind::ApMp, "ap-mp"),
    ] {
        assert_eq!(kind.name(), name);
        assert_eq!(kind.build().name(), name);
    }
    assert!(PlannerKind::ApMp.evaluates());
    assert!(!PlannerKind::ApIh.evaluates() && !PlannerKind::CcMpc.evaluates());
}

// ---------------------------------------------------------------------------------------------
// Tuning (release, ignored).

/// The grids searched (at most 8 configurations per planner), each a label and a planner file.
fn grids() -> Vec<(PlannerKind, Vec<(String, PlannerConfig)>)> {
    let base = PlannerConfig::default();
    let apih: Vec<(String, PlannerConfig)> = [
        (0.8, 10, 1.5, 1.5),
        (0.7, 10, 1.5, 1.5),
        (0.9, 10, 1.5, 1.5),
        (0.8, 5, 1.5, 1.5),
        (0.8, 15, 1.5, 1.5),
        (0.8, 10, 1.0, 1.5),
        (0.8, 10, 2.5, 1.5),
        (0.8, 10, 1.5, 2.5),
    ]
    .into_iter()
    .map(|(confidence, probe_window, margin, probe_accel)| {
        (
            format!(
                "confidence {confidence}, window {probe_window}, margin {margin}, probe accel {probe_accel}"
            ),
            PlannerConfig {
                ap_ih: ApIhParams {
                    confidence,
                    probe_window,
                    margin,
                    probe_accel,
                    ..base.ap_ih
                },
                ..base.clone()
            },
        )
    })
    .collect();
    let ccmpc: Vec<(String, PlannerConfig)> = [
        (0.05, 1e-5, 0.5),
        (0.1, 1e-5, 0.5),
        (0.2, 1e-5, 0.5),
        (0.05, 0.01, 0.5),
        (0.05, 0.05, 0.5),
        (0.1, 0.05, 0.5),
        (0.05, 1e-5, 1.0),
        (0.05, 1e-5, 0.0),
    ]
    .into_iter()
    .map(|(eps, mode_threshold, margin)| {
        (
            format!("eps {eps}, mode threshold {mode_threshold}, margin {margin}"),
            PlannerConfig {
                cc_mpc: CcMpcParams {
                    eps,
                    mode_threshold,
                    margin,
                    ..base.cc_mpc
                },
                ..base.clone()
            },
        )
    })
    .collect();
    let apmp: Vec<(String, PlannerConfig)> = [
        (0.5, 0.3, 1.0),
        (0.5, 0.2, 1.0),
        (0.5, 0.25, 1.0),
        (0.5, 0.35, 1.0),
        (0.5, 0.3, 1.25),
        (1.0, 0.3, 1.0),
        (2.0, 0.3, 1.0),
        (2.0, 0.25, 1.0),
    ]
    .into_iter()
    .map(|(lambda_h, risk_limit, risk_scale)| {
        (
            format!("lambda_H {lambda_h}, risk limit {risk_limit}, scale {risk_scale}"),
            PlannerConfig {
                ap_mp: ApMpParams {
                    lambda_h,
                    risk_limit,
                    risk_scale,
                    ..base.ap_mp
                },
                ..base.clone()
            },
        )
    })
    .collect();
    vec![
        (PlannerKind::ApIh, apih),
        (PlannerKind::CcMpc, ccmpc),
        (PlannerKind::ApMp, apmp),
        // References (not tuned here; run only when asked for by name).
        (
            PlannerKind::Ours,
            vec![("paper defaults".to_string(), base.clone())],
        ),
        (PlannerKind::Idm, vec![("defaults".to_string(), base)]),
    ]
}

/// The tuning search (module docs): `BASELINE=ap-ih|cc-mpc|ap-mp` restricts it to one planner,
/// `CONFIGS=0,3` to some of its configurations, `TRIALS=n` to trials 0..n (default 30);
/// `BASELINE=ours` or `BASELINE=idm` runs that planner on the same seeds for reference.
#[test]
#[ignore = "the tuning search: release build, a few minutes"]
fn tune() {
    let only = std::env::var("BASELINE").ok();
    let configs: Option<Vec<usize>> = std::env::var("CONFIGS")
        .ok()
        .map(|s| s.split(',').filter_map(|x| x.trim().parse().ok()).collect());
    let n: u32 = std::env::var("TRIALS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(30);
    let trials = 0..n;
    for (kind, grid) in grids() {
        let reference = matches!(kind, PlannerKind::Ours | PlannerKind::Idm);
        if only.as_deref().is_some_and(|o| o != kind.name()) || (reference && only.is_none()) {
            continue;
        }
        println!("## {kind} (experiment seed 0, trials {trials:?})");
        println!(
            "| # | configuration | merge success | merge time (s) | intersection success | intersection time (s) | collisions | ms/step |"
        );
        println!("|---|---|---:|---:|---:|---:|---:|---:|");
        for (i, (label, config)) in grid.iter().enumerate() {
            if configs.as_ref().is_some_and(|c| !c.contains(&i)) {
                continue;
            }
            let started = std::time::Instant::now();
            let (mv, xv) = (
                runs(kind, config, ScenarioKind::MERGE, trials.clone()),
                runs(kind, config, ScenarioKind::INTERSECTION, trials.clone()),
            );
            if std::env::var("VERBOSE").is_ok() {
                for (sc, v) in [("merge", &mv), ("intersection", &xv)] {
                    for (t, r) in v.iter().enumerate() {
                        if r.outcome != Outcome::Success {
                            println!(
                                "  {sc} trial {t}: {:?}, {} fallback steps, {} steps",
                                r.outcome,
                                r.fallbacks,
                                r.diag.len()
                            );
                        }
                    }
                }
            }
            let (m, x) = (summary(&mv), summary(&xv));
            println!(
                "| {i} | {label} | {}/{} | {:.2} | {}/{} | {:.2} | {} | {:.2} / {:.2} |   ({:.0} s)",
                m.successes,
                m.episodes,
                m.mean_time,
                x.successes,
                x.episodes,
                x.mean_time,
                m.collisions + x.collisions,
                m.planner_ms,
                x.planner_ms,
                started.elapsed().as_secs_f64()
            );
        }
    }
}

/// Prints one episode's condensed trace (`PLANNER`, `SCENARIO`, `TRIAL`, `EVERY`): a debugging aid.
#[test]
#[ignore = "a debugging aid"]
fn trace_one() {
    let kind: PlannerKind = match std::env::var("PLANNER").as_deref() {
        Ok("ap-ih") => PlannerKind::ApIh,
        Ok("ap-mp") => PlannerKind::ApMp,
        Ok("ours") => PlannerKind::Ours,
        Ok("idm") => PlannerKind::Idm,
        _ => PlannerKind::CcMpc,
    };
    let sc = match std::env::var("SCENARIO").as_deref() {
        Ok("intersection") => ScenarioKind::INTERSECTION,
        _ => ScenarioKind::MERGE,
    };
    let trial: u32 = std::env::var("TRIAL")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let every: usize = std::env::var("EVERY")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let scenario = Scenario::builtin(sc);
    let mut p = kind.build();
    let mut rec = TraceRecorder::default();
    let s = run_episode(&scenario, p.as_mut(), 0, trial, &mut [&mut rec]);
    println!(
        "{kind} {sc} trial {trial}: {:?} {:?} type {:?}",
        s.metrics.outcome, s.metrics.time_to_complete, s.human_type
    );
    println!("diagnostics: {:?}", rec.trace.diagnostic_names);
    for (k, r) in rec.trace.rows.iter().enumerate() {
        if k % every != 0 {
            continue;
        }
        let Some(a) = &r.action else { continue };
        let d: Vec<String> = a.diagnostics.iter().map(|x| format!("{x:.2}")).collect();
        println!(
            "t {:5.1} ego s {:7.2} v {:5.2} d {:5.2} | h s {:7.2} v {:5.2} | u ({:5.2}, {:5.2}) {} | {}",
            r.t,
            r.ego_path.s,
            r.ego_path.s_dot,
            r.ego_path.d,
            r.humans[0].s,
            r.humans[0].v,
            a.control.a_s,
            a.control.a_d,
            a.fallback.as_deref().unwrap_or(""),
            d.join(" ")
        );
    }
}

/// Per-step planner time of each baseline (release, one thread: run with
/// `RAYON_NUM_THREADS=1`): median, 95th percentile and maximum over the steps of 10 episodes per
/// scenario (trials 0..10 of experiment seed 0), one episode at a time.
#[test]
#[ignore = "timing: release build, one thread"]
fn step_time() {
    for kind in [
        PlannerKind::ApIh,
        PlannerKind::CcMpc,
        PlannerKind::ApMp,
        PlannerKind::Ours,
    ] {
        for sc in [ScenarioKind::MERGE, ScenarioKind::INTERSECTION] {
            let scenario = Scenario::builtin(sc);
            let mut p = kind.build();
            let mut ms: Vec<f64> = Vec::new();
            for trial in 0..10 {
                let mut rec = TraceRecorder::default();
                run_episode(&scenario, p.as_mut(), 0, trial, &mut [&mut rec]);
                ms.extend(
                    rec.trace
                        .rows
                        .iter()
                        .filter_map(|r| r.action.as_ref())
                        .map(|a| 1e3 * a.planner_seconds),
                );
            }
            ms.sort_by(f64::total_cmp);
            let q = |f: f64| ms[((ms.len() - 1) as f64 * f).round() as usize];
            println!(
                "| {kind} | {sc} | {} | {:.2} | {:.2} | {:.2} | {:.2} |",
                ms.len(),
                ms.iter().sum::<f64>() / ms.len() as f64,
                q(0.5),
                q(0.95),
                q(1.0)
            );
        }
    }
}

/// `ap-mp` evaluates through the backend it is built for: on wgpu (where an adapter is present;
/// skipped otherwise, except under `CI=true`) it runs the same episodes as on the CPU, with no
/// fallback, the ego's path within 5 cm of the CPU run's (the backends differ by f32 rounding).
#[test]
fn ap_mp_runs_the_same_episodes_on_wgpu() {
    use beliefsteer::backend::Backend;
    use beliefsteer::gpu::GpuContext;
    let ctx = match GpuContext::new(false) {
        Ok(Some(ctx)) => ctx,
        other => {
            let why = match other {
                Err(e) => format!("the wgpu adapter failed: {e}"),
                _ => "no wgpu adapter (install mesa-vulkan-drivers and libvulkan1)".to_string(),
            };
            if std::env::var("CI").is_ok_and(|v| v == "true") {
                panic!("ap_mp_runs_the_same_episodes_on_wgpu: {why}; CI=true requires an adapter");
            }
            eprintln!("ap_mp_runs_the_same_episodes_on_wgpu: skipped: {why}");
            return;
        }
    };
    let config = PlannerConfig::default();
    let gpu = Backend::Wgpu(ctx);
    for sc in [ScenarioKind::MERGE, ScenarioKind::INTERSECTION] {
        let scenario = Scenario::builtin(sc);
        let mut traces = Vec::new();
        for backend in [&Backend::Reference, &gpu] {
            let mut p = PlannerKind::ApMp.build_on(&config, backend);
            let mut rec = TraceRecorder::default();
            let s = run_episode(&scenario, p.as_mut(), 0, 0, &mut [&mut rec]);
            assert_eq!(s.metrics.fallback_steps, 0, "{sc} on {}", backend.name());
            traces.push((s.metrics.outcome, rec.trace));
        }
        let ((oc, tc), (og, tg)) = (&traces[0], &traces[1]);
        assert_eq!(oc, og, "{sc}: outcome");
        assert_eq!(tc.rows.len(), tg.rows.len(), "{sc}: episode length");
        for (a, b) in tc.rows.iter().zip(&tg.rows) {
            let d = (a.ego.x - b.ego.x).hypot(a.ego.y - b.ego.y);
            assert!(d < 0.05, "{sc} step {}: ego {d} m apart", a.step);
        }
    }
}
