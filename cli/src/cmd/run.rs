//! `beliefsteer run` (and `beliefsteer` with no subcommand): one episode, written as its trace
//! (CSV), metrics (JSON) and figure (PNG), with a one-line summary on standard output.

use crate::UsageError;
use crate::choice::choice;
use crate::common::{load_planner_config, note_intents, out, planner_backend, planner_file_name};
use anyhow::Context as _;
use beliefsteer::backend::BackendChoice;
use beliefsteer::episode::{TraceRecorder, run_episode};
use beliefsteer::output;
use beliefsteer::planner::PlannerKind;
use beliefsteer::scenario::{Scenario, ScenarioKind};
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug, PartialEq)]
pub struct RunArgs {
    /// Scenario to run (the paper's built-in file of that kind). Ignored in favour of the file's
    /// own `scenario` key when --config is given; giving both with different kinds is an error.
    #[arg(long, value_parser = choice::<ScenarioKind>())]
    scenario: Option<ScenarioKind>,
    /// A scenario file of the same form as experiments/paper_merge.toml or
    /// experiments/paper_intersection.toml, used in place of the built-in one.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Planner driving the ego.
    #[arg(long, value_parser = choice::<PlannerKind>(), default_value_t = PlannerKind::Ours)]
    planner: PlannerKind,
    /// A planner parameter file of the form of experiments/planner.toml (an `[ours]` table,
    /// every key optional, the paper's defaults otherwise).
    #[arg(long, value_name = "FILE")]
    planner_config: Option<PathBuf>,
    /// Experiment seed; with --trial it fixes the initial condition and the sensor noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Trial index under the seed.
    #[arg(long, default_value_t = 0)]
    trial: u32,
    /// Output directory (created if missing). Files are named
    /// SCENARIO-PLANNER-sSEED-tTRIAL.{trace.csv,metrics.json,png}.
    #[arg(long, value_name = "DIR", default_value = "results/run")]
    out: PathBuf,
    /// Skip the figure.
    #[arg(long)]
    no_plot: bool,
    /// Where the planner's Monte Carlo evaluator runs: auto (a hardware GPU adapter if wgpu sees
    /// one, else the CPU), cpu, or wgpu (any adapter, software ones included; none is an error).
    /// Overrides the planner file's `backend` key (default auto). Ignored by idm.
    #[arg(long, value_parser = choice::<BackendChoice>(), value_name = "BACKEND")]
    backend: Option<BackendChoice>,
}

/// What `beliefsteer` with no subcommand runs: `run` with every option at its default.
impl Default for RunArgs {
    fn default() -> Self {
        Self {
            scenario: None,
            config: None,
            planner: PlannerKind::Ours,
            planner_config: None,
            seed: 0,
            trial: 0,
            out: PathBuf::from("results/run"),
            no_plot: false,
            backend: None,
        }
    }
}

/// The scenario of `--scenario` and `--config`: the file when given (whose kind the flag must
/// not contradict), else the built-in file of the flag's kind (the merge by default).
fn load_scenario(
    scenario: Option<ScenarioKind>,
    config: Option<&PathBuf>,
) -> anyhow::Result<Scenario> {
    Ok(match config {
        Some(path) => {
            let sc = Scenario::from_path(path)?;
            if let Some(kind) = scenario
                && Some(kind) != sc.kind()
            {
                return Err(UsageError(format!(
                    "--scenario {kind} contradicts {}, which describes scenario \"{}\" (drop --scenario or pick the matching file)",
                    path.display(),
                    sc.name()
                ))
                .into());
            }
            sc
        }
        None => Scenario::builtin(scenario.unwrap_or(ScenarioKind::MERGE)),
    })
}

pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let scenario = load_scenario(args.scenario, args.config.as_ref())?;
    output::prepare_dir(&args.out)?;
    let planner_config = load_planner_config(args.planner_config.as_ref())?;
    note_intents(
        &planner_config,
        &planner_file_name(args.planner_config.as_ref()),
        &[args.planner],
        &[scenario.name()],
    );
    let backend = planner_backend(args.planner, args.backend, &planner_config, None)?;
    let mut planner = args.planner.build_on(&planner_config, &backend);
    let mut recorder = TraceRecorder::default();
    let summary = run_episode(
        &scenario,
        planner.as_mut(),
        args.seed,
        args.trial,
        &mut [&mut recorder],
    );
    let stem = format!(
        "{}-{}-s{}-t{}",
        scenario.name(),
        args.planner,
        args.seed,
        args.trial
    );
    let csv = args.out.join(format!("{stem}.trace.csv"));
    let json = args.out.join(format!("{stem}.metrics.json"));
    output::write_atomic(&csv, recorder.trace.to_csv().as_bytes())?;
    let metrics = serde_json::to_string_pretty(&summary).context("serialising the metrics")?;
    output::write_atomic(&json, format!("{metrics}\n").as_bytes())?;
    let mut wrote = vec![csv.display().to_string(), json.display().to_string()];
    if !args.no_plot {
        let png = args.out.join(format!("{stem}.png"));
        beliefsteer_figures::render_episode(&recorder.trace, &scenario, &png)
            .map_err(|e| UsageError(e.to_string()))?;
        wrote.push(png.display().to_string());
    }
    let m = &summary.metrics;
    let done = scenario.model.maneuver().time_label();
    let t = m
        .time_to_complete
        .map_or("-".to_string(), |t| format!("{t:.2} s"));
    out!(
        "{} · {} · seed {} trial {} · human {}: {} ({done} {t}, min gap {}, mean speed {:.2} m/s, long. jerk {:.3} m/s^3, ang. jerk {:.4} rad/s^3, {:.3} ms/step)",
        summary.scenario,
        summary.planner,
        summary.seed,
        summary.trial,
        summary.human_type.name(),
        m.outcome.name(),
        m.min_gap.map_or("-".to_string(), |g| format!("{g:.2} m")),
        m.mean_velocity,
        m.mean_abs_long_jerk,
        m.mean_abs_angular_jerk,
        m.planner_ms_mean
    );
    out!("wrote {}", wrote.join(", "));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    /// `run`'s options alone, as a command of their own.
    #[derive(Parser)]
    struct Only {
        #[command(flatten)]
        run: RunArgs,
    }

    #[test]
    fn the_default_is_run_with_no_options() {
        assert_eq!(Only::parse_from(["run"]).run, RunArgs::default());
    }
}
