//! Tests of `beliefsteer::risk::fast::kernel`.

use beliefsteer::risk::fast::kernel::*;
use beliefsteer::risk::fast::lanes::{D8, W};

/// `-q ln q` and its derivative at weights down to the smallest subnormal: finite, and the
/// f64 values (the product rule through `ln`'s `dq / q` overflowed there and made NaN, which
/// reached the planner's QPs as failed solves).
#[test]
fn entropy_terms_stay_finite_for_tiny_weights() {
    let qs = [
        0.0f32, 1e-45, 1e-42, 1e-40, 1.1e-38, 2e-38, 1e-30, 1e-6, 0.3, 1.0,
    ];
    let mut q = D8::<1>::cst(0.0);
    for (chunk, _) in qs.chunks(W).zip(0..) {
        for (l, &x) in chunk.iter().enumerate() {
            q.v.0[l] = x;
            q.d[0].0[l] = 3.0 * x + 1e-3;
        }
        let h = neg_x_ln_x(q);
        for (l, &x) in chunk.iter().enumerate() {
            let (v, d) = (f64::from(h.v.0[l]), f64::from(h.d[0].0[l]));
            assert!(v.is_finite() && d.is_finite(), "q = {x:e}: {v} {d}");
            let x = f64::from(x);
            let dq = f64::from(q.d[0].0[l]);
            let (want_v, want_d) = if x > 0.0 {
                (-x * x.ln(), -(x.ln() + 1.0) * dq)
            } else {
                (0.0, 0.0)
            };
            assert!(
                (v - want_v).abs() <= 1e-6 * want_v.abs() + 1e-44,
                "q = {x:e}: {v}"
            );
            assert!(
                (d - want_d).abs() <= 1e-6 * want_d.abs() + 1e-44,
                "q = {x:e}: {d}"
            );
        }
        q = D8::cst(0.0);
    }
}
