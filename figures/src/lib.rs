//! Episode figures: a top-down view of the road with every vehicle's path and footprints, and
//! the speed profiles, drawn with plotters to PNG or SVG ([`render_episode`]); and the
//! reproduction's figures, each written as both PNG and SVG from recorded data: the paper's
//! Fig. 1 ([`render_fig1`]: trajectories with footprints at t1..t5, the intent belief, CVaR and
//! control over time), Fig. 2 ([`render_snapshot`]: the scene at one step with the belief),
//! Fig. 3 ([`render_comparison`]: several planners from the same start) and histograms of a
//! per-episode metric per planner ([`render_histograms`]).
//!
//! The top panel has an equal aspect ratio (one metre is as many pixels along x as along y); its
//! height follows the shape of the scene within bounds, the speed panel takes the rest. Text is
//! set in DejaVu Sans, embedded in the binary (`assets/fonts/`, license alongside), so no system
//! fonts are needed.
//!
//! A figure is written whole or not at all: it is drawn into a temporary sibling of its path and
//! renamed into place once complete; on failure the temporary file is removed.

use beliefsteer::episode::Trace;
use beliefsteer::geometry::{OrientedRect, Vec2};
use beliefsteer::scenario::{
    Geometry, IntersectionGeometry, MergeGeometry, Scenario, ScenarioKind,
};
use beliefsteer::sim::Outcome;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod paper;
mod sweep;

pub use paper::{
    COMPARISON_SIZE, FIG1_SIZE, HISTOGRAM_SIZE, render_comparison, render_fig1, render_histograms,
    render_snapshot, snapshot_size,
};
pub use sweep::{Heatmap, Line, LinePlot, SWEEP_FIGURE_SIZE, render_heatmap, render_lines};

/// Why a figure could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("cannot draw {path}: {message}")]
    Draw { path: String, message: String },
}

/// Figure size in pixels.
pub const FIGURE_SIZE: (u32, u32) = (1400, 1000);

/// Footprints are drawn at this many evenly spaced instants (first and last row included).
const SNAPSHOTS: usize = 5;

const FONT: &str = "sans-serif";
static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

const EGO: RGBColor = RGBColor(31, 119, 180);
const HUMAN: RGBColor = RGBColor(214, 39, 40);
const TRAFFIC: RGBColor = RGBColor(96, 96, 96);
const GRASS: RGBColor = RGBColor(236, 242, 230);
const ROAD: RGBColor = RGBColor(204, 204, 204);
const MARKING: RGBColor = RGBColor(255, 255, 255);
const EDGE: RGBColor = RGBColor(120, 120, 120);
const CONFLICT: RGBColor = RGBColor(255, 190, 60);
const RAMP_END: RGBColor = RGBColor(150, 30, 30);

/// Registers the embedded font under plotters' default family name, once per process.
fn ensure_font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FONT, FontStyle::Normal, DEJAVU_SANS)
                .map_err(|_| "the embedded DejaVu Sans font is invalid".to_string())
        })
        .clone()
}

/// The image formats a figure can be written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Png,
    Svg,
}

impl Format {
    fn of(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "png" => Some(Self::Png),
            "svg" => Some(Self::Svg),
            _ => None,
        }
    }
}

/// Draws the episode figure (top-down view and speed profiles) to `path`, a `.png` or `.svg`
/// file; the format follows the extension. The file is replaced atomically: on error `path` is
/// left as it was and no temporary file remains.
pub fn render_episode(trace: &Trace, scenario: &Scenario, path: &Path) -> Result<(), PlotError> {
    let fail = |message: String| PlotError::Draw {
        path: path.display().to_string(),
        message,
    };
    let format = Format::of(path)
        .ok_or_else(|| fail("unsupported file type (expected a .png or .svg path)".into()))?;
    if trace.rows.is_empty() {
        return Err(fail("the trace has no rows".into()));
    }
    ensure_font().map_err(&fail)?;
    let figure = Figure::new(trace, scenario);
    let tmp = temp_for(path, format);
    let result = draw_file(&figure, FIGURE_SIZE, format, &tmp)
        .and_then(|()| {
            // Make the content durable before it becomes visible under its final name.
            std::fs::File::open(&tmp)
                .and_then(|f| f.sync_all())
                .map_err(|e| format!("syncing {}: {e}", tmp.display()))
        })
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| e.to_string()));
    if let Err(message) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(fail(message));
    }
    Ok(())
}

/// Something that draws itself onto any plotters backend; `format` says which file the backend
/// writes (for the little text the bitmap's rasteriser sets differently).
trait Drawing {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        format: Format,
    ) -> Result<(), String>;
}

/// The temporary sibling a figure of `format` at `path` is drawn into. The bitmap backend picks
/// its encoder from the file extension, so a PNG's temporary name keeps `.png` at its end.
fn temp_for(path: &Path, format: Format) -> PathBuf {
    match format {
        Format::Png => {
            let mut t = beliefsteer::output::temp_path(path).into_os_string();
            t.push(".png");
            PathBuf::from(t)
        }
        Format::Svg => beliefsteer::output::temp_path(path),
    }
}

/// Draws `drawing` at `size` pixels into `tmp` in `format`. The backend is dropped before
/// returning, so it cannot write the file again after a failure has been cleaned up.
fn draw_file(
    drawing: &impl Drawing,
    size: (u32, u32),
    format: Format,
    tmp: &Path,
) -> Result<(), String> {
    match format {
        Format::Png => {
            let root = BitMapBackend::new(tmp, size).into_drawing_area();
            drawing.draw(&root, format)?;
            root.present().map_err(err)
        }
        Format::Svg => {
            let root = SVGBackend::new(tmp, size).into_drawing_area();
            drawing.draw(&root, format)?;
            root.present().map_err(err)
        }
    }
}

fn err<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> String {
    e.to_string()
}

/// One vehicle's data for drawing.
struct Track {
    /// World positions, one per trace row.
    path: Vec<(f64, f64)>,
    /// Footprint (corners) at each snapshot instant.
    snapshots: Vec<[Vec2; 4]>,
    speeds: Vec<(f64, f64)>,
    color: RGBColor,
    label: Option<String>,
}

/// Everything the figure shows, extracted from the trace.
struct Figure<'a> {
    scenario: &'a Scenario,
    title: String,
    ego: Track,
    /// Human 0 (the interacting driver) first, then traffic.
    humans: Vec<Track>,
    /// Snapshot instants (s).
    snap_times: Vec<f64>,
    /// The text beside the ego's footprint at each snapshot instant.
    snap_labels: Vec<String>,
    /// Whether the interacting human's footprints are labelled too (with the text of
    /// `snap_labels` up to its first space).
    label_humans: bool,
    t_range: (f64, f64),
    /// Time the maneuver completed and its verb, when it did.
    completed: Option<(f64, &'static str)>,
}

/// The maneuver's verb for a scenario kind: ("merge", "merged") or ("cross", "crossed").
fn verbs(kind: ScenarioKind) -> (&'static str, &'static str) {
    match kind {
        ScenarioKind::Merge => ("merge", "merged"),
        ScenarioKind::Intersection => ("cross", "crossed"),
    }
}

/// The outcome in words: "success, time to merge 3.6 s", "collision", ...
fn outcome_text(metrics: &beliefsteer::sim::EpisodeMetrics, kind: ScenarioKind) -> String {
    match (metrics.outcome, metrics.time_to_complete) {
        (Outcome::Success, Some(t)) => format!("success, time to {} {t:.1} s", verbs(kind).0),
        (o, _) => o.name().replace('_', " "),
    }
}

/// "merge · ours · seed 0 trial 0 · human aggressive · success, ... · min gap 3.7 m", or
/// "merge · episode trace (no summary)" for a trace without a summary.
fn episode_title(trace: &Trace, scenario: &Scenario) -> String {
    match &trace.summary {
        Some(s) => {
            let m = &s.metrics;
            let outcome = outcome_text(m, scenario.kind());
            let gap = m
                .min_gap
                .map_or(String::new(), |g| format!(" · min gap {g:.1} m"));
            format!(
                "{} · {} · seed {} trial {} · human {} · {outcome}{gap}",
                s.scenario,
                s.planner,
                s.seed,
                s.trial,
                s.human_type.name(),
            )
        }
        None => format!("{} · episode trace (no summary)", scenario.kind()),
    }
}

fn finite(p: &(f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite()
}

fn corners(r: OrientedRect) -> [Vec2; 4] {
    r.corners()
}

impl<'a> Figure<'a> {
    fn new(trace: &Trace, scenario: &'a Scenario) -> Self {
        let rows = &trace.rows;
        let n = rows.len();
        let mut snap_rows: Vec<usize> = (0..SNAPSHOTS)
            .map(|k| ((k * (n - 1)) as f64 / (SNAPSHOTS - 1) as f64).round() as usize)
            .collect();
        snap_rows.dedup();
        let snap_times: Vec<f64> = snap_rows.iter().map(|&i| rows[i].t).collect();
        let snap_labels = snap_times.iter().map(|t| format!("t={t:.1} s")).collect();

        let ego = Track {
            path: rows.iter().map(|r| (r.ego.x, r.ego.y)).collect(),
            snapshots: snap_rows
                .iter()
                .map(|&i| corners(scenario.ego_rect(&rows[i].ego)))
                .collect(),
            speeds: rows.iter().map(|r| (r.t, r.ego.v)).collect(),
            color: EGO,
            label: Some("ego".into()),
        };
        let human_type = trace.summary.as_ref().map(|s| s.human_type.name());
        let humans = trace
            .lanes
            .iter()
            .enumerate()
            .map(|(i, lane)| {
                let state = |r: &beliefsteer::episode::trace::TraceRow| r.humans.get(i).copied();
                let (color, label) = if i == 0 {
                    let what = match human_type {
                        Some(t) => format!("human 0 (interacting, {t})"),
                        None => "human 0 (interacting)".to_string(),
                    };
                    (HUMAN, Some(what))
                } else if i == 1 {
                    let label = if trace.lanes.len() > 2 {
                        format!("traffic (humans 1-{})", trace.lanes.len() - 1)
                    } else {
                        "traffic (human 1)".to_string()
                    };
                    (TRAFFIC, Some(label))
                } else {
                    (TRAFFIC, None)
                };
                Track {
                    path: rows
                        .iter()
                        .filter_map(|r| state(r).map(|h| lane.point(h.s)))
                        .map(|p| (p.x, p.y))
                        .collect(),
                    snapshots: snap_rows
                        .iter()
                        .filter_map(|&k| state(&rows[k]))
                        .map(|h| corners(scenario.human_rect(lane, h.s)))
                        .collect(),
                    speeds: rows
                        .iter()
                        .filter_map(|r| state(r).map(|h| (r.t, h.v)))
                        .collect(),
                    color,
                    label,
                }
            })
            .collect();

        let verb = verbs(scenario.kind());
        let title = episode_title(trace, scenario);
        let completed = trace
            .summary
            .as_ref()
            .and_then(|s| s.metrics.time_to_complete)
            .map(|t| (t, verb.1));
        Self {
            scenario,
            title,
            ego,
            humans,
            snap_times,
            snap_labels,
            label_humans: false,
            t_range: (rows[0].t, rows[n - 1].t),
            completed,
        }
    }

    fn tracks(&self) -> impl Iterator<Item = &Track> {
        // Traffic first so that the ego and the interacting human are drawn on top.
        self.humans.iter().rev().chain(std::iter::once(&self.ego))
    }

    /// The scene's bounding box in metres: every path and footprint, plus the road's width.
    fn scene_bounds(&self) -> (Range<f64>, Range<f64>) {
        let mut xs = (f64::INFINITY, f64::NEG_INFINITY);
        let mut ys = xs;
        let mut add = |x: f64, y: f64| {
            if x.is_finite() && y.is_finite() {
                xs = (xs.0.min(x), xs.1.max(x));
                ys = (ys.0.min(y), ys.1.max(y));
            }
        };
        for t in self.tracks() {
            for &(x, y) in &t.path {
                add(x, y);
            }
            for c in t.snapshots.iter().flatten() {
                add(c.x, c.y);
            }
        }
        let half = 0.5 * self.scenario.footprint.length;
        match &self.scenario.geometry {
            Geometry::Merge(g) => {
                let w = g.lane_width;
                // The ramp's end and its label.
                add(g.ramp_end + 2.0 * half + 12.0, 0.5 * w + 1.0);
                // Room for the time labels below the ramp.
                add(g.ramp_end, -1.5 * w - 3.0);
            }
            Geometry::Intersection(g) => {
                let w = g.lane_width;
                // The junction and a little of each approach.
                add(-w - 5.0, -w - 5.0);
                add(w + 5.0, w + 5.0);
            }
        }
        let pad = 2.0;
        (xs.0 - pad..xs.1 + pad, ys.0 - pad..ys.1 + pad)
    }

    fn draw_figure<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let body = root
            .titled(&self.title, (FONT, 24).into_font().color(&BLACK))
            .map_err(err)?;
        let (_, body_h) = body.dim_in_pixel();
        let (xr, yr) = self.scene_bounds();
        // The top panel gets the height its scene needs at the scale set by its width, within
        // bounds; the speed panel takes the rest.
        let (body_w, _) = body.dim_in_pixel();
        let plot_w = f64::from(body_w) - f64::from(TOP_MARGIN * 2 + Y_LABELS);
        let need = plot_w * (yr.end - yr.start) / (xr.end - xr.start)
            + f64::from(TOP_MARGIN * 2 + X_LABELS);
        let top_h = need
            .clamp(0.40 * f64::from(body_h), 0.62 * f64::from(body_h))
            .round() as u32;
        let (top, bottom) = body.split_vertically(top_h);
        self.draw_scene(&top, xr, yr)?;
        self.draw_speeds(&bottom)
    }

    fn draw_scene<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        xr: Range<f64>,
        yr: Range<f64>,
    ) -> Result<(), String> {
        let (w, h) = area.dim_in_pixel();
        let pw = f64::from(w.saturating_sub(TOP_MARGIN * 2 + Y_LABELS)).max(1.0);
        let ph = f64::from(h.saturating_sub(TOP_MARGIN * 2 + X_LABELS)).max(1.0);
        let (xr, yr) = equal_aspect(xr, yr, pw, ph);
        let mut chart = ChartBuilder::on(area)
            .margin(TOP_MARGIN)
            .x_label_area_size(X_LABELS)
            .y_label_area_size(Y_LABELS)
            .build_cartesian_2d(xr.clone(), yr.clone())
            .map_err(err)?;
        chart.plotting_area().fill(&GRASS).map_err(err)?;
        chart
            .configure_mesh()
            .bold_line_style(BLACK.mix(0.06))
            .light_line_style(TRANSPARENT)
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .x_desc("x (m)")
            .y_desc("y (m)")
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .draw()
            .map_err(err)?;

        let mut legend_points = Vec::new();
        match &self.scenario.geometry {
            Geometry::Merge(g) => draw_merge_road(&mut chart, g, &xr, &mut legend_points)?,
            Geometry::Intersection(g) => {
                draw_intersection_road(&mut chart, g, &xr, &yr, &mut legend_points)?
            }
        }

        for track in self.tracks() {
            let pts: Vec<(f64, f64)> = track.path.iter().copied().filter(finite).collect();
            legend_points.extend(pts.iter().copied());
            let width = if track.color == TRAFFIC { 2 } else { 3 };
            chart
                .draw_series(LineSeries::new(pts, track.color.stroke_width(width)))
                .map_err(err)?;
            let last = track.snapshots.len().saturating_sub(1).max(1) as f64;
            for (k, c) in track.snapshots.iter().enumerate() {
                // Later instants more opaque, so the direction of time reads at a glance.
                let alpha = 0.25 + 0.5 * k as f64 / last;
                let poly: Vec<(f64, f64)> = c.iter().map(|p| (p.x, p.y)).collect();
                legend_points.extend(poly.iter().copied());
                chart
                    .draw_series(std::iter::once(Polygon::new(
                        poly.clone(),
                        track.color.mix(alpha).filled(),
                    )))
                    .map_err(err)?;
                let mut outline = poly.clone();
                outline.push(poly[0]);
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        outline,
                        track.color.stroke_width(1),
                    )))
                    .map_err(err)?;
                // The front edge, thicker: corners are front-left, rear-left, rear-right,
                // front-right.
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![poly[3], poly[0]],
                        BLACK.stroke_width(2),
                    )))
                    .map_err(err)?;
            }
        }
        self.draw_time_labels(&mut chart, area)?;

        self.legend_entries(&mut chart, true)?;
        let pos = legend_position(&legend_points, &xr, &yr, 0.34, 0.30);
        chart
            .configure_series_labels()
            .position(pos)
            .margin(10)
            .label_font((FONT, 15))
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK.mix(0.5))
            .draw()
            .map_err(err)?;
        Ok(())
    }

    /// The snapshot labels ("t=… s") next to each of the ego's footprints (and, with
    /// `label_humans`, the short labels next to the interacting human's), each moved along until
    /// it overlaps no earlier label.
    fn draw_time_labels<DB: DrawingBackend>(
        &self,
        chart: &mut Chart2d<'_, DB>,
        area: &DrawingArea<DB, Shift>,
    ) -> Result<(), String> {
        let mut placed: Vec<(i32, i32, i32, i32)> = Vec::new();
        let w = match &self.scenario.geometry {
            Geometry::Merge(g) => g.lane_width,
            Geometry::Intersection(g) => g.lane_width,
        };
        let merge = matches!(self.scenario.geometry, Geometry::Merge(_));
        // Below the ramp for the merge, to the right of the northbound lane at the
        // intersection; further out when that spot is taken.
        let ego_labels = self
            .ego
            .snapshots
            .iter()
            .zip(self.snap_labels.iter().cloned());
        let mut jobs: Vec<(&[Vec2; 4], String, bool)> =
            ego_labels.map(|(c, text)| (c, text, false)).collect();
        if self.label_humans
            && let Some(h) = self.humans.first()
        {
            for (c, text) in h.snapshots.iter().zip(&self.snap_labels) {
                let short = text.split(' ').next().unwrap_or_default().to_string();
                jobs.push((c, short, true));
            }
        }
        if let Geometry::Merge(g) = &self.scenario.geometry {
            // The "merge point" label (drawn with the road) is taken.
            let style = (FONT, 13).into_font().color(&BLACK);
            let (tw, th) = area
                .estimate_text_size("merge point", &style)
                .map_err(err)?;
            let (x, y) = chart.backend_coord(&(g.merge_point, 0.5 * w + 0.4));
            let half = tw as i32 / 2 + 2;
            placed.push((x - half, y - th as i32, x + half, y));
        }
        // Pixels per metre, from a span wide enough to be exact to a pixel.
        let (px0, py0) = chart.backend_coord(&(0.0, 0.0));
        let (px1, py1) = chart.backend_coord(&(100.0, 100.0));
        let sx = f64::from(px1 - px0) / 100.0;
        let sy = f64::from(py1 - py0) / 100.0;
        if sx == 0.0 || sy == 0.0 {
            return Ok(());
        }
        for (c, text, human) in jobs {
            let color = if human { HUMAN } else { EGO };
            let style = (FONT, 14).into_font().color(&color);
            let (tw, th) = area.estimate_text_size(&text, &style).map_err(err)?;
            let (tw, th) = (tw as i32, th as i32);
            let centre = Vec2::new(
                0.25 * (c[0].x + c[1].x + c[2].x + c[3].x),
                0.25 * (c[0].y + c[1].y + c[2].y + c[3].y),
            );
            if !(centre.x.is_finite() && centre.y.is_finite()) {
                continue;
            }
            let (anchor, step, pos) = match (merge, human) {
                (true, false) => (
                    (centre.x, -1.5 * w - 0.6),
                    (0, th + 2),
                    Pos::new(HPos::Center, VPos::Top),
                ),
                (true, true) => (
                    (centre.x, 0.5 * w + 0.6),
                    (0, -(th + 2)),
                    Pos::new(HPos::Center, VPos::Bottom),
                ),
                (false, false) => (
                    (w + 0.6, centre.y),
                    (tw + 8, 0),
                    Pos::new(HPos::Left, VPos::Center),
                ),
                (false, true) => (
                    (centre.x, -w - 0.6),
                    (0, th + 2),
                    Pos::new(HPos::Center, VPos::Top),
                ),
            };
            let base = chart.backend_coord(&anchor);
            let boxed = |(x, y): (i32, i32)| match (pos.h_pos, pos.v_pos) {
                (HPos::Left, _) => (x, y - th / 2, x + tw, y + th / 2),
                (_, VPos::Bottom) => (x - tw / 2, y - th, x + tw / 2, y),
                _ => (x - tw / 2, y, x + tw / 2, y + th),
            };
            let mut at = base;
            for _ in 0..8 {
                let b = boxed(at);
                if !placed.iter().any(|p| overlaps(*p, b)) {
                    break;
                }
                at = (at.0 + step.0, at.1 + step.1);
            }
            placed.push(boxed(at));
            // Back from pixels to chart coordinates for a chart-space element.
            let coord = (
                anchor.0 + f64::from(at.0 - base.0) / sx,
                anchor.1 + f64::from(at.1 - base.1) / sy,
            );
            chart
                .draw_series(std::iter::once(Text::new(text, coord, style.pos(pos))))
                .map_err(err)?;
        }
        Ok(())
    }

    /// Registers the legend, in reading order (ego, interacting human, traffic, and in the top
    /// view of the intersection the conflict zone), as series that draw nothing.
    fn legend_entries<DB: DrawingBackend>(
        &self,
        chart: &mut Chart2d<'_, DB>,
        scene: bool,
    ) -> Result<(), String> {
        for track in std::iter::once(&self.ego).chain(&self.humans) {
            let Some(label) = &track.label else { continue };
            let c = track.color;
            let width = if c == TRAFFIC { 2 } else { 3 };
            chart
                .draw_series(LineSeries::new(
                    Vec::<(f64, f64)>::new(),
                    c.stroke_width(width),
                ))
                .map_err(err)?
                .label(label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(width))
                });
        }
        if scene && matches!(self.scenario.geometry, Geometry::Intersection(_)) {
            chart
                .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())
                .map_err(err)?
                .label("conflict zone")
                .legend(|(x, y)| {
                    Rectangle::new([(x, y - 6), (x + 24, y + 6)], CONFLICT.mix(0.55).filled())
                });
        }
        Ok(())
    }

    fn draw_speeds<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let (t0, mut t1) = self.t_range;
        if t1 <= t0 {
            t1 = t0 + 1.0;
        }
        let v_max = self
            .tracks()
            .flat_map(|t| t.speeds.iter())
            .filter(|p| finite(p))
            .map(|p| p.1)
            .fold(0.0_f64, f64::max);
        let yr = 0.0..(1.12 * v_max).max(1.0);
        let xr = t0..t1;
        let mut chart = ChartBuilder::on(area)
            .margin(TOP_MARGIN)
            .margin_top(5)
            .x_label_area_size(X_LABELS)
            .y_label_area_size(Y_LABELS)
            .build_cartesian_2d(xr.clone(), yr.clone())
            .map_err(err)?;
        chart
            .configure_mesh()
            .bold_line_style(BLACK.mix(0.12))
            .light_line_style(BLACK.mix(0.04))
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .x_desc("time (s)")
            .y_desc("speed (m/s)")
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .draw()
            .map_err(err)?;

        let mut legend_points = Vec::new();
        if let Some((t, verb)) = self.completed {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(t, yr.start), (t, yr.end)],
                    8,
                    6,
                    BLACK.mix(0.6).stroke_width(1),
                ))
                .map_err(err)?;
            let style = (FONT, 14).into_font().color(&BLACK.mix(0.8));
            // Right of the line, or left of it when the line is near the right edge.
            let (text, h) = if t < xr.start + 0.8 * (xr.end - xr.start) {
                (format!(" {verb} at {t:.1} s"), HPos::Left)
            } else {
                (format!("{verb} at {t:.1} s "), HPos::Right)
            };
            chart
                .draw_series(std::iter::once(Text::new(
                    text,
                    (t, yr.end),
                    style.pos(Pos::new(h, VPos::Top)),
                )))
                .map_err(err)?;
            legend_points.push((t, yr.end));
        }
        for track in self.tracks() {
            let pts: Vec<(f64, f64)> = track.speeds.iter().copied().filter(finite).collect();
            legend_points.extend(pts.iter().copied());
            let width = if track.color == TRAFFIC { 2 } else { 3 };
            chart
                .draw_series(LineSeries::new(pts, track.color.stroke_width(width)))
                .map_err(err)?;
            // The snapshot instants of the top panel.
            let marks: Vec<(f64, f64)> = self
                .snap_times
                .iter()
                .filter_map(|&t| track.speeds.iter().find(|p| p.0 >= t - 1e-9).copied())
                .filter(finite)
                .collect();
            chart
                .draw_series(
                    marks
                        .into_iter()
                        .map(|p| Circle::new(p, 4, track.color.filled())),
                )
                .map_err(err)?;
        }
        self.legend_entries(&mut chart, false)?;
        let pos = legend_position(&legend_points, &xr, &yr, 0.30, 0.38);
        chart
            .configure_series_labels()
            .position(pos)
            .margin(10)
            .label_font((FONT, 15))
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK.mix(0.5))
            .draw()
            .map_err(err)?;
        Ok(())
    }
}

impl Drawing for Figure<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        _format: Format,
    ) -> Result<(), String> {
        self.draw_figure(root)
    }
}

type Chart2d<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

const TOP_MARGIN: u32 = 15;
const X_LABELS: u32 = 45;
const Y_LABELS: u32 = 65;

/// Widens the shorter of the two ranges (about its centre) so that one metre spans as many
/// pixels along x as along y in a `pw` x `ph` plotting area.
fn equal_aspect(xr: Range<f64>, yr: Range<f64>, pw: f64, ph: f64) -> (Range<f64>, Range<f64>) {
    let (dx, dy) = ((xr.end - xr.start).max(1e-6), (yr.end - yr.start).max(1e-6));
    let scale = (dx / pw).max(dy / ph); // metres per pixel
    let (cx, cy) = (0.5 * (xr.start + xr.end), 0.5 * (yr.start + yr.end));
    let (hx, hy) = (0.5 * scale * pw, 0.5 * scale * ph);
    (cx - hx..cx + hx, cy - hy..cy + hy)
}

/// Axis tick text: at most two decimals, trailing zeros dropped ("15", "2.5").
fn tick(v: &f64) -> String {
    let t = format!("{v:.2}");
    let t = t.trim_end_matches('0').trim_end_matches('.');
    if t == "-0" { "0".into() } else { t.into() }
}

fn overlaps(a: (i32, i32, i32, i32), b: (i32, i32, i32, i32)) -> bool {
    a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3
}

/// The corner whose `fw` x `fh` fraction of the plot holds the fewest of `points`.
fn legend_position(
    points: &[(f64, f64)],
    xr: &Range<f64>,
    yr: &Range<f64>,
    fw: f64,
    fh: f64,
) -> SeriesLabelPosition {
    let (dx, dy) = (xr.end - xr.start, yr.end - yr.start);
    let corners = [
        (SeriesLabelPosition::UpperRight, true, true),
        (SeriesLabelPosition::UpperLeft, false, true),
        (SeriesLabelPosition::LowerRight, true, false),
        (SeriesLabelPosition::LowerLeft, false, false),
    ];
    let count = |right: bool, upper: bool| {
        points
            .iter()
            .filter(|(x, y)| {
                let u = (x - xr.start) / dx;
                let v = (y - yr.start) / dy;
                let in_x = if right { u >= 1.0 - fw } else { u <= fw };
                let in_y = if upper { v >= 1.0 - fh } else { v <= fh };
                in_x && in_y
            })
            .count()
    };
    corners
        .into_iter()
        .min_by_key(|&(_, r, u)| count(r, u))
        .map(|(p, _, _)| p)
        .unwrap_or(SeriesLabelPosition::UpperRight)
}

/// Samples the rectangle `[x0, x1] x [y0, y1]` for the legend placement.
fn sample_rect(out: &mut Vec<(f64, f64)>, (x0, x1): (f64, f64), (y0, y1): (f64, f64)) {
    const N: usize = 40;
    for i in 0..=N {
        for j in 0..=4 {
            out.push((
                x0 + (x1 - x0) * i as f64 / N as f64,
                y0 + (y1 - y0) * j as f64 / 4.0,
            ));
        }
    }
}

fn road<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    points: &mut Vec<(f64, f64)>,
) -> Result<(), String> {
    sample_rect(points, (x0, x1), (y0, y1));
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(x0, y0), (x1, y1)],
            ROAD.filled(),
        )))
        .map_err(err)?;
    Ok(())
}

fn line<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    pts: Vec<(f64, f64)>,
    style: ShapeStyle,
) -> Result<(), String> {
    chart
        .draw_series(LineSeries::new(pts, style))
        .map_err(err)?;
    Ok(())
}

fn dashed<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    pts: Vec<(f64, f64)>,
    style: ShapeStyle,
) -> Result<(), String> {
    chart
        .draw_series(DashedLineSeries::new(pts, 12, 10, style))
        .map_err(err)?;
    Ok(())
}

/// Main lane (centre y = 0) and on-ramp (centre y = -w) ending at `ramp_end`.
fn draw_merge_road<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    g: &MergeGeometry,
    xr: &Range<f64>,
    points: &mut Vec<(f64, f64)>,
) -> Result<(), String> {
    let w = g.lane_width;
    let (x0, x1) = (xr.start, xr.end);
    let end = g.ramp_end.clamp(x0, x1);
    road(chart, (x0, x1), (-0.5 * w, 0.5 * w), points)?;
    road(chart, (x0, end), (-1.5 * w, -0.5 * w), points)?;
    let edge = EDGE.stroke_width(2);
    line(chart, vec![(x0, 0.5 * w), (x1, 0.5 * w)], edge)?;
    line(chart, vec![(x0, -1.5 * w), (end, -1.5 * w)], edge)?;
    line(chart, vec![(end, -0.5 * w), (x1, -0.5 * w)], edge)?;
    dashed(
        chart,
        vec![(x0, -0.5 * w), (end, -0.5 * w)],
        MARKING.stroke_width(2),
    )?;
    if g.ramp_end <= x1 {
        line(
            chart,
            vec![(end, -1.5 * w), (end, -0.5 * w)],
            RAMP_END.stroke_width(4),
        )?;
        let style = (FONT, 14).into_font().color(&RAMP_END);
        chart
            .draw_series(std::iter::once(Text::new(
                "ramp end",
                (end + 0.8, -w),
                style.pos(Pos::new(HPos::Left, VPos::Center)),
            )))
            .map_err(err)?;
    }
    if (x0..x1).contains(&g.merge_point) {
        let style = (FONT, 13).into_font().color(&BLACK.mix(0.6));
        dashed(
            chart,
            vec![(g.merge_point, -1.5 * w), (g.merge_point, 0.5 * w)],
            BLACK.mix(0.35).stroke_width(1),
        )?;
        chart
            .draw_series(std::iter::once(Text::new(
                "merge point",
                (g.merge_point, 0.5 * w + 0.4),
                style.pos(Pos::new(HPos::Center, VPos::Bottom)),
            )))
            .map_err(err)?;
    }
    Ok(())
}

/// Two perpendicular two-lane roads crossing at the origin, the conflict square shaded.
fn draw_intersection_road<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    g: &IntersectionGeometry,
    xr: &Range<f64>,
    yr: &Range<f64>,
    points: &mut Vec<(f64, f64)>,
) -> Result<(), String> {
    let w = g.lane_width;
    let (x0, x1, y0, y1) = (xr.start, xr.end, yr.start, yr.end);
    road(chart, (x0, x1), (-w, w), points)?;
    road(chart, (-w, w), (y0, y1), points)?;
    let edge = EDGE.stroke_width(2);
    for &s in &[-w, w] {
        // Edges of the east-west road, broken by the north-south one, and vice versa.
        line(chart, vec![(x0, s), (-w, s)], edge)?;
        line(chart, vec![(w, s), (x1, s)], edge)?;
        line(chart, vec![(s, y0), (s, -w)], edge)?;
        line(chart, vec![(s, w), (s, y1)], edge)?;
    }
    let mark = MARKING.stroke_width(2);
    dashed(chart, vec![(x0, 0.0), (-w, 0.0)], mark)?;
    dashed(chart, vec![(w, 0.0), (x1, 0.0)], mark)?;
    dashed(chart, vec![(0.0, y0), (0.0, -w)], mark)?;
    dashed(chart, vec![(0.0, w), (0.0, y1)], mark)?;
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(0.0, -w), (w, 0.0)],
            CONFLICT.mix(0.55).filled(),
        )))
        .map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use beliefsteer::episode::{TraceRecorder, run_episode};
    use beliefsteer::planner::PlannerKind;
    use beliefsteer::scenario::ScenarioKind;

    fn episode(kind: ScenarioKind) -> (Trace, Scenario) {
        let scenario = Scenario::builtin(kind);
        let mut planner = PlannerKind::Idm.build();
        let mut recorder = TraceRecorder::default();
        run_episode(&scenario, planner.as_mut(), 0, 0, &mut [&mut recorder]);
        (recorder.trace, scenario)
    }

    /// Width and height from a PNG's IHDR chunk, after checking the signature.
    fn png_size(bytes: &[u8]) -> (u32, u32) {
        assert!(
            bytes.len() > 33,
            "too short for a PNG: {} bytes",
            bytes.len()
        );
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
        assert_eq!(&bytes[12..16], b"IHDR", "first chunk is IHDR");
        let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
        (be(&bytes[16..20]), be(&bytes[20..24]))
    }

    fn dir_names(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn renders_png_and_svg_for_both_scenarios() {
        let dir = tempfile::tempdir().unwrap();
        for kind in ScenarioKind::ALL {
            let (trace, scenario) = episode(kind);
            assert!(trace.rows.len() >= 2);
            let summary = trace
                .summary
                .as_ref()
                .expect("the recorder keeps the summary");

            let png = dir.path().join(format!("{kind}.png"));
            render_episode(&trace, &scenario, &png).unwrap();
            let bytes = std::fs::read(&png).unwrap();
            assert_eq!(png_size(&bytes), FIGURE_SIZE);
            // A blank 1400x1000 RGB image compresses to a few KB; the figure is far larger.
            assert!(
                bytes.len() > 40_000,
                "{kind}: PNG only {} bytes",
                bytes.len()
            );

            let svg_path = dir.path().join(format!("{kind}.svg"));
            render_episode(&trace, &scenario, &svg_path).unwrap();
            let svg = std::fs::read_to_string(&svg_path).unwrap();
            assert!(svg.starts_with("<svg"), "{}", &svg[..svg.len().min(80)]);
            assert!(svg.contains(r#"width="1400""#) && svg.contains(r#"height="1000""#));
            // Footprints: SNAPSHOTS per vehicle, ego and every human.
            let polygons = svg.matches("<polygon").count();
            assert!(
                polygons == SNAPSHOTS * (1 + trace.lanes.len()),
                "{kind}: {polygons} polygons"
            );
            assert!(svg.matches("<polyline").count() >= 2 * (1 + trace.lanes.len()));
            let title = format!("{} · idm · seed 0 trial 0", kind.name());
            assert!(svg.contains(&title), "{kind}: title {title:?} missing");
            assert_eq!(summary.planner, "idm");
            for text in [
                "x (m)",
                "time (s)",
                "speed (m/s)",
                "ego",
                "human 0 (interacting",
                "t=0.0 s",
            ] {
                assert!(svg.contains(text), "{kind}: {text:?} missing");
            }
            let last = format!("t={:.1} s", trace.rows.last().unwrap().t);
            assert!(
                svg.contains(&last),
                "{kind}: last snapshot label {last:?} missing"
            );
            match kind {
                ScenarioKind::Merge => {
                    assert!(svg.contains("ramp end") && svg.contains("traffic"));
                }
                ScenarioKind::Intersection => assert!(svg.contains("conflict zone")),
            }
        }
        let mut want: Vec<String> = ScenarioKind::ALL
            .iter()
            .flat_map(|k| [format!("{k}.png"), format!("{k}.svg")])
            .collect();
        want.sort();
        assert_eq!(dir_names(dir.path()), want, "no temporary files left");
    }

    #[test]
    fn tick_labels_drop_needless_decimals() {
        assert_eq!(tick(&15.0), "15");
        assert_eq!(tick(&-20.0), "-20");
        assert_eq!(tick(&2.5), "2.5");
        assert_eq!(tick(&0.25), "0.25");
        assert_eq!(tick(&-0.0001), "0");
        assert_eq!(tick(&100.0), "100");
    }

    #[test]
    fn top_panel_has_equal_aspect() {
        let (xr, yr) = equal_aspect(-10.0..90.0, -5.0..5.0, 1000.0, 400.0);
        let sx = 1000.0 / (xr.end - xr.start);
        let sy = 400.0 / (yr.end - yr.start);
        assert!((sx - sy).abs() < 1e-9 * sx, "{sx} px/m vs {sy} px/m");
        assert!(xr.start <= -10.0 && xr.end >= 90.0 && yr.start <= -5.0 && yr.end >= 5.0);
        assert!(
            (xr.end - xr.start - 100.0).abs() < 1e-9,
            "the binding range is unchanged"
        );
        let (xr, yr) = equal_aspect(-10.0..10.0, -40.0..40.0, 1000.0, 400.0);
        assert!((yr.end - yr.start - 80.0).abs() < 1e-9);
        assert!((xr.end - xr.start - 200.0).abs() < 1e-9);
    }

    #[test]
    fn failures_leave_nothing_behind() {
        let dir = tempfile::tempdir().unwrap();
        let (trace, scenario) = episode(ScenarioKind::Merge);

        // A directory that does not exist.
        for name in ["fig.png", "fig.svg"] {
            let p = dir.path().join("missing").join(name);
            let e = render_episode(&trace, &scenario, &p).unwrap_err();
            let PlotError::Draw { path, message } = &e;
            assert_eq!(path, &p.display().to_string());
            assert!(!message.is_empty());
            assert!(e.to_string().starts_with("cannot draw "), "{e}");
            assert!(!p.exists());
        }
        assert!(dir_names(dir.path()).is_empty());

        // The figure is drawn but cannot be renamed over a directory: the temporary file goes.
        let blocked = dir.path().join("blocked.png");
        std::fs::create_dir(&blocked).unwrap();
        assert!(render_episode(&trace, &scenario, &blocked).is_err());
        assert_eq!(dir_names(dir.path()), vec!["blocked.png".to_string()]);
        assert!(blocked.is_dir());

        // An unsupported extension and an empty trace are refused before anything is written.
        assert!(render_episode(&trace, &scenario, &dir.path().join("fig.jpg")).is_err());
        let empty = Trace::default();
        assert!(render_episode(&empty, &scenario, &dir.path().join("fig.png")).is_err());
        assert_eq!(dir_names(dir.path()), vec!["blocked.png".to_string()]);
    }

    #[test]
    fn failed_render_keeps_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let (trace, scenario) = episode(ScenarioKind::Intersection);
        let p = dir.path().join("fig.svg");
        render_episode(&trace, &scenario, &p).unwrap();
        let before = std::fs::read(&p).unwrap();
        assert!(render_episode(&Trace::default(), &scenario, &p).is_err());
        assert_eq!(std::fs::read(&p).unwrap(), before);
        assert_eq!(dir_names(dir.path()), vec!["fig.svg".to_string()]);
    }

    #[test]
    fn single_row_trace_without_summary_still_renders() {
        let dir = tempfile::tempdir().unwrap();
        let (mut trace, scenario) = episode(ScenarioKind::Merge);
        trace.rows.truncate(1);
        trace.summary = None;
        let p = dir.path().join("one.svg");
        render_episode(&trace, &scenario, &p).unwrap();
        let svg = std::fs::read_to_string(&p).unwrap();
        assert!(svg.contains("merge · episode trace (no summary)"));
        assert!(svg.contains("t=0.0 s"));
        // One snapshot instant: one footprint per vehicle.
        assert_eq!(svg.matches("<polygon").count(), 1 + trace.lanes.len());
        let png = dir.path().join("one.png");
        render_episode(&trace, &scenario, &png).unwrap();
        assert_eq!(png_size(&std::fs::read(&png).unwrap()), FIGURE_SIZE);
    }

    /// Writes the sample figures for a visual check: `cargo test --lib plot -- --ignored`.
    #[test]
    #[ignore]
    fn write_sample_figures() {
        for kind in ScenarioKind::ALL {
            let (trace, scenario) = episode(kind);
            let p = std::env::temp_dir().join(format!("plot_{kind}.png"));
            render_episode(&trace, &scenario, &p).unwrap();
            eprintln!("wrote {}", p.display());
        }
    }
}
