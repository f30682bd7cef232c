//! The panel toolkit every figure is drawn with: the colours and the embedded font, the
//! whole-or-nothing writing of a figure (one file, or a `{stem}.png` and `{stem}.svg` pair),
//! the layout of a titled figure and of its panels, tick text and the words for an episode, the
//! data read from a trace (runs of finite points, the belief over intents, time spans), the
//! top-down view of any scenario's road (its paved surfaces clipped to the view, shaded areas,
//! edges, markings, barriers, reference lines and labels, vehicle footprints), panels over time,
//! and legends placed where the data leaves room.
//!
//! Nothing here knows which scenario it draws: the road is the data the scenario's model gives
//! ([`Road`]), and the words for the maneuver are the model's ([`Maneuver`]).

use crate::PlotError;
use beliefsteer::episode::Trace;
use beliefsteer::episode::trace::TraceRow;
use beliefsteer::geometry::Vec2;
use beliefsteer::scenario::road::{Anchor, LineStyle, Road, RoadLabel};
use beliefsteer::scenario::{Maneuver, Scenario};
use beliefsteer::sim::{EpisodeMetrics, Outcome};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

// ---------------------------------------------------------------------------------------------
// Colours and type

pub(crate) const FONT: &str = "sans-serif";
static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

pub(crate) const EGO: RGBColor = RGBColor(31, 119, 180);
pub(crate) const HUMAN: RGBColor = RGBColor(214, 39, 40);
pub(crate) const TRAFFIC: RGBColor = RGBColor(96, 96, 96);
const GRASS: RGBColor = RGBColor(236, 242, 230);
const ROAD: RGBColor = RGBColor(204, 204, 204);
const MARKING: RGBColor = RGBColor(255, 255, 255);
const EDGE: RGBColor = RGBColor(120, 120, 120);
/// Shaded road areas (the intersection's conflict zone), at [`AREA_ALPHA`].
const AREA: RGBColor = RGBColor(255, 190, 60);
const AREA_ALPHA: f64 = 0.55;
/// Barriers (the end of a lane, the merge's ramp end) and their labels.
const BARRIER: RGBColor = RGBColor(150, 30, 30);

/// Distinct colours for intents and planners the figures have no colour of their own for.
const PALETTE: [RGBColor; 8] = [
    RGBColor(148, 103, 189),
    RGBColor(23, 190, 207),
    RGBColor(188, 189, 34),
    RGBColor(127, 127, 127),
    RGBColor(44, 160, 44),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(31, 119, 180),
];

/// The colour of an intent: aggressive red, neutral amber, cooperative green, others from a
/// palette.
pub(crate) fn intent_color(name: &str, k: usize) -> RGBColor {
    match name {
        "aggressive" => RGBColor(214, 39, 40),
        "neutral" => RGBColor(240, 170, 40),
        "cooperative" => RGBColor(44, 160, 44),
        _ => PALETTE[k % PALETTE.len()],
    }
}

/// The paper's colours where it has them (Fig. 3: AP-IH brown, CC-MPC pink, AP-MP blue, ours
/// yellow), green for `idm`, then distinct palette colours.
pub(crate) fn planner_colors<'a>(names: impl IntoIterator<Item = &'a str>) -> Vec<RGBColor> {
    let known = |n: &str| -> Option<RGBColor> {
        let key: String = n
            .to_ascii_lowercase()
            .chars()
            .filter(|c| c.is_ascii_alphanumeric())
            .collect();
        match key.as_str() {
            "ours" => Some(RGBColor(225, 165, 0)),
            "apih" => Some(RGBColor(140, 86, 75)),
            "ccmpc" => Some(RGBColor(227, 119, 194)),
            "apmp" => Some(RGBColor(31, 119, 180)),
            "idm" => Some(RGBColor(44, 160, 44)),
            _ => None,
        }
    };
    let known: Vec<Option<RGBColor>> = names.into_iter().map(known).collect();
    let mut used: Vec<RGBColor> = known.iter().flatten().copied().collect();
    let mut spare = 0;
    known
        .into_iter()
        .map(|c| match c {
            Some(c) => c,
            None => {
                // The first palette colour not taken yet; cycling once all are.
                let pick = PALETTE
                    .iter()
                    .copied()
                    .find(|p| !used.contains(p))
                    .unwrap_or_else(|| {
                        spare += 1;
                        PALETTE[(spare - 1) % PALETTE.len()]
                    });
                used.push(pick);
                pick
            }
        })
        .collect()
}

/// Registers the embedded font under plotters' default family name, once per process.
pub(crate) fn ensure_font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FONT, FontStyle::Normal, DEJAVU_SANS)
                .map_err(|_| "the embedded DejaVu Sans font is invalid".to_string())
        })
        .clone()
}

// ---------------------------------------------------------------------------------------------
// Writing

/// The image formats a figure can be written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Format {
    Png,
    Svg,
}

impl Format {
    /// The format a path's extension names, if any.
    pub(crate) fn of(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "png" => Some(Self::Png),
            "svg" => Some(Self::Svg),
            _ => None,
        }
    }
}

/// Something that draws itself onto any plotters backend; `format` says which file the backend
/// writes (for the little text the bitmap's rasteriser sets differently).
pub(crate) trait Drawing {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        format: Format,
    ) -> Result<(), String>;
}

/// A plotters error as the message of a [`PlotError`].
pub(crate) fn err<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> String {
    e.to_string()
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

/// [`draw_file`], then the file made durable, so that it is complete before it becomes visible
/// under its final name.
fn draw_durable(
    drawing: &impl Drawing,
    size: (u32, u32),
    format: Format,
    tmp: &Path,
) -> Result<(), String> {
    draw_file(drawing, size, format, tmp).and_then(|()| {
        std::fs::File::open(tmp)
            .and_then(|f| f.sync_all())
            .map_err(|e| format!("syncing {}: {e}", tmp.display()))
    })
}

/// Draws `drawing` into `path` in `format`, replacing the file atomically: on error `path` is
/// left as it was and no temporary file remains.
pub(crate) fn write_file(
    drawing: &impl Drawing,
    size: (u32, u32),
    format: Format,
    path: &Path,
) -> Result<(), String> {
    let tmp = temp_for(path, format);
    let result = draw_durable(drawing, size, format, &tmp)
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| e.to_string()));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// `stem` with `.ext` appended (not replacing any extension the stem has: `fig.v2` gives
/// `fig.v2.png`).
fn with_ext(stem: &Path, ext: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_os_string();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// Draws `drawing` into `{stem}.png` and `{stem}.svg`, both or neither.
pub(crate) fn write_pair(
    drawing: &impl Drawing,
    size: (u32, u32),
    stem: &Path,
) -> Result<(), PlotError> {
    let fail = |p: &Path, message: String| PlotError::Draw {
        path: p.display().to_string(),
        message,
    };
    if stem.file_name().is_none() {
        return Err(fail(stem, "the figure's path stem has no file name".into()));
    }
    let formats = [Format::Png, Format::Svg];
    let paths = [with_ext(stem, "png"), with_ext(stem, "svg")];
    ensure_font().map_err(|m| fail(&paths[0], m))?;
    let tmps = [
        temp_for(&paths[0], formats[0]),
        temp_for(&paths[1], formats[1]),
    ];
    let cleanup = || {
        for t in &tmps {
            let _ = std::fs::remove_file(t);
        }
    };
    for i in 0..2 {
        if let Err(m) = draw_durable(drawing, size, formats[i], &tmps[i]) {
            cleanup();
            return Err(fail(&paths[i], m));
        }
    }
    for i in 0..2 {
        if let Err(e) = std::fs::rename(&tmps[i], &paths[i]) {
            cleanup();
            return Err(fail(&paths[i], e.to_string()));
        }
    }
    Ok(())
}

/// The error for `{stem}.png` (the first file written) with `message`.
pub(crate) fn refuse(stem: &Path, message: impl Into<String>) -> PlotError {
    PlotError::Draw {
        path: with_ext(stem, "png").display().to_string(),
        message: message.into(),
    }
}

// ---------------------------------------------------------------------------------------------
// Layout

pub(crate) type Chart2d<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Space around a chart (pixels).
pub(crate) const TOP_MARGIN: u32 = 15;
/// Height of the x axis' label area with its description (pixels).
pub(crate) const X_LABELS: u32 = 45;
/// Width of the y axis' label area with its description (pixels).
pub(crate) const Y_LABELS: u32 = 65;

/// Clears `root` to white and sets `title` across its top in `size` points; the area below.
pub(crate) fn titled<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    size: u32,
) -> Result<DrawingArea<DB, Shift>, String> {
    root.fill(&WHITE).map_err(err)?;
    root.titled(title, (FONT, size).into_font().color(&BLACK))
        .map_err(err)
}

/// The pixel size of a chart's plotting area inside an area of `w` x `h` pixels.
pub(crate) fn plot_dims(w: u32, h: u32, bottom: u32, caption: u32) -> (f64, f64) {
    let pw = f64::from(w.saturating_sub(2 * TOP_MARGIN + Y_LABELS)).max(1.0);
    let ph = f64::from(h.saturating_sub(2 * TOP_MARGIN + bottom + caption)).max(1.0);
    (pw, ph)
}

/// The height of a top-down panel as wide as a figure's `body_w` x `body_h` body: what its
/// scene `xr` x `yr` needs at the scale its width sets, within `lo` to `hi` of the body's height.
pub(crate) fn scene_height(
    (body_w, body_h): (u32, u32),
    xr: &Range<f64>,
    yr: &Range<f64>,
    (lo, hi): (f64, f64),
) -> u32 {
    let (pw, _) = plot_dims(body_w, 0, X_LABELS, 0);
    let need =
        pw * (yr.end - yr.start) / (xr.end - xr.start) + f64::from(2 * TOP_MARGIN + X_LABELS);
    need.clamp(lo * f64::from(body_h), hi * f64::from(body_h))
        .round() as u32
}

/// Widens the shorter of the two ranges (about its centre) so that one metre spans as many
/// pixels along x as along y in a `pw` x `ph` plotting area.
pub(crate) fn equal_aspect(
    xr: Range<f64>,
    yr: Range<f64>,
    pw: f64,
    ph: f64,
) -> (Range<f64>, Range<f64>) {
    let (dx, dy) = ((xr.end - xr.start).max(1e-6), (yr.end - yr.start).max(1e-6));
    let scale = (dx / pw).max(dy / ph); // metres per pixel
    let (cx, cy) = (0.5 * (xr.start + xr.end), 0.5 * (yr.start + yr.end));
    let (hx, hy) = (0.5 * scale * pw, 0.5 * scale * ph);
    (cx - hx..cx + hx, cy - hy..cy + hy)
}

// ---------------------------------------------------------------------------------------------
// Ticks and words

/// Axis tick text: at most two decimals, trailing zeros dropped ("15", "2.5").
pub(crate) fn tick(v: &f64) -> String {
    let t = format!("{v:.2}");
    let t = t.trim_end_matches('0').trim_end_matches('.');
    if t == "-0" { "0".into() } else { t.into() }
}

/// Text for the y axis or x axis ticks: [`tick`], or scientific notation for very small or large
/// spans.
pub(crate) fn axis_tick(v: &f64, span: f64) -> String {
    if span > 0.0 && !(0.05..=1e5).contains(&span) {
        format!("{v:.2e}")
    } else {
        tick(v)
    }
}

/// The outcome in words: "success, time to merge 3.6 s", "collision", ...
pub(crate) fn outcome_text(metrics: &EpisodeMetrics, maneuver: Maneuver) -> String {
    match (metrics.outcome, metrics.time_to_complete) {
        (Outcome::Success, Some(t)) => format!("success, {} {t:.1} s", maneuver.time_label()),
        (o, _) => o.name().replace('_', " "),
    }
}

/// "merge · ours · seed 0 trial 0 · human aggressive · success, ... · min gap 3.7 m", or
/// "merge · episode trace (no summary)" for a trace without a summary.
pub(crate) fn episode_title(trace: &Trace, scenario: &Scenario) -> String {
    match &trace.summary {
        Some(s) => {
            let m = &s.metrics;
            let outcome = outcome_text(m, scenario.model.maneuver());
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
        None => format!("{} · episode trace (no summary)", scenario.name()),
    }
}

// ---------------------------------------------------------------------------------------------
// Data

/// Splits a polyline at its non-finite points into runs of finite ones.
pub(crate) fn finite_runs(points: impl IntoIterator<Item = (f64, f64)>) -> Vec<Vec<(f64, f64)>> {
    let mut runs = vec![Vec::new()];
    for p in points {
        if p.0.is_finite() && p.1.is_finite() {
            runs.last_mut().expect("never empty").push(p);
        } else if !runs.last().expect("never empty").is_empty() {
            runs.push(Vec::new());
        }
    }
    runs.retain(|r| !r.is_empty());
    runs
}

/// Splits a polyline into the runs of its points inside `xr` x `yr` (no clipping of the
/// crossing segments: the view's margin hides the gap).
pub(crate) fn runs_inside(
    points: impl IntoIterator<Item = (f64, f64)>,
    xr: &Range<f64>,
    yr: &Range<f64>,
) -> Vec<Vec<(f64, f64)>> {
    finite_runs(points.into_iter().map(|p| {
        if xr.contains(&p.0) && yr.contains(&p.1) {
            p
        } else {
            (f64::NAN, f64::NAN)
        }
    }))
}

/// Largest finite value, if any.
pub(crate) fn finite_max(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |m, v| Some(m.map_or(v, |m: f64| m.max(v))))
}

/// Whether every corner of a footprint is finite.
pub(crate) fn finite_corners(c: &[Vec2; 4]) -> bool {
    c.iter().all(|p| p.x.is_finite() && p.y.is_finite())
}

/// The finite time span of the rows; one second from the first instant when there is only one.
pub(crate) fn time_range(rows: &[TraceRow]) -> Range<f64> {
    let (lo, hi) = rows
        .iter()
        .map(|r| r.t)
        .filter(|t| t.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| {
            (a.min(t), b.max(t))
        });
    if !(lo.is_finite() && hi.is_finite()) {
        0.0..1.0
    } else if hi - lo < 1e-9 {
        lo..lo + 1.0
    } else {
        lo..hi
    }
}

/// A diagnostic's value at a row; NaN where the row has none (the final row, a short vector).
pub(crate) fn diagnostic(row: &TraceRow, k: usize) -> f64 {
    row.action
        .as_ref()
        .and_then(|a| a.diagnostics.get(k).copied())
        .unwrap_or(f64::NAN)
}

/// The index of the diagnostic `name` in the trace.
pub(crate) fn diagnostic_index(trace: &Trace, name: &str) -> Option<usize> {
    trace.diagnostic_names.iter().position(|n| n == name)
}

/// The intents the trace records a belief for: the names after `pi_` and their diagnostic
/// indices, in the trace's order.
pub(crate) fn intents(trace: &Trace) -> Vec<(String, usize)> {
    trace
        .diagnostic_names
        .iter()
        .enumerate()
        .filter_map(|(k, n)| {
            n.strip_prefix("pi_")
                .filter(|i| !i.is_empty())
                .map(|i| (i.to_string(), k))
        })
        .collect()
}

/// The belief at a row, normalised to sum 1, or `None` when any entry is missing or invalid.
pub(crate) fn belief_at(row: &TraceRow, intents: &[(String, usize)]) -> Option<Vec<f64>> {
    if intents.is_empty() {
        return None;
    }
    let pi: Vec<f64> = intents.iter().map(|(_, k)| diagnostic(row, *k)).collect();
    if pi.iter().any(|p| !p.is_finite() || *p < 0.0) {
        return None;
    }
    let sum: f64 = pi.iter().sum();
    (sum > 0.0 && sum.is_finite()).then(|| pi.iter().map(|p| p / sum).collect())
}

/// The bounding box of finite points.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Bounds {
    pub(crate) x: (f64, f64),
    pub(crate) y: (f64, f64),
}

impl Bounds {
    /// Nothing yet.
    pub(crate) fn new() -> Self {
        Self {
            x: (f64::INFINITY, f64::NEG_INFINITY),
            y: (f64::INFINITY, f64::NEG_INFINITY),
        }
    }

    /// Grows the box to hold `(x, y)` when both are finite.
    pub(crate) fn add(&mut self, (x, y): (f64, f64)) {
        if x.is_finite() && y.is_finite() {
            self.x = (self.x.0.min(x), self.x.1.max(x));
            self.y = (self.y.0.min(y), self.y.1.max(y));
        }
    }

    /// The ranges, padded by `pad` (at least a thousandth of their span); `fallback` when
    /// nothing finite was added.
    pub(crate) fn ranges(
        &self,
        pad: f64,
        fallback: (Range<f64>, Range<f64>),
    ) -> (Range<f64>, Range<f64>) {
        if !(self.x.0 <= self.x.1 && self.y.0 <= self.y.1) {
            return fallback;
        }
        let grow = |(lo, hi): (f64, f64)| {
            let p = pad.max(1e-3 * (hi - lo));
            lo - p..hi + p
        };
        (grow(self.x), grow(self.y))
    }
}

/// The region of the road that every top-down view shows ([`Road::view`]).
pub(crate) fn road_bounds(road: &Road, b: &mut Bounds) {
    let (lo, hi) = road.view;
    b.add((lo.x, lo.y));
    b.add((hi.x, hi.y));
}

/// The width (m) a scene reserves per character of a road label's text beside its point.
const LABEL_CHAR: f64 = 2.0;

/// Makes room in `b` for a road label: its point and, beside it, the width its text is taken to
/// span ([`LABEL_CHAR`] per character: to the right of a label anchored at its left end,
/// centred on one anchored below; its height fits in the views' margins).
pub(crate) fn label_room(label: &RoadLabel, b: &mut Bounds) {
    let w = LABEL_CHAR * label.text.chars().count() as f64;
    let (x, y) = (label.at.x, label.at.y);
    b.add((x, y));
    match label.anchor {
        Anchor::Left => b.add((x + w, y)),
        Anchor::Below => {
            b.add((x - 0.5 * w, y));
            b.add((x + 0.5 * w, y));
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Lines and notes

/// The dash pattern of lane markings and of reference lines: (dash, gap) in pixels.
const MARKING_DASH: (i32, i32) = (12, 10);

/// A polyline.
pub(crate) fn line<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    pts: Vec<(f64, f64)>,
    style: ShapeStyle,
) -> Result<(), String> {
    chart
        .draw_series(LineSeries::new(pts, style))
        .map_err(err)?;
    Ok(())
}

/// A dashed polyline: dashes of `dash` pixels, `gap` pixels apart.
pub(crate) fn dashed<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    pts: Vec<(f64, f64)>,
    (dash, gap): (i32, i32),
    style: ShapeStyle,
) -> Result<(), String> {
    chart
        .draw_series(DashedLineSeries::new(pts, dash, gap, style))
        .map_err(err)?;
    Ok(())
}

/// A dashed vertical line at `x` across the chart's height ([`dashed`]).
pub(crate) fn vline<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    x: f64,
    dash: (i32, i32),
    style: ShapeStyle,
) -> Result<(), String> {
    let yr = chart.y_range();
    dashed(chart, vec![(x, yr.start), (x, yr.end)], dash, style)
}

/// Draws a polyline with gaps at its non-finite points; isolated points as dots.
pub(crate) fn broken_line<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    points: impl IntoIterator<Item = (f64, f64)>,
    style: ShapeStyle,
) -> Result<(), String> {
    for run in finite_runs(points) {
        if run.len() == 1 {
            chart
                .draw_series(std::iter::once(Circle::new(
                    run[0],
                    3,
                    style.color.filled(),
                )))
                .map_err(err)?;
        } else {
            line(chart, run, style)?;
        }
    }
    Ok(())
}

/// A note in the middle of a chart (no data, ...).
pub(crate) fn note<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    text: &str,
) -> Result<(), String> {
    let (xr, yr) = (chart.x_range(), chart.y_range());
    let at = (0.5 * (xr.start + xr.end), 0.5 * (yr.start + yr.end));
    let style = (FONT, 16)
        .into_font()
        .color(&BLACK.mix(0.6))
        .pos(Pos::new(HPos::Center, VPos::Center));
    chart
        .draw_series(std::iter::once(Text::new(text.to_string(), at, style)))
        .map_err(err)?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Legends

/// A legend entry (a series that draws nothing) with a line sample.
pub(crate) fn legend_line<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    label: &str,
    style: ShapeStyle,
) -> Result<(), String> {
    chart
        .draw_series(LineSeries::new(Vec::<(f64, f64)>::new(), style))
        .map_err(err)?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
    Ok(())
}

/// A legend entry with a filled square sample.
pub(crate) fn legend_box<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    label: &str,
    fill: RGBAColor,
) -> Result<(), String> {
    chart
        .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())
        .map_err(err)?
        .label(label)
        .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 24, y + 6)], fill.filled()));
    Ok(())
}

/// Draws the legend of the entries registered so far at `pos`, its text in `size` points,
/// `margin` pixels from the plot's edges, on a light box.
pub(crate) fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart2d<'a, DB>,
    pos: SeriesLabelPosition,
    size: u32,
    margin: u32,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(pos)
        .margin(margin)
        .label_font((FONT, size))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK.mix(0.5))
        .draw()
        .map_err(err)
}

/// The corner whose `fw` x `fh` fraction of the plot holds the fewest of `points`.
pub(crate) fn legend_position(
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
pub(crate) fn sample_rect(out: &mut Vec<(f64, f64)>, (x0, x1): (f64, f64), (y0, y1): (f64, f64)) {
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

// ---------------------------------------------------------------------------------------------
// The top-down view

/// Where a top-down view's grid lies: under the road (hidden by it, as in the episode figure)
/// or over it (the paper's figures).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Grid {
    UnderRoad,
    OverRoad,
}

/// A top-down chart of `road` over `xr` x `yr` (metres) on `area`: grass, the road as
/// [`draw_road`] draws it (sample points of its surfaces go to `points`, for legend placement),
/// and a faint grid with the axes ("x (m)", `y_desc`), under or over the road as `grid` says.
pub(crate) fn top_down<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    road: &Road,
    xr: &Range<f64>,
    yr: &Range<f64>,
    y_desc: &str,
    grid: Grid,
    points: &mut Vec<(f64, f64)>,
) -> Result<Chart2d<'a, DB>, String> {
    let mut chart = ChartBuilder::on(area)
        .margin(TOP_MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(xr.clone(), yr.clone())
        .map_err(err)?;
    chart.plotting_area().fill(&GRASS).map_err(err)?;
    let mesh = |chart: &mut Chart2d<'a, DB>| {
        chart
            .configure_mesh()
            .bold_line_style(BLACK.mix(0.06))
            .light_line_style(TRANSPARENT)
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .x_desc("x (m)")
            .y_desc(y_desc)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .draw()
            .map_err(err)
    };
    if grid == Grid::UnderRoad {
        mesh(&mut chart)?;
    }
    draw_road(&mut chart, road, xr, yr, points)?;
    if grid == Grid::OverRoad {
        mesh(&mut chart)?;
    }
    Ok(chart)
}

/// Draws `road` on a chart over `xr` x `yr`: its paved surfaces clipped to the chart (each
/// sampled into `points`, for legend placement), its shaded areas over them, its lines over
/// those ([`road_line`]) and the labels whose point is in view ([`label_font`]).
fn draw_road<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    road: &Road,
    xr: &Range<f64>,
    yr: &Range<f64>,
    points: &mut Vec<(f64, f64)>,
) -> Result<(), String> {
    for surface in &road.surfaces {
        let poly = clip_polygon(surface, xr, yr);
        if poly.is_empty() {
            continue;
        }
        sample_polygon(points, &poly);
        fill_polygon(chart, poly, ROAD.filled())?;
    }
    for area in &road.areas {
        let poly = clip_polygon(&area.polygon, xr, yr);
        if !poly.is_empty() {
            fill_polygon(chart, poly, AREA.mix(AREA_ALPHA).filled())?;
        }
    }
    for l in &road.lines {
        for run in clip_polyline(&l.points, xr, yr) {
            road_line(chart, run, l.style)?;
        }
    }
    for l in road.labels.iter().filter(|l| label_shown(l, xr, yr)) {
        let pos = match l.anchor {
            Anchor::Left => Pos::new(HPos::Left, VPos::Center),
            Anchor::Below => Pos::new(HPos::Center, VPos::Bottom),
        };
        chart
            .draw_series(std::iter::once(Text::new(
                l.text.clone(),
                (l.at.x, l.at.y),
                label_font(l.style).pos(pos),
            )))
            .map_err(err)?;
    }
    Ok(())
}

/// A road line in its style: edges solid, lane markings dashed white, barriers thick in their
/// colour, reference lines thin, dashed and grey.
fn road_line<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    pts: Vec<(f64, f64)>,
    style: LineStyle,
) -> Result<(), String> {
    match style {
        LineStyle::Edge => line(chart, pts, EDGE.stroke_width(2)),
        LineStyle::Marking => dashed(chart, pts, MARKING_DASH, MARKING.stroke_width(2)),
        LineStyle::Barrier => line(chart, pts, BARRIER.stroke_width(4)),
        LineStyle::Reference => dashed(chart, pts, MARKING_DASH, BLACK.mix(0.35).stroke_width(1)),
    }
}

/// The font of a road label, in the colour of the line style it names: barriers' 14 points in
/// the barrier colour, the others' 13 points in grey (edges in the edge colour).
fn label_font(style: LineStyle) -> TextStyle<'static> {
    let font = |size: u32, color: RGBAColor| (FONT, size).into_font().color(&color);
    match style {
        LineStyle::Barrier => font(14, BARRIER.to_rgba()),
        LineStyle::Edge => font(13, EDGE.to_rgba()),
        LineStyle::Marking | LineStyle::Reference => font(13, BLACK.mix(0.6)),
    }
}

/// Whether a road label is drawn on a chart over `xr` x `yr`: when its point is in view.
fn label_shown(label: &RoadLabel, xr: &Range<f64>, yr: &Range<f64>) -> bool {
    xr.contains(&label.at.x) && yr.contains(&label.at.y)
}

/// The pixel boxes `(left, top, right, bottom)` of the road's labels that `chart` shows, for
/// text placed later to keep clear of.
pub(crate) fn road_label_boxes<DB: DrawingBackend>(
    chart: &Chart2d<'_, DB>,
    road: &Road,
) -> Result<Vec<(i32, i32, i32, i32)>, String> {
    let (xr, yr) = (chart.x_range(), chart.y_range());
    let mut boxes = Vec::new();
    for l in road.labels.iter().filter(|l| label_shown(l, &xr, &yr)) {
        let (tw, th) = chart
            .plotting_area()
            .estimate_text_size(&l.text, &label_font(l.style))
            .map_err(err)?;
        let (tw, th) = (tw as i32, th as i32);
        let (x, y) = chart.backend_coord(&(l.at.x, l.at.y));
        boxes.push(match l.anchor {
            Anchor::Left => (x - 2, y - th / 2 - 1, x + tw + 2, y + th / 2 + 1),
            Anchor::Below => {
                let half = tw / 2 + 2;
                (x - half, y - th, x + half, y)
            }
        });
    }
    Ok(boxes)
}

/// Registers a legend entry (a filled box) for each of the road's shaded areas, once per name.
pub(crate) fn legend_areas<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    road: &Road,
) -> Result<(), String> {
    let mut seen: Vec<&str> = Vec::new();
    for a in &road.areas {
        if !seen.contains(&a.name.as_str()) {
            seen.push(&a.name);
            legend_box(chart, &a.name, AREA.mix(AREA_ALPHA))?;
        }
    }
    Ok(())
}

/// Fills a clipped polygon: as a rectangle when it is one (the usual straight road), else as a
/// polygon.
fn fill_polygon<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    poly: Vec<(f64, f64)>,
    style: ShapeStyle,
) -> Result<(), String> {
    match as_rect(&poly) {
        Some(corners) => chart
            .draw_series(std::iter::once(Rectangle::new(corners, style)))
            .map_err(err)?,
        None => chart
            .draw_series(std::iter::once(Polygon::new(poly, style)))
            .map_err(err)?,
    };
    Ok(())
}

/// The bounding box `((x0, x1), (y0, y1))` of points; `None` when there are none.
pub(crate) fn bbox(poly: &[(f64, f64)]) -> Option<((f64, f64), (f64, f64))> {
    let first = *poly.first()?;
    Some(poly.iter().fold(
        ((first.0, first.0), (first.1, first.1)),
        |((x0, x1), (y0, y1)), &(x, y)| ((x0.min(x), x1.max(x)), (y0.min(y), y1.max(y))),
    ))
}

/// The lower-left and upper-right corners of a polygon that is an axis-aligned rectangle.
fn as_rect(poly: &[(f64, f64)]) -> Option<[(f64, f64); 2]> {
    let ((x0, x1), (y0, y1)) = bbox(poly)?;
    let corner = |&(x, y): &(f64, f64)| (x == x0 || x == x1) && (y == y0 || y == y1);
    (poly.len() == 4 && x0 < x1 && y0 < y1 && poly.iter().all(corner))
        .then_some([(x0, y0), (x1, y1)])
}

/// Samples a clipped polygon for the legend placement: the grid [`sample_rect`] lays over its
/// bounding box, the points inside it kept (all of them for a rectangle).
fn sample_polygon(out: &mut Vec<(f64, f64)>, poly: &[(f64, f64)]) {
    let Some((xs, ys)) = bbox(poly) else { return };
    let mut grid = Vec::new();
    sample_rect(&mut grid, xs, ys);
    if as_rect(poly).is_some() {
        out.extend(grid);
    } else {
        let tol = 1e-9 * (xs.1 - xs.0 + ys.1 - ys.0);
        out.extend(grid.into_iter().filter(|&p| inside_convex(poly, p, tol)));
    }
}

/// Whether `p` is in the convex polygon `poly` (either orientation), within `tol`.
fn inside_convex(poly: &[(f64, f64)], p: (f64, f64), tol: f64) -> bool {
    let n = poly.len();
    let (mut neg, mut pos) = (false, false);
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let cross = (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0);
        neg |= cross < -tol * len;
        pos |= cross > tol * len;
    }
    !(neg && pos)
}

/// One side of the clipping rectangle: the coordinate (0 for x, 1 for y) it bounds, its value,
/// and whether the inside is above it.
type ClipEdge = (usize, f64, bool);

/// The four sides of `xr` x `yr`.
fn clip_edges(xr: &Range<f64>, yr: &Range<f64>) -> [ClipEdge; 4] {
    [
        (0, xr.start, true),
        (0, xr.end, false),
        (1, yr.start, true),
        (1, yr.end, false),
    ]
}

/// The convex polygon `poly` clipped to `xr` x `yr` (Sutherland–Hodgman), with repeated and
/// collinear vertices dropped; empty when nothing of it with an area is inside (or a vertex is
/// non-finite).
pub(crate) fn clip_polygon(poly: &[Vec2], xr: &Range<f64>, yr: &Range<f64>) -> Vec<(f64, f64)> {
    if !poly.iter().all(|p| p.x.is_finite() && p.y.is_finite()) {
        return Vec::new();
    }
    let coord = |p: (f64, f64), axis: usize| if axis == 0 { p.0 } else { p.1 };
    let mut out: Vec<(f64, f64)> = poly.iter().map(|p| (p.x, p.y)).collect();
    for (axis, v, above) in clip_edges(xr, yr) {
        let inside = |p: (f64, f64)| {
            let c = coord(p, axis);
            if above { c >= v } else { c <= v }
        };
        // Where the side crosses the edge from `a` to `b` (which lie on either side of it).
        let cross = |a: (f64, f64), b: (f64, f64)| {
            let t = (v - coord(a, axis)) / (coord(b, axis) - coord(a, axis));
            if axis == 0 {
                (v, a.1 + t * (b.1 - a.1))
            } else {
                (a.0 + t * (b.0 - a.0), v)
            }
        };
        let input = std::mem::take(&mut out);
        for (i, &cur) in input.iter().enumerate() {
            let prev = input[(i + input.len() - 1) % input.len()];
            match (inside(prev), inside(cur)) {
                (true, true) => out.push(cur),
                (true, false) => out.push(cross(prev, cur)),
                (false, true) => {
                    out.push(cross(prev, cur));
                    out.push(cur);
                }
                (false, false) => {}
            }
        }
    }
    simplify(out)
}

/// A closed polygon without repeated or collinear vertices; empty when fewer than three remain
/// (no area).
fn simplify(mut poly: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    loop {
        let n = poly.len();
        if n < 3 {
            return Vec::new();
        }
        let drop = (0..n).find(|&i| {
            let (a, b, c) = (poly[(i + n - 1) % n], poly[i], poly[(i + 1) % n]);
            b == a || (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0) == 0.0
        });
        match drop {
            Some(i) => {
                poly.remove(i);
            }
            None => return poly,
        }
    }
}

/// The part of the segment from `a` to `b` inside `xr` x `yr` (Liang–Barsky); `None` when
/// none of it is (or a point is non-finite).
pub(crate) fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    xr: &Range<f64>,
    yr: &Range<f64>,
) -> Option<((f64, f64), (f64, f64))> {
    if ![a.0, a.1, b.0, b.1].iter().all(|v| v.is_finite()) {
        return None;
    }
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    for (p, q) in [
        (-dx, a.0 - xr.start),
        (dx, xr.end - a.0),
        (-dy, a.1 - yr.start),
        (dy, yr.end - a.1),
    ] {
        if p == 0.0 {
            // Parallel to this side: inside it entirely or not at all.
            if q < 0.0 {
                return None;
            }
        } else if p < 0.0 {
            t0 = t0.max(q / p);
        } else {
            t1 = t1.min(q / p);
        }
    }
    if t0 > t1 {
        return None;
    }
    // The given ends kept exact; interpolated ones held to the rectangle against rounding.
    let at = |t: f64| {
        (
            (a.0 + t * dx).clamp(xr.start, xr.end),
            (a.1 + t * dy).clamp(yr.start, yr.end),
        )
    };
    let p = if t0 == 0.0 { a } else { at(t0) };
    let q = if t1 == 1.0 { b } else { at(t1) };
    Some((p, q))
}

/// A polyline clipped to `xr` x `yr`: the runs of its pieces inside, each of at least two
/// distinct points.
pub(crate) fn clip_polyline(
    points: &[Vec2],
    xr: &Range<f64>,
    yr: &Range<f64>,
) -> Vec<Vec<(f64, f64)>> {
    let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
    for w in points.windows(2) {
        let Some((p, q)) = clip_segment((w[0].x, w[0].y), (w[1].x, w[1].y), xr, yr) else {
            continue;
        };
        if p == q {
            continue;
        }
        match runs.last_mut() {
            Some(run) if run.last() == Some(&p) => run.push(q),
            _ => runs.push(vec![p, q]),
        }
    }
    runs
}

/// The extent across a direction of travel (y for travel along x, x for travel along y) of the
/// road through `at`, as a chart over `xr` x `yr` shows it: of the paved surfaces that run that
/// way there (longer than wide along it once clipped), those whose extent across holds `at`
/// and, in turn, those touching them across (a lane beside the lane). `None` when no such
/// surface holds `at`.
pub(crate) fn road_span(
    road: &Road,
    xr: &Range<f64>,
    yr: &Range<f64>,
    at: Vec2,
    along_x: bool,
) -> Option<(f64, f64)> {
    let spans: Vec<(f64, f64)> = road
        .surfaces
        .iter()
        .filter_map(|s| {
            let (xs, ys) = bbox(&clip_polygon(s, xr, yr))?;
            let runs_x = xs.1 - xs.0 >= ys.1 - ys.0;
            (runs_x == along_x).then_some(if along_x { ys } else { xs })
        })
        .collect();
    let v = if along_x { at.y } else { at.x };
    const EPS: f64 = 1e-9;
    let touches = |s: &(f64, f64), lo: f64, hi: f64| s.0 <= hi + EPS && s.1 >= lo - EPS;
    let mut span = spans
        .iter()
        .filter(|s| touches(s, v, v))
        .fold(None, |acc: Option<(f64, f64)>, s| {
            Some(acc.map_or(*s, |(lo, hi)| (lo.min(s.0), hi.max(s.1))))
        })?;
    loop {
        let grown = spans
            .iter()
            .filter(|s| touches(s, span.0, span.1))
            .fold(span, |(lo, hi), s| (lo.min(s.0), hi.max(s.1)));
        if grown == span {
            return Some(span);
        }
        span = grown;
    }
}

/// The footprint `c` as a filled polygon (`alpha` opaque) with an outline and a thick front
/// edge (corners are front-left, rear-left, rear-right, front-right).
pub(crate) fn footprint<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    c: &[Vec2; 4],
    color: RGBColor,
    alpha: f64,
) -> Result<(), String> {
    let poly: Vec<(f64, f64)> = c.iter().map(|p| (p.x, p.y)).collect();
    chart
        .draw_series(std::iter::once(Polygon::new(
            poly.clone(),
            color.mix(alpha).filled(),
        )))
        .map_err(err)?;
    let mut outline = poly.clone();
    outline.push(poly[0]);
    chart
        .draw_series(std::iter::once(PathElement::new(
            outline,
            color.stroke_width(1),
        )))
        .map_err(err)?;
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![poly[3], poly[0]],
            BLACK.stroke_width(2),
        )))
        .map_err(err)?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Panels over time

/// How a panel over time is labelled and set.
pub(crate) struct TimeAxes<'s> {
    /// Above the panel; none when empty.
    pub(crate) caption: &'s str,
    pub(crate) y_desc: &'s str,
    /// The x axis' description; without one the panel keeps a narrower label area.
    pub(crate) x_desc: Option<&'s str>,
    /// Space above the plot (pixels).
    pub(crate) margin_top: u32,
    /// Whether the y ticks turn to scientific notation for extreme spans ([`axis_tick`]) or
    /// stay as [`tick`] writes them.
    pub(crate) sci_y: bool,
}

impl<'s> TimeAxes<'s> {
    /// The paper's panels: 4 pixels above the plot, y ticks by [`axis_tick`].
    pub(crate) fn new(caption: &'s str, y_desc: &'s str, x_desc: Option<&'s str>) -> Self {
        Self {
            caption,
            y_desc,
            x_desc,
            margin_top: 4,
            sci_y: true,
        }
    }
}

/// A chart over time: mesh, tick labels, the axis descriptions, an optional caption.
pub(crate) fn time_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    xr: Range<f64>,
    yr: Range<f64>,
    axes: &TimeAxes<'_>,
) -> Result<Chart2d<'a, DB>, String> {
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(TOP_MARGIN)
        .margin_top(axes.margin_top)
        .x_label_area_size(if axes.x_desc.is_some() { X_LABELS } else { 28 })
        .y_label_area_size(Y_LABELS);
    if !axes.caption.is_empty() {
        builder.caption(axes.caption, (FONT, 17).into_font().color(&BLACK));
    }
    let mut chart = builder.build_cartesian_2d(xr, yr.clone()).map_err(err)?;
    let span = yr.end - yr.start;
    let sci = axes.sci_y;
    let fy = move |v: &f64| if sci { axis_tick(v, span) } else { tick(v) };
    let mut mesh = chart.configure_mesh();
    mesh.bold_line_style(BLACK.mix(0.12))
        .light_line_style(BLACK.mix(0.04))
        .x_label_formatter(&tick)
        .y_label_formatter(&fy)
        .y_desc(axes.y_desc)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16));
    if let Some(x) = axes.x_desc {
        mesh.x_desc(x);
    }
    mesh.draw().map_err(err)?;
    Ok(chart)
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn runs_split_at_gaps() {
        let nan = f64::NAN;
        let r = finite_runs([(0.0, 1.0), (1.0, nan), (2.0, 2.0), (3.0, 3.0), (nan, 0.0)]);
        assert_eq!(r, vec![vec![(0.0, 1.0)], vec![(2.0, 2.0), (3.0, 3.0)]]);
        assert!(finite_runs([(nan, nan)]).is_empty());
    }

    fn v(x: f64, y: f64) -> Vec2 {
        Vec2::new(x, y)
    }

    #[test]
    fn polygons_clip_to_the_view() {
        let (xr, yr) = (-10.0..30.0, -5.0..5.0);
        // A long strip: the rectangle inside the view, drawn as one.
        let strip = Road::rect(-1e4, 1e4, -1.75, 1.75);
        let c = clip_polygon(&strip, &xr, &yr);
        assert_eq!(as_rect(&c), Some([(-10.0, -1.75), (30.0, 1.75)]), "{c:?}");
        // Ending inside the view.
        let c = clip_polygon(&Road::rect(-1e4, 20.0, -5.25, -1.75), &xr, &yr);
        assert_eq!(as_rect(&c), Some([(-10.0, -5.0), (20.0, -1.75)]), "{c:?}");
        // Outside, or touching the view along a side only: nothing.
        assert!(clip_polygon(&Road::rect(40.0, 50.0, -1.0, 1.0), &xr, &yr).is_empty());
        assert!(clip_polygon(&Road::rect(30.0, 50.0, -1.0, 1.0), &xr, &yr).is_empty());
        assert!(clip_polygon(&[v(0.0, 0.0), v(f64::NAN, 1.0), v(1.0, 1.0)], &xr, &yr).is_empty());
        // A diamond cut by the top and the right side: a polygon, its vertices in view.
        let diamond = [v(25.0, -4.0), v(35.0, 0.0), v(25.0, 10.0), v(15.0, 0.0)];
        let c = clip_polygon(&diamond, &xr, &yr);
        assert!(as_rect(&c).is_none());
        for &(x, y) in &c {
            let inside = (xr.start..=xr.end).contains(&x) && (yr.start..=yr.end).contains(&y);
            assert!(inside, "{c:?}");
        }
        // Its area (by the shoelace formula): less than the diamond's, more than half of it.
        let area = |p: &[(f64, f64)]| {
            let n = p.len();
            0.5 * (0..n)
                .map(|i| p[i].0 * p[(i + 1) % n].1 - p[(i + 1) % n].0 * p[i].1)
                .sum::<f64>()
                .abs()
        };
        let whole: Vec<(f64, f64)> = diamond.iter().map(|p| (p.x, p.y)).collect();
        assert!(area(&c) < area(&whole) && area(&c) > 0.5 * area(&whole));
        let mut pts = Vec::new();
        sample_polygon(&mut pts, &c);
        assert!(!pts.is_empty() && pts.iter().all(|&p| inside_convex(&c, p, 1e-6)));
    }

    #[test]
    fn segments_clip_to_the_view() {
        let (xr, yr) = (0.0..10.0, 0.0..10.0);
        assert_eq!(
            clip_segment((-5.0, 5.0), (15.0, 5.0), &xr, &yr),
            Some(((0.0, 5.0), (10.0, 5.0)))
        );
        assert_eq!(
            clip_segment((2.0, 3.0), (4.0, 5.0), &xr, &yr),
            Some(((2.0, 3.0), (4.0, 5.0)))
        );
        let (p, q) = clip_segment((-5.0, -5.0), (15.0, 15.0), &xr, &yr).unwrap();
        assert!(
            (p.0 - 0.0).abs() < 1e-12 && (p.1 - 0.0).abs() < 1e-12,
            "{p:?}"
        );
        assert!(
            (q.0 - 10.0).abs() < 1e-12 && (q.1 - 10.0).abs() < 1e-12,
            "{q:?}"
        );
        assert_eq!(clip_segment((-5.0, 11.0), (15.0, 11.0), &xr, &yr), None);
        assert_eq!(clip_segment((11.0, 0.0), (20.0, 9.0), &xr, &yr), None);
        assert_eq!(clip_segment((f64::NAN, 1.0), (2.0, 2.0), &xr, &yr), None);
        // A polyline leaving and re-entering the view: two runs.
        let path = [
            v(1.0, 1.0),
            v(5.0, 1.0),
            v(5.0, 20.0),
            v(8.0, 20.0),
            v(8.0, 2.0),
        ];
        let runs = clip_polyline(&path, &xr, &yr);
        assert_eq!(
            runs,
            vec![
                vec![(1.0, 1.0), (5.0, 1.0), (5.0, 10.0)],
                vec![(8.0, 10.0), (8.0, 2.0)]
            ]
        );
    }

    /// A road like the merge's: a main lane and a ramp beside it that ends at x = 20.
    fn two_lanes() -> Road {
        Road {
            lane_width: 3.5,
            surfaces: vec![
                Road::rect(-1e4, 1e4, -1.75, 1.75),
                Road::rect(-1e4, 20.0, -5.25, -1.75),
            ],
            ..Road::default()
        }
    }

    #[test]
    fn the_road_beside_a_vehicle_spans_its_lanes() {
        let (xr, yr) = (-50.0..50.0, -20.0..20.0);
        let road = two_lanes();
        // Along x, in either lane (also past the ramp's end): both lanes.
        for at in [v(0.0, 0.0), v(0.0, -3.5), v(40.0, 0.0)] {
            assert_eq!(road_span(&road, &xr, &yr, at, true), Some((-5.25, 1.75)));
        }
        // Off the road, or along y where no road runs that way.
        assert_eq!(road_span(&road, &xr, &yr, v(0.0, 10.0), true), None);
        assert_eq!(road_span(&road, &xr, &yr, v(0.0, 0.0), false), None);
        // A crossing road: each direction finds its own.
        let cross = Road {
            surfaces: vec![
                Road::rect(-1e4, 1e4, -3.5, 3.5),
                Road::rect(-3.5, 3.5, -1e4, 1e4),
            ],
            ..Road::default()
        };
        assert_eq!(
            road_span(&cross, &xr, &yr, v(1.75, -10.0), false),
            Some((-3.5, 3.5))
        );
        assert_eq!(
            road_span(&cross, &xr, &yr, v(-10.0, -1.75), true),
            Some((-3.5, 3.5))
        );
    }

    #[test]
    fn labels_get_room_beside_their_point() {
        let label = |anchor| RoadLabel {
            text: "ramp end".into(),
            at: v(10.0, -3.5),
            anchor,
            style: LineStyle::Barrier,
        };
        let mut b = Bounds::new();
        label_room(&label(Anchor::Left), &mut b);
        assert_eq!((b.x, b.y), ((10.0, 10.0 + 8.0 * LABEL_CHAR), (-3.5, -3.5)));
        let mut b = Bounds::new();
        label_room(&label(Anchor::Below), &mut b);
        assert_eq!(b.x, (10.0 - 4.0 * LABEL_CHAR, 10.0 + 4.0 * LABEL_CHAR));
        let mut b = Bounds::new();
        road_bounds(&two_lanes(), &mut b);
        assert_eq!((b.x, b.y), ((0.0, 0.0), (0.0, 0.0)), "the default view");
    }

    #[test]
    fn planner_colours_are_distinct() {
        let c = planner_colors(["ours", "ap-ih", "cc-mpc", "ap-mp", "idm", "x", "y"]);
        for i in 0..c.len() {
            for j in 0..i {
                assert_ne!(c[i], c[j], "{i} {j}");
            }
        }
        assert_eq!(
            with_ext(Path::new("/a/fig.v2"), "png"),
            Path::new("/a/fig.v2.png")
        );
    }
}
