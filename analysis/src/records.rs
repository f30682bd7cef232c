//! Per-episode records as polars frames and Parquet files.
//!
//! One row per episode, the columns of [`EpisodeRecord`], except that the final belief is one
//! column per intent (`belief_aggressive`, `belief_neutral`, `belief_cooperative`: null for a
//! planner without a belief), not two list columns: pandas cannot convert a list of polars'
//! strings (`string_view`), and a column per intent is what an analysis wants anyway. Files
//! are written atomically (a temporary sibling, then a rename), so a reader never sees half a
//! file; Python's polars and pandas (with pyarrow) read them. Files of the first format (the
//! belief as the list columns `final_belief` and `belief_intents`) are still read.

use beliefsteer::experiment::runner::EpisodeRecord;
use polars::prelude::*;
use std::path::{Path, PathBuf};

/// Why records could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum RecordsError {
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    #[error("{path}: not a records file: {message}")]
    Format { path: String, message: String },
}

/// The prefix of the final-belief columns (`belief_cooperative`, ...).
pub const BELIEF_PREFIX: &str = "belief_";

/// The prefix of the decision-time belief columns (`decision_belief_cooperative`, ...).
pub const DECISION_PREFIX: &str = "decision_belief_";

/// The prefix of a scenario's own metric columns (`metric_entry_speed`, ...).
pub const METRIC_PREFIX: &str = "metric_";

/// The records as a frame (one row per record, in order).
pub fn to_frame(records: &[EpisodeRecord]) -> PolarsResult<DataFrame> {
    let strings = |f: fn(&EpisodeRecord) -> &str| -> Vec<&str> { records.iter().map(f).collect() };
    let floats = |f: fn(&EpisodeRecord) -> f64| -> Vec<f64> { records.iter().map(f).collect() };
    let opts = |f: fn(&EpisodeRecord) -> Option<f64>| -> Vec<Option<f64>> {
        records.iter().map(f).collect()
    };
    let ints = |f: fn(&EpisodeRecord) -> u32| -> Vec<u32> { records.iter().map(f).collect() };
    let mut df = df!(
        "scenario" => strings(|r| &r.scenario),
        "planner" => strings(|r| &r.planner),
        "seed" => records.iter().map(|r| r.seed).collect::<Vec<u64>>(),
        "trial" => ints(|r| r.trial),
        "human_type" => strings(|r| &r.human_type),
        "success" => records.iter().map(|r| r.success).collect::<Vec<bool>>(),
        "outcome" => strings(|r| &r.outcome),
        "time_to_complete" => opts(|r| r.time_to_complete),
        "min_gap" => opts(|r| r.min_gap),
        "mean_velocity" => floats(|r| r.mean_velocity),
        "mean_abs_long_jerk" => floats(|r| r.mean_abs_long_jerk),
        "mean_abs_angular_jerk" => floats(|r| r.mean_abs_angular_jerk),
        "planner_ms_mean" => floats(|r| r.planner_ms_mean),
        "planner_ms_max" => floats(|r| r.planner_ms_max),
        "steps" => ints(|r| r.steps),
        "fallback_steps" => ints(|r| r.fallback_steps),
        "qp_failures" => ints(|r| r.qp_failures),
        "duration" => floats(|r| r.duration),
        "final_entropy" => floats(|r| r.final_entropy),
        "backend" => strings(|r| &r.backend),
        "decision_time" => opts(|r| r.decision_time),
    )?;
    // The final belief, one column per intent (`belief_<intent>`, null where the planner has no
    // belief over it), the intents in the order first met.
    let mut intents: Vec<&str> = Vec::new();
    for r in records {
        for n in &r.belief_intents {
            if !intents.contains(&n.as_str()) {
                intents.push(n);
            }
        }
    }
    for name in intents {
        let v: Vec<Option<f64>> = records
            .iter()
            .map(|r| {
                let k = r.belief_intents.iter().position(|n| n == name)?;
                r.final_belief.get(k).copied()
            })
            .collect();
        df.with_column(Column::new(format!("{BELIEF_PREFIX}{name}").into(), v))?;
        // The belief at the decision time, in the same intents (null without a decision).
        let v: Vec<Option<f64>> = records
            .iter()
            .map(|r| {
                let k = r.belief_intents.iter().position(|n| n == name)?;
                r.decision_belief.get(k).copied()
            })
            .collect();
        df.with_column(Column::new(format!("{DECISION_PREFIX}{name}").into(), v))?;
    }
    // The scenarios' own metric columns (`metric_<name>`, null where a record's scenario has no
    // such column), in the order first met.
    let mut metrics: Vec<&str> = Vec::new();
    for r in records {
        for n in &r.scenario_metric_names {
            if !metrics.contains(&n.as_str()) {
                metrics.push(n);
            }
        }
    }
    for name in metrics {
        let v: Vec<Option<f64>> = records
            .iter()
            .map(|r| {
                let k = r.scenario_metric_names.iter().position(|n| n == name)?;
                r.scenario_metrics.get(k).copied()
            })
            .collect();
        df.with_column(Column::new(format!("{METRIC_PREFIX}{name}").into(), v))?;
    }
    Ok(df)
}

/// Writes `records` to `path` as Parquet, atomically.
pub fn write_parquet(path: &Path, records: &[EpisodeRecord]) -> Result<(), RecordsError> {
    let io = |message: String| RecordsError::Io {
        path: path.display().to_string(),
        message,
    };
    let mut df = to_frame(records).map_err(|e| io(e.to_string()))?;
    write_frame(path, &mut df, "per-episode records")
}

/// Writes a frame to `path` as Parquet, atomically, with a `beliefsteer` key in the file's
/// metadata saying `what` it holds.
pub fn write_frame(path: &Path, df: &mut DataFrame, what: &str) -> Result<(), RecordsError> {
    let meta = polars::io::parquet::write::KeyValueMetadata::from_static(vec![(
        "beliefsteer".to_string(),
        format!("{what} (beliefsteer {})", env!("CARGO_PKG_VERSION")),
    )]);
    beliefsteer::output::commit_with(path, |tmp| -> Result<(), String> {
        let file = std::fs::File::create(tmp).map_err(|e| e.to_string())?;
        ParquetWriter::new(file)
            .with_key_value_metadata(Some(meta))
            .finish(df)
            .map_err(|e| e.to_string())?;
        Ok(())
    })
    .map_err(|e| RecordsError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// Writes a frame as CSV, atomically (list columns are left out: CSV has no lists).
pub fn write_csv(path: &Path, df: &DataFrame) -> Result<(), RecordsError> {
    let io = |message: String| RecordsError::Io {
        path: path.display().to_string(),
        message,
    };
    let keep: Vec<PlSmallStr> = df
        .columns()
        .iter()
        .filter(|c| !matches!(c.dtype(), DataType::List(_)))
        .map(|c| c.name().clone())
        .collect();
    let mut flat = df.select(keep).map_err(|e| io(e.to_string()))?;
    beliefsteer::output::commit_with(path, |tmp| -> Result<(), String> {
        let file = std::fs::File::create(tmp).map_err(|e| e.to_string())?;
        CsvWriter::new(file)
            .finish(&mut flat)
            .map_err(|e| e.to_string())
    })
    .map_err(|e| io(e.to_string()))
}

/// Reads one records file.
pub fn read_parquet(path: &Path) -> Result<DataFrame, RecordsError> {
    let file = std::fs::File::open(path).map_err(|e| RecordsError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    ParquetReader::new(file)
        .finish()
        .map_err(|e| RecordsError::Format {
            path: path.display().to_string(),
            message: e.to_string(),
        })
}

/// Every `*.parquet` file under `dir` (recursively), sorted by path; temporary files (names
/// starting with a dot) are skipped.
pub fn parquet_files(dir: &Path) -> Result<Vec<PathBuf>, RecordsError> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let entries = std::fs::read_dir(&d).map_err(|e| RecordsError::Io {
            path: d.display().to_string(),
            message: e.to_string(),
        })?;
        for e in entries.flatten() {
            let p = e.path();
            let hidden = p
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.'));
            if hidden {
                continue;
            }
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "parquet") {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Every records file under `dir`, stacked (rows in file order, then row order).
pub fn read_dir(dir: &Path) -> Result<Option<DataFrame>, RecordsError> {
    let mut all: Option<DataFrame> = None;
    for p in parquet_files(dir)? {
        let df = read_parquet(&p)?;
        all = Some(match all {
            None => df,
            Some(mut a) => {
                a.vstack_mut(&df).map_err(|e| RecordsError::Format {
                    path: p.display().to_string(),
                    message: e.to_string(),
                })?;
                a
            }
        });
    }
    Ok(all)
}

/// The (seed, trial) pairs already recorded in a frame (for resuming).
pub fn recorded_trials(df: &DataFrame) -> PolarsResult<Vec<(u64, u32)>> {
    let seed = df.column("seed")?.u64()?.clone();
    let trial = df.column("trial")?.u32()?.clone();
    Ok(seed
        .iter()
        .zip(trial.iter())
        .filter_map(|(s, t)| Some((s?, t?)))
        .collect())
}

/// The rows of experiment `seed` with trial < `trials`, sorted by planner and trial.
pub fn keep_trials(df: DataFrame, seed: u64, trials: u32) -> PolarsResult<DataFrame> {
    let keep = df.column("seed")?.u64()?.equal(seed) & df.column("trial")?.u32()?.lt(trials);
    df.filter(&keep)?
        .sort(["planner", "trial"], SortMultipleOptions::default())
}

/// The columns [`with_belief_verdict`] adds: at the end and at the decision time.
pub const TRUE_TYPE_MOST_LIKELY: &str = "true_type_most_likely";
pub const TRUE_TYPE_AT_DECISION: &str = "true_type_at_decision";

/// `df` with the columns [`TRUE_TYPE_MOST_LIKELY`] (from the final belief) and
/// [`TRUE_TYPE_AT_DECISION`] (from the decision-time belief): 1 where that belief's most likely
/// intent is the episode's true human type, 0 where another intent is, null where the record has
/// no such belief (a planner without one; an episode without a decision). A tie goes to the
/// first intent in column order. Add them before [`without_beliefs`], which drops the belief
/// columns they read. A frame without a `decision_time` column (records from before it was
/// recorded) gets one, all null: such episodes count as undecided.
pub fn with_belief_verdict(mut df: DataFrame) -> PolarsResult<DataFrame> {
    // Records from before the decision time was recorded lack its column: null there, so that
    // their frames stack with newer ones.
    if df.column("decision_time").is_err() {
        let n = df.height();
        df.with_column(Column::full_null(
            "decision_time".into(),
            n,
            &DataType::Float64,
        ))?;
    }
    let types = df.column("human_type")?.str()?.clone();
    let verdict = |beliefs: &[(String, Float64Chunked)]| -> Vec<Option<f64>> {
        (0..df.height())
            .map(|i| {
                let mut best: Option<(&str, f64)> = None;
                for (name, c) in beliefs {
                    if let Some(x) = c.get(i)
                        && x.is_finite()
                        && best.is_none_or(|b| x > b.1)
                    {
                        best = Some((name.as_str(), x));
                    }
                }
                let (name, _) = best?;
                Some(f64::from(u8::from(Some(name) == types.get(i))))
            })
            .collect()
    };
    let at_end = verdict(&belief_columns(&df)?);
    let at_decision = verdict(&prefixed_columns(&df, DECISION_PREFIX)?);
    df.with_column(Column::new(TRUE_TYPE_MOST_LIKELY.into(), at_end))?;
    df.with_column(Column::new(TRUE_TYPE_AT_DECISION.into(), at_decision))?;
    Ok(df)
}

/// The final-belief columns of a frame: `(intent, values)` in column order.
fn belief_columns(df: &DataFrame) -> PolarsResult<Vec<(String, Float64Chunked)>> {
    prefixed_columns(df, BELIEF_PREFIX)
}

/// The f64 columns whose names start with `prefix`, the prefix stripped.
fn prefixed_columns(df: &DataFrame, prefix: &str) -> PolarsResult<Vec<(String, Float64Chunked)>> {
    df.columns()
        .iter()
        .filter_map(|c| {
            let name = c.name().strip_prefix(prefix)?;
            Some(c.f64().map(|v| (name.to_string(), v.clone())))
        })
        .collect()
}

/// Records back from a frame written by [`write_parquet`] (or read from such a file). A
/// record's intents come back in the frame's column order.
pub fn from_frame(df: &DataFrame) -> PolarsResult<Vec<EpisodeRecord>> {
    let s = |c: &str| -> PolarsResult<Vec<String>> {
        Ok(df
            .column(c)?
            .str()?
            .iter()
            .map(|x| x.unwrap_or("").to_string())
            .collect())
    };
    let f = |c: &str| -> PolarsResult<Vec<f64>> {
        Ok(df
            .column(c)?
            .f64()?
            .iter()
            .map(|x| x.unwrap_or(f64::NAN))
            .collect())
    };
    let o =
        |c: &str| -> PolarsResult<Vec<Option<f64>>> { Ok(df.column(c)?.f64()?.iter().collect()) };
    let u = |c: &str| -> PolarsResult<Vec<u32>> {
        Ok(df
            .column(c)?
            .u32()?
            .iter()
            .map(|x| x.unwrap_or(0))
            .collect())
    };
    let scenario = s("scenario")?;
    let planner = s("planner")?;
    let seed: Vec<u64> = df
        .column("seed")?
        .u64()?
        .iter()
        .map(|x| x.unwrap_or(0))
        .collect();
    let trial = u("trial")?;
    let human = s("human_type")?;
    let success: Vec<bool> = df
        .column("success")?
        .bool()?
        .iter()
        .map(|x| x.unwrap_or(false))
        .collect();
    let outcome = s("outcome")?;
    let ttc = o("time_to_complete")?;
    let gap = o("min_gap")?;
    let vel = f("mean_velocity")?;
    let lj = f("mean_abs_long_jerk")?;
    let aj = f("mean_abs_angular_jerk")?;
    let pm = f("planner_ms_mean")?;
    let px = f("planner_ms_max")?;
    let steps = u("steps")?;
    let fb = u("fallback_steps")?;
    let qp = u("qp_failures")?;
    let dur = f("duration")?;
    let ent = f("final_entropy")?;
    let backend = s("backend")?;
    let beliefs = belief_columns(df)?;
    let decision_beliefs = prefixed_columns(df, DECISION_PREFIX)?;
    // Files from before the decision time have neither its column nor its beliefs.
    let decision_time: Vec<Option<f64>> = match df.column("decision_time") {
        Ok(c) => c.f64()?.iter().collect(),
        Err(_) => vec![None; df.height()],
    };
    let own_metrics = prefixed_columns(df, METRIC_PREFIX)?;
    // Files of the first format held the belief as two list columns.
    let lists = match (df.column("final_belief"), df.column("belief_intents")) {
        (Ok(b), Ok(n)) => Some((b.list()?.clone(), n.list()?.clone())),
        _ => None,
    };
    let mut out = Vec::with_capacity(df.height());
    for i in 0..df.height() {
        let mut b = Vec::new();
        let mut n = Vec::new();
        for (name, col) in &beliefs {
            if let Some(x) = col.get(i) {
                n.push(name.clone());
                b.push(x);
            }
        }
        if let Some((bl, nl)) = &lists {
            if let Some(s) = bl.get_as_series(i) {
                b.extend(s.f64()?.iter().map(|x| x.unwrap_or(f64::NAN)));
            }
            if let Some(s) = nl.get_as_series(i) {
                n.extend(s.str()?.iter().map(|x| x.unwrap_or("").to_string()));
            }
        }
        let decided: Vec<f64> = n
            .iter()
            .filter_map(|name| {
                let (_, c) = decision_beliefs.iter().find(|(d, _)| d == name)?;
                c.get(i)
            })
            .collect();
        let decision_belief = if decided.len() == n.len() {
            decided
        } else {
            Vec::new()
        };
        let (mut mn, mut mv) = (Vec::new(), Vec::new());
        for (name, col) in &own_metrics {
            if let Some(x) = col.get(i) {
                mn.push(name.clone());
                mv.push(x);
            }
        }
        out.push(EpisodeRecord {
            scenario: scenario[i].clone(),
            planner: planner[i].clone(),
            seed: seed[i],
            trial: trial[i],
            human_type: human[i].clone(),
            success: success[i],
            outcome: outcome[i].clone(),
            time_to_complete: ttc[i],
            min_gap: gap[i],
            mean_velocity: vel[i],
            mean_abs_long_jerk: lj[i],
            mean_abs_angular_jerk: aj[i],
            planner_ms_mean: pm[i],
            planner_ms_max: px[i],
            steps: steps[i],
            fallback_steps: fb[i],
            qp_failures: qp[i],
            duration: dur[i],
            final_belief: b,
            belief_intents: n,
            final_entropy: ent[i],
            decision_time: decision_time[i],
            decision_belief,
            backend: backend[i].clone(),
            scenario_metric_names: mn,
            scenario_metrics: mv,
        });
    }
    Ok(out)
}

/// The frame without its belief columns (both formats): what frames of planners with and
/// without a belief share, so that they stack.
pub fn without_beliefs(df: DataFrame) -> DataFrame {
    let drop: Vec<PlSmallStr> = df
        .get_column_names()
        .into_iter()
        .filter(|c| {
            c.starts_with(BELIEF_PREFIX)
                || c.starts_with(DECISION_PREFIX)
                || c.as_str() == "final_belief"
                || c.as_str() == "belief_intents"
        })
        .cloned()
        .collect();
    df.drop_many(drop)
}

/// The files of one group of records: its consolidated file `whole` (when there is one) first,
/// then the parts under `parts` (when that folder exists), so that a reader keeping the first
/// copy of each episode prefers the consolidated one.
pub fn whole_then_parts(whole: &Path, parts: &Path) -> Result<Vec<PathBuf>, RecordsError> {
    let mut files = Vec::new();
    if whole.is_file() {
        files.push(whole.to_path_buf());
    }
    if parts.is_dir() {
        files.extend(parquet_files(parts)?);
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(scenario: &str, metrics: &[(&str, f64)]) -> EpisodeRecord {
        EpisodeRecord {
            scenario: scenario.into(),
            planner: "idm".into(),
            seed: 1,
            trial: 2,
            human_type: "neutral".into(),
            success: true,
            outcome: "success".into(),
            time_to_complete: Some(3.5),
            min_gap: None,
            mean_velocity: 8.0,
            mean_abs_long_jerk: 0.1,
            mean_abs_angular_jerk: 0.0,
            planner_ms_mean: 0.5,
            planner_ms_max: 1.0,
            steps: 70,
            fallback_steps: 0,
            qp_failures: 0,
            duration: 3.5,
            final_belief: Vec::new(),
            belief_intents: Vec::new(),
            final_entropy: f64::NAN,
            decision_time: None,
            decision_belief: Vec::new(),
            backend: "none".into(),
            scenario_metric_names: metrics.iter().map(|(n, _)| n.to_string()).collect(),
            scenario_metrics: metrics.iter().map(|(_, v)| *v).collect(),
        }
    }

    /// The decision time and the belief there go through a frame and come back; frames of
    /// planners with and without a belief, and frames from before the decision time was
    /// recorded, stack once their verdicts are added and their beliefs dropped.
    #[test]
    fn decision_beliefs_round_trip_and_frames_stack() {
        let mut ours = record("merge", &[]);
        ours.planner = "ours".into();
        ours.belief_intents = vec!["aggressive".into(), "neutral".into(), "cooperative".into()];
        ours.final_belief = vec![0.2, 0.7, 0.1];
        ours.final_entropy = 1.5;
        ours.decision_time = Some(2.5);
        ours.decision_belief = vec![0.1, 0.3, 0.6];
        let mut undecided = ours.clone();
        undecided.trial = 3;
        undecided.decision_time = None;
        undecided.decision_belief = Vec::new();
        let df = to_frame(&[ours.clone(), undecided.clone()]).unwrap();
        assert_eq!(from_frame(&df).unwrap(), vec![ours, undecided]);
        let verdict = |df: DataFrame, c: &str| -> Vec<Option<f64>> {
            with_belief_verdict(df)
                .unwrap()
                .column(c)
                .unwrap()
                .f64()
                .unwrap()
                .iter()
                .collect()
        };
        // The true type is neutral: named at the end, not at the decision (cooperative).
        assert_eq!(
            verdict(df.clone(), TRUE_TYPE_MOST_LIKELY),
            [Some(1.0), Some(1.0)]
        );
        assert_eq!(
            verdict(df.clone(), TRUE_TYPE_AT_DECISION),
            [Some(0.0), None]
        );
        let idm = to_frame(&[record("merge", &[])]).unwrap();
        let old = idm.clone().drop("decision_time").unwrap();
        let ready = |d: DataFrame| without_beliefs(with_belief_verdict(d).unwrap());
        let stacked = ready(df)
            .vstack(&ready(idm))
            .unwrap()
            .vstack(&ready(old))
            .unwrap();
        assert_eq!(stacked.height(), 4);
        assert_eq!(stacked.column("decision_time").unwrap().null_count(), 3);
    }

    /// A scenario's own columns become `metric_<name>` (null for records of scenarios without
    /// them) and come back as they went in, through a Parquet file.
    #[test]
    fn scenario_metric_columns_round_trip() {
        let recs = vec![
            record("merge", &[]),
            record("y-junction", &[("entry_speed", 7.25)]),
        ];
        let df = to_frame(&recs).unwrap();
        let col = df.column("metric_entry_speed").unwrap().f64().unwrap();
        assert_eq!(col.get(0), None);
        assert_eq!(col.get(1), Some(7.25));
        let path = std::env::temp_dir().join(format!(
            "beliefsteer-metric-columns-{}.parquet",
            std::process::id()
        ));
        write_parquet(&path, &recs).unwrap();
        let back = from_frame(&read_parquet(&path).unwrap()).unwrap();
        let _ = std::fs::remove_file(&path);
        assert_eq!(back.len(), 2);
        for (a, b) in recs.iter().zip(&back) {
            assert_eq!(a.outcome_key(), b.outcome_key());
        }
        assert_eq!(back[1].scenario_metric_names, vec!["entry_speed"]);
    }
}
