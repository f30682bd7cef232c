//! Parity of an evaluator against the CPU reference: the checks that `tests/gpu.rs` runs on
//! every wgpu adapter in CI, kept in the library so that the command (`beliefsteer gpu-check`)
//! can run the very same checks on a machine without a Rust toolchain (the carried device
//! bundle, `experiments/device/`), and so that any further evaluator is held to the same
//! tolerances.
//!
//! **The checks** ([`Check`]): the raw Philox words bit for bit and their Box-Muller normals
//! ([`draws`]); random requests over both scenarios and several S and alpha; the edge cases (ties
//! in cost, zero-clearance starts, S = 16,384, feedback gains, the longest lookahead with a
//! zero-probability intent and no filters, an odd horizon with an odd number of groups of
//! samples, a lookahead over most of the horizon in gradient blocks) ([`random_suites`],
//! [`edge_suites`]); results that do not depend on how a batch is split into dispatches, nor
//! on the order of its requests ([`split_invariance`]); 100,000 requests in one batch
//! ([`large_batch`]); and `ours` run on both backends from the same seeds ([`same_episodes`]).
//!
//! **Tolerances** ([`Tolerances`]; the shaders compute in f32, the reference in f64; lavapipe's
//! measured errors are 10 to 100 times smaller, the margin is for GPUs with coarser
//! transcendental functions): normals within 2e-4 absolute (the f32 rounding of u1 near 1
//! moves a Box-Muller radius near 0 most); mean, VaR and CVaR within 2e-4 relative + 1e-5
//! absolute; the CVaR gradient within 1e-3 of its norm (+1e-5), unless the tail is ambiguous in
//! f32 (the reference's m-th and (m+1)-th largest costs within 3e-5 relative, so that the two
//! backends may pick different samples), which must be rare (at most 1 in 20 requests); `E[H]`
//! within 1e-4 absolute and its gradient within 1e-3 of its norm (+1e-6); `ours` on both
//! backends to the same outcomes, lengths and fallbacks, its paths within 5 cm up to the first
//! decision that rounding tipped the other way, which at most half the episodes may take
//! ([`same_episodes`]).
//!
//! Every check returns what it measured ([`Measured`]) or, at the first value out of tolerance,
//! an error that names the request and both values; none panics.

use crate::backend::Backend;
use crate::belief::modes::ModeLibrary;
use crate::episode::{TraceRecorder, run_episode};
use crate::gpu::{GpuContext, GpuEvaluator};
use crate::planner::{PlannerConfig, PlannerKind};
use crate::risk::rollout::sample_costs;
use crate::risk::{
    CpuEvaluator, Cvar, Entropy, Evaluation, Evaluator, Request, RequestKey, RiskParams, Snapshot,
};
use crate::rng::{CounterRng, Stream, box_muller, philox4x32_10, u01};
use crate::scenario::{Interaction, Scenario, ScenarioKind};
use crate::vehicle::{PathControl, PathState};
use std::sync::Arc;

/// The tolerances of every comparison (module docs).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Tolerances {
    /// Box-Muller normals, absolute.
    pub normal: f64,
    /// Mean, VaR and CVaR: relative and absolute.
    pub value_rel: f64,
    pub value_abs: f64,
    /// The CVaR gradient: relative to its norm, and absolute.
    pub cvar_grad_rel: f64,
    pub cvar_grad_abs: f64,
    /// Two costs closer than this (relative) make the tail ambiguous in f32.
    pub tail_tie_rel: f64,
    /// At most one ambiguous tail in this many requests.
    pub ambiguous_one_in: usize,
    /// `E[H]`, absolute.
    pub entropy: f64,
    /// The `E[H]` gradient: relative to its norm, and absolute.
    pub entropy_grad_rel: f64,
    pub entropy_grad_abs: f64,
    /// `ours` on both backends: the ego's paths at most this far apart at every step before
    /// the first decision taken differently (m).
    pub path: f64,
    /// A step whose applied controls differ by more than this (m/s^2, on either axis) is a
    /// decision taken differently: an SCP acceptance, a trust-region step or a CVaR tail that
    /// f32 rounding tipped the other way, after which the two episodes follow different
    /// (equally valid) plans and their paths are no longer compared.
    pub decision: f64,
    /// At most this share of episodes may take a decision differently (a systematic
    /// difference between the backends would do so in nearly every episode, and early).
    pub decision_share: f64,
}

/// The tolerances of the wgpu evaluator (module docs).
pub const F32_TOLERANCES: Tolerances = Tolerances {
    normal: 2e-4,
    value_rel: 2e-4,
    value_abs: 1e-5,
    cvar_grad_rel: 1e-3,
    cvar_grad_abs: 1e-5,
    tail_tie_rel: 3e-5,
    ambiguous_one_in: 20,
    entropy: 1e-4,
    entropy_grad_rel: 1e-3,
    entropy_grad_abs: 1e-6,
    path: 0.05,
    decision: 1e-3,
    decision_share: 0.5,
};

/// What a check measured: requests compared and the worst error of each kind (relative for the
/// values and the gradients, absolute for `E[H]`, the normals and the paths).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Measured {
    pub requests: usize,
    pub ambiguous_tails: usize,
    pub worst_value: f64,
    pub worst_cvar_grad: f64,
    pub worst_entropy: f64,
    pub worst_entropy_grad: f64,
    pub worst_normal: f64,
    /// The ego paths' largest distance before any decision taken differently (m).
    pub worst_path: f64,
    /// Episodes compared, and of them those in which the two backends took a decision
    /// differently ([`same_episodes`]).
    pub episodes: usize,
    pub decision_flips: usize,
}

impl Measured {
    fn absorb(&mut self, o: &Measured) {
        self.requests += o.requests;
        self.ambiguous_tails += o.ambiguous_tails;
        self.worst_value = self.worst_value.max(o.worst_value);
        self.worst_cvar_grad = self.worst_cvar_grad.max(o.worst_cvar_grad);
        self.worst_entropy = self.worst_entropy.max(o.worst_entropy);
        self.worst_entropy_grad = self.worst_entropy_grad.max(o.worst_entropy_grad);
        self.worst_normal = self.worst_normal.max(o.worst_normal);
        self.worst_path = self.worst_path.max(o.worst_path);
        self.episodes += o.episodes;
        self.decision_flips += o.decision_flips;
    }

    /// One line for the log.
    pub fn summary(&self) -> String {
        format!(
            "{} requests, worst relative mean/VaR/CVaR error {:.1e}, CVaR gradient {:.1e}, E[H] {:.1e}, \
             E[H] gradient {:.1e}, normals {:.1e}, paths {:.1e} m, ambiguous tails {}{}",
            self.requests,
            self.worst_value,
            self.worst_cvar_grad,
            self.worst_entropy,
            self.worst_entropy_grad,
            self.worst_normal,
            self.worst_path,
            self.ambiguous_tails,
            if self.episodes > 0 {
                format!(
                    ", {} of {} episodes with a decision taken differently",
                    self.decision_flips, self.episodes
                )
            } else {
                String::new()
            }
        )
    }
}

/// Builds the evaluator under test for a reference (its model: scenario, parameters, library).
pub type MakeCandidate<'a> = dyn Fn(&CpuEvaluator) -> Result<Box<dyn Evaluator>, String> + 'a;

/// One request of a parity suite, owning what its [`Request`] borrows.
#[derive(Debug, Clone)]
pub struct Case {
    pub snapshot: Snapshot,
    pub mode: usize,
    pub controls: Vec<PathControl>,
    pub key: RequestKey,
    pub cvar: Cvar,
    pub entropy: Entropy,
}

/// The requests of `cases`, in order.
pub fn requests(cases: &[Case]) -> Vec<Request<'_>> {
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

/// The parity checks' own random stream.
pub fn rng(stream: u32) -> CounterRng {
    CounterRng::new(0xbe11ef, stream, Stream::InitialCondition, 0)
}

/// The reference evaluator of a built-in scenario with the shipped library.
pub fn reference(kind: ScenarioKind, params: RiskParams) -> CpuEvaluator {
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
pub fn random_snapshot(kind: ScenarioKind, r: &mut CounterRng, lib: &ModeLibrary) -> Snapshot {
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

/// A random plan of `n` controls: a ramp in acceleration with jitter, and a lateral push then
/// half a pull back.
pub fn random_plan(n: usize, r: &mut CounterRng) -> Vec<PathControl> {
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

/// `n` random requests of scenario `kind` (horizon `horizon`) from stream `stream`; every
/// `entropy_every`-th request also asks for `E[H]` (alternately with and without its gradient; 0:
/// none does).
pub fn random_cases(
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
            cvar: Cvar::Gradient,
            entropy: match entropy_every {
                0 => Entropy::Off,
                e if i % e != 0 => Entropy::Off,
                e if (i / e) % 2 == 0 => Entropy::Gradient,
                _ => Entropy::Value,
            },
        })
        .collect()
}

/// `error <= bound`, false for a NaN error (so that a NaN anywhere fails a check).
fn within(error: f64, bound: f64) -> bool {
    error <= bound
}

fn close(a: f64, b: f64, rtol: f64, atol: f64) -> bool {
    (a - b).abs() <= atol + rtol * b.abs().max(a.abs())
}

/// The distance between two gradients and the second's norm.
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

/// Compares `candidate`'s evaluations of `cases` with `reference`'s (module docs); returns what
/// it measured and the candidate's evaluations (for further checks without evaluating again).
/// The ambiguous tails are counted, not judged: the caller holds their share over a whole suite.
///
/// # Errors
/// The first value out of tolerance, with `label`, the request and both values.
pub fn compare(
    reference: &CpuEvaluator,
    candidate: &dyn Evaluator,
    cases: &[Case],
    label: &str,
    tol: &Tolerances,
) -> Result<(Measured, Vec<Evaluation>), String> {
    let reqs = requests(cases);
    let (mut want, mut got) = (Vec::new(), Vec::new());
    reference.evaluate(&reqs, &mut want);
    candidate.evaluate(&reqs, &mut got);
    if got.len() != reqs.len() {
        return Err(format!(
            "{label}: {} evaluations for {} requests",
            got.len(),
            reqs.len()
        ));
    }
    let m = reference.params.tail_size();
    let mut out = Measured {
        requests: reqs.len(),
        ..Measured::default()
    };
    for (i, (r, (w, g))) in reqs.iter().zip(want.iter().zip(&got)).enumerate() {
        let at = format!(
            "{label} request {i} (mode {}, S {})",
            r.mode, reference.params.samples
        );
        if r.cvar.is_on() {
            for (name, a, b) in [
                ("mean", g.mean, w.mean),
                ("var", g.var, w.var),
                ("cvar", g.cvar, w.cvar),
            ] {
                if !close(a, b, tol.value_rel, tol.value_abs) {
                    return Err(format!("{at}: {name} {a} vs the reference's {b}"));
                }
                out.worst_value = out
                    .worst_value
                    .max((a - b).abs() / (tol.value_abs + b.abs()));
            }
            if g.cvar_grad.len() != w.cvar_grad.len() {
                return Err(format!(
                    "{at}: a CVaR gradient of {} controls, the reference's has {}",
                    g.cvar_grad.len(),
                    w.cvar_grad.len()
                ));
            }
            let (d, n) = grad_error(&g.cvar_grad, &w.cvar_grad);
            if !within(d, tol.cvar_grad_rel * n + tol.cvar_grad_abs) {
                // Only a tail that f32 cannot tell apart may differ.
                let mut costs = sample_costs(reference, r);
                costs.sort_by(|a, b| b.total_cmp(a));
                let ambiguous =
                    costs.len() > m && close(costs[m - 1], costs[m], tol.tail_tie_rel, 1e-7);
                if !ambiguous {
                    return Err(format!(
                        "{at}: CVaR gradient off by {d:.3e} (norm {n:.3e}); costs at the VaR {:?}",
                        &costs[m - 1..(m + 1).min(costs.len())]
                    ));
                }
                out.ambiguous_tails += 1;
            } else {
                out.worst_cvar_grad = out.worst_cvar_grad.max(d / (n + tol.cvar_grad_abs));
            }
        } else if !(g.cvar.is_nan() && g.cvar_grad.is_empty()) {
            return Err(format!("{at}: a CVaR that was not asked for"));
        }
        match r.entropy {
            Entropy::Off => {
                if !(g.expected_entropy.is_nan() && g.entropy_grad.is_empty()) {
                    return Err(format!("{at}: an E[H] that was not asked for"));
                }
            }
            Entropy::Value | Entropy::Gradient => {
                let (a, b) = (g.expected_entropy, w.expected_entropy);
                if (a - b).abs() > tol.entropy || a.is_nan() != b.is_nan() {
                    return Err(format!("{at}: E[H] {a} vs the reference's {b}"));
                }
                out.worst_entropy = out.worst_entropy.max((a - b).abs());
                if r.entropy == Entropy::Value {
                    if !(g.entropy_grad.is_empty() && w.entropy_grad.is_empty()) {
                        return Err(format!("{at}: the value alone comes without a gradient"));
                    }
                } else {
                    let (d, n) = grad_error(&g.entropy_grad, &w.entropy_grad);
                    if !within(d, tol.entropy_grad_rel * n + tol.entropy_grad_abs)
                        || g.entropy_grad.len() != w.entropy_grad.len()
                    {
                        return Err(format!("{at}: E[H] gradient off by {d:.3e} (norm {n:.3e})"));
                    }
                    out.worst_entropy_grad =
                        out.worst_entropy_grad.max(d / (n + tol.entropy_grad_abs));
                }
            }
        }
    }
    Ok((out, got))
}

/// One suite of requests: a reference evaluator, its requests and what else holds of them.
#[derive(Debug, Clone)]
pub struct Suite {
    pub label: String,
    pub reference: CpuEvaluator,
    pub cases: Vec<Case>,
    /// Every sample costs the same (no noise, a frozen human): mean, VaR and CVaR must agree
    /// to 1e-6 relative on the candidate too.
    pub ties: bool,
}

/// The random suites: 240 requests over both scenarios and several S and alpha (S = 1; alpha S
/// integral: 0.05 x 100, 0.07 x 100, 0.25 x 20; non-integral: 0.05 x 30, 0.1 x 1000).
pub fn random_suites() -> Vec<Suite> {
    let configs = [
        (1usize, 0.05),
        (20, 0.25),
        (30, 0.05),
        (100, 0.05),
        (100, 0.07),
        (1000, 0.1),
    ];
    let mut out = Vec::new();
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
            out.push(Suite {
                label: format!("{kind:?} S={samples} alpha={alpha}"),
                reference: reference(kind, params),
                cases: random_cases(kind, 20, 30, (10 * ci + ki) as u32, 4),
                ties: false,
            });
        }
    }
    out
}

/// The edge cases: ties in cost (a frozen human and no process noise: every sample costs the
/// same, so the tail is the lowest indices on both backends), zero-clearance starts (both cars
/// at the same place), the largest S (16,384), feedback gains, the longest lookahead with a
/// short horizon, an intent of zero probability and no filters, an odd horizon with an odd
/// number of groups of eight samples, and a lookahead over most of the horizon with the gradient
/// in blocks of 3 steps (the planner's default).
pub fn edge_suites() -> Vec<Suite> {
    let mut out = Vec::new();
    for kind in [ScenarioKind::MERGE, ScenarioKind::INTERSECTION] {
        let params = RiskParams {
            samples: 64,
            alpha: 0.1,
            process_noise: [0.0; 4],
            ..RiskParams::default()
        };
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
        out.push(Suite {
            label: format!("{kind:?} ties"),
            reference: reference(kind, params),
            cases,
            ties: true,
        });
    }
    for kind in [ScenarioKind::MERGE, ScenarioKind::INTERSECTION] {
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
        out.push(Suite {
            label: format!("{kind:?} zero clearance"),
            reference: reference(kind, RiskParams::default()),
            cases,
            ties: false,
        });
    }
    let params = RiskParams {
        samples: 16_384,
        alpha: 0.05,
        ..RiskParams::default()
    };
    out.push(Suite {
        label: "Merge S=16384".into(),
        reference: reference(ScenarioKind::MERGE, params),
        cases: random_cases(ScenarioKind::MERGE, 3, 30, 700, 0),
        ties: false,
    });
    let mut feedback = reference(ScenarioKind::MERGE, RiskParams::default());
    feedback.feedback = Some(
        (0..30)
            .map(|t| {
                let k = 1.0 + 0.02 * t as f64;
                [[-0.8 * k, -1.2, 0.0, 0.0], [0.0, 0.0, -1.5 * k, -2.0]]
            })
            .collect(),
    );
    out.push(Suite {
        label: "Merge feedback".into(),
        reference: feedback,
        cases: random_cases(ScenarioKind::MERGE, 10, 30, 800, 3),
        ties: false,
    });
    let params = RiskParams {
        horizon: 12,
        entropy_lookahead: 8,
        entropy_samples: 100,
        ..RiskParams::default()
    };
    let mut cases = random_cases(ScenarioKind::INTERSECTION, 6, 12, 900, 1);
    for (i, c) in cases.iter_mut().enumerate() {
        if i % 2 == 0 {
            c.snapshot.pi = vec![0.0, 0.6, 0.4];
        }
        if i % 3 == 0 {
            c.snapshot.filters.clear();
        }
    }
    out.push(Suite {
        label: "Intersection L=8 N=12".into(),
        reference: reference(ScenarioKind::INTERSECTION, params),
        cases,
        ties: false,
    });
    // An odd horizon and an odd number of groups of samples (the fast evaluator draws two steps
    // and rolls out two groups at a time; here the last of each is alone).
    let params = RiskParams {
        horizon: 7,
        samples: 20,
        alpha: 0.1,
        ..RiskParams::default()
    };
    out.push(Suite {
        label: "Merge N=7 S=20".into(),
        reference: reference(ScenarioKind::MERGE, params),
        cases: random_cases(ScenarioKind::MERGE, 6, 7, 960, 2),
        ties: false,
    });
    for kind in [ScenarioKind::MERGE, ScenarioKind::INTERSECTION] {
        let params = RiskParams {
            entropy_lookahead: 24,
            entropy_block: 3,
            ..RiskParams::default()
        };
        out.push(Suite {
            label: format!("{kind:?} L=24 in blocks of 3"),
            reference: reference(kind, params),
            cases: random_cases(kind, 8, 30, 950, 1),
            ties: false,
        });
    }
    out
}

/// Runs `suites` on the candidate that `make` builds for each suite's reference; with
/// `hold_share`, the ambiguous tails are held to their share over all the suites together (the
/// random suites; the edge cases are chosen to be hard, and only counted).
///
/// # Errors
/// The first mismatch, or too many ambiguous tails, or a candidate that cannot be built.
pub fn run_suites(
    suites: &[Suite],
    make: &MakeCandidate<'_>,
    tol: &Tolerances,
    hold_share: bool,
) -> Result<Measured, String> {
    let mut all = Measured::default();
    for s in suites {
        let candidate = make(&s.reference)?;
        let (m, got) = compare(&s.reference, candidate.as_ref(), &s.cases, &s.label, tol)?;
        if s.ties {
            for (i, g) in got.iter().enumerate() {
                if !(close(g.cvar, g.var, 1e-6, 0.0) && close(g.mean, g.var, 1e-6, 0.0)) {
                    return Err(format!(
                        "{} request {i}: every sample costs the same, yet mean {}, VaR {}, CVaR {}",
                        s.label, g.mean, g.var, g.cvar
                    ));
                }
            }
        }
        all.absorb(&m);
    }
    if hold_share && all.ambiguous_tails * tol.ambiguous_one_in > all.requests {
        return Err(format!(
            "{} of {} CVaR tails ambiguous (at most 1 in {} allowed)",
            all.ambiguous_tails, all.requests, tol.ambiguous_one_in
        ));
    }
    Ok(all)
}

/// A wgpu evaluator on `ctx` for a reference (the `make` of [`run_suites`]).
pub fn wgpu_candidate(
    ctx: &Arc<GpuContext>,
) -> impl Fn(&CpuEvaluator) -> Result<Box<dyn Evaluator>, String> + '_ {
    move |r: &CpuEvaluator| {
        GpuEvaluator::new(ctx.clone(), r.clone())
            .map(|g| Box::new(g) as Box<dyn Evaluator>)
            .map_err(|e| e.to_string())
    }
}

/// The shaders' Philox words bit for bit and their Box-Muller normals within tolerance, over
/// 4,003 counters (the evaluator's own layout, then random words) under four keys.
///
/// # Errors
/// The first word that differs or normal out of tolerance, or the adapter's error.
pub fn draws(ctx: &GpuContext, tol: &Tolerances) -> Result<Measured, String> {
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
    let mut out = Measured::default();
    for key in [
        [0, 0],
        [5, 0],
        [0xdead_beef, 0x1234_5678],
        [u32::MAX, u32::MAX],
    ] {
        let (words, normals) = ctx.draws(key, &counters).map_err(|e| e.to_string())?;
        if words.len() != counters.len() || normals.len() != counters.len() {
            return Err(format!(
                "{} words and {} normals for {} counters",
                words.len(),
                normals.len(),
                counters.len()
            ));
        }
        for ((c, w), g) in counters.iter().zip(&words).zip(&normals) {
            let want = philox4x32_10(*c, key);
            if *w != want {
                return Err(format!(
                    "counter {c:?} key {key:?}: words {w:?}, the reference's {want:?}"
                ));
            }
            let (a, b) = box_muller(u01(want[0]), u01(want[1]));
            let (cc, d) = box_muller(u01(want[2]), u01(want[3]));
            for (x, y) in [a, b, cc, d].iter().zip(g) {
                let e = (x - f64::from(*y)).abs();
                if !within(e, tol.normal) {
                    return Err(format!("counter {c:?} key {key:?}: normal {y} vs {x}"));
                }
                out.worst_normal = out.worst_normal.max(e);
            }
        }
        out.requests += counters.len();
    }
    Ok(out)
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

/// A batch of many episodes' requests (different snapshots, trials and modes; CVaR only, `E[H]`
/// only and both; some of CVaR's values alone, which must come back without a gradient) gives,
/// bit for bit, the same result per request however it is split into dispatches and submits,
/// alone, and in reverse order.
///
/// # Errors
/// The first request whose result depends on the split.
pub fn split_invariance(ctx: &Arc<GpuContext>) -> Result<Measured, String> {
    let cpu = reference(ScenarioKind::MERGE, RiskParams::default());
    let mut cases = random_cases(ScenarioKind::MERGE, 61, 30, 1000, 3);
    for (i, c) in cases.iter_mut().enumerate() {
        c.cvar = match i % 5 {
            1 => Cvar::Off,
            3 => Cvar::Value,
            _ => Cvar::Gradient,
        };
        if !c.cvar.is_on() && c.entropy == Entropy::Off {
            c.entropy = Entropy::Gradient;
        }
    }
    let reqs = requests(&cases);
    let gpu = |limits: Option<(usize, usize)>| -> Result<GpuEvaluator, String> {
        let g = GpuEvaluator::new(ctx.clone(), cpu.clone()).map_err(|e| e.to_string())?;
        Ok(match limits {
            Some((chunk, segment)) => g.with_split_limits(chunk, segment),
            None => g,
        })
    };
    let whole = gpu(None)?;
    let mut a = Vec::new();
    whole.evaluate(&reqs, &mut a);
    // A request of CVaR's values alone gets them without a gradient.
    for (i, (c, e)) in cases.iter().zip(&a).enumerate() {
        if c.cvar == Cvar::Value && !(e.cvar.is_finite() && e.cvar_grad.is_empty()) {
            return Err(format!(
                "request {i}: CVaR's values alone came back as {} with {} gradient entries",
                e.cvar,
                e.cvar_grad.len()
            ));
        }
    }
    for (chunk, segment) in [(7, 1000), (1, 5), (13, 23), (64, 64)] {
        let mut b = Vec::new();
        gpu(Some((chunk, segment)))?.evaluate(&reqs, &mut b);
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            if bits(x) != bits(y) {
                return Err(format!(
                    "request {i}: differs in chunks of {chunk}, segments of {segment}"
                ));
            }
        }
    }
    for i in [0, 1, 17, 60] {
        let mut one = Vec::new();
        whole.evaluate(&reqs[i..=i], &mut one);
        if bits(&one[0]) != bits(&a[i]) {
            return Err(format!("request {i}: differs when evaluated alone"));
        }
    }
    let rev: Vec<Request<'_>> = reqs.iter().rev().copied().collect();
    let mut b = Vec::new();
    whole.evaluate(&rev, &mut b);
    for (i, y) in b.iter().rev().enumerate() {
        if bits(&a[i]) != bits(y) {
            return Err(format!("request {i}: differs in reversed order"));
        }
    }
    Ok(Measured {
        requests: reqs.len(),
        ..Measured::default()
    })
}

/// 100,000 requests in one batch (more workgroups than one dispatch may have on most adapters):
/// every CVaR and its gradient within tolerance of the reference's.
///
/// # Errors
/// The first request out of tolerance.
pub fn large_batch(candidate: &MakeCandidate<'_>, tol: &Tolerances) -> Result<Measured, String> {
    let params = RiskParams {
        samples: 1,
        horizon: 10,
        ..RiskParams::default()
    };
    let cpu = reference(ScenarioKind::INTERSECTION, params);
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
            cvar: Cvar::Gradient,
            entropy: Entropy::Off,
        })
        .collect();
    let ev = candidate(&cpu)?;
    let (mut want, mut got) = (Vec::new(), Vec::new());
    cpu.evaluate(&reqs, &mut want);
    ev.evaluate(&reqs, &mut got);
    if got.len() != n {
        return Err(format!("{} evaluations for {n} requests", got.len()));
    }
    let mut out = Measured {
        requests: n,
        ..Measured::default()
    };
    for (i, (w, g)) in want.iter().zip(&got).enumerate() {
        if !close(g.cvar, w.cvar, tol.value_rel, tol.value_abs) {
            return Err(format!("request {i}: CVaR {} vs {}", g.cvar, w.cvar));
        }
        out.worst_value = out
            .worst_value
            .max((g.cvar - w.cvar).abs() / (tol.value_abs + w.cvar.abs()));
        let (d, nrm) = grad_error(&g.cvar_grad, &w.cvar_grad);
        if !within(d, tol.cvar_grad_rel * nrm + tol.cvar_grad_abs) {
            return Err(format!(
                "request {i}: gradient off by {d:.3e} (norm {nrm:.3e})"
            ));
        }
        out.worst_cvar_grad = out.worst_cvar_grad.max(d / (nrm + tol.cvar_grad_abs));
    }
    Ok(out)
}

/// `ours` on `backend` and on the CPU reference from the same seeds (seed 0; `merge` merge
/// trials and `intersection` intersection trials): the same outcome and the same episode
/// length in every episode; the same fallbacks and the ego's paths within `tol.path` at every
/// step up to the first decision taken differently (`tol.decision`), which at most
/// `tol.decision_share` of the episodes may take. (The planner's discrete choices, the SCP's acceptance of a step
/// by its merit and the CVaR tail's samples, turn on differences of the order of f32 rounding
/// now and then; the two episodes then follow different plans, each valid, and their paths
/// part by centimetres to decimetres.)
///
/// # Errors
/// The first trial and step that differ, or too many episodes with a decision taken
/// differently.
pub fn same_episodes(
    backend: &Backend,
    merge: u32,
    intersection: u32,
    tol: &Tolerances,
) -> Result<Measured, String> {
    let config = PlannerConfig::default();
    let run = |backend: &Backend, kind: ScenarioKind, trial: u32| {
        let sc = Scenario::builtin(kind);
        let mut p = PlannerKind::Ours.build_on(&config, backend);
        let mut rec = TraceRecorder::default();
        let s = run_episode(&sc, p.as_mut(), 0, trial, &mut [&mut rec]);
        (s.metrics.outcome, rec.trace)
    };
    let mut out = Measured::default();
    let trials = (0..merge)
        .map(|t| (ScenarioKind::MERGE, t))
        .chain((0..intersection).map(|t| (ScenarioKind::INTERSECTION, t)));
    for (kind, trial) in trials {
        let (oc, tc) = run(&Backend::Reference, kind, trial);
        let (og, tg) = run(backend, kind, trial);
        if oc != og {
            return Err(format!(
                "{kind} trial {trial}: outcome {og:?}, the reference's {oc:?}"
            ));
        }
        if tc.rows.len() != tg.rows.len() {
            return Err(format!(
                "{kind} trial {trial}: {} steps, the reference's {}",
                tg.rows.len(),
                tc.rows.len()
            ));
        }
        let mut parted = false;
        for (a, b) in tc.rows.iter().zip(&tg.rows) {
            let d = (a.ego.x - b.ego.x).hypot(a.ego.y - b.ego.y);
            if !parted {
                out.worst_path = out.worst_path.max(d);
                if !within(d, tol.path) {
                    return Err(format!(
                        "{kind} trial {trial} step {}: the egos {d} m apart, every decision the same",
                        a.step
                    ));
                }
            }
            for (x, y) in a.action.iter().zip(&b.action) {
                if !parted && x.fallback.is_some() != y.fallback.is_some() {
                    return Err(format!(
                        "{kind} trial {trial} step {}: fallback {:?}, the reference's {:?}",
                        a.step, y.fallback, x.fallback
                    ));
                }
                let du = (x.control.a_s - y.control.a_s)
                    .abs()
                    .max((x.control.a_d - y.control.a_d).abs());
                if !parted && du > tol.decision {
                    parted = true;
                    out.decision_flips += 1;
                }
            }
        }
        out.requests += tc.rows.len();
        out.episodes += 1;
    }
    if out.decision_flips as f64 > tol.decision_share * out.episodes as f64 {
        return Err(format!(
            "{} of {} episodes took a decision differently (at most {:.0}% allowed)",
            out.decision_flips,
            out.episodes,
            100.0 * tol.decision_share
        ));
    }
    Ok(out)
}

/// One named check and what it found.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Check {
    pub name: String,
    pub passed: bool,
    pub measured: Option<Measured>,
    pub error: Option<String>,
    pub seconds: f64,
}

impl Check {
    /// Runs `f` and records its result and time.
    pub fn run(name: &str, f: impl FnOnce() -> Result<Measured, String>) -> Self {
        let t0 = std::time::Instant::now();
        let r = f();
        let seconds = t0.elapsed().as_secs_f64();
        match r {
            Ok(m) => Self {
                name: name.into(),
                passed: true,
                measured: Some(m),
                error: None,
                seconds,
            },
            Err(e) => Self {
                name: name.into(),
                passed: false,
                measured: None,
                error: Some(e),
                seconds,
            },
        }
    }
}

/// Every check of the module on one adapter, in order (`episodes`: run `ours` on both
/// backends over 10 merge and 4 intersection trials too), each handed to `done` as it ends (so
/// that a caller under a time limit reports what finished).
pub fn all_checks(
    ctx: &Arc<GpuContext>,
    episodes: bool,
    done: &mut dyn FnMut(&Check),
) -> Vec<Check> {
    let tol = F32_TOLERANCES;
    let make = wgpu_candidate(ctx);
    let mut out = Vec::new();
    let mut record = |c: Check| {
        done(&c);
        out.push(c);
    };
    record(Check::run("draws", || draws(ctx, &tol)));
    record(Check::run("random requests", || {
        run_suites(&random_suites(), &make, &tol, true)
    }));
    record(Check::run("edge cases", || {
        run_suites(&edge_suites(), &make, &tol, false)
    }));
    record(Check::run("batch splits", || split_invariance(ctx)));
    record(Check::run("100,000 requests", || large_batch(&make, &tol)));
    if episodes {
        record(Check::run("ours on both backends", || {
            same_episodes(&Backend::Wgpu(ctx.clone()), 10, 4, &tol)
        }));
    }
    out
}
