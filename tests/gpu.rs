//! The wgpu evaluator against the CPU reference: the same random words bit for bit, and costs,
//! VaR, CVaR, gradients and E[H] within f32 tolerance, over hundreds of random requests with the
//! edge cases (S = 1, alpha S integral, ties in cost, zero-clearance starts, batches that
//! straddle dispatch and segment splits); results that do not depend on how a batch is split;
//! `ours` running the same episodes on both backends.
//!
//! The checks and their tolerances live in `beliefsteer::experiment::parity` (whose docs state
//! them), so that `beliefsteer gpu-check` runs the very same ones on a machine without a
//! toolchain; each test here runs one of them and fails with its message.
//!
//! These need a wgpu adapter (Mesa's lavapipe on machines without a GPU). Without one they say
//! that they skipped and why, except in CI (`CI=true`), where a missing adapter fails them.

use beliefsteer::backend::Backend;
use beliefsteer::experiment::parity::{self, F32_TOLERANCES as TOL};
use beliefsteer::gpu::GpuContext;
use std::sync::{Arc, OnceLock};

/// The shared context, or `None` (skipping) where there is no adapter outside CI.
fn context(test: &str) -> Option<Arc<GpuContext>> {
    static CTX: OnceLock<Result<Option<Arc<GpuContext>>, String>> = OnceLock::new();
    let got = CTX.get_or_init(|| GpuContext::new(false).map_err(|e| e.to_string()));
    let why = match got {
        Ok(Some(ctx)) => return Some(ctx.clone()),
        Ok(None) => "no wgpu adapter (install mesa-vulkan-drivers and libvulkan1)".to_string(),
        Err(e) => format!("the wgpu adapter failed: {e}"),
    };
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("{test}: {why}; CI=true requires an adapter");
    }
    eprintln!("{test}: skipped: {why}");
    None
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

#[test]
fn raw_draws_are_the_cpus_bit_for_bit() {
    let Some(ctx) = context("raw_draws_are_the_cpus_bit_for_bit") else {
        return;
    };
    let m = report("draws", parity::draws(&ctx, &TOL));
    assert_eq!(m.requests, 4 * 4003);
}

/// 240 random requests over both scenarios and several S and alpha (S = 1; alpha S integral:
/// 0.05 x 100, 0.07 x 100, 0.25 x 20; non-integral: 0.05 x 30, 0.1 x 1000).
#[test]
fn random_requests_agree_with_the_cpu() {
    let Some(ctx) = context("random_requests_agree_with_the_cpu") else {
        return;
    };
    let suites = parity::random_suites();
    let m = report(
        "random requests",
        parity::run_suites(&suites, &parity::wgpu_candidate(&ctx), &TOL, true),
    );
    assert!(m.requests >= 200);
}

/// Ties in cost, zero-clearance starts, S = 16,384, feedback gains, the longest lookahead, a
/// belief with a zero and no filters, an odd horizon with an odd number of groups of samples, a
/// lookahead over most of the horizon in gradient blocks.
#[test]
fn edge_cases_agree_with_the_cpu() {
    let Some(ctx) = context("edge_cases_agree_with_the_cpu") else {
        return;
    };
    let suites = parity::edge_suites();
    assert_eq!(suites.len(), 10);
    report(
        "edge cases",
        parity::run_suites(&suites, &parity::wgpu_candidate(&ctx), &TOL, false),
    );
}

#[test]
fn results_do_not_depend_on_how_a_batch_is_split() {
    let Some(ctx) = context("results_do_not_depend_on_how_a_batch_is_split") else {
        return;
    };
    report("batch splits", parity::split_invariance(&ctx));
}

#[test]
fn a_hundred_thousand_requests_in_one_batch() {
    let Some(ctx) = context("a_hundred_thousand_requests_in_one_batch") else {
        return;
    };
    let m = report(
        "100,000 requests",
        parity::large_batch(&parity::wgpu_candidate(&ctx), &TOL),
    );
    assert_eq!(m.requests, 100_000);
}

/// `ours` on both backends from the same seeds (10 merge, 4 intersection): the same outcome,
/// length and fallbacks, and the ego's path within 5 cm of the reference's at every step up to
/// the first decision that f32 rounding tipped the other way (at most half the episodes).
#[test]
fn ours_runs_the_same_episodes_on_both_backends() {
    let Some(ctx) = context("ours_runs_the_same_episodes_on_both_backends") else {
        return;
    };
    report(
        "ours on both backends",
        parity::same_episodes(&Backend::Wgpu(ctx), 10, 4, &TOL),
    );
}
