//! The symmetric merge (`cei-merge`) as a scenario: CEI against CEI through the world and the
//! episode loop (the `cei` planner as the ego) reproduces the original's loop
//! (`scenario::cei_merge::run_pair`) run for run; swapping the cars swaps the result; the
//! driver's behaviour in numbers; other planners run there with a one-dimensional ego; bad input
//! is refused with the field named; and the `cei` planner at the intersection.

use beliefsteer::episode::{TraceRecorder, run_episode};
use beliefsteer::planner::{PlannerConfig, PlannerKind};
use beliefsteer::scenario::cei_merge::{First, PairCar, Track, run_pair};
use beliefsteer::scenario::{Scenario, ScenarioKind};
use beliefsteer::sim::{EpisodeMetrics, Outcome};

/// The built-in file with exact starts and the human's bounds set.
fn scenario(ego: (f64, f64), human: (f64, f64), human_bounds: (f64, f64)) -> Scenario {
    let text = ScenarioKind::CEI_MERGE
        .builtin_text()
        .replace(
            "ego_d = [0.0, 0.0]",
            &format!("ego_d = [{0:?}, {0:?}]", ego.0),
        )
        .replace(
            "ego_speed = [10.0, 10.0]",
            &format!("ego_speed = [{0:?}, {0:?}]", ego.1),
        )
        .replace(
            "human_d = [0.0, 6.0]",
            &format!("human_d = [{0:?}, {0:?}]", human.0),
        )
        .replace(
            "human_speed = [9.0, 11.0]",
            &format!("human_speed = [{0:?}, {0:?}]", human.1),
        )
        .replace(
            "risk_lower = 0.15",
            &format!("risk_lower = {:?}", human_bounds.0),
        )
        .replace(
            "risk_upper = 0.55",
            &format!("risk_upper = {:?}", human_bounds.1),
        );
    Scenario::from_toml_str(&text, "test").unwrap()
}

fn cei_vs_cei(
    ego: (f64, f64, f64, f64),
    human: (f64, f64, f64, f64),
) -> (EpisodeMetrics, beliefsteer::episode::Trace) {
    let sc = scenario((ego.0, ego.1), (human.0, human.1), (human.2, human.3));
    let mut config = PlannerConfig::default();
    config.cei.risk_lower = ego.2;
    config.cei.risk_upper = ego.3;
    let mut planner = PlannerKind::Cei.build_with(&config);
    let mut rec = TraceRecorder::default();
    let s = run_episode(&sc, planner.as_mut(), 0, 0, &mut [&mut rec]);
    (s.metrics, rec.trace)
}

fn col(m: &EpisodeMetrics, name: &str) -> f64 {
    m.scenario
        .iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("no column {name}"))
        .1
}

const SETTINGS: [(f64, f64); 3] = [(0.05, 0.3), (0.15, 0.55), (0.3, 0.85)];

/// The episode loop with the `cei` planner against the scenario's CEI human is the original's
/// loop: the same order at the merge point, the same merge times and speeds, on a grid of
/// starts and settings.
#[test]
fn cei_against_cei_in_the_world_is_the_pair_run() {
    let track = Track::default();
    let mut n = 0;
    for (ve, vh, off) in [
        (10.0, 10.0, 3.0),
        (9.0, 11.0, 0.0),
        (11.0, 9.0, -1.0),
        (10.0, 9.0, 6.0),
    ] {
        for &(el, eu) in &SETTINGS {
            for &(hl, hu) in &SETTINGS {
                let (de, dh) = if off >= 0.0 { (off, 0.0) } else { (0.0, -off) };
                let (m, _) = cei_vs_cei((de, ve, el, eu), (dh, vh, hl, hu));
                let pair = run_pair(
                    &track,
                    &PairCar {
                        d0: de,
                        v0: ve,
                        risk_lower: el,
                        risk_upper: eu,
                    },
                    &PairCar {
                        d0: dh,
                        v0: vh,
                        risk_lower: hl,
                        risk_upper: hu,
                    },
                );
                let first = match pair.first {
                    First::Left => (1.0, 0.0),
                    First::Right => (0.0, 1.0),
                    First::Neither => (0.0, 0.0),
                };
                let case = format!("{ve}/{vh} offset {off} ego {el}/{eu} human {hl}/{hu}");
                assert_eq!(
                    (col(&m, "ego_first"), col(&m, "human_first")),
                    first,
                    "{case}"
                );
                for (name, want) in [
                    ("ego_merge_time", pair.merge_time[0]),
                    ("human_merge_time", pair.merge_time[1]),
                ] {
                    let got = col(&m, name);
                    match want {
                        Some(w) => assert!((got - w).abs() < 1e-6, "{case}: {name} {got} {w}"),
                        None => assert!(got.is_nan(), "{case}: {name} {got}"),
                    }
                }
                assert!(
                    (col(&m, "ego_v_min") - pair.v_min[0]).abs() < 1e-6,
                    "{case}"
                );
                assert!(
                    (col(&m, "human_v_min") - pair.v_min[1]).abs() < 1e-6,
                    "{case}"
                );
                // Each car's replans, the first plan included.
                assert_eq!(
                    (col(&m, "ego_replans"), col(&m, "human_replans")),
                    (f64::from(pair.replans[0]), f64::from(pair.replans[1])),
                    "{case}"
                );
                n += 1;
            }
        }
    }
    assert_eq!(n, 36);
}

/// Swapping the cars (starts and settings) swaps the result: the outcome and the order exactly,
/// the numbers to 1e-6 (the world holds the ego as a position, so its travelled distance carries
/// a rounding of about 1e-14 m that the agent's bisections can amplify; the pair runs of the
/// original's loop, which hold both as distances, are exactly symmetric: `tests/cei_reference.rs`).
#[test]
fn swapping_the_cars_swaps_the_result() {
    for (a, b) in [
        ((3.0, 10.0, 0.05, 0.3), (0.0, 10.0, 0.15, 0.55)),
        ((0.0, 9.0, 0.3, 0.85), (1.0, 11.0, 0.05, 0.3)),
    ] {
        let (m1, _) = cei_vs_cei(a, b);
        let (m2, _) = cei_vs_cei(b, a);
        assert_eq!(m1.outcome, m2.outcome);
        assert_eq!(col(&m1, "ego_first"), col(&m2, "human_first"));
        for (x, y) in [
            ("ego_merge_time", "human_merge_time"),
            ("ego_v_min", "human_v_min"),
            ("ego_v_final", "human_v_final"),
        ] {
            let (p, q) = (col(&m1, x), col(&m2, y));
            assert!(
                (p - q).abs() < 1e-6 || (p.is_nan() && q.is_nan()),
                "{x}: {p} {q}"
            );
        }
    }
}

/// The driver's behaviour (the pair runs of the original's loop): a car ahead by 3 or 6 m and
/// not slower goes first, whatever the two settings (36 pairs; the original: all 36); a
/// low-tolerance driver sheds more speed than a high-tolerance one in mixed pairs.
#[test]
fn the_drivers_behaviour_in_numbers() {
    let track = Track::default();
    let car = |d0, v0, (l, u): (f64, f64)| PairCar {
        d0,
        v0,
        risk_lower: l,
        risk_upper: u,
    };
    let mut ahead_first = (0, 0);
    for &s1 in &SETTINGS {
        for &s2 in &SETTINGS {
            for (off, dv) in [(3.0, 0.0), (6.0, 0.0), (3.0, 1.0), (6.0, 1.0)] {
                let r = run_pair(&track, &car(off, 10.0 + dv, s1), &car(0.0, 10.0, s2));
                ahead_first.0 += usize::from(r.first == First::Left);
                ahead_first.1 += 1;
            }
        }
    }
    assert_eq!(ahead_first.0, ahead_first.1, "{ahead_first:?}");
    // Mixed pairs (the cautious setting against the bold one, on either side) at equal speeds
    // and offsets up to 3 m: the cautious driver loses more speed. (The original, on the same
    // 30 pairs of the reference grid: in 26, by 1.84 m/s on average against 0.00.)
    let (mut more, mut n, mut loss_c, mut loss_b) = (0, 0, 0.0, 0.0);
    for v in [9.0, 10.0, 11.0] {
        for off in [-3.0f64, -1.0, 0.0, 1.0, 3.0] {
            let (dl, dr) = (off.max(0.0), (-off).max(0.0));
            for cautious_left in [true, false] {
                let (sl, sr) = if cautious_left {
                    (SETTINGS[0], SETTINGS[2])
                } else {
                    (SETTINGS[2], SETTINGS[0])
                };
                let r = run_pair(&track, &car(dl, v, sl), &car(dr, v, sr));
                let (c, b) = if cautious_left { (0, 1) } else { (1, 0) };
                let (lc, lb) = (v - r.v_min[c], v - r.v_min[b]);
                more += usize::from(lc > lb);
                loss_c += lc;
                loss_b += lb;
                n += 1;
            }
        }
    }
    let (loss_c, loss_b) = (loss_c / n as f64, loss_b / n as f64);
    println!("cautious loses more speed in {more}/{n}: {loss_c:.2} m/s against {loss_b:.2} m/s");
    assert!(more * 10 >= n * 8, "{more}/{n}");
    assert!(loss_c > loss_b + 1.0, "{loss_c} {loss_b}");
}

/// `idm` and `ours` run on the one-dimensional ego (the lateral control is ignored), and the
/// records carry the scenario's columns.
#[test]
fn other_planners_run_with_a_one_dimensional_ego() {
    let sc = Scenario::builtin(ScenarioKind::CEI_MERGE);
    for kind in [PlannerKind::Idm, PlannerKind::Ours] {
        let mut planner = kind.build();
        let mut rec = TraceRecorder::default();
        let s = run_episode(&sc, planner.as_mut(), 3, 1, &mut [&mut rec]);
        assert_ne!(s.metrics.outcome, Outcome::RampEnd);
        assert_eq!(s.metrics.scenario.len(), 14, "{:?}", s.metrics.scenario);
        // They replan at every step and report no replans of their own.
        assert!(col(&s.metrics, "ego_replans").is_nan());
        let path = sc.ego_path();
        for r in &rec.trace.rows {
            let xi = path.path_state(&r.ego);
            assert!(xi.d.abs() < 1e-9, "{kind:?}: off its lane at {}", r.t);
        }
    }
}

#[test]
fn bad_input_names_the_field() {
    let base = ScenarioKind::CEI_MERGE.builtin_text();
    for (from, to, field) in [
        (
            "risk_lower = 0.15",
            "risk_lower = 0.01",
            "driver.risk_lower",
        ),
        ("risk_upper = 0.55", "risk_upper = 0.1", "driver.risk_upper"),
        (
            "ego_speed = [10.0, 10.0]",
            "ego_speed = [-1.0, 10.0]",
            "initial.ego_speed",
        ),
        ("human_d = [0.0, 6.0]", "human_d = [47.0, 47.0]", "initial"),
    ] {
        let text = base.replace(from, to).replace(
            "ego_d = [0.0, 0.0]",
            if field == "initial" {
                "ego_d = [47.0, 47.0]"
            } else {
                "ego_d = [0.0, 0.0]"
            },
        );
        let e = Scenario::from_toml_str(&text, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains(field), "{field}: {e}");
    }
    let e = beliefsteer::config::parse_named::<PlannerConfig>("[cei]\nrisk_lower = 2.0", "p.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("cei.risk_lower"), "{e}");
}

/// The `cei` planner at the intersection is the CEI driver with the crossing's zones swapped:
/// its first command is what a driver built by hand from that conflict decides, it never falls
/// back, and CEI-against-CEI crossings complete (measured: 9 of the 10 starts of seed 0, no
/// collision; trial 4 is a stand-off); in the merge, which needs a lane change, it brakes and
/// says why.
#[test]
fn the_cei_planner_crosses_the_intersection_and_refuses_the_merge() {
    use beliefsteer::human::cei::{CeiAgent, CeiAgentParams, ConflictBounds, OtherCar};
    let sc = Scenario::builtin(ScenarioKind::INTERSECTION);
    let human = sc.model.cei_conflict().unwrap();
    let ego = sc.model.ego_cei_conflict().unwrap();
    let (ConflictBounds::Crossing { own: ho, other: hx }, ConflictBounds::Crossing { own, other }) =
        (human.bounds, ego.bounds)
    else {
        panic!("a crossing")
    };
    assert_eq!((own, other), (hx, ho));
    let (mut done, mut collided) = (0, 0);
    for trial in 0..10 {
        let mut planner = PlannerKind::Cei.build();
        let mut rec = TraceRecorder::default();
        let s = run_episode(&sc, planner.as_mut(), 0, trial, &mut [&mut rec]);
        let rows = &rec.trace.rows;
        assert!(
            rows.iter()
                .all(|r| r.action.as_ref().is_none_or(|a| a.fallback.is_none()))
        );
        // The first step by hand: the planner sees the human with the sensor noise, so build the
        // driver from what it saw (the trace's observed human) and compare the commands.
        let init = sc.initial_condition(0, trial);
        let p = PlannerConfig::default().cei;
        let mut agent = CeiAgent::new(CeiAgentParams::in_conflict(
            p.risk_lower,
            p.risk_upper,
            init.ego.v,
            &ego,
        ));
        let a = rows[0].action.as_ref().unwrap();
        // (The human's acceleration before its first step is 0.)
        let (s_h, v_h) = a.observed[0];
        let path = sc.ego_path().path_state(&init.ego);
        let out = agent.decide(
            path.s,
            init.ego.v,
            &OtherCar {
                d: s_h,
                v: v_h,
                a: 0.0,
                lateral: None,
            },
        );
        assert_eq!(
            a.control.a_s,
            ego.vehicle.max_accel * out.u,
            "trial {trial}"
        );
        done += usize::from(s.metrics.outcome == Outcome::Success);
        collided += usize::from(s.metrics.outcome == Outcome::Collision);
    }
    println!(
        "cei against the CEI human at the intersection: {done} of 10 crossed, {collided} collisions"
    );
    assert!(
        done >= 7 && collided == 0,
        "{done} crossed, {collided} collided"
    );
    let merge = Scenario::builtin(ScenarioKind::MERGE);
    let mut planner = PlannerKind::Cei.build();
    let mut rec = TraceRecorder::default();
    run_episode(&merge, planner.as_mut(), 0, 0, &mut [&mut rec]);
    let first = rec.trace.rows[0].action.as_ref().unwrap();
    assert!(
        first
            .fallback
            .as_deref()
            .is_some_and(|f| f.contains("one-dimensional driver")),
        "{:?}",
        first.fallback
    );
}
