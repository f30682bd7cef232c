//! Tests of `beliefsteer::planner::apmp`.

use beliefsteer::planner::apmp::*;

#[test]
fn w2_between_gaussians_in_closed_form() {
    let z = [[0.0; 2]; 2];
    // Point masses: the Euclidean distance.
    assert!((w2_gaussian([0.0, 0.0], z, [3.0, 4.0], z) - 5.0).abs() < 1e-12);
    // One dimension: (m1 - m2)^2 + (sd1 - sd2)^2 = 1 + (2 - 0.5)^2 = 3.25.
    let a = [[4.0, 0.0], [0.0, 0.0]];
    let b = [[0.25, 0.0], [0.0, 0.0]];
    assert!((w2_gaussian([1.0, 0.0], a, [0.0, 0.0], b) - 3.25f64.sqrt()).abs() < 1e-12);
    // Diagonal: the axes add: (1-2)^2 + (3-1)^2 + means (2, 0) -> 4 + 1 + 4 = 9.
    let a = [[1.0, 0.0], [0.0, 9.0]];
    let b = [[4.0, 0.0], [0.0, 1.0]];
    assert!((w2_gaussian([0.0, 0.0], a, [2.0, 0.0], b) - 3.0).abs() < 1e-12);
    // I against [[2, 1], [1, 2]] (eigenvalues 3 and 1, square root with trace sqrt 3 + 1):
    // W2^2 = 2 + 4 - 2 (sqrt 3 + 1) = 4 - 2 sqrt 3.
    let i = [[1.0, 0.0], [0.0, 1.0]];
    let c = [[2.0, 1.0], [1.0, 2.0]];
    let want = (4.0 - 2.0 * 3f64.sqrt()).sqrt();
    assert!((w2_gaussian([0.0, 0.0], i, [0.0, 0.0], c) - want).abs() < 1e-12);
    // Symmetric, and zero from a Gaussian to itself.
    assert!(
        (w2_gaussian([1.0, 2.0], c, [0.0, 0.0], i) - w2_gaussian([0.0, 0.0], i, [1.0, 2.0], c))
            .abs()
            < 1e-12
    );
    assert!(w2_gaussian([1.0, 2.0], c, [1.0, 2.0], c) < 1e-7);
}

#[test]
fn blocking_is_strictly_above_the_threshold() {
    assert!(!probe_blocked(0.3, 0.3));
    assert!(probe_blocked(0.300_001, 0.3));
    assert!(!probe_blocked(0.0, 0.3));
    assert!(probe_blocked(f64::NAN, 0.3));
}
