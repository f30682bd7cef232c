//! [`HierarchicalBelief`]: the log-space state and the update of Algorithm 1.

use super::error::{BeliefError, Distribution};
const NEG_INF: f64 = f64::NEG_INFINITY;

/// How far from 1 a distribution given to [`HierarchicalBelief::from_probabilities`] may sum.
pub const NORMALISATION_TOLERANCE: f64 = 1e-9;

/// Stack scratch sizes: beliefs whose work fits in these many `f64`s never touch the heap in
/// [`HierarchicalBelief::update`] and [`HierarchicalBelief::posterior_entropy_after`].
const SMALL_SCRATCH: usize = 16;
const LARGE_SCRATCH: usize = 128;

/// The ego's belief over the human's intents `i` (probabilities `pi_i`) and, within each intent,
/// its modes `k` (weights `w_ik`), stored as natural logarithms. See the [module docs](super)
/// for the update and the entropy.
///
/// Indices are 0-based. Flattened per-mode data (log-likelihoods, [`omega`](Self::omega)) is
/// intent-major: mode `(i, k)` sits at [`mode_index(i, k)`](Self::mode_index)
/// `= sum_{j<i} K_j + k`.
///
/// Invariants: every `log pi_i` and `log w_ik` is `<= 0` (possibly `-inf`, an exact zero, never
/// NaN); `pi` and every `w_i` sum to 1 up to rounding.
#[derive(Debug, Clone, PartialEq)]
pub struct HierarchicalBelief {
    /// `log pi_i`, one per intent.
    log_pi: Vec<f64>,
    /// `log w_ik`, flattened intent-major.
    log_w: Vec<f64>,
    /// `K_i` per intent.
    shape: Vec<usize>,
    /// `offsets[i] = sum_{j<i} K_j`; `offsets[I]` = number of modes.
    offsets: Vec<usize>,
    /// `ln K_i` per intent (the uniform mode weight is `-ln K_i`).
    ln_modes: Vec<f64>,
    /// `ln I`.
    ln_intents: f64,
    /// `max_i K_i`.
    max_modes: usize,
}

/// What an update learnt, besides the new belief.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateInfo {
    /// `log Z`, the log evidence `log p(z(t))` of the observation under the (persisted) prior:
    /// `Z = sum_j pi_j L[j]` of Algorithm 1. Finite.
    pub log_evidence: f64,
    /// How many intents had zero aggregated likelihood `L[i]` (every mode of nonzero weight had
    /// zero likelihood): their `pi_i` became exactly 0 and their `w_i` was kept.
    pub intents_without_evidence: usize,
}

/// The intent-persistence (forgetting) step `p <- gamma p + (1 - gamma) / n`, in log space.
#[derive(Debug, Clone, Copy)]
struct Persistence {
    /// `gamma < 1`; `gamma = 1` is the exact identity.
    active: bool,
    ln_gamma: f64,
    ln_one_minus_gamma: f64,
}

impl Persistence {
    fn new(gamma: f64) -> Result<Self, BeliefError> {
        if !(0.0..=1.0).contains(&gamma) {
            return Err(BeliefError::InvalidGamma { gamma });
        }
        Ok(Self {
            active: gamma < 1.0,
            ln_gamma: gamma.ln(),
            ln_one_minus_gamma: (1.0 - gamma).ln(),
        })
    }

    /// `log(gamma exp(log_p) + (1 - gamma) / n)` with `ln_n = ln n`; exactly `log_p` when
    /// `gamma = 1`. Clamped to `<= 0` against rounding (it is the log of a probability).
    #[inline]
    fn apply(self, log_p: f64, ln_n: f64) -> f64 {
        if !self.active {
            return log_p;
        }
        log_add_exp(self.ln_gamma + log_p, self.ln_one_minus_gamma - ln_n).min(0.0)
    }
}

/// `log(exp(x) + exp(y))` for `x, y` in `[-inf, +inf)`, never NaN.
#[inline]
fn log_add_exp(x: f64, y: f64) -> f64 {
    let (hi, lo) = if x >= y { (x, y) } else { (y, x) };
    if lo == NEG_INF {
        return hi;
    }
    hi + (lo - hi).exp().ln_1p()
}

/// For `x` with maximum `m` (finite): `s = sum exp(x_j - m)` (in `[1, n]`) and
/// `t = sum exp(x_j - m) (x_j - m)` (in `[-n/e, 0]`), so that the distribution
/// `p_j = exp(x_j - m) / s` has entropy `ln s - t / s`.
#[inline]
fn sum_exp_and_moment(x: &[f64], m: f64) -> (f64, f64) {
    let (mut s, mut t) = (0.0, 0.0);
    for &v in x {
        let d = v - m;
        let e = d.exp();
        s += e;
        if e != 0.0 {
            t += e * d;
        }
    }
    (s, t)
}

/// `-sum_j p_j ln p_j` from `ln p_j`, with `0 ln 0 = 0`.
#[inline]
fn entropy_of_logs(logs: &[f64]) -> f64 {
    let mut h = 0.0;
    for &l in logs {
        let p = l.exp();
        if p != 0.0 {
            h -= p * l;
        }
    }
    h
}

/// Runs `f` on a zeroed scratch slice of `len` values: on the stack when it fits.
#[inline]
fn with_scratch<R>(len: usize, f: impl FnOnce(&mut [f64]) -> R) -> R {
    if len <= SMALL_SCRATCH {
        let mut buf = [0.0; SMALL_SCRATCH];
        f(&mut buf[..len])
    } else if len <= LARGE_SCRATCH {
        let mut buf = [0.0; LARGE_SCRATCH];
        f(&mut buf[..len])
    } else {
        f(&mut vec![0.0; len])
    }
}

impl HierarchicalBelief {
    /// An empty-valued belief of the given shape (`K_i` per intent); the caller fills the logs.
    fn with_shape(shape: &[usize]) -> Result<Self, BeliefError> {
        if shape.is_empty() {
            return Err(BeliefError::NoIntents);
        }
        if let Some(intent) = shape.iter().position(|&k| k == 0) {
            return Err(BeliefError::NoModes { intent });
        }
        let mut offsets = Vec::with_capacity(shape.len() + 1);
        let mut total = 0;
        offsets.push(0);
        for &k in shape {
            total += k;
            offsets.push(total);
        }
        Ok(Self {
            log_pi: vec![0.0; shape.len()],
            log_w: vec![0.0; total],
            shape: shape.to_vec(),
            offsets,
            ln_modes: shape.iter().map(|&k| (k as f64).ln()).collect(),
            ln_intents: (shape.len() as f64).ln(),
            max_modes: shape.iter().copied().max().unwrap_or(1),
        })
    }

    /// The uniform prior of Algorithm 2's initialisation: `pi_i = 1 / I`, `w_ik = 1 / K_i`, for
    /// `shape = [K_1, ..., K_I]`.
    ///
    /// # Errors
    /// [`BeliefError::NoIntents`] for an empty shape, [`BeliefError::NoModes`] for a `K_i = 0`.
    pub fn uniform(shape: &[usize]) -> Result<Self, BeliefError> {
        let mut b = Self::with_shape(shape)?;
        b.log_pi.fill(-b.ln_intents);
        for i in 0..shape.len() {
            let ln_k = b.ln_modes[i];
            b.log_w[b.offsets[i]..b.offsets[i + 1]].fill(-ln_k);
        }
        Ok(b)
    }

    /// A belief with the given intent probabilities `pi` and mode weights `w[i]` (its shape is
    /// `K_i = w[i].len()`). Every entry must be finite and `>= 0` and every distribution must sum
    /// to 1 within [`NORMALISATION_TOLERANCE`]; each is then divided by its sum, so the stored
    /// belief is normalised to rounding. Zeros are kept exactly (`log = -inf`).
    ///
    /// # Errors
    /// The shape errors of [`uniform`](Self::uniform), [`BeliefError::IntentCountMismatch`],
    /// and [`BeliefError::InvalidProbability`] / [`BeliefError::NotNormalised`] naming the
    /// distribution (`pi` or `w[i]`), the entry and the value.
    pub fn from_probabilities<W: AsRef<[f64]>>(pi: &[f64], w: &[W]) -> Result<Self, BeliefError> {
        if pi.len() != w.len() {
            return Err(BeliefError::IntentCountMismatch {
                pi_len: pi.len(),
                w_len: w.len(),
            });
        }
        let shape: Vec<usize> = w.iter().map(|wi| wi.as_ref().len()).collect();
        let mut b = Self::with_shape(&shape)?;
        fill_logs(pi, Distribution::Intents, &mut b.log_pi)?;
        for (i, wi) in w.iter().enumerate() {
            let range = b.offsets[i]..b.offsets[i + 1];
            fill_logs(
                wi.as_ref(),
                Distribution::Modes { intent: i },
                &mut b.log_w[range],
            )?;
        }
        Ok(b)
    }

    /// Replaces the intent probabilities with `pi` (one per intent, checked as in
    /// [`from_probabilities`](Self::from_probabilities)), keeping every intent's mode weights:
    /// how a planner puts another belief's intent posterior (the policy belief's,
    /// [`super::policy`]) in charge of the intents while the mode library's filters keep the
    /// modes within each intent. Eq. 3's mode update does not read `pi`, so the next
    /// [`update`](Self::update) weights the modes as it would have.
    ///
    /// # Errors
    /// [`BeliefError::IntentCountMismatch`], [`BeliefError::InvalidProbability`] and
    /// [`BeliefError::NotNormalised`]; the belief is then unchanged.
    pub fn set_intents(&mut self, pi: &[f64]) -> Result<(), BeliefError> {
        if pi.len() != self.num_intents() {
            return Err(BeliefError::IntentCountMismatch {
                pi_len: pi.len(),
                w_len: self.num_intents(),
            });
        }
        let mut logs = self.log_pi.clone();
        fill_logs(pi, Distribution::Intents, &mut logs)?;
        self.log_pi = logs;
        Ok(())
    }

    /// The number of intents `I`.
    pub fn num_intents(&self) -> usize {
        self.shape.len()
    }

    /// The total number of modes `sum_i K_i` (the length of a log-likelihood slice).
    pub fn num_modes(&self) -> usize {
        self.log_w.len()
    }

    /// `K_i` per intent.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// The flat (intent-major) index of mode `k` of intent `i`: `sum_{j<i} K_j + k`.
    ///
    /// # Panics
    /// If `i` or `k` is out of range.
    pub fn mode_index(&self, i: usize, k: usize) -> usize {
        assert!(
            k < self.shape[i],
            "mode {k} out of range for intent {i} with {} modes",
            self.shape[i]
        );
        self.offsets[i] + k
    }

    /// The `(intent, mode)` of a flat mode index.
    ///
    /// # Panics
    /// If `mode >= num_modes()`.
    pub fn mode_of(&self, mode: usize) -> (usize, usize) {
        assert!(
            mode < self.num_modes(),
            "mode {mode} out of range ({} modes)",
            self.num_modes()
        );
        let i = self.offsets.partition_point(|&o| o <= mode) - 1;
        (i, mode - self.offsets[i])
    }

    /// `log pi_i` for every intent.
    pub fn log_pi(&self) -> &[f64] {
        &self.log_pi
    }

    /// `log w_ik` for the modes of intent `i`.
    ///
    /// # Panics
    /// If `i >= num_intents()`.
    pub fn log_w(&self, i: usize) -> &[f64] {
        &self.log_w[self.offsets[i]..self.offsets[i + 1]]
    }

    /// `log w_ik` for every mode, flattened intent-major.
    pub fn log_w_flat(&self) -> &[f64] {
        &self.log_w
    }

    /// The intent probabilities `pi`.
    pub fn pi(&self) -> Vec<f64> {
        self.log_pi.iter().map(|l| l.exp()).collect()
    }

    /// Writes `pi` into `out`.
    ///
    /// # Panics
    /// If `out.len() != num_intents()`.
    pub fn pi_into(&self, out: &mut [f64]) {
        assert_eq!(out.len(), self.log_pi.len(), "pi_into: wrong length");
        for (o, l) in out.iter_mut().zip(&self.log_pi) {
            *o = l.exp();
        }
    }

    /// The mode weights `w_i` of intent `i` (they sum to 1 within the intent).
    ///
    /// # Panics
    /// If `i >= num_intents()`.
    pub fn w(&self, i: usize) -> Vec<f64> {
        self.log_w(i).iter().map(|l| l.exp()).collect()
    }

    /// Writes `w_i` into `out`.
    ///
    /// # Panics
    /// If `i >= num_intents()` or `out.len() != K_i`.
    pub fn w_into(&self, i: usize, out: &mut [f64]) {
        let lw = self.log_w(i);
        assert_eq!(out.len(), lw.len(), "w_into: wrong length");
        for (o, l) in out.iter_mut().zip(lw) {
            *o = l.exp();
        }
    }

    /// The joint mode probabilities `omega_ik = pi_i w_ik`, flattened intent-major (they sum to
    /// 1 over all modes).
    pub fn omega(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.num_modes()];
        self.omega_into(&mut out);
        out
    }

    /// Writes `omega` into `out`.
    ///
    /// # Panics
    /// If `out.len() != num_modes()`.
    pub fn omega_into(&self, out: &mut [f64]) {
        assert_eq!(out.len(), self.log_w.len(), "omega_into: wrong length");
        for i in 0..self.num_intents() {
            let lp = self.log_pi[i];
            let range = self.offsets[i]..self.offsets[i + 1];
            for (o, lw) in out[range.clone()].iter_mut().zip(&self.log_w[range]) {
                *o = (lp + lw).exp();
            }
        }
    }

    /// `pi_i`.
    ///
    /// # Panics
    /// If `i >= num_intents()`.
    pub fn intent_probability(&self, i: usize) -> f64 {
        self.log_pi[i].exp()
    }

    /// `w_ik`.
    ///
    /// # Panics
    /// If `(i, k)` is out of range.
    pub fn mode_weight(&self, i: usize, k: usize) -> f64 {
        self.log_w[self.mode_index(i, k)].exp()
    }

    /// `omega_ik = pi_i w_ik`.
    ///
    /// # Panics
    /// If `(i, k)` is out of range.
    pub fn mode_probability(&self, i: usize, k: usize) -> f64 {
        (self.log_pi[i] + self.log_w[self.mode_index(i, k)]).exp()
    }

    /// The intent with the largest `pi_i` (the first of equals).
    pub fn most_likely_intent(&self) -> usize {
        let mut best = 0;
        for (i, &l) in self.log_pi.iter().enumerate() {
            if l > self.log_pi[best] {
                best = i;
            }
        }
        best
    }

    /// The entropy of Eq. 4, exactly as written (natural log, `0 log 0 = 0`):
    /// `H = -sum_i pi_i log pi_i - sum_i sum_k w_ik log w_ik`. The second term is *not*
    /// weighted by `pi_i`. In `[0, max_entropy()]`.
    pub fn entropy(&self) -> f64 {
        entropy_of_logs(&self.log_pi) + entropy_of_logs(&self.log_w)
    }

    /// The largest value [`entropy`](Self::entropy) can take, that of the uniform belief:
    /// `log I + sum_i log K_i`.
    pub fn max_entropy(&self) -> f64 {
        self.ln_intents + self.ln_modes.iter().sum::<f64>()
    }

    /// Applies only the intent-persistence step: `pi <- gamma pi + (1 - gamma) / I` and
    /// `w_i <- gamma w_i + (1 - gamma) / K_i`. `gamma = 1` leaves the belief bit-for-bit as it
    /// is.
    ///
    /// # Errors
    /// [`BeliefError::InvalidGamma`] unless `gamma` is in `[0, 1]` (the belief is unchanged).
    pub fn forget(&mut self, gamma: f64) -> Result<(), BeliefError> {
        let p = Persistence::new(gamma)?;
        if !p.active {
            return Ok(());
        }
        for lp in &mut self.log_pi {
            *lp = p.apply(*lp, self.ln_intents);
        }
        for i in 0..self.num_intents() {
            let ln_k = self.ln_modes[i];
            for lw in &mut self.log_w[self.offsets[i]..self.offsets[i + 1]] {
                *lw = p.apply(*lw, ln_k);
            }
        }
        Ok(())
    }

    /// A copy after [`forget`](Self::forget). Useful to hoist the persistence step out of a hot
    /// loop: `b.posterior_entropy_after(l, gamma)` equals, bit for bit,
    /// `b.forgotten(gamma)?.posterior_entropy_after(l, 1.0)`, and the latter skips the
    /// persistence arithmetic (the same holds for [`update`](Self::update) and
    /// [`posterior_into`](Self::posterior_into)).
    ///
    /// # Errors
    /// [`BeliefError::InvalidGamma`] unless `gamma` is in `[0, 1]`.
    pub fn forgotten(&self, gamma: f64) -> Result<Self, BeliefError> {
        let mut b = self.clone();
        b.forget(gamma)?;
        Ok(b)
    }

    /// One step of the belief: the persistence step with `gamma` (`1` = none), then Algorithm 1
    /// (Eqs. 1-3) with the per-mode log-likelihoods `log l_ik = log p(z(t) | i, k)`, flattened
    /// intent-major (mode `(i, k)` at [`mode_index(i, k)`](Self::mode_index)). Computed in log
    /// space; any finite log-likelihoods work (`-920` for a likelihood of `1e-400`, `+-1e6`).
    ///
    /// A log-likelihood of `-inf` (zero likelihood) is allowed. If an intent's aggregated
    /// likelihood `L[i]` is zero (every mode of nonzero weight has zero likelihood), its `pi_i`
    /// becomes exactly 0 and its `w_i` keeps its persisted prior value: Eq. 3 is 0/0 there, and
    /// keeping the prior is the limit of giving that intent's modes equal tiny likelihoods.
    ///
    /// Never allocates for beliefs of up to 64 modes.
    ///
    /// # Errors
    /// Leaving the belief unchanged: [`BeliefError::InvalidGamma`],
    /// [`BeliefError::LikelihoodCount`], [`BeliefError::NanLikelihood`] and
    /// [`BeliefError::InfiniteLikelihood`] (`+inf`), naming the mode, and
    /// [`BeliefError::ZeroEvidence`] when `Z = 0` (no intent of nonzero probability has nonzero
    /// likelihood, e.g. every log-likelihood is `-inf`), where the posterior is undefined.
    pub fn update(
        &mut self,
        log_likelihoods: &[f64],
        gamma: f64,
    ) -> Result<UpdateInfo, BeliefError> {
        let p = Persistence::new(gamma)?;
        self.check_likelihoods(log_likelihoods)?;
        let n_intents = self.num_intents();
        with_scratch(n_intents + self.num_modes(), |buf| {
            let (lp, lw) = buf.split_at_mut(n_intents);
            let info = self.posterior_logs(log_likelihoods, p, lp, lw)?;
            self.log_pi.copy_from_slice(lp);
            self.log_w.copy_from_slice(lw);
            Ok(info)
        })
    }

    /// Writes into `out` the belief that [`update`](Self::update) would produce, leaving `self`
    /// as it is. Allocation-free when `out` already has this shape (otherwise it is reshaped
    /// once). Bit-for-bit the same as `update`. Chain it (ping-ponging two beliefs) for
    /// multi-step lookahead.
    ///
    /// # Errors
    /// Those of [`update`](Self::update); then `out` is set to a copy of `self` (a refused
    /// update keeps the prior).
    pub fn posterior_into(
        &self,
        log_likelihoods: &[f64],
        gamma: f64,
        out: &mut Self,
    ) -> Result<UpdateInfo, BeliefError> {
        if out.shape != self.shape {
            out.clone_from(self);
        }
        let result = Persistence::new(gamma).and_then(|p| {
            self.check_likelihoods(log_likelihoods)?;
            self.posterior_logs(log_likelihoods, p, &mut out.log_pi, &mut out.log_w)
        });
        if result.is_err() {
            out.log_pi.copy_from_slice(&self.log_pi);
            out.log_w.copy_from_slice(&self.log_w);
        }
        result
    }

    /// The entropy (Eq. 4) the belief would have after `update(log_likelihoods, gamma)`, without
    /// changing it: equal to `update` followed by [`entropy`](Self::entropy) within 1e-12 (the
    /// entropies are accumulated from the update's intermediate sums rather than from the
    /// stored logs, which saves one `exp` per mode and intent).
    ///
    /// This is the inner loop of the expected-posterior-entropy estimate: it never allocates
    /// when `max_i K_i + I <= 128` (every belief of up to 64 modes). Hoist the persistence step
    /// with [`forgotten`](Self::forgotten) and pass `gamma = 1` to skip its `exp`/`ln` per
    /// entry.
    ///
    /// # Errors
    /// Those of [`update`](Self::update); the belief is never changed.
    pub fn posterior_entropy_after(
        &self,
        log_likelihoods: &[f64],
        gamma: f64,
    ) -> Result<f64, BeliefError> {
        let p = Persistence::new(gamma)?;
        self.check_likelihoods(log_likelihoods)?;
        let max_modes = self.max_modes;
        with_scratch(max_modes + self.num_intents(), |buf| {
            let (a, b) = buf.split_at_mut(max_modes);
            self.entropy_after_logs(log_likelihoods, p, a, b)
        })
    }

    /// Rejects a wrong length, NaN and `+inf`.
    #[inline]
    fn check_likelihoods(&self, log_likelihoods: &[f64]) -> Result<(), BeliefError> {
        if log_likelihoods.len() != self.num_modes() {
            return Err(BeliefError::LikelihoodCount {
                expected: self.num_modes(),
                got: log_likelihoods.len(),
            });
        }
        for (mode, &l) in log_likelihoods.iter().enumerate() {
            if l.is_nan() || l == f64::INFINITY {
                let (intent, k) = self.mode_of(mode);
                return Err(if l.is_nan() {
                    BeliefError::NanLikelihood { mode, intent, k }
                } else {
                    BeliefError::InfiniteLikelihood { mode, intent, k }
                });
            }
        }
        Ok(())
    }

    /// Algorithm 1 in log space on validated input, writing the posterior logs into `out_lp`
    /// (`I` values) and `out_lw` (`sum K_i` values). On `ZeroEvidence` the outputs hold junk.
    fn posterior_logs(
        &self,
        ll: &[f64],
        p: Persistence,
        out_lp: &mut [f64],
        out_lw: &mut [f64],
    ) -> Result<UpdateInfo, BeliefError> {
        let mut without_evidence = 0;
        let mut best = NEG_INF;
        for (i, out_b) in out_lp.iter_mut().enumerate() {
            let modes = self.offsets[i]..self.offsets[i + 1];
            let ln_k = self.ln_modes[i];
            let prior_w = &self.log_w[modes.clone()];
            let lik = &ll[modes.clone()];
            let post_w = &mut out_lw[modes];
            // a_ik = log w_ik + log l_ik; m_i = max_k a_ik.
            let mut m = NEG_INF;
            for ((o, &lw), &l) in post_w.iter_mut().zip(prior_w).zip(lik) {
                let a = p.apply(lw, ln_k) + l;
                *o = a;
                m = m.max(a);
            }
            let lp = p.apply(self.log_pi[i], self.ln_intents);
            let b = if m == NEG_INF {
                // L[i] = 0: Eq. 3 is 0/0; keep the (persisted) prior weights, pi_i -> 0.
                for (o, &lw) in post_w.iter_mut().zip(prior_w) {
                    *o = p.apply(lw, ln_k);
                }
                without_evidence += 1;
                NEG_INF
            } else {
                // log L[i] = m_i + ln s_i; log w'_ik = (a_ik - m_i) - ln s_i (Eqs. 1, 3).
                let mut s = 0.0;
                for o in post_w.iter_mut() {
                    let d = *o - m;
                    *o = d;
                    s += d.exp();
                }
                let ln_s = s.ln();
                for o in post_w.iter_mut() {
                    *o -= ln_s;
                }
                lp + m + ln_s
            };
            // b_i = log pi_i + log L[i].
            *out_b = b;
            best = best.max(b);
        }
        if best == NEG_INF {
            return Err(BeliefError::ZeroEvidence);
        }
        // log Z = M + ln S; log pi'_i = (b_i - M) - ln S (Eq. 2).
        let mut s = 0.0;
        for o in out_lp.iter_mut() {
            let e = *o - best;
            *o = e;
            s += e.exp();
        }
        let ln_s = s.ln();
        for o in out_lp.iter_mut() {
            *o -= ln_s;
        }
        Ok(UpdateInfo {
            log_evidence: best + ln_s,
            intents_without_evidence: without_evidence,
        })
    }

    /// The posterior entropy on validated input, with scratch `a` (`>= max K_i` values) and `b`
    /// (`I` values). Same arithmetic as [`posterior_logs`](Self::posterior_logs) up to the
    /// normalising sums; each normalised distribution's entropy is `ln s - t / s`.
    fn entropy_after_logs(
        &self,
        ll: &[f64],
        p: Persistence,
        a: &mut [f64],
        b: &mut [f64],
    ) -> Result<f64, BeliefError> {
        let mut h_modes = 0.0;
        let mut best = NEG_INF;
        for (i, out_b) in b.iter_mut().enumerate() {
            let modes = self.offsets[i]..self.offsets[i + 1];
            let ln_k = self.ln_modes[i];
            let prior_w = &self.log_w[modes.clone()];
            let lik = &ll[modes.clone()];
            let a = &mut a[..modes.len()];
            let mut m = NEG_INF;
            for ((o, &lw), &l) in a.iter_mut().zip(prior_w).zip(lik) {
                let v = p.apply(lw, ln_k) + l;
                *o = v;
                m = m.max(v);
            }
            let lp = p.apply(self.log_pi[i], self.ln_intents);
            *out_b = if m == NEG_INF {
                for &lw in prior_w {
                    let f = p.apply(lw, ln_k);
                    let q = f.exp();
                    if q != 0.0 {
                        h_modes -= q * f;
                    }
                }
                NEG_INF
            } else {
                let (s, t) = sum_exp_and_moment(a, m);
                let ln_s = s.ln();
                h_modes += ln_s - t / s;
                lp + m + ln_s
            };
            best = best.max(*out_b);
        }
        if best == NEG_INF {
            return Err(BeliefError::ZeroEvidence);
        }
        let (s, t) = sum_exp_and_moment(b, best);
        Ok((s.ln() - t / s) + h_modes)
    }
}

/// Validates one distribution and stores `ln(p / sum)`.
fn fill_logs(p: &[f64], distribution: Distribution, out: &mut [f64]) -> Result<(), BeliefError> {
    for (index, &value) in p.iter().enumerate() {
        if !(value.is_finite() && value >= 0.0) {
            return Err(BeliefError::InvalidProbability {
                distribution,
                index,
                value,
            });
        }
    }
    let sum: f64 = p.iter().sum();
    if (sum - 1.0).abs() > NORMALISATION_TOLERANCE {
        return Err(BeliefError::NotNormalised {
            distribution,
            sum,
            tolerance: NORMALISATION_TOLERANCE,
        });
    }
    for (o, &value) in out.iter_mut().zip(p) {
        *o = (value / sum).ln();
    }
    Ok(())
}
