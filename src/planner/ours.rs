//! `ours`: the paper's planner, Algorithm 2 run as MPC at 10 Hz, and its ablations.
//!
//! At every step:
//!
//! 1. **Observe** the interacting human's `(s, v)` (sensor noise included).
//! 2. **Update the belief** by Algorithm 1 ([`HierarchicalBelief::update`], with the
//!    persistence factor gamma = 0.95) from the log-likelihood of the observed speed change under
//!    every mode of the library, evaluated at the state the ego saw at the previous step
//!    ([`ModeLibrary::filter_log_likelihoods`], through [`BeliefTracker`]). By default (the
//!    planner file's `intents = "policy"`) the intents' weights `pi` are then replaced by the
//!    policy belief's posterior ([`super::intent`]; a departure from the paper, which weights
//!    the intents by Algorithm 1 too); the mode weights within each intent stay Algorithm 1's.
//! 3. **Weight modes** `omega_ik = pi_i w_ik`; the active ones have `omega_ik > epsilon`
//!    (1e-5).
//! 4. **Evaluate and solve**: each active mode has its own plan, warm-started from its previous
//!    plan shifted by one step, and improved by `sqp_iterations` sequential-convex iterations of
//!    its steering QP ([`crate::steering::qp`], Eqs. 7-12). Each iteration evaluates, in one batch
//!    for all modes, CVaR and its gradient at every mode's current plan (Eq. 6, S = 100,
//!    alpha = 0.05) and, with probing, `E[H]` at the same plan; solves every mode's QP with the
//!    probing term `lambda_H grad E[H]`; and accepts a mode's new plan when its merit
//!    `J_influence + beta max(0, CVaR - J_bar) + lambda_H E[H]` does not increase (otherwise it
//!    halves that mode's trust region), so a step that trades influence for information can be
//!    accepted. `E[H]` runs over an L = 12-step lookahead (1.2 s: the simulated driver answers a
//!    probe after about a second, `beliefsteer probe-response`), its gradient exact in the QP's
//!    own variables (the gradient's blocks are the QP's move blocks,
//!    `RiskParams::entropy_block`). Each mode's CVaR and `E[H]` share the request's key, so the
//!    merit compares a candidate with the current plan on common random numbers.
//!
//!    *A departure, for time:* `E[H]`'s gradient is evaluated once per step, at each mode's own
//!    warm start, and used by every SCP iteration of that mode; its value is re-evaluated at
//!    every candidate. The value alone costs a fraction of value and gradient (the lookahead
//!    without derivative slots), and a gradient at every iteration's plan put the step at about
//!    20.5 ms at the intersection against about 17.5 ms (dev build, one core), over the 20 ms
//!    budget; the plans move by at most the trust region between iterations.
//!
//!    When the episode is traced ([`PlannerContext::traced`]), the last QP of each mode is
//!    solved once more without the probing term, from the same data, and the trace records what
//!    the term changed in the applied control (`probe_du0_s`, `probe_du0_d`: the mixed weighted
//!    mean of the modes' `u_0` with the term less `u_0` without it; NaN in untraced episodes,
//!    which skip that solve and are otherwise the same). Every trace also records the same
//!    mean of `E[H]` at the final plans (`expected_entropy`). With the
//!    option `probe_manoeuvres` (off by default), discrete probes (hold, creep, press, brake)
//!    are scored against the warm start and the best one starts every mode's SCP
//!    ([`OursParams::probe_manoeuvres`]).
//! 5. **Mix**: `u_total = sum omega_ik nu_ik / sum omega_ik` over the modes whose plans came from
//!    successful solves; apply its first control. If no mode's solve succeeded the planner falls
//!    back to braking while keeping its lane, and says so.
//!
//!    Averaging the plans of modes that want the ego ahead of the human with those that want
//!    it behind can give a plan that does neither (the ego riding alongside the human until the
//!    ramp ends). Two things guard against it: a mode whose target changes side starts again
//!    from the mixed plan (its stale plan went the other way), which suffices on the paired
//!    test seeds with the paper's mixing (the default); and the option `commit = true` mixes
//!    only the modes whose (feasible) target lies on the *committed* side, switching sides when
//!    the other side's weight exceeds it by `commit_margin` (a departure from Algorithm 2).
//!
//! Mode targets (`J_influence`): the human's mean response under the mode along the ego's warm
//!    start, with the mode's target speed at the belief's posterior mean (its filter's `vt`),
//!    gives its predicted position and speed at the horizon; the mode's `ego_target` puts
//!    the ego `gap` ahead of or behind it in the main lane at its speed (merge; "ahead" only if
//!    the ego can reach that point at 60% of its acceleration, else behind), or past the
//!    conflict zone at the ego's cruising speed / stopped before it until the human has cleared
//!    (intersection). The target covariance is `diag(gap_sd, speed_sd, lateral_sd, 0.5)^2`.
//!
//! Evaluation runs on the backend the planner was built for ([`OursPlanner::with_backend`],
//! [`PlannerKind::build_on`](super::PlannerKind::build_on); the CPU reference by default): the
//! evaluator is made from the model at every reset, and if the backend cannot make it (a model
//! the shaders cannot hold), every step falls back, with the error as the reason.
//!
//! Ablations (planner names): `ours-noprobe` (lambda_H = 0), `ours-nocvar` (no CVaR constraint;
//! CVaR still evaluated once for the record), `ours-flat` (each intent's modes merged into one,
//! K_i = 1).

use super::intent::IntentReader;
use super::mpc::{self, Setting, TargetRule};
use super::{Observation, Plan, PlanStatus, Planner, PlannerContext};
use crate::backend::Backend;
use crate::belief::modes::{ModeLibrary, Place};
use crate::belief::{BeliefTracker, HierarchicalBelief};
use crate::config::FieldError;
use crate::risk::{
    CostParams, CpuEvaluator, Cvar, Entropy, Evaluation, Evaluator, Request, RequestKey,
    RiskParams, Snapshot,
};
use crate::steering::qp::{QpData, QpSolver, SteeringQp};
use crate::vehicle::{PathControl, PathState};
use serde::{Deserialize, Serialize};

/// Parameters of `ours` (paper defaults in [`Default`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OursParams {
    /// S. Default 100 (paper).
    pub samples: usize,
    /// alpha. Default 0.05 (paper).
    pub alpha: f64,
    /// beta, the CVaR slack penalty. Default 5 (paper, our reading).
    pub beta: f64,
    /// lambda_H, the probing weight. Default 0.5 (paper).
    pub lambda_h: f64,
    /// gamma, intent persistence. Default 0.95 (paper, our reading).
    pub gamma: f64,
    /// epsilon, the mode activity threshold. Default 1e-5 (paper).
    pub epsilon: f64,
    /// N, horizon steps. Default 30 (paper).
    pub horizon: usize,
    /// L, expected-entropy lookahead (steps; its gradient comes in the QP's blocks of `block`
    /// steps, at most 8 of them). Default 12.
    pub lookahead: usize,
    /// Lookahead samples for `E[H]`. Default 64.
    pub entropy_samples: usize,
    /// J_bar, the CVaR limit (cost units: one step at the safe gap costs 1). Default 10.
    pub cvar_limit: f64,
    /// Sequential-convex iterations per step. Default 2.
    pub sqp_iterations: usize,
    /// Move blocking: controls held over blocks of this many steps in the QP. Default 3.
    pub block: usize,
    /// Initial trust region (m/s^2). Default 1.5.
    pub trust_region: f64,
    /// Control effort and smoothness weights. Defaults 0.02 and 0.5.
    pub rho_u: f64,
    pub rho_du: f64,
    /// Lateral acceleration bound of the plan (m/s^2). Default 2.5.
    pub lateral_accel_max: f64,
    /// Intersection cruising speed above the initial speed (m/s). Default 1.0.
    pub speed_gain: f64,
    /// Use the CVaR constraint. Default true.
    pub use_cvar: bool,
    /// Merge each intent's modes into one (K_i = 1). Default false.
    pub flat: bool,
    /// Mix only the modes whose targets lie on the committed side (ahead of or behind the
    /// human), switching sides when the other side's weight exceeds it by `commit_margin`.
    /// `false` mixes every mode as Algorithm 2 does. Default false (see the module docs).
    pub commit: bool,
    /// Default 0.15.
    pub commit_margin: f64,
    /// Score the discrete probe manoeuvres (hold, creep +0.5, press +2, brake -2 m/s^2 for
    /// 1 s, then hold; the lateral plan of the warm start) against the warm-start mixed plan at
    /// each step, by `lambda_H E[H] + sum_m omega_m (J_influence_m + beta max(0, CVaR_m -
    /// J_bar)) / sum_m omega_m`, and start every active mode's SCP from the best probe when it
    /// scores better. Default false (opt-in: measured on the tuning seeds only, the README).
    pub probe_manoeuvres: bool,
    /// Close the ego's loop with the affine feedback of the covariance-steering SDP
    /// ([`crate::steering::covsteer`]): the rollouts' deviations from the plan then follow
    /// `e_{t+1} = (A + B K_t) e_t + w_t`, steered so that the terminal covariance is at most
    /// `diag(feedback_terminal_sd)^2`. Default false (the paper's open-loop Eq. 10).
    pub feedback: bool,
    /// Terminal standard deviations bounding the closed loop's covariance on
    /// (s, s_dot, d, d_dot). Default (0.3 m, 0.3 m/s, 0.1 m, 0.1 m/s).
    pub feedback_terminal_sd: [f64; 4],
    pub process_noise: [f64; 4],
    pub cost: CostParams,
    /// The steering QPs' solver: `dense` (default), or `clarabel`, the reference it is tested
    /// against ([`crate::steering::qp`]).
    pub qp_solver: QpSolver,
}

impl Default for OursParams {
    fn default() -> Self {
        let r = RiskParams::default();
        Self {
            samples: r.samples,
            alpha: r.alpha,
            beta: 5.0,
            lambda_h: 0.5,
            gamma: 0.95,
            epsilon: 1e-5,
            horizon: r.horizon,
            lookahead: 12,
            entropy_samples: r.entropy_samples,
            cvar_limit: 10.0,
            sqp_iterations: 2,
            block: 3,
            trust_region: 1.5,
            rho_u: 0.02,
            rho_du: 0.5,
            lateral_accel_max: 2.5,
            speed_gain: 1.0,
            use_cvar: true,
            flat: false,
            commit: false,
            commit_margin: 0.15,
            probe_manoeuvres: false,
            feedback: false,
            feedback_terminal_sd: [0.3, 0.3, 0.1, 0.1],
            process_noise: r.process_noise,
            cost: r.cost,
            qp_solver: QpSolver::Dense,
        }
    }
}

impl OursParams {
    /// The `ours-noprobe` ablation of these parameters.
    pub fn no_probe(self) -> Self {
        Self {
            lambda_h: 0.0,
            ..self
        }
    }
    /// The `ours-nocvar` ablation of these parameters.
    pub fn no_cvar(self) -> Self {
        Self {
            use_cvar: false,
            ..self
        }
    }
    /// The `ours-flat` ablation of these parameters.
    pub fn flat(self) -> Self {
        Self { flat: true, ..self }
    }

    /// Checks every field's range; the message names the field, the value and what is allowed.
    pub fn validate(&self) -> Result<(), FieldError> {
        let e = |f: &str, v: String, a: &str| Err(FieldError::new(format!("ours.{f}"), v, a));
        let pos = |f: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                e(f, v.to_string(), "must be a finite number > 0")
            }
        };
        let nonneg = |f: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                e(f, v.to_string(), "must be a finite number >= 0")
            }
        };
        nonneg("beta", self.beta)?;
        nonneg("lambda_h", self.lambda_h)?;
        if !(0.0..=1.0).contains(&self.gamma) {
            return e("gamma", self.gamma.to_string(), "must be in [0, 1]");
        }
        if !(self.epsilon >= 0.0 && self.epsilon < 1.0) {
            return e("epsilon", self.epsilon.to_string(), "must be in [0, 1)");
        }
        pos("cvar_limit", self.cvar_limit)?;
        if self.sqp_iterations == 0 || self.sqp_iterations > 20 {
            return e(
                "sqp_iterations",
                self.sqp_iterations.to_string(),
                "must be in [1, 20]",
            );
        }
        if self.block == 0 || self.block > self.horizon {
            return e("block", self.block.to_string(), "must be in [1, horizon]");
        }
        pos("trust_region", self.trust_region)?;
        nonneg("rho_u", self.rho_u)?;
        nonneg("rho_du", self.rho_du)?;
        if self.rho_u + self.rho_du <= 0.0 {
            return e(
                "rho_u",
                self.rho_u.to_string(),
                "rho_u and rho_du must not both be 0 (the QP needs a strictly convex objective)",
            );
        }
        pos("lateral_accel_max", self.lateral_accel_max)?;
        nonneg("speed_gain", self.speed_gain)?;
        if self
            .feedback_terminal_sd
            .iter()
            .any(|x| !(x.is_finite() && *x > 0.0))
        {
            return e(
                "feedback_terminal_sd",
                format!("{:?}", self.feedback_terminal_sd),
                "must be finite standard deviations > 0",
            );
        }
        if !(0.0..=1.0).contains(&self.commit_margin) {
            return e(
                "commit_margin",
                self.commit_margin.to_string(),
                "must be in [0, 1]",
            );
        }
        self.risk().validate().map_err(|mut e| {
            // The planner file's names for the evaluator's fields.
            match e.field.as_str() {
                "entropy_lookahead" => e.field = "lookahead".into(),
                "entropy_block" => e.field = "block".into(),
                _ => {}
            }
            e.within("ours")
        })
    }

    /// The evaluator parameters this planner uses.
    pub fn risk(&self) -> RiskParams {
        RiskParams {
            samples: self.samples,
            alpha: self.alpha,
            horizon: self.horizon,
            process_noise: self.process_noise,
            entropy_lookahead: self.lookahead,
            // The QP holds its controls over the same blocks: the E[H] gradient is exact in
            // the QP's own variables.
            entropy_block: self.block,
            entropy_samples: self.entropy_samples,
            cost: self.cost,
        }
    }
}

/// Per-step timing split (seconds), for `beliefsteer bench planner`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepTiming {
    pub evaluation: f64,
    pub qp: f64,
    pub total: f64,
}

/// The `ours` planner.
pub struct OursPlanner {
    name: String,
    params: OursParams,
    library: ModeLibrary,
    /// Where each diagnostic sits (from the library's shape).
    slots: Slots,
    /// Where the evaluator runs.
    backend: Backend,
    /// The evaluator's model (set by `reset`): its interaction geometry, dt and sensor noise
    /// are also the planner's.
    model: Option<CpuEvaluator>,
    /// The evaluator of `model` on `backend` (set by `reset`), or why it could not be made.
    evaluator: Option<Result<Box<dyn Evaluator>, String>>,
    /// What the shared MPC core needs of the scenario (set by `reset`).
    setting: Option<Setting>,
    tracker: BeliefTracker,
    /// Where the intents' weights come from (the planner file's `intents`).
    intents: IntentReader,
    qps: Vec<SteeringQp>,
    plans: Vec<Vec<PathControl>>,
    trust: Vec<f64>,
    mixed: Vec<PathControl>,
    last_control: PathControl,
    side: Option<Place>,
    places: Vec<Option<Place>>,
    cruise_speed: f64,
    limits: crate::vehicle::EgoLimits,
    seed: u64,
    trial: u32,
    /// Whether the episode is traced ([`PlannerContext::traced`]): only then is each mode's
    /// last QP solved a second time, without the probing term, for `probe_du0`.
    traced: bool,
    /// Timing of the last step.
    pub timing: StepTiming,
    /// The feedback gains and the status of the SDP that gave them, per dt (cached: the
    /// problem depends only on dt, the horizon and the process noise).
    feedback: Option<FeedbackCache>,
}

/// The SDP's feedback gains for one dt (None when the SDP was not solved) and its status.
#[derive(Debug, Clone)]
struct FeedbackCache {
    dt: f64,
    gains: Option<Vec<[[f64; 4]; 2]>>,
    /// clarabel's status (or the error).
    status: String,
}

/// The covariance-steering problem of the ego's path-frame model: Sigma_0 = 1e-6 I (the state
/// is known), W from the process noise (one disturbance per axis), terminal covariance bounded
/// by `diag(terminal_sd)^2`, cost `sum tr(R Y_k)` with R = I (feedback effort), Q = 0; the mean
/// part is trivial (mu = 0) since the plan is the QP's business.
pub fn feedback_problem(
    dt: f64,
    horizon: usize,
    process_noise: [f64; 4],
    terminal_sd: [f64; 4],
) -> crate::steering::covsteer::CovSteerProblem {
    use nalgebra::{DMatrix, DVector};
    let model = crate::vehicle::LinearPathModel::exact(dt);
    let a = DMatrix::from_fn(4, 4, |r, c| model.a[(r, c)]);
    let b = DMatrix::from_fn(4, 2, |r, c| model.b[(r, c)]);
    let pn = process_noise;
    let d = DMatrix::from_row_slice(4, 2, &[pn[0], 0.0, pn[1], 0.0, 0.0, pn[2], 0.0, pn[3]]);
    crate::steering::covsteer::CovSteerProblem {
        a,
        b,
        d,
        sigma0: DMatrix::identity(4, 4) * 1e-6,
        sigma_n: DMatrix::from_diagonal(&DVector::from_iterator(
            4,
            terminal_sd.iter().map(|x| x * x),
        )),
        mu0: DVector::zeros(4),
        mu_n: DVector::zeros(4),
        q: DMatrix::zeros(4, 4),
        r: DMatrix::identity(2, 2),
        horizon,
        terminal: crate::steering::covsteer::Terminal::Bound,
    }
}

impl OursPlanner {
    /// `name` is what records call it (`ours`, `ours-noprobe`, ...). It evaluates on the CPU;
    /// see [`OursPlanner::with_backend`].
    pub fn new(name: &str, params: OursParams, library: ModeLibrary) -> Self {
        let library = if params.flat {
            library.flattened()
        } else {
            library
        };
        let tracker = BeliefTracker::new(&library);
        Self {
            name: name.to_string(),
            params,
            slots: Slots::of(&library),
            library,
            backend: Backend::Reference,
            model: None,
            evaluator: None,
            setting: None,
            tracker,
            intents: IntentReader::default(),
            qps: Vec::new(),
            plans: Vec::new(),
            trust: Vec::new(),
            mixed: Vec::new(),
            last_control: PathControl::default(),
            side: None,
            places: Vec::new(),
            cruise_speed: 0.0,
            limits: crate::vehicle::EgoLimits {
                accel_min: -6.0,
                accel_max: 3.0,
                yaw_rate_max: 0.6,
                speed_max: 20.0,
            },
            seed: 0,
            trial: 0,
            traced: false,
            timing: StepTiming::default(),
            feedback: None,
        }
    }

    /// Discards the evaluator that [`Planner::reset`] made, as if the backend had refused to
    /// make one with the error `why`: what the tests of the fallback use.
    #[doc(hidden)]
    pub fn refuse_evaluator(&mut self, why: &str) {
        self.evaluator = Some(Err(why.to_string()));
    }

    /// The same planner evaluating on `backend` (the CPU reference by default). The evaluator
    /// is made at every [`Planner::reset`]; if that fails, every step falls back (braking in
    /// its lane) with the error as the reason.
    /// The same planner with its intents weighted by `policy`'s belief (`None`: the mode
    /// library's own update, the default of `new`); [`super::PlannerKind::build_on`] passes the
    /// planner file's `intents` ([`super::intent`]).
    pub fn with_intents(mut self, policy: Option<crate::belief::policy::PolicyLibrary>) -> Self {
        self.intents = IntentReader::new(policy);
        self
    }

    pub fn with_backend(mut self, backend: Backend) -> Self {
        self.backend = backend;
        self.evaluator = None;
        self
    }

    /// The backend the planner evaluates on.
    pub fn backend(&self) -> &Backend {
        &self.backend
    }

    /// The status of the feedback SDP (`None` unless `feedback` is on and an episode was reset).
    pub fn feedback_status(&self) -> Option<&str> {
        self.feedback.as_ref().map(|f| f.status.as_str())
    }

    /// The current belief.
    pub fn belief(&self) -> &HierarchicalBelief {
        &self.tracker.belief
    }

    fn fallback(&self, xi: &PathState, lane_d: f64, why: String) -> Plan {
        mpc::fallback(xi, lane_d, &self.limits, self.params.lateral_accel_max, why)
    }

    /// The mode's target `mu*`, its precision `Sigma*^-1` and its side (module docs; the rule
    /// of the shared core, [`mpc::mode_target`], for a planner that mixes its modes' plans).
    fn target(
        &self,
        mode: usize,
        xi: &PathState,
        hs: f64,
        hv: f64,
        plan: &[PathControl],
    ) -> ([f64; 4], [f64; 4], Place) {
        let setting = self.setting.as_ref().expect("reset before plan");
        let m = self.library.modes().nth(mode).expect("mode index");
        let (target, place) = mpc::mode_target(
            &self.library,
            mode,
            setting,
            self.tracker.target_mean(&self.library, mode),
            self.cruise_speed,
            xi,
            hs,
            hv,
            plan,
            TargetRule::Mixture,
        );
        (target, mpc::target_precision(m), place)
    }
}

impl Planner for OursPlanner {
    fn name(&self) -> &str {
        &self.name
    }

    fn diagnostic_names(&self) -> Vec<String> {
        self.slots.names(&self.library)
    }

    fn reset(&mut self, ctx: &PlannerContext<'_>) {
        let sc = ctx.scenario;
        let p = self.params;
        self.setting = Some(Setting::of(sc));
        self.limits = sc.limits;
        self.seed = ctx.seed;
        self.trial = ctx.trial;
        self.traced = ctx.traced;
        let mut model = CpuEvaluator::for_scenario(sc, p.risk(), self.library.clone(), p.gamma);
        if p.feedback {
            if self.feedback.as_ref().is_none_or(|f| f.dt != sc.dt) {
                let problem =
                    feedback_problem(sc.dt, p.horizon, p.process_noise, p.feedback_terminal_sd);
                self.feedback = Some(match crate::steering::covsteer::solve(&problem) {
                    Ok(sol) if sol.is_solved() => {
                        let gains = sol
                            .gains
                            .iter()
                            .map(|k| std::array::from_fn(|r| std::array::from_fn(|c| k[(r, c)])))
                            .collect();
                        FeedbackCache {
                            dt: sc.dt,
                            gains: Some(gains),
                            status: sol.status.clone(),
                        }
                    }
                    Ok(sol) => FeedbackCache {
                        dt: sc.dt,
                        gains: None,
                        status: sol.status.clone(),
                    },
                    Err(e) => FeedbackCache {
                        dt: sc.dt,
                        gains: None,
                        status: e.to_string(),
                    },
                });
            }
            if let Some(FeedbackCache { gains, .. }) = self.feedback.as_ref() {
                model.feedback = gains.clone();
            }
        }
        // The evaluator is made from the finished model (feedback gains included).
        self.evaluator = Some(
            self.backend
                .evaluator(model.clone())
                .map_err(|e| e.to_string()),
        );
        self.model = Some(model);
        self.tracker = BeliefTracker::new(&self.library);
        self.intents.reset(sc);
        let nm = self.library.num_modes();
        // Fresh solver state every episode (the scenario's dt is built into the QPs).
        self.qps = self
            .library
            .modes()
            .map(|m| {
                mpc::mode_qp(
                    m,
                    p.horizon,
                    sc.dt,
                    p.rho_u,
                    p.rho_du,
                    p.beta,
                    p.block,
                    0,
                    p.qp_solver,
                )
            })
            .collect();
        self.plans = vec![vec![PathControl::default(); p.horizon]; nm];
        self.trust = vec![p.trust_region; nm];
        self.mixed = vec![PathControl::default(); p.horizon];
        self.last_control = PathControl::default();
        self.side = None;
        self.places = vec![None; nm];
    }

    fn plan(&mut self, obs: &Observation<'_>, diag: &mut [f64]) -> Plan {
        let started = std::time::Instant::now();
        let xi = obs.ego_path;
        let lane_d = self.setting.as_ref().map_or(0.0, |s| s.lane_d(&xi));
        // The evaluator and its model are lent to the steps below (and put back at the end).
        let (evaluator, model) = match (self.evaluator.take(), self.model.take()) {
            (Some(Ok(ev)), Some(model)) => (ev, model),
            (Some(Err(why)), model) => {
                let plan = self.fallback(&xi, lane_d, format!("no evaluator: {why}"));
                self.evaluator = Some(Err(why));
                self.model = model;
                return plan;
            }
            (ev, model) => {
                self.evaluator = ev;
                self.model = model;
                return self.fallback(&xi, lane_d, "planner used before reset".into());
            }
        };
        let plan = match obs.others.first() {
            None => self.fallback(&xi, lane_d, "no interacting vehicle observed".into()),
            Some(h) => self.step(obs, h, evaluator.as_ref(), &model, lane_d, started, diag),
        };
        self.evaluator = Some(Ok(evaluator));
        self.model = Some(model);
        plan
    }
}

/// Where each of `ours`' diagnostics sits among its trace columns: the layout is written once,
/// here, and both the names ([`Slots::names`]) and the values ([`Diagnostics::write`]) follow
/// it.
#[derive(Debug, Clone, Copy)]
struct Slots {
    /// `pi_<intent>`, one per intent.
    pi: usize,
    /// `w_<intent>_<mode>`, one per mode.
    w: usize,
    entropy: usize,
    expected_entropy: usize,
    /// `cvar_<intent>_<mode>`, one per mode.
    cvar: usize,
    cvar_mixed_max: usize,
    slack_max: usize,
    active_modes: usize,
    qp_failures: usize,
    effort: usize,
    eval_ms: usize,
    qp_ms: usize,
    cvar_excess_max: usize,
    feedback_active: usize,
    probe_du0_s: usize,
    probe_du0_d: usize,
    probe_choice: usize,
    len: usize,
}

impl Slots {
    fn of(library: &ModeLibrary) -> Self {
        let (ni, nm) = (library.intents.len(), library.num_modes());
        let w = ni;
        let entropy = w + nm;
        let cvar = entropy + 2;
        let after = cvar + nm;
        Self {
            pi: 0,
            w,
            entropy,
            expected_entropy: entropy + 1,
            cvar,
            cvar_mixed_max: after,
            slack_max: after + 1,
            active_modes: after + 2,
            qp_failures: after + 3,
            effort: after + 4,
            eval_ms: after + 5,
            qp_ms: after + 6,
            cvar_excess_max: after + 7,
            feedback_active: after + 8,
            probe_du0_s: after + 9,
            probe_du0_d: after + 10,
            probe_choice: after + 11,
            len: after + 12,
        }
    }

    fn names(&self, library: &ModeLibrary) -> Vec<String> {
        let mut names = vec![String::new(); self.len];
        for (i, intent) in library.intents.iter().enumerate() {
            names[self.pi + i] = super::diagnostic::intent(&intent.name);
        }
        for (j, (i, m)) in library
            .intents
            .iter()
            .flat_map(|i| i.modes.iter().map(move |m| (i, m)))
            .enumerate()
        {
            names[self.w + j] = format!("w_{}_{}", i.name, m.name);
            names[self.cvar + j] = format!("cvar_{}_{}", i.name, m.name);
        }
        for (slot, name) in [
            (self.entropy, super::diagnostic::ENTROPY),
            (self.expected_entropy, "expected_entropy"),
            (self.cvar_mixed_max, "cvar_mixed_max"),
            (self.slack_max, "slack_max"),
            (self.active_modes, "active_modes"),
            (self.qp_failures, super::diagnostic::QP_FAILURES),
            (self.effort, "effort"),
            (self.eval_ms, "eval_ms"),
            (self.qp_ms, "qp_ms"),
            (self.cvar_excess_max, "cvar_excess_max"),
            (self.feedback_active, "feedback_active"),
            (self.probe_du0_s, "probe_du0_s"),
            (self.probe_du0_d, "probe_du0_d"),
            (self.probe_choice, "probe_choice"),
        ] {
            names[slot] = name.to_string();
        }
        names
    }
}

/// What one step reports (NaN where a value does not apply), by name.
#[derive(Debug, Clone)]
struct Diagnostics {
    pi: Vec<f64>,
    w: Vec<f64>,
    entropy: f64,
    /// `E[H]` at the mixed modes' final plans, their weighted mean (NaN without probing).
    expected_entropy: f64,
    /// `(mode, CVaR)` of every active mode's final plan.
    cvar: Vec<(usize, f64)>,
    cvar_mixed_max: f64,
    slack_max: f64,
    active_modes: f64,
    qp_failures: f64,
    /// `|u0|` of the applied control.
    effort: f64,
    eval_ms: f64,
    qp_ms: f64,
    /// The realised violation of Eq. 11 by the plans that are mixed (the linearised constraint
    /// can be met by a plan whose true CVaR is above the limit): recorded, not hidden.
    cvar_excess_max: f64,
    feedback_active: f64,
    /// The change of the applied `u_0` (a_s, a_d) that the probing term caused: the mixed
    /// weighted mean of each mode's final QP solved with and without it (NaN without probing).
    probe_du0_s: f64,
    probe_du0_d: f64,
    /// With `probe_manoeuvres`: the probe the SCP started from (0 hold, 1 creep, 2 press,
    /// 3 brake), -1 when the warm start scored best; NaN otherwise.
    probe_choice: f64,
}

impl Diagnostics {
    fn write(&self, s: &Slots, out: &mut [f64]) {
        out[s.pi..s.pi + self.pi.len()].copy_from_slice(&self.pi);
        out[s.w..s.w + self.w.len()].copy_from_slice(&self.w);
        out[s.entropy] = self.entropy;
        out[s.expected_entropy] = self.expected_entropy;
        for &(m, c) in &self.cvar {
            out[s.cvar + m] = c;
        }
        out[s.cvar_mixed_max] = self.cvar_mixed_max;
        out[s.slack_max] = self.slack_max;
        out[s.active_modes] = self.active_modes;
        out[s.qp_failures] = self.qp_failures;
        out[s.effort] = self.effort;
        out[s.eval_ms] = self.eval_ms;
        out[s.qp_ms] = self.qp_ms;
        out[s.cvar_excess_max] = self.cvar_excess_max;
        out[s.feedback_active] = self.feedback_active;
        out[s.probe_du0_s] = self.probe_du0_s;
        out[s.probe_du0_d] = self.probe_du0_d;
        out[s.probe_choice] = self.probe_choice;
    }
}

/// Steps 1 to 3 of Algorithm 2: the belief after this step's observation, and the mode weights.
struct Weighted {
    pi: Vec<f64>,
    w: Vec<f64>,
    omega: Vec<f64>,
    /// Modes with `omega_ik > epsilon`.
    active: Vec<usize>,
    snapshot: Snapshot,
}

/// The outcome of step 4 for every mode.
struct Solved {
    /// CVaR evaluations of the active modes' plans (in `active` order); a plan accepted in the
    /// last iteration has no CVaR gradient (nothing reads it after the last QP).
    evals: Vec<Evaluation>,
    /// Whether the mode's plan came from a successful solve.
    ok: Vec<bool>,
    failures: u32,
    slack_max: f64,
    /// Per mode, what the probing term did to the first control of its last QP: the solution's
    /// `u_0` with the term less the solution's `u_0` without it, both solved from the same plan,
    /// CVaR linearisation and trust region (`None` without probing or where a solve failed).
    probe_du0: Vec<Option<PathControl>>,
}

/// The discrete probe manoeuvres' longitudinal accelerations (m/s^2), held for 1 s: hold,
/// creep, press, brake to yield (planner option `probe_manoeuvres`).
const PROBES: [f64; 4] = [0.0, 0.5, 2.0, -2.0];

/// What every steering-QP solve and merit of a step shares.
struct StepQp {
    xi: PathState,
    u_prev: PathControl,
    bounds: (f64, f64, f64),
    use_cvar: bool,
    cvar_limit: f64,
    beta: f64,
}

impl StepQp {
    /// A mode's merit of plan `u` whose CVaR is `cvar`: `J_influence + beta max(0, CVaR -
    /// J_bar)` (the CVaR term only with the constraint in use).
    fn merit(&self, qp: &SteeringQp, target: &[f64; 4], u: &[PathControl], cvar: f64) -> f64 {
        let c = if self.use_cvar {
            self.beta * (cvar - self.cvar_limit).max(0.0)
        } else {
            0.0
        };
        qp.influence_cost(&self.xi, target, &self.u_prev, u) + c
    }

    /// A mode's QP data at its plan `nominal`, with that plan's CVaR evaluation `e`.
    fn data<'a>(
        &self,
        target: [f64; 4],
        nominal: &'a [PathControl],
        e: &'a Evaluation,
        probe_grad: Option<&'a [PathControl]>,
        trust_region: f64,
    ) -> QpData<'a> {
        QpData {
            xi0: self.xi,
            target,
            u_prev: self.u_prev,
            nominal,
            cvar: self.use_cvar.then_some((e.cvar, e.cvar_grad.as_slice())),
            cvar_limit: self.cvar_limit,
            probe_grad,
            bounds: self.bounds,
            trust_region,
        }
    }
}

/// Seconds spent evaluating and solving in a step.
#[derive(Default)]
struct Clock {
    eval: f64,
    qp: f64,
}

impl OursPlanner {
    /// One MPC step: Algorithm 2's steps, in order.
    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        obs: &Observation<'_>,
        h: &super::ObservedVehicle,
        ev: &dyn Evaluator,
        model: &CpuEvaluator,
        lane_d: f64,
        started: std::time::Instant,
        diag: &mut [f64],
    ) -> Plan {
        let xi = obs.ego_path;
        let mut clock = Clock::default();
        let weighted = self.update_belief_and_weight_modes(obs, h, model);
        let (seed, trial) = (self.seed, self.trial);
        let key = move |request: u32| RequestKey {
            seed,
            trial,
            step: obs.step,
            request,
        };
        self.warm_start(&weighted.active);
        let probing = self.params.lambda_h > 0.0;
        let (targets, changed) = self.mode_targets(&xi, h, &weighted);
        let probe_choice = if probing && self.params.probe_manoeuvres {
            self.offer_probes(ev, &weighted, &targets, &key, &mut clock)
        } else {
            None
        };
        let solved =
            self.evaluate_and_solve(obs, ev, &weighted, &targets, &changed, &key, &mut clock);
        let (mixed, total, probe_du0, expected_entropy) = self.mix(&weighted, &targets, &solved);
        let mut d = self.diagnostics(&weighted, &solved, model);
        if let Some(du) = probe_du0 {
            d.probe_du0_s = du.a_s;
            d.probe_du0_d = du.a_d;
        }
        d.expected_entropy = expected_entropy;
        if probing && self.params.probe_manoeuvres {
            d.probe_choice = probe_choice.map_or(-1.0, |c| c as f64);
        }
        if total <= 0.0 {
            d.eval_ms = 1e3 * clock.eval;
            d.qp_ms = 1e3 * clock.qp;
            let plan = self.fallback(
                &xi,
                lane_d,
                format!(
                    "no mode's steering QP succeeded ({} failures)",
                    solved.failures
                ),
            );
            d.effort = plan.control.a_s.hypot(plan.control.a_d);
            d.write(&self.slots, diag);
            self.last_control = plan.control;
            return plan;
        }
        let u0 = self.apply_mix(mixed, total);
        d.effort = u0.a_s.hypot(u0.a_d);
        d.eval_ms = 1e3 * clock.eval;
        d.qp_ms = 1e3 * clock.qp;
        d.write(&self.slots, diag);
        self.timing = StepTiming {
            evaluation: clock.eval,
            qp: clock.qp,
            total: started.elapsed().as_secs_f64(),
        };
        Plan {
            control: u0,
            status: PlanStatus::Nominal,
        }
    }

    /// Steps 1 to 3: observe the human, update the belief by Algorithm 1 (its intents then
    /// weighted by the policy belief, if the planner has one), weight the modes
    /// `omega_ik = pi_i w_ik` and keep those above epsilon.
    fn update_belief_and_weight_modes(
        &mut self,
        obs: &Observation<'_>,
        h: &super::ObservedVehicle,
        model: &CpuEvaluator,
    ) -> Weighted {
        let xi = obs.ego_path;
        let p = self.params;
        if obs.step == 0 {
            self.cruise_speed = (xi.s_dot + p.speed_gain).min(self.limits.speed_max);
        }
        // A refused observation (non-finite) keeps the belief as it was.
        let _ = self.tracker.observe(
            &self.library,
            &model.interaction,
            &xi,
            h.s,
            h.v,
            model.dt,
            model.sensor_velocity_sd,
            p.gamma,
        );
        self.intents.observe(obs, &mut self.tracker.belief);
        let belief = &self.tracker.belief;
        let pi = belief.pi();
        let w: Vec<f64> = (0..belief.num_intents())
            .flat_map(|i| belief.w(i))
            .collect();
        let omega = belief.omega();
        let active: Vec<usize> = (0..omega.len()).filter(|&m| omega[m] > p.epsilon).collect();
        let snapshot = Snapshot {
            ego: xi,
            human_s: h.s,
            human_v: h.v,
            human_v_ref: self.tracker.v_ref,
            pi: pi.clone(),
            w: w.clone(),
            filters: self.tracker.filters.clone(),
        };
        Weighted {
            pi,
            w,
            omega,
            active,
            snapshot,
        }
    }

    /// Warm starts: every active mode's plan and the mixed plan shifted by one step.
    fn warm_start(&mut self, active: &[usize]) {
        for m in active {
            self.plans[*m] = mpc::shift(&self.plans[*m]);
        }
        self.mixed = mpc::shift(&self.mixed);
    }

    /// Every active mode's target (J_influence); a mode whose target changed sides since the
    /// last step starts again from the warm-start mixed plan (its own plan went the other way).
    #[allow(clippy::type_complexity)]
    fn mode_targets(
        &mut self,
        xi: &PathState,
        h: &super::ObservedVehicle,
        weighted: &Weighted,
    ) -> (Vec<([f64; 4], [f64; 4], Place)>, Vec<bool>) {
        let n = weighted.omega.len();
        let targets: Vec<([f64; 4], [f64; 4], Place)> = (0..n)
            .map(|m| {
                if weighted.active.contains(&m) {
                    self.target(m, xi, h.s, h.v, &self.plans[m])
                } else {
                    ([0.0; 4], [0.0; 4], Place::Behind)
                }
            })
            .collect();
        let mut changed = vec![false; n];
        for &m in &weighted.active {
            if self.places[m].is_some_and(|p| p != targets[m].2) {
                changed[m] = true;
                self.plans[m] = self.mixed.clone();
                self.trust[m] = self.params.trust_region;
            }
            self.places[m] = Some(targets[m].2);
        }
        (targets, changed)
    }

    /// What the step's solves and merits share, at the ego's state `xi`.
    fn step_qp(&self, xi: PathState) -> StepQp {
        let p = self.params;
        StepQp {
            xi,
            u_prev: self.last_control,
            bounds: (
                self.limits.accel_min,
                self.limits.accel_max,
                p.lateral_accel_max,
            ),
            use_cvar: p.use_cvar,
            cvar_limit: p.cvar_limit,
            beta: p.beta,
        }
    }

    /// The discrete probe manoeuvres (planner option `probe_manoeuvres`): hold, creep, press and
    /// brake (`PROBES`, held for 1 s, then hold; the warm start's lateral plan), scored with the
    /// warm-start mixed plan by `lambda_H E[H] + sum_m omega_m (J_influence_m + beta
    /// max(0, CVaR_m - J_bar)) / sum_m omega_m` over the active modes, with every CVaR and `E[H]`
    /// in one batch. When a probe scores
    /// better than the warm start, every active mode's SCP starts from it. Returns the chosen
    /// probe's index in `PROBES` (`None` when the warm start scored best).
    fn offer_probes(
        &mut self,
        ev: &dyn Evaluator,
        weighted: &Weighted,
        targets: &[([f64; 4], [f64; 4], Place)],
        key: &dyn Fn(u32) -> RequestKey,
        clock: &mut Clock,
    ) -> Option<usize> {
        let p = self.params;
        let (lo, hi) = (self.limits.accel_min, self.limits.accel_max);
        let steps = (1.0 / self.setting.as_ref().map_or(0.1, |s| s.dt)).round() as usize;
        let mut plans: Vec<Vec<PathControl>> = vec![self.mixed.clone()];
        plans.extend(PROBES.iter().map(|&a| {
            self.mixed
                .iter()
                .enumerate()
                .map(|(t, u)| PathControl {
                    a_s: if t < steps { a.clamp(lo, hi) } else { 0.0 },
                    a_d: u.a_d,
                })
                .collect()
        }));
        let active = &weighted.active;
        let nm = weighted.omega.len() as u32;
        // Request ids past the step's own (modes 0..nm; nm, which the warm start's probing
        // request once had, stays unused so that the probes keep their draws).
        let id = |c: usize, m: u32| nm + 1 + (c as u32) * (nm + 1) + m;
        let mut reqs: Vec<Request<'_>> = Vec::new();
        for (c, u) in plans.iter().enumerate() {
            for &m in active {
                reqs.push(Request {
                    snapshot: &weighted.snapshot,
                    mode: m,
                    controls: u,
                    key: key(id(c, m as u32)),
                    // The probes are scored, never differentiated.
                    cvar: if p.use_cvar { Cvar::Value } else { Cvar::Off },
                    entropy: Entropy::Off,
                });
            }
            reqs.push(Request {
                snapshot: &weighted.snapshot,
                mode: 0,
                controls: u,
                key: key(id(c, nm)),
                cvar: Cvar::Off,
                entropy: Entropy::Value,
            });
        }
        let t0 = std::time::Instant::now();
        let mut out = Vec::with_capacity(reqs.len());
        ev.evaluate(&reqs, &mut out);
        clock.eval += t0.elapsed().as_secs_f64();
        let shared = self.step_qp(weighted.snapshot.ego);
        let weight: f64 = active.iter().map(|&m| weighted.omega[m]).sum();
        let mut k = 0;
        let mut scores = Vec::with_capacity(plans.len());
        for u in &plans {
            let mut s = 0.0;
            for &m in active {
                s += weighted.omega[m] * shared.merit(&self.qps[m], &targets[m].0, u, out[k].cvar);
                k += 1;
            }
            let h = out[k].expected_entropy;
            k += 1;
            scores.push(p.lambda_h * h + s / weight.max(f64::MIN_POSITIVE));
        }
        let best = (1..plans.len())
            .filter(|&c| scores[c].is_finite())
            .min_by(|&a, &b| scores[a].total_cmp(&scores[b]))?;
        if scores[0].is_nan() || scores[best] >= scores[0] {
            return None;
        }
        for &m in active {
            self.plans[m] = plans[best].clone();
        }
        Some(best - 1)
    }

    /// Step 4: sequential convex programming over every active mode's steering QP. Each
    /// iteration evaluates CVaR and its gradient (and with probing `E[H]`) at every mode's plan
    /// in one batch, solves every QP, and accepts a mode's candidate when its merit does not
    /// increase (otherwise halves its trust region). `E[H]`'s gradient is evaluated once per
    /// step, at each mode's warm start; its value at every candidate, for the merit. The last
    /// iteration's candidates (and, without the CVaR constraint, every plan) are evaluated
    /// without the CVaR gradient, which no QP reads (the same values, bit for bit). In a traced
    /// episode the last QP of each mode is also solved without the probing term, from the same
    /// data, for the trace.
    #[allow(clippy::too_many_arguments)]
    fn evaluate_and_solve(
        &mut self,
        obs: &Observation<'_>,
        ev: &dyn Evaluator,
        weighted: &Weighted,
        targets: &[([f64; 4], [f64; 4], Place)],
        changed: &[bool],
        key: &dyn Fn(u32) -> RequestKey,
        clock: &mut Clock,
    ) -> Solved {
        let p = self.params;
        let xi = obs.ego_path;
        let active = &weighted.active;
        let probing = p.lambda_h > 0.0;
        // CVaR at every active mode's plan (with its gradient where a QP will read it), and `E[H]`
        // as asked with probing.
        let evaluate = |plans: &[Vec<PathControl>],
                        cvar: Cvar,
                        entropy: Entropy,
                        out: &mut Vec<Evaluation>| {
            let entropy = if probing { entropy } else { Entropy::Off };
            let reqs: Vec<Request<'_>> = active
                .iter()
                .map(|&m| Request {
                    snapshot: &weighted.snapshot,
                    mode: m,
                    controls: &plans[m],
                    key: key(m as u32),
                    cvar,
                    entropy,
                })
                .collect();
            ev.evaluate(&reqs, out);
        };
        // The probing term `lambda_H grad E[H]` at the plan an evaluation was made at.
        let probe_grad = |e: &Evaluation| -> Option<Vec<PathControl>> {
            probing.then(|| {
                e.entropy_grad
                    .iter()
                    .map(|g| PathControl {
                        a_s: p.lambda_h * g.a_s,
                        a_d: p.lambda_h * g.a_d,
                    })
                    .collect()
            })
        };
        let shared = self.step_qp(xi);
        // The acceptance merit: the mode's merit plus `lambda_H E[H]` with probing.
        let merit = |qp: &SteeringQp, m: usize, u: &[PathControl], e: &Evaluation| {
            let h = if probing {
                p.lambda_h * e.expected_entropy
            } else {
                0.0
            };
            shared.merit(qp, &targets[m].0, u, e.cvar) + h
        };
        let n = weighted.omega.len();
        let mut evals: Vec<Evaluation> = Vec::new();
        let t0 = std::time::Instant::now();
        // Without the CVaR constraint the QP reads no CVaR gradient.
        let first = if p.use_cvar {
            Cvar::Gradient
        } else {
            Cvar::Value
        };
        evaluate(&self.plans, first, Entropy::Gradient, &mut evals);
        // Each mode's probing term, at its warm start.
        let grads: Vec<Option<Vec<PathControl>>> = evals.iter().map(probe_grad).collect();
        clock.eval += t0.elapsed().as_secs_f64();
        let mut ok = vec![false; n];
        let mut failures = 0u32;
        let mut slack_max: f64 = 0.0;
        let mut probe_du0 = vec![None; n];
        let iterations = if p.use_cvar {
            p.sqp_iterations.max(1)
        } else {
            1
        };
        for it in 0..iterations {
            let last = it + 1 == iterations;
            let t1 = std::time::Instant::now();
            let mut candidates: Vec<Option<(Vec<PathControl>, f64)>> =
                Vec::with_capacity(active.len());
            for (j, &m) in active.iter().enumerate() {
                let solve = |qp: &mut SteeringQp, probe: Option<&[PathControl]>| {
                    qp.solve(&shared.data(
                        targets[m].0,
                        &self.plans[m],
                        &evals[j],
                        probe,
                        self.trust[m],
                    ))
                };
                let sol = solve(&mut self.qps[m], grads[j].as_deref());
                if sol.status.is_ok() {
                    if last && grads[j].is_some() && self.traced {
                        // What the probing term did to this QP's first control.
                        let without = solve(&mut self.qps[m], None);
                        if without.status.is_ok() {
                            probe_du0[m] = Some(PathControl {
                                a_s: sol.u[0].a_s - without.u[0].a_s,
                                a_d: sol.u[0].a_d - without.u[0].a_d,
                            });
                        }
                    }
                    candidates.push(Some((sol.u, sol.slack)));
                } else {
                    failures += 1;
                    candidates.push(None);
                }
            }
            clock.qp += t1.elapsed().as_secs_f64();
            if !p.use_cvar {
                // Without the CVaR constraint the single iteration's solutions are taken as they
                // are (CVaR and E[H] are recorded below).
                for (j, &m) in active.iter().enumerate() {
                    if let Some((u, slack)) = &candidates[j] {
                        self.plans[m] = u.clone();
                        ok[m] = true;
                        slack_max = slack_max.max(*slack);
                    }
                }
                break;
            }
            // Evaluate the candidates in one batch and accept those that do not worsen the merit.
            let mut trial_plans = self.plans.clone();
            for (j, &m) in active.iter().enumerate() {
                if let Some((u, _)) = &candidates[j] {
                    trial_plans[m] = u.clone();
                }
            }
            let t2 = std::time::Instant::now();
            let mut cand_evals = Vec::new();
            // The last iteration's candidates are only scored: no QP reads their gradient.
            let cvar = if last { Cvar::Value } else { Cvar::Gradient };
            evaluate(&trial_plans, cvar, Entropy::Value, &mut cand_evals);
            clock.eval += t2.elapsed().as_secs_f64();
            for (j, &m) in active.iter().enumerate() {
                let Some((u, slack)) = &candidates[j] else {
                    continue;
                };
                let better = merit(&self.qps[m], m, u, &cand_evals[j])
                    <= merit(&self.qps[m], m, &self.plans[m], &evals[j]) + 1e-9;
                if better {
                    self.plans[m] = u.clone();
                    evals[j] = cand_evals[j].clone();

                    ok[m] = true;
                    slack_max = slack_max.max(*slack);
                } else {
                    self.trust[m] = (self.trust[m] * 0.5).max(0.05);
                    // The warm start itself was a solved plan at the last step (for this side).
                    ok[m] = ok[m] || (obs.step > 0 && !changed[m]);
                }
            }
        }
        if !p.use_cvar {
            // CVaR is not used, but it is recorded (and E[H] at the final plans).
            let t3 = std::time::Instant::now();
            evaluate(&self.plans, Cvar::Value, Entropy::Value, &mut evals);
            clock.eval += t3.elapsed().as_secs_f64();
        }
        for m in active {
            self.trust[*m] = (self.trust[*m] * 1.5).min(p.trust_region);
        }
        Solved {
            evals,
            ok,
            failures,
            slack_max,
            probe_du0,
        }
    }

    /// Step 5: `u_total = sum omega_ik nu_ik` over the modes whose plans came from successful
    /// solves (over the committed side's modes only with `commit = true`), the weight it
    /// was summed over (not yet divided by it), and the same weighted means of the probing term's
    /// change of `u_0` ([`Solved::probe_du0`]; `None` where no mixed mode has one) and of `E[H]`
    /// at the modes' final plans (NaN where none has one).
    fn mix(
        &mut self,
        weighted: &Weighted,
        targets: &[([f64; 4], [f64; 4], Place)],
        solved: &Solved,
    ) -> (Vec<PathControl>, f64, Option<PathControl>, f64) {
        let p = self.params;
        let (active, omega, ok) = (&weighted.active, &weighted.omega, &solved.ok);
        if p.commit {
            let mass = |place: Place| -> f64 {
                active
                    .iter()
                    .filter(|&&m| ok[m] && targets[m].2 == place)
                    .map(|&m| omega[m])
                    .sum()
            };
            let (ahead, behind) = (mass(Place::Ahead), mass(Place::Behind));
            self.side = match self.side {
                Some(Place::Ahead) if behind > ahead + p.commit_margin || ahead == 0.0 => {
                    Some(Place::Behind)
                }
                Some(Place::Behind) if ahead > behind + p.commit_margin || behind == 0.0 => {
                    Some(Place::Ahead)
                }
                Some(side) => Some(side),
                None if ahead >= behind => Some(Place::Ahead),
                None => Some(Place::Behind),
            };
        }
        let mut total = 0.0;
        let mut mixed = vec![PathControl::default(); p.horizon];
        let (mut du0, mut du0_weight) = (PathControl::default(), 0.0);
        let (mut h, mut h_weight) = (0.0, 0.0);
        for (j, &m) in active.iter().enumerate() {
            if !ok[m] || (p.commit && Some(targets[m].2) != self.side) {
                continue;
            }
            total += omega[m];
            for (a, b) in mixed.iter_mut().zip(&self.plans[m]) {
                a.a_s += omega[m] * b.a_s;
                a.a_d += omega[m] * b.a_d;
            }
            if let Some(d) = solved.probe_du0[m] {
                du0.a_s += omega[m] * d.a_s;
                du0.a_d += omega[m] * d.a_d;
                du0_weight += omega[m];
            }
            let e = solved.evals[j].expected_entropy;
            if e.is_finite() {
                h += omega[m] * e;
                h_weight += omega[m];
            }
        }
        let probe_du0 = (du0_weight > 0.0).then(|| PathControl {
            a_s: du0.a_s / du0_weight,
            a_d: du0.a_d / du0_weight,
        });
        let h = if h_weight > 0.0 {
            h / h_weight
        } else {
            f64::NAN
        };
        (mixed, total, probe_du0, h)
    }

    /// Normalises the mixed plan, keeps it as the next warm start, and returns its first
    /// control (the one applied).
    fn apply_mix(&mut self, mut mixed: Vec<PathControl>, total: f64) -> PathControl {
        for c in &mut mixed {
            c.a_s /= total;
            c.a_d /= total;
        }
        let u0 = mixed[0];
        self.mixed = mixed;
        self.last_control = u0;
        u0
    }

    /// The step's diagnostics (timing and effort are filled in by the caller).
    fn diagnostics(
        &self,
        weighted: &Weighted,
        solved: &Solved,
        model: &CpuEvaluator,
    ) -> Diagnostics {
        let p = self.params;
        let mut cvar_max: f64 = f64::NAN;
        let mut excess: f64 = 0.0;
        let mut cvar = Vec::with_capacity(weighted.active.len());
        for (j, &m) in weighted.active.iter().enumerate() {
            let c = solved.evals[j].cvar;
            cvar.push((m, c));
            if solved.ok[m] {
                cvar_max = if cvar_max.is_nan() {
                    c
                } else {
                    cvar_max.max(c)
                };
                if p.use_cvar {
                    excess = excess.max(c - p.cvar_limit);
                }
            }
        }
        Diagnostics {
            pi: weighted.pi.clone(),
            w: weighted.w.clone(),
            entropy: self.tracker.belief.entropy(),
            expected_entropy: f64::NAN,
            cvar,
            cvar_mixed_max: cvar_max,
            slack_max: solved.slack_max,
            active_modes: weighted.active.len() as f64,
            qp_failures: f64::from(solved.failures),
            effort: f64::NAN,
            eval_ms: f64::NAN,
            qp_ms: f64::NAN,
            cvar_excess_max: excess,
            feedback_active: f64::from(u8::from(model.feedback.is_some())),
            probe_du0_s: f64::NAN,
            probe_du0_d: f64::NAN,
            probe_choice: f64::NAN,
        }
    }
}
