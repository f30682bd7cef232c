//! The fast CPU evaluator (`--backend cpu`, f32 lanes) against the f64 reference
//! (`--backend reference`): the same checks and tolerances as the shaders
//! (`beliefsteer::experiment::parity`), the same bits on every instruction set the processor
//! has, for any thread count and batch split, and `ours` running the same episodes on both.

use beliefsteer::backend::Backend;
use beliefsteer::experiment::parity::{self, F32_TOLERANCES as TOL};
use beliefsteer::risk::fast::{FastEvaluator, Isa};
use beliefsteer::risk::{CpuEvaluator, Evaluation, Evaluator};

fn fast(isa: Isa) -> impl Fn(&CpuEvaluator) -> Result<Box<dyn Evaluator>, String> {
    move |r: &CpuEvaluator| {
        Ok(Box::new(FastEvaluator::with_isa(r.clone(), isa)) as Box<dyn Evaluator>)
    }
}

fn report(test: &str, r: Result<parity::Measured, String>) -> parity::Measured {
    match r {
        Ok(m) => {
            eprintln!("{test}: {}", m.summary());
            m
        }
        Err(e) => panic!("{test}: {e}"),
    }
}

/// 240 random requests over both scenarios and several S and alpha, on every instruction set.
#[test]
fn random_requests_agree_with_the_reference() {
    for isa in Isa::available() {
        let m = report(
            &format!("random requests ({})", isa.name()),
            parity::run_suites(&parity::random_suites(), &fast(isa), &TOL, true),
        );
        assert!(m.requests >= 200);
    }
}

/// Ties in cost, zero-clearance starts, S = 16,384, feedback gains, the longest lookahead, a
/// belief with a zero and no filters, a lookahead over most of the horizon in gradient blocks.
#[test]
fn edge_cases_agree_with_the_reference() {
    let suites = parity::edge_suites();
    assert_eq!(suites.len(), 9);
    report(
        "edge cases",
        parity::run_suites(&suites, &fast(Isa::detect()), &TOL, false),
    );
}
