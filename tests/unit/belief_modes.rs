//! Tests of `beliefsteer::belief::modes`.

use beliefsteer::autodiff::Dual;
use beliefsteer::belief::modes::*;

#[test]
fn shipped_library_is_valid_and_three_by_three() {
    let lib = ModeLibrary::expert();
    assert_eq!(lib.shape(), vec![3, 3, 3]);
    let names: Vec<_> = lib.intents.iter().map(|i| i.name.as_str()).collect();
    assert_eq!(names, ["aggressive", "neutral", "cooperative"]);
    let flat = lib.flattened();
    assert_eq!(flat.shape(), vec![1, 1, 1]);
    // The flat mode's target is the mixture's: mean of (0, 0, -0.5) and the total variance.
    let n = &flat.intents[1].modes[0];
    assert!((n.target_speed[0] + 0.5 / 3.0).abs() < 1e-12);
    let var = 0.25 + (0.0 + 0.0 + 0.25) / 3.0 - (0.5f64 / 3.0).powi(2);
    assert!((n.target_speed[1] - var).abs() < 1e-12);
}

fn edited(from: &str, to: &str) -> Result<ModeLibrary, ConfigError> {
    assert!(MODES_EXPERT_TOML.contains(from));
    ModeLibrary::from_toml_str(&MODES_EXPERT_TOML.replacen(from, to, 1), "m.toml")
}

/// Both shipped libraries load; a library written by `to_toml` reads back equal, with its
/// provenance; the shipped library carries its provenance.
#[test]
fn libraries_round_trip_through_their_file_form() {
    for lib in [ModeLibrary::builtin(), ModeLibrary::expert()] {
        let text = lib.to_toml("a header\nof two lines");
        assert!(text.starts_with("# a header\n# of two lines\n"));
        assert_eq!(ModeLibrary::from_toml_str(&text, "back.toml").unwrap(), lib);
    }
    assert!(ModeLibrary::expert().provenance.is_none());
    let p = ModeLibrary::builtin()
        .provenance
        .expect("the fitted library's provenance");
    assert!(p.command.contains("fit-modes"), "{}", p.command);
    assert_ne!(p.train_seed, p.held_out_seed);
    for seed in [p.train_seed, p.held_out_seed] {
        assert!(seed != 0 && seed != 2026, "{seed}");
    }
    let (fit, start) = (p.held_out.last().unwrap(), p.held_out_start.last().unwrap());
    assert_eq!((fit.scenario.as_str(), fit.steps), ("all", start.steps));
    assert!(fit.per_step() > start.per_step(), "{fit:?} {start:?}");
}

#[test]
fn invalid_libraries_are_rejected_naming_the_field() {
    let e = edited("target_speed = [2.0, 0.25]", "target_speed = [2.0, -0.25]")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("intent[0] (aggressive).mode[0] (press-on).target_speed[1]")
            && e.contains("positive definite"),
        "{e}"
    );
    let e = edited("weight = 0.3333333333333334", "weight = 0.5")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("mode.weight (sum)") && e.contains("sum to 1"),
        "{e}"
    );
    let e = edited("prior = 0.3333333333333334", "prior = 0.9")
        .unwrap_err()
        .to_string();
    assert!(e.contains("intent.prior (sum)"), "{e}");
    let e = edited("speed_gain = 0.5", "speed_gain = 0.5\nspeed_gainn = 1")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("speed_gainn") && e.contains("unknown field"),
        "{e}"
    );
    let e = edited("place = \"behind\"", "place = \"beside\"")
        .unwrap_err()
        .to_string();
    assert!(e.contains("beside"), "{e}");
    let e = edited("lateral_scale = 0.5", "lateral_scale = 0.0")
        .unwrap_err()
        .to_string();
    assert!(e.contains("features.lateral_scale"), "{e}");
}

#[test]
fn pressure_is_bounded_and_its_gradient_is_exact() {
    let lib = ModeLibrary::expert();
    let f = lib.features;
    let geoms = [
        Interaction::Merge {
            line_d: 1.75,
            ramp_end: 100.0,
        },
        Interaction::Crossing {
            ego_zone: (-5.75, 2.25),
            human_zone: (-2.25, 5.75),
        },
    ];
    let states = [
        ([-10.0, 8.0, 0.5, 0.8], -14.0, 10.0),
        ([-9.0, 5.0, 0.0, 0.0], -12.0, 6.0),
        ([0.0, 2.0, 2.5, 0.1], 1.0, 0.3),
    ];
    for g in &geoms {
        for (ego, sh, vh) in states {
            let p: f64 = f.pressure(g, &ego, sh, vh);
            assert!((0.0..=1.0).contains(&p));
            let de: [Dual<6>; 4] = std::array::from_fn(|i| Dual::var(ego[i], i));
            let d = f.pressure(g, &de, Dual::var(sh, 4), Dual::var(vh, 5));
            assert!((d.v - p).abs() < 1e-15);
            let x0 = [ego[0], ego[1], ego[2], ego[3], sh, vh];
            for k in 0..6 {
                let h = 1e-6;
                let at = |dx: f64| {
                    let mut x = x0;
                    x[k] += dx;
                    f.pressure(g, &[x[0], x[1], x[2], x[3]], x[4], x[5])
                };
                let fd = (at(h) - at(-h)) / (2.0 * h);
                assert!(
                    (d.d[k] - fd).abs() < 1e-7,
                    "{g:?} d/dx{k}: {} vs {fd}",
                    d.d[k]
                );
            }
        }
    }
    // Merge: the ego ahead and well into the lane presses fully; far behind and on the ramp,
    // not at all.
    let g = geoms[0];
    assert!(f.pressure(&g, &[10.0, 10.0, 3.5, 0.0], 0.0, 10.0) > 0.85);
    assert!(f.pressure(&g, &[-20.0, 10.0, 0.0, 0.0], 0.0, 10.0) < 0.01);
}

/// The first filter step's predictive density in closed form: from (z0, v_ref + mu) with
/// covariance diag(r, Sigma), the prediction is v^- = (1 - kv dt) z0 + kv dt (v_ref + mu)
/// + kp phi dt with variance (1 - kv dt)^2 r + (kv dt)^2 Sigma + (sa dt)^2.
#[test]
fn filter_likelihoods_in_closed_form_and_braking_reads_cooperative() {
    let lib = ModeLibrary::expert();
    let g = Interaction::Merge {
        line_d: 1.75,
        ramp_end: 100.0,
    };
    let ego = [0.0, 10.0, 3.5, 0.0];
    let (dt, sv) = (0.1, 0.1);
    let r = sv * sv;
    let mut filters = lib.filters_init(10.0, 10.0, r);
    let mut out = [0.0; 9];
    lib.filter_log_likelihoods(&g, &mut filters, &ego, -10.0, 10.0, 9.9, dt, sv, &mut out);
    let phi: f64 = lib.features.pressure(&g, &ego, -10.0, 10.0);
    for (m, l) in lib.modes().zip(out) {
        let (kv, kp) = (m.speed_gain, m.pressure_gain);
        let mean = (1.0 - kv * dt) * 10.0 + kv * dt * (10.0 + m.target_mean()) + kp * phi * dt;
        let var = (1.0 - kv * dt).powi(2) * r
            + (kv * dt).powi(2) * m.target_var()
            + (m.accel_sd * dt).powi(2)
            + r;
        let want = -(9.9 - mean).powi(2) / (2.0 * var) - 0.5 * (std::f64::consts::TAU * var).ln();
        assert!((l - want).abs() < 1e-12, "{} vs {want}", l);
    }
    // Ten steps of braking at 2 m/s^2 under full pressure: a cooperative mode explains it best.
    let mut filters = lib.filters_init(10.0, 10.0, r);
    let mut total = [0.0; 9];
    for k in 1..=10 {
        let z = 10.0 - 0.2 * k as f64;
        lib.filter_log_likelihoods(&g, &mut filters, &ego, -10.0, z + 0.2, z, dt, sv, &mut out);
        for (t, o) in total.iter_mut().zip(out) {
            *t += o;
        }
    }
    let best = total
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap()
        .0;
    assert!(best >= 6, "{total:?}");
    // The filter's variance stays positive and below the prior.
    for f in &filters {
        assert!(f.p00 > 0.0 && f.p00 < r && f.p11 > 0.0 && f.p11 <= 0.5 + 1e-9);
    }
}
