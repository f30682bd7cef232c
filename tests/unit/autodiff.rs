//! Tests of `beliefsteer::autodiff`.

use beliefsteer::autodiff::*;

fn f<T: Real>(x: T, y: T) -> T {
    (x * y + x.exp() / (y + 2.0)).sqrt() + (x - y * 0.5).sigmoid() * (y * y + 1.0).ln() - x / 3.0
}

#[test]
fn derivatives_match_central_differences() {
    for (x, y) in [(0.3, 1.2), (0.7, 2.5), (1.5, 0.1)] {
        let d = f(Dual::<2>::var(x, 0), Dual::<2>::var(y, 1));
        assert_eq!(d.v, f(x, y));
        let h = 1e-6;
        let fx = (f(x + h, y) - f(x - h, y)) / (2.0 * h);
        let fy = (f(x, y + h) - f(x, y - h)) / (2.0 * h);
        assert!((d.d[0] - fx).abs() < 1e-8, "{} vs {fx}", d.d[0]);
        assert!((d.d[1] - fy).abs() < 1e-8, "{} vs {fy}", d.d[1]);
    }
}

/// Every lane of a lane vector is bit for bit the scalar computation, on both branches of
/// the sigmoid and through the special values.
#[test]
fn lanes_compute_each_lane_as_the_scalar() {
    let xs = [0.3, -0.7, 1.5, -800.0, 0.0, -0.0, f64::INFINITY, f64::NAN];
    let ys = [1.2, 2.5, 0.1, 3.0, -1.0, 0.5, 2.0, 1.0];
    let got = f(Lanes(xs), Lanes(ys));
    for l in 0..xs.len() {
        assert_eq!(got.0[l].to_bits(), f(xs[l], ys[l]).to_bits(), "lane {l}");
        let s = Real::sigmoid(Lanes(xs)).0[l];
        assert_eq!(s.to_bits(), Real::sigmoid(xs[l]).to_bits(), "lane {l}");
    }
}

#[test]
fn sigmoid_is_stable_far_out() {
    assert_eq!(Real::sigmoid(800.0f64), 1.0);
    assert_eq!(Real::sigmoid(-800.0f64), 0.0);
    let d = Real::sigmoid(Dual::<1>::var(-800.0, 0));
    assert_eq!(d.v, 0.0);
    assert!(d.d[0].is_finite());
}
