//! Tests of `beliefsteer::rng`.

use beliefsteer::rng::*;

/// Known-answer vectors of Random123's `kat_vectors` for philox4x32-10.
#[test]
fn philox_known_answers() {
    assert_eq!(
        philox4x32_10([0; 4], [0; 2]),
        [0x6627_e8d5, 0xe169_c58d, 0xbc57_ac4c, 0x9b00_dbd8]
    );
    assert_eq!(
        philox4x32_10([u32::MAX; 4], [u32::MAX; 2]),
        [0x408f_276d, 0x41c8_3b0e, 0xa20b_c7c6, 0x6d54_51fd]
    );
    assert_eq!(
        philox4x32_10(
            [0x243f_6a88, 0x85a3_08d3, 0x1319_8a2e, 0x0370_7344],
            [0xa409_3822, 0x299f_31d0]
        ),
        [0xd16c_fe09, 0x94fd_cceb, 0x5001_e420, 0x2412_6ea1]
    );
}

#[test]
fn streams_are_reproducible_and_distinct() {
    let a: Vec<u32> = {
        let mut r = CounterRng::new(7, 3, Stream::InitialCondition, 0);
        (0..9).map(|_| r.next_u32()).collect()
    };
    let b: Vec<u32> = {
        let mut r = CounterRng::new(7, 3, Stream::InitialCondition, 0);
        (0..9).map(|_| r.next_u32()).collect()
    };
    assert_eq!(a, b);
    let mut c = CounterRng::new(7, 4, Stream::InitialCondition, 0);
    assert_ne!(a[0], c.next_u32());
}

#[test]
fn uniforms_are_open_and_normals_are_standard() {
    assert!(u01(0) > 0.0 && u01(u32::MAX) < 1.0);
    let mut r = CounterRng::new(1, 0, Stream::SensorNoise, 0);
    let n = 200_000;
    let xs: Vec<f64> = (0..n).map(|_| r.normal()).collect();
    let mean = xs.iter().sum::<f64>() / n as f64;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    // Standard errors: 1/sqrt(n) = 0.0022 for the mean, sqrt(2/n) = 0.0032 for the variance.
    assert!(mean.abs() < 0.01, "mean {mean}");
    assert!((var - 1.0).abs() < 0.015, "variance {var}");
}
