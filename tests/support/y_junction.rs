//! A third scenario, written outside the engine with its public API only: a Y-junction where
//! the human's road crosses the ego's at 60 degrees, a point-mass ego that keeps its lane, a
//! 0.05 s step, exact or sampled starts, and a metric column of its own.
//!
//! Nothing in the engine knows it: it exists to show that a scenario is one module (this file)
//! plus its TOML text ([`FILE`]), and that the episode loop, the world, the humans, the
//! planners, the evaluator and the records take it as they are.
//!
//! The ego drives north along x = 0 (path coordinate s = y); the human drives along the line
//! through the origin at 30 degrees from the x axis (lane coordinate 0 at the crossing). A car's
//! footprint overlaps the other road's strip (lane width w) while its centre is within
//! `a = (w/2 + (L/2) cos 30 + (W/2) sin 30) / cos 30` of the crossing (the same for both roads,
//! by symmetry), so both zones are `(-a, a)`: a crossing conflict.
#![allow(dead_code)]

use beliefsteer::config::FieldError;
use beliefsteer::geometry::Vec2;
use beliefsteer::human::cei::{CeiConflict, ConflictBounds};
use beliefsteer::human::{Driver, HumanType};
use beliefsteer::rng::CounterRng;
use beliefsteer::scenario::road::{LineStyle, Road, RoadArea};
use beliefsteer::scenario::{
    Common, HumanRole, HumanStart, HumanView, InitialCondition, Interaction, Interval, Maneuver,
    Scenario, ScenarioKind, ScenarioMetric, ScenarioModel,
};
use beliefsteer::vehicle::{
    EgoLimits, EgoState, Footprint, HumanState, Lane, PathControl, PathFrame, PathState,
    UnicycleCommand,
};
use serde::Deserialize;
use std::sync::Arc;

/// The scenario's own sections, as a file would give them.
pub const FILE: &str = r#"
[road]
lane_width = 3.5
[initial]
ego_s = [-30.0, -30.0]       # m before the crossing (exact)
ego_speed = [8.0, 8.0]
human_s = [-70.0, -60.0]     # m before the crossing (sampled)
human_speed = [4.0, 5.0]
"#;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadConfig {
    pub lane_width: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialConfig {
    pub ego_s: Interval,
    pub ego_speed: Interval,
    pub human_s: Interval,
    pub human_speed: Interval,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct YConfig {
    pub road: RoadConfig,
    pub initial: InitialConfig,
}

/// The Y-junction.
#[derive(Debug, Clone)]
pub struct YJunction {
    pub config: YConfig,
    pub zone: (f64, f64),
    pub path: PathFrame,
    pub human_lane: Lane,
    /// The conflict as the human's CEI driver sees it (crossing paths, both zones `(-a, a)`).
    pub cei: CeiConflict,
}

const ANGLE: f64 = std::f64::consts::FRAC_PI_6;

impl YJunction {
    pub fn new(config: YConfig, common: &Common) -> Self {
        let footprint = common.footprint();
        let w = config.road.lane_width;
        let (s, c) = ANGLE.sin_cos();
        let a = (0.5 * w + 0.5 * footprint.length * c + 0.5 * footprint.width * s) / c;
        Self {
            config,
            cei: CeiConflict {
                bounds: ConflictBounds::Crossing {
                    own: (-a, a),
                    other: (-a, a),
                },
                vehicle: beliefsteer::scenario::cei_vehicle(common),
                dt: common.sim.dt,
                entry: None,
            },
            zone: (-a, a),
            path: PathFrame {
                origin: Vec2::new(0.0, 0.0),
                heading: std::f64::consts::FRAC_PI_2,
                bend: None,
            },
            human_lane: Lane {
                origin: Vec2::new(0.0, 0.0),
                heading: ANGLE,
                bend: None,
            },
        }
    }
}

/// The common sections: the intersection's, with a 0.05 s step and a 20 s limit.
pub fn common() -> Common {
    let mut t: toml::Table = ScenarioKind::INTERSECTION.builtin_text().parse().unwrap();
    t.retain(|k, _| beliefsteer::scenario::config::COMMON_KEYS.contains(&k));
    t.insert("scenario".into(), "y-junction".into());
    let sim = t.get_mut("sim").unwrap().as_table_mut().unwrap();
    sim.insert("dt".into(), 0.05.into());
    sim.insert("time_limit".into(), 20.0.into());
    let common: Common = t.try_into().unwrap();
    common.check().unwrap();
    common
}

/// The scenario from its own sections' text (`FILE`, or a variant of it).
pub fn scenario_from(own: &str) -> Result<Scenario, FieldError> {
    let common = common();
    let config: YConfig =
        toml::from_str(own).map_err(|e| FieldError::message("y-junction", e.to_string()))?;
    let model = YJunction::new(config, &common);
    Ok(Scenario::from_model(common, Arc::new(model)))
}

pub fn scenario() -> Scenario {
    scenario_from(FILE).unwrap()
}

/// The ego's speed when its centre first entered the zone.
#[derive(Debug)]
pub struct EntrySpeed {
    zone: (f64, f64),
    path: PathFrame,
    value: f64,
}

impl ScenarioMetric for EntrySpeed {
    fn observe(&mut self, _t: f64, ego: &EgoState, _humans: &[(Lane, HumanState)]) {
        if self.value.is_nan() && self.path.path_state(ego).s > self.zone.0 {
            self.value = ego.v;
        }
    }
    fn columns(&self) -> Vec<(String, f64)> {
        vec![("entry_speed".to_string(), self.value)]
    }
}

impl ScenarioModel for YJunction {
    fn name(&self) -> &str {
        "y-junction"
    }

    fn maneuver(&self) -> Maneuver {
        Maneuver {
            verb: "pass",
            done: "passed",
        }
    }

    fn ego_path(&self) -> PathFrame {
        self.path
    }

    /// A point mass on its lane: the lateral control is ignored, the speed stays in
    /// [0, speed_max].
    fn step_ego(
        &self,
        ego: &EgoState,
        nu: &PathControl,
        dt: f64,
        limits: &EgoLimits,
    ) -> (EgoState, UnicycleCommand) {
        let s = self.path.path_state(ego).s;
        let a = nu.a_s.clamp(limits.accel_min, limits.accel_max);
        let v1 = (ego.v + a * dt).clamp(0.0, limits.speed_max);
        let s1 = s + 0.5 * (ego.v + v1) * dt;
        let p = self.path.to_world(s1, 0.0);
        let next = EgoState {
            x: p.x,
            y: p.y,
            heading: self.path.heading,
            v: v1,
        };
        let cmd = UnicycleCommand {
            accel: (v1 - ego.v) / dt,
            yaw_rate: 0.0,
        };
        (next, cmd)
    }

    fn initial_condition(&self, common: &Common, rng: &mut CounterRng) -> InitialCondition {
        let i = &self.config.initial;
        let draw = |rng: &mut CounterRng, r: Interval| rng.uniform_in(r.lo, r.hi);
        let s_e = draw(rng, i.ego_s);
        let v_e = draw(rng, i.ego_speed);
        let s_h = draw(rng, i.human_s);
        let v_h = draw(rng, i.human_speed);
        let human_type = common.draw_type(rng);
        let p = self.path.to_world(s_e, 0.0);
        InitialCondition {
            ego: EgoState {
                x: p.x,
                y: p.y,
                heading: self.path.heading,
                v: v_e,
            },
            human_type,
            humans: vec![HumanStart {
                lane: self.human_lane,
                state: HumanState { s: s_h, v: v_h },
                role: HumanRole::Interacting,
            }],
        }
    }

    fn driver(&self, common: &Common, start: &HumanStart, human_type: HumanType) -> Driver {
        beliefsteer::scenario::cei_driver(common, start, human_type, &self.cei, false)
    }

    fn human_view(&self, ego: &EgoState, xi: &PathState) -> HumanView {
        HumanView {
            d: xi.s,
            v: ego.v,
            lateral: None,
            ego_in_lane: false,
        }
    }

    fn cei_conflict(&self) -> Option<CeiConflict> {
        Some(self.cei)
    }

    fn gap(&self, footprint: &Footprint, ego: &EgoState, lane: &Lane, s: f64) -> Option<f64> {
        let e = footprint.rect(Vec2::new(ego.x, ego.y), ego.heading);
        Some(e.distance(&footprint.rect(lane.point(s), lane.heading)))
    }

    fn completed(
        &self,
        _footprint: &Footprint,
        ego: &EgoState,
        _humans: &[(Lane, HumanState)],
    ) -> bool {
        self.path.path_state(ego).s >= self.zone.1
    }

    fn interaction(&self) -> Interaction {
        Interaction::Crossing {
            ego_zone: self.zone,
            human_zone: self.zone,
        }
    }

    fn road(&self) -> Road {
        let w = self.config.road.lane_width;
        let far = 200.0;
        let strip = |heading: f64| {
            let d = Vec2::from_heading(heading);
            let n = d.perp();
            let c = |a: f64, b: f64| d * a + n * b;
            vec![
                c(-far, -0.5 * w),
                c(far, -0.5 * w),
                c(far, 0.5 * w),
                c(-far, 0.5 * w),
            ]
        };
        // The conflict area: the two strips' parallelogram.
        let half = 0.5 * w / ANGLE.cos();
        let d = Vec2::from_heading(ANGLE);
        let up = Vec2::new(0.0, 1.0);
        let corner = |a: f64, b: f64| up * (a * half) + d * (b * half);
        Road {
            lane_width: w,
            view: (Vec2::new(-20.0, -20.0), Vec2::new(20.0, 20.0)),
            surfaces: vec![strip(self.path.heading), strip(ANGLE)],
            areas: vec![RoadArea {
                name: "conflict zone".into(),
                polygon: vec![
                    corner(-1.0, -1.0),
                    corner(-1.0, 1.0),
                    corner(1.0, 1.0),
                    corner(1.0, -1.0),
                ],
            }],
            lines: vec![
                Road::line((-0.5 * w, -far), (-0.5 * w, far), LineStyle::Edge),
                Road::line((0.5 * w, -far), (0.5 * w, far), LineStyle::Edge),
            ],
            labels: Vec::new(),
        }
    }

    fn metrics(&self) -> Vec<Box<dyn ScenarioMetric>> {
        vec![Box::new(EntrySpeed {
            zone: self.zone,
            path: self.path,
            value: f64::NAN,
        })]
    }
}
