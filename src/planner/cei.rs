//! `cei`: the ego driven by the same CEI agent as the simulated human
//! ([`crate::human::cei`]), with its risk bounds and preferred speed from the planner
//! file's `[cei]` table, so that a run of `cei` in the symmetric merge (`cei-merge`) is a
//! CEI-against-CEI episode.
//!
//! It needs a scenario in which a one-dimensional driver can do the ego's maneuver, one that
//! supplies [`crate::scenario::ScenarioModel::ego_cei_conflict`]: `cei-merge` (the symmetric
//! track, seen alike from either car) and the intersection (the crossing with the zones
//! swapped; the ego keeps its lane). In the merge the ego must also change lanes, which the
//! driver cannot, so there it brakes and reports why. It sees the human as the human sees it:
//! the other car's travelled distance, speed and net acceleration (with the scenario's sensor
//! noise on the first two; `cei-merge` turns it off). Its command is `max_accel u` along its
//! lane. Its other parameters (horizon, belief rate, memory, saturation time, spreads) are the
//! original's, not the scenario file's `[human]` values, which are the humans'; the shipped
//! files keep the two equal.

use super::{Observation, Plan, PlanStatus, Planner, PlannerContext};
use crate::config::FieldError;
use crate::human::cei::{CeiAgent, CeiAgentParams, CeiConflict, OtherCar};
use crate::vehicle::PathControl;
use serde::Deserialize;

/// The `[cei]` table.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CeiPlannerParams {
    /// Perceived-risk bounds, in [0.05, 1]. Defaults 0.15 and 0.55.
    pub risk_lower: f64,
    pub risk_upper: f64,
    /// Its preferred speed (m/s); its initial speed when left out.
    pub preferred_speed: Option<f64>,
}

impl Default for CeiPlannerParams {
    fn default() -> Self {
        Self {
            risk_lower: 0.15,
            risk_upper: 0.55,
            preferred_speed: None,
        }
    }
}

impl CeiPlannerParams {
    /// Checks the ranges; the message names `cei.FIELD`.
    pub fn validate(&self) -> Result<(), FieldError> {
        crate::scenario::config::check_risk_bounds("cei", self.risk_lower, self.risk_upper)?;
        if let Some(v) = self.preferred_speed
            && !(v.is_finite() && (0.0..=70.0).contains(&v))
        {
            return Err(FieldError::new(
                "cei.preferred_speed",
                v,
                "must be in [0, 70] m/s",
            ));
        }
        Ok(())
    }
}

const DIAGNOSTICS: [&str; 5] = [
    "u",
    "perceived_risk",
    "replanned",
    "replans",
    "failed_solves",
];

/// The `cei` planner.
pub struct CeiPlanner {
    params: CeiPlannerParams,
    conflict: Option<CeiConflict>,
    agent: Option<CeiAgent>,
}

impl CeiPlanner {
    pub fn new(params: CeiPlannerParams) -> Self {
        Self {
            params,
            conflict: None,
            agent: None,
        }
    }
}

impl Planner for CeiPlanner {
    fn name(&self) -> &str {
        "cei"
    }

    fn diagnostic_names(&self) -> Vec<String> {
        DIAGNOSTICS.iter().map(|s| s.to_string()).collect()
    }

    fn reset(&mut self, ctx: &PlannerContext<'_>) {
        self.conflict = ctx.scenario.model.ego_cei_conflict();
        self.agent = None;
    }

    fn plan(&mut self, obs: &Observation<'_>, diag: &mut [f64]) -> Plan {
        let Some(conflict) = self.conflict else {
            return Plan {
                control: PathControl {
                    a_s: -3.0,
                    a_d: 0.0,
                },
                status: PlanStatus::Fallback(
                    "the cei planner needs a scenario in which a one-dimensional driver can do \
                     the ego's maneuver (cei-merge, intersection)"
                        .into(),
                ),
            };
        };
        let p = self.params;
        let agent = self.agent.get_or_insert_with(|| {
            CeiAgent::new(CeiAgentParams::in_conflict(
                p.risk_lower,
                p.risk_upper,
                p.preferred_speed.unwrap_or(obs.ego.v),
                &conflict,
            ))
        });
        let Some(h) = obs.others.first() else {
            return Plan::nominal(0.0, 0.0);
        };
        let out = agent.decide(
            obs.ego_path.s,
            obs.ego.v,
            &OtherCar {
                d: h.s,
                v: h.v,
                a: h.a,
                lateral: None,
            },
        );
        diag[0] = out.u;
        diag[1] = out.risk;
        diag[2] = f64::from(u8::from(out.replanned.is_some()));
        diag[3] = f64::from(agent.replans());
        diag[4] = f64::from(agent.failures());
        Plan::nominal(conflict.vehicle.max_accel * out.u, 0.0)
    }
}
