//! Scenario files: serde mirrors of `experiments/paper_merge.toml` and
//! `experiments/paper_intersection.toml`, parsed and validated once.
//!
//! Every field is required and unknown fields are rejected, so a file says everything about the
//! world it describes; the two paper files are compiled in as the defaults
//! ([`ScenarioConfig::builtin`]). Errors are one line and name the file, the dotted field, the
//! value and what is allowed.

pub use crate::config::ConfigError;
use crate::config::{Choice, ConfigFile, FieldError, Source};
pub use crate::human::config::{HumanConfig, HumanTypeConfig};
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

/// `[road]` of the merge.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MergeRoadConfig {
    pub lane_width: f64,
    pub merge_point: f64,
    pub ramp_end: f64,
}

/// `[success]` of the merge.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MergeSuccessConfig {
    pub lateral_tolerance: f64,
    pub heading_tolerance: f64,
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

/// `[traffic]` of the merge: further main-lane vehicles driven by the IDM.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrafficConfig {
    pub count: u32,
    pub headway: Interval,
    pub speed: Interval,
    pub time_headway: f64,
    pub accel_max: f64,
    pub decel_comfort: f64,
    pub min_gap: f64,
}

/// A lane-merge scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MergeConfig {
    pub scenario: String,
    pub sim: SimConfig,
    pub sensor: SensorConfig,
    pub vehicle: VehicleConfig,
    pub ego: EgoConfig,
    pub road: MergeRoadConfig,
    pub success: MergeSuccessConfig,
    pub initial: InitialConfig,
    pub traffic: TrafficConfig,
    pub human: HumanConfig,
}

/// `[road]` of the intersection.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntersectionRoadConfig {
    pub lane_width: f64,
}

/// An intersection scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntersectionConfig {
    pub scenario: String,
    pub sim: SimConfig,
    pub sensor: SensorConfig,
    pub vehicle: VehicleConfig,
    pub ego: EgoConfig,
    pub road: IntersectionRoadConfig,
    pub initial: InitialConfig,
    pub human: HumanConfig,
}

/// The scenario families the engine ships.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum ScenarioKind {
    /// Lane merge from an on-ramp.
    Merge,
    /// Unsignalled four-way intersection.
    Intersection,
}

impl ScenarioKind {
    pub const ALL: [ScenarioKind; 2] = [ScenarioKind::Merge, ScenarioKind::Intersection];

    pub fn name(self) -> &'static str {
        match self {
            Self::Merge => "merge",
            Self::Intersection => "intersection",
        }
    }
}

impl crate::config::Choice for ScenarioKind {
    const CHOICES: &'static [Self] = &Self::ALL;

    fn name(self) -> &'static str {
        ScenarioKind::name(self)
    }

    fn about(self) -> &'static str {
        match self {
            Self::Merge => "Lane merge from an on-ramp",
            Self::Intersection => "Unsignalled four-way intersection",
        }
    }
}

impl fmt::Display for ScenarioKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A validated scenario file.
#[derive(Debug, Clone)]
pub enum ScenarioConfig {
    Merge(MergeConfig),
    Intersection(IntersectionConfig),
}

/// The text of the built-in paper scenario files.
pub struct PaperFiles {
    /// `experiments/paper_merge.toml`
    pub merge: &'static str,
    /// `experiments/paper_intersection.toml`
    pub intersection: &'static str,
}

/// The built-in paper scenarios, compiled in.
pub const PAPER: PaperFiles = PaperFiles {
    merge: include_str!("../../experiments/paper_merge.toml"),
    intersection: include_str!("../../experiments/paper_intersection.toml"),
};

impl ScenarioConfig {
    /// The paper's scenario of this kind (the compiled-in `experiments/paper_*.toml`).
    pub fn builtin(kind: ScenarioKind) -> Self {
        let (text, name) = match kind {
            ScenarioKind::Merge => (PAPER.merge, "experiments/paper_merge.toml"),
            ScenarioKind::Intersection => {
                (PAPER.intersection, "experiments/paper_intersection.toml")
            }
        };
        Self::from_toml_str(text, name).expect("the built-in scenario files are valid (tested)")
    }

    /// Reads and validates a scenario file.
    pub fn from_path(path: &std::path::Path) -> Result<Self, ConfigError> {
        crate::config::read(path)
    }

    /// Parses and validates scenario text; `source_name` names it in errors.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self, ConfigError> {
        crate::config::parse_named(text, source_name)
    }

    pub fn kind(&self) -> ScenarioKind {
        match self {
            Self::Merge(_) => ScenarioKind::Merge,
            Self::Intersection(_) => ScenarioKind::Intersection,
        }
    }

    pub fn sim(&self) -> &SimConfig {
        match self {
            Self::Merge(c) => &c.sim,
            Self::Intersection(c) => &c.sim,
        }
    }

    pub fn sensor(&self) -> &SensorConfig {
        match self {
            Self::Merge(c) => &c.sensor,
            Self::Intersection(c) => &c.sensor,
        }
    }

    pub fn vehicle(&self) -> &VehicleConfig {
        match self {
            Self::Merge(c) => &c.vehicle,
            Self::Intersection(c) => &c.vehicle,
        }
    }

    pub fn ego(&self) -> &EgoConfig {
        match self {
            Self::Merge(c) => &c.ego,
            Self::Intersection(c) => &c.ego,
        }
    }

    pub fn initial(&self) -> &InitialConfig {
        match self {
            Self::Merge(c) => &c.initial,
            Self::Intersection(c) => &c.initial,
        }
    }

    pub fn human(&self) -> &HumanConfig {
        match self {
            Self::Merge(c) => &c.human,
            Self::Intersection(c) => &c.human,
        }
    }

    fn check_ranges(&self) -> Result<(), FieldError> {
        let c = Checker;
        let sim = self.sim();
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
        let s = self.sensor();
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
        let v = self.vehicle();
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
        let e = self.ego();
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
        let i = self.initial();
        c.range(
            "initial.ego_speed",
            i.ego_speed,
            0.0,
            e.speed_max,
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
        self.validate_human(&c)?;
        match self {
            Self::Merge(m) => {
                let r = &m.road;
                c.check(
                    "road.lane_width",
                    r.lane_width,
                    r.lane_width >= v.width && r.lane_width <= 10.0,
                    "must be at least vehicle.width and at most 10 m",
                )?;
                c.check(
                    "road.merge_point",
                    r.merge_point,
                    r.merge_point.is_finite() && r.merge_point.abs() <= 1e4,
                    "must be a finite x within 10 km of the origin",
                )?;
                c.check(
                    "road.ramp_end",
                    r.ramp_end,
                    r.ramp_end > r.merge_point && r.ramp_end <= r.merge_point + 1e4,
                    "must lie beyond road.merge_point (and within 10 km of it)",
                )?;
                let sc = &m.success;
                c.check(
                    "success.lateral_tolerance",
                    sc.lateral_tolerance,
                    sc.lateral_tolerance > 0.0 && sc.lateral_tolerance <= r.lane_width / 2.0,
                    "must be in (0, road.lane_width / 2] m",
                )?;
                c.check(
                    "success.heading_tolerance",
                    sc.heading_tolerance,
                    sc.heading_tolerance > 0.0 && sc.heading_tolerance <= 1.0,
                    "must be in (0, 1] rad",
                )?;
                let t = &m.traffic;
                c.check(
                    "traffic.count",
                    f64::from(t.count),
                    t.count <= 64,
                    "must be an integer in [0, 64]",
                )?;
                c.range("traffic.headway", t.headway, 0.0, 1e3, "m")?;
                c.range("traffic.speed", t.speed, 0.0, 70.0, "m/s")?;
                c.check(
                    "traffic.time_headway",
                    t.time_headway,
                    t.time_headway > 0.0 && t.time_headway <= 10.0,
                    "must be in (0, 10] s",
                )?;
                c.check(
                    "traffic.accel_max",
                    t.accel_max,
                    t.accel_max > 0.0 && t.accel_max <= 10.0,
                    "must be in (0, 10] m/s^2",
                )?;
                c.check(
                    "traffic.decel_comfort",
                    t.decel_comfort,
                    t.decel_comfort > 0.0 && t.decel_comfort <= 10.0,
                    "must be in (0, 10] m/s^2",
                )?;
                c.check(
                    "traffic.min_gap",
                    t.min_gap,
                    (0.0..=50.0).contains(&t.min_gap),
                    "must be in [0, 50] m",
                )?;
            }
            Self::Intersection(x) => {
                let r = &x.road;
                c.check(
                    "road.lane_width",
                    r.lane_width,
                    r.lane_width >= v.width && r.lane_width <= 10.0,
                    "must be at least vehicle.width and at most 10 m",
                )?;
            }
        }
        Ok(())
    }

    fn validate_human(&self, c: &Checker) -> Result<(), FieldError> {
        let h = self.human();
        c.check(
            "human.plan_horizon",
            h.plan_horizon,
            h.plan_horizon > 0.0 && h.plan_horizon <= 20.0,
            "must be in (0, 20] s",
        )?;
        c.check(
            "human.risk_samples",
            f64::from(h.risk_samples),
            (1..=1000).contains(&h.risk_samples),
            "must be an integer in [1, 1000]",
        )?;
        c.check(
            "human.accel_grid_step",
            h.accel_grid_step,
            h.accel_grid_step >= 0.01 && h.accel_grid_step <= 5.0,
            "must be in [0.01, 5] m/s^2",
        )?;
        c.check(
            "human.memory",
            h.memory,
            (0.0..=10.0).contains(&h.memory),
            "must be in [0, 10] s",
        )?;
        for (name, [sd0, rate]) in [
            ("human.position_spread", h.position_spread),
            ("human.lateral_spread", h.lateral_spread),
        ] {
            c.check(
                &format!("{name}[0]"),
                sd0,
                sd0 > 0.0 && sd0 <= 100.0,
                "must be in (0, 100] m",
            )?;
            c.check(
                &format!("{name}[1]"),
                rate,
                (0.0..=100.0).contains(&rate),
                "must be in [0, 100] m/s",
            )?;
        }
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
        for (name, t) in [
            ("aggressive", &h.aggressive),
            ("neutral", &h.neutral),
            ("cooperative", &h.cooperative),
        ] {
            let f = |k: &str| format!("human.{name}.{k}");
            c.check(
                &f("risk_lower"),
                t.risk_lower,
                (0.0..=1.0).contains(&t.risk_lower),
                "must be a probability in [0, 1]",
            )?;
            c.check(
                &f("risk_upper"),
                t.risk_upper,
                t.risk_upper >= t.risk_lower && t.risk_upper <= 1.0,
                "must be in [risk_lower, 1]",
            )?;
            c.check(
                &f("risk_target"),
                t.risk_target,
                t.risk_target >= t.risk_lower && t.risk_target <= t.risk_upper,
                "must be in [risk_lower, risk_upper]",
            )?;
            c.check(
                &f("speed_offset"),
                t.speed_offset,
                t.speed_offset.is_finite() && t.speed_offset.abs() <= 30.0,
                "must be in [-30, 30] m/s",
            )?;
            c.check(
                &f("accel_min"),
                t.accel_min,
                t.accel_min < 0.0 && t.accel_min >= -20.0,
                "must be in [-20, 0) m/s^2",
            )?;
            c.check(
                &f("accel_max"),
                t.accel_max,
                t.accel_max > 0.0 && t.accel_max <= 20.0,
                "must be in (0, 20] m/s^2",
            )?;
            c.check(
                &f("time_headway"),
                t.time_headway,
                t.time_headway > 0.0 && t.time_headway <= 10.0,
                "must be in (0, 10] s",
            )?;
            c.check(
                &f("conflict_margin"),
                t.conflict_margin,
                (0.0..=50.0).contains(&t.conflict_margin),
                "must be in [0, 50] m",
            )?;
        }
        Ok(())
    }
}

impl ConfigFile for ScenarioConfig {
    /// Read as a table first: its `scenario` key says which file type the rest is.
    type Raw = toml::Table;

    fn validate(table: toml::Table, _source: &Source) -> Result<Self, FieldError> {
        let kind = match table.get("scenario") {
            None => {
                return Err(FieldError::message(
                    "scenario",
                    format!("missing (allowed: {})", ScenarioKind::names()),
                ));
            }
            Some(toml::Value::String(s)) if s == "merge" => ScenarioKind::Merge,
            Some(toml::Value::String(s)) if s == "intersection" => ScenarioKind::Intersection,
            Some(v) => {
                return Err(FieldError::new(
                    "scenario",
                    v,
                    format!("one of {}", ScenarioKind::names()),
                ));
            }
        };
        let value = toml::Value::Table(table);
        let config = match kind {
            ScenarioKind::Merge => Self::Merge(crate::config::deserialize(value)?),
            ScenarioKind::Intersection => Self::Intersection(crate::config::deserialize(value)?),
        };
        config.check_ranges()?;
        Ok(config)
    }
}

struct Checker;

impl Checker {
    fn check(&self, field: &str, value: f64, ok: bool, allowed: &str) -> Result<(), FieldError> {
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
    fn range(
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_files_parse_and_validate() {
        for kind in ScenarioKind::ALL {
            assert_eq!(ScenarioConfig::builtin(kind).kind(), kind);
        }
        let m = ScenarioConfig::builtin(ScenarioKind::Merge);
        assert_eq!(m.initial().ego_speed, Interval { lo: 7.0, hi: 10.0 });
        assert_eq!(m.initial().human_speed, Interval { lo: 8.0, hi: 12.0 });
        let x = ScenarioConfig::builtin(ScenarioKind::Intersection);
        assert_eq!(x.initial().ego_speed, Interval { lo: 4.0, hi: 6.0 });
        assert_eq!(x.initial().human_speed, Interval { lo: 5.0, hi: 8.0 });
        assert_eq!(x.sim().dt, 0.1);
    }
}
