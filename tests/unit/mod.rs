//! The engine's module tests: one file per module of `src/`, named by its path
//! (`steering_dense.rs` tests `beliefsteer::steering::dense`), selected by module:
//! `cargo test -p beliefsteer --test integration unit::steering_dense::`.
//!
//! They live here rather than beside the code, in `#[cfg(test)]` modules, so that `cargo test`
//! compiles the engine once: a library's unit tests are a second compilation of the whole crate,
//! which was a third of a test build from scratch. What they test of a module's internals (the
//! dense solver's factorisation, the draws' tables, the fast evaluator's approximations) is
//! public but `#[doc(hidden)]`: not part of the documented API.

mod autodiff;
mod belief;
mod belief_fit;
mod belief_modes;
mod belief_tracker;
mod config;
mod experiment_confusion;
mod experiment_identify;
mod experiment_sweep;
mod geometry;
mod human_idm;
mod math;
mod output;
mod planner_apih;
mod planner_apmp;
mod planner_baseline;
mod planner_config;
mod planner_ours;
mod risk_fast_kernel;
mod risk_fast_lanes;
mod risk_rollout;
mod rng;
mod scenario;
mod scenario_cei_merge;
mod scenario_intersection;
mod scenario_merge;
mod sim_metrics;
mod steering_covsteer;
mod steering_dense;
mod steering_qp;
mod vehicle;
