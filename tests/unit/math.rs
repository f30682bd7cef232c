//! Tests of `beliefsteer::math`.

use beliefsteer::math::*;

#[test]
fn nelder_mead_finds_the_rosenbrock_minimum() {
    let rosen = |x: &[f64]| (1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2);
    let (x, v) = nelder_mead(rosen, &[-1.2, 1.0], 0.5, 1e-14, 5000);
    assert!(
        (x[0] - 1.0).abs() < 1e-4 && (x[1] - 1.0).abs() < 1e-4,
        "{x:?}"
    );
    assert!(v < 1e-8, "{v}");
    // A refused region (NaN) is avoided: the minimum of x^2 over x > 0.5 is at its edge.
    let (x, _) = nelder_mead(
        |x: &[f64]| if x[0] > 0.5 { x[0] * x[0] } else { f64::NAN },
        &[2.0],
        0.3,
        1e-12,
        500,
    );
    assert!((x[0] - 0.5).abs() < 1e-3, "{x:?}");
}

#[test]
fn normal_cdf_reference_values() {
    // Reference values of Phi (Abramowitz and Stegun, Table 26.1).
    for (x, p) in [
        (0.0, 0.5),
        (1.0, 0.841_344_746_068_543),
        (-1.0, 0.158_655_253_931_457),
        (1.959_963_984_540_054, 0.975),
        (-3.0, 0.001_349_898_031_630_095),
        (5.0, 0.999_999_713_348_428),
    ] {
        let got = normal_cdf(x);
        assert!(
            (got - p).abs() < 2e-8 * p.max(1e-3) / 1e-3,
            "Phi({x}) = {got}, want {p}"
        );
    }
    assert!(
        (normal_interval_probability(0.0, 1.0, -1.0, 1.0) - 0.682_689_492_137_086).abs() < 1e-7
    );
    assert_eq!(normal_interval_probability(0.0, 1.0, 1.0, -1.0), 0.0);
}

/// Past the cut-off the evaluated fit is exactly 0 (its exponential underflows), so
/// returning 0 or 2 there gives the same bits as evaluating it.
#[test]
fn erfc_tails_are_the_fits_exact_values() {
    let fit = erfc_fit;
    let mut z = 27.0;
    while z < 40.0 {
        for x in [z, -z] {
            assert_eq!(erfc(x).to_bits(), fit(x).to_bits(), "erfc({x})");
        }
        z += 1.0 / 64.0;
    }
    assert_eq!(erfc(27.6), 0.0);
    assert_eq!(erfc(-27.6), 2.0);
    assert_eq!(erfc(f64::INFINITY).to_bits(), fit(f64::INFINITY).to_bits());
    assert!(erfc(f64::NAN).is_nan());
}
