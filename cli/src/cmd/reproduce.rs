//! `beliefsteer reproduce`'s options and output: it resolves the planners, scenarios and backend,
//! hands the run to [`crate::reproduce`], and prints Tables I and II (Markdown, with the tests
//! against ours) on standard output and a summary line on standard error.

use crate::choice::choice;
use crate::common::{
    REPRODUCE_PLANNERS, REPRODUCE_TRIALS, err, experiment_backend, load_planner_config,
    note_intents, out, planner_file_name,
};
use crate::reproduce;
use beliefsteer::backend::BackendChoice;
use beliefsteer::output;
use beliefsteer::planner::PlannerKind;
use beliefsteer::scenario::ScenarioKind;
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct ReproduceArgs {
    /// Output directory: records/ (one Parquet file per scenario and planner), tables/.
    #[arg(long, value_name = "DIR", default_value = "results")]
    out: PathBuf,
    /// Trials per scenario and planner (the paper: 500).
    #[arg(long, default_value_t = REPRODUCE_TRIALS, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    trials: u32,
    /// Scenarios (repeat the flag for several; both when omitted).
    #[arg(long, value_parser = choice::<ScenarioKind>())]
    scenario: Vec<ScenarioKind>,
    /// Planners, comma separated.
    #[arg(value_parser = choice::<PlannerKind>(), long, value_delimiter = ',', default_values_t = REPRODUCE_PLANNERS)]
    planners: Vec<PlannerKind>,
    /// Where the Monte Carlo evaluator runs (see `run --help`); overrides the planner file.
    #[arg(long, value_parser = choice::<BackendChoice>(), value_name = "BACKEND")]
    backend: Option<BackendChoice>,
    /// B, episodes in lockstep (default: 256 on wgpu, the threads on the CPU).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=4096))]
    jobs: Option<u32>,
    /// Experiment seed of the evaluation trials (tuning used seed 0).
    #[arg(long, default_value_t = reproduce::EVALUATION_SEED)]
    seed: u64,
    /// A planner parameter file (experiments/planner.toml's form).
    #[arg(long, value_name = "FILE")]
    planner_config: Option<PathBuf>,
    /// Also keep every episode's per-step trace, as Parquet under OUT/traces/ (one file per
    /// scenario and planner; large: about 100 rows per episode).
    #[arg(long)]
    traces: bool,
    /// Skip the figures (OUT/figures/).
    #[arg(long)]
    no_figures: bool,
}

pub fn run(args: ReproduceArgs) -> anyhow::Result<()> {
    let started = std::time::Instant::now();
    let planner_config = load_planner_config(args.planner_config.as_ref())?;
    let scenarios = if args.scenario.is_empty() {
        vec![ScenarioKind::MERGE, ScenarioKind::INTERSECTION]
    } else {
        let mut v = args.scenario.clone();
        v.dedup();
        v
    };
    let mut planners = args.planners.clone();
    planners.dedup();
    let names: Vec<&str> = scenarios.iter().map(|k| k.name()).collect();
    note_intents(
        &planner_config,
        &planner_file_name(args.planner_config.as_ref()),
        &planners,
        &names,
    );
    let evaluates = planners.iter().any(|p| p.evaluates());
    let (backend, batch) = experiment_backend(&planners, args.backend, &planner_config, args.jobs)?;
    output::prepare_dir(&args.out)?;
    let plan = reproduce::Plan {
        out: args.out.clone(),
        scenarios,
        planners,
        trials: args.trials,
        seed: args.seed,
        batch,
        config: planner_config,
        traces: args.traces,
        figures: !args.no_figures,
    };
    let tables = reproduce::reproduce(&plan, &backend)?;
    for t in &tables {
        out!(
            "\n## {} ({} trials per planner, seed {})\n\n{}\nTests against ours (p-values):\n\n{}",
            t.scenario,
            args.trials,
            args.seed,
            t.markdown(),
            t.p_values_markdown()
        );
    }
    err!(
        "reproduce: {} in {:.1} s ({}; B = {batch}); records in {}, tables in {}{}",
        if evaluates {
            "done"
        } else {
            "done (no planner evaluates)"
        },
        started.elapsed().as_secs_f64(),
        backend.describe(),
        args.out.join("records").display(),
        args.out.join("tables").display(),
        if args.no_figures {
            String::new()
        } else {
            format!(", figures in {}", args.out.join("figures").display())
        }
    );
    Ok(())
}
