//! The world state and its step: every human decides from the state at `t` (simultaneously with
//! the ego's planner), then everyone moves by `dt`.

use crate::human::CeiDecision;
pub use crate::human::Driver;
use crate::human::cei::OtherCar;
use crate::human::idm::Leader;
use crate::scenario::{InitialCondition, Scenario};
use crate::vehicle::{EgoState, HumanState, Lane, PathControl, UnicycleCommand};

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
        let humans = init
            .humans
            .iter()
            .map(|start| {
                let driver = scenario
                    .model
                    .driver(&scenario.common, start, init.human_type);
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
        let xi = scenario.ego_path().path_state(&self.ego);
        let len = scenario.footprint.length;
        // 1. Humans decide from the state at t.
        let view = scenario.model.human_view(&self.ego, &xi);
        let states: Vec<HumanState> = self.humans.iter().map(|h| h.state).collect();
        // The ego's net acceleration as the humans see it (the command it applied over the last
        // step less the scenario's resistance at its speed now).
        let ego_accel = scenario
            .model
            .net_acceleration(self.ego_command.accel, self.ego.v);
        let seen = OtherCar {
            d: view.d,
            v: view.v,
            a: ego_accel,
            lateral: view.lateral,
        };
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
            if view.ego_in_lane {
                consider(xi.s, xi.s_dot);
            }
            let decision = match &mut h.driver {
                Driver::Cei { agent, follow } => {
                    let out = agent.decide(h.state.s, h.state.v, &seen);
                    let plan = agent.params.vehicle.max_accel * out.u;
                    let accel = match (follow, leader) {
                        (Some(idm), Some(l)) => plan.min(idm.accel(h.state.v, Some(l)).max(-9.0)),
                        _ => plan,
                    };
                    CeiDecision {
                        accel,
                        plan_accel: plan,
                        perceived_risk: out.risk,
                        replanned: out.replanned.is_some(),
                    }
                }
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
        // 2. The ego follows its planned control by the scenario's dynamics.
        let (ego, cmd) = scenario.model.step_ego(&self.ego, nu, dt, &scenario.limits);
        self.ego = ego;
        self.ego_command = cmd;
        // 3. Everyone moves.
        for (h, a) in self.humans.iter_mut().zip(accels) {
            h.state = scenario.model.step_human(&h.state, a, dt);
        }
        self.step += 1;
        self.t = f64::from(self.step) * dt;
        cmd
    }

    /// The index of the first human whose footprint overlaps the ego's.
    pub fn collision(&self, scenario: &Scenario) -> Option<usize> {
        self.humans
            .iter()
            .position(|h| scenario.collides(&self.ego, &h.lane, h.state.s))
    }
}
