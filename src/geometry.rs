//! Plane geometry: points, oriented rectangles (vehicle footprints), overlap and distance.
//!
//! A collision is an overlap of the interiors of two oriented rectangles, decided by the
//! separating-axis theorem: two convex polygons are disjoint exactly when the projections onto one
//! of their edge normals are disjoint. Rectangles that only touch (share boundary points, zero
//! overlap area) do not collide.

use serde::{Deserialize, Serialize};

/// A point or vector in the world frame (m).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vec2 {
    pub x: f64,
    pub y: f64,
}

impl Vec2 {
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }
    /// The unit vector at `heading` radians from the x axis.
    pub fn from_heading(heading: f64) -> Self {
        let (s, c) = heading.sin_cos();
        Self { x: c, y: s }
    }
    pub fn dot(self, o: Self) -> f64 {
        self.x * o.x + self.y * o.y
    }
    pub fn norm(self) -> f64 {
        self.x.hypot(self.y)
    }
    /// Rotated by +90 degrees.
    pub fn perp(self) -> Self {
        Self::new(-self.y, self.x)
    }
}

impl std::ops::Add for Vec2 {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::new(self.x + o.x, self.y + o.y)
    }
}
impl std::ops::Sub for Vec2 {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::new(self.x - o.x, self.y - o.y)
    }
}
impl std::ops::Mul<f64> for Vec2 {
    type Output = Self;
    fn mul(self, k: f64) -> Self {
        Self::new(self.x * k, self.y * k)
    }
}

/// A rectangle centred at `center`, its length along `heading`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedRect {
    pub center: Vec2,
    /// Radians from the world x axis.
    pub heading: f64,
    /// Extent along the heading (m).
    pub length: f64,
    /// Extent across the heading (m).
    pub width: f64,
}

impl OrientedRect {
    pub fn new(center: Vec2, heading: f64, length: f64, width: f64) -> Self {
        Self {
            center,
            heading,
            length,
            width,
        }
    }

    /// Corners, counter-clockwise from the front left.
    pub fn corners(&self) -> [Vec2; 4] {
        let f = Vec2::from_heading(self.heading) * (0.5 * self.length);
        let l = Vec2::from_heading(self.heading).perp() * (0.5 * self.width);
        let c = self.center;
        [c + f + l, c - f + l, c - f - l, c + f - l]
    }

    /// Whether the interiors of the two rectangles intersect (touching is not overlapping).
    pub fn overlaps(&self, other: &Self) -> bool {
        let (a, b) = (self.corners(), other.corners());
        let axes = [
            Vec2::from_heading(self.heading),
            Vec2::from_heading(self.heading).perp(),
            Vec2::from_heading(other.heading),
            Vec2::from_heading(other.heading).perp(),
        ];
        // Projections are compared with a tolerance of a few ulps of the coordinates so that
        // rectangles that touch exactly are not reported as overlapping because of rounding.
        let scale = 1.0 + self.center.norm().max(other.center.norm()) + self.length + other.length;
        let tol = 1e-12 * scale;
        axes.iter().all(|&ax| {
            let (amin, amax) = project(&a, ax);
            let (bmin, bmax) = project(&b, ax);
            amax - bmin > tol && bmax - amin > tol
        })
    }

    /// Euclidean distance between the two rectangles (0 when they overlap or touch).
    pub fn distance(&self, other: &Self) -> f64 {
        if self.overlaps(other) {
            return 0.0;
        }
        let (a, b) = (self.corners(), other.corners());
        let mut best = f64::INFINITY;
        for i in 0..4 {
            let (a0, a1) = (a[i], a[(i + 1) % 4]);
            let (b0, b1) = (b[i], b[(i + 1) % 4]);
            for j in 0..4 {
                best = best.min(point_segment_distance(b[j], a0, a1));
                best = best.min(point_segment_distance(a[j], b0, b1));
            }
        }
        best
    }
}

fn project(pts: &[Vec2; 4], axis: Vec2) -> (f64, f64) {
    pts.iter()
        .map(|p| p.dot(axis))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        })
}

/// Distance from `p` to the segment `a`-`b`.
pub fn point_segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f64 {
    let ab = b - a;
    let len2 = ab.dot(ab);
    let t = if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm()
}

/// The intersection of the polygon `subject` with the convex polygon `clip` (counter-clockwise),
/// by Sutherland-Hodgman clipping against each of `clip`'s edges; empty when they do not meet.
pub fn clip_convex(subject: &[Vec2], clip: &[Vec2]) -> Vec<Vec2> {
    let mut out: Vec<Vec2> = subject.to_vec();
    for i in 0..clip.len() {
        if out.is_empty() {
            break;
        }
        let (a, b) = (clip[i], clip[(i + 1) % clip.len()]);
        let edge = b - a;
        // > 0: left of the edge (inside a counter-clockwise polygon).
        let side = |p: Vec2| edge.x * (p.y - a.y) - edge.y * (p.x - a.x);
        let input = std::mem::take(&mut out);
        for j in 0..input.len() {
            let (p, q) = (input[j], input[(j + 1) % input.len()]);
            let (sp, sq) = (side(p), side(q));
            if sp >= 0.0 {
                out.push(p);
            }
            if (sp >= 0.0) != (sq >= 0.0) {
                let t = sp / (sp - sq);
                out.push(p + (q - p) * t);
            }
        }
    }
    out
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut r = a.rem_euclid(t);
    if r > std::f64::consts::PI {
        r -= t;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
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
}
