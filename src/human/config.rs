//! The human drivers' parameters as a scenario file's `[human]` table gives them (parsed and
//! validated with the rest of the scenario file by [`crate::scenario::config`]).

use serde::Deserialize;

/// `[human.<type>]`: the setting of the CEI driver that a type names.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HumanTypeConfig {
    /// Perceived-risk bounds (lower, upper), each in [0.05, 1].
    pub risk_lower: f64,
    pub risk_upper: f64,
    /// Preferred speed minus initial speed (m/s); the original: 0.
    pub speed_offset: f64,
}

/// `[human]`: the CEI driver's parameters shared by all types (the original agent's values
/// in the shipped files), its car following, and the types' frequencies.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HumanConfig {
    /// Plan and belief horizon (s).
    pub horizon: f64,
    /// Belief instants per second.
    pub belief_frequency: f64,
    /// The step its plans are integrated with (s); it must divide `1 / belief_frequency`.
    pub plan_step: f64,
    /// The memory of the other car's accelerations (s).
    pub memory: f64,
    /// Low risk for longer than this makes it relax (s).
    pub saturation_time: f64,
    /// Adds a third of it to its belief's acceleration spread (m/s^2).
    pub max_comfortable_accel: f64,
    /// The width of the risk's second normal, in sigmas.
    pub sigma_factor: f64,
    /// The command acceleration at full input (m/s^2): it accelerates and brakes with at most
    /// this.
    pub max_accel: f64,
    /// The spread of its prediction of a merging car's lateral position, `sd0 + rate t`.
    pub lateral_spread: [f64; 2],
    /// Car following of a vehicle directly ahead in its lane (IDM T, b, s0).
    pub time_headway: f64,
    pub decel_comfort: f64,
    pub min_gap: f64,
    /// Relative frequency of the aggressive, neutral and cooperative settings.
    pub type_weights: [f64; 3],
    pub aggressive: HumanTypeConfig,
    pub neutral: HumanTypeConfig,
    pub cooperative: HumanTypeConfig,
}

impl HumanConfig {
    /// The setting of a type.
    pub fn setting(&self, ty: super::HumanType) -> &HumanTypeConfig {
        match ty {
            super::HumanType::Aggressive => &self.aggressive,
            super::HumanType::Neutral => &self.neutral,
            super::HumanType::Cooperative => &self.cooperative,
        }
    }
}
