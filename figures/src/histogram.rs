//! Histograms of a per-episode metric (time to merge or cross), one group per planner: stacked
//! panels on shared bins and a shared x axis, each with its group's n, mean and standard
//! deviation and the mean marked; beyond eight groups, their outlines overlaid in one panel.
//! The bin width follows the Freedman–Diaconis rule on the pooled values (Sturges' when their
//! interquartile range is zero), rounded to 1, 2, 2.5 or 5 times a power of ten, between 1 and
//! 60 bins.

use crate::PlotError;
use crate::panel::{
    Chart2d, Drawing, FONT, Format, TOP_MARGIN, X_LABELS, Y_LABELS, axis_tick, draw_legend, err,
    legend_line, line, note, planner_colors, refuse, titled, vline, write_pair,
};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::ops::Range;
use std::path::Path;

/// Size of [`render_histograms`]'s figure in pixels.
pub const HISTOGRAM_SIZE: (u32, u32) = (1200, 900);

/// Histograms of more groups than this are drawn as overlaid outlines in one panel.
const MAX_HISTOGRAM_ROWS: usize = 8;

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
            .margin(TOP_MARGIN)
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
            vline(chart, m, (8, 5), g.color.stroke_width(2))?;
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
            // The bars, filled, then their outlines.
            for style in [g.color.mix(0.55).filled(), g.color.stroke_width(1)] {
                chart
                    .draw_series(g.counts.iter().enumerate().filter(|(_, c)| **c > 0).map(
                        |(b, &c)| {
                            Rectangle::new(
                                [(self.bins.edge(b), 0.0), (self.bins.edge(b + 1), c as f64)],
                                style,
                            )
                        },
                    ))
                    .map_err(err)?;
            }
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
            line(&mut chart, pts, g.color.stroke_width(2))?;
            Self::mean_line(&mut chart, g)?;
            legend_line(
                &mut chart,
                &format!("{} ({})", g.name, g.summary()),
                g.color.stroke_width(2),
            )?;
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 13, 8)
    }
}

impl Drawing for Histograms<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        _format: Format,
    ) -> Result<(), String> {
        let title = if self.title.is_empty() {
            "histograms"
        } else {
            self.title
        };
        let body = titled(root, title, 22)?;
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
}
