//! The simulated human drivers (the ground truth of every episode).
//!
//! The interacting human of the merge and the intersection is a CEI-style driver ([`cei`]); that
//! of the symmetric merge (`cei-merge`) is the CEI agent after the original model's
//! ([`cei_agent`]), checked against the original's own runs; further traffic follows the vehicle
//! ahead with the IDM ([`idm`]); [`config`] holds their parameters as scenario files give them. The
//! ego's own models of the human (its mode library) are part of its belief
//! ([`crate::belief::modes`]); they never read these drivers' internals.

pub mod cei;
pub mod cei_agent;
pub mod config;
pub mod idm;

pub use cei::{CeiDriver, CeiParams, ConflictModel, EgoView, HumanType};
pub use idm::{IdmParams, Leader};

/// How a human vehicle decides (a scenario chooses it for each of its vehicles).
#[derive(Debug, Clone)]
pub enum Driver {
    /// The interacting CEI driver.
    Cei(Box<CeiDriver>),
    /// Car following only.
    Idm(IdmParams),
    /// The CEI agent of the original model ([`cei_agent`]), in a conflict of travelled
    /// distances.
    Agent(Box<cei_agent::CeiAgent>),
}
