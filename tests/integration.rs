//! The engine's integration tests, one module per file beside this one, in one test binary.
//!
//! One binary rather than one per file: the engine and its dependencies are linked once instead
//! of twenty times, and the test harness shares its threads among every test of the suite, so
//! a file of a few long tests no longer leaves a core idle while it runs. A file's tests are
//! selected by their module: `cargo test -p beliefsteer --test integration ours_planner::`.

mod common;

mod algorithm1;
mod baselines;
mod cei_merge;
mod cei_reference;
mod covsteer;
mod determinism;
mod fast_cpu;
mod gpu;
mod human_behaviour;
mod idm_planner;
mod layering;
mod modes_confusion;
mod ours_planner;
mod pin;
mod policy_belief;
mod probe_response;
mod risk;
mod runner;
mod shaders;
mod third_scenario;
mod unit;
