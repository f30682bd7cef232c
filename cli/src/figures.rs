//! The reproduction's figures, drawn from the recorded episodes.
//!
//! Which episodes are drawn is decided from the records alone, by a rule fixed in advance (never
//! by looking at the figures):
//!
//! - **Fig. 1** (`fig1_merge`): `ours` in the merge, the lowest trial where it succeeded against
//!   a cooperative human (the paper's Fig. 1 shows the belief settling on "cooperative"), else
//!   the lowest trial it succeeded in, else trial 0.
//! - **Fig. 3** (`fig3_merge_comparison`): the baselines and `ours` (those in the run) on that
//!   same merge trial.
//! - **Fig. 2** (`fig2_intersection_snapshot`): `ours` at the intersection, by the same rule, at
//!   the step of closest approach to the interacting vehicle (the last step when the gap is never
//!   defined).
//! - **Histograms** (`hist_time_to_merge`, `hist_time_to_cross`): time to complete the maneuver
//!   of every successful episode, per planner, from the records.
//!
//! The episodes behind Figs. 1 to 3 are run again with a trace recorder (an episode is a pure
//! function of the experiment seed and trial index); each re-run's record is checked against the
//! recorded one, and its trace is written beside the figure (`traces/*.trace.csv`) so that every
//! curve can be traced to numbers on disk. `figures/index.md` names each figure's episode.

use anyhow::Context as _;
use beliefsteer::backend::Backend;
use beliefsteer::episode::{Trace, TraceRecorder};
use beliefsteer::experiment::runner::{EpisodeRecord, Job, run_job};
use beliefsteer::planner::{PlannerConfig, PlannerKind};
use beliefsteer::scenario::{Scenario, ScenarioKind};
use beliefsteer_analysis::tables::PLANNER_ORDER;
use beliefsteer_figures::{render_comparison, render_fig1, render_histograms, render_snapshot};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The planners of Fig. 3, in the paper's order.
const COMPARED: [PlannerKind; 4] = [
    PlannerKind::ApIh,
    PlannerKind::CcMpc,
    PlannerKind::ApMp,
    PlannerKind::Ours,
];

/// The trial a figure shows for `planner`: the lowest successful trial against a cooperative
/// human, else the lowest successful trial, else the lowest trial recorded.
pub fn pick_trial(records: &[EpisodeRecord], planner: &str) -> Option<u32> {
    let mine: Vec<&EpisodeRecord> = records.iter().filter(|r| r.planner == planner).collect();
    let lowest =
        |f: &dyn Fn(&EpisodeRecord) -> bool| mine.iter().filter(|r| f(r)).map(|r| r.trial).min();
    lowest(&|r| r.success && r.human_type == "cooperative")
        .or_else(|| lowest(&|r| r.success))
        .or_else(|| lowest(&|_| true))
}

/// Everything the figures need from a finished reproduction.
pub struct FigureInputs<'a> {
    pub out: &'a Path,
    pub seed: u64,
    pub config: &'a PlannerConfig,
    pub backend: &'a Backend,
    /// The records of this run's trials, per scenario.
    pub records: &'a BTreeMap<ScenarioKind, Vec<EpisodeRecord>>,
}

/// One figure made (or why not).
struct Made {
    stem: String,
    what: String,
}

/// Re-runs one recorded episode with a trace recorder; warns when its record differs from the
/// recorded one (which would mean an episode is not a pure function of its seed and trial).
fn rerun(
    inputs: &FigureInputs<'_>,
    scenario: &Scenario,
    planner: PlannerKind,
    trial: u32,
    recorded: Option<&EpisodeRecord>,
    traces_dir: &Path,
) -> anyhow::Result<Trace> {
    let job = Job {
        scenario: scenario
            .kind()
            .expect("the figures re-run the shipped scenarios"),
        planner,
        seed: inputs.seed,
        trial,
        point: 0,
    };
    let mut rec = TraceRecorder::default();
    let record = run_job(
        &job,
        scenario,
        inputs.config,
        inputs.backend,
        &mut [&mut rec],
    );
    if let Some(r) = recorded {
        // On either CPU evaluator an episode repeats bit for bit; wgpu's may drift.
        if r.outcome_key() != record.outcome_key()
            && (r.backend == "cpu" || r.backend == "reference")
        {
            eprintln!(
                "warning: {} {} trial {trial} re-ran differently from its record \
                 (recorded {}, re-run {})",
                scenario.name(),
                planner.name(),
                r.outcome,
                record.outcome
            );
        }
    }
    let path = traces_dir.join(format!(
        "{}-{}-s{}-t{trial}.trace.csv",
        scenario.name(),
        planner.name(),
        inputs.seed
    ));
    beliefsteer::output::write_atomic(&path, rec.trace.to_csv().as_bytes())?;
    Ok(rec.trace)
}

fn find<'a>(records: &'a [EpisodeRecord], planner: &str, trial: u32) -> Option<&'a EpisodeRecord> {
    records
        .iter()
        .find(|r| r.planner == planner && r.trial == trial)
}

/// Draws every figure the run's scenarios and planners allow into `OUT/figures/`; returns the
/// stems written.
pub fn figures(inputs: &FigureInputs<'_>) -> anyhow::Result<Vec<PathBuf>> {
    let dir = inputs.out.join("figures");
    let traces_dir = dir.join("traces");
    std::fs::create_dir_all(&traces_dir).with_context(|| traces_dir.display().to_string())?;
    let mut made: Vec<Made> = Vec::new();
    let mut skipped: Vec<String> = Vec::new();

    if let Some(records) = inputs.records.get(&ScenarioKind::MERGE) {
        let merge = Scenario::builtin(ScenarioKind::MERGE);
        let anchor = pick_trial(records, "ours");
        match anchor {
            Some(trial) => {
                let eprint = |s: &str| eprintln!("figures: {s}");
                eprint(&format!("Fig. 1 and Fig. 3 from merge trial {trial}"));
                let mut compared: Vec<(String, Trace)> = Vec::new();
                for p in COMPARED {
                    if let Some(r) = find(records, p.name(), trial) {
                        let trace = rerun(inputs, &merge, p, trial, Some(r), &traces_dir)?;
                        compared.push((p.name().to_string(), trace));
                    }
                }
                if let Some((_, ours)) = compared.iter().find(|(n, _)| n == "ours") {
                    let stem = dir.join("fig1_merge");
                    render_fig1(ours, &merge, &stem)?;
                    made.push(Made {
                        stem: "fig1_merge".into(),
                        what: format!(
                            "Fig. 1: ours in the merge, seed {} trial {trial} (true type {})",
                            inputs.seed,
                            find(records, "ours", trial).map_or("?", |r| r.human_type.as_str())
                        ),
                    });
                }
                let stem = dir.join("fig3_merge_comparison");
                render_comparison(&compared, &merge, &stem)?;
                let names: Vec<&str> = compared.iter().map(|(n, _)| n.as_str()).collect();
                made.push(Made {
                    stem: "fig3_merge_comparison".into(),
                    what: format!(
                        "Fig. 3: {} on the merge, seed {} trial {trial}",
                        names.join(", "),
                        inputs.seed
                    ),
                });
            }
            None => skipped.push("Fig. 1 and Fig. 3: `ours` did not run in the merge".into()),
        }
    } else {
        skipped.push("Fig. 1 and Fig. 3: the merge did not run".into());
    }

    if let Some(records) = inputs.records.get(&ScenarioKind::INTERSECTION) {
        let x = Scenario::builtin(ScenarioKind::INTERSECTION);
        match pick_trial(records, "ours") {
            Some(trial) => {
                eprintln!("figures: Fig. 2 from intersection trial {trial}");
                let r = find(records, "ours", trial);
                let trace = rerun(inputs, &x, PlannerKind::Ours, trial, r, &traces_dir)?;
                let step = closest_approach(&trace);
                render_snapshot(&trace, &x, step, &dir.join("fig2_intersection_snapshot"))?;
                made.push(Made {
                    stem: "fig2_intersection_snapshot".into(),
                    what: format!(
                        "Fig. 2: ours at the intersection, seed {} trial {trial} (true type {}), \
                         step {step} (t = {:.1} s, closest approach)",
                        inputs.seed,
                        r.map_or("?", |r| r.human_type.as_str()),
                        trace.rows[step].t
                    ),
                });
            }
            None => skipped.push("Fig. 2: `ours` did not run at the intersection".into()),
        }
    } else {
        skipped.push("Fig. 2: the intersection did not run".into());
    }

    for (kind, records) in inputs.records {
        let maneuver = Scenario::builtin(*kind).model.maneuver();
        let stem = format!("hist_time_to_{}", maneuver.verb);
        let label = format!("{} (s)", maneuver.time_label());
        let groups = histogram_groups(records);
        if groups.is_empty() {
            continue;
        }
        render_histograms(
            &groups,
            &label,
            &format!(
                "{}: {label} of the successful episodes, seed {}",
                kind.name(),
                inputs.seed
            ),
            &dir.join(&stem),
        )?;
        made.push(Made {
            stem,
            what: format!(
                "{label} per planner, every successful {} episode",
                kind.name()
            ),
        });
    }

    let mut index = String::from(
        "# Figures\n\nEach figure is written as PNG and SVG. The episodes drawn were chosen \
         from the records by a fixed rule (the lowest successful trial of `ours` against a \
         cooperative human); their traces are in `traces/`.\n\n",
    );
    for m in &made {
        let _ = writeln!(index, "- `{}`: {}", m.stem, m.what);
    }
    for s in &skipped {
        let _ = writeln!(index, "- not drawn: {s}");
    }
    beliefsteer::output::write_atomic(&dir.join("index.md"), index.as_bytes())?;
    Ok(made.iter().map(|m| dir.join(&m.stem)).collect())
}

/// The row with the smallest defined gap (the last row when the gap is never defined).
pub fn closest_approach(trace: &Trace) -> usize {
    trace
        .rows
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.gap.filter(|g| g.is_finite()).map(|g| (i, g)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(trace.rows.len().saturating_sub(1), |(i, _)| i)
}

/// Time to complete of the successful episodes, per planner, in the tables' column order.
fn histogram_groups(records: &[EpisodeRecord]) -> Vec<(String, Vec<f64>)> {
    let mut by: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for r in records {
        let v = by.entry(r.planner.as_str()).or_default();
        if let (true, Some(t)) = (r.success, r.time_to_complete) {
            v.push(t);
        }
    }
    let rank = |p: &str| {
        PLANNER_ORDER
            .iter()
            .position(|q| *q == p)
            .unwrap_or(PLANNER_ORDER.len())
    };
    let mut groups: Vec<(String, Vec<f64>)> =
        by.into_iter().map(|(p, v)| (p.to_string(), v)).collect();
    groups.sort_by_key(|(p, _)| (rank(p), p.clone()));
    groups
}
