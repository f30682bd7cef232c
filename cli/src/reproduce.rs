//! `beliefsteer reproduce`: the paper's comparison (Tables I and II) from per-episode records.
//!
//! Every planner runs the same trials of the same experiment seed in each scenario (paired), in
//! the batched runner (B episodes in lockstep, one evaluator batch per step across them). Records
//! are committed as Parquet parts under `OUT/parts/SCENARIO-PLANNER/` (atomically, at most every
//! two seconds while episodes finish, and at the end), so an interrupted run loses at most the
//! last two seconds of finished episodes; started again with the same arguments it skips every
//! recorded trial. When every trial of a scenario and planner is recorded, its parts are
//! consolidated into `OUT/records/SCENARIO-PLANNER.parquet` (sorted by trial), and the tables
//! are built from those files only, so an interrupted-and-resumed run ends with exactly the
//! tables of an uninterrupted one (the parts, their commits and their consolidation are
//! [`crate::resume`]'s, shared with `sweep`). The figures follow, from those records (see
//! [`crate::figures`]).
//!
//! With `--traces`, each episode's per-step trace is kept too: trace parts under
//! `OUT/trace-parts/SCENARIO-PLANNER/` (each committed before the records of the same episodes,
//! so a recorded episode never lacks its trace), consolidated into
//! `OUT/traces/SCENARIO-PLANNER.parquet` (one row per state, sorted by trial and step). Traces
//! are recorded for the episodes an invocation runs: resuming with `--traces` a run that was
//! started without it keeps traces of the remaining episodes only (the command says how many
//! are missing).
//!
//! `OUT/reproduce.json` fingerprints what the recorded episodes ran with: each scenario's file
//! and each planner's parameters (its planner-file table, the mode library it reads and, for the
//! planners that evaluate, the evaluator backend). A run
//! into an `OUT` whose records came from another file or other parameters (a changed
//! `--planner-config`, or a newer build whose built-in files differ) is refused with a usage
//! error that names what differs, instead of mixing the two in one table; scenarios and planners
//! new to `OUT` are added. Records from before the fingerprints existed are resumed with a
//! warning.

use crate::resume::{self, Committer, Group};
use anyhow::Context as _;
use beliefsteer::backend::Backend;
use beliefsteer::episode::Trace;
use beliefsteer::experiment::runner::{EpisodeRecord, Job, RunOptions, run_jobs};
use beliefsteer::planner::{PlannerConfig, PlannerKind};
use beliefsteer::scenario::ScenarioKind;
use beliefsteer_analysis::records;
use beliefsteer_analysis::tables::ScenarioTable;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

pub use crate::common::EVALUATION_SEED;

/// What to run.
#[derive(Debug, Clone)]
pub struct Plan {
    pub out: PathBuf,
    pub scenarios: Vec<ScenarioKind>,
    pub planners: Vec<PlannerKind>,
    pub trials: u32,
    pub seed: u64,
    pub batch: usize,
    pub config: PlannerConfig,
    /// Keep each episode's per-step trace (`OUT/traces/`).
    pub traces: bool,
    /// Draw the figures (`OUT/figures/`).
    pub figures: bool,
}

fn group_name(s: ScenarioKind, p: PlannerKind) -> String {
    format!("{}-{}", s.name(), p.name())
}

/// FNV-1a of `text`, as 16 hex digits.
fn fingerprint(text: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x100_0000_01b3);
    }
    format!("{h:016x}")
}

/// What a planner's episodes depend on: its table of the planner configuration and, for the
/// planners with a belief, the mode library, fingerprinted from their `Debug` form (every f64
/// printed to round trip), and for the planners that evaluate, the evaluator backend (`cpu` and
/// `wgpu` agree within tolerances, not bit for bit).
fn planner_fingerprint(config: &PlannerConfig, p: PlannerKind, backend: &Backend) -> String {
    let lib = &config.library;
    let evaluator = if p.evaluates() { backend.name() } else { "" };
    fingerprint(
        &(match p {
            PlannerKind::Idm => String::from("idm"),
            PlannerKind::Ours
            | PlannerKind::OursNoprobe
            | PlannerKind::OursNocvar
            | PlannerKind::OursFlat => format!("{:?}{lib:?}", config.ours),
            PlannerKind::ApIh => format!("{:?}{lib:?}", config.ap_ih),
            PlannerKind::CcMpc => format!("{:?}{lib:?}", config.cc_mpc),
            PlannerKind::ApMp => format!("{:?}{lib:?}", config.ap_mp),
            PlannerKind::Cei => format!("{:?}", config.cei),
        } + evaluator),
    )
}

/// Checks `OUT/reproduce.json` against this plan (module docs) and writes it back with this
/// plan's scenarios and planners added.
fn check_manifest(plan: &Plan, backend: &Backend) -> anyhow::Result<()> {
    let path = plan.out.join("reproduce.json");
    let mut have: BTreeMap<String, BTreeMap<String, String>> = if path.is_file() {
        let text = std::fs::read_to_string(&path).with_context(|| path.display().to_string())?;
        serde_json::from_str(&text)
            .with_context(|| format!("{}: not a reproduce manifest", path.display()))?
    } else {
        if plan.out.join("records").is_dir() || plan.out.join("parts").is_dir() {
            eprintln!(
                "{}: records from before reproduce fingerprinted its configuration; resuming them \
                 unchecked",
                plan.out.display()
            );
        }
        BTreeMap::new()
    };
    let want = [
        (
            "scenarios",
            plan.scenarios
                .iter()
                .map(|s| (s.name().to_string(), fingerprint(s.builtin_text())))
                .collect::<Vec<_>>(),
        ),
        (
            "planners",
            plan.planners
                .iter()
                .map(|&p| {
                    let print = planner_fingerprint(&plan.config, p, backend);
                    (p.name().to_string(), print)
                })
                .collect(),
        ),
    ];
    for (section, entries) in &want {
        let known = have.entry(section.to_string()).or_default();
        for (name, print) in entries {
            match known.get(name) {
                Some(old) if old != print => {
                    let what = if *section == "scenarios" {
                        format!(
                            "the {name} scenario's episodes came from another scenario file (a build with other built-in files)"
                        )
                    } else {
                        format!(
                            "the {name} episodes ran with other planner parameters (its planner-file table or the mode library) or on another evaluator backend"
                        )
                    };
                    return Err(crate::UsageError(format!(
                        "{}: {what}: give this run its own --out",
                        plan.out.display()
                    ))
                    .into());
                }
                Some(_) => {}
                None => {
                    known.insert(name.clone(), print.clone());
                }
            }
        }
    }
    let text = serde_json::to_string_pretty(&have)? + "\n";
    beliefsteer::output::write_atomic(&path, text.as_bytes())?;
    Ok(())
}

/// The recorded trials of each group, read from its parts and consolidated file.
fn recorded(
    out: &Path,
    s: ScenarioKind,
    p: PlannerKind,
    seed: u64,
) -> anyhow::Result<BTreeSet<u32>> {
    let files = Group::records(out, &group_name(s, p)).files()?;
    resume::recorded(&files, |f| {
        let df = records::read_parquet(f)?;
        let trials = records::recorded_trials(&df).with_context(|| f.display().to_string())?;
        Ok(trials
            .into_iter()
            .filter(|&(sd, _)| sd == seed)
            .map(|(_, t)| t)
            .collect())
    })
}

/// Finished episodes not committed yet, by group: their records and (with `--traces`) traces.
struct Uncommitted<'a> {
    out: &'a Path,
    records: BTreeMap<String, Vec<EpisodeRecord>>,
    traces: BTreeMap<String, Vec<(Job, Trace)>>,
}

impl resume::Pending for Uncommitted<'_> {
    /// One part per group, named by its first trial; the trace parts first: a record committed
    /// without its trace would never get one.
    fn commit(&mut self, seq: &mut usize) -> anyhow::Result<()> {
        for (group, traces) in std::mem::take(&mut self.traces) {
            if let Some(first) = traces.iter().map(|(j, _)| j.trial).min() {
                let path = Group::traces(self.out, &group).part_path(Some(first), *seq)?;
                beliefsteer_analysis::traces::write_parquet(&path, &traces)?;
            }
        }
        for (group, recs) in std::mem::take(&mut self.records) {
            if let Some(first) = recs.iter().map(|r| r.trial).min() {
                let path = Group::records(self.out, &group).part_path(Some(first), *seq)?;
                records::write_parquet(&path, &recs)?;
                *seq += 1;
            }
        }
        Ok(())
    }
}

/// Runs what is not recorded yet, consolidates, and writes the tables. Returns the tables.
pub fn reproduce(plan: &Plan, backend: &Backend) -> anyhow::Result<Vec<ScenarioTable>> {
    std::fs::create_dir_all(&plan.out)
        .with_context(|| format!("cannot create {}", plan.out.display()))?;
    check_manifest(plan, backend)?;
    let mut jobs = Vec::new();
    let mut per_scenario: BTreeMap<ScenarioKind, (u64, u64)> = BTreeMap::new();
    for &s in &plan.scenarios {
        for &p in &plan.planners {
            let done = recorded(&plan.out, s, p, plan.seed)?;
            let e = per_scenario.entry(s).or_default();
            e.0 += u64::from(plan.trials);
            e.1 += (0..plan.trials).filter(|t| done.contains(t)).count() as u64;
            for trial in 0..plan.trials {
                if !done.contains(&trial) {
                    jobs.push(Job {
                        scenario: s,
                        planner: p,
                        seed: plan.seed,
                        trial,
                        point: 0,
                    });
                }
            }
        }
    }
    // Interleave the planners of a scenario so that the batches mix them and every bar moves.
    jobs.sort_by_key(|j| (j.scenario, j.trial, j.planner.name()));
    let bars = MultiProgress::new();
    let style = ProgressStyle::with_template(
        "{prefix:>12} [{bar:30}] {pos}/{len} episodes, {msg}, {elapsed} elapsed, ETA {eta}",
    )
    .expect("a valid template")
    .progress_chars("=> ");
    let mut bar_of: BTreeMap<ScenarioKind, (ProgressBar, u64, u64)> = BTreeMap::new();
    for (kind, (total, done)) in &per_scenario {
        let pb = bars.add(ProgressBar::new(*total));
        pb.set_style(style.clone());
        pb.set_prefix(kind.name());
        pb.set_position(*done);
        pb.set_message("success -");
        bar_of.insert(*kind, (pb, 0, 0));
    }
    let parts = Mutex::new(Committer::new(Uncommitted {
        out: &plan.out,
        records: BTreeMap::new(),
        traces: BTreeMap::new(),
    }));
    let bar_of = Mutex::new(bar_of);
    run_jobs(
        &jobs,
        backend,
        &RunOptions {
            batch: plan.batch,
            configs: vec![plan.config.clone()],
            scenarios: Vec::new(),
            traces: plan.traces,
        },
        |i, record, trace| {
            let job = &jobs[i];
            {
                let mut bars = bar_of.lock().unwrap_or_else(|e| e.into_inner());
                if let Some((pb, n, ok)) = bars.get_mut(&job.scenario) {
                    *n += 1;
                    *ok += u64::from(record.success);
                    pb.inc(1);
                    pb.set_message(format!("success {:.1}%", 100.0 * *ok as f64 / *n as f64));
                }
            }
            let mut p = parts.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(trace) = trace {
                p.pending
                    .traces
                    .entry(group_name(job.scenario, job.planner))
                    .or_default()
                    .push((*job, trace));
            }
            p.pending
                .records
                .entry(group_name(job.scenario, job.planner))
                .or_default()
                .push(record);
            p.tick();
        },
    );
    parts
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .finish()?;
    for (_, (pb, ..)) in bar_of.into_inner().unwrap_or_else(|e| e.into_inner()) {
        pb.finish();
    }
    // Consolidate each complete group.
    let records_dir = plan.out.join("records");
    std::fs::create_dir_all(&records_dir)?;
    // Keyed by the scenario kind: Table I (merge) comes before Table II (intersection).
    let mut frames: BTreeMap<ScenarioKind, Vec<PathBuf>> = BTreeMap::new();
    let mut by_scenario: BTreeMap<ScenarioKind, Vec<EpisodeRecord>> = BTreeMap::new();
    for &s in &plan.scenarios {
        for &p in &plan.planners {
            let name = group_name(s, p);
            let group = Group::records(&plan.out, &name);
            let recs = resume::collect(
                &group.files()?,
                |f| {
                    let all = records::from_frame(&records::read_parquet(f)?)
                        .with_context(|| f.display().to_string())?;
                    Ok(all.into_iter().filter(|r| r.seed == plan.seed).collect())
                },
                |r| r.trial,
            )?;
            let want: Vec<EpisodeRecord> = (0..plan.trials)
                .filter_map(|t| recs.get(&t).cloned())
                .collect();
            anyhow::ensure!(
                want.len() == plan.trials as usize,
                "{name}: {} of {} trials recorded after the run",
                want.len(),
                plan.trials
            );
            // Keep records of trials beyond this run's count (an earlier, larger run).
            let extra: Vec<EpisodeRecord> =
                recs.range(plan.trials..).map(|(_, r)| r.clone()).collect();
            let mut all = want;
            all.extend(extra);
            records::write_parquet(&group.whole, &all)?;
            group.remove_parts()?;
            let traced = consolidate_traces(&plan.out, &name)?;
            if plan.traces && traced < plan.trials as usize {
                eprintln!(
                    "{name}: traces of {traced} of {} trials (the others ran without --traces)",
                    plan.trials
                );
            }
            frames.entry(s).or_default().push(group.whole);
            by_scenario
                .entry(s)
                .or_default()
                .extend(all.into_iter().filter(|r| r.trial < plan.trials));
        }
    }
    resume::remove_if_empty(&plan.out.join("parts"));
    // Tables, from the consolidated records of this run's trials.
    let tables_dir = plan.out.join("tables");
    std::fs::create_dir_all(&tables_dir)?;
    let mut tables = Vec::new();
    for (scenario, files) in frames {
        let mut df: Option<beliefsteer_analysis::polars::prelude::DataFrame> = None;
        for f in files {
            // Whether the final belief names the true type, before the belief columns go.
            let part =
                records::without_beliefs(records::with_belief_verdict(records::read_parquet(&f)?)?);
            df = Some(match df {
                None => part,
                Some(mut a) => {
                    a.vstack_mut(&part)?;
                    a
                }
            });
        }
        let df = df.expect("at least one planner");
        let df = records::keep_trials(df, plan.seed, plan.trials)?;
        let table = ScenarioTable::new(scenario.name(), &df)?;
        // The paper's tables in registry order: table1_merge, table2_intersection.
        let number = ScenarioKind::ALL
            .iter()
            .position(|k| *k == scenario)
            .map_or(0, |i| i + 1);
        let stem = format!("table{number}_{}", scenario.name());
        let w = |name: String, text: String| -> anyhow::Result<()> {
            beliefsteer::output::write_atomic(&tables_dir.join(name), text.as_bytes())?;
            Ok(())
        };
        w(format!("{stem}.md"), table.markdown())?;
        w(format!("{stem}_pvalues.md"), table.p_values_markdown())?;
        w(format!("{stem}.csv"), table.csv())?;
        w(format!("{stem}.tex"), table.latex())?;
        let by_type = beliefsteer_analysis::tables::TypeTable::new(scenario.name(), &df)?;
        w(format!("{stem}_by_type.md"), by_type.markdown())?;
        w(format!("{stem}_by_type.csv"), by_type.csv())?;
        tables.push(table);
    }
    if plan.figures {
        crate::figures::figures(&crate::figures::FigureInputs {
            out: &plan.out,
            seed: plan.seed,
            config: &plan.config,
            backend,
            records: &by_scenario,
        })?;
    }
    Ok(tables)
}

/// Merges a group's trace parts into `OUT/traces/GROUP.parquet`; returns the number of this
/// group's episodes with a trace (0 when it has none).
fn consolidate_traces(out: &Path, name: &str) -> anyhow::Result<usize> {
    let group = Group::traces(out, name);
    let has_parts = group.has_parts();
    let Some(mut df) = beliefsteer_analysis::traces::merge_files(&group.files()?)? else {
        return Ok(0);
    };
    if has_parts {
        std::fs::create_dir_all(out.join("traces"))?;
        beliefsteer_analysis::traces::write_frame(&group.whole, &mut df)?;
        group.remove_parts()?;
        resume::remove_if_empty(&out.join("trace-parts"));
    }
    let episodes: BTreeSet<(u64, u32)> = records::recorded_trials(&df)?.into_iter().collect();
    Ok(episodes.len())
}
