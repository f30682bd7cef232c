//! The simulated human drivers (the ground truth of every episode).
//!
//! Every interacting human, in every scenario, is the one CEI driver ([`cei`]), after the original
//! model's agent and checked against the original's own runs; further traffic follows the vehicle
//! ahead with the IDM ([`idm`]); [`config`] holds the drivers' parameters as scenario files give
//! them. The ego's own models of the human (its mode library) are part of its belief
//! ([`crate::belief::modes`]); they never read these drivers' internals.

pub mod cei;
pub mod config;
pub mod idm;

pub use cei::{CeiAgent, CeiAgentParams, CeiConflict, ConflictBounds, OtherCar};
pub use idm::{IdmParams, Leader};
use serde::{Deserialize, Serialize};

/// The latent driver type (the ego never reads it). It names one of the CEI driver's settings
/// (its risk bounds and preferred-speed offset, `[human.<type>]` of a scenario file).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HumanType {
    Aggressive,
    Neutral,
    Cooperative,
}

impl HumanType {
    pub const ALL: [HumanType; 3] = [Self::Aggressive, Self::Neutral, Self::Cooperative];

    pub fn name(self) -> &'static str {
        match self {
            Self::Aggressive => "aggressive",
            Self::Neutral => "neutral",
            Self::Cooperative => "cooperative",
        }
    }

    pub fn index(self) -> usize {
        self as usize
    }
}

/// What a human driver decided at one step (recorded in traces).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CeiDecision {
    /// Applied acceleration (m/s^2): the command, after car following where that is lower.
    pub accel: f64,
    /// The current plan's command acceleration (m/s^2).
    pub plan_accel: f64,
    /// Perceived risk of the current plan (NaN for IDM traffic).
    pub perceived_risk: f64,
    /// Whether it replanned at this step.
    pub replanned: bool,
}

/// How a human vehicle decides (a scenario chooses it for each of its vehicles).
#[derive(Debug, Clone)]
pub enum Driver {
    /// The interacting CEI driver; where the world has other traffic in its lane it also follows
    /// the vehicle directly ahead with the IDM (`follow`), applying the lower acceleration.
    Cei {
        agent: Box<CeiAgent>,
        follow: Option<IdmParams>,
    },
    /// Car following only.
    Idm(IdmParams),
}
