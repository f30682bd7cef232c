//! `beliefsteer sweep` and `beliefsteer report`: parameter sweeps and their per-point tables and
//! plots.
//!
//! **Work and shards.** A sweep's work is every (point, scenario, planner, trial), in a canonical
//! order (point, scenario, planner, trial); `--shard i/n` takes the items whose position is
//! `i` modulo `n` (0-based `i`), so `n` machines or array tasks share a sweep with nothing in
//! common but the output directory, and together do each item exactly once. Within a shard the
//! episodes of all points advance together (one evaluator batch per step across them on wgpu;
//! every core busy on the CPU).
//!
//! **Files.** `OUT/sweep.json` names the sweep (its points, scenarios, planners and seed; the
//! first invocation writes it, later ones refuse a different sweep in the same directory). A
//! shard commits its finished episodes as Parquet parts under `OUT/parts/shard-I-of-N/` (atomic,
//! at most every two seconds) and, when its work is done, consolidates them into
//! `OUT/records/shard-I-of-N.parquet`. Killed and started again with the same arguments, a
//! shard skips every episode recorded anywhere under `OUT` (so nothing finished is redone, and
//! a one-process run after a sharded one reuses the shards' work). Records are a pure function
//! of the episode, so a resumed or sharded sweep ends with exactly the records of an
//! uninterrupted one-process run. The parts, their commits and their consolidation are
//! [`crate::resume`]'s, shared with `reproduce`.
//!
//! **Report.** `beliefsteer report DIR` scans every record file under `DIR` (consolidated
//! shards and the parts of unfinished ones, read with polars) and prints the per-point table.

use crate::resume::{self, Committer, Group};
use anyhow::Context as _;
use beliefsteer::backend::Backend;
use beliefsteer::experiment::runner::{EpisodeRecord, Job, run_jobs};
use beliefsteer::experiment::sweep::Sweep;
use beliefsteer_analysis::sweeps::{self, PairedPoint, PointRow};
use beliefsteer_figures::{Heatmap, Line, LinePlot, LinePoint, render_heatmap, render_lines};
use indicatif::{ProgressBar, ProgressStyle};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

/// `--shard i/n`: this invocation's share of the work.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl Shard {
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    pub fn name(&self) -> String {
        format!("shard-{}-of-{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let bad =
            || format!("`{s}`: expected i/n with 0 <= i < n <= 100000 (for example 0/4), 0-based");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: u32 = i.trim().parse().map_err(|_| bad())?;
        let count: u32 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count || count > 100_000 {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

/// Identity of one episode of a sweep.
type Key = (u32, String, String, u64, u32);

/// The manifest: what makes two invocations the same sweep.
fn manifest(sweep: &Sweep) -> serde_json::Value {
    serde_json::json!({
        "name": sweep.name,
        "scenarios": sweep.scenarios.iter().map(|s| s.name()).collect::<Vec<_>>(),
        "planners": sweep.planners.iter().map(|p| p.name()).collect::<Vec<_>>(),
        "seed": sweep.seed,
        "keys": sweep.keys,
        "points": sweep.points.iter().map(|p| serde_json::json!({
            "name": p.name(),
            "values": p.values.iter().map(|(k, v)| (k.clone(), v.to_string())).collect::<BTreeMap<_, _>>(),
        })).collect::<Vec<_>>(),
    })
}

/// Writes `OUT/sweep.json`, or checks that the one there is this sweep's.
fn check_manifest(out: &Path, sweep: &Sweep) -> anyhow::Result<()> {
    let path = out.join("sweep.json");
    let want = manifest(sweep);
    if path.is_file() {
        let text = std::fs::read_to_string(&path).with_context(|| path.display().to_string())?;
        let have: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a sweep manifest", path.display()))?;
        if have != want {
            return Err(crate::UsageError(format!(
                "{} holds another sweep (`{}`, {} points): give this one its own --out",
                out.display(),
                have["name"].as_str().unwrap_or("?"),
                have["points"].as_array().map_or(0, |p| p.len())
            ))
            .into());
        }
        return Ok(());
    }
    let text = serde_json::to_string_pretty(&want)? + "\n";
    beliefsteer::output::write_atomic(&path, text.as_bytes())?;
    Ok(())
}

/// The identity of a recorded episode.
fn key_of(point: u32, r: &EpisodeRecord) -> Key {
    (
        point,
        r.scenario.clone(),
        r.planner.clone(),
        r.seed,
        r.trial,
    )
}

/// Every episode recorded anywhere under `out` (any shard, consolidated or in parts).
fn recorded(out: &Path) -> anyhow::Result<BTreeSet<Key>> {
    resume::recorded(&sweeps::record_files(out)?, |f| {
        Ok(sweeps::read_records(f)?
            .iter()
            .map(|(p, r)| key_of(*p, r))
            .collect())
    })
}

/// A shard's finished episodes not committed yet, with their points.
struct Uncommitted<'a> {
    sweep: &'a Sweep,
    group: Group,
    records: Vec<(u32, EpisodeRecord)>,
}

impl resume::Pending for Uncommitted<'_> {
    /// One part, numbered by `seq` alone.
    fn commit(&mut self, seq: &mut usize) -> anyhow::Result<()> {
        if self.records.is_empty() {
            return Ok(());
        }
        let path = self.group.part_path(None, *seq)?;
        sweeps::write_parquet(&path, self.sweep, &self.records)?;
        self.records.clear();
        *seq += 1;
        Ok(())
    }
}

/// What a sweep invocation did.
pub struct SweepRun {
    pub episodes_run: usize,
    pub episodes_in_shard: usize,
    pub seconds: f64,
}

/// Runs this shard's unrecorded work of `sweep` into `out`.
pub fn sweep(
    sweep: &Sweep,
    out: &Path,
    shard: Shard,
    backend: &Backend,
    batch: usize,
) -> anyhow::Result<SweepRun> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    check_manifest(out, sweep)?;
    let done = recorded(out)?;
    let mine: Vec<Job> = sweep
        .jobs(sweep.trials)
        .into_iter()
        .enumerate()
        .filter(|(k, _)| *k as u64 % u64::from(shard.count) == u64::from(shard.index))
        .map(|(_, j)| j)
        .collect();
    let in_shard = mine.len();
    let key = |j: &Job| -> Key {
        (
            j.point,
            j.scenario.name().to_string(),
            j.planner.name().to_string(),
            j.seed,
            j.trial,
        )
    };
    let mut jobs: Vec<Job> = mine
        .iter()
        .filter(|j| !done.contains(&key(j)))
        .copied()
        .collect();
    Sweep::trial_major(&mut jobs);
    // Points of this shard and how many of their episodes are still to run.
    let mut left: BTreeMap<u32, usize> = BTreeMap::new();
    for j in &mine {
        left.entry(j.point).or_insert(0);
    }
    for j in &jobs {
        *left.entry(j.point).or_insert(0) += 1;
    }
    let points_total = left.len();
    let points_done0 = left.values().filter(|&&n| n == 0).count();
    let bar = ProgressBar::new(in_shard as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} episodes, {msg}, {elapsed} elapsed, ETA {eta}",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );
    bar.set_prefix(format!("{} {}", sweep.name, shard.name()));
    bar.set_position((in_shard - jobs.len()) as u64);
    bar.set_message(format!("points {points_done0}/{points_total}"));
    let started = Instant::now();
    struct State<'a> {
        parts: Committer<Uncommitted<'a>>,
        left: BTreeMap<u32, usize>,
        ran: usize,
    }
    let state = Mutex::new(State {
        parts: Committer::new(Uncommitted {
            sweep,
            group: Group::records(out, &shard.name()),
            records: Vec::new(),
        }),
        left,
        ran: 0,
    });
    run_jobs(&jobs, backend, &sweep.run_options(batch), |i, record, _| {
        let job = jobs[i];
        let mut s = state.lock().unwrap_or_else(|e| e.into_inner());
        s.parts.pending.records.push((job.point, record));
        s.ran += 1;
        if let Some(n) = s.left.get_mut(&job.point) {
            *n -= 1;
        }
        let points_done = s.left.values().filter(|&&n| n == 0).count();
        let rate = s.ran as f64 / started.elapsed().as_secs_f64().max(1e-9);
        bar.inc(1);
        bar.set_message(format!(
            "points {points_done}/{points_total}, {rate:.1} episodes/s"
        ));
        s.parts.tick();
    });
    let s = state.into_inner().unwrap_or_else(|e| e.into_inner());
    s.parts.finish()?;
    bar.finish();
    consolidate(out, sweep, shard)?;
    Ok(SweepRun {
        episodes_run: s.ran,
        episodes_in_shard: in_shard,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// Merges a shard's parts (and its earlier consolidated file) into
/// `OUT/records/shard-I-of-N.parquet`, sorted, each episode once.
fn consolidate(out: &Path, sweep: &Sweep, shard: Shard) -> anyhow::Result<()> {
    let group = Group::records(out, &shard.name());
    let all = resume::collect(
        &group.files()?,
        |f| Ok(sweeps::read_records(f)?),
        |(p, r)| key_of(*p, r),
    )?;
    if !all.is_empty() {
        std::fs::create_dir_all(out.join("records"))?;
        let recs: Vec<(u32, EpisodeRecord)> = all.into_values().collect();
        sweeps::write_parquet(&group.whole, sweep, &recs)?;
    }
    group.remove_parts()?;
    resume::remove_if_empty(&out.join("parts"));
    Ok(())
}

/// The keys of a sweep directory's manifest.
fn manifest_keys(dir: &Path) -> anyhow::Result<(String, Vec<String>)> {
    let path = dir.join("sweep.json");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        crate::UsageError(format!(
            "{}: cannot read ({e}): not a sweep directory (`beliefsteer sweep FILE --out DIR` makes one)",
            path.display()
        ))
    })?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a sweep manifest", path.display()))?;
    let keys = v["keys"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|k| k.as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default();
    Ok((v["name"].as_str().unwrap_or("sweep").to_string(), keys))
}

fn mean_std(s: &beliefsteer_analysis::Summary) -> String {
    if s.n == 0 || !s.mean.is_finite() {
        "-".into()
    } else if s.std.is_finite() {
        format!("{:.2} ± {:.2}", s.mean, s.std)
    } else {
        format!("{:.2}", s.mean)
    }
}

/// The per-point table as Markdown and CSV.
pub fn table(rows: &[PointRow], keys: &[String]) -> (String, String) {
    let metrics = beliefsteer_analysis::tables::METRICS;
    let mut md = String::from("| scenario | planner | point |");
    let mut csv = String::from("scenario,planner,point");
    for k in keys {
        let _ = write!(md, " {k} |");
        let _ = write!(csv, ",{k}");
    }
    md.push_str(" n | success (95% CI) |");
    csv.push_str(",n,successes,success_rate,success_lo,success_hi");
    for (c, label, _, unit) in metrics {
        let _ = write!(md, " {label} ({unit}) |");
        let _ = write!(csv, ",{c}_mean,{c}_std,{c}_n");
    }
    md.push('\n');
    csv.push('\n');
    md.push_str(&"|---".repeat(3 + keys.len()));
    md.push_str("|---:|---:|");
    md.push_str(&"---:|".repeat(metrics.len()));
    md.push('\n');
    for r in rows {
        let _ = write!(md, "| {} | {} | {} |", r.scenario, r.planner, r.point_name);
        let _ = write!(csv, "{},{},{}", r.scenario, r.planner, r.point_name);
        for v in &r.values {
            let _ = write!(md, " {v} |");
            let _ = write!(csv, ",{v}");
        }
        let _ = write!(
            md,
            " {} | {:.1}% [{:.1}, {:.1}] |",
            r.n,
            100.0 * r.success_rate(),
            100.0 * r.success_ci.0,
            100.0 * r.success_ci.1
        );
        let _ = write!(
            csv,
            ",{},{},{},{},{}",
            r.n,
            r.successes,
            r.success_rate(),
            r.success_ci.0,
            r.success_ci.1
        );
        for m in &r.metrics {
            let _ = write!(md, " {} |", mean_std(m));
            let _ = write!(csv, ",{},{},{}", m.mean, m.std, m.n);
        }
        md.push('\n');
        csv.push('\n');
    }
    (md, csv)
}

/// The paired comparison of every point with the sweep's first point (Markdown, CSV): success by
/// McNemar's exact test, the time to complete and the minimum gap by the paired t-test and the
/// Wilcoxon signed-rank test on the per-trial differences (this point less the first).
pub fn paired_table(rows: &[PairedPoint]) -> (String, String) {
    use beliefsteer_analysis::tables::format_p_value as p;
    use beliefsteer_analysis::{Summary, mcnemar_exact, paired_t_test, wilcoxon_signed_rank};
    let mut md = String::from(
        "| scenario | planner | point | pairs | succeeded only here / only at the first point | McNemar p | time diff (s) | paired t p | Wilcoxon p | gap diff (m) | paired t p | Wilcoxon p |\n|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    let mut csv = String::from(
        "scenario,planner,point,pairs,only_this,only_first,p_mcnemar,time_diff_mean,time_diff_n,p_time_paired_t,p_time_wilcoxon,gap_diff_mean,gap_diff_n,p_gap_paired_t,p_gap_wilcoxon\n",
    );
    for r in rows {
        let q = &r.pairing;
        let mc = mcnemar_exact(q.only_this, q.only_other);
        let _ = write!(
            md,
            "| {} | {} | {} | {} | {} / {} | {} |",
            r.scenario,
            r.planner,
            r.point_name,
            q.pairs,
            q.only_this,
            q.only_other,
            p(&mc)
        );
        let _ = write!(
            csv,
            "{},{},{},{},{},{},{}",
            r.scenario, r.planner, r.point_name, q.pairs, q.only_this, q.only_other, mc.p_value
        );
        for k in [0, 1] {
            let d = &q.diffs[k];
            let s = Summary::of(d.iter().copied());
            let (t, w) = (paired_t_test(d), wilcoxon_signed_rank(d));
            let mean = if s.mean.is_finite() {
                format!("{:+.3}", s.mean)
            } else {
                "-".into()
            };
            let _ = write!(md, " {mean} | {} | {} |", p(&t), p(&w));
            let _ = write!(csv, ",{},{},{},{}", s.mean, s.n, t.p_value, w.p_value);
        }
        md.push('\n');
        csv.push('\n');
    }
    (md, csv)
}

/// The plots of `beliefsteer report`: for each scenario and planner, heatmaps over the first two
/// keys that vary (one set per combination of the others' values) with, beside each, the
/// dose-response lines (the metric against the second key, one line per value of the first,
/// where the second key's values are numbers) or, with one varying key, lines against it; and,
/// with several planners, each metric by point with a line per planner. Returns the stems
/// written.
pub fn plots(rows: &[PointRow], keys: &[String], dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    // Keys that take more than one value.
    let varying: Vec<usize> = (0..keys.len())
        .filter(|&k| {
            let vals: BTreeSet<&str> = rows.iter().map(|r| r.values[k].as_str()).collect();
            vals.len() > 1
        })
        .collect();
    let metrics: [(&str, &str, bool, bool); 3] = [
        ("success", "success rate", true, true),
        ("time", "time to complete (s)", false, false),
        ("gap", "minimum gap (m)", false, true),
    ];
    let value = |r: &PointRow, m: &str| -> Option<f64> {
        match m {
            "success" => Some(r.success_rate()),
            "time" => Some(r.metrics[0].mean).filter(|v| v.is_finite()),
            _ => Some(r.metrics[1].mean).filter(|v| v.is_finite()),
        }
    };
    // A row's point on a line at x (its key's value, or its point's number; none: no point):
    // (x, the metric, its 95% interval).
    let line_point = |r: &PointRow, x: Option<f64>, m: &str| -> Option<LinePoint> {
        let x = x?;
        let y = value(r, m)?;
        let ci = if m == "success" {
            Some(r.success_ci)
        } else {
            let s = &r.metrics[if m == "time" { 0 } else { 1 }];
            (s.n > 1).then(|| {
                let h = 1.96 * s.std / (s.n as f64).sqrt();
                (s.mean - h, s.mean + h)
            })
        };
        Some((x, y, ci))
    };
    let mut groups: BTreeMap<(String, String), Vec<&PointRow>> = BTreeMap::new();
    for r in rows {
        groups
            .entry((r.scenario.clone(), r.planner.clone()))
            .or_default()
            .push(r);
    }
    match varying.len() {
        0 => {}
        1 => {
            let k = varying[0];
            for (m, label, percent, _) in metrics {
                let lines: Vec<Line> = groups
                    .iter()
                    .map(|((s, p), rs)| Line {
                        name: format!("{s} · {p}"),
                        points: rs
                            .iter()
                            .filter_map(|r| line_point(r, r.numbers[k], m))
                            .collect(),
                    })
                    .collect();
                if lines.iter().all(|l| l.points.is_empty()) {
                    continue;
                }
                let stem = dir.join(format!("{m}_vs_{}", file_key(&keys[k])));
                render_lines(
                    &LinePlot {
                        title: format!("{label} against {} (95% intervals)", keys[k]),
                        x_key: keys[k].clone(),
                        y_label: label.to_string(),
                        lines,
                        percent,
                    },
                    &stem,
                )?;
                written.push(stem);
            }
        }
        _ => {
            let (kx, ky) = (varying[1], varying[0]);
            let rest: Vec<usize> = varying[2..].to_vec();
            for ((s, p), rs) in &groups {
                // One set of heatmaps per combination of the other varying keys.
                let mut slices: BTreeMap<Vec<String>, Vec<&PointRow>> = BTreeMap::new();
                for r in rs {
                    let c: Vec<String> = rest.iter().map(|&k| r.values[k].clone()).collect();
                    slices.entry(c).or_default().push(r);
                }
                for (combo, rs) in slices {
                    let xs = sorted_labels(
                        rs.iter()
                            .map(|r| (OrderedValue::of(r, kx), r.values[kx].clone()))
                            .collect(),
                    );
                    let ys = sorted_labels(
                        rs.iter()
                            .map(|r| (OrderedValue::of(r, ky), r.values[ky].clone()))
                            .collect(),
                    );
                    let suffix: String = rest
                        .iter()
                        .zip(&combo)
                        .map(|(&k, v)| format!("_{}-{}", file_key(&keys[k]), file_part(v)))
                        .collect();
                    let fixed: String = rest
                        .iter()
                        .zip(&combo)
                        .map(|(&k, v)| format!(", {} = {v}", keys[k]))
                        .collect();
                    for (m, label, percent, higher) in metrics {
                        let values: Vec<Vec<Option<f64>>> = ys
                            .iter()
                            .map(|y| {
                                xs.iter()
                                    .map(|x| {
                                        rs.iter()
                                            .find(|r| &r.values[kx] == x && &r.values[ky] == y)
                                            .and_then(|r| value(r, m))
                                    })
                                    .collect()
                            })
                            .collect();
                        // The dose-response lines: the metric against the fastest-varying
                        // key (where its values are numbers), one line per value of the other.
                        let lines: Vec<Line> = ys
                            .iter()
                            .map(|y| Line {
                                name: format!("{} = {y}", keys[ky]),
                                points: rs
                                    .iter()
                                    .filter(|r| &r.values[ky] == y)
                                    .filter_map(|r| line_point(r, r.numbers[kx], m))
                                    .collect(),
                            })
                            .collect();
                        if lines.iter().all(|l| l.points.len() > 1) {
                            let stem =
                                dir.join(format!("{m}_{s}_{p}_vs_{}{suffix}", file_key(&keys[kx])));
                            render_lines(
                                &LinePlot {
                                    title: format!(
                                        "{s} · {p} · {label} against {} (95% intervals){fixed}",
                                        keys[kx]
                                    ),
                                    x_key: keys[kx].clone(),
                                    y_label: label.to_string(),
                                    lines,
                                    percent,
                                },
                                &stem,
                            )?;
                            written.push(stem);
                        }
                        let stem = dir.join(format!("{m}_{s}_{p}{suffix}"));
                        render_heatmap(
                            &Heatmap {
                                title: format!("{s} · {p} · {label}{fixed}"),
                                x_key: keys[kx].clone(),
                                x_labels: xs.clone(),
                                y_key: keys[ky].clone(),
                                y_labels: ys.clone(),
                                values,
                                percent,
                                higher_is_better: higher,
                            },
                            &stem,
                        )?;
                        written.push(stem);
                    }
                }
            }
        }
    }
    // With several planners, every scenario's metrics by point, a line per planner: the
    // planners side by side on the same trials, whatever the sweep's shape (a grid or a list).
    let planners: BTreeSet<&str> = rows.iter().map(|r| r.planner.as_str()).collect();
    let points: BTreeSet<u32> = rows.iter().map(|r| r.point).collect();
    if planners.len() > 1 && points.len() > 1 {
        let scenarios: BTreeSet<&str> = rows.iter().map(|r| r.scenario.as_str()).collect();
        for s in scenarios {
            for (m, label, percent, _) in metrics {
                let lines: Vec<Line> = planners
                    .iter()
                    .map(|&p| Line {
                        name: p.to_string(),
                        points: rows
                            .iter()
                            .filter(|r| r.scenario == s && r.planner == p)
                            .filter_map(|r| line_point(r, Some(f64::from(r.point)), m))
                            .collect(),
                    })
                    .collect();
                if lines.iter().all(|l| l.points.is_empty()) {
                    continue;
                }
                let stem = dir.join(format!("{m}_{s}_by_point"));
                render_lines(
                    &LinePlot {
                        title: format!("{s} · {label} by point (95% intervals)"),
                        x_key: "point".into(),
                        y_label: label.to_string(),
                        lines,
                        percent,
                    },
                    &stem,
                )?;
                written.push(stem);
            }
        }
    }
    Ok(written)
}

/// A key's distinct values, numerically ordered where they are numbers, else as text.
fn sorted_labels(labels: BTreeSet<(OrderedValue, String)>) -> Vec<String> {
    labels.into_iter().map(|(_, s)| s).collect()
}

/// Orders a key's values numerically where they are numbers, else as text.
#[derive(Debug, Clone)]
struct OrderedValue(f64);

impl PartialEq for OrderedValue {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other).is_eq()
    }
}

impl Eq for OrderedValue {}

impl PartialOrd for OrderedValue {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for OrderedValue {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

impl OrderedValue {
    fn of(r: &PointRow, k: usize) -> Self {
        Self(r.numbers[k].unwrap_or(f64::NAN))
    }
}

/// A key as a file-name part: `planner.ours.alpha` -> `ours.alpha`.
fn file_key(key: &str) -> String {
    file_part(key.strip_prefix("planner.").unwrap_or(key))
}

/// Text as a file-name part: letters, digits, `.`, `_` and `-` kept, anything else (spaces,
/// brackets, commas of an array value) `_`: `[8.0, 12.0]` -> `_8.0__12.0_`.
fn file_part(text: &str) -> String {
    text.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// `beliefsteer report DIR`: the per-point table (returned as Markdown), its CSV and Markdown
/// in `DIR/report/`, and the plots there.
pub fn report(dir: &Path) -> anyhow::Result<(String, Vec<PathBuf>, usize)> {
    let (name, keys) = manifest_keys(dir)?;
    let Some(df) = sweeps::scan(dir)? else {
        return Err(crate::UsageError(format!(
            "{}: no records yet (sweep `{name}` has not finished an episode)",
            dir.display()
        ))
        .into());
    };
    let episodes = df.height();
    let rows = sweeps::point_rows(&df, &keys)?;
    let (md, csv) = table(&rows, &keys);
    let (paired_md, paired_csv) = paired_table(&sweeps::paired_with_first_point(&df)?);
    let out = dir.join("report");
    std::fs::create_dir_all(&out).with_context(|| out.display().to_string())?;
    beliefsteer::output::write_atomic(&out.join("points.md"), md.as_bytes())?;
    beliefsteer::output::write_atomic(&out.join("points.csv"), csv.as_bytes())?;
    beliefsteer::output::write_atomic(&out.join("paired.md"), paired_md.as_bytes())?;
    beliefsteer::output::write_atomic(&out.join("paired.csv"), paired_csv.as_bytes())?;
    let figs = plots(&rows, &keys, &out)?;
    let md = format!(
        "{md}\nEvery point against the first (p000), or the lowest point recorded, of its scenario and planner, paired on the same trials:\n\n{paired_md}"
    );
    Ok((md, figs, episodes))
}

#[cfg(test)]
mod tests {
    use super::{file_key, file_part};

    #[test]
    fn keys_and_values_become_plain_file_name_parts() {
        assert_eq!(file_key("planner.ours.alpha"), "ours.alpha");
        assert_eq!(
            file_key("scenario.merge.traffic.speed"),
            "scenario.merge.traffic.speed"
        );
        assert_eq!(file_part("[8.0, 12.0]"), "_8.0__12.0_");
        assert_eq!(file_part("0.05"), "0.05");
    }
}
