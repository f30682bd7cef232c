//! The human drivers' parameters as a scenario file's `[human]` table gives them (parsed and
//! validated with the rest of the scenario file by [`crate::scenario::config`]).

use serde::Deserialize;

/// `[human.<type>]`: what makes a CEI driver aggressive, neutral or cooperative.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HumanTypeConfig {
    pub risk_lower: f64,
    pub risk_upper: f64,
    pub risk_target: f64,
    pub speed_offset: f64,
    pub accel_min: f64,
    pub accel_max: f64,
    pub time_headway: f64,
    pub conflict_margin: f64,
}

/// `[human]`: the CEI driver's perception and planning, shared by all types.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HumanConfig {
    pub plan_horizon: f64,
    pub risk_samples: u32,
    pub accel_grid_step: f64,
    pub memory: f64,
    pub position_spread: [f64; 2],
    pub lateral_spread: [f64; 2],
    pub decel_comfort: f64,
    pub min_gap: f64,
    pub type_weights: [f64; 3],
    pub aggressive: HumanTypeConfig,
    pub neutral: HumanTypeConfig,
    pub cooperative: HumanTypeConfig,
}
