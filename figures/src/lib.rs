//! beliefsteer's figures, drawn with plotters from recorded episodes and sweep results:
//!
//! - [`render_episode`] (`episode.rs`): one episode, the top-down view of the road with every
//!   vehicle's path and footprints above the speed profiles; one PNG or SVG file.
//! - [`render_fig1`] (`fig1.rs`, the paper's Fig. 1): trajectories with footprints at t1..t5,
//!   then the intent belief, the CVaR against its limit and the control effort over time.
//! - [`render_snapshot`] (`snapshot.rs`, Fig. 2): the scene at one step, with velocity arrows
//!   and the belief at that step.
//! - [`render_comparison`] (`comparison.rs`, Fig. 3): several planners from the same start, on
//!   one top-down view and in one speed panel each.
//! - [`render_histograms`] (`histogram.rs`): a per-episode metric per planner, on shared bins.
//! - [`render_heatmap`] and [`render_lines`] (`sweep.rs`): a sweep's metric over two keys, and
//!   against one key with intervals.
//!
//! All of them are drawn with one panel toolkit (`panel.rs`: colours, the road, footprints,
//! axes, legends, writing). No figure knows which scenario it draws: the road, its labels and
//! shaded areas, and the words for the maneuver are the data the scenario's model gives
//! (`beliefsteer::scenario::Road`, `Maneuver`), and the few layout choices that differ between
//! scenarios follow that data and the kind of conflict. Text is set in DejaVu Sans, embedded in
//! the binary (`assets/fonts/`, license alongside), so no system fonts are needed.
//!
//! A figure is written whole or not at all: it is drawn into temporary siblings of its paths
//! and renamed into place once complete (every figure but the episode's writes `{stem}.png` and
//! `{stem}.svg`, both or neither); on failure the temporary files are removed and old files stay
//! as they were. Non-finite values leave gaps; empty input is refused with a [`PlotError`] or
//! drawn as an empty panel with a note, never a panic.

mod comparison;
mod episode;
mod fig1;
mod histogram;
mod panel;
mod snapshot;
mod sweep;

pub use comparison::{COMPARISON_SIZE, render_comparison};
pub use episode::{FIGURE_SIZE, render_episode};
pub use fig1::{FIG1_SIZE, render_fig1};
pub use histogram::{HISTOGRAM_SIZE, render_histograms};
pub use snapshot::{render_snapshot, snapshot_size};
pub use sweep::{
    Heatmap, Line, LinePlot, LinePoint, SWEEP_FIGURE_SIZE, render_heatmap, render_lines,
};

/// Why a figure could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("cannot draw {path}: {message}")]
    Draw { path: String, message: String },
}
