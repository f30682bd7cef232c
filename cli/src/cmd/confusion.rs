//! `beliefsteer confusion`: the confusion matrix of the belief's most likely intent against the
//! simulated driver's true type, one Markdown table per scenario and belief (the mode library's,
//! then the policy belief's), behind the ego of `--ego` (a passive `idm` by default; any planner,
//! on the fast CPU evaluator), with the options checked first.

use crate::UsageError;
use crate::choice::choice;
use crate::common::out;
use beliefsteer::planner::{PlannerConfig, PlannerKind};
use beliefsteer::scenario::ScenarioKind;
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct ConfusionArgs {
    /// Scenario (both when omitted).
    #[arg(long, value_parser = choice::<ScenarioKind>())]
    scenario: Option<ScenarioKind>,
    /// Episodes per true type.
    #[arg(long, default_value_t = 100)]
    episodes: u32,
    /// The ego the human meets (`idm`, passive, by default; any planner, built from the shipped
    /// planner defaults on the fast CPU evaluator). The beliefs read the human behind it.
    #[arg(long, value_parser = choice::<PlannerKind>(), default_value_t = PlannerKind::Idm)]
    ego: PlannerKind,
    /// Seconds of observation before the belief's verdict.
    #[arg(long, default_value_t = 3.0)]
    after: f64,
    /// Experiment seed (by default the mode fit's held-out seed, disjoint from tuning and
    /// evaluation).
    #[arg(long, default_value_t = 12)]
    seed: u64,
    /// A mode library file of the form of experiments/modes.toml (the shipped one by default).
    #[arg(long, value_name = "FILE")]
    modes: Option<PathBuf>,
    /// A policy library file (the shipped, identified experiments/policy.toml by default), whose
    /// belief's matrix is printed after the mode library's.
    #[arg(long, value_name = "FILE")]
    policy: Option<PathBuf>,
    /// Intent persistence gamma of the belief update.
    #[arg(long, default_value_t = 0.95)]
    gamma: f64,
}

pub fn run(args: ConfusionArgs) -> anyhow::Result<()> {
    if args.episodes == 0 {
        return Err(UsageError("--episodes 0: must be at least 1".into()).into());
    }
    if !(args.after.is_finite() && args.after > 0.0) {
        return Err(UsageError(format!(
            "--after {}: must be a number of seconds > 0",
            args.after
        ))
        .into());
    }
    if !(0.0..=1.0).contains(&args.gamma) {
        return Err(UsageError(format!("--gamma {}: must be in [0, 1]", args.gamma)).into());
    }
    let library = match &args.modes {
        Some(p) => beliefsteer::belief::ModeLibrary::from_path(p)?,
        None => beliefsteer::belief::ModeLibrary::builtin(),
    };
    let policy = match &args.policy {
        Some(p) => beliefsteer::belief::policy::PolicyLibrary::from_path(p)?,
        None => beliefsteer::belief::policy::PolicyLibrary::builtin(),
    };
    let kinds: Vec<ScenarioKind> = match args.scenario {
        Some(k) => vec![k],
        None => ScenarioKind::PAPER.to_vec(),
    };
    let config = PlannerConfig::default();
    let ego = args.ego;
    let make = move || ego.build_on(&config, &beliefsteer::backend::Backend::Cpu);
    for kind in kinds {
        let m = beliefsteer::experiment::confusion::confusion_matrices(
            kind,
            &library,
            &make,
            args.episodes,
            &[args.after],
            args.seed,
            args.gamma,
        )
        .pop()
        .expect("one matrix per time");
        out!("{} ego · {}", ego.name(), m.to_markdown());
        for m in beliefsteer::experiment::confusion::policy_confusion_matrices(
            kind,
            &policy,
            &make,
            args.episodes,
            &[args.after],
            args.seed,
        )
        .map_err(|e| UsageError(format!("--policy: {e}")))?
        {
            out!("{} ego · {}", ego.name(), m.to_markdown());
        }
    }
    Ok(())
}
