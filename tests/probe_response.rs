//! The probe-response diagnostic on the shipped (identified) library and on the hand-written
//! one, from the same 30 starts per scenario and type of the fit's held-out seed 12
//! (`beliefsteer probe-response` runs 100).
//!
//! What it measures, and what this test holds (the targets are 80% sign agreement and a
//! confusion diagonal of 0.8 in every row at 3 s behind the probing ego):
//! * the diagnostic's invariants: every (scenario, type, probe) cell is there, measured on
//!   starts that lasted, and a cell agrees exactly by the rule (a reaction above the sensor's
//!   noise needs a prediction of its sign; no reaction needs a prediction below the noise);
//! * the measured responses, which are the driver's and do not depend on the library: in the
//!   merge a pressing ego makes every type slow down by 2 s after the onset, a creeping one the
//!   neutral and cooperative types, and a braking one changes nothing; at the intersection a
//!   pressing ego makes every type *speed up* (it clears the crossing sooner) and a braking one
//!   makes the neutral and cooperative types slow down;
//! * that the identified library predicts both: its crossing scale is negative (fitted from
//!   both signs, kept for its sign agreement on the training seed), so every intent answers a
//!   press at the intersection by speeding up and a press in the merge by slowing down, and it
//!   meets the 80% sign agreement (100% on the 100 starts of `beliefsteer probe-response`); the
//!   hand-written library predicts no speeding up at the intersection;
//! * the confusion matrices: the identified library's smallest recall at 3 s behind the probing
//!   ego is no worse than the expert library's. Neither reaches 80% in every row. The oracle
//!   (a classifier that knows each type's true trajectory from each start) shows that the
//!   observations hold the information: its mean recall is above every belief's, and above 0.8
//!   at 3 s behind the probing ego. What keeps the belief from it is the library's
//!   per-intent mixtures, which overlap.

use beliefsteer::belief::ModeLibrary;
use beliefsteer::belief::policy::PolicyLibrary;
use beliefsteer::experiment::probe_response::{ProbeResponseOptions, probe_response};

fn recalls<'a>(
    r: &'a beliefsteer::experiment::probe_response::ProbeResponse,
    ego: &'a str,
    at: f64,
) -> Vec<f64> {
    r.matrices("modes", ego)
        .filter(|m| m.after_seconds == at)
        .flat_map(|m| m.recall())
        .collect()
}

#[test]
fn probe_responses_of_the_driver_and_of_the_libraries() {
    let opts = ProbeResponseOptions {
        episodes: 30,
        ..ProbeResponseOptions::default()
    };
    let fitted = probe_response(&ModeLibrary::builtin(), &PolicyLibrary::builtin(), &opts).unwrap();
    let expert = probe_response(&ModeLibrary::expert(), &PolicyLibrary::builtin(), &opts).unwrap();
    println!("{}", fitted.cells_markdown());
    println!("expert:\n{}", expert.cells_markdown());
    for r in [&fitted, &expert] {
        assert_eq!(r.cells.len(), 18);
        for c in &r.cells {
            assert!(c.episodes[1] >= 20, "{c:?}");
            let (m, p) = (c.measured[1], c.predicted[1]);
            let agrees = if m.abs() > r.noise {
                m.signum() == p.signum() && p != 0.0
            } else {
                p.abs() <= r.noise
            };
            assert_eq!(c.agrees, agrees, "{c:?}");
            assert_eq!(c.reacts, m.abs() > r.noise);
        }
    }
    // The driver's responses are the same whichever library watches.
    for (a, b) in fitted.cells.iter().zip(&expert.cells) {
        assert_eq!(a.measured, b.measured);
    }
    let cell = |scenario: &str, ty: &str, probe: &str| {
        fitted
            .cells
            .iter()
            .find(|c| c.scenario == scenario && c.human_type == ty && c.probe == probe)
            .expect("every cell")
    };
    for ty in ["aggressive", "neutral", "cooperative"] {
        assert!(cell("merge", ty, "press").measured[2] < -0.5, "{ty}");
        assert!(cell("merge", ty, "brake").measured[2].abs() < 0.05, "{ty}");
        assert!(cell("intersection", ty, "press").measured[2] > 0.5, "{ty}");
    }
    for ty in ["neutral", "cooperative"] {
        assert!(cell("intersection", ty, "brake").measured[2] < -0.3, "{ty}");
        assert!(cell("merge", ty, "creep").measured[2] < -0.2, "{ty}");
    }
    assert!(cell("merge", "aggressive", "creep").measured[2].abs() < 0.1);
    // The identified library predicts the intersection's speeding up under press and the merge's
    // slowing down, with every intent; the hand-written one predicts no speeding up.
    for c in fitted.cells.iter().filter(|c| c.probe == "press") {
        if c.scenario == "intersection" {
            assert!(c.predicted[2] > 0.05, "{c:?}");
        } else {
            assert!(c.predicted[2] < -0.05, "{c:?}");
        }
    }
    for c in expert
        .cells
        .iter()
        .filter(|c| c.scenario == "intersection" && c.probe == "press")
    {
        assert!(c.predicted[2] < 0.1, "{c:?}");
    }
    let (sf, se) = (fitted.sign_agreement(), expert.sign_agreement());
    println!("sign agreement: fitted {sf:.3}, expert {se:.3}");
    assert!(sf >= 0.8, "the issue's target: fitted {sf}");
    for (name, r) in [("fitted", &fitted), ("expert", &expert)] {
        for (_, ego, ms) in &r.confusion {
            for m in ms {
                println!("{name} · {ego} · {}", m.to_markdown());
            }
        }
    }
    let min = |v: Vec<f64>| v.into_iter().fold(f64::INFINITY, f64::min);
    let (mf, me) = (
        min(recalls(&fitted, "probing", 3.0)),
        min(recalls(&expert, "probing", 3.0)),
    );
    println!("smallest recall at 3 s behind the probing ego: fitted {mf:.2}, expert {me:.2}");
    assert!(mf >= me, "fitted {mf} vs expert {me}");
    // The oracle's mean recall bounds every belief's mean recall (up to its Monte Carlo error of
    // about 0.01), and behind the probing ego at 3 s the information is there.
    for r in [&fitted, &expert] {
        for (_, ego, ms) in &r.confusion {
            for m in ms {
                let mean = m.recall().iter().sum::<f64>() / 3.0;
                assert!(m.oracle_mean() >= mean - 0.02, "{ego}: {m:?}");
                if ego == "probing" && m.after_seconds == 3.0 {
                    assert!(m.oracle_mean() > 0.8, "{ego}: {m:?}");
                }
            }
        }
    }
}
