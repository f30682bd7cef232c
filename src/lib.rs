//! beliefsteer: risk-aware interactive driving research.
//!
//! The engine behind the `beliefsteer` command: the lane merge and unsignalled intersection of
//! "Multimodal Belief-Space Covariance Steering with Active Probing and Influence for Interactive
//! Driving", a reactive CEI human driver, the episode loop, the paper's metrics, and planners.
//! The command line, the figures and the dataframe analysis live in crates of their own above
//! this one; the engine builds and tests without them.
//!
//! ```no_run
//! use beliefsteer::prelude::*;
//! let scenario = Scenario::builtin(ScenarioKind::MERGE);
//! let mut planner = PlannerKind::Idm.build();
//! let summary = run_episode(&scenario, planner.as_mut(), 0, 0, &mut []);
//! println!("{:?} after {:.1} s", summary.metrics.outcome, summary.metrics.duration);
//! ```
//!
//! ## Layers
//!
//! Each module uses only modules of the layers listed before its own, never one of its own layer
//! or above (`tests/layering.rs` reads this block and checks every `crate::` path in the code;
//! it also checks that no two files of one module refer to each other in a circle):
//!
//! ```text
//! ground:       math rng geometry autodiff output config
//! vehicle:      vehicle
//! human:        human
//! scenario:     scenario
//! sim:          sim
//! belief:       belief
//! risk:         risk
//! gpu:          gpu
//! backend:      backend
//! steering:     steering
//! planner:      planner
//! episode:      episode
//! experiment:   experiment
//! ```
//!
//! * ground: counter-based random numbers, road geometry, the normal distribution, dual numbers,
//!   atomic file writes, the one configuration loader ([`config`]).
//! * [`vehicle`]: the ego's unicycle and path frame, the humans' lane-bound point masses,
//!   footprints.
//! * [`human`]: the simulated human drivers (ground truth): the CEI driver after the original
//!   model (every interacting human, its types as settings), and IDM traffic.
//! * [`scenario`]: the scenario trait and its modules (merge, intersection, the symmetric merge
//!   `cei-merge`): roads, the ego's dynamics, starts, rules, the humans they hold, the conflict
//!   kinds.
//! * [`sim`]: the world step, collisions, the paper's metrics.
//! * [`belief`]: the ego's side of the human: the mode library and its identification from
//!   recorded episodes, the filters, Algorithm 1.
//! * [`risk`]: rollouts, costs, CVaR, `E[H]` and their gradients: the CPU evaluator.
//! * [`gpu`]: the same evaluator in WGSL compute shaders (wgpu).
//! * [`backend`]: evaluator selection and the lockstep batcher.
//! * [`steering`]: the per-mode steering QP and the feedback covariance-steering SDP.
//! * [`planner`]: the `Planner` trait, `ours` (Algorithm 2), its ablations, the baselines, and
//!   `cei` (the ego driven by the CEI agent).
//! * [`episode`]: the executor that runs a planner in the world: the loop, recorders, traces.
//! * [`experiment`]: the batched runner, sweeps, belief confusion, identification episodes and
//!   the probe-response diagnostic.

#![allow(clippy::too_many_arguments)]

pub mod autodiff;
pub mod backend;
pub mod belief;
pub mod config;
pub mod episode;
pub mod experiment;
pub mod geometry;
pub mod gpu;
pub mod human;
pub mod math;
pub mod output;
pub mod planner;
pub mod risk;
pub mod rng;
pub mod scenario;
pub mod sim;
pub mod steering;
pub mod vehicle;

/// The names most programs need.
pub mod prelude {
    pub use crate::episode::{EpisodeSummary, Recorder, Trace, TraceRecorder, run_episode};
    pub use crate::planner::{Observation, Plan, PlanStatus, Planner, PlannerContext, PlannerKind};
    pub use crate::scenario::{Scenario, ScenarioKind};
    pub use crate::sim::{EpisodeMetrics, Outcome};
}
