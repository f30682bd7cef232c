//! `beliefsteer fit-policy`: identify the policy library (the belief's shadow drivers,
//! `beliefsteer::belief::policy`). Each type's setting is fitted by maximum likelihood on
//! episodes of that type in both paper scenarios against the persistently exciting ego on a
//! training seed (`beliefsteer::experiment::policy_fit`); the held-out one-step predictive
//! log-likelihood of the observed speeds under the fitted setting is printed beside the shipped
//! mode library's on the same held-out episodes, and the library is written with its provenance.

use super::fit_modes::{check_sets, command_line};
use crate::UsageError;
use crate::common::{err, out};
use beliefsteer::belief::ModeLibrary;
use beliefsteer::belief::fit::score;
use beliefsteer::belief::policy::{PolicyLibrary, PolicyProvenance, PolicyScenario, PolicyType};
use beliefsteer::experiment::identify::record_exciting;
use beliefsteer::experiment::policy_fit::{PolicyFitOptions, fit_type, score_settings};
use beliefsteer::human::HumanType;
use beliefsteer::output;
use beliefsteer::scenario::{Scenario, ScenarioKind};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

#[derive(Args)]
pub struct FitPolicyArgs {
    /// Episodes per scenario and type, in the training set and again in the held-out set.
    #[arg(long, default_value_t = PolicyFitOptions::default().trials)]
    episodes: u32,
    /// Experiment seed of the training episodes.
    #[arg(long, default_value_t = 11)]
    train_seed: u64,
    /// Experiment seed of the held-out episodes.
    #[arg(long, default_value_t = 12)]
    held_out_seed: u64,
    /// The filters' process noise (m/s^2).
    #[arg(long, default_value_t = PolicyFitOptions::default().accel_sd)]
    accel_sd: f64,
    /// The share of the filters' outliers (a mistimed replan of the shadow driver).
    #[arg(long, default_value_t = PolicyFitOptions::default().outlier.0)]
    outlier_share: f64,
    /// The acceleration sd of the filters' outliers (m/s^2).
    #[arg(long, default_value_t = PolicyFitOptions::default().outlier.1)]
    outlier_accel_sd: f64,
    /// Where the library is written (TOML, the form of experiments/policy.toml).
    #[arg(
        long,
        value_name = "FILE",
        default_value = "results/policy_fitted.toml"
    )]
    out: PathBuf,
}

const HEADER: &str = "\
The belief's policy library, identified from the simulated CEI drivers by `beliefsteer fit-policy`
(the [provenance] table at the end says how: command, seeds, episodes, fit quality).

Each [[scenario.type]] is a hypothesis of the policy belief (src/belief/policy.rs): a shadow CEI driver at
that setting (risk bounds, preferred speed minus the speed first seen), run from what the ego sees
and scored, through a filter over the human's position and speed (process noise accel_sd, with a
share outlier_share of outliers of sd outlier_accel_sd), against what the ego observes. The
settings maximise that likelihood on episodes of the type in that scenario against a persistently
exciting ego; the scenario files' own [human.<type>] settings are not read by the belief.";

pub fn run(args: FitPolicyArgs) -> anyhow::Result<()> {
    check_sets(args.episodes, args.train_seed, args.held_out_seed)?;
    if !(args.accel_sd > 0.0 && args.accel_sd <= 10.0) {
        return Err(UsageError(format!(
            "--accel-sd {}: must be in (0, 10] m/s^2",
            args.accel_sd
        ))
        .into());
    }
    let scenarios: Vec<Scenario> = ScenarioKind::PAPER
        .iter()
        .map(|&k| Scenario::builtin(k))
        .collect();
    if !(args.outlier_share >= 0.0 && args.outlier_share < 1.0) {
        return Err(UsageError(format!(
            "--outlier-share {}: must be in [0, 1) (0: a plain Kalman filter)",
            args.outlier_share
        ))
        .into());
    }
    if !(args.outlier_accel_sd > 0.0 && args.outlier_accel_sd <= 20.0) {
        return Err(UsageError(format!(
            "--outlier-accel-sd {}: must be in (0, 20] m/s^2",
            args.outlier_accel_sd
        ))
        .into());
    }
    let opts = PolicyFitOptions {
        trials: args.episodes,
        accel_sd: args.accel_sd,
        outlier: (args.outlier_share, args.outlier_accel_sd),
        ..PolicyFitOptions::default()
    };
    let bar = ProgressBar::new_spinner();
    bar.set_style(
        ProgressStyle::with_template("{spinner} fitting: {msg} ({elapsed})").expect("a template"),
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    // Each scenario on its own: the scenarios' drivers need not share settings.
    let library = ModeLibrary::builtin();
    let mut fitted_scenarios = Vec::new();
    let mut rows = Vec::new();
    let mut evaluations = Vec::new();
    let mut train_per_step = Vec::new();
    let mut policy_scores = Vec::new();
    let mut fitted = String::from(
        "fitted settings (training seed)\n\n| scenario | type | risk_lower | risk_upper | speed_offset | train nats/step | settings scored |\n|---|---|---:|---:|---:|---:|---:|\n",
    );
    let mut table = String::from(
        "held-out one-step predictive log-likelihood of the observed speed (nats per observation; higher is better)\n\n| scenario | type | episodes | steps | policy (fitted setting) | mode library (shipped) | policy - library |\n|---|---|---:|---:|---:|---:|---:|\n",
    );
    for (kind, sc) in ScenarioKind::PAPER.iter().zip(&scenarios) {
        let one = std::slice::from_ref(sc);
        let progress = |m: &str| bar.set_message(format!("{}: {m}", kind.name()));
        let mut types = Vec::new();
        for ty in HumanType::ALL {
            let f = fit_type(one, args.train_seed, ty, &opts, &progress);
            fitted.push_str(&format!(
                "| {} | {} | {:.4} | {:.4} | {:+.4} | {:.4} | {} |\n",
                kind.name(),
                ty.name(),
                f.setting.risk_lower,
                f.setting.risk_upper,
                f.setting.speed_offset,
                f.train_per_step,
                f.evaluations
            ));
            types.push(PolicyType {
                name: ty.name().into(),
                setting: f.setting,
            });
            evaluations.push(f.evaluations);
            train_per_step.push(f.train_per_step);
        }
        // Held out: the policy's speed score per type beside the mode library's.
        bar.set_message(format!("{}: held-out scores", kind.name()));
        let lib_scores = score(
            &library,
            &record_exciting(sc, args.held_out_seed, args.episodes),
        );
        for (ty, t) in HumanType::ALL.iter().zip(&types) {
            let s = score_settings(
                one,
                args.held_out_seed,
                args.episodes,
                *ty,
                &[t.setting],
                &opts,
            );
            let p = s.speed[0] / s.steps.max(1) as f64;
            let l = lib_scores
                .iter()
                .find(|x| x.scenario == kind.name() && x.human_type == ty.name())
                .map_or(f64::NAN, |x| x.per_step());
            table.push_str(&format!(
                "| {} | {} | {} | {} | {:.3} | {:.3} | {:+.3} |\n",
                kind.name(),
                ty.name(),
                args.episodes,
                s.steps,
                p,
                l,
                p - l
            ));
            rows.push(format!("{}/{}", kind.name(), ty.name()));
            policy_scores.push(p);
        }
        fitted_scenarios.push(PolicyScenario {
            name: kind.name().into(),
            types,
        });
    }
    bar.finish_and_clear();
    out!("{fitted}");
    out!("{table}");
    let lib = PolicyLibrary {
        accel_sd: args.accel_sd,
        outlier_share: args.outlier_share,
        outlier_accel_sd: args.outlier_accel_sd,
        speed_particles: opts.particles,
        scenarios: fitted_scenarios,
        provenance: Some(PolicyProvenance {
            command: command_line(),
            version: env!("CARGO_PKG_VERSION").into(),
            scenarios: ScenarioKind::PAPER
                .iter()
                .map(|k| k.name().to_string())
                .collect(),
            train_seed: args.train_seed,
            held_out_seed: args.held_out_seed,
            episodes_per_type: args.episodes,
            rows,
            evaluations,
            train_per_step,
            held_out_speed_per_step: policy_scores,
        }),
    };
    let text = lib.to_toml(HEADER);
    let back: PolicyLibrary =
        beliefsteer::config::parse_named(&text, &args.out.display().to_string())?;
    anyhow::ensure!(back == lib, "the written library does not read back equal");
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        output::prepare_dir(dir)?;
    }
    output::write_atomic(&args.out, text.as_bytes())?;
    err!("wrote {}", args.out.display());
    Ok(())
}
