//! The planner file (`experiments/planner.toml`): which evaluator backend the planners ask for,
//! the `[ours]` table (its ablations apply their one change on top) and the baselines' tables.

use crate::backend::BackendChoice;
use serde::Deserialize;

/// A planner parameter file (`experiments/planner.toml`): the evaluator `backend`, the
/// `[ours]` table (the ablations apply their one change on top) and the baselines' `[ap-ih]`,
/// `[cc-mpc]` and `[ap-mp]` tables, every table and key optional with its defaults (the paper's
/// for `ours`, the tuned ones for the baselines).
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerConfig {
    /// Which evaluator backend the planner asks for (`auto`, `cpu` or `wgpu`; default `auto`).
    /// The command line's `--backend` overrides it; whoever builds the planner resolves it
    /// ([`crate::backend::Backend::resolve`]) and passes the result to
    /// [`PlannerKind::build_on`](super::PlannerKind::build_on).
    #[serde(default)]
    pub backend: BackendChoice,
    #[serde(default)]
    pub ours: super::ours::OursParams,
    /// `ap-ih` ([`super::apih`]).
    #[serde(default, rename = "ap-ih")]
    pub ap_ih: super::apih::ApIhParams,
    /// `cc-mpc` ([`super::ccmpc`]).
    #[serde(default, rename = "cc-mpc")]
    pub cc_mpc: super::ccmpc::CcMpcParams,
    /// `ap-mp` ([`super::apmp`]).
    #[serde(default, rename = "ap-mp")]
    pub ap_mp: super::apmp::ApMpParams,
}

/// The shipped planner file (the defaults, documented).
pub const PLANNER_TOML: &str = include_str!("../../experiments/planner.toml");

impl PlannerConfig {
    /// Parses and validates a planner file; errors are one line naming the file and the field.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self, String> {
        let de = toml::Deserializer::parse(text).map_err(|e| {
            format!(
                "{source_name}: not valid TOML: {}",
                e.message().replace('\n', " ")
            )
        })?;
        let c: PlannerConfig = serde_path_to_error::deserialize(de).map_err(|e| {
            format!(
                "{source_name}: field `{}`: {}",
                e.path(),
                e.inner().message().replace('\n', " ")
            )
        })?;
        c.ours
            .validate()
            .and_then(|()| c.ap_ih.validate())
            .and_then(|()| c.cc_mpc.validate())
            .and_then(|()| c.ap_mp.validate())
            .map_err(|m| format!("{source_name}: {m}"))?;
        Ok(c)
    }

    /// Reads and validates a planner file.
    pub fn from_path(path: &std::path::Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
        Self::from_toml_str(&text, &path.display().to_string())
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
        ] {
            let e = PlannerConfig::from_toml_str(text, "p.toml").unwrap_err();
            assert!(
                e.contains(needle) && e.starts_with("p.toml"),
                "{text:?}: {e}"
            );
        }
    }
}
