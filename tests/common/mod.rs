//! Helpers shared by the integration tests: scripted egos and scenario variants.
#![allow(dead_code)]

use beliefsteer::human::HumanType;
use beliefsteer::planner::{Observation, Plan, Planner, PlannerContext};
use beliefsteer::scenario::{Scenario, ScenarioKind};

/// The paper's scenario with every interacting human of type `ty` and `traffic` further cars.
pub fn scenario_with(kind: ScenarioKind, ty: HumanType, traffic: Option<u32>) -> Scenario {
    let base = kind.builtin_text();
    let weights = match ty {
        HumanType::Aggressive => "[1.0, 0.0, 0.0]",
        HumanType::Neutral => "[0.0, 1.0, 0.0]",
        HumanType::Cooperative => "[0.0, 0.0, 1.0]",
    };
    let mut text = base.replace(
        "type_weights = [1.0, 1.0, 1.0]",
        &format!("type_weights = {weights}"),
    );
    if let Some(n) = traffic {
        text = text.replace("count = 2", &format!("count = {n}"));
    }
    Scenario::from_toml_str(&text, "test").unwrap()
}

/// An ego following a fixed rule: longitudinal acceleration `a_s` until `until` seconds (then
/// holding its speed), and a lateral PD law toward `d_target` starting at `lateral_from` seconds.
pub struct Scripted {
    pub a_s: f64,
    pub until: f64,
    pub d_target: f64,
    pub lateral_from: f64,
}

impl Planner for Scripted {
    fn name(&self) -> &str {
        "scripted"
    }
    fn reset(&mut self, _ctx: &PlannerContext<'_>) {}
    fn plan(&mut self, obs: &Observation<'_>, _d: &mut [f64]) -> Plan {
        let a_s = if obs.t < self.until { self.a_s } else { 0.0 };
        let target = if obs.t >= self.lateral_from {
            self.d_target
        } else {
            0.0
        };
        let xi = obs.ego_path;
        let a_d = (2.0 * (target - xi.d) - 2.6 * xi.d_dot).clamp(-2.5, 2.5);
        Plan::nominal(a_s, a_d)
    }
}
