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
use crate::config::{ConfigError, ConfigFile, FieldError, Source};
use crate::steering::qp::QpSolver;
use serde::Deserialize;

/// The `modes` key's name for the shipped identified library (`experiments/modes.toml`, written
/// by `beliefsteer fit-modes`), the default.
pub const FITTED_MODES: &str = "fitted";
/// The `modes` key's name for the shipped hand-written library (`experiments/modes_expert.toml`).
pub const EXPERT_MODES: &str = "expert";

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
        Ok(Self {
            backend: raw.backend,
            modes,
            library,
            ours: raw.ours,
            ap_ih: raw.ap_ih,
            cc_mpc: raw.cc_mpc,
            ap_mp: raw.ap_mp,
            cei: raw.cei,
        })
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::OursParams;

    #[test]
    fn the_shipped_planner_file_holds_the_defaults() {
        let c = PlannerConfig::from_toml_str(PLANNER_TOML, "experiments/planner.toml").unwrap();
        assert_eq!(c.ours, OursParams::default());
        assert_eq!(c.backend, BackendChoice::Auto);
        assert_eq!(OursParams::default().samples, 100);
        assert_eq!(OursParams::default().alpha, 0.05);
        assert_eq!(OursParams::default().beta, 5.0);
        assert_eq!(OursParams::default().lambda_h, 0.5);
        assert_eq!(OursParams::default().gamma, 0.95);
        assert_eq!(OursParams::default().epsilon, 1e-5);
        assert_eq!(OursParams::default().horizon, 30);
        // Partial files keep the defaults for what they do not set.
        let c = PlannerConfig::from_toml_str("[ours]\nalpha = 0.2\n", "p.toml").unwrap();
        assert_eq!(
            c.ours,
            OursParams {
                alpha: 0.2,
                ..OursParams::default()
            }
        );
    }

    #[test]
    fn the_backend_key_is_read() {
        for (text, want) in [
            ("", BackendChoice::Auto),
            ("backend = \"cpu\"\n", BackendChoice::Cpu),
            (
                "backend = \"wgpu\"\n[ours]\nalpha = 0.2\n",
                BackendChoice::Wgpu,
            ),
        ] {
            let c = PlannerConfig::from_toml_str(text, "p.toml").unwrap();
            assert_eq!(c.backend, want, "{text:?}");
        }
    }

    #[test]
    fn bad_planner_files_are_rejected_naming_the_field() {
        for (text, needle) in [
            ("[ours]\nalpha = 1.5\n", "ours.alpha"),
            ("[ours]\ngamma = -0.1\n", "ours.gamma"),
            ("[ours]\nsamples = 0\n", "ours.samples"),
            ("[ours]\nblock = 40\n", "ours.block"),
            ("[ours]\nalphaa = 0.1\n", "alphaa"),
            ("[ours]\nalpha = \"high\"\n", "ours.alpha"),
            ("[ours.cost]\nscale = 0.0\n", "ours.cost.scale"),
            ("backend = \"gpu\"\n", "backend"),
            ("[ours]\nqp_solver = \"osqp\"\n", "ours.qp_solver"),
            ("[cc-mpc]\nqp_solver = 1\n", "cc-mpc.qp_solver"),
        ] {
            let e = PlannerConfig::from_toml_str(text, "p.toml")
                .unwrap_err()
                .to_string();
            assert!(
                e.contains(needle) && e.starts_with("p.toml"),
                "{text:?}: {e}"
            );
        }
    }

    #[test]
    fn the_qp_solver_key_is_read_per_planner() {
        let c = PlannerConfig::from_toml_str("", "p.toml").unwrap();
        assert_eq!(c.ours.qp_solver, QpSolver::Dense);
        let c = PlannerConfig::from_toml_str(
            "[ours]\nqp_solver = \"clarabel\"\n[ap-mp]\nqp_solver = \"clarabel\"\n",
            "p.toml",
        )
        .unwrap();
        assert_eq!(
            (
                c.ours.qp_solver,
                c.ap_ih.qp_solver,
                c.cc_mpc.qp_solver,
                c.ap_mp.qp_solver
            ),
            (
                QpSolver::Clarabel,
                QpSolver::Dense,
                QpSolver::Dense,
                QpSolver::Clarabel
            )
        );
        let all = c.with_qp_solver(QpSolver::Clarabel);
        assert_eq!(all.cc_mpc.qp_solver, QpSolver::Clarabel);
        assert_eq!(all.ap_ih.qp_solver, QpSolver::Clarabel);
    }

    #[test]
    fn the_modes_key_names_the_library() {
        let c = PlannerConfig::from_toml_str("", "p.toml").unwrap();
        assert_eq!(c.modes, FITTED_MODES);
        assert_eq!(c.library, ModeLibrary::builtin());
        let c = PlannerConfig::from_toml_str("modes = \"expert\"\n", "p.toml").unwrap();
        assert_eq!(c.library, ModeLibrary::expert());
        assert_ne!(ModeLibrary::expert(), ModeLibrary::builtin());
        // A path, relative to the planner file's folder.
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments");
        let path = dir.join("p.toml");
        let c =
            crate::config::parse::<PlannerConfig>("modes = \"modes.toml\"\n", &Source::file(&path))
                .unwrap();
        assert_eq!(c.library, ModeLibrary::builtin());
        assert_eq!(c.modes, "modes.toml");
        let e = PlannerConfig::from_toml_str("modes = \"no/such/library.toml\"\n", "p.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with(
                "p.toml: field `modes` = \"no/such/library.toml\": must be \"fitted\", \"expert\" or"
            ) && e.contains("cannot read"),
            "{e}"
        );
    }
}
