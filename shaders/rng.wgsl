// Counter-based random numbers: Philox4x32-10 and Box-Muller normals, the same functions as
// src/rng.rs (the CPU reference). WGSL has no 64-bit integers: the 32x32 -> 64-bit product of a
// Philox round is emulated with 16-bit halves. A draw is named by its counter, so a rollout on
// the GPU reads exactly the bits the CPU reads for the same (trial, step, request, stream,
// sample, t, block).

const PHILOX_M0: u32 = 0xD2511F53u;
const PHILOX_M1: u32 = 0xCD9E8D57u;
const PHILOX_W0: u32 = 0x9E3779B9u;
const PHILOX_W1: u32 = 0xBB67AE85u;
const TAU: f32 = 6.283185307179586;

// (high, low) words of the 64-bit product a * b.
fn mulhilo(a: u32, b: u32) -> vec2<u32> {
    let a0 = a & 0xFFFFu;
    let a1 = a >> 16u;
    let b0 = b & 0xFFFFu;
    let b1 = b >> 16u;
    let p00 = a0 * b0;
    let p01 = a0 * b1;
    let p10 = a1 * b0;
    let p11 = a1 * b1;
    let mid = (p00 >> 16u) + (p01 & 0xFFFFu) + (p10 & 0xFFFFu);
    let hi = p11 + (p01 >> 16u) + (p10 >> 16u) + (mid >> 16u);
    return vec2<u32>(hi, a * b);
}

fn philox4x32_10(counter: vec4<u32>, key_in: vec2<u32>) -> vec4<u32> {
    var ctr = counter;
    var key = key_in;
    for (var round = 0u; round < 10u; round = round + 1u) {
        if round > 0u {
            key = key + vec2<u32>(PHILOX_W0, PHILOX_W1);
        }
        let p0 = mulhilo(PHILOX_M0, ctr.x);
        let p1 = mulhilo(PHILOX_M1, ctr.z);
        ctr = vec4<u32>(p1.x ^ ctr.y ^ key.x, p1.y, p0.x ^ ctr.w ^ key.y, p0.y);
    }
    return ctr;
}

// A uniform in (0, 1] from 32 random bits, (x + 1/2) / 2^32 as the CPU computes it, rounded to
// f32 (the largest words round to 1, whose Box-Muller radius is 0).
fn u01(x: u32) -> f32 {
    return (f32(x) + 0.5) * 2.3283064365386963e-10;
}

// Box-Muller: (r cos(2 pi u2), r sin(2 pi u2)) with r = sqrt(-2 ln u1). The angle is reduced to
// [-pi, pi] first (cos(2 pi u) = -cos(2 pi (u - 1/2))), where GPU sin and cos are accurate.
fn box_muller(u1: f32, u2: f32) -> vec2<f32> {
    let r = sqrt(max(-2.0 * log(u1), 0.0));
    let a = TAU * (u2 - 0.5);
    return vec2<f32>(-r * cos(a), -r * sin(a));
}

// The four standard normals of one Philox block.
fn normals4(counter: vec4<u32>, key: vec2<u32>) -> vec4<f32> {
    let x = philox4x32_10(counter, key);
    let a = box_muller(u01(x.x), u01(x.y));
    let b = box_muller(u01(x.z), u01(x.w));
    return vec4<f32>(a, b);
}
