//! Feeding observations of the interacting human into the belief.
//!
//! At each step the tracker takes the ego's path-frame state and the observed `(s, v)` of the
//! human, and (from the second observation on) updates the belief with every mode's predictive
//! log-likelihood of the observed speed from its Kalman filter, with the pressure of the state
//! seen at the previous step ([`ModeLibrary::filter_log_likelihoods`]). The first observation
//! fixes `v_ref`, the speed the mode targets are relative to, and starts the filters. `ours` and
//! the confusion-matrix check use the same tracker.

use super::HierarchicalBelief;
use crate::belief::modes::{Interaction, ModeFilter, ModeLibrary};
use crate::vehicle::PathState;

/// Why an observation was refused (the tracker is unchanged then).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackerError {
    #[error("observation `{field}` = {value} is not a finite number")]
    NonFinite { field: &'static str, value: f64 },
    #[error("belief update refused: {0}")]
    Belief(#[from] super::BeliefError),
}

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

    /// The posterior mean of mode `m`'s target speed ([`ModeLibrary::target_posterior`]).
    pub fn target_mean(&self, library: &ModeLibrary, m: usize) -> f64 {
        library.target_posterior(&self.filters, self.v_ref, m).0
    }

    /// One observation (see the module docs). A non-finite observation (NaN, infinite) is
    /// refused with an error naming it and changes nothing; an absurd but finite one (1e6 m/s)
    /// is evidence like any other and leaves a valid belief.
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
    ) -> Result<(), TrackerError> {
        for (field, value) in [
            ("human_s", human_s),
            ("human_v", human_v),
            ("ego.s", ego.s),
            ("ego.s_dot", ego.s_dot),
            ("ego.d", ego.d),
            ("ego.d_dot", ego.d_dot),
        ] {
            if !value.is_finite() {
                self.refused += 1;
                return Err(TrackerError::NonFinite { field, value });
            }
        }
        if self.prev.is_none() {
            self.v_ref = human_v;
            self.filters =
                library.filters_init(human_v, human_v, sensor_velocity_sd * sensor_velocity_sd);
        }
        if let Some((x, s, v)) = self.prev {
            // Keep the filters as they were if the belief refuses the evidence.
            let before = self.filters.clone();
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
            if let Err(e) = self.belief.update(&self.logl, gamma) {
                self.filters = before;
                self.refused += 1;
                return Err(TrackerError::Belief(e));
            }
        }
        self.prev = Some(([ego.s, ego.s_dot, ego.d, ego.d_dot], human_s, human_v));
        Ok(())
    }
}
