//! Counter-based random numbers: Philox4x32-10 (Salmon et al., "Parallel random numbers: as easy
//! as 1, 2, 3", SC'11).
//!
//! Every random draw in beliefsteer is a pure function of a key (the experiment seed) and a
//! counter that names *what* the draw is for: `(trial, stream, step, index)`. Nothing depends on
//! the order in which draws are made, on the thread that makes them or on the backend (the WGSL
//! shaders implement the same function with a 32-bit multiply-high emulated in 16-bit halves), so
//! a trial's initial condition, its sensor noise and every Monte Carlo sample can be reproduced
//! in isolation.

/// Philox multipliers and Weyl key increments (Random123).
const M0: u32 = 0xD251_1F53;
const M1: u32 = 0xCD9E_8D57;
const W0: u32 = 0x9E37_79B9;
const W1: u32 = 0xBB67_AE85;

#[inline]
fn mulhilo(a: u32, b: u32) -> (u32, u32) {
    let p = u64::from(a) * u64::from(b);
    ((p >> 32) as u32, p as u32)
}

/// One Philox4x32-10 block: four 32-bit words from a 128-bit counter and a 64-bit key.
#[inline]
pub fn philox4x32_10(mut ctr: [u32; 4], mut key: [u32; 2]) -> [u32; 4] {
    for round in 0..10 {
        if round > 0 {
            key[0] = key[0].wrapping_add(W0);
            key[1] = key[1].wrapping_add(W1);
        }
        let (hi0, lo0) = mulhilo(M0, ctr[0]);
        let (hi1, lo1) = mulhilo(M1, ctr[2]);
        ctr = [hi1 ^ ctr[1] ^ key[0], lo1, hi0 ^ ctr[3] ^ key[1], lo0];
    }
    ctr
}

/// Splits a 64-bit seed into a Philox key.
#[inline]
pub fn key_from_seed(seed: u64) -> [u32; 2] {
    [seed as u32, (seed >> 32) as u32]
}

/// A uniform in the open interval (0, 1) from 32 random bits: `(x + 0.5) / 2^32`. Exact in f64.
#[inline]
pub fn u01(x: u32) -> f64 {
    (f64::from(x) + 0.5) * (1.0 / 4_294_967_296.0)
}

/// Two independent standard normals from two uniforms in (0, 1) (Box-Muller).
#[inline]
pub fn box_muller(u1: f64, u2: f64) -> (f64, f64) {
    let r = (-2.0 * u1.ln()).sqrt();
    let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
    (r * c, r * s)
}

/// What a stream of draws is for; part of the counter, so streams never overlap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Stream {
    /// A trial's initial condition (positions, speeds, the human's type).
    InitialCondition = 1,
    /// The ego's sensor noise on the other vehicles' states.
    SensorNoise = 2,
    /// The exciting ego's probe sequence (identification data).
    Excitation = 3,
    /// The noise draws of the confusion matrices' oracle.
    Oracle = 4,
}

/// A sequential reader over one counter-based stream `(trial, stream, step, 0..)`.
///
/// Two readers built with the same arguments yield the same sequence on any machine.
#[derive(Debug, Clone)]
pub struct CounterRng {
    key: [u32; 2],
    ctr: [u32; 4],
    block: [u32; 4],
    used: usize,
}

impl CounterRng {
    /// The stream of draws `stream` for `trial` at `step` under the experiment `seed`.
    pub fn new(seed: u64, trial: u32, stream: Stream, step: u32) -> Self {
        Self {
            key: key_from_seed(seed),
            ctr: [trial, stream as u32, step, 0],
            block: [0; 4],
            used: 4,
        }
    }

    /// The next 32 random bits.
    pub fn next_u32(&mut self) -> u32 {
        if self.used == 4 {
            self.block = philox4x32_10(self.ctr, self.key);
            self.ctr[3] = self.ctr[3].wrapping_add(1);
            self.used = 0;
        }
        let x = self.block[self.used];
        self.used += 1;
        x
    }

    /// A uniform in (0, 1).
    pub fn uniform(&mut self) -> f64 {
        u01(self.next_u32())
    }

    /// A uniform in `[lo, hi]` (exactly `lo` when the range is a single point).
    pub fn uniform_in(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// A standard normal (the first of a Box-Muller pair; the second is discarded so that each
    /// draw consumes exactly two words).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform();
        let u2 = self.uniform();
        box_muller(u1, u2).0
    }
}
