//! Rollouts, their cost, CVaR and its adjoint gradient (see the parent module's docs).

use super::{CpuEvaluator, Evaluation, Request, RequestKey, RiskStream};
use crate::autodiff::{Dual, Lanes, Real};
use crate::belief::modes::{Interaction, Mode};
use crate::rng::{box_muller, key_from_seed, philox4x32_10, u01};
use crate::vehicle::{PathControl, PathState};
use rayon::prelude::*;
use std::sync::{Arc, Mutex};

/// The cost's shape (defaults in [`Default`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostParams {
    /// g_safe (m): clearance at which a step costs 1. Default 2.0.
    pub safe_gap: f64,
    /// kappa (m): e-folding length of the cost. Default 1.0.
    pub scale: f64,
    /// eps (m): smoothing of |ds| and of the distance. Default 0.5.
    pub smoothing: f64,
    /// kappa_d (m): logistic scale of the overlap weights (the merge's lateral overlap with the
    /// main lane; at a crossing, each footprint's overlap with the conflict square). Default 0.15.
    pub lateral_scale: f64,
}

impl Default for CostParams {
    fn default() -> Self {
        Self {
            safe_gap: 2.0,
            scale: 1.0,
            smoothing: 0.5,
            lateral_scale: 0.15,
        }
    }
}

impl CostParams {
    pub(crate) fn validate(&self) -> Result<(), crate::config::FieldError> {
        for (k, v) in [
            ("cost.scale", self.scale),
            ("cost.smoothing", self.smoothing),
            ("cost.lateral_scale", self.lateral_scale),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(crate::config::FieldError::new(
                    k,
                    v,
                    "must be a finite number > 0",
                ));
            }
        }
        if !self.safe_gap.is_finite() {
            return Err(crate::config::FieldError::new(
                "cost.safe_gap",
                self.safe_gap,
                "must be finite",
            ));
        }
        Ok(())
    }

    /// One step's cost at the state after it.
    #[inline]
    pub fn step_cost<T: Real>(
        &self,
        g: &Interaction,
        length: f64,
        width: f64,
        ego: &[T; 4],
        sh: T,
    ) -> T {
        let eps2 = self.smoothing * self.smoothing;
        let (gap, weight) = match *g {
            Interaction::Merge { line_d, .. } => {
                let ds = ego[0] - sh;
                let gap = (ds * ds + eps2).sqrt() - length;
                let lane_center = 2.0 * line_d;
                let w = ((ego[2] - (lane_center - width)) / self.lateral_scale).sigmoid();
                (gap, w)
            }
            Interaction::Crossing {
                ego_zone,
                human_zone,
            } => {
                let de = ego[0] - 0.5 * (ego_zone.0 + ego_zone.1);
                let dh = sh - 0.5 * (human_zone.0 + human_zone.1);
                // Each footprint's overlap with the conflict square: a smooth indicator of the
                // car's centre inside its zone interval (centre +- half).
                let ks = self.lateral_scale;
                let inside =
                    |d: T, half: f64| ((d + half) / ks).sigmoid() * ((-d + half) / ks).sigmoid();
                let w = inside(de, 0.5 * (ego_zone.1 - ego_zone.0))
                    * inside(dh, 0.5 * (human_zone.1 - human_zone.0));
                (
                    (de * de + dh * dh + eps2).sqrt() - 0.5 * (length + width),
                    w,
                )
            }
        };
        weight * ((-gap + self.safe_gap) / self.scale).exp()
    }
}

/// What the planner knows at a step, as the evaluator needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// The ego's path-frame state.
    pub ego: PathState,
    /// The interacting human's position along its lane and speed (the ego's estimate).
    pub human_s: f64,
    pub human_v: f64,
    /// The speed the mode targets are relative to.
    pub human_v_ref: f64,
    /// The belief: pi (one per intent) and w (flattened, intent-major), for the entropy.
    pub pi: Vec<f64>,
    pub w: Vec<f64>,
    /// Every mode's likelihood filter (intent-major): the posterior over each mode's target
    /// speed and the entropy lookahead's belief updates. Empty (before the first observation, or
    /// for a caller without a belief) means every prediction uses the modes' priors.
    pub filters: Vec<crate::belief::modes::ModeFilter<f64>>,
}

impl Snapshot {
    /// The posterior over mode `m`'s target speed as (mean, standard deviation)
    /// ([`crate::belief::modes::ModeLibrary::target_posterior`]).
    pub fn target_posterior(
        &self,
        library: &crate::belief::modes::ModeLibrary,
        m: usize,
    ) -> (f64, f64) {
        let (mean, var) = library.target_posterior(&self.filters, self.human_v_ref, m);
        (mean, var.sqrt())
    }
}

/// The Philox counter of block `block` of (sample, t) in a request's `stream`.
#[inline]
fn counter(r: &RequestKey, stream: RiskStream, sample: usize, t: usize, block: u32) -> [u32; 4] {
    [
        r.trial,
        r.step,
        r.request,
        ((stream as u32) << 28) | ((sample as u32) << 9) | ((t as u32) << 1) | block,
    ]
}

/// Four standard normals for (sample, t, block) of a request's rollout stream.
#[inline]
#[doc(hidden)]
pub fn normals(
    key: [u32; 2],
    r: &RequestKey,
    stream: RiskStream,
    sample: usize,
    t: usize,
    block: u32,
) -> [f64; 4] {
    let x = philox4x32_10(counter(r, stream, sample, t, block), key);
    let (a, b) = box_muller(u01(x[0]), u01(x[1]));
    let (c, d) = box_muller(u01(x[2]), u01(x[3]));
    [a, b, c, d]
}

/// `box_muller(u1, u2).0` alone, by the same expressions (`sin_cos` is `(sin, cos)`, so the
/// cosine is the same number; the sine is not computed).
#[inline]
fn box_muller_first(u1: f64, u2: f64) -> f64 {
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The first three of [`normals`], bit for bit (the fourth is not computed).
#[inline]
#[doc(hidden)]
pub fn normals3(
    key: [u32; 2],
    r: &RequestKey,
    stream: RiskStream,
    sample: usize,
    t: usize,
    block: u32,
) -> [f64; 3] {
    let x = philox4x32_10(counter(r, stream, sample, t, block), key);
    let (a, b) = box_muller(u01(x[0]), u01(x[1]));
    [a, b, box_muller_first(u01(x[2]), u01(x[3]))]
}

/// The first two of [`normals`], bit for bit (the second pair is not computed).
#[inline]
#[doc(hidden)]
pub fn normals2(
    key: [u32; 2],
    r: &RequestKey,
    stream: RiskStream,
    sample: usize,
    t: usize,
    block: u32,
) -> [f64; 2] {
    let x = philox4x32_10(counter(r, stream, sample, t, block), key);
    let (a, b) = box_muller(u01(x[0]), u01(x[1]));
    [a, b]
}

/// The normals of one (sample, t) that a rollout uses, the first three of its Philox block: one
/// disturbance per ego axis and the human's response noise. (The fourth is the target speed's
/// at t = 0 and unused after.)
#[doc(hidden)]
pub type StepNormals = [f64; 3];

/// The noise of one sample at one step: one disturbance per ego axis and the human's response
/// noise.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StepNoise {
    pub w: [f64; 4],
    pub e: f64,
}

impl StepNoise {
    /// Scales one step's normals: one disturbance per axis, like an unmodelled acceleration (it
    /// moves the position and the velocity of that axis together, with the configured standard
    /// deviations), and the mode's response noise.
    #[inline]
    pub(crate) fn of(z: &StepNormals, pn: &[f64; 4], accel_sd: f64) -> Self {
        Self {
            w: [z[0] * pn[0], z[0] * pn[1], z[1] * pn[2], z[1] * pn[3]],
            e: z[2] * accel_sd,
        }
    }
}

/// One sample's draws of the rollout stream over `z.len()` steps (one Philox block per
/// (sample, t)): writes the normals each step uses into `z` and returns the target speed's
/// normal, the fourth normal at t = 0.
#[doc(hidden)]
pub fn draw_sample(key: [u32; 2], rk: &RequestKey, sample: usize, z: &mut [StepNormals]) -> f64 {
    let z0 = normals(key, rk, RiskStream::Rollout, sample, 0, 0);
    if let Some(first) = z.first_mut() {
        *first = [z0[0], z0[1], z0[2]];
    }
    for (t, zt) in z.iter_mut().enumerate().skip(1) {
        *zt = normals3(key, rk, RiskStream::Rollout, sample, t, 0);
    }
    z0[3]
}

/// Whether to split a request's samples over the current rayon pool's threads (on one thread,
/// splitting would only cost time). Results never depend on it: every sample is computed alone
/// and the reductions run in sample order.
#[inline]
pub(crate) fn parallel() -> bool {
    rayon::current_num_threads() > 1
}

/// Samples rolled out together, lane by lane: see [`group_costs`].
#[doc(hidden)]
pub const LANES: usize = 4;

/// The lanes of the group of samples starting at `k0` (the last group of a request padded with
/// repeats of its last sample, whose results are dropped), and how many are real.
#[inline]
#[doc(hidden)]
pub fn group_lanes(k0: usize, samples: usize) -> ([usize; LANES], usize) {
    (
        std::array::from_fn(|l| (k0 + l).min(samples - 1)),
        LANES.min(samples - k0),
    )
}

/// Every draw of a request's rollout stream for `samples` samples over `steps` steps. The
/// draws depend on the request's key only (never on the snapshot, the mode or the controls), so
/// one table serves every request with the same key and sizes: the planner evaluates each
/// mode's request once per SCP iteration within a step, with the same key.
#[doc(hidden)]
pub struct NoiseTable {
    key: RequestKey,
    samples: usize,
    steps: usize,
    /// Per sample, the target speed's normal.
    pub target: Vec<f64>,
    /// Per (sample, t), sample-major.
    pub z: Vec<StepNormals>,
}

impl NoiseTable {
    pub fn build(key: RequestKey, samples: usize, steps: usize) -> Self {
        let seed = key_from_seed(key.seed);
        let mut target = vec![0.0; samples];
        let mut z = vec![[0.0; 3]; samples * steps];
        let draw = |k: usize, target: &mut f64, z: &mut [StepNormals]| {
            *target = draw_sample(seed, &key, k, z);
        };
        if steps == 0 {
            for (k, tk) in target.iter_mut().enumerate() {
                draw(k, tk, &mut []);
            }
        } else if parallel() {
            target
                .par_iter_mut()
                .zip(z.par_chunks_mut(steps))
                .enumerate()
                .with_min_len(LANES)
                .for_each(|(k, (tk, zk))| draw(k, tk, zk));
        } else {
            for (k, (tk, zk)) in target.iter_mut().zip(z.chunks_mut(steps)).enumerate() {
                draw(k, tk, zk);
            }
        }
        Self {
            key,
            samples,
            steps,
            target,
            z,
        }
    }

    pub fn matches(&self, key: &RequestKey, samples: usize, steps: usize) -> bool {
        self.key == *key && self.samples == samples && self.steps == steps
    }

    /// What the table counts against the cache's budget: its normals, plus one.
    fn size(&self) -> usize {
        table_size(self.samples, self.steps)
    }

    #[inline]
    pub fn sample(&self, k: usize) -> (f64, &[StepNormals]) {
        (
            self.target[k],
            &self.z[k * self.steps..(k + 1) * self.steps],
        )
    }
}

/// The size of a table of `samples` over `steps` in the cache's budget: one per sample-step
/// (three normals) and per sample (its target speed's normal), plus one.
fn table_size(samples: usize, steps: usize) -> usize {
    samples
        .saturating_mul(steps.saturating_add(1))
        .saturating_add(1)
}

/// What the noise cache may hold in all (in [`table_size`]s: about 3 MiB), and the largest
/// table it takes (larger requests draw their samples as they go).
const NOISE_CACHE_BUDGET: usize = 1 << 17;
#[doc(hidden)]
pub const NOISE_CACHE_MAX_TABLE: usize = NOISE_CACHE_BUDGET / 4;

/// The most recently used noise tables, newest last. A table is a pure function of its key and
/// sizes, so sharing tables between evaluators, threads and batches cannot change a result.
static NOISE_CACHE: Mutex<Vec<Arc<NoiseTable>>> = Mutex::new(Vec::new());

/// The cached (or a newly built and cached) table of a request's draws, or `None` when the
/// request is too large to cache.
#[doc(hidden)]
pub fn noise_table(key: &RequestKey, samples: usize, steps: usize) -> Option<Arc<NoiseTable>> {
    if table_size(samples, steps) > NOISE_CACHE_MAX_TABLE {
        return None;
    }
    let lock = || NOISE_CACHE.lock().unwrap_or_else(|e| e.into_inner());
    {
        let mut cache = lock();
        if let Some(i) = cache.iter().position(|t| t.matches(key, samples, steps)) {
            let t = cache.remove(i);
            cache.push(t.clone());
            return Some(t);
        }
    }
    // Built outside the lock (a table another thread built meanwhile holds the same numbers).
    let table = Arc::new(NoiseTable::build(*key, samples, steps));
    let mut cache = lock();
    if !cache.iter().any(|t| t.matches(key, samples, steps)) {
        cache.push(table.clone());
        let mut total: usize = cache.iter().map(|t| t.size()).sum();
        while total > NOISE_CACHE_BUDGET {
            total -= cache.remove(0).size();
        }
    }
    Some(table)
}

/// Where a request's draws come from: its cached table, or (too large to cache) drawn as they
/// are needed.
#[doc(hidden)]
pub enum RolloutNoise {
    Table(Arc<NoiseTable>),
    Stream {
        key: [u32; 2],
        rk: RequestKey,
        steps: usize,
    },
}

impl RolloutNoise {
    fn of(r: &Request<'_>, samples: usize) -> Self {
        let steps = r.controls.len();
        match noise_table(&r.key, samples, steps) {
            Some(t) => Self::Table(t),
            None => Self::Stream {
                key: key_from_seed(r.key.seed),
                rk: r.key,
                steps,
            },
        }
    }

    /// `f` of the lanes' target-speed normals and per-step normals.
    pub fn with_group<R>(
        &self,
        ks: [usize; LANES],
        f: impl FnOnce(&[f64; LANES], &[&[StepNormals]; LANES]) -> R,
    ) -> R {
        match self {
            Self::Table(t) => f(&ks.map(|k| t.sample(k).0), &ks.map(|k| t.sample(k).1)),
            Self::Stream { key, rk, steps } => {
                let n = *steps;
                let mut buf = vec![[0.0; 3]; LANES * n];
                let mut tz = [0.0; LANES];
                for (l, &k) in ks.iter().enumerate() {
                    tz[l] = draw_sample(*key, rk, k, &mut buf[l * n..(l + 1) * n]);
                }
                f(&tz, &std::array::from_fn(|l| &buf[l * n..(l + 1) * n]))
            }
        }
    }

    /// `f` of sample k's target-speed normal and per-step normals.
    pub fn with_sample<R>(&self, k: usize, f: impl FnOnce(f64, &[StepNormals]) -> R) -> R {
        match self {
            Self::Table(t) => {
                let (tz, z) = t.sample(k);
                f(tz, z)
            }
            Self::Stream { key, rk, steps } => {
                let mut z = vec![[0.0; 3]; *steps];
                let tz = draw_sample(*key, rk, k, &mut z);
                f(tz, &z)
            }
        }
    }
}

/// The sample's target speed `v* = m + sd z` from its normal, with `(m, sd)` the belief's
/// posterior over the request mode's target speed ([`Snapshot::target_posterior`]).
#[inline]
fn target_speed(posterior: (f64, f64), z: f64) -> f64 {
    posterior.0 + posterior.1 * z
}

/// One step of the rollout from `(x, sh, vh)` (module docs). Returns the new state and whether
/// the human's speed was clipped at zero.
#[inline]
#[allow(clippy::too_many_arguments)]
pub(crate) fn step<T: Real>(
    ev: &CpuEvaluator,
    mode: &Mode,
    x: &[T; 4],
    sh: T,
    vh: T,
    u: &PathControl,
    w: &[f64; 4],
    e: f64,
    v_target: f64,
) -> ([T; 4], T, T, bool) {
    let phi = ev.library.features.pressure(&ev.interaction, x, sh, vh);
    advance(ev, mode, x, sh, vh, phi, u, w, e, v_target)
}

/// The step from `(x, sh, vh)` under the ego's pressure `phi` there (the rest of [`step`]).
#[inline]
#[allow(clippy::too_many_arguments)]
fn advance<T: Real>(
    ev: &CpuEvaluator,
    mode: &Mode,
    x: &[T; 4],
    sh: T,
    vh: T,
    phi: T,
    u: &PathControl,
    w: &[f64; 4],
    e: f64,
    v_target: f64,
) -> ([T; 4], T, T, bool) {
    let dt = ev.dt;
    let a = mode.accel(v_target, vh, phi) + e;
    let h = 0.5 * dt * dt;
    let xn = [
        x[0] + x[1] * dt + (u.a_s * h + w[0]),
        x[1] + (u.a_s * dt + w[1]),
        x[2] + x[3] * dt + (u.a_d * h + w[2]),
        x[3] + (u.a_d * dt + w[3]),
    ];
    let v1 = vh + a * dt;
    let clipped = v1.val() < 0.0;
    let v1 = if clipped { T::cst(0.0) } else { v1 };
    let s1 = sh + (vh + v1) * (0.5 * dt);
    (xn, s1, v1, clipped)
}

/// The ego's disturbance at step t: the sampled `w_t`, plus `B K_t e_t` with feedback (the
/// deviation `e_t = x_t - mu_t` from the noise-free mean `mu_t`, which the caller tracks).
#[inline]
fn disturbance(ev: &CpuEvaluator, t: usize, w: [f64; 4], x: &[f64; 4], mu: &[f64; 4]) -> [f64; 4] {
    match &ev.feedback {
        None => w,
        Some(gains) => {
            let k = &gains[t.min(gains.len() - 1)];
            let e = [x[0] - mu[0], x[1] - mu[1], x[2] - mu[2], x[3] - mu[3]];
            let us = k[0][0] * e[0] + k[0][1] * e[1] + k[0][2] * e[2] + k[0][3] * e[3];
            let ud = k[1][0] * e[0] + k[1][1] * e[1] + k[1][2] * e[2] + k[1][3] * e[3];
            let (dt, h) = (ev.dt, 0.5 * ev.dt * ev.dt);
            [w[0] + h * us, w[1] + dt * us, w[2] + h * ud, w[3] + dt * ud]
        }
    }
}

/// The noise-free mean one step on.
#[inline]
fn mean_step(dt: f64, mu: &[f64; 4], u: &PathControl) -> [f64; 4] {
    let h = 0.5 * dt * dt;
    [
        mu[0] + mu[1] * dt + u.a_s * h,
        mu[1] + u.a_s * dt,
        mu[2] + mu[3] * dt + u.a_d * h,
        mu[3] + u.a_d * dt,
    ]
}

/// The costs of `LANES` samples (forward pass only) with target speeds `v_target` and per-step
/// normals `z`. Each lane runs exactly the operations of a lone rollout ([`step`], then
/// [`CostParams::step_cost`]): the pressure and the cost through [`Lanes`], which computes them
/// lane by lane, and the rest of the step per lane; so each cost is bit for bit the lone
/// rollout's. The samples go together so that the processor overlaps their chains of
/// dependent steps.
fn group_costs(
    ev: &CpuEvaluator,
    r: &Request<'_>,
    mode: &Mode,
    v_target: &[f64; LANES],
    z: &[&[StepNormals]; LANES],
) -> [f64; LANES] {
    let s = r.snapshot;
    let pn = &ev.params.process_noise;
    let x0 = [s.ego.s, s.ego.s_dot, s.ego.d, s.ego.d_dot];
    let mut x = x0.map(Lanes::<LANES>::splat);
    // The noise-free mean is the same in every lane.
    let mut mu = x0;
    let mut sh = Lanes::<LANES>::splat(s.human_s);
    let mut vh = Lanes::<LANES>::splat(s.human_v);
    let mut j = [0.0; LANES];
    for (t, u) in r.controls.iter().enumerate() {
        let phi = ev.library.features.pressure(&ev.interaction, &x, sh, vh);
        let (mut xn, mut s1, mut v1) = (x, sh, vh);
        for l in 0..LANES {
            let xl = [x[0].0[l], x[1].0[l], x[2].0[l], x[3].0[l]];
            let nz = StepNoise::of(&z[l][t], pn, mode.accel_sd);
            let w = disturbance(ev, t, nz.w, &xl, &mu);
            let (xa, sa, va, _) = advance(
                ev,
                mode,
                &xl,
                sh.0[l],
                vh.0[l],
                phi.0[l],
                u,
                &w,
                nz.e,
                v_target[l],
            );
            for (xi, a) in xn.iter_mut().zip(xa) {
                xi.0[l] = a;
            }
            (s1.0[l], v1.0[l]) = (sa, va);
        }
        mu = mean_step(ev.dt, &mu, u);
        (x, sh, vh) = (xn, s1, v1);
        let c = ev.params.cost.step_cost(
            &ev.interaction,
            ev.footprint.length,
            ev.footprint.width,
            &x,
            sh,
        );
        for (jl, cl) in j.iter_mut().zip(c.0) {
            *jl += cl;
        }
    }
    j
}

/// Every sample's cost in sample order, `LANES` samples at a time (groups in parallel).
fn all_costs(
    ev: &CpuEvaluator,
    r: &Request<'_>,
    mode: &Mode,
    noise: &RolloutNoise,
    samples: usize,
) -> Vec<f64> {
    let mut costs = vec![0.0; samples];
    let posterior = r.snapshot.target_posterior(&ev.library, r.mode);
    let group = |(g, out): (usize, &mut [f64])| {
        let (ks, real) = group_lanes(g * LANES, samples);
        noise.with_group(ks, |tz, z| {
            let v_target = tz.map(|tz| target_speed(posterior, tz));
            out.copy_from_slice(&group_costs(ev, r, mode, &v_target, z)[..real]);
        });
    };
    if parallel() {
        costs.par_chunks_mut(LANES).enumerate().for_each(group);
    } else {
        costs.chunks_mut(LANES).enumerate().for_each(group);
    }
    costs
}

/// The states of one rollout (the initial one and after each step) and the clipping flags the
/// adjoint needs; reused across samples.
#[derive(Default)]
pub(crate) struct Trajectory {
    xs: Vec<([f64; 4], f64, f64)>,
    clipped: Vec<bool>,
}

/// `dJ/du_t` for one sample with target speed `v_target` and per-step normals `z`, by the
/// adjoint recursion.
#[allow(clippy::too_many_arguments)]
pub(crate) fn sample_gradient(
    ev: &CpuEvaluator,
    r: &Request<'_>,
    mode: &Mode,
    v_target: f64,
    z: &[StepNormals],
    traj: &mut Trajectory,
    grad: &mut [PathControl],
) {
    let s = r.snapshot;
    let n = r.controls.len();
    let dt = ev.dt;
    let pn = &ev.params.process_noise;
    // Forward, storing states.
    let Trajectory { xs, clipped } = traj;
    xs.clear();
    clipped.clear();
    let mut x = [s.ego.s, s.ego.s_dot, s.ego.d, s.ego.d_dot];
    let mut mu = x;
    let (mut sh, mut vh) = (s.human_s, s.human_v);
    xs.push((x, sh, vh));
    for (t, (u, zt)) in r.controls.iter().zip(z).enumerate() {
        let nz = StepNoise::of(zt, pn, mode.accel_sd);
        // With feedback the disturbance depends on the deviation from the mean, which does not
        // depend on the plan: the adjoint below is unchanged.
        let w = disturbance(ev, t, nz.w, &x, &mu);
        mu = mean_step(dt, &mu, u);
        let (xn, s1, v1, c) = step(ev, mode, &x, sh, vh, u, &w, nz.e, v_target);
        (x, sh, vh) = (xn, s1, v1);
        xs.push((x, sh, vh));
        clipped.push(c);
    }
    // Backward. lam = dJ/d(state after step t) over (s, s_dot, d, d_dot, s_h, v_h).
    let cost = &ev.params.cost;
    let mut lam = [0.0f64; 6];
    for t in (0..n).rev() {
        // The cost at the state after step t.
        let (xa, sha, _) = xs[t + 1];
        let dx: [Dual<6>; 4] = std::array::from_fn(|i| Dual::var(xa[i], i));
        let c = cost.step_cost(
            &ev.interaction,
            ev.footprint.length,
            ev.footprint.width,
            &dx,
            Dual::var(sha, 4),
        );
        for (l, d) in lam.iter_mut().zip(c.d) {
            *l += d;
        }
        // The controls enter through B.
        let h = 0.5 * dt * dt;
        grad[t] = PathControl {
            a_s: lam[0] * h + lam[1] * dt,
            a_d: lam[2] * h + lam[3] * dt,
        };
        // Back through the step from the state before it.
        let (xb, shb, vhb) = xs[t];
        let dxb: [Dual<6>; 4] = std::array::from_fn(|i| Dual::var(xb[i], i));
        let phi = ev.library.features.pressure(
            &ev.interaction,
            &dxb,
            Dual::var(shb, 4),
            Dual::var(vhb, 5),
        );
        // a = kv (v* - vh) + kp phi + e: da/dz = kp dphi/dz, plus -kv for vh.
        let mut da = phi.d.map(|p| p * mode.pressure_gain);
        da[5] -= mode.speed_gain;
        // s_h' = s_h + (v_h + v_h') dt / 2 and v_h' = v_h + a dt (unless clipped to zero).
        let lam_v1 = lam[5] + lam[4] * 0.5 * dt;
        let mut prev = [0.0f64; 6];
        // Ego: xi' = A xi + ...
        prev[0] = lam[0];
        prev[1] = lam[0] * dt + lam[1];
        prev[2] = lam[2];
        prev[3] = lam[2] * dt + lam[3];
        prev[4] = lam[4];
        prev[5] = lam[4] * 0.5 * dt;
        if !clipped[t] {
            prev[5] += lam_v1;
            for (p, d) in prev.iter_mut().zip(da) {
                *p += lam_v1 * dt * d;
            }
        }
        lam = prev;
    }
}

/// CVaR, VaR, mean and (when asked for) the CVaR gradient of a request.
pub(crate) fn evaluate_cvar(ev: &CpuEvaluator, r: &Request<'_>) -> Evaluation {
    let mode = ev
        .library
        .modes()
        .nth(r.mode)
        .expect("request mode index within the library");
    let s_count = ev.params.samples;
    let noise = RolloutNoise::of(r, s_count);
    let costs = all_costs(ev, r, mode, &noise, s_count);
    let Tail {
        worst,
        mean,
        cvar,
        var,
    } = Tail::of(&costs, ev.params.alpha);
    if r.cvar != super::Cvar::Gradient {
        return Evaluation::tail_values(mean, var, cvar);
    }
    let m = worst.len();
    let n = r.controls.len();
    let mut grad = vec![PathControl::default(); n];
    let mut g = vec![PathControl::default(); n];
    let mut traj = Trajectory::default();
    let posterior = r.snapshot.target_posterior(&ev.library, r.mode);
    for &k in &worst {
        noise.with_sample(k, |tz, z| {
            let v_target = target_speed(posterior, tz);
            sample_gradient(ev, r, mode, v_target, z, &mut traj, &mut g);
        });
        for (a, b) in grad.iter_mut().zip(&g) {
            a.a_s += b.a_s / m as f64;
            a.a_d += b.a_d / m as f64;
        }
    }
    Evaluation {
        mean,
        var,
        cvar,
        cvar_grad: grad,
        expected_entropy: f64::NAN,
        entropy_grad: Vec::new(),
    }
}

/// Every sample's cost of a request, in sample order (for tests and diagnostics).
pub fn sample_costs(ev: &CpuEvaluator, r: &Request<'_>) -> Vec<f64> {
    let mode = ev
        .library
        .modes()
        .nth(r.mode)
        .expect("request mode index within the library");
    let noise = RolloutNoise::of(r, ev.params.samples);
    all_costs(ev, r, mode, &noise, ev.params.samples)
}

/// The tail of a request's sample costs: the `m = max(1, ceil(alpha S))` largest, largest
/// first (ties to the lower index), and the mean, CVaR and VaR, summed in sample order.
pub(crate) struct Tail {
    pub worst: Vec<usize>,
    pub mean: f64,
    pub cvar: f64,
    pub var: f64,
}

impl Tail {
    pub(crate) fn of(costs: &[f64], alpha: f64) -> Self {
        let m = super::tail_size(alpha, costs.len());
        let worst = worst_indices(costs, m);
        Self {
            mean: costs.iter().sum::<f64>() / costs.len() as f64,
            cvar: worst.iter().map(|&k| costs[k]).sum::<f64>() / m as f64,
            var: costs[worst[m - 1]],
            worst,
        }
    }
}

/// Indices of the `m` largest costs, largest first, ties broken by the lower index.
pub fn worst_indices(costs: &[f64], m: usize) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..costs.len()).collect();
    let cmp = |a: &usize, b: &usize| costs[*b].total_cmp(&costs[*a]).then(a.cmp(b));
    if m < idx.len() {
        idx.select_nth_unstable_by(m - 1, cmp);
        idx.truncate(m);
    }
    idx.sort_by(cmp);
    idx
}
