//! `ap-mp`: active probing with multimodal predictions, after Gadginmath et al. (2025), "Active
//! probing with multimodal predictions for motion planning".
//!
//! **The original.** The other agent's future is a multimodal (Gaussian-mixture) prediction
//! whose mode weights depend on its unknown behavioural parameters. The planner optimises its
//! trajectory for its task plus an information objective that drives it to *probe*, choosing
//! motions whose outcome reduces the uncertainty about those parameters. Risk is a closed-form,
//! always finite metric built on the 2-Wasserstein distance between the ego's planned position
//! distribution and each mode's predicted distribution, weighted by the modes' probabilities; a
//! threshold on it keeps the probing from becoming dangerous. There is no tail-risk (CVaR) term.
//!
//! **What is kept here.** Flat multimodal prediction: the shipped library flattened to one mode
//! per intent ([`ModeLibrary::flattened`]), the belief updated by the same [`BeliefTracker`] and
//! Algorithm 1 as `ours` (its intents weighted by the same policy belief, [`super::intent`]),
//! each mode's Gaussian prediction of the human along the plan ([`predict_human`]). The
//! information objective is `ours`' probing term over the flat belief:
//! `lambda_H grad E[H](u_bar)^T (u - u_bar)`, the expected posterior entropy after an `L`-step
//! lookahead and its gradient from the Monte Carlo evaluator (through
//! [`crate::backend::Backend`], on the CPU or wgpu like `ours`), estimated once per step at the
//! warm-start plan. The task is the steering QP toward the most likely mode's ego target
//! ([`mode_target`](super::mpc::mode_target)). The risk at step t is
//!
//! ```text
//! R_t = sum_i omega_i exp(-W2(N(p_ego,t, S_ego,t), N(p_i,t, S_i,t))^2 / 2)
//! ```
//!
//! with positions in footprint units (merge: along the lane over the length, across it over the
//! width; crossing: both axes over `(L + W) / 2`, scaled by `risk_scale`), so `R_t` is in [0, 1],
//! closed form ([`w2_gaussian`]) and finite; the plan's risk is `R = max_t R_t`. It enters the QP
//! as linearised soft constraints `R_t <= risk_limit` at every `constraint_stride`-th step, and
//! the threshold blocks probes: when the plan solved with the probing term has `R > risk_limit`,
//! the probe is dropped and the step re-planned without it (`probe_blocked`).
//!
//! **What is simplified.** The original's behavioural parameters are continuous and its planner
//! samples trajectories; here the parameters are the three intents, the information objective is
//! the expected entropy of the flat belief, and the trajectory comes from the shared QP. The
//! Wasserstein risk compares distributions (means and spreads), not their tails: a wide
//! prediction can look farther away than a narrow one at the same mean (the paper's "no tail
//! risk" weakness, kept as such).
//!
//! **Diagnostics** (trace columns): `pi_<intent>`, `entropy`, `expected_entropy` (`E[H]` at the
//! warm start), `w2_risk` (the applied plan's `R`), `w2_distance` (the mode-weighted W2 distance
//! at the riskiest step, footprint units), `probe_blocked` (1 when the probe was dropped, NaN
//! when there was none), `goal_mode`, `slack`, `qp_failures`, `eval_ms`, `qp_ms`. Without an
//! evaluator (a backend that cannot hold the model) every step falls back, saying why.

use super::baseline::{HumanPrediction, checked_steps, ego_variance, predict_human};
use super::intent::IntentReader;
use super::mpc::{self, Check, Setting, fallback, mode_qp, observe, rollout, unreset_fallback};
use super::{Observation, Plan, PlanStatus, Planner, PlannerContext};
use crate::backend::Backend;
use crate::belief::BeliefTracker;
use crate::belief::modes::{Interaction, ModeLibrary};
use crate::risk::{
    CpuEvaluator, Cvar, Entropy, Evaluator, Request, RequestKey, RiskParams, Snapshot,
};
use crate::steering::qp::{LinearRow, SteeringQp};
use crate::vehicle::{PathControl, PathState};
use serde::{Deserialize, Serialize};

/// Parameters of `ap-mp` (the tuned defaults, `experiments/planner.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ApMpParams {
    /// lambda_H, the probing weight (as `ours`: 0.5). Default 0.5.
    pub lambda_h: f64,
    /// L, expected-entropy lookahead (steps). Default 5.
    pub lookahead: usize,
    /// Lookahead samples for `E[H]`. Default 64.
    pub entropy_samples: usize,
    /// The risk threshold on `R = max_t R_t` (in [0, 1]). Default 0.3.
    pub risk_limit: f64,
    /// Scale of the footprint units the Wasserstein distance is measured in (tuned). Default 1.0.
    pub risk_scale: f64,
    /// gamma, intent persistence (as `ours`). Default 0.95.
    pub gamma: f64,
    /// MPC: horizon (steps), move blocking, SCP iterations, trust region (m/s^2), effort and
    /// smoothness weights, lateral acceleration bound (m/s^2), the intersection's cruising speed
    /// above the initial speed (m/s): as `ours`. Defaults 30, 3, 2, 1.5, 0.02, 0.5, 2.5, 1.0.
    pub horizon: usize,
    pub block: usize,
    pub sqp_iterations: usize,
    pub trust_region: f64,
    pub rho_u: f64,
    pub rho_du: f64,
    pub lateral_accel_max: f64,
    pub speed_gain: f64,
    /// Penalty on the risk rows' slack (per unit of risk). Default 200.
    pub slack_penalty: f64,
    /// Risk rows at every this many steps of the horizon. Default 3.
    pub constraint_stride: usize,
    /// The ego's per-step process noise on (s, s_dot, d, d_dot), as the evaluator's. Default
    /// (0.02 m, 0.05 m/s, 0.01 m, 0.02 m/s).
    pub process_noise: [f64; 4],
    /// The steering QPs' solver: `dense` (default) or `clarabel` ([`crate::steering::qp::QpSolver`]).
    pub qp_solver: crate::steering::qp::QpSolver,
}

mpc_block!(ApMpParams);

impl Default for ApMpParams {
    fn default() -> Self {
        let r = RiskParams::default();
        Self {
            lambda_h: 0.5,
            lookahead: r.entropy_lookahead,
            entropy_samples: r.entropy_samples,
            risk_limit: 0.3,
            risk_scale: 1.25,
            gamma: 0.95,
            horizon: r.horizon,
            block: 3,
            sqp_iterations: 2,
            trust_region: 1.5,
            rho_u: 0.02,
            rho_du: 0.5,
            lateral_accel_max: 2.5,
            speed_gain: 1.0,
            slack_penalty: 200.0,
            constraint_stride: 3,
            process_noise: r.process_noise,

            qp_solver: crate::steering::qp::QpSolver::Dense,
        }
    }
}

impl ApMpParams {
    /// Checks every field's range; the message names the field (`ap-mp.FIELD`), the value and
    /// what is allowed.
    pub fn validate(&self) -> Result<(), crate::config::FieldError> {
        let c = Check("ap-mp");
        c.nonneg("lambda_h", self.lambda_h)?;
        c.within("risk_limit", self.risk_limit, 0.0, 1.0, false)?;
        c.pos("risk_scale", self.risk_scale)?;
        c.noise("process_noise", &self.process_noise)?;
        c.mpc(&self.mpc())?;
        self.risk().validate().map_err(|mut e| {
            if e.field == "entropy_lookahead" {
                e.field = "lookahead".into();
            }
            e.within("ap-mp")
        })
    }

    /// The evaluator parameters (only `E[H]` is asked for).
    pub fn risk(&self) -> RiskParams {
        RiskParams {
            horizon: self.horizon,
            process_noise: self.process_noise,
            entropy_lookahead: self.lookahead,
            entropy_samples: self.entropy_samples,
            ..RiskParams::default()
        }
    }
}

/// The 2-Wasserstein distance between the Gaussians `N(m1, s1)` and `N(m2, s2)` in the plane,
/// in closed form: `W2^2 = |m1 - m2|^2 + tr s1 + tr s2 - 2 tr (s1^1/2 s2 s1^1/2)^1/2`, where for
/// 2 x 2 positive semi-definite matrices `tr M^1/2 = sqrt(tr M + 2 sqrt(det M))`, so the last
/// trace is `sqrt(tr(s1 s2) + 2 sqrt(det s1 det s2))`. (In one dimension this is
/// `(m1 - m2)^2 + (sd1 - sd2)^2`.)
pub fn w2_gaussian(m1: [f64; 2], s1: [[f64; 2]; 2], m2: [f64; 2], s2: [[f64; 2]; 2]) -> f64 {
    let dm = (m1[0] - m2[0]).powi(2) + (m1[1] - m2[1]).powi(2);
    let det = |s: &[[f64; 2]; 2]| (s[0][0] * s[1][1] - s[0][1] * s[1][0]).max(0.0);
    let tr12 =
        s1[0][0] * s2[0][0] + s1[0][1] * s2[1][0] + s1[1][0] * s2[0][1] + s1[1][1] * s2[1][1];
    let cross = (tr12 + 2.0 * (det(&s1) * det(&s2)).sqrt()).max(0.0).sqrt();
    (dm + s1[0][0] + s1[1][1] + s2[0][0] + s2[1][1] - 2.0 * cross)
        .max(0.0)
        .sqrt()
}

/// The positions the risk compares at one step, in footprint units.
struct Placed {
    /// The ego's mean and covariance.
    me: [f64; 2],
    se: [[f64; 2]; 2],
    /// The human's.
    mh: [f64; 2],
    sh: [[f64; 2]; 2],
    /// The scale of each axis (m per unit).
    unit: [f64; 2],
}

/// The ego's and the human's position Gaussians at one step, in footprint units.
fn positions(
    setting: &Setting,
    scale: f64,
    ego: &[f64; 4],
    var: (f64, f64),
    pred: &HumanPrediction,
) -> Placed {
    match setting.interaction {
        Interaction::Merge { line_d, .. } => {
            let (ls, ld) = (setting.length * scale, setting.width * scale);
            Placed {
                me: [ego[0] / ls, ego[2] / ld],
                se: [[var.0 / (ls * ls), 0.0], [0.0, var.1 / (ld * ld)]],
                mh: [pred.s / ls, 2.0 * line_d / ld],
                sh: [[pred.var_s / (ls * ls), 0.0], [0.0, 0.0]],
                unit: [ls, ld],
            }
        }
        Interaction::Crossing {
            ego_zone,
            human_zone,
        } => {
            // A common frame: x along the human's lane, y along the ego's path, the conflict
            // square's centre at the origin.
            let h = 0.5 * (setting.length + setting.width) * scale;
            let ce = 0.5 * (ego_zone.0 + ego_zone.1);
            let ch = 0.5 * (human_zone.0 + human_zone.1);
            Placed {
                me: [0.0, (ego[0] - ce) / h],
                se: [[0.0, 0.0], [0.0, var.0 / (h * h)]],
                mh: [(pred.s - ch) / h, 0.0],
                sh: [[pred.var_s / (h * h), 0.0], [0.0, 0.0]],
                unit: [h, h],
            }
        }
    }
}

/// `R_t` (module docs) and its derivatives with respect to the ego's `(s, d)` at step t, and the
/// mode-weighted W2 distance `sum_i omega_i W2_i` (footprint units).
pub fn step_risk(
    setting: &Setting,
    scale: f64,
    omega: &[f64],
    ego: &[f64; 4],
    var: (f64, f64),
    preds: &[&HumanPrediction],
) -> (f64, [f64; 2], f64) {
    let (mut r, mut g, mut dist) = (0.0, [0.0; 2], 0.0);
    for (w, pred) in omega.iter().zip(preds) {
        if *w <= 0.0 {
            continue;
        }
        let Placed {
            me,
            se,
            mh,
            sh,
            unit,
        } = positions(setting, scale, ego, var, pred);
        let w2 = w2_gaussian(me, se, mh, sh);
        let e = w * (-0.5 * w2 * w2).exp();
        r += e;
        dist += w * w2;
        // d(W2^2)/d(ego position) = 2 (m_e - m_h) / unit; the covariance part does not depend on
        // the plan. In the crossing the ego moves along y only.
        match setting.interaction {
            Interaction::Merge { .. } => {
                g[0] += -e * (me[0] - mh[0]) / unit[0];
                g[1] += -e * (me[1] - mh[1]) / unit[1];
            }
            Interaction::Crossing { .. } => {
                g[0] += -e * (me[1] - mh[1]) / unit[0];
            }
        }
    }
    (r, g, dist)
}

/// Whether a probing plan is blocked: its risk exceeds the threshold.
pub fn probe_blocked(risk: f64, risk_limit: f64) -> bool {
    risk.is_nan() || risk > risk_limit
}

/// The `ap-mp` planner.
pub struct ApMpPlanner {
    params: ApMpParams,
    library: ModeLibrary,
    backend: Backend,
    model: Option<CpuEvaluator>,
    evaluator: Option<Result<Box<dyn Evaluator>, String>>,
    setting: Option<Setting>,
    tracker: BeliefTracker,
    /// Where the intents' weights come from (the planner file's `intents`).
    intents: IntentReader,
    qps: Vec<SteeringQp>,
    plan: Vec<PathControl>,
    ego_var: Vec<(f64, f64)>,
    last_control: PathControl,
    cruise_speed: f64,
    seed: u64,
    trial: u32,
}

/// One SCP pass's result.
struct Pass {
    plan: Vec<PathControl>,
    solved: bool,
    failures: u32,
    slack: f64,
    why: String,
}

impl ApMpPlanner {
    /// `library` is flattened (one mode per intent). It evaluates on the CPU; see
    /// [`ApMpPlanner::with_backend`].
    pub fn new(params: ApMpParams, library: ModeLibrary) -> Self {
        let library = library.flattened();
        let tracker = BeliefTracker::new(&library);
        Self {
            params,
            library,
            backend: Backend::Reference,
            model: None,
            evaluator: None,
            setting: None,
            tracker,
            intents: IntentReader::default(),
            qps: Vec::new(),
            plan: Vec::new(),
            ego_var: Vec::new(),
            last_control: PathControl::default(),
            cruise_speed: 0.0,
            seed: 0,
            trial: 0,
        }
    }

    /// The same planner with its intents weighted by `policy`'s belief (`None`: the mode
    /// library's own update, the default of `new`); [`super::PlannerKind::build_on`] passes the
    /// planner file's `intents` ([`super::intent`]).
    pub fn with_intents(mut self, policy: Option<crate::belief::policy::PolicyLibrary>) -> Self {
        self.intents = IntentReader::new(policy);
        self
    }

    /// The same planner evaluating `E[H]` on `backend` (made at every reset; if that fails every
    /// step falls back, with the error as the reason).
    pub fn with_backend(mut self, backend: Backend) -> Self {
        self.backend = backend;
        self.evaluator = None;
        self
    }

    /// The current (flat) belief.
    pub fn belief(&self) -> &crate::belief::HierarchicalBelief {
        &self.tracker.belief
    }

    /// `R = max_t R_t` over all steps of `plan`, with the mode-weighted W2 distance at the
    /// argmax.
    fn risk_of(
        &self,
        setting: &Setting,
        xi: &PathState,
        hs: f64,
        plan: &[PathControl],
    ) -> (f64, f64) {
        let ego = rollout(xi, plan, setting.dt);
        let preds = self.predictions(setting, hs, &ego);
        let omega = self.tracker.belief.omega();
        let mut worst = (0.0, f64::NAN);
        for t in 1..ego.len() {
            let at: Vec<&HumanPrediction> = preds.iter().map(|p| &p[t]).collect();
            let (r, _, d) = step_risk(
                setting,
                self.params.risk_scale,
                &omega,
                &ego[t],
                self.ego_var[t],
                &at,
            );
            if r > worst.0 || worst.1.is_nan() {
                worst = (r, d);
            }
        }
        worst
    }

    fn predictions(
        &self,
        setting: &Setting,
        hs: f64,
        ego: &[[f64; 4]],
    ) -> Vec<Vec<HumanPrediction>> {
        self.library
            .modes()
            .zip(&self.tracker.filters)
            .map(|(m, f)| {
                predict_human(
                    m,
                    f,
                    hs,
                    setting.sensor_position_sd.powi(2),
                    &self.library.features,
                    &setting.interaction,
                    ego,
                    setting.dt,
                )
            })
            .collect()
    }

    /// Sequential-convex iterations from the warm start `start`, with the probing gradient or
    /// without.
    #[allow(clippy::too_many_arguments)]
    fn pass(
        &mut self,
        setting: &Setting,
        xi: &PathState,
        hs: f64,
        hv: f64,
        goal: usize,
        start: &[PathControl],
        probe: Option<&[PathControl]>,
    ) -> Pass {
        let p = self.params;
        let omega = self.tracker.belief.omega();
        let bounds = (
            setting.limits.accel_min,
            setting.limits.accel_max,
            p.lateral_accel_max,
        );
        let steps = checked_steps(p.horizon, p.constraint_stride);
        let dt = setting.dt;
        // The QPs are lent out while the rows read the rest of the planner.
        let mut qps = std::mem::take(&mut self.qps);
        // The Wasserstein risk threshold at every checked step, linearised at the plan.
        let mut risk_rows = |plan: &[PathControl], rows: &mut Vec<LinearRow>| {
            let ego = rollout(xi, plan, dt);
            let preds = self.predictions(setting, hs, &ego);
            for &t in &steps {
                let at: Vec<&HumanPrediction> = preds.iter().map(|q| &q[t]).collect();
                let (r, g, _) =
                    step_risk(setting, p.risk_scale, &omega, &ego[t], self.ego_var[t], &at);
                // R_t(u_bar) + g . (pos_t(u) - pos_t(u_bar)) <= limit, pos_t linear in u.
                let coeffs: Vec<PathControl> = (0..t)
                    .map(|j| {
                        let gain = dt * dt * ((t - 1 - j) as f64 + 0.5);
                        PathControl {
                            a_s: g[0] * gain,
                            a_d: g[1] * gain,
                        }
                    })
                    .collect();
                let at_nominal: f64 = coeffs
                    .iter()
                    .zip(plan)
                    .map(|(c, u)| c.a_s * u.a_s + c.a_d * u.a_d)
                    .sum();
                rows.push(LinearRow {
                    coeffs,
                    bound: p.risk_limit - r + at_nominal,
                });
            }
        };
        let problem = mpc::GoalProblem {
            library: &self.library,
            goal,
            setting,
            goal_target_speed: self.tracker.target_mean(&self.library, goal),
            cruise_speed: self.cruise_speed,
            xi: *xi,
            hs,
            hv,
            u_prev: self.last_control,
            bounds,
            trust_region: p.trust_region,
            probe_grad: probe,
            iterations: p.sqp_iterations,
        };
        let mut rows = Vec::with_capacity(steps.len());
        let out = mpc::solve_goal(
            &mut qps[goal],
            &problem,
            start.to_vec(),
            &mut rows,
            &mut risk_rows,
        );
        self.qps = qps;
        let mpc::GoalPlan {
            plan,
            solved,
            failures,
            slack,
            why,
        } = out;
        Pass {
            plan,
            solved,
            failures,
            slack,
            why,
        }
    }
}

diagnostic_slots! {
    mod slot {
        ENTROPY = crate::planner::diagnostic::ENTROPY,
        EXPECTED_ENTROPY = "expected_entropy",
        W2_RISK = "w2_risk",
        W2_DISTANCE = "w2_distance",
        PROBE_BLOCKED = "probe_blocked",
        GOAL_MODE = "goal_mode",
        SLACK = "slack",
        QP_FAILURES = crate::planner::diagnostic::QP_FAILURES,
        EVAL_MS = "eval_ms",
        QP_MS = "qp_ms",
    }
}

impl Planner for ApMpPlanner {
    fn name(&self) -> &str {
        "ap-mp"
    }

    fn diagnostic_names(&self) -> Vec<String> {
        let mut names: Vec<String> = self
            .library
            .intents
            .iter()
            .map(|i| super::diagnostic::intent(&i.name))
            .collect();
        names.extend(slot::NAMES.iter().map(|s| s.to_string()));
        names
    }

    fn reset(&mut self, ctx: &PlannerContext<'_>) {
        let sc = ctx.scenario;
        let p = self.params;
        let setting = Setting::of(sc);
        self.seed = ctx.seed;
        self.trial = ctx.trial;
        let model = CpuEvaluator::for_scenario(sc, p.risk(), self.library.clone(), p.gamma);
        self.evaluator = Some(
            self.backend
                .evaluator(model.clone())
                .map_err(|e| e.to_string()),
        );
        self.model = Some(model);
        self.tracker = BeliefTracker::new(&self.library);
        self.intents.reset(sc);
        let extra = checked_steps(p.horizon, p.constraint_stride).len();
        // Fresh QPs every episode: clarabel equilibrates a problem's data when its solver is
        // first made, so a solver kept from an earlier episode would make this one depend on it.
        self.qps = self
            .library
            .modes()
            .map(|m| {
                mode_qp(
                    m,
                    p.horizon,
                    sc.dt,
                    p.rho_u,
                    p.rho_du,
                    p.slack_penalty,
                    p.block,
                    extra,
                    p.qp_solver,
                )
            })
            .collect();
        self.ego_var = ego_variance(p.horizon, sc.dt, p.process_noise);
        self.setting = Some(setting);
        self.plan = vec![PathControl::default(); p.horizon];
        self.last_control = PathControl::default();
        self.cruise_speed = 0.0;
    }

    fn plan(&mut self, obs: &Observation<'_>, diag: &mut [f64]) -> Plan {
        let xi = obs.ego_path;
        let p = self.params;
        let Some(setting) = self.setting else {
            return unreset_fallback(&xi, p.lateral_accel_max);
        };
        let lane_d = setting.lane_d(&xi);
        let fall = |why: String| fallback(&xi, lane_d, &setting.limits, p.lateral_accel_max, why);
        if let Some(Err(why)) = &self.evaluator {
            return fall(format!("no evaluator: {why}"));
        }
        let Some(h) = obs.others.first() else {
            return fall("no interacting vehicle observed".into());
        };
        let (hs, hv) = (h.s, h.v);
        if obs.step == 0 {
            self.cruise_speed = (xi.s_dot + p.speed_gain).min(setting.limits.speed_max);
        }
        if !observe(&mut self.tracker, &self.library, &setting, h, &xi, p.gamma) {
            return fall("no valid observation of the human yet".into());
        }
        self.intents.observe(obs, &mut self.tracker.belief);
        let pi = self.tracker.belief.pi();
        let omega = self.tracker.belief.omega();
        let (goal, _) =
            omega
                .iter()
                .copied()
                .enumerate()
                .fold(
                    (0, f64::NEG_INFINITY),
                    |a, (i, x)| if x > a.1 { (i, x) } else { a },
                );
        let ni = pi.len();
        diag[..ni].copy_from_slice(&pi);
        let k = ni;
        diag[k + slot::ENTROPY] = self.tracker.belief.entropy();
        diag[k + slot::GOAL_MODE] = goal as f64;
        self.plan = mpc::shift(&self.plan);
        let start = self.plan.clone();
        // The probing gradient at the warm start, once per step.
        let mut eval_ms = 0.0;
        let probe: Option<(f64, Vec<PathControl>)> = match (&self.evaluator, p.lambda_h > 0.0) {
            (Some(Ok(ev)), true) => {
                let t0 = std::time::Instant::now();
                let w: Vec<f64> = (0..self.tracker.belief.num_intents())
                    .flat_map(|i| self.tracker.belief.w(i))
                    .collect();
                let snapshot = Snapshot {
                    ego: xi,
                    human_s: hs,
                    human_v: hv,
                    human_v_ref: self.tracker.v_ref,
                    pi: pi.clone(),
                    w,
                    filters: self.tracker.filters.clone(),
                };
                let r = Request {
                    snapshot: &snapshot,
                    mode: 0,
                    controls: &start,
                    key: RequestKey {
                        seed: self.seed,
                        trial: self.trial,
                        step: obs.step,
                        request: self.library.num_modes() as u32,
                    },
                    cvar: Cvar::Off,
                    entropy: Entropy::Gradient,
                };
                let mut out = Vec::with_capacity(1);
                ev.evaluate(&[r], &mut out);
                let e = out.pop().unwrap_or_default();
                eval_ms = 1e3 * t0.elapsed().as_secs_f64();
                let mut grad: Vec<PathControl> = e
                    .entropy_grad
                    .iter()
                    .map(|g| PathControl {
                        a_s: p.lambda_h * g.a_s,
                        a_d: p.lambda_h * g.a_d,
                    })
                    .collect();
                grad.resize(p.horizon, PathControl::default());
                if grad.iter().all(|g| g.a_s.is_finite() && g.a_d.is_finite()) {
                    Some((e.expected_entropy, grad))
                } else {
                    None
                }
            }
            _ => None,
        };
        diag[k + slot::EXPECTED_ENTROPY] = probe.as_ref().map_or(f64::NAN, |p| p.0);
        let t1 = std::time::Instant::now();
        let mut pass = self.pass(
            &setting,
            &xi,
            hs,
            hv,
            goal,
            &start,
            probe.as_ref().map(|(_, g)| g.as_slice()),
        );
        let mut failures = pass.failures;
        let (mut risk, mut dist) = self.risk_of(&setting, &xi, hs, &pass.plan);
        let mut blocked = false;
        if probe.is_some() && (!pass.solved || probe_blocked(risk, p.risk_limit)) {
            // The probe is too risky (or its plan failed): plan the step without it.
            blocked = pass.solved;
            pass = self.pass(&setting, &xi, hs, hv, goal, &start, None);
            failures += pass.failures;
            (risk, dist) = self.risk_of(&setting, &xi, hs, &pass.plan);
        }
        diag[k + slot::W2_RISK] = risk;
        diag[k + slot::W2_DISTANCE] = dist;
        diag[k + slot::PROBE_BLOCKED] = if probe.is_some() {
            f64::from(u8::from(blocked))
        } else {
            f64::NAN
        };
        diag[k + slot::SLACK] = pass.slack;
        diag[k + slot::QP_FAILURES] = f64::from(failures);
        diag[k + slot::EVAL_MS] = eval_ms;
        diag[k + slot::QP_MS] = 1e3 * t1.elapsed().as_secs_f64();
        if !pass.solved {
            self.plan = start;
            let plan = fall(format!(
                "steering QP failed ({failures} failures: {})",
                pass.why
            ));
            self.last_control = plan.control;
            return plan;
        }
        self.plan = pass.plan;
        let u0 = self.plan[0];
        self.last_control = u0;
        Plan {
            control: u0,
            status: PlanStatus::Nominal,
        }
    }
}
