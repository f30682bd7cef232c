//! Tests of `beliefsteer::planner::apih`.

use beliefsteer::planner::apih::*;

#[test]
fn information_radius_limits() {
    // Identical predictions carry no information.
    let ir = information_radius(&[0.2, 0.3, 0.5], &[1.0, 1.0, 1.0], &[0.4, 0.4, 0.4]);
    assert!(ir.abs() < 1e-12, "{ir}");
    // Disjoint ones carry the weights' entropy.
    let w = [0.2, 0.3, 0.5];
    let h: f64 = -w.iter().map(|x: &f64| x * x.ln()).sum::<f64>();
    let ir = information_radius(&w, &[0.0, 100.0, 200.0], &[1.0, 2.0, 0.5]);
    assert!((ir - h).abs() < 1e-9, "{ir} vs {h}");
    // Two equal-weight unit Gaussians two sds apart: JSD between 0 and ln 2, and it grows
    // with the separation.
    let a = information_radius(&[0.5, 0.5], &[0.0, 2.0], &[1.0, 1.0]);
    let b = information_radius(&[0.5, 0.5], &[0.0, 3.0], &[1.0, 1.0]);
    assert!(0.0 < a && a < b && b < std::f64::consts::LN_2, "{a} {b}");
    // Zero weights drop out.
    let c = information_radius(&[0.5, 0.0, 0.5], &[0.0, 50.0, 2.0], &[1.0, 1.0, 1.0]);
    assert!((a - c).abs() < 1e-12);
}
