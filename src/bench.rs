//! `beliefsteer bench world`: how fast the world itself runs.
//!
//! Runs `episodes` episodes of a planner per scenario on the calling thread (one core), and
//! reports episodes and simulated steps per second (the median of `repeats` timed passes, after
//! one warm-up pass) and the process's peak resident memory. The world must never be what makes
//! experiments slow.

use crate::planner::PlannerKind;
use crate::scenario::{Scenario, ScenarioKind};
use crate::sim::run_episode;
use serde::Serialize;
use std::time::Instant;

/// One scenario's throughput.
#[derive(Debug, Clone, Serialize)]
pub struct WorldBenchRow {
    pub scenario: String,
    pub planner: String,
    pub episodes: u32,
    pub steps: u64,
    /// Median over the timed passes.
    pub seconds: f64,
    pub episodes_per_second: f64,
    pub steps_per_second: f64,
    pub success_rate: f64,
}

/// Runs the benchmark (see the module docs).
pub fn world(
    scenarios: &[ScenarioKind],
    planner: PlannerKind,
    episodes: u32,
    repeats: u32,
    seed: u64,
) -> Vec<WorldBenchRow> {
    scenarios
        .iter()
        .map(|&kind| {
            let scenario = Scenario::builtin(kind);
            let mut p = planner.build();
            let pass = |p: &mut dyn crate::planner::Planner| {
                let started = Instant::now();
                let (mut steps, mut ok) = (0u64, 0u32);
                for trial in 0..episodes {
                    let s = run_episode(&scenario, p, seed, trial, &mut []);
                    steps += u64::from(s.metrics.steps);
                    ok += u32::from(s.metrics.success);
                }
                (started.elapsed().as_secs_f64(), steps, ok)
            };
            pass(p.as_mut());
            let mut times = Vec::new();
            let (mut steps, mut ok) = (0, 0);
            for _ in 0..repeats.max(1) {
                let (t, s, o) = pass(p.as_mut());
                times.push(t);
                (steps, ok) = (s, o);
            }
            times.sort_by(f64::total_cmp);
            let seconds = times[times.len() / 2];
            WorldBenchRow {
                scenario: kind.name().into(),
                planner: planner.name().into(),
                episodes,
                steps,
                seconds,
                episodes_per_second: f64::from(episodes) / seconds,
                steps_per_second: steps as f64 / seconds,
                success_rate: f64::from(ok) / f64::from(episodes.max(1)),
            }
        })
        .collect()
}

/// Peak resident set size of this process in MiB (Linux `VmHWM`), if known.
pub fn peak_memory_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}
