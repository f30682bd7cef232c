//! `beliefsteer gpu-info`: the wgpu adapters this machine offers (as text or JSON), which one
//! `--backend auto` and `--backend wgpu` would take, and how WGPU_BACKEND and WGPU_ADAPTER_NAME
//! narrowed the search. Finding no adapter is reported, not an error.

use crate::common::out;
use beliefsteer::backend::BackendError;
use clap::Args;

#[derive(Args)]
pub struct GpuInfoArgs {
    /// Print JSON: `adapters` (every field of each adapter), `auto` and `wgpu` (the backend and
    /// adapter index each choice would take, or the error), and `env`.
    #[arg(long)]
    json: bool,
}

pub fn run(args: GpuInfoArgs) -> anyhow::Result<()> {
    use beliefsteer::gpu::{adapters, pick};
    let reports = adapters();
    let env_var = |k: &str| std::env::var(k).ok();
    let (backend_env, name_env) = (env_var("WGPU_BACKEND"), env_var("WGPU_ADAPTER_NAME"));
    let no_adapter = BackendError::NoAdapter {
        backend: backend_env.clone().unwrap_or_else(|| "(unset)".into()),
        name: name_env.clone().unwrap_or_else(|| "(unset)".into()),
    }
    .to_string();
    let auto = pick(&reports, true);
    let wgpu = pick(&reports, false);
    let named = |i: usize| {
        reports
            .iter()
            .find(|r| r.index == i)
            .map_or(String::new(), |r| {
                format!("{} ({}, {})", r.name, r.device_type, r.backend)
            })
    };
    if args.json {
        let doc = serde_json::json!({
            "adapters": reports,
            "auto": {
                "backend": if auto.is_some() { "wgpu" } else { "cpu" },
                "adapter": auto,
            },
            "wgpu": {
                "backend": if wgpu.is_some() { "wgpu" } else { "none" },
                "adapter": wgpu,
                "error": if wgpu.is_none() { Some(no_adapter.clone()) } else { None },
            },
            "env": {
                "WGPU_BACKEND": backend_env,
                "WGPU_ADAPTER_NAME": name_env,
            },
        });
        out!("{doc:#}");
        return Ok(());
    }
    match reports.len() {
        0 => out!("no wgpu adapters"),
        1 => out!("1 wgpu adapter:"),
        n => out!("{n} wgpu adapters:"),
    }
    for r in &reports {
        out!("[{}] {}", r.index, r.name);
        out!(
            "    type {} ({}), backend {}, driver {} ({}), compute shaders: {}",
            r.device_type,
            if r.hardware { "hardware" } else { "software" },
            r.backend,
            if r.driver.is_empty() { "-" } else { &r.driver },
            if r.driver_info.is_empty() {
                "-"
            } else {
                &r.driver_info
            },
            if r.compute { "yes" } else { "no" }
        );
        // The limits: every `max_*` field of the report, in its order.
        let limits: Vec<String> = match serde_json::to_value(r) {
            Ok(serde_json::Value::Object(m)) => m
                .iter()
                .filter(|(k, _)| k.starts_with("max_"))
                .map(|(k, v)| format!("{k} {v}"))
                .collect(),
            _ => Vec::new(),
        };
        out!("    limits: {}", limits.join(", "));
    }
    match auto {
        Some(i) => out!("--backend auto: wgpu on adapter {i}, {}", named(i)),
        None => out!("--backend auto: cpu (no hardware adapter that computes)"),
    }
    match wgpu {
        Some(i) => out!("--backend wgpu: adapter {i}, {}", named(i)),
        None => out!("--backend wgpu: none (error: {no_adapter})"),
    }
    if let Some(v) = &backend_env {
        out!("WGPU_BACKEND={v}: only these wgpu backends are looked at");
    }
    if let Some(v) = &name_env {
        out!("WGPU_ADAPTER_NAME={v}: only adapters whose name contains it (any case) are listed");
    }
    Ok(())
}
