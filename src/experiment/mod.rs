//! Experiments over many episodes: checks of the models, the batched runner, and (later)
//! sweeps.

pub mod confusion;
pub mod runner;
