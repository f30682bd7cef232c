//! `#[repr(C)]` mirrors of every WGSL struct (bytemuck), field for field; the tests check the
//! sizes against naga's layout of the shaders.

use bytemuck::{Pod, Zeroable};

/// The most modes and intents, and the longest horizon, the shaders hold (`MAX_MODES`,
/// `MAX_INTENTS`, `MAX_HORIZON` in `model.wgsl`).
pub const MAX_MODES: usize = 16;
pub const MAX_INTENTS: usize = 8;
pub const MAX_HORIZON: usize = 64;
/// Threads per workgroup (`WG`).
pub const WORKGROUP: u32 = 64;

/// `Mode` in `model.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct GpuMode {
    pub target_mean: f32,
    pub target_sd: f32,
    pub speed_gain: f32,
    pub pressure_gain: f32,
    pub accel_sd: f32,
    pub target_var: f32,
    pub _pad: [f32; 2],
}

/// `Params` in `model.wgsl` (a uniform).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct GpuParams {
    pub samples: u32,
    pub tail: u32,
    pub horizon: u32,
    pub lookahead: u32,
    pub entropy_samples: u32,
    pub num_modes: u32,
    pub num_intents: u32,
    /// The `E[H]` gradient's block length (`RiskParams::entropy_block`).
    pub entropy_block: u32,
    pub feedback_steps: u32,
    pub result_stride: u32,
    pub _pad0: [u32; 2],
    pub dt: f32,
    pub gamma: f32,
    pub sensor_sd: f32,
    pub _pad1: f32,
    pub noise: [f32; 4],
    pub cost: [f32; 4],
    pub geom: [f32; 4],
    pub body: [f32; 4],
    pub feat0: [f32; 4],
    pub feat1: [f32; 4],
    pub shape: [[u32; 4]; 2],
    pub modes: [GpuMode; MAX_MODES],
}

/// `Request` in `model.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct GpuRequest {
    pub ego: [f32; 4],
    pub human: [f32; 4],
    pub key: [u32; 4],
    pub info: [u32; 4],
    /// The posterior over the request mode's target speed: (mean, sd, 0, 0).
    pub v_star: [f32; 4],
}

/// `Chunk` in `model.wgsl` (a uniform at a dynamic offset, one per dispatch).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct GpuChunk {
    pub base: u32,
    pub count: u32,
    pub _pad: [u32; 2],
}

/// `DrawParams` in `draws.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct GpuDrawParams {
    pub key: [u32; 2],
    pub count: u32,
    pub _pad: u32,
}

/// The WGSL struct each mirror stands for, and the mirror's size (checked against naga).
pub const MIRRORS: [(&str, usize); 5] = [
    ("Mode", std::mem::size_of::<GpuMode>()),
    ("Params", std::mem::size_of::<GpuParams>()),
    ("Request", std::mem::size_of::<GpuRequest>()),
    ("Chunk", std::mem::size_of::<GpuChunk>()),
    ("DrawParams", std::mem::size_of::<GpuDrawParams>()),
];
