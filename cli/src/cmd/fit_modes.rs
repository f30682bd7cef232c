//! `beliefsteer fit-modes`: identify the mode library from the simulated drivers. It records
//! episodes of every type in every paper scenario against the persistently exciting ego on a
//! training seed and a held-out seed (both disjoint from the tuning seed 0 and the evaluation
//! seed 2026), fits the library to the training episodes from a starting library (the expert
//! one by default), prints the held-out one-step predictive log-likelihood of the fitted and of
//! the starting library side by side, and writes the fitted library with its provenance.

use crate::UsageError;
use crate::common::{err, out};
use beliefsteer::belief::ModeLibrary;
use beliefsteer::belief::fit::{FitOptions, Score, score};
use beliefsteer::belief::modes::{Candidate, Provenance};
use beliefsteer::experiment::identify::record_exciting;
use beliefsteer::experiment::probe_response::fit_both_signs;
use beliefsteer::output;
use beliefsteer::scenario::{Scenario, ScenarioKind};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

/// Seeds the fit may not use: the baselines' tuning seed and the reproduction's.
const RESERVED_SEEDS: [(u64, &str); 2] = [(0, "the tuning seed"), (2026, "the evaluation seed")];

#[derive(Args)]
pub struct FitModesArgs {
    /// Episodes per scenario and type, in the training set and again in the held-out set.
    #[arg(long, default_value_t = 100)]
    episodes: u32,
    /// Experiment seed of the training episodes.
    #[arg(long, default_value_t = 11)]
    train_seed: u64,
    /// Experiment seed of the held-out episodes (also the probe-response diagnostic's).
    #[arg(long, default_value_t = 12)]
    held_out_seed: u64,
    /// The library the fit starts from (the shipped expert library by default).
    #[arg(long, value_name = "FILE")]
    start: Option<PathBuf>,
    /// Rounds of the fit (EM over the modes, then the pressure feature's shape).
    #[arg(long, default_value_t = FitOptions::default().rounds)]
    rounds: usize,
    /// EM iterations per round.
    #[arg(long, default_value_t = FitOptions::default().em_iterations)]
    em_iterations: usize,
    /// Where the fitted library is written (TOML, the form of experiments/modes.toml).
    #[arg(long, value_name = "FILE", default_value = "results/modes_fitted.toml")]
    out: PathBuf,
}

fn table(fitted: &[Score], start: &[Score]) -> String {
    let mut s = String::from(
        "held-out one-step predictive log-likelihood (nats per observation; higher is better)\n\n| scenario | type | episodes | steps | fitted | start | fitted - start |\n|---|---|---:|---:|---:|---:|---:|\n",
    );
    for (f, b) in fitted.iter().zip(start) {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {:.3} | {:.3} | {:+.3} |\n",
            f.scenario,
            f.human_type,
            f.episodes,
            f.steps,
            f.per_step(),
            b.per_step(),
            f.per_step() - b.per_step()
        ));
    }
    s
}

/// The two fits (one per sign of the crossing scale) and which was kept.
fn candidates_table(candidates: &[Candidate]) -> String {
    let mut s = String::from(
        "fits from each sign of the crossing scale (scored on the training seed)\n\n| start | crossing scale | train nats/step | sign agreement | kept |\n|---:|---:|---:|---:|---|\n",
    );
    for c in candidates {
        s.push_str(&format!(
            "| {:+.3} | {:+.3} | {:.4} | {:.0}% | {} |\n",
            c.start_crossing_scale,
            c.crossing_scale,
            c.train_per_step,
            100.0 * c.train_sign_agreement,
            if c.selected { "yes" } else { "" }
        ));
    }
    s
}

/// The command as typed, the program named by its file name.
pub(crate) fn command_line() -> String {
    std::env::args()
        .enumerate()
        .map(|(i, a)| {
            let a = if i == 0 {
                std::path::Path::new(&a)
                    .file_name()
                    .map_or(a.clone(), |f| f.to_string_lossy().into_owned())
            } else {
                a
            };
            if a.contains(' ') { format!("{a:?}") } else { a }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// Checks a fit's two episode sets: at least 2 episodes per scenario and type, and seeds each
/// disjoint from tuning and evaluation, representable in TOML, and different.
pub(crate) fn check_sets(
    episodes: u32,
    train_seed: u64,
    held_out_seed: u64,
) -> Result<(), UsageError> {
    if episodes < 2 {
        return Err(UsageError(format!(
            "--episodes {episodes}: must be at least 2 (per scenario and type)"
        )));
    }
    for (flag, seed) in [
        ("--train-seed", train_seed),
        ("--held-out-seed", held_out_seed),
    ] {
        if let Some((_, what)) = RESERVED_SEEDS.iter().find(|(s, _)| *s == seed) {
            return Err(UsageError(format!(
                "{flag} {seed}: that is {what}; the fit's seeds must be disjoint from tuning (0) and evaluation (2026)"
            )));
        }
        // The provenance is TOML, whose integers are signed 64-bit.
        if i64::try_from(seed).is_err() {
            return Err(UsageError(format!(
                "{flag} {seed}: must be at most {} (the library file's integers are signed 64-bit)",
                i64::MAX
            )));
        }
    }
    if train_seed == held_out_seed {
        return Err(UsageError(format!(
            "--held-out-seed {held_out_seed}: must differ from --train-seed"
        )));
    }
    Ok(())
}

pub fn run(args: FitModesArgs) -> anyhow::Result<()> {
    check_sets(args.episodes, args.train_seed, args.held_out_seed)?;
    if args.rounds == 0 || args.em_iterations == 0 {
        return Err(UsageError("--rounds and --em-iterations: must be at least 1".into()).into());
    }
    let start = match &args.start {
        Some(p) => ModeLibrary::from_path(p)?,
        None => ModeLibrary::expert(),
    };
    let mut train = Vec::new();
    let mut held_out = Vec::new();
    let mut names = Vec::new();
    for kind in ScenarioKind::PAPER {
        let sc = Scenario::builtin(kind);
        names.push(kind.name().to_string());
        err!(
            "recording {} x 3 types x 2 sets of {}",
            args.episodes,
            kind.name()
        );
        train.extend(record_exciting(&sc, args.train_seed, args.episodes));
        held_out.extend(record_exciting(&sc, args.held_out_seed, args.episodes));
    }
    let bar = ProgressBar::new_spinner();
    bar.set_style(
        ProgressStyle::with_template("{spinner} fitting: {msg} ({elapsed})").expect("a template"),
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let opts = FitOptions {
        rounds: args.rounds,
        em_iterations: args.em_iterations,
        ..FitOptions::default()
    };
    let (mut fitted, trace, candidates) =
        fit_both_signs(&start, &train, &opts, args.train_seed, args.episodes, |m| {
            bar.set_message(m.to_string())
        })
        .map_err(|e| UsageError(e.to_string()))?;
    bar.finish_and_clear();
    out!("{}", candidates_table(&candidates));
    let scores = score(&fitted, &held_out);
    let start_scores = score(&start, &held_out);
    out!("{}", table(&scores, &start_scores));
    let command = command_line();
    fitted.provenance = Some(Provenance {
        command,
        version: env!("CARGO_PKG_VERSION").into(),
        scenarios: names,
        train_seed: args.train_seed,
        held_out_seed: args.held_out_seed,
        episodes_per_type: args.episodes,
        train_steps: train.iter().map(|q| q.len().saturating_sub(1)).sum(),
        train_per_step: trace.train_per_step,
        held_out: scores,
        held_out_start: start_scores,
        candidates,
    });
    let text = fitted.to_toml(HEADER);
    // What is written must read back as the library that was fitted.
    let back = ModeLibrary::from_toml_str(&text, &args.out.display().to_string())?;
    anyhow::ensure!(
        back == fitted,
        "the written library does not read back equal"
    );
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        output::prepare_dir(dir)?;
    }
    output::write_atomic(&args.out, text.as_bytes())?;
    err!("wrote {}", args.out.display());
    Ok(())
}

const HEADER: &str = "\
The ego's mode library, identified from the simulated CEI drivers by `beliefsteer fit-modes`
(the [provenance] table at the end says how: command, seeds, episodes, fit quality).

Each mode (i, k) is a Gaussian human response model. The human's acceleration under the mode is

    a = speed_gain * (v_ref + v* - v) + pressure_gain * phi + e,   v* ~ N(mu_ik, Sigma_ik),  e ~ N(0, accel_sd^2)

with v the human's speed, v_ref its speed when the ego first saw it, N(mu_ik, Sigma_ik) the mode's
target velocity Gaussian (`target_speed = [mu, Sigma]`, m/s relative to v_ref and m^2/s^2) and
phi in [0, 1] the ego's pressure on the conflict, whose shape is [features]. The parameters
maximise the filters' own sequential likelihood of the observed speeds on episodes against a
persistently exciting ego; `ego_target` follows from who went first in each mode's episodes and
`weight` is each mode's share of its intent's episodes. The hand-written library this replaces
is experiments/modes_expert.toml.";
