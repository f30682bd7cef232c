//! What a figure draws of a scenario's road, as data: the engine has no plotting, and a
//! scenario describes its road once ([`super::ScenarioModel::road`]) for every top-down view.
//!
//! Coordinates are world metres. Surfaces may reach far beyond what a view shows (a straight
//! road is written as a long strip); views clip them to their own range.

use crate::geometry::Vec2;

/// How a line of the road is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineStyle {
    /// A road edge (solid).
    Edge,
    /// A lane marking (dashed).
    Marking,
    /// The end of a lane, which the ego must not reach (thick, in the warning colour).
    Barrier,
    /// A reference line that is not painted on the road (thin, dashed: the merge point).
    Reference,
}

/// A polyline on the road.
#[derive(Debug, Clone, PartialEq)]
pub struct RoadLine {
    pub points: Vec<Vec2>,
    pub style: LineStyle,
}

/// Where a label sits relative to its point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    /// The label's left end, vertically centred, at the point.
    Left,
    /// The label's bottom centre at the point.
    Below,
}

/// A text label on the road, in the colour of the line style it names.
#[derive(Debug, Clone, PartialEq)]
pub struct RoadLabel {
    pub text: String,
    pub at: Vec2,
    pub anchor: Anchor,
    pub style: LineStyle,
}

/// A shaded area (the conflict zone), named for legends.
#[derive(Debug, Clone, PartialEq)]
pub struct RoadArea {
    pub name: String,
    /// A convex polygon.
    pub polygon: Vec<Vec2>,
}

/// A scenario's road.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Road {
    /// The width of one lane (m): the scale of margins around the road in views.
    pub lane_width: f64,
    /// The corners (lower left, upper right) of the region every top-down view shows at least.
    pub view: (Vec2, Vec2),
    /// Paved areas, convex polygons.
    pub surfaces: Vec<Vec<Vec2>>,
    /// Shaded areas, drawn over the surfaces.
    pub areas: Vec<RoadArea>,
    /// Edges, markings and reference lines, drawn over the areas.
    pub lines: Vec<RoadLine>,
    pub labels: Vec<RoadLabel>,
}

impl Road {
    /// A rectangle `[x0, x1] x [y0, y1]` as a counter-clockwise polygon.
    pub fn rect(x0: f64, x1: f64, y0: f64, y1: f64) -> Vec<Vec2> {
        vec![
            Vec2::new(x0, y0),
            Vec2::new(x1, y0),
            Vec2::new(x1, y1),
            Vec2::new(x0, y1),
        ]
    }

    /// A straight line of `style` from `a` to `b`.
    pub fn line(a: (f64, f64), b: (f64, f64), style: LineStyle) -> RoadLine {
        RoadLine {
            points: vec![Vec2::new(a.0, a.1), Vec2::new(b.0, b.1)],
            style,
        }
    }
}
