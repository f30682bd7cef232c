//! The panel toolkit every figure is drawn with: the colours and the embedded font, the
//! whole-or-nothing writing of a figure (one file, or a `{stem}.png` and `{stem}.svg` pair),
//! the layout of a titled figure and of its panels, tick text and the words for an episode, the
//! data read from a trace (runs of finite points, the belief over intents, time spans), the
//! top-down view of the road (lanes, markings, the conflict square, vehicle footprints), panels
//! over time, and legends placed where the data leaves room.

use crate::PlotError;
use beliefsteer::episode::Trace;
use beliefsteer::episode::trace::TraceRow;
use beliefsteer::geometry::Vec2;
use beliefsteer::scenario::{
    Geometry, IntersectionGeometry, MergeGeometry, Scenario, ScenarioKind,
};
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
pub(crate) const CONFLICT: RGBColor = RGBColor(255, 190, 60);
const RAMP_END: RGBColor = RGBColor(150, 30, 30);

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

/// The maneuver's verb for a scenario kind: ("merge", "merged") or ("cross", "crossed").
pub(crate) fn verbs(kind: ScenarioKind) -> (&'static str, &'static str) {
    match kind {
        ScenarioKind::Merge => ("merge", "merged"),
        ScenarioKind::Intersection => ("cross", "crossed"),
    }
}

/// The outcome in words: "success, time to merge 3.6 s", "collision", ...
pub(crate) fn outcome_text(metrics: &EpisodeMetrics, kind: ScenarioKind) -> String {
    match (metrics.outcome, metrics.time_to_complete) {
        (Outcome::Success, Some(t)) => format!("success, time to {} {t:.1} s", verbs(kind).0),
        (o, _) => o.name().replace('_', " "),
    }
}

/// "merge · ours · seed 0 trial 0 · human aggressive · success, ... · min gap 3.7 m", or
/// "merge · episode trace (no summary)" for a trace without a summary.
pub(crate) fn episode_title(trace: &Trace, scenario: &Scenario) -> String {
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

/// The width of one lane of the scenario's road.
pub(crate) fn lane_width(scenario: &Scenario) -> f64 {
    match &scenario.geometry {
        Geometry::Merge(g) => g.lane_width,
        Geometry::Intersection(g) => g.lane_width,
    }
}

/// The road's extent that every top-down view shows: the merge's lanes around the merge point
/// up to the ramp's end, the intersection's junction with a little of each approach.
pub(crate) fn road_bounds(scenario: &Scenario, b: &mut Bounds) {
    let w = lane_width(scenario);
    match &scenario.geometry {
        Geometry::Merge(g) => {
            b.add((g.merge_point, 0.5 * w + 1.0));
            b.add((g.merge_point, -1.5 * w - 1.0));
        }
        Geometry::Intersection(_) => {
            b.add((-w - 5.0, -w - 5.0));
            b.add((w + 5.0, w + 5.0));
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Lines and notes

/// The dash pattern of lane markings and of the merge point's line: (dash, gap) in pixels.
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

/// A top-down chart of `scenario` over `xr` x `yr` (metres) on `area`: grass, the road with
/// its markings and the merge point and ramp end or the conflict square (sample points of the
/// road go to `points`, for legend placement), and a faint grid with the axes ("x (m)",
/// `y_desc`), under or over the road as `grid` says.
pub(crate) fn top_down<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    scenario: &Scenario,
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
    match &scenario.geometry {
        Geometry::Merge(g) => draw_merge_road(&mut chart, g, xr, points)?,
        Geometry::Intersection(g) => draw_intersection_road(&mut chart, g, xr, yr, points)?,
    }
    if grid == Grid::OverRoad {
        mesh(&mut chart)?;
    }
    Ok(chart)
}

/// A stretch of road: the rectangle `[x0, x1] x [y0, y1]`, sampled into `points`.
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
        MARKING_DASH,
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
            MARKING_DASH,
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
    dashed(chart, vec![(x0, 0.0), (-w, 0.0)], MARKING_DASH, mark)?;
    dashed(chart, vec![(w, 0.0), (x1, 0.0)], MARKING_DASH, mark)?;
    dashed(chart, vec![(0.0, y0), (0.0, -w)], MARKING_DASH, mark)?;
    dashed(chart, vec![(0.0, w), (0.0, y1)], MARKING_DASH, mark)?;
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(0.0, -w), (w, 0.0)],
            CONFLICT.mix(0.55).filled(),
        )))
        .map_err(err)?;
    Ok(())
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
