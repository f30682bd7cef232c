//! Why a belief could not be built or updated.

use std::fmt;

/// Which distribution of a [`HierarchicalBelief`](super::HierarchicalBelief) a value belongs to.
/// Indices are 0-based, as everywhere in the API.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Distribution {
    /// The intent probabilities `pi`.
    Intents,
    /// The mode weights `w_i` of intent `i`.
    Modes {
        /// The intent (0-based).
        intent: usize,
    },
}

impl fmt::Display for Distribution {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Distribution::Intents => write!(f, "pi"),
            Distribution::Modes { intent } => write!(f, "w[{intent}]"),
        }
    }
}

/// Why a belief was rejected or an update refused. A refused update leaves the belief unchanged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BeliefError {
    /// The shape has no intents.
    #[error("a belief needs at least one intent (shape is empty)")]
    NoIntents,
    /// An intent has no modes.
    #[error("intent {intent} has no modes (every intent needs K_i >= 1)")]
    NoModes {
        /// The intent (0-based).
        intent: usize,
    },
    /// `pi` and `w` disagree on the number of intents.
    #[error("pi has {pi_len} entries but w has {w_len} intents")]
    IntentCountMismatch {
        /// Length of `pi`.
        pi_len: usize,
        /// Number of mode-weight vectors.
        w_len: usize,
    },
    /// An entry of a distribution is negative, NaN or infinite.
    #[error("{distribution}[{index}] = {value} is not a probability (must be finite and >= 0)")]
    InvalidProbability {
        /// The distribution holding it.
        distribution: Distribution,
        /// Its index within the distribution (0-based).
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A distribution does not sum to one.
    #[error("{distribution} sums to {sum}, not 1 (tolerance {tolerance:e})")]
    NotNormalised {
        /// The distribution.
        distribution: Distribution,
        /// Its sum.
        sum: f64,
        /// The tolerance allowed.
        tolerance: f64,
    },
    /// The log-likelihood slice has the wrong length.
    #[error("expected {expected} log-likelihoods (one per mode), got {got}")]
    LikelihoodCount {
        /// The belief's number of modes.
        expected: usize,
        /// The slice's length.
        got: usize,
    },
    /// A log-likelihood is NaN.
    #[error("log-likelihood of mode {mode} (intent {intent}, mode {k}) is NaN")]
    NanLikelihood {
        /// Flat mode index (intent-major).
        mode: usize,
        /// Its intent (0-based).
        intent: usize,
        /// Its mode within the intent (0-based).
        k: usize,
    },
    /// A log-likelihood is `+inf` (an infinite likelihood: a degenerate density).
    #[error(
        "log-likelihood of mode {mode} (intent {intent}, mode {k}) is +inf; likelihoods must be finite"
    )]
    InfiniteLikelihood {
        /// Flat mode index (intent-major).
        mode: usize,
        /// Its intent (0-based).
        intent: usize,
        /// Its mode within the intent (0-based).
        k: usize,
    },
    /// The persistence factor is outside `[0, 1]` or NaN.
    #[error("gamma = {gamma} must lie in [0, 1] (1 = no forgetting)")]
    InvalidGamma {
        /// The offending value.
        gamma: f64,
    },
    /// The evidence `Z` is zero: every mode with nonzero prior mass has zero likelihood, so the
    /// posterior (Eq. 2) is 0/0.
    #[error(
        "zero evidence: every mode with nonzero prior probability has zero likelihood (Z = 0), \
         so the posterior is undefined"
    )]
    ZeroEvidence,
}
