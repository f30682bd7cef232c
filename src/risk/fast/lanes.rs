//! f32 lanes, their dual numbers and the transcendental functions the fast evaluator needs.
//!
//! [`F`] (`L` lanes of `f32`), [`U`] (of `u32`) and [`M`] (lane masks) are plain arrays whose
//! operations are loops over the lanes, every one `#[inline(always)]`: compiled inside a function
//! with AVX2 enabled (`fast::dispatch`) each loop over eight lanes becomes one 256-bit
//! instruction, on aarch64 two NEON instructions, and elsewhere whatever the target has (SSE2 on
//! any x86-64). [`D`] carries a value and `N` derivatives per lane, forward mode, like
//! [`crate::autodiff::Dual`]; `D<L, 0>` is a plain value. Eight lanes ([`F8`], [`U8`], [`M8`],
//! [`D8`]) are a group of samples; sixteen ([`F16`], [`U16`]) are two groups, or two steps'
//! draws, side by side: each operation then becomes two independent instructions, which keeps
//! the processor's scheduler busy where one group's chain of dependent operations (Philox's
//! rounds, a polynomial, a rollout's steps) would leave it waiting on latencies. A lane's
//! operations, and so its bits, are the same at either width.
//!
//! **Only correctly rounded operations.** Every function here is built from IEEE-754 additions,
//! multiplications, divisions, square roots, comparisons, selections and integer operations on
//! the bits, never a fused multiply-add (Rust does not contract `a * b + c`), an approximate
//! reciprocal or a library call. Each lane's result is therefore determined by its inputs alone,
//! bit for bit, whichever instruction set runs it: AVX2, NEON and the scalar fallback agree.
//!
//! **Error bounds** (measured over dense grids against `f64` in the tests below, and what the
//! construction gives):
//! * [`F::<L>::exp`]: relative error at most 2.5e-7 (about 2 ulp) on [-87.3, 88.3], range reduced
//!   by `n ln 2` with `ln 2` split in two and a degree-7 Taylor polynomial on |r| <= ln 2 / 2
//!   (truncation below 5.3e-9); 0 below -87.33 (no subnormal results), +inf above 88.72, and
//!   NaN for NaN.
//! * [`F::<L>::ln`]: absolute error at most 1.2e-7 on [0.5, 2] and relative error at most 2.5e-7
//!   elsewhere on the positive floats (subnormals included); from `x = 2^e m`, `m` in
//!   [sqrt(1/2), sqrt(2)), `ln m = 2 atanh(s)`, `s = (m - 1) / (m + 1)`, with five terms (|s| <=
//!   0.1716, truncation below 1e-9); `ln 0 = -inf`, NaN for negative numbers and NaN.
//! * [`F::<L>::cos_sin_tau`]: `(cos 2 pi u, sin 2 pi u)` within 4e-7 absolute for any finite `u`
//!   in [-2^22, 2^22]: the reduction `u - round(u)` and then to the nearest quarter turn is exact,
//!   leaving an angle in [-pi/4, pi/4] for Taylor polynomials of degree 10 (cosine) and 9 (sine).

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

/// Lanes per vector.
pub const W: usize = 8;

/// `1.5 * 2^23`: added to a float of magnitude below `2^22`, it leaves the nearest integer (ties
/// to even) in the sum's low mantissa bits, and subtracted again, that integer as a float.
const ROUND_MAGIC: f32 = 12_582_912.0;

/// `L` lanes of `f32` ([`F8`]: eight).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub struct F<const L: usize>(pub [f32; L]);

/// `L` lanes of `u32` ([`U8`]: eight).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C, align(32))]
pub struct U<const L: usize>(pub [u32; L]);

/// `L` lane masks: all bits set (true) or none (false) ([`M8`]: eight).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C, align(32))]
pub struct M<const L: usize>(pub [u32; L]);

/// Eight `f32`: a group of samples.
pub type F8 = F<W>;
/// Eight `u32`.
pub type U8 = U<W>;
/// Eight lane masks.
pub type M8 = M<W>;
/// Sixteen `f32`: two groups' worth, for the draws (below).
pub type F16 = F<{ 2 * W }>;
/// Sixteen `u32`.
pub type U16 = U<{ 2 * W }>;

macro_rules! lanes {
    ($ty:ident, $elem:ty, |$i:ident| $e:expr) => {{
        let mut r = $ty([<$elem>::default(); _]);
        for $i in 0..r.0.len() {
            r.0[$i] = $e;
        }
        r
    }};
}

impl<const L: usize> M<L> {
    #[inline(always)]
    pub fn splat(b: bool) -> Self {
        Self([if b { u32::MAX } else { 0 }; L])
    }
    /// Whether lane `i` is set.
    #[inline(always)]
    pub fn get(self, i: usize) -> bool {
        self.0[i] != 0
    }
    /// Whether any lane is set.
    #[inline(always)]
    pub fn any(self) -> bool {
        let mut x = 0;
        for i in 0..L {
            x |= self.0[i];
        }
        x != 0
    }
}

impl<const L: usize> BitAnd for M<L> {
    type Output = Self;
    #[inline(always)]
    fn bitand(self, o: Self) -> Self {
        lanes!(M, u32, |i| self.0[i] & o.0[i])
    }
}

impl<const L: usize> BitOr for M<L> {
    type Output = Self;
    #[inline(always)]
    fn bitor(self, o: Self) -> Self {
        lanes!(M, u32, |i| self.0[i] | o.0[i])
    }
}

impl<const L: usize> Not for M<L> {
    type Output = Self;
    #[inline(always)]
    fn not(self) -> Self {
        lanes!(M, u32, |i| !self.0[i])
    }
}

#[inline(always)]
fn mask(b: bool) -> u32 {
    // `0u32.wrapping_sub(b as u32)`: all ones for true, branch-free.
    0u32.wrapping_sub(u32::from(b))
}

impl<const L: usize> U<L> {
    #[inline(always)]
    pub fn splat(x: u32) -> Self {
        Self([x; L])
    }
    /// `(high, low)` words of the lanes' 64-bit products with `m`.
    #[inline(always)]
    pub fn mul_hi_lo(self, m: u32) -> (Self, Self) {
        // Two loops, not one that splits each 64-bit product: this way AVX2 gets the high words
        // from two `vpmuludq` (even and odd lanes) and a blend and the low ones from `vpmulld`,
        // where the single loop widened every lane to 64 bits and narrowed it back (twice the
        // instructions; Philox's ten rounds took twice as long).
        let mut hi = Self([0; L]);
        for i in 0..L {
            hi.0[i] = ((u64::from(self.0[i]) * u64::from(m)) >> 32) as u32;
        }
        let mut lo = Self([0; L]);
        for i in 0..L {
            lo.0[i] = self.0[i].wrapping_mul(m);
        }
        (hi, lo)
    }
    /// Lane-wise exclusive or.
    #[inline(always)]
    pub fn xor(self, o: Self) -> Self {
        lanes!(U, u32, |i| self.0[i] ^ o.0[i])
    }
    /// Lane-wise exclusive or with a constant.
    #[inline(always)]
    pub fn xor_splat(self, k: u32) -> Self {
        lanes!(U, u32, |i| self.0[i] ^ k)
    }
    /// `(x + 1/2) / 2^32` rounded to f32, a uniform in (0, 1] (the largest words round to 1).
    #[inline(always)]
    pub fn u01(self) -> F<L> {
        lanes!(F, f32, |i| (self.0[i] as f32 + 0.5) * 2.328_306_4e-10)
    }
}

impl<const L: usize> F<L> {
    #[inline(always)]
    pub fn splat(x: f32) -> Self {
        Self([x; L])
    }
    #[inline(always)]
    pub fn zero() -> Self {
        Self([0.0; L])
    }
    #[inline(always)]
    pub fn sqrt(self) -> Self {
        lanes!(F, f32, |i| self.0[i].sqrt())
    }
    /// Lane-wise maximum (`f32::max`: the other operand where one is NaN).
    #[inline(always)]
    pub fn max(self, o: Self) -> Self {
        lanes!(F, f32, |i| if self.0[i] > o.0[i] {
            self.0[i]
        } else {
            o.0[i]
        })
    }
    #[inline(always)]
    pub fn lt(self, o: Self) -> M<L> {
        lanes!(M, u32, |i| mask(self.0[i] < o.0[i]))
    }
    #[inline(always)]
    pub fn gt(self, o: Self) -> M<L> {
        lanes!(M, u32, |i| mask(self.0[i] > o.0[i]))
    }
    #[inline(always)]
    pub fn is_nan(self) -> M<L> {
        lanes!(M, u32, |i| mask(self.0[i].is_nan()))
    }
    #[inline(always)]
    pub fn bits(self) -> U<L> {
        lanes!(U, u32, |i| self.0[i].to_bits())
    }
    #[inline(always)]
    pub fn from_bits(b: U<L>) -> Self {
        lanes!(F, f32, |i| f32::from_bits(b.0[i]))
    }
    /// `a` where the mask is set, else `b`.
    #[inline(always)]
    pub fn select(m: M<L>, a: Self, b: Self) -> Self {
        lanes!(F, f32, |i| f32::from_bits(
            (m.0[i] & a.0[i].to_bits()) | (!m.0[i] & b.0[i].to_bits())
        ))
    }
    /// Sum of the first `n` lanes in lane order, in f64.
    #[inline(always)]
    pub fn sum_f64(self, n: usize) -> f64 {
        self.0[..n].iter().map(|&x| f64::from(x)).sum()
    }

    /// Round to the nearest integer (ties to even), for |x| < 2^22, as a float.
    #[inline(always)]
    fn round_small(self) -> Self {
        (self + ROUND_MAGIC) - ROUND_MAGIC
    }

    /// `e^x` (module docs for the error bound).
    #[inline(always)]
    pub fn exp(self) -> Self {
        const LOG2E: f32 = std::f32::consts::LOG2_E;
        const LN2_HI: f32 = 0.693_359_4; // 0.693359375, few bits: n * LN2_HI is exact
        const LN2_LO: f32 = -2.121_944_4e-4;
        let x = self;
        // Clamped into the range of normal results; the ends are selected below.
        let xc = lanes!(F, f32, |i| x.0[i].clamp(-87.33, 88.37));
        let t = xc * LOG2E + ROUND_MAGIC;
        let n = t - ROUND_MAGIC;
        let r = (xc - n * LN2_HI) - n * LN2_LO;
        // 1 + r + r^2/2 + ... + r^7/7!, Horner.
        let mut p = r * (1.0 / 5040.0) + (1.0 / 720.0);
        p = p * r + (1.0 / 120.0);
        p = p * r + (1.0 / 24.0);
        p = p * r + (1.0 / 6.0);
        p = p * r + 0.5;
        p = p * r + 1.0;
        p = p * r + 1.0;
        // 2^n from the integer in t's low mantissa bits (t = 1.5 * 2^23 + n).
        let tb = t.bits();
        let scale = lanes!(F, f32, |i| f32::from_bits(
            (tb.0[i].wrapping_sub(0x4B40_0000).wrapping_add(127)) << 23
        ));
        let y = p * scale;
        let y = F::<L>::select(x.lt(F::<L>::splat(-87.33)), F::<L>::zero(), y);
        let y = F::<L>::select(x.gt(F::<L>::splat(88.72)), F::<L>::splat(f32::INFINITY), y);
        F::<L>::select(x.is_nan(), x, y)
    }

    /// The natural logarithm (module docs for the error bound).
    #[inline(always)]
    pub fn ln(self) -> Self {
        let x = self;
        // Subnormals scaled into the normal range first.
        let tiny = x.lt(F::<L>::splat(f32::MIN_POSITIVE));
        let xs = F::<L>::select(tiny, x * 16_777_216.0, x); // 2^24
        let bias = F::<L>::select(tiny, F::<L>::splat(-24.0), F::<L>::zero());
        let (e, lnm) = xs.ln_parts();
        let y = Self::ln_join(e + bias, lnm);
        // ln 0 = -inf, ln(x < 0) = NaN, ln inf = inf, NaN stays NaN.
        let y = F::<L>::select(
            x.gt(F::<L>::splat(f32::MAX)),
            F::<L>::splat(f32::INFINITY),
            y,
        );
        let zero = lanes!(M, u32, |i| mask(x.0[i] == 0.0));
        let y = F::<L>::select(zero, F::<L>::splat(f32::NEG_INFINITY), y);
        let bad = x.lt(F::<L>::zero()) | x.is_nan();
        F::<L>::select(bad, F::<L>::splat(f32::NAN), y)
    }

    /// [`F::ln`] of positive normal finite floats (as Box-Muller's uniforms), without the
    /// special cases' selections, none of which changes such a lane: the same bits.
    #[inline(always)]
    pub fn ln_normal(self) -> Self {
        let (e, lnm) = self.ln_parts();
        // `e + 0.0` in `ln` (no subnormal bias) is `e`: an integer, never -0.
        Self::ln_join(e, lnm)
    }

    /// `x = 2^e m` with `m` in [sqrt(1/2), sqrt(2)): `e` and `ln m`, for a positive normal `x`.
    #[inline(always)]
    fn ln_parts(self) -> (Self, Self) {
        let b = self.bits();
        // x = 2^e m with m in [1, 2), then m folded into [sqrt(1/2), sqrt(2)).
        let m = lanes!(F, f32, |i| f32::from_bits(
            (b.0[i] & 0x007F_FFFF) | 0x3F80_0000
        ));
        let e = lanes!(F, f32, |i| ((b.0[i] >> 23) & 0xFF) as i32 as f32 - 127.0);
        let big = m.gt(F::<L>::splat(std::f32::consts::SQRT_2));
        let m = F::<L>::select(big, m * 0.5, m);
        let e = F::<L>::select(big, e + 1.0, e);
        let s = (m - 1.0) / (m + 1.0);
        let s2 = s * s;
        let mut p = s2 * (1.0 / 9.0) + (1.0 / 7.0);
        p = p * s2 + (1.0 / 5.0);
        p = p * s2 + (1.0 / 3.0);
        p = p * s2 + 1.0;
        (e, (s + s) * p)
    }

    /// `e ln 2 + ln m`, with `ln 2` in two parts.
    #[inline(always)]
    fn ln_join(e: Self, lnm: Self) -> Self {
        const LN2_HI: f32 = 0.693_359_4;
        const LN2_LO: f32 = -2.121_944_4e-4;
        e * LN2_HI + (lnm + e * LN2_LO)
    }

    /// `(cos 2 pi u, sin 2 pi u)` (module docs for the error bound).
    #[inline(always)]
    pub fn cos_sin_tau(self) -> (Self, Self) {
        let r = self - self.round_small();
        // q = round(4 r), with its integer in t's low mantissa bits (t = 1.5 * 2^23 + q).
        let t = r * 4.0 + ROUND_MAGIC;
        let q = t - ROUND_MAGIC;
        let f = r - q * 0.25;
        let x = f * std::f32::consts::TAU;
        let x2 = x * x;
        let mut c = x2 * (-1.0 / 3_628_800.0) + (1.0 / 40_320.0);
        c = c * x2 + (-1.0 / 720.0);
        c = c * x2 + (1.0 / 24.0);
        c = c * x2 - 0.5;
        c = c * x2 + 1.0;
        let mut s = x2 * (1.0 / 362_880.0) + (-1.0 / 5040.0);
        s = s * x2 + (1.0 / 120.0);
        s = s * x2 + (-1.0 / 6.0);
        s = s * x2 + 1.0;
        s = s * x;
        // Rotate by q quarter turns, q in {-2, -1, 0, 1, 2}.
        // q mod 4 from the bits (a float-to-integer cast here would run lane by lane on AVX2:
        // Rust's saturating `as` has no vector instruction there).
        let tb = t.bits();
        let qi: U<L> = lanes!(U, u32, |i| tb.0[i] & 3);
        let odd = lanes!(M, u32, |i| mask(qi.0[i] & 1 == 1));
        let neg_c = lanes!(M, u32, |i| mask(qi.0[i] == 1 || qi.0[i] == 2));
        let neg_s = lanes!(M, u32, |i| mask(qi.0[i] >= 2));
        let (cc, ss) = (F::<L>::select(odd, s, c), F::<L>::select(odd, c, s));
        (
            F::<L>::select(neg_c, -cc, cc),
            F::<L>::select(neg_s, -ss, ss),
        )
    }

    /// The logistic function `1 / (1 + e^-x)`.
    #[inline(always)]
    pub fn sigmoid(self) -> Self {
        F::<L>::splat(1.0) / ((-self).exp() + 1.0)
    }
}

macro_rules! f8_binary {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const L: usize> $tr for F<L> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                lanes!(F, f32, |i| self.0[i] $op o.0[i])
            }
        }
        impl<const L: usize> $tr<f32> for F<L> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, c: f32) -> Self {
                lanes!(F, f32, |i| self.0[i] $op c)
            }
        }
    };
}

f8_binary!(Add, add, +);
f8_binary!(Sub, sub, -);
f8_binary!(Mul, mul, *);
f8_binary!(Div, div, /);

impl<const L: usize> Neg for F<L> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        lanes!(F, f32, |i| -self.0[i])
    }
}

impl U16 {
    /// Sixteen lanes: `a`'s eight, then `b`'s.
    #[inline(always)]
    pub fn join(a: U8, b: U8) -> Self {
        lanes!(U, u32, |i| if i < W { a.0[i] } else { b.0[i - W] })
    }
}

impl F16 {
    /// Sixteen lanes: `a`'s eight, then `b`'s.
    #[inline(always)]
    pub fn join(a: F8, b: F8) -> Self {
        lanes!(F, f32, |i| if i < W { a.0[i] } else { b.0[i - W] })
    }
    /// The first eight lanes and the last eight.
    #[inline(always)]
    pub fn halves(self) -> [F8; 2] {
        [
            F(std::array::from_fn(|i| self.0[i])),
            F(std::array::from_fn(|i| self.0[W + i])),
        ]
    }
}

/// `L` lanes of a value with `N` partial derivatives (forward mode; `D<L, 0>` is a value).
#[derive(Clone, Copy, Debug)]
pub struct D<const L: usize, const N: usize> {
    pub v: F<L>,
    pub d: [F<L>; N],
}

/// Eight lanes of a value with `N` partial derivatives: a group of samples.
pub type D8<const N: usize> = D<W, N>;

impl<const L: usize, const N: usize> D<L, N> {
    /// A constant in every lane.
    #[inline(always)]
    pub fn cst(x: f32) -> Self {
        Self::of(F::<L>::splat(x))
    }
    /// Lanes of constants.
    #[inline(always)]
    pub fn of(v: F<L>) -> Self {
        Self {
            v,
            d: [F::<L>::zero(); N],
        }
    }
    /// The `i`-th seeded input, `x` in every lane (`i >= N`: a constant).
    #[inline(always)]
    pub fn var(x: f32, i: usize) -> Self {
        let mut r = Self::cst(x);
        if i < N {
            r.d[i] = F::<L>::splat(1.0);
        }
        r
    }
    /// A function of this value with value `v` and derivative `dv` (chain rule).
    #[inline(always)]
    fn chain(self, v: F<L>, dv: F<L>) -> Self {
        let mut d = self.d;
        for x in &mut d {
            *x = *x * dv;
        }
        Self { v, d }
    }
    #[inline(always)]
    pub fn exp(self) -> Self {
        let e = self.v.exp();
        self.chain(e, e)
    }
    #[inline(always)]
    pub fn ln(self) -> Self {
        self.chain(self.v.ln(), F::<L>::splat(1.0) / self.v)
    }
    #[inline(always)]
    pub fn sqrt(self) -> Self {
        let r = self.v.sqrt();
        self.chain(r, F::<L>::splat(0.5) / r)
    }
    #[inline(always)]
    pub fn sigmoid(self) -> Self {
        let s = self.v.sigmoid();
        self.chain(s, s * (F::<L>::splat(1.0) - s))
    }
    /// `a` where the mask is set, else `b` (values and derivatives).
    #[inline(always)]
    pub fn select(m: M<L>, a: Self, b: Self) -> Self {
        let mut d = b.d;
        for (x, y) in d.iter_mut().zip(a.d) {
            *x = F::<L>::select(m, y, *x);
        }
        Self {
            v: F::<L>::select(m, a.v, b.v),
            d,
        }
    }
}

impl<const L: usize, const N: usize> Add for D<L, N> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        let mut d = self.d;
        for (x, y) in d.iter_mut().zip(o.d) {
            *x = *x + y;
        }
        Self { v: self.v + o.v, d }
    }
}

impl<const L: usize, const N: usize> Sub for D<L, N> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        let mut d = self.d;
        for (x, y) in d.iter_mut().zip(o.d) {
            *x = *x - y;
        }
        Self { v: self.v - o.v, d }
    }
}

impl<const L: usize, const N: usize> Mul for D<L, N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        let mut d = self.d;
        for (x, y) in d.iter_mut().zip(o.d) {
            *x = *x * o.v + self.v * y;
        }
        Self { v: self.v * o.v, d }
    }
}

impl<const L: usize, const N: usize> Div for D<L, N> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let inv = F::<L>::splat(1.0) / o.v;
        let q = self.v * inv;
        let mut d = self.d;
        for (x, y) in d.iter_mut().zip(o.d) {
            *x = (*x - q * y) * inv;
        }
        Self { v: q, d }
    }
}

impl<const L: usize, const N: usize> Neg for D<L, N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        let mut d = self.d;
        for x in &mut d {
            *x = -*x;
        }
        Self { v: -self.v, d }
    }
}

impl<const L: usize, const N: usize> Add<F<L>> for D<L, N> {
    type Output = Self;
    #[inline(always)]
    fn add(mut self, c: F<L>) -> Self {
        self.v = self.v + c;
        self
    }
}

impl<const L: usize, const N: usize> Sub<F<L>> for D<L, N> {
    type Output = Self;
    #[inline(always)]
    fn sub(mut self, c: F<L>) -> Self {
        self.v = self.v - c;
        self
    }
}

impl<const L: usize, const N: usize> Mul<F<L>> for D<L, N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, c: F<L>) -> Self {
        let mut d = self.d;
        for x in &mut d {
            *x = *x * c;
        }
        Self { v: self.v * c, d }
    }
}

impl<const L: usize, const N: usize> Add<f32> for D<L, N> {
    type Output = Self;
    #[inline(always)]
    fn add(self, c: f32) -> Self {
        self + F::<L>::splat(c)
    }
}

impl<const L: usize, const N: usize> Sub<f32> for D<L, N> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, c: f32) -> Self {
        self - F::<L>::splat(c)
    }
}

impl<const L: usize, const N: usize> Mul<f32> for D<L, N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, c: f32) -> Self {
        self * F::<L>::splat(c)
    }
}

impl<const L: usize, const N: usize> Div<f32> for D<L, N> {
    type Output = Self;
    #[inline(always)]
    fn div(self, c: f32) -> Self {
        self * (1.0 / c)
    }
}
