//! The wgpu Monte Carlo evaluator: the same [`crate::risk::Evaluator`] as the CPU reference,
//! computed by the WGSL compute shaders in `shaders/`.
//!
//! * [`context`]: adapters (`gpu-info`), the device, the queue and the compiled pipelines, made
//!   once per process and shared.
//! * [`layout`]: `#[repr(C)]` bytemuck mirrors of every WGSL struct.
//! * [`evaluator`]: packing a batch of requests, splitting it to the adapter's limits, one
//!   submit and one readback per batch, unpacking.
//! * [`shaders`]: the WGSL sources as the pipelines compile them.

pub mod context;
pub mod evaluator;
pub mod layout;
mod pipelines;
pub mod shaders;

pub use context::{AdapterReport, GpuContext, adapters, pick};
pub use evaluator::GpuEvaluator;

/// What can go wrong on the GPU side.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("cannot open the device: {0}")]
    Device(String),
    #[error("shader `{module}` does not compile: {message}")]
    Shader { module: String, message: String },
    #[error("field `{field}` = {value}: {allowed} on the wgpu backend")]
    Unsupported {
        field: String,
        value: String,
        allowed: String,
    },
    #[error("the device failed: {0}")]
    Runtime(String),
}
