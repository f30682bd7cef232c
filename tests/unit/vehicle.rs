//! Tests of `beliefsteer::vehicle`.

use beliefsteer::geometry::Vec2;
use beliefsteer::vehicle::*;

/// exp([[Ac, Bc], [0, 0]] dt) computed as its (terminating) Taylor series: the top blocks are
/// the exact zero-order-hold A and B.
#[test]
fn a_and_b_match_the_matrix_exponential() {
    for dt in [0.1, 0.05, 0.37] {
        let mut m = nalgebra::SMatrix::<f64, 6, 6>::zeros();
        m[(0, 1)] = 1.0;
        m[(2, 3)] = 1.0;
        m[(1, 4)] = 1.0;
        m[(3, 5)] = 1.0;
        let md = m * dt;
        let mut term = nalgebra::SMatrix::<f64, 6, 6>::identity();
        let mut sum = term;
        for k in 1..12 {
            term = term * md / k as f64;
            sum += term;
        }
        let model = LinearPathModel::exact(dt);
        for r in 0..4 {
            for c in 0..4 {
                assert!((model.a[(r, c)] - sum[(r, c)]).abs() < 1e-15);
            }
            for c in 0..2 {
                assert!((model.b[(r, c)] - sum[(r, 4 + c)]).abs() < 1e-15);
            }
        }
        // Closed form: a constant a_s for n steps moves s by a n^2 dt^2 / 2.
        let mut xi = PathState::default();
        let nu = PathControl {
            a_s: 2.0,
            a_d: -1.0,
        };
        for _ in 0..10 {
            xi = model.step(&xi, &nu);
        }
        let t = 10.0 * dt;
        assert!((xi.s - t * t).abs() < 1e-12);
        assert!((xi.s_dot - 2.0 * t).abs() < 1e-12);
        assert!((xi.d + 0.5 * t * t).abs() < 1e-12);
    }
}

fn limits() -> EgoLimits {
    EgoLimits {
        accel_min: -6.0,
        accel_max: 3.0,
        yaw_rate_max: 0.6,
        speed_max: 20.0,
    }
}

#[test]
fn unicycle_integration_is_exact_on_a_circle_and_a_line() {
    // Constant speed and yaw rate: a circle of radius v / omega.
    let mut e = EgoState {
        x: 0.0,
        y: 0.0,
        heading: 0.0,
        v: 5.0,
    };
    let cmd = UnicycleCommand {
        accel: 0.0,
        yaw_rate: 0.5,
    };
    for _ in 0..20 {
        e = step_unicycle(&e, &cmd, 0.1);
    }
    let r = 10.0;
    let th: f64 = 1.0;
    assert!((e.x - r * th.sin()).abs() < 1e-12);
    assert!((e.y - r * (1.0 - th.cos())).abs() < 1e-12);
    // Straight, constant acceleration: x = v t + a t^2 / 2.
    let mut e = EgoState {
        x: 1.0,
        y: 2.0,
        heading: 0.0,
        v: 5.0,
    };
    for _ in 0..10 {
        e = step_unicycle(
            &e,
            &UnicycleCommand {
                accel: 1.0,
                yaw_rate: 0.0,
            },
            0.1,
        );
    }
    assert!((e.x - (1.0 + 5.0 + 0.5)).abs() < 1e-12 && (e.y - 2.0).abs() < 1e-15);
    assert!((e.v - 6.0).abs() < 1e-12);
}

#[test]
fn straight_run_keeps_heading_and_lane_change_turns_left_then_right() {
    let frame = PathFrame {
        origin: Vec2::new(0.0, 0.0),
        heading: 0.0,
        bend: None,
    };
    let model = LinearPathModel::exact(0.1);
    let lim = limits();
    // Straight: a_d = 0 gives zero yaw rate and a heading that stays at zero.
    let mut e = EgoState {
        x: 0.0,
        y: 0.0,
        heading: 0.0,
        v: 8.0,
    };
    for _ in 0..30 {
        let cmd =
            command_from_path_control(&e, &frame, &PathControl { a_s: 1.0, a_d: 0.0 }, 0.1, &lim);
        assert_eq!(cmd.yaw_rate, 0.0);
        assert!((cmd.accel - 1.0).abs() < 1e-12);
        e = step_unicycle(&e, &cmd, 0.1);
    }
    assert_eq!(e.heading, 0.0);
    assert!((e.v - 11.0).abs() < 1e-9);
    // A lane change to the left (+d): lateral acceleration for 1 s, then braking for 1 s.
    let mut e = EgoState {
        x: 0.0,
        y: 0.0,
        heading: 0.0,
        v: 8.0,
    };
    let mut yaw = Vec::new();
    let mut head = Vec::new();
    let mut xi_lin = frame.path_state(&e);
    for k in 0..20 {
        let a_d = if k < 10 { 1.0 } else { -1.0 };
        let nu = PathControl { a_s: 0.0, a_d };
        let cmd = command_from_path_control(&e, &frame, &nu, 0.1, &lim);
        e = step_unicycle(&e, &cmd, 0.1);
        xi_lin = model.step(&xi_lin, &nu);
        yaw.push(cmd.yaw_rate);
        head.push(e.heading);
    }
    assert!(yaw[..10].iter().all(|&w| w > 0.0), "{yaw:?}");
    assert!(yaw[10..].iter().all(|&w| w < 0.0), "{yaw:?}");
    assert!(head[..19].iter().all(|&h| h > 0.0));
    assert!(head[19].abs() < 1e-6);
    // The unicycle tracks the linear model's lateral motion closely (1 m lane change).
    let xi = frame.path_state(&e);
    assert!((xi_lin.d - 1.0).abs() < 1e-12);
    assert!((xi.d - xi_lin.d).abs() < 0.02, "{} vs {}", xi.d, xi_lin.d);
    assert!(xi.d_dot.abs() < 1e-6);
}

#[test]
fn bounds_bind() {
    let frame = PathFrame {
        origin: Vec2::new(0.0, 0.0),
        heading: 0.0,
        bend: None,
    };
    let lim = limits();
    let e = EgoState {
        x: 0.0,
        y: 0.0,
        heading: 0.0,
        v: 1.0,
    };
    let cmd = command_from_path_control(
        &e,
        &frame,
        &PathControl {
            a_s: -50.0,
            a_d: 40.0,
        },
        0.1,
        &lim,
    );
    assert_eq!(cmd.yaw_rate, 0.6);
    assert!(cmd.accel >= -6.0 && cmd.accel <= 3.0);
    // Never reverses: from 0.2 m/s, full braking stops in one step and no further.
    let e = EgoState {
        x: 0.0,
        y: 0.0,
        heading: 0.0,
        v: 0.2,
    };
    let cmd = command_from_path_control(
        &e,
        &frame,
        &PathControl {
            a_s: -6.0,
            a_d: 0.0,
        },
        0.1,
        &lim,
    );
    assert!((cmd.accel + 2.0).abs() < 1e-12);
    assert_eq!(step_unicycle(&e, &cmd, 0.1).v, 0.0);
}

#[test]
fn human_stops_rather_than_reverses() {
    let h = HumanState { s: 0.0, v: 1.0 };
    let h1 = h.step(-5.0, 0.5);
    assert_eq!(h1.v, 0.0);
    assert!((h1.s - 0.1).abs() < 1e-15);
    let h2 = h.step(2.0, 0.5);
    assert!((h2.s - 0.75).abs() < 1e-15 && (h2.v - 2.0).abs() < 1e-15);
}
