//! beliefsteer: risk-aware interactive driving research.
//!
//! The engine behind the `beliefsteer` command: the lane merge and unsignalled intersection of
//! "Multimodal Belief-Space Covariance Steering with Active Probing and Influence for Interactive
//! Driving", a reactive CEI human driver, the episode loop, the paper's metrics, and planners.
//! See `DESIGN.md` of the project for the intended shape.
//!
//! ```no_run
//! use beliefsteer::prelude::*;
//! let scenario = Scenario::builtin(ScenarioKind::Merge);
//! let mut planner = PlannerKind::Idm.build();
//! let summary = run_episode(&scenario, planner.as_mut(), 0, 0, &mut []);
//! println!("{:?} after {:.1} s", summary.metrics.outcome, summary.metrics.duration);
//! ```

#![allow(clippy::too_many_arguments)]

pub mod autodiff;
pub mod backend;
pub mod belief;
pub mod bench;
pub mod experiment;
pub mod geometry;
pub mod gpu;
pub mod human;
pub mod math;
pub mod output;
pub mod planner;
pub mod plot;
pub mod risk;
pub mod rng;
pub mod scenario;
pub mod sim;
pub mod steering;

/// The names most programs need.
pub mod prelude {
    pub use crate::planner::{Observation, Plan, PlanStatus, Planner, PlannerContext, PlannerKind};
    pub use crate::scenario::{Scenario, ScenarioConfig, ScenarioKind};
    pub use crate::sim::{
        EpisodeMetrics, EpisodeSummary, Outcome, Recorder, Trace, TraceRecorder, run_episode,
    };
}
