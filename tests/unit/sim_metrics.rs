//! Tests of `beliefsteer::sim::metrics`.

use beliefsteer::sim::metrics::*;

/// a(t) = 0.5 t + 1 (jerk 0.5), w(t) = 0.3 t^2 (angular jerk d^2w/dt^2 = 0.6 exactly for the
/// second difference of a quadratic), v(t) = 5 + t (mean over k = 0..N-1 is 5 + dt (N-1)/2),
/// gap(t) = (t - 1)^2 + 2 sampled at t = 0.1, 0.2, ... (minimum 2 at t = 1).
#[test]
fn closed_form_trajectory() {
    let dt = 0.1;
    let n = 50;
    let mut m = MetricsAccumulator::new(dt, Some(3.0));
    for k in 0..n {
        let t = f64::from(k) * dt;
        let t1 = t + dt;
        m.add_step(
            5.0 + t,
            0.5 * t + 1.0,
            0.3 * t * t,
            Some((t1 - 1.0).powi(2) + 2.0),
            1e-3,
            k == 7,
        );
    }
    let r = m.finish(Outcome::Success, Some(2.5));
    assert!(r.success);
    assert!((r.mean_abs_long_jerk - 0.5).abs() < 1e-12);
    assert!((r.mean_abs_angular_jerk - 0.6).abs() < 1e-9);
    assert!((r.mean_velocity - (5.0 + dt * f64::from(n - 1) / 2.0)).abs() < 1e-12);
    assert!((r.min_gap.unwrap() - 2.0).abs() < 1e-12);
    assert!((r.planner_ms_mean - 1.0).abs() < 1e-12);
    assert_eq!(r.fallback_steps, 1);
    assert_eq!(r.steps, 50);
    assert!((r.duration - 5.0).abs() < 1e-12);
    assert_eq!(r.time_to_complete, Some(2.5));
}

/// A bang-bang acceleration +1, -1, +1, ... has |jerk| = 2 / dt at every step; a yaw rate
/// alternating 0.1, -0.1 has |second difference| = 0.4 / dt^2.
#[test]
fn alternating_controls() {
    let dt = 0.1;
    let mut m = MetricsAccumulator::new(dt, None);
    for k in 0..10 {
        let s = if k % 2 == 0 { 1.0 } else { -1.0 };
        m.add_step(
            1.0,
            s,
            0.1 * s,
            if k < 5 {
                None
            } else {
                Some(10.0 - f64::from(k))
            },
            0.0,
            false,
        );
    }
    let r = m.finish(Outcome::Collision, None);
    assert!(!r.success);
    assert!((r.mean_abs_long_jerk - 20.0).abs() < 1e-9);
    assert!((r.mean_abs_angular_jerk - 40.0).abs() < 1e-9);
    assert_eq!(r.min_gap, Some(1.0));
    // The initial gap counts too; a gap never defined is None.
    let m = MetricsAccumulator::new(dt, Some(0.5));
    assert_eq!(m.finish(Outcome::TimeLimit, None).min_gap, Some(0.5));
    let mut m = MetricsAccumulator::new(dt, None);
    m.add_step(1.0, 0.0, 0.0, None, 0.0, false);
    assert_eq!(m.finish(Outcome::RampEnd, None).min_gap, None);
}
