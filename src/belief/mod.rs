//! The ego's hierarchical belief over the human's intents and motion modes (Algorithm 1, Eq. 4).
//!
//! The human has a latent intent `i in {1..I}` (probabilities `pi_i`), and each intent is
//! realised by one of its modes `k in {1..K_i}` (weights `w_ik`, a distribution within intent
//! `i`); any `I >= 1` and `K_i >= 1` work. [`HierarchicalBelief`] holds `log pi_i` and `log w_ik`.
//!
//! # Algorithm 1 (Hierarchical Belief Update)
//!
//! Given the likelihood `l_ik(t) = p(z(t) | i, k)` of the new observation under every mode:
//!
//! ```text
//! L[i]       = sum_{k=1}^{K_i} w_ik(t) l_ik(t)                      (Eq. 1)
//! Z          = sum_{j=1}^{I} pi_j(t) L[j]
//! pi_i(t+1)  = pi_i(t) L[i] / Z                                      (Eq. 2)
//! w_ik(t+1)  = w_ik(t) l_ik(t) / sum_{j=1}^{K_i} w_ij(t) l_ij(t)     (Eq. 3)
//! ```
//!
//! [`HierarchicalBelief::update`] implements exactly this, with the log-likelihoods
//! `log l_ik` as input, in log space with log-sum-exp so that nothing underflows, overflows or
//! turns NaN:
//!
//! ```text
//! a_ik = log w_ik + log l_ik,     m_i = max_k a_ik,   log L[i] = m_i + ln sum_k exp(a_ik - m_i)
//! b_i  = log pi_i + log L[i],     M   = max_i b_i,    log Z    = M   + ln sum_i exp(b_i - M)
//! log w_ik(t+1) = (a_ik - m_i) - ln sum_k exp(a_ik - m_i)
//! log pi_i(t+1) = (b_i  - M)   - ln sum_i exp(b_i  - M)
//! ```
//!
//! so likelihoods of `1e-400` (log-likelihood `-920`) or log-likelihoods of `+-1e6` are handled
//! exactly as their differences dictate. Zero likelihoods (`log l = -inf`) are allowed:
//!
//! * an intent with `L[i] = 0` (every mode of nonzero weight has zero likelihood) gets
//!   `pi_i(t+1) = 0` exactly; its `w_i` is **kept** as it was (after the persistence step below),
//!   since Eq. 3 is 0/0 there and keeping the prior is the limit of equal vanishing likelihoods;
//! * `Z = 0` (e.g. every mode has zero likelihood) leaves the posterior undefined: the update is
//!   refused with [`BeliefError::ZeroEvidence`] and the belief is unchanged.
//!
//! NaN and `+inf` log-likelihoods are refused with an error naming the mode; a refused update
//! changes nothing. Note that with `gamma = 1` an intent or mode whose probability is exactly 0
//! stays exactly 0 forever, whatever the evidence (Bayes' rule cannot resurrect it).
//!
//! # The persistence factor gamma (our reading)
//!
//! The paper lists `gamma = 0.95` (and `beta = 5`) among its best-performing parameters
//! (Sec. IV-A) without defining them. We read `gamma` as an
//! *intent-persistence* (forgetting) factor applied to the prior before each update, so that the
//! belief can follow a human whose behaviour changes and never locks onto exactly zero:
//!
//! ```text
//! pi_i <- gamma pi_i + (1 - gamma) / I,     w_ik <- gamma w_ik + (1 - gamma) / K_i
//! ```
//!
//! (a mix with the uniform prior, as in a hidden Markov model whose intent and mode are redrawn
//! uniformly with probability `1 - gamma` per step). `gamma = 1` is no forgetting and reproduces
//! Algorithm 1 bit for bit; `gamma = 0` forgets everything before each step. `gamma` must lie in
//! `[0, 1]`. [`HierarchicalBelief::forget`] applies the step alone.
//!
//! # Entropy (Eq. 4)
//!
//! ```text
//! H(pi(t), w(t)) = - sum_{i=1}^{I} pi_i(t) log pi_i(t) - sum_{i=1}^{I} sum_{k=1}^{K_i} w_ik(t) log w_ik(t)   (Eq. 4)
//! ```
//!
//! with the natural log and `0 log 0 = 0`. [`HierarchicalBelief::entropy`] implements it exactly
//! as written: the second term is **not** weighted by `pi_i` (it is not the conditional entropy
//! `sum_i pi_i H(w_i)`), so the mode uncertainty of an intent that is already nearly ruled out
//! still counts in full. `H` lies in `[0, log I + sum_i log K_i]`: the maximum is the uniform
//! belief, zero a one-hot belief.
//!
//! [`HierarchicalBelief::posterior_entropy_after`] gives the entropy after a hypothetical update
//! without changing the belief and without allocating (up to 64 modes): the inner loop of the
//! expected-posterior-entropy estimate of the probing term. [`HierarchicalBelief::posterior_into`]
//! writes a hypothetical posterior into a reusable belief, for multi-step lookahead.
//!
//! ```
//! use beliefsteer::belief::HierarchicalBelief;
//! // Two intents of two modes each, uniform prior; one observation favouring mode (0, 1).
//! let mut b = HierarchicalBelief::uniform(&[2, 2]).unwrap();
//! let ll = [0.2f64.ln(), 0.6f64.ln(), 0.1f64.ln(), 0.4f64.ln()];
//! let predicted = b.posterior_entropy_after(&ll, 1.0).unwrap();
//! let info = b.update(&ll, 1.0).unwrap();
//! assert!((info.log_evidence - 0.325f64.ln()).abs() < 1e-12); // Z = (0.4 + 0.25) / 2
//! assert!((b.entropy() - predicted).abs() < 1e-12);
//! assert!((b.pi()[0] - 0.4 / 0.65).abs() < 1e-12);
//! ```

mod error;
mod hierarchical;
mod tracker;

pub mod fit;
pub mod modes;
pub mod policy;

pub use error::{BeliefError, Distribution};
pub use hierarchical::{HierarchicalBelief, NORMALISATION_TOLERANCE, UpdateInfo};
pub use modes::{Interaction, ModeLibrary};
pub use policy::PolicyBelief;
pub use tracker::{BeliefTracker, TrackerError};
