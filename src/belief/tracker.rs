//! Feeding observations of the interacting human into the belief.
//!
//! At each step the tracker takes the ego's path-frame state and the observed `(s, v)` of the
//! human, and (from the second observation on) updates the belief with every mode's predictive
//! log-likelihood of the observed speed from its Kalman filter, with the pressure of the state
//! seen at the previous step ([`ModeLibrary::filter_log_likelihoods`]). The first observation
//! fixes `v_ref`, the speed the mode targets are relative to, and starts the filters. `ours` and
//! the confusion-matrix check use the same tracker.

use super::HierarchicalBelief;
use crate::human::modes::{Interaction, ModeFilter, ModeLibrary};
use crate::sim::vehicle::PathState;

/// A belief and what it needs to be updated from observations.
#[derive(Debug, Clone)]
pub struct BeliefTracker {
    pub belief: HierarchicalBelief,
    pub v_ref: f64,
    /// Every mode's filter (intent-major; empty before the first observation).
    pub filters: Vec<ModeFilter<f64>>,
    prev: Option<([f64; 4], f64, f64)>,
    logl: Vec<f64>,
    /// Updates refused by the belief (non-finite evidence); the prior is kept then.
    pub refused: u32,
}

impl BeliefTracker {
    /// A uniform belief over the library's intents and modes.
    pub fn new(library: &ModeLibrary) -> Self {
        Self {
            belief: HierarchicalBelief::uniform(&library.shape())
                .expect("a validated library has a valid shape"),
            v_ref: f64::NAN,
            filters: Vec::new(),
            prev: None,
            logl: vec![0.0; library.num_modes()],
            refused: 0,
        }
    }

    /// One observation (see the module docs).
    pub fn observe(
        &mut self,
        library: &ModeLibrary,
        interaction: &Interaction,
        ego: &PathState,
        human_s: f64,
        human_v: f64,
        dt: f64,
        sensor_velocity_sd: f64,
        gamma: f64,
    ) {
        if self.prev.is_none() {
            self.v_ref = human_v;
            self.filters =
                library.filters_init(human_v, human_v, sensor_velocity_sd * sensor_velocity_sd);
        }
        if let Some((x, s, v)) = self.prev {
            library.filter_log_likelihoods(
                interaction,
                &mut self.filters,
                &x,
                s,
                v,
                human_v,
                dt,
                sensor_velocity_sd,
                &mut self.logl,
            );
            if self.belief.update(&self.logl, gamma).is_err() {
                self.refused += 1;
            }
        }
        self.prev = Some(([ego.s, ego.s_dot, ego.d, ego.d_dot], human_s, human_v));
    }
}
