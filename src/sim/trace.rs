//! The per-step trace recorder and its CSV form.

use crate::human::cei::CeiDecision;
use crate::planner::PlanStatus;
use crate::sim::episode::{EpisodeSummary, FinalRecord, Recorder, StepRecord};
use crate::sim::vehicle::{EgoState, HumanState, Lane, PathControl, PathState, UnicycleCommand};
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

impl Trace {
    /// The trace as CSV: one row per state, columns documented in the header; cells that do
    /// not apply (the final row's controls, NaN diagnostics) are empty.
    pub fn to_csv(&self) -> String {
        let nh = self.lanes.len();
        let mut out = String::from(
            "step,t,ego_x,ego_y,ego_heading,ego_v,ego_s,ego_s_dot,ego_d,ego_d_dot,\
             nu_a_s,nu_a_d,cmd_accel,cmd_yaw_rate,gap,planner_ms,fallback",
        );
        for i in 0..nh {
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
                let _ = write!(out, ",h{i}_{c}");
            }
        }
        for d in &self.diagnostic_names {
            let _ = write!(out, ",{d}");
        }
        out.push('\n');
        for r in &self.rows {
            let _ = write!(out, "{}", r.step);
            for x in [r.t, r.ego.x, r.ego.y, r.ego.heading, r.ego.v] {
                num(&mut out, x);
            }
            let p = r.ego_path;
            for x in [p.s, p.s_dot, p.d, p.d_dot] {
                num(&mut out, x);
            }
            let a = r.action.as_ref();
            let nan = f64::NAN;
            num(&mut out, a.map_or(nan, |a| a.control.a_s));
            num(&mut out, a.map_or(nan, |a| a.control.a_d));
            num(&mut out, a.map_or(nan, |a| a.command.accel));
            num(&mut out, a.map_or(nan, |a| a.command.yaw_rate));
            num(&mut out, r.gap.unwrap_or(nan));
            num(&mut out, a.map_or(nan, |a| 1e3 * a.planner_seconds));
            out.push(',');
            if let Some(why) = a.and_then(|a| a.fallback.as_deref()) {
                // Reasons are planner-written text: quote them.
                let _ = write!(out, "\"{}\"", why.replace('"', "\"\""));
            }
            for (i, (h, lane)) in r.humans.iter().zip(&self.lanes).enumerate() {
                let pos = lane.point(h.s);
                for x in [h.s, h.v, pos.x, pos.y] {
                    num(&mut out, x);
                }
                let d = a.and_then(|a| a.decisions.get(i));
                num(&mut out, d.map_or(nan, |d| d.accel));
                num(&mut out, d.map_or(nan, |d| d.plan_accel));
                num(&mut out, d.map_or(nan, |d| d.perceived_risk));
                let o = a.and_then(|a| a.observed.get(i));
                num(&mut out, o.map_or(nan, |o| o.0));
                num(&mut out, o.map_or(nan, |o| o.1));
            }
            for k in 0..self.diagnostic_names.len() {
                num(
                    &mut out,
                    a.and_then(|a| a.diagnostics.get(k).copied()).unwrap_or(nan),
                );
            }
            out.push('\n');
        }
        out
    }
}
