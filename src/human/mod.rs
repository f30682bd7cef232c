//! The simulated human drivers (the ground truth of every episode).
//!
//! The interacting human is a CEI-style driver ([`cei`]); further traffic follows the vehicle
//! ahead with the IDM ([`idm`]). The ego's own models of the human (its mode library) live with
//! the planner that uses them; they never read these drivers' internals.

pub mod cei;
pub mod idm;
pub mod modes;

pub use cei::{CeiDriver, CeiParams, ConflictModel, EgoView, HumanType};
pub use idm::{IdmParams, Leader};
pub use modes::{Interaction, ModeLibrary};
