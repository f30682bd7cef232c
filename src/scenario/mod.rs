//! Scenarios: a scenario is one module implementing [`ScenarioModel`] plus its TOML file.
//!
//! A [`Scenario`] is a validated scenario file: the common sections every file has
//! ([`config::Common`]: time step and limit, sensor, vehicle, ego limits, the human drivers'
//! parameters) and the scenario's model, which its own module builds from its own sections. The
//! model says everything that differs between scenarios:
//!
//! * its road, for figures ([`road::Road`]), and the ego's path frame (its planning coordinates);
//! * the ego's dynamics over one step (the default: the unicycle following the path-frame
//!   control, [`crate::vehicle::step_unicycle`]);
//! * the collision test (the default: footprint overlap), the gap metric, and the completion
//!   and failure rules;
//! * the initial-condition sampler, from the per-trial counter-based random stream (the same
//!   seed and trial give the same start on any machine);
//! * the human drivers it holds and what they see of the ego;
//! * its own metric columns beside the common ones ([`ScenarioMetric`]);
//! * the conflict as the ego's models, the evaluator (CPU and GPU) and the planners read it
//!   ([`Interaction`], one of the conflict kinds of [`conflict`]).
//!
//! Nothing outside a scenario's module names its geometry. The scenarios the engine ships are
//! listed once, in [`ScenarioKind::ALL`]: the lane merge ([`merge`]) and the unsignalled
//! intersection ([`intersection`]) of the paper ([`ScenarioKind::PAPER`], what `reproduce` and
//! sweeps run by default), and the CEI model's symmetric merge ([`cei_merge`]: point-mass cars
//! at 0.05 s on bent lanes, the human the CEI agent). A scenario that is not listed (one a test
//! or another crate writes) runs all the same through [`Scenario::from_model`].

pub mod cei_merge;
pub mod config;
pub mod conflict;
pub mod intersection;
pub mod merge;
pub mod road;

pub use config::{Common, ConfigError, Interval};
pub use conflict::Interaction;
pub use road::Road;

use crate::config::{Choice, ConfigFile, FieldError, Source};
use crate::geometry::{OrientedRect, Vec2};
use crate::human::cei::{CeiAgent, CeiAgentParams, CeiConflict};
use crate::human::{CeiDecision, Driver, HumanType, IdmParams};
use crate::rng::{CounterRng, Stream};
use crate::vehicle::{
    EgoLimits, EgoState, Footprint, HumanState, Lane, PathControl, PathFrame, PathState,
    UnicycleCommand, command_from_path_control, step_unicycle,
};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::sync::Arc;

/// What a human vehicle is in a trial.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum HumanRole {
    /// The interacting CEI driver.
    Interacting,
    /// Traffic following with the IDM at this desired speed (m/s).
    Traffic { desired_speed: f64 },
}

/// A human vehicle's start.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HumanStart {
    pub lane: Lane,
    pub state: HumanState,
    pub role: HumanRole,
}

/// A trial's initial condition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InitialCondition {
    pub ego: EgoState,
    /// The interacting human's latent type.
    pub human_type: HumanType,
    /// The interacting human first, then traffic.
    pub humans: Vec<HumanStart>,
}

/// What the humans see of the ego at a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HumanView {
    /// The ego's travelled distance along the conflict's axis, as the CEI driver measures it
    /// against its collision bounds ([`ScenarioModel::cei_conflict`]).
    pub d: f64,
    /// Its speed along that axis.
    pub v: f64,
    /// Its lateral position and rate, where it enters the human's lane from the side
    /// (`crate::human::cei::LaneEntry`).
    pub lateral: Option<(f64, f64)>,
    /// Whether the ego counts as a vehicle in the humans' lane (a leader for car following).
    pub ego_in_lane: bool,
}

/// How texts name the maneuver.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Maneuver {
    /// The verb (`merge`, `cross`).
    pub verb: &'static str,
    /// Its past participle (`merged`, `crossed`).
    pub done: &'static str,
}

impl Maneuver {
    /// `time to <verb>`.
    pub fn time_label(&self) -> String {
        format!("time to {}", self.verb)
    }
}

/// Metric columns of a scenario's own, recorded beside the common ones.
pub trait ScenarioMetric: Send {
    /// Sees every recorded state: the initial one and each after a step, with the time `t`, the
    /// ego, and every human's lane and state (the interacting one first).
    fn observe(&mut self, t: f64, ego: &EgoState, humans: &[(Lane, HumanState)]);
    /// Sees what every human decided at each step (in the order of `humans`). Ignored by
    /// default.
    fn decided(&mut self, _decisions: &[CeiDecision]) {}
    /// Sees the ego's planner diagnostics at each step (by name, NaN where a value was not
    /// set). Ignored by default.
    fn planned(&mut self, _names: &[String], _diagnostics: &[f64]) {}
    /// The columns at the end: (name, value), names snake_case words (Parquet carries them as
    /// `metric_<name>`), NaN where a value was never defined.
    fn columns(&self) -> Vec<(String, f64)>;
}

/// A scenario's model: everything that differs between scenarios (module docs).
pub trait ScenarioModel: fmt::Debug + Send + Sync {
    /// The name records carry (`merge`).
    fn name(&self) -> &str;

    /// How texts name the maneuver.
    fn maneuver(&self) -> Maneuver;

    /// The ego's path frame: its planning coordinates `(s, d)`.
    fn ego_path(&self) -> PathFrame;

    /// The ego's state after one step of `dt` under the planned path-frame control `nu`, and
    /// the command applied (for the jerk metrics). The default is the unicycle following the
    /// control within `limits`.
    fn step_ego(
        &self,
        ego: &EgoState,
        nu: &PathControl,
        dt: f64,
        limits: &EgoLimits,
    ) -> (EgoState, UnicycleCommand) {
        let cmd = command_from_path_control(ego, &self.ego_path(), nu, dt, limits);
        (step_unicycle(ego, &cmd, dt), cmd)
    }

    /// A trial's initial condition, drawn from `rng` (the trial's initial-condition stream;
    /// only uniforms, which are exact in f64, so the same seed and trial give the same start on
    /// any machine). `common` has the human type weights ([`Common::draw_type`]).
    fn initial_condition(&self, common: &Common, rng: &mut CounterRng) -> InitialCondition;

    /// The driver of a human vehicle at its start (`human_type` is the interacting human's).
    fn driver(&self, common: &Common, start: &HumanStart, human_type: HumanType) -> Driver;

    /// What the humans see of the ego, at its state `ego` (path state `xi`).
    fn human_view(&self, ego: &EgoState, xi: &PathState) -> HumanView;

    /// Whether the ego's footprint overlaps a human's. The default: the two rectangles' interiors
    /// intersect.
    fn collides(&self, footprint: &Footprint, ego: &EgoState, lane: &Lane, s: f64) -> bool {
        ego_rect(footprint, ego).overlaps(&human_rect(footprint, lane, s))
    }

    /// The gap metric between the ego and a human; `None` while it is not defined.
    fn gap(&self, footprint: &Footprint, ego: &EgoState, lane: &Lane, s: f64) -> Option<f64>;

    /// Whether the run is complete: the ego has completed the maneuver (or, in a scenario that
    /// ends when any car finishes, one of `humans`, each with its lane, has).
    fn completed(
        &self,
        footprint: &Footprint,
        ego: &EgoState,
        humans: &[(Lane, HumanState)],
    ) -> bool;

    /// Whether the maneuver can no longer be completed (recorded as the outcome `ramp_end`:
    /// the ego reached the end of its lane). The default: never.
    fn failed(&self, _footprint: &Footprint, _ego: &EgoState) -> bool {
        false
    }

    /// A human's state after one step of `dt` under acceleration `accel`. The default: constant
    /// acceleration, stopping rather than reversing ([`HumanState::step`]).
    fn step_human(&self, state: &HumanState, accel: f64, dt: f64) -> HumanState {
        state.step(accel, dt)
    }

    /// The net acceleration of a car holding command acceleration `command` at speed `v` (what
    /// the others observe of it). The default: the command (no resistance).
    fn net_acceleration(&self, command: f64, _v: f64) -> f64 {
        command
    }

    /// The conflict as the interacting human's CEI driver sees it: its collision bounds (the
    /// ego's travelled distances that collide with the human at each of its own), the human
    /// car's dynamics, the step and any lateral entry ([`CeiConflict`]). `None` (the default)
    /// for a scenario without CEI drivers.
    fn cei_conflict(&self) -> Option<CeiConflict> {
        None
    }

    /// The same conflict seen from the ego's side, for the `cei` planner (the ego driven by the
    /// CEI driver): `None` (the default) where a one-dimensional driver cannot do the ego's
    /// maneuver.
    fn ego_cei_conflict(&self) -> Option<CeiConflict> {
        None
    }

    /// The conflict as the ego's models and planners read it.
    fn interaction(&self) -> Interaction;

    /// The road, for figures.
    fn road(&self) -> Road;

    /// Fresh accumulators of the scenario's own metric columns (none by default).
    fn metrics(&self) -> Vec<Box<dyn ScenarioMetric>> {
        Vec::new()
    }
}

/// The CEI driver (`crate::human::cei`) of an interacting human at `start`: the file's
/// `[human]` section (which every scenario with such drivers requires when it is read,
/// [`Common::require_human`]) with the setting of `human_type`, in the world of `conflict`, and
/// following a vehicle directly ahead in its lane with the IDM where `follow` is set.
pub fn cei_driver(
    common: &Common,
    start: &HumanStart,
    human_type: HumanType,
    conflict: &CeiConflict,
    follow: bool,
) -> Driver {
    let h = common
        .human
        .as_ref()
        .expect("the file has a [human] section (checked when read)");
    let t = h.setting(human_type);
    let preferred_speed = (start.state.v + t.speed_offset).max(0.0);
    let mut p = CeiAgentParams::in_conflict(t.risk_lower, t.risk_upper, preferred_speed, conflict);
    p.horizon = h.horizon;
    p.belief_frequency = h.belief_frequency;
    p.plan_dt = h.plan_step;
    p.memory = h.memory;
    p.saturation_time = h.saturation_time;
    p.max_comfortable_accel = h.max_comfortable_accel;
    p.sigma_factor = h.sigma_factor;
    p.lateral_spread = h.lateral_spread;
    Driver::Cei {
        agent: Box::new(CeiAgent::new(p)),
        follow: follow.then_some(IdmParams {
            desired_speed: preferred_speed.max(0.5),
            time_headway: h.time_headway,
            accel_max: p.vehicle.max_accel,
            decel_comfort: h.decel_comfort,
            min_gap: h.min_gap,
        }),
    }
}

/// The point-mass vehicle of a scenario's CEI humans whose world has no resistance (the merge,
/// the intersection): command acceleration `human.max_accel u`, nothing subtracted.
pub fn cei_vehicle(common: &Common) -> crate::human::cei::PointMass {
    crate::human::cei::PointMass {
        max_accel: common
            .human
            .as_ref()
            .map_or(crate::human::cei::PointMass::default().max_accel, |h| {
                h.max_accel
            }),
        quadratic: 0.0,
        constant: 0.0,
    }
}

/// The ego's footprint.
pub fn ego_rect(footprint: &Footprint, ego: &EgoState) -> OrientedRect {
    footprint.rect(Vec2::new(ego.x, ego.y), ego.heading)
}

/// A human's footprint at lane coordinate `s`.
pub fn human_rect(footprint: &Footprint, lane: &Lane, s: f64) -> OrientedRect {
    footprint.rect(lane.point(s), lane.heading_at(s))
}

/// How a scenario module builds its model from its own sections (the common ones removed,
/// already checked and passed as `common`).
pub type LoadModel = fn(toml::Table, &Common) -> Result<Arc<dyn ScenarioModel>, FieldError>;

/// A shipped scenario type: its name, its built-in file and how its module reads its sections.
pub struct ScenarioType {
    pub name: &'static str,
    pub about: &'static str,
    /// The built-in file's path in the repository and its text (compiled in).
    pub file_name: &'static str,
    pub file: &'static str,
    /// Builds the model from the file's own sections.
    pub load: LoadModel,
}

/// A shipped scenario type, by name. Ordered as listed in [`ScenarioKind::ALL`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ScenarioKind(&'static str);

impl ScenarioKind {
    pub const MERGE: Self = Self(merge::TYPE.name);
    pub const INTERSECTION: Self = Self(intersection::TYPE.name);
    pub const CEI_MERGE: Self = Self(cei_merge::TYPE.name);
    /// Every shipped scenario: the registry. A new scenario module adds its line here.
    pub const ALL: [ScenarioKind; 3] = [Self::MERGE, Self::INTERSECTION, Self::CEI_MERGE];
    const TYPES: [&'static ScenarioType; 3] = [&merge::TYPE, &intersection::TYPE, &cei_merge::TYPE];
    /// The paper's two scenarios: what `reproduce`, sweeps, `bench` and `confusion` run by
    /// default.
    pub const PAPER: [ScenarioKind; 2] = [Self::MERGE, Self::INTERSECTION];

    pub fn name(self) -> &'static str {
        self.0
    }

    fn index(self) -> usize {
        Self::ALL
            .iter()
            .position(|k| k.0 == self.0)
            .expect("a ScenarioKind is one of ALL")
    }

    /// The scenario's type (its file and loader).
    pub fn info(self) -> &'static ScenarioType {
        Self::TYPES[self.index()]
    }

    /// The built-in file's text.
    pub fn builtin_text(self) -> &'static str {
        self.info().file
    }
}

impl PartialOrd for ScenarioKind {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for ScenarioKind {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.index().cmp(&other.index())
    }
}

impl Choice for ScenarioKind {
    const CHOICES: &'static [Self] = &Self::ALL;

    fn name(self) -> &'static str {
        self.0
    }

    fn about(self) -> &'static str {
        self.info().about
    }
}

impl fmt::Display for ScenarioKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.0)
    }
}

impl Serialize for ScenarioKind {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.0)
    }
}

impl<'de> Deserialize<'de> for ScenarioKind {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        Self::from_name(&name).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "unknown scenario {name:?} (allowed: {})",
                Self::names()
            ))
        })
    }
}

/// A validated scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The common sections.
    pub common: Common,
    /// The scenario's own model.
    pub model: Arc<dyn ScenarioModel>,
    pub footprint: Footprint,
    pub limits: EgoLimits,
    pub dt: f64,
}

impl ConfigFile for Scenario {
    /// Read as a table first: its `scenario` key says which type the rest is.
    type Raw = toml::Table;

    fn validate(mut table: toml::Table, _source: &Source) -> Result<Self, FieldError> {
        let kind = match table.get("scenario") {
            None => {
                return Err(FieldError::message(
                    "scenario",
                    format!("missing (allowed: {})", ScenarioKind::names()),
                ));
            }
            Some(v) => match v.as_str().and_then(ScenarioKind::from_name) {
                Some(kind) => kind,
                None => {
                    return Err(FieldError::new(
                        "scenario",
                        v,
                        format!("one of {}", ScenarioKind::names()),
                    ));
                }
            },
        };
        let mut common = toml::Table::new();
        for key in config::COMMON_KEYS {
            if let Some(v) = table.remove(key) {
                common.insert(key.to_string(), v);
            }
        }
        let common: Common = crate::config::deserialize(toml::Value::Table(common))?;
        common.check()?;
        let model = (kind.info().load)(table, &common)?;
        Ok(Self::from_model(common, model))
    }
}

impl Scenario {
    /// The shipped scenario of this kind (its compiled-in file).
    pub fn builtin(kind: ScenarioKind) -> Self {
        let info = kind.info();
        Self::from_toml_str(info.file, info.file_name)
            .expect("the built-in scenario files are valid (tested)")
    }

    /// Reads and validates a scenario file.
    pub fn from_path(path: &std::path::Path) -> Result<Self, ConfigError> {
        crate::config::read(path)
    }

    /// Parses and validates scenario text; `source_name` names it in errors.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self, ConfigError> {
        crate::config::parse_named(text, source_name)
    }

    /// A scenario of any model (a shipped one or one of the caller's own).
    pub fn from_model(common: Common, model: Arc<dyn ScenarioModel>) -> Self {
        Self {
            footprint: common.footprint(),
            limits: common.limits(),
            dt: common.sim.dt,
            common,
            model,
        }
    }

    /// The same scenario with the interacting human's type weights replaced.
    pub fn with_type_weights(&self, weights: [f64; 3]) -> Self {
        let mut s = self.clone();
        if let Some(h) = &mut s.common.human {
            h.type_weights = weights;
        }
        s
    }

    /// The scenario's name (`merge`).
    pub fn name(&self) -> &str {
        self.model.name()
    }

    /// The shipped kind of this scenario, if it is one.
    pub fn kind(&self) -> Option<ScenarioKind> {
        ScenarioKind::from_name(self.model.name())
    }

    /// Simulation steps allowed before the time limit.
    pub fn max_steps(&self) -> u32 {
        (self.common.sim.time_limit / self.dt).round() as u32
    }

    /// The ego's path frame.
    pub fn ego_path(&self) -> PathFrame {
        self.model.ego_path()
    }

    /// The conflict as the ego's models and planners read it.
    pub fn interaction(&self) -> Interaction {
        self.model.interaction()
    }

    /// The initial condition of `trial` under experiment `seed`.
    pub fn initial_condition(&self, seed: u64, trial: u32) -> InitialCondition {
        let mut rng = CounterRng::new(seed, trial, Stream::InitialCondition, 0);
        self.model.initial_condition(&self.common, &mut rng)
    }

    /// The ego's footprint.
    pub fn ego_rect(&self, ego: &EgoState) -> OrientedRect {
        ego_rect(&self.footprint, ego)
    }

    /// A human's footprint.
    pub fn human_rect(&self, lane: &Lane, s: f64) -> OrientedRect {
        human_rect(&self.footprint, lane, s)
    }

    /// Whether the ego collides with the human at lane coordinate `s` of `lane`.
    pub fn collides(&self, ego: &EgoState, lane: &Lane, s: f64) -> bool {
        self.model.collides(&self.footprint, ego, lane, s)
    }

    /// The gap metric between the ego and a human; `None` while it is not defined.
    pub fn gap(&self, ego: &EgoState, lane: &Lane, s: f64) -> Option<f64> {
        self.model.gap(&self.footprint, ego, lane, s)
    }

    /// Whether the run is complete (the ego, or in some scenarios any car, has finished).
    pub fn completed(&self, ego: &EgoState, humans: &[(Lane, HumanState)]) -> bool {
        self.model.completed(&self.footprint, ego, humans)
    }

    /// Whether the maneuver can no longer be completed.
    pub fn failed_geometrically(&self, ego: &EgoState) -> bool {
        self.model.failed(&self.footprint, ego)
    }
}
