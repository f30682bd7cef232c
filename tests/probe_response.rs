//! The probe-response diagnostic on the shipped (identified) library and on the hand-written
//! one, from the same 30 starts per scenario and type of the fit's held-out seed 12
//! (`beliefsteer probe-response` runs 100).
//!
//! What it measures, and what this test holds (the targets are 80% sign agreement and a
//! confusion diagonal of 0.8 in every row at 3 s behind the probing ego; neither library
//! reaches them yet):
//! * the diagnostic's invariants: every (scenario, type, probe) cell is there, measured on
//!   starts that lasted, and a cell agrees exactly by the rule (a reaction above the sensor's
//!   noise needs a prediction of its sign; no reaction needs a prediction below the noise);
//! * the measured responses, which are the driver's and do not depend on the library: in the
//!   merge a pressing ego makes every type slow down by 2 s after the onset, a creeping one the
//!   neutral and cooperative types, and a braking one changes nothing; at the intersection a pressing ego makes every type *speed
//!   up* (it clears the crossing sooner) and a braking one makes the neutral and cooperative
//!   types slow down;
//! * that neither library predicts the intersection's reversal: pressure in the library's form
//!   is the ego's time advantage at the zone, and every mode fitted to the driver answers it by
//!   braking or not at all, so the press and brake cells of the reacting types disagree. This
//!   is the form's limit (the driver's forecast runs on the ego's recent acceleration, which
//!   the pressure feature does not see), printed here and held below as measured;
//! * the confusion matrices: the identified library's smallest recall at 3 s behind the probing
//!   ego is no worse than the expert library's.

use beliefsteer::belief::ModeLibrary;
use beliefsteer::experiment::probe_response::{ProbeResponseOptions, probe_response};

fn recalls<'a>(
    r: &'a beliefsteer::experiment::probe_response::ProbeResponse,
    ego: &'a str,
    at: f64,
) -> Vec<f64> {
    r.matrices(ego)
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
    let fitted = probe_response(&ModeLibrary::builtin(), &opts);
    let expert = probe_response(&ModeLibrary::expert(), &opts);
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
    // Neither library predicts the intersection's speeding up under press.
    for r in [&fitted, &expert] {
        for c in r
            .cells
            .iter()
            .filter(|c| c.scenario == "intersection" && c.probe == "press")
        {
            assert!(c.predicted[2] < 0.1, "{c:?}");
        }
    }
    let (sf, se) = (fitted.sign_agreement(), expert.sign_agreement());
    println!("sign agreement: fitted {sf:.3}, expert {se:.3}");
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
}
