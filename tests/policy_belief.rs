//! The policy belief (`beliefsteer::belief::policy`): a shadow CEI driver per type hypothesis,
//! run from what the ego sees, and its identified settings (`experiments/policy.toml`, written by
//! `beliefsteer fit-policy`).
//!
//! What this holds:
//! * **the shadow is the driver**: behind a sensor of 1 mm and 1 mm/s noise, the shadow at the
//!   scenario file's own setting of the true type plans, at every step of every episode, the
//!   driver's command within 0.02 m/s^2 (its optimum moves with the state it sees) and applies its
//!   acceleration within 0.02 m/s^2: the shadow sees the ego as the world shows it to the human,
//!   replans when the driver does, and follows the traffic ahead as the human does (a sensor
//!   without any noise would leave the filter's update singular);
//! * **identification**: the shipped settings, fitted per scenario on the training seed 11 without
//!   reading the scenario files' settings, lie near those settings (risk bounds within 0.03 and
//!   0.06, the preferred-speed offset within 0.5 m/s);
//! * **the confusion target**: behind the probing (exciting) ego, on 100 held-out episodes
//!   per type (seed 12), the shipped policy belief names the true type after 3 s in at least 80%
//!   of the episodes of every type, in both scenarios; its mean recall stays within the oracle's
//!   bound (a maximum-likelihood classifier that knows each type's true trajectory);
//! * the library file: it reads back what it writes, and a bad value is refused with its field;
//! * **the planners read it**: with the shipped planner file (`intents = "policy"`), the
//!   `pi_<intent>` of `ours`, `ap-ih`, `cc-mpc` and `ap-mp` equals, within 1e-12 at every step of
//!   two episodes per scenario, a policy belief fed the same episode's records; with
//!   `intents = "modes"` the two are more than 0.05 apart in over a quarter of the steps.

use beliefsteer::belief::policy::{PolicyBelief, PolicyLibrary, PolicySetting};
use beliefsteer::episode::{Recorder, StepRecord, run_episode};
use beliefsteer::experiment::confusion::{PolicyFollower, policy_confusion_matrices};
use beliefsteer::experiment::identify::{ExcitingEgo, with_type};
use beliefsteer::human::HumanType;
use beliefsteer::planner::{Planner, PlannerKind};
use beliefsteer::scenario::{Scenario, ScenarioKind};

fn file_setting(sc: &Scenario, ty: HumanType) -> PolicySetting {
    let t = sc
        .common
        .human
        .as_ref()
        .expect("a [human] table")
        .setting(ty);
    PolicySetting {
        risk_lower: t.risk_lower,
        risk_upper: t.risk_upper,
        speed_offset: t.speed_offset,
    }
}

struct Check<'a> {
    scenario: &'a Scenario,
    follower: PolicyFollower,
    steps: usize,
    plan_misses: usize,
    worst: f64,
}

impl Recorder for Check<'_> {
    fn on_step(&mut self, s: &StepRecord<'_>) {
        self.follower.observe(self.scenario, s);
        let plan = self.follower.belief.predicted_plans()[0];
        let accel = self.follower.belief.predicted_accels()[0];
        if (plan - s.decisions[0].plan_accel).abs() > 0.02 {
            self.plan_misses += 1;
        }
        self.worst = self.worst.max((accel - s.decisions[0].accel).abs());
        self.steps += 1;
    }
}

#[test]
fn the_shadow_at_the_true_setting_decides_what_the_driver_decides() {
    for kind in ScenarioKind::PAPER {
        let mut base = Scenario::builtin(kind);
        base.common.sensor.position_std = 1e-3;
        base.common.sensor.velocity_std = 1e-3;
        for ty in HumanType::ALL {
            let sc = with_type(&base, ty);
            for (trial, probing) in [(0, true), (1, true), (2, false), (3, false)] {
                let mut ego: Box<dyn Planner> = if probing {
                    Box::new(ExcitingEgo::default())
                } else {
                    PlannerKind::Idm.build()
                };
                let mut check = Check {
                    scenario: &sc,
                    follower: PolicyFollower::new(PolicyBelief::new(
                        &[file_setting(&sc, ty)],
                        0.3,
                        (0.05, 2.5),
                        1,
                    )),
                    steps: 0,
                    plan_misses: 0,
                    worst: 0.0,
                };
                run_episode(&sc, ego.as_mut(), 12, trial, &mut [&mut check]);
                println!(
                    "{kind} {ty:?} trial {trial}: {} steps, {} plans missed, applied acceleration off by {:.2e} m/s^2 at most",
                    check.steps, check.plan_misses, check.worst
                );
                assert!(check.steps >= 10, "{kind} {ty:?} trial {trial}");
                let post = check.follower.belief.posterior();
                assert!((post.iter().sum::<f64>() - 1.0).abs() < 1e-12, "{post:?}");
                assert_eq!(check.plan_misses, 0, "{kind} {ty:?} trial {trial}");
                assert!(check.worst < 0.02, "{kind} {ty:?} trial {trial}");
            }
        }
    }
}

#[test]
fn the_shipped_settings_are_identified_near_the_drivers() {
    let lib = PolicyLibrary::builtin();
    let prov = lib
        .provenance
        .as_ref()
        .expect("the shipped library was fitted");
    assert_eq!(prov.train_seed, 11);
    assert_eq!(prov.held_out_seed, 12);
    for kind in ScenarioKind::PAPER {
        let sc = Scenario::builtin(kind);
        let fitted = lib.settings(kind.name()).expect("both paper scenarios");
        for (got, ty) in fitted.into_iter().zip(HumanType::ALL) {
            let want = file_setting(&sc, ty);
            println!("{kind} {ty:?}: fitted {got:?}, the file's {want:?}");
            assert!(
                (got.risk_lower - want.risk_lower).abs() <= 0.03,
                "{kind} {ty:?}"
            );
            assert!(
                (got.risk_upper - want.risk_upper).abs() <= 0.06,
                "{kind} {ty:?}"
            );
            assert!(
                (got.speed_offset - want.speed_offset).abs() <= 0.5,
                "{kind} {ty:?}"
            );
        }
    }
    assert!(lib.settings("cei-merge").is_err());
}

#[test]
fn the_policy_belief_names_every_type_behind_the_probing_ego() {
    let lib = PolicyLibrary::builtin();
    let probing = || Box::new(ExcitingEgo::default()) as Box<dyn Planner>;
    for kind in ScenarioKind::PAPER {
        let ms = policy_confusion_matrices(kind, &lib, &probing, 100, &[1.0, 3.0], 12).unwrap();
        for m in &ms {
            println!("{}", m.to_markdown());
            let mean = m.recall().iter().sum::<f64>() / 3.0;
            assert!(m.oracle_mean() >= mean - 0.02, "{m:?}");
        }
        let at3 = &ms[1];
        assert_eq!(at3.after_seconds, 3.0);
        for (i, r) in at3.recall().iter().enumerate() {
            assert!(*r >= 0.8, "{kind}: type {i}: recall {r} at 3 s");
        }
    }
}

#[test]
fn the_policy_library_file_reads_back_and_names_bad_fields() {
    let lib = PolicyLibrary::builtin();
    let text = lib.to_toml("a header\nof two lines");
    let back: PolicyLibrary =
        beliefsteer::config::parse_named(&text, "back.toml").expect("it reads back");
    assert_eq!(back, lib);
    let bad = |from: &str, to: &str, field: &str| {
        let t = text.replacen(from, to, 1);
        assert_ne!(t, text, "{from}");
        let e = beliefsteer::config::parse_named::<PolicyLibrary>(&t, "bad.toml")
            .expect_err("refused")
            .to_string();
        assert!(e.contains(field), "{e}");
    };
    bad("outlier_share = ", "outlier_share = 1.5 #", "outlier_share");
    bad(
        "name = \"neutral\"",
        "name = \"calm\"",
        "scenario[0] (merge).type[1].name",
    );
    bad(
        "name = \"intersection\"",
        "name = \"merge\"",
        "scenario[1].name",
    );
    let upper = format!(
        "risk_upper = {}",
        lib.scenarios[0].types[0].setting.risk_upper
    );
    bad(
        &upper,
        "risk_upper = 0.01",
        "scenario[0] (merge).type[0] (aggressive).risk_upper",
    );
}

/// Feeds a policy belief of its own from the episode's records and compares it with the
/// planner's `pi_<intent>` at every step.
struct IntentCheck<'a> {
    scenario: &'a Scenario,
    follower: PolicyFollower,
    /// The largest difference between the planner's intents and the follower's posterior.
    worst: f64,
    steps: usize,
    /// Steps where the follower's posterior and the planner's differ by more than 0.05.
    apart: usize,
}

impl Recorder for IntentCheck<'_> {
    fn on_step(&mut self, s: &StepRecord<'_>) {
        // The planner decided this step's command from the observation of this step: the
        // follower takes the same observation before reading the planner's diagnostics.
        self.follower.observe(self.scenario, s);
        let post = self.follower.belief.posterior();
        let pi: Vec<f64> = ["aggressive", "neutral", "cooperative"]
            .iter()
            .map(|name| {
                let i = s
                    .diagnostic_names
                    .iter()
                    .position(|n| *n == format!("pi_{name}"))
                    .expect("a pi_<intent> diagnostic");
                s.diagnostics[i]
            })
            .collect();
        let d = pi
            .iter()
            .zip(&post)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        self.worst = self.worst.max(d);
        if d > 0.05 {
            self.apart += 1;
        }
        self.steps += 1;
    }
}

#[test]
fn every_belief_carrying_planner_weights_its_intents_by_the_policy_belief() {
    use beliefsteer::planner::PlannerConfig;
    let lib = PolicyLibrary::builtin();
    let policy = PlannerConfig::default();
    let modes = PlannerConfig::from_toml_str("intents = \"modes\"\n", "modes.toml").unwrap();
    for kind in [ScenarioKind::MERGE, ScenarioKind::INTERSECTION] {
        let sc = Scenario::builtin(kind);
        for planner in [
            PlannerKind::Ours,
            PlannerKind::ApIh,
            PlannerKind::CcMpc,
            PlannerKind::ApMp,
        ] {
            let (mut steps_modes, mut apart_modes) = (0, 0);
            for trial in 0..2 {
                for (config, with_policy) in [(&policy, true), (&modes, false)] {
                    let belief = lib.belief(kind.name()).unwrap();
                    let mut check = IntentCheck {
                        scenario: &sc,
                        follower: PolicyFollower::new(belief),
                        worst: 0.0,
                        steps: 0,
                        apart: 0,
                    };
                    let mut p = planner.build_with(config);
                    run_episode(&sc, p.as_mut(), 31, trial, &mut [&mut check]);
                    assert!(check.steps > 10, "{planner} {}", kind.name());
                    if with_policy {
                        assert!(
                            check.worst < 1e-12,
                            "{planner} in the {} trial {trial}: its intents differ from the policy belief's by {}",
                            kind.name(),
                            check.worst
                        );
                    } else {
                        steps_modes += check.steps;
                        apart_modes += check.apart;
                    }
                }
            }
            // With the mode library's own intents the two beliefs part (the switch is real).
            assert!(
                apart_modes * 4 > steps_modes,
                "{planner} in the {}: with intents = \"modes\" its pi is within 0.05 of the policy belief's in {} of {steps_modes} steps",
                kind.name(),
                steps_modes - apart_modes
            );
        }
    }
}
