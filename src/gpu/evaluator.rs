//! The wgpu evaluator: packs a batch of requests into the shaders' buffers, splits it to the
//! adapter's limits, records every dispatch into one command buffer, submits once and reads the
//! results back once.
//!
//! **Splitting.** A batch is cut into *segments* when its buffers would exceed the adapter's
//! storage binding size (each segment is one upload, one submit, one readback), and each
//! segment's passes into *chunks* of at most `max_compute_workgroups_per_dimension` requests
//! whose cost scratch (2 S words per request) fits the scratch binding (one dispatch each, in
//! one compute pass, told its slice by a uniform at a dynamic offset). A request is always
//! computed by one workgroup running the same code, so its result does not depend on how the
//! batch was split, nor on which other requests share the batch.
//!
//! **Precision.** The shaders compute in f32 (WGSL has no f64); positions are shifted on the
//! host so that f32 keeps them precise (see `model.wgsl`). The random draws are the CPU's bit
//! for bit (same Philox words); normals, costs, CVaR, gradients and `E[H]` agree with the CPU
//! reference within f32 tolerance (the parity tests state it). Where two samples' costs are
//! within f32 rounding of each other at the VaR, the two backends may put different samples in
//! the tail; CVaR is then the same within tolerance and the gradient may differ by the two
//! samples' difference over m.
//!
//! **Requests the shaders cannot take** (a control sequence of another length than the
//! batch's first cvar request) are evaluated by the CPU reference, which is exact.

use super::GpuError;
use super::context::GpuContext;
use super::layout::{
    GpuChunk, GpuDrawParams, GpuMode, GpuParams, GpuRequest, MAX_HORIZON, MAX_INTENTS, MAX_MODES,
};
use crate::risk::{CpuEvaluator, Cvar, Entropy, Evaluation, Evaluator, Request};
use crate::vehicle::PathControl;
use std::num::NonZeroU64;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// A storage buffer that grows (by powers of two) and is reused across batches.
struct Grown {
    buffer: Option<wgpu::Buffer>,
    usage: wgpu::BufferUsages,
    label: &'static str,
}

impl Grown {
    fn new(label: &'static str, usage: wgpu::BufferUsages) -> Self {
        Self {
            buffer: None,
            usage,
            label,
        }
    }

    /// The buffer, at least `size` bytes (and at least 16).
    fn get(&mut self, device: &wgpu::Device, size: u64, cap: u64) -> &wgpu::Buffer {
        let size = size.max(16);
        if self.buffer.as_ref().is_none_or(|b| b.size() < size) {
            let grown = size.next_power_of_two().min(cap.max(size));
            self.buffer = Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(self.label),
                size: grown.next_multiple_of(16),
                usage: self.usage,
                mapped_at_creation: false,
            }));
        }
        self.buffer.as_ref().expect("just made")
    }
}

struct Buffers {
    params: wgpu::Buffer,
    chunks: Grown,
    gains: wgpu::Buffer,
    requests: Grown,
    controls: Grown,
    beliefs: Grown,
    list: Grown,
    results: Grown,
    scratch: Grown,
    staging: Grown,
}

impl Buffers {
    fn new(device: &wgpu::Device, gains: &[[f32; 4]]) -> Self {
        use wgpu::BufferUsages as U;
        let st = U::STORAGE | U::COPY_DST;
        let gains_buf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("gains"),
            size: (std::mem::size_of_val(gains) as u64).max(16),
            usage: st,
            mapped_at_creation: true,
        });
        if !gains.is_empty() {
            gains_buf
                .slice(..)
                .get_mapped_range_mut()
                .expect("mapped at creation")
                .copy_from_slice(bytemuck::cast_slice(gains));
        }
        gains_buf.unmap();
        Self {
            params: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("params"),
                size: std::mem::size_of::<GpuParams>() as u64,
                usage: U::UNIFORM | U::COPY_DST,
                mapped_at_creation: false,
            }),
            chunks: Grown::new("chunks", U::UNIFORM | U::COPY_DST),
            gains: gains_buf,
            requests: Grown::new("requests", st),
            controls: Grown::new("controls", st),
            beliefs: Grown::new("beliefs", st),
            list: Grown::new("list", st),
            results: Grown::new("results", U::STORAGE | U::COPY_SRC),
            scratch: Grown::new("scratch", U::STORAGE),
            staging: Grown::new("staging", U::MAP_READ | U::COPY_DST),
        }
    }
}

/// The wgpu evaluator of a model (the CPU evaluator's fields: parameters, mode library,
/// interaction, dt, footprint, sensor noise, gamma, feedback gains).
pub struct GpuEvaluator {
    ctx: Arc<GpuContext>,
    /// The pipelines of the model's conflict kind.
    pipelines: Arc<super::pipelines::EvalPipelines>,
    model: CpuEvaluator,
    base: GpuParams,
    gains: Vec<[f32; 4]>,
    buffers: Mutex<Option<Buffers>>,
    /// At most this many requests per dispatch (the adapter's limits permitting more): for
    /// tests that make batches straddle dispatch splits.
    max_chunk: Option<usize>,
    /// At most this many requests per segment (one submit each).
    max_segment: Option<usize>,
}

impl std::fmt::Debug for GpuEvaluator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuEvaluator")
            .field("adapter", &self.ctx.report.name)
            .finish()
    }
}

impl GpuEvaluator {
    /// Whether the shaders hold a model with these parameters and this library (at most 16
    /// modes, 8 intents, a 64-step horizon); the error names the field. Needs no device.
    pub fn supports(
        p: &crate::risk::RiskParams,
        library: &crate::belief::ModeLibrary,
    ) -> Result<(), GpuError> {
        let unsupported = |field: &str, value: usize, allowed: &str| {
            Err(GpuError::Unsupported {
                field: field.into(),
                value: value.to_string(),
                allowed: allowed.into(),
            })
        };
        if let Err(e) = p.validate() {
            return Err(GpuError::Unsupported {
                field: "risk".into(),
                value: e.to_string(),
                allowed: "valid evaluator parameters".into(),
            });
        }
        let nm = library.num_modes();
        let ni = library.shape().len();
        if nm > MAX_MODES {
            return unsupported("modes", nm, "at most 16 modes");
        }
        if ni > MAX_INTENTS {
            return unsupported("intents", ni, "at most 8 intents");
        }
        if p.horizon > MAX_HORIZON {
            return unsupported("horizon", p.horizon, "at most 64 steps");
        }
        Ok(())
    }

    /// The evaluator of `model` on `ctx`'s device. Fails (naming the field) where the model
    /// exceeds what the shaders hold: at most 16 modes, 8 intents, a 64-step horizon.
    pub fn new(ctx: Arc<GpuContext>, model: CpuEvaluator) -> Result<Self, GpuError> {
        Self::supports(&model.params, &model.library)?;
        let p = &model.params;
        let nm = model.library.num_modes();
        let shape = model.library.shape();
        let f = &model.library.features;
        let c = &p.cost;
        let mut modes = [GpuMode::default(); MAX_MODES];
        for (g, m) in modes.iter_mut().zip(model.library.modes()) {
            *g = GpuMode {
                target_mean: m.target_mean() as f32,
                target_sd: m.target_var().sqrt() as f32,
                speed_gain: m.speed_gain as f32,
                pressure_gain: m.pressure_gain as f32,
                accel_sd: m.accel_sd as f32,
                target_var: m.target_var() as f32,
                _pad: [0.0; 2],
            };
        }
        let mut sh = [[0u32; 4]; 2];
        for (i, k) in shape.iter().enumerate() {
            sh[i / 4][i % 4] = *k as u32;
        }
        let geom = model.interaction.gpu_geometry();
        let pipelines = ctx.pipelines.evaluator(&ctx.device, &model.interaction)?;
        let gains: Vec<[f32; 4]> = model
            .feedback
            .iter()
            .flatten()
            .flat_map(|k| k.map(|row| row.map(|x| x as f32)))
            .collect();
        let base = GpuParams {
            samples: p.samples as u32,
            tail: p.tail_size() as u32,
            horizon: p.horizon as u32,
            lookahead: p.entropy_lookahead as u32,
            entropy_samples: p.entropy_samples as u32,
            num_modes: nm as u32,
            num_intents: shape.len() as u32,
            entropy_block: p.entropy_block.max(1) as u32,
            feedback_steps: model.feedback.as_ref().map_or(0, |g| g.len() as u32),
            result_stride: 0,
            _pad0: [0; 2],
            dt: model.dt as f32,
            gamma: model.gamma as f32,
            sensor_sd: model.sensor_velocity_sd as f32,
            _pad1: 0.0,
            noise: p.process_noise.map(|x| x as f32),
            cost: [c.safe_gap, c.scale, c.smoothing, c.lateral_scale].map(|x| x as f32),
            geom,
            body: [
                model.footprint.length as f32,
                model.footprint.width as f32,
                0.0,
                0.0,
            ],
            feat0: [
                f.lateral_lookahead,
                f.lateral_scale,
                f.longitudinal_scale,
                f.time_scale,
            ]
            .map(|x| x as f32),
            feat1: [f.near_time, f.near_scale, f.speed_floor, f.crossing_scale].map(|x| x as f32),
            shape: sh,
            modes,
        };
        Ok(Self {
            ctx,
            pipelines,
            model,
            base,
            gains,
            buffers: Mutex::new(None),
            max_chunk: None,
            max_segment: None,
        })
    }

    /// The model this evaluator computes.
    pub fn model(&self) -> &CpuEvaluator {
        &self.model
    }

    /// The context it runs on.
    pub fn context(&self) -> &Arc<GpuContext> {
        &self.ctx
    }

    /// Caps the requests per dispatch and per segment (submit) below what the adapter's limits
    /// allow: the results must not change (tests use it to make batches straddle splits).
    pub fn with_split_limits(mut self, max_chunk: usize, max_segment: usize) -> Self {
        self.max_chunk = Some(max_chunk.max(1));
        self.max_segment = Some(max_segment.max(1));
        self
    }

    /// Evaluates `requests` (all with `horizon`-step controls) into `out[i]`, or says why the
    /// device failed.
    fn evaluate_gpu(
        &self,
        requests: &[&Request<'_>],
        horizon: usize,
        out: &mut [Evaluation],
    ) -> Result<(), GpuError> {
        let limits = &self.ctx.limits;
        let max_binding = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
        let nm = self.model.library.num_modes();
        let ni = self.model.library.shape().len();
        let stride = 4 + 4 * horizon;
        let per_request = [
            std::mem::size_of::<GpuRequest>(),
            8 * horizon,
            4 * stride,
            4 * (ni + 6 * nm),
        ]
        .into_iter()
        .max()
        .unwrap_or(1) as u64;
        let mut segment = ((max_binding / per_request) as usize).max(1);
        if let Some(m) = self.max_segment {
            segment = segment.min(m);
        }
        let mut guard = self.buffers.lock().unwrap_or_else(|e| e.into_inner());
        let buffers = guard.get_or_insert_with(|| Buffers::new(&self.ctx.device, &self.gains));
        for (seg, outs) in requests.chunks(segment).zip(out.chunks_mut(segment)) {
            self.segment(buffers, seg, horizon, outs, max_binding)?;
        }
        Ok(())
    }

    fn segment(
        &self,
        b: &mut Buffers,
        requests: &[&Request<'_>],
        horizon: usize,
        out: &mut [Evaluation],
        max_binding: u64,
    ) -> Result<(), GpuError> {
        let device = &self.ctx.device;
        let queue = &self.ctx.queue;
        let limits = &self.ctx.limits;
        let nm = self.model.library.num_modes();
        let stride = 4 + 4 * horizon;
        // Pack.
        let mut reqs = Vec::with_capacity(requests.len());
        let mut controls: Vec<[f32; 2]> = Vec::with_capacity(requests.len() * horizon);
        let mut beliefs: Vec<f32> = Vec::new();
        let mut belief_of: Vec<(*const crate::risk::Snapshot, u32)> = Vec::new();
        let (mut cvar_list, mut entropy_list) = (Vec::new(), Vec::new());
        for (i, r) in requests.iter().enumerate() {
            let s = r.snapshot;
            let (oe, oh) = self.model.interaction.gpu_origins(s.human_s);
            let mut belief = 0u32;
            let has_filters = u32::from(s.filters.len() >= nm);
            if r.entropy.is_on() {
                let ptr = s as *const _;
                belief = match belief_of.iter().find(|(p, _)| *p == ptr) {
                    Some((_, off)) => *off,
                    None => {
                        let off = beliefs.len() as u32;
                        beliefs.extend(s.pi.iter().map(|&x| x as f32));
                        beliefs.extend(s.w.iter().map(|&x| x as f32));
                        for f in s.filters.iter().take(nm) {
                            beliefs.extend([f.v, f.vt, f.p00, f.p01, f.p11].map(|x| x as f32));
                        }
                        belief_of.push((ptr, off));
                        off
                    }
                };
                entropy_list.push(i as u32);
            }
            if r.cvar.is_on() {
                cvar_list.push(i as u32);
            }
            reqs.push(GpuRequest {
                ego: [s.ego.s - oe, s.ego.s_dot, s.ego.d, s.ego.d_dot].map(|x| x as f32),
                human: [
                    (s.human_s - oh) as f32,
                    s.human_v as f32,
                    s.human_v_ref as f32,
                    0.0,
                ],
                key: [
                    r.key.seed as u32,
                    (r.key.seed >> 32) as u32,
                    r.key.trial,
                    r.key.step,
                ],
                info: [r.key.request, r.mode as u32, belief, has_filters],
                v_star: {
                    let (mean, sd) = s.target_posterior(&self.model.library, r.mode);
                    [mean as f32, sd as f32, 0.0, 0.0]
                },
            });
            controls.extend(r.controls.iter().map(|u| [u.a_s as f32, u.a_d as f32]));
        }
        let lookahead = self.model.params.entropy_lookahead.min(horizon);
        let params = GpuParams {
            horizon: horizon as u32,
            lookahead: lookahead as u32,
            result_stride: stride as u32,
            ..self.base
        };
        // Chunks: workgroups per dispatch and the scratch binding.
        let samples = self.model.params.samples as u64;
        let scratch_per = 8 * samples;
        let scratch_cap = max_binding.min(1 << 28);
        let mut chunk = (limits.max_compute_workgroups_per_dimension as usize)
            .min(((scratch_cap / scratch_per) as usize).max(1));
        if let Some(m) = self.max_chunk {
            chunk = chunk.min(m);
        }
        let mut dispatches: Vec<(bool, GpuChunk)> = Vec::new();
        let mut base = 0u32;
        for (is_cvar, list) in [(true, &cvar_list), (false, &entropy_list)] {
            for c in list.chunks(chunk) {
                dispatches.push((
                    is_cvar,
                    GpuChunk {
                        base,
                        count: c.len() as u32,
                        _pad: [0; 2],
                    },
                ));
                base += c.len() as u32;
            }
        }
        let list: Vec<u32> = cvar_list.iter().chain(&entropy_list).copied().collect();
        let slot = u64::from(limits.min_uniform_buffer_offset_alignment).max(256);
        let mut chunk_bytes = vec![0u8; (dispatches.len().max(1) as u64 * slot) as usize];
        for (k, (_, c)) in dispatches.iter().enumerate() {
            let at = k * slot as usize;
            chunk_bytes[at..at + std::mem::size_of::<GpuChunk>()]
                .copy_from_slice(bytemuck::bytes_of(c));
        }
        let largest_cvar = dispatches
            .iter()
            .filter(|(c, _)| *c)
            .map(|(_, c)| c.count as u64)
            .max()
            .unwrap_or(0);
        let result_bytes = (requests.len() * stride * 4) as u64;
        let scope_v = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let scope_m = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        queue.write_buffer(&b.params, 0, bytemuck::bytes_of(&params));
        let cap = u64::MAX;
        let chunks = b.chunks.get(device, chunk_bytes.len() as u64, cap).clone();
        queue.write_buffer(&chunks, 0, &chunk_bytes);
        let put = |g: &mut Grown, data: &[u8]| -> wgpu::Buffer {
            let buf = g.get(device, data.len() as u64, max_binding).clone();
            if !data.is_empty() {
                queue.write_buffer(&buf, 0, data);
            }
            buf
        };
        let requests_buf = put(&mut b.requests, bytemuck::cast_slice(&reqs));
        let controls_buf = put(&mut b.controls, bytemuck::cast_slice(&controls));
        let beliefs_buf = put(&mut b.beliefs, bytemuck::cast_slice(&beliefs));
        let list_buf = put(&mut b.list, bytemuck::cast_slice(&list));
        let results = b.results.get(device, result_bytes, max_binding).clone();
        let scratch = b
            .scratch
            .get(device, largest_cvar * scratch_per, scratch_cap)
            .clone();
        let staging = b.staging.get(device, result_bytes, cap).clone();
        fn entry(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
            wgpu::BindGroupEntry {
                binding,
                resource: buffer.as_entire_binding(),
            }
        }
        let pl = &self.ctx.pipelines;
        let group0 = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("evaluator group 0"),
            layout: &pl.eval0,
            entries: &[
                entry(0, &b.params),
                entry(1, &b.gains),
                entry(2, &requests_buf),
                entry(3, &controls_buf),
                entry(4, &beliefs_buf),
                entry(5, &list_buf),
                entry(6, &results),
                entry(7, &scratch),
            ],
        });
        let group1 = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("evaluator group 1"),
            layout: &pl.eval1,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &chunks,
                    offset: 0,
                    size: NonZeroU64::new(std::mem::size_of::<GpuChunk>() as u64),
                }),
            }],
        });
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("evaluate"),
        });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("evaluate"),
                timestamp_writes: None,
            });
            pass.set_bind_group(0, &group0, &[]);
            for (k, (is_cvar, c)) in dispatches.iter().enumerate() {
                pass.set_pipeline(if *is_cvar {
                    &self.pipelines.cvar
                } else {
                    &self.pipelines.entropy
                });
                pass.set_bind_group(1, &group1, &[(k as u64 * slot) as u32]);
                pass.dispatch_workgroups(c.count, 1, 1);
            }
        }
        encoder.copy_buffer_to_buffer(&results, 0, &staging, 0, result_bytes);
        queue.submit([encoder.finish()]);
        let slice = staging.slice(..result_bytes);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Runtime(e.to_string()))?;
        let mapped = rx
            .recv()
            .map_err(|e| GpuError::Runtime(e.to_string()))?
            .map_err(|e| GpuError::Runtime(e.to_string()));
        let oom = pollster::block_on(scope_m.pop());
        let invalid = pollster::block_on(scope_v.pop());
        if let Some(e) = invalid.or(oom) {
            return Err(GpuError::Runtime(e.to_string()));
        }
        mapped?;
        {
            let view = slice
                .get_mapped_range()
                .map_err(|e| GpuError::Runtime(e.to_string()))?;
            let vals: &[f32] = bytemuck::cast_slice(&view);
            for (i, (r, o)) in requests.iter().zip(out.iter_mut()).enumerate() {
                let v = &vals[i * stride..(i + 1) * stride];
                let grad = |at: usize| -> Vec<PathControl> {
                    (0..horizon)
                        .map(|t| PathControl {
                            a_s: f64::from(v[at + 2 * t]),
                            a_d: f64::from(v[at + 2 * t + 1]),
                        })
                        .collect()
                };
                *o = Evaluation {
                    mean: f64::NAN,
                    var: f64::NAN,
                    cvar: f64::NAN,
                    cvar_grad: Vec::new(),
                    expected_entropy: f64::NAN,
                    entropy_grad: Vec::new(),
                };
                // The shader always differentiates; a request of the values alone gets none.
                if r.cvar.is_on() {
                    o.mean = f64::from(v[0]);
                    o.var = f64::from(v[1]);
                    o.cvar = f64::from(v[2]);
                }
                if r.cvar == Cvar::Gradient {
                    o.cvar_grad = grad(4);
                }
                if r.entropy.is_on() {
                    o.expected_entropy = f64::from(v[3]);
                }
                // The shader always differentiates; a request of the value alone gets none.
                if r.entropy == Entropy::Gradient {
                    o.entropy_grad = grad(4 + 2 * horizon);
                }
            }
        }
        staging.unmap();
        Ok(())
    }
}

/// Set once the device has failed and the CPU took over (said once on standard error).
static FELL_BACK: AtomicBool = AtomicBool::new(false);

impl Evaluator for GpuEvaluator {
    fn name(&self) -> &str {
        "wgpu"
    }

    fn evaluate(&self, requests: &[Request<'_>], out: &mut Vec<Evaluation>) {
        out.clear();
        out.resize(requests.len(), Evaluation::default());
        let horizon = requests
            .iter()
            .find(|r| r.cvar.is_on() || r.entropy.is_on())
            .map_or(0, |r| r.controls.len());
        let (gpu, cpu): (Vec<usize>, Vec<usize>) = (0..requests.len()).partition(|&i| {
            let r = &requests[i];
            horizon > 0
                && r.controls.len() == horizon
                && r.mode < self.model.library.num_modes()
                && (r.cvar.is_on() || r.entropy.is_on())
        });
        let on_gpu: Vec<&Request<'_>> = gpu.iter().map(|&i| &requests[i]).collect();
        let mut results = vec![Evaluation::default(); on_gpu.len()];
        let mut cpu = cpu;
        if !on_gpu.is_empty() && horizon <= MAX_HORIZON {
            if let Err(e) = self.evaluate_gpu(&on_gpu, horizon, &mut results) {
                if !FELL_BACK.swap(true, Ordering::Relaxed) {
                    eprintln!(
                        "beliefsteer: the wgpu evaluator failed ({e}); the CPU evaluator takes over"
                    );
                }
                cpu.extend(&gpu);
            } else {
                for (&i, e) in gpu.iter().zip(results) {
                    out[i] = e;
                }
            }
        } else {
            cpu.extend(&gpu);
        }
        for i in cpu {
            out[i] = self.model.evaluate_one(&requests[i]);
        }
    }
}

/// The Philox words and the normals of each counter (see [`GpuContext::draws`]).
pub type Draws = (Vec<[u32; 4]>, Vec<[f32; 4]>);

impl GpuContext {
    /// The Philox words and the four Box-Muller normals of each counter under `key`, computed
    /// by the shaders' own functions (`rng.wgsl`): for tests that compare raw draws with the
    /// CPU's.
    pub fn draws(&self, key: [u32; 2], counters: &[[u32; 4]]) -> Result<Draws, GpuError> {
        use wgpu::BufferUsages as U;
        let device = &self.device;
        let n = counters.len();
        if n == 0 {
            return Ok((Vec::new(), Vec::new()));
        }
        let bytes = (n * 16) as u64;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mk = |label, size, usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage,
                mapped_at_creation: false,
            })
        };
        let params = mk("draw params", 16, U::UNIFORM | U::COPY_DST);
        let ctr = mk("counters", bytes, U::STORAGE | U::COPY_DST);
        let words = mk("words", bytes, U::STORAGE | U::COPY_SRC);
        let gauss = mk("gaussians", bytes, U::STORAGE | U::COPY_SRC);
        let staging = mk("draw staging", 2 * bytes, U::MAP_READ | U::COPY_DST);
        let p = GpuDrawParams {
            key,
            count: n as u32,
            _pad: 0,
        };
        self.queue.write_buffer(&params, 0, bytemuck::bytes_of(&p));
        self.queue
            .write_buffer(&ctr, 0, bytemuck::cast_slice(counters));
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("draws"),
            layout: &self.pipelines.draws_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: params.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: ctr.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: words.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: gauss.as_entire_binding(),
                },
            ],
        });
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("draws"),
        });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("draws"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.pipelines.draws);
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups((n as u32).div_ceil(64), 1, 1);
        }
        enc.copy_buffer_to_buffer(&words, 0, &staging, 0, bytes);
        enc.copy_buffer_to_buffer(&gauss, 0, &staging, bytes, bytes);
        self.queue.submit([enc.finish()]);
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Runtime(e.to_string()))?;
        rx.recv()
            .map_err(|e| GpuError::Runtime(e.to_string()))?
            .map_err(|e| GpuError::Runtime(e.to_string()))?;
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Runtime(e.to_string()));
        }
        let out = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| GpuError::Runtime(e.to_string()))?;
            let w: &[[u32; 4]] = bytemuck::cast_slice(&view[..bytes as usize]);
            let g: &[[f32; 4]] = bytemuck::cast_slice(&view[bytes as usize..]);
            (w.to_vec(), g.to_vec())
        };
        staging.unmap();
        Ok(out)
    }
}
