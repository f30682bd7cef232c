//! The paper's Fig. 1: one episode (normally `ours` in the lane merge) as the top-down
//! trajectories with the ego's and the interacting human's footprints at five instants t1..t5,
//! then three panels over time with those instants marked: the intent belief as a stacked area
//! of the trace's `pi_*` diagnostics, the tail risk (the CVaR of the mixed plan,
//! `cvar_mixed_max`) against the planner's limit J̄, and the control effort |a_s|, |a_d|.
//! Steps without a diagnostic leave gaps; a planner that records none gets a note instead.

use crate::PlotError;
use crate::episode::Figure;
use crate::panel::{
    Chart2d, Drawing, EGO, FONT, Format, TimeAxes, belief_at, broken_line, dashed, diagnostic,
    diagnostic_index, draw_legend, ensure_font, episode_title, err, finite_max, intent_color,
    intents, legend_box, legend_line, note, refuse, scene_height, tick, time_chart, time_range,
    titled, vline, write_pair,
};
use beliefsteer::episode::Trace;
use beliefsteer::scenario::Scenario;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::ops::Range;
use std::path::Path;

/// Size of [`render_fig1`]'s figure in pixels.
pub const FIG1_SIZE: (u32, u32) = (1400, 1800);

/// The colour of the lateral control |a_d|.
const A_D: RGBColor = RGBColor(255, 127, 14);
/// The colour of the marks at the instants t1..t5.
const MARK: RGBColor = RGBColor(90, 90, 90);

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

struct Fig1 {
    scene: Figure,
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

impl Fig1 {
    fn new(trace: &Trace, scenario: &Scenario) -> Self {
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
        let axes = TimeAxes::new(&caption, "π", None);
        let mut chart = time_chart(area, self.t_range.clone(), 0.0..1.1, &axes)?;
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
            draw_legend(&mut chart, pos, 14, 8)?;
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
        let axes = TimeAxes::new("tail risk: CVaR of the mixed plan per step", "CVaR", None);
        let mut chart = time_chart(area, self.t_range.clone(), bottom..y_top, &axes)?;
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
                draw_legend(&mut chart, pos, 14, 8)?;
            }
            None => note(
                &mut chart,
                &format!("no CVaR: {} records no cvar_mixed_max", self.planner),
            )?,
        }
        time_marks(&mut chart, &self.snap_times, None)?;
        // The limit over the curve, so that a curve riding on it shows through the dashes.
        dashed(
            &mut chart,
            vec![(x0, limit), (x1, limit)],
            (12, 8),
            BLACK.mix(0.75).stroke_width(2),
        )?;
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
        let axes = TimeAxes::new(
            "control effort: applied path-frame control",
            "|control| (m/s²)",
            Some("time (s)"),
        );
        let mut chart = time_chart(
            area,
            self.t_range.clone(),
            0.0..(1.15 * top).max(0.5),
            &axes,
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
        draw_legend(&mut chart, pos, 14, 8)
    }
}

impl Drawing for Fig1 {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        format: Format,
    ) -> Result<(), String> {
        let body = titled(root, &self.title, 22)?;
        // With room for the labels of the human's footprints too (`label_humans`).
        let (xr, yr) = self.scene.scene_bounds();
        let top_h = scene_height(body.dim_in_pixel(), &xr, &yr, (0.16, 0.42));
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
        vline(chart, t, (6, 5), MARK.mix(0.7).stroke_width(1))?;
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
