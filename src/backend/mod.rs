//! Evaluator backend selection: `--backend auto|cpu|reference|wgpu` and the `backend` key of
//! config files.
//!
//! * `cpu`: the fast CPU evaluator ([`crate::risk::FastEvaluator`]: f32, eight samples per SIMD
//!   lane group, the instruction set chosen at run time; rayon).
//! * `reference`: the f64 reference evaluator ([`crate::risk::CpuEvaluator`], rayon): the
//!   specification, the ground truth of every parity test and the backend the determinism
//!   hashes are pinned on. It is also the library's default ([`Backend::default`],
//!   [`crate::planner::PlannerKind::build`]), so that library code and its tests reproduce
//!   bit for bit whatever the fast path's instruction set; the command line resolves `auto`.
//! * `wgpu`: the compute-shader evaluator ([`crate::gpu::GpuEvaluator`]) on the best adapter
//!   wgpu sees, a software one (Mesa's lavapipe) included; no adapter at all is an error.
//! * `auto` (the default): a hardware adapter when there is one, else `cpu`.
//!
//! `WGPU_BACKEND` (for example `vulkan` or `gl`) restricts the wgpu backends looked at, and
//! `WGPU_ADAPTER_NAME` (a case-insensitive substring of an adapter's name) the adapters.

pub mod lockstep;

pub use lockstep::{Client, Lockstep};

use crate::gpu::{GpuContext, GpuError, GpuEvaluator};
use crate::risk::{CpuEvaluator, Evaluator, FastEvaluator};
use std::sync::Arc;

/// What the user asked for.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum BackendChoice {
    /// A hardware GPU adapter when there is one, else the fast CPU evaluator.
    #[default]
    Auto,
    /// The fast CPU evaluator (f32 SIMD).
    Cpu,
    /// The f64 reference evaluator.
    Reference,
    /// The wgpu compute shaders on the best adapter present (software adapters included).
    Wgpu,
}

impl BackendChoice {
    pub fn name(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Cpu => "cpu",
            Self::Reference => "reference",
            Self::Wgpu => "wgpu",
        }
    }
}

impl crate::config::Choice for BackendChoice {
    const CHOICES: &'static [Self] = &[Self::Auto, Self::Cpu, Self::Reference, Self::Wgpu];

    fn name(self) -> &'static str {
        BackendChoice::name(self)
    }

    fn about(self) -> &'static str {
        match self {
            Self::Auto => "A hardware GPU adapter when there is one, else cpu",
            Self::Cpu => "The fast CPU evaluator (f32, SIMD lanes chosen at run time)",
            Self::Reference => {
                "The f64 reference evaluator (the parity tests' ground truth; bit for bit reproducible)"
            }
            Self::Wgpu => {
                "The wgpu compute shaders on the best adapter present (software adapters included)"
            }
        }
    }
}

impl std::fmt::Display for BackendChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a backend could not be had.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    #[error(
        "backend `wgpu`: no wgpu adapter found (WGPU_BACKEND={backend}, WGPU_ADAPTER_NAME={name}); \
         install a Vulkan driver (Mesa's lavapipe: apt-get install mesa-vulkan-drivers libvulkan1) \
         or choose --backend cpu, reference or auto"
    )]
    NoAdapter { backend: String, name: String },
    #[error("backend `wgpu`: {0}")]
    Gpu(#[from] GpuError),
}

/// A resolved backend: one of the CPU evaluators, or a wgpu context shared by every evaluator
/// made from it. The default is the reference (module docs).
#[derive(Debug, Clone, Default)]
pub enum Backend {
    /// The fast CPU evaluator ([`crate::risk::FastEvaluator`]).
    Cpu,
    /// The f64 reference evaluator ([`crate::risk::CpuEvaluator`]).
    #[default]
    Reference,
    Wgpu(Arc<GpuContext>),
    /// The batched runner's lockstep batcher over a real backend
    /// ([`Lockstep`]): evaluators made from it hand their requests to
    /// the batcher, which evaluates every episode's requests together.
    Lockstep(Arc<Lockstep>),
}

impl Backend {
    /// Resolves a choice (creating the wgpu context once, when one is used).
    pub fn resolve(choice: BackendChoice) -> Result<Self, BackendError> {
        match choice {
            BackendChoice::Cpu => Ok(Self::Cpu),
            BackendChoice::Reference => Ok(Self::Reference),
            BackendChoice::Auto => Ok(match GpuContext::new(true)? {
                Some(ctx) => Self::Wgpu(ctx),
                None => Self::Cpu,
            }),
            BackendChoice::Wgpu => match GpuContext::new(false)? {
                Some(ctx) => Ok(Self::Wgpu(ctx)),
                None => {
                    let var = |k: &str| std::env::var(k).unwrap_or_else(|_| "(unset)".into());
                    Err(BackendError::NoAdapter {
                        backend: var("WGPU_BACKEND"),
                        name: var("WGPU_ADAPTER_NAME"),
                    })
                }
            },
        }
    }

    /// `cpu`, `reference` or `wgpu`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Cpu => "cpu",
            Self::Reference => "reference",
            Self::Wgpu(_) => "wgpu",
            Self::Lockstep(b) => b.backend().name(),
        }
    }

    /// One line saying which evaluator runs, for the user.
    pub fn describe(&self) -> String {
        match self {
            Self::Cpu => format!(
                "evaluator: cpu (f32, {}, {})",
                crate::risk::fast::Isa::detect().name(),
                threads(rayon::current_num_threads())
            ),
            Self::Reference => format!(
                "evaluator: reference (f64, {})",
                threads(rayon::current_num_threads())
            ),
            Self::Wgpu(ctx) => format!("evaluator: wgpu on {}", ctx.describe()),
            Self::Lockstep(b) => format!("{}, batched", b.backend().describe()),
        }
    }

    /// Whether this backend can evaluate a model with these parameters and this library (the
    /// CPU can evaluate any valid model; the shaders have fixed capacities), before anything
    /// runs.
    pub fn check(
        &self,
        params: &crate::risk::RiskParams,
        library: &crate::belief::ModeLibrary,
    ) -> Result<(), BackendError> {
        match self {
            Self::Cpu | Self::Reference => Ok(()),
            Self::Wgpu(_) => Ok(GpuEvaluator::supports(params, library)?),
            Self::Lockstep(b) => b.backend().check(params, library),
        }
    }

    /// An evaluator of `model` (the reference evaluator's fields are the model: parameters,
    /// mode library, interaction, dt, footprint, sensor noise, gamma, feedback gains) on this
    /// backend.
    pub fn evaluator(&self, model: CpuEvaluator) -> Result<Box<dyn Evaluator>, BackendError> {
        Ok(match self {
            Self::Cpu => Box::new(FastEvaluator::new(model)),
            Self::Reference => Box::new(model),
            Self::Wgpu(ctx) => Box::new(GpuEvaluator::new(ctx.clone(), model)?),
            Self::Lockstep(b) => Box::new(b.client(model)?),
        })
    }
}

/// `1 thread`, `n threads`.
fn threads(n: usize) -> String {
    match n {
        1 => "1 thread".to_string(),
        n => format!("{n} threads"),
    }
}
