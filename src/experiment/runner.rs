//! The batched experiment runner: many episodes in lockstep, their evaluation requests in one
//! batch.
//!
//! `B` episode threads each take the next job (scenario, planner, trial) from a shared list and
//! run it. Every planner's evaluator is a client of one [`Lockstep`] batcher: a call to
//! `evaluate` hands the requests over and blocks; when every episode in flight is blocked there
//! (or has finished), the last one to arrive evaluates everything handed over, grouped by model
//! (one batch per distinct evaluator model: one GPU dispatch for all the episodes of a scenario
//! and planner), and wakes the others with their results. Between evaluations the episodes'
//! own work (belief updates, steering QPs, the world step) runs in parallel on their threads.
//! On the CPU backend batching gains nothing, so there the episodes run as tasks of the rayon
//! pool instead, as many at once as it has threads, each evaluating on its own (see
//! [`run_jobs`]).
//!
//! **Determinism.** Each trial's initial condition and noise derive from the experiment seed and
//! the trial index only, and each request's evaluation depends on the request only (never on the
//! batch it went in: `tests/gpu.rs` and `tests/risk.rs` check this bit for bit), so a record
//! never depends on `B`, on the thread count or on which jobs ran together
//! (`tests/runner.rs` compares B = 1 with B = 8, on one and two threads). Across backends
//! records agree within the f32 tolerance of the wgpu evaluator.

use crate::backend::{Backend, BackendError};
use crate::planner::{PlannerConfig, PlannerKind};
use crate::risk::{CpuEvaluator, Evaluation, Evaluator, Request, RequestKey, Snapshot};
use crate::scenario::{Scenario, ScenarioKind};
use crate::sim::episode::{FinalRecord, StepRecord};
use crate::sim::trace::{Trace, TraceRecorder};
use crate::sim::vehicle::PathControl;
use crate::sim::{EpisodeSummary, Recorder, run_episode};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};

/// One episode to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Job {
    pub scenario: ScenarioKind,
    pub planner: PlannerKind,
    pub seed: u64,
    pub trial: u32,
    /// Which of [`RunOptions::configs`] the planner is built from (a sweep's point; 0 when
    /// there is one configuration).
    pub point: u32,
}

/// Everything recorded about one episode: one row of the per-episode records.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpisodeRecord {
    pub scenario: String,
    pub planner: String,
    pub seed: u64,
    pub trial: u32,
    /// The interacting human's true type (the ego never saw it).
    pub human_type: String,
    pub success: bool,
    /// `success`, `collision`, `ramp_end` or `time_limit`.
    pub outcome: String,
    /// Time to merge or cross (s); `None` when the maneuver never completed.
    pub time_to_complete: Option<f64>,
    /// Minimum bumper-to-bumper gap to the interacting vehicle (m).
    pub min_gap: Option<f64>,
    pub mean_velocity: f64,
    pub mean_abs_long_jerk: f64,
    pub mean_abs_angular_jerk: f64,
    /// Planner wall time per step (ms): mean and largest.
    pub planner_ms_mean: f64,
    pub planner_ms_max: f64,
    pub steps: u32,
    /// Steps on which the planner fell back to a safe action.
    pub fallback_steps: u32,
    /// QP solves that failed over the episode (from the planner's `qp_failures` diagnostic).
    pub qp_failures: u32,
    pub duration: f64,
    /// The intent belief at the last planning step (the planner's `pi_*` diagnostics), with the
    /// intents' names; empty for planners without a belief.
    pub final_belief: Vec<f64>,
    pub belief_intents: Vec<String>,
    /// The belief's entropy at the last planning step (NaN without a belief).
    pub final_entropy: f64,
    /// The evaluator backend the episode ran on (`cpu`, `wgpu`; `none` for planners that do not
    /// evaluate).
    pub backend: String,
}

impl EpisodeRecord {
    /// The columns that are a pure function of the job (everything but timing and backend):
    /// what must agree between runs, batch sizes and thread counts.
    pub fn outcome_key(&self) -> impl PartialEq + std::fmt::Debug + '_ {
        (
            (
                &self.scenario,
                &self.planner,
                self.seed,
                self.trial,
                &self.human_type,
            ),
            (
                self.success,
                &self.outcome,
                self.steps,
                self.fallback_steps,
                self.qp_failures,
            ),
            (
                self.time_to_complete.map(f64::to_bits),
                self.min_gap.map(f64::to_bits),
                self.mean_velocity.to_bits(),
                self.mean_abs_long_jerk.to_bits(),
                self.mean_abs_angular_jerk.to_bits(),
                self.duration.to_bits(),
            ),
            (
                self.final_belief
                    .iter()
                    .map(|x| x.to_bits())
                    .collect::<Vec<_>>(),
                self.final_entropy.to_bits(),
            ),
        )
    }
}

/// Collects what the record needs from the planner's diagnostics.
#[derive(Debug, Default)]
struct Collector {
    qp_failures: u32,
    belief: Vec<f64>,
    intents: Vec<String>,
    entropy: f64,
}

impl Recorder for Collector {
    fn on_step(&mut self, s: &StepRecord<'_>) {
        let names = s.diagnostic_names;
        let d = s.diagnostics;
        self.belief.clear();
        self.intents.clear();
        self.entropy = f64::NAN;
        for (n, v) in names.iter().zip(d) {
            if let Some(intent) = n.strip_prefix("pi_") {
                self.belief.push(*v);
                self.intents.push(intent.to_string());
            } else if n == "entropy" {
                self.entropy = *v;
            } else if n == "qp_failures" && v.is_finite() && *v > 0.0 {
                self.qp_failures += *v as u32;
            }
        }
    }

    fn on_finish(&mut self, _last: &FinalRecord<'_>, _summary: &EpisodeSummary) {}
}

/// Runs one job on `backend` and returns its record (and, through `extra`, any other recorders).
pub fn run_job(
    job: &Job,
    scenario: &Scenario,
    config: &PlannerConfig,
    backend: &Backend,
    extra: &mut [&mut dyn Recorder],
) -> EpisodeRecord {
    let mut planner = job.planner.build_on(config, backend);
    let mut collector = Collector {
        entropy: f64::NAN,
        ..Collector::default()
    };
    let summary = {
        let mut recorders: Vec<&mut dyn Recorder> = vec![&mut collector];
        for r in extra.iter_mut() {
            recorders.push(&mut **r);
        }
        run_episode(
            scenario,
            planner.as_mut(),
            job.seed,
            job.trial,
            &mut recorders,
        )
    };
    let m = &summary.metrics;
    EpisodeRecord {
        scenario: summary.scenario.clone(),
        planner: summary.planner.clone(),
        seed: job.seed,
        trial: job.trial,
        human_type: summary.human_type.name().to_string(),
        success: m.success,
        outcome: m.outcome.name().to_string(),
        time_to_complete: m.time_to_complete,
        min_gap: m.min_gap,
        mean_velocity: m.mean_velocity,
        mean_abs_long_jerk: m.mean_abs_long_jerk,
        mean_abs_angular_jerk: m.mean_abs_angular_jerk,
        planner_ms_mean: m.planner_ms_mean,
        planner_ms_max: m.planner_ms_max,
        steps: m.steps,
        fallback_steps: m.fallback_steps,
        qp_failures: collector.qp_failures,
        duration: m.duration,
        final_belief: collector.belief,
        belief_intents: collector.intents,
        final_entropy: collector.entropy,
        backend: if job.planner.evaluates() {
            backend.name().to_string()
        } else {
            "none".to_string()
        },
    }
}

/// A request handed to the batcher, owned (its episode thread waits until it is evaluated).
struct Owned {
    snapshot: Arc<Snapshot>,
    mode: usize,
    controls: Vec<PathControl>,
    key: RequestKey,
    cvar: bool,
    entropy: bool,
}

/// One evaluator call waiting in the current round.
struct Ticket {
    id: u64,
    model: usize,
    requests: Vec<Owned>,
}

#[derive(Default)]
struct State {
    /// Episodes in flight.
    active: usize,
    /// Of those, how many are blocked in `evaluate`.
    waiting: usize,
    next_ticket: u64,
    pending: Vec<Ticket>,
    done: Vec<(u64, Vec<Evaluation>)>,
    /// The distinct models seen and their evaluators on the real backend.
    models: Vec<(CpuEvaluator, Arc<dyn Evaluator>)>,
    /// Batches evaluated and requests in them (for the progress line and the tests).
    batches: u64,
    requests: u64,
}

/// The lockstep batcher (see the module docs): the backend of every planner in a batched run.
pub struct Lockstep {
    backend: Backend,
    state: Mutex<State>,
    wake: Condvar,
}

impl std::fmt::Debug for Lockstep {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Lockstep")
            .field("backend", &self.backend.name())
            .finish()
    }
}

impl Lockstep {
    /// A batcher over `backend` (the evaluator that does the work).
    pub fn new(backend: Backend) -> Arc<Self> {
        Arc::new(Self {
            backend,
            state: Mutex::new(State::default()),
            wake: Condvar::new(),
        })
    }

    /// The backend doing the work.
    pub fn backend(&self) -> &Backend {
        &self.backend
    }

    /// (batches evaluated, requests evaluated) so far.
    pub fn counts(&self) -> (u64, u64) {
        let s = self.lock();
        (s.batches, s.requests)
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The client evaluator of `model` (the planner's `Box<dyn Evaluator>`).
    pub fn client(self: &Arc<Self>, model: CpuEvaluator) -> Result<Client, BackendError> {
        let mut s = self.lock();
        let index = match s.models.iter().position(|(m, _)| *m == model) {
            Some(i) => i,
            None => {
                let ev: Arc<dyn Evaluator> = Arc::from(self.backend.evaluator(model.clone())?);
                s.models.push((model, ev));
                s.models.len() - 1
            }
        };
        let name = s.models[index].1.name().to_string();
        Ok(Client {
            batcher: self.clone(),
            model: index,
            name,
        })
    }

    /// An episode starts: call before building its planner, from the thread that runs it
    /// (which then evaluates through the planner, and calls [`Lockstep::leave`] when the
    /// episode ends). [`run_jobs`] does this itself; callers that run episodes on their own
    /// threads do it by hand.
    pub fn enter(&self) {
        self.lock().active += 1;
    }

    /// An episode ended (see [`Lockstep::enter`]).
    pub fn leave(&self) {
        let mut s = self.lock();
        s.active -= 1;
        if s.active > 0 && s.waiting == s.active {
            self.flush(&mut s);
        }
    }

    /// Evaluates every pending ticket, grouped by model, in ticket order.
    fn flush(&self, s: &mut State) {
        let tickets = std::mem::take(&mut s.pending);
        let mut models: Vec<usize> = tickets.iter().map(|t| t.model).collect();
        models.sort_unstable();
        models.dedup();
        for m in models {
            let group: Vec<&Ticket> = tickets.iter().filter(|t| t.model == m).collect();
            let requests: Vec<Request<'_>> = group
                .iter()
                .flat_map(|t| {
                    t.requests.iter().map(|o| Request {
                        snapshot: &o.snapshot,
                        mode: o.mode,
                        controls: &o.controls,
                        key: o.key,
                        cvar: o.cvar,
                        entropy: o.entropy,
                    })
                })
                .collect();
            let mut out = Vec::with_capacity(requests.len());
            s.models[m].1.evaluate(&requests, &mut out);
            s.batches += 1;
            s.requests += requests.len() as u64;
            let mut rest = out.into_iter();
            for t in &group {
                let mine: Vec<Evaluation> = rest.by_ref().take(t.requests.len()).collect();
                s.done.push((t.id, mine));
            }
        }
        s.waiting = 0;
        self.wake.notify_all();
    }

    fn evaluate(&self, model: usize, requests: &[Request<'_>], out: &mut Vec<Evaluation>) {
        // Requests of one call usually share one snapshot: copy it once.
        let mut snapshots: Vec<(*const Snapshot, Arc<Snapshot>)> = Vec::new();
        let owned: Vec<Owned> = requests
            .iter()
            .map(|r| {
                let ptr = r.snapshot as *const Snapshot;
                let snapshot = match snapshots.iter().find(|(p, _)| *p == ptr) {
                    Some((_, a)) => a.clone(),
                    None => {
                        let a = Arc::new(r.snapshot.clone());
                        snapshots.push((ptr, a.clone()));
                        a
                    }
                };
                Owned {
                    snapshot,
                    mode: r.mode,
                    controls: r.controls.to_vec(),
                    key: r.key,
                    cvar: r.cvar,
                    entropy: r.entropy,
                }
            })
            .collect();
        let mut s = self.lock();
        let id = s.next_ticket;
        s.next_ticket += 1;
        s.pending.push(Ticket {
            id,
            model,
            requests: owned,
        });
        s.waiting += 1;
        if s.waiting >= s.active {
            self.flush(&mut s);
        }
        loop {
            if let Some(i) = s.done.iter().position(|(t, _)| *t == id) {
                *out = s.done.swap_remove(i).1;
                return;
            }
            s = self.wake.wait(s).unwrap_or_else(|e| e.into_inner());
        }
    }
}

/// A planner's evaluator in a batched run: hands its requests to the [`Lockstep`] batcher.
pub struct Client {
    batcher: Arc<Lockstep>,
    model: usize,
    name: String,
}

impl Evaluator for Client {
    fn name(&self) -> &str {
        &self.name
    }

    fn evaluate(&self, requests: &[Request<'_>], out: &mut Vec<Evaluation>) {
        self.batcher.evaluate(self.model, requests, out);
    }
}

/// How to run a list of jobs.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// B, episodes in lockstep (episode threads).
    pub batch: usize,
    /// The planner configurations the jobs' `point`s index (one for a reproduction, one per
    /// point for a sweep). Episodes of every configuration advance together.
    pub configs: Vec<PlannerConfig>,
    /// Scenarios that replace the built-in one of their kind for the jobs of one point
    /// (`(point, scenario)`; a sweep over scenario keys). Empty: every job runs the built-in
    /// scenario of its kind.
    pub scenarios: Vec<(u32, Scenario)>,
    /// Also record each episode's per-step [`Trace`] and hand it to `done`.
    pub traces: bool,
}

/// Runs `jobs` with B episodes in lockstep on `backend`, calling `done(index, record, trace)`
/// (from the episode threads, one at a time) as each finishes; `trace` is the episode's
/// per-step trace when [`RunOptions::traces`] is set, else `None`. Records arrive in completion
/// order; each carries its job's identity.
pub fn run_jobs(
    jobs: &[Job],
    backend: &Backend,
    options: &RunOptions,
    done: impl FnMut(usize, EpisodeRecord, Option<Trace>) + Send,
) {
    let scenarios: Vec<(ScenarioKind, Scenario)> =
        [ScenarioKind::Merge, ScenarioKind::Intersection]
            .into_iter()
            .filter(|k| jobs.iter().any(|j| j.scenario == *k))
            .map(|k| (k, Scenario::builtin(k)))
            .collect();
    let lockstep_pays = matches!(backend, Backend::Wgpu(_));
    let batcher = Lockstep::new(backend.clone());
    let lockstep = Backend::Lockstep(batcher.clone());
    let next = AtomicUsize::new(0);
    let done = Mutex::new(done);
    let threads = options.batch.clamp(1, jobs.len().max(1));
    let work = || {
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(job) = jobs.get(i) else {
                break;
            };
            let scenario = match options
                .scenarios
                .iter()
                .find(|(p, sc)| *p == job.point && sc.kind() == job.scenario)
            {
                Some((_, sc)) => sc,
                None => {
                    &scenarios
                        .iter()
                        .find(|(k, _)| *k == job.scenario)
                        .expect("every job's scenario is built")
                        .1
                }
            };
            // Planners that never evaluate stay out of the lockstep: the others would otherwise
            // wait for their episodes to end before every batch.
            let evaluates = job.planner.evaluates() && lockstep_pays;
            if evaluates {
                batcher.enter();
            }
            let mut tracer = TraceRecorder::default();
            let mut extra: Vec<&mut dyn Recorder> = Vec::new();
            if options.traces {
                extra.push(&mut tracer);
            }
            let on = if evaluates { &lockstep } else { backend };
            let config = options
                .configs
                .get(job.point as usize)
                .expect("every job's point has a configuration");
            let record = run_job(job, scenario, config, on, &mut extra);
            if evaluates {
                batcher.leave();
            }
            let trace = options.traces.then_some(tracer.trace);
            let mut f = done.lock().unwrap_or_else(|e| e.into_inner());
            (*f)(i, record, trace);
        }
    };
    if lockstep_pays {
        // B episode threads, blocking in the batcher until each batch is evaluated.
        std::thread::scope(|scope| {
            for _ in 0..threads {
                scope.spawn(work);
            }
        });
    } else {
        // On the CPU nothing is gained by batching (the evaluator's cost is linear in the
        // requests), so every episode evaluates on its own, without a barrier. The episode
        // loops run as tasks of the current rayon pool, so that the evaluator's parallel
        // loops run on the worker that asked for them (and on idle ones) instead of being
        // queued to the pool from outside while the episode's thread waits: measured on the
        // 2-core machine, 16 merge episodes of `ours` took 6.8 s from outside threads and
        // 4.9 s as pool tasks (9.9 s on one thread).
        let loops = threads.min(rayon::current_num_threads()).max(1);
        rayon::scope(|scope| {
            for _ in 0..loops {
                scope.spawn(|_| work());
            }
        });
    }
}
