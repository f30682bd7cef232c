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

/// `beliefsteer bench planner`: per-step planner time of a planner on one core, with the split
/// between evaluation and QP solving that `ours` reports in its diagnostics.
#[derive(Debug, Clone, Serialize)]
pub struct PlannerBench {
    pub scenario: String,
    pub planner: String,
    pub episodes: u32,
    pub steps: usize,
    pub median_ms: f64,
    pub p95_ms: f64,
    pub max_ms: f64,
    pub median_eval_ms: f64,
    pub median_qp_ms: f64,
    pub success_rate: f64,
}

struct StepTimes {
    total: Vec<f64>,
    eval: Vec<f64>,
    qp: Vec<f64>,
    eval_col: Option<usize>,
    qp_col: Option<usize>,
}

impl crate::sim::Recorder for StepTimes {
    fn on_step(&mut self, s: &crate::sim::StepRecord<'_>) {
        if self.eval_col.is_none() {
            self.eval_col = s.diagnostic_names.iter().position(|n| n == "eval_ms");
            self.qp_col = s.diagnostic_names.iter().position(|n| n == "qp_ms");
        }
        self.total.push(1e3 * s.planner_seconds);
        if let Some(k) = self.eval_col {
            self.eval.push(s.diagnostics[k]);
        }
        if let Some(k) = self.qp_col {
            self.qp.push(s.diagnostics[k]);
        }
    }
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Runs `episodes` episodes on a one-thread pool and reports the per-step figures.
pub fn planner(
    kind: ScenarioKind,
    planner: PlannerKind,
    config: &crate::planner::PlannerConfig,
    episodes: u32,
    seed: u64,
) -> PlannerBench {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a one-thread pool");
    pool.install(|| {
        let scenario = Scenario::builtin(kind);
        let mut p = planner.build_with(config);
        let mut times = StepTimes {
            total: Vec::new(),
            eval: Vec::new(),
            qp: Vec::new(),
            eval_col: None,
            qp_col: None,
        };
        let mut ok = 0u32;
        for trial in 0..episodes {
            let s = run_episode(&scenario, p.as_mut(), seed, trial, &mut [&mut times]);
            ok += u32::from(s.metrics.success);
        }
        let steps = times.total.len();
        PlannerBench {
            scenario: kind.name().into(),
            planner: planner.name().into(),
            episodes,
            steps,
            median_ms: quantile(&mut times.total, 0.5),
            p95_ms: quantile(&mut times.total, 0.95),
            max_ms: quantile(&mut times.total, 1.0),
            median_eval_ms: quantile(&mut times.eval, 0.5),
            median_qp_ms: quantile(&mut times.qp, 0.5),
            success_rate: f64::from(ok) / f64::from(episodes.max(1)),
        }
    })
}

/// CPU evaluator throughput in sample-steps per second: a batch of one request per mode of the
/// shipped library (S samples over N steps each, CVaR and its gradient), timed over `repeats`
/// batches on `threads` threads (0: all cores). Returns (sample-steps per second, median batch
/// seconds).
pub fn evaluator(kind: ScenarioKind, threads: usize, repeats: u32) -> (f64, f64) {
    use crate::human::modes::ModeLibrary;
    use crate::risk::{CpuEvaluator, Evaluator, Request, RequestKey, RiskParams, Snapshot};
    use crate::sim::vehicle::{PathControl, PathState};
    let sc = Scenario::builtin(kind);
    let library = ModeLibrary::builtin();
    let params = RiskParams::default();
    let ev = CpuEvaluator::for_scenario(&sc, params, library.clone(), 0.95);
    let nm = library.num_modes();
    let snap = Snapshot {
        ego: PathState {
            s: -10.0,
            s_dot: 9.0,
            d: 0.5,
            d_dot: 0.4,
        },
        human_s: -14.0,
        human_v: 10.0,
        human_v_ref: 10.0,
        pi: vec![1.0 / 3.0; 3],
        w: vec![1.0 / 3.0; nm],
        filters: library.filters_init(10.0, 10.0, 0.01),
    };
    let plan: Vec<PathControl> = (0..params.horizon)
        .map(|_| PathControl { a_s: 0.5, a_d: 0.3 })
        .collect();
    let requests: Vec<Request<'_>> = (0..nm)
        .map(|m| Request {
            snapshot: &snap,
            mode: m,
            controls: &plan,
            key: RequestKey {
                seed: 0,
                trial: 0,
                step: 0,
                request: m as u32,
            },
            cvar: true,
            entropy: false,
        })
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a thread pool");
    let mut out = Vec::new();
    let mut times: Vec<f64> = pool.install(|| {
        ev.evaluate(&requests, &mut out);
        (0..repeats.max(1))
            .map(|_| {
                let t = Instant::now();
                ev.evaluate(&requests, &mut out);
                t.elapsed().as_secs_f64()
            })
            .collect()
    });
    let median = quantile(&mut times, 0.5);
    let sample_steps = (nm * params.samples * params.horizon) as f64;
    (sample_steps / median, median)
}
