// Rollouts, costs, VaR, CVaR and the CVaR's pathwise gradient: one workgroup per request, one
// fused pass (src/risk/rollout.rs is the specification). Composed after rng.wgsl and
// model.wgsl.
//
// 1. Each thread rolls out samples lid, lid + WG, ... and stores each cost as an order key.
// 2. A radix select (four 8-bit digits, a 256-bin histogram in workgroup memory per digit)
//    finds the m-th largest cost exactly: the VaR.
// 3. The worst m are every cost above the VaR and, of the costs equal to it, the ones with the
//    lowest sample indices (a workgroup scan over contiguous slices ranks the ties): the same
//    set as the CPU's, whichever threads hold them. Their indices go to the selected list.
// 4. The threads share the selected samples out and run each one's adjoint recursion; the
//    gradients are summed over threads in a fixed order.

var<workgroup> hist: array<atomic<u32>, 256>;
var<workgroup> wg_pick: vec2<u32>;
var<workgroup> wg_count: array<u32, 64>;
var<workgroup> wg_sum_all: array<f32, 64>;
var<workgroup> wg_sum_tail: array<f32, 64>;
var<workgroup> wg_grad: array<vec2<f32>, 512>;

// Larger costs get smaller keys (an order-preserving map of the f32 bits, reversed).
fn cost_key(c: f32) -> u32 {
    let b = bitcast<u32>(c);
    let ascending = select(b | 0x80000000u, ~b, (b & 0x80000000u) != 0u);
    return ~ascending;
}

fn key_cost(k: u32) -> f32 {
    let ascending = ~k;
    let b = select(~ascending, ascending & 0x7FFFFFFFu, (ascending & 0x80000000u) != 0u);
    return bitcast<f32>(b);
}

// The first three normals of the rollout stream's block for (sample, t) (the fourth is the
// target speed's at t = 0 and unused after).
fn step_normals(req: Request, sample: u32, t: u32) -> vec3<f32> {
    let x = philox4x32_10(risk_counter(req.key, req.info.x, 1u, sample, t), req.key.xy);
    let a = box_muller(u01(x.x), u01(x.y));
    let r = sqrt(max(-2.0 * log(u01(x.z)), 0.0));
    return vec3<f32>(a, -r * cos(TAU * (u01(x.w) - 0.5)));
}

// The ego's disturbance at step t: w_t, plus B K_t (x_t - mu_t) with feedback.
fn disturbance(t: u32, z: vec3<f32>, x: vec4<f32>, mu: vec4<f32>) -> vec4<f32> {
    let n = params.noise;
    var w = vec4<f32>(z.x * n.x, z.x * n.y, z.y * n.z, z.y * n.w);
    if params.feedback_steps > 0u {
        let i = min(t, params.feedback_steps - 1u);
        let e = x - mu;
        let us = dot(gains[2u * i], e);
        let ud = dot(gains[2u * i + 1u], e);
        let dt = params.dt;
        let h = 0.5 * dt * dt;
        w = w + vec4<f32>(h * us, dt * us, h * ud, dt * ud);
    }
    return w;
}

fn mean_step(mu: vec4<f32>, u: vec2<f32>) -> vec4<f32> {
    let dt = params.dt;
    let h = 0.5 * dt * dt;
    return vec4<f32>(mu.x + mu.y * dt + u.x * h, mu.y + u.x * dt, mu.z + mu.w * dt + u.y * h, mu.w + u.y * dt);
}

struct Sampled {
    v_target: f32,
    z0: vec3<f32>,
}

fn first_block(req: Request, mode: Mode, sample: u32) -> Sampled {
    let z = normals4(risk_counter(req.key, req.info.x, 1u, sample, 0u), req.key.xy);
    return Sampled(req.v_star.x + req.v_star.y * z.w, z.xyz);
}

// The state after one step (ego, human (s, v)) and whether the human's speed was clipped.
struct Stepped {
    x: vec4<f32>,
    human: vec2<f32>,
    clipped: bool,
}

fn advance(mode: Mode, x: vec4<f32>, sh: f32, vh: f32, phi: f32, u: vec2<f32>, w: vec4<f32>, e: f32, v_target: f32) -> Stepped {
    let dt = params.dt;
    let h = 0.5 * dt * dt;
    let a = (v_target - vh) * mode.speed_gain + phi * mode.pressure_gain + e;
    let xn = vec4<f32>(
        x.x + x.y * dt + (u.x * h + w.x),
        x.y + (u.x * dt + w.y),
        x.z + x.w * dt + (u.y * h + w.z),
        x.w + (u.y * dt + w.w),
    );
    var v1 = vh + a * dt;
    let clipped = v1 < 0.0;
    if clipped {
        v1 = 0.0;
    }
    return Stepped(xn, vec2<f32>(sh + (vh + v1) * (0.5 * dt), v1), clipped);
}

// J of one sample.
fn rollout_cost(ri: u32, sample: u32) -> f32 {
    let req = requests[ri];
    let mode = params.modes[req.info.y];
    let first = first_block(req, mode, sample);
    let n = params.horizon;
    var x = req.ego;
    var mu = req.ego;
    var sh = req.human.x;
    var vh = req.human.y;
    var j = 0.0;
    for (var t = 0u; t < n; t = t + 1u) {
        var z = first.z0;
        if t > 0u {
            z = step_normals(req, sample, t);
        }
        let w = disturbance(t, z, x, mu);
        let u = controls[ri * n + t];
        let s = advance(mode, x, sh, vh, pressure_value(x, sh, vh), u, w, z.z * mode.accel_sd, first.v_target);
        mu = mean_step(mu, u);
        x = s.x;
        sh = s.human.x;
        vh = s.human.y;
        j = j + step_cost(x, sh);
    }
    return j;
}

// Adds scale * dJ/du_t of one sample to grad (the adjoint recursion of the CPU reference).
fn sample_gradient(ri: u32, sample: u32, scale: f32, grad: ptr<function, array<vec2<f32>, 64>>) {
    let req = requests[ri];
    let mode = params.modes[req.info.y];
    let first = first_block(req, mode, sample);
    let n = params.horizon;
    let dt = params.dt;
    let h = 0.5 * dt * dt;
    var xs: array<vec4<f32>, 65>;
    var hs: array<vec2<f32>, 65>;
    var clipped: array<u32, 2>;
    var x = req.ego;
    var mu = req.ego;
    xs[0] = x;
    hs[0] = req.human.xy;
    for (var t = 0u; t < n; t = t + 1u) {
        var z = first.z0;
        if t > 0u {
            z = step_normals(req, sample, t);
        }
        let w = disturbance(t, z, x, mu);
        let u = controls[ri * n + t];
        let sh = hs[t].x;
        let vh = hs[t].y;
        let s = advance(mode, x, sh, vh, pressure_value(x, sh, vh), u, w, z.z * mode.accel_sd, first.v_target);
        mu = mean_step(mu, u);
        x = s.x;
        xs[t + 1u] = x;
        hs[t + 1u] = s.human;
        if s.clipped {
            clipped[t / 32u] = clipped[t / 32u] | (1u << (t % 32u));
        }
    }
    // lam = dJ/d(state after step t): ego (s, s_dot, d, d_dot), human s_h and v_h.
    var lx = vec4<f32>(0.0);
    var ls = 0.0;
    var lv = 0.0;
    for (var back = 0u; back < n; back = back + 1u) {
        let t = n - 1u - back;
        let cg = step_cost_grad(xs[t + 1u], hs[t + 1u].x);
        lx = lx + cg.ego;
        ls = ls + cg.sh;
        (*grad)[t] = (*grad)[t] + scale * vec2<f32>(lx.x * h + lx.y * dt, lx.z * h + lx.w * dt);
        let p = pressure(xs[t], hs[t].x, hs[t].y);
        let lv1 = lv + ls * 0.5 * dt;
        var px = vec4<f32>(lx.x, lx.x * dt + lx.y, lx.z, lx.z * dt + lx.w);
        var ps = ls;
        var pv = ls * 0.5 * dt;
        if (clipped[t / 32u] & (1u << (t % 32u))) == 0u {
            let k = lv1 * dt * mode.pressure_gain;
            px = px + k * p.d_ego;
            ps = ps + k * p.d_human.x;
            pv = pv + lv1 + k * p.d_human.y - lv1 * dt * mode.speed_gain;
        }
        lx = px;
        ls = ps;
        lv = pv;
    }
}

@compute @workgroup_size(64)
fn cvar_main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    if wid.x >= chunk.count {
        return;
    }
    let ri = list[chunk.base + wid.x];
    let s_count = params.samples;
    let m = params.tail;
    let base = wid.x * 2u * s_count;
    let picked = base + s_count;

    // 1. Every sample's cost.
    for (var k = lid; k < s_count; k = k + WG) {
        scratch[base + k] = cost_key(rollout_cost(ri, k));
    }
    storageBarrier();

    // 2. Radix select of the m-th smallest key (the m-th largest cost).
    var prefix = 0u;
    var mask = 0u;
    var rank = m;
    for (var digit = 0u; digit < 4u; digit = digit + 1u) {
        let shift = 24u - 8u * digit;
        for (var b = lid; b < 256u; b = b + WG) {
            atomicStore(&hist[b], 0u);
        }
        workgroupBarrier();
        for (var k = lid; k < s_count; k = k + WG) {
            let key = scratch[base + k];
            if (key & mask) == prefix {
                atomicAdd(&hist[(key >> shift) & 0xFFu], 1u);
            }
        }
        workgroupBarrier();
        if lid == 0u {
            var below = 0u;
            var bin = 255u;
            var left = rank;
            for (var b = 0u; b < 256u; b = b + 1u) {
                let c = atomicLoad(&hist[b]);
                if below + c >= rank {
                    bin = b;
                    left = rank - below;
                    break;
                }
                below = below + c;
            }
            wg_pick = vec2<u32>(bin, left);
        }
        workgroupBarrier();
        let pick = wg_pick;
        prefix = prefix | (pick.x << shift);
        mask = mask | (0xFFu << shift);
        rank = pick.y;
        workgroupBarrier();
    }
    let var_key = prefix;
    // How many of the costs equal to the VaR belong to the worst m (lowest indices first).
    let ties_needed = rank;

    // 3. The worst m, in sample order, over contiguous slices.
    let per = (s_count + WG - 1u) / WG;
    let k0 = min(lid * per, s_count);
    let k1 = min(k0 + per, s_count);
    var ties = 0u;
    var above = 0u;
    var sum_all = 0.0;
    for (var k = k0; k < k1; k = k + 1u) {
        let key = scratch[base + k];
        sum_all = sum_all + key_cost(key);
        if key == var_key {
            ties = ties + 1u;
        } else if key < var_key {
            above = above + 1u;
        }
    }
    wg_count[lid] = ties;
    wg_sum_all[lid] = sum_all;
    workgroupBarrier();
    var ties_before = 0u;
    for (var i = 0u; i < lid; i = i + 1u) {
        ties_before = ties_before + wg_count[i];
    }
    workgroupBarrier();
    let taken_ties = min(ties, ties_needed - min(ties_needed, ties_before));
    wg_count[lid] = above + taken_ties;
    workgroupBarrier();
    var pos = 0u;
    for (var i = 0u; i < lid; i = i + 1u) {
        pos = pos + wg_count[i];
    }
    var seen = ties_before;
    var sum_tail = 0.0;
    for (var k = k0; k < k1; k = k + 1u) {
        let key = scratch[base + k];
        var take = key < var_key;
        if key == var_key {
            take = seen < ties_needed;
            seen = seen + 1u;
        }
        if take {
            scratch[picked + pos] = k;
            pos = pos + 1u;
            sum_tail = sum_tail + key_cost(key);
        }
    }
    wg_sum_tail[lid] = sum_tail;
    storageBarrier();
    workgroupBarrier();

    // 4. The CVaR gradient: the threads share out the worst m.
    let n = params.horizon;
    let inv_m = 1.0 / f32(m);
    var g: array<vec2<f32>, 64>;
    for (var j = lid; j < m; j = j + WG) {
        sample_gradient(ri, scratch[picked + j], inv_m, &g);
    }
    let out = ri * params.result_stride;
    for (var t0 = 0u; t0 < n; t0 = t0 + 8u) {
        for (var q = 0u; q < 8u; q = q + 1u) {
            wg_grad[lid * 8u + q] = g[min(t0 + q, 63u)];
        }
        workgroupBarrier();
        if lid < 8u && t0 + lid < n {
            var acc = vec2<f32>(0.0);
            for (var i = 0u; i < WG; i = i + 1u) {
                acc = acc + wg_grad[i * 8u + lid];
            }
            results[out + 4u + 2u * (t0 + lid)] = acc.x;
            results[out + 5u + 2u * (t0 + lid)] = acc.y;
        }
        workgroupBarrier();
    }
    if lid == 0u {
        var total = 0.0;
        var tail = 0.0;
        for (var i = 0u; i < WG; i = i + 1u) {
            total = total + wg_sum_all[i];
            tail = tail + wg_sum_tail[i];
        }
        results[out] = total / f32(s_count);
        results[out + 1u] = key_cost(var_key);
        results[out + 2u] = tail * inv_m;
    }
}
