//! The batched experiment runner: many episodes in lockstep, their evaluation requests in one
//! batch.
//!
//! `B` episode threads each take the next job (scenario, planner, trial) from a shared list and
//! run it. Every planner's evaluator is a client of one [`Lockstep`] batcher (of the backend
//! layer, [`crate::backend::lockstep`]), which evaluates the requests of every episode in flight
//! together, grouped by model: one GPU dispatch per step for all the episodes of a scenario and
//! planner. Between evaluations the episodes' own work (belief updates, steering QPs, the world
//! step) runs in parallel on their threads.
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

use crate::backend::{Backend, Lockstep};
use crate::episode::{
    EpisodeSummary, FinalRecord, Recorder, StepRecord, Trace, TraceRecorder, run_episode,
};
use crate::planner::{PlannerConfig, PlannerKind, diagnostic};
use crate::scenario::{Scenario, ScenarioKind};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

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
    /// The decision time (s): the first step at which the order of the two cars at the
    /// conflict is decided ([`crate::scenario::Interaction::committed`]); `None` if it never is.
    #[serde(default)]
    pub decision_time: Option<f64>,
    /// The intent belief at the decision time (the intents of `belief_intents`); empty for
    /// planners without a belief and for episodes without a decision.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub decision_belief: Vec<f64>,
    /// The evaluator backend the episode ran on (`cpu`, `wgpu`; `none` for planners that do not
    /// evaluate).
    pub backend: String,
    /// The scenario's own metric columns: names and values (empty for the merge and the
    /// intersection, which have none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub scenario_metric_names: Vec<String>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub scenario_metrics: Vec<f64>,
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
                self.decision_time.map(f64::to_bits),
                self.decision_belief
                    .iter()
                    .map(|x| x.to_bits())
                    .collect::<Vec<_>>(),
                &self.scenario_metric_names,
                self.scenario_metrics
                    .iter()
                    .map(|x| x.to_bits())
                    .collect::<Vec<_>>(),
            ),
        )
    }
}

/// Collects what the record needs from the planner's diagnostics.
#[derive(Debug)]
struct Collector {
    qp_failures: u32,
    belief: Vec<f64>,
    intents: Vec<String>,
    entropy: f64,
    interaction: crate::scenario::Interaction,
    decision: Option<(f64, Vec<f64>)>,
}

impl Recorder for Collector {
    fn on_step(&mut self, s: &StepRecord<'_>) {
        let names = s.diagnostic_names;
        let d = s.diagnostics;
        self.belief.clear();
        self.intents.clear();
        self.entropy = f64::NAN;
        for (n, v) in names.iter().zip(d) {
            if let Some(intent) = n.strip_prefix(diagnostic::INTENT_PREFIX) {
                self.belief.push(*v);
                self.intents.push(intent.to_string());
            } else if n == diagnostic::ENTROPY {
                self.entropy = *v;
            } else if n == diagnostic::QP_FAILURES && v.is_finite() && *v > 0.0 {
                self.qp_failures += *v as u32;
            }
        }
        if self.decision.is_none()
            && let Some(h) = s.humans.first()
            && self.interaction.committed(&s.ego_path, h.s)
        {
            self.decision = Some((s.t, self.belief.clone()));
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
        qp_failures: 0,
        belief: Vec::new(),
        intents: Vec::new(),
        entropy: f64::NAN,
        interaction: scenario.interaction(),
        decision: None,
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
        scenario_metric_names: m.scenario.iter().map(|(n, _)| n.clone()).collect(),
        scenario_metrics: m.scenario.iter().map(|(_, v)| *v).collect(),
        decision_time: collector.decision.as_ref().map(|d| d.0),
        decision_belief: collector.decision.map(|d| d.1).unwrap_or_default(),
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
    let scenarios: Vec<(ScenarioKind, Scenario)> = ScenarioKind::ALL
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
                .find(|(p, sc)| *p == job.point && sc.kind() == Some(job.scenario))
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
