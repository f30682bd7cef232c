//! Tests of `beliefsteer::planner::baseline`.

use beliefsteer::planner::baseline::*;
use beliefsteer::planner::mpc::Setting;
use beliefsteer::planner::mpc::rollout;
use beliefsteer::scenario::Scenario;
use beliefsteer::vehicle::{PathControl, PathState};

#[test]
fn normal_quantile_matches_reference_values() {
    // Python's statistics.NormalDist().inv_cdf (Wichura's AS241, full precision).
    for (p, want) in [
        (0.5, 0.0),
        (0.9, 1.281_551_565_544_600_8),
        (0.95, 1.644_853_626_951_471_5),
        (0.975, 1.959_963_984_540_053_6),
        (0.99, 2.326_347_874_040_840_8),
        (0.999, 3.090_232_306_167_813_5),
        (0.01, -2.326_347_874_040_840_8),
        (1e-6, -4.753_424_308_822_899),
    ] {
        let x = normal_quantile(p);
        assert!(
            (x - want).abs() <= 2e-9 * want.abs().max(1.0),
            "{p}: {x} vs {want}"
        );
    }
    assert!(normal_quantile(1.5).is_nan() && normal_quantile(f64::NAN).is_nan());
    assert_eq!(normal_quantile(0.0), f64::NEG_INFINITY);
}

#[test]
fn ego_variance_matches_the_sum_of_the_noise_terms() {
    // Var s_n = sum_j (n_s + (n - 1 - j) dt n_sd)^2 (one normal per step and axis).
    let pn = [0.02, 0.05, 0.01, 0.02];
    let (n, dt) = (30, 0.1);
    let v = ego_variance(n, dt, pn);
    let want: f64 = (0..n)
        .map(|j| (pn[0] + (n - 1 - j) as f64 * dt * pn[1]).powi(2))
        .sum();
    assert!((v[n].0 - want).abs() < 1e-12, "{} vs {want}", v[n].0);
    let want_d: f64 = (0..n)
        .map(|j| (pn[2] + (n - 1 - j) as f64 * dt * pn[3]).powi(2))
        .sum();
    assert!((v[n].1 - want_d).abs() < 1e-12);
}

#[test]
fn clearance_rows_are_exact_on_the_linear_model() {
    let sc = Scenario::builtin(beliefsteer::scenario::ScenarioKind::MERGE);
    let setting = Setting::of(&sc);
    let xi = PathState {
        s: -10.0,
        s_dot: 9.0,
        d: 0.5,
        d_dot: 0.3,
    };
    let plan: Vec<PathControl> = (0..30)
        .map(|t| PathControl {
            a_s: 0.1 * t as f64 - 1.0,
            a_d: 0.5 - 0.03 * t as f64,
        })
        .collect();
    let ego = rollout(&xi, &plan, 0.1);
    let pred = HumanPrediction {
        s: -30.0,
        v: 9.0,
        var_s: 0.5,
        var_v: 0.1,
    };
    let spec = ClearanceSpec {
        margin: 1.0,
        tightening: 2.0,
    };
    for t in [3, 17, 30] {
        let (c, row) = clearance_at(
            &setting,
            &spec,
            &xi,
            t,
            &ego[t],
            (0.1, 0.01),
            &pred,
            Side::Behind,
        );
        let row = row.unwrap();
        // The row's slack at the nominal is the adjusted clearance.
        let lhs: f64 = row
            .coeffs
            .iter()
            .zip(&plan)
            .map(|(c, u)| c.a_s * u.a_s + c.a_d * u.a_d)
            .sum();
        assert!(
            (row.bound - lhs - c).abs() < 1e-9,
            "t {t}: {} vs {c}",
            row.bound - lhs
        );
    }
}
