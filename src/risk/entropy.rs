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
pub(crate) fn expected_entropy(ev: &CpuEvaluator, r: &Request<'_>) -> (f64, Vec<PathControl>) {
    let lookahead = ev.params.entropy_lookahead.min(r.controls.len());
    let block = ev.params.entropy_block.max(1);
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
    // Joint weights omega_ik = pi_i w_ik and their CDF for the stratified true modes.
    let mut cdf = Vec::with_capacity(nm);
    let mut acc = 0.0;
    let mut off = 0;
    for (i, &k) in shape.iter().enumerate() {
        for j in off..off + k {
            acc += snap.pi[i] * snap.w[j];
            cdf.push(acc);
        }
        off += k;
    }
    let key = key_from_seed(r.key.seed);
    let dt = ev.dt;
    let h = 0.5 * dt * dt;
    let samples = p.entropy_samples;
    let log_pi0: Vec<Dual<N>> = snap.pi.iter().map(|&x| Dual::<N>::cst(x.ln())).collect();
    let log_w0: Vec<Dual<N>> = snap.w.iter().map(|&x| Dual::<N>::cst(x.ln())).collect();
    // The final entropy of lookahead sample j (`logl` is scratch).
    let sample = |j: usize, logl: &mut Vec<Dual<N>>| -> Dual<N> {
        let u = (j as f64 + 0.5) / samples as f64 * acc;
        let truth = cdf.iter().position(|&c| u < c).unwrap_or(nm - 1);
        let mode = modes[truth];
        let mut log_pi = log_pi0.clone();
        let mut log_w = log_w0.clone();
        let mut x = [snap.ego.s, snap.ego.s_dot, snap.ego.d, snap.ego.d_dot].map(Dual::<N>::cst);
        let (mut sh, mut vh) = (Dual::<N>::cst(snap.human_s), Dual::<N>::cst(snap.human_v));
        let mut v_obs_prev = Dual::<N>::cst(snap.human_v);
        let mut filters: Vec<_> = snap.filters.iter().map(|f| f.lift::<Dual<N>>()).collect();
        let mut v_target = 0.0;
        for t in 0..lookahead {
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
            let a_s = Dual::<N>::var(c.a_s, 2 * (t / block));
            let a_d = Dual::<N>::var(c.a_d, 2 * (t / block) + 1);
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
            ev.library.filter_log_likelihoods(
                &ev.interaction,
                &mut filters,
                &x,
                sh,
                v_obs_prev,
                v_obs,
                dt,
                ev.sensor_velocity_sd,
                logl,
            );
            update_log(&mut log_pi, &mut log_w, &shape, logl, ev.gamma);
            v_obs_prev = v_obs;
            (x, sh, vh) = (xn, s1, v1);
        }
        entropy_log(&log_pi, &log_w)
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
    let mut grad = vec![PathControl::default(); r.controls.len()];
    for (t, g) in grad.iter_mut().enumerate().take(lookahead) {
        let b = t / block;
        let len = (lookahead - b * block).min(block) as f64;
        *g = PathControl {
            a_s: mean.d[2 * b] / len,
            a_d: mean.d[2 * b + 1] / len,
        };
    }
    (mean.v, grad)
}
