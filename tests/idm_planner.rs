//! The `idm` reference planner: its gap acceptance decides as specified on hand-made
//! observations, and over many trials it never collides.

use beliefsteer::episode::run_episode;
use beliefsteer::planner::{
    IdmPlanner, IdmPlannerParams, Observation, ObservedVehicle, Planner, PlannerContext,
    PlannerKind,
};
use beliefsteer::scenario::{Interaction, Scenario, ScenarioKind};
use beliefsteer::sim::Outcome;
use beliefsteer::vehicle::{EgoState, UnicycleCommand};

fn observe<'a>(sc: &Scenario, ego: EgoState, others: &'a [ObservedVehicle]) -> Observation<'a> {
    Observation {
        step: 0,
        t: 0.0,
        ego,
        ego_path: sc.ego_path().path_state(&ego),
        last_command: UnicycleCommand::default(),
        others,
    }
}

fn planner(sc: &Scenario) -> IdmPlanner {
    let mut p = IdmPlanner::new(IdmPlannerParams::default());
    p.reset(&PlannerContext {
        scenario: sc,
        seed: 0,
        trial: 0,
        traced: false,
    });
    p
}

#[test]
fn merge_gap_acceptance() {
    let sc = Scenario::builtin(ScenarioKind::MERGE);
    let Interaction::Merge { ramp_end, .. } = sc.interaction() else {
        unreachable!()
    };
    let main_lane = sc.initial_condition(0, 0).humans[0].lane;
    let ego = EgoState {
        x: 10.0,
        y: -3.5,
        heading: 0.0,
        v: 10.0,
    };
    let car = |s: f64, v: f64| ObservedVehicle {
        id: 0,
        lane: main_lane,
        s,
        v,
        a: 0.0,
    };
    let mut d = [f64::NAN; 3];
    // Empty main lane: it steers left at once.
    let plan = planner(&sc).plan(&observe(&sc, ego, &[]), &mut d);
    assert_eq!(d[0], 1.0);
    assert!(plan.control.a_d > 0.0);
    // Lead 30 m ahead at the same speed, lag 30 m behind: the gap is accepted (needs
    // 2 + 0.6 * 10 = 8 m ahead and 2 + 0.8 * 10 = 10 m behind).
    let others = [car(10.0 + 4.5 + 30.0, 10.0), car(10.0 - 4.5 - 30.0, 10.0)];
    let plan = planner(&sc).plan(&observe(&sc, ego, &others), &mut d);
    assert_eq!(d[0], 1.0);
    assert!((d[1] - 30.0).abs() < 1e-9 && (d[2] - 30.0).abs() < 1e-9);
    assert!(plan.control.a_d > 0.0);
    // Lag 9 m behind and 2 m/s faster: it needs 2 + 8 + 3 = 13 m; rejected, and it drops back
    // behind the lag car (brakes) instead of steering in.
    let others = [car(10.0 + 4.5 + 30.0, 10.0), car(10.0 - 4.5 - 9.0, 12.0)];
    let plan = planner(&sc).plan(&observe(&sc, ego, &others), &mut d);
    assert_eq!(d[0], 0.0);
    assert!(plan.control.a_d.abs() < 1e-12);
    assert!(plan.control.a_s < -1.0, "{}", plan.control.a_s);
    // Near the end of the ramp it stops short of it.
    let end = EgoState {
        x: ramp_end - 2.25 - 3.0,
        y: -3.5,
        heading: 0.0,
        v: 8.0,
    };
    let others = [car(end.x, 8.0)];
    let plan = planner(&sc).plan(&observe(&sc, end, &others), &mut d);
    assert!(plan.control.a_s < -5.0, "{}", plan.control.a_s);
}

#[test]
fn intersection_gap_acceptance() {
    let sc = Scenario::builtin(ScenarioKind::INTERSECTION);
    let Interaction::Crossing {
        ego_zone,
        human_zone,
    } = sc.interaction()
    else {
        unreachable!()
    };
    let cross_lane = sc.initial_condition(0, 0).humans[0].lane;
    // The ego 10 m before its zone at 5 m/s.
    let ego = EgoState {
        x: 1.75,
        y: ego_zone.0 - 10.0,
        heading: std::f64::consts::FRAC_PI_2,
        v: 5.0,
    };
    let human = |s: f64, v: f64| {
        [ObservedVehicle {
            id: 0,
            lane: cross_lane,
            s,
            v,
            a: 0.0,
        }]
    };
    let mut d = [f64::NAN; 3];
    // The human 60 m away: it enters in 10 s; the ego clears its 18 m in about 2.6 s. Go.
    let plan = planner(&sc).plan(&observe(&sc, ego, &human(human_zone.0 - 60.0, 6.0)), &mut d);
    assert_eq!(d[0], 1.0);
    assert!(plan.control.a_s > 0.0);
    // The human arriving in 2 s: stop (IDM toward the stop line brakes).
    let plan = planner(&sc).plan(&observe(&sc, ego, &human(human_zone.0 - 12.0, 6.0)), &mut d);
    assert_eq!(d[0], 0.0);
    assert!(plan.control.a_s < -1.0, "{}", plan.control.a_s);
    // The human already past the zone: go.
    let plan = planner(&sc).plan(&observe(&sc, ego, &human(human_zone.1 + 0.1, 6.0)), &mut d);
    assert_eq!(d[0], 1.0);
    assert!(plan.control.a_s > 0.0);
}

#[test]
fn idm_never_collides_over_200_trials() {
    for kind in ScenarioKind::PAPER {
        let sc = Scenario::builtin(kind);
        let mut p = PlannerKind::Idm.build();
        let mut outcomes = std::collections::BTreeMap::new();
        for trial in 0..200 {
            let s = run_episode(&sc, p.as_mut(), 11, trial, &mut []);
            *outcomes.entry(s.metrics.outcome.name()).or_insert(0) += 1;
            assert_ne!(
                s.metrics.outcome,
                Outcome::Collision,
                "{kind} trial {trial}"
            );
        }
        println!("{kind}: {outcomes:?}");
        // It completes most episodes; the intersection's failures are deadlocks with humans
        // that wait for it as it waits for them.
        assert!(
            outcomes.get("success").copied().unwrap_or(0) >= 170,
            "{kind}: {outcomes:?}"
        );
    }
}
