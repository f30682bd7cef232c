//! The sections every scenario file has, and the ones scenario modules share.
//!
//! A scenario file is `scenario = "<name>"`, the common sections (`[sim]`, `[sensor]`,
//! `[vehicle]`, `[ego]`, `[human]`: [`Common`]) and the scenario's own sections, which its module
//! reads ([`super::ScenarioType`]). Every field is required and unknown fields are rejected, so a
//! file says everything about the world it describes; the built-in files are compiled in as the
//! defaults. Errors are one line and name the file, the dotted field, the value and what is
//! allowed ([`Checker`] writes the range checks).

pub use crate::config::ConfigError;
use crate::config::FieldError;
use crate::human::HumanType;
pub use crate::human::config::{HumanConfig, HumanTypeConfig};
use crate::rng::CounterRng;
use crate::vehicle::{EgoLimits, Footprint};
use serde::Deserialize;
use std::fmt;

/// A closed interval `[lo, hi]` written as a two-element array.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(try_from = "Vec<f64>")]
pub struct Interval {
    pub lo: f64,
    pub hi: f64,
}

impl TryFrom<Vec<f64>> for Interval {
    type Error = String;
    fn try_from(v: Vec<f64>) -> Result<Self, String> {
        match v.as_slice() {
            [lo, hi] => Ok(Self { lo: *lo, hi: *hi }),
            _ => Err(format!(
                "expected a range [low, high] of two numbers, got {} number(s) {v:?}",
                v.len()
            )),
        }
    }
}

impl fmt::Display for Interval {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "[{}, {}]", self.lo, self.hi)
    }
}

/// `[sim]`
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// Simulation and planning step (s).
    pub dt: f64,
    /// The maneuver must complete by then (s).
    pub time_limit: f64,
    /// Time simulated after completion (s); collisions in it still fail the episode.
    pub settle_time: f64,
}

/// `[sensor]`
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorConfig {
    /// Standard deviation of the observed human positions (m).
    pub position_std: f64,
    /// Standard deviation of the observed human speeds (m/s).
    pub velocity_std: f64,
}

/// `[vehicle]`
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleConfig {
    pub length: f64,
    pub width: f64,
}

/// `[ego]`
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EgoConfig {
    pub accel_min: f64,
    pub accel_max: f64,
    pub yaw_rate_max: f64,
    pub speed_max: f64,
}

/// `[initial]`: the ranges initial conditions are drawn from, uniformly.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialConfig {
    pub ego_speed: Interval,
    pub human_speed: Interval,
    pub ego_arrival_time: Interval,
    pub arrival_offset: Interval,
}

/// A start drawn from an [`InitialConfig`]: both speeds, both arrival times at the reference
/// point and the interacting human's type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArrivalDraw {
    pub ego_speed: f64,
    pub ego_arrival: f64,
    pub human_speed: f64,
    /// The ego's arrival time plus the offset, never negative.
    pub human_arrival: f64,
    pub human_type: HumanType,
}

impl InitialConfig {
    /// Draws a start from `rng`: the ego's speed, its arrival time, the human's speed, the
    /// offset, then the human's type (this order is what every pinned start depends on).
    pub fn draw(&self, common: &Common, rng: &mut CounterRng) -> ArrivalDraw {
        let ego_speed = rng.uniform_in(self.ego_speed.lo, self.ego_speed.hi);
        let ego_arrival = rng.uniform_in(self.ego_arrival_time.lo, self.ego_arrival_time.hi);
        let human_speed = rng.uniform_in(self.human_speed.lo, self.human_speed.hi);
        let offset = rng.uniform_in(self.arrival_offset.lo, self.arrival_offset.hi);
        let human_type = common.draw_type(rng);
        ArrivalDraw {
            ego_speed,
            ego_arrival,
            human_speed,
            human_arrival: (ego_arrival + offset).max(0.0),
            human_type,
        }
    }

    /// Checks the ranges (speeds at most `speed_max` for the ego).
    pub fn check(&self, speed_max: f64) -> Result<(), FieldError> {
        let c = Checker;
        let i = self;
        c.range(
            "initial.ego_speed",
            i.ego_speed,
            0.0,
            speed_max,
            "m/s (at most ego.speed_max)",
        )?;
        c.range("initial.human_speed", i.human_speed, 0.0, 70.0, "m/s")?;
        c.range(
            "initial.ego_arrival_time",
            i.ego_arrival_time,
            0.0,
            60.0,
            "s",
        )?;
        c.range("initial.arrival_offset", i.arrival_offset, -60.0, 60.0, "s")?;
        Ok(())
    }
}

/// The common sections of a scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Common {
    /// The scenario's name (its type in the registry, [`super::ScenarioKind`]).
    pub scenario: String,
    pub sim: SimConfig,
    pub sensor: SensorConfig,
    pub vehicle: VehicleConfig,
    pub ego: EgoConfig,
    /// The CEI drivers' parameters (`[human]`): required by the scenarios whose humans are
    /// those drivers (the merge, the intersection); a scenario with drivers of its own (the
    /// symmetric merge's CEI agents) has none.
    #[serde(default)]
    pub human: Option<HumanConfig>,
}

/// The keys of the common sections (everything else in a file is the scenario's own).
pub const COMMON_KEYS: [&str; 6] = ["scenario", "sim", "sensor", "vehicle", "ego", "human"];

impl Common {
    /// The ego's and the humans' footprint.
    pub fn footprint(&self) -> Footprint {
        Footprint {
            length: self.vehicle.length,
            width: self.vehicle.width,
        }
    }

    /// The ego's actuator limits.
    pub fn limits(&self) -> EgoLimits {
        EgoLimits {
            accel_min: self.ego.accel_min,
            accel_max: self.ego.accel_max,
            yaw_rate_max: self.ego.yaw_rate_max,
            speed_max: self.ego.speed_max,
        }
    }

    /// The interacting human's type, drawn by `human.type_weights` from one uniform of `rng`
    /// (neutral without a `[human]` section).
    pub fn draw_type(&self, rng: &mut CounterRng) -> HumanType {
        let w = self
            .human
            .as_ref()
            .map_or([0.0, 1.0, 0.0], |h| h.type_weights);
        let u = rng.uniform() * w.iter().sum::<f64>();
        if u < w[0] {
            HumanType::Aggressive
        } else if u < w[0] + w[1] || w[2] == 0.0 {
            HumanType::Neutral
        } else {
            HumanType::Cooperative
        }
    }

    /// Checks the common sections' ranges.
    pub fn check(&self) -> Result<(), FieldError> {
        let c = Checker;
        let sim = &self.sim;
        c.check(
            "sim.dt",
            sim.dt,
            sim.dt > 0.0 && sim.dt <= 1.0,
            "must be in (0, 1] s",
        )?;
        c.check(
            "sim.time_limit",
            sim.time_limit,
            sim.time_limit >= sim.dt && sim.time_limit <= 3600.0,
            "must be at least sim.dt and at most 3600 s",
        )?;
        c.check(
            "sim.settle_time",
            sim.settle_time,
            (0.0..=60.0).contains(&sim.settle_time),
            "must be in [0, 60] s",
        )?;
        let s = &self.sensor;
        c.check(
            "sensor.position_std",
            s.position_std,
            (0.0..=10.0).contains(&s.position_std),
            "must be in [0, 10] m",
        )?;
        c.check(
            "sensor.velocity_std",
            s.velocity_std,
            (0.0..=10.0).contains(&s.velocity_std),
            "must be in [0, 10] m/s",
        )?;
        let v = &self.vehicle;
        c.check(
            "vehicle.length",
            v.length,
            v.length > 0.0 && v.length <= 30.0,
            "must be in (0, 30] m",
        )?;
        c.check(
            "vehicle.width",
            v.width,
            v.width > 0.0 && v.width <= 5.0,
            "must be in (0, 5] m",
        )?;
        let e = &self.ego;
        c.check(
            "ego.accel_min",
            e.accel_min,
            e.accel_min < 0.0 && e.accel_min >= -20.0,
            "must be in [-20, 0) m/s^2",
        )?;
        c.check(
            "ego.accel_max",
            e.accel_max,
            e.accel_max > 0.0 && e.accel_max <= 20.0,
            "must be in (0, 20] m/s^2",
        )?;
        c.check(
            "ego.yaw_rate_max",
            e.yaw_rate_max,
            e.yaw_rate_max > 0.0 && e.yaw_rate_max <= 5.0,
            "must be in (0, 5] rad/s",
        )?;
        c.check(
            "ego.speed_max",
            e.speed_max,
            e.speed_max > 0.0 && e.speed_max <= 70.0,
            "must be in (0, 70] m/s",
        )?;
        match &self.human {
            Some(h) => Self::validate_human(h, self.sim.dt, &c),
            None => Ok(()),
        }
    }

    /// The `[human]` section, which a scenario whose humans are CEI drivers requires.
    pub fn require_human(&self, scenario: &str) -> Result<&HumanConfig, FieldError> {
        self.human.as_ref().ok_or_else(|| {
            FieldError::message(
                "human",
                format!("missing (the {scenario} scenario's drivers are set there)"),
            )
        })
    }

    fn validate_human(h: &HumanConfig, dt: f64, c: &Checker) -> Result<(), FieldError> {
        c.check(
            "human.horizon",
            h.horizon,
            h.horizon > 0.0 && h.horizon <= 20.0,
            "must be in (0, 20] s",
        )?;
        c.check(
            "human.belief_frequency",
            h.belief_frequency,
            h.belief_frequency > 0.0
                && h.belief_frequency <= 100.0
                && is_whole(h.horizon * h.belief_frequency),
            "must be in (0, 100] Hz with a whole number of belief instants over human.horizon",
        )?;
        c.check(
            "human.plan_step",
            h.plan_step,
            h.plan_step > 0.0
                && h.plan_step <= 1.0
                && is_whole(1.0 / (h.belief_frequency * h.plan_step)),
            "must be in (0, 1] s and divide the belief interval 1 / human.belief_frequency",
        )?;
        c.check(
            "human.memory",
            h.memory,
            h.memory > 0.0 && h.memory <= 10.0 && is_whole(h.memory / dt),
            &format!("must be in (0, 10] s and a whole number of sim.dt ({dt} s)"),
        )?;
        c.check(
            "human.saturation_time",
            h.saturation_time,
            (0.0..=30.0).contains(&h.saturation_time)
                && (h.saturation_time == 0.0 || is_whole(h.saturation_time / dt)),
            &format!("must be in [0, 30] s and a whole number of sim.dt ({dt} s)"),
        )?;
        c.check(
            "human.max_comfortable_accel",
            h.max_comfortable_accel,
            h.max_comfortable_accel > 0.0 && h.max_comfortable_accel <= 20.0,
            "must be in (0, 20] m/s^2",
        )?;
        c.check(
            "human.sigma_factor",
            h.sigma_factor,
            (1.0..=10.0).contains(&h.sigma_factor),
            "must be in [1, 10]",
        )?;
        c.check(
            "human.max_accel",
            h.max_accel,
            h.max_accel > 0.0 && h.max_accel <= 20.0,
            "must be in (0, 20] m/s^2",
        )?;
        let [sd0, rate] = h.lateral_spread;
        c.check(
            "human.lateral_spread[0]",
            sd0,
            sd0 > 0.0 && sd0 <= 100.0,
            "must be in (0, 100] m",
        )?;
        c.check(
            "human.lateral_spread[1]",
            rate,
            (0.0..=100.0).contains(&rate),
            "must be in [0, 100] m/s",
        )?;
        c.check(
            "human.time_headway",
            h.time_headway,
            h.time_headway > 0.0 && h.time_headway <= 10.0,
            "must be in (0, 10] s",
        )?;
        c.check(
            "human.decel_comfort",
            h.decel_comfort,
            h.decel_comfort > 0.0 && h.decel_comfort <= 10.0,
            "must be in (0, 10] m/s^2",
        )?;
        c.check(
            "human.min_gap",
            h.min_gap,
            (0.0..=50.0).contains(&h.min_gap),
            "must be in [0, 50] m",
        )?;
        for (k, w) in h.type_weights.iter().enumerate() {
            c.check(
                &format!("human.type_weights[{k}]"),
                *w,
                w.is_finite() && *w >= 0.0,
                "must be a finite weight >= 0",
            )?;
        }
        let total: f64 = h.type_weights.iter().sum();
        c.check(
            "human.type_weights",
            total,
            total > 0.0,
            "must not all be zero",
        )?;
        for ty in HumanType::ALL {
            let t = h.setting(ty);
            let table = format!("human.{}", ty.name());
            check_risk_bounds(&table, t.risk_lower, t.risk_upper)?;
            c.check(
                &format!("{table}.speed_offset"),
                t.speed_offset,
                t.speed_offset.is_finite() && t.speed_offset.abs() <= 30.0,
                "must be in [-30, 30] m/s",
            )?;
        }
        Ok(())
    }
}

/// Range checks that name the field, the value and what is allowed.
pub struct Checker;

impl Checker {
    /// `value` is finite and `ok`.
    pub fn check(
        &self,
        field: &str,
        value: f64,
        ok: bool,
        allowed: &str,
    ) -> Result<(), FieldError> {
        if ok && value.is_finite() {
            Ok(())
        } else {
            Err(FieldError::new(
                field.to_string(),
                value.to_string(),
                allowed.to_string(),
            ))
        }
    }

    /// A range `[lo, hi]` with `min <= lo <= hi <= max`.
    pub fn range(
        &self,
        field: &str,
        r: Interval,
        min: f64,
        max: f64,
        unit: &str,
    ) -> Result<(), FieldError> {
        let ok = r.lo.is_finite() && r.hi.is_finite() && r.lo >= min && r.hi <= max && r.lo <= r.hi;
        if ok {
            return Ok(());
        }
        let allowed = if r.lo > r.hi {
            format!("empty range (low > high); allowed: low <= high within [{min}, {max}] {unit}")
        } else {
            format!("must satisfy {min} <= low <= high <= {max} {unit}")
        };
        Err(FieldError::new(field, r, allowed))
    }
}

/// Checks a CEI agent's risk bounds (`table.risk_lower`, `table.risk_upper`): each in
/// [0.05, 1], the lower at most the upper.
pub fn check_risk_bounds(table: &str, lower: f64, upper: f64) -> Result<(), FieldError> {
    let c = Checker;
    c.check(
        &format!("{table}.risk_lower"),
        lower,
        (0.05..=1.0).contains(&lower),
        "must be in [0.05, 1]",
    )?;
    c.check(
        &format!("{table}.risk_upper"),
        upper,
        (0.05..=1.0).contains(&upper) && upper >= lower,
        &format!("must be in [0.05, 1] and at least {table}.risk_lower ({lower})"),
    )
}

/// Whether `x` is a whole number (to 1e-9).
fn is_whole(x: f64) -> bool {
    x.is_finite() && (x - x.round()).abs() < 1e-9 && x.round() >= 1.0
}
