//! The WGSL sources, composed into the modules the pipelines compile. WGSL has no includes: a
//! module is its files concatenated, shared definitions first.

/// Philox4x32-10 and Box-Muller normals.
pub const RNG: &str = include_str!("../../shaders/rng.wgsl");
/// The evaluator's parameters, buffers, pressure and cost.
pub const MODEL: &str = include_str!("../../shaders/model.wgsl");
/// Rollouts, cost, radix-select CVaR and the adjoint gradient (`cvar_main`).
pub const CVAR: &str = include_str!("../../shaders/cvar.wgsl");
/// The expected posterior entropy and its gradient (`entropy_main`).
pub const ENTROPY: &str = include_str!("../../shaders/entropy.wgsl");
/// Raw draws for the parity tests (`draws_main`).
pub const DRAWS: &str = include_str!("../../shaders/draws.wgsl");

/// A composed module: its name, its source and its entry points.
#[derive(Debug, Clone)]
pub struct ShaderModule {
    pub name: &'static str,
    pub source: String,
    pub entry_points: &'static [&'static str],
}

/// The evaluator's module: `cvar_main` and `entropy_main` over one bind group layout.
pub fn evaluator_module() -> ShaderModule {
    ShaderModule {
        name: "evaluator",
        source: [RNG, MODEL, CVAR, ENTROPY].join("\n"),
        entry_points: &["cvar_main", "entropy_main"],
    }
}

/// The raw-draws module.
pub fn draws_module() -> ShaderModule {
    ShaderModule {
        name: "draws",
        source: [RNG, DRAWS].join("\n"),
        entry_points: &["draws_main"],
    }
}

/// Every module the pipelines compile.
pub fn modules() -> Vec<ShaderModule> {
    vec![evaluator_module(), draws_module()]
}
