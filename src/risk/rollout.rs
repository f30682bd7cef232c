//! Rollouts, their cost, CVaR and its adjoint gradient (see the parent module's docs).

use super::{CpuEvaluator, Evaluation, Request, RiskStream};
use crate::autodiff::{Dual, Real};
use crate::human::modes::{Interaction, Mode};
use crate::rng::{box_muller, key_from_seed, philox4x32_10, u01};
use crate::sim::vehicle::{PathControl, PathState};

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
    /// kappa_d (m): logistic scale of the merge's lateral overlap weight. Default 0.15.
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
    pub(crate) fn validate(&self) -> Result<(), String> {
        for (k, v) in [
            ("cost.scale", self.scale),
            ("cost.smoothing", self.smoothing),
            ("cost.lateral_scale", self.lateral_scale),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("field `{k}` = {v}: must be a finite number > 0"));
            }
        }
        if !self.safe_gap.is_finite() {
            return Err(format!(
                "field `cost.safe_gap` = {}: must be finite",
                self.safe_gap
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
            Interaction::Merge { line_d } => {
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
                (
                    (de * de + dh * dh + eps2).sqrt() - 0.5 * (length + width),
                    T::cst(1.0),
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
    /// Every mode's likelihood filter (intent-major), for the entropy lookahead.
    pub filters: Vec<crate::human::modes::ModeFilter<f64>>,
}

/// Four standard normals for (sample, t, block) of a request's rollout stream.
#[inline]
pub(crate) fn normals(
    key: [u32; 2],
    r: &super::RequestKey,
    stream: RiskStream,
    sample: usize,
    t: usize,
    block: u32,
) -> [f64; 4] {
    let ctr = [
        r.trial,
        r.step,
        r.request,
        ((stream as u32) << 28) | ((sample as u32) << 9) | ((t as u32) << 1) | block,
    ];
    let x = philox4x32_10(ctr, key);
    let (a, b) = box_muller(u01(x[0]), u01(x[1]));
    let (c, d) = box_muller(u01(x[2]), u01(x[3]));
    [a, b, c, d]
}

/// The noise of one sample at one step: one disturbance per ego axis, the human's response
/// noise, and (at t = 0, in the fourth normal) the draw of its target speed: one Philox block
/// per (sample, t).
#[derive(Debug, Clone, Copy)]
pub(crate) struct StepNoise {
    pub w: [f64; 4],
    pub e: f64,
}

/// The sample's target speed `v* = v_ref + mu + sqrt(Sigma) z` and its step noises are drawn on
/// demand (no storage): `noise(t)`.
pub(crate) struct SampleNoise {
    key: [u32; 2],
    rk: super::RequestKey,
    sample: usize,
    pn: [f64; 4],
    accel_sd: f64,
    pub v_target: f64,
}

impl SampleNoise {
    pub(crate) fn draw(ev: &CpuEvaluator, r: &Request<'_>, mode: &Mode, sample: usize) -> Self {
        let key = key_from_seed(r.key.seed);
        let z = normals(key, &r.key, RiskStream::Rollout, sample, 0, 0);
        Self {
            key,
            rk: r.key,
            sample,
            pn: ev.params.process_noise,
            accel_sd: mode.accel_sd,
            v_target: r.snapshot.human_v_ref + mode.target_mean() + mode.target_var().sqrt() * z[3],
        }
    }

    #[inline]
    pub(crate) fn at(&self, t: usize) -> StepNoise {
        let z = normals(self.key, &self.rk, RiskStream::Rollout, self.sample, t, 0);
        // One disturbance per axis, like an unmodelled acceleration: it moves the position and
        // the velocity of that axis together, with the configured standard deviations.
        StepNoise {
            w: [
                z[0] * self.pn[0],
                z[0] * self.pn[1],
                z[1] * self.pn[2],
                z[1] * self.pn[3],
            ],
            e: z[2] * self.accel_sd,
        }
    }
}

/// One step of the rollout from `(x, sh, vh)` (module docs). Returns the new state and whether
/// the human's speed was clipped at zero.
#[inline]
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
    let dt = ev.dt;
    let phi = ev.library.features.pressure(&ev.interaction, x, sh, vh);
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

/// The cost of one sample (forward pass only).
pub(crate) fn sample_cost(
    ev: &CpuEvaluator,
    r: &Request<'_>,
    mode: &Mode,
    noise: &SampleNoise,
) -> f64 {
    let s = r.snapshot;
    let mut x = [s.ego.s, s.ego.s_dot, s.ego.d, s.ego.d_dot];
    let mut mu = x;
    let (mut sh, mut vh) = (s.human_s, s.human_v);
    let mut j = 0.0;
    for (t, u) in r.controls.iter().enumerate() {
        let nz = noise.at(t);
        let w = disturbance(ev, t, nz.w, &x, &mu);
        mu = mean_step(ev.dt, &mu, u);
        let (xn, s1, v1, _) = step(ev, mode, &x, sh, vh, u, &w, nz.e, noise.v_target);
        (x, sh, vh) = (xn, s1, v1);
        j += ev.params.cost.step_cost(
            &ev.interaction,
            ev.footprint.length,
            ev.footprint.width,
            &x,
            sh,
        );
    }
    j
}

/// `dJ/du_t` for one sample by the adjoint recursion.
pub(crate) fn sample_gradient(
    ev: &CpuEvaluator,
    r: &Request<'_>,
    mode: &Mode,
    noise: &SampleNoise,
    grad: &mut [PathControl],
) {
    let s = r.snapshot;
    let n = r.controls.len();
    let dt = ev.dt;
    // Forward, storing states.
    let mut xs = Vec::with_capacity(n + 1);
    let mut clipped = Vec::with_capacity(n);
    let mut x = [s.ego.s, s.ego.s_dot, s.ego.d, s.ego.d_dot];
    let mut mu = x;
    let (mut sh, mut vh) = (s.human_s, s.human_v);
    xs.push((x, sh, vh));
    for (t, u) in r.controls.iter().enumerate() {
        let nz = noise.at(t);
        // With feedback the disturbance depends on the deviation from the mean, which does not
        // depend on the plan: the adjoint below is unchanged.
        let w = disturbance(ev, t, nz.w, &x, &mu);
        mu = mean_step(dt, &mu, u);
        let (xn, s1, v1, c) = step(ev, mode, &x, sh, vh, u, &w, nz.e, noise.v_target);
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

/// CVaR, VaR, mean and the CVaR gradient of a request.
pub(crate) fn evaluate_cvar(ev: &CpuEvaluator, r: &Request<'_>) -> Evaluation {
    let mode = ev
        .library
        .modes()
        .nth(r.mode)
        .expect("request mode index within the library");
    let s_count = ev.params.samples;
    let noises: Vec<SampleNoise> = (0..s_count)
        .map(|k| SampleNoise::draw(ev, r, mode, k))
        .collect();
    // (The draws are regenerated from their counters in the gradient pass: no storage.)
    let costs: Vec<f64> = noises
        .iter()
        .map(|nz| sample_cost(ev, r, mode, nz))
        .collect();
    let m = super::tail_size(ev.params.alpha, s_count);
    let worst = worst_indices(&costs, m);
    let mean = costs.iter().sum::<f64>() / s_count as f64;
    let cvar = worst.iter().map(|&k| costs[k]).sum::<f64>() / m as f64;
    let var = costs[worst[m - 1]];
    let n = r.controls.len();
    let mut grad = vec![PathControl::default(); n];
    let mut g = vec![PathControl::default(); n];
    for &k in &worst {
        sample_gradient(ev, r, mode, &noises[k], &mut g);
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
    (0..ev.params.samples)
        .map(|k| sample_cost(ev, r, mode, &SampleNoise::draw(ev, r, mode, k)))
        .collect()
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
