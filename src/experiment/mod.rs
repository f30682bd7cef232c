//! Experiments over many episodes: checks of the models, the batched runner, and parameter
//! sweeps.

pub mod confusion;
pub mod identify;
pub mod parity;
pub mod policy_fit;
pub mod probe_response;
pub mod runner;
pub mod sweep;
