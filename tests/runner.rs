//! The batched runner: a record never depends on B (episodes in lockstep), the thread count or
//! which jobs ran together; the batcher really batches across episodes.

use beliefsteer::backend::{Backend, Lockstep};
use beliefsteer::experiment::runner::{EpisodeRecord, Job, RunOptions, run_job, run_jobs};
use beliefsteer::planner::{PlannerConfig, PlannerKind};
use beliefsteer::scenario::{Scenario, ScenarioKind};

fn jobs() -> Vec<Job> {
    let mut v = Vec::new();
    for trial in 0..4 {
        v.push(Job {
            scenario: ScenarioKind::MERGE,
            planner: PlannerKind::Ours,
            seed: 11,
            trial,
            point: 0,
        });
    }
    for trial in 0..2 {
        v.push(Job {
            scenario: ScenarioKind::INTERSECTION,
            planner: PlannerKind::Ours,
            seed: 11,
            trial,
            point: 0,
        });
        v.push(Job {
            scenario: ScenarioKind::INTERSECTION,
            planner: PlannerKind::Idm,
            seed: 11,
            trial,
            point: 0,
        });
    }
    v
}

fn run(batch: usize, threads: usize, traces: bool) -> Vec<EpisodeRecord> {
    let jobs = jobs();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let mut out: Vec<Option<EpisodeRecord>> = vec![None; jobs.len()];
    pool.install(|| {
        run_jobs(
            &jobs,
            &Backend::Reference,
            &RunOptions {
                batch,
                configs: vec![PlannerConfig::default()],
                scenarios: Vec::new(),
                traces,
            },
            |i, r, trace| {
                // A trace, when asked for, is the same episode's: one row per step and the
                // final state, and the metrics of the record.
                assert_eq!(trace.is_some(), traces);
                if let Some(t) = trace {
                    assert_eq!(t.rows.len(), r.steps as usize + 1);
                    let m = &t.summary.as_ref().expect("a finished trace").metrics;
                    assert_eq!(m.steps, r.steps);
                    assert_eq!(m.success, r.success);
                    assert_eq!(m.mean_velocity.to_bits(), r.mean_velocity.to_bits());
                }
                out[i] = Some(r)
            },
        )
    });
    out.into_iter().map(|r| r.expect("every job ran")).collect()
}

#[test]
fn records_do_not_depend_on_batch_size_or_threads() {
    let alone: Vec<EpisodeRecord> = jobs()
        .iter()
        .map(|j| {
            run_job(
                j,
                &Scenario::builtin(j.scenario),
                &PlannerConfig::default(),
                &Backend::Reference,
                &mut [],
            )
        })
        .collect();
    for (batch, threads, traces) in [(1, 1, false), (8, 2, true), (3, 1, false)] {
        let got = run(batch, threads, traces);
        for (a, b) in alone.iter().zip(&got) {
            assert_eq!(
                a.outcome_key(),
                b.outcome_key(),
                "B = {batch}, {threads} threads"
            );
        }
    }
    // The records carry what the tables need.
    let ours = &alone[0];
    assert_eq!(ours.planner, "ours");
    assert_eq!(ours.backend, "reference");
    assert_eq!(
        ours.belief_intents,
        ["aggressive", "neutral", "cooperative"]
    );
    assert!((ours.final_belief.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    assert!(ours.final_entropy.is_finite() && ours.final_entropy > 0.0);
    let idm = alone.iter().find(|r| r.planner == "idm").unwrap();
    assert_eq!(idm.backend, "none");
    assert!(idm.final_belief.is_empty() && idm.final_entropy.is_nan());
}

/// With 4 episodes in lockstep the batcher evaluates about four episodes' requests per batch.
#[test]
fn the_batcher_batches_across_episodes() {
    let jobs: Vec<Job> = (0..4)
        .map(|trial| Job {
            scenario: ScenarioKind::MERGE,
            planner: PlannerKind::Ours,
            seed: 11,
            trial,
            point: 0,
        })
        .collect();
    let batcher = Lockstep::new(Backend::Reference);
    let backend = Backend::Lockstep(batcher.clone());
    let sc = Scenario::builtin(ScenarioKind::MERGE);
    // Four threads, one episode each, in lockstep through the same batcher.
    let records: Vec<EpisodeRecord> = std::thread::scope(|s| {
        let handles: Vec<_> = jobs
            .iter()
            .map(|j| {
                let backend = backend.clone();
                let sc = &sc;
                let batcher = batcher.clone();
                s.spawn(move || {
                    batcher.enter();
                    let r = run_job(j, sc, &PlannerConfig::default(), &backend, &mut []);
                    batcher.leave();
                    r
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let (batches, requests) = batcher.counts();
    let steps: u32 = records.iter().map(|r| r.steps).sum();
    // Each step of an episode makes 4 evaluator calls (E[H], then 3 CVaR batches); alone, that
    // would be 4 batches per step.
    let alone_batches = 4 * u64::from(steps);
    eprintln!(
        "{batches} batches of {:.1} requests on average ({alone_batches} alone)",
        requests as f64 / batches as f64
    );
    assert!(
        batches * 2 < alone_batches,
        "{batches} batches vs {alone_batches}"
    );
}

/// Jobs of different configurations (a sweep's points) run together, each built from its own.
#[test]
fn each_job_runs_with_its_points_configuration() {
    let mut other = PlannerConfig::default();
    other.ours.alpha = 0.2;
    other.ours.lambda_h = 2.0;
    let configs = vec![PlannerConfig::default(), other];
    let jobs: Vec<Job> = (0..4)
        .map(|i| Job {
            scenario: ScenarioKind::MERGE,
            planner: PlannerKind::Ours,
            seed: 3,
            trial: i / 2,
            point: i % 2,
        })
        .collect();
    let mut got: Vec<Option<EpisodeRecord>> = vec![None; jobs.len()];
    run_jobs(
        &jobs,
        &Backend::Reference,
        &RunOptions {
            batch: 4,
            configs: configs.clone(),
            scenarios: Vec::new(),
            traces: false,
        },
        |i, r, _| got[i] = Some(r),
    );
    let sc = Scenario::builtin(ScenarioKind::MERGE);
    for (j, r) in jobs.iter().zip(&got) {
        let alone = run_job(
            j,
            &sc,
            &configs[j.point as usize],
            &Backend::Reference,
            &mut [],
        );
        assert_eq!(
            alone.outcome_key(),
            r.as_ref().unwrap().outcome_key(),
            "{j:?}"
        );
    }
    // The two configurations really differ on these trials.
    let (a, b) = (got[0].as_ref().unwrap(), got[1].as_ref().unwrap());
    assert_ne!(a.outcome_key(), b.outcome_key());
}
