//! Tests of `beliefsteer::planner::ours`.

use beliefsteer::backend::Backend;
use beliefsteer::belief::modes::ModeLibrary;
use beliefsteer::planner::ours::*;
use beliefsteer::planner::{Observation, Plan, PlanStatus, Planner, PlannerContext};

/// `ours` whose evaluator could not be made (as on a backend that refuses the model).
struct NoEvaluator(OursPlanner);

impl Planner for NoEvaluator {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn diagnostic_names(&self) -> Vec<String> {
        self.0.diagnostic_names()
    }
    fn reset(&mut self, ctx: &PlannerContext<'_>) {
        self.0.reset(ctx);
        self.0
            .refuse_evaluator("backend `wgpu`: field `horizon` = 99: refused");
    }
    fn plan(&mut self, obs: &Observation<'_>, diagnostics: &mut [f64]) -> Plan {
        self.0.plan(obs, diagnostics)
    }
}

#[test]
fn without_an_evaluator_every_step_falls_back_saying_why() {
    use beliefsteer::scenario::{Scenario, ScenarioKind};
    let sc = Scenario::builtin(ScenarioKind::MERGE);
    let p = OursPlanner::new("ours", OursParams::default(), ModeLibrary::builtin())
        .with_backend(Backend::Reference);
    let mut planner = NoEvaluator(p);
    // A few steps from the episode's start, observed exactly.
    let world = beliefsteer::sim::World::new(&sc, &sc.initial_condition(0, 0));
    planner.reset(&PlannerContext {
        scenario: &sc,
        seed: 0,
        trial: 0,
        traced: true,
    });
    let others: Vec<beliefsteer::planner::ObservedVehicle> = world
        .humans
        .iter()
        .enumerate()
        .map(|(id, h)| beliefsteer::planner::ObservedVehicle {
            id,
            lane: h.lane,
            s: h.state.s,
            v: h.state.v,
            a: 0.0,
        })
        .collect();
    let mut diagnostics = vec![f64::NAN; planner.diagnostic_names().len()];
    for step in 0..5 {
        let obs = Observation {
            step,
            t: f64::from(step) * sc.dt,
            ego: world.ego,
            ego_path: sc.ego_path().path_state(&world.ego),
            last_command: world.ego_command,
            others: &others,
        };
        let plan = planner.plan(&obs, &mut diagnostics);
        let PlanStatus::Fallback(why) = plan.status else {
            panic!("step {step}: a nominal plan without an evaluator");
        };
        assert!(
            why.contains("no evaluator") && why.contains("horizon"),
            "{why}"
        );
    }
}
