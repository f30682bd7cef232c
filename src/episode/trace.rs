//! The per-step trace recorder and its CSV form.

use crate::episode::{EpisodeSummary, FinalRecord, Recorder, StepRecord};
use crate::human::CeiDecision;
use crate::planner::PlanStatus;
use crate::vehicle::{EgoState, HumanState, Lane, PathControl, PathState, UnicycleCommand};
use std::fmt::Write as _;

/// One row of a trace: the state at `t` and, except in the final row, the step taken from it.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceRow {
    pub step: u32,
    pub t: f64,
    pub ego: EgoState,
    pub ego_path: PathState,
    pub humans: Vec<HumanState>,
    /// The step taken from this state (`None` in the final row).
    pub action: Option<TraceAction>,
    /// Gap to the interacting vehicle (`None` where undefined).
    pub gap: Option<f64>,
}

/// What happened over one step.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceAction {
    pub control: PathControl,
    pub command: UnicycleCommand,
    pub decisions: Vec<CeiDecision>,
    /// Observed (s, v) of each human.
    pub observed: Vec<(f64, f64)>,
    pub planner_seconds: f64,
    pub fallback: Option<String>,
    pub diagnostics: Vec<f64>,
}

/// A whole episode, step by step.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    pub diagnostic_names: Vec<String>,
    /// The lane of each human.
    pub lanes: Vec<Lane>,
    pub rows: Vec<TraceRow>,
    pub summary: Option<EpisodeSummary>,
}

/// Collects a [`Trace`].
#[derive(Debug, Default)]
pub struct TraceRecorder {
    pub trace: Trace,
}

impl Recorder for TraceRecorder {
    fn traces(&self) -> bool {
        true
    }

    fn on_step(&mut self, s: &StepRecord<'_>) {
        if self.trace.rows.is_empty() {
            self.trace.diagnostic_names = s.diagnostic_names.to_vec();
            self.trace.lanes = s.observed.iter().map(|o| o.lane).collect();
        }
        self.trace.rows.push(TraceRow {
            step: s.step,
            t: s.t,
            ego: s.ego,
            ego_path: s.ego_path,
            humans: s.humans.to_vec(),
            action: Some(TraceAction {
                control: s.control,
                command: s.command,
                decisions: s.decisions.to_vec(),
                observed: s.observed.iter().map(|o| (o.s, o.v)).collect(),
                planner_seconds: s.planner_seconds,
                fallback: match s.status {
                    PlanStatus::Nominal => None,
                    PlanStatus::Fallback(why) => Some(why.clone()),
                },
                diagnostics: s.diagnostics.to_vec(),
            }),
            gap: s.gap,
        });
    }

    fn on_finish(&mut self, last: &FinalRecord<'_>, summary: &EpisodeSummary) {
        let step = self.trace.rows.last().map_or(0, |r| r.step + 1);
        self.trace.rows.push(TraceRow {
            step,
            t: last.t,
            ego: last.ego,
            ego_path: last.ego_path,
            humans: last.humans.to_vec(),
            action: None,
            gap: last.gap,
        });
        self.trace.summary = Some(summary.clone());
    }
}

fn num(out: &mut String, x: f64) {
    out.push(',');
    if x.is_finite() {
        let _ = write!(out, "{x}");
    }
}

/// A trace as columns: every numeric column (NaN where a cell does not apply) and the fallback
/// reasons. The CSV form and the Parquet traces of `beliefsteer reproduce --traces` are both
/// written from this, so they have the same columns.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceColumns {
    /// Names and values of the numeric columns, in the CSV's order (without `fallback`).
    pub numeric: Vec<(String, Vec<f64>)>,
    /// The planner's fallback reason per row (`None` on nominal steps and the final row).
    pub fallback: Vec<Option<String>>,
}

impl TraceColumns {
    /// Where `fallback` sits among the CSV's columns (after `planner_ms`).
    pub const FALLBACK_POSITION: usize = 16;
}

impl Trace {
    /// The trace as columns (see [`TraceColumns`]).
    pub fn columns(&self) -> TraceColumns {
        let mut names: Vec<String> = [
            "step",
            "t",
            "ego_x",
            "ego_y",
            "ego_heading",
            "ego_v",
            "ego_s",
            "ego_s_dot",
            "ego_d",
            "ego_d_dot",
            "nu_a_s",
            "nu_a_d",
            "cmd_accel",
            "cmd_yaw_rate",
            "gap",
            "planner_ms",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        for i in 0..self.lanes.len() {
            for c in [
                "s",
                "v",
                "x",
                "y",
                "accel",
                "plan_accel",
                "risk",
                "obs_s",
                "obs_v",
            ] {
                names.push(format!("h{i}_{c}"));
            }
        }
        names.extend(self.diagnostic_names.iter().cloned());
        let mut values: Vec<Vec<f64>> = vec![Vec::with_capacity(self.rows.len()); names.len()];
        let mut fallback = Vec::with_capacity(self.rows.len());
        let nan = f64::NAN;
        for r in &self.rows {
            let a = r.action.as_ref();
            let p = r.ego_path;
            let mut row = vec![
                f64::from(r.step),
                r.t,
                r.ego.x,
                r.ego.y,
                r.ego.heading,
                r.ego.v,
                p.s,
                p.s_dot,
                p.d,
                p.d_dot,
                a.map_or(nan, |a| a.control.a_s),
                a.map_or(nan, |a| a.control.a_d),
                a.map_or(nan, |a| a.command.accel),
                a.map_or(nan, |a| a.command.yaw_rate),
                r.gap.unwrap_or(nan),
                a.map_or(nan, |a| 1e3 * a.planner_seconds),
            ];
            for (i, lane) in self.lanes.iter().enumerate() {
                let (hs, hv, x, y) = match r.humans.get(i) {
                    Some(h) => {
                        let pos = lane.point(h.s);
                        (h.s, h.v, pos.x, pos.y)
                    }
                    None => (nan, nan, nan, nan),
                };
                let d = a.and_then(|a| a.decisions.get(i));
                let o = a.and_then(|a| a.observed.get(i));
                row.extend([
                    hs,
                    hv,
                    x,
                    y,
                    d.map_or(nan, |d| d.accel),
                    d.map_or(nan, |d| d.plan_accel),
                    d.map_or(nan, |d| d.perceived_risk),
                    o.map_or(nan, |o| o.0),
                    o.map_or(nan, |o| o.1),
                ]);
            }
            for k in 0..self.diagnostic_names.len() {
                row.push(a.and_then(|a| a.diagnostics.get(k).copied()).unwrap_or(nan));
            }
            for (col, x) in values.iter_mut().zip(row) {
                col.push(x);
            }
            fallback.push(a.and_then(|a| a.fallback.clone()));
        }
        TraceColumns {
            numeric: names.into_iter().zip(values).collect(),
            fallback,
        }
    }

    /// The trace as CSV: one row per state, columns documented in the header; cells that do
    /// not apply (the final row's controls, NaN diagnostics) are empty.
    pub fn to_csv(&self) -> String {
        let cols = self.columns();
        let at = TraceColumns::FALLBACK_POSITION.min(cols.numeric.len());
        let mut header: Vec<&str> = cols.numeric.iter().map(|(n, _)| n.as_str()).collect();
        header.insert(at, "fallback");
        let mut out = header.join(",");
        out.push('\n');
        for (i, why) in cols.fallback.iter().enumerate() {
            let mut line = String::new();
            for (j, (_, col)) in cols.numeric.iter().enumerate() {
                if j == at {
                    fallback_cell(&mut line, why.as_deref());
                }
                if j == 0 {
                    // The step, an integer.
                    let _ = write!(line, "{}", col[i]);
                } else {
                    num(&mut line, col[i]);
                }
            }
            if at == cols.numeric.len() {
                fallback_cell(&mut line, why.as_deref());
            }
            out.push_str(&line);
            out.push('\n');
        }
        out
    }
}

fn fallback_cell(out: &mut String, why: Option<&str>) {
    out.push(',');
    if let Some(why) = why {
        // Reasons are planner-written text: quote them.
        let _ = write!(out, "\"{}\"", why.replace('"', "\"\""));
    }
}
