//! `cc-mpc`: chance-constrained MPC under multimodal uncertainty, after Ren, Ahn and Kamgarpour
//! (2022), "Chance-constrained trajectory planning with multimodal environmental uncertainty".
//!
//! **The original.** The obstacles' future positions are a Gaussian mixture (one component per
//! behaviour mode, with its probability). One trajectory is planned against all modes at once:
//! collision avoidance with every mode's prediction is a chance constraint, and the mixture's
//! chance constraint `P(collision) <= eps` is met by per-mode constraints on the linearised
//! (half-space) clearance, each turned into a deterministic constraint on the mean tightened by a
//! multiple of the clearance's standard deviation: the Gaussian quantile for a plain chance
//! constraint, or, as used here, the Gaussian CVaR factor `phi(Phi^-1(1 - eps)) / eps`, which
//! bounds the mean of the worst `eps` tail and is the tighter, convex one. The prediction is
//! passive: the planner does not reason about influencing or probing the other agent.
//!
//! **What is kept here.** The mixture is the shipped library's 9 modes, with weights
//! `omega_ik = pi_i w_ik` from the same hierarchical belief and Algorithm 1 as `ours`
//! ([`BeliefTracker`]; its intents weighted by the same policy belief, [`super::intent`]),
//! updated passively from what the ego observes; each mode's component is its Gaussian
//! prediction of the human along the ego's plan ([`predict_human`]). One MPC (the
//! steering QP of `ours`, toward the most likely mode's ego target, [`mode_target`](super::mpc::mode_target)) carries,
//! for every likely mode (`omega_ik > mode_threshold`), the linearised clearance constraint to
//! that mode's predicted mean at every `constraint_stride`-th step of the horizon, tightened by
//! `phi(Phi^-1(1 - eps)) / eps` ([`gaussian_cvar_factor`]) times the clearance's predicted
//! standard deviation (the ego's open-loop spread, Eq. 10, and the mode's), plus a deterministic
//! `margin`. With the same `eps` for every likely mode the mixture's chance of a violation is at
//! most `eps` plus the weight of the modes left out. Two sequential-convex iterations per step
//! re-linearise the clearance (and re-predict the human) around the new plan. No probing term.
//!
//! **What is simplified.** The original allocates the risk across modes and time steps inside its
//! optimisation; here it is allocated uniformly (the same `eps` per mode and step, a valid but
//! more conservative bound). The constraints are soft with a large penalty (an infeasible QP would
//! only mean braking), and the goal is the most likely mode's target rather than a task cost of
//! its own. It needs no Monte Carlo, so it ignores the evaluator backend.
//!
//! **Diagnostics** (trace columns): `pi_<intent>`, `entropy`, `goal_mode` (index of the most
//! likely mode, whose target is the goal), `goal_omega`, `likely_modes` (how many are
//! constrained), `tightening` (the factor `phi(Phi^-1(1 - eps)) / eps`), `chance_rows` (rows in
//! the last solve), `clearance_min` (the applied plan's smallest tightened clearance over the
//! likely modes, m; >= 0: every chance constraint holds at the checked steps), `slack`,
//! `qp_failures`, `qp_ms`.

use super::baseline::{
    ClearanceSpec, checked_steps, clearance_rows, ego_variance, gaussian_cvar_factor,
    predict_human, rows_needed,
};
use super::intent::IntentReader;
use super::mpc::{self, Check, Setting, fallback, mode_qp, observe, rollout, unreset_fallback};
use super::{Observation, Plan, PlanStatus, Planner, PlannerContext};
use crate::belief::BeliefTracker;
use crate::belief::modes::ModeLibrary;
use crate::steering::qp::{LinearRow, SteeringQp};
use crate::vehicle::PathControl;
use serde::{Deserialize, Serialize};

/// Parameters of `cc-mpc` (the tuned defaults, `experiments/planner.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CcMpcParams {
    /// eps, the chance constraint's risk level (the CVaR tail fraction). Default 0.05.
    pub eps: f64,
    /// Modes with `omega_ik <= mode_threshold` are left out of the constraints (the paper's
    /// epsilon is 1e-5; tuned: 0.05). Default 0.05.
    pub mode_threshold: f64,
    /// Deterministic clearance margin (m) beyond bumper contact, before tightening. Default 0.5.
    pub margin: f64,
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
    /// Penalty on the constraints' slack (per m). Default 200.
    pub slack_penalty: f64,
    /// Constraints at every this many steps of the horizon. Default 3.
    pub constraint_stride: usize,
    /// The ego's per-step process noise on (s, s_dot, d, d_dot), as the evaluator's. Default
    /// (0.02 m, 0.05 m/s, 0.01 m, 0.02 m/s).
    pub process_noise: [f64; 4],
    /// The steering QPs' solver: `dense` (default) or `clarabel` ([`crate::steering::qp::QpSolver`]).
    pub qp_solver: crate::steering::qp::QpSolver,
}

mpc_block!(CcMpcParams);

impl Default for CcMpcParams {
    fn default() -> Self {
        Self {
            eps: 0.05,
            mode_threshold: 0.05,
            margin: 0.5,
            gamma: 0.95,
            horizon: 30,
            block: 3,
            sqp_iterations: 2,
            trust_region: 1.5,
            rho_u: 0.02,
            rho_du: 0.5,
            lateral_accel_max: 2.5,
            speed_gain: 1.0,
            slack_penalty: 200.0,
            constraint_stride: 3,
            process_noise: crate::risk::RiskParams::default().process_noise,

            qp_solver: crate::steering::qp::QpSolver::Dense,
        }
    }
}

impl CcMpcParams {
    /// Checks every field's range; the message names the field (`cc-mpc.FIELD`), the value and
    /// what is allowed.
    pub fn validate(&self) -> Result<(), crate::config::FieldError> {
        let c = Check("cc-mpc");
        c.within("eps", self.eps, 0.0, 0.5, true)?;
        if !(0.0..1.0).contains(&self.mode_threshold) {
            return Err(crate::config::FieldError::new(
                "cc-mpc.mode_threshold",
                self.mode_threshold,
                "must be in [0, 1)",
            ));
        }
        c.nonneg("margin", self.margin)?;
        c.noise("process_noise", &self.process_noise)?;
        c.mpc(&self.mpc())
    }

    /// The tightening factor `phi(Phi^-1(1 - eps)) / eps`.
    pub fn tightening(&self) -> f64 {
        gaussian_cvar_factor(self.eps)
    }
}

/// The `cc-mpc` planner.
pub struct CcMpcPlanner {
    params: CcMpcParams,
    library: ModeLibrary,
    setting: Option<Setting>,
    tracker: BeliefTracker,
    /// Where the intents' weights come from (the planner file's `intents`).
    intents: IntentReader,
    qps: Vec<SteeringQp>,
    plan: Vec<PathControl>,
    ego_var: Vec<(f64, f64)>,
    last_control: PathControl,
    cruise_speed: f64,
}

impl CcMpcPlanner {
    pub fn new(params: CcMpcParams, library: ModeLibrary) -> Self {
        let tracker = BeliefTracker::new(&library);
        Self {
            params,
            library,
            setting: None,
            tracker,
            intents: IntentReader::default(),
            qps: Vec::new(),
            plan: Vec::new(),
            ego_var: Vec::new(),
            last_control: PathControl::default(),
            cruise_speed: 0.0,
        }
    }

    /// The same planner with its intents weighted by `policy`'s belief (`None`: the mode
    /// library's own update, the default of `new`); [`super::PlannerKind::build_on`] passes the
    /// planner file's `intents` ([`super::intent`]).
    pub fn with_intents(mut self, policy: Option<crate::belief::policy::PolicyLibrary>) -> Self {
        self.intents = IntentReader::new(policy);
        self
    }

    /// The current belief.
    pub fn belief(&self) -> &crate::belief::HierarchicalBelief {
        &self.tracker.belief
    }
}

diagnostic_slots! {
    mod slot {
        ENTROPY = crate::planner::diagnostic::ENTROPY,
        GOAL_MODE = "goal_mode",
        GOAL_OMEGA = "goal_omega",
        LIKELY_MODES = "likely_modes",
        TIGHTENING = "tightening",
        CHANCE_ROWS = "chance_rows",
        CLEARANCE_MIN = "clearance_min",
        SLACK = "slack",
        QP_FAILURES = crate::planner::diagnostic::QP_FAILURES,
        QP_MS = "qp_ms",
    }
}

impl Planner for CcMpcPlanner {
    fn name(&self) -> &str {
        "cc-mpc"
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
        self.tracker = BeliefTracker::new(&self.library);
        self.intents.reset(sc);
        let nm = self.library.num_modes();
        let extra = rows_needed(p.horizon, p.constraint_stride, nm);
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
        let Some(h) = obs.others.first() else {
            return fall("no interacting vehicle observed".into());
        };
        if obs.step == 0 {
            self.cruise_speed = (xi.s_dot + p.speed_gain).min(setting.limits.speed_max);
        }
        if !observe(&mut self.tracker, &self.library, &setting, h, &xi, p.gamma) {
            return fall("no valid observation of the human yet".into());
        }
        self.intents.observe(obs, &mut self.tracker.belief);
        let t0 = std::time::Instant::now();
        let belief = &self.tracker.belief;
        let pi = belief.pi();
        let omega = belief.omega();
        let (goal, goal_omega) =
            omega
                .iter()
                .copied()
                .enumerate()
                .fold(
                    (0, f64::NEG_INFINITY),
                    |a, (i, x)| if x > a.1 { (i, x) } else { a },
                );
        let likely: Vec<usize> = (0..omega.len())
            .filter(|&m| omega[m] > p.mode_threshold || m == goal)
            .collect();
        let kappa = p.tightening();
        let spec = ClearanceSpec {
            margin: p.margin,
            tightening: kappa,
        };
        let ni = pi.len();
        diag[..ni].copy_from_slice(&pi);
        let k = ni;
        diag[k + slot::ENTROPY] = belief.entropy();
        diag[k + slot::GOAL_MODE] = goal as f64;
        diag[k + slot::GOAL_OMEGA] = goal_omega;
        diag[k + slot::LIKELY_MODES] = likely.len() as f64;
        diag[k + slot::TIGHTENING] = kappa;
        self.plan = mpc::shift(&self.plan);
        let modes: Vec<_> = self.library.modes().collect();
        let bounds = (
            setting.limits.accel_min,
            setting.limits.accel_max,
            p.lateral_accel_max,
        );
        let var_s0 = setting.sensor_position_sd.powi(2);
        let predict = |plan: &[PathControl], m: usize| {
            let ego = rollout(&xi, plan, setting.dt);
            let pred = predict_human(
                modes[m],
                &self.tracker.filters[m],
                h.s,
                var_s0,
                &self.library.features,
                &setting.interaction,
                &ego,
                setting.dt,
            );
            (ego, pred)
        };
        let steps = checked_steps(p.horizon, p.constraint_stride);
        let mut rows: Vec<LinearRow> = Vec::new();
        let problem = mpc::GoalProblem {
            library: &self.library,
            goal,
            setting: &setting,
            goal_target_speed: self.tracker.target_mean(&self.library, goal),
            cruise_speed: self.cruise_speed,
            xi,
            hs: h.s,
            hv: h.v,
            u_prev: self.last_control,
            bounds,
            trust_region: p.trust_region,
            probe_grad: None,
            iterations: p.sqp_iterations,
        };
        // The chance constraints of every likely mode, linearised at the plan.
        let mut chance = |plan: &[PathControl], rows: &mut Vec<LinearRow>| {
            for &m in &likely {
                let (ego, pred) = predict(plan, m);
                clearance_rows(
                    &setting,
                    &spec,
                    &xi,
                    &ego,
                    &self.ego_var,
                    &pred,
                    &steps,
                    Some(rows),
                );
            }
        };
        let start = std::mem::take(&mut self.plan);
        let out = mpc::solve_goal(&mut self.qps[goal], &problem, start, &mut rows, &mut chance);
        let (solved, failures, slack, why) = (out.solved, out.failures, out.slack, out.why);
        self.plan = out.plan;
        // The applied plan's tightened clearance to every likely mode (>= 0: the chance
        // constraints hold at the checked steps).
        let mut clearance = f64::INFINITY;
        for &m in &likely {
            let (ego, pred) = predict(&self.plan, m);
            let c = clearance_rows(
                &setting,
                &spec,
                &xi,
                &ego,
                &self.ego_var,
                &pred,
                &steps,
                None,
            );
            clearance = clearance.min(c);
        }
        diag[k + slot::CHANCE_ROWS] = rows.len() as f64;
        diag[k + slot::CLEARANCE_MIN] = clearance;
        diag[k + slot::SLACK] = slack;
        diag[k + slot::QP_FAILURES] = f64::from(failures);
        diag[k + slot::QP_MS] = 1e3 * t0.elapsed().as_secs_f64();
        if !solved {
            let plan = fall(format!(
                "chance-constrained QP failed ({failures} failures: {why})"
            ));
            self.last_control = plan.control;
            return plan;
        }
        let u0 = self.plan[0];
        self.last_control = u0;
        Plan {
            control: u0,
            status: PlanStatus::Nominal,
        }
    }
}
