//! Simulation: the world step (the ego's unicycle, the human drivers, further traffic), collision
//! checks and the paper's per-episode metrics. The loop that runs a planner in this world is
//! [`crate::episode`], one layer up; the vehicles' dynamics are [`crate::vehicle`], below.

pub mod metrics;
pub mod world;

pub use metrics::{EpisodeMetrics, MetricsAccumulator, Outcome};
pub use world::World;
