//! The planner file (`experiments/planner.toml`): which evaluator backend the planners ask for,
//! which mode library their belief and predictions use, the `[ours]` table (its ablations apply
//! their one change on top) and the baselines' tables. Loaded by the one configuration loader
//! ([`crate::config`]).

use super::apih::ApIhParams;
use super::apmp::ApMpParams;
use super::ccmpc::CcMpcParams;
use super::cei::CeiPlannerParams;
use super::ours::OursParams;
use crate::backend::BackendChoice;
use crate::belief::ModeLibrary;
use crate::belief::policy::PolicyLibrary;
use crate::config::{ConfigError, ConfigFile, FieldError, Source};
use crate::steering::qp::QpSolver;
use serde::Deserialize;

/// The `modes` key's name for the shipped identified library (`experiments/modes.toml`, written
/// by `beliefsteer fit-modes`), the default.
pub const FITTED_MODES: &str = "fitted";
/// The `modes` key's name for the shipped hand-written library (`experiments/modes_expert.toml`).
pub const EXPERT_MODES: &str = "expert";
/// The `intents` key's name for the shipped policy belief (`experiments/policy.toml`, written by
/// `beliefsteer fit-policy`), the default.
pub const POLICY_INTENTS: &str = "policy";
/// The `intents` key's name for the mode library's own intent update.
pub const MODE_INTENTS: &str = "modes";

/// A planner parameter file (`experiments/planner.toml`): the evaluator `backend`, the mode
/// library (`modes`), the `[ours]` table (the ablations apply their one change on top) and the
/// baselines' `[ap-ih]`, `[cc-mpc]` and `[ap-mp]` tables, every table and key optional with its
/// defaults (the paper's for `ours`, the tuned ones for the baselines).
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerConfig {
    /// Which evaluator backend the planner asks for (`auto`, `cpu` or `wgpu`; default `auto`).
    /// The command line's `--backend` overrides it; whoever builds the planner resolves it
    /// ([`crate::backend::Backend::resolve`]) and passes the result to
    /// [`PlannerKind::build_on`](super::PlannerKind::build_on).
    pub backend: BackendChoice,
    /// The `modes` key as written: [`FITTED_MODES`] (the default), [`EXPERT_MODES`] or the
    /// path of a mode-library file, relative to the planner file.
    pub modes: String,
    /// The mode library `modes` names, loaded and validated with the planner file: the ego's
    /// model of the human for every planner that has one (`ours`, its ablations and the
    /// baselines).
    pub library: ModeLibrary,
    /// The `intents` key as written: [`POLICY_INTENTS`] (the default), [`MODE_INTENTS`] or the
    /// path of a policy-library file, relative to the planner file.
    pub intents: String,
    /// The policy library `intents` names (`None` for [`MODE_INTENTS`]): whose posterior weights
    /// the intents of every belief-carrying planner ([`super::intent`]).
    pub policy: Option<PolicyLibrary>,
    pub ours: OursParams,
    /// `ap-ih` ([`super::apih`]).
    pub ap_ih: ApIhParams,
    /// `cc-mpc` ([`super::ccmpc`]).
    pub cc_mpc: CcMpcParams,
    /// `ap-mp` ([`super::apmp`]).
    pub ap_mp: ApMpParams,
    /// `cei` ([`super::cei`]).
    pub cei: CeiPlannerParams,
}

impl PlannerConfig {
    /// The same configuration with every planner's steering QPs solved by `solver` (`ours` and
    /// its ablations, `ap-ih`, `cc-mpc`, `ap-mp`).
    pub fn with_qp_solver(mut self, solver: QpSolver) -> Self {
        self.ours.qp_solver = solver;
        self.ap_ih.qp_solver = solver;
        self.cc_mpc.qp_solver = solver;
        self.ap_mp.qp_solver = solver;
        self
    }
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            backend: BackendChoice::default(),
            modes: FITTED_MODES.to_string(),
            library: ModeLibrary::builtin(),
            intents: POLICY_INTENTS.to_string(),
            policy: Some(PolicyLibrary::builtin()),
            ours: OursParams::default(),
            ap_ih: ApIhParams::default(),
            cc_mpc: CcMpcParams::default(),
            ap_mp: ApMpParams::default(),
            cei: CeiPlannerParams::default(),
        }
    }
}

/// The planner file as written.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPlannerConfig {
    #[serde(default)]
    pub backend: BackendChoice,
    #[serde(default)]
    pub modes: Option<String>,
    #[serde(default)]
    pub intents: Option<String>,
    #[serde(default)]
    pub ours: OursParams,
    #[serde(default, rename = "ap-ih")]
    pub ap_ih: ApIhParams,
    #[serde(default, rename = "cc-mpc")]
    pub cc_mpc: CcMpcParams,
    #[serde(default, rename = "ap-mp")]
    pub ap_mp: ApMpParams,
    #[serde(default)]
    pub cei: CeiPlannerParams,
}

impl ConfigFile for PlannerConfig {
    type Raw = RawPlannerConfig;

    fn validate(raw: RawPlannerConfig, source: &Source) -> Result<Self, FieldError> {
        raw.ours.validate()?;
        raw.ap_ih.validate()?;
        raw.cc_mpc.validate()?;
        raw.ap_mp.validate()?;
        raw.cei.validate()?;
        let modes = raw.modes.unwrap_or_else(|| FITTED_MODES.to_string());
        let library = if modes == FITTED_MODES {
            ModeLibrary::builtin()
        } else if modes == EXPERT_MODES {
            ModeLibrary::expert()
        } else {
            let path = source.dir.join(&modes);
            ModeLibrary::from_path(&path).map_err(|e| {
                FieldError::new(
                    "modes",
                    format!("{modes:?}"),
                    format!(
                        "must be \"{FITTED_MODES}\", \"{EXPERT_MODES}\" or a valid mode-library file: {e}"
                    ),
                )
            })?
        };
        let intents = raw.intents.unwrap_or_else(|| POLICY_INTENTS.to_string());
        let policy = if intents == MODE_INTENTS {
            None
        } else if intents == POLICY_INTENTS {
            Some(PolicyLibrary::builtin())
        } else {
            let path = source.dir.join(&intents);
            Some(PolicyLibrary::from_path(&path).map_err(|e| {
                FieldError::new(
                    "intents",
                    format!("{intents:?}"),
                    format!(
                        "must be \"{POLICY_INTENTS}\", \"{MODE_INTENTS}\" or a valid policy-library file: {e}"
                    ),
                )
            })?)
        };
        if let Some(policy) = &policy {
            check_intents_match(&intents, policy, &library)?;
        }
        Ok(Self {
            backend: raw.backend,
            modes,
            library,
            intents,
            policy,
            ours: raw.ours,
            ap_ih: raw.ap_ih,
            cc_mpc: raw.cc_mpc,
            ap_mp: raw.ap_mp,
            cei: raw.cei,
        })
    }
}

impl PlannerConfig {
    /// What a user should know of `planner`'s intents in the scenario named `scenario`: a note
    /// when the planner carries a belief and the policy library (`intents`) has no types for the
    /// scenario, where the planner weights its intents by the mode library's own update instead
    /// ([`super::intent`]); `None` otherwise.
    pub fn intents_note(&self, planner: super::PlannerKind, scenario: &str) -> Option<String> {
        let policy = self.policy.as_ref()?;
        let names = policy.scenario_names();
        if !planner.carries_belief() || names.contains(&scenario) {
            return None;
        }
        Some(format!(
            "the policy library (intents = {:?}) has no types for scenario {scenario:?} (it has {}): {planner} weights its intents there by the mode library's own update, as with intents = \"{MODE_INTENTS}\"",
            self.intents,
            names.join(", ")
        ))
    }
}

/// The policy library's types must be the mode library's intents, in order, in every scenario:
/// its posterior replaces the tracker's intent weights one for one.
fn check_intents_match(
    intents: &str,
    policy: &PolicyLibrary,
    library: &ModeLibrary,
) -> Result<(), FieldError> {
    let want: Vec<&str> = library.intents.iter().map(|i| i.name.as_str()).collect();
    for sc in &policy.scenarios {
        let have: Vec<&str> = sc.types.iter().map(|t| t.name.as_str()).collect();
        if have != want {
            return Err(FieldError::new(
                "intents",
                format!("{intents:?}"),
                format!(
                    "must be a policy library whose types are the mode library's intents in order ({}); its scenario {:?} has {}",
                    want.join(", "),
                    sc.name,
                    have.join(", ")
                ),
            ));
        }
    }
    Ok(())
}

/// The shipped planner file (the defaults, documented).
pub const PLANNER_TOML: &str = include_str!("../../experiments/planner.toml");

impl PlannerConfig {
    /// Parses and validates a planner file; errors are one line naming the file and the field.
    /// A relative `modes` path is resolved against the working directory.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self, ConfigError> {
        crate::config::parse_named(text, source_name)
    }

    /// Reads and validates a planner file (a relative `modes` path is resolved against the
    /// file's folder).
    pub fn from_path(path: &std::path::Path) -> Result<Self, ConfigError> {
        crate::config::read(path)
    }
}
