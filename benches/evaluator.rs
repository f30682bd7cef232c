//! Criterion benchmarks of the CPU evaluator on one thread: a batch of one CVaR request per mode
//! of the shipped library (S = 100 samples over N = 30 steps, as `ours` asks at every SCP
//! iteration), with its draws already cached (the planner's second and third evaluation of a
//! step) and with fresh keys (its first), and one expected-entropy request.
//!
//! Each batch runs on a one-thread pool (one core, like `beliefsteer bench planner`).
//!
//! `cargo bench --bench evaluator`. For the headline figures use `beliefsteer bench planner`.

use beliefsteer::belief::modes::ModeLibrary;
use beliefsteer::risk::{
    CpuEvaluator, Cvar, Entropy, Evaluator, Request, RequestKey, RiskParams, Snapshot,
};
use beliefsteer::scenario::{Interaction, Scenario, ScenarioKind};
use beliefsteer::vehicle::{PathControl, PathState};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn setup(kind: ScenarioKind) -> (CpuEvaluator, Snapshot, Vec<PathControl>) {
    let sc = Scenario::builtin(kind);
    let library = ModeLibrary::builtin();
    let params = RiskParams::default();
    let nm = library.num_modes();
    let (ego, human_s, human_v) = match sc.interaction() {
        Interaction::Merge { .. } => (
            PathState {
                s: -10.0,
                s_dot: 9.0,
                d: 0.5,
                d_dot: 0.4,
            },
            -14.0,
            10.0,
        ),
        Interaction::Crossing { .. } => (
            PathState {
                s: -13.0,
                s_dot: 5.0,
                d: 0.0,
                d_dot: 0.0,
            },
            -11.0,
            6.0,
        ),
    };
    let snapshot = Snapshot {
        ego,
        human_s,
        human_v,
        human_v_ref: human_v,
        pi: vec![1.0 / 3.0; 3],
        w: vec![1.0 / 3.0; nm],
        filters: library.filters_init(human_v, human_v, 0.01),
    };
    let ev = CpuEvaluator::for_scenario(&sc, params, library, 0.95);
    let plan = (0..params.horizon)
        .map(|t| PathControl {
            a_s: 0.5 - 0.02 * t as f64,
            a_d: 0.3,
        })
        .collect();
    (ev, snapshot, plan)
}

fn requests<'a>(
    ev: &CpuEvaluator,
    snapshot: &'a Snapshot,
    plan: &'a [PathControl],
    step: u32,
) -> Vec<Request<'a>> {
    (0..ev.library.num_modes())
        .map(|m| Request {
            snapshot,
            mode: m,
            controls: plan,
            key: RequestKey {
                seed: 0,
                trial: 0,
                step,
                request: m as u32,
            },
            cvar: Cvar::Gradient,
            entropy: Entropy::Off,
        })
        .collect()
}

fn evaluator(c: &mut Criterion) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a one-thread pool");
    for kind in ScenarioKind::PAPER {
        let (ev, snapshot, plan) = setup(kind);
        let mut out = Vec::new();
        let cached = requests(&ev, &snapshot, &plan, 0);
        c.bench_function(&format!("cvar_batch_cached/{kind}"), |b| {
            b.iter(|| pool.install(|| ev.evaluate(black_box(&cached), &mut out)))
        });
        let mut step = 1u32;
        c.bench_function(&format!("cvar_batch_fresh_keys/{kind}"), |b| {
            b.iter(|| {
                step = step.wrapping_add(1);
                let batch = requests(&ev, &snapshot, &plan, step);
                pool.install(|| ev.evaluate(&batch, &mut out))
            })
        });
        let probe = Request {
            snapshot: &snapshot,
            mode: 0,
            controls: &plan,
            key: RequestKey {
                seed: 0,
                trial: 0,
                step: 0,
                request: ev.library.num_modes() as u32,
            },
            cvar: Cvar::Off,
            entropy: Entropy::Gradient,
        };
        c.bench_function(&format!("expected_entropy/{kind}"), |b| {
            b.iter(|| pool.install(|| black_box(ev.evaluate_one(black_box(&probe)))))
        });
    }
}

criterion_group!(benches, evaluator);
criterion_main!(benches);
