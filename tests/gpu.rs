//! The wgpu evaluator against the CPU reference: the same random words bit for bit, and costs,
//! VaR, CVaR, gradients and E[H] within f32 tolerance, over hundreds of random requests with the
//! edge cases (S = 1, alpha S integral, ties in cost, zero-clearance starts, batches that
//! straddle dispatch and segment splits); results that do not depend on how a batch is split.
//!
//! These need a wgpu adapter (Mesa's lavapipe on machines without a GPU). Without one they say
//! that they skipped and why, except in CI (`CI=true`), where a missing adapter fails them.
//!
//! **Tolerances** (the shaders compute in f32, the reference in f64; lavapipe's measured errors
//! are 10 to 100 times smaller, the margin is for GPUs with coarser transcendental functions):
//! normals within 2e-4 absolute (the f32 rounding of u1 near 1 moves a Box-Muller radius near 0
//! most); mean, VaR and CVaR within 2e-4 relative + 1e-5 absolute; the CVaR gradient within 1e-3
//! of its norm (+1e-5), unless the tail is ambiguous in f32 (the CPU's m-th and (m+1)-th largest
//! costs within 3e-5 relative, so that the two backends may pick different samples), which must
//! be rare (at most 1 in 20 requests); E[H] within 1e-4 absolute and its gradient within 1e-3
//! of its norm (+1e-6).

use beliefsteer::belief::modes::ModeLibrary;
use beliefsteer::gpu::{GpuContext, GpuEvaluator};
use beliefsteer::risk::rollout::sample_costs;
use beliefsteer::risk::{
    CpuEvaluator, Entropy, Evaluation, Evaluator, Request, RequestKey, RiskParams, Snapshot,
};
use beliefsteer::rng::{CounterRng, Stream, box_muller, philox4x32_10, u01};
use beliefsteer::scenario::{Interaction, Scenario, ScenarioKind};
use beliefsteer::vehicle::{PathControl, PathState};
use std::sync::{Arc, OnceLock};

/// The shared context, or `None` (skipping) where there is no adapter outside CI.
fn context(test: &str) -> Option<Arc<GpuContext>> {
    static CTX: OnceLock<Result<Option<Arc<GpuContext>>, String>> = OnceLock::new();
    let got = CTX.get_or_init(|| GpuContext::new(false).map_err(|e| e.to_string()));
    let why = match got {
        Ok(Some(ctx)) => return Some(ctx.clone()),
        Ok(None) => "no wgpu adapter (install mesa-vulkan-drivers and libvulkan1)".to_string(),
        Err(e) => format!("the wgpu adapter failed: {e}"),
    };
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("{test}: {why}; CI=true requires an adapter");
    }
    eprintln!("{test}: skipped: {why}");
    None
}

fn rng(stream: u32) -> CounterRng {
    CounterRng::new(0xbe11ef, stream, Stream::InitialCondition, 0)
}

#[test]
fn raw_draws_are_the_cpus_bit_for_bit() {
    let Some(ctx) = context("raw_draws_are_the_cpus_bit_for_bit") else {
        return;
    };
    let mut r = rng(1);
    let mut counters: Vec<[u32; 4]> = vec![[0; 4], [u32::MAX; 4], [1, 2, 3, 4]];
    // The evaluator's counters (trial, step, request, stream << 28 | sample << 9 | t << 1).
    for _ in 0..2000 {
        let stream = 1 + (r.next_u32() % 2);
        let sample = r.next_u32() % (1 << 19);
        let t = r.next_u32() % 256;
        counters.push([
            r.next_u32() % 1000,
            r.next_u32() % 300,
            r.next_u32() % 16,
            (stream << 28) | (sample << 9) | (t << 1),
        ]);
    }
    for _ in 0..2000 {
        counters.push([r.next_u32(), r.next_u32(), r.next_u32(), r.next_u32()]);
    }
    for key in [
        [0, 0],
        [5, 0],
        [0xdead_beef, 0x1234_5678],
        [u32::MAX, u32::MAX],
    ] {
        let (words, normals) = ctx.draws(key, &counters).unwrap();
        assert_eq!(words.len(), counters.len());
        let mut worst: f64 = 0.0;
        for ((c, w), g) in counters.iter().zip(&words).zip(&normals) {
            let want = philox4x32_10(*c, key);
            assert_eq!(*w, want, "counter {c:?} key {key:?}");
            let (a, b) = box_muller(u01(want[0]), u01(want[1]));
            let (cc, d) = box_muller(u01(want[2]), u01(want[3]));
            for (x, y) in [a, b, cc, d].iter().zip(g) {
                let e = (x - f64::from(*y)).abs();
                worst = worst.max(e);
                assert!(e < 2e-4, "normal {x} vs {y} at {c:?}");
            }
        }
        eprintln!("key {key:?}: worst normal error {worst:.2e}");
    }
}

fn evaluator(kind: ScenarioKind, params: RiskParams) -> CpuEvaluator {
    CpuEvaluator::for_scenario(
        &Scenario::builtin(kind),
        params,
        ModeLibrary::builtin(),
        0.95,
    )
}

/// A random snapshot near the conflict (merge: the ego on the ramp beside the human;
/// intersection: both a second or two from the zone), with a random belief and filters that
/// have seen a few observations.
fn random_snapshot(kind: ScenarioKind, r: &mut CounterRng, lib: &ModeLibrary) -> Snapshot {
    let (ego, hs, hv) = match Scenario::builtin(kind).interaction() {
        Interaction::Merge { .. } => (
            PathState {
                s: r.uniform_in(-40.0, 20.0),
                s_dot: r.uniform_in(4.0, 14.0),
                d: r.uniform_in(-0.2, 3.6),
                d_dot: r.uniform_in(-0.5, 1.0),
            },
            r.uniform_in(-40.0, 20.0),
            r.uniform_in(3.0, 14.0),
        ),
        Interaction::Crossing { .. } => (
            PathState {
                s: r.uniform_in(-25.0, 5.0),
                s_dot: r.uniform_in(0.5, 9.0),
                d: r.uniform_in(-0.2, 0.2),
                d_dot: r.uniform_in(-0.1, 0.1),
            },
            r.uniform_in(-25.0, 5.0),
            r.uniform_in(0.5, 9.0),
        ),
    };
    let ni = lib.shape().len();
    let raw_pi: Vec<f64> = (0..ni).map(|_| r.uniform_in(0.05, 1.0)).collect();
    let sp: f64 = raw_pi.iter().sum();
    let mut w = Vec::new();
    for k in lib.shape() {
        let raw: Vec<f64> = (0..k).map(|_| r.uniform_in(0.05, 1.0)).collect();
        let s: f64 = raw.iter().sum();
        w.extend(raw.iter().map(|x| x / s));
    }
    let mut filters = lib.filters_init(hv, hv, 0.01);
    for f in &mut filters {
        f.v += r.uniform_in(-0.3, 0.3);
        f.vt += r.uniform_in(-0.5, 0.5);
        f.p00 *= r.uniform_in(0.5, 1.0);
        f.p11 *= r.uniform_in(0.3, 1.0);
    }
    Snapshot {
        ego,
        human_s: hs,
        human_v: hv,
        human_v_ref: hv + r.uniform_in(-1.0, 1.0),
        pi: raw_pi.iter().map(|x| x / sp).collect(),
        w,
        filters,
    }
}

fn random_plan(n: usize, r: &mut CounterRng) -> Vec<PathControl> {
    let a0 = r.uniform_in(-3.0, 2.0);
    let a1 = r.uniform_in(-3.0, 2.0);
    let d0 = r.uniform_in(-1.0, 1.5);
    (0..n)
        .map(|t| {
            let f = t as f64 / n.max(1) as f64;
            PathControl {
                a_s: a0 + (a1 - a0) * f + r.uniform_in(-0.3, 0.3),
                a_d: if f < 0.4 { d0 } else { -0.5 * d0 },
            }
        })
        .collect()
}

struct Case {
    snapshot: Snapshot,
    mode: usize,
    controls: Vec<PathControl>,
    key: RequestKey,
    cvar: bool,
    entropy: Entropy,
}

fn requests(cases: &[Case]) -> Vec<Request<'_>> {
    cases
        .iter()
        .map(|c| Request {
            snapshot: &c.snapshot,
            mode: c.mode,
            controls: &c.controls,
            key: c.key,
            cvar: c.cvar,
            entropy: c.entropy,
        })
        .collect()
}

fn close(a: f64, b: f64, rtol: f64, atol: f64) -> bool {
    (a - b).abs() <= atol + rtol * b.abs().max(a.abs())
}

fn grad_error(a: &[PathControl], b: &[PathControl]) -> (f64, f64) {
    let d: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x.a_s - y.a_s).powi(2) + (x.a_d - y.a_d).powi(2))
        .sum::<f64>()
        .sqrt();
    let n: f64 = b
        .iter()
        .map(|y| y.a_s * y.a_s + y.a_d * y.a_d)
        .sum::<f64>()
        .sqrt();
    (d, n)
}

/// Compares every case on both backends; returns (requests compared, ambiguous tails).
fn compare(
    ctx: &Arc<GpuContext>,
    cpu: &CpuEvaluator,
    cases: &[Case],
    label: &str,
) -> (usize, usize) {
    let gpu = GpuEvaluator::new(ctx.clone(), cpu.clone()).unwrap();
    let reqs = requests(cases);
    let (mut want, mut got) = (Vec::new(), Vec::new());
    cpu.evaluate(&reqs, &mut want);
    gpu.evaluate(&reqs, &mut got);
    assert_eq!(got.len(), reqs.len());
    let m = cpu.params.tail_size();
    let mut ambiguous = 0;
    let mut worst = [0.0f64; 5];
    for (i, (r, (w, g))) in reqs.iter().zip(want.iter().zip(&got)).enumerate() {
        let at = || {
            format!(
                "{label} request {i} (mode {}, S {})",
                r.mode, cpu.params.samples
            )
        };
        if r.cvar {
            for (name, a, b) in [
                ("mean", g.mean, w.mean),
                ("var", g.var, w.var),
                ("cvar", g.cvar, w.cvar),
            ] {
                assert!(close(a, b, 2e-4, 1e-5), "{}: {name} {a} vs {b}", at());
                worst[0] = worst[0].max((a - b).abs() / (1e-5 + b.abs()));
            }
            let (d, n) = grad_error(&g.cvar_grad, &w.cvar_grad);
            if d > 1e-3 * n + 1e-5 {
                // Only a tail that f32 cannot tell apart may differ.
                let mut costs = sample_costs(cpu, r);
                costs.sort_by(|a, b| b.total_cmp(a));
                let tail_ambiguous = costs.len() > m && close(costs[m - 1], costs[m], 3e-5, 1e-7);
                assert!(
                    tail_ambiguous,
                    "{}: cvar gradient off by {d} (norm {n}); costs at the VaR {:?}",
                    at(),
                    &costs[m - 1..(m + 1).min(costs.len())]
                );
                ambiguous += 1;
            } else {
                worst[1] = worst[1].max(d / (n + 1e-5));
            }
        } else {
            assert!(g.cvar.is_nan() && g.cvar_grad.is_empty(), "{}", at());
        }
        if r.entropy.is_on() {
            let (a, b) = (g.expected_entropy, w.expected_entropy);
            assert!((a - b).abs() <= 1e-4, "{}: E[H] {a} vs {b}", at());
            worst[2] = worst[2].max((a - b).abs());
        }
        if r.entropy == Entropy::Value {
            assert!(
                g.entropy_grad.is_empty() && w.entropy_grad.is_empty(),
                "{}: the value alone comes without a gradient",
                at()
            );
        } else if r.entropy == Entropy::Gradient {
            let (d, n) = grad_error(&g.entropy_grad, &w.entropy_grad);
            assert!(
                d <= 1e-3 * n + 1e-6,
                "{}: E[H] gradient off by {d} (norm {n})",
                at()
            );
            worst[3] = worst[3].max(d / (n + 1e-6));
        } else {
            assert!(
                g.expected_entropy.is_nan() && g.entropy_grad.is_empty(),
                "{}",
                at()
            );
        }
    }
    eprintln!(
        "{label}: {} requests, worst relative mean/VaR/CVaR error {:.1e}, CVaR gradient {:.1e}, \
         E[H] {:.1e}, E[H] gradient {:.1e}, ambiguous tails {ambiguous}",
        reqs.len(),
        worst[0],
        worst[1],
        worst[2],
        worst[3]
    );
    (reqs.len(), ambiguous)
}

fn random_cases(
    kind: ScenarioKind,
    n: usize,
    horizon: usize,
    stream: u32,
    entropy_every: usize,
) -> Vec<Case> {
    let lib = ModeLibrary::builtin();
    let mut r = rng(stream);
    (0..n)
        .map(|i| Case {
            snapshot: random_snapshot(kind, &mut r, &lib),
            mode: (r.next_u32() % 9) as usize,
            controls: random_plan(horizon, &mut r),
            key: RequestKey {
                seed: u64::from(r.next_u32()) << 20 | u64::from(stream),
                trial: r.next_u32() % 500,
                step: r.next_u32() % 150,
                request: i as u32 % 10,
            },
            cvar: true,
            // Every `entropy_every`-th request asks for E[H], alternately with and without its
            // gradient.
            entropy: match entropy_every {
                0 => Entropy::Off,
                e if i % e != 0 => Entropy::Off,
                e if (i / e) % 2 == 0 => Entropy::Gradient,
                _ => Entropy::Value,
            },
        })
        .collect()
}

/// 240 random requests over both scenarios and several S and alpha (S = 1; alpha S integral:
/// 0.05 x 100, 0.07 x 100, 0.25 x 20; non-integral: 0.05 x 30, 0.1 x 1000).
#[test]
fn random_requests_agree_with_the_cpu() {
    let Some(ctx) = context("random_requests_agree_with_the_cpu") else {
        return;
    };
    let mut total = 0;
    let mut ambiguous = 0;
    let configs = [
        (1usize, 0.05),
        (20, 0.25),
        (30, 0.05),
        (100, 0.05),
        (100, 0.07),
        (1000, 0.1),
    ];
    for (ci, (samples, alpha)) in configs.into_iter().enumerate() {
        for (ki, kind) in [ScenarioKind::MERGE, ScenarioKind::INTERSECTION]
            .into_iter()
            .enumerate()
        {
            let params = RiskParams {
                samples,
                alpha,
                ..RiskParams::default()
            };
            let cpu = evaluator(kind, params);
            let cases = random_cases(kind, 20, 30, (10 * ci + ki) as u32, 4);
            let (n, a) = compare(
                &ctx,
                &cpu,
                &cases,
                &format!("{kind:?} S={samples} alpha={alpha}"),
            );
            total += n;
            ambiguous += a;
        }
    }
    assert!(total >= 200);
    assert!(
        ambiguous * 20 <= total,
        "{ambiguous} of {total} tails ambiguous"
    );
}

/// Ties in cost (a frozen human and no process noise: every sample costs the same, so the tail
/// is the lowest indices on both backends), zero-clearance starts (both cars at the same place),
/// S = 1, the largest S the issue names (16,384), feedback gains, the longest lookahead and a
/// belief with a zero and no filters.
#[test]
fn edge_cases_agree_with_the_cpu() {
    let Some(ctx) = context("edge_cases_agree_with_the_cpu") else {
        return;
    };
    let lib = ModeLibrary::builtin();
    let mut r = rng(77);
    // Ties.
    for kind in [ScenarioKind::MERGE, ScenarioKind::INTERSECTION] {
        let params = RiskParams {
            samples: 64,
            alpha: 0.1,
            process_noise: [0.0; 4],
            ..RiskParams::default()
        };
        let cpu = evaluator(kind, params);
        let mut cases = random_cases(kind, 6, 30, 500, 0);
        for c in &mut cases {
            // The posterior (or, without filters, the prior) targets far below zero: the human
            // stands still in every sample.
            c.snapshot.human_v = 0.0;
            c.snapshot.human_v_ref = -500.0;
            for f in &mut c.snapshot.filters {
                f.vt = -500.0;
            }
        }
        compare(&ctx, &cpu, &cases, &format!("{kind:?} ties"));
        let gpu = GpuEvaluator::new(ctx.clone(), cpu.clone()).unwrap();
        let mut got = Vec::new();
        gpu.evaluate(&requests(&cases), &mut got);
        // Every sample costs the same: mean, VaR and CVaR agree up to the f32 rounding of the
        // sums.
        for g in &got {
            assert!(close(g.cvar, g.var, 1e-6, 0.0), "{} vs {}", g.cvar, g.var);
            assert!(close(g.mean, g.var, 1e-6, 0.0), "{} vs {}", g.mean, g.var);
        }
    }
    // Zero clearance: the ego exactly level with the human, in the lane (merge) or both cars at
    // the conflict point (intersection).
    for kind in [ScenarioKind::MERGE, ScenarioKind::INTERSECTION] {
        let cpu = evaluator(kind, RiskParams::default());
        let mut cases = random_cases(kind, 8, 30, 600, 2);
        let sc = Scenario::builtin(kind);
        for c in &mut cases {
            match sc.interaction() {
                Interaction::Merge { .. } => {
                    c.snapshot.human_s = c.snapshot.ego.s;
                    c.snapshot.ego.d = 3.5;
                }
                Interaction::Crossing {
                    ego_zone,
                    human_zone,
                } => {
                    c.snapshot.ego.s = 0.5 * (ego_zone.0 + ego_zone.1);
                    c.snapshot.human_s = 0.5 * (human_zone.0 + human_zone.1);
                }
            }
        }
        compare(&ctx, &cpu, &cases, &format!("{kind:?} zero clearance"));
    }
    // S = 16,384 (several dispatch chunks of scratch on small adapters).
    let params = RiskParams {
        samples: 16_384,
        alpha: 0.05,
        ..RiskParams::default()
    };
    compare(
        &ctx,
        &evaluator(ScenarioKind::MERGE, params),
        &random_cases(ScenarioKind::MERGE, 3, 30, 700, 0),
        "Merge S=16384",
    );
    // Feedback gains (a stabilising law on both axes).
    let mut cpu = evaluator(ScenarioKind::MERGE, RiskParams::default());
    cpu.feedback = Some(
        (0..30)
            .map(|t| {
                let k = 1.0 + 0.02 * t as f64;
                [[-0.8 * k, -1.2, 0.0, 0.0], [0.0, 0.0, -1.5 * k, -2.0]]
            })
            .collect(),
    );
    compare(
        &ctx,
        &cpu,
        &random_cases(ScenarioKind::MERGE, 10, 30, 800, 3),
        "Merge feedback",
    );
    // The longest lookahead, a short horizon, an intent with zero probability, no filters.
    let params = RiskParams {
        horizon: 12,
        entropy_lookahead: 8,
        entropy_samples: 100,
        ..RiskParams::default()
    };
    let cpu = evaluator(ScenarioKind::INTERSECTION, params);
    let mut cases = random_cases(ScenarioKind::INTERSECTION, 6, 12, 900, 1);
    for (i, c) in cases.iter_mut().enumerate() {
        if i % 2 == 0 {
            c.snapshot.pi = vec![0.0, 0.6, 0.4];
        }
        if i % 3 == 0 {
            c.snapshot.filters.clear();
        }
    }
    compare(&ctx, &cpu, &cases, "Intersection L=8 N=12");
    // A lookahead over most of the horizon with the gradient in blocks of 3 steps (the planner's
    // default), in both scenarios.
    for kind in [ScenarioKind::MERGE, ScenarioKind::INTERSECTION] {
        let params = RiskParams {
            entropy_lookahead: 24,
            entropy_block: 3,
            ..RiskParams::default()
        };
        let cpu = evaluator(kind, params);
        let cases = random_cases(kind, 8, 30, 950, 1);
        compare(&ctx, &cpu, &cases, &format!("{kind:?} L=24 in blocks of 3"));
    }
    let _ = (&lib, &mut r);
}

fn bits(e: &Evaluation) -> Vec<u64> {
    let mut v = vec![
        e.mean.to_bits(),
        e.var.to_bits(),
        e.cvar.to_bits(),
        e.expected_entropy.to_bits(),
    ];
    for g in e.cvar_grad.iter().chain(&e.entropy_grad) {
        v.push(g.a_s.to_bits());
        v.push(g.a_d.to_bits());
    }
    v
}

/// A batch of many episodes' requests (different snapshots, trials and modes; cvar only,
/// entropy only and both) gives, bit for bit, the same result per request however it is split
/// into dispatches and submits, and as when each request is evaluated alone.
#[test]
fn results_do_not_depend_on_how_a_batch_is_split() {
    let Some(ctx) = context("results_do_not_depend_on_how_a_batch_is_split") else {
        return;
    };
    let cpu = evaluator(ScenarioKind::MERGE, RiskParams::default());
    let mut cases = random_cases(ScenarioKind::MERGE, 61, 30, 1000, 3);
    for (i, c) in cases.iter_mut().enumerate() {
        c.cvar = i % 5 != 1;
        if !c.cvar && c.entropy == Entropy::Off {
            c.entropy = Entropy::Gradient;
        }
    }
    let reqs = requests(&cases);
    let whole = GpuEvaluator::new(ctx.clone(), cpu.clone()).unwrap();
    let mut a = Vec::new();
    whole.evaluate(&reqs, &mut a);
    for (chunk, segment) in [(7, 1000), (1, 5), (13, 23), (64, 64)] {
        let split = GpuEvaluator::new(ctx.clone(), cpu.clone())
            .unwrap()
            .with_split_limits(chunk, segment);
        let mut b = Vec::new();
        split.evaluate(&reqs, &mut b);
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            assert_eq!(
                bits(x),
                bits(y),
                "request {i}, chunks of {chunk}, segments of {segment}"
            );
        }
    }
    for i in [0, 1, 17, 60] {
        let mut one = Vec::new();
        whole.evaluate(&reqs[i..=i], &mut one);
        assert_eq!(bits(&one[0]), bits(&a[i]), "request {i} alone");
    }
    // Reversed order.
    let rev: Vec<Request<'_>> = reqs.iter().rev().copied().collect();
    let mut b = Vec::new();
    whole.evaluate(&rev, &mut b);
    for (i, y) in b.iter().rev().enumerate() {
        assert_eq!(bits(&a[i]), bits(y), "request {i} reversed");
    }
}

/// 100,000 requests in one batch (more workgroups than one dispatch may have on most adapters):
/// every result matches the CPU's.
#[test]
fn a_hundred_thousand_requests_in_one_batch() {
    let Some(ctx) = context("a_hundred_thousand_requests_in_one_batch") else {
        return;
    };
    let params = RiskParams {
        samples: 1,
        horizon: 10,
        ..RiskParams::default()
    };
    let cpu = evaluator(ScenarioKind::INTERSECTION, params);
    let lib = ModeLibrary::builtin();
    let mut r = rng(4242);
    let snapshots: Vec<Snapshot> = (0..50)
        .map(|_| random_snapshot(ScenarioKind::INTERSECTION, &mut r, &lib))
        .collect();
    let plans: Vec<Vec<PathControl>> = (0..50).map(|_| random_plan(10, &mut r)).collect();
    let n = 100_000;
    let reqs: Vec<Request<'_>> = (0..n)
        .map(|i| Request {
            snapshot: &snapshots[i % 50],
            mode: i % 9,
            controls: &plans[(i / 50) % 50],
            key: RequestKey {
                seed: 3,
                trial: (i / 900) as u32,
                step: (i / 9 % 100) as u32,
                request: (i % 9) as u32,
            },
            cvar: true,
            entropy: Entropy::Off,
        })
        .collect();
    let gpu = GpuEvaluator::new(ctx.clone(), cpu.clone()).unwrap();
    let (mut want, mut got) = (Vec::new(), Vec::new());
    cpu.evaluate(&reqs, &mut want);
    gpu.evaluate(&reqs, &mut got);
    assert_eq!(got.len(), n);
    for (i, (w, g)) in want.iter().zip(&got).enumerate() {
        assert!(
            close(g.cvar, w.cvar, 2e-4, 1e-5),
            "request {i}: {} vs {}",
            g.cvar,
            w.cvar
        );
        let (d, nrm) = grad_error(&g.cvar_grad, &w.cvar_grad);
        assert!(
            d <= 1e-3 * nrm + 1e-5,
            "request {i}: gradient off by {d} (norm {nrm})"
        );
    }
}

/// `ours` on both backends from the same seeds (10 merge, 4 intersection): the same outcome,
/// the same fallbacks, and the ego's path within 5 cm of the CPU run's at every step (the
/// backends differ by f32 rounding; on lavapipe the paths agree to about a micrometre).
#[test]
fn ours_runs_the_same_episodes_on_both_backends() {
    use beliefsteer::backend::Backend;
    use beliefsteer::episode::{TraceRecorder, run_episode};
    use beliefsteer::planner::{PlannerConfig, PlannerKind};
    let Some(ctx) = context("ours_runs_the_same_episodes_on_both_backends") else {
        return;
    };
    let config = PlannerConfig::default();
    let run = |backend: &Backend, kind: ScenarioKind, trial: u32| {
        let sc = Scenario::builtin(kind);
        let mut p = PlannerKind::Ours.build_on(&config, backend);
        let mut rec = TraceRecorder::default();
        let s = run_episode(&sc, p.as_mut(), 0, trial, &mut [&mut rec]);
        (s.metrics.outcome, rec.trace)
    };
    let gpu = Backend::Wgpu(ctx);
    let mut worst: f64 = 0.0;
    let trials = (0..10)
        .map(|t| (ScenarioKind::MERGE, t))
        .chain((0..4).map(|t| (ScenarioKind::INTERSECTION, t)));
    for (kind, trial) in trials {
        let (oc, tc) = run(&Backend::Cpu, kind, trial);
        let (og, tg) = run(&gpu, kind, trial);
        assert_eq!(oc, og, "trial {trial}: outcome");
        assert_eq!(
            tc.rows.len(),
            tg.rows.len(),
            "trial {trial}: episode length"
        );
        for (a, b) in tc.rows.iter().zip(&tg.rows) {
            let d = (a.ego.x - b.ego.x).hypot(a.ego.y - b.ego.y);
            worst = worst.max(d);
            assert!(
                d < 0.05,
                "{kind:?} trial {trial} step {}: ego {d} m apart",
                a.step
            );
            for f in a.action.iter().zip(&b.action) {
                let (x, y) = f;
                assert_eq!(
                    x.fallback.is_some(),
                    y.fallback.is_some(),
                    "trial {trial} step {}: fallback {:?} vs {:?}",
                    a.step,
                    x.fallback,
                    y.fallback
                );
            }
        }
    }
    eprintln!("ours on cpu and wgpu, 14 trials: ego paths at most {worst:.2e} m apart");
}
