//! The episode figure, drawn by `beliefsteer run` (unless `--no-plot`): a top-down view of the
//! road with every vehicle's path and its footprints at five evenly spaced instants (the ego's
//! labelled with the time), above the speed profiles over time with those instants marked and
//! the moment the maneuver completed. The top panel has an equal aspect ratio (one metre is as
//! many pixels along x as along y); its height follows the shape of the scene within bounds, the
//! speed panel takes the rest. One file, PNG or SVG by its extension, written whole or not at
//! all. The paper's Fig. 1 (`fig1.rs`) reuses this figure's scene as its top panel.

use crate::PlotError;
use crate::panel::{
    Bounds, Chart2d, Drawing, EGO, FONT, Format, Grid, HUMAN, TRAFFIC, TimeAxes, X_LABELS,
    draw_legend, ensure_font, episode_title, equal_aspect, err, footprint, label_room,
    legend_areas, legend_line, legend_position, line, plot_dims, road_bounds, road_label_boxes,
    road_span, scene_height, time_chart, titled, top_down, vline, write_file,
};
use beliefsteer::episode::Trace;
use beliefsteer::episode::trace::TraceRow;
use beliefsteer::geometry::Vec2;
use beliefsteer::scenario::{Road, Scenario};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::ops::Range;
use std::path::Path;

/// Figure size in pixels.
pub const FIGURE_SIZE: (u32, u32) = (1400, 1000);

/// Footprints are drawn at this many evenly spaced instants (first and last row included).
const SNAPSHOTS: usize = 5;

/// The gap between the side of a road and the snapshot labels beside it (m).
const LABEL_GAP: f64 = 0.6;
/// Room kept in the scene beyond the anchors of the ego's snapshot labels (m).
const EGO_LABEL_ROOM: f64 = 2.4;
/// The same for the interacting human's (labelled in Fig. 1), whose short labels stack in the
/// gaps the ego's leave and take a little more.
const HUMAN_LABEL_ROOM: f64 = 3.4;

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
    write_file(&figure, FIGURE_SIZE, format, path).map_err(fail)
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

impl Track {
    /// The width of its lines: traffic thinner.
    fn width(&self) -> u32 {
        if self.color == TRAFFIC { 2 } else { 3 }
    }
}

/// Everything the figure shows, extracted from the trace.
pub(crate) struct Figure {
    /// The scenario's road.
    road: Road,
    title: String,
    ego: Track,
    /// Human 0 (the interacting driver) first, then traffic.
    humans: Vec<Track>,
    /// Snapshot instants (s).
    pub(crate) snap_times: Vec<f64>,
    /// The text beside the ego's footprint at each snapshot instant.
    pub(crate) snap_labels: Vec<String>,
    /// Whether the interacting human's footprints are labelled too (with the text of
    /// `snap_labels` up to its first space).
    pub(crate) label_humans: bool,
    t_range: (f64, f64),
    /// Time the maneuver completed and its verb, when it did.
    completed: Option<(f64, &'static str)>,
}

fn finite(p: &(f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite()
}

impl Figure {
    pub(crate) fn new(trace: &Trace, scenario: &Scenario) -> Self {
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
                .map(|&i| scenario.ego_rect(&rows[i].ego).corners())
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
                let state = |r: &TraceRow| r.humans.get(i).copied();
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
                        .map(|h| scenario.human_rect(lane, h.s).corners())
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

        let done = scenario.model.maneuver().done;
        let title = episode_title(trace, scenario);
        let completed = trace
            .summary
            .as_ref()
            .and_then(|s| s.metrics.time_to_complete)
            .map(|t| (t, done));
        Self {
            road: scenario.model.road(),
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

    /// The scene's bounding box in metres: every path and footprint, the road's view, room for
    /// each of the road's labels and for the snapshot labels beside the road.
    pub(crate) fn scene_bounds(&self) -> (Range<f64>, Range<f64>) {
        let mut b = Bounds::new();
        for t in self.tracks() {
            for &p in &t.path {
                b.add(p);
            }
            for c in t.snapshots.iter().flatten() {
                b.add((c.x, c.y));
            }
        }
        road_bounds(&self.road, &mut b);
        // The road as far as the scene reaches so far: the snapshot labels go beside it.
        let (xr, yr) = (b.x.0..b.x.1, b.y.0..b.y.1);
        for l in &self.road.labels {
            label_room(l, &mut b);
        }
        let ego_x = self.ego_along_x();
        for (c, _, human) in self.label_jobs() {
            if let Some(spot) = self.label_spot(c, human, ego_x, &xr, &yr) {
                let room = if human {
                    HUMAN_LABEL_ROOM
                } else {
                    EGO_LABEL_ROOM
                };
                b.add((
                    spot.anchor.0 + room * spot.out.0,
                    spot.anchor.1 + room * spot.out.1,
                ));
            }
        }
        let pad = 2.0;
        (b.x.0 - pad..b.x.1 + pad, b.y.0 - pad..b.y.1 + pad)
    }

    /// The footprints that get a snapshot label, with its text and whether it is the
    /// interacting human's: the ego's, and with `label_humans` the interacting human's (the
    /// text of `snap_labels` up to its first space).
    fn label_jobs(&self) -> Vec<(&[Vec2; 4], String, bool)> {
        let mut jobs: Vec<(&[Vec2; 4], String, bool)> = self
            .ego
            .snapshots
            .iter()
            .zip(self.snap_labels.iter().cloned())
            .map(|(c, text)| (c, text, false))
            .collect();
        if self.label_humans
            && let Some(h) = self.humans.first()
        {
            for (c, text) in h.snapshots.iter().zip(&self.snap_labels) {
                let short = text.split(' ').next().unwrap_or_default().to_string();
                jobs.push((c, short, true));
            }
        }
        jobs
    }

    /// Whether most of the ego's footprints point along x rather than y.
    fn ego_along_x(&self) -> bool {
        let (x, y) = self
            .ego
            .snapshots
            .iter()
            .filter_map(along_x)
            .fold((0, 0), |(x, y), a| if a { (x + 1, y) } else { (x, y + 1) });
        x >= y
    }

    /// Where the snapshot label of footprint `c` (the interacting human's when `human`) goes
    /// on a chart over `xr` x `yr`: beside the road it drives along ([`road_span`]), across its
    /// direction of travel, below a road along x and right of a road along y; the human's on
    /// the other side when it travels the way the ego does (`ego_along_x`), so that the two
    /// rows of labels stay apart. Off the road, beside the footprint itself. `None` for a
    /// footprint that is not finite.
    fn label_spot(
        &self,
        c: &[Vec2; 4],
        human: bool,
        ego_along_x: bool,
        xr: &Range<f64>,
        yr: &Range<f64>,
    ) -> Option<LabelSpot> {
        let centre = Vec2::new(
            0.25 * (c[0].x + c[1].x + c[2].x + c[3].x),
            0.25 * (c[0].y + c[1].y + c[2].y + c[3].y),
        );
        if !(centre.x.is_finite() && centre.y.is_finite()) {
            return None;
        }
        let ax = along_x(c)?;
        let (lo, hi) = road_span(&self.road, xr, yr, centre, ax).unwrap_or_else(|| {
            let across = c.iter().map(|p| if ax { p.y } else { p.x });
            across.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            })
        });
        let flip = human && ax == ego_along_x;
        Some(match (ax, flip) {
            (true, false) => LabelSpot {
                anchor: (centre.x, lo - LABEL_GAP),
                out: (0.0, -1.0),
                pos: Pos::new(HPos::Center, VPos::Top),
            },
            (true, true) => LabelSpot {
                anchor: (centre.x, hi + LABEL_GAP),
                out: (0.0, 1.0),
                pos: Pos::new(HPos::Center, VPos::Bottom),
            },
            (false, false) => LabelSpot {
                anchor: (hi + LABEL_GAP, centre.y),
                out: (1.0, 0.0),
                pos: Pos::new(HPos::Left, VPos::Center),
            },
            (false, true) => LabelSpot {
                anchor: (lo - LABEL_GAP, centre.y),
                out: (-1.0, 0.0),
                pos: Pos::new(HPos::Right, VPos::Center),
            },
        })
    }

    fn draw_figure<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let body = titled(root, &self.title, 24)?;
        let (xr, yr) = self.scene_bounds();
        // The top panel gets the height its scene needs at the scale set by its width, within
        // bounds; the speed panel takes the rest.
        let top_h = scene_height(body.dim_in_pixel(), &xr, &yr, (0.40, 0.62));
        let (top, bottom) = body.split_vertically(top_h);
        self.draw_scene(&top, xr, yr)?;
        self.draw_speeds(&bottom)
    }

    /// The top-down view of the scene `xr` x `yr` (widened to an equal aspect) on `area`.
    pub(crate) fn draw_scene<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        xr: Range<f64>,
        yr: Range<f64>,
    ) -> Result<(), String> {
        let (w, h) = area.dim_in_pixel();
        let (pw, ph) = plot_dims(w, h, X_LABELS, 0);
        let (xr, yr) = equal_aspect(xr, yr, pw, ph);
        let mut legend_points = Vec::new();
        let mut chart = top_down(
            area,
            &self.road,
            &xr,
            &yr,
            "y (m)",
            Grid::UnderRoad,
            &mut legend_points,
        )?;

        for track in self.tracks() {
            let pts: Vec<(f64, f64)> = track.path.iter().copied().filter(finite).collect();
            legend_points.extend(pts.iter().copied());
            line(&mut chart, pts, track.color.stroke_width(track.width()))?;
            let last = track.snapshots.len().saturating_sub(1).max(1) as f64;
            for (k, c) in track.snapshots.iter().enumerate() {
                // Later instants more opaque, so the direction of time reads at a glance.
                let alpha = 0.25 + 0.5 * k as f64 / last;
                legend_points.extend(c.iter().map(|p| (p.x, p.y)));
                footprint(&mut chart, c, track.color, alpha)?;
            }
        }
        self.draw_time_labels(&mut chart, area)?;

        self.legend_entries(&mut chart, true)?;
        let pos = legend_position(&legend_points, &xr, &yr, 0.34, 0.30);
        draw_legend(&mut chart, pos, 15, 10)
    }

    /// The snapshot labels ("t=… s") beside the road next to each of the ego's footprints (and,
    /// with `label_humans`, the short labels next to the interacting human's; where each goes:
    /// [`Self::label_spot`]), each moved further out until it overlaps no earlier label and none
    /// of the road's.
    fn draw_time_labels<DB: DrawingBackend>(
        &self,
        chart: &mut Chart2d<'_, DB>,
        area: &DrawingArea<DB, Shift>,
    ) -> Result<(), String> {
        // The road's labels are taken.
        let mut placed = road_label_boxes(chart, &self.road)?;
        let (xr, yr) = (chart.x_range(), chart.y_range());
        let ego_x = self.ego_along_x();
        // Pixels per metre, from a span wide enough to be exact to a pixel.
        let (px0, py0) = chart.backend_coord(&(0.0, 0.0));
        let (px1, py1) = chart.backend_coord(&(100.0, 100.0));
        let sx = f64::from(px1 - px0) / 100.0;
        let sy = f64::from(py1 - py0) / 100.0;
        if sx == 0.0 || sy == 0.0 {
            return Ok(());
        }
        for (c, text, human) in self.label_jobs() {
            let color = if human { HUMAN } else { EGO };
            let style = (FONT, 14).into_font().color(&color);
            let (tw, th) = area.estimate_text_size(&text, &style).map_err(err)?;
            let (tw, th) = (tw as i32, th as i32);
            let Some(LabelSpot { anchor, out, pos }) = self.label_spot(c, human, ego_x, &xr, &yr)
            else {
                continue;
            };
            // Further out, in pixels (y grows downwards), when the spot is taken.
            let step = if out.0 != 0.0 {
                ((tw + 8) * out.0.signum() as i32, 0)
            } else {
                (0, -(th + 2) * out.1.signum() as i32)
            };
            let base = chart.backend_coord(&anchor);
            let boxed = |(x, y): (i32, i32)| match (pos.h_pos, pos.v_pos) {
                (HPos::Left, _) => (x, y - th / 2, x + tw, y + th / 2),
                (HPos::Right, _) => (x - tw, y - th / 2, x, y + th / 2),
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
    /// view the road's shaded areas, such as the intersection's conflict zone), as series that
    /// draw nothing.
    fn legend_entries<DB: DrawingBackend>(
        &self,
        chart: &mut Chart2d<'_, DB>,
        scene: bool,
    ) -> Result<(), String> {
        for track in std::iter::once(&self.ego).chain(&self.humans) {
            let Some(label) = &track.label else { continue };
            legend_line(chart, label, track.color.stroke_width(track.width()))?;
        }
        if scene {
            legend_areas(chart, &self.road)?;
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
        let axes = TimeAxes {
            margin_top: 5,
            sci_y: false,
            ..TimeAxes::new("", "speed (m/s)", Some("time (s)"))
        };
        let mut chart = time_chart(area, xr.clone(), yr.clone(), &axes)?;

        let mut legend_points = Vec::new();
        if let Some((t, verb)) = self.completed {
            vline(&mut chart, t, (8, 6), BLACK.mix(0.6).stroke_width(1))?;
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
            line(&mut chart, pts, track.color.stroke_width(track.width()))?;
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
        draw_legend(&mut chart, pos, 15, 10)
    }
}

impl Drawing for Figure {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        _format: Format,
    ) -> Result<(), String> {
        self.draw_figure(root)
    }
}

/// Where a snapshot label goes ([`Figure::label_spot`]).
struct LabelSpot {
    /// Its anchor (m).
    anchor: (f64, f64),
    /// The unit direction, along x or y, in which it moves out when its spot is taken.
    out: (f64, f64),
    pos: Pos,
}

/// Whether a footprint (front-left, rear-left, rear-right, front-right) points more along x
/// than along y; `None` when it is not finite.
fn along_x(c: &[Vec2; 4]) -> Option<bool> {
    let dx = (c[0].x + c[3].x) - (c[1].x + c[2].x);
    let dy = (c[0].y + c[3].y) - (c[1].y + c[2].y);
    (dx.is_finite() && dy.is_finite()).then_some(dx.abs() >= dy.abs())
}

fn overlaps(a: (i32, i32, i32, i32), b: (i32, i32, i32, i32)) -> bool {
    a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3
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
        for kind in ScenarioKind::PAPER {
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
            // The road's labels and the legend entries of its areas.
            let road = scenario.model.road();
            let texts = road.labels.iter().map(|l| &l.text);
            for text in texts.chain(road.areas.iter().map(|a| &a.name)) {
                assert!(svg.contains(text.as_str()), "{kind}: {text:?} missing");
            }
            if kind == ScenarioKind::MERGE {
                assert!(svg.contains("ramp end") && svg.contains("merge point"));
                assert!(svg.contains("traffic"));
            } else {
                assert!(svg.contains("conflict zone"));
            }
        }
        let mut want: Vec<String> = ScenarioKind::PAPER
            .iter()
            .flat_map(|k| [format!("{k}.png"), format!("{k}.svg")])
            .collect();
        want.sort();
        assert_eq!(dir_names(dir.path()), want, "no temporary files left");
    }

    #[test]
    fn failures_leave_nothing_behind() {
        let dir = tempfile::tempdir().unwrap();
        let (trace, scenario) = episode(ScenarioKind::MERGE);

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
        let (trace, scenario) = episode(ScenarioKind::INTERSECTION);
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
        let (mut trace, scenario) = episode(ScenarioKind::MERGE);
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

    /// Writes the sample figures for a visual check:
    /// `cargo test -p beliefsteer-figures --lib write_sample_figures -- --ignored`.
    #[test]
    #[ignore]
    fn write_sample_figures() {
        for kind in ScenarioKind::PAPER {
            let (trace, scenario) = episode(kind);
            let p = std::env::temp_dir().join(format!("plot_{kind}.png"));
            render_episode(&trace, &scenario, &p).unwrap();
            eprintln!("wrote {}", p.display());
        }
    }
}
