//! `ap-ih`: active probing, then influencing, after Wang, Lyu and Dolan (2023), "Active probing
//! and influencing human behaviors via autonomous agents".
//!
//! **The original.** The robot keeps a belief over a small set of hypotheses about the human's
//! internal parameters (its intent), each with a model of how the human responds to the robot.
//! While the belief is uncertain it *probes*: it picks, from a set of candidate robot actions,
//! the one whose predicted human responses under the hypotheses are the most distinguishable,
//! measured by their information radius (the generalised Jensen-Shannon divergence, weighted by
//! the belief), traded off against its task reward. Once the belief is confident it *influences*:
//! it plans for its own goal under the most likely hypothesis, using its effect on the human, with
//! safety constraints on that hypothesis' predicted motion.
//!
//! **What is kept here.** A flat belief over the intents (no motion modes: the shipped library
//! flattened to one mode per intent, [`ModeLibrary::flattened`], updated by the same
//! [`BeliefTracker`] and Algorithm 1 as `ours`, its intents weighted by the same policy belief,
//! [`super::intent`]); a discrete action set of probe maneuvers, each a longitudinal
//! acceleration `a in {-a_p, 0, +a_p}` held over a window of `W` steps, combined in the merge
//! with a lateral nudge (a critically damped lateral law toward the ramp's centre or toward
//! `probe_nudge` m, next to the lane line, where the pressure on the human is felt); for
//! each candidate, every intent's Gaussian prediction of the human's observed speed at the end of
//! the window ([`predict_human`], with the sensor noise added), and the candidate's score
//!
//! ```text
//! IR(a) - task_weight (v_ego(W) - v_cruise)^2,   IR = sum_i pi_i KL(p_i || sum_j pi_j p_j)
//! ```
//!
//! ([`information_radius`], by quadrature); a candidate is admissible only if it keeps the
//! deterministic `margin` to the most likely intent's mean prediction over the window. It probes
//! while `max_i pi_i < confidence` (and for at most `probe_time_max` s), applying the first
//! control of the best admissible candidate at each step (receding horizon), then switches to
//! influencing for good: the steering QP toward the most likely intent's ego target
//! ([`mode_target`](super::mpc::mode_target), the same targets as `ours`) with linearised clearance rows against that
//! intent's *mean* prediction with the deterministic margin (no covariance, no CVaR, no Monte
//! Carlo), two sequential-convex iterations per step. When no probe is admissible it influences
//! for that step.
//!
//! **What is simplified.** The original's human is a reward-maximising (game-theoretic) agent
//! with continuous parameters and its action set and rewards are task-specific; here the
//! hypotheses are the mode library's three intents and their responses are the linear-Gaussian
//! response models, the information radius is of the one-dimensional speed prediction at the end
//! of the window (what the belief observes), and the influencing phase is the QP shared with the
//! other planners. It needs no Monte Carlo, so it ignores the evaluator backend.
//!
//! **Diagnostics** (trace columns): `pi_<intent>`, `entropy`, `max_pi`, `probing` (1 while in the
//! probing phase), `probe` (the chosen candidate's index, NaN when influencing), `probe_a_s`,
//! `probe_d` (its acceleration and lateral target), `info_radius` (its IR, nats),
//! `clearance_min` (the influencing plan's smallest margin-adjusted clearance to the most likely
//! mean prediction, m; >= 0 keeps the margin), `slack`, `qp_failures`, `qp_ms`.

use super::baseline::{ClearanceSpec, checked_steps, clearance_rows, predict_human, rows_needed};
use super::intent::IntentReader;
use super::mpc::{self, Check, Setting, fallback, mode_qp, observe, rollout, unreset_fallback};
use super::{Observation, Plan, PlanStatus, Planner, PlannerContext};
use crate::belief::BeliefTracker;
use crate::belief::modes::ModeLibrary;
use crate::steering::qp::{LinearRow, SteeringQp};
use crate::vehicle::{PathControl, PathState};
use serde::{Deserialize, Serialize};

/// Parameters of `ap-ih` (the tuned defaults, `experiments/planner.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ApIhParams {
    /// Probing stops once `max_i pi_i` reaches this. Default 0.8.
    pub confidence: f64,
    /// W, steps a probe maneuver is held (and its response predicted). Default 10.
    pub probe_window: usize,
    /// a_p, the probes' longitudinal acceleration (m/s^2; tuned). Default 2.5.
    pub probe_accel: f64,
    /// The merge probes' lateral target next to the lane line (m from the ramp's centre).
    /// Default 1.2.
    pub probe_nudge: f64,
    /// Probing stops at this time (s) whatever the belief. Default 4.
    pub probe_time_max: f64,
    /// Weight of the task term `(v_ego(W) - v_cruise)^2` in a probe's score (nats per
    /// (m/s)^2). Default 0.01.
    pub task_weight: f64,
    /// Deterministic clearance margin (m) beyond bumper contact. Default 1.5.
    pub margin: f64,
    /// gamma, intent persistence (as `ours`). Default 0.95.
    pub gamma: f64,
    /// Influencing MPC: horizon (steps), move blocking, SCP iterations, trust region (m/s^2),
    /// effort and smoothness weights, lateral acceleration bound (m/s^2), the intersection's
    /// cruising speed above the initial speed (m/s): as `ours`. Defaults 30, 3, 2, 1.5, 0.02,
    /// 0.5, 2.5, 1.0.
    pub horizon: usize,
    pub block: usize,
    pub sqp_iterations: usize,
    pub trust_region: f64,
    pub rho_u: f64,
    pub rho_du: f64,
    pub lateral_accel_max: f64,
    pub speed_gain: f64,
    /// Penalty on the clearance rows' slack (per m). Default 200.
    pub slack_penalty: f64,
    /// Clearance rows at every this many steps of the horizon. Default 3.
    pub constraint_stride: usize,
    /// The steering QPs' solver: `dense` (default) or `clarabel` ([`crate::steering::qp::QpSolver`]).
    pub qp_solver: crate::steering::qp::QpSolver,
}

mpc_block!(ApIhParams);

impl Default for ApIhParams {
    fn default() -> Self {
        Self {
            confidence: 0.8,
            probe_window: 10,
            probe_accel: 1.5,
            probe_nudge: 1.2,
            probe_time_max: 4.0,
            task_weight: 0.01,
            margin: 1.0,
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
            qp_solver: crate::steering::qp::QpSolver::Dense,
        }
    }
}

impl ApIhParams {
    /// Checks every field's range; the message names the field (`ap-ih.FIELD`), the value and
    /// what is allowed.
    pub fn validate(&self) -> Result<(), crate::config::FieldError> {
        let c = Check("ap-ih");
        c.within("confidence", self.confidence, 0.0, 1.0, false)?;
        c.count("probe_window", self.probe_window, 1, 100, " steps")?;
        c.nonneg("probe_accel", self.probe_accel)?;
        c.nonneg("probe_nudge", self.probe_nudge)?;
        c.nonneg("probe_time_max", self.probe_time_max)?;
        c.nonneg("task_weight", self.task_weight)?;
        c.nonneg("margin", self.margin)?;
        c.mpc(&self.mpc())
    }
}

/// The information radius (generalised Jensen-Shannon divergence) of one-dimensional Gaussians
/// `N(means_i, sds_i^2)` with weights `w_i` (normalised here; zero weights drop out):
/// `sum_i w_i KL(p_i || sum_j w_j p_j)` in nats, between 0 (identical predictions) and the
/// weights' entropy (disjoint ones). Each term is integrated against its own component on a
/// uniform grid over +-8 standard deviations (161 points; the trapezoid rule is spectrally
/// accurate for Gaussian integrands), so it is accurate however far apart the components are.
pub fn information_radius(weights: &[f64], means: &[f64], sds: &[f64]) -> f64 {
    let total: f64 = weights.iter().filter(|w| **w > 0.0).sum();
    if !(total > 0.0 && total.is_finite()) {
        return 0.0;
    }
    let half_ln_tau = 0.5 * std::f64::consts::TAU.ln();
    let ln_p = |x: f64, m: f64, s: f64| -0.5 * ((x - m) / s).powi(2) - s.ln() - half_ln_tau;
    let comps: Vec<(f64, f64, f64)> = weights
        .iter()
        .zip(means)
        .zip(sds)
        .filter(|((w, _), s)| **w > 0.0 && s.is_finite() && **s > 0.0)
        .map(|((w, m), s)| (*w / total, *m, *s))
        .collect();
    const POINTS: usize = 161;
    let dz = 16.0 / (POINTS - 1) as f64;
    let mut ir = 0.0;
    for &(wk, mk, sk) in &comps {
        let mut integral = 0.0;
        for i in 0..POINTS {
            let z = -8.0 + dz * i as f64;
            let x = mk + sk * z;
            let lk = ln_p(x, mk, sk);
            let terms: Vec<f64> = comps
                .iter()
                .map(|&(w, m, s)| w.ln() + ln_p(x, m, s))
                .collect();
            let top = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let ln_mix = top + terms.iter().map(|t| (t - top).exp()).sum::<f64>().ln();
            let weight = (-0.5 * z * z).exp() / std::f64::consts::TAU.sqrt()
                * dz
                * if i == 0 || i == POINTS - 1 { 0.5 } else { 1.0 };
            integral += weight * (lk - ln_mix);
        }
        ir += wk * integral;
    }
    ir.max(0.0)
}

/// A probe candidate's evaluation.
#[derive(Debug, Clone)]
struct Probe {
    index: usize,
    accel: f64,
    lateral_target: f64,
    info_radius: f64,
    score: f64,
    controls: Vec<PathControl>,
}

/// The `ap-ih` planner.
pub struct ApIhPlanner {
    params: ApIhParams,
    library: ModeLibrary,
    setting: Option<Setting>,
    tracker: BeliefTracker,
    /// Where the intents' weights come from (the planner file's `intents`).
    intents: IntentReader,
    qps: Vec<SteeringQp>,
    plan: Vec<PathControl>,
    last_control: PathControl,
    cruise_speed: f64,
    probing: bool,
}

impl ApIhPlanner {
    /// `library` is flattened (one mode per intent).
    pub fn new(params: ApIhParams, library: ModeLibrary) -> Self {
        let library = library.flattened();
        let tracker = BeliefTracker::new(&library);
        Self {
            params,
            library,
            setting: None,
            tracker,
            intents: IntentReader::default(),
            qps: Vec::new(),
            plan: Vec::new(),
            last_control: PathControl::default(),
            cruise_speed: 0.0,
            probing: true,
        }
    }

    /// The same planner with its intents weighted by `policy`'s belief (`None`: the mode
    /// library's own update, the default of `new`); [`super::PlannerKind::build_on`] passes the
    /// planner file's `intents` ([`super::intent`]).
    pub fn with_intents(mut self, policy: Option<crate::belief::policy::PolicyLibrary>) -> Self {
        self.intents = IntentReader::new(policy);
        self
    }

    /// The current (flat) belief.
    pub fn belief(&self) -> &crate::belief::HierarchicalBelief {
        &self.tracker.belief
    }

    /// The candidates `(a, lateral target)`: three accelerations, and in the merge each with the
    /// ramp's centre and the nudge toward the lane line.
    fn candidates(&self, setting: &Setting) -> Vec<(f64, f64)> {
        let a = self.params.probe_accel;
        let lateral: Vec<f64> = if setting.interaction.lateral() {
            vec![0.0, self.params.probe_nudge]
        } else {
            vec![0.0]
        };
        let mut v = Vec::new();
        for &d in &lateral {
            for acc in [-a, 0.0, a] {
                v.push((acc, d));
            }
        }
        v
    }

    /// The best admissible probe (module docs), or `None` when none keeps the margin.
    fn choose_probe(
        &self,
        setting: &Setting,
        xi: &PathState,
        hs: f64,
        pi: &[f64],
        best: usize,
    ) -> Option<Probe> {
        let p = &self.params;
        let dt = setting.dt;
        let w = p.probe_window;
        let sv2 = setting.sensor_velocity_sd.powi(2);
        let var_s0 = setting.sensor_position_sd.powi(2);
        let spec = ClearanceSpec {
            margin: p.margin,
            tightening: 0.0,
        };
        let modes: Vec<_> = self.library.modes().collect();
        let mut chosen: Option<Probe> = None;
        for (index, (accel, lateral_target)) in self.candidates(setting).into_iter().enumerate() {
            // The maneuver over the window on the path-frame model.
            let mut x = *xi;
            let mut controls = Vec::with_capacity(w);
            for _ in 0..w {
                let a_s = accel.clamp(-x.s_dot / dt, (setting.limits.speed_max - x.s_dot) / dt);
                let a_d = (2.0 * (lateral_target - x.d) - 2.6 * x.d_dot)
                    .clamp(-p.lateral_accel_max, p.lateral_accel_max);
                let u = PathControl { a_s, a_d };
                controls.push(u);
                x = PathState {
                    s: x.s + x.s_dot * dt + 0.5 * a_s * dt * dt,
                    s_dot: x.s_dot + a_s * dt,
                    d: x.d + x.d_dot * dt + 0.5 * a_d * dt * dt,
                    d_dot: x.d_dot + a_d * dt,
                };
            }
            let ego = rollout(xi, &controls, dt);
            let preds: Vec<_> = modes
                .iter()
                .zip(&self.tracker.filters)
                .map(|(m, f)| {
                    predict_human(
                        m,
                        f,
                        hs,
                        var_s0,
                        &self.library.features,
                        &setting.interaction,
                        &ego,
                        dt,
                    )
                })
                .collect();
            // Deterministic margin to the most likely intent's mean over the window.
            let window: Vec<usize> = (1..=w).collect();
            let safe =
                clearance_rows(setting, &spec, xi, &ego, &[], &preds[best], &window, None) >= 0.0;
            if !safe {
                continue;
            }
            let means: Vec<f64> = preds.iter().map(|q| q[w].v).collect();
            let sds: Vec<f64> = preds.iter().map(|q| (q[w].var_v + sv2).sqrt()).collect();
            let info_radius = information_radius(pi, &means, &sds);
            let score = info_radius - p.task_weight * (ego[w][1] - self.cruise_speed).powi(2);
            if chosen.as_ref().is_none_or(|c| score > c.score) {
                chosen = Some(Probe {
                    index,
                    accel,
                    lateral_target,
                    info_radius,
                    score,
                    controls,
                });
            }
        }
        chosen
    }
}

diagnostic_slots! {
    mod slot {
        ENTROPY = crate::planner::diagnostic::ENTROPY,
        MAX_PI = "max_pi",
        PROBING = "probing",
        PROBE = "probe",
        PROBE_A_S = "probe_a_s",
        PROBE_D = "probe_d",
        INFO_RADIUS = "info_radius",
        CLEARANCE_MIN = "clearance_min",
        SLACK = "slack",
        QP_FAILURES = crate::planner::diagnostic::QP_FAILURES,
        QP_MS = "qp_ms",
    }
}

impl Planner for ApIhPlanner {
    fn name(&self) -> &str {
        "ap-ih"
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
        let extra = rows_needed(p.horizon, p.constraint_stride, 1);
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
        self.setting = Some(setting);
        self.plan = vec![PathControl::default(); p.horizon];
        self.last_control = PathControl::default();
        self.cruise_speed = 0.0;
        self.probing = true;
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
        let pi = self.tracker.belief.pi();
        let (best, max_pi) =
            pi.iter()
                .copied()
                .enumerate()
                .fold(
                    (0, f64::NEG_INFINITY),
                    |a, (i, x)| if x > a.1 { (i, x) } else { a },
                );
        if self.probing && (max_pi >= p.confidence || obs.t >= p.probe_time_max) {
            self.probing = false;
        }
        let ni = pi.len();
        diag[..ni].copy_from_slice(&pi);
        let k = ni;
        diag[k + slot::ENTROPY] = self.tracker.belief.entropy();
        diag[k + slot::MAX_PI] = max_pi;
        self.plan = mpc::shift(&self.plan);
        // Probing.
        if self.probing {
            diag[k + slot::PROBING] = 1.0;
            if let Some(probe) = self.choose_probe(&setting, &xi, h.s, &pi, best) {
                diag[k + slot::PROBE] = probe.index as f64;
                diag[k + slot::PROBE_A_S] = probe.accel;
                diag[k + slot::PROBE_D] = probe.lateral_target;
                diag[k + slot::INFO_RADIUS] = probe.info_radius;
                diag[k + slot::QP_FAILURES] = 0.0;
                diag[k + slot::QP_MS] = 0.0;
                let u0 = probe.controls[0];
                // The influencing phase starts from the probe, then holding.
                for (t, slot) in self.plan.iter_mut().enumerate() {
                    *slot = probe
                        .controls
                        .get(t)
                        .copied()
                        .unwrap_or(PathControl { a_s: 0.0, a_d: 0.0 });
                }
                self.last_control = u0;
                return Plan {
                    control: u0,
                    status: PlanStatus::Nominal,
                };
            }
        } else {
            diag[k + slot::PROBING] = 0.0;
        }
        // Influencing toward the most likely intent's target, with the deterministic margin to
        // its mean prediction.
        let t0 = std::time::Instant::now();
        let spec = ClearanceSpec {
            margin: p.margin,
            tightening: 0.0,
        };
        let zero_var = vec![(0.0, 0.0); p.horizon + 1];
        let steps = checked_steps(p.horizon, p.constraint_stride);
        let mode = self.library.modes().nth(best).expect("mode index");
        let bounds = (
            setting.limits.accel_min,
            setting.limits.accel_max,
            p.lateral_accel_max,
        );
        let mut rows: Vec<LinearRow> = Vec::new();
        let mut clearance = f64::NAN;
        let problem = mpc::GoalProblem {
            library: &self.library,
            goal: best,
            setting: &setting,
            goal_target_speed: self.tracker.target_mean(&self.library, best),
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
        // The deterministic margin to the most likely mode's mean prediction along the plan.
        let filter = &self.tracker.filters[best];
        let features = &self.library.features;
        let mut margin = |plan: &[PathControl], rows: &mut Vec<LinearRow>| {
            let ego = rollout(&xi, plan, setting.dt);
            let pred = predict_human(
                mode,
                filter,
                h.s,
                setting.sensor_position_sd.powi(2),
                features,
                &setting.interaction,
                &ego,
                setting.dt,
            );
            clearance = clearance_rows(
                &setting,
                &spec,
                &xi,
                &ego,
                &zero_var,
                &pred,
                &steps,
                Some(rows),
            );
        };
        let start = std::mem::take(&mut self.plan);
        let out = mpc::solve_goal(&mut self.qps[best], &problem, start, &mut rows, &mut margin);
        let (solved, failures, slack, why) = (out.solved, out.failures, out.slack, out.why);
        self.plan = out.plan;
        if solved {
            // The realised clearance of the plan that is applied.
            let ego = rollout(&xi, &self.plan, setting.dt);
            let pred = predict_human(
                mode,
                &self.tracker.filters[best],
                h.s,
                setting.sensor_position_sd.powi(2),
                &self.library.features,
                &setting.interaction,
                &ego,
                setting.dt,
            );
            clearance = clearance_rows(&setting, &spec, &xi, &ego, &zero_var, &pred, &steps, None);
        }
        diag[k + slot::CLEARANCE_MIN] = clearance;
        diag[k + slot::SLACK] = slack;
        diag[k + slot::QP_FAILURES] = f64::from(failures);
        diag[k + slot::QP_MS] = 1e3 * t0.elapsed().as_secs_f64();
        if !solved {
            let plan = fall(format!(
                "influencing QP failed ({failures} failures: {why})"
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
