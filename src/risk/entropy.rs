//! The expected posterior entropy `E[H(pi(t+L), w(t+L))]` of an L-step lookahead and its exact
//! gradient (see the parent module's docs), with Algorithm 1 written over [`Real`] so that dual
//! numbers carry derivatives through the belief updates.

use super::{CpuEvaluator, MAX_ENTROPY_BLOCKS, Request, RiskStream};
use crate::autodiff::{Dual, Real};
use crate::rng::key_from_seed;
use crate::vehicle::PathControl;
use rayon::prelude::*;

/// Derivative slots: (a_s, a_d) of each lookahead block, at most.
const MAX_SLOTS: usize = 2 * MAX_ENTROPY_BLOCKS;

/// `log sum exp` of the values.
fn log_sum_exp<T: Real>(xs: impl Iterator<Item = T> + Clone) -> T {
    let m = xs
        .clone()
        .map(|x| x.val())
        .fold(f64::NEG_INFINITY, f64::max);
    if m == f64::NEG_INFINITY {
        return T::cst(f64::NEG_INFINITY);
    }
    let s = xs.fold(T::cst(0.0), |acc, x| {
        if x.val() == f64::NEG_INFINITY {
            acc
        } else {
            acc + (x - m).exp()
        }
    });
    s.ln() + m
}

/// `log(gamma e^x + (1 - gamma) c)`: the belief's persistence mixing (see [`crate::belief`]) in log space.
fn forget<T: Real>(x: T, gamma: f64, c: f64) -> T {
    if gamma >= 1.0 {
        return x;
    }
    if x.val() == f64::NEG_INFINITY {
        return T::cst(((1.0 - gamma) * c).ln());
    }
    (x.exp() * gamma + (1.0 - gamma) * c).ln()
}

/// One step of Algorithm 1 in log space, after the persistence factor gamma:
/// `L_i = sum_k w_ik l_ik`, `pi_i <- pi_i L_i / sum_j pi_j L_j`, `w_ik <- w_ik l_ik / L_i`.
/// An intent whose every mode has zero likelihood keeps its w (and gets pi = 0).
pub fn update_log<T: Real>(
    log_pi: &mut [T],
    log_w: &mut [T],
    shape: &[usize],
    logl: &[T],
    gamma: f64,
) {
    let ni = shape.len() as f64;
    let mut off = 0;
    let mut log_l = [T::cst(0.0); 64];
    for (i, &k) in shape.iter().enumerate() {
        log_pi[i] = forget(log_pi[i], gamma, 1.0 / ni);
        for lw in &mut log_w[off..off + k] {
            *lw = forget(*lw, gamma, 1.0 / k as f64);
        }
        let li = log_sum_exp((off..off + k).map(|j| log_w[j] + logl[j]));
        if li.val() > f64::NEG_INFINITY {
            for j in off..off + k {
                log_w[j] = log_w[j] + logl[j] - li;
            }
        }
        log_l[i] = li;
        off += k;
    }
    let z = log_sum_exp((0..shape.len()).map(|i| log_pi[i] + log_l[i]));
    for i in 0..shape.len() {
        log_pi[i] = log_pi[i] + log_l[i] - z;
    }
}

/// Eq. 4: `H = -sum_i pi_i log pi_i - sum_i sum_k w_ik log w_ik` (0 log 0 = 0).
pub fn entropy_log<T: Real>(log_pi: &[T], log_w: &[T]) -> T {
    let term = |acc: T, lp: &T| {
        if lp.val() == f64::NEG_INFINITY {
            acc
        } else {
            acc - lp.exp() * *lp
        }
    };
    let h = log_pi.iter().fold(T::cst(0.0), term);
    log_w.iter().fold(h, term)
}

/// [`update_log`] on probabilities rather than their logarithms: the same step of Algorithm 1,
/// which the lookahead runs because it needs no logarithms (the persistence mixing is linear in
/// probabilities) and one exponential per mode, against about forty transcendental functions per
/// step in log space. The likelihoods enter as `exp(log l_ik - max log l)`, a common factor
/// that the normalisations cancel. Where that would leave an intent's likelihood below 1e-290
/// although one of its modes has a finite log-likelihood (the intent some 670 nats below the
/// best), the step is taken in log space instead ([`update_log`], after the persistence mixing),
/// so the two forms agree wherever the log form is finite. An intent whose every mode has zero
/// likelihood keeps its w and gets pi = 0; if no mode has any likelihood the belief is left after
/// the persistence mixing.
pub fn update_lin<T: Real>(pi: &mut [T], w: &mut [T], shape: &[usize], logl: &[T], gamma: f64) {
    let ni = shape.len() as f64;
    let keep = gamma.min(1.0);
    for p in pi.iter_mut() {
        *p = *p * keep + (1.0 - keep) / ni;
    }
    let mut off = 0;
    for &k in shape {
        for x in &mut w[off..off + k] {
            *x = *x * keep + (1.0 - keep) / k as f64;
        }
        off += k;
    }
    let top = logl
        .iter()
        .map(|x| x.val())
        .fold(f64::NEG_INFINITY, f64::max);
    if top == f64::NEG_INFINITY {
        return;
    }
    // Scratch for the scaled joint weights and the intents' likelihoods, on the stack for up to
    // 16 modes and 16 intents (the shipped libraries have 9 and 3). Every entry is written
    // before it is read; the stack arrays are kept small because they are zeroed on every
    // call, which for the lookahead's dual numbers (72 bytes each at 8 slots) was a twentieth
    // of the reference evaluator's time at 64 entries.
    const STACK: usize = 16;
    let (mut s_stack, mut l_stack) = ([T::cst(0.0); STACK], [T::cst(0.0); STACK]);
    let (mut s_heap, mut l_heap) = (Vec::new(), Vec::new());
    let scaled: &mut [T] = if w.len() <= STACK {
        &mut s_stack[..w.len()]
    } else {
        s_heap.resize(w.len(), T::cst(0.0));
        &mut s_heap
    };
    let lik: &mut [T] = if shape.len() <= STACK {
        &mut l_stack[..shape.len()]
    } else {
        l_heap.resize(shape.len(), T::cst(0.0));
        &mut l_heap
    };
    let mut z = T::cst(0.0);
    let mut off = 0;
    for (i, &k) in shape.iter().enumerate() {
        let mut li = T::cst(0.0);
        let mut finite = false;
        for j in off..off + k {
            scaled[j] = if logl[j].val() == f64::NEG_INFINITY {
                T::cst(0.0)
            } else {
                finite = true;
                w[j] * (logl[j] - top).exp()
            };
            li = li + scaled[j];
        }
        if finite && li.val() < 1e-290 {
            return update_via_logs(pi, w, shape, logl);
        }
        lik[i] = li;
        z = z + pi[i] * li;
        off += k;
    }
    if z.val() < 1e-290 {
        return update_via_logs(pi, w, shape, logl);
    }
    let mut off = 0;
    for (i, &k) in shape.iter().enumerate() {
        if lik[i].val() > 0.0 {
            for j in off..off + k {
                w[j] = scaled[j] / lik[i];
            }
        }
        pi[i] = pi[i] * lik[i] / z;
        off += k;
    }
}

/// The rare step of [`update_lin`] that needs logarithms: [`update_log`] without further
/// persistence mixing, from and back to probabilities.
fn update_via_logs<T: Real>(pi: &mut [T], w: &mut [T], shape: &[usize], logl: &[T]) {
    let log = |x: &T| {
        if x.val() > 0.0 {
            x.ln()
        } else {
            T::cst(f64::NEG_INFINITY)
        }
    };
    let mut lp: Vec<T> = pi.iter().map(log).collect();
    let mut lw: Vec<T> = w.iter().map(log).collect();
    update_log(&mut lp, &mut lw, shape, logl, 1.0);
    let exp = |x: T| {
        if x.val() == f64::NEG_INFINITY {
            T::cst(0.0)
        } else {
            x.exp()
        }
    };
    for (p, l) in pi.iter_mut().zip(lp) {
        *p = exp(l);
    }
    for (x, l) in w.iter_mut().zip(lw) {
        *x = exp(l);
    }
}

/// Eq. 4 on probabilities, as [`entropy_log`]: `H = -sum_i pi_i log pi_i - sum_i sum_k w_ik log
/// w_ik` (0 log 0 = 0).
pub fn entropy_lin<T: Real>(pi: &[T], w: &[T]) -> T {
    let term = |acc: T, p: &T| {
        if p.val() <= 0.0 {
            acc
        } else {
            acc - *p * p.ln()
        }
    };
    let h = pi.iter().fold(T::cst(0.0), term);
    w.iter().fold(h, term)
}

/// `E[H]` and its gradient for a request: with the lookahead's controls in blocks of `B =
/// entropy_block` steps, `G_b = sum_{t in block b} dE[H]/du_t` exactly (the derivative along the
/// block's direction), returned spread evenly over the block's controls (`G_b / |b|` for each
/// t < L; zero beyond), so that any sum over a block, as a QP with controls held over the same
/// blocks forms, gives `G_b`. With `B = 1` this is the per-control gradient.
///
/// The dual numbers carry one slot per block and axis (`2 ceil(L / B)`, at most
/// `2 MAX_ENTROPY_BLOCKS`). A slot is computed from the same slot of the operands and from
/// values only, and values never read a slot, so slots beyond those never reach a result: the
/// lookahead runs with the narrowest width that holds them, with results bit for bit those of
/// the full width.
///
/// For a request of the value alone ([`super::Entropy::Value`]) the lookahead runs with no
/// derivative slots (the same values, bit for bit) and the gradient comes back empty.
pub(crate) fn expected_entropy(ev: &CpuEvaluator, r: &Request<'_>) -> (f64, Vec<PathControl>) {
    let lookahead = ev.params.entropy_lookahead.min(r.controls.len());
    let block = ev.params.entropy_block.max(1);
    if r.entropy == super::Entropy::Value {
        return (
            expected_entropy_n::<0>(ev, r, lookahead, block).0,
            Vec::new(),
        );
    }
    match lookahead.div_ceil(block) {
        0 | 1 => expected_entropy_n::<2>(ev, r, lookahead, block),
        2 => expected_entropy_n::<4>(ev, r, lookahead, block),
        3 => expected_entropy_n::<6>(ev, r, lookahead, block),
        4 => expected_entropy_n::<8>(ev, r, lookahead, block),
        5 => expected_entropy_n::<10>(ev, r, lookahead, block),
        6 => expected_entropy_n::<12>(ev, r, lookahead, block),
        7 => expected_entropy_n::<14>(ev, r, lookahead, block),
        _ => expected_entropy_n::<MAX_SLOTS>(ev, r, lookahead, block),
    }
}

/// [`expected_entropy`] with `N >= 2 ceil(lookahead / block)` derivative slots.
fn expected_entropy_n<const N: usize>(
    ev: &CpuEvaluator,
    r: &Request<'_>,
    lookahead: usize,
    block: usize,
) -> (f64, Vec<PathControl>) {
    let p = &ev.params;
    let shape = ev.library.shape();
    let nm = ev.library.num_modes();
    let modes: Vec<_> = ev.library.modes().collect();
    let snap = r.snapshot;
    let strata = Strata::of(snap, &shape);
    let key = key_from_seed(r.key.seed);
    let dt = ev.dt;
    let h = 0.5 * dt * dt;
    let samples = p.entropy_samples;
    let pi0: Vec<Dual<N>> = snap.pi.iter().map(|&x| Dual::<N>::cst(x)).collect();
    let w0: Vec<Dual<N>> = snap.w.iter().map(|&x| Dual::<N>::cst(x)).collect();
    // The filters' covariances, gains and normalisations do not depend on the sample: per
    // lookahead step, once.
    let r2 = ev.sensor_velocity_sd * ev.sensor_velocity_sd;
    let gains: Vec<Vec<crate::belief::modes::FilterGain>> = {
        let mut cov = snap.filters.clone();
        (0..lookahead)
            .map(|_| {
                let g: Vec<_> = modes
                    .iter()
                    .zip(&cov)
                    .map(|(m, f)| m.filter_gain(f, dt, r2))
                    .collect();
                for (f, g) in cov.iter_mut().zip(&g) {
                    (f.p00, f.p01, f.p11) = (g.p00, g.p01, g.p11);
                }
                g
            })
            .collect()
    };
    // The final entropy of lookahead sample j (`logl` is scratch).
    let sample = |j: usize, logl: &mut Vec<Dual<N>>| -> Dual<N> {
        let truth = strata.mode(j, samples);
        let mode = modes[truth];
        let mut pi = pi0.clone();
        let mut w = w0.clone();
        let mut x = [snap.ego.s, snap.ego.s_dot, snap.ego.d, snap.ego.d_dot].map(Dual::<N>::cst);
        let (mut sh, mut vh) = (Dual::<N>::cst(snap.human_s), Dual::<N>::cst(snap.human_v));
        let mut v_obs_prev = Dual::<N>::cst(snap.human_v);
        let mut filters: Vec<_> = snap.filters.iter().map(|f| f.lift::<Dual<N>>()).collect();
        let mut v_target = 0.0;
        for (t, gains_t) in gains.iter().enumerate() {
            // Only the first two normals of the block are used after t = 0 (and the third, the
            // target speed's, at t = 0): the rest is not computed.
            let z = if t == 0 {
                let z = super::rollout::normals3(key, &r.key, RiskStream::Entropy, j, t, 0);
                let (mean, sd) = snap.target_posterior(&ev.library, truth);
                v_target = mean + sd * z[2];
                [z[0], z[1]]
            } else {
                super::rollout::normals2(key, &r.key, RiskStream::Entropy, j, t, 0)
            };
            let c = &r.controls[t];
            let (a_s, a_d) = if N == 0 {
                (Dual::<N>::cst(c.a_s), Dual::<N>::cst(c.a_d))
            } else {
                (
                    Dual::<N>::var(c.a_s, 2 * (t / block)),
                    Dual::<N>::var(c.a_d, 2 * (t / block) + 1),
                )
            };
            // The true human responds to the ego's current state.
            let phi = ev.library.features.pressure(&ev.interaction, &x, sh, vh);
            let a = mode.accel(v_target, vh, phi) + z[0] * mode.accel_sd;
            let xn = [
                x[0] + x[1] * dt + a_s * h,
                x[1] + a_s * dt,
                x[2] + x[3] * dt + a_d * h,
                x[3] + a_d * dt,
            ];
            let v1 = vh + a * dt;
            let v1 = if v1.val() < 0.0 {
                Dual::<N>::cst(0.0)
            } else {
                v1
            };
            let s1 = sh + (vh + v1) * (0.5 * dt);
            // The ego observes the new speed and updates its belief from the state it saw.
            let v_obs = v1 + z[1] * ev.sensor_velocity_sd;
            ev.library.filter_log_likelihoods_with(
                &ev.interaction,
                &mut filters,
                gains_t,
                &x,
                sh,
                v_obs_prev,
                v_obs,
                dt,
                logl,
            );
            update_lin(&mut pi, &mut w, &shape, logl, ev.gamma);
            v_obs_prev = v_obs;
            (x, sh, vh) = (xn, s1, v1);
        }
        entropy_lin(&pi, &w)
    };
    let scratch = || vec![Dual::<N>::cst(0.0); nm];
    // The samples are independent when every mode has a filter (each step then writes every
    // likelihood): they run in parallel and are summed in order. (With fewer filters than modes,
    // likelihoods carry over from sample to sample: in order.)
    let entropies: Vec<Dual<N>> = if snap.filters.len() >= nm && super::rollout::parallel() {
        (0..samples)
            .into_par_iter()
            .map_init(scratch, |logl, j| sample(j, logl))
            .collect()
    } else {
        let mut logl = scratch();
        (0..samples).map(|j| sample(j, &mut logl)).collect()
    };
    let total = entropies
        .into_iter()
        .fold(Dual::<N>::cst(0.0), |total, h| total + h);
    let mean = total / samples as f64;
    if N == 0 {
        return (mean.v, Vec::new());
    }
    (
        mean.v,
        spread_gradient(&mean.d, r.controls.len(), lookahead, block),
    )
}

/// The lookahead's stratified true modes: the CDF of the joint weights `omega_ik = pi_i w_ik`
/// (intent-major) of a snapshot.
pub(crate) struct Strata {
    cdf: Vec<f64>,
}

impl Strata {
    pub(crate) fn of(snap: &super::Snapshot, shape: &[usize]) -> Self {
        let mut cdf = Vec::with_capacity(snap.w.len());
        let mut acc = 0.0;
        let mut off = 0;
        for (i, &k) in shape.iter().enumerate() {
            for j in off..off + k {
                acc += snap.pi[i] * snap.w[j];
                cdf.push(acc);
            }
            off += k;
        }
        Self { cdf }
    }

    /// The true mode of lookahead sample `j` of `samples`: the inverse CDF at `(j + 1/2) /
    /// samples` of the total weight.
    pub(crate) fn mode(&self, j: usize, samples: usize) -> usize {
        let total = self.cdf.last().copied().unwrap_or(0.0);
        let u = (j as f64 + 0.5) / samples as f64 * total;
        self.cdf
            .iter()
            .position(|&c| u < c)
            .unwrap_or(self.cdf.len().saturating_sub(1))
    }
}

/// The per-control gradient of `E[H]` from its block derivatives `d` (`d[2b]`, `d[2b + 1]`:
/// a_s and a_d of block b of `block` steps), spread evenly over each block's controls within
/// the lookahead (zero beyond), over `n` controls.
pub(crate) fn spread_gradient(
    d: &[f64],
    n: usize,
    lookahead: usize,
    block: usize,
) -> Vec<PathControl> {
    let mut grad = vec![PathControl::default(); n];
    for (t, g) in grad.iter_mut().enumerate().take(lookahead) {
        let b = t / block;
        let len = (lookahead - b * block).min(block) as f64;
        *g = PathControl {
            a_s: d[2 * b] / len,
            a_d: d[2 * b + 1] / len,
        };
    }
    grad
}
