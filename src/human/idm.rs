//! The intelligent driver model (Treiber, Hennecke and Helbing 2000), used for car following by
//! the main-lane traffic, by the CEI driver when a vehicle is ahead of it, and by the `idm`
//! reference planner.
//!
//! ```text
//! a = a_max [1 - (v / v0)^4 - (s* / s)^2],   s* = s0 + max(0, v T + v dv / (2 sqrt(a_max b)))
//! ```
//!
//! with gap `s` (bumper to bumper) and closing speed `dv = v - v_lead`.

use serde::{Deserialize, Serialize};

/// IDM parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IdmParams {
    /// Desired speed v0 (m/s).
    pub desired_speed: f64,
    /// Time headway T (s).
    pub time_headway: f64,
    /// Maximum acceleration a (m/s^2).
    pub accel_max: f64,
    /// Comfortable deceleration b (m/s^2, positive).
    pub decel_comfort: f64,
    /// Standstill gap s0 (m).
    pub min_gap: f64,
}

/// A vehicle ahead: bumper-to-bumper gap (m) and its speed (m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leader {
    pub gap: f64,
    pub speed: f64,
}

impl IdmParams {
    /// The IDM acceleration at speed `v` behind `leader` (free road when `None`).
    pub fn accel(&self, v: f64, leader: Option<Leader>) -> f64 {
        let free = 1.0 - (v / self.desired_speed.max(0.1)).powi(4);
        let interaction = match leader {
            None => 0.0,
            Some(l) => {
                let s_star = self.min_gap
                    + (v * self.time_headway
                        + v * (v - l.speed) / (2.0 * (self.accel_max * self.decel_comfort).sqrt()))
                    .max(0.0);
                let gap = l.gap.max(0.01);
                (s_star / gap).powi(2)
            }
        };
        self.accel_max * (free - interaction)
    }
}
