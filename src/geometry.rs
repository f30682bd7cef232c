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
