//! `beliefsteer sweep`'s options and output: it reads the sweep file, picks the output directory
//! and backend, says how much work there is, hands this shard's share to [`crate::sweep`], and
//! reports the episodes run and the rate on standard error.

use crate::choice::choice;
use crate::common::{err, experiment_backend, note_intents};
use crate::sweep;
use beliefsteer::backend::BackendChoice;
use beliefsteer::output;
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct SweepArgs {
    /// The sweep file (see experiments/sweeps/).
    #[arg(value_name = "FILE")]
    file: PathBuf,
    /// Output directory (default: results/sweeps/NAME).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Trials per point, scenario and planner, overriding the file's (a quick look).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    trials: Option<u32>,
    /// Run share i of n of the work (0-based: 0/2 and 1/2 split a sweep in two).
    #[arg(long, value_name = "I/N", default_value = "0/1")]
    shard: sweep::Shard,
    /// Where the Monte Carlo evaluator runs (see `run --help`).
    #[arg(long, value_parser = choice::<BackendChoice>(), value_name = "BACKEND")]
    backend: Option<BackendChoice>,
    /// B, episodes in lockstep (default: 256 on wgpu, the threads on the CPU).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=4096))]
    jobs: Option<u32>,
}

pub fn run(args: SweepArgs) -> anyhow::Result<()> {
    let mut sw = beliefsteer::experiment::sweep::Sweep::from_path(&args.file)?;
    if let Some(t) = args.trials {
        sw.trials = t;
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results/sweeps").join(&sw.name));
    output::prepare_dir(&out)?;
    let names: Vec<&str> = sw.scenarios.iter().map(|k| k.name()).collect();
    for point in &sw.points {
        note_intents(
            &point.config,
            &format!("{} (point p{:03})", args.file.display(), point.index),
            &sw.planners,
            &names,
        );
    }
    let (backend, batch) =
        experiment_backend(&sw.planners, args.backend, &sw.points[0].config, args.jobs)?;
    err!(
        "sweep `{}`: {} points x {} scenarios x {} planners x {} trials = {} episodes; {}",
        sw.name,
        sw.points.len(),
        sw.scenarios.len(),
        sw.planners.len(),
        sw.trials,
        sw.episodes(),
        if args.shard == sweep::Shard::WHOLE {
            "all of them here".to_string()
        } else {
            format!("shard {}/{} here", args.shard.index, args.shard.count)
        }
    );
    let r = sweep::sweep(&sw, &out, args.shard, &backend, batch)?;
    let rate = r.episodes_run as f64 / r.seconds.max(1e-9);
    err!(
        "sweep: {} of this shard's {} episodes run in {:.1} s ({:.2} episodes/s, {:.1} points/h); records in {}",
        r.episodes_run,
        r.episodes_in_shard,
        r.seconds,
        rate,
        3600.0 * rate / (sw.scenarios.len() * sw.planners.len()) as f64 / f64::from(sw.trials),
        out.join("records").display()
    );
    Ok(())
}
