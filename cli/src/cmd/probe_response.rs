//! `beliefsteer probe-response`: each type's measured response to each probe of a fixed set
//! beside the mode library's predicted response, the sign agreement, and the belief's confusion
//! matrices at 1 s and 3 s behind a passive and a probing ego; printed (Markdown), written as
//! CSV and plotted under `--out`.

use crate::UsageError;
use crate::common::{err, out};
use anyhow::Context as _;
use beliefsteer::belief::ModeLibrary;
use beliefsteer::belief::policy::PolicyLibrary;
use beliefsteer::experiment::probe_response::{
    HORIZONS, PROBES, ProbeResponseOptions, probe_response,
};
use beliefsteer::output;
use beliefsteer_figures::{Line, LinePlot, render_lines};
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct ProbeResponseArgs {
    /// Starts per scenario and type.
    #[arg(long, default_value_t = ProbeResponseOptions::default().episodes)]
    episodes: u32,
    /// Experiment seed (by default the fit's held-out seed, disjoint from tuning and evaluation).
    #[arg(long, default_value_t = ProbeResponseOptions::default().seed)]
    seed: u64,
    /// A mode library file (the shipped, identified one by default; `experiments/modes_expert.toml`
    /// is the hand-written one).
    #[arg(long, value_name = "FILE")]
    modes: Option<PathBuf>,
    /// A policy library file (the shipped, identified experiments/policy.toml by default), whose
    /// belief's confusion matrices are printed beside the mode library's.
    #[arg(long, value_name = "FILE")]
    policy: Option<PathBuf>,
    /// Output directory: probe_response.md, cells.csv, confusion.csv and one figure per scenario
    /// and probe.
    #[arg(long, value_name = "DIR", default_value = "results/probe-response")]
    out: PathBuf,
}

pub fn run(args: ProbeResponseArgs) -> anyhow::Result<()> {
    if args.episodes == 0 {
        return Err(UsageError("--episodes 0: must be at least 1".into()).into());
    }
    let lib = match &args.modes {
        Some(p) => ModeLibrary::from_path(p)?,
        None => ModeLibrary::builtin(),
    };
    let policy = match &args.policy {
        Some(p) => PolicyLibrary::from_path(p)?,
        None => PolicyLibrary::builtin(),
    };
    output::prepare_dir(&args.out)?;
    let opts = ProbeResponseOptions {
        episodes: args.episodes,
        seed: args.seed,
        ..ProbeResponseOptions::default()
    };
    err!(
        "probe-response: {} starts per scenario and type, seed {}, 4 scripted runs each, then the confusion matrices",
        args.episodes,
        args.seed
    );
    let r =
        probe_response(&lib, &policy, &opts).map_err(|e| UsageError(format!("--policy: {e}")))?;
    let mut md = r.cells_markdown();
    md.push('\n');
    for (scenario, ego, ms) in &r.confusion {
        for m in ms {
            let table = m.to_markdown();
            let rest = table.strip_prefix(scenario.as_str()).unwrap_or(&table);
            md.push_str(&format!("{scenario} · {ego} ego{rest}\n"));
        }
    }
    out!("{md}");
    output::write_atomic(&args.out.join("probe_response.md"), md.as_bytes())?;
    output::write_atomic(&args.out.join("cells.csv"), r.cells_csv().as_bytes())?;
    output::write_atomic(
        &args.out.join("confusion.csv"),
        r.confusion_csv().as_bytes(),
    )?;
    // One figure per scenario and probe: measured (with standard errors) and predicted dv of
    // each type against the time after the onset.
    let scenarios: Vec<String> = {
        let mut v: Vec<String> = r.cells.iter().map(|c| c.scenario.clone()).collect();
        v.dedup();
        v
    };
    for scenario in &scenarios {
        for probe in PROBES {
            let mut lines = Vec::new();
            for c in r
                .cells
                .iter()
                .filter(|c| &c.scenario == scenario && c.probe == probe.name())
            {
                let pts =
                    |v: &[f64; 3], se: Option<&[f64; 3]>| {
                        std::iter::once((0.0, 0.0, None))
                            .chain((0..3).map(|j| {
                                (HORIZONS[j], v[j], se.map(|e| (v[j] - e[j], v[j] + e[j])))
                            }))
                            .collect::<Vec<_>>()
                    };
                lines.push(Line {
                    name: format!("{} measured", c.human_type),
                    points: pts(&c.measured, Some(&c.measured_se)),
                });
                lines.push(Line {
                    name: format!("{} library", c.human_type),
                    points: pts(&c.predicted, None),
                });
            }
            let plot = LinePlot {
                title: format!(
                    "{scenario} · response to {}: v_human(probe) - v_human(hold)",
                    probe.name()
                ),
                x_key: "time after the probe's onset (s)".into(),
                y_label: "dv (m/s)".into(),
                lines,
                percent: false,
            };
            let stem = args.out.join(format!("{scenario}_{}", probe.name()));
            render_lines(&plot, &stem).with_context(|| format!("plotting {}", stem.display()))?;
        }
    }
    err!("wrote {}", args.out.display());
    Ok(())
}
