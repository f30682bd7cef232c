//! The lane merge (`experiments/paper_merge.toml`).
//!
//! Main lane along +x centred at y = 0; on-ramp beside it centred at y = -w (w the lane width),
//! ending at `ramp_end`. The ego's path frame runs along the ramp, so its lateral coordinate d is
//! 0 on the ramp's centre and w on the main lane's; the lane line is at d = w / 2. The ego has
//! merged when `|d - w| <= lateral_tolerance` and its heading is within `heading_tolerance` of
//! the lane's, before its front reaches `ramp_end` (else the episode fails: outcome `ramp_end`).
//! Time to merge is the first instant at which that holds. The gap to the interacting vehicle is
//! the bumper-to-bumper distance along the lane, `max(0, |x_ego - x_human| - L)`, counted while
//! the two footprints overlap laterally (`d > w - W`, the ego's side past the human's): before
//! that the cars pass side by side and have no bumper-to-bumper gap.
//!
//! Initial conditions: speeds uniform in `initial`'s ranges; the ego's time to reach the merge
//! point at its initial speed uniform in `ego_arrival_time`, the human's equal to it plus
//! `arrival_offset`; positions follow. The human's type is drawn by `type_weights`. Traffic is
//! placed alternately ahead of and behind the vehicles already placed, at bumper-to-bumper
//! headways drawn from `traffic.headway`, and follows the vehicle ahead (the ego too, once its
//! centre is over the lane line) with the IDM.
//!
//! The conflict is of the shared-lane kind ([`Interaction::Merge`]).

use super::config::{ArrivalDraw, Checker, Common, InitialConfig, Interval};
use super::road::{Anchor, LineStyle, Road, RoadLabel};
use super::{
    HumanRole, HumanStart, HumanView, InitialCondition, Interaction, Maneuver, ScenarioModel,
    ScenarioType,
};
use crate::config::FieldError;
use crate::geometry::{Vec2, wrap_angle};
use crate::human::cei::{CeiConflict, ConflictBounds, LaneEntry};
use crate::human::{Driver, HumanType, IdmParams};
use crate::rng::CounterRng;
use crate::vehicle::{EgoState, Footprint, HumanState, Lane, PathFrame, PathState};
use serde::Deserialize;
use std::sync::Arc;

/// The merge in the registry.
pub const TYPE: ScenarioType = ScenarioType {
    name: "merge",
    about: "Lane merge from an on-ramp",
    file_name: "experiments/paper_merge.toml",
    file: include_str!("../../experiments/paper_merge.toml"),
    load,
};

/// `[road]`
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadConfig {
    pub lane_width: f64,
    pub merge_point: f64,
    pub ramp_end: f64,
}

/// `[success]`
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuccessConfig {
    pub lateral_tolerance: f64,
    pub heading_tolerance: f64,
}

/// `[traffic]`: further main-lane vehicles driven by the IDM.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrafficConfig {
    pub count: u32,
    pub headway: Interval,
    pub speed: Interval,
    pub time_headway: f64,
    pub accel_max: f64,
    pub decel_comfort: f64,
    pub min_gap: f64,
}

/// The merge's own sections.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MergeConfig {
    pub road: RoadConfig,
    pub success: SuccessConfig,
    pub initial: InitialConfig,
    pub traffic: TrafficConfig,
}

/// The merge.
#[derive(Debug, Clone)]
pub struct Merge {
    pub config: MergeConfig,
    /// The ego's path frame, along the ramp's centre.
    pub ego_path: PathFrame,
    /// The main lane (all humans drive it).
    pub main_lane: Lane,
    /// The conflict as the interacting human's CEI driver sees it: one shared axis, the ego
    /// colliding within a car length once its footprint overlaps the human's laterally.
    pub cei: CeiConflict,
}

fn load(table: toml::Table, common: &Common) -> Result<Arc<dyn ScenarioModel>, FieldError> {
    common.require_human("merge")?;
    let config: MergeConfig = crate::config::deserialize(toml::Value::Table(table))?;
    config.check(common)?;
    Ok(Arc::new(Merge::new(config, common)))
}

impl MergeConfig {
    fn check(&self, common: &Common) -> Result<(), FieldError> {
        let c = Checker;
        let v = &common.vehicle;
        self.initial.check(common.ego.speed_max)?;
        let r = &self.road;
        c.check(
            "road.lane_width",
            r.lane_width,
            r.lane_width >= v.width && r.lane_width <= 10.0,
            "must be at least vehicle.width and at most 10 m",
        )?;
        c.check(
            "road.merge_point",
            r.merge_point,
            r.merge_point.is_finite() && r.merge_point.abs() <= 1e4,
            "must be a finite x within 10 km of the origin",
        )?;
        c.check(
            "road.ramp_end",
            r.ramp_end,
            r.ramp_end > r.merge_point && r.ramp_end <= r.merge_point + 1e4,
            "must lie beyond road.merge_point (and within 10 km of it)",
        )?;
        let sc = &self.success;
        c.check(
            "success.lateral_tolerance",
            sc.lateral_tolerance,
            sc.lateral_tolerance > 0.0 && sc.lateral_tolerance <= r.lane_width / 2.0,
            "must be in (0, road.lane_width / 2] m",
        )?;
        c.check(
            "success.heading_tolerance",
            sc.heading_tolerance,
            sc.heading_tolerance > 0.0 && sc.heading_tolerance <= 1.0,
            "must be in (0, 1] rad",
        )?;
        let t = &self.traffic;
        c.check(
            "traffic.count",
            f64::from(t.count),
            t.count <= 64,
            "must be an integer in [0, 64]",
        )?;
        c.range("traffic.headway", t.headway, 0.0, 1e3, "m")?;
        c.range("traffic.speed", t.speed, 0.0, 70.0, "m/s")?;
        c.check(
            "traffic.time_headway",
            t.time_headway,
            t.time_headway > 0.0 && t.time_headway <= 10.0,
            "must be in (0, 10] s",
        )?;
        c.check(
            "traffic.accel_max",
            t.accel_max,
            t.accel_max > 0.0 && t.accel_max <= 10.0,
            "must be in (0, 10] m/s^2",
        )?;
        c.check(
            "traffic.decel_comfort",
            t.decel_comfort,
            t.decel_comfort > 0.0 && t.decel_comfort <= 10.0,
            "must be in (0, 10] m/s^2",
        )?;
        c.check(
            "traffic.min_gap",
            t.min_gap,
            (0.0..=50.0).contains(&t.min_gap),
            "must be in [0, 50] m",
        )?;
        Ok(())
    }
}

impl Merge {
    pub fn new(config: MergeConfig, common: &Common) -> Self {
        let w = config.road.lane_width;
        let cei = Self::conflict(w, common);
        Self {
            cei,
            config,
            ego_path: PathFrame {
                origin: Vec2::new(0.0, -w),
                heading: 0.0,
                bend: None,
            },
            main_lane: Lane {
                origin: Vec2::new(0.0, 0.0),
                heading: 0.0,
                bend: None,
            },
        }
    }

    /// The main lane's centre in the ego's lateral coordinate.
    pub fn target_d(&self) -> f64 {
        self.config.road.lane_width
    }

    /// The lane line between ramp and main lane in the ego's lateral coordinate.
    pub fn boundary_d(&self) -> f64 {
        0.5 * self.config.road.lane_width
    }

    /// The conflict as the interacting human's CEI driver sees it: one shared axis, the ego
    /// colliding within a car length of the human along it once its footprint overlaps the
    /// human's laterally (its lateral coordinate past `w - W`; the human keeps the lane's centre),
    /// its lateral position predicted up to the lane's centre.
    fn conflict(lane_width: f64, common: &Common) -> CeiConflict {
        CeiConflict {
            bounds: ConflictBounds::Shared {
                reach: common.vehicle.length,
            },
            vehicle: super::cei_vehicle(common),
            dt: common.sim.dt,
            entry: Some(LaneEntry {
                from: lane_width - common.vehicle.width,
                centre: lane_width,
            }),
        }
    }

    fn merged(&self, ego: &EgoState) -> bool {
        let xi = self.ego_path.path_state(ego);
        (xi.d - self.target_d()).abs() <= self.config.success.lateral_tolerance
            && wrap_angle(ego.heading - self.ego_path.heading).abs()
                <= self.config.success.heading_tolerance
    }
}

impl ScenarioModel for Merge {
    fn name(&self) -> &str {
        TYPE.name
    }

    fn maneuver(&self) -> Maneuver {
        Maneuver {
            verb: "merge",
            done: "merged",
        }
    }

    fn ego_path(&self) -> PathFrame {
        self.ego_path
    }

    fn initial_condition(&self, common: &Common, rng: &mut CounterRng) -> InitialCondition {
        let ArrivalDraw {
            ego_speed: v_e,
            ego_arrival: t_a,
            human_speed: v_h,
            human_arrival: t_h,
            human_type,
        } = self.config.initial.draw(common, rng);
        let merge_point = self.config.road.merge_point;
        let start = self.ego_path.to_world(merge_point - v_e * t_a, 0.0);
        let ego = EgoState {
            x: start.x,
            y: start.y,
            heading: self.ego_path.heading,
            v: v_e,
        };
        let mut humans = vec![HumanStart {
            lane: self.main_lane,
            state: HumanState {
                s: merge_point - v_h * t_h,
                v: v_h,
            },
            role: HumanRole::Interacting,
        }];
        let (mut front, mut back) = (humans[0].state.s, humans[0].state.s);
        let len = common.vehicle.length;
        let traffic = &self.config.traffic;
        for j in 0..traffic.count {
            let headway = rng.uniform_in(traffic.headway.lo, traffic.headway.hi);
            let speed = rng.uniform_in(traffic.speed.lo, traffic.speed.hi);
            let s = if j % 2 == 0 {
                front += len + headway;
                front
            } else {
                back -= len + headway;
                back
            };
            humans.push(HumanStart {
                lane: self.main_lane,
                state: HumanState { s, v: speed },
                role: HumanRole::Traffic {
                    desired_speed: speed,
                },
            });
        }
        InitialCondition {
            ego,
            human_type,
            humans,
        }
    }

    fn driver(&self, common: &Common, start: &HumanStart, human_type: HumanType) -> Driver {
        match start.role {
            HumanRole::Interacting => super::cei_driver(common, start, human_type, &self.cei, true),
            HumanRole::Traffic { desired_speed } => {
                let t = &self.config.traffic;
                Driver::Idm(IdmParams {
                    desired_speed,
                    time_headway: t.time_headway,
                    accel_max: t.accel_max,
                    decel_comfort: t.decel_comfort,
                    min_gap: t.min_gap,
                })
            }
        }
    }

    /// The ego's longitudinal coordinate is the main lane's (the ramp runs beside it).
    fn human_view(&self, _ego: &EgoState, xi: &PathState) -> HumanView {
        HumanView {
            d: xi.s,
            v: xi.s_dot,
            lateral: Some((xi.d, xi.d_dot)),
            ego_in_lane: xi.d > self.boundary_d(),
        }
    }

    fn cei_conflict(&self) -> Option<CeiConflict> {
        Some(self.cei)
    }

    fn gap(&self, footprint: &Footprint, ego: &EgoState, lane: &Lane, s: f64) -> Option<f64> {
        let d = self.ego_path.path_state(ego).d;
        if d <= self.target_d() - footprint.width {
            return None;
        }
        let hp = lane.point(s);
        let along = (Vec2::new(ego.x, ego.y) - hp).dot(Vec2::from_heading(lane.heading));
        Some((along.abs() - footprint.length).max(0.0))
    }

    fn completed(
        &self,
        _footprint: &Footprint,
        ego: &EgoState,
        _humans: &[(Lane, HumanState)],
    ) -> bool {
        self.merged(ego)
    }

    /// The ego's front reached the ramp's end unmerged.
    fn failed(&self, footprint: &Footprint, ego: &EgoState) -> bool {
        let xi = self.ego_path.path_state(ego);
        xi.s + 0.5 * footprint.length >= self.config.road.ramp_end && !self.merged(ego)
    }

    fn interaction(&self) -> Interaction {
        Interaction::Merge {
            line_d: self.boundary_d(),
            ramp_end: self.config.road.ramp_end,
        }
    }

    /// Main lane and ramp as long strips (views clip them), the ramp's end and the merge point
    /// labelled; every view shows the lanes around the merge point.
    fn road(&self) -> Road {
        let r = &self.config.road;
        let w = r.lane_width;
        let far = 1e4;
        let (x0, end, x1) = (r.merge_point - far, r.ramp_end, r.ramp_end + far);
        Road {
            lane_width: w,
            view: (
                Vec2::new(r.merge_point, -1.5 * w - 1.0),
                Vec2::new(r.merge_point, 0.5 * w + 1.0),
            ),
            surfaces: vec![
                Road::rect(x0, x1, -0.5 * w, 0.5 * w),
                Road::rect(x0, end, -1.5 * w, -0.5 * w),
            ],
            areas: Vec::new(),
            lines: vec![
                Road::line((x0, 0.5 * w), (x1, 0.5 * w), LineStyle::Edge),
                Road::line((x0, -1.5 * w), (end, -1.5 * w), LineStyle::Edge),
                Road::line((end, -0.5 * w), (x1, -0.5 * w), LineStyle::Edge),
                Road::line((x0, -0.5 * w), (end, -0.5 * w), LineStyle::Marking),
                Road::line((end, -1.5 * w), (end, -0.5 * w), LineStyle::Barrier),
                Road::line(
                    (r.merge_point, -1.5 * w),
                    (r.merge_point, 0.5 * w),
                    LineStyle::Reference,
                ),
            ],
            labels: vec![
                RoadLabel {
                    text: "ramp end".into(),
                    at: Vec2::new(end + 0.8, -w),
                    anchor: Anchor::Left,
                    style: LineStyle::Barrier,
                },
                RoadLabel {
                    text: "merge point".into(),
                    at: Vec2::new(r.merge_point, 0.5 * w + 0.4),
                    anchor: Anchor::Below,
                    style: LineStyle::Reference,
                },
            ],
        }
    }
}
