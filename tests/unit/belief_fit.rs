//! Tests of `beliefsteer::belief::fit`.

use beliefsteer::belief::fit::*;
use beliefsteer::belief::modes::ModeLibrary;
use beliefsteer::human::HumanType;
use beliefsteer::scenario::Interaction;

/// Episodes drawn from a known library's own model are fitted back: the fitted library
/// scores at least as well as the truth on held-out episodes, to within sampling error.
#[test]
fn a_library_fitted_to_its_own_model_recovers_its_score() {
    let truth = ModeLibrary::expert();
    let g = Interaction::Merge {
        line_d: 1.75,
        ramp_end: 100.0,
    };
    let simulate = |seed: u32, n: u32| -> Vec<Sequence> {
        let mut out = Vec::new();
        for (i, ty) in HumanType::ALL.iter().enumerate() {
            for e in 0..n {
                let mut rng = beliefsteer::rng::CounterRng::new(
                    u64::from(seed),
                    e + 1000 * i as u32,
                    beliefsteer::rng::Stream::Excitation,
                    0,
                );
                let intent = &truth.intents[i];
                let u = rng.uniform();
                let mut acc = 0.0;
                let mode = intent
                    .modes
                    .iter()
                    .find(|m| {
                        acc += m.weight;
                        u < acc
                    })
                    .unwrap_or(&intent.modes[0]);
                let vt = 10.0 + mode.target_mean() + mode.target_var().sqrt() * rng.normal();
                let (mut v, mut s) = (10.0, -10.0);
                let mut q = Sequence {
                    scenario: "synthetic".into(),
                    interaction: g,
                    human_type: *ty,
                    trial: e,
                    ego: Vec::new(),
                    human_s: Vec::new(),
                    human_v: Vec::new(),
                    human_first: false,
                    dt: 0.1,
                    sensor_velocity_sd: 0.1,
                };
                for t in 0..60 {
                    let ego = [
                        -12.0 + 1.0 * t as f64 * 0.1 * 10.0,
                        10.0,
                        (t as f64 * 0.05).min(3.5),
                        0.5,
                    ];
                    q.ego.push(ego);
                    q.human_s.push(s);
                    q.human_v.push(v + 0.1 * rng.normal());
                    let phi: f64 = truth.features.pressure(&g, &ego, s, v);
                    let a = mode.accel(vt, v, phi) + mode.accel_sd * rng.normal();
                    s += v * 0.1;
                    v += a * 0.1;
                }
                out.push(q);
            }
        }
        out
    };
    let train = simulate(1, 40);
    let test = simulate(2, 40);
    // Start away from the truth: every mode of every intent the same.
    let mut start = truth.clone();
    for intent in &mut start.intents {
        for m in &mut intent.modes {
            m.target_speed = [0.0, 1.0];
            m.speed_gain = 0.3;
            m.accel_sd = 1.0;
        }
        // Distinct pressure responses so that EM can tell the modes apart.
        for (k, m) in intent.modes.iter_mut().enumerate() {
            m.pressure_gain = k as f64 - 1.0;
        }
    }
    let opts = FitOptions {
        rounds: 1,
        em_iterations: 5,
        feature_evaluations: 1,
        ..FitOptions::default()
    };
    let (fitted, trace) = fit(&start, &train, &opts, |_| {}).unwrap();
    let s_truth = score(&truth, &test).last().unwrap().per_step();
    let s_fit = score(&fitted, &test).last().unwrap().per_step();
    let s_start = score(&start, &test).last().unwrap().per_step();
    println!("held out: fitted {s_fit}, truth {s_truth}, start {s_start}");
    assert!(s_fit > s_start + 0.05, "{s_fit} vs start {s_start}");
    assert!(s_fit > s_truth - 0.02, "{s_fit} vs truth {s_truth}");
    assert_eq!(trace.train_per_step.len(), 1);
    // The response noise of the well-supported modes comes back near the truth's (0.5 to
    // 0.7 m/s^2); modes with a few episodes are identified loosely.
    for m in fitted.modes().filter(|m| m.weight > 0.15) {
        assert!((0.3..1.0).contains(&m.accel_sd), "{m:?}");
    }
}

#[test]
fn a_start_without_the_three_types_is_refused() {
    let mut lib = ModeLibrary::expert();
    lib.intents.swap(0, 2);
    let e = fit(&lib, &[], &FitOptions::default(), |_| {}).unwrap_err();
    assert!(e.to_string().contains("cooperative"), "{e}");
    let e = fit(&ModeLibrary::expert(), &[], &FitOptions::default(), |_| {}).unwrap_err();
    assert_eq!(e, FitError::NoEpisodes("aggressive"));
}
