//! Tests of `beliefsteer::geometry`.

use beliefsteer::geometry::*;
use proptest::prelude::*;
use std::f64::consts::FRAC_PI_2;

fn car(x: f64, y: f64, h: f64) -> OrientedRect {
    OrientedRect::new(Vec2::new(x, y), h, 4.5, 1.8)
}

#[test]
fn touching_overlapping_and_missing_rectangles() {
    // Bumper to bumper along x: centres exactly one length apart touch, do not overlap.
    let a = car(0.0, 0.0, 0.0);
    assert!(!a.overlaps(&car(4.5, 0.0, 0.0)));
    assert_eq!(a.distance(&car(4.5, 0.0, 0.0)), 0.0);
    // Side by side: centres one width apart touch.
    assert!(!a.overlaps(&car(0.0, 1.8, 0.0)));
    // 1 cm of overlap is a collision.
    assert!(a.overlaps(&car(4.49, 0.0, 0.0)));
    assert!(a.overlaps(&car(0.0, 1.79, 0.0)));
    // Missing by a metre: the distance is that metre.
    assert!(!a.overlaps(&car(5.5, 0.0, 0.0)));
    assert!((a.distance(&car(5.5, 0.0, 0.0)) - 1.0).abs() < 1e-12);
    // Perpendicular T: the other car's side at x = 2.25 + 0.9 touches the front bumper.
    assert!(!a.overlaps(&car(2.25 + 0.9, 0.0, FRAC_PI_2)));
    assert!(a.overlaps(&car(2.25 + 0.89, 0.0, FRAC_PI_2)));
    // Rotated 45 degrees: its rear-left corner sits (2.25 + 0.9) cos45 behind and
    // (2.25 - 0.9) sin45 below its centre; placed so that corner points at the middle of the
    // front bumper from 0.1 m away, the distance is 0.1 m, and 0.1 m closer they overlap.
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let (dx, dy) = ((2.25 + 0.9) * h, (2.25 - 0.9) * h);
    let b = car(2.25 + dx + 0.1, dy, std::f64::consts::FRAC_PI_4);
    assert!(!a.overlaps(&b));
    assert!((a.distance(&b) - 0.1).abs() < 1e-9, "{}", a.distance(&b));
    let c = car(2.25 + dx - 0.1, dy, std::f64::consts::FRAC_PI_4);
    assert!(a.overlaps(&c));
}

#[test]
fn convex_clipping() {
    let sq = |x0: f64, y0: f64, side: f64| {
        vec![
            Vec2::new(x0, y0),
            Vec2::new(x0 + side, y0),
            Vec2::new(x0 + side, y0 + side),
            Vec2::new(x0, y0 + side),
        ]
    };
    // Two unit squares overlapping in a 0.5 x 0.5 square.
    let c = clip_convex(&sq(0.0, 0.0, 1.0), &sq(0.5, 0.5, 1.0));
    let area: f64 = (0..c.len())
        .map(|i| {
            let (p, q) = (c[i], c[(i + 1) % c.len()]);
            0.5 * (p.x * q.y - q.x * p.y)
        })
        .sum();
    assert!((area - 0.25).abs() < 1e-12, "{c:?}");
    assert!(clip_convex(&sq(0.0, 0.0, 1.0), &sq(2.0, 2.0, 1.0)).is_empty());
}

#[test]
fn wrap_angle_range() {
    assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
    assert!((wrap_angle(-0.1) + 0.1).abs() < 1e-15);
}

proptest! {
    #[test]
    fn overlap_is_symmetric_and_rigid(
        x in -10.0..10.0f64, y in -10.0..10.0f64, h1 in -3.2..3.2f64, h2 in -3.2..3.2f64,
        tx in -50.0..50.0f64, ty in -50.0..50.0f64, rot in -3.2..3.2f64,
    ) {
        let a = car(0.0, 0.0, h1);
        let b = car(x, y, h2);
        prop_assert_eq!(a.overlaps(&b), b.overlaps(&a));
        // Moving and rotating both by the same rigid motion changes neither answer.
        let m = |r: &OrientedRect| {
            let (s, c) = rot.sin_cos();
            let p = r.center;
            OrientedRect::new(Vec2::new(c * p.x - s * p.y + tx, s * p.x + c * p.y + ty),
                              r.heading + rot, r.length, r.width)
        };
        let d0 = a.distance(&b);
        let d1 = m(&a).distance(&m(&b));
        prop_assert!((d0 - d1).abs() < 1e-9);
        // Distance is zero exactly when the rectangles overlap or touch; centres within the
        // inscribed radius always overlap, beyond the circumscribed ones never do.
        let dist = (x * x + y * y).sqrt();
        if dist < 1.8 { prop_assert!(a.overlaps(&b)); }
        if dist > 2.0 * (2.25f64.hypot(0.9)) { prop_assert!(!a.overlaps(&b) && d0 > 0.0); }
    }
}
