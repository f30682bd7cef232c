//! Monte Carlo risk and information: the CPU reference evaluator (`--backend reference`, f64:
//! the specification, the ground truth of every parity test and the backend the determinism
//! hashes are pinned on) and, in [`fast`], the same model in f32 SIMD lanes (`--backend cpu`).
//!
//! For a batch of [`Request`]s (an episode snapshot, a mode (i, k) and a candidate control
//! sequence `u_0..u_{N-1}` over the 30-step horizon), the evaluator returns per request:
//!
//! * **CVaR, VaR and the mean** of the cost over `S` sampled rollouts (Eq. 6):
//!   `CVaR_alpha(i, k) = (1/m) sum_{s=1}^m J^(s)_desc`, `m = max(1, ceil(alpha S))` (with
//!   `alpha S` that is integral up to rounding treated as integral: `ceil(alpha S - 1e-9)`), VaR
//!   the m-th largest cost;
//! * the **pathwise gradient** of CVaR with respect to the controls,
//!   `(1/m) sum_{s in worst m} dJ^(s)/du`, by the adjoint (reverse) recursion through each of the
//!   worst rollouts (ties in cost are broken by sample index), when asked for
//!   ([`Cvar::Gradient`]; [`Cvar::Value`] gives the same values without it);
//! * on request, the **expected posterior entropy** `E[H(pi(t+L), w(t+L))]` after an `L`-step
//!   lookahead under the plan (Eqs. 4-5), with or without its gradient with respect to
//!   `u_0..u_{L-1}` ([`Entropy`]; the value alone runs the same lookahead without derivative
//!   slots, bit for bit the same number).
//!
//! **Rollout of sample s.** The ego follows the linear path-frame model with process noise,
//! `xi_{t+1} = A xi_t + B u_t + w_t`, one standard normal disturbance per axis and step scaled
//! by `process_noise` (so `w_t = (n_s z_1, n_sd z_1, n_d z_2, n_dd z_2)`, like an unmodelled
//! acceleration); the human follows the
//! mode's response model (`crate::belief::modes`) with its target speed drawn once per sample
//! from the belief's posterior over it, `v* ~ N(vt_ik, p11_ik)` (the mode's likelihood filter,
//! [`Snapshot::target_posterior`]; the prior `N(v_ref + mu_ik, Sigma_ik)` before the first
//! observation), and response noise `e_t ~ N(0, sa_ik^2)`:
//! `a_t = kv (v* - v_t) + kp phi(xi_t, s_t, v_t) + e_t`, `v_{t+1} = max(0, v_t + a_t dt)`,
//! `s_{t+1} = s_t + (v_t + v_{t+1}) dt / 2`. The ego's controls move the human through the
//! pressure `phi`: that is the influence channel the gradient sees.
//!
//! **Feedback.** With gains `K_t` from the covariance-steering SDP (planner option `feedback`),
//! the ego's controls are `u_t + K_t (xi_t - mu_t)` with `mu_t` the noise-free mean: the
//! deviation `e_t = xi_t - mu_t` then evolves as `e_{t+1} = (A + B K_t) e_t + w_t`, independent of
//! the plan, so the pathwise gradient with respect to the plan keeps the same adjoint; only the
//! sampled spread changes (tighter, as the SDP steers it).
//!
//! **Cost.** `J^(s) = sum_{t=1}^N lambda_t exp(-(g_t - g_safe) / kappa)`, smooth in the controls
//! and rising steeply as the clearance `g_t` goes to zero: merge, `g = sqrt(ds^2 + eps^2) - L`
//! (bumper to bumper along the lane) weighted by the ego's lateral overlap with the main lane
//! `lambda = sigma((d - (d_lane - W)) / kappa_d)`; crossing, `g = sqrt(de^2 + dh^2 + eps^2) - (L + W)/2`
//! from the two cars' distances `de`, `dh` to the conflict point along their perpendicular
//! paths, weighted by both footprints' overlap with the conflict square,
//! `lambda = o(de, h_e) o(dh, h_h)`, `o(d, h) = sigma((d + h) / kappa_d) sigma((h - d) / kappa_d)`
//! with `h` half of each car's zone interval (the positions in which its footprint overlaps the
//! square). Two cars on crossing lanes can only touch inside the square, so a human predicted to
//! stay short of it costs a passing ego next to nothing however close it stands, and a human
//! predicted to enter it while the ego is there costs the clearance's exponential.
//!
//! **Expected entropy.** `S_H` lookahead samples, the true mode of sample j stratified over the
//! current joint weights `omega` (inverse CDF at `(j + 1/2) / S_H`); the ego follows the plan's
//! mean, the human the sample's mode with noise and its target speed drawn from the posterior
//! (as in the rollouts), the ego observes its speed with sensor noise and
//! updates the belief by Algorithm 1 (with gamma) at each of the L steps; `E[H]` is the mean of
//! the final entropies. Derivatives are exact (dual numbers through the whole lookahead,
//! including the belief updates). The CPU lookahead updates the belief on probabilities
//! ([`entropy::update_lin`], the same numbers as the log-space form to rounding), and computes
//! the filters' covariances and gains once per step for all samples (they depend on neither the
//! sample nor the plan); the shaders run the log-space form in f32.
//!
//! **Random numbers** are Philox4x32-10 keyed by the experiment seed with counter
//! `(trial, step, request, stream | sample | t | block)`, so the same request gives the same
//! numbers on any thread, in any batch, on any backend.
//!
//! **Speed.** The draws of a request's rollouts depend on its key and sizes only, never on its
//! snapshot, mode or controls, and the planner evaluates each key several times per step (once
//! per SCP iteration): the CPU evaluator keeps the draws of the most recent keys (a few MiB) and
//! draws only the normals a result uses. Rollouts run several samples at a time, lane by lane
//! ([`crate::autodiff::Lanes`]), and on a pool of several threads a request's samples are split
//! over the threads. None of this changes a result by a bit: every sample is computed by the
//! same operations as alone, and every reduction runs in sample order.

pub mod entropy;
pub mod fast;
pub mod rollout;

pub use fast::FastEvaluator;
pub use rollout::{CostParams, Snapshot};

use crate::belief::modes::{Interaction, ModeLibrary};
use crate::config::FieldError;
use crate::vehicle::PathControl;
use rayon::prelude::*;

/// The evaluator's parameters (paper defaults in [`Default`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RiskParams {
    /// S, rollouts per request. Default 100 (paper).
    pub samples: usize,
    /// alpha, the CVaR tail fraction. Default 0.05 (paper).
    pub alpha: f64,
    /// N, planning horizon in steps. Default 30 (paper: 3 s at 10 Hz).
    pub horizon: usize,
    /// Per-step process noise scales on (s, s_dot, d, d_dot) (one normal per axis). Default
    /// (0.02 m, 0.05 m/s, 0.01 m, 0.02 m/s).
    pub process_noise: [f64; 4],
    /// L, expected-entropy lookahead in steps. Default 5.
    pub entropy_lookahead: usize,
    /// The `E[H]` gradient's blocks: the lookahead's controls in blocks of this many steps (from
    /// t = 0) share one derivative per axis, so the gradient is exact with respect to controls
    /// held over those blocks (a planner whose QP holds its controls over the same blocks gets
    /// the exact gradient in its own variables). Default 1 (per control). At most
    /// [`MAX_ENTROPY_BLOCKS`] blocks.
    pub entropy_block: usize,
    /// S_H, lookahead samples. Default 64.
    pub entropy_samples: usize,
    pub cost: CostParams,
}

impl Default for RiskParams {
    fn default() -> Self {
        Self {
            samples: 100,
            alpha: 0.05,
            horizon: 30,
            process_noise: [0.02, 0.05, 0.01, 0.02],
            entropy_lookahead: 5,
            entropy_block: 1,
            entropy_samples: 64,
            cost: CostParams::default(),
        }
    }
}

/// The most derivative blocks of the `E[H]` lookahead (the dual numbers are two per block wide,
/// 16 at most, on the CPU and in the shaders).
pub const MAX_ENTROPY_BLOCKS: usize = 8;

impl RiskParams {
    /// The tail size `m = max(1, ceil(alpha S))`.
    pub fn tail_size(&self) -> usize {
        tail_size(self.alpha, self.samples)
    }

    /// The lookahead's derivative blocks, `ceil(L / entropy_block)`.
    pub fn entropy_blocks(&self) -> usize {
        self.entropy_lookahead.div_ceil(self.entropy_block.max(1))
    }

    /// Checks ranges; the message names the field, the value and what is allowed.
    pub fn validate(&self) -> Result<(), FieldError> {
        let e = |f: &str, v: String, a: &str| Err(FieldError::new(f, v, a));
        if self.samples == 0 || self.samples > 1 << 19 {
            return e(
                "samples",
                self.samples.to_string(),
                "must be in [1, 524288]",
            );
        }
        if !(self.alpha > 0.0 && self.alpha < 1.0) {
            return e("alpha", self.alpha.to_string(), "must be in (0, 1)");
        }
        if self.horizon == 0 || self.horizon > 255 {
            return e(
                "horizon",
                self.horizon.to_string(),
                "must be in [1, 255] steps",
            );
        }
        if self.entropy_lookahead == 0 || self.entropy_lookahead > self.horizon {
            return e(
                "entropy_lookahead",
                self.entropy_lookahead.to_string(),
                "must be in [1, horizon] steps",
            );
        }
        if self.entropy_block == 0 || self.entropy_block > self.horizon {
            return e(
                "entropy_block",
                self.entropy_block.to_string(),
                "must be in [1, horizon] steps",
            );
        }
        if self.entropy_blocks() > MAX_ENTROPY_BLOCKS {
            return e(
                "entropy_lookahead",
                self.entropy_lookahead.to_string(),
                &format!(
                    "needs {} gradient blocks of {} steps; at most {MAX_ENTROPY_BLOCKS} \
                     (shorten the lookahead or lengthen the blocks)",
                    self.entropy_blocks(),
                    self.entropy_block
                ),
            );
        }
        if self.entropy_samples == 0 || self.entropy_samples > 1 << 19 {
            return e(
                "entropy_samples",
                self.entropy_samples.to_string(),
                "must be in [1, 524288]",
            );
        }
        if self
            .process_noise
            .iter()
            .any(|x| !(x.is_finite() && *x >= 0.0))
        {
            return e(
                "process_noise",
                format!("{:?}", self.process_noise),
                "must be finite standard deviations >= 0",
            );
        }
        self.cost.validate()
    }
}

/// A request's evaluation from its parts as asked for: `cvar` (CVaR, VaR, the mean and, when
/// asked for, the gradient; NaN and empty when off) and `entropy` (`E[H]` and its gradient; NaN and
/// empty when off).
pub(crate) fn assemble(
    r: &Request<'_>,
    cvar: impl FnOnce() -> Evaluation,
    entropy: impl FnOnce() -> (f64, Vec<PathControl>),
) -> Evaluation {
    let mut ev = if r.cvar.is_on() {
        cvar()
    } else {
        Evaluation {
            mean: f64::NAN,
            var: f64::NAN,
            cvar: f64::NAN,
            ..Evaluation::default()
        }
    };
    if r.entropy.is_on() {
        (ev.expected_entropy, ev.entropy_grad) = entropy();
    } else {
        ev.expected_entropy = f64::NAN;
    }
    ev
}

/// `m = max(1, ceil(alpha S))`, with products that are integral up to rounding treated as
/// integral (0.07 * 100 is 7.000000000000001 in binary floating point; m is 7).
pub fn tail_size(alpha: f64, samples: usize) -> usize {
    let x = alpha * samples as f64;
    ((x - 1e-9).ceil() as usize).clamp(1, samples.max(1))
}

/// Which random stream a draw belongs to (part of the counter).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum RiskStream {
    Rollout = 1,
    Entropy = 2,
}

/// The counter-based key of a request's random numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RequestKey {
    pub seed: u64,
    pub trial: u32,
    pub step: u32,
    /// The request's index within its episode's step (mode index, or any caller-chosen id).
    pub request: u32,
}

/// One evaluation request.
#[derive(Debug, Clone, Copy)]
pub struct Request<'a> {
    pub snapshot: &'a Snapshot,
    /// Mode index in the library (intent-major).
    pub mode: usize,
    /// `u_0..u_{N-1}`.
    pub controls: &'a [PathControl],
    pub key: RequestKey,
    /// What of CVaR to estimate: CVaR, VaR and the mean, with or without the CVaR gradient
    /// (NaN and empty when off; the gradient empty when not asked for).
    pub cvar: Cvar,
    /// Estimate `E[H]`, with or without its gradient (NaN and empty when off or not asked for).
    pub entropy: Entropy,
}

/// What of CVaR a request asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cvar {
    Off,
    /// CVaR, VaR and the mean (the gradient comes back empty): for a plan that is only scored,
    /// as the planner's candidates of its last sequential-convex iteration. The values are the
    /// same as with the gradient, bit for bit.
    Value,
    /// CVaR, VaR, the mean and the CVaR gradient.
    Gradient,
}

impl Cvar {
    /// Whether CVaR is estimated at all.
    pub fn is_on(self) -> bool {
        self != Self::Off
    }
}

/// What of `E[H]` a request asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Entropy {
    Off,
    /// The value alone (the gradient comes back empty).
    Value,
    /// The value and its gradient.
    Gradient,
}

impl Entropy {
    /// Whether `E[H]` is estimated at all.
    pub fn is_on(self) -> bool {
        self != Self::Off
    }
}

/// What the evaluator returns for a request.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Evaluation {
    pub mean: f64,
    pub var: f64,
    pub cvar: f64,
    /// dCVaR/du_t, t = 0..N-1 (empty unless the request asked for [`Cvar::Gradient`]).
    pub cvar_grad: Vec<PathControl>,
    /// `E[H]` after the lookahead (NaN when not requested).
    pub expected_entropy: f64,
    /// `dE[H]/du_t` for t < L (zero beyond; empty when not requested).
    pub entropy_grad: Vec<PathControl>,
}

impl Evaluation {
    /// The CVaR part alone, without its gradient (a [`Cvar::Value`] request's; `E[H]` NaN).
    pub(crate) fn tail_values(mean: f64, var: f64, cvar: f64) -> Self {
        Self {
            mean,
            var,
            cvar,
            cvar_grad: Vec::new(),
            expected_entropy: f64::NAN,
            entropy_grad: Vec::new(),
        }
    }
}

/// An evaluator backend.
pub trait Evaluator: Send + Sync {
    /// A short name (`cpu`, `wgpu`).
    fn name(&self) -> &str;
    /// Evaluates every request; `out` gets one evaluation per request, in order.
    fn evaluate(&self, requests: &[Request<'_>], out: &mut Vec<Evaluation>);
}

/// The CPU reference evaluator (rayon over requests, and over a request's samples when the pool
/// has several threads).
#[derive(Debug, Clone, PartialEq)]
pub struct CpuEvaluator {
    pub params: RiskParams,
    pub library: ModeLibrary,
    pub interaction: Interaction,
    pub dt: f64,
    pub footprint: crate::vehicle::Footprint,
    pub sensor_velocity_sd: f64,
    pub gamma: f64,
    /// Affine feedback gains `K_t` (2 x 4, rows a_s and a_d over (s, s_dot, d, d_dot)) of the
    /// ego's closed loop, from the covariance-steering SDP; `None` for the open loop of Eq. 10.
    pub feedback: Option<Vec<[[f64; 4]; 2]>>,
}

impl CpuEvaluator {
    /// The evaluator of `scenario` (its interaction geometry, dt, footprint and sensor speed
    /// noise) with the open loop (no feedback gains).
    pub fn for_scenario(
        scenario: &crate::scenario::Scenario,
        params: RiskParams,
        library: ModeLibrary,
        gamma: f64,
    ) -> Self {
        Self {
            params,
            library,
            interaction: scenario.interaction(),
            dt: scenario.dt,
            footprint: scenario.footprint,
            sensor_velocity_sd: scenario.common.sensor.velocity_std.max(1e-3),
            gamma,
            feedback: None,
        }
    }

    /// Evaluates one request (the unit of work; results do not depend on batching).
    pub fn evaluate_one(&self, r: &Request<'_>) -> Evaluation {
        assemble(
            r,
            || rollout::evaluate_cvar(self, r),
            || entropy::expected_entropy(self, r),
        )
    }
}

impl Evaluator for CpuEvaluator {
    fn name(&self) -> &str {
        "reference"
    }

    fn evaluate(&self, requests: &[Request<'_>], out: &mut Vec<Evaluation>) {
        out.clear();
        requests
            .par_iter()
            .map(|r| self.evaluate_one(r))
            .collect_into_vec(out);
    }
}
