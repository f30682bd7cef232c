//! A sweep's per-episode records, with the point's parameters as columns, the per-point table
//! of `beliefsteer report`, and its paired comparison of every point with the first
//! ([`paired_with_first_point`]: every point runs the same trials).
//!
//! A sweep record is a reproduction record ([`crate::records`]) plus `point` (its index),
//! `point_name` (`p000`, ...) and one column per swept key, named by the key
//! (`planner.ours.alpha`): a float when every value of the key is a number or a boolean, text
//! otherwise. Every file of a sweep has the same columns in the same order (the final and the
//! decision-time belief columns of every intent of the mode library are always there, null for
//! planners without a belief), so
//! that shards and partial results stack as they are.

use crate::records::{BELIEF_PREFIX, DECISION_PREFIX, RecordsError};
use crate::{Summary, Z_95, wilson_interval};
use beliefsteer::experiment::runner::EpisodeRecord;
use beliefsteer::experiment::sweep::{Point, Sweep, Value};
use polars::prelude::*;
use std::path::{Path, PathBuf};

/// The intents whose belief columns every sweep file carries.
fn intents() -> Vec<String> {
    beliefsteer::belief::ModeLibrary::builtin()
        .intents
        .iter()
        .map(|i| i.name.clone())
        .collect()
}

/// Whether a key's values are all numbers (or booleans): its column is then a float.
fn numeric_key(sweep: &Sweep, key: &str) -> bool {
    sweep.points.iter().all(|p| {
        p.values
            .iter()
            .find(|(k, _)| k == key)
            .is_none_or(|(_, v)| v.as_f64().is_some())
    })
}

fn value_of<'a>(p: &'a Point, key: &str) -> Option<&'a Value> {
    p.values.iter().find(|(k, _)| k == key).map(|(_, v)| v)
}

/// The records of a sweep (each with its point's index) as one frame.
pub fn to_frame(sweep: &Sweep, records: &[(u32, EpisodeRecord)]) -> PolarsResult<DataFrame> {
    let recs: Vec<EpisodeRecord> = records.iter().map(|(_, r)| r.clone()).collect();
    let mut df = crate::records::to_frame(&recs)?;
    let n = df.height();
    let mut order: Vec<PlSmallStr> = df
        .get_column_names()
        .into_iter()
        .filter(|c| !c.starts_with(BELIEF_PREFIX) && !c.starts_with(DECISION_PREFIX))
        .cloned()
        .collect();
    for prefix in [BELIEF_PREFIX, DECISION_PREFIX] {
        for intent in intents() {
            let name: PlSmallStr = format!("{prefix}{intent}").into();
            if df.column(&name).is_err() {
                df.with_column(Column::full_null(name.clone(), n, &DataType::Float64))?;
            }
            order.push(name);
        }
    }
    let point_of = |i: u32| sweep.points.get(i as usize);
    df.with_column(Column::new(
        "point".into(),
        records.iter().map(|(p, _)| *p).collect::<Vec<u32>>(),
    ))?;
    df.with_column(Column::new(
        "point_name".into(),
        records
            .iter()
            .map(|(p, _)| format!("p{p:03}"))
            .collect::<Vec<String>>(),
    ))?;
    order.push("point".into());
    order.push("point_name".into());
    for key in &sweep.keys {
        let col = if numeric_key(sweep, key) {
            let v: Vec<Option<f64>> = records
                .iter()
                .map(|(p, _)| point_of(*p).and_then(|p| value_of(p, key)?.as_f64()))
                .collect();
            Column::new(key.as_str().into(), v)
        } else {
            let v: Vec<Option<String>> = records
                .iter()
                .map(|(p, _)| point_of(*p).and_then(|p| value_of(p, key).map(|v| v.to_string())))
                .collect();
            Column::new(key.as_str().into(), v)
        };
        df.with_column(col)?;
        order.push(key.as_str().into());
    }
    df.select(order)
}

/// Writes a sweep's records to `path` as Parquet, atomically.
pub fn write_parquet(
    path: &Path,
    sweep: &Sweep,
    records: &[(u32, EpisodeRecord)],
) -> Result<(), RecordsError> {
    let mut df = to_frame(sweep, records).map_err(|e| RecordsError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    crate::records::write_frame(path, &mut df, "sweep records")
}

/// Every record file of a sweep directory: the consolidated shards (`records/`) and the parts
/// of unfinished ones (`parts/`).
pub fn record_files(dir: &Path) -> Result<Vec<PathBuf>, RecordsError> {
    let mut files = Vec::new();
    for sub in ["records", "parts"] {
        let d = dir.join(sub);
        if d.is_dir() {
            files.extend(crate::records::parquet_files(&d)?);
        }
    }
    Ok(files)
}

/// All of a sweep directory's records, read and stacked; an episode (point,
/// scenario, planner, seed, trial) recorded twice (a shard re-run with other arguments) counts
/// once. `None` when there are no records.
pub fn scan(dir: &Path) -> Result<Option<DataFrame>, RecordsError> {
    let files = record_files(dir)?;
    let fmt = |e: PolarsError| RecordsError::Format {
        path: dir.display().to_string(),
        message: e.to_string(),
    };
    let mut df: Option<DataFrame> = None;
    for f in &files {
        let part = crate::records::read_parquet(f)?;
        match &mut df {
            None => df = Some(part),
            Some(all) => {
                all.vstack_mut_owned(part)
                    .map_err(|e| RecordsError::Format {
                        path: f.display().to_string(),
                        message: e.to_string(),
                    })?;
            }
        }
    }
    let Some(df) = df else { return Ok(None) };
    let key: Vec<String> = ["point", "scenario", "planner", "seed", "trial"]
        .map(String::from)
        .to_vec();
    let df = df
        .unique_stable(Some(&key), UniqueKeepStrategy::First, None)
        .and_then(|df| {
            df.sort(
                ["scenario", "planner", "point", "trial"],
                SortMultipleOptions::default(),
            )
        })
        .map_err(fmt)?;
    Ok(Some(df))
}

/// One row of the per-point table.
#[derive(Debug, Clone, PartialEq)]
pub struct PointRow {
    pub scenario: String,
    pub planner: String,
    pub point: u32,
    pub point_name: String,
    /// The swept keys' values, as text (in the sweep's key order).
    pub values: Vec<String>,
    /// The same as numbers where they are numbers.
    pub numbers: Vec<Option<f64>>,
    pub n: usize,
    pub successes: usize,
    pub success_ci: (f64, f64),
    /// Per metric of [`crate::tables::METRICS`].
    pub metrics: Vec<Summary>,
}

impl PointRow {
    pub fn success_rate(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            self.successes as f64 / self.n as f64
        }
    }
}

/// The per-point table of a frame from [`scan`], the keys being `keys` (the columns after
/// `point_name`); rows sorted by scenario, planner and point.
pub fn point_rows(df: &DataFrame, keys: &[String]) -> PolarsResult<Vec<PointRow>> {
    let scenario = df.column("scenario")?.str()?.clone();
    let planner = df.column("planner")?.str()?.clone();
    let point = df.column("point")?.u32()?.clone();
    let name = df.column("point_name")?.str()?.clone();
    let success = df.column("success")?.bool()?.clone();
    let metric_cols: Vec<Float64Chunked> = crate::tables::METRICS
        .iter()
        .map(|(c, ..)| df.column(c).and_then(|c| c.f64().cloned()))
        .collect::<PolarsResult<_>>()?;
    let key_cols: Vec<Column> = keys
        .iter()
        .map(|k| df.column(k).cloned())
        .collect::<PolarsResult<_>>()?;
    let mut groups: std::collections::BTreeMap<(String, String, u32), Vec<usize>> =
        Default::default();
    for i in 0..df.height() {
        let key = (
            scenario.get(i).unwrap_or("").to_string(),
            planner.get(i).unwrap_or("").to_string(),
            point.get(i).unwrap_or(0),
        );
        groups.entry(key).or_default().push(i);
    }
    let mut rows = Vec::with_capacity(groups.len());
    for ((scenario, planner, point), idx) in groups {
        let first = idx[0];
        let mut values = Vec::new();
        let mut numbers = Vec::new();
        for c in &key_cols {
            let v = c.get(first)?;
            numbers.push(v.extract::<f64>());
            values.push(match v {
                AnyValue::String(s) => s.to_string(),
                AnyValue::StringOwned(s) => s.to_string(),
                AnyValue::Null => "-".to_string(),
                other => other.to_string(),
            });
        }
        let successes = idx
            .iter()
            .filter(|&&i| success.get(i) == Some(true))
            .count();
        let metrics = metric_cols
            .iter()
            .map(|c| {
                // As in the tables: a metric over the episodes where it is defined (time to
                // complete: those that completed the maneuver).
                let xs: Vec<f64> = idx.iter().filter_map(|&i| c.get(i)).collect();
                Summary::of(xs)
            })
            .collect();
        rows.push(PointRow {
            scenario,
            planner,
            point,
            point_name: name.get(first).unwrap_or("").to_string(),
            values,
            numbers,
            n: idx.len(),
            successes,
            success_ci: wilson_interval(successes as u64, idx.len() as u64, Z_95),
            metrics,
        });
    }
    Ok(rows)
}

/// One point of a sweep paired with the sweep's first point (`p000`) for the same scenario and
/// planner, on the trials both ran (same seed and trial: the same start, human and noise).
#[derive(Debug, Clone, PartialEq)]
pub struct PairedPoint {
    pub scenario: String,
    pub planner: String,
    pub point: u32,
    pub point_name: String,
    /// This point against the first.
    pub pairing: crate::tables::Pairing,
}

/// Every point but the first of each (scenario, planner), paired with the first (the lowest
/// point index present): the paired tests of `beliefsteer report`.
pub fn paired_with_first_point(df: &DataFrame) -> PolarsResult<Vec<PairedPoint>> {
    use crate::tables::{Pairing, per_trial_by};
    let scenario = df.column("scenario")?.str()?.clone();
    let planner = df.column("planner")?.str()?.clone();
    let point = df.column("point")?.u32()?.clone();
    let name = df.column("point_name")?.str()?.clone();
    let groups = per_trial_by(df, |i| {
        Some((
            scenario.get(i)?.to_string(),
            planner.get(i)?.to_string(),
            point.get(i)?,
            name.get(i)?.to_string(),
        ))
    })?;
    let mut out = Vec::new();
    // The first point of the current (scenario, planner): its key and its trials.
    type Key = (String, String, u32, String);
    let mut first: Option<(&Key, &crate::tables::PerTrial)> = None;
    for (key, trials) in &groups {
        let (sc, pl, pt, point_name) = key;
        match first {
            Some(((s0, p0, _, _), reference)) if s0 == sc && p0 == pl => out.push(PairedPoint {
                scenario: sc.clone(),
                planner: pl.clone(),
                point: *pt,
                point_name: point_name.clone(),
                pairing: Pairing::of(trials, reference),
            }),
            _ => first = Some((key, trials)),
        }
    }
    Ok(out)
}

/// The records of one sweep file (written by [`write_parquet`]), each with its point's index.
pub fn read_records(path: &Path) -> Result<Vec<(u32, EpisodeRecord)>, RecordsError> {
    let df = crate::records::read_parquet(path)?;
    let format = |e: PolarsError| RecordsError::Format {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let point = df
        .column("point")
        .and_then(|c| c.u32().cloned())
        .map_err(format)?;
    let records = crate::records::from_frame(&df).map_err(format)?;
    Ok(point
        .iter()
        .zip(records)
        .filter_map(|(p, r)| Some((p?, r)))
        .collect())
}
