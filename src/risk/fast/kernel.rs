//! The fast evaluator's kernels: eight samples at a time in f32 lanes, the same model as the
//! reference (`crate::risk::rollout`, `crate::risk::entropy`) operation for operation where it
//! can be, in f32.
//!
//! Every function here is `#[inline(always)]`, so that the entry points of
//! `fast::dispatch`, compiled once for the target's baseline and once with AVX2 enabled,
//! each get their own copy of the whole kernel in their instruction set.

use super::lanes::{D, D8, F, F8, F16, M, M8, U, U8, U16, W};

/// Philox multipliers and Weyl key increments (as [`crate::rng`]).
const M0: u32 = 0xD251_1F53;
const M1: u32 = 0xCD9E_8D57;
const W0: u32 = 0x9E37_79B9;
const W1: u32 = 0xBB67_AE85;

/// Philox4x32-10 of `L` counters that share their first three words.
#[inline(always)]
pub(crate) fn philox<const L: usize>(c: [u32; 3], c3: U<L>, key: [u32; 2]) -> [U<L>; 4] {
    let mut ctr = [U::splat(c[0]), U::splat(c[1]), U::splat(c[2]), c3];
    let mut k = key;
    for round in 0..10 {
        if round > 0 {
            k[0] = k[0].wrapping_add(W0);
            k[1] = k[1].wrapping_add(W1);
        }
        let (hi0, lo0) = ctr[0].mul_hi_lo(M0);
        let (hi1, lo1) = ctr[2].mul_hi_lo(M1);
        ctr = [
            hi1.xor(ctr[1]).xor_splat(k[0]),
            lo1,
            hi0.xor(ctr[3]).xor_splat(k[1]),
            lo0,
        ];
    }
    ctr
}

/// Box-Muller: `(r cos 2 pi u2, r sin 2 pi u2)`, `r = sqrt(-2 ln u1)`. The uniforms
/// ([`U::u01`]) are normal floats in [1.2e-10, 1], so `ln` needs none of its special cases
/// ([`F::ln_normal`]).
#[inline(always)]
fn box_muller<const L: usize>(u1: F<L>, u2: F<L>) -> (F<L>, F<L>) {
    let r = (u1.ln_normal() * -2.0).max(F::zero()).sqrt();
    let (c, s) = u2.cos_sin_tau();
    (r * c, r * s)
}

/// The normals of one Philox block per lane: the first two, the third, and (when `fourth`) the
/// fourth (else zero). The same normals as the reference's `normals`, in f32.
#[inline(always)]
pub(crate) fn normals<const L: usize>(
    c: [u32; 3],
    c3: U<L>,
    key: [u32; 2],
    fourth: bool,
) -> [F<L>; 4] {
    let x = philox(c, c3, key);
    let (a, b) = box_muller(x[0].u01(), x[1].u01());
    let (u1, u2) = (x[2].u01(), x[3].u01());
    if fourth {
        let (c, d) = box_muller(u1, u2);
        [a, b, c, d]
    } else {
        let r = (u1.ln_normal() * -2.0).max(F::zero()).sqrt();
        [a, b, r * u2.cos_sin_tau().0, F::zero()]
    }
}

/// The last counter word of (stream, lanes' samples, t, block 0), as the reference's `counter`.
#[inline(always)]
pub(crate) fn counter3(stream: u32, samples: U8, t: usize) -> U8 {
    let mut c = U8::splat(0);
    for i in 0..W {
        c.0[i] = (stream << 28) | (samples.0[i] << 9) | ((t as u32) << 1);
    }
    c
}

/// The normals of steps `t` and `t + 1` of one stream for the lanes' samples, side by side in
/// sixteen lanes (the first eight step `t`'s). Each lane computes exactly what [`normals`] on
/// eight lanes computes, so the numbers are the same bits; sixteen lanes give the processor two
/// independent chains of dependent operations to interleave (Philox's ten rounds, the
/// polynomials of `ln` and `cos`), which on AVX2 nearly halves the draws' time.
#[inline(always)]
fn normals_pair(p: &Prepared, stream: u32, samples: U8, t: usize, fourth: bool) -> [[F8; 4]; 2] {
    let c3 = U16::join(
        counter3(stream, samples, t),
        counter3(stream, samples, t + 1),
    );
    let mut out = [[F8::zero(); 4]; 2];
    for (k, x) in normals(p.counter, c3, p.key, fourth)
        .into_iter()
        .enumerate()
    {
        [out[0][k], out[1][k]] = x.halves();
    }
    out
}

/// The interaction geometry, the pressure feature's and the cost's shapes, in f32.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Geometry {
    Merge {
        line_d: f32,
    },
    Crossing {
        ego_zone: (f32, f32),
        human_zone: (f32, f32),
    },
}

/// What the kernels need of the model, in f32 (from [`crate::risk::CpuEvaluator`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Model {
    pub geometry: Geometry,
    pub dt: f32,
    // Pressure feature.
    pub lateral_lookahead: f32,
    pub inv_lateral_scale: f32,
    pub inv_longitudinal_scale: f32,
    pub inv_time_scale: f32,
    pub near_time: f32,
    pub inv_near_scale: f32,
    pub speed_floor2: f32,
    pub crossing_scale: f32,
    // Cost.
    pub safe_gap: f32,
    pub inv_cost_scale: f32,
    pub smoothing2: f32,
    pub inv_cost_lateral_scale: f32,
    pub length: f32,
    pub width: f32,
    pub process_noise: [f32; 4],
    pub sensor_velocity_sd: f32,
    pub gamma: f32,
}

impl Model {
    /// The ego's pressure on the conflict (as [`crate::belief::modes::FeatureParams::pressure`]).
    #[inline(always)]
    pub fn pressure<const L: usize, const N: usize>(
        &self,
        x: &[D<L, N>; 4],
        sh: D<L, N>,
        vh: D<L, N>,
    ) -> D<L, N> {
        self.pressure_at(&self.ego_pressure(x), self.human_gate(sh), sh, vh)
    }

    /// The pressure's factors that read only the ego's state: in the merge the lateral factor
    /// and the ego's `s`, at a crossing the ego's time to its zone, the gate on that time and
    /// the ego's gate on its zone (the same operations as [`Model::pressure`], so the same bits).
    #[inline(always)]
    pub fn ego_pressure<const L: usize, const N: usize>(
        &self,
        x: &[D<L, N>; 4],
    ) -> EgoPressure<L, N> {
        match self.geometry {
            Geometry::Merge { line_d } => {
                let lat = ((x[2] + x[3] * self.lateral_lookahead - line_d)
                    * self.inv_lateral_scale)
                    .sigmoid();
                EgoPressure([lat, x[0], D::cst(0.0)])
            }
            Geometry::Crossing { ego_zone, .. } => {
                let te = (-x[0] + ego_zone.0) / (x[1] * x[1] + self.speed_floor2).sqrt();
                let near = ((-te + self.near_time) * self.inv_near_scale).sigmoid();
                let ego_in = (-x[0] + ego_zone.1).sigmoid();
                EgoPressure([te, near, ego_in])
            }
        }
    }

    /// At a crossing, the human's gate on its zone (it reads only `sh`); 1 in the merge.
    #[inline(always)]
    pub fn human_gate<const L: usize, const N: usize>(&self, sh: D<L, N>) -> D<L, N> {
        match self.geometry {
            Geometry::Merge { .. } => D::cst(1.0),
            Geometry::Crossing { human_zone, .. } => (-sh + human_zone.1).sigmoid(),
        }
    }

    /// The pressure from its ego factors ([`Model::ego_pressure`]) and the human's gate
    /// ([`Model::human_gate`]) at the human's `(sh, vh)`.
    #[inline(always)]
    pub fn pressure_at<const L: usize, const N: usize>(
        &self,
        e: &EgoPressure<L, N>,
        gate: D<L, N>,
        sh: D<L, N>,
        vh: D<L, N>,
    ) -> D<L, N> {
        let [a, b, c] = e.0;
        match self.geometry {
            Geometry::Merge { .. } => {
                let adv = ((b - sh) * self.inv_longitudinal_scale).sigmoid();
                a * adv
            }
            Geometry::Crossing { human_zone, .. } => {
                let th = (-sh + human_zone.0) / (vh * vh + self.speed_floor2).sqrt();
                let adv = ((th - a) * self.inv_time_scale).sigmoid();
                adv * b * c * gate * self.crossing_scale
            }
        }
    }

    /// Whether the pressure depends on the human's speed (at a crossing, through its arrival
    /// time; in the merge it does not).
    #[inline(always)]
    pub fn pressure_reads_speed(&self) -> bool {
        matches!(self.geometry, Geometry::Crossing { .. })
    }

    /// Whether the pressure depends on the ego's lateral state (in the merge, through its
    /// progress into the lane; at a crossing it does not, so nothing in the entropy lookahead
    /// depends on the lateral controls and their derivatives are exactly 0).
    #[inline(always)]
    pub fn pressure_reads_lateral(&self) -> bool {
        matches!(self.geometry, Geometry::Merge { .. })
    }

    /// One step's cost at the state after it (as [`crate::risk::CostParams::step_cost`]).
    #[inline(always)]
    pub fn step_cost<const L: usize, const N: usize>(
        &self,
        x: &[D<L, N>; 4],
        sh: D<L, N>,
    ) -> D<L, N> {
        let (gap, weight) = match self.geometry {
            Geometry::Merge { line_d } => {
                let ds = x[0] - sh;
                let gap = (ds * ds + self.smoothing2).sqrt() - self.length;
                let lane_center = 2.0 * line_d;
                let w =
                    ((x[2] - (lane_center - self.width)) * self.inv_cost_lateral_scale).sigmoid();
                (gap, w)
            }
            Geometry::Crossing {
                ego_zone,
                human_zone,
            } => {
                let de = x[0] - 0.5 * (ego_zone.0 + ego_zone.1);
                let dh = sh - 0.5 * (human_zone.0 + human_zone.1);
                let ks = self.inv_cost_lateral_scale;
                let w = inside(de, 0.5 * (ego_zone.1 - ego_zone.0), ks)
                    * inside(dh, 0.5 * (human_zone.1 - human_zone.0), ks);
                (
                    (de * de + dh * dh + self.smoothing2).sqrt() - 0.5 * (self.length + self.width),
                    w,
                )
            }
        };
        weight * ((-gap + self.safe_gap) * self.inv_cost_scale).exp()
    }
}

/// The pressure's factors that read only the ego's state ([`Model::ego_pressure`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct EgoPressure<const L: usize, const N: usize>([D<L, N>; 3]);

/// A footprint's overlap with the conflict square: a smooth indicator of its centre within
/// `half` of the square's centre, at logistic scale `1 / ks`.
#[inline(always)]
fn inside<const L: usize, const N: usize>(d: D<L, N>, half: f32, ks: f32) -> D<L, N> {
    ((d + half) * ks).sigmoid() * ((-d + half) * ks).sigmoid()
}

/// The lanes `v` as an input with derivative slot `i`.
#[inline(always)]
fn var6(v: F8, i: usize) -> D8<6> {
    let mut d = D8::<6>::of(v);
    d.d[i] = F8::splat(1.0);
    d
}

/// The values of a state.
#[inline(always)]
fn values<const L: usize, const N: usize>(x: &[D<L, N>; 4]) -> [F<L>; 4] {
    [x[0].v, x[1].v, x[2].v, x[3].v]
}

/// A request's data in f32: the start, the plan, the mode's response model and the random
/// numbers' key.
#[derive(Debug, Clone)]
pub(crate) struct Prepared {
    pub x0: [f32; 4],
    pub sh0: f32,
    pub vh0: f32,
    /// `(a_s, a_d)` per step.
    pub controls: Vec<[f32; 2]>,
    /// The Philox key and the counter's first three words (trial, step, request).
    pub key: [u32; 2],
    pub counter: [u32; 3],
}

/// The request mode's response model: `kv`, `kp`, `sa`, and the posterior over its target
/// speed as (mean, sd).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Response {
    pub kv: f32,
    pub kp: f32,
    pub sa: f32,
    pub target: (f32, f32),
}

/// Feedback gains per step (`K_t`, rows a_s and a_d) and the noise-free mean path `mu_t`.
#[derive(Debug, Clone)]
pub(crate) struct Feedback<'a> {
    /// The evaluator's (one set per step, the last repeated beyond them).
    pub gains: &'a [[[f32; 4]; 2]],
    pub mean: Vec<[f32; 4]>,
}

/// The rollout stream's id in the counter.
const ROLLOUT: u32 = 1;
/// The entropy lookahead's stream id.
const ENTROPY: u32 = 2;

/// One rollout step of the lanes from `(x, sh, vh)` with the step's normals `z`, control `u`
/// and target speeds `vt`: the new state and the lanes whose speed was clipped at zero.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn rollout_step<const L: usize>(
    m: &Model,
    r: &Response,
    fb: Option<&Feedback<'_>>,
    t: usize,
    x: &[D<L, 0>; 4],
    sh: D<L, 0>,
    vh: D<L, 0>,
    u: [f32; 2],
    z: &[F<L>; 4],
    vt: F<L>,
) -> ([D<L, 0>; 4], D<L, 0>, D<L, 0>, M<L>) {
    let pn = &m.process_noise;
    let dt = m.dt;
    let h = 0.5 * dt * dt;
    let phi = m.pressure(x, sh, vh).v;
    let mut w = [z[0] * pn[0], z[0] * pn[1], z[1] * pn[2], z[1] * pn[3]];
    if let Some(fb) = fb {
        let k = &fb.gains[t.min(fb.gains.len() - 1)];
        let mu = &fb.mean[t];
        let e = [
            x[0].v - mu[0],
            x[1].v - mu[1],
            x[2].v - mu[2],
            x[3].v - mu[3],
        ];
        let us = e[0] * k[0][0] + e[1] * k[0][1] + e[2] * k[0][2] + e[3] * k[0][3];
        let ud = e[0] * k[1][0] + e[1] * k[1][1] + e[2] * k[1][2] + e[3] * k[1][3];
        w = [w[0] + us * h, w[1] + us * dt, w[2] + ud * h, w[3] + ud * dt];
    }
    let e = z[2] * r.sa;
    let a = (vt - vh.v) * r.kv + phi * r.kp + e;
    let xv = values(x);
    let xn = [
        xv[0] + xv[1] * dt + (w[0] + u[0] * h),
        xv[1] + (w[1] + u[0] * dt),
        xv[2] + xv[3] * dt + (w[2] + u[1] * h),
        xv[3] + (w[3] + u[1] * dt),
    ];
    let v1 = vh.v + a * dt;
    let clipped = v1.lt(F::zero());
    let v1 = F::select(clipped, F::zero(), v1);
    let s1 = sh.v + (vh.v + v1) * (0.5 * dt);
    (
        [D::of(xn[0]), D::of(xn[1]), D::of(xn[2]), D::of(xn[3])],
        D::of(s1),
        D::of(v1),
        clipped,
    )
}

/// The ego's start in every lane.
#[inline(always)]
fn start<const L: usize, const N: usize>(p: &Prepared) -> [D<L, N>; 4] {
    [
        D::cst(p.x0[0]),
        D::cst(p.x0[1]),
        D::cst(p.x0[2]),
        D::cst(p.x0[3]),
    ]
}

/// The lanes' draws of the rollout stream over `steps` steps: the normals each step uses
/// appended to `z`, and the target speed's normal (the fourth at t = 0) returned. When `paired`,
/// steps are drawn in pairs ([`normals_pair`]; the pair of steps 0 and 1 computes a fourth
/// normal for step 1 too, which is dropped: the third is the same number either way). Appending
/// (rather than writing into a slice) lets a table of draws be filled without first being
/// zeroed.
#[inline(always)]
pub(crate) fn draw(
    p: &Prepared,
    samples: U8,
    steps: usize,
    z: &mut Vec<[F8; 3]>,
    paired: bool,
) -> F8 {
    z.reserve(steps);
    if steps >= 2 && paired {
        let [n0, n1] = normals_pair(p, ROLLOUT, samples, 0, true);
        z.push([n0[0], n0[1], n0[2]]);
        z.push([n1[0], n1[1], n1[2]]);
        draw_steps(p, ROLLOUT, samples, 2, steps - 2, z, true);
        n0[3]
    } else {
        let n = normals(p.counter, counter3(ROLLOUT, samples, 0), p.key, true);
        if steps > 0 {
            z.push([n[0], n[1], n[2]]);
            draw_steps(p, ROLLOUT, samples, 1, steps - 1, z, paired);
        }
        n[3]
    }
}

/// The normals of steps `t0`, `t0 + 1`, ..., `t0 + steps - 1` of a stream (three per step, no
/// fourth) appended to `z`: in pairs of steps ([`normals_pair`]) when `paired`, the rest one
/// step at a time.
#[inline(always)]
fn draw_steps(
    p: &Prepared,
    stream: u32,
    samples: U8,
    t0: usize,
    steps: usize,
    z: &mut Vec<[F8; 3]>,
    paired: bool,
) {
    let pairs = if paired { steps / 2 } else { 0 };
    for i in 0..pairs {
        let [n0, n1] = normals_pair(p, stream, samples, t0 + 2 * i, false);
        z.push([n0[0], n0[1], n0[2]]);
        z.push([n1[0], n1[1], n1[2]]);
    }
    for t in t0 + 2 * pairs..t0 + steps {
        let n = normals(p.counter, counter3(stream, samples, t), p.key, false);
        z.push([n[0], n[1], n[2]]);
    }
}

/// The lanes' draws of the entropy lookahead's stream over `steps` steps appended to `z`: the
/// three normals each lookahead step uses (the third of step 0 also draws the true target
/// speed), in pairs of steps as [`draw`] when `paired`.
#[inline(always)]
pub(crate) fn draw_entropy(
    p: &Prepared,
    samples: U8,
    steps: usize,
    z: &mut Vec<[F8; 3]>,
    paired: bool,
) -> F8 {
    z.reserve(steps);
    draw_steps(p, ENTROPY, samples, 0, steps, z, paired);
    F8::zero()
}

/// The costs of the lanes' samples (forward rollouts) from their draws ([`draw`]).
#[inline(always)]
pub(crate) fn costs(
    m: &Model,
    p: &Prepared,
    r: &Response,
    fb: Option<&Feedback<'_>>,
    target: F8,
    z: &[[F8; 3]],
) -> F8 {
    let mut x = start(p);
    let mut sh = D8::cst(p.sh0);
    let mut vh = D8::cst(p.vh0);
    let vt = target * r.target.1 + r.target.0;
    let mut j = F8::zero();
    for (t, (&u, zt)) in p.controls.iter().zip(z).enumerate() {
        let zt = [zt[0], zt[1], zt[2], F8::zero()];
        let (xn, s1, v1, _) = rollout_step(m, r, fb, t, &x, sh, vh, u, &zt, vt);
        (x, sh, vh) = (xn, s1, v1);
        j = j + m.step_cost(&x, sh).v;
    }
    j
}

/// The costs of two groups' samples side by side in sixteen lanes (the first eight `target[0]`'s
/// and `z[0]`'s): each lane computes exactly what [`costs`] computes for it, so the numbers are
/// the same bits. A rollout is a chain of dependent steps; two in one instruction stream give
/// the processor independent work to overlap with each step's exponentials and divisions.
#[inline(always)]
pub(crate) fn costs_pair(
    m: &Model,
    p: &Prepared,
    r: &Response,
    fb: Option<&Feedback<'_>>,
    target: [F8; 2],
    z: [&[[F8; 3]]; 2],
) -> [F8; 2] {
    let mut x = start::<{ 2 * W }, 0>(p);
    let mut sh = D::cst(p.sh0);
    let mut vh = D::cst(p.vh0);
    let vt = F16::join(target[0], target[1]) * r.target.1 + r.target.0;
    let mut j = F16::zero();
    for (t, ((&u, z0), z1)) in p.controls.iter().zip(z[0]).zip(z[1]).enumerate() {
        let zt = [
            F16::join(z0[0], z1[0]),
            F16::join(z0[1], z1[1]),
            F16::join(z0[2], z1[2]),
            F16::zero(),
        ];
        let (xn, s1, v1, _) = rollout_step(m, r, fb, t, &x, sh, vh, u, &zt, vt);
        (x, sh, vh) = (xn, s1, v1);
        j = j + m.step_cost(&x, sh).v;
    }
    j.halves()
}

/// The lanes' `dJ/du_t` by the adjoint recursion (as the reference's `sample_gradient`):
/// `grad[t] = (dJ/da_s, dJ/da_d)` per lane, from the lanes' draws (`target` and `z`, as
/// [`draw`] gives them).
#[inline(always)]
pub(crate) fn gradient(
    m: &Model,
    p: &Prepared,
    r: &Response,
    fb: Option<&Feedback<'_>>,
    target: F8,
    z: &[[F8; 3]],
    grad: &mut Vec<[F8; 2]>,
    scratch: &mut GradientScratch,
) {
    let n = p.controls.len();
    let dt = m.dt;
    let h = 0.5 * dt * dt;
    let GradientScratch { states, clipped } = scratch;
    states.clear();
    clipped.clear();
    let mut x = start(p);
    let mut sh = D8::cst(p.sh0);
    let mut vh = D8::cst(p.vh0);
    let vt = target * r.target.1 + r.target.0;
    states.push((values(&x), sh.v, vh.v));
    for (t, (&u, zt)) in p.controls.iter().zip(z).enumerate() {
        let z = [zt[0], zt[1], zt[2], F8::zero()];
        let (xn, s1, v1, c) = rollout_step(m, r, fb, t, &x, sh, vh, u, &z, vt);
        (x, sh, vh) = (xn, s1, v1);
        states.push((values(&x), sh.v, vh.v));
        clipped.push(c);
    }
    grad.clear();
    grad.resize(n, [F8::zero(); 2]);
    // lam = dJ/d(state after step t) over (s, s_dot, d, d_dot, s_h, v_h).
    let mut lam = [F8::zero(); 6];
    for t in (0..n).rev() {
        let (xa, sha, _) = states[t + 1];
        let xd = [
            var6(xa[0], 0),
            var6(xa[1], 1),
            var6(xa[2], 2),
            var6(xa[3], 3),
        ];
        let c = m.step_cost(&xd, var6(sha, 4));
        for (l, d) in lam.iter_mut().zip(c.d) {
            *l = *l + d;
        }
        grad[t] = [lam[0] * h + lam[1] * dt, lam[2] * h + lam[3] * dt];
        let (xb, shb, vhb) = states[t];
        let xd = [
            var6(xb[0], 0),
            var6(xb[1], 1),
            var6(xb[2], 2),
            var6(xb[3], 3),
        ];
        let phi = m.pressure(&xd, var6(shb, 4), var6(vhb, 5));
        // a = kv (v* - vh) + kp phi + e.
        let mut da = phi.d;
        for d in &mut da {
            *d = *d * r.kp;
        }
        da[5] = da[5] - F8::splat(r.kv);
        let lam_v1 = lam[5] + lam[4] * (0.5 * dt);
        let mut prev = [
            lam[0],
            lam[0] * dt + lam[1],
            lam[2],
            lam[2] * dt + lam[3],
            lam[4],
            lam[4] * (0.5 * dt),
        ];
        // Where the speed was not clipped, through v_h' = v_h + a dt.
        let open = !clipped[t];
        prev[5] = F8::select(open, prev[5] + lam_v1, prev[5]);
        let k = lam_v1 * dt;
        for (pi, d) in prev.iter_mut().zip(da) {
            *pi = F8::select(open, *pi + k * d, *pi);
        }
        lam = prev;
    }
}

/// The lookahead's per-lane truth: the true mode's response model and its target posterior
/// (mean, sd), lane by lane.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Truth {
    pub kv: F8,
    pub kp: F8,
    pub sa: F8,
    pub mean: F8,
    pub sd: F8,
}

/// What the lookahead needs of the belief and its filters.
#[derive(Debug, Clone)]
pub(crate) struct Lookahead {
    /// Modes per intent.
    pub shape: Vec<usize>,
    pub pi0: Vec<f32>,
    pub w0: Vec<f32>,
    /// Per mode, the filter's mean at the start `(v, v*)`.
    pub filters: Vec<[f32; 2]>,
    /// Per mode, the filter's transition `(1 - kv dt, kv dt, kp dt)`.
    pub transition: Vec<[f32; 3]>,
    /// Per (step, mode), step-major: `(1 / s2, log_norm, k0, k1)` (the reference's
    /// `FilterGain`, computed in f64).
    pub gains: Vec<[f32; 4]>,
    pub steps: usize,
    pub block: usize,
    /// Derivative slots for the lateral controls too (`2b, 2b + 1` for block `b`'s `a_s, a_d`),
    /// or for the longitudinal ones alone (`b` for block `b`'s `a_s`; see
    /// [`Model::pressure_reads_lateral`]).
    pub lateral: bool,
}

/// The pressure's ego factors at each step of a lookahead of `la.steps` steps: the ego's path
/// under the plan is the same in every lane (the lookahead has no process noise), so it is
/// computed once per request, with the controls of block `b` in the derivative slots that
/// [`Lookahead::lateral`] gives them. A slot's derivatives are computed from the same slot
/// alone, so the longitudinal slots hold the same bits either way.
#[inline(always)]
pub(crate) fn ego_lookahead<const N: usize>(
    m: &Model,
    p: &Prepared,
    la: &Lookahead,
) -> Vec<EgoPressure<W, N>> {
    let dt = m.dt;
    let h = 0.5 * dt * dt;
    let mut x = start(p);
    let mut out = Vec::with_capacity(la.steps);
    for (t, c) in p.controls.iter().enumerate().take(la.steps) {
        out.push(m.ego_pressure(&x));
        let b = t / la.block;
        let (a_s, a_d) = if la.lateral {
            (D8::<N>::var(c[0], 2 * b), D8::<N>::var(c[1], 2 * b + 1))
        } else {
            (D8::<N>::var(c[0], b), D8::<N>::cst(c[1]))
        };
        x = [
            x[0] + x[1] * dt + a_s * h,
            x[1] + a_s * dt,
            x[2] + x[3] * dt + a_d * h,
            x[3] + a_d * dt,
        ];
    }
    out
}

/// The lanes' final entropies of a lookahead of `la.steps` steps (as the reference's
/// `expected_entropy_n`, with the belief update stabilised per intent: see
/// [`update_lanes`]), from the lanes' draws `z` ([`draw_entropy`]) and the ego's pressure
/// factors ([`ego_lookahead`]).
#[inline(always)]
pub(crate) fn lookahead_entropy<const N: usize>(
    m: &Model,
    p: &Prepared,
    la: &Lookahead,
    truth: &Truth,
    z: &[[F8; 3]],
    ego: &[EgoPressure<W, N>],
    scratch: &mut LookaheadScratch<N>,
) -> D8<N> {
    let nm = la.filters.len();
    let dt = m.dt;
    let LookaheadScratch {
        pi,
        w,
        fv,
        fvt,
        logl,
        update: sc,
    } = scratch;
    let reset = |v: &mut Vec<D8<N>>, x: &mut dyn Iterator<Item = f32>| {
        v.clear();
        v.extend(x.map(D8::cst));
    };
    reset(pi, &mut la.pi0.iter().copied());
    reset(w, &mut la.w0.iter().copied());
    reset(fv, &mut la.filters.iter().map(|f| f[0]));
    reset(fvt, &mut la.filters.iter().map(|f| f[1]));
    reset(logl, &mut std::iter::repeat_n(0.0, nm));
    sc.resize(nm, la.shape.len());
    let mut sh = D8::<N>::cst(p.sh0);
    let mut vh = D8::<N>::cst(p.vh0);
    let mut v_obs_prev = vh;
    let mut vt = F8::zero();
    for (t, (z, e)) in z.iter().zip(ego).enumerate().take(la.steps) {
        if t == 0 {
            vt = truth.mean + truth.sd * z[2];
        }
        // The true human responds to the ego's current state.
        let gate = m.human_gate(sh);
        let phi = m.pressure_at(e, gate, sh, vh);
        let a = (-vh + vt) * truth.kv + phi * truth.kp + z[0] * truth.sa;
        let v1 = vh + a * dt;
        let v1 = D8::select(v1.v.lt(F8::zero()), D8::cst(0.0), v1);
        let s1 = sh + (vh + v1) * (0.5 * dt);
        // The ego observes the new speed and updates its belief from the state it saw.
        let v_obs = v1 + z[1] * m.sensor_velocity_sd;
        let phi_f = if m.pressure_reads_speed() {
            m.pressure_at(e, gate, sh, v_obs_prev)
        } else {
            phi
        };
        let gains = &la.gains[t * nm..(t + 1) * nm];
        for k in 0..nm {
            let [f00, f01, kpdt] = la.transition[k];
            let [inv_s2, log_norm, k0, k1] = gains[k];
            let v = fv[k] * f00 + fvt[k] * f01 + phi_f * kpdt;
            let y = v_obs - v;
            logl[k] = -(y * y) * inv_s2 - log_norm;
            fv[k] = v + y * k0;
            fvt[k] = fvt[k] + y * k1;
        }
        update_lanes(pi, w, &la.shape, logl, m.gamma, sc);
        v_obs_prev = v_obs;
        (sh, vh) = (s1, v1);
    }
    let mut hsum = D8::<N>::cst(0.0);
    for q in pi.iter().chain(w.iter()) {
        hsum = hsum + neg_x_ln_x(*q);
    }
    hsum
}

/// `-q ln q` (0 at q = 0) with its derivative `-(ln q + 1) dq`, which never divides by `q`: the
/// product rule's `q (dq / q)` would overflow to infinity and make NaN for the tiny (subnormal)
/// weights that a mode far behind the others reaches in f32.
#[inline(always)]
#[doc(hidden)]
pub fn neg_x_ln_x<const N: usize>(q: D8<N>) -> D8<N> {
    let pos = q.v.gt(F8::zero());
    let safe = F8::select(pos, q.v, F8::splat(1.0));
    let l = safe.ln();
    let mut r = D8::<N>::of(F8::select(pos, -(q.v * l), F8::zero()));
    let dl = F8::select(pos, -(l + 1.0), F8::zero());
    for (d, dq) in r.d.iter_mut().zip(q.d) {
        *d = dq * dl;
    }
    r
}

/// Scratch of [`update_lanes`]: per mode the scaled likelihoods, per intent the largest
/// log-likelihood and the scaled likelihood.
#[derive(Default)]
pub(crate) struct UpdateScratch<const N: usize> {
    s: Vec<D8<N>>,
    mx: Vec<F8>,
    lik: Vec<D8<N>>,
}

impl<const N: usize> UpdateScratch<N> {
    /// Sized for `modes` and `intents` (every value is written before it is read).
    fn resize(&mut self, modes: usize, intents: usize) {
        self.s.resize(modes, D8::cst(0.0));
        self.mx.resize(intents, F8::zero());
        self.lik.resize(intents, D8::cst(0.0));
    }
}

/// What [`lookahead_entropy`] works in, kept between the groups of lanes that one thread runs
/// (it allocated these per group before: a tenth of the lookahead's time went to the allocator).
/// Every value is set from the request before it is read, so reuse changes no result.
#[derive(Default)]
pub(crate) struct LookaheadScratch<const N: usize> {
    pi: Vec<D8<N>>,
    w: Vec<D8<N>>,
    fv: Vec<D8<N>>,
    fvt: Vec<D8<N>>,
    logl: Vec<D8<N>>,
    update: UpdateScratch<N>,
}

/// What [`gradient`] works in: the forward pass's states and clipping masks, kept between the
/// groups of one request (every entry is written before it is read).
#[derive(Default)]
pub(crate) struct GradientScratch {
    states: Vec<([F8; 4], F8, F8)>,
    clipped: Vec<M8>,
}

/// One step of Algorithm 1 on probabilities, lane by lane (the reference's `update_lin`), with
/// the likelihoods scaled per intent: `s_ik = w_ik exp(log l_ik - m_i)`, `m_i` the intent's
/// largest log-likelihood, so that an intent's weights are renormalised exactly however far
/// below the others it lies, and `pi_i <- pi_i L_i e^(m_i - top) / z`. (The reference scales by
/// the overall largest and switches to logarithms where that underflows f64; in f32 the
/// underflow would come some 87 nats below the best, so the scaling is per intent instead: the
/// same numbers up to rounding wherever the reference's are normal floats.) An intent with no
/// likelihood keeps its w (and gets pi = 0); a lane whose total is zero keeps its pi.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // indices into several arrays at once, as the reference
pub(crate) fn update_lanes<const N: usize>(
    pi: &mut [D8<N>],
    w: &mut [D8<N>],
    shape: &[usize],
    logl: &[D8<N>],
    gamma: f32,
    sc: &mut UpdateScratch<N>,
) {
    let ni = shape.len() as f32;
    let keep = gamma.min(1.0);
    for p in pi.iter_mut() {
        *p = *p * keep + (1.0 - keep) / ni;
    }
    let mut off = 0;
    let mut top = F8::splat(f32::NEG_INFINITY);
    for (i, &k) in shape.iter().enumerate() {
        for x in &mut w[off..off + k] {
            *x = *x * keep + (1.0 - keep) / k as f32;
        }
        let mut mi = F8::splat(f32::NEG_INFINITY);
        for l in &logl[off..off + k] {
            mi = mi.max(l.v);
        }
        let mut li = D8::<N>::cst(0.0);
        for j in off..off + k {
            sc.s[j] = w[j] * (logl[j] - mi).exp();
            li = li + sc.s[j];
        }
        let alive = li.v.gt(F8::zero());
        // Selected into the scratch and then copied: `w[j] = select(alive, _, w[j])` compiles to
        // masked stores (`vpmaskmovd`), which some processors (AMD's Zen) retire one per many
        // cycles. The same values either way.
        for j in off..off + k {
            sc.s[j] = D8::select(alive, sc.s[j] / li, w[j]);
        }
        w[off..off + k].copy_from_slice(&sc.s[off..off + k]);
        top = top.max(mi);
        sc.mx[i] = mi;
        sc.lik[i] = li;
        off += k;
    }
    let mut z = D8::<N>::cst(0.0);
    for i in 0..shape.len() {
        sc.lik[i] = sc.lik[i] * (sc.mx[i] - top).exp();
        z = z + pi[i] * sc.lik[i];
    }
    let ok = z.v.gt(F8::zero());
    for i in 0..shape.len() {
        sc.lik[i] = D8::select(ok, pi[i] * sc.lik[i] / z, pi[i]);
    }
    pi.copy_from_slice(&sc.lik[..shape.len()]);
}
