//! `beliefsteer gpu-check`: the GPU parity checks (`beliefsteer::experiment::parity`, the very
//! checks of `tests/gpu.rs`) on every wgpu adapter that computes, or on the ones named. Each
//! check prints what it measured and whether it held; `--json` writes everything as one
//! document. It fails (exit status 1) when any check fails, and is a usage error (2) when there
//! is no adapter. It needs no toolchain, so it is what a machine with a real GPU runs from the
//! device bundle (`experiments/device/check.sh`).

use crate::UsageError;
use crate::common::out;
use beliefsteer::experiment::parity::{Check, F32_TOLERANCES, all_checks};
use beliefsteer::gpu::{GpuContext, adapters};
use beliefsteer::output;
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct GpuCheckArgs {
    /// Adapter indices (as `gpu-info` lists them; repeatable). Default: every adapter that
    /// computes.
    #[arg(long)]
    adapter: Vec<usize>,
    /// Leave out the check that runs `ours` on both backends (14 episodes, the slowest check
    /// on a software adapter).
    #[arg(long)]
    no_episodes: bool,
    /// Also write the results as JSON to this file (written whole or not at all).
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

pub fn run(args: GpuCheckArgs) -> anyhow::Result<()> {
    let reports = adapters();
    let wanted: Vec<usize> = if args.adapter.is_empty() {
        reports
            .iter()
            .filter(|r| r.compute)
            .map(|r| r.index)
            .collect()
    } else {
        for &i in &args.adapter {
            if !reports.iter().any(|r| r.index == i) {
                return Err(UsageError(format!(
                    "--adapter {i}: no such adapter (there are {}; see `beliefsteer gpu-info`)",
                    reports.len()
                ))
                .into());
            }
        }
        args.adapter.clone()
    };
    if wanted.is_empty() {
        return Err(UsageError(
            "no wgpu adapter that computes (see `beliefsteer gpu-info`; on Linux without a GPU \
             install mesa-vulkan-drivers and libvulkan1)"
                .into(),
        )
        .into());
    }
    let mut doc = Vec::new();
    let mut failed = 0;
    for i in wanted {
        let report = reports.iter().find(|r| r.index == i).cloned();
        let name = report.as_ref().map_or(String::new(), |r| r.name.clone());
        out!("adapter {i}: {name}");
        // A check holds either what it measured or its error (`Check::run`).
        let print = |c: &Check| match &c.error {
            None => out!(
                "  {}: ok in {:.1} s: {}",
                c.name,
                c.seconds,
                c.measured.as_ref().map_or(String::new(), |m| m.summary())
            ),
            Some(e) => out!("  {}: FAILED in {:.1} s: {e}", c.name, c.seconds),
        };
        let checks = match GpuContext::with_index(i) {
            Ok(ctx) => all_checks(&ctx, !args.no_episodes, &mut { print }),
            Err(e) => {
                out!("  device: FAILED: {e}");
                failed += 1;
                doc.push(serde_json::json!({"adapter": report, "error": e.to_string()}));
                continue;
            }
        };
        failed += checks.iter().filter(|c| !c.passed).count();
        doc.push(serde_json::json!({"adapter": report, "checks": checks}));
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "tolerances": F32_TOLERANCES,
            "adapters": doc,
        }))?;
        output::write_atomic(path, text.as_bytes())?;
    }
    if failed > 0 {
        anyhow::bail!("{failed} GPU check(s) failed");
    }
    out!("every check held");
    Ok(())
}
