//! Tests of `beliefsteer::experiment::identify`.

use beliefsteer::experiment::identify::*;
use beliefsteer::scenario::ScenarioKind;
use beliefsteer::scenario::{Interaction, Scenario};

#[test]
fn the_exciting_ego_is_reproducible_and_exciting() {
    let sc = Scenario::builtin(ScenarioKind::INTERSECTION);
    let a = record_exciting(&sc, 11, 4);
    let b = record_exciting(&sc, 11, 4);
    assert_eq!(a, b);
    assert_eq!(a.len(), 12);
    // Its accelerations take both signs and several levels in every episode long enough.
    for q in a.iter().filter(|q| q.len() > 40) {
        let acc: Vec<f64> = q
            .ego
            .windows(2)
            .map(|w| (w[1][1] - w[0][1]) / q.dt)
            .collect();
        assert!(acc.iter().any(|&x| x > 0.15), "{acc:?}");
        assert!(acc.iter().any(|&x| x < -0.5), "{acc:?}");
    }
    // Another seed, other probes.
    let c = record_exciting(&sc, 12, 4);
    assert_ne!(a[0].ego, c[0].ego);
}

/// The fit of these episodes is the same library, bit for bit, on one thread or two.
#[test]
fn the_fit_does_not_depend_on_the_thread_count() {
    use beliefsteer::belief::ModeLibrary;
    use beliefsteer::belief::fit::{FitOptions, fit};
    let sc = Scenario::builtin(ScenarioKind::INTERSECTION);
    let data = record_exciting(&sc, 11, 4);
    let opts = FitOptions {
        rounds: 1,
        em_iterations: 2,
        mode_evaluations: 60,
        feature_evaluations: 40,
        ..FitOptions::default()
    };
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| fit(&ModeLibrary::expert(), &data, &opts, |_| {}).unwrap())
    };
    assert_eq!(on(1), on(2));
}

/// In the merge it also moves laterally: toward and over the lane line in some episodes,
/// back to the ramp's centre in others, and the record says who went first.
#[test]
fn the_exciting_ego_leans_and_enters_in_the_merge() {
    let sc = Scenario::builtin(ScenarioKind::MERGE);
    let Interaction::Merge { line_d, .. } = sc.interaction() else {
        panic!("the merge's interaction");
    };
    let q = record_exciting(&sc, 11, 10);
    let entered = q
        .iter()
        .filter(|q| q.ego.iter().any(|x| x[2] > line_d))
        .count();
    let leaned = q
        .iter()
        .filter(|q| q.ego.iter().any(|x| x[2] > 0.5 * line_d))
        .count();
    assert!(entered >= 10, "entered the lane in {entered} of 30");
    assert!(leaned > entered || entered == q.len(), "{leaned} {entered}");
    // Some episodes end with the human ahead, some with the ego ahead.
    let first = q.iter().filter(|q| q.human_first).count();
    assert!(first > 0 && first < q.len(), "human first in {first} of 30");
}
