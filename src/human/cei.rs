//! The CEI driver after the original model's agent (`CEIAgentV2` of tud-hri's
//! simple-merging-experiment, branch `cei_model`; Siebinga, Zgonnikov and Abbink 2024, "A model
//! of communication-enabled traffic interactions"), written from a reading of that agent. It is
//! the one driver of every interacting human: in the original's symmetric merge (`cei-merge`),
//! where it is checked against the original's own runs, and in the lane merge and the
//! intersection, where its types (aggressive, neutral, cooperative) are three settings of its
//! risk bounds and preferred speed (`[human.<type>]` of the scenario files).
//!
//! The driver holds one normalised input `u` in [-1, 1] (command acceleration `A u`, A = 2.5
//! m/s^2) until a trigger makes it replan. At every step of `dt` (the world's):
//!
//! 1. **Belief about the other car.** It remembers the other car's observed (net) accelerations
//!    over `memory` seconds (a window of `memory / dt` samples, zeros until filled) and predicts the
//!    other car's travelled distance at the `N = horizon * belief_frequency` instants
//!    `t_k = k / belief_frequency` as `N(mu_k, sigma_k^2)`, `mu_k = d_o + v_o t_k + a_mu t_k^2 / 2`,
//!    `sigma_k = a_sigma t_k^2 / 2`, with `a_mu` the window's mean and `a_sigma` its population
//!    standard deviation plus `max_comfortable_accel / 3`. On its first step, before it has any
//!    memory, the belief is the kinematic envelope of the other car under +-A: the mean of the
//!    fastest and the slowest (never reversing) positions, a third of their half-spread as sigma.
//! 2. **Its plan.** The constant input integrated over the horizon in steps of `plan_dt` by the
//!    point-mass dynamics ([`PointMass`]), from its current state.
//! 3. **Perceived risk** of the plan: the largest, over the belief instants, of the probability
//!    that the other car is in the interval of travelled distances that collide with the driver
//!    at its planned position ([`ConflictBounds::piecewise`]), taken under the "double normal"
//!    `(F(sigma) + F(sigma_factor sigma)) / 2` (`F(s)` the mass of `N(mu, s^2)` in the interval).
//! 4. **Replanning** (in this order): after a failed solve, at the constraint level `0.8 lower`;
//!    when risk has stayed below `lower` for more than `saturation_time` ("relax"), at `0.6 upper`;
//!    when risk exceeds `upper`, at `0.8 lower`; when its own speed crossed its preferred speed
//!    since the last step, at `0.6 upper`. A risk above `lower` resets the low-risk clock. The first
//!    step plans at `0.8 upper`.
//! 5. **The plan optimisation** at level `r`: minimise `sum_{i=0..N} (v_i - v_pref)^2 + a_i^2`
//!    over `u` in [-1, 1], `a_i = A u - resistance(v_i)`, the states integrated in steps of the
//!    belief interval without the stop at zero speed, subject to the risk at every belief instant
//!    (with the smooth bounds, [`ConflictBounds::smooth`]) being at most `r`. When no input meets
//!    it the driver falls back to full throttle if it is ahead of the other car, else to full
//!    braking, and replans at the next step.
//!
//! **Departures from the original** (each for a reason):
//! * The optimisation is solved on its one decision variable, by a rule that reproduces what the
//!   original's local solver (Ipopt, started from the current input; casadi drops the
//!   iteration limit the agent sets, so it runs with Ipopt's defaults) does, measured solve by
//!   solve on the original (474 solves of 26 reference runs; the rule predicts 96% of them):
//!   the input is scanned in `SCAN` = 1000 steps over [-1, 1] with the total violation `S(u)` (the sum over
//!   the belief instants of the positive parts of `risk - r`). From an infeasible current input
//!   the solve walks down `S` on its steeper side and fails at a local minimum above zero (the
//!   original's restoration phase ends there, typically at the bound after a full-throttle
//!   fallback); from the fallback's full braking it succeeds only when the cost's unconstrained
//!   minimum is feasible; from any other feasible input it succeeds, unless that minimum lies in
//!   a narrow infeasible gap (violation below `NARROW_GAP` = 0.01), where the original's solver
//!   steps and stalls (its first solves in 4 reference runs). It returns the cost
//!   minimum (golden-section search) on the connected feasible interval it reached, whose ends
//!   are refined by bisection. The original's remaining misses (a few solves that climb the cost
//!   before the violation, a few that jump into another feasible interval) are not reproduced.
//! * The error function is the engine's (relative error below 1.2e-7), not the C library's.
//! * The time of low risk is counted in steps, so the saturation test is exact in integers as
//!   the original's is in milliseconds.
//! * What the driver observes of the other car's acceleration: the original's simulation does
//!   not supply it (the agent asks for it, the simulation master returns position and speed
//!   only); the driver is given the other car's net acceleration at the start of the step (the
//!   command it applied over the last step less the resistance at its current speed).
//! * Perception and action noise, and the risk-bound incentives (whose fitted coefficients are
//!   not published), are left out: the risk bounds are parameters.
//!
//! **In the lane merge and the intersection** the world is not the original's, and the driver
//! meets it as follows (each a departure the world requires, or a choice where the original has
//! nothing to follow):
//! * *The step.* The world steps at 0.1 s, which does not divide the belief interval of 0.25 s,
//!   so plans are integrated in the original's 0.05 s (`plan_dt`, the file's `human.plan_step`);
//!   the memory (2 s) and the saturation time (1.6 s) are counted in world steps (20 and 16).
//! * *The vehicle.* Those worlds' cars have no resistance, so the driver's model of its own car
//!   is `A u` with nothing subtracted (`A` = `human.max_accel`, 2.5 m/s^2 as in the original).
//! * *The conflict* ([`ConflictBounds`]). In the merge the ramp runs beside the main lane, so
//!   the ego's longitudinal coordinate is the human's (`Shared`, reach one car length: the
//!   footprints overlap along the lane), and the ego only collides once its footprint overlaps
//!   the human's laterally; the driver predicts the ego's lateral position and weighs each
//!   belief instant's risk by the probability that it is that far over ([`LaneEntry`]; the
//!   original's lanes meet at a point, so it has no lateral prediction). At the intersection the paths cross: the ego
//!   collides while both cars are in their zones of the conflict square (`Crossing`), and the
//!   optimisation's smooth bounds shrink the interval outside the driver's zone with the
//!   original's tanh steps. The fallback after a failed solve decides "ahead" by progress past
//!   each car's zone entry there (the original compares travelled distances).
//! * *Other traffic.* The merge has further cars in the human's lane, which the original has
//!   not; the driver follows the vehicle directly ahead (another car, or the ego once its
//!   centre is over the lane line) with the IDM and applies the lower of its plan's command and
//!   the IDM's acceleration (at most 9 m/s^2 of braking), as the world's IDM traffic does.
//! * *Its preferred speed* is the initial speed plus the type's `speed_offset` (the original's is
//!   the initial speed).

use crate::math::erfc;
use std::collections::VecDeque;

/// The point-mass vehicle: command acceleration `max_accel u` less a resistance
/// `quadratic v^2 + constant`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointMass {
    /// A (m/s^2): the command acceleration at u = 1. The original: 2.5.
    pub max_accel: f64,
    /// alpha (1/m): the quadratic resistance coefficient. The original: 0.005.
    pub quadratic: f64,
    /// beta (m/s^2): the constant resistance. The original: 0.5.
    pub constant: f64,
}

impl Default for PointMass {
    fn default() -> Self {
        Self {
            max_accel: 2.5,
            quadratic: 0.005,
            constant: 0.5,
        }
    }
}

impl PointMass {
    /// The net acceleration under command acceleration `a` at speed `v`.
    #[inline]
    pub fn net(&self, a: f64, v: f64) -> f64 {
        a - self.quadratic * v * v - self.constant
    }

    /// One step of `dt` from `(d, v)` under command acceleration `a`: the speed stops at zero, the
    /// distance is integrated with the unclamped net acceleration (as the original does: a
    /// stopped car braking creeps back by `a_net dt^2 / 2` a step).
    #[inline]
    pub fn step(&self, d: f64, v: f64, a: f64, dt: f64) -> (f64, f64) {
        let a_net = self.net(a, v);
        let v1 = (v + a_net * dt).max(0.0);
        (d + v * dt + 0.5 * a_net * dt * dt, v1)
    }
}

/// The interval of the other car's travelled distance that collides with a car at travelled
/// distance `d`, approximated by straight lines (fitted by the scenario to its exact bounds).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollisionBounds {
    /// Below this distance no collision is possible.
    pub upper_threshold: f64,
    /// Below this distance the lower bound is the constant `lower_constant`.
    pub lower_threshold: f64,
    pub lower_constant: f64,
    /// `ub(d) = upper_slope d + upper_intercept`.
    pub upper_slope: f64,
    pub upper_intercept: f64,
    /// `lb(d) = lower_slope d + lower_intercept` (beyond `lower_threshold`).
    pub lower_slope: f64,
    pub lower_intercept: f64,
}

impl CollisionBounds {
    /// The bounds at `d` as the risk evaluation uses them (`None`: no collision possible).
    pub fn piecewise(&self, d: f64) -> Option<(f64, f64)> {
        if d < self.upper_threshold {
            return None;
        }
        let ub = self.upper_slope * d + self.upper_intercept;
        let lb = if d > self.lower_threshold {
            self.lower_slope * d + self.lower_intercept
        } else {
            self.lower_constant
        };
        Some((lb, ub))
    }

    /// The smooth bounds the plan optimisation uses (tanh steps of slope 30 at the thresholds;
    /// both near 0 far before the conflict).
    pub fn smooth(&self, d: f64) -> (f64, f64) {
        let s1 = 0.5 * (30.0 * (d - self.upper_threshold)).tanh() + 0.5;
        let s2 = 0.5 * (30.0 * (d - self.lower_threshold)).tanh() + 0.5;
        let ub = s1 * (self.upper_slope * d + self.upper_intercept);
        let lb = s1 * self.lower_constant
            + s2 * (self.lower_slope * d + self.lower_intercept - self.lower_constant);
        (lb, ub)
    }
}

/// The other car's travelled distances that collide with the driver at its own travelled
/// distance `d`, by the shape of the conflict.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ConflictBounds {
    /// Two lanes that join (the original's symmetric merge): the straight-line fit of the
    /// exact bounds ([`CollisionBounds`]).
    Joined(CollisionBounds),
    /// One shared axis (the other car measures the same distance along the driver's lane): the
    /// interval `[d - reach, d + reach]`, wherever the driver is.
    Shared { reach: f64 },
    /// Crossing paths: while the driver's own distance lies in `own` (open interval), the other
    /// car collides when its distance lies in `other`; elsewhere nothing collides.
    Crossing { own: (f64, f64), other: (f64, f64) },
}

/// A tanh step of slope 30 (the original's smoothing of its thresholds): about 0 below `x = 0`,
/// 1 above.
#[inline]
fn step30(x: f64) -> f64 {
    0.5 * (30.0 * x).tanh() + 0.5
}

impl ConflictBounds {
    /// The bounds at `d` as the risk evaluation uses them (`None`: no collision possible).
    pub fn piecewise(&self, d: f64) -> Option<(f64, f64)> {
        match *self {
            Self::Joined(b) => b.piecewise(d),
            Self::Shared { reach } => Some((d - reach, d + reach)),
            Self::Crossing { own, other } => (d > own.0 && d < own.1).then_some(other),
        }
    }

    /// The smooth bounds the plan optimisation uses. For a crossing the interval shrinks to its
    /// lower end outside the driver's zone, through tanh steps of the original's slope at the
    /// zone's ends.
    pub fn smooth(&self, d: f64) -> (f64, f64) {
        match *self {
            Self::Joined(b) => b.smooth(d),
            Self::Shared { reach } => (d - reach, d + reach),
            Self::Crossing { own, other } => {
                let w = step30(d - own.0) * step30(own.1 - d);
                (other.0, other.0 + w * (other.1 - other.0))
            }
        }
    }

    /// Whether the driver at `d` is ahead of the other car at `other` (what the fallback after a
    /// failed solve decides by): further along, for joined lanes and a shared axis (the
    /// original's test); further past the entry of its own zone than the other car is past its
    /// own, for crossing paths.
    pub fn ahead(&self, d: f64, other: f64) -> bool {
        match *self {
            Self::Joined(_) | Self::Shared { .. } => d > other,
            Self::Crossing { own, other: zone } => d - own.0 > other - zone.0,
        }
    }
}

/// A conflict that the other car enters from the side (the merge: the ego joins the driver's
/// lane from a ramp beside it). The driver also predicts the other car's lateral position,
/// `N(min(y + y_dot t, centre), (sd0 + rate t)^2)`, and weighs the risk at each belief instant by
/// the probability that it is past `from`, where the footprints overlap laterally.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneEntry {
    /// The other car's lateral coordinate beyond which it overlaps the driver's lane.
    pub from: f64,
    /// The driver's lane centre in that coordinate (the prediction stops there).
    pub centre: f64,
}

/// What a CEI agent needs to know of its world: the conflict's collision bounds, the cars'
/// dynamics, the step, and whether the other car enters from the side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CeiConflict {
    pub bounds: ConflictBounds,
    pub vehicle: PointMass,
    /// The simulation step (s).
    pub dt: f64,
    pub entry: Option<LaneEntry>,
}

/// A driver's parameters (defaults: the original's, with the risk bounds to be set).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CeiAgentParams {
    /// Risk bounds (lower, upper).
    pub risk_lower: f64,
    pub risk_upper: f64,
    /// v_pref (m/s): the original takes the car's initial speed.
    pub preferred_speed: f64,
    /// The plan's and the belief's horizon (s). The original: 6.
    pub horizon: f64,
    /// Belief instants per second. The original: 4.
    pub belief_frequency: f64,
    /// The acceleration memory (s). The original: 2.
    pub memory: f64,
    /// Low risk for longer than this triggers a "relax" replan (s). The original: 1.6.
    pub saturation_time: f64,
    /// Adds a third of it to the acceleration spread (m/s^2). The original: 1.
    pub max_comfortable_accel: f64,
    /// The width of the risk's second normal, in sigmas. The original: 3.
    pub sigma_factor: f64,
    /// The decision step (s): the simulation's. The original: 0.05.
    pub dt: f64,
    /// The step its plans are integrated with (s); it must divide the belief interval. The
    /// original: its decision step, 0.05.
    pub plan_dt: f64,
    /// The spread of its prediction of the other car's lateral position, `sd0 + rate t` (m, m/s;
    /// read only with a lateral entry).
    pub lateral_spread: [f64; 2],
    pub vehicle: PointMass,
    pub bounds: ConflictBounds,
    pub entry: Option<LaneEntry>,
}

impl CeiAgentParams {
    /// The original's parameters with these risk bounds, preferred speed and collision bounds.
    pub fn original(lower: f64, upper: f64, preferred_speed: f64, bounds: ConflictBounds) -> Self {
        Self {
            risk_lower: lower,
            risk_upper: upper,
            preferred_speed,
            horizon: 6.0,
            belief_frequency: 4.0,
            memory: 2.0,
            saturation_time: 1.6,
            max_comfortable_accel: 1.0,
            sigma_factor: 3.0,
            dt: 0.05,
            plan_dt: 0.05,
            lateral_spread: [0.2, 0.25],
            vehicle: PointMass::default(),
            bounds,
            entry: None,
        }
    }

    /// The original's parameters in the world of `conflict` (its bounds, vehicle, step and
    /// entry), with these risk bounds and preferred speed. Plans are integrated with the world's
    /// step where that divides the belief interval, else with the original's 0.05 s.
    pub fn in_conflict(
        lower: f64,
        upper: f64,
        preferred_speed: f64,
        conflict: &CeiConflict,
    ) -> Self {
        let mut p = Self::original(lower, upper, preferred_speed, conflict.bounds);
        p.dt = conflict.dt;
        p.vehicle = conflict.vehicle;
        p.entry = conflict.entry;
        let per = 1.0 / (p.belief_frequency * conflict.dt);
        p.plan_dt = if (per - per.round()).abs() < 1e-9 {
            conflict.dt
        } else {
            0.05
        };
        p
    }

    fn plan_steps(&self) -> usize {
        (self.horizon / self.plan_dt + 1e-9) as usize
    }
    fn belief_points(&self) -> usize {
        (self.horizon * self.belief_frequency + 1e-9) as usize
    }
    fn memory_steps(&self) -> usize {
        (self.memory / self.dt + 1e-9) as usize
    }
    fn saturation_steps(&self) -> u64 {
        (self.saturation_time / self.dt).round() as u64
    }
}

/// Why the driver replanned at a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trigger {
    /// The first step.
    Start,
    /// Low risk for longer than the saturation time.
    Relax,
    /// Risk above the upper bound.
    TooRisky,
    /// Its speed crossed its preferred speed.
    PreferredSpeed,
    /// The previous solve failed.
    AfterFailure,
}

/// What the driver did at a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentDecision {
    /// The input it applies over the step.
    pub u: f64,
    /// The perceived risk of its plan (after a replan, of the new plan).
    pub risk: f64,
    pub replanned: Option<Trigger>,
    /// Whether a solve failed at this step (the input is then the fallback).
    pub failed: bool,
}

/// What the driver sees of the other car: travelled distance, speed and net acceleration, and,
/// where it enters from the side ([`LaneEntry`]), its lateral position and rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OtherCar {
    pub d: f64,
    pub v: f64,
    pub a: f64,
    pub lateral: Option<(f64, f64)>,
}

/// The driver's state.
#[derive(Debug, Clone)]
pub struct CeiAgent {
    pub params: CeiAgentParams,
    u: f64,
    position_plan: Vec<f64>,
    /// Per belief instant: the mean and spread of the other car's distance, and the probability
    /// that it is in the conflict's lane (1 without a lateral entry).
    belief: Vec<(f64, f64, f64)>,
    memory: VecDeque<f64>,
    low_risk_since: Option<u64>,
    failed: bool,
    last_speed: f64,
    step: u64,
    replans: u32,
    failures: u32,
}

/// The largest violation at the cost's unconstrained minimum for which a solve from a feasible
/// input steps into the infeasible gap and fails there (module docs). The original's failures of
/// this kind (4 first solves of the reference grid) had 0.0066.
const NARROW_GAP: f64 = 0.01;

/// Scan resolution of the input in the plan optimisation (`SCAN` steps over [-1, 1]).
const SCAN: usize = 1000;

impl CeiAgent {
    pub fn new(params: CeiAgentParams) -> Self {
        Self {
            u: 0.0,
            position_plan: vec![0.0; params.plan_steps()],
            belief: vec![(0.0, 0.0, 1.0); params.belief_points()],
            memory: std::iter::repeat_n(0.0, params.memory_steps()).collect(),
            low_risk_since: None,
            failed: false,
            last_speed: params.preferred_speed,
            step: 0,
            replans: 0,
            failures: 0,
            params,
        }
    }

    /// Replans so far (the first plan included).
    pub fn replans(&self) -> u32 {
        self.replans
    }

    /// Solves that failed so far.
    pub fn failures(&self) -> u32 {
        self.failures
    }

    /// The input held now.
    pub fn input(&self) -> f64 {
        self.u
    }

    /// Decides the input for the next step from its own `(d, v)` and what it sees of the other
    /// car (at the start of the step).
    pub fn decide(&mut self, d: f64, v: f64, other: &OtherCar) -> AgentDecision {
        let p = self.params;
        let first = self.step == 0;
        let mut trigger = None;
        if first {
            self.initial_belief(other);
            self.update_plan(d, v);
            self.replan(d, v, other, 0.8 * p.risk_upper);
            trigger = Some(Trigger::Start);
        } else {
            self.memory.pop_back();
            self.memory.push_front(other.a);
            self.update_belief(other);
            self.update_plan(d, v);
            let risk = self.risk();
            let now = self.step;
            if risk < p.risk_lower && self.low_risk_since.is_none() {
                self.low_risk_since = Some(now);
            }
            let crossed = (self.last_speed < p.preferred_speed && p.preferred_speed <= v)
                || (v <= p.preferred_speed && p.preferred_speed < self.last_speed);
            if self.failed {
                self.low_risk_since = None;
                self.failed = false;
                trigger = Some(Trigger::AfterFailure);
                self.replan(d, v, other, 0.8 * p.risk_lower);
            } else if risk < p.risk_lower
                && self
                    .low_risk_since
                    .is_some_and(|t0| now - t0 > p.saturation_steps())
            {
                self.low_risk_since = Some(now);
                trigger = Some(Trigger::Relax);
                self.replan(d, v, other, 0.6 * p.risk_upper);
            } else if risk > p.risk_upper {
                self.low_risk_since = None;
                trigger = Some(Trigger::TooRisky);
                self.replan(d, v, other, 0.8 * p.risk_lower);
            } else if crossed {
                self.low_risk_since = None;
                trigger = Some(Trigger::PreferredSpeed);
                self.replan(d, v, other, 0.6 * p.risk_upper);
            } else if risk > p.risk_lower {
                self.low_risk_since = None;
            }
        }
        let failed = trigger.is_some() && self.failed;
        let risk = self.risk();
        self.last_speed = v;
        self.step += 1;
        AgentDecision {
            u: self.u,
            risk,
            replanned: trigger,
            failed,
        }
    }

    fn belief_time(&self, k: usize) -> f64 {
        (k + 1) as f64 / self.params.belief_frequency
    }

    fn initial_belief(&mut self, o: &OtherCar) {
        let a = self.params.vehicle.max_accel;
        let tau = 1.0 / self.params.belief_frequency;
        let (mut du, mut dl, mut vu, mut vl) = (o.d, o.d, o.v, o.v);
        for b in self.belief.iter_mut() {
            du += vu * tau + 0.5 * a * tau * tau;
            vu += a * tau;
            let cand = dl + vl * tau - 0.5 * a * tau * tau;
            if cand >= dl {
                dl = cand;
            }
            vl = (vl - a * tau).max(0.0);
            let mu = 0.5 * (du + dl);
            *b = (mu, (du - mu) / 3.0, 1.0);
        }
        self.update_presence(o);
    }

    /// The probability that the other car is in the lane at each belief instant ([`LaneEntry`]).
    fn update_presence(&mut self, o: &OtherCar) {
        let (Some(entry), Some((y, y_dot))) = (self.params.entry, o.lateral) else {
            return;
        };
        let [sd0, rate] = self.params.lateral_spread;
        for k in 0..self.belief.len() {
            let t = self.belief_time(k);
            let mean = (y + y_dot * t).min(entry.centre);
            let z = (mean - entry.from) / ((sd0 + rate * t) * std::f64::consts::SQRT_2);
            self.belief[k].2 = 0.5 * erfc(-z);
        }
    }

    fn update_belief(&mut self, o: &OtherCar) {
        let n = self.memory.len() as f64;
        let mean = self.memory.iter().sum::<f64>() / n;
        let var = self.memory.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / n;
        let sd = var.sqrt() + self.params.max_comfortable_accel / 3.0;
        for k in 0..self.belief.len() {
            let t = self.belief_time(k);
            self.belief[k] = (o.d + o.v * t + 0.5 * mean * t * t, 0.5 * sd * t * t, 1.0);
        }
        self.update_presence(o);
    }

    /// The plan of the current input from `(d, v)`.
    fn update_plan(&mut self, d: f64, v: f64) {
        let p = &self.params;
        let a = p.vehicle.max_accel * self.u;
        let (mut d, mut v) = (d, v);
        for x in self.position_plan.iter_mut() {
            (d, v) = p.vehicle.step(d, v, a, p.plan_dt);
            *x = d;
        }
    }

    /// The plan index of belief instant k (the state exactly `t_k` ahead).
    fn plan_index(&self, k: usize) -> usize {
        let per = (1.0 / (self.params.belief_frequency * self.params.plan_dt)).round() as usize;
        (k + 1) * per - 1
    }

    /// The perceived risk of the current plan.
    fn risk(&self) -> f64 {
        let mut worst: f64 = 0.0;
        for (k, &(mu, sd, present)) in self.belief.iter().enumerate() {
            let d = self.position_plan[self.plan_index(k)];
            if let Some((lb, ub)) = self.params.bounds.piecewise(d) {
                worst = worst.max(present * self.double_normal(mu, sd, lb, ub));
            }
        }
        worst
    }

    /// `(F(sd) + F(sigma_factor sd)) / 2`, `F(s)` the mass of `N(mu, s^2)` in `[lb, ub]`.
    ///
    /// An empty interval (`lb == ub`: the other car's band when the driver is away from the
    /// conflict, most belief instants of most candidate plans) has mass 0 without evaluating
    /// `erfc`: the difference of two equal values is exactly 0, so the result is the same bits.
    fn double_normal(&self, mu: f64, sd: f64, lb: f64, ub: f64) -> f64 {
        let mass = |s: f64| {
            let z = |x: f64| (x - mu) / (s * std::f64::consts::SQRT_2);
            let (zl, zu) = (z(lb), z(ub));
            if zl == zu {
                return 0.0;
            }
            // 0.5 (erf(z(ub)) - erf(z(lb))) = 0.5 (erfc(z(lb)) - erfc(z(ub)))
            0.5 * (erfc(zl) - erfc(zu))
        };
        0.5 * (mass(sd) + mass(self.params.sigma_factor * sd))
    }

    /// The optimisation's cost at input `u`. It reads neither the distance nor the risk
    /// estimate, so it is computed apart from them ([`CeiAgent::violations`], nearly all of the
    /// solve's time) wherever the search reads it.
    fn cost(&self, v0: f64, u: f64) -> f64 {
        let p = &self.params;
        let tau = 1.0 / p.belief_frequency;
        let a_cmd = p.vehicle.max_accel * u;
        let mut v = v0;
        let mut cost = 0.0;
        for k in 0..=self.belief.len() {
            let a = p.vehicle.net(a_cmd, v);
            cost += (v - p.preferred_speed).powi(2) + a * a;
            if k == self.belief.len() {
                break;
            }
            v += a * tau;
        }
        cost
    }

    /// The constraint values (risk - r) at each belief instant under input `u`, in order.
    fn constraints(&self, d0: f64, v0: f64, u: f64, r: f64) -> impl Iterator<Item = f64> + '_ {
        let p = &self.params;
        let tau = 1.0 / p.belief_frequency;
        let a_cmd = p.vehicle.max_accel * u;
        let (mut d, mut v) = (d0, v0);
        self.belief.iter().map(move |&(mu, sd, present)| {
            let a = p.vehicle.net(a_cmd, v);
            d += v * tau + 0.5 * a * tau * tau;
            v += a * tau;
            let (lb, ub) = p.bounds.smooth(d);
            present * self.double_normal(mu, sd, lb, ub) - r
        })
    }

    /// Whether input `u` meets every risk constraint (`violations`' largest constraint value
    /// is at most 0), stopping at the first instant that does not: the same answer as `violations`
    /// (whose maximum skips NaN, as the comparison here does), from fewer risk estimates.
    fn feasible(&self, d0: f64, v0: f64, u: f64, r: f64) -> bool {
        !self.constraints(d0, v0, u, r).any(|c| c > 0.0)
    }

    /// The largest constraint value (risk - r) and the sum of the constraint violations at
    /// input `u` (the cost is [`CeiAgent::cost`]).
    fn violations(&self, d0: f64, v0: f64, u: f64, r: f64) -> (f64, f64) {
        let mut worst = f64::NEG_INFINITY;
        let mut total = 0.0;
        for c in self.constraints(d0, v0, u, r) {
            worst = worst.max(c);
            total += c.max(0.0);
        }
        (worst, total)
    }

    /// Replans at constraint level `r` (module docs, 5); on failure, the fallback input.
    fn replan(&mut self, d: f64, v: f64, other: &OtherCar, r: f64) {
        self.replans += 1;
        match self.solve(d, v, r) {
            Some(u) => self.u = u,
            None => {
                self.failed = true;
                self.failures += 1;
                self.u = if self.params.bounds.ahead(d, other.d) {
                    1.0
                } else {
                    -1.0
                };
            }
        }
        self.update_plan(d, v);
    }

    /// The input that minimises the cost subject to the risk constraints, searched locally from
    /// the current input (module docs).
    ///
    /// The scan's risk estimates are taken where the search reads them ([`Scan`]): at the
    /// current input, the cost's minimum, the walk toward feasibility and the feasible interval
    /// with its two neighbours. A grid point elsewhere is never read, so the answer is the same
    /// as from the full scan. That the whole grid is infeasible needs no scan of its own: the
    /// current input is then infeasible, and the walk, which succeeds only at a feasible point,
    /// fails.
    fn solve(&self, d: f64, v: f64, r: f64) -> Option<f64> {
        let meets = |u: f64| self.feasible(d, v, u, r);
        let j = |u: f64| self.cost(v, u);
        let grid: Vec<f64> = (0..=SCAN)
            .map(|i| -1.0 + 2.0 * i as f64 / SCAN as f64)
            .collect();
        let costs: Vec<f64> = grid.iter().map(|&u| j(u)).collect();
        let mut scan = Scan::new(self, d, v, r, &grid);
        let u0 = self.u.clamp(-1.0, 1.0);
        let i0 = ((u0 + 1.0) / 2.0 * SCAN as f64).round() as usize;
        // The grid point of the cost's unconstrained minimum (the first, if several).
        let minimum = || {
            costs
                .iter()
                .enumerate()
                .min_by(|a, b| a.1.total_cmp(b.1))
                .expect("a grid")
                .0
        };
        // The grid point to start from: the current input's when feasible, else the first
        // feasible point reached by walking down the violation from it.
        let start = if scan.violation(i0) <= 0.0 && i0 == 0 && u0 == -1.0 {
            // From the fallback's full braking, feasible: the solver heads for the cost's
            // unconstrained minimum and succeeds only when that is feasible.
            let k = minimum();
            if scan.violation(k) > 0.0 {
                return None;
            }
            k
        } else if scan.violation(i0) <= 0.0 {
            // From any other feasible input the solver heads for the cost's unconstrained
            // minimum; when that lies beyond the feasible interval but only just violates the
            // constraints (a narrow infeasible gap), it is taken, and the solve fails there.
            let k = minimum();
            let vk = scan.violation(k);
            if vk > 0.0 && vk < NARROW_GAP {
                return None;
            }
            i0
        } else {
            // The total violation, which the walk toward feasibility follows (as a restoration
            // phase minimises the l1 norm of the violations).
            let walk = |scan: &mut Scan, step: isize| -> Option<usize> {
                let mut i = i0 as isize;
                loop {
                    let n = i + step;
                    if n < 0 || n > SCAN as isize {
                        return None;
                    }
                    if scan.total(n as usize) > scan.total(i as usize) {
                        return None;
                    }
                    i = n;
                    if scan.violation(i as usize) <= 0.0 {
                        return Some(i as usize);
                    }
                }
            };
            let t0 = scan.total(i0);
            let left_down = i0 > 0 && scan.total(i0 - 1) <= t0;
            let right_down = i0 < SCAN && scan.total(i0 + 1) <= t0;
            // Down the steeper side of the total violation (a restoration phase follows its
            // gradient): a local minimum above zero on the way is a failure.
            let down = match (left_down, right_down) {
                (true, true) => {
                    if scan.total(i0 - 1) <= scan.total(i0 + 1) {
                        -1
                    } else {
                        1
                    }
                }
                (true, false) => -1,
                (false, true) => 1,
                (false, false) => return None,
            };
            walk(&mut scan, down)?
        };
        // The feasible interval around `start`, its ends refined by bisection.
        let (mut lo, mut hi) = (start, start);
        while lo > 0 && scan.feasible(lo - 1) {
            lo -= 1;
        }
        while hi < SCAN && scan.feasible(hi + 1) {
            hi += 1;
        }
        let edge = |feasible: f64, infeasible: f64| {
            let (mut a, mut b) = (feasible, infeasible);
            for _ in 0..40 {
                let m = 0.5 * (a + b);
                if meets(m) {
                    a = m;
                } else {
                    b = m;
                }
            }
            a
        };
        let a = if lo > 0 {
            edge(grid[lo], grid[lo - 1])
        } else {
            -1.0
        };
        let b = if hi < SCAN {
            edge(grid[hi], grid[hi + 1])
        } else {
            1.0
        };
        // The cost on [a, b]: the best grid point, then golden-section search around it. The grid
        // points' costs are the scan's.
        let mut best = a;
        let mut best_j = j(a);
        for (&u, &c) in grid[lo..=hi].iter().zip(&costs[lo..=hi]) {
            if c < best_j {
                best = u;
                best_j = c;
            }
        }
        let jb = j(b);
        if jb < best_j {
            best = b;
            best_j = jb;
        }
        let h = 2.0 / SCAN as f64;
        let (mut x0, mut x1) = ((best - h).max(a), (best + h).min(b));
        let phi = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..60 {
            let c = x1 - phi * (x1 - x0);
            let e = x0 + phi * (x1 - x0);
            if j(c) <= j(e) {
                x1 = e;
            } else {
                x0 = c;
            }
        }
        let u = 0.5 * (x0 + x1);
        Some(if j(u) <= best_j { u } else { best })
    }
}

/// The plan optimisation's scan of the input grid, evaluated where the search reads it and kept:
/// the largest constraint value and the total violation of a grid point from
/// [`CeiAgent::violations`], or only whether it is feasible from [`CeiAgent::feasible`] (the
/// same answer as the largest value being at most 0, from fewer risk estimates where it
/// is not).
struct Scan<'a> {
    agent: &'a CeiAgent,
    d: f64,
    v: f64,
    r: f64,
    grid: &'a [f64],
    values: Vec<Option<(f64, f64)>>,
    feasible: Vec<Option<bool>>,
}

impl<'a> Scan<'a> {
    fn new(agent: &'a CeiAgent, d: f64, v: f64, r: f64, grid: &'a [f64]) -> Self {
        Self {
            agent,
            d,
            v,
            r,
            grid,
            values: vec![None; grid.len()],
            feasible: vec![None; grid.len()],
        }
    }

    fn values(&mut self, i: usize) -> (f64, f64) {
        *self.values[i]
            .get_or_insert_with(|| self.agent.violations(self.d, self.v, self.grid[i], self.r))
    }

    /// The largest constraint value (risk - r) at grid point `i`.
    fn violation(&mut self, i: usize) -> f64 {
        self.values(i).0
    }

    /// The sum of the constraint violations at grid point `i`.
    fn total(&mut self, i: usize) -> f64 {
        self.values(i).1
    }

    /// Whether grid point `i` meets every risk constraint.
    fn feasible(&mut self, i: usize) -> bool {
        if let Some((worst, _)) = self.values[i] {
            return worst <= 0.0;
        }
        *self.feasible[i]
            .get_or_insert_with(|| self.agent.feasible(self.d, self.v, self.grid[i], self.r))
    }
}
