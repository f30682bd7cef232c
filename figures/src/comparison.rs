//! The paper's Fig. 3: several planners driven from the same start (normally the same seed and
//! trial), their ego trajectories on one top-down view, one colour each, with a dot where each
//! completed the maneuver and the interacting human's path drawn once; below, one panel per
//! planner with its ego's and the human's speed over time. A view much wider than high (the
//! merge) stretches its lateral axis and says by how much.

use crate::PlotError;
use crate::panel::{
    Bounds, Drawing, Format, Grid, HUMAN, TRAFFIC, TimeAxes, X_LABELS, broken_line, dashed,
    draw_legend, equal_aspect, err, finite_corners, finite_max, footprint, label_room, legend_line,
    legend_position, line, outcome_text, planner_colors, plot_dims, refuse, road_bounds,
    runs_inside, time_chart, time_range, titled, top_down, vline, write_pair,
};
use beliefsteer::episode::Trace;
use beliefsteer::scenario::{Road, Scenario};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::ops::Range;
use std::path::Path;

/// Size of [`render_comparison`]'s figure in pixels.
pub const COMPARISON_SIZE: (u32, u32) = (1400, 1200);

/// A road label gets room in the view when the paths come this near its point (m, along either
/// axis).
const LABEL_NEAR: f64 = 30.0;

/// Draws the paper's Fig. 3 into `{stem}.png` and `{stem}.svg` ([`COMPARISON_SIZE`]): the ego
/// trajectories of several planners (`(name, trace)`, normally the same seed and trial) on one
/// top-down view, one colour per planner, the legend naming each with its outcome, a dot where
/// it completed the maneuver, and the interacting human's path drawn once, from the first
/// trace; below, one panel per planner with its ego's and the human's speed over time. When
/// the view is much wider than high (the merge), the lateral axis is stretched and says by
/// how much. No traces, or a trace without rows, is an error.
pub fn render_comparison(
    traces: &[(String, Trace)],
    scenario: &Scenario,
    stem: &Path,
) -> Result<(), PlotError> {
    if traces.is_empty() {
        return Err(refuse(stem, "no traces to compare"));
    }
    if let Some((name, _)) = traces.iter().find(|(_, t)| t.rows.is_empty()) {
        return Err(refuse(stem, format!("the trace of `{name}` has no rows")));
    }
    let fig = Comparison::new(traces, scenario);
    write_pair(&fig, COMPARISON_SIZE, stem)
}

struct Run<'a> {
    name: &'a str,
    trace: &'a Trace,
    color: RGBColor,
    legend: String,
    /// Time and place the maneuver completed.
    completed: Option<(f64, (f64, f64))>,
}

struct Comparison<'a> {
    scenario: &'a Scenario,
    road: Road,
    runs: Vec<Run<'a>>,
    title: String,
    t_range: Range<f64>,
    v_max: f64,
}

impl<'a> Comparison<'a> {
    fn new(traces: &'a [(String, Trace)], scenario: &'a Scenario) -> Self {
        let colors = planner_colors(traces.iter().map(|(n, _)| n.as_str()));
        let maneuver = scenario.model.maneuver();
        let runs: Vec<Run<'a>> = traces
            .iter()
            .zip(colors)
            .map(|((name, trace), color)| {
                let ttc = trace
                    .summary
                    .as_ref()
                    .and_then(|s| s.metrics.time_to_complete);
                let completed = ttc.and_then(|t| {
                    let r = trace.rows.iter().find(|r| r.t >= t - 1e-9)?;
                    Some((t, (r.ego.x, r.ego.y)))
                });
                let legend = match &trace.summary {
                    Some(s) => format!("{name}: {}", outcome_text(&s.metrics, maneuver)),
                    None => name.clone(),
                };
                Run {
                    name,
                    trace,
                    color,
                    legend,
                    completed,
                }
            })
            .collect();
        let (mut t0, mut t1) = (f64::INFINITY, f64::NEG_INFINITY);
        for r in &runs {
            let tr = time_range(&r.trace.rows);
            t0 = t0.min(tr.start);
            t1 = t1.max(tr.end);
        }
        let v_max = finite_max(runs.iter().flat_map(|r| {
            r.trace
                .rows
                .iter()
                .flat_map(|row| std::iter::once(row.ego.v).chain(row.humans.first().map(|h| h.v)))
        }))
        .unwrap_or(1.0);
        let first = &traces[0].1;
        let title = match &first.summary {
            Some(s) => format!(
                "Fig. 3 · {} · seed {} trial {} · human {} · {} planners from the same start",
                s.scenario,
                s.seed,
                s.trial,
                s.human_type.name(),
                runs.len()
            ),
            None => format!("Fig. 3 · {} · {} planners", scenario.name(), runs.len()),
        };
        Self {
            scenario,
            road: scenario.model.road(),
            runs,
            title,
            t_range: t0..t1,
            v_max,
        }
    }

    /// The interacting human's path in the first trace.
    fn human_path(&self) -> Vec<(f64, f64)> {
        let t = self.runs[0].trace;
        let Some(lane) = t.lanes.first() else {
            return Vec::new();
        };
        t.rows
            .iter()
            .map(|r| {
                r.humans.first().map_or((f64::NAN, f64::NAN), |h| {
                    let p = lane.point(h.s);
                    (p.x, p.y)
                })
            })
            .collect()
    }

    fn draw_scene<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let human = self.human_path();
        let mut b = Bounds::new();
        for r in &self.runs {
            for row in &r.trace.rows {
                b.add((row.ego.x, row.ego.y));
            }
        }
        for p in &human {
            b.add(*p);
        }
        let start = self.scenario.ego_rect(&self.runs[0].trace.rows[0].ego);
        for c in start.corners() {
            b.add((c.x, c.y));
        }
        road_bounds(&self.road, &mut b);
        // The road's labels (the merge's ramp end), when the paths come near them.
        let seen = b;
        for l in &self.road.labels {
            let (x, y) = (l.at.x, l.at.y);
            let dx = (seen.x.0 - x).max(x - seen.x.1);
            let dy = (seen.y.0 - y).max(y - seen.y.1);
            if dx.max(dy) < LABEL_NEAR {
                label_room(l, &mut b);
            }
        }
        let (lo, hi) = self.road.view;
        let (xr, yr) = b.ranges(2.0, (lo.x - 50.0..hi.x + 50.0, lo.y..hi.y));
        let (aw, ah) = area.dim_in_pixel();
        let (pw, ph) = plot_dims(aw, ah, X_LABELS, 0);
        let (dx, dy) = (xr.end - xr.start, yr.end - yr.start);
        // Pixels per metre along y over along x when the view fills the panel.
        let stretch = (ph / dy) / (pw / dx);
        let (xr, yr, ydesc) = if stretch > 1.25 {
            (xr, yr, format!("y (m) · lateral scale ×{stretch:.1}"))
        } else {
            let (x, y) = equal_aspect(xr, yr, pw, ph);
            (x, y, "y (m)".to_string())
        };
        let mut points = Vec::new();
        let mut chart = top_down(
            area,
            &self.road,
            &xr,
            &yr,
            &ydesc,
            Grid::OverRoad,
            &mut points,
        )?;
        // The shared start: the ego's footprint in the first trace.
        let start = start.corners();
        if finite_corners(&start) {
            footprint(&mut chart, &start, TRAFFIC, 0.25)?;
        }
        for run in runs_inside(human.iter().copied(), &xr, &yr) {
            points.extend(run.iter().copied());
            dashed(&mut chart, run, (10, 6), HUMAN.stroke_width(2))?;
        }
        // Paths that coincide (the intersection's straight lane) stay visible: each planner's
        // line and dot is drawn wider than those drawn after it.
        let n = self.runs.len();
        for (k, r) in self.runs.iter().enumerate() {
            let extra = 2 * (n - 1 - k).min(3) as u32;
            let pts = r.trace.rows.iter().map(|row| (row.ego.x, row.ego.y));
            for run in runs_inside(pts, &xr, &yr) {
                points.extend(run.iter().copied());
                line(&mut chart, run, r.color.stroke_width(3 + extra))?;
            }
            if let Some((_, p)) = r.completed
                && xr.contains(&p.0)
                && yr.contains(&p.1)
            {
                let radius = 5 + extra as i32;
                chart
                    .draw_series([
                        Circle::new(p, radius + 2, WHITE.filled()),
                        Circle::new(p, radius, r.color.filled()),
                    ])
                    .map_err(err)?;
            }
        }
        for r in &self.runs {
            legend_line(&mut chart, &r.legend, r.color.stroke_width(3))?;
        }
        let first = self.runs[0].name;
        legend_line(
            &mut chart,
            &format!("human 0 (interacting), in the `{first}` run"),
            HUMAN.stroke_width(2),
        )?;
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .map_err(err)?
            .label(format!(
                "where the ego {}",
                self.scenario.model.maneuver().done
            ))
            .legend(|(x, y)| Circle::new((x + 12, y), 5, BLACK.filled()));
        let fh = (0.06 * (self.runs.len() + 2) as f64).min(0.9);
        let pos = legend_position(&points, &xr, &yr, 0.36, fh);
        draw_legend(&mut chart, pos, 14, 8)
    }

    fn draw_speeds<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let n = self.runs.len();
        let cols = if n <= 3 { n } else { n.div_ceil(2) };
        let rows = n.div_ceil(cols);
        let panels = area.split_evenly((rows, cols));
        let yr = 0.0..(1.15 * self.v_max).max(1.0);
        for (k, (r, panel)) in self.runs.iter().zip(&panels).enumerate() {
            let bottom_row = k / cols == rows - 1 || k + cols >= n;
            let caption = match &r.trace.summary {
                Some(s) => format!(
                    "{}: {}",
                    r.name,
                    outcome_text(&s.metrics, self.scenario.model.maneuver())
                ),
                None => r.name.to_string(),
            };
            let ylabel = if k % cols == 0 { "speed (m/s)" } else { "" };
            let axes = TimeAxes::new(&caption, ylabel, bottom_row.then_some("time (s)"));
            let mut chart = time_chart(panel, self.t_range.clone(), yr.clone(), &axes)?;
            if let Some((t, _)) = r.completed {
                vline(&mut chart, t, (6, 5), BLACK.mix(0.6).stroke_width(1))?;
            }
            let trace_rows = &r.trace.rows;
            broken_line(
                &mut chart,
                trace_rows
                    .iter()
                    .map(|row| (row.t, row.humans.first().map_or(f64::NAN, |h| h.v))),
                HUMAN.stroke_width(2),
            )?;
            broken_line(
                &mut chart,
                trace_rows.iter().map(|row| (row.t, row.ego.v)),
                r.color.stroke_width(3),
            )?;
            legend_line(
                &mut chart,
                &format!("ego ({})", r.name),
                r.color.stroke_width(3),
            )?;
            legend_line(&mut chart, "human 0", HUMAN.stroke_width(2))?;
            draw_legend(&mut chart, SeriesLabelPosition::LowerRight, 13, 8)?;
        }
        Ok(())
    }
}

impl Drawing for Comparison<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        _format: Format,
    ) -> Result<(), String> {
        let body = titled(root, &self.title, 22)?;
        let (_, h) = body.dim_in_pixel();
        let (top, bottom) = body.split_vertically((0.5 * f64::from(h)).round() as u32);
        self.draw_scene(&top)?;
        self.draw_speeds(&bottom)
    }
}
