//! Simulation: vehicle dynamics, the world step, the episode loop, metrics and traces.

pub mod episode;
pub mod metrics;
pub mod trace;
pub mod vehicle;
pub mod world;

pub use episode::{EpisodeSummary, FinalRecord, Recorder, StepRecord, run_episode};
pub use metrics::{EpisodeMetrics, MetricsAccumulator, Outcome};
pub use trace::{Trace, TraceColumns, TraceRecorder};
pub use world::World;
