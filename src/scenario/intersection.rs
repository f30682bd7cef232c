//! The unsignalled four-way intersection (`experiments/paper_intersection.toml`).
//!
//! The ego drives north (+y) at x = w / 2, the human east (+x) at y = -w / 2 (w the lane
//! width). Their lanes share the conflict square `[0, w] x [-w, 0]`. A vehicle is in the
//! conflict zone while its footprint's extent along its lane overlaps the square; the ego has
//! crossed when its rear bumper has left it (y - L/2 >= 0). Time to cross is that instant. The
//! gap is the Euclidean distance between the two footprints. There is no geometric failure: an
//! ego that never crosses runs into the time limit.
//!
//! Initial conditions: speeds uniform in `initial`'s ranges; the ego's time to reach the centre
//! of the conflict square at its initial speed uniform in `ego_arrival_time`, the human's equal
//! to it plus `arrival_offset`; positions follow. The human's type is drawn by `type_weights`.
//! The human is the only other vehicle.
//!
//! The conflict is of the crossing kind ([`Interaction::Crossing`]).

use super::config::{ArrivalDraw, Checker, Common, InitialConfig};
use super::road::{LineStyle, Road, RoadArea};
use super::{
    HumanRole, HumanStart, HumanView, InitialCondition, Interaction, Maneuver, ScenarioModel,
    ScenarioType,
};
use crate::config::FieldError;
use crate::geometry::Vec2;
use crate::human::cei::{CeiConflict, ConflictBounds};
use crate::human::{Driver, HumanType};
use crate::rng::CounterRng;
use crate::vehicle::{EgoState, Footprint, HumanState, Lane, PathFrame, PathState};
use serde::Deserialize;
use std::sync::Arc;

/// The intersection in the registry.
pub const TYPE: ScenarioType = ScenarioType {
    name: "intersection",
    about: "Unsignalled four-way intersection",
    file_name: "experiments/paper_intersection.toml",
    file: include_str!("../../experiments/paper_intersection.toml"),
    load,
};

/// `[road]`
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadConfig {
    pub lane_width: f64,
}

/// The intersection's own sections.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntersectionConfig {
    pub road: RoadConfig,
    pub initial: InitialConfig,
}

/// The intersection.
#[derive(Debug, Clone)]
pub struct Intersection {
    pub config: IntersectionConfig,
    /// The ego's path frame (northbound lane).
    pub ego_path: PathFrame,
    /// The crossing human's lane (eastbound).
    pub cross_lane: Lane,
    /// Ego path coordinates (open interval) in which its footprint overlaps the conflict square.
    pub ego_zone: (f64, f64),
    /// Human lane coordinates in which its footprint overlaps the conflict square.
    pub human_zone: (f64, f64),
    /// The conflict as the human's CEI driver sees it: crossing paths, the ego colliding in its
    /// zone while the human is in its own.
    pub cei: CeiConflict,
}

fn load(table: toml::Table, common: &Common) -> Result<Arc<dyn ScenarioModel>, FieldError> {
    common.require_human("intersection")?;
    let config: IntersectionConfig = crate::config::deserialize(toml::Value::Table(table))?;
    config.initial.check(common.ego.speed_max)?;
    let r = &config.road;
    Checker.check(
        "road.lane_width",
        r.lane_width,
        r.lane_width >= common.vehicle.width && r.lane_width <= 10.0,
        "must be at least vehicle.width and at most 10 m",
    )?;
    Ok(Arc::new(Intersection::new(config, common)))
}

impl Intersection {
    pub fn new(config: IntersectionConfig, common: &Common) -> Self {
        let w = config.road.lane_width;
        let half = 0.5 * common.vehicle.length;
        let (ego_zone, human_zone) = ((-w - half, half), (-half, w + half));
        Self {
            cei: CeiConflict {
                bounds: ConflictBounds::Crossing {
                    own: human_zone,
                    other: ego_zone,
                },
                vehicle: super::cei_vehicle(common),
                dt: common.sim.dt,
                entry: None,
            },
            config,
            ego_path: PathFrame {
                origin: Vec2::new(0.5 * w, 0.0),
                heading: std::f64::consts::FRAC_PI_2,
                bend: None,
            },
            cross_lane: Lane {
                origin: Vec2::new(0.0, -0.5 * w),
                heading: 0.0,
                bend: None,
            },
            ego_zone,
            human_zone,
        }
    }
}

impl ScenarioModel for Intersection {
    fn name(&self) -> &str {
        TYPE.name
    }

    fn maneuver(&self) -> Maneuver {
        Maneuver {
            verb: "cross",
            done: "crossed",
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
        let w = self.config.road.lane_width;
        let start = self.ego_path.to_world(-0.5 * w - v_e * t_a, 0.0);
        InitialCondition {
            ego: EgoState {
                x: start.x,
                y: start.y,
                heading: self.ego_path.heading,
                v: v_e,
            },
            human_type,
            humans: vec![HumanStart {
                lane: self.cross_lane,
                state: HumanState {
                    s: 0.5 * w - v_h * t_h,
                    v: v_h,
                },
                role: HumanRole::Interacting,
            }],
        }
    }

    fn driver(&self, common: &Common, start: &HumanStart, human_type: HumanType) -> Driver {
        super::cei_driver(common, start, human_type, &self.cei, false)
    }

    fn human_view(&self, _ego: &EgoState, xi: &PathState) -> HumanView {
        HumanView {
            d: xi.s,
            v: xi.s_dot,
            lateral: None,
            ego_in_lane: false,
        }
    }

    fn cei_conflict(&self) -> Option<CeiConflict> {
        Some(self.cei)
    }

    /// The ego on its straight path sees the crossing with the zones swapped.
    fn ego_cei_conflict(&self) -> Option<CeiConflict> {
        Some(CeiConflict {
            bounds: ConflictBounds::Crossing {
                own: self.ego_zone,
                other: self.human_zone,
            },
            ..self.cei
        })
    }

    fn gap(&self, footprint: &Footprint, ego: &EgoState, lane: &Lane, s: f64) -> Option<f64> {
        Some(super::ego_rect(footprint, ego).distance(&super::human_rect(footprint, lane, s)))
    }

    /// The ego's rear bumper has left the conflict square.
    fn completed(
        &self,
        _footprint: &Footprint,
        ego: &EgoState,
        _humans: &[(Lane, HumanState)],
    ) -> bool {
        self.ego_path.path_state(ego).s >= self.ego_zone.1
    }

    fn interaction(&self) -> Interaction {
        Interaction::Crossing {
            ego_zone: self.ego_zone,
            human_zone: self.human_zone,
        }
    }

    /// Two perpendicular two-lane roads crossing at the origin (long strips that views clip),
    /// the conflict square shaded; every view shows the junction and a little of each approach.
    fn road(&self) -> Road {
        let w = self.config.road.lane_width;
        let far = 1e4;
        let mut lines = Vec::new();
        for s in [-w, w] {
            // Edges of the east-west road, broken by the north-south one, and vice versa.
            lines.push(Road::line((-far, s), (-w, s), LineStyle::Edge));
            lines.push(Road::line((w, s), (far, s), LineStyle::Edge));
            lines.push(Road::line((s, -far), (s, -w), LineStyle::Edge));
            lines.push(Road::line((s, w), (s, far), LineStyle::Edge));
        }
        lines.push(Road::line((-far, 0.0), (-w, 0.0), LineStyle::Marking));
        lines.push(Road::line((w, 0.0), (far, 0.0), LineStyle::Marking));
        lines.push(Road::line((0.0, -far), (0.0, -w), LineStyle::Marking));
        lines.push(Road::line((0.0, w), (0.0, far), LineStyle::Marking));
        Road {
            lane_width: w,
            view: (Vec2::new(-w - 5.0, -w - 5.0), Vec2::new(w + 5.0, w + 5.0)),
            surfaces: vec![Road::rect(-far, far, -w, w), Road::rect(-w, w, -far, far)],
            areas: vec![RoadArea {
                name: "conflict zone".into(),
                polygon: Road::rect(0.0, w, -w, 0.0),
            }],
            lines,
            labels: Vec::new(),
        }
    }
}
