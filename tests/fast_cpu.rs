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
/// belief with a zero and no filters, an odd horizon with an odd number of groups of samples, a
/// lookahead over most of the horizon in gradient blocks.
#[test]
fn edge_cases_agree_with_the_reference() {
    let suites = parity::edge_suites();
    assert_eq!(suites.len(), 10);
    report(
        "edge cases",
        parity::run_suites(&suites, &fast(Isa::detect()), &TOL, false),
    );
}

/// Every number of an evaluation, as bits.
fn bits(evals: &[Evaluation]) -> Vec<u64> {
    let mut out = Vec::new();
    for e in evals {
        out.extend([e.mean, e.var, e.cvar, e.expected_entropy].map(f64::to_bits));
        for g in e.cvar_grad.iter().chain(&e.entropy_grad) {
            out.extend([g.a_s.to_bits(), g.a_d.to_bits()]);
        }
    }
    out
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a thread pool")
}

/// The random and edge suites give the same bits on every instruction set the processor has
/// (AVX2 against the baseline's SSE2 here), on one thread and on four, in one batch, one
/// request at a time and in reverse order, and with the kernels in pairs (two groups of samples
/// and two steps' draws in sixteen lanes, the default) and one at a time.
#[test]
fn the_same_bits_on_every_instruction_set_thread_count_and_batch_split() {
    let (one, four) = (pool(1), pool(4));
    let isas = Isa::available();
    if std::env::var("CI").is_ok_and(|v| v == "true") && cfg!(target_arch = "x86_64") {
        // CI's machines have AVX2: the comparison must not silently be the baseline alone.
        assert!(isas.contains(&Isa::Avx2), "no AVX2 on this CI machine");
    }
    let mut compared = 0;
    for suite in parity::random_suites()
        .into_iter()
        .chain(parity::edge_suites())
    {
        let reqs = parity::requests(&suite.cases);
        let mut want = Vec::new();
        let base = FastEvaluator::with_isa(suite.reference.clone(), Isa::Baseline);
        one.install(|| base.evaluate(&reqs, &mut want));
        let want = bits(&want);
        for &isa in &isas {
            let ev = FastEvaluator::with_isa(suite.reference.clone(), isa);
            assert_eq!(ev.isa(), isa);
            let mut got = Vec::new();
            four.install(|| ev.evaluate(&reqs, &mut got));
            assert!(
                bits(&got) == want,
                "{} on {}: 4 threads",
                suite.label,
                isa.name()
            );
            let alone: Vec<Evaluation> = reqs
                .iter()
                .map(|r| {
                    let mut o = Vec::new();
                    ev.evaluate(std::slice::from_ref(r), &mut o);
                    o.remove(0)
                })
                .collect();
            assert!(
                bits(&alone) == want,
                "{} on {}: alone",
                suite.label,
                isa.name()
            );
            let single = ev.clone().one_group_at_a_time();
            single.evaluate(&reqs, &mut got);
            assert!(
                bits(&got) == want,
                "{} on {}: one group and one step's draws at a time",
                suite.label,
                isa.name()
            );
            let rev: Vec<_> = reqs.iter().rev().copied().collect();
            ev.evaluate(&rev, &mut got);
            got.reverse();
            assert!(
                bits(&got) == want,
                "{} on {}: reversed",
                suite.label,
                isa.name()
            );
            compared += reqs.len();
        }
    }
    assert!(compared >= 300);
}

/// 100,000 requests in one batch.
/// The cache of draws drops its oldest tables and draws new ones into their memory: a
/// request's tables drawn again over buffers that other requests' tables (of other sizes) held
/// give the same bits as the first time.
#[test]
fn tables_drawn_over_dropped_ones_give_the_same_bits() {
    let suites = parity::random_suites();
    let first: Vec<Vec<u64>> = suites
        .iter()
        .map(|suite| {
            let mut out = Vec::new();
            FastEvaluator::new(suite.reference.clone())
                .evaluate(&parity::requests(&suite.cases), &mut out);
            bits(&out)
        })
        .collect();
    // Two rounds of every suite's requests under keys of their own: far more tables (S up to
    // 1,000) than the cache's 4 MiB holds, so every table above is dropped and its memory drawn
    // over.
    for round in 1..=2u32 {
        for suite in &suites {
            let reqs: Vec<_> = parity::requests(&suite.cases)
                .into_iter()
                .map(|mut r| {
                    r.key.step = r.key.step.wrapping_add(round * 1_000_003);
                    r
                })
                .collect();
            let mut out = Vec::new();
            FastEvaluator::new(suite.reference.clone()).evaluate(&reqs, &mut out);
            assert_eq!(out.len(), reqs.len());
        }
    }
    for (suite, want) in suites.iter().zip(&first) {
        let mut out = Vec::new();
        FastEvaluator::new(suite.reference.clone())
            .evaluate(&parity::requests(&suite.cases), &mut out);
        assert!(bits(&out) == *want, "{}: drawn again", suite.label);
    }
    // Small tables drawn into large ones' buffers count by those buffers: the cache stays
    // within its 4 MiB and the 1 MiB of buffers it keeps, whatever mix of sizes it has seen.
    let held = beliefsteer::risk::fast::lane_cache_bytes();
    assert!(
        held <= (5 << 20) + (64 << 10),
        "the cache of draws holds {held} bytes"
    );
}

#[test]
fn a_hundred_thousand_requests_in_one_batch() {
    let m = report(
        "100,000 requests",
        parity::large_batch(&fast(Isa::detect()), &TOL),
    );
    assert_eq!(m.requests, 100_000);
}

/// `ours` on both CPU evaluators from the same seeds (10 merge, 4 intersection): the same
/// outcomes, lengths and fallbacks, the ego's paths within the shaders' 5 cm up to the first
/// decision taken differently (measured: within 3e-5 m before it; 6 of the 14 episodes take one,
/// from step 9 to 52, after which the paths part by up to 0.5 m with the same outcome).
#[test]
fn ours_runs_the_same_episodes_on_both_cpu_evaluators() {
    report(
        "ours on cpu and reference",
        parity::same_episodes(&Backend::Cpu, 10, 4, &TOL),
    );
}
