//! Figures of a parameter sweep (`beliefsteer report`): a heatmap of one metric over two swept
//! keys, and a metric against one swept key (one line per group, with intervals). Both are
//! written as `{stem}.png` and `{stem}.svg`, both or neither.

use crate::PlotError;
use crate::panel::{Drawing, FONT, Format, err, refuse, write_pair};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// Size of both sweep figures in pixels.
pub const SWEEP_FIGURE_SIZE: (u32, u32) = (1100, 800);

/// A metric over a grid of two keys: `values[row][col]` for `y_labels[row]`, `x_labels[col]`
/// (`None` where the grid has no point).
#[derive(Debug, Clone, PartialEq)]
pub struct Heatmap {
    pub title: String,
    pub x_key: String,
    pub x_labels: Vec<String>,
    pub y_key: String,
    pub y_labels: Vec<String>,
    pub values: Vec<Vec<Option<f64>>>,
    /// How a cell's value is printed (`"{:.1}%"`-like: the renderer calls it).
    pub percent: bool,
    /// Whether larger is better (the colour scale runs from worse to better).
    pub higher_is_better: bool,
}

/// Draws a [`Heatmap`]: one cell per point, coloured on a scale from the smallest to the largest
/// value (light to dark towards "better"), each cell labelled with its value.
pub fn render_heatmap(map: &Heatmap, stem: &Path) -> Result<(), PlotError> {
    if map.x_labels.is_empty() || map.y_labels.is_empty() {
        return Err(refuse(
            stem,
            "a heatmap needs at least one value of each key",
        ));
    }
    if map.values.len() != map.y_labels.len()
        || map.values.iter().any(|r| r.len() != map.x_labels.len())
    {
        return Err(refuse(stem, "the heatmap's values do not match its labels"));
    }
    write_pair(map, SWEEP_FIGURE_SIZE, stem)
}

/// Interpolates a light-to-dark blue scale (t in [0, 1]).
fn scale_color(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let lerp = |a: f64, b: f64| (a + (b - a) * t).round() as u8;
    RGBColor(lerp(247.0, 8.0), lerp(251.0, 48.0), lerp(255.0, 107.0))
}

/// A percent axis's tick label for the fraction `y` on an axis spanning `span` (a fraction):
/// as many decimals as keep ten ticks apart (0 from a span of 10 points, 1 from 1 point, else
/// 2), so that a narrow axis does not print the same label at several ticks.
fn percent_tick(y: f64, span: f64) -> String {
    let points = 100.0 * span.abs();
    let decimals = if points >= 10.0 {
        0
    } else if points >= 1.0 {
        1
    } else {
        2
    };
    format!("{:.*}%", decimals, 100.0 * y)
}

fn cell_text(v: f64, percent: bool) -> String {
    if percent {
        format!("{:.1}%", 100.0 * v)
    } else if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

impl Drawing for Heatmap {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        _format: Format,
    ) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let finite: Vec<f64> = self
            .values
            .iter()
            .flatten()
            .flatten()
            .copied()
            .filter(|v| v.is_finite())
            .collect();
        let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let (nx, ny) = (self.x_labels.len(), self.y_labels.len());
        let xl = self.x_labels.clone();
        let yl = self.y_labels.clone();
        let range_note = if finite.is_empty() {
            "no values".to_string()
        } else {
            format!(
                "from {} to {} (darker is {})",
                cell_text(lo, self.percent),
                cell_text(hi, self.percent),
                if self.higher_is_better {
                    "higher"
                } else {
                    "lower"
                }
            )
        };
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!("{} · {range_note}", self.title),
                (FONT, 20).into_font().color(&BLACK),
            )
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(90)
            .build_cartesian_2d(0.0..nx as f64, 0.0..ny as f64)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(nx)
            .y_labels(ny)
            // The values are drawn at the cells' centres below, not at the mesh's ticks.
            .x_label_formatter(&|_| String::new())
            .y_label_formatter(&|_| String::new())
            .x_desc(self.x_key.as_str())
            .y_desc(self.y_key.as_str())
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 17))
            .draw()
            .map_err(err)?;
        // The keys' values under and beside the cells' centres.
        let label_style = (FONT, 16).into_font().color(&BLACK);
        for (c, l) in xl.iter().enumerate() {
            let (px, py) = chart.backend_coord(&(c as f64 + 0.5, 0.0));
            root.draw(&Text::new(
                l.clone(),
                (px, py + 8),
                label_style.pos(Pos::new(HPos::Center, VPos::Top)),
            ))
            .map_err(err)?;
        }
        for (r, l) in yl.iter().enumerate() {
            let (px, py) = chart.backend_coord(&(0.0, r as f64 + 0.5));
            root.draw(&Text::new(
                l.clone(),
                (px - 8, py),
                label_style.pos(Pos::new(HPos::Right, VPos::Center)),
            ))
            .map_err(err)?;
        }
        let span = (hi - lo).max(1e-12);
        for (r, row) in self.values.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                let (x0, y0) = (c as f64, r as f64);
                let rect = [(x0, y0), (x0 + 1.0, y0 + 1.0)];
                match v.filter(|v| v.is_finite()) {
                    Some(v) => {
                        let mut t = (v - lo) / span;
                        if !self.higher_is_better {
                            t = 1.0 - t;
                        }
                        if finite.len() == 1 || hi == lo {
                            t = 0.5;
                        }
                        let fill = scale_color(t);
                        chart
                            .draw_series(std::iter::once(Rectangle::new(rect, fill.filled())))
                            .map_err(err)?;
                        let ink = if t > 0.55 { WHITE } else { BLACK };
                        let style = (FONT, 18)
                            .into_font()
                            .color(&ink)
                            .pos(Pos::new(HPos::Center, VPos::Center));
                        chart
                            .draw_series(std::iter::once(Text::new(
                                cell_text(v, self.percent),
                                (x0 + 0.5, y0 + 0.5),
                                style,
                            )))
                            .map_err(err)?;
                    }
                    None => {
                        chart
                            .draw_series(std::iter::once(Rectangle::new(
                                rect,
                                RGBColor(235, 235, 235).filled(),
                            )))
                            .map_err(err)?;
                    }
                }
                chart
                    .draw_series(std::iter::once(Rectangle::new(rect, WHITE.stroke_width(2))))
                    .map_err(err)?;
            }
        }
        root.present().map_err(err)?;
        Ok(())
    }
}

/// A point of a [`Line`]: x, y and, when known, an interval around y.
pub type LinePoint = (f64, f64, Option<(f64, f64)>);

/// One line of a [`LinePlot`].
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    pub name: String,
    pub points: Vec<LinePoint>,
}

/// A metric against one swept key, one line per group.
#[derive(Debug, Clone, PartialEq)]
pub struct LinePlot {
    pub title: String,
    pub x_key: String,
    pub y_label: String,
    pub lines: Vec<Line>,
    /// Values are fractions shown as percentages.
    pub percent: bool,
}

/// Draws a [`LinePlot`] (intervals as error bars).
pub fn render_lines(plot: &LinePlot, stem: &Path) -> Result<(), PlotError> {
    let finite = plot
        .lines
        .iter()
        .flat_map(|l| l.points.iter())
        .any(|(x, y, _)| x.is_finite() && y.is_finite());
    if !finite {
        return Err(refuse(stem, "no finite points to draw"));
    }
    write_pair(plot, SWEEP_FIGURE_SIZE, stem)
}

const LINE_COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(140, 86, 75),
];

impl Drawing for LinePlot {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        _format: Format,
    ) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let pts = || {
            self.lines
                .iter()
                .flat_map(|l| l.points.iter())
                .filter(|(x, y, _)| x.is_finite() && y.is_finite())
        };
        let xs: Vec<f64> = pts().map(|p| p.0).collect();
        let mut ys: Vec<f64> = pts().map(|p| p.1).collect();
        ys.extend(pts().filter_map(|p| p.2).flat_map(|(a, b)| [a, b]));
        let (x0, x1) = xs
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        let (y0, y1) = ys
            .iter()
            .filter(|y| y.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| {
                (a.min(y), b.max(y))
            });
        let pad_x = ((x1 - x0) * 0.05).max(1e-3);
        let pad_y = ((y1 - y0) * 0.1).max(1e-3);
        let span = (y1 - y0) + 2.0 * pad_y;
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, (FONT, 20).into_font().color(&BLACK))
            .margin(20)
            .x_label_area_size(55)
            .y_label_area_size(80)
            .build_cartesian_2d(x0 - pad_x..x1 + pad_x, y0 - pad_y..y1 + pad_y)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(self.x_key.as_str())
            .y_desc(self.y_label.as_str())
            .y_label_formatter(&|y| {
                if self.percent {
                    percent_tick(*y, span)
                } else {
                    format!("{y:.2}")
                }
            })
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 17))
            .draw()
            .map_err(err)?;
        for (k, line) in self.lines.iter().enumerate() {
            let color = LINE_COLORS[k % LINE_COLORS.len()];
            let mut points: Vec<(f64, f64)> = line
                .points
                .iter()
                .filter(|(x, y, _)| x.is_finite() && y.is_finite())
                .map(|(x, y, _)| (*x, *y))
                .collect();
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            chart
                .draw_series(LineSeries::new(points.clone(), color.stroke_width(3)))
                .map_err(err)?
                .label(line.name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
                });
            chart
                .draw_series(points.iter().map(|&p| Circle::new(p, 5, color.filled())))
                .map_err(err)?;
            for (x, _, ci) in &line.points {
                if let Some((a, b)) = ci.filter(|(a, b)| a.is_finite() && b.is_finite()) {
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            vec![(*x, a), (*x, b)],
                            color.stroke_width(2),
                        )))
                        .map_err(err)?;
                }
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .label_font((FONT, 16))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::percent_tick;

    #[test]
    fn percent_ticks_keep_as_many_decimals_as_the_span_needs() {
        // A 95 to 101% axis (the 500-trial merge sweep's): ticks 0.5 points apart stay distinct.
        assert_eq!(percent_tick(0.985, 0.06), "98.5%");
        assert_eq!(percent_tick(0.99, 0.06), "99.0%");
        assert_eq!(percent_tick(0.5, 0.8), "50%");
        assert_eq!(percent_tick(0.9925, 0.005), "99.25%");
    }
}
