//! The shared MPC core: what `ours` and every baseline have in common.
//!
//! * [`Setting`]: what a planner learns about the scenario at reset (geometry, interaction,
//!   limits, footprint, time step, sensor noise);
//! * [`observe`]: the step's observation of the interacting human into the belief tracker;
//! * [`shift`]: the MPC warm start (the last plan shifted by one step);
//! * [`mode_target`] and [`target_precision`]: a mode's ego target `mu*` and its precision
//!   (J_influence), by one rule with one switch ([`TargetRule`]) between planners that mix
//!   their modes' plans and planners that follow one mode's target;
//! * [`mode_qp`]: the per-mode steering QP with those weights, built fresh at every reset;
//! * [`solve_goal`]: the sequential-convex loop of a planner that follows one mode's target
//!   (the baselines): at every iteration the planner's own constraint rows, linearised at the
//!   current plan ([`ConstraintRows`]), the goal's target at that plan, one QP solve, and the
//!   plan accepted when the solve succeeds. (`ours` runs one QP per active mode and accepts by
//!   merit: its loop is `OursPlanner`'s own step.)
//! * [`fallback`]: the safe action (brake, keep or regain the lane) with the reason recorded;
//! * [`Check`]: range checks of a planner table's fields, naming `table.field`, the value and
//!   what is allowed, including the MPC fields every planner has ([`Check::mpc`]).

use super::{Plan, PlanStatus};
use crate::belief::modes::{Interaction, Mode, ModeLibrary, Place};
use crate::config::FieldError;
use crate::scenario::Scenario;
use crate::steering::qp::{LinearRow, QpData, QpSolver, QpWeights, SteeringQp};
use crate::vehicle::{EgoLimits, PathControl, PathState};

/// What a planner learns about the scenario at reset.
#[derive(Debug, Clone, Copy)]
pub struct Setting {
    pub interaction: Interaction,
    pub limits: EgoLimits,
    /// Footprint length and width (m).
    pub length: f64,
    pub width: f64,
    pub dt: f64,
    /// Sensor noise on the human's observed position (m) and speed (m/s).
    pub sensor_position_sd: f64,
    pub sensor_velocity_sd: f64,
}

impl Setting {
    pub fn of(sc: &Scenario) -> Self {
        let sensor = &sc.common.sensor;
        Self {
            interaction: sc.interaction(),
            limits: sc.limits,
            length: sc.footprint.length,
            width: sc.footprint.width,
            dt: sc.dt,
            sensor_position_sd: sensor.position_std.max(1e-3),
            sensor_velocity_sd: sensor.velocity_std.max(1e-3),
        }
    }

    /// The lane the ego keeps when it falls back: the main lane once its centre is over the
    /// lane line, else its own.
    pub fn lane_d(&self, xi: &PathState) -> f64 {
        self.interaction.fallback_lane(xi.d)
    }
}

/// The safe action: brake at 3 m/s^2 (or the ego's limit) and steer to the centre of `lane_d`
/// with a critically damped lateral law, with the reason recorded.
pub fn fallback(
    xi: &PathState,
    lane_d: f64,
    limits: &EgoLimits,
    lateral_accel_max: f64,
    why: String,
) -> Plan {
    let a_d = (2.0 * (lane_d - xi.d) - 2.6 * xi.d_dot).clamp(-lateral_accel_max, lateral_accel_max);
    Plan {
        control: PathControl {
            a_s: -3.0f64.max(limits.accel_min),
            a_d,
        },
        status: PlanStatus::Fallback(why),
    }
}

/// The fallback of a planner asked to plan before `reset` (no scenario, so generic limits).
pub fn unreset_fallback(xi: &PathState, lateral_accel_max: f64) -> Plan {
    let limits = EgoLimits {
        accel_min: -6.0,
        accel_max: 3.0,
        yaw_rate_max: 0.6,
        speed_max: 20.0,
    };
    fallback(
        xi,
        0.0,
        &limits,
        lateral_accel_max,
        "planner used before reset".into(),
    )
}

/// Feeds the step's observation of the interacting human into the belief (a refused,
/// non-finite observation keeps the belief as it was); returns whether every mode's filter is
/// running, i.e. whether the belief can be planned on.
pub fn observe(
    tracker: &mut crate::belief::BeliefTracker,
    library: &ModeLibrary,
    setting: &Setting,
    h: &super::ObservedVehicle,
    xi: &PathState,
    gamma: f64,
) -> bool {
    let _ = tracker.observe(
        library,
        &setting.interaction,
        xi,
        h.s,
        h.v,
        setting.dt,
        setting.sensor_velocity_sd,
        gamma,
    );
    tracker.filters.len() == library.num_modes()
}

/// The plan shifted by one step (the last control repeated): the MPC warm start.
pub fn shift(plan: &[PathControl]) -> Vec<PathControl> {
    let mut v: Vec<PathControl> = plan.iter().skip(1).copied().collect();
    v.push(*plan.last().unwrap_or(&PathControl::default()));
    v
}

/// The ego's states `0..=N` under `plan` on the exact path-frame model (`[s, s_dot, d, d_dot]`).
pub fn rollout(xi: &PathState, plan: &[PathControl], dt: f64) -> Vec<[f64; 4]> {
    let mut x = [xi.s, xi.s_dot, xi.d, xi.d_dot];
    let mut out = Vec::with_capacity(plan.len() + 1);
    out.push(x);
    for u in plan {
        x = [
            x[0] + x[1] * dt + 0.5 * u.a_s * dt * dt,
            x[1] + u.a_s * dt,
            x[2] + x[3] * dt + 0.5 * u.a_d * dt * dt,
            x[3] + u.a_d * dt,
        ];
        out.push(x);
    }
    out
}

/// The precision `Sigma*^-1` of a mode's ego target (`gap`, speed, lateral position, and a fixed
/// 4 on the lateral speed), the weights of J_influence.
pub fn target_precision(mode: &Mode) -> [f64; 4] {
    let t = mode.ego_target;
    [
        1.0 / (t.gap_sd * t.gap_sd),
        1.0 / (t.speed_sd * t.speed_sd),
        1.0 / (t.lateral_sd * t.lateral_sd),
        4.0,
    ]
}

/// The QP of one mode: `ours`' weights (the mode's ego-target precision) with `slack_penalty` as
/// beta, and room for `extra` rows, solved by `solver` (fresh solver state: planners build theirs
/// at every reset).
pub fn mode_qp(
    mode: &Mode,
    horizon: usize,
    dt: f64,
    rho_u: f64,
    rho_du: f64,
    slack_penalty: f64,
    block: usize,
    extra: usize,
    solver: QpSolver,
) -> SteeringQp {
    SteeringQp::with_rows(
        horizon,
        dt,
        QpWeights {
            target_precision: target_precision(mode),
            rho_u,
            rho_du,
            beta: slack_penalty,
        },
        block,
        extra,
    )
    .with_solver(solver)
}

/// How a "behind" target the ego can no longer reach is treated (merge only).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TargetRule {
    /// Keep it: a planner that mixes its modes' plans (`ours`) averages it away.
    Mixture,
    /// Turn it into the "ahead" target where that is reachable: a planner that follows one
    /// mode's target (the baselines) would otherwise stop in the lane in front of the human,
    /// waiting to get behind it (the baselines' module docs).
    SingleGoal,
}

/// A mode's target `mu*` and its side, by the rule of `ours` (`crate::planner::ours`, module
/// docs): the human's noise-free mean response along the ego's `plan`, with the mode's target
/// speed `v_target` (the belief's posterior mean, [`crate::belief::BeliefTracker::target_mean`]),
/// gives its position and speed at the horizon; merge: the ego `gap` ahead of it (only if reachable at 60% of the ego's
/// acceleration) or behind it (with [`TargetRule::SingleGoal`] only if the ego can still drop
/// back there braking at 60% of its limit, and ahead is reachable), in the main lane at its
/// speed; crossing: past the zone at the cruising speed, or stopped before it until the human has
/// cleared it.
pub fn mode_target(
    library: &ModeLibrary,
    mode: usize,
    setting: &Setting,
    v_target: f64,
    cruise_speed: f64,
    xi: &PathState,
    hs: f64,
    hv: f64,
    plan: &[PathControl],
    rule: TargetRule,
) -> ([f64; 4], Place) {
    let m = library.modes().nth(mode).expect("mode index");
    let dt = setting.dt;
    let mut x = [xi.s, xi.s_dot, xi.d, xi.d_dot];
    let (mut sh, mut vh) = (hs, hv);
    for u in plan {
        let phi = library.features.pressure(&setting.interaction, &x, sh, vh);
        let a = m.accel(v_target, vh, phi);
        let v1 = (vh + a * dt).max(0.0);
        sh += 0.5 * (vh + v1) * dt;
        vh = v1;
        x = [
            x[0] + x[1] * dt + 0.5 * u.a_s * dt * dt,
            x[1] + u.a_s * dt,
            x[2] + x[3] * dt + 0.5 * u.a_d * dt * dt,
            x[3] + u.a_d * dt,
        ];
    }
    let t = m.ego_target;
    let horizon = plan.len() as f64 * dt;
    match setting.interaction {
        Interaction::Merge { line_d, .. } => {
            let reachable =
                xi.s + xi.s_dot * horizon + 0.3 * setting.limits.accel_max * horizon * horizon;
            let ahead = sh + setting.length + t.gap;
            let behind = sh - setting.length - t.gap;
            // The mirror image for "behind" (baselines only, module docs): only where the ego can
            // still drop back there braking at 60% of its limit.
            let b = -0.6 * setting.limits.accel_min;
            let stop = xi.s_dot.max(0.0) / b;
            let back = if stop < horizon {
                xi.s + 0.5 * xi.s_dot.max(0.0) * stop
            } else {
                xi.s + xi.s_dot * horizon - 0.5 * b * horizon * horizon
            };
            let (s, place) = match t.place {
                Place::Ahead if ahead <= reachable => (ahead, Place::Ahead),
                Place::Behind
                    if rule == TargetRule::SingleGoal && behind < back && ahead <= reachable =>
                {
                    (ahead, Place::Ahead)
                }
                _ => (behind, Place::Behind),
            };
            ([s, vh.max(0.0), 2.0 * line_d, 0.0], place)
        }
        Interaction::Crossing {
            ego_zone,
            human_zone,
        } => {
            let go = [
                (ego_zone.1 + t.gap).max(xi.s + cruise_speed * horizon),
                cruise_speed,
                0.0,
                0.0,
            ];
            match t.place {
                Place::Ahead => (go, Place::Ahead),
                Place::Behind if sh < human_zone.1 => (
                    [
                        (ego_zone.0 - t.gap).min(xi.s + cruise_speed * horizon),
                        0.0,
                        0.0,
                        0.0,
                    ],
                    Place::Behind,
                ),
                Place::Behind => (go, Place::Ahead),
            }
        }
    }
}

/// What a planner adds to the shared sequential-convex loop ([`solve_goal`]): its constraints,
/// as soft linear rows linearised at the current plan.
pub trait ConstraintRows {
    /// Pushes the rows linearised at `plan` into `rows` (empty on entry).
    fn rows(&mut self, plan: &[PathControl], rows: &mut Vec<LinearRow>);
}

impl<F: FnMut(&[PathControl], &mut Vec<LinearRow>)> ConstraintRows for F {
    fn rows(&mut self, plan: &[PathControl], rows: &mut Vec<LinearRow>) {
        self(plan, rows)
    }
}

/// The single-goal problem of one MPC step (see [`solve_goal`]).
#[derive(Debug, Clone, Copy)]
pub struct GoalProblem<'a> {
    pub library: &'a ModeLibrary,
    /// The mode whose target the ego steers to.
    pub goal: usize,
    pub setting: &'a Setting,
    /// The goal mode's target speed (the belief's posterior mean) and the ego's cruising speed.
    pub goal_target_speed: f64,
    pub cruise_speed: f64,
    /// The ego's path-frame state and the human's observed position and speed.
    pub xi: PathState,
    pub hs: f64,
    pub hv: f64,
    /// The control applied at the previous step (smoothness).
    pub u_prev: PathControl,
    /// `(a_s min, a_s max, |a_d| max)`.
    pub bounds: (f64, f64, f64),
    pub trust_region: f64,
    /// The linearised probing term's gradient, when the planner probes.
    pub probe_grad: Option<&'a [PathControl]>,
    /// Sequential-convex iterations.
    pub iterations: usize,
}

/// The MPC block of a baseline's table (the keys sit flat in `[ap-ih]`, `[cc-mpc]`, `[ap-mp]`;
/// each planner's parameters give this view of them, [`Check::mpc`] validates it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcParams {
    /// Planning horizon (steps).
    pub horizon: usize,
    /// Controls held over blocks of this many steps in the QP.
    pub block: usize,
    pub sqp_iterations: usize,
    /// Trust region on the controls (m/s^2).
    pub trust_region: f64,
    /// Control effort and smoothness weights.
    pub rho_u: f64,
    pub rho_du: f64,
    pub lateral_accel_max: f64,
    /// Cruising speed above the initial speed at the intersection (m/s).
    pub speed_gain: f64,
    /// Intent persistence of the belief.
    pub gamma: f64,
    /// Penalty on the constraint slack (the QP's beta).
    pub slack_penalty: f64,
    /// Constraints are imposed every this many steps (and at the horizon).
    pub constraint_stride: usize,
    /// The steering QPs' solver.
    pub qp_solver: QpSolver,
}

/// What [`solve_goal`] found.
#[derive(Debug, Clone)]
pub struct GoalPlan {
    /// The last successfully solved plan (the start where none was).
    pub plan: Vec<PathControl>,
    /// Whether any solve succeeded.
    pub solved: bool,
    pub failures: u32,
    /// The CVaR/constraint slack of the last successful solve.
    pub slack: f64,
    /// The last failed solve's status.
    pub why: String,
}

/// The sequential-convex loop of a single-goal planner: `iterations` times, the planner's rows at
/// the current plan, the goal mode's target at that plan ([`mode_target`] with
/// [`TargetRule::SingleGoal`]), one solve of `qp` from the plan, and the solution accepted when
/// the solve succeeds. `rows` holds the last iteration's rows afterwards.
pub fn solve_goal(
    qp: &mut SteeringQp,
    problem: &GoalProblem<'_>,
    start: Vec<PathControl>,
    rows: &mut Vec<LinearRow>,
    constraints: &mut impl ConstraintRows,
) -> GoalPlan {
    let pr = problem;
    let mut out = GoalPlan {
        plan: start,
        solved: false,
        failures: 0,
        slack: 0.0,
        why: String::new(),
    };
    for _ in 0..pr.iterations {
        rows.clear();
        constraints.rows(&out.plan, rows);
        let (target, _) = mode_target(
            pr.library,
            pr.goal,
            pr.setting,
            pr.goal_target_speed,
            pr.cruise_speed,
            &pr.xi,
            pr.hs,
            pr.hv,
            &out.plan,
            TargetRule::SingleGoal,
        );
        let sol = qp.solve_with_rows(
            &QpData {
                xi0: pr.xi,
                target,
                u_prev: pr.u_prev,
                nominal: &out.plan,
                cvar: None,
                cvar_limit: 0.0,
                probe_grad: pr.probe_grad,
                bounds: pr.bounds,
                trust_region: pr.trust_region,
            },
            rows,
        );
        if sol.status.is_ok() {
            out.plan = sol.u;
            out.slack = sol.slack;
            out.solved = true;
        } else {
            out.failures += 1;
            out.why = format!("{:?}", sol.status);
        }
    }
    out
}

/// Range checks of the baselines' parameter tables; messages name `table.field`, the value and
/// what is allowed (as `[ours]`'s do).
pub struct Check<'a>(pub &'a str);

impl Check<'_> {
    fn err(&self, f: &str, v: String, allowed: &str) -> Result<(), FieldError> {
        Err(FieldError::new(format!("{}.{f}", self.0), v, allowed))
    }
    pub fn pos(&self, f: &str, v: f64) -> Result<(), FieldError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            self.err(f, v.to_string(), "must be a finite number > 0")
        }
    }
    pub fn nonneg(&self, f: &str, v: f64) -> Result<(), FieldError> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            self.err(f, v.to_string(), "must be a finite number >= 0")
        }
    }
    /// `lo < v < hi` (open) or `lo <= v <= hi` (closed).
    pub fn within(&self, f: &str, v: f64, lo: f64, hi: f64, open: bool) -> Result<(), FieldError> {
        let ok = if open {
            v > lo && v < hi
        } else {
            v >= lo && v <= hi
        };
        if ok {
            Ok(())
        } else if open {
            self.err(f, v.to_string(), &format!("must be in ({lo}, {hi})"))
        } else {
            self.err(f, v.to_string(), &format!("must be in [{lo}, {hi}]"))
        }
    }
    pub fn count(
        &self,
        f: &str,
        v: usize,
        lo: usize,
        hi: usize,
        what: &str,
    ) -> Result<(), FieldError> {
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            self.err(f, v.to_string(), &format!("must be in [{lo}, {hi}]{what}"))
        }
    }
    pub fn noise(&self, f: &str, v: &[f64; 4]) -> Result<(), FieldError> {
        if v.iter().all(|x| x.is_finite() && *x >= 0.0) {
            Ok(())
        } else {
            self.err(
                f,
                format!("{v:?}"),
                "must be finite standard deviations >= 0",
            )
        }
    }

    /// The MPC fields every baseline has.
    pub fn mpc(&self, m: &MpcParams) -> Result<(), FieldError> {
        let MpcParams {
            horizon,
            block,
            sqp_iterations,
            trust_region,
            rho_u,
            rho_du,
            lateral_accel_max,
            speed_gain,
            gamma,
            slack_penalty,
            constraint_stride,
            qp_solver: _,
        } = *m;
        self.count("horizon", horizon, 1, 255, " steps")?;
        self.count("block", block, 1, horizon, " (at most horizon)")?;
        self.count("sqp_iterations", sqp_iterations, 1, 20, "")?;
        self.pos("trust_region", trust_region)?;
        self.nonneg("rho_u", rho_u)?;
        self.nonneg("rho_du", rho_du)?;
        if rho_u + rho_du <= 0.0 {
            return self.err(
                "rho_u",
                rho_u.to_string(),
                "rho_u and rho_du must not both be 0 (the QP needs a strictly convex objective)",
            );
        }
        self.pos("lateral_accel_max", lateral_accel_max)?;
        self.nonneg("speed_gain", speed_gain)?;
        self.within("gamma", gamma, 0.0, 1.0, false)?;
        self.nonneg("slack_penalty", slack_penalty)?;
        self.count(
            "constraint_stride",
            constraint_stride,
            1,
            horizon,
            " (at most horizon)",
        )
    }
}
