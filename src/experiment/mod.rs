//! Experiments over many episodes: checks of the models, and (later) the batched runner,
//! sweeps and records.

pub mod confusion;
