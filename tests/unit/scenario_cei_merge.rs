//! Tests of `beliefsteer::scenario::cei_merge`.

use beliefsteer::scenario::cei_merge::*;

/// The exact bounds at the original's sample points and the fitted lines, as the original
/// computes them (values read off its run: the data README of `tests/data/cei_reference`).
#[test]
fn bounds_match_the_original() {
    let t = Track::default();
    assert!((t.merge_y() - 48.41229182759271).abs() < 1e-12);
    assert_eq!(t.exact_bounds(44.0), None);
    for (d, lo, hi) in [
        (44.3, 44.2643, 48.8051),
        (46.0, 44.2643, 50.6750),
        (48.0, 44.2643, 52.7171),
        (49.0, 44.4705, 53.6853),
        (50.0, 45.3455, 54.6536),
        (51.0, 46.3147, 55.5),
        (53.0, 48.2922, 57.5),
        (60.0, 55.5, 64.5),
    ] {
        let (a, b) = t.exact_bounds(d).unwrap();
        assert!(
            (a - lo).abs() < 1e-4 && (b - hi).abs() < 1e-4,
            "{d}: {a} {b}"
        );
    }
    let c = t.collision_bounds();
    assert!((c.upper_threshold - 44.264314988413325).abs() < 1e-9);
    assert!((c.lower_threshold - 48.764314988413325).abs() < 1e-9);
    assert!((c.lower_constant - 44.26431498841333).abs() < 1e-6, "{c:?}");
    assert!((c.upper_slope - 0.9983222765992179).abs() < 1e-6, "{c:?}");
    assert!(
        (c.upper_intercept - 4.6385676732005265).abs() < 1e-4,
        "{c:?}"
    );
    assert!((c.lower_slope - 1.0019614436839122).abs() < 1e-6, "{c:?}");
    assert!(
        (c.lower_intercept + 4.6650578882765785).abs() < 1e-4,
        "{c:?}"
    );
}
