//! A CEI-style human driver, after Siebinga, Zgonnikov and Abbink (2024), "A model of
//! communication-enabled traffic interactions" (tud-hri).
//!
//! The driver is *satisficing*, not optimising:
//!
//! 1. **Belief about the other car.** From what it sees of the ego (position, velocity, and the
//!    mean acceleration over the last `memory` seconds) it predicts the ego's position along the
//!    conflict axis as a Gaussian, `S_e(t) ~ N(m(t), sd(t)^2)` with
//!    `m(t) = s_e + v_e t + a_e t^2 / 2` (never reversing) and `sd(t) = sd0 + rate t`: the spread
//!    grows with prediction time. In the merge it also predicts the ego's lateral position,
//!    `D_e(t) ~ N(d_e + d_dot_e t, (sd0_d + rate_d t)^2)`, since the ego is only a threat once it
//!    is in the lane.
//! 2. **Perceived risk of a plan.** A plan is a constant acceleration `a` held over
//!    `plan_horizon` seconds. Its perceived risk is the largest, over the `n = risk_samples`
//!    instants `t_j = j T / n` (j = 1..n: what the plan can still change), of the probability that the ego occupies the conflict interval when the
//!    human would:
//!    * merge: `P(|S_e(t) - s_h(t)| < L + margin) * P(D_e(t) > lane boundary)`;
//!    * crossing: `P(S_e(t) in ego zone +- margin)` at the instants when the human's own position
//!      `s_h(t)` lies in its conflict zone (zero otherwise).
//! 3. **Satisficing.** It keeps its current plan while the plan's perceived risk stays within
//!    `[risk_lower, risk_upper]` (and the plan is younger than its horizon). When risk leaves the
//!    band it replans: `min_a (v(T) - v_pref)^2 + a^2` subject to `risk(a) <= risk_target`, over
//!    `a` in `[accel_min, accel_max]` (the unconstrained optimum `a* = T (v_pref - v) / (T^2 + 1)`
//!    first, then a grid of step `accel_grid_step`); when no plan meets the target it takes the
//!    one with the least mean risk over the instants (the least exposure; the maximum alone is
//!    often the same for every plan when the conflict is imminent).
//!
//! When a vehicle is directly ahead of it in its lane (another car, or the ego once its centre
//! is over the lane line), it also follows it with the IDM: the applied acceleration is the
//! smaller of the plan's and the IDM's.
//!
//! The type sets the risk band, the preferred speed `v_pref = v0 + speed_offset`, the
//! acceleration bounds, the headway and the conflict margin: aggressive drivers tolerate high
//! risk and want to go faster, cooperative ones replan (yield) at low risk. The driver is
//! deterministic given the initial condition and the ego's motion; it sees the ego, never the
//! ego's plan. What we simplify: one conflict per driver, a scalar plan (constant acceleration)
//! rather than a spline, a Gaussian rather than a particle belief, and no explicit communication
//! channel beyond motion.

use super::config::{HumanConfig, HumanTypeConfig};
use super::idm::{IdmParams, Leader};
use crate::math::{normal_cdf, normal_interval_probability};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// The latent driver type (the ego never reads it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HumanType {
    Aggressive,
    Neutral,
    Cooperative,
}

impl HumanType {
    pub const ALL: [HumanType; 3] = [Self::Aggressive, Self::Neutral, Self::Cooperative];

    pub fn name(self) -> &'static str {
        match self {
            Self::Aggressive => "aggressive",
            Self::Neutral => "neutral",
            Self::Cooperative => "cooperative",
        }
    }

    pub fn index(self) -> usize {
        self as usize
    }
}

/// Where the driver's conflict with the ego lies, in its own lane coordinate and the ego's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ConflictModel {
    /// The ego joins the human's lane from the side. Longitudinal coordinates are shared (the
    /// ego's `s` and the human's `s` are measured along the same axis); the ego is in the lane
    /// when its lateral position exceeds `lane_boundary`.
    Merge {
        lane_boundary: f64,
        lane_center: f64,
    },
    /// The ego crosses the human's lane. The human is in the conflict when its `s` lies in
    /// `human_zone`, the ego when its path coordinate lies in `ego_zone`.
    Crossing {
        human_zone: (f64, f64),
        ego_zone: (f64, f64),
    },
}

/// What the human sees of the ego at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EgoView {
    /// Position along the conflict axis (m).
    pub s: f64,
    /// Velocity along it (m/s).
    pub v: f64,
    /// Lateral position (m; merge only).
    pub d: f64,
    /// Lateral velocity (m/s; merge only).
    pub d_dot: f64,
}

/// The validated parameters of one driver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CeiParams {
    pub human_type: HumanType,
    pub risk_lower: f64,
    pub risk_upper: f64,
    pub risk_target: f64,
    pub preferred_speed: f64,
    pub accel_min: f64,
    pub accel_max: f64,
    pub conflict_margin: f64,
    pub plan_horizon: f64,
    pub risk_samples: u32,
    pub accel_grid_step: f64,
    /// Steps over which the ego's mean acceleration is taken.
    pub memory_steps: usize,
    pub position_spread: [f64; 2],
    pub lateral_spread: [f64; 2],
    pub vehicle_length: f64,
    pub idm: IdmParams,
}

impl CeiParams {
    /// The parameters of a driver of type `ty` whose initial speed is `v0`.
    pub fn from_config(
        h: &HumanConfig,
        ty: HumanType,
        v0: f64,
        dt: f64,
        vehicle_length: f64,
    ) -> Self {
        let t: &HumanTypeConfig = match ty {
            HumanType::Aggressive => &h.aggressive,
            HumanType::Neutral => &h.neutral,
            HumanType::Cooperative => &h.cooperative,
        };
        let preferred_speed = (v0 + t.speed_offset).max(0.5);
        Self {
            human_type: ty,
            risk_lower: t.risk_lower,
            risk_upper: t.risk_upper,
            risk_target: t.risk_target,
            preferred_speed,
            accel_min: t.accel_min,
            accel_max: t.accel_max,
            conflict_margin: t.conflict_margin,
            plan_horizon: h.plan_horizon,
            risk_samples: h.risk_samples,
            accel_grid_step: h.accel_grid_step,
            memory_steps: (h.memory / dt).round().max(1.0) as usize,
            position_spread: h.position_spread,
            lateral_spread: h.lateral_spread,
            vehicle_length,
            idm: IdmParams {
                desired_speed: preferred_speed,
                time_headway: t.time_headway,
                accel_max: t.accel_max,
                decel_comfort: h.decel_comfort,
                min_gap: h.min_gap,
            },
        }
    }
}

/// The ego's predicted motion as the human believes it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct EgoForecast {
    s: f64,
    v: f64,
    a: f64,
    d: f64,
    d_dot: f64,
}

/// Position after `t` seconds from `(s, v)` under constant `a`, stopping rather than reversing.
#[inline]
fn position(s: f64, v: f64, a: f64, t: f64) -> f64 {
    if a < 0.0 && v + a * t < 0.0 {
        s + v * v / (-2.0 * a)
    } else {
        s + v * t + 0.5 * a * t * t
    }
}

/// What the driver decided at one step (recorded in traces).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CeiDecision {
    /// Applied acceleration (m/s^2).
    pub accel: f64,
    /// The current plan's acceleration (m/s^2).
    pub plan_accel: f64,
    /// Perceived risk of the current plan.
    pub perceived_risk: f64,
    /// Whether it replanned at this step.
    pub replanned: bool,
}

/// A CEI driver's state.
#[derive(Debug, Clone)]
pub struct CeiDriver {
    pub params: CeiParams,
    plan_accel: f64,
    plan_age: f64,
    planned: bool,
    ego_speed_history: VecDeque<f64>,
    replans: u32,
}

impl CeiDriver {
    pub fn new(params: CeiParams) -> Self {
        Self {
            params,
            plan_accel: 0.0,
            plan_age: 0.0,
            planned: false,
            ego_speed_history: VecDeque::with_capacity(params.memory_steps + 1),
            replans: 0,
        }
    }

    /// How many times it has replanned.
    pub fn replans(&self) -> u32 {
        self.replans
    }

    /// Decides the acceleration for the next step from its own state `(s, v)`, what it sees of
    /// the ego, and the vehicle directly ahead of it (if any).
    pub fn decide(
        &mut self,
        s: f64,
        v: f64,
        ego: &EgoView,
        conflict: &ConflictModel,
        leader: Option<Leader>,
        dt: f64,
    ) -> CeiDecision {
        let p = self.params;
        if self.ego_speed_history.len() > p.memory_steps {
            self.ego_speed_history.pop_front();
        }
        self.ego_speed_history.push_back(ego.v);
        let n = self.ego_speed_history.len();
        let ego_accel = if n > 1 {
            (self.ego_speed_history[n - 1] - self.ego_speed_history[0]) / ((n - 1) as f64 * dt)
        } else {
            0.0
        };
        let forecast = EgoForecast {
            s: ego.s,
            v: ego.v.max(0.0),
            a: ego_accel,
            d: ego.d,
            d_dot: ego.d_dot,
        };
        let mut risk = self.perceived_risk(s, v, self.plan_accel, &forecast, conflict);
        let replan = !self.planned
            || risk > p.risk_upper
            || risk < p.risk_lower
            || self.plan_age + 1e-9 >= p.plan_horizon;
        if replan {
            let (a, r) = self.replan(s, v, &forecast, conflict);
            self.plan_accel = a;
            risk = r;
            self.plan_age = 0.0;
            self.planned = true;
            self.replans += 1;
        }
        self.plan_age += dt;
        let mut accel = self.plan_accel;
        if let Some(l) = leader {
            accel = accel.min(p.idm.accel(v, Some(l)));
        }
        CeiDecision {
            accel: accel.clamp(p.accel_min, p.accel_max),
            plan_accel: self.plan_accel,
            perceived_risk: risk,
            replanned: replan,
        }
    }

    fn plan_cost(&self, v: f64, a: f64) -> f64 {
        let vt = (v + a * self.params.plan_horizon).max(0.0);
        (vt - self.params.preferred_speed).powi(2) + a * a
    }

    /// The least-cost plan whose perceived risk is at most the target (the least risky plan when
    /// none is), with its risk.
    fn replan(&self, s: f64, v: f64, f: &EgoForecast, c: &ConflictModel) -> (f64, f64) {
        let p = &self.params;
        let t = p.plan_horizon;
        let a_star = (t * (p.preferred_speed - v) / (t * t + 1.0)).clamp(p.accel_min, p.accel_max);
        let r_star = self.perceived_risk(s, v, a_star, f, c);
        if r_star <= p.risk_target {
            return (a_star, r_star);
        }
        let steps = ((p.accel_max - p.accel_min) / p.accel_grid_step).floor() as usize;
        let mut best: Option<(f64, f64, f64)> = None; // (cost, a, risk) among feasible
        let mut safest = (f64::INFINITY, 0.0, 0.0); // (mean risk, a, risk)
        for k in 0..=steps + 1 {
            let a = (p.accel_min + k as f64 * p.accel_grid_step).min(p.accel_max);
            let (r, mean) = self.risk_profile(s, v, a, f, c);
            let cost = self.plan_cost(v, a);
            if r <= p.risk_target && best.is_none_or(|b| cost < b.0) {
                best = Some((cost, a, r));
            }
            if mean < safest.0 {
                safest = (mean, a, r);
            }
        }
        match best {
            Some((_, a, r)) => (a, r),
            None => (safest.1, safest.2),
        }
    }

    /// Perceived risk of holding acceleration `a` from `(s, v)` (section 2 of the module docs).
    fn perceived_risk(&self, s: f64, v: f64, a: f64, f: &EgoForecast, c: &ConflictModel) -> f64 {
        self.risk_profile(s, v, a, f, c).0
    }

    /// The maximum and the mean of the conflict probability over the plan's instants.
    fn risk_profile(
        &self,
        s: f64,
        v: f64,
        a: f64,
        f: &EgoForecast,
        c: &ConflictModel,
    ) -> (f64, f64) {
        let p = &self.params;
        let n = p.risk_samples;
        let mut worst: f64 = 0.0;
        let mut sum = 0.0;
        for j in 1..=n {
            let t = p.plan_horizon * f64::from(j) / f64::from(n);
            let sh = position(s, v, a, t);
            let me = position(f.s, f.v, f.a, t);
            let sd = p.position_spread[0] + p.position_spread[1] * t;
            let r = match *c {
                ConflictModel::Merge {
                    lane_boundary,
                    lane_center,
                } => {
                    let reach = p.vehicle_length + p.conflict_margin;
                    let long = normal_interval_probability(me, sd, sh - reach, sh + reach);
                    if long < 1e-6 {
                        0.0
                    } else {
                        let md = (f.d + f.d_dot * t).min(lane_center);
                        let sdd = p.lateral_spread[0] + p.lateral_spread[1] * t;
                        long * normal_cdf((md - lane_boundary) / sdd)
                    }
                }
                ConflictModel::Crossing {
                    human_zone,
                    ego_zone,
                } => {
                    if sh > human_zone.0 && sh < human_zone.1 {
                        normal_interval_probability(
                            me,
                            sd,
                            ego_zone.0 - p.conflict_margin,
                            ego_zone.1 + p.conflict_margin,
                        )
                    } else {
                        0.0
                    }
                }
            };
            worst = worst.max(r);
            sum += r;
        }
        (worst, sum / f64::from(n))
    }
}
