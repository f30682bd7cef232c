//! The paper's Fig. 2: the scene at one step of an episode. The road (with its shaded areas,
//! such as the intersection's conflict square), every vehicle's footprint with an arrow for its
//! velocity labelled with its speed, the paths driven so far, and a box with the belief over
//! intents at that step; the box and the legend go to the corners the scene leaves empty. The
//! view follows the cars along the road where their conflict runs along a shared axis (the
//! merge) and shows the road's whole view otherwise (the intersection's junction).

use crate::PlotError;
use crate::panel::{
    Bounds, Drawing, EGO, FONT, Format, Grid, HUMAN, TRAFFIC, X_LABELS, belief_at, draw_legend,
    equal_aspect, err, finite_corners, footprint, intent_color, intents, legend_areas, legend_line,
    legend_position, line, plot_dims, refuse, road_bounds, runs_inside, sample_rect, titled,
    top_down, write_pair,
};
use beliefsteer::episode::Trace;
use beliefsteer::geometry::Vec2;
use beliefsteer::scenario::{Road, Scenario};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::ops::Range;
use std::path::Path;

/// Size of [`render_snapshot`]'s figure of `scenario` in pixels: wide where the conflict plays
/// out along a shared axis ([`beliefsteer::scenario::Interaction::lateral`]: the merge), where
/// the view follows the cars along a long road; square for crossing paths (the intersection),
/// where it shows the junction.
pub fn snapshot_size(scenario: &Scenario) -> (u32, u32) {
    if follows_cars(scenario) {
        (1400, 700)
    } else {
        (1000, 1000)
    }
}

/// Whether the snapshot's view follows the cars along the road rather than showing the road's
/// whole view: in a shared-axis conflict the place of interaction moves with them.
fn follows_cars(scenario: &Scenario) -> bool {
    scenario.interaction().lateral()
}

/// How far the view that follows the cars reaches behind and ahead of them along the ego's
/// direction of travel, and beyond the road's view across it (m).
const BEHIND: f64 = 15.0;
const AHEAD: f64 = 8.0;
const ACROSS: f64 = 1.5;

/// Draws the scene at row `step` of the trace (the paper's Fig. 2) into `{stem}.png` and
/// `{stem}.svg` ([`snapshot_size`] of the scenario): the road with its shaded areas (the
/// intersection's conflict square); every vehicle's footprint with an arrow for its velocity
/// (the distance covered in one second) labelled with its speed; the ego's path so far (and, faint, the
/// humans'); and, when the trace has `pi_*` diagnostics, a box with the belief over intents at
/// that step (at the last step with one when this step has none). A step past the trace's end,
/// or an empty trace, is an error.
pub fn render_snapshot(
    trace: &Trace,
    scenario: &Scenario,
    step: usize,
    stem: &Path,
) -> Result<(), PlotError> {
    if trace.rows.is_empty() {
        return Err(refuse(stem, "the trace has no rows"));
    }
    if step >= trace.rows.len() {
        return Err(refuse(
            stem,
            format!(
                "step {step} is past the trace's end (it has {} rows, steps 0 to {})",
                trace.rows.len(),
                trace.rows.len() - 1
            ),
        ));
    }
    let fig = Snapshot::new(trace, scenario, step);
    write_pair(&fig, snapshot_size(scenario), stem)
}

/// An intent's name, probability and colour.
type BeliefEntry = (String, f64, RGBColor);

/// A vehicle as the snapshot draws it.
struct Vehicle {
    corners: [Vec2; 4],
    centre: Vec2,
    /// Unit vector of the direction of travel.
    dir: Vec2,
    speed: f64,
    color: RGBColor,
    label: Option<String>,
}

struct Snapshot<'a> {
    scenario: &'a Scenario,
    road: Road,
    trace: &'a Trace,
    step: usize,
    title: String,
    /// The belief shown: (time of the row it is from, (intent, pi, colour)).
    belief: Option<(f64, Vec<BeliefEntry>)>,
    /// Intents the trace has, when no row up to `step` had a complete belief.
    belief_missing: bool,
    true_type: Option<&'static str>,
}

impl<'a> Snapshot<'a> {
    fn new(trace: &'a Trace, scenario: &'a Scenario, step: usize) -> Self {
        let row = &trace.rows[step];
        let when = format!("t = {:.1} s (step {})", row.t, row.step);
        let title = match &trace.summary {
            Some(s) => format!(
                "{} · {} · seed {} trial {} · human {} · {when}",
                s.scenario,
                s.planner,
                s.seed,
                s.trial,
                s.human_type.name()
            ),
            None => format!("{} · {when}", scenario.name()),
        };
        let ints = intents(trace);
        let belief = trace.rows[..=step].iter().rev().find_map(|r| {
            belief_at(r, &ints).map(|pi| {
                let entries = ints
                    .iter()
                    .zip(pi)
                    .enumerate()
                    .map(|(k, ((n, _), p))| (n.clone(), p, intent_color(n, k)))
                    .collect();
                (r.t, entries)
            })
        });
        Self {
            scenario,
            road: scenario.model.road(),
            trace,
            step,
            title,
            belief_missing: belief.is_none() && !ints.is_empty(),
            belief,
            true_type: trace.summary.as_ref().map(|s| s.human_type.name()),
        }
    }

    /// Every vehicle at the step, traffic first, the ego last.
    fn vehicles(&self) -> Vec<Vehicle> {
        let row = &self.trace.rows[self.step];
        let mut out = Vec::new();
        for (i, (h, lane)) in row.humans.iter().zip(&self.trace.lanes).enumerate().rev() {
            let rect = self.scenario.human_rect(lane, h.s);
            let (color, label) = if i == 0 {
                (HUMAN, Some("human 0 (interacting)".to_string()))
            } else {
                (TRAFFIC, None)
            };
            out.push(Vehicle {
                corners: rect.corners(),
                centre: rect.center,
                dir: Vec2::from_heading(lane.heading_at(h.s)),
                speed: h.v,
                color,
                label,
            });
        }
        let rect = self.scenario.ego_rect(&row.ego);
        out.push(Vehicle {
            corners: rect.corners(),
            centre: rect.center,
            dir: Vec2::from_heading(row.ego.heading),
            speed: row.ego.v,
            color: EGO,
            label: Some("ego".to_string()),
        });
        out
    }

    /// The view: the ego and the interacting human with their arrows; then, when the view
    /// follows the cars ([`follows_cars`]), [`BEHIND`] and [`AHEAD`] of them along the ego's
    /// direction of travel and the road's view across it, widened by [`ACROSS`]; else the
    /// road's view and the ego's path so far.
    fn bounds(&self) -> (Range<f64>, Range<f64>) {
        let mut b = Bounds::new();
        let rows = &self.trace.rows[..=self.step];
        let vehicles = self.vehicles();
        // The ego and the interacting human (traffic shows when it is in view).
        let n = vehicles.len();
        for v in vehicles.iter().skip(n.saturating_sub(2)) {
            for p in &v.corners {
                b.add((p.x, p.y));
            }
            let tip = v.centre + v.dir * v.speed.abs().min(50.0);
            b.add((tip.x, tip.y));
        }
        let (lo, hi) = self.road.view;
        let centre = (lo + hi) * 0.5;
        let half = |a: f64, b: f64| (0.5 * (b - a)).max(25.0);
        let (hx, hy) = (half(lo.x, hi.x), half(lo.y, hi.y));
        let fallback = (centre.x - hx..centre.x + hx, centre.y - hy..centre.y + hy);
        if follows_cars(self.scenario) {
            let dir = vehicles.last().map_or(Vec2::new(1.0, 0.0), |ego| ego.dir);
            // Along x unless clearly along y (a heading that is not finite counts as along x).
            let finite = dir.x.is_finite() && dir.y.is_finite();
            let along_x = !finite || dir.x.abs() >= dir.y.abs();
            let (forward, s) = if along_x { (dir.x, b.x) } else { (dir.y, b.y) };
            let (back, ahead) = if forward < 0.0 {
                (s.1 + BEHIND, s.0 - AHEAD)
            } else {
                (s.0 - BEHIND, s.1 + AHEAD)
            };
            if along_x {
                b.add((back, lo.y - ACROSS));
                b.add((ahead, hi.y + ACROSS));
            } else {
                b.add((lo.x - ACROSS, back));
                b.add((hi.x + ACROSS, ahead));
            }
        } else {
            road_bounds(&self.road, &mut b);
            // The ego's path so far.
            for r in rows {
                b.add((r.ego.x, r.ego.y));
            }
        }
        b.ranges(2.0, fallback)
    }

    fn draw_belief_box<DB: DrawingBackend>(
        &self,
        plot: &DrawingArea<DB, Shift>,
        corner: &SeriesLabelPosition,
        (bw, bh): (i32, i32),
    ) -> Result<(), String> {
        let (pw, ph) = plot.dim_in_pixel();
        let (pw, ph) = (pw as i32, ph as i32);
        let m = 10;
        let (x0, y0) = match corner {
            SeriesLabelPosition::UpperLeft => (m, m),
            SeriesLabelPosition::LowerLeft => (m, ph - bh - m),
            SeriesLabelPosition::LowerRight => (pw - bw - m, ph - bh - m),
            _ => (pw - bw - m, m),
        };
        plot.draw(&Rectangle::new(
            [(x0, y0), (x0 + bw, y0 + bh)],
            WHITE.mix(0.92).filled(),
        ))
        .map_err(err)?;
        plot.draw(&Rectangle::new(
            [(x0, y0), (x0 + bw, y0 + bh)],
            BLACK.mix(0.5).stroke_width(1),
        ))
        .map_err(err)?;
        let text = |s: String, x: i32, y: i32, size: u32, color: RGBAColor| {
            plot.draw(&Text::new(
                s,
                (x, y),
                (FONT, size)
                    .into_font()
                    .color(&color)
                    .pos(Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(err)
        };
        let mut y = y0 + 18;
        match &self.belief {
            Some((t, entries)) => {
                text(
                    format!("belief over intents at t = {t:.1} s"),
                    x0 + 10,
                    y,
                    16,
                    BLACK.to_rgba(),
                )?;
                for (name, p, color) in entries {
                    y += 26;
                    text(name.clone(), x0 + 10, y, 15, BLACK.to_rgba())?;
                    let bar_x = x0 + 120;
                    let full = bw - 120 - 60;
                    let len = (p.clamp(0.0, 1.0) * f64::from(full)).round() as i32;
                    plot.draw(&Rectangle::new(
                        [(bar_x, y - 8), (bar_x + full, y + 8)],
                        BLACK.mix(0.08).filled(),
                    ))
                    .map_err(err)?;
                    plot.draw(&Rectangle::new(
                        [(bar_x, y - 8), (bar_x + len, y + 8)],
                        color.mix(0.85).filled(),
                    ))
                    .map_err(err)?;
                    text(format!("{p:.2}"), bar_x + full + 8, y, 15, BLACK.to_rgba())?;
                }
            }
            None => {
                text(
                    "belief: not recorded up to this step".into(),
                    x0 + 10,
                    y,
                    15,
                    BLACK.to_rgba(),
                )?;
            }
        }
        if let Some(t) = self.true_type {
            y += 26;
            text(format!("true type: {t}"), x0 + 10, y, 14, BLACK.mix(0.65))?;
        }
        Ok(())
    }
}

impl Drawing for Snapshot<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        _format: Format,
    ) -> Result<(), String> {
        let body = titled(root, &self.title, 22)?;
        let (w, h) = body.dim_in_pixel();
        let (pw, ph) = plot_dims(w, h, X_LABELS, 0);
        let (xr, yr) = self.bounds();
        let (xr, yr) = equal_aspect(xr, yr, pw, ph);
        let mut points = Vec::new();
        let mut chart = top_down(
            &body,
            &self.road,
            &xr,
            &yr,
            "y (m)",
            Grid::OverRoad,
            &mut points,
        )?;
        let rows = &self.trace.rows[..=self.step];
        // Past paths: the humans' faint, the ego's bold.
        for (i, lane) in self.trace.lanes.iter().enumerate() {
            let pts = rows.iter().map(|r| {
                r.humans.get(i).map_or((f64::NAN, f64::NAN), |h| {
                    let p = lane.point(h.s);
                    (p.x, p.y)
                })
            });
            let color = if i == 0 { HUMAN } else { TRAFFIC };
            for run in runs_inside(pts, &xr, &yr) {
                points.extend(run.iter().copied());
                line(&mut chart, run, color.mix(0.45).stroke_width(2))?;
            }
        }
        for run in runs_inside(rows.iter().map(|r| (r.ego.x, r.ego.y)), &xr, &yr) {
            points.extend(run.iter().copied());
            line(&mut chart, run, EGO.stroke_width(3))?;
        }
        // Footprints and velocity arrows.
        let mut labels: Vec<(String, RGBColor, u32)> = Vec::new();
        for Vehicle {
            corners: c,
            centre,
            dir,
            speed: v,
            color,
            label,
        } in self.vehicles()
        {
            let inside = xr.contains(&centre.x) && yr.contains(&centre.y);
            if !inside {
                continue;
            }
            points.extend(c.iter().map(|p| (p.x, p.y)));
            if finite_corners(&c) {
                footprint(&mut chart, &c, color, 0.75)?;
            }
            // Traffic is labelled once, at the first car in view.
            match label {
                Some(l) => labels.push((l, color, 3)),
                None if !labels.iter().any(|l| l.1 == TRAFFIC) => {
                    labels.push(("traffic".to_string(), TRAFFIC, 2));
                }
                None => {}
            }
            if !(v.is_finite() && dir.x.is_finite() && dir.y.is_finite()) || v.abs() < 0.05 {
                continue;
            }
            let tip = centre + dir * v;
            let head = (0.12 * v.abs()).clamp(0.6, 1.5);
            let back = dir * (-head * v.signum());
            let side = back.perp() * 0.5;
            let arrow = BLACK.stroke_width(2);
            let (cx, cy) = (centre.x, centre.y);
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(cx, cy), (tip.x, tip.y)],
                    arrow,
                )))
                .map_err(err)?;
            let (l, r) = (tip + back + side, tip + back - side);
            chart
                .draw_series(std::iter::once(Polygon::new(
                    vec![(tip.x, tip.y), (l.x, l.y), (r.x, r.y)],
                    BLACK.filled(),
                )))
                .map_err(err)?;
            points.push((tip.x, tip.y));
            // The ego's speed below its arrow's tip, the others' above theirs.
            let (v_pos, dy) = if color == EGO {
                (VPos::Top, -0.4)
            } else {
                (VPos::Bottom, 0.4)
            };
            let style = (FONT, 14)
                .into_font()
                .color(&BLACK)
                .pos(Pos::new(HPos::Left, v_pos));
            chart
                .draw_series(std::iter::once(Text::new(
                    format!("{v:.1} m/s"),
                    (tip.x + 0.4, tip.y + dy),
                    style,
                )))
                .map_err(err)?;
        }
        // The belief box, in the emptiest corner; the legend in the emptiest of the others.
        let plot = chart.plotting_area().strip_coord_spec();
        let (plot_w, plot_h) = plot.dim_in_pixel();
        let show_box = self.belief.is_some() || self.belief_missing;
        let n_lines = self.belief.as_ref().map_or(1, |b| b.1.len() + 1)
            + usize::from(self.true_type.is_some());
        let (bw, bh) = (340, 14 + 26 * n_lines as i32);
        if show_box {
            let fw = f64::from(bw + 20) / f64::from(plot_w.max(1));
            let fh = f64::from(bh + 20) / f64::from(plot_h.max(1));
            let corner = legend_position(&points, &xr, &yr, fw, fh);
            self.draw_belief_box(&plot, &corner, (bw, bh))?;
            // Keep the legend out of that corner.
            let (dx, dy) = (xr.end - xr.start, yr.end - yr.start);
            let (right, upper) = match corner {
                SeriesLabelPosition::UpperLeft => (false, true),
                SeriesLabelPosition::LowerLeft => (false, false),
                SeriesLabelPosition::LowerRight => (true, false),
                _ => (true, true),
            };
            let xs = if right {
                (xr.end - fw * dx, xr.end)
            } else {
                (xr.start, xr.start + fw * dx)
            };
            let ys = if upper {
                (yr.end - fh * dy, yr.end)
            } else {
                (yr.start, yr.start + fh * dy)
            };
            for _ in 0..50 {
                sample_rect(&mut points, xs, ys);
            }
        }
        for (l, color, width) in labels.iter().rev() {
            legend_line(&mut chart, l, color.stroke_width(*width))?;
        }
        legend_areas(&mut chart, &self.road)?;
        legend_line(
            &mut chart,
            "velocity (1 s of travel)",
            BLACK.stroke_width(2),
        )?;
        let pos = legend_position(&points, &xr, &yr, 0.3, 0.3);
        draw_legend(&mut chart, pos, 15, 8)
    }
}
