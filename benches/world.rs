//! Criterion benchmarks of the world: one `idm` episode per scenario, and one world step.
//!
//! `cargo bench --bench world`. For the headline figure (episodes per second over 500 trials and
//! the peak memory) use `beliefsteer bench world`.

use beliefsteer::episode::run_episode;
use beliefsteer::planner::PlannerKind;
use beliefsteer::scenario::{Scenario, ScenarioKind};
use beliefsteer::sim::World;
use beliefsteer::vehicle::PathControl;
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn episodes(c: &mut Criterion) {
    for kind in ScenarioKind::PAPER {
        let scenario = Scenario::builtin(kind);
        let mut planner = PlannerKind::Idm.build();
        let mut trial = 0u32;
        c.bench_function(&format!("episode/{kind}/idm"), |b| {
            b.iter(|| {
                trial = (trial + 1) % 500;
                black_box(run_episode(&scenario, planner.as_mut(), 0, trial, &mut []))
            })
        });
    }
}

fn world_step(c: &mut Criterion) {
    for kind in ScenarioKind::PAPER {
        let scenario = Scenario::builtin(kind);
        let init = scenario.initial_condition(0, 0);
        let world = World::new(&scenario, &init);
        c.bench_function(&format!("world_step/{kind}"), |b| {
            b.iter_batched_ref(
                || world.clone(),
                |w| black_box(w.step(&scenario, &PathControl { a_s: 0.5, a_d: 0.2 })),
                criterion::BatchSize::SmallInput,
            )
        });
    }
}

criterion_group!(benches, episodes, world_step);
criterion_main!(benches);
