//! The episode loop (the executor): observe, plan, apply, check, record.
//!
//! ```text
//! for each step k (until completion + settle time, a collision, a geometric failure or the limit):
//!     observe  every human's (s, v) plus N(0, sensor sd^2) noise, drawn from the counter-based
//!              stream (seed, trial, SensorNoise, k) so the noise does not depend on the planner
//!     plan     planner.plan(observation) -> nu, timed
//!     apply    humans decide from the state at t; the ego follows nu by the scenario's dynamics
//!              (the unicycle, or the scenario's own); all move
//!     check    collision (any human), completion, the scenario's geometric failure
//!     record   every recorder sees the step
//! ```
//!
//! The executor owns the loop; planners and recorders never see each other. It sits above the
//! planners it runs (it needs their trait and their observations) and below the experiment
//! runner; the per-step trace recorder and its columns are [`trace`].

pub mod trace;

pub use trace::{Trace, TraceColumns, TraceRecorder};

use crate::human::{CeiDecision, HumanType};
use crate::planner::{Observation, ObservedVehicle, PlanStatus, Planner, PlannerContext};
use crate::rng::{CounterRng, Stream};
use crate::scenario::{Scenario, ScenarioMetric};
use crate::sim::metrics::{EpisodeMetrics, MetricsAccumulator, Outcome};
use crate::sim::world::World;
use crate::vehicle::{EgoState, HumanState, Lane, PathControl, PathState, UnicycleCommand};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// One step as recorders see it: the state at `t` and what was done over `[t, t + dt]`.
#[derive(Debug, Clone, Copy)]
pub struct StepRecord<'a> {
    pub step: u32,
    pub t: f64,
    pub ego: EgoState,
    pub ego_path: PathState,
    pub humans: &'a [HumanState],
    /// What each human decided over the step.
    pub decisions: &'a [CeiDecision],
    pub observed: &'a [ObservedVehicle],
    /// The planner's path-frame control.
    pub control: PathControl,
    /// The unicycle command actually applied.
    pub command: UnicycleCommand,
    pub planner_seconds: f64,
    pub status: &'a PlanStatus,
    pub diagnostic_names: &'a [String],
    pub diagnostics: &'a [f64],
    /// Gap to the interacting vehicle at `t` (`None` where the scenario does not define it).
    pub gap: Option<f64>,
}

/// The state at the end of an episode.
#[derive(Debug, Clone, Copy)]
pub struct FinalRecord<'a> {
    pub t: f64,
    pub ego: EgoState,
    pub ego_path: PathState,
    pub humans: &'a [HumanState],
    pub gap: Option<f64>,
}

/// Something that watches episodes (trace writers, progress, statistics).
pub trait Recorder {
    fn on_step(&mut self, step: &StepRecord<'_>);
    fn on_finish(&mut self, _last: &FinalRecord<'_>, _summary: &EpisodeSummary) {}
    /// Whether it keeps every step's diagnostics, those that cost the planner extra work
    /// included ([`PlannerContext::traced`]).
    fn traces(&self) -> bool {
        false
    }
}

/// What an episode produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    pub scenario: String,
    pub planner: String,
    pub seed: u64,
    pub trial: u32,
    /// The interacting human's true type (the ego never saw it).
    pub human_type: HumanType,
    pub metrics: EpisodeMetrics,
}

/// Runs one episode of `planner` in `scenario` for trial `trial` of experiment `seed`.
pub fn run_episode(
    scenario: &Scenario,
    planner: &mut dyn Planner,
    seed: u64,
    trial: u32,
    recorders: &mut [&mut dyn Recorder],
) -> EpisodeSummary {
    let init = scenario.initial_condition(seed, trial);
    let mut world = World::new(scenario, &init);
    planner.reset(&PlannerContext {
        scenario,
        seed,
        trial,
        traced: recorders.iter().any(|r| r.traces()),
    });
    let names: Vec<String> = planner.diagnostic_names();
    let mut diagnostics = vec![f64::NAN; names.len()];
    let frame = scenario.ego_path();
    let sensor = &scenario.common.sensor;
    let sim = &scenario.common.sim;
    let settle_steps = (sim.settle_time / scenario.dt).round() as u32;
    let max_steps = scenario.max_steps();
    let gap_of = |w: &World| {
        let h = &w.humans[0];
        scenario.gap(&w.ego, &h.lane, h.state.s)
    };
    let mut metrics = MetricsAccumulator::new(scenario.dt, gap_of(&world));
    // The scenario's own metric columns see every recorded state.
    let mut own = scenario.model.metrics();
    let mut lanes: Vec<(Lane, HumanState)> = Vec::with_capacity(world.humans.len());
    fn observe_own(
        own: &mut [Box<dyn ScenarioMetric>],
        w: &World,
        lanes: &mut Vec<(Lane, HumanState)>,
    ) {
        if own.is_empty() {
            return;
        }
        lanes.clear();
        lanes.extend(w.humans.iter().map(|h| (h.lane, h.state)));
        for m in own.iter_mut() {
            m.observe(w.t, &w.ego, lanes);
        }
    }
    observe_own(&mut own, &world, &mut lanes);
    let mut observed: Vec<ObservedVehicle> = Vec::with_capacity(world.humans.len());
    let mut humans_before: Vec<HumanState> = Vec::with_capacity(world.humans.len());
    let mut decisions: Vec<CeiDecision> = Vec::with_capacity(world.humans.len());
    let mut completed_at: Option<(u32, f64)> = None;
    let outcome = loop {
        // Observe.
        let mut noise = CounterRng::new(seed, trial, Stream::SensorNoise, world.step);
        observed.clear();
        for (id, h) in world.humans.iter().enumerate() {
            let ns = noise.normal();
            let nv = noise.normal();
            observed.push(ObservedVehicle {
                id,
                lane: h.lane,
                s: h.state.s + sensor.position_std * ns,
                v: (h.state.v + sensor.velocity_std * nv).max(0.0),
                a: scenario.model.net_acceleration(h.last.accel, h.state.v),
            });
        }
        let ego_before = world.ego;
        let ego_path = frame.path_state(&ego_before);
        let obs = Observation {
            step: world.step,
            t: world.t,
            ego: ego_before,
            ego_path,
            last_command: world.ego_command,
            others: &observed,
        };
        // Plan.
        diagnostics.fill(f64::NAN);
        let started = Instant::now();
        let plan = planner.plan(&obs, &mut diagnostics);
        let planner_seconds = started.elapsed().as_secs_f64();
        for m in own.iter_mut() {
            m.planned(&names, &diagnostics);
        }
        let control = if plan.control.a_s.is_finite() && plan.control.a_d.is_finite() {
            plan.control
        } else {
            PathControl {
                a_s: scenario.limits.accel_min,
                a_d: 0.0,
            }
        };
        let gap_before = gap_of(&world);
        let t_before = world.t;
        let step_before = world.step;
        humans_before.clear();
        humans_before.extend(world.humans.iter().map(|h| h.state));
        // Apply.
        let command = world.step(scenario, &control);
        decisions.clear();
        decisions.extend(world.humans.iter().map(|h| h.last));
        for m in own.iter_mut() {
            m.decided(&decisions);
        }
        // Check.
        observe_own(&mut own, &world, &mut lanes);
        let gap_after = gap_of(&world);
        let fallback = !matches!(plan.status, PlanStatus::Nominal);
        metrics.add_step(
            ego_before.v,
            command.accel,
            command.yaw_rate,
            gap_after,
            planner_seconds,
            fallback,
        );
        let record = StepRecord {
            step: step_before,
            t: t_before,
            ego: ego_before,
            ego_path,
            humans: &humans_before,
            decisions: &decisions,
            observed: &observed,
            control,
            command,
            planner_seconds,
            status: &plan.status,
            diagnostic_names: &names,
            diagnostics: &diagnostics,
            gap: gap_before,
        };
        for r in recorders.iter_mut() {
            r.on_step(&record);
        }
        if world.collision(scenario).is_some() {
            break Outcome::Collision;
        }
        if completed_at.is_none() {
            lanes.clear();
            lanes.extend(world.humans.iter().map(|h| (h.lane, h.state)));
            if scenario.completed(&world.ego, &lanes) {
                completed_at = Some((world.step, world.t));
            } else if scenario.failed_geometrically(&world.ego) {
                break Outcome::RampEnd;
            } else if world.step >= max_steps {
                break Outcome::TimeLimit;
            }
        }
        if let Some((k, _)) = completed_at
            && world.step >= k + settle_steps
        {
            break Outcome::Success;
        }
    };
    let mut episode_metrics = metrics.finish(
        outcome,
        match outcome {
            Outcome::Success => completed_at.map(|(_, t)| t),
            _ => None,
        },
    );
    episode_metrics.scenario = own.iter().flat_map(|m| m.columns()).collect();
    let summary = EpisodeSummary {
        scenario: scenario.name().to_string(),
        planner: planner.name().to_string(),
        seed,
        trial,
        human_type: init.human_type,
        metrics: episode_metrics,
    };
    humans_before.clear();
    humans_before.extend(world.humans.iter().map(|h| h.state));
    let last = FinalRecord {
        t: world.t,
        ego: world.ego,
        ego_path: frame.path_state(&world.ego),
        humans: &humans_before,
        gap: gap_of(&world),
    };
    for r in recorders.iter_mut() {
        r.on_finish(&last, &summary);
    }
    summary
}
