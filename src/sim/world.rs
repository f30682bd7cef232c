//! The world state and its step: every human decides from the state at `t` (simultaneously with
//! the ego's planner), then everyone moves by `dt`.

use crate::human::cei::{CeiDecision, CeiDriver, CeiParams, ConflictModel, EgoView};
use crate::human::idm::{IdmParams, Leader};
use crate::scenario::{Geometry, HumanRole, InitialCondition, Scenario, ScenarioConfig};
use crate::vehicle::{
    EgoState, HumanState, Lane, PathControl, UnicycleCommand, command_from_path_control,
    step_unicycle,
};

/// How a human vehicle decides.
#[derive(Debug, Clone)]
pub enum Driver {
    /// The interacting CEI driver.
    Cei(Box<CeiDriver>),
    /// Car following only.
    Idm(IdmParams),
}

/// A human vehicle.
#[derive(Debug, Clone)]
pub struct Human {
    pub lane: Lane,
    pub state: HumanState,
    pub driver: Driver,
    /// What it decided at the last step (for traces; `perceived_risk` is NaN for IDM drivers).
    pub last: CeiDecision,
}

/// Everything that moves.
#[derive(Debug, Clone)]
pub struct World {
    /// s since the start.
    pub t: f64,
    pub step: u32,
    pub ego: EgoState,
    /// The unicycle command applied in the last step (zero before the first).
    pub ego_command: UnicycleCommand,
    pub humans: Vec<Human>,
}

impl World {
    /// The world at the start of a trial.
    pub fn new(scenario: &Scenario, init: &InitialCondition) -> Self {
        let h = scenario.config.human();
        let humans = init
            .humans
            .iter()
            .map(|start| {
                let driver = match start.role {
                    HumanRole::Interacting => {
                        Driver::Cei(Box::new(CeiDriver::new(CeiParams::from_config(
                            h,
                            init.human_type,
                            start.state.v,
                            scenario.dt,
                            scenario.footprint.length,
                        ))))
                    }
                    HumanRole::Traffic { desired_speed } => {
                        let ScenarioConfig::Merge(m) = &scenario.config else {
                            unreachable!("only the merge has traffic")
                        };
                        Driver::Idm(IdmParams {
                            desired_speed,
                            time_headway: m.traffic.time_headway,
                            accel_max: m.traffic.accel_max,
                            decel_comfort: m.traffic.decel_comfort,
                            min_gap: m.traffic.min_gap,
                        })
                    }
                };
                Human {
                    lane: start.lane,
                    state: start.state,
                    driver,
                    last: CeiDecision::default(),
                }
            })
            .collect();
        Self {
            t: 0.0,
            step: 0,
            ego: init.ego,
            ego_command: UnicycleCommand::default(),
            humans,
        }
    }

    /// Advances by one step with the ego's planned path-frame control `nu`; returns the applied
    /// unicycle command.
    pub fn step(&mut self, scenario: &Scenario, nu: &PathControl) -> UnicycleCommand {
        let dt = scenario.dt;
        let frame = scenario.geometry.ego_path();
        let xi = frame.path_state(&self.ego);
        let len = scenario.footprint.length;
        // 1. Humans decide from the state at t.
        let (conflict, ego_in_lane) = match &scenario.geometry {
            Geometry::Merge(g) => (
                ConflictModel::Merge {
                    lane_boundary: g.boundary_d(),
                    lane_center: g.target_d(),
                },
                xi.d > g.boundary_d(),
            ),
            Geometry::Intersection(g) => (
                ConflictModel::Crossing {
                    human_zone: g.human_zone,
                    ego_zone: g.ego_zone,
                },
                false,
            ),
        };
        let view = EgoView {
            s: xi.s,
            v: xi.s_dot,
            d: xi.d,
            d_dot: xi.d_dot,
        };
        let states: Vec<HumanState> = self.humans.iter().map(|h| h.state).collect();
        let mut accels = Vec::with_capacity(self.humans.len());
        for (i, h) in self.humans.iter_mut().enumerate() {
            // The nearest vehicle ahead in the same lane (all humans of a scenario share theirs;
            // the ego counts once its centre is over the lane line).
            let mut leader: Option<Leader> = None;
            let mut consider = |s_ahead: f64, v_ahead: f64| {
                let gap = s_ahead - h.state.s - len;
                if s_ahead > h.state.s && leader.is_none_or(|l| gap < l.gap) {
                    leader = Some(Leader {
                        gap,
                        speed: v_ahead,
                    });
                }
            };
            for (j, o) in states.iter().enumerate() {
                if j != i {
                    consider(o.s, o.v);
                }
            }
            if ego_in_lane {
                consider(xi.s, xi.s_dot);
            }
            let decision = match &mut h.driver {
                Driver::Cei(d) => d.decide(h.state.s, h.state.v, &view, &conflict, leader, dt),
                Driver::Idm(p) => {
                    let a = p.accel(h.state.v, leader).clamp(-9.0, p.accel_max);
                    CeiDecision {
                        accel: a,
                        plan_accel: a,
                        perceived_risk: f64::NAN,
                        replanned: false,
                    }
                }
            };
            h.last = decision;
            accels.push(decision.accel);
        }
        // 2. The ego's planned control becomes a unicycle command.
        let cmd = command_from_path_control(&self.ego, &frame, nu, dt, &scenario.limits);
        self.ego = step_unicycle(&self.ego, &cmd, dt);
        self.ego_command = cmd;
        // 3. Everyone moves.
        for (h, a) in self.humans.iter_mut().zip(accels) {
            h.state = h.state.step(a, dt);
        }
        self.step += 1;
        self.t = f64::from(self.step) * dt;
        cmd
    }

    /// The index of the first human whose footprint overlaps the ego's.
    pub fn collision(&self, scenario: &Scenario) -> Option<usize> {
        let ego = scenario.ego_rect(&self.ego);
        self.humans
            .iter()
            .position(|h| ego.overlaps(&scenario.human_rect(&h.lane, h.state.s)))
    }
}
