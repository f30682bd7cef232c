//! Tests of `beliefsteer::risk::fast::lanes`.

use beliefsteer::risk::fast::lanes::*;

/// Every lane of `f` over `xs` against `g` in f64: the worst error as `err(got, want)`.
fn worst(
    xs: impl Iterator<Item = f32>,
    f: impl Fn(F8) -> F8,
    g: impl Fn(f64) -> f64,
    err: impl Fn(f64, f64) -> f64,
) -> (f64, f32) {
    let xs: Vec<f32> = xs.collect();
    let mut w = (0.0, 0.0);
    for c in xs.chunks(W) {
        let mut lanes = [c[0]; W];
        lanes[..c.len()].copy_from_slice(c);
        let y = f(F(lanes));
        for (&x, &y) in lanes.iter().zip(&y.0) {
            let e = err(f64::from(y), g(f64::from(x)));
            if e > w.0 || e.is_nan() {
                w = (e, x);
            }
        }
    }
    w
}

fn grid(lo: f32, hi: f32, n: usize) -> impl Iterator<Item = f32> {
    (0..=n).map(move |i| lo + (hi - lo) * (i as f32 / n as f32))
}

fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

#[test]
fn exp_is_within_its_bound_and_its_ends_are_exact() {
    let (e, at) = worst(grid(-87.3, 88.3, 400_000), F8::exp, f64::exp, rel);
    assert!(e <= 2.5e-7, "exp: relative error {e:e} at {at}");
    let y = F([
        -88.0,
        -1e30,
        89.0,
        f32::INFINITY,
        f32::NEG_INFINITY,
        0.0,
        f32::NAN,
        1.0,
    ])
    .exp();
    assert_eq!(
        &y.0[..6],
        &[0.0, 0.0, f32::INFINITY, f32::INFINITY, 0.0, 1.0]
    );
    assert!(y.0[6].is_nan());
    assert!((y.0[7] - std::f32::consts::E).abs() <= f32::EPSILON * 3.0);
}

#[test]
fn ln_is_within_its_bound_over_the_floats() {
    let near = |a: f64, b: f64| (a - b).abs();
    let (e, at) = worst(grid(0.5, 2.0, 400_000), F8::ln, f64::ln, near);
    assert!(e <= 1.2e-7, "ln near 1: absolute error {e:e} at {at}");
    // Every binade, normal and subnormal, at a few mantissas each.
    let xs = (-149..128).flat_map(|k| {
        [1.0f64, 1.1, 1.414, 1.5, 1.9999]
            .map(move |m| (m * 2f64.powi(k)) as f32)
            .into_iter()
            .filter(|x| *x > 0.0 && x.is_finite() && !(0.5..=2.0).contains(x))
    });
    let (e, at) = worst(xs, F8::ln, f64::ln, rel);
    assert!(e <= 2.5e-7, "ln: relative error {e:e} at {at}");
    let y = F([0.0, -1.0, f32::INFINITY, f32::NAN, 1.0, 2.0, 0.5, 1e-45]).ln();
    assert_eq!(y.0[0], f32::NEG_INFINITY);
    assert!(y.0[1].is_nan() && y.0[3].is_nan());
    assert_eq!(y.0[2], f32::INFINITY);
    assert_eq!(y.0[4], 0.0);
    assert!((f64::from(y.0[7]) - f64::from(1e-45f32).ln()).abs() < 1e-5);
}

#[test]
fn cos_sin_tau_is_within_its_bound() {
    for (lo, hi) in [(0.0, 1.0), (-3.0, 3.0), (1000.0, 1001.0)] {
        let tau = std::f64::consts::TAU;
        let abs = |a: f64, b: f64| (a - b).abs();
        let (ec, at) = worst(
            grid(lo, hi, 200_000),
            |u| u.cos_sin_tau().0,
            |u| (tau * u).cos(),
            abs,
        );
        assert!(ec <= 4e-7, "cos: absolute error {ec:e} at {at}");
        let (es, at) = worst(
            grid(lo, hi, 200_000),
            |u| u.cos_sin_tau().1,
            |u| (tau * u).sin(),
            abs,
        );
        assert!(es <= 4e-7, "sin: absolute error {es:e} at {at}");
    }
}

/// `u32 -> f32` rounds to nearest in every lane (the conversion the uniforms start from).
#[test]
fn uniforms_are_the_rounded_words() {
    let words = U([
        0,
        1,
        255,
        1 << 31,
        u32::MAX - 127,
        u32::MAX - 128,
        u32::MAX,
        12345,
    ]);
    let u = words.u01();
    for (w, u) in words.0.iter().zip(u.0) {
        let want = ((f64::from(*w) + 0.5) / 4_294_967_296.0) as f32;
        assert!(
            (u - want).abs() <= want * f32::EPSILON,
            "{w}: {u} vs {want}"
        );
        assert!(u > 0.0 && u <= 1.0);
    }
    let words = U([
        0xFFFF_FFFF,
        0,
        1,
        0x8000_0001,
        0x1234_5678,
        0xDEAD_BEEF,
        0x7FFF_FFFF,
        0xFFFF_FFFE,
    ]);
    for m in [0xD251_1F53u32, 0xCD9E_8D57, 1, u32::MAX] {
        let (hi, lo) = words.mul_hi_lo(m);
        for l in 0..W {
            let p = u64::from(words.0[l]) * u64::from(m);
            assert_eq!(
                (hi.0[l], lo.0[l]),
                ((p >> 32) as u32, p as u32),
                "lane {l}, m {m:#x}"
            );
        }
    }
}

/// The duals' derivatives are the functions' derivatives.
#[test]
fn duals_differentiate() {
    let x = D8::<1>::var(0.7, 0);
    let y = (x * x).exp() / (x.sigmoid() + 1.0) - x.ln() * x.sqrt();
    let f = |x: f64| (x * x).exp() / (1.0 / (1.0 + (-x).exp()) + 1.0) - x.ln() * x.sqrt();
    let h = 1e-6;
    let fd = (f(0.7 + h) - f(0.7 - h)) / (2.0 * h);
    assert!((f64::from(y.v.0[0]) - f(0.7)).abs() < 1e-6);
    assert!((f64::from(y.d[0].0[5]) - fd).abs() < 1e-5 * fd.abs().max(1.0));
}
