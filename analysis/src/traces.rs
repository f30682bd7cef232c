//! Per-step traces as polars frames and Parquet files (`beliefsteer reproduce --traces`).
//!
//! One row per state of an episode: the episode's identity (`scenario`, `planner`, `seed`,
//! `trial`), then the columns of the engine's trace CSV ([`Trace::columns`]) with the step as
//! an integer, `fallback` as text and every other column a float; cells that do not apply (the
//! final row's controls, a NaN diagnostic) are null. All episodes of one scenario and planner
//! share a schema, so their traces stack into one file.

use crate::records::RecordsError;
use beliefsteer::episode::Trace;
use beliefsteer::experiment::runner::Job;
use polars::prelude::*;
use std::path::Path;

/// The traces of several episodes as one frame, in the order given.
pub fn to_frame(traces: &[(Job, Trace)]) -> PolarsResult<DataFrame> {
    let mut out: Option<DataFrame> = None;
    for (job, trace) in traces {
        let cols = trace.columns();
        let n = cols.fallback.len();
        let mut columns: Vec<Column> = vec![
            Column::new("scenario".into(), vec![job.scenario.name(); n]),
            Column::new("planner".into(), vec![job.planner.name(); n]),
            Column::new("seed".into(), vec![job.seed; n]),
            Column::new("trial".into(), vec![job.trial; n]),
        ];
        for (j, (name, values)) in cols.numeric.iter().enumerate() {
            if j == 0 {
                let steps: Vec<u32> = values.iter().map(|&s| s as u32).collect();
                columns.push(Column::new(name.as_str().into(), steps));
            } else {
                let v: Vec<Option<f64>> =
                    values.iter().map(|&x| x.is_finite().then_some(x)).collect();
                columns.push(Column::new(name.as_str().into(), v));
            }
        }
        columns.push(Column::new("fallback".into(), cols.fallback.clone()));
        let df = DataFrame::new(n, columns)?;
        out = Some(match out {
            None => df,
            Some(mut a) => {
                a.vstack_mut(&df)?;
                a
            }
        });
    }
    out.ok_or_else(|| PolarsError::NoData("no traces".into()))
}

/// Writes the traces to `path` as Parquet, atomically.
pub fn write_parquet(path: &Path, traces: &[(Job, Trace)]) -> Result<(), RecordsError> {
    let io = |message: String| RecordsError::Io {
        path: path.display().to_string(),
        message,
    };
    let mut df = to_frame(traces).map_err(|e| io(e.to_string()))?;
    write_frame(path, &mut df)
}

/// Writes a trace frame to `path` as Parquet, atomically (see [`crate::records::write_frame`]).
pub fn write_frame(path: &Path, df: &mut DataFrame) -> Result<(), RecordsError> {
    crate::records::write_frame(path, df, "per-step traces")
}

/// Merges trace files of one scenario and planner into one frame: an episode (seed, trial)
/// found in several files is taken from the first that has it; rows are sorted by seed, trial
/// and step.
pub fn merge_files(files: &[std::path::PathBuf]) -> Result<Option<DataFrame>, RecordsError> {
    let mut seen: std::collections::BTreeSet<(u64, u32)> = Default::default();
    let mut acc: Option<DataFrame> = None;
    for f in files {
        let format = |e: PolarsError| RecordsError::Format {
            path: f.display().to_string(),
            message: e.to_string(),
        };
        let df = crate::records::read_parquet(f)?;
        let keys = crate::records::recorded_trials(&df).map_err(format)?;
        let fresh: std::collections::BTreeSet<(u64, u32)> =
            keys.iter().filter(|k| !seen.contains(k)).copied().collect();
        let mask: Vec<bool> = keys.iter().map(|k| fresh.contains(k)).collect();
        seen.extend(fresh);
        let df = df
            .filter(&BooleanChunked::from_slice("keep".into(), &mask))
            .map_err(format)?;
        acc = Some(match acc {
            None => df,
            Some(mut a) => {
                a.vstack_mut(&df).map_err(format)?;
                a
            }
        });
    }
    acc.map(|df| {
        df.sort(["seed", "trial", "step"], SortMultipleOptions::default())
            .map_err(|e| RecordsError::Format {
                path: files
                    .first()
                    .map_or(String::new(), |f| f.display().to_string()),
                message: e.to_string(),
            })
    })
    .transpose()
}
