//! The two scenarios of the paper: a lane merge and an unsignalled four-way intersection.
//!
//! A [`Scenario`] is a validated scenario file plus the geometry derived from it. It draws a
//! trial's initial condition from the per-trial counter-based random stream (the same seed and
//! trial give the same start on any machine: only uniforms, which are exact in f64, are used),
//! decides success, and defines the gap metric.
//!
//! **Merge.** Main lane along +x centred at y = 0; on-ramp beside it centred at y = -w (w the
//! lane width), ending at `ramp_end`. The ego's path frame runs along the ramp, so its lateral
//! coordinate d is 0 on the ramp's centre and w on the main lane's; the lane line is at d = w / 2.
//! The ego has merged when `|d - w| <= lateral_tolerance` and its heading is within
//! `heading_tolerance` of the lane's, before its front reaches `ramp_end`. Time to merge is the
//! first instant at which that holds. The gap to the interacting vehicle is the bumper-to-bumper
//! distance along the lane, `max(0, |x_ego - x_human| - L)`, counted while the two footprints
//! overlap laterally (`d > w - W`, the ego's side past the human's): before that the cars pass
//! side by side and have no bumper-to-bumper gap.
//!
//! **Intersection.** The ego drives north (+y) at x = w / 2, the human east (+x) at y = -w / 2.
//! Their lanes share the conflict square `[0, w] x [-w, 0]`. A vehicle is in the conflict zone
//! while its footprint's extent along its lane overlaps the square; the ego has crossed when its
//! rear bumper has left it (y - L/2 >= 0). Time to cross is that instant. The gap is the
//! Euclidean distance between the two footprints.
//!
//! Initial conditions: speeds uniform in the paper's ranges; the ego's time to reach the merge
//! point (or the centre of the conflict square) at its initial speed uniform in
//! `ego_arrival_time`, the human's equal to it plus `arrival_offset`; positions follow. The human's
//! type is drawn by `type_weights`. Merge traffic is placed alternately ahead of and behind the
//! vehicles already placed, at bumper-to-bumper headways drawn from `traffic.headway`.

pub mod config;

pub use config::{ConfigError, PAPER, ScenarioConfig, ScenarioKind};

use crate::geometry::{OrientedRect, Vec2, wrap_angle};
use crate::human::cei::HumanType;
use crate::rng::{CounterRng, Stream};
use crate::vehicle::{EgoLimits, EgoState, Footprint, HumanState, Lane, PathFrame};
use serde::{Deserialize, Serialize};

/// Merge geometry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MergeGeometry {
    pub lane_width: f64,
    pub merge_point: f64,
    pub ramp_end: f64,
    pub lateral_tolerance: f64,
    pub heading_tolerance: f64,
    /// The ego's path frame, along the ramp's centre.
    pub ego_path: PathFrame,
    /// The main lane (all humans drive it).
    pub main_lane: Lane,
}

impl MergeGeometry {
    /// The main lane's centre in the ego's lateral coordinate.
    pub fn target_d(&self) -> f64 {
        self.lane_width
    }
    /// The lane line between ramp and main lane in the ego's lateral coordinate.
    pub fn boundary_d(&self) -> f64 {
        0.5 * self.lane_width
    }
}

/// Intersection geometry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IntersectionGeometry {
    pub lane_width: f64,
    /// The ego's path frame (northbound lane).
    pub ego_path: PathFrame,
    /// The crossing human's lane (eastbound).
    pub cross_lane: Lane,
    /// Ego path coordinates (open interval) in which its footprint overlaps the conflict square.
    pub ego_zone: (f64, f64),
    /// Human lane coordinates in which its footprint overlaps the conflict square.
    pub human_zone: (f64, f64),
}

/// A scenario's geometry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Geometry {
    Merge(MergeGeometry),
    Intersection(IntersectionGeometry),
}

impl Geometry {
    /// The ego's path frame.
    pub fn ego_path(&self) -> PathFrame {
        match self {
            Self::Merge(g) => g.ego_path,
            Self::Intersection(g) => g.ego_path,
        }
    }
}

/// What a human vehicle is in a trial.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum HumanRole {
    /// The interacting CEI driver.
    Interacting,
    /// Main-lane traffic following with the IDM at this desired speed (m/s).
    Traffic { desired_speed: f64 },
}

/// A human vehicle's start.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HumanStart {
    pub lane: Lane,
    pub state: HumanState,
    pub role: HumanRole,
}

/// A trial's initial condition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InitialCondition {
    pub ego: EgoState,
    /// The interacting human's latent type.
    pub human_type: HumanType,
    /// The interacting human first, then traffic.
    pub humans: Vec<HumanStart>,
}

/// A validated scenario with its derived geometry.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub config: ScenarioConfig,
    pub geometry: Geometry,
    pub footprint: Footprint,
    pub limits: EgoLimits,
    pub dt: f64,
}

impl Scenario {
    /// The paper's scenario of this kind.
    pub fn builtin(kind: ScenarioKind) -> Self {
        Self::new(ScenarioConfig::builtin(kind))
    }

    pub fn new(config: ScenarioConfig) -> Self {
        let v = config.vehicle();
        let footprint = Footprint {
            length: v.length,
            width: v.width,
        };
        let e = config.ego();
        let limits = EgoLimits {
            accel_min: e.accel_min,
            accel_max: e.accel_max,
            yaw_rate_max: e.yaw_rate_max,
            speed_max: e.speed_max,
        };
        let geometry = match &config {
            ScenarioConfig::Merge(m) => {
                let w = m.road.lane_width;
                Geometry::Merge(MergeGeometry {
                    lane_width: w,
                    merge_point: m.road.merge_point,
                    ramp_end: m.road.ramp_end,
                    lateral_tolerance: m.success.lateral_tolerance,
                    heading_tolerance: m.success.heading_tolerance,
                    ego_path: PathFrame {
                        origin: Vec2::new(0.0, -w),
                        heading: 0.0,
                    },
                    main_lane: Lane {
                        origin: Vec2::new(0.0, 0.0),
                        heading: 0.0,
                    },
                })
            }
            ScenarioConfig::Intersection(x) => {
                let w = x.road.lane_width;
                let half = 0.5 * footprint.length;
                Geometry::Intersection(IntersectionGeometry {
                    lane_width: w,
                    ego_path: PathFrame {
                        origin: Vec2::new(0.5 * w, 0.0),
                        heading: std::f64::consts::FRAC_PI_2,
                    },
                    cross_lane: Lane {
                        origin: Vec2::new(0.0, -0.5 * w),
                        heading: 0.0,
                    },
                    ego_zone: (-w - half, half),
                    human_zone: (-half, w + half),
                })
            }
        };
        let dt = config.sim().dt;
        Self {
            config,
            geometry,
            footprint,
            limits,
            dt,
        }
    }

    pub fn kind(&self) -> ScenarioKind {
        self.config.kind()
    }

    /// Simulation steps allowed before the time limit.
    pub fn max_steps(&self) -> u32 {
        (self.config.sim().time_limit / self.dt).round() as u32
    }

    /// The initial condition of `trial` under experiment `seed`.
    pub fn initial_condition(&self, seed: u64, trial: u32) -> InitialCondition {
        let mut rng = CounterRng::new(seed, trial, Stream::InitialCondition, 0);
        let init = self.config.initial();
        let v_e = rng.uniform_in(init.ego_speed.lo, init.ego_speed.hi);
        let t_a = rng.uniform_in(init.ego_arrival_time.lo, init.ego_arrival_time.hi);
        let v_h = rng.uniform_in(init.human_speed.lo, init.human_speed.hi);
        let offset = rng.uniform_in(init.arrival_offset.lo, init.arrival_offset.hi);
        let human_type = {
            let w = self.config.human().type_weights;
            let u = rng.uniform() * w.iter().sum::<f64>();
            if u < w[0] {
                HumanType::Aggressive
            } else if u < w[0] + w[1] || w[2] == 0.0 {
                HumanType::Neutral
            } else {
                HumanType::Cooperative
            }
        };
        let t_h = (t_a + offset).max(0.0);
        match (&self.geometry, &self.config) {
            (Geometry::Merge(g), ScenarioConfig::Merge(m)) => {
                let start = g.ego_path.to_world(g.merge_point - v_e * t_a, 0.0);
                let ego = EgoState {
                    x: start.x,
                    y: start.y,
                    heading: g.ego_path.heading,
                    v: v_e,
                };
                let mut humans = vec![HumanStart {
                    lane: g.main_lane,
                    state: HumanState {
                        s: g.merge_point - v_h * t_h,
                        v: v_h,
                    },
                    role: HumanRole::Interacting,
                }];
                let (mut front, mut back) = (humans[0].state.s, humans[0].state.s);
                let len = self.footprint.length;
                for j in 0..m.traffic.count {
                    let headway = rng.uniform_in(m.traffic.headway.lo, m.traffic.headway.hi);
                    let speed = rng.uniform_in(m.traffic.speed.lo, m.traffic.speed.hi);
                    let s = if j % 2 == 0 {
                        front += len + headway;
                        front
                    } else {
                        back -= len + headway;
                        back
                    };
                    humans.push(HumanStart {
                        lane: g.main_lane,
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
            (Geometry::Intersection(g), _) => {
                let w = g.lane_width;
                let start = g.ego_path.to_world(-0.5 * w - v_e * t_a, 0.0);
                let ego = EgoState {
                    x: start.x,
                    y: start.y,
                    heading: g.ego_path.heading,
                    v: v_e,
                };
                InitialCondition {
                    ego,
                    human_type,
                    humans: vec![HumanStart {
                        lane: g.cross_lane,
                        state: HumanState {
                            s: 0.5 * w - v_h * t_h,
                            v: v_h,
                        },
                        role: HumanRole::Interacting,
                    }],
                }
            }
            _ => unreachable!("geometry is derived from the config"),
        }
    }

    /// The ego's footprint.
    pub fn ego_rect(&self, ego: &EgoState) -> OrientedRect {
        self.footprint.rect(Vec2::new(ego.x, ego.y), ego.heading)
    }

    /// A human's footprint.
    pub fn human_rect(&self, lane: &Lane, s: f64) -> OrientedRect {
        self.footprint.rect(lane.point(s), lane.heading)
    }

    /// The gap metric between the ego and a human (module docs); `None` while it is not
    /// defined (merge: the ego has not yet reached into the main lane).
    pub fn gap(&self, ego: &EgoState, lane: &Lane, s: f64) -> Option<f64> {
        match &self.geometry {
            Geometry::Merge(g) => {
                let d = g.ego_path.path_state(ego).d;
                if d <= g.target_d() - self.footprint.width {
                    return None;
                }
                let hp = lane.point(s);
                let along = (Vec2::new(ego.x, ego.y) - hp).dot(Vec2::from_heading(lane.heading));
                Some((along.abs() - self.footprint.length).max(0.0))
            }
            Geometry::Intersection(_) => {
                Some(self.ego_rect(ego).distance(&self.human_rect(lane, s)))
            }
        }
    }

    /// Whether the ego has completed the maneuver (merged into the main lane, or crossed).
    pub fn completed(&self, ego: &EgoState) -> bool {
        match &self.geometry {
            Geometry::Merge(g) => {
                let xi = g.ego_path.path_state(ego);
                (xi.d - g.target_d()).abs() <= g.lateral_tolerance
                    && wrap_angle(ego.heading - g.ego_path.heading).abs() <= g.heading_tolerance
            }
            Geometry::Intersection(g) => g.ego_path.path_state(ego).s >= g.ego_zone.1,
        }
    }

    /// Whether the maneuver can no longer be completed (the ego's front reached the ramp's end
    /// unmerged).
    pub fn failed_geometrically(&self, ego: &EgoState) -> bool {
        match &self.geometry {
            Geometry::Merge(g) => {
                let xi = g.ego_path.path_state(ego);
                xi.s + 0.5 * self.footprint.length >= g.ramp_end && !self.completed(ego)
            }
            Geometry::Intersection(_) => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_start_and_starts_are_in_range() {
        for kind in ScenarioKind::ALL {
            let sc = Scenario::builtin(kind);
            let init = sc.config.initial();
            for trial in 0..200 {
                let a = sc.initial_condition(42, trial);
                assert_eq!(a, sc.initial_condition(42, trial));
                assert!(a.ego.v >= init.ego_speed.lo && a.ego.v <= init.ego_speed.hi);
                let h = &a.humans[0];
                assert!(h.state.v >= init.human_speed.lo && h.state.v <= init.human_speed.hi);
                // Nobody starts in a collision.
                let ego = sc.ego_rect(&a.ego);
                for h in &a.humans {
                    assert!(!ego.overlaps(&sc.human_rect(&h.lane, h.state.s)));
                }
                // Arrival times at the reference point are within the configured ranges.
                let (ego_ref, human_ref) = match &sc.geometry {
                    Geometry::Merge(g) => (g.merge_point - a.ego.x, g.merge_point - h.state.s),
                    Geometry::Intersection(g) => (
                        -0.5 * g.lane_width - a.ego.y,
                        0.5 * g.lane_width - h.state.s,
                    ),
                };
                let t_e = ego_ref / a.ego.v;
                let t_h = human_ref / h.state.v;
                assert!(
                    t_e >= init.ego_arrival_time.lo - 1e-9
                        && t_e <= init.ego_arrival_time.hi + 1e-9
                );
                let off = t_h - t_e;
                assert!(
                    off >= init.arrival_offset.lo - 1e-9 && off <= init.arrival_offset.hi + 1e-9
                );
            }
            assert_ne!(sc.initial_condition(42, 0), sc.initial_condition(43, 0));
        }
    }

    /// The start of seed 7, trial 3 is pinned: a change to the streams or the draw order shows
    /// up here.
    #[test]
    fn pinned_initial_condition() {
        let sc = Scenario::builtin(ScenarioKind::Merge);
        let a = sc.initial_condition(7, 3);
        let b = sc.initial_condition(7, 3);
        assert_eq!(a, b);
        let got = format!(
            "{:.6} {:.6} {:.6} {:.6} {:?}",
            a.ego.x, a.ego.v, a.humans[0].state.s, a.humans[0].state.v, a.human_type
        );
        assert_eq!(got, PINNED_MERGE_7_3);
    }

    const PINNED_MERGE_7_3: &str = "-17.725680 7.467875 -28.728508 11.054512 Aggressive";

    #[test]
    fn types_follow_their_weights() {
        let sc = Scenario::builtin(ScenarioKind::Merge);
        let mut counts = [0usize; 3];
        for trial in 0..3000 {
            counts[sc.initial_condition(1, trial).human_type.index()] += 1;
        }
        for c in counts {
            // 1000 expected, binomial sd about 26.
            assert!((c as i64 - 1000).abs() < 110, "{counts:?}");
        }
    }
}
