//! The WGSL sources, composed into the modules the pipelines compile. WGSL has no includes: a
//! module is its files concatenated, shared definitions first. The evaluator's module is
//! composed per conflict kind (`crate::scenario::conflict`): its pipelines are created for the
//! kind of the scenario they evaluate.

use crate::scenario::Interaction;

/// Philox4x32-10 and Box-Muller normals.
pub const RNG: &str = include_str!("../../shaders/rng.wgsl");
/// The evaluator's parameters, buffers and shared helpers.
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

/// The evaluator's module for one conflict kind: `cvar_main` and `entropy_main` over one bind
/// group layout, with the kind's pressure and cost functions ([`Interaction::wgsl`]) between
/// the shared model and the entry points.
pub fn evaluator_module(interaction: &Interaction) -> ShaderModule {
    ShaderModule {
        name: interaction.kind(),
        source: [RNG, MODEL, interaction.wgsl(), CVAR, ENTROPY].join("\n"),
        entry_points: &["cvar_main", "entropy_main"],
    }
}

/// One interaction of each conflict kind (for compiling and checking every module).
pub fn every_kind() -> [Interaction; 2] {
    [
        Interaction::Merge {
            line_d: 1.75,
            ramp_end: 0.0,
        },
        Interaction::Crossing {
            ego_zone: (-5.75, 2.25),
            human_zone: (-2.25, 5.75),
        },
    ]
}

/// The raw-draws module.
pub fn draws_module() -> ShaderModule {
    ShaderModule {
        name: "draws",
        source: [RNG, DRAWS].join("\n"),
        entry_points: &["draws_main"],
    }
}

/// Every module the pipelines compile: the evaluator's of each conflict kind, and the draws'.
pub fn modules() -> Vec<ShaderModule> {
    let mut m: Vec<ShaderModule> = every_kind().iter().map(evaluator_module).collect();
    m.push(draws_module());
    m
}
