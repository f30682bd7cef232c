// The expected posterior entropy E[H] after an L-step lookahead and its exact gradient with
// respect to u_0..u_{L-1} held over blocks of params.entropy_block steps (one derivative per
// block and axis, spread evenly over the block's controls): one workgroup per request, one thread per lookahead sample (strided),
// forward-mode dual numbers through the whole lookahead, belief updates included
// (src/risk/entropy.rs is the specification). Composed after rng.wgsl and model.wgsl.

// A dual number with up to 16 derivative slots: (a_s, a_d) of each lookahead block.
struct D {
    v: f32,
    g0: vec4<f32>,
    g1: vec4<f32>,
    g2: vec4<f32>,
    g3: vec4<f32>,
}

fn dc(v: f32) -> D {
    return D(v, vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
}

fn dvar(v: f32, slot: u32) -> D {
    var d = dc(v);
    let one = vec4<f32>(f32(slot % 4u == 0u), f32(slot % 4u == 1u), f32(slot % 4u == 2u), f32(slot % 4u == 3u));
    switch slot / 4u {
        case 0u: { d.g0 = one; }
        case 1u: { d.g1 = one; }
        case 2u: { d.g2 = one; }
        default: { d.g3 = one; }
    }
    return d;
}

fn dadd(a: D, b: D) -> D {
    return D(a.v + b.v, a.g0 + b.g0, a.g1 + b.g1, a.g2 + b.g2, a.g3 + b.g3);
}

fn dsub(a: D, b: D) -> D {
    return D(a.v - b.v, a.g0 - b.g0, a.g1 - b.g1, a.g2 - b.g2, a.g3 - b.g3);
}

fn daddc(a: D, c: f32) -> D {
    return D(a.v + c, a.g0, a.g1, a.g2, a.g3);
}

fn dscale(a: D, c: f32) -> D {
    return D(a.v * c, a.g0 * c, a.g1 * c, a.g2 * c, a.g3 * c);
}

fn dmul(a: D, b: D) -> D {
    return D(a.v * b.v, a.g0 * b.v + b.g0 * a.v, a.g1 * b.v + b.g1 * a.v, a.g2 * b.v + b.g2 * a.v, a.g3 * b.v + b.g3 * a.v);
}

// f(a) with f'(a) = df.
fn dchain(a: D, f: f32, df: f32) -> D {
    return D(f, a.g0 * df, a.g1 * df, a.g2 * df, a.g3 * df);
}

fn ddiv(a: D, b: D) -> D {
    let q = a.v / b.v;
    let ib = 1.0 / b.v;
    return D(q, (a.g0 - b.g0 * q) * ib, (a.g1 - b.g1 * q) * ib, (a.g2 - b.g2 * q) * ib, (a.g3 - b.g3 * q) * ib);
}

fn dexp(a: D) -> D {
    let e = exp(a.v);
    return dchain(a, e, e);
}

fn dln(a: D) -> D {
    return dchain(a, log(a.v), 1.0 / a.v);
}

fn dsqrt(a: D) -> D {
    let s = sqrt(a.v);
    return dchain(a, s, 0.5 / s);
}

fn dsigm(a: D) -> D {
    let s = sigm(a.v);
    return dchain(a, s, s * (1.0 - s));
}

fn is_log_zero(a: D) -> bool {
    return a.v <= LOG_ZERO_BELOW;
}

// a + b in log space, where log(0) absorbs.
fn dlogmul(a: D, b: D) -> D {
    if is_log_zero(a) || is_log_zero(b) {
        return dc(LOG_ZERO);
    }
    return dadd(a, b);
}

// log(gamma e^x + (1 - gamma) c), the persistence mixing.
fn forget(x: D, gamma: f32, c: f32) -> D {
    if gamma >= 1.0 {
        return x;
    }
    if is_log_zero(x) {
        return dc(log((1.0 - gamma) * c));
    }
    return dln(daddc(dscale(dexp(x), gamma), (1.0 - gamma) * c));
}

var<workgroup> wg_h: array<D, 64>;

// The final entropy of lookahead sample j.
fn lookahead(ri: u32, j: u32) -> D {
    let req = requests[ri];
    let nm = params.num_modes;
    let ni = params.num_intents;
    let b = req.info.z;
    let wb = b + ni;
    let fb = wb + nm;
    // The true mode: the stratified inverse CDF of omega_ik = pi_i w_ik at (j + 1/2) / S_H.
    var total = 0.0;
    var off = 0u;
    for (var i = 0u; i < ni; i = i + 1u) {
        for (var k = off; k < off + intent_size(i); k = k + 1u) {
            total = total + beliefs[b + i] * beliefs[wb + k];
        }
        off = off + intent_size(i);
    }
    let u = (f32(j) + 0.5) / f32(params.entropy_samples) * total;
    var truth = nm - 1u;
    var acc = 0.0;
    var found = false;
    off = 0u;
    for (var i = 0u; i < ni; i = i + 1u) {
        for (var k = off; k < off + intent_size(i); k = k + 1u) {
            acc = acc + beliefs[b + i] * beliefs[wb + k];
            if !found && u < acc {
                truth = k;
                found = true;
            }
        }
        off = off + intent_size(i);
    }
    let mode = params.modes[truth];
    var log_pi: array<D, 8>;
    var log_w: array<D, 16>;
    var logl: array<D, 16>;
    var fv: array<D, 16>;
    var fvt: array<D, 16>;
    var p00: array<f32, 16>;
    var p01: array<f32, 16>;
    var p11: array<f32, 16>;
    for (var i = 0u; i < ni; i = i + 1u) {
        let p = beliefs[b + i];
        log_pi[i] = dc(select(LOG_ZERO, log(p), p > 0.0));
    }
    let has_filters = req.info.w != 0u;
    for (var k = 0u; k < nm; k = k + 1u) {
        let w = beliefs[wb + k];
        log_w[k] = dc(select(LOG_ZERO, log(w), w > 0.0));
        logl[k] = dc(0.0);
        if has_filters {
            fv[k] = dc(beliefs[fb + 5u * k]);
            fvt[k] = dc(beliefs[fb + 5u * k + 1u]);
            p00[k] = beliefs[fb + 5u * k + 2u];
            p01[k] = beliefs[fb + 5u * k + 3u];
            p11[k] = beliefs[fb + 5u * k + 4u];
        }
    }
    let dt = params.dt;
    let h = 0.5 * dt * dt;
    let sv = params.sensor_sd;
    let r = sv * sv;
    let gamma = params.gamma;
    var x0 = dc(req.ego.x);
    var x1 = dc(req.ego.y);
    var x2 = dc(req.ego.z);
    var x3 = dc(req.ego.w);
    var sh = dc(req.human.x);
    var vh = dc(req.human.y);
    var v_obs_prev = dc(req.human.y);
    var v_target = 0.0;
    let n = params.horizon;
    for (var t = 0u; t < params.lookahead; t = t + 1u) {
        let z4 = normals4(risk_counter(req.key, req.info.x, 2u, j, t), req.key.xy);
        if t == 0u {
            // The posterior over the true mode's target speed: its filter's, else its prior.
            if has_filters {
                v_target = beliefs[fb + 5u * truth + 1u] + sqrt(max(beliefs[fb + 5u * truth + 4u], 0.0)) * z4.z;
            } else {
                v_target = req.human.z + mode.target_mean + mode.target_sd * z4.z;
            }
        }
        let uc = controls[ri * n + t];
        let a_s = dvar(uc.x, 2u * (t / params.entropy_block));
        let a_d = dvar(uc.y, 2u * (t / params.entropy_block) + 1u);
        // The true human responds to the ego's current state.
        let phi = dpressure(x0, x1, x2, x3, sh, vh);
        let a = daddc(dadd(dscale(daddc(dscale(vh, -1.0), v_target), mode.speed_gain), dscale(phi, mode.pressure_gain)), z4.x * mode.accel_sd);
        let n0 = dadd(dadd(x0, dscale(x1, dt)), dscale(a_s, h));
        let n1 = dadd(x1, dscale(a_s, dt));
        let n2 = dadd(dadd(x2, dscale(x3, dt)), dscale(a_d, h));
        let n3 = dadd(x3, dscale(a_d, dt));
        var v1 = dadd(vh, dscale(a, dt));
        if v1.v < 0.0 {
            v1 = dc(0.0);
        }
        let s1 = dadd(sh, dscale(dadd(vh, v1), 0.5 * dt));
        // The ego observes the new speed and updates its belief from the state it saw.
        let v_obs = daddc(v1, z4.y * sv);
        if has_filters {
            let phi_seen = dpressure(x0, x1, x2, x3, sh, v_obs_prev);
            for (var k = 0u; k < nm; k = k + 1u) {
                let md = params.modes[k];
                let f00 = 1.0 - md.speed_gain * dt;
                let f01 = md.speed_gain * dt;
                let q = (md.accel_sd * dt) * (md.accel_sd * dt);
                let v = dadd(dadd(dscale(fv[k], f00), dscale(fvt[k], f01)), dscale(phi_seen, md.pressure_gain * dt));
                let q00 = p00[k] * (f00 * f00) + p01[k] * (2.0 * f00 * f01) + p11[k] * (f01 * f01) + q;
                let q01 = p01[k] * f00 + p11[k] * f01;
                let q11 = p11[k] + 1e-10;
                let s = q00 + r;
                let y = dsub(v_obs, v);
                logl[k] = daddc(dscale(dmul(y, y), -1.0 / (2.0 * s)), -0.5 * log(TAU * s));
                let k0 = q00 / s;
                let k1 = q01 / s;
                fv[k] = dadd(v, dscale(y, k0));
                fvt[k] = dadd(fvt[k], dscale(y, k1));
                p00[k] = q00 - k0 * q00;
                p01[k] = q01 - k0 * q01;
                p11[k] = q11 - k1 * q01;
            }
        }
        // Algorithm 1 in log space, after the persistence mixing.
        var log_l: array<D, 8>;
        var off2 = 0u;
        for (var i = 0u; i < ni; i = i + 1u) {
            let kn = intent_size(i);
            log_pi[i] = forget(log_pi[i], gamma, 1.0 / f32(ni));
            var mx = LOG_ZERO;
            for (var k = off2; k < off2 + kn; k = k + 1u) {
                log_w[k] = forget(log_w[k], gamma, 1.0 / f32(kn));
                let e = dlogmul(log_w[k], logl[k]);
                if !is_log_zero(e) {
                    mx = max(mx, e.v);
                }
            }
            var li = dc(LOG_ZERO);
            if mx > LOG_ZERO_BELOW {
                var sum = dc(0.0);
                for (var k = off2; k < off2 + kn; k = k + 1u) {
                    let e = dlogmul(log_w[k], logl[k]);
                    if !is_log_zero(e) {
                        sum = dadd(sum, dexp(daddc(e, -mx)));
                    }
                }
                li = daddc(dln(sum), mx);
                for (var k = off2; k < off2 + kn; k = k + 1u) {
                    let e = dlogmul(log_w[k], logl[k]);
                    if is_log_zero(e) {
                        log_w[k] = dc(LOG_ZERO);
                    } else {
                        log_w[k] = dsub(e, li);
                    }
                }
            }
            log_l[i] = li;
            off2 = off2 + kn;
        }
        var mz = LOG_ZERO;
        for (var i = 0u; i < ni; i = i + 1u) {
            let e = dlogmul(log_pi[i], log_l[i]);
            if !is_log_zero(e) {
                mz = max(mz, e.v);
            }
        }
        var zsum = dc(0.0);
        for (var i = 0u; i < ni; i = i + 1u) {
            let e = dlogmul(log_pi[i], log_l[i]);
            if !is_log_zero(e) {
                zsum = dadd(zsum, dexp(daddc(e, -mz)));
            }
        }
        let z = daddc(dln(zsum), mz);
        for (var i = 0u; i < ni; i = i + 1u) {
            let e = dlogmul(log_pi[i], log_l[i]);
            if is_log_zero(e) {
                log_pi[i] = dc(LOG_ZERO);
            } else {
                log_pi[i] = dsub(e, z);
            }
        }
        v_obs_prev = v_obs;
        x0 = n0;
        x1 = n1;
        x2 = n2;
        x3 = n3;
        sh = s1;
        vh = v1;
    }
    // Eq. 4, with 0 log 0 = 0.
    var hsum = dc(0.0);
    for (var i = 0u; i < ni; i = i + 1u) {
        if !is_log_zero(log_pi[i]) {
            hsum = dsub(hsum, dmul(dexp(log_pi[i]), log_pi[i]));
        }
    }
    for (var k = 0u; k < nm; k = k + 1u) {
        if !is_log_zero(log_w[k]) {
            hsum = dsub(hsum, dmul(dexp(log_w[k]), log_w[k]));
        }
    }
    return hsum;
}

fn slot(d: D, s: u32) -> f32 {
    switch s / 4u {
        case 0u: { return d.g0[s % 4u]; }
        case 1u: { return d.g1[s % 4u]; }
        case 2u: { return d.g2[s % 4u]; }
        default: { return d.g3[s % 4u]; }
    }
}

@compute @workgroup_size(64)
fn entropy_main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    if wid.x >= chunk.count {
        return;
    }
    let ri = list[chunk.base + wid.x];
    var acc = dc(0.0);
    for (var j = lid; j < params.entropy_samples; j = j + WG) {
        acc = dadd(acc, lookahead(ri, j));
    }
    wg_h[lid] = acc;
    workgroupBarrier();
    if lid == 0u {
        var total = dc(0.0);
        for (var i = 0u; i < WG; i = i + 1u) {
            total = dadd(total, wg_h[i]);
        }
        let mean = dscale(total, 1.0 / f32(params.entropy_samples));
        let out = ri * params.result_stride;
        let n = params.horizon;
        results[out + 3u] = mean.v;
        for (var t = 0u; t < n; t = t + 1u) {
            var g = vec2<f32>(0.0);
            if t < params.lookahead {
                // The block's derivative spread evenly over its controls.
                let eb = params.entropy_block;
                let b = t / eb;
                let len = f32(min(eb, params.lookahead - b * eb));
                g = vec2<f32>(slot(mean, 2u * b), slot(mean, 2u * b + 1u)) / len;
            }
            results[out + 4u + 2u * n + 2u * t] = g.x;
            results[out + 5u + 2u * n + 2u * t] = g.y;
        }
    }
}
