//! Tests of `beliefsteer::human::idm`.

use beliefsteer::human::idm::*;

const P: IdmParams = IdmParams {
    desired_speed: 10.0,
    time_headway: 1.0,
    accel_max: 1.5,
    decel_comfort: 2.0,
    min_gap: 2.0,
};

#[test]
fn closed_form_values() {
    // Free road at rest: full acceleration; at desired speed: none.
    assert_eq!(P.accel(0.0, None), 1.5);
    assert_eq!(P.accel(10.0, None), 0.0);
    // Following at equal speed 5 m/s with a 14 m gap: s* = 2 + 5 = 7, a = 1.5 (1 - 1/16 - 1/4).
    let a = P.accel(
        5.0,
        Some(Leader {
            gap: 14.0,
            speed: 5.0,
        }),
    );
    assert!((a - 1.5 * (1.0 - 0.0625 - 0.25)).abs() < 1e-12);
    // Closing fast on a stopped car brakes hard.
    assert!(
        P.accel(
            10.0,
            Some(Leader {
                gap: 10.0,
                speed: 0.0
            })
        ) < -5.0
    );
}
