//! Planners: the [`Planner`] trait and the shipped planners.
//!
//! A planner sees the scenario (geometry, limits, dt) once per episode in [`Planner::reset`] and
//! then, at every step, an [`Observation`]: the ego's own state exactly and every other vehicle's
//! state with sensor noise. It returns a path-frame control `nu = (a_s, a_d)` and a status.
//! Planners never print: anything worth keeping goes into the diagnostic slots they declare
//! ([`Planner::diagnostic_names`]), which the recorders write into traces. A planner that cannot
//! find a plan falls back to a safe action itself and says so in [`PlanStatus`].

/// Declares a planner's own diagnostics once: their names, in order, and a constant per name
/// giving its position among them, so that values are written by name
/// (`diag[k + slot::QP_FAILURES]`) and names and positions cannot disagree.
macro_rules! diagnostic_slots {
    ($vis:vis mod $m:ident { $($name:ident = $text:expr),* $(,)? }) => {
        /// The planner's own diagnostic names and their positions.
        $vis mod $m {
            /// The names, in slot order.
            pub const NAMES: &[&str] = &[$($text),*];
            diagnostic_slots!(@consts 0usize; $($name)*);
        }
    };
    (@consts $i:expr; $head:ident $($rest:ident)*) => {
        pub const $head: usize = $i;
        diagnostic_slots!(@consts $i + 1usize; $($rest)*);
    };
    (@consts $i:expr;) => {};
}

/// Gives a baseline's parameter table (whose MPC keys sit flat in its TOML table) its view as
/// the shared MPC block, [`mpc::MpcParams`].
macro_rules! mpc_block {
    ($params:ty) => {
        impl $params {
            /// The MPC block of these parameters.
            pub fn mpc(&self) -> $crate::planner::mpc::MpcParams {
                $crate::planner::mpc::MpcParams {
                    horizon: self.horizon,
                    block: self.block,
                    sqp_iterations: self.sqp_iterations,
                    trust_region: self.trust_region,
                    rho_u: self.rho_u,
                    rho_du: self.rho_du,
                    lateral_accel_max: self.lateral_accel_max,
                    speed_gain: self.speed_gain,
                    gamma: self.gamma,
                    slack_penalty: self.slack_penalty,
                    constraint_stride: self.constraint_stride,
                    qp_solver: self.qp_solver,
                }
            }
        }
    };
}

pub mod apih;
pub mod apmp;
pub mod baseline;
pub mod ccmpc;
pub mod cei;
pub mod config;
pub mod idm;
pub mod intent;
pub mod mpc;
pub mod ours;

use crate::scenario::Scenario;
use crate::vehicle::{EgoState, Lane, PathControl, PathState, UnicycleCommand};

pub use apih::{ApIhParams, ApIhPlanner};
pub use apmp::{ApMpParams, ApMpPlanner};
pub use ccmpc::{CcMpcParams, CcMpcPlanner};
pub use cei::{CeiPlanner, CeiPlannerParams};
pub use config::{PLANNER_TOML, PlannerConfig};
pub use idm::{IdmPlanner, IdmPlannerParams};
pub use ours::{OursParams, OursPlanner};

/// The diagnostic names that mean something outside their planner: the episode records read
/// them (the final belief, its entropy, the QP failures), so every planner that has them writes
/// them under these names.
pub mod diagnostic {
    /// `pi_<intent>`: the belief's probability of an intent.
    pub const INTENT_PREFIX: &str = "pi_";
    /// The belief's entropy (Eq. 4).
    pub const ENTROPY: &str = "entropy";
    /// Steering-QP solves that failed at the step.
    pub const QP_FAILURES: &str = "qp_failures";

    /// The name of intent `intent`'s probability.
    pub fn intent(intent: &str) -> String {
        format!("{INTENT_PREFIX}{intent}")
    }
}

/// What the planner is told once per episode.
#[derive(Debug, Clone, Copy)]
pub struct PlannerContext<'a> {
    pub scenario: &'a Scenario,
    /// Experiment seed and trial index (for planners with their own counter-based streams).
    pub seed: u64,
    pub trial: u32,
    /// Whether the episode keeps every step's diagnostics (a trace is recorded). A diagnostic
    /// that costs a planner extra work, and that nothing but a trace reads, is computed only
    /// then (NaN otherwise): `ours`' `probe_du0`, which solves each mode's last QP a second time.
    /// It never changes what the planner does.
    pub traced: bool,
}

/// Another vehicle as the ego observes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObservedVehicle {
    /// Index of the vehicle in the world (0 is the interacting human).
    pub id: usize,
    pub lane: Lane,
    /// Observed position along its lane (m), with sensor noise.
    pub s: f64,
    /// Observed speed (m/s), with sensor noise, never negative.
    pub v: f64,
    /// Its net acceleration (m/s^2): the command it applied over the last step less the
    /// scenario's resistance at its current speed (0 before the first step). Noise-free.
    pub a: f64,
}

/// What the ego knows at a step.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    pub step: u32,
    /// s
    pub t: f64,
    /// The ego's state (exact).
    pub ego: EgoState,
    /// The ego's state in its path frame.
    pub ego_path: PathState,
    /// The unicycle command applied in the previous step.
    pub last_command: UnicycleCommand,
    /// The other vehicles, the interacting human first.
    pub others: &'a [ObservedVehicle],
}

/// Whether a plan is the planner's own or a fallback.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PlanStatus {
    /// The planner's intended action.
    Nominal,
    /// A safe fallback action; the reason is recorded.
    Fallback(String),
}

/// A planner's decision for one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub control: PathControl,
    pub status: PlanStatus,
}

impl Plan {
    pub fn nominal(a_s: f64, a_d: f64) -> Self {
        Self {
            control: PathControl { a_s, a_d },
            status: PlanStatus::Nominal,
        }
    }
}

/// A planner for the ego.
pub trait Planner: Send {
    /// The name used on the command line and in records.
    fn name(&self) -> &str;

    /// Names of the planner-specific values it reports at each step (trace columns).
    fn diagnostic_names(&self) -> Vec<String> {
        Vec::new()
    }

    /// Called once before an episode.
    fn reset(&mut self, ctx: &PlannerContext<'_>);

    /// Plans one step. `diagnostics` has one slot per [`Planner::diagnostic_names`] entry,
    /// initialised to NaN.
    fn plan(&mut self, obs: &Observation<'_>, diagnostics: &mut [f64]) -> Plan;
}

/// The planners this build ships.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlannerKind {
    /// Intelligent driver model with gap acceptance (passive reference).
    Idm,
    /// The paper's planner: hierarchical belief, probing, CVaR, per-mode steering QPs.
    Ours,
    /// Ablation: no probing (lambda_H = 0).
    OursNoprobe,
    /// Ablation: no CVaR constraint.
    OursNocvar,
    /// Ablation: flat belief (one mode per intent).
    OursFlat,
    /// Baseline: active probing by information radius, then influencing (Wang, Lyu and Dolan
    /// 2023).
    ApIh,
    /// Baseline: chance-constrained MPC against the Gaussian-mixture prediction, no probing (Ren,
    /// Ahn and Kamgarpour 2022).
    CcMpc,
    /// Baseline: probing with flat multimodal predictions and a Wasserstein risk threshold
    /// (Gadginmath et al. 2025).
    ApMp,
    /// The ego driven by the CEI agent of the simulated human (CEI against CEI in `cei-merge`).
    Cei,
}

impl PlannerKind {
    /// Every planner this build ships, in the order help lists them.
    pub const ALL: [PlannerKind; 9] = [
        Self::Idm,
        Self::Ours,
        Self::OursNoprobe,
        Self::OursNocvar,
        Self::OursFlat,
        Self::ApIh,
        Self::CcMpc,
        Self::ApMp,
        Self::Cei,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Self::Idm => "idm",
            Self::Ours => "ours",
            Self::OursNoprobe => "ours-noprobe",
            Self::OursNocvar => "ours-nocvar",
            Self::OursFlat => "ours-flat",
            Self::ApIh => "ap-ih",
            Self::CcMpc => "cc-mpc",
            Self::ApMp => "ap-mp",
            Self::Cei => "cei",
        }
    }

    /// Whether planners of this kind run the Monte Carlo evaluator (and so care about the
    /// evaluator backend): the `ours` family and `ap-mp` (its `E[H]`) do; `idm`, `ap-ih`,
    /// `cc-mpc` (closed-form predictions only) and `cei` do not.
    pub fn evaluates(self) -> bool {
        !matches!(self, Self::Idm | Self::ApIh | Self::CcMpc | Self::Cei)
    }

    /// Whether planners of this kind carry a belief over the human's intent (and so read the
    /// planner file's `intents`): the `ours` family, `ap-ih`, `cc-mpc` and `ap-mp`.
    pub fn carries_belief(self) -> bool {
        !matches!(self, Self::Idm | Self::Cei)
    }

    /// Whether planners of this kind solve steering QPs (and so care about the QP solver): all
    /// but `idm` and `cei`.
    pub fn solves_qps(self) -> bool {
        !matches!(self, Self::Idm | Self::Cei)
    }

    /// The steering QPs' solver that a planner file gives planners of this kind (the default
    /// for those that solve none).
    pub fn qp_solver(self, config: &PlannerConfig) -> crate::steering::qp::QpSolver {
        match self {
            Self::Ours | Self::OursNoprobe | Self::OursNocvar | Self::OursFlat => {
                config.ours.qp_solver
            }
            Self::ApIh => config.ap_ih.qp_solver,
            Self::CcMpc => config.cc_mpc.qp_solver,
            Self::ApMp => config.ap_mp.qp_solver,
            Self::Idm | Self::Cei => crate::steering::qp::QpSolver::default(),
        }
    }

    /// A fresh planner of this kind with its default parameters, evaluating on the CPU.
    pub fn build(self) -> Box<dyn Planner> {
        self.build_with(&PlannerConfig::default())
    }

    /// A fresh planner of this kind with the parameters of a planner file (the ablations apply
    /// their one change on top of the file's `[ours]` table; the baselines read their own
    /// `[ap-ih]`, `[cc-mpc]` and `[ap-mp]` tables), evaluating on the CPU whatever the
    /// file's `backend` says (see [`PlannerKind::build_on`]).
    pub fn build_with(self, config: &PlannerConfig) -> Box<dyn Planner> {
        self.build_on(config, &crate::backend::Backend::Reference)
    }

    /// A fresh planner of this kind with the parameters of a planner file, evaluating on
    /// `backend` (resolved by the caller, from the file's `backend` key or a `--backend` flag,
    /// with [`crate::backend::Backend::resolve`]). On [`crate::backend::Backend::Reference`] this is
    /// exactly [`PlannerKind::build_with`]; planners that do not evaluate ignore the backend.
    pub fn build_on(
        self,
        config: &PlannerConfig,
        backend: &crate::backend::Backend,
    ) -> Box<dyn Planner> {
        let lib = || config.library.clone();
        let intents = || config.policy.clone();
        let p = config.ours;
        let ours = |name: &str, p: OursParams| {
            Box::new(
                OursPlanner::new(name, p, lib())
                    .with_intents(intents())
                    .with_backend(backend.clone()),
            )
        };
        match self {
            Self::Idm => Box::new(IdmPlanner::new(IdmPlannerParams::default())),
            Self::Ours => ours("ours", p),
            Self::OursNoprobe => ours("ours-noprobe", p.no_probe()),
            Self::OursNocvar => ours("ours-nocvar", p.no_cvar()),
            Self::OursFlat => ours("ours-flat", p.flat()),
            Self::ApIh => Box::new(ApIhPlanner::new(config.ap_ih, lib()).with_intents(intents())),
            Self::CcMpc => {
                Box::new(CcMpcPlanner::new(config.cc_mpc, lib()).with_intents(intents()))
            }
            Self::ApMp => Box::new(
                ApMpPlanner::new(config.ap_mp, lib())
                    .with_intents(intents())
                    .with_backend(backend.clone()),
            ),
            Self::Cei => Box::new(CeiPlanner::new(config.cei)),
        }
    }
}

impl crate::config::Choice for PlannerKind {
    const CHOICES: &'static [Self] = &PlannerKind::ALL;

    fn name(self) -> &'static str {
        PlannerKind::name(self)
    }

    fn about(self) -> &'static str {
        match self {
            Self::Idm => "Intelligent driver model with gap acceptance (passive reference)",
            Self::Ours => {
                "The paper's planner: hierarchical belief, probing, CVaR, per-mode steering QPs"
            }
            Self::OursNoprobe => "Ablation: no probing (lambda_H = 0)",
            Self::OursNocvar => "Ablation: no CVaR constraint",
            Self::OursFlat => "Ablation: flat belief (one mode per intent)",
            Self::ApIh => {
                "Baseline: active probing by information radius, then influencing (Wang, Lyu and \
                 Dolan 2023)"
            }
            Self::CcMpc => {
                "Baseline: chance-constrained MPC against the Gaussian-mixture prediction, no \
                 probing (Ren, Ahn and Kamgarpour 2022)"
            }
            Self::ApMp => {
                "Baseline: probing with flat multimodal predictions and a Wasserstein risk \
                 threshold (Gadginmath et al. 2025)"
            }
            Self::Cei => {
                "The ego driven by the simulated human's CEI agent (CEI against CEI in cei-merge)"
            }
        }
    }
}

impl std::fmt::Display for PlannerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
