//! `beliefsteer bench`: throughput.
//!
//! * [`world`] (`bench world`): how fast the world itself runs. Runs `episodes` episodes of a
//!   planner per scenario on the calling thread (one core), and reports episodes and simulated
//!   steps per second (the median of `repeats` timed passes, after one warm-up pass) and the
//!   process's peak resident memory. The world must never be what makes experiments slow.
//! * [`planner_on`] (`bench planner`): planner time per MPC step, and
//!   [`evaluator`] / [`evaluator_on`]: the throughput of the planner's own batch.
//! * [`evaluator_table`] (`bench evaluator`): the evaluators side by side (CPU on one thread and
//!   on all threads, wgpu on every adapter) over sample counts and batch sizes.
//! * [`episodes`] (`bench episodes`): episodes per second of the default reproduction and of a
//!   sweep, through their own runner, on their first trials, and the wall time of each at full
//!   size at that rate.

use beliefsteer::backend::{Backend, BackendError};
use beliefsteer::belief::modes::ModeLibrary;
use beliefsteer::episode::run_episode;
use beliefsteer::experiment::runner::{Job, RunOptions, run_jobs};
use beliefsteer::experiment::sweep::Sweep;
use beliefsteer::planner::PlannerKind;
use beliefsteer::risk::{
    CpuEvaluator, Cvar, Entropy, Evaluator, Request, RequestKey, RiskParams, Snapshot,
};
use beliefsteer::scenario::{Scenario, ScenarioKind};
use beliefsteer::vehicle::{PathControl, PathState};
use indicatif::{ProgressBar, ProgressStyle};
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
            let pass = |p: &mut dyn beliefsteer::planner::Planner| {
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

impl beliefsteer::episode::Recorder for StepTimes {
    fn on_step(&mut self, s: &beliefsteer::episode::StepRecord<'_>) {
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

fn planner_impl(
    kind: ScenarioKind,
    planner: PlannerKind,
    config: &beliefsteer::planner::PlannerConfig,
    backend: &beliefsteer::backend::Backend,
    episodes: u32,
    seed: u64,
) -> PlannerBench {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a one-thread pool");
    pool.install(|| {
        let scenario = Scenario::builtin(kind);
        let mut p = planner.build_on(config, backend);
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

/// The planner's batch of `bench planner`: one request per mode of the shipped library at one
/// merge (or intersection) snapshot, with the evaluator's model.
fn mode_batch(kind: ScenarioKind) -> (CpuEvaluator, Snapshot, Vec<PathControl>) {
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
    (ev, snap, plan)
}

/// One warm-up batch, then `repeats` timed ones (at least one): the batch seconds.
fn time_batches(ev: &dyn Evaluator, requests: &[Request<'_>], repeats: u32) -> Vec<f64> {
    let mut out = Vec::new();
    ev.evaluate(requests, &mut out);
    (0..repeats.max(1))
        .map(|_| {
            let t = Instant::now();
            ev.evaluate(requests, &mut out);
            let dt = t.elapsed().as_secs_f64();
            std::hint::black_box(&out);
            dt
        })
        .collect()
}

/// A CPU evaluator's throughput in sample-steps per second (`backend`: [`Backend::Cpu`] or
/// [`Backend::Reference`]): a batch of one request per mode of the shipped library (S samples
/// over N steps each, CVaR and its gradient, the same keys every batch, as the planner's SCP
/// iterations within a step), timed over `repeats` batches on `threads` threads (0: all
/// cores). Returns (sample-steps per second, median batch seconds).
pub fn evaluator(
    kind: ScenarioKind,
    backend: &Backend,
    threads: usize,
    repeats: u32,
) -> Result<(f64, f64), BackendError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a thread pool");
    pool.install(|| evaluator_on(kind, backend, repeats))
}

/// [`evaluator`]'s batch on `backend` (a CPU evaluator on the current rayon pool, or the wgpu
/// adapter). Returns (sample-steps per second, median batch seconds), or why the backend could
/// not make the evaluator.
pub fn evaluator_on(
    kind: ScenarioKind,
    backend: &Backend,
    repeats: u32,
) -> Result<(f64, f64), BackendError> {
    let (model, snap, plan) = mode_batch(kind);
    let requests = mode_requests(&model, &snap, &plan);
    let sample_steps = (requests.len() * model.params.samples * model.params.horizon) as f64;
    let ev = backend.evaluator(model)?;
    let mut times = time_batches(ev.as_ref(), &requests, repeats);
    let median = quantile(&mut times, 0.5);
    Ok((sample_steps / median, median))
}

fn mode_requests<'a>(
    ev: &CpuEvaluator,
    snap: &'a Snapshot,
    plan: &'a [PathControl],
) -> Vec<Request<'a>> {
    (0..ev.library.num_modes())
        .map(|m| Request {
            snapshot: snap,
            mode: m,
            controls: plan,
            key: RequestKey {
                seed: 0,
                trial: 0,
                step: 0,
                request: m as u32,
            },
            cvar: Cvar::Gradient,
            entropy: Entropy::Off,
        })
        .collect()
}

// ---- bench evaluator (begin) ----

/// The horizon of `bench evaluator`'s requests (the paper's N).
pub const EVALUATOR_BENCH_HORIZON: usize = 30;

/// At most this many distinct snapshots and plans in a `bench evaluator` batch (larger batches
/// cycle through them, each request with its own mode and key).
const DISTINCT_SNAPSHOTS: usize = 1024;

/// Requests of a cell with no timing on its backend yet are first timed on a batch of at most
/// this many (a warm-up and one timed batch) to estimate whether the cell fits the budget.
const CALIBRATION_REQUESTS: usize = 9;

/// What `beliefsteer bench evaluator` measures (see [`evaluator_table`]).
#[derive(Debug, Clone, PartialEq)]
pub struct EvaluatorBenchOptions {
    /// S values (samples per request).
    pub samples: Vec<usize>,
    /// Batch sizes (requests per batch).
    pub requests: Vec<usize>,
    /// Timed batches per cell, after one warm-up batch (at least 1).
    pub repeats: u32,
    /// Cells whose estimated time (warm-up and timed batches) on a backend exceeds this many
    /// seconds are skipped.
    pub budget_s: f64,
    /// Measure the fast CPU evaluator's rows (one thread and all threads).
    pub cpu: bool,
    /// Measure the reference evaluator's rows (one thread and all threads).
    pub reference: bool,
    /// Measure the wgpu rows (every adapter that computes).
    pub wgpu: bool,
    /// Fresh draws (keys new to every batch), cached ones (the same keys every batch), or both.
    pub draws: Vec<Draws>,
}

/// Whether a cell's batches draw new random numbers or repeat the same keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Draws {
    /// Keys new to every batch: nothing can be reused (the planner's first evaluation of a
    /// step).
    Fresh,
    /// The same keys every batch (the planner's later SCP iterations within a step): the
    /// reference keeps the draws of its most recent keys (a few MiB) and reuses them; the fast
    /// evaluator and the shaders draw again.
    Cached,
}

impl Draws {
    pub fn name(self) -> &'static str {
        match self {
            Self::Fresh => "fresh",
            Self::Cached => "cached",
        }
    }
}

impl Default for EvaluatorBenchOptions {
    fn default() -> Self {
        Self {
            samples: vec![100, 1000, 10_000],
            requests: vec![9, 900, 90_000],
            repeats: 3,
            budget_s: 20.0,
            cpu: true,
            reference: true,
            wgpu: true,
            draws: vec![Draws::Fresh, Draws::Cached],
        }
    }
}

/// One cell of `bench evaluator`: a backend (and device) at S samples and a batch size.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvaluatorBenchRow {
    /// `cpu`, `reference` or `wgpu`.
    pub backend: String,
    /// `1 thread`, `2 threads`, or the adapter's name, type and API.
    pub device: String,
    /// The CPU rows' rayon pool size.
    pub threads: Option<usize>,
    /// The wgpu rows' adapter (its index in `beliefsteer gpu-info`).
    pub adapter: Option<usize>,
    /// S.
    pub samples: usize,
    /// Requests per batch.
    pub requests: usize,
    /// N, steps per rollout.
    pub horizon: usize,
    /// `fresh` or `cached` ([`Draws`]).
    pub draws: Draws,
    /// Timed batches (after one warm-up batch); 0 when skipped.
    pub batches: u32,
    /// `requests x samples x horizon` over the median batch time (None when skipped).
    pub sample_steps_per_second: Option<f64>,
    /// The median batch wall time in milliseconds (None when skipped).
    pub ms_per_batch: Option<f64>,
    /// This row's sample-steps per second over the reference's in the same cell, on as many
    /// threads (the wgpu rows: over the reference on all threads).
    pub ratio_vs_reference: Option<f64>,
    /// The time the cell was estimated to take (warm-up and timed batches), from the fastest
    /// rate measured so far on the same device (None for the first cell).
    pub estimated_s: Option<f64>,
    /// Why the cell was not measured (`over budget`, or the backend's error).
    pub skipped: Option<String>,
}

/// The result of [`evaluator_table`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvaluatorBench {
    /// Whose snapshots the requests hold.
    pub scenario: String,
    pub horizon: usize,
    pub repeats: u32,
    pub budget_s: f64,
    /// Threads of the all-threads CPU rows (rayon's global pool).
    pub cpu_threads: usize,
    /// The fast CPU evaluator's instruction set (`avx2`, `sse2`, `neon` or `scalar`).
    pub cpu_isa: String,
    /// Rows by device (CPU one thread, CPU all threads, then each adapter), then S, then
    /// requests.
    pub rows: Vec<EvaluatorBenchRow>,
}

/// A batch's snapshots and plans: varied merge snapshots (ego ahead of or beside the human on
/// the ramp, speeds, lateral progress, beliefs) and smooth varied plans.
struct Workload {
    snapshots: Vec<Snapshot>,
    plans: Vec<Vec<PathControl>>,
    modes: usize,
}

impl Workload {
    fn new(library: &ModeLibrary, distinct: usize, horizon: usize) -> Self {
        let nm = library.num_modes();
        let shape = library.shape();
        // Low-discrepancy fractions (additive recurrences with irrational steps).
        let frac = |j: usize, a: f64| (j as f64 * a).fract();
        let snapshots = (0..distinct)
            .map(|j| {
                let (u1, u2, u3, u4) = (
                    frac(j, 0.618_033_988_7),
                    frac(j, 0.754_877_666_2),
                    frac(j, 0.569_840_290_9),
                    frac(j, 0.826_031_357_7),
                );
                let human_v = 8.5 + 3.0 * u2;
                let pi_raw = [1.0 + u1, 1.0 + u3, 1.0 + u4];
                let pi_sum: f64 = pi_raw.iter().sum();
                let mut w = Vec::with_capacity(nm);
                let mut k0 = 0;
                for &k in &shape {
                    let raw: Vec<f64> = (0..k).map(|i| 1.0 + frac(j + 7 * (k0 + i), 0.5)).collect();
                    let sum: f64 = raw.iter().sum();
                    w.extend(raw.iter().map(|x| x / sum));
                    k0 += k;
                }
                Snapshot {
                    ego: PathState {
                        s: -16.0 + 8.0 * u1,
                        s_dot: 7.5 + 2.5 * u3,
                        d: 1.5 * u4,
                        d_dot: 0.6 * u2,
                    },
                    human_s: -18.0 + 8.0 * u3,
                    human_v,
                    human_v_ref: human_v - 0.5 + u1,
                    pi: pi_raw
                        .iter()
                        .take(shape.len())
                        .map(|x| x / pi_sum)
                        .collect(),
                    w,
                    filters: library.filters_init(human_v, human_v, 0.01),
                }
            })
            .collect::<Vec<_>>();
        let plans = (0..distinct)
            .map(|j| {
                let phase = j as f64 * 0.7;
                (0..horizon)
                    .map(|t| {
                        let x = 0.25 * t as f64 + phase;
                        PathControl {
                            a_s: 0.4 + 0.8 * x.sin(),
                            a_d: 0.3 * (0.5 * x).cos(),
                        }
                    })
                    .collect()
            })
            .collect();
        Self {
            snapshots,
            plans,
            modes: nm,
        }
    }

    /// `count` CVaR requests with keys distinct per request, and fresh per `run` (a cell or a
    /// calibration) and `batch` (so every batch draws its numbers, like the planner's first
    /// evaluation of a step, and no batch finds another's draws cached).
    fn requests(&self, count: usize, run: u64, batch: u32) -> Vec<Request<'_>> {
        self.requests_keyed(count, run, batch)
    }

    /// [`Self::requests`] with the keys of `draws`: fresh per batch, or batch 0's every time.
    fn requests_for(&self, count: usize, run: u64, batch: u32, draws: Draws) -> Vec<Request<'_>> {
        match draws {
            Draws::Fresh => self.requests_keyed(count, run, batch),
            Draws::Cached => self.requests_keyed(count, run, 0),
        }
    }

    fn requests_keyed(&self, count: usize, run: u64, batch: u32) -> Vec<Request<'_>> {
        let n = self.snapshots.len();
        (0..count)
            .map(|j| Request {
                snapshot: &self.snapshots[j % n],
                mode: j % self.modes,
                controls: &self.plans[j % n],
                key: RequestKey {
                    seed: run,
                    trial: 0,
                    step: batch,
                    request: j as u32,
                },
                cvar: Cvar::Gradient,
                entropy: Entropy::Off,
            })
            .collect()
    }
}

/// A device `bench evaluator` measures on.
struct BenchDevice {
    backend: Backend,
    device: String,
    threads: Option<usize>,
    adapter: Option<usize>,
    /// The CPU rows' pool.
    pool: Option<rayon::ThreadPool>,
    /// Why the device cannot be measured.
    error: Option<String>,
}

impl BenchDevice {
    /// A CPU evaluator (`backend`: [`Backend::Cpu`] or [`Backend::Reference`]) on `threads`.
    fn cpu(backend: Backend, threads: usize) -> Self {
        let device = if threads == 1 {
            "1 thread".to_string()
        } else {
            format!("{threads} threads")
        };
        let (pool, error) = match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
            Ok(p) => (Some(p), None),
            Err(e) => (
                None,
                Some(format!("cannot make a {threads}-thread pool: {e}")),
            ),
        };
        Self {
            backend,
            device,
            threads: Some(threads),
            adapter: None,
            pool,
            error,
        }
    }

    fn wgpu(report: &beliefsteer::gpu::AdapterReport) -> Self {
        let fallback = format!(
            "{} ({}, {})",
            report.name, report.device_type, report.backend
        );
        let (backend, device, error) = match beliefsteer::gpu::GpuContext::with_index(report.index)
        {
            Ok(ctx) => {
                let d = ctx.describe();
                (Backend::Wgpu(ctx), d, None)
            }
            Err(e) => (
                Backend::Reference,
                fallback,
                Some(format!("backend `wgpu`: {e}")),
            ),
        };
        Self {
            backend,
            device,
            threads: None,
            adapter: Some(report.index),
            pool: None,
            error,
        }
    }

    fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        match &self.pool {
            Some(p) => p.install(f),
            None => f(),
        }
    }
}

/// `beliefsteer bench evaluator`: the evaluators' throughput side by side, in sample-steps per
/// second (`requests x S x N` over the median wall time of `repeats` batches after one warm-up
/// batch), for the fast CPU evaluator and the reference, each on one thread and on all threads,
/// and the wgpu evaluator on every adapter that computes, over fresh and cached draws
/// ([`Draws`]), every S in `options.samples` and every batch size in `options.requests`, with
/// each row's ratio to the reference in the same cell.
///
/// Requests are CVaR requests (with the gradient, no entropy) of the merge, horizon 30, over
/// the shipped mode library, with varied snapshots and plans (up to 1024 distinct ones, cycled
/// in larger batches) and keys distinct per request and fresh per batch (no batch reuses
/// another's draws). On each device the cells run from the least work up; a cell whose
/// estimated time (its warm-up and timed batches at the fastest rate measured so far on that
/// device) exceeds `options.budget_s` is skipped and reported as over budget. `progress` is
/// told each row as it is finished. A device that cannot be had gives rows that say why.
pub fn evaluator_table(
    options: &EvaluatorBenchOptions,
    progress: &mut dyn FnMut(&EvaluatorBenchRow),
) -> EvaluatorBench {
    let horizon = EVALUATOR_BENCH_HORIZON;
    let repeats = options.repeats.max(1);
    let mut samples = options.samples.clone();
    samples.sort_unstable();
    samples.dedup();
    let mut counts = options.requests.clone();
    counts.sort_unstable();
    counts.dedup();
    let cpu_threads = rayon::current_num_threads().max(1);
    let mut devices = Vec::new();
    for (on, backend) in [
        (options.cpu, Backend::Cpu),
        (options.reference, Backend::Reference),
    ] {
        if on {
            devices.push(BenchDevice::cpu(backend.clone(), 1));
            if cpu_threads > 1 {
                devices.push(BenchDevice::cpu(backend, cpu_threads));
            }
        }
    }
    let mut draws = options.draws.clone();
    draws.sort_unstable();
    draws.dedup();
    if options.wgpu {
        for r in beliefsteer::gpu::adapters().iter().filter(|r| r.compute) {
            devices.push(BenchDevice::wgpu(r));
        }
    }
    let scenario = Scenario::builtin(ScenarioKind::MERGE);
    let library = ModeLibrary::builtin();
    let largest = counts.last().copied().unwrap_or(0);
    let workload = Workload::new(&library, largest.clamp(1, DISTINCT_SNAPSHOTS), horizon);
    let model = |s: usize| {
        let params = RiskParams {
            samples: s,
            horizon,
            ..RiskParams::default()
        };
        CpuEvaluator::for_scenario(&scenario, params, library.clone(), 0.95)
    };
    // Each device's cells, least work first (fresh draws before cached).
    let mut cells: Vec<(Draws, usize, usize)> = Vec::new();
    for &d in &draws {
        for &s in &samples {
            cells.extend(counts.iter().map(|&r| (d, s, r)));
        }
    }
    cells.sort_by_key(|&(d, s, r)| (s.saturating_mul(r), s, d));
    let mut rows = Vec::new();
    // Every cell and calibration draws under its own seed.
    let mut run: u64 = 0;
    for (order, dev) in devices.iter().enumerate() {
        // The fastest rate measured on this device (sample-steps per second).
        let mut best: Option<f64> = None;
        for &(draws, s, count) in &cells {
            let work = (count * s * horizon) as f64;
            let mut row = EvaluatorBenchRow {
                backend: dev.backend.name().into(),
                device: dev.device.clone(),
                threads: dev.threads,
                adapter: dev.adapter,
                samples: s,
                requests: count,
                horizon,
                draws,
                batches: 0,
                sample_steps_per_second: None,
                ms_per_batch: None,
                ratio_vs_reference: None,
                estimated_s: None,
                skipped: None,
            };
            if let Some(e) = &dev.error {
                row.backend = if dev.adapter.is_some() {
                    "wgpu"
                } else {
                    dev.backend.name()
                }
                .into();
                row.skipped = Some(e.clone());
                progress(&row);
                rows.push((order, row));
                continue;
            }
            let ev = match dev.backend.evaluator(model(s)) {
                Ok(ev) => ev,
                Err(e) => {
                    row.skipped = Some(e.to_string());
                    progress(&row);
                    rows.push((order, row));
                    continue;
                }
            };
            if best.is_none() && count > CALIBRATION_REQUESTS {
                let n = CALIBRATION_REQUESTS;
                run += 1;
                let secs = dev.install(|| {
                    let mut out = Vec::new();
                    ev.evaluate(&workload.requests(n, run, 0), &mut out);
                    let reqs = workload.requests(n, run, 1);
                    let t = Instant::now();
                    ev.evaluate(&reqs, &mut out);
                    t.elapsed().as_secs_f64()
                });
                best = Some((n * s * horizon) as f64 / secs.max(1e-9));
            }
            if let Some(rate) = best {
                let estimate = f64::from(repeats + 1) * work / rate;
                row.estimated_s = Some(estimate);
                if estimate > options.budget_s {
                    row.skipped = Some("over budget".into());
                    progress(&row);
                    rows.push((order, row));
                    continue;
                }
            }
            run += 1;
            let mut times = dev.install(|| {
                let mut out = Vec::new();
                ev.evaluate(&workload.requests(count, run, 0), &mut out);
                (1..=repeats)
                    .map(|b| {
                        let reqs = workload.requests_for(count, run, b, draws);
                        let t = Instant::now();
                        ev.evaluate(&reqs, &mut out);
                        let dt = t.elapsed().as_secs_f64();
                        std::hint::black_box(&out);
                        dt
                    })
                    .collect::<Vec<f64>>()
            });
            let median = quantile(&mut times, 0.5).max(1e-12);
            let rate = work / median;
            best = Some(best.map_or(rate, |b| b.max(rate)));
            row.batches = repeats;
            row.sample_steps_per_second = Some(rate);
            row.ms_per_batch = Some(1e3 * median);
            progress(&row);
            rows.push((order, row));
        }
    }
    rows.sort_by_key(|(order, r)| (r.draws, *order, r.samples, r.requests));
    let mut rows: Vec<EvaluatorBenchRow> = rows.into_iter().map(|(_, r)| r).collect();
    // The reference's rate per (draws, threads, S, requests).
    let reference: Vec<(Draws, usize, usize, usize, f64)> = rows
        .iter()
        .filter(|r| r.backend == "reference")
        .filter_map(|r| {
            Some((
                r.draws,
                r.threads?,
                r.samples,
                r.requests,
                r.sample_steps_per_second?,
            ))
        })
        .collect();
    for r in &mut rows {
        let threads = r.threads.unwrap_or(cpu_threads);
        let base = reference
            .iter()
            .find(|(d, t, s, n, _)| {
                *d == r.draws && *t == threads && *s == r.samples && *n == r.requests
            })
            .map(|x| x.4);
        r.ratio_vs_reference = match (r.sample_steps_per_second, base) {
            (Some(x), Some(b)) if b > 0.0 => Some(x / b),
            _ => None,
        };
    }
    EvaluatorBench {
        scenario: ScenarioKind::MERGE.name().into(),
        horizon,
        repeats,
        budget_s: options.budget_s,
        cpu_threads,
        cpu_isa: beliefsteer::risk::fast::Isa::detect().name().into(),
        rows,
    }
}

impl EvaluatorBench {
    /// The table as Markdown (one row per device, S and batch size).
    pub fn to_markdown(&self) -> String {
        let mut t = String::from(
            "| draws | backend | device | S | requests | sample-steps/s | ms per batch | vs reference |\n\
             |---|---|---|---:|---:|---:|---:|---:|\n",
        );
        for r in &self.rows {
            let (rate, ms, ratio) = match (&r.skipped, r.sample_steps_per_second) {
                (Some(why), _) => {
                    let why = match r.estimated_s {
                        Some(e) if why == "over budget" => {
                            format!("skipped: over budget (est. {e:.0} s)")
                        }
                        _ => format!("skipped: {why}"),
                    };
                    (why, "-".to_string(), "-".to_string())
                }
                (None, Some(x)) => (
                    format!("{x:.3e}"),
                    r.ms_per_batch
                        .map_or("-".to_string(), |m| format!("{m:.2}")),
                    r.ratio_vs_reference
                        .map_or("-".to_string(), |q| format!("{q:.2}")),
                ),
                (None, None) => ("-".into(), "-".into(), "-".into()),
            };
            t.push_str(&format!(
                "| {} | {} | {} | {} | {} | {rate} | {ms} | {ratio} |\n",
                r.draws.name(),
                r.backend,
                r.device,
                r.samples,
                r.requests
            ));
        }
        t
    }
}

// ---- bench evaluator (end) ----

/// [`planner`] with the planner evaluating on `backend` (the one-thread pool still bounds the
/// CPU work around it).
pub fn planner_on(
    kind: ScenarioKind,
    planner: PlannerKind,
    config: &beliefsteer::planner::PlannerConfig,
    backend: &beliefsteer::backend::Backend,
    episodes: u32,
    seed: u64,
) -> PlannerBench {
    planner_impl(kind, planner, config, backend, episodes, seed)
}

// ---- bench episodes ----

/// One timed run of [`episodes`]: which experiment, how much of it was timed, and the projection
/// to its full size.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodesBenchRow {
    /// `reproduce`, or `sweep NAME`.
    pub run: String,
    /// What each trial ran (`7 planners x 2 scenarios`, `20 points x 2 scenarios x 1 planner`).
    pub shape: String,
    /// Trials timed per cell of that shape (the first ones of the experiment seed).
    pub trials: u32,
    pub episodes: usize,
    pub seconds: f64,
    pub episodes_per_second: f64,
    pub success_rate: f64,
    /// Trials per cell at full size, and the episodes they make.
    pub full_trials: u32,
    pub full_episodes: u64,
    /// `full_episodes / episodes_per_second`.
    pub projected_seconds: f64,
}

/// Times `jobs` through [`run_jobs`], the runner of `reproduce` and `sweep` (B = `options.batch`
/// episodes at a time on `backend`; on the CPU, on the current rayon pool), with a progress bar
/// on standard error. Returns the wall time and the successes. Nothing is written.
pub fn episodes(
    jobs: &[Job],
    backend: &Backend,
    options: &RunOptions,
    label: &str,
) -> (f64, usize) {
    let bar = ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} episodes, {elapsed} elapsed, ETA {eta}",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );
    bar.set_prefix(label.to_string());
    let mut ok = 0usize;
    let started = Instant::now();
    run_jobs(jobs, backend, options, |_, record, _| {
        ok += usize::from(record.success);
        bar.inc(1);
    });
    let seconds = started.elapsed().as_secs_f64();
    bar.finish_and_clear();
    (seconds, ok)
}

/// The jobs of a reproduction: every scenario and planner on trials `0..trials` of `seed`,
/// interleaved as `reproduce` runs them (by scenario, then trial).
pub fn reproduce_jobs(
    scenarios: &[ScenarioKind],
    planners: &[PlannerKind],
    trials: u32,
    seed: u64,
) -> Vec<Job> {
    let mut jobs = Vec::new();
    for &scenario in scenarios {
        for &planner in planners {
            for trial in 0..trials {
                jobs.push(Job {
                    scenario,
                    planner,
                    seed,
                    trial,
                    point: 0,
                });
            }
        }
    }
    jobs.sort_by_key(|j| (j.scenario, j.trial, j.planner.name()));
    jobs
}

/// The jobs of `sweep` on its trials `0..trials`, in the order `sweep` runs them, and its run
/// options.
pub fn sweep_jobs(sweep: &Sweep, trials: u32, batch: usize) -> (Vec<Job>, RunOptions) {
    let mut jobs = sweep.jobs(trials);
    Sweep::trial_major(&mut jobs);
    (jobs, sweep.run_options(batch))
}

impl EpisodesBenchRow {
    /// The row of a timed run (`cells` trials-wide cells of the experiment's shape).
    pub fn new(
        run: String,
        shape: String,
        trials: u32,
        full_trials: u32,
        cells: u64,
        (seconds, ok): (f64, usize),
    ) -> Self {
        let episodes = cells as usize * trials as usize;
        let rate = episodes as f64 / seconds.max(1e-9);
        let full_episodes = cells * u64::from(full_trials);
        Self {
            run,
            shape,
            trials,
            episodes,
            seconds,
            episodes_per_second: rate,
            success_rate: ok as f64 / episodes.max(1) as f64,
            full_trials,
            full_episodes,
            projected_seconds: full_episodes as f64 / rate,
        }
    }
}
