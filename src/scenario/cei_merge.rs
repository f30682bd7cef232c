//! The symmetric merge of the CEI model's reference experiment (tud-hri's
//! simple-merging-experiment, `SymmetricMergingTrack`), scenario `cei-merge`
//! (`experiments/cei_merge.toml`): its track, its exact collision bounds, their straight-line
//! approximation that the CEI agent reads, the scenario's model ([`CeiMerge`]: the ego on the
//! left lane, the human, a CEI agent, on the right), and a run of two CEI agents against each
//! other by the original's own simulation loop ([`run_pair`]), which the reference test
//! compares with the original's runs.
//!
//! **The scenario.** The ego is a point mass on its lane (the lateral control is ignored), with
//! the same dynamics as the human ([`PointMass`]: command acceleration within the file's
//! `ego.accel_min`/`accel_max`, less the resistance), at the file's step (0.05 s). Collisions are
//! the exact bounds below (the ego as the left car). A run is complete when either car reaches
//! the finish (d = 100); the time to complete is that instant. Its own metric columns: which car
//! reached the merge point first (`ego_first`, `human_first`: 1 or 0, both 0 for neither), when
//! each did (`ego_merge_time`, `human_merge_time`, interpolated between steps; NaN if never),
//! the headway `d_first - d_second` at the first arrival (`merge_headway`), each car's minimum,
//! maximum and final speed, the minimum distance between the cars' centres, and each car's
//! replans (`human_replans`; `ego_replans`, the steps on which the ego's planner reported a
//! replan through its `replanned` diagnostic, as `cei` does; NaN for planners that replan at
//! every step). To the ego's planners the conflict is a shared lane (both travelled distances on one axis) with the lane
//! line at the ego's own lateral position, so that the lane-sharing cost and pressure apply all
//! the way (a one-dimensional ego cannot move laterally; planners' lateral controls are ignored).
//!
//! **Track.** Two straight approach lanes of `section` = 50 m start `spacing` = 25 m apart, at
//! (-12.5, 0) (left) and (+12.5, 0) (right), and meet at the merge point (0, sqrt(50^2 - 12.5^2))
//! = (0, 48.4123); a shared straight of 50 m runs on along x = 0. A car's state is its travelled
//! distance d along its lane: the merge point at d = 50, the finish at d = 100. The approach
//! lanes lean `b = asin(12.5 / 50)` from the vertical.
//!
//! **Exact collision bounds** ([`Track::exact_bounds`]): for the left car at d1, the interval of
//! the right car's d2 in which the two 4.5 x 1.8 m footprints overlap, by the original's
//! construction: the left car's footprint (leaning with its lane before the merge point) is
//! intersected with the right car's swept areas (its approach strip and the shared straight,
//! each extended by half a length past its ends), and every vertex of the intersection is
//! projected onto the right car's route, plus and minus half a length. The track is mirror
//! symmetric, so the same bounds serve either car as the first.
//!
//! **The driver's approximation** ([`Track::collision_bounds`]): below `upper_threshold` =
//! `50 - (W/2) / tan b - L/2` no overlap is possible; the upper bound is the least-squares line
//! through the exact upper bounds at d1 = 44.3, 44.4, ..., 99.9, the lower bound the line
//! through the exact lower bounds beyond `lower_threshold` = `50 - (W/2) / tan b + L/2`, and a
//! constant (the exact lower bound just before it) below.
//!
//! **The run** ([`run_pair`]) follows the original's loop: at every step of 0.05 s both drivers
//! decide from the state at its start (each sees the other's travelled distance, speed and net
//! acceleration), then both cars move by the point-mass dynamics; a car whose 2-D position
//! reaches the finish line (y of the end point) finishes the run, and an overlap of the exact
//! bounds ends it as a collision (which overrides a finish in the same step); after 30 s (601
//! steps) the time ran out.

use super::config::{Checker, Common, Interval};
use super::road::{Anchor, LineStyle, Road, RoadLabel};
use super::{
    HumanRole, HumanStart, HumanView, InitialCondition, Interaction, Maneuver, ScenarioMetric,
    ScenarioModel, ScenarioType,
};
use crate::config::FieldError;
use crate::geometry::{Vec2, clip_convex};
use crate::human::cei::{
    CeiAgent, CeiAgentParams, CeiConflict, CollisionBounds, ConflictBounds, OtherCar, PointMass,
};
use crate::human::{CeiDecision, Driver, HumanType};
use crate::rng::CounterRng;
use crate::vehicle::{
    Bend, EgoLimits, EgoState, Footprint, HumanState, Lane, PathControl, PathFrame, PathState,
    UnicycleCommand,
};
use serde::Deserialize;
use std::sync::Arc;

/// The symmetric merge in the registry.
pub const TYPE: ScenarioType = ScenarioType {
    name: "cei-merge",
    about: "The CEI model's symmetric merge: two point masses, the human a CEI agent",
    file_name: "experiments/cei_merge.toml",
    file: include_str!("../../experiments/cei_merge.toml"),
    load,
};

/// `[track]`
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackConfig {
    pub section: f64,
    pub spacing: f64,
}

/// `[dynamics]`: both cars' point-mass model.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsConfig {
    pub max_accel: f64,
    pub quadratic: f64,
    pub constant: f64,
}

/// `[initial]`: exact (degenerate ranges) or sampled starts.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialConfig {
    pub ego_d: Interval,
    pub ego_speed: Interval,
    pub human_d: Interval,
    pub human_speed: Interval,
}

/// `[driver]`: the human's CEI agent.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriverConfig {
    /// The label its records carry.
    #[serde(rename = "type")]
    pub label: HumanType,
    pub risk_lower: f64,
    pub risk_upper: f64,
    /// Its preferred speed (m/s); its initial speed when left out.
    #[serde(default)]
    pub preferred_speed: Option<f64>,
}

/// The symmetric merge's own sections.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CeiMergeConfig {
    pub track: TrackConfig,
    pub dynamics: DynamicsConfig,
    pub initial: InitialConfig,
    pub driver: DriverConfig,
}

fn load(table: toml::Table, common: &Common) -> Result<Arc<dyn ScenarioModel>, FieldError> {
    let config: CeiMergeConfig = crate::config::deserialize(toml::Value::Table(table))?;
    let c = Checker;
    let t = &config.track;
    c.check(
        "track.section",
        t.section,
        t.section >= 20.0 && t.section <= 1000.0,
        "must be in [20, 1000] m",
    )?;
    c.check(
        "track.spacing",
        t.spacing,
        t.spacing > 2.0 * common.vehicle.width && t.spacing < 2.0 * t.section,
        "must exceed two vehicle widths and be less than 2 track.section",
    )?;
    let m = &config.dynamics;
    c.check(
        "dynamics.max_accel",
        m.max_accel,
        m.max_accel > 0.0 && m.max_accel <= 20.0,
        "must be in (0, 20] m/s^2",
    )?;
    c.check(
        "dynamics.quadratic",
        m.quadratic,
        (0.0..=1.0).contains(&m.quadratic),
        "must be in [0, 1] 1/m",
    )?;
    c.check(
        "dynamics.constant",
        m.constant,
        (0.0..m.max_accel).contains(&m.constant),
        "must be in [0, dynamics.max_accel) m/s^2",
    )?;
    let i = &config.initial;
    let end = 2.0 * t.section;
    c.range("initial.ego_d", i.ego_d, 0.0, end, "m (within the track)")?;
    c.range(
        "initial.human_d",
        i.human_d,
        0.0,
        end,
        "m (within the track)",
    )?;
    c.range(
        "initial.ego_speed",
        i.ego_speed,
        0.0,
        common.ego.speed_max,
        "m/s (at most ego.speed_max)",
    )?;
    c.range("initial.human_speed", i.human_speed, 0.0, 70.0, "m/s")?;
    let d = &config.driver;
    super::config::check_risk_bounds("driver", d.risk_lower, d.risk_upper)?;
    if let Some(v) = d.preferred_speed {
        c.check(
            "driver.preferred_speed",
            v,
            (0.0..=70.0).contains(&v),
            "must be in [0, 70] m/s",
        )?;
    }
    let model = CeiMerge::new(config, common);
    // No start in the ranges may overlap: the overlap interval grows with d, so the corners of
    // the ranges decide.
    for de in [i.ego_d.lo, i.ego_d.hi] {
        for dh in [i.human_d.lo, i.human_d.hi] {
            if model.overlap(de, dh) {
                return Err(FieldError::new(
                    "initial",
                    format!("ego_d = {de}, human_d = {dh}"),
                    "starts where the cars do not overlap",
                ));
            }
        }
    }
    Ok(Arc::new(model))
}

/// The symmetric merge's model (module docs).
#[derive(Debug, Clone)]
pub struct CeiMerge {
    pub config: CeiMergeConfig,
    pub track: Track,
    pub vehicle: PointMass,
    pub bounds: CollisionBounds,
    pub dt: f64,
    pub ego_path: PathFrame,
    pub human_lane: Lane,
}

impl CeiMerge {
    pub fn new(config: CeiMergeConfig, common: &Common) -> Self {
        let track = Track {
            section: config.track.section,
            spacing: config.track.spacing,
            length: common.vehicle.length,
            width: common.vehicle.width,
        };
        let bend = Some(Bend {
            at: track.section,
            heading: std::f64::consts::FRAC_PI_2,
        });
        let ego_path = PathFrame {
            origin: track.position(Side::Left, 0.0),
            heading: track.heading(Side::Left, 0.0),
            bend,
        };
        let human_lane = Lane {
            origin: track.position(Side::Right, 0.0),
            heading: track.heading(Side::Right, 0.0),
            bend,
        };
        let m = config.dynamics;
        Self {
            bounds: track.collision_bounds(),
            vehicle: PointMass {
                max_accel: m.max_accel,
                quadratic: m.quadratic,
                constant: m.constant,
            },
            dt: common.sim.dt,
            config,
            track,
            ego_path,
            human_lane,
        }
    }

    /// Whether the ego at `de` and the human at `dh` overlap (the exact bounds).
    pub fn overlap(&self, de: f64, dh: f64) -> bool {
        self.track
            .exact_bounds(de)
            .is_some_and(|(lo, hi)| lo <= dh && dh <= hi)
    }
}

impl ScenarioModel for CeiMerge {
    fn name(&self) -> &str {
        TYPE.name
    }

    fn maneuver(&self) -> Maneuver {
        Maneuver {
            verb: "finish",
            done: "finished",
        }
    }

    fn ego_path(&self) -> PathFrame {
        self.ego_path
    }

    /// The point mass: the command clamped to the ego's limits, less the resistance.
    fn step_ego(
        &self,
        ego: &EgoState,
        nu: &PathControl,
        dt: f64,
        limits: &EgoLimits,
    ) -> (EgoState, UnicycleCommand) {
        let d = self.ego_path.path_state(ego).s;
        let a = nu.a_s.clamp(limits.accel_min, limits.accel_max);
        let (d1, v1) = self.vehicle.step(d, ego.v, a, dt);
        let p = self.ego_path.to_world(d1, 0.0);
        let next = EgoState {
            x: p.x,
            y: p.y,
            heading: self.ego_path.heading_at(d1),
            v: v1,
        };
        (
            next,
            UnicycleCommand {
                accel: a,
                yaw_rate: 0.0,
            },
        )
    }

    fn step_human(&self, state: &HumanState, accel: f64, dt: f64) -> HumanState {
        let (s, v) = self.vehicle.step(state.s, state.v, accel, dt);
        HumanState { s, v }
    }

    fn net_acceleration(&self, command: f64, v: f64) -> f64 {
        self.vehicle.net(command, v)
    }

    fn cei_conflict(&self) -> Option<CeiConflict> {
        Some(CeiConflict {
            bounds: ConflictBounds::Joined(self.bounds),
            vehicle: self.vehicle,
            dt: self.dt,
            entry: None,
        })
    }

    /// The track is symmetric: the ego sees the conflict as the human does.
    fn ego_cei_conflict(&self) -> Option<CeiConflict> {
        self.cei_conflict()
    }

    fn initial_condition(&self, _common: &Common, rng: &mut CounterRng) -> InitialCondition {
        let i = &self.config.initial;
        let de = rng.uniform_in(i.ego_d.lo, i.ego_d.hi);
        let ve = rng.uniform_in(i.ego_speed.lo, i.ego_speed.hi);
        let dh = rng.uniform_in(i.human_d.lo, i.human_d.hi);
        let vh = rng.uniform_in(i.human_speed.lo, i.human_speed.hi);
        let p = self.ego_path.to_world(de, 0.0);
        InitialCondition {
            ego: EgoState {
                x: p.x,
                y: p.y,
                heading: self.ego_path.heading_at(de),
                v: ve,
            },
            human_type: self.config.driver.label,
            humans: vec![HumanStart {
                lane: self.human_lane,
                state: HumanState { s: dh, v: vh },
                role: HumanRole::Interacting,
            }],
        }
    }

    fn driver(&self, _common: &Common, start: &HumanStart, _human_type: HumanType) -> Driver {
        let d = &self.config.driver;
        let conflict = self.cei_conflict().expect("cei-merge has a conflict");
        let p = CeiAgentParams::in_conflict(
            d.risk_lower,
            d.risk_upper,
            d.preferred_speed.unwrap_or(start.state.v),
            &conflict,
        );
        Driver::Cei {
            agent: Box::new(CeiAgent::new(p)),
            follow: None,
        }
    }

    /// The CEI agent sees the ego's travelled distance and speed.
    fn human_view(&self, ego: &EgoState, xi: &PathState) -> HumanView {
        HumanView {
            d: xi.s,
            v: ego.v,
            lateral: None,
            ego_in_lane: false,
        }
    }

    fn collides(&self, _footprint: &Footprint, ego: &EgoState, _lane: &Lane, s: f64) -> bool {
        self.overlap(self.ego_path.path_state(ego).s, s)
    }

    fn gap(&self, footprint: &Footprint, ego: &EgoState, lane: &Lane, s: f64) -> Option<f64> {
        Some(super::ego_rect(footprint, ego).distance(&super::human_rect(footprint, lane, s)))
    }

    fn completed(
        &self,
        _footprint: &Footprint,
        ego: &EgoState,
        humans: &[(Lane, HumanState)],
    ) -> bool {
        let end = 2.0 * self.track.section;
        self.ego_path.path_state(ego).s >= end || humans.iter().any(|(_, h)| h.s >= end)
    }

    fn interaction(&self) -> Interaction {
        Interaction::Merge {
            line_d: 0.0,
            ramp_end: f64::INFINITY,
        }
    }

    /// The two approach strips and the shared straight (4 m wide, the original's track), the
    /// merge point marked.
    fn road(&self) -> Road {
        let t = &self.track;
        let half = 2.0;
        let strip = |a: Vec2, b: Vec2| {
            let dir = (b - a) * (1.0 / (b - a).norm());
            let n = dir.perp() * half;
            vec![a - n, a + n, b + n, b - n]
        };
        let m = t.position(Side::Left, t.section);
        let end = t.position(Side::Left, 2.0 * t.section);
        let (l0, r0) = (t.position(Side::Left, 0.0), t.position(Side::Right, 0.0));
        Road {
            lane_width: 2.0 * half,
            view: (Vec2::new(l0.x - half, 0.0), Vec2::new(r0.x + half, end.y)),
            surfaces: vec![strip(l0, m), strip(r0, m), strip(m, end)],
            areas: Vec::new(),
            lines: vec![
                Road::line((-half, m.y), (half, m.y), LineStyle::Reference),
                Road::line((-half, end.y), (half, end.y), LineStyle::Barrier),
            ],
            labels: vec![RoadLabel {
                text: "merge point".into(),
                at: Vec2::new(half + 0.4, m.y),
                anchor: Anchor::Left,
                style: LineStyle::Reference,
            }],
        }
    }

    fn metrics(&self) -> Vec<Box<dyn ScenarioMetric>> {
        vec![Box::new(MergeOrder::new(self))]
    }
}

/// The symmetric merge's own columns (module docs).
#[derive(Debug)]
struct MergeOrder {
    path: PathFrame,
    track: Track,
    last: Option<(f64, f64, f64)>,
    merge_time: [Option<f64>; 2],
    first: Option<usize>,
    headway: f64,
    v_min: [f64; 2],
    v_max: [f64; 2],
    v_final: [f64; 2],
    min_centre: f64,
    human_replans: u32,
    /// Steps on which the ego's planner reported a replan (its `replanned` diagnostic); `None`
    /// for planners without one (they replan at every step).
    ego_replans: Option<u32>,
}

impl MergeOrder {
    fn new(m: &CeiMerge) -> Self {
        Self {
            path: m.ego_path,
            track: m.track,
            last: None,
            merge_time: [None, None],
            first: None,
            headway: f64::NAN,
            v_min: [f64::INFINITY; 2],
            v_max: [f64::NEG_INFINITY; 2],
            v_final: [f64::NAN; 2],
            min_centre: f64::INFINITY,
            human_replans: 0,
            ego_replans: None,
        }
    }
}

impl ScenarioMetric for MergeOrder {
    fn observe(&mut self, t: f64, ego: &EgoState, humans: &[(Lane, HumanState)]) {
        let de = self.path.path_state(ego).s;
        let Some((_, h)) = humans.first() else {
            return;
        };
        let now = [de, h.s];
        let v = [ego.v, h.v];
        for (i, &vi) in v.iter().enumerate() {
            self.v_min[i] = self.v_min[i].min(vi);
            self.v_max[i] = self.v_max[i].max(vi);
            self.v_final[i] = vi;
        }
        let centre =
            (self.track.position(Side::Left, de) - self.track.position(Side::Right, h.s)).norm();
        self.min_centre = self.min_centre.min(centre);
        let section = self.track.section;
        if let Some((t0, e0, h0)) = self.last {
            let before = [e0, h0];
            let mut crossed = [None, None];
            for i in 0..2 {
                if self.merge_time[i].is_none() && before[i] < section && now[i] >= section {
                    let f = (section - before[i]) / (now[i] - before[i]);
                    let at = t0 + f * (t - t0);
                    self.merge_time[i] = Some(at);
                    crossed[i] = Some(at);
                }
            }
            if self.first.is_none() {
                let first = match crossed {
                    [Some(a), Some(b)] => Some(if a <= b { 0 } else { 1 }),
                    [Some(_), None] => Some(0),
                    [None, Some(_)] => Some(1),
                    _ => None,
                };
                if let Some(i) = first {
                    self.first = Some(i);
                    let at = self.merge_time[i].expect("crossed");
                    let f = (at - t0) / (t - t0);
                    let j = 1 - i;
                    let second = before[j] + f * (now[j] - before[j]);
                    self.headway = section - second;
                }
            }
        }
        self.last = Some((t, de, h.s));
    }

    fn decided(&mut self, decisions: &[CeiDecision]) {
        if decisions.first().is_some_and(|d| d.replanned) {
            self.human_replans += 1;
        }
    }

    fn planned(&mut self, names: &[String], diagnostics: &[f64]) {
        if let Some(k) = names.iter().position(|n| n == "replanned") {
            let count = self.ego_replans.get_or_insert(0);
            if diagnostics[k] == 1.0 {
                *count += 1;
            }
        }
    }

    fn columns(&self) -> Vec<(String, f64)> {
        let flag = |i: usize| f64::from(u8::from(self.first == Some(i)));
        let time = |i: usize| self.merge_time[i].unwrap_or(f64::NAN);
        [
            ("ego_first", flag(0)),
            ("human_first", flag(1)),
            ("ego_merge_time", time(0)),
            ("human_merge_time", time(1)),
            ("merge_headway", self.headway),
            ("ego_v_min", self.v_min[0]),
            ("ego_v_max", self.v_max[0]),
            ("ego_v_final", self.v_final[0]),
            ("human_v_min", self.v_min[1]),
            ("human_v_max", self.v_max[1]),
            ("human_v_final", self.v_final[1]),
            ("min_centre_distance", self.min_centre),
            ("human_replans", f64::from(self.human_replans)),
            ("ego_replans", self.ego_replans.map_or(f64::NAN, f64::from)),
        ]
        .into_iter()
        .map(|(n, v)| (n.to_string(), v))
        .collect()
    }
}

/// The symmetric merge's geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Track {
    /// Length of each approach lane and of the shared straight (m).
    pub section: f64,
    /// Distance between the approach lanes' starts (m).
    pub spacing: f64,
    /// Footprint length and width (m).
    pub length: f64,
    pub width: f64,
}

impl Default for Track {
    fn default() -> Self {
        Self {
            section: 50.0,
            spacing: 25.0,
            length: 4.5,
            width: 1.8,
        }
    }
}

/// Which lane a car starts in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    Left,
    Right,
}

impl Track {
    /// The merge point's y.
    pub fn merge_y(&self) -> f64 {
        (self.section * self.section - 0.25 * self.spacing * self.spacing).sqrt()
    }

    /// The approach lanes' lean from the vertical (rad).
    pub fn lean(&self) -> f64 {
        (0.5 * self.spacing / self.section).asin()
    }

    fn start(&self, side: Side) -> Vec2 {
        let x = 0.5 * self.spacing;
        match side {
            Side::Left => Vec2::new(-x, 0.0),
            Side::Right => Vec2::new(x, 0.0),
        }
    }

    /// The centre of a car at travelled distance `d` in its lane.
    pub fn position(&self, side: Side, d: f64) -> Vec2 {
        let m = Vec2::new(0.0, self.merge_y());
        if d <= self.section {
            let s = self.start(side);
            s + (m - s) * (d / self.section)
        } else {
            m + Vec2::new(0.0, d - self.section)
        }
    }

    /// The heading of a car's lane at `d` (rad).
    pub fn heading(&self, side: Side, d: f64) -> f64 {
        let half_pi = std::f64::consts::FRAC_PI_2;
        match (d <= self.section, side) {
            (false, _) => half_pi,
            (true, Side::Left) => half_pi - self.lean(),
            (true, Side::Right) => half_pi + self.lean(),
        }
    }

    /// The exact collision bounds (module docs): the interval of the right car's d for which it
    /// overlaps the left car at `d1`, or `None`.
    pub fn exact_bounds(&self, d1: f64) -> Option<(f64, f64)> {
        let (w, l) = (0.5 * self.width, 0.5 * self.length);
        let b = self.lean();
        let rot = |p: Vec2, a: f64| {
            let (s, c) = a.sin_cos();
            Vec2::new(c * p.x - s * p.y, s * p.x + c * p.y)
        };
        let box_ = [
            Vec2::new(-w, -l),
            Vec2::new(w, -l),
            Vec2::new(w, l),
            Vec2::new(-w, l),
        ];
        let centre = self.position(Side::Left, d1);
        let lean = if d1 <= self.section { -b } else { 0.0 };
        let car: Vec<Vec2> = box_.iter().map(|&p| centre + rot(p, lean)).collect();
        let ym = self.merge_y();
        let straight = [
            Vec2::new(-w, ym - l),
            Vec2::new(w, ym - l),
            Vec2::new(w, ym + self.section + l),
            Vec2::new(-w, ym + self.section + l),
        ];
        let m = Vec2::new(0.0, ym);
        let s0 = self.start(Side::Right);
        let approach = [
            s0 + rot(Vec2::new(-w, -l), b),
            s0 + rot(Vec2::new(w, -l), b),
            m + rot(Vec2::new(w, l), b),
            m + rot(Vec2::new(-w, l), b),
        ];
        let mut cands: Vec<f64> = Vec::new();
        for p in clip_convex(&car, &straight) {
            let s = self.section + (p.y - ym);
            cands.push((s - l).max(self.section));
            if s + l >= self.section {
                cands.push(s + l);
            }
        }
        let dir = (m - s0) * (1.0 / self.section);
        for p in clip_convex(&car, &approach) {
            let s = (dir * (p - s0).dot(dir)).norm();
            if s - l <= self.section {
                cands.push(s - l);
            }
            cands.push((s + l).min(self.section));
        }
        let lo = cands.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = cands.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lo.is_finite() && hi.is_finite()).then_some((lo, hi))
    }

    /// The straight-line approximation of the bounds that the driver reads (module docs).
    pub fn collision_bounds(&self) -> CollisionBounds {
        let (w, l) = (0.5 * self.width, 0.5 * self.length);
        let tan_b = self.lean().tan();
        let upper_threshold = self.section - w / tan_b - l;
        let lower_threshold = (self.section - w / tan_b + l).min(self.section);
        let first = (upper_threshold * 10.0 + 1.0) as i64;
        let last = (2.0 * self.section * 10.0) as i64;
        let table: Vec<(f64, (f64, f64))> = (first..last)
            .filter_map(|i| {
                let d = i as f64 / 10.0;
                self.exact_bounds(d).map(|b| (d, b))
            })
            .collect();
        let fit = |pts: &[(f64, f64)]| {
            let n = pts.len() as f64;
            let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
            let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
            let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
            let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
            let slope = sxy / sxx;
            (slope, my - slope * mx)
        };
        let ub: Vec<(f64, f64)> = table.iter().map(|&(d, (_, u))| (d, u)).collect();
        let lb: Vec<(f64, f64)> = table
            .iter()
            .filter(|(d, _)| *d > lower_threshold)
            .map(|&(d, (lo, _))| (d, lo))
            .collect();
        let (upper_slope, upper_intercept) = fit(&ub);
        let (lower_slope, lower_intercept) = fit(&lb);
        let lower_constant = self
            .exact_bounds(lower_threshold - 0.1)
            .map_or(upper_threshold, |b| b.0);
        CollisionBounds {
            upper_threshold,
            lower_threshold,
            lower_constant,
            upper_slope,
            upper_intercept,
            lower_slope,
            lower_intercept,
        }
    }
}

/// One car of a pair run: its start and its driver's risk bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairCar {
    pub d0: f64,
    pub v0: f64,
    pub risk_lower: f64,
    pub risk_upper: f64,
}

/// How a pair run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairOutcome {
    Finished,
    Collided,
    TimeRanOut,
}

/// Which car reached the merge point first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum First {
    Left,
    Right,
    Neither,
}

/// What a pair run produced (per car: left, right).
#[derive(Debug, Clone, PartialEq)]
pub struct PairRun {
    pub outcome: PairOutcome,
    pub first: First,
    /// When each car reached the merge point (s, interpolated between steps).
    pub merge_time: [Option<f64>; 2],
    /// d_first - d_second when the first car reached the merge point.
    pub headway: Option<f64>,
    pub v_min: [f64; 2],
    pub v_max: [f64; 2],
    pub v_final: [f64; 2],
    /// The smallest distance between the cars' centres (m).
    pub min_centre_distance: f64,
    pub replans: [u32; 2],
    pub failures: [u32; 2],
    /// Steps simulated, and (t, d_left, v_left, d_right, v_right) after each.
    pub steps: u32,
    pub trajectory: Vec<[f64; 5]>,
}

/// Runs two CEI drivers against each other on `track` (module docs).
pub fn run_pair(track: &Track, left: &PairCar, right: &PairCar) -> PairRun {
    let bounds = track.collision_bounds();
    let vehicle = PointMass::default();
    let dt = 0.05;
    let agent = |c: &PairCar| {
        CeiAgent::new(CeiAgentParams::original(
            c.risk_lower,
            c.risk_upper,
            c.v0,
            ConflictBounds::Joined(bounds),
        ))
    };
    let mut agents = [agent(left), agent(right)];
    let sides = [Side::Left, Side::Right];
    let mut d = [left.d0, right.d0];
    let mut v = [left.v0, right.v0];
    let mut pos = [
        track.position(Side::Left, d[0]),
        track.position(Side::Right, d[1]),
    ];
    let mut cmd = [0.0f64; 2];
    let (mut v_min, mut v_max) = (v, v);
    let mut merge_time: [Option<f64>; 2] = [None, None];
    let mut first = First::Neither;
    let mut headway = None;
    let mut min_dist = (pos[0] - pos[1]).norm();
    let mut trajectory = Vec::new();
    let ym = track.merge_y();
    let finish_y = ym + track.section;
    let mut outcome = PairOutcome::TimeRanOut;
    let mut steps = 0u32;
    for step in 0..=600u32 {
        // Both decide from the state at the start of the step.
        let seen = |i: usize| OtherCar {
            d: d[i],
            v: v[i],
            a: vehicle.net(cmd[i], v[i]),
            lateral: None,
        };
        let (o0, o1) = (seen(1), seen(0));
        let u0 = agents[0].decide(d[0], v[0], &o0).u;
        let u1 = agents[1].decide(d[1], v[1], &o1).u;
        cmd = [vehicle.max_accel * u0, vehicle.max_accel * u1];
        let before = d;
        let mut finished = false;
        for i in 0..2 {
            let a_net = vehicle.net(cmd[i], v[i]);
            let ds = v[i] * dt + 0.5 * a_net * dt * dt;
            // The 2-D position moves along the heading at its current point (the original's
            // integration, which cuts the corner at the merge point by a few centimetres).
            let h = if pos[i].y > ym {
                std::f64::consts::FRAC_PI_2
            } else {
                track.heading(sides[i], 0.0)
            };
            pos[i] = pos[i] + Vec2::from_heading(h) * ds;
            (d[i], v[i]) = vehicle.step(d[i], v[i], cmd[i], dt);
            v_min[i] = v_min[i].min(v[i]);
            v_max[i] = v_max[i].max(v[i]);
            if pos[i].y >= finish_y {
                finished = true;
            }
        }
        steps = step + 1;
        let t = f64::from(steps) * dt;
        for i in 0..2 {
            if merge_time[i].is_none() && d[i] >= track.section {
                let f = (track.section - before[i]) / (d[i] - before[i]);
                merge_time[i] = Some(t - dt + f * dt);
            }
        }
        if first == First::Neither {
            let crossed = |i: usize| before[i] < track.section && d[i] >= track.section;
            match (crossed(0), crossed(1)) {
                (true, true) => {
                    let (t0, t1) = (merge_time[0].unwrap(), merge_time[1].unwrap());
                    first = if t0 <= t1 { First::Left } else { First::Right };
                }
                (true, false) => first = First::Left,
                (false, true) => first = First::Right,
                _ => {}
            }
            if first != First::Neither {
                let (a, b) = if first == First::Left { (0, 1) } else { (1, 0) };
                // The headway when the first car reached the merge point (the second's distance
                // interpolated to that instant).
                let f = (merge_time[a].unwrap() - (t - dt)) / dt;
                let second = before[b] + f * (d[b] - before[b]);
                headway = Some(track.section - second);
            }
        }
        let cl = track.position(Side::Left, d[0]);
        let cr = track.position(Side::Right, d[1]);
        min_dist = min_dist.min((cl - cr).norm());
        trajectory.push([t, d[0], v[0], d[1], v[1]]);
        let collided = track
            .exact_bounds(d[0])
            .is_some_and(|(lo, hi)| lo <= d[1] && d[1] <= hi);
        if collided {
            outcome = PairOutcome::Collided;
            break;
        }
        if finished {
            outcome = PairOutcome::Finished;
            break;
        }
    }
    PairRun {
        outcome,
        first,
        merge_time,
        headway,
        v_min,
        v_max,
        v_final: v,
        min_centre_distance: min_dist,
        replans: [agents[0].replans(), agents[1].replans()],
        failures: [agents[0].failures(), agents[1].failures()],
        steps,
        trajectory,
    }
}
