// The evaluator's model: its parameters and buffers and the helpers every conflict kind uses.
// Composed after rng.wgsl and before the conflict kind's functions (conflict_*.wgsl: the ego's
// pressure on the conflict and the step cost, as in src/belief/modes.rs and
// src/risk/rollout.rs), cvar.wgsl and entropy.wgsl (one module per conflict kind, two entry
// points, one bind group layout).
//
// Positions arrive shifted by the host so that f32 keeps them precise: in the merge both cars'
// longitudinal positions are relative to the human's at the snapshot, at the crossing each is
// relative to its own zone entry (every function of the state here depends only on such
// differences).

// Threads per workgroup (one workgroup per request).
const WG: u32 = 64u;
// The longest horizon the adjoint's private trajectory holds.
const MAX_HORIZON: u32 = 64u;
// The largest mode library and intent count the lookahead's private belief holds.
const MAX_MODES: u32 = 16u;
const MAX_INTENTS: u32 = 8u;
// log(0): WGSL leaves infinities to the implementation, so -inf is a finite sentinel.
const LOG_ZERO: f32 = -3.0e38;
const LOG_ZERO_BELOW: f32 = -1.0e38;

struct Mode {
    target_mean: f32,
    target_sd: f32,
    speed_gain: f32,
    pressure_gain: f32,
    accel_sd: f32,
    target_var: f32,
    _pad0: f32,
    _pad1: f32,
}

struct Params {
    samples: u32,
    tail: u32,
    horizon: u32,
    lookahead: u32,
    entropy_samples: u32,
    num_modes: u32,
    num_intents: u32,
    // The E[H] gradient's block length (steps sharing one derivative per axis).
    entropy_block: u32,
    feedback_steps: u32,
    result_stride: u32,
    _pad0: u32,
    _pad1: u32,
    dt: f32,
    gamma: f32,
    sensor_sd: f32,
    _pad2: f32,
    // Per-step process noise on (s, s_dot, d, d_dot).
    noise: vec4<f32>,
    // (safe_gap, scale, smoothing, lateral_scale)
    cost: vec4<f32>,
    // The conflict kind's constants (src/scenario/conflict.rs, Interaction::gpu_geometry).
    geom: vec4<f32>,
    // (length, width, 0, 0)
    body: vec4<f32>,
    // (lateral_lookahead, lateral_scale, longitudinal_scale, time_scale)
    feat0: vec4<f32>,
    // (near_time, near_scale, speed_floor, crossing_scale)
    feat1: vec4<f32>,
    // Modes per intent.
    shape: array<vec4<u32>, 2>,
    modes: array<Mode, 16>,
}

struct Request {
    // The ego's path-frame state (s, s_dot, d, d_dot).
    ego: vec4<f32>,
    // (s_h, v_h, v_ref, 0)
    human: vec4<f32>,
    // (seed low word, seed high word, trial, step)
    key: vec4<u32>,
    // (request id, mode, offset of the belief in `beliefs`, 1 when the belief has filters)
    info: vec4<u32>,
    // The belief's posterior over the request mode's target speed v*: (mean, sd, 0, 0)
    v_star: vec4<f32>,
}

// One dispatch's slice of the pass's request list.
struct Chunk {
    base: u32,
    count: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
// Feedback gains K_t, two rows per step.
@group(0) @binding(1) var<storage, read> gains: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> requests: array<Request>;
// u_t of request r at r * horizon + t.
@group(0) @binding(3) var<storage, read> controls: array<vec2<f32>>;
// Per entropy request: pi, w, then five numbers per mode filter (v, v*, p00, p01, p11).
@group(0) @binding(4) var<storage, read> beliefs: array<f32>;
// The pass's requests (indices into `requests`).
@group(0) @binding(5) var<storage, read> list: array<u32>;
// Per request: mean, VaR, CVaR, E[H], dCVaR/du (2 N), dE[H]/du (2 N).
@group(0) @binding(6) var<storage, read_write> results: array<f32>;
// Per workgroup of a dispatch: S cost keys, then up to S selected sample indices.
@group(0) @binding(7) var<storage, read_write> scratch: array<u32>;
@group(1) @binding(0) var<uniform> chunk: Chunk;

fn intent_size(i: u32) -> u32 {
    return params.shape[i / 4u][i % 4u];
}

// The logistic function, stable on both sides (as src/autodiff.rs).
fn sigm(x: f32) -> f32 {
    if x >= 0.0 {
        return 1.0 / (1.0 + exp(-x));
    }
    let e = exp(x);
    return e / (e + 1.0);
}

// Philox counter of (stream, sample, t, block) in a request.
fn risk_counter(key: vec4<u32>, request: u32, stream: u32, sample: u32, t: u32) -> vec4<u32> {
    return vec4<u32>(key.z, key.w, request, (stream << 28u) | (sample << 9u) | (t << 1u));
}

// The pressure phi and its gradient over (s, s_dot, d, d_dot) and (s_h, v_h).
struct Pressure {
    value: f32,
    d_ego: vec4<f32>,
    d_human: vec2<f32>,
}

// The cost's gradient over (s, s_dot, d, d_dot) (in .ego) and s_h (in .sh).
struct CostGrad {
    ego: vec4<f32>,
    sh: f32,
}

