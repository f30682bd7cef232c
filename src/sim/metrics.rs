//! Per-episode metrics (the rows of the paper's Tables I and II).
//!
//! With `N` steps of `dt`, applied longitudinal accelerations `a_k` and yaw rates `w_k`
//! (k = 0..N-1), ego speeds `v_k` at the start of each step, and gaps `g_k` at every recorded
//! state (k = 0..N, the initial and final states included):
//!
//! * success: the maneuver completed with no collision in the whole episode;
//! * time to merge / cross: the first instant the scenario's completion test held (s);
//! * gap to vehicle: `min_k g_k`, the minimum gap to the interacting vehicle (m), over the
//!   states where the scenario defines it (`None` if it never does);
//! * velocity: `(1/N) sum_k v_k` (m/s);
//! * longitudinal jerk: `(1/(N-1)) sum_{k>=1} |a_k - a_{k-1}| / dt` (m/s^3);
//! * angular jerk: `(1/(N-2)) sum_{k>=2} |w_k - 2 w_{k-1} + w_{k-2}| / dt^2` (rad/s^3);
//! * planner time per step: mean and maximum wall time of `Planner::plan` (ms).
//!
//! Jerks are taken from the commands the unicycle actually applied (after the actuator limits),
//! so a planner cannot look smooth by asking for the impossible.

use serde::{Deserialize, Serialize};

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Completed, and no collision through the settle time.
    Success,
    /// The ego's footprint overlapped a human's.
    Collision,
    /// The scenario's geometric failure ([`crate::scenario::ScenarioModel::failed`]): in the
    /// merge, the ego reached the end of the ramp unmerged.
    RampEnd,
    /// The time limit passed before completion.
    TimeLimit,
}

impl Outcome {
    pub fn name(self) -> &'static str {
        match self {
            Self::Success => "success",
            Self::Collision => "collision",
            Self::RampEnd => "ramp_end",
            Self::TimeLimit => "time_limit",
        }
    }
}

/// The metrics of one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    pub success: bool,
    pub outcome: Outcome,
    /// Time to merge or cross (s); `None` when the maneuver never completed.
    pub time_to_complete: Option<f64>,
    /// Minimum gap to the interacting vehicle (m); `None` when it was never defined.
    pub min_gap: Option<f64>,
    /// Mean ego speed (m/s).
    pub mean_velocity: f64,
    /// Mean absolute longitudinal jerk (m/s^3).
    pub mean_abs_long_jerk: f64,
    /// Mean absolute angular jerk (rad/s^3).
    pub mean_abs_angular_jerk: f64,
    /// Mean planner wall time per step (ms).
    pub planner_ms_mean: f64,
    /// Largest planner wall time of a step (ms).
    pub planner_ms_max: f64,
    /// Steps simulated.
    pub steps: u32,
    /// Steps on which the planner fell back to a safe action.
    pub fallback_steps: u32,
    /// Episode duration (s).
    pub duration: f64,
    /// The scenario's own metric columns, (name, value), in the scenario's order (none for the
    /// merge and the intersection).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub scenario: Vec<(String, f64)>,
}

/// Accumulates the metrics step by step (no trace needed).
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    dt: f64,
    steps: u32,
    sum_v: f64,
    min_gap: Option<f64>,
    accel_prev: Option<f64>,
    yaw_prev: [Option<f64>; 2],
    sum_long_jerk: f64,
    n_long_jerk: u32,
    sum_ang_jerk: f64,
    n_ang_jerk: u32,
    planner_sum: f64,
    planner_max: f64,
    fallback_steps: u32,
}

impl MetricsAccumulator {
    /// Starts with the gap of the initial state.
    pub fn new(dt: f64, initial_gap: Option<f64>) -> Self {
        Self {
            dt,
            steps: 0,
            sum_v: 0.0,
            min_gap: initial_gap,
            accel_prev: None,
            yaw_prev: [None, None],
            sum_long_jerk: 0.0,
            n_long_jerk: 0,
            sum_ang_jerk: 0.0,
            n_ang_jerk: 0,
            planner_sum: 0.0,
            planner_max: 0.0,
            fallback_steps: 0,
        }
    }

    /// One step: speed at its start, the applied acceleration and yaw rate, the gap after it,
    /// the planner's wall time (s) and whether the planner fell back.
    pub fn add_step(
        &mut self,
        speed: f64,
        accel: f64,
        yaw_rate: f64,
        gap_after: Option<f64>,
        planner_seconds: f64,
        fallback: bool,
    ) {
        self.steps += 1;
        self.sum_v += speed;
        self.min_gap = match (self.min_gap, gap_after) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        if let Some(a0) = self.accel_prev {
            self.sum_long_jerk += (accel - a0).abs() / self.dt;
            self.n_long_jerk += 1;
        }
        self.accel_prev = Some(accel);
        if let [Some(w2), Some(w1)] = self.yaw_prev {
            self.sum_ang_jerk += (yaw_rate - 2.0 * w1 + w2).abs() / (self.dt * self.dt);
            self.n_ang_jerk += 1;
        }
        self.yaw_prev = [self.yaw_prev[1], Some(yaw_rate)];
        self.planner_sum += planner_seconds;
        self.planner_max = self.planner_max.max(planner_seconds);
        if fallback {
            self.fallback_steps += 1;
        }
    }

    pub fn finish(&self, outcome: Outcome, time_to_complete: Option<f64>) -> EpisodeMetrics {
        let mean = |sum: f64, n: u32| if n > 0 { sum / f64::from(n) } else { 0.0 };
        EpisodeMetrics {
            success: outcome == Outcome::Success,
            outcome,
            time_to_complete,
            min_gap: self.min_gap,
            mean_velocity: mean(self.sum_v, self.steps),
            mean_abs_long_jerk: mean(self.sum_long_jerk, self.n_long_jerk),
            mean_abs_angular_jerk: mean(self.sum_ang_jerk, self.n_ang_jerk),
            planner_ms_mean: 1e3 * mean(self.planner_sum, self.steps),
            planner_ms_max: 1e3 * self.planner_max,
            steps: self.steps,
            fallback_steps: self.fallback_steps,
            duration: f64::from(self.steps) * self.dt,
            scenario: Vec::new(),
        }
    }
}
