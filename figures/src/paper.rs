//! The reproduction's figures, drawn from recorded data and written as both PNG and SVG.
//!
//! - [`render_fig1`] (the paper's Fig. 1): one episode of `ours` in the lane merge; the top-down
//!   trajectories with the ego's and the human's footprints at five instants t1..t5, the intent
//!   belief over time (a stacked area of the trace's `pi_*` diagnostics), the CVaR of the mixed
//!   plan per step (`cvar_mixed_max`) against the limit J̄, and the control effort |a_s|, |a_d|.
//! - [`render_snapshot`] (Fig. 2): the scene at one step, with velocity arrows, the ego's past
//!   path and the belief at that step.
//! - [`render_comparison`] (Fig. 3): several planners' ego trajectories from the same seed and
//!   trial on one top-down plot, and each planner's speeds over time.
//! - [`render_histograms`]: the distribution of a per-episode metric (time to merge or cross)
//!   per planner, on shared bins.
//!
//! Every function writes `{stem}.png` and `{stem}.svg`. Both are drawn into temporary siblings
//! first and renamed into place only when both are complete; on failure the temporaries are
//! removed and the old files (if any) stay as they were. Non-finite values (NaN diagnostics at
//! steps where the planner did not record them, the final row's missing control) leave gaps in
//! the curves; no input panics: empty data is refused with a [`PlotError`] or drawn as an empty
//! panel with a note.

use super::{
    CONFLICT, Chart2d, Drawing, EGO, FONT, Figure, Format, GRASS, HUMAN, PlotError, TRAFFIC,
    X_LABELS, Y_LABELS, draw_file, draw_intersection_road, draw_merge_road, ensure_font,
    episode_title, equal_aspect, err, legend_position, outcome_text, sample_rect, temp_for, tick,
    verbs,
};
use beliefsteer::episode::Trace;
use beliefsteer::episode::trace::TraceRow;
use beliefsteer::geometry::Vec2;
use beliefsteer::scenario::{Geometry, Scenario, ScenarioKind};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Size of [`render_fig1`]'s figure in pixels.
pub const FIG1_SIZE: (u32, u32) = (1400, 1800);
/// Size of [`render_comparison`]'s figure in pixels.
pub const COMPARISON_SIZE: (u32, u32) = (1400, 1200);
/// Size of [`render_histograms`]'s figure in pixels.
pub const HISTOGRAM_SIZE: (u32, u32) = (1200, 900);

/// Size of [`render_snapshot`]'s figure in pixels: wide for the merge, square for the
/// intersection.
pub fn snapshot_size(kind: ScenarioKind) -> (u32, u32) {
    match kind {
        ScenarioKind::Merge => (1400, 700),
        ScenarioKind::Intersection => (1000, 1000),
    }
}

/// Histograms of more groups than this are drawn as overlaid outlines in one panel.
const MAX_HISTOGRAM_ROWS: usize = 8;

const A_D: RGBColor = RGBColor(255, 127, 14);
const MARK: RGBColor = RGBColor(90, 90, 90);

// ---------------------------------------------------------------------------------------------
// Writing

/// `stem` with `.ext` appended (not replacing any extension the stem has: `fig.v2` gives
/// `fig.v2.png`).
fn with_ext(stem: &Path, ext: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_os_string();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// Draws `drawing` into `{stem}.png` and `{stem}.svg`, both or neither.
pub(super) fn write_pair(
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
        let result = draw_file(drawing, size, formats[i], &tmps[i]).and_then(|()| {
            // Durable before it becomes visible under its final name.
            std::fs::File::open(&tmps[i])
                .and_then(|f| f.sync_all())
                .map_err(|e| format!("syncing {}: {e}", tmps[i].display()))
        });
        if let Err(m) = result {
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
pub(super) fn refuse(stem: &Path, message: impl Into<String>) -> PlotError {
    PlotError::Draw {
        path: with_ext(stem, "png").display().to_string(),
        message: message.into(),
    }
}

// ---------------------------------------------------------------------------------------------
// Data helpers

/// Splits a polyline at its non-finite points into runs of finite ones.
fn finite_runs(points: impl IntoIterator<Item = (f64, f64)>) -> Vec<Vec<(f64, f64)>> {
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
fn runs_inside(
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

/// The finite time span of the rows; one second from the first instant when there is only one.
fn time_range(rows: &[TraceRow]) -> Range<f64> {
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
fn diagnostic(row: &TraceRow, k: usize) -> f64 {
    row.action
        .as_ref()
        .and_then(|a| a.diagnostics.get(k).copied())
        .unwrap_or(f64::NAN)
}

/// The index of the diagnostic `name` in the trace.
fn diagnostic_index(trace: &Trace, name: &str) -> Option<usize> {
    trace.diagnostic_names.iter().position(|n| n == name)
}

/// The intents the trace records a belief for: the names after `pi_` and their diagnostic
/// indices, in the trace's order.
fn intents(trace: &Trace) -> Vec<(String, usize)> {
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
fn belief_at(row: &TraceRow, intents: &[(String, usize)]) -> Option<Vec<f64>> {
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

/// The pixel x range (within the plotting area) of the gap between consecutive `times` (and
/// the chart's ends) that holds the fewest of `points` with y in `band`, among the gaps at
/// least `min_px` wide other than `avoid` (the widest gap when none is); ties go to the earlier
/// gap.
fn quiet_gap<DB: DrawingBackend>(
    chart: &Chart2d<'_, DB>,
    times: &[f64],
    points: &[(f64, f64)],
    band: Range<f64>,
    min_px: i32,
    avoid: Option<(i32, i32)>,
) -> (i32, i32) {
    let base = chart.plotting_area().get_base_pixel();
    let (w, _) = chart.plotting_area().dim_in_pixel();
    let px = |t: f64| chart.backend_coord(&(t, band.start)).0 - base.0;
    let mut edges: Vec<i32> = vec![0, w as i32];
    edges.extend(times.iter().filter(|t| t.is_finite()).map(|&t| px(t)));
    edges.sort_unstable();
    edges.dedup();
    let xs: Vec<i32> = points
        .iter()
        .filter(|p| p.0.is_finite() && band.contains(&p.1))
        .map(|p| px(p.0))
        .collect();
    let gaps = edges.windows(2).map(|e| (e[0], e[1]));
    let widest = gaps
        .clone()
        .max_by_key(|(a, b)| (b - a, -a))
        .unwrap_or((0, w as i32));
    gaps.filter(|&(a, b)| b - a >= min_px && Some((a, b)) != avoid)
        .min_by_key(|(a, b)| (xs.iter().filter(|x| (*a..=*b).contains(x)).count(), *a))
        .unwrap_or(widest)
}

/// The legend's position: centred in the quietest gap between the marks, near the top; and
/// that gap.
fn legend_between<DB: DrawingBackend>(
    chart: &Chart2d<'_, DB>,
    times: &[f64],
    points: &[(f64, f64)],
    labels: &[&str],
) -> Result<(SeriesLabelPosition, (i32, i32)), String> {
    let plot = chart.plotting_area().strip_coord_spec();
    let style = (FONT, 14).into_font().color(&BLACK);
    let mut lw = 0;
    for l in labels {
        lw = lw.max(plot.estimate_text_size(l, &style).map_err(err)?.0 as i32);
    }
    // Swatch, padding and margins around the longest label.
    let lw = lw + 60;
    let yr = chart.y_range();
    let band = yr.start + 0.55 * (yr.end - yr.start)..yr.end;
    let (a, b) = quiet_gap(chart, times, points, band, lw + 10, None);
    let (w, _) = plot.dim_in_pixel();
    let x = ((a + b) / 2 - lw / 2).clamp(4, (w as i32 - lw - 4).max(4));
    Ok((SeriesLabelPosition::Coordinate(x, 22), (a, b)))
}

/// Draws "J̄" followed by `rest` with its lower left corner at pixel x `ax` (within the plotting
/// area) and height `y`, on a light box. SVG text is
/// the string itself; for PNGs the macron is drawn as a line over the J, since the bitmap's
/// rasteriser puts every glyph's ink at the pen (ignoring bearings) and a combining mark would
/// land beside its letter.
fn j_bar_label<DB: DrawingBackend>(
    chart: &Chart2d<'_, DB>,
    (ax, y): (i32, f64),
    rest: &str,
    format: Format,
) -> Result<(), String> {
    const SIZE: u32 = 14;
    let plot = chart.plotting_area().strip_coord_spec();
    let base = chart.plotting_area().get_base_pixel();
    let ay = chart.backend_coord(&(chart.x_range().start, y)).1 - base.1;
    let style = (FONT, SIZE).into_font().color(&BLACK.mix(0.85));
    let shown = match format {
        Format::Svg => format!("J\u{304}{rest}"),
        Format::Png => format!("J{rest}"),
    };
    let (tw, th) = plot.estimate_text_size(&shown, &style).map_err(err)?;
    let (tw, th) = (tw as i32, th as i32);
    let top = ay - th;
    plot.draw(&Rectangle::new(
        [(ax - 4, top - 6), (ax + tw + 4, ay + 3)],
        WHITE.mix(0.85).filled(),
    ))
    .map_err(err)?;
    plot.draw(&Text::new(shown, (ax, top), style.clone()))
        .map_err(err)?;
    if format == Format::Png {
        // The rasteriser's baseline is half the size below the top; DejaVu's cap height is
        // 0.63 of the size it is set at.
        let (jw, _) = plot.estimate_text_size("J", &style).map_err(err)?;
        let cap = top + (0.5 * f64::from(SIZE) - 0.63 * f64::from(SIZE)).round() as i32;
        let y = cap - 3;
        plot.draw(&PathElement::new(
            vec![(ax, y), (ax + jw as i32 - 1, y)],
            BLACK.mix(0.85).stroke_width(1),
        ))
        .map_err(err)?;
    }
    Ok(())
}

/// Largest finite value, if any.
fn finite_max(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |m, v| Some(m.map_or(v, |m: f64| m.max(v))))
}

/// The colour of an intent: aggressive red, neutral amber, cooperative green, others from a
/// palette.
fn intent_color(name: &str, k: usize) -> RGBColor {
    match name {
        "aggressive" => RGBColor(214, 39, 40),
        "neutral" => RGBColor(240, 170, 40),
        "cooperative" => RGBColor(44, 160, 44),
        _ => PALETTE[k % PALETTE.len()],
    }
}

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

/// The paper's colours where it has them (Fig. 3: AP-IH brown, CC-MPC pink, AP-MP blue, ours
/// yellow), green for `idm`, then distinct palette colours.
fn planner_colors<'a>(names: impl IntoIterator<Item = &'a str>) -> Vec<RGBColor> {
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

/// Text for the y axis or x axis ticks: [`tick`], or scientific notation for very small or large
/// spans.
fn axis_tick(v: &f64, span: f64) -> String {
    if span > 0.0 && !(0.05..=1e5).contains(&span) {
        format!("{v:.2e}")
    } else {
        tick(v)
    }
}

// ---------------------------------------------------------------------------------------------
// Shared drawing

/// A chart over time: mesh, tick labels, the axis descriptions, an optional caption.
fn time_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    xr: Range<f64>,
    yr: Range<f64>,
    caption: &str,
    ylabel: &str,
    xlabel: Option<&str>,
) -> Result<Chart2d<'a, DB>, String> {
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(super::TOP_MARGIN)
        .margin_top(4)
        .x_label_area_size(if xlabel.is_some() { X_LABELS } else { 28 })
        .y_label_area_size(Y_LABELS);
    if !caption.is_empty() {
        builder.caption(caption, (FONT, 17).into_font().color(&BLACK));
    }
    let mut chart = builder.build_cartesian_2d(xr, yr.clone()).map_err(err)?;
    let span = yr.end - yr.start;
    let fy = move |v: &f64| axis_tick(v, span);
    let mut mesh = chart.configure_mesh();
    mesh.bold_line_style(BLACK.mix(0.12))
        .light_line_style(BLACK.mix(0.04))
        .x_label_formatter(&tick)
        .y_label_formatter(&fy)
        .y_desc(ylabel)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16));
    if let Some(x) = xlabel {
        mesh.x_desc(x);
    }
    mesh.draw().map_err(err)?;
    Ok(chart)
}

/// A note in the middle of a chart (no data, ...).
fn note<DB: DrawingBackend>(chart: &mut Chart2d<'_, DB>, text: &str) -> Result<(), String> {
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

/// Draws a polyline with gaps at its non-finite points; isolated points as dots.
fn broken_line<DB: DrawingBackend>(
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
            chart
                .draw_series(LineSeries::new(run, style))
                .map_err(err)?;
        }
    }
    Ok(())
}

/// A legend entry (a series that draws nothing) with a line sample.
fn legend_line<DB: DrawingBackend>(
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
fn legend_box<DB: DrawingBackend>(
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

fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart2d<'a, DB>,
    pos: SeriesLabelPosition,
    size: u32,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(pos)
        .margin(8)
        .label_font((FONT, size))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK.mix(0.5))
        .draw()
        .map_err(err)
}

/// Dashed vertical lines at `times`, labelled (`labels`) at the top of the chart when given.
fn time_marks<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    times: &[f64],
    labels: Option<&[String]>,
) -> Result<(), String> {
    let yr = chart.y_range();
    for (k, &t) in times.iter().enumerate() {
        if !t.is_finite() {
            continue;
        }
        chart
            .draw_series(DashedLineSeries::new(
                vec![(t, yr.start), (t, yr.end)],
                6,
                5,
                MARK.mix(0.7).stroke_width(1),
            ))
            .map_err(err)?;
        if let Some(text) = labels.and_then(|l| l.get(k)) {
            // Inside the plot at its edges.
            let (xr, frac) = (chart.x_range(), 0.02);
            let near = frac * (xr.end - xr.start);
            let h = if t - xr.start < near {
                HPos::Left
            } else if xr.end - t < near {
                HPos::Right
            } else {
                HPos::Center
            };
            let style = (FONT, 14)
                .into_font()
                .color(&BLACK)
                .pos(Pos::new(h, VPos::Top));
            chart
                .draw_series(std::iter::once(Text::new(
                    text.clone(),
                    (t, yr.end - 0.01 * (yr.end - yr.start)),
                    style,
                )))
                .map_err(err)?;
        }
    }
    Ok(())
}

/// The footprint as a filled polygon with an outline and a thick front edge (corners are
/// front-left, rear-left, rear-right, front-right).
fn footprint<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    c: &[Vec2; 4],
    color: RGBColor,
    alpha: f64,
) -> Result<(), String> {
    if c.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
        return Ok(());
    }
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

/// The road of the scenario over the view, with the merge point and ramp end or the conflict
/// square; sample points of the road go to `points` (for legend placement).
fn draw_road<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    scenario: &Scenario,
    xr: &Range<f64>,
    yr: &Range<f64>,
    points: &mut Vec<(f64, f64)>,
) -> Result<(), String> {
    chart.plotting_area().fill(&GRASS).map_err(err)?;
    match &scenario.geometry {
        Geometry::Merge(g) => draw_merge_road(chart, g, xr, points),
        Geometry::Intersection(g) => draw_intersection_road(chart, g, xr, yr, points),
    }
}

fn lane_width(scenario: &Scenario) -> f64 {
    match &scenario.geometry {
        Geometry::Merge(g) => g.lane_width,
        Geometry::Intersection(g) => g.lane_width,
    }
}

/// The bounding box of finite points, grown by `pad`.
#[derive(Debug, Clone, Copy)]
struct Bounds {
    x: (f64, f64),
    y: (f64, f64),
}

impl Bounds {
    fn new() -> Self {
        Self {
            x: (f64::INFINITY, f64::NEG_INFINITY),
            y: (f64::INFINITY, f64::NEG_INFINITY),
        }
    }
    fn add(&mut self, (x, y): (f64, f64)) {
        if x.is_finite() && y.is_finite() {
            self.x = (self.x.0.min(x), self.x.1.max(x));
            self.y = (self.y.0.min(y), self.y.1.max(y));
        }
    }
    /// The ranges, padded; `fallback` when nothing finite was added.
    fn ranges(&self, pad: f64, fallback: (Range<f64>, Range<f64>)) -> (Range<f64>, Range<f64>) {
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

/// The road's extent that every top-down view shows: the merge's lanes around the merge point
/// up to the ramp's end, the intersection's junction with a little of each approach.
fn road_bounds(scenario: &Scenario, b: &mut Bounds) {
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

/// The pixel size of a chart's plotting area inside an area of `w` x `h` pixels.
fn plot_dims(w: u32, h: u32, bottom: u32, caption: u32) -> (f64, f64) {
    let pw = f64::from(w.saturating_sub(2 * super::TOP_MARGIN + Y_LABELS)).max(1.0);
    let ph = f64::from(h.saturating_sub(2 * super::TOP_MARGIN + bottom + caption)).max(1.0);
    (pw, ph)
}

// ---------------------------------------------------------------------------------------------
// Fig. 1

/// Draws the paper's Fig. 1 for one episode into `{stem}.png` and `{stem}.svg`
/// ([`FIG1_SIZE`]): the top-down trajectories with the ego's and the interacting human's
/// footprints at five evenly spaced instants t1..t5 (labelled), then over time, with the
/// instants marked: the intent belief as a stacked area of the trace's `pi_*` diagnostics (one
/// band per intent, the legend naming them), the CVaR of the mixed plan (`cvar_mixed_max`) with
/// the limit J̄ of the planner's defaults dashed, and the applied path-frame control |a_s|,
/// |a_d|. Steps without a diagnostic leave a gap; a trace without the belief or CVaR
/// diagnostics (another planner's) gets a note in that panel. An empty trace is an error.
pub fn render_fig1(trace: &Trace, scenario: &Scenario, stem: &Path) -> Result<(), PlotError> {
    if trace.rows.is_empty() {
        return Err(refuse(stem, "the trace has no rows"));
    }
    ensure_font().map_err(|m| refuse(stem, m))?;
    let fig = Fig1::new(trace, scenario);
    write_pair(&fig, FIG1_SIZE, stem)
}

struct Fig1<'a> {
    scene: Figure<'a>,
    title: String,
    t_range: Range<f64>,
    snap_times: Vec<f64>,
    snap_short: Vec<String>,
    /// Intent names and colours.
    intents: Vec<(String, RGBColor)>,
    /// Per row with a valid belief: (t, t_next, pi).
    belief: Vec<Option<(f64, f64, Vec<f64>)>>,
    true_type: Option<&'static str>,
    planner: String,
    /// (t, cvar) per row; `None` when the trace has no `cvar_mixed_max`.
    cvar: Option<Vec<(f64, f64)>>,
    cvar_limit: f64,
    a_s: Vec<(f64, f64)>,
    a_d: Vec<(f64, f64)>,
}

impl<'a> Fig1<'a> {
    fn new(trace: &Trace, scenario: &'a Scenario) -> Self {
        let rows = &trace.rows;
        let mut scene = Figure::new(trace, scenario);
        let snap_times = scene.snap_times.clone();
        scene.snap_labels = snap_times
            .iter()
            .enumerate()
            .map(|(k, t)| format!("t{} = {t:.1} s", k + 1))
            .collect();
        scene.label_humans = true;
        let snap_short = (1..=snap_times.len()).map(|k| format!("t{k}")).collect();
        let ints = intents(trace);
        let belief = rows
            .iter()
            .enumerate()
            .map(|(k, r)| {
                let pi = belief_at(r, &ints)?;
                let next = rows
                    .get(k + 1)
                    .map(|n| n.t)
                    .filter(|t| t.is_finite() && *t > r.t)
                    .unwrap_or(r.t + scenario.dt.max(1e-3));
                r.t.is_finite().then_some((r.t, next, pi))
            })
            .collect();
        let cvar = diagnostic_index(trace, "cvar_mixed_max")
            .map(|k| rows.iter().map(|r| (r.t, diagnostic(r, k))).collect());
        let control = |f: fn(&beliefsteer::vehicle::PathControl) -> f64| -> Vec<(f64, f64)> {
            rows.iter()
                .map(|r| {
                    let v = r.action.as_ref().map_or(f64::NAN, |a| f(&a.control).abs());
                    (r.t, v)
                })
                .collect()
        };
        let planner = trace
            .summary
            .as_ref()
            .map_or_else(|| "the planner".to_string(), |s| s.planner.clone());
        Self {
            title: format!("Fig. 1 · {}", episode_title(trace, scenario)),
            scene,
            t_range: time_range(rows),
            snap_times,
            snap_short,
            intents: ints
                .iter()
                .enumerate()
                .map(|(k, (n, _))| (n.clone(), intent_color(n, k)))
                .collect(),
            belief,
            true_type: trace.summary.as_ref().map(|s| s.human_type.name()),
            planner,
            cvar,
            cvar_limit: beliefsteer::planner::ours::OursParams::default().cvar_limit,
            a_s: control(|c| c.a_s),
            a_d: control(|c| c.a_d),
        }
    }

    fn draw_belief<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let caption = match self.true_type {
            Some(t) => format!("intent belief π (stacked) · true type: {t}"),
            None => "intent belief π (stacked)".to_string(),
        };
        let mut chart = time_chart(area, self.t_range.clone(), 0.0..1.1, &caption, "π", None)?;
        if self.intents.is_empty() {
            note(
                &mut chart,
                &format!(
                    "no intent belief: {} records no pi_* diagnostics",
                    self.planner
                ),
            )?;
        } else if self.belief.iter().all(Option::is_none) {
            note(
                &mut chart,
                "no step has a complete belief (pi_* all missing)",
            )?;
        }
        // Runs of consecutive rows with a belief, each a step function.
        let mut runs: Vec<Vec<&(f64, f64, Vec<f64>)>> = vec![Vec::new()];
        for b in &self.belief {
            match b {
                Some(b) => runs.last_mut().expect("never empty").push(b),
                None => runs.push(Vec::new()),
            }
        }
        for run in runs.iter().filter(|r| !r.is_empty()) {
            for (i, (_, color)) in self.intents.iter().enumerate() {
                let lo = |pi: &[f64]| pi[..i].iter().sum::<f64>().clamp(0.0, 1.0);
                let hi = |pi: &[f64]| pi[..=i].iter().sum::<f64>().clamp(0.0, 1.0);
                let mut poly = Vec::with_capacity(4 * run.len());
                for (t0, t1, pi) in run.iter().map(|b| (b.0, b.1, &b.2)) {
                    poly.push((t0, hi(pi)));
                    poly.push((t1, hi(pi)));
                }
                for (t0, t1, pi) in run.iter().rev().map(|b| (b.0, b.1, &b.2)) {
                    poly.push((t1, lo(pi)));
                    poly.push((t0, lo(pi)));
                }
                chart
                    .draw_series(std::iter::once(Polygon::new(
                        poly,
                        color.mix(0.85).filled(),
                    )))
                    .map_err(err)?;
            }
        }
        time_marks(
            &mut chart,
            &self.snap_times,
            Some(self.snap_short.as_slice()),
        )?;
        for (name, color) in &self.intents {
            legend_box(&mut chart, name, color.mix(0.85))?;
        }
        if !self.intents.is_empty() {
            let names: Vec<&str> = self.intents.iter().map(|(n, _)| n.as_str()).collect();
            let (pos, _) = legend_between(&chart, &self.snap_times, &[], &names)?;
            draw_legend(&mut chart, pos, 14)?;
        }
        Ok(())
    }

    fn draw_cvar<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        format: Format,
    ) -> Result<(), String> {
        let limit = self.cvar_limit;
        let top = self
            .cvar
            .as_ref()
            .and_then(|c| finite_max(c.iter().map(|p| p.1)))
            .unwrap_or(0.0);
        let bottom = self
            .cvar
            .as_ref()
            .and_then(|c| finite_max(c.iter().map(|p| -p.1)))
            .map_or(0.0, |m| (-m).min(0.0));
        // Room above the limit for the legend and the limit's label.
        let y_top = (1.12 * top).max(1.6 * limit).max(bottom + 1.0);
        let mut chart = time_chart(
            area,
            self.t_range.clone(),
            bottom..y_top,
            "tail risk: CVaR of the mixed plan per step",
            "CVaR",
            None,
        )?;
        let (x0, x1) = (self.t_range.start, self.t_range.end);
        let mut legend_gap = None;
        match &self.cvar {
            Some(c) => {
                if c.iter().all(|p| !p.1.is_finite()) {
                    note(&mut chart, "cvar_mixed_max is missing at every step")?;
                }
                broken_line(&mut chart, c.iter().copied(), EGO.stroke_width(2))?;
                let labels = ["CVaR (cvar_mixed_max)", "CVaR limit (dashed)"];
                legend_line(&mut chart, labels[0], EGO.stroke_width(2))?;
                legend_line(&mut chart, labels[1], BLACK.mix(0.75).stroke_width(2))?;
                let (pos, gap) = legend_between(&chart, &self.snap_times, c, &labels)?;
                legend_gap = Some(gap);
                draw_legend(&mut chart, pos, 14)?;
            }
            None => note(
                &mut chart,
                &format!("no CVaR: {} records no cvar_mixed_max", self.planner),
            )?,
        }
        time_marks(&mut chart, &self.snap_times, None)?;
        // The limit over the curve, so that a curve riding on it shows through the dashes.
        chart
            .draw_series(DashedLineSeries::new(
                vec![(x0, limit), (x1, limit)],
                12,
                8,
                BLACK.mix(0.75).stroke_width(2),
            ))
            .map_err(err)?;
        // The limit's label, in the gap where the curve stays clear of it.
        let span = y_top - bottom;
        let empty = Vec::new();
        let points = self.cvar.as_ref().unwrap_or(&empty);
        let (a, _) = quiet_gap(
            &chart,
            &self.snap_times,
            points,
            limit - 0.02 * span..limit + 0.15 * span,
            220,
            legend_gap,
        );
        j_bar_label(
            &chart,
            (a + 8, limit + 0.03 * span),
            &format!(" = {} (planner default)", tick(&limit)),
            format,
        )
    }

    fn draw_control<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
    ) -> Result<(), String> {
        let top = finite_max(self.a_s.iter().chain(&self.a_d).map(|p| p.1)).unwrap_or(0.0);
        let mut chart = time_chart(
            area,
            self.t_range.clone(),
            0.0..(1.15 * top).max(0.5),
            "control effort: applied path-frame control",
            "|control| (m/s²)",
            Some("time (s)"),
        )?;
        if self.a_s.iter().chain(&self.a_d).all(|p| !p.1.is_finite()) {
            note(&mut chart, "no control recorded")?;
        }
        broken_line(&mut chart, self.a_s.iter().copied(), EGO.stroke_width(2))?;
        broken_line(&mut chart, self.a_d.iter().copied(), A_D.stroke_width(2))?;
        time_marks(&mut chart, &self.snap_times, None)?;
        let labels = ["|a_s| (along the path)", "|a_d| (lateral)"];
        legend_line(&mut chart, labels[0], EGO.stroke_width(2))?;
        legend_line(&mut chart, labels[1], A_D.stroke_width(2))?;
        let points: Vec<(f64, f64)> = self.a_s.iter().chain(&self.a_d).copied().collect();
        let (pos, _) = legend_between(&chart, &self.snap_times, &points, &labels)?;
        draw_legend(&mut chart, pos, 14)
    }
}

impl Drawing for Fig1<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        format: Format,
    ) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let body = root
            .titled(&self.title, (FONT, 22).into_font().color(&BLACK))
            .map_err(err)?;
        let (body_w, body_h) = body.dim_in_pixel();
        let (xr, mut yr) = self.scene.scene_bounds();
        if let Geometry::Merge(_) = self.scene.scenario.geometry {
            // Room for the labels above the human's footprints.
            yr.end += 3.0;
        }
        let (pw, _) = plot_dims(body_w, 0, X_LABELS, 0);
        let need = pw * (yr.end - yr.start) / (xr.end - xr.start)
            + f64::from(2 * super::TOP_MARGIN + X_LABELS);
        let top_h = need
            .clamp(0.16 * f64::from(body_h), 0.42 * f64::from(body_h))
            .round() as u32;
        let (top, rest) = body.split_vertically(top_h);
        self.scene.draw_scene(&top, xr, yr)?;
        let (_, rest_h) = rest.dim_in_pixel();
        let h1 = (0.35 * f64::from(rest_h)).round() as u32;
        let h2 = (0.31 * f64::from(rest_h)).round() as u32;
        let (belief, rest) = rest.split_vertically(h1);
        let (cvar, control) = rest.split_vertically(h2);
        self.draw_belief(&belief)?;
        self.draw_cvar(&cvar, format)?;
        self.draw_control(&control)
    }
}

// ---------------------------------------------------------------------------------------------
// Fig. 2

/// Draws the scene at row `step` of the trace (the paper's Fig. 2) into `{stem}.png` and
/// `{stem}.svg` ([`snapshot_size`] of the scenario's kind): the road and, at the intersection,
/// the conflict square; every vehicle's footprint with an arrow for its velocity (the distance
/// covered in one second) labelled with its speed; the ego's path so far (and, faint, the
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
    write_pair(&fig, snapshot_size(scenario.kind()), stem)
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
            None => format!("{} · {when}", scenario.kind()),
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
                dir: Vec2::from_heading(lane.heading),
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

    fn bounds(&self) -> (Range<f64>, Range<f64>) {
        let w = lane_width(self.scenario);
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
        let fallback = match &self.scenario.geometry {
            Geometry::Merge(g) => {
                b.add((b.x.0 - 15.0, -1.5 * w - 2.5));
                b.add((b.x.1 + 8.0, 0.5 * w + 2.5));
                (g.merge_point - 40.0..g.merge_point + 40.0, -20.0..20.0)
            }
            Geometry::Intersection(_) => {
                road_bounds(self.scenario, &mut b);
                // The ego's path so far.
                for r in rows {
                    b.add((r.ego.x, r.ego.y));
                }
                (-25.0..25.0, -25.0..25.0)
            }
        };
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
        root.fill(&WHITE).map_err(err)?;
        let body = root
            .titled(&self.title, (FONT, 22).into_font().color(&BLACK))
            .map_err(err)?;
        let (w, h) = body.dim_in_pixel();
        let (pw, ph) = plot_dims(w, h, X_LABELS, 0);
        let (xr, yr) = self.bounds();
        let (xr, yr) = equal_aspect(xr, yr, pw, ph);
        let mut chart = ChartBuilder::on(&body)
            .margin(super::TOP_MARGIN)
            .x_label_area_size(X_LABELS)
            .y_label_area_size(Y_LABELS)
            .build_cartesian_2d(xr.clone(), yr.clone())
            .map_err(err)?;
        let mut points = Vec::new();
        draw_road(&mut chart, self.scenario, &xr, &yr, &mut points)?;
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
                chart
                    .draw_series(LineSeries::new(run, color.mix(0.45).stroke_width(2)))
                    .map_err(err)?;
            }
        }
        for run in runs_inside(rows.iter().map(|r| (r.ego.x, r.ego.y)), &xr, &yr) {
            points.extend(run.iter().copied());
            chart
                .draw_series(LineSeries::new(run, EGO.stroke_width(3)))
                .map_err(err)?;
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
            footprint(&mut chart, &c, color, 0.75)?;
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
        if matches!(self.scenario.geometry, Geometry::Intersection(_)) {
            legend_box(&mut chart, "conflict zone", CONFLICT.mix(0.55))?;
        }
        legend_line(
            &mut chart,
            "velocity (1 s of travel)",
            BLACK.stroke_width(2),
        )?;
        let pos = legend_position(&points, &xr, &yr, 0.3, 0.3);
        draw_legend(&mut chart, pos, 15)
    }
}

// ---------------------------------------------------------------------------------------------
// Fig. 3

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
    runs: Vec<Run<'a>>,
    title: String,
    t_range: Range<f64>,
    v_max: f64,
}

impl<'a> Comparison<'a> {
    fn new(traces: &'a [(String, Trace)], scenario: &'a Scenario) -> Self {
        let colors = planner_colors(traces.iter().map(|(n, _)| n.as_str()));
        let kind = scenario.kind();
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
                    Some(s) => format!("{name}: {}", outcome_text(&s.metrics, kind)),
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
            None => format!("Fig. 3 · {} · {} planners", kind, runs.len()),
        };
        Self {
            scenario,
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
        let w = lane_width(self.scenario);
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
        road_bounds(self.scenario, &mut b);
        if let Geometry::Merge(g) = &self.scenario.geometry
            && b.x.1 > g.ramp_end - 30.0
        {
            // The ramp's end and its label, when the paths come near it.
            b.add((g.ramp_end + 14.0, 0.5 * w + 1.0));
        }
        let (xr, yr) = b.ranges(2.0, (-50.0..50.0, -1.5 * w - 1.0..0.5 * w + 1.0));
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
        let mut chart = ChartBuilder::on(area)
            .margin(super::TOP_MARGIN)
            .x_label_area_size(X_LABELS)
            .y_label_area_size(Y_LABELS)
            .build_cartesian_2d(xr.clone(), yr.clone())
            .map_err(err)?;
        let mut points = Vec::new();
        draw_road(&mut chart, self.scenario, &xr, &yr, &mut points)?;
        chart
            .configure_mesh()
            .bold_line_style(BLACK.mix(0.06))
            .light_line_style(TRANSPARENT)
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .x_desc("x (m)")
            .y_desc(ydesc)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .draw()
            .map_err(err)?;
        // The shared start: the ego's footprint in the first trace.
        footprint(&mut chart, &start.corners(), TRAFFIC, 0.25)?;
        for run in runs_inside(human.iter().copied(), &xr, &yr) {
            points.extend(run.iter().copied());
            chart
                .draw_series(DashedLineSeries::new(run, 10, 6, HUMAN.stroke_width(2)))
                .map_err(err)?;
        }
        // Paths that coincide (the intersection's straight lane) stay visible: each planner's
        // line and dot is drawn wider than those drawn after it.
        let n = self.runs.len();
        for (k, r) in self.runs.iter().enumerate() {
            let extra = 2 * (n - 1 - k).min(3) as u32;
            let pts = r.trace.rows.iter().map(|row| (row.ego.x, row.ego.y));
            for run in runs_inside(pts, &xr, &yr) {
                points.extend(run.iter().copied());
                chart
                    .draw_series(LineSeries::new(run, r.color.stroke_width(3 + extra)))
                    .map_err(err)?;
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
            .label(format!("where the ego {}", verbs(self.scenario.kind()).1))
            .legend(|(x, y)| Circle::new((x + 12, y), 5, BLACK.filled()));
        let fh = (0.06 * (self.runs.len() + 2) as f64).min(0.9);
        let pos = legend_position(&points, &xr, &yr, 0.36, fh);
        draw_legend(&mut chart, pos, 14)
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
                    outcome_text(&s.metrics, self.scenario.kind())
                ),
                None => r.name.to_string(),
            };
            let ylabel = if k % cols == 0 { "speed (m/s)" } else { "" };
            let mut chart = time_chart(
                panel,
                self.t_range.clone(),
                yr.clone(),
                &caption,
                ylabel,
                bottom_row.then_some("time (s)"),
            )?;
            if let Some((t, _)) = r.completed {
                chart
                    .draw_series(DashedLineSeries::new(
                        vec![(t, yr.start), (t, yr.end)],
                        6,
                        5,
                        BLACK.mix(0.6).stroke_width(1),
                    ))
                    .map_err(err)?;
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
            draw_legend(&mut chart, SeriesLabelPosition::LowerRight, 13)?;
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
        root.fill(&WHITE).map_err(err)?;
        let body = root
            .titled(&self.title, (FONT, 22).into_font().color(&BLACK))
            .map_err(err)?;
        let (_, h) = body.dim_in_pixel();
        let (top, bottom) = body.split_vertically((0.5 * f64::from(h)).round() as u32);
        self.draw_scene(&top)?;
        self.draw_speeds(&bottom)
    }
}

// ---------------------------------------------------------------------------------------------
// Histograms

/// Draws histograms of one metric per group (`(planner, values)`) into `{stem}.png` and
/// `{stem}.svg` ([`HISTOGRAM_SIZE`]): one panel per group, stacked with a shared x axis and
/// shared bins, each naming its group with n, mean and standard deviation and marking the mean;
/// beyond eight groups, the groups' outlines overlaid in one panel with a legend. The bin width
/// follows the Freedman–Diaconis rule on the pooled values (Sturges' when their interquartile
/// range is zero) rounded to 1, 2, 2.5 or 5 times a power of ten. Non-finite values are left
/// out (and counted); empty groups and all-equal values are drawn. No groups, or values
/// spanning more than f64 can hold, is an error.
pub fn render_histograms(
    groups: &[(String, Vec<f64>)],
    xlabel: &str,
    title: &str,
    stem: &Path,
) -> Result<(), PlotError> {
    if groups.is_empty() {
        return Err(refuse(stem, "no groups to draw"));
    }
    let pooled: Vec<f64> = groups
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .filter(|v| v.is_finite())
        .collect();
    let bins = Bins::for_values(&pooled).map_err(|m| refuse(stem, m))?;
    let colors = planner_colors(groups.iter().map(|(n, _)| n.as_str()));
    let fig = Histograms {
        groups: groups
            .iter()
            .zip(colors)
            .map(|((name, values), color)| Group::new(name, values, color, &bins))
            .collect(),
        bins,
        xlabel,
        title,
    };
    write_pair(&fig, HISTOGRAM_SIZE, stem)
}

/// Equal-width bins `[start + k width, start + (k + 1) width)`, `k < count`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bins {
    start: f64,
    width: f64,
    count: usize,
}

/// The smallest of 1, 2, 2.5, 5 (times a power of ten) at least `x`.
fn nice_width(x: f64) -> f64 {
    let e = x.log10().floor();
    let base = 10f64.powf(e);
    let f = x / base;
    let m = [1.0, 2.0, 2.5, 5.0, 10.0]
        .into_iter()
        .find(|m| f <= m * (1.0 + 1e-12))
        .unwrap_or(10.0);
    m * base
}

/// The `q` quantile of sorted values, linearly interpolated.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (i, f) = (pos.floor() as usize, pos.fract());
    let j = (i + 1).min(sorted.len() - 1);
    sorted[i] + f * (sorted[j] - sorted[i])
}

impl Bins {
    /// Bins for finite `values` (module docs); ten bins over [0, 1] when there are none.
    fn for_values(values: &[f64]) -> Result<Self, String> {
        if values.is_empty() {
            return Ok(Self {
                start: 0.0,
                width: 0.1,
                count: 10,
            });
        }
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let (lo, hi) = (sorted[0], sorted[sorted.len() - 1]);
        let range = hi - lo;
        if !range.is_finite() {
            return Err(format!("the values span {lo:e} to {hi:e}, too wide to bin"));
        }
        let raw = if range <= 1e-9 * lo.abs().max(hi.abs()) || range == 0.0 {
            // All equal: one bin of a tenth of the value's magnitude (0.1 for zero).
            let m = lo.abs();
            if m > 0.0 { 0.1 * m } else { 0.1 }
        } else {
            let n = sorted.len() as f64;
            let iqr = quantile(&sorted, 0.75) - quantile(&sorted, 0.25);
            let fd = 2.0 * iqr / n.cbrt();
            let h = if fd > 0.0 && fd.is_finite() {
                fd
            } else {
                range / (n.log2().ceil() + 1.0)
            };
            // Between 1 and 60 bins.
            h.clamp(range / 60.0, range)
        };
        let width = nice_width(raw);
        if !(width.is_finite() && width > 0.0) {
            return Err(format!("no bin width fits the values ({lo:e} to {hi:e})"));
        }
        let start = (lo / width).floor() * width;
        let count = ((hi - start) / width).floor() + 1.0;
        if !(count.is_finite() && (1.0..=1000.0).contains(&count)) {
            return Err(format!("no binning fits the values ({lo:e} to {hi:e})"));
        }
        let bins = Self {
            start,
            width,
            count: count as usize,
        };
        let r = bins.x_range();
        if !(r.start.is_finite() && r.end.is_finite() && r.end > r.start) {
            return Err(format!(
                "the values ({lo:e} to {hi:e}) are too large to bin"
            ));
        }
        Ok(bins)
    }

    fn index(&self, v: f64) -> usize {
        let k = ((v - self.start) / self.width).floor();
        if k <= 0.0 {
            0
        } else {
            (k as usize).min(self.count - 1)
        }
    }

    fn edge(&self, k: usize) -> f64 {
        self.start + k as f64 * self.width
    }

    /// The x range shown: the bins, with one empty bin either side when there are few.
    fn x_range(&self) -> Range<f64> {
        let pad = if self.count < 5 { self.width } else { 0.0 };
        self.edge(0) - pad..self.edge(self.count) + pad
    }
}

struct Group {
    name: String,
    color: RGBColor,
    counts: Vec<usize>,
    n: usize,
    dropped: usize,
    mean: Option<f64>,
    sd: Option<f64>,
}

impl Group {
    fn new(name: &str, values: &[f64], color: RGBColor, bins: &Bins) -> Self {
        let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        let mut counts = vec![0; bins.count];
        for &v in &finite {
            counts[bins.index(v)] += 1;
        }
        let n = finite.len();
        let mean = (n > 0).then(|| finite.iter().sum::<f64>() / n as f64);
        let sd = mean
            .filter(|_| n > 1)
            .map(|m| (finite.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt());
        Self {
            name: name.to_string(),
            color,
            counts,
            n,
            dropped: values.len() - n,
            mean,
            sd,
        }
    }

    fn summary(&self) -> String {
        let mut s = format!("n = {}", self.n);
        if let Some(m) = self.mean {
            s += &format!(" · mean {}", number(m));
        }
        if let Some(sd) = self.sd {
            s += &format!(" · sd {}", number(sd));
        }
        if self.dropped > 0 {
            s += &format!(" · {} non-finite left out", self.dropped);
        }
        s
    }
}

/// A number for a label: two decimals, or scientific notation far from 1.
fn number(v: f64) -> String {
    if v != 0.0 && (v.abs() < 1e-2 || v.abs() >= 1e6) {
        format!("{v:.3e}")
    } else {
        format!("{v:.2}")
    }
}

struct Histograms<'a> {
    groups: Vec<Group>,
    bins: Bins,
    xlabel: &'a str,
    title: &'a str,
}

impl Histograms<'_> {
    fn chart<'b, DB: DrawingBackend>(
        &self,
        area: &'b DrawingArea<DB, Shift>,
        y_max: usize,
        xlabel: bool,
    ) -> Result<Chart2d<'b, DB>, String> {
        let xr = self.bins.x_range();
        let yr = 0.0..(1.3 * y_max.max(1) as f64);
        let mut chart = ChartBuilder::on(area)
            .margin(super::TOP_MARGIN)
            .margin_top(6)
            .x_label_area_size(if xlabel { X_LABELS } else { 24 })
            .y_label_area_size(Y_LABELS)
            .build_cartesian_2d(xr.clone(), yr)
            .map_err(err)?;
        let span = xr.end - xr.start;
        let fx = move |v: &f64| axis_tick(v, span);
        let fy = |v: &f64| {
            if v.fract() == 0.0 {
                format!("{v:.0}")
            } else {
                String::new()
            }
        };
        let mut mesh = chart.configure_mesh();
        mesh.bold_line_style(BLACK.mix(0.12))
            .light_line_style(BLACK.mix(0.03))
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .y_labels(5)
            .y_desc("count")
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15));
        if xlabel {
            mesh.x_desc(self.xlabel);
        }
        mesh.draw().map_err(err)?;
        Ok(chart)
    }

    fn mean_line<DB: DrawingBackend>(chart: &mut Chart2d<'_, DB>, g: &Group) -> Result<(), String> {
        if let Some(m) = g.mean {
            let yr = chart.y_range();
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(m, yr.start), (m, yr.end)],
                    8,
                    5,
                    g.color.stroke_width(2),
                ))
                .map_err(err)?;
        }
        Ok(())
    }

    fn draw_rows<DB: DrawingBackend>(&self, body: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let n = self.groups.len();
        let (_, h) = body.dim_in_pixel();
        // The bottom panel also holds the x axis' labels.
        let each = (f64::from(h.saturating_sub(X_LABELS - 24)) / n as f64).floor() as u32;
        let mut rest = body.clone();
        for (k, g) in self.groups.iter().enumerate() {
            let last = k + 1 == n;
            let (panel, below) = if last {
                (rest.clone(), rest.clone())
            } else {
                rest.split_vertically(each)
            };
            rest = below;
            let y_max = g.counts.iter().copied().max().unwrap_or(0);
            let mut chart = self.chart(&panel, y_max, last)?;
            chart
                .draw_series(
                    g.counts
                        .iter()
                        .enumerate()
                        .filter(|(_, c)| **c > 0)
                        .map(|(b, &c)| {
                            Rectangle::new(
                                [(self.bins.edge(b), 0.0), (self.bins.edge(b + 1), c as f64)],
                                g.color.mix(0.55).filled(),
                            )
                        }),
                )
                .map_err(err)?;
            chart
                .draw_series(
                    g.counts
                        .iter()
                        .enumerate()
                        .filter(|(_, c)| **c > 0)
                        .map(|(b, &c)| {
                            Rectangle::new(
                                [(self.bins.edge(b), 0.0), (self.bins.edge(b + 1), c as f64)],
                                g.color.stroke_width(1),
                            )
                        }),
                )
                .map_err(err)?;
            Self::mean_line(&mut chart, g)?;
            // Name and numbers in the panel's upper right.
            let plot = chart.plotting_area().strip_coord_spec();
            let (pw, _) = plot.dim_in_pixel();
            let x = pw as i32 - 10;
            let right = |size: u32, color: RGBColor| {
                (FONT, size)
                    .into_font()
                    .color(&color)
                    .pos(Pos::new(HPos::Right, VPos::Top))
            };
            plot.draw(&Text::new(g.name.clone(), (x, 6), right(17, BLACK)))
                .map_err(err)?;
            plot.draw(&Text::new(g.summary(), (x, 28), right(14, BLACK)))
                .map_err(err)?;
            if g.n == 0 {
                note(&mut chart, "no values")?;
            }
        }
        Ok(())
    }

    fn draw_overlay<DB: DrawingBackend>(
        &self,
        body: &DrawingArea<DB, Shift>,
    ) -> Result<(), String> {
        let y_max = self
            .groups
            .iter()
            .flat_map(|g| g.counts.iter().copied())
            .max()
            .unwrap_or(0);
        let mut chart = self.chart(body, y_max, true)?;
        for g in &self.groups {
            // The histogram's outline as a step line.
            let mut pts = vec![(self.bins.edge(0), 0.0)];
            for (b, &c) in g.counts.iter().enumerate() {
                pts.push((self.bins.edge(b), c as f64));
                pts.push((self.bins.edge(b + 1), c as f64));
            }
            pts.push((self.bins.edge(g.counts.len()), 0.0));
            chart
                .draw_series(LineSeries::new(pts, g.color.stroke_width(2)))
                .map_err(err)?;
            Self::mean_line(&mut chart, g)?;
            legend_line(
                &mut chart,
                &format!("{} ({})", g.name, g.summary()),
                g.color.stroke_width(2),
            )?;
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 13)
    }
}

impl Drawing for Histograms<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        _format: Format,
    ) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let title = if self.title.is_empty() {
            "histograms"
        } else {
            self.title
        };
        let body = root
            .titled(title, (FONT, 22).into_font().color(&BLACK))
            .map_err(err)?;
        if self.groups.len() > MAX_HISTOGRAM_ROWS {
            self.draw_overlay(&body)
        } else {
            self.draw_rows(&body)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_cover_the_values() {
        let v: Vec<f64> = (0..200).map(|k| 2.0 + 0.013 * f64::from(k)).collect();
        let b = Bins::for_values(&v).unwrap();
        assert!(b.edge(0) <= 2.0 && b.edge(b.count) > v[199], "{b:?}");
        assert!((2..=60).contains(&b.count), "{b:?}");
        for x in &v {
            let k = b.index(*x);
            assert!(b.edge(k) <= *x + 1e-9 && *x < b.edge(k + 1) + 1e-9);
        }
        // All equal, a single value, zero, none.
        for v in [vec![3.6; 10], vec![3.6], vec![0.0, 0.0], vec![]] {
            let b = Bins::for_values(&v).unwrap();
            assert!(b.count >= 1 && b.width > 0.0, "{v:?}: {b:?}");
            if let Some(x) = v.first() {
                let k = b.index(*x);
                assert!(b.edge(k) <= *x && *x < b.edge(k + 1), "{v:?}: {b:?}");
            }
            let r = b.x_range();
            assert!(r.end > r.start);
        }
        assert!(Bins::for_values(&[-1e308, 1e308]).is_err());
        assert!(Bins::for_values(&[1e-310, 3e-310]).is_ok());
    }

    #[test]
    fn nice_widths() {
        assert_eq!(nice_width(0.36), 0.5);
        assert_eq!(nice_width(1.0), 1.0);
        assert_eq!(nice_width(1.7), 2.0);
        assert_eq!(nice_width(2.2), 2.5);
        assert_eq!(nice_width(7.0), 10.0);
        assert!((nice_width(0.031) - 0.05).abs() < 1e-15);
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
