//! Tests of the hierarchical belief: hand-worked updates, invariants under absurd evidence,
//! refusals, zero-probability lock-in, entropy bounds and the hypothetical-update shortcuts.

use beliefsteer::belief::*;
use proptest::prelude::*;

const NEG_INF: f64 = f64::NEG_INFINITY;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

fn assert_all_close(got: &[f64], want: &[f64], tol: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (j, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            close(*g, *w, tol),
            "{what}[{j}] = {g}, want {w} (tol {tol:e})"
        );
    }
}

fn ln_all(l: &[f64]) -> Vec<f64> {
    l.iter().map(|x| x.ln()).collect()
}

/// The example of the module docs and of test 1: pi = (0.5, 0.5), w_0 = (0.5, 0.5),
/// w_1 = (0.8, 0.2).
fn two_by_two(pi: [f64; 2]) -> HierarchicalBelief {
    HierarchicalBelief::from_probabilities(&pi, &[[0.5, 0.5], [0.8, 0.2]]).unwrap()
}

/// l = (0.2, 0.6 | 0.1, 0.4).
fn two_by_two_likelihoods() -> Vec<f64> {
    ln_all(&[0.2, 0.6, 0.1, 0.4])
}

#[test]
fn hand_worked_update_without_forgetting() {
    let mut b = two_by_two([0.5, 0.5]);
    // Entropy before (Eq. 4, natural log):
    //   -sum pi ln pi  = ln 2                                   = 0.693147
    //   H(w_0)         = ln 2                                   = 0.693147
    //   H(w_1)         = -(0.8 ln 0.8 + 0.2 ln 0.2)
    //                  = 0.8 * 0.223144 + 0.2 * 1.609438        = 0.500402
    //   H              = 0.693147 + 0.693147 + 0.500402         = 1.886697
    assert!(close(b.entropy(), 1.886_697, 1e-6), "{}", b.entropy());
    assert!(close(
        b.entropy(),
        2.0 * 2f64.ln() - 0.8 * 0.8f64.ln() - 0.2 * 0.2f64.ln(),
        1e-15
    ));

    let ll = two_by_two_likelihoods();
    let predicted = b.posterior_entropy_after(&ll, 1.0).unwrap();
    let info = b.update(&ll, 1.0).unwrap();
    // Eq. 1: L[0] = 0.5 * 0.2 + 0.5 * 0.6 = 0.1 + 0.3 = 0.4
    //        L[1] = 0.8 * 0.1 + 0.2 * 0.4 = 0.08 + 0.08 = 0.16
    // Z = 0.5 * 0.4 + 0.5 * 0.16 = 0.2 + 0.08 = 0.28
    assert!(close(info.log_evidence, 0.28f64.ln(), 1e-15));
    assert!(close(info.log_evidence, -1.272_966, 1e-6));
    assert_eq!(info.intents_without_evidence, 0);
    // Eq. 2: pi' = (0.2 / 0.28, 0.08 / 0.28) = (5/7, 2/7) = (0.714286, 0.285714)
    assert_all_close(&b.pi(), &[0.714_286, 0.285_714], 1e-6, "pi");
    assert_all_close(&b.pi(), &[5.0 / 7.0, 2.0 / 7.0], 1e-15, "pi");
    // Eq. 3: w_0' = (0.1 / 0.4, 0.3 / 0.4) = (0.25, 0.75); w_1' = (0.08 / 0.16, 0.08 / 0.16)
    assert_all_close(&b.w(0), &[0.25, 0.75], 1e-15, "w_0");
    assert_all_close(&b.w(1), &[0.5, 0.5], 1e-15, "w_1");
    // omega = pi_i w_ik = (5/28, 15/28, 1/7, 1/7).
    assert_all_close(
        &b.omega(),
        &[5.0 / 28.0, 15.0 / 28.0, 1.0 / 7.0, 1.0 / 7.0],
        1e-15,
        "omega",
    );
    // Entropy after:
    //   -sum pi ln pi  = 5/7 ln(7/5) + 2/7 ln(7/2)
    //                  = 0.714286 * 0.336472 + 0.285714 * 1.252763 = 0.598270
    //   H(w_0)         = 0.25 ln 4 + 0.75 ln(4/3)
    //                  = 0.25 * 1.386294 + 0.75 * 0.287682        = 0.562335
    //   H(w_1)         = ln 2                                      = 0.693147
    //   H              = 0.598270 + 0.562335 + 0.693147            = 1.853752
    assert!(close(b.entropy(), 1.853_752, 1e-6), "{}", b.entropy());
    assert!(close(predicted, b.entropy(), 1e-12));
}

#[test]
fn hand_worked_update_with_forgetting() {
    let mut b = two_by_two([0.9, 0.1]);
    // Entropy before: H(0.9, 0.1) = 0.9 * 0.105361 + 0.1 * 2.302585 = 0.325083,
    // plus ln 2 = 0.693147 and H(0.8, 0.2) = 0.500402: H = 1.518633.
    assert!(close(b.entropy(), 1.518_633, 1e-6), "{}", b.entropy());
    let ll = two_by_two_likelihoods();
    let predicted = b.posterior_entropy_after(&ll, 0.95).unwrap();
    let info = b.update(&ll, 0.95).unwrap();
    // Persistence, gamma = 0.95 (uniform share (1 - gamma) / 2 = 0.025):
    //   pi~  = (0.95 * 0.9 + 0.025, 0.95 * 0.1 + 0.025) = (0.88, 0.12)
    //   w_0~ = (0.475 + 0.025, 0.475 + 0.025)          = (0.5, 0.5)
    //   w_1~ = (0.95 * 0.8 + 0.025, 0.95 * 0.2 + 0.025) = (0.785, 0.215)
    // Eq. 1: L[0] = 0.4 (as before); L[1] = 0.785 * 0.1 + 0.215 * 0.4 = 0.0785 + 0.086 = 0.1645
    // Z = 0.88 * 0.4 + 0.12 * 0.1645 = 0.352 + 0.01974 = 0.37174
    assert!(close(info.log_evidence, 0.37174f64.ln(), 1e-14));
    // Eq. 2: pi' = (0.352 / 0.37174, 0.01974 / 0.37174) = (0.946898, 0.053102)
    assert_all_close(&b.pi(), &[0.946_898, 0.053_102], 1e-6, "pi");
    assert_all_close(&b.pi(), &[0.352 / 0.37174, 0.01974 / 0.37174], 1e-14, "pi");
    // Eq. 3: w_0' = (0.25, 0.75); w_1' = (0.0785 / 0.1645, 0.086 / 0.1645) = (0.477204, 0.522796)
    assert_all_close(&b.w(0), &[0.25, 0.75], 1e-14, "w_0");
    assert_all_close(&b.w(1), &[0.477_204, 0.522_796], 1e-6, "w_1");
    assert_all_close(&b.w(1), &[0.0785 / 0.1645, 0.086 / 0.1645], 1e-14, "w_1");
    // Entropy after: H(pi') = 0.946898 * 0.054564 + 0.053102 * 2.935541 = 0.207548,
    // H(w_0') = 0.562335, H(w_1') = 0.477204 * 0.739811 + 0.522796 * 0.648564 = 0.692107:
    // H = 1.461991.
    assert!(close(b.entropy(), 1.461_991, 1e-6), "{}", b.entropy());
    assert!(close(predicted, b.entropy(), 1e-12));
}

#[test]
fn uneven_shape_with_a_zero_likelihood_mode() {
    // Shape [1, 3]: pi = (0.5, 0.5), w_0 = (1), w_1 = (0.2, 0.3, 0.5); l = (0.5 | 1, 0, 0.2).
    let mut b =
        HierarchicalBelief::from_probabilities(&[0.5, 0.5], &[vec![1.0], vec![0.2, 0.3, 0.5]])
            .unwrap();
    assert_eq!(b.shape(), &[1, 3]);
    assert_eq!(b.num_modes(), 4);
    let ll = [0.5f64.ln(), 0.0, NEG_INF, 0.2f64.ln()];
    let info = b.update(&ll, 1.0).unwrap();
    // L = (0.5, 0.2 * 1 + 0.3 * 0 + 0.5 * 0.2 = 0.3); Z = 0.25 + 0.15 = 0.4.
    assert!(close(info.log_evidence, 0.4f64.ln(), 1e-15));
    // pi' = (0.25 / 0.4, 0.15 / 0.4) = (0.625, 0.375); w_1' = (0.2, 0, 0.1) / 0.3.
    assert_all_close(&b.pi(), &[0.625, 0.375], 1e-15, "pi");
    assert_all_close(&b.w(0), &[1.0], 0.0, "w_0");
    assert_all_close(&b.w(1), &[2.0 / 3.0, 0.0, 1.0 / 3.0], 1e-15, "w_1");
    // The zero-likelihood mode is exactly zero, in log space too.
    assert_eq!(b.log_w(1)[1], NEG_INF);
    assert_eq!(b.mode_weight(1, 1), 0.0);
    assert!(close(b.mode_probability(1, 2), 0.375 / 3.0, 1e-15));
}

#[test]
fn extreme_log_likelihoods_act_only_through_their_differences() {
    // Adding a constant to every log-likelihood (multiplying every likelihood) changes
    // nothing but log Z: likelihoods of 1e-400 (log -921.03) and log-likelihoods of +-1e6 give
    // the same posterior as the unshifted ones.
    let prior = HierarchicalBelief::from_probabilities(
        &[0.2, 0.5, 0.3],
        &[vec![0.1, 0.9], vec![1.0], vec![0.3, 0.3, 0.4]],
    )
    .unwrap();
    let base = [-1.0, -2.5, -0.3, -4.0, 0.0, -1.5];
    let mut reference = prior.clone();
    let ref_info = reference.update(&base, 1.0).unwrap();
    for shift in [-400.0 * 10f64.ln(), -920.0, 1e6, -1e6] {
        let ll: Vec<f64> = base.iter().map(|l| l + shift).collect();
        let mut b = prior.clone();
        let info = b.update(&ll, 1.0).unwrap();
        // Log-likelihoods near 1e6 carry absolute rounding ~1e-10, hence the tolerance.
        assert_all_close(&b.pi(), &reference.pi(), 1e-9, "pi");
        for i in 0..3 {
            assert_all_close(&b.w(i), &reference.w(i), 1e-9, "w");
        }
        assert!(
            close(
                info.log_evidence,
                ref_info.log_evidence + shift,
                1e-9 * shift.abs()
            ),
            "log Z {} vs {} + {shift}",
            info.log_evidence,
            ref_info.log_evidence
        );
    }
    // A gap of 1e6 between modes drives the losing mode's weight to (an underflowed) zero, but
    // everything stays finite and normalised.
    let mut b = prior.clone();
    b.update(&[0.0, -1e6, 0.0, -1e6, 1e6, -1e6], 1.0).unwrap();
    assert_all_close(&b.w(0), &[1.0, 0.0], 0.0, "w_0");
    assert_all_close(&b.w(2), &[0.0, 1.0, 0.0], 0.0, "w_2");
    assert_all_close(&b.pi(), &[0.0, 0.0, 1.0], 0.0, "pi");
    assert!(b.log_pi().iter().all(|l| !l.is_nan()));
    assert_eq!(b.entropy(), 0.0);
}

#[test]
fn nan_and_infinite_log_likelihoods_are_refused_and_change_nothing() {
    let original = HierarchicalBelief::from_probabilities(
        &[0.3, 0.7],
        &[vec![0.5, 0.25, 0.25], vec![0.6, 0.4]],
    )
    .unwrap();
    let mut b = original.clone();
    let mut out = HierarchicalBelief::uniform(&[2, 2]).unwrap();

    let nan = [-1.0, -2.0, -3.0, f64::NAN, -1.0];
    let err = b.update(&nan, 0.95).unwrap_err();
    assert_eq!(
        err,
        BeliefError::NanLikelihood {
            mode: 3,
            intent: 1,
            k: 0
        }
    );
    assert!(
        err.to_string().contains("mode 3 (intent 1, mode 0) is NaN"),
        "{err}"
    );
    assert_eq!(b, original);
    assert!(b.posterior_entropy_after(&nan, 1.0).is_err());
    assert!(original.posterior_into(&nan, 1.0, &mut out).is_err());
    assert_eq!(out, original, "a refused posterior_into leaves out = prior");

    let inf = [-1.0, f64::INFINITY, -3.0, -1.0, -1.0];
    let err = b.update(&inf, 1.0).unwrap_err();
    assert_eq!(
        err,
        BeliefError::InfiniteLikelihood {
            mode: 1,
            intent: 0,
            k: 1
        }
    );
    assert!(err.to_string().contains("mode 1"), "{err}");
    assert_eq!(b, original);

    // The first bad entry is named; NaN after +inf reports the +inf.
    let both = [-1.0, -1.0, f64::INFINITY, f64::NAN, -1.0];
    assert!(matches!(
        b.update(&both, 1.0),
        Err(BeliefError::InfiniteLikelihood { mode: 2, .. })
    ));

    // Wrong length and bad gamma are refused too.
    assert_eq!(
        b.update(&[0.0; 4], 1.0),
        Err(BeliefError::LikelihoodCount {
            expected: 5,
            got: 4
        })
    );
    for gamma in [f64::NAN, -0.1, 1.0 + 1e-12, f64::INFINITY] {
        assert!(matches!(
            b.update(&[0.0; 5], gamma),
            Err(BeliefError::InvalidGamma { .. })
        ));
        assert!(b.posterior_entropy_after(&[0.0; 5], gamma).is_err());
        assert!(b.forget(gamma).is_err());
    }
    assert_eq!(b, original);
}

#[test]
fn zero_evidence_is_refused_and_changes_nothing() {
    let original =
        HierarchicalBelief::from_probabilities(&[0.4, 0.6], &[vec![0.5, 0.5], vec![1.0, 0.0]])
            .unwrap();
    for gamma in [1.0, 0.95] {
        let mut b = original.clone();
        assert_eq!(
            b.update(&[NEG_INF; 4], gamma),
            Err(BeliefError::ZeroEvidence)
        );
        assert_eq!(b, original);
        assert_eq!(
            b.posterior_entropy_after(&[NEG_INF; 4], gamma),
            Err(BeliefError::ZeroEvidence)
        );
    }
    // Not every mode has zero likelihood, but every mode of nonzero weight does: intent 0's
    // modes are impossible, and intent 1's only possible mode (w_10 = 1) is too, so Z = 0.
    let mut b = original.clone();
    let ll = [NEG_INF, NEG_INF, NEG_INF, 0.0];
    assert_eq!(b.update(&ll, 1.0), Err(BeliefError::ZeroEvidence));
    assert_eq!(b, original);
    // With forgetting, w_11 gets mass (1 - gamma) / 2 back, so the same evidence is fine.
    let info = b.update(&ll, 0.95).unwrap();
    assert_eq!(info.intents_without_evidence, 1);
    assert_all_close(&b.pi(), &[0.0, 1.0], 0.0, "pi");
    assert_all_close(&b.w(1), &[0.0, 1.0], 0.0, "w_1");
}

#[test]
fn an_intent_without_evidence_gets_zero_and_keeps_its_modes() {
    let original =
        HierarchicalBelief::from_probabilities(&[0.5, 0.5], &[vec![0.7, 0.3], vec![0.5, 0.5]])
            .unwrap();
    let ll = [NEG_INF, NEG_INF, 0.1f64.ln(), 0.3f64.ln()];
    let mut b = original.clone();
    let info = b.update(&ll, 1.0).unwrap();
    assert_eq!(info.intents_without_evidence, 1);
    // Z = 0.5 * (0.5 * 0.1 + 0.5 * 0.3) = 0.1.
    assert!(close(info.log_evidence, 0.1f64.ln(), 1e-15));
    assert_eq!(b.pi(), vec![0.0, 1.0]);
    assert_eq!(b.log_w(0), original.log_w(0), "w_0 kept bit for bit");
    assert_all_close(&b.w(1), &[0.25, 0.75], 1e-15, "w_1");

    // With forgetting, w_0 keeps its persisted prior (0.95 * (0.7, 0.3) + 0.025).
    let mut b = original.clone();
    b.update(&ll, 0.95).unwrap();
    assert_eq!(b.pi()[0], 0.0);
    assert_all_close(&b.w(0), &[0.69, 0.31], 1e-15, "w_0");
}

#[test]
fn exact_zero_is_permanent_without_forgetting_and_recovers_with_it() {
    let start =
        HierarchicalBelief::from_probabilities(&[0.0, 1.0], &[[0.5, 0.5], [0.5, 0.5]]).unwrap();
    // Every observation favours intent 0 by a likelihood ratio of e^5 ~ 148.
    let ll = [0.0, 0.0, -5.0, -5.0];

    let mut b = start.clone();
    for _ in 0..200 {
        b.update(&ll, 1.0).unwrap();
        assert_eq!(b.pi()[0], 0.0);
        assert_eq!(b.log_pi()[0], NEG_INF);
    }
    assert_eq!(b.pi()[1], 1.0);

    let mut b = start.clone();
    b.update(&ll, 0.95).unwrap();
    // pi~ = (0.025, 0.975); 0.975 e^-5 = 0.975 * 0.006738 = 0.006570, so
    // pi_0' = 0.025 / (0.025 + 0.006570) = 0.791904.
    let want = 0.025 / (0.025 + 0.975 * (-5f64).exp());
    assert!(close(b.pi()[0], want, 1e-14), "{}", b.pi()[0]);
    assert!(close(want, 0.791_904, 1e-6));
    assert!(b.pi()[0] > 0.5);
    for _ in 0..50 {
        b.update(&ll, 0.95).unwrap();
    }
    assert!(b.pi()[0] > 0.99, "{}", b.pi()[0]);
    assert_eq!(b.most_likely_intent(), 0);
}

#[test]
fn entropy_of_uniform_is_maximal_and_of_one_hot_is_zero() {
    for shape in [
        vec![1],
        vec![3],
        vec![3, 3, 3],
        vec![1, 2, 5],
        vec![4, 1],
        vec![7; 9],
    ] {
        let b = HierarchicalBelief::uniform(&shape).unwrap();
        let want = (shape.len() as f64).ln() + shape.iter().map(|&k| (k as f64).ln()).sum::<f64>();
        assert!(
            close(b.entropy(), want, 1e-12),
            "{shape:?}: {}",
            b.entropy()
        );
        assert!(close(b.max_entropy(), want, 1e-12));
        let n = shape.len() as f64;
        assert_all_close(&b.pi(), &vec![1.0 / n; shape.len()], 1e-15, "pi");
        for (i, &k) in shape.iter().enumerate() {
            assert_all_close(&b.w(i), &vec![1.0 / k as f64; k], 1e-15, "w");
        }
    }
    // 3 x 3 (the paper's shape): H = ln 3 + 3 ln 3 = 4 ln 3 = 4.394449.
    let b = HierarchicalBelief::uniform(&[3, 3, 3]).unwrap();
    assert!(close(b.entropy(), 4.394_449, 1e-6));

    let one_hot = HierarchicalBelief::from_probabilities(
        &[0.0, 1.0, 0.0],
        &[vec![1.0, 0.0], vec![0.0, 0.0, 1.0], vec![1.0]],
    )
    .unwrap();
    assert_eq!(one_hot.entropy(), 0.0);
    // Eq. 4's mode term is not weighted by pi: an impossible intent's uncertain modes still
    // count in full (ln 2 here).
    let unweighted =
        HierarchicalBelief::from_probabilities(&[1.0, 0.0], &[vec![1.0], vec![0.5, 0.5]]).unwrap();
    assert!(close(unweighted.entropy(), 2f64.ln(), 1e-15));
}

#[test]
fn posterior_shortcuts_agree_with_update() {
    let b = HierarchicalBelief::from_probabilities(
        &[0.2, 0.3, 0.5],
        &[vec![0.1, 0.2, 0.7], vec![0.5, 0.5], vec![0.25; 4]],
    )
    .unwrap();
    let ll = [-0.5, -3.0, -1.0, -920.0, -2.0, 0.1, -0.2, NEG_INF, -7.0];
    for gamma in [1.0, 0.95, 0.5, 0.0] {
        let mut updated = b.clone();
        let info = updated.update(&ll, gamma).unwrap();
        let predicted = b.posterior_entropy_after(&ll, gamma).unwrap();
        assert!(close(predicted, updated.entropy(), 1e-12));
        // posterior_into is update, bit for bit, and reuses a differently shaped out.
        let mut out = HierarchicalBelief::uniform(&[1]).unwrap();
        assert_eq!(b.posterior_into(&ll, gamma, &mut out), Ok(info));
        assert_eq!(out, updated);
        // Hoisting the persistence step changes no bit.
        let hoisted = b.forgotten(gamma).unwrap();
        assert_eq!(hoisted.posterior_entropy_after(&ll, 1.0), Ok(predicted));
        let mut h = hoisted.clone();
        assert_eq!(h.update(&ll, 1.0), Ok(info));
        assert_eq!(h, updated);
    }
    // gamma = 1 is the identity; gamma = 0 is the uniform prior.
    assert_eq!(b.forgotten(1.0).unwrap(), b);
    let u = b.forgotten(0.0).unwrap();
    assert_all_close(&u.pi(), &[1.0 / 3.0; 3], 1e-15, "pi");
    assert!(close(u.entropy(), u.max_entropy(), 1e-12));
}

#[test]
fn large_beliefs_take_the_heap_path_and_agree() {
    // 130 modes in one intent, and 3 x 50: beyond the stack scratch.
    for shape in [vec![130], vec![50, 50, 50]] {
        let mut b = HierarchicalBelief::uniform(&shape).unwrap();
        let n = b.num_modes();
        for step in 0..5 {
            let ll: Vec<f64> = (0..n)
                .map(|j| -(((j * 7 + step * 13) % 17) as f64) * 3.0)
                .collect();
            let predicted = b.posterior_entropy_after(&ll, 0.95).unwrap();
            b.update(&ll, 0.95).unwrap();
            assert!(close(predicted, b.entropy(), 1e-12));
            assert!(close(b.pi().iter().sum::<f64>(), 1.0, 1e-12));
        }
    }
}

#[test]
fn explicit_probabilities_are_validated() {
    use Distribution::{Intents, Modes};
    let err =
        HierarchicalBelief::from_probabilities(&[0.5, 0.5], &[vec![1.0], vec![0.6, 0.5, -0.1]])
            .unwrap_err();
    assert_eq!(
        err,
        BeliefError::InvalidProbability {
            distribution: Modes { intent: 1 },
            index: 2,
            value: -0.1
        }
    );
    assert_eq!(
        err.to_string(),
        "w[1][2] = -0.1 is not a probability (must be finite and >= 0)"
    );
    let err =
        HierarchicalBelief::from_probabilities(&[0.5, f64::NAN], &[[1.0], [1.0]]).unwrap_err();
    assert!(matches!(
        err,
        BeliefError::InvalidProbability {
            distribution: Intents,
            index: 1,
            ..
        }
    ));
    assert!(HierarchicalBelief::from_probabilities(&[1.0], &[[f64::INFINITY]]).is_err());
    let err = HierarchicalBelief::from_probabilities(&[0.5, 0.6], &[[1.0], [1.0]]).unwrap_err();
    assert_eq!(
        err,
        BeliefError::NotNormalised {
            distribution: Intents,
            sum: 1.1,
            tolerance: 1e-9
        }
    );
    assert!(err.to_string().starts_with("pi sums to 1.1"), "{err}");
    let err = HierarchicalBelief::from_probabilities(&[1.0], &[[0.5, 0.5 - 2e-9]]).unwrap_err();
    assert!(matches!(
        err,
        BeliefError::NotNormalised {
            distribution: Modes { intent: 0 },
            ..
        }
    ));
    // Within tolerance is accepted and renormalised.
    let b = HierarchicalBelief::from_probabilities(&[1.0], &[[0.5, 0.5 + 5e-10]]).unwrap();
    assert!(close(b.w(0).iter().sum::<f64>(), 1.0, 1e-15));
    // Shapes.
    assert_eq!(
        HierarchicalBelief::uniform(&[]),
        Err(BeliefError::NoIntents)
    );
    assert_eq!(
        HierarchicalBelief::uniform(&[2, 0, 1]),
        Err(BeliefError::NoModes { intent: 1 })
    );
    assert_eq!(
        HierarchicalBelief::from_probabilities(&[1.0], &[[1.0], [1.0]]),
        Err(BeliefError::IntentCountMismatch {
            pi_len: 1,
            w_len: 2
        })
    );
    let no_modes: [&[f64]; 1] = [&[]];
    assert_eq!(
        HierarchicalBelief::from_probabilities(&[1.0], &no_modes),
        Err(BeliefError::NoModes { intent: 0 })
    );
}

#[test]
fn indexing_and_accessors() {
    let b = HierarchicalBelief::from_probabilities(
        &[0.25, 0.75],
        &[vec![0.5, 0.5], vec![0.1, 0.2, 0.7]],
    )
    .unwrap();
    assert_eq!(b.num_intents(), 2);
    assert_eq!(b.num_modes(), 5);
    for m in 0..5 {
        let (i, k) = b.mode_of(m);
        assert_eq!(b.mode_index(i, k), m);
    }
    assert_eq!(b.mode_of(2), (1, 0));
    assert_eq!(b.mode_index(1, 2), 4);
    let mut pi = [0.0; 2];
    b.pi_into(&mut pi);
    assert_all_close(&pi, &[0.25, 0.75], 1e-15, "pi");
    let mut w = [0.0; 3];
    b.w_into(1, &mut w);
    assert_all_close(&w, &[0.1, 0.2, 0.7], 1e-15, "w_1");
    let omega = b.omega();
    assert_all_close(&omega, &[0.125, 0.125, 0.075, 0.15, 0.525], 1e-15, "omega");
    assert!(close(b.mode_probability(1, 2), 0.525, 1e-15));
    assert!(close(b.intent_probability(1), 0.75, 1e-15));
    assert_eq!(b.most_likely_intent(), 1);
    assert_eq!(b.log_w_flat().len(), 5);
}

// ---- Properties -------------------------------------------------------------------------

/// Finite log-likelihoods, absurd ones included.
fn finite_log_likelihood() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -1e6..1e6f64,
        3 => -50.0..5.0f64,
        // Likelihoods of 1e-400 and thereabouts.
        2 => -1000.0..-900.0f64,
        1 => Just(0.0),
        1 => prop::sample::select(vec![f64::MAX, f64::MIN, 1e300, -1e300, -1e6, 1e6]),
    ]
}

/// Log-likelihoods that may also be -inf (zero likelihood).
fn log_likelihood_or_zero() -> impl Strategy<Value = f64> {
    prop_oneof![6 => finite_log_likelihood(), 1 => Just(NEG_INF)]
}

fn gamma() -> impl Strategy<Value = f64> {
    prop_oneof![
        1 => Just(1.0),
        1 => Just(0.0),
        1 => Just(0.95),
        3 => 0.0..=1.0f64,
    ]
}

/// A prior of random shape (1..=5 intents of 1..=5 modes), uniform or with random (possibly
/// zero) entries.
fn prior() -> impl Strategy<Value = HierarchicalBelief> {
    let entry = prop_oneof![1 => Just(0.0), 3 => 0.0..1.0f64];
    prop::collection::vec(prop::collection::vec(entry, 1..=5), 1..=5).prop_flat_map(|raw_w| {
        let n_intents = raw_w.len();
        let entry = prop_oneof![1 => Just(0.0), 3 => 0.0..1.0f64];
        (
            Just(raw_w),
            prop::collection::vec(entry, n_intents),
            any::<bool>(),
        )
            .prop_map(|(raw_w, raw_pi, uniform)| {
                if uniform {
                    let shape: Vec<usize> = raw_w.iter().map(Vec::len).collect();
                    return HierarchicalBelief::uniform(&shape).unwrap();
                }
                let normalise = |v: &[f64]| {
                    let s: f64 = v.iter().sum();
                    if s > 0.0 {
                        v.iter().map(|x| x / s).collect()
                    } else {
                        let mut one = vec![0.0; v.len()];
                        one[0] = 1.0;
                        one
                    }
                };
                let pi: Vec<f64> = normalise(&raw_pi);
                let w: Vec<Vec<f64>> = raw_w.iter().map(|v| normalise(v)).collect();
                HierarchicalBelief::from_probabilities(&pi, &w).unwrap()
            })
    })
}

fn check_distribution(p: &[f64], what: &str) -> Result<(), TestCaseError> {
    for &x in p {
        prop_assert!(x.is_finite() && x >= 0.0, "{what} has {x}: {p:?}");
    }
    let s: f64 = p.iter().sum();
    prop_assert!((s - 1.0).abs() <= 1e-9, "{what} sums to {s}: {p:?}");
    Ok(())
}

fn check_belief(b: &HierarchicalBelief) -> Result<(), TestCaseError> {
    check_distribution(&b.pi(), "pi")?;
    for i in 0..b.num_intents() {
        check_distribution(&b.w(i), &format!("w[{i}]"))?;
    }
    for &l in b.log_pi().iter().chain(b.log_w_flat()) {
        prop_assert!(!l.is_nan() && l <= 0.0, "log value {l}");
    }
    let h = b.entropy();
    let h_max =
        (b.num_intents() as f64).ln() + b.shape().iter().map(|&k| (k as f64).ln()).sum::<f64>();
    prop_assert!(
        h.is_finite() && h >= 0.0 && h <= h_max + 1e-12,
        "entropy {h} outside [0, {h_max}]"
    );
    check_distribution(&b.omega(), "omega")?;
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn finite_evidence_keeps_the_belief_a_belief(
        b0 in prior(),
        gamma in gamma(),
        steps in prop::collection::vec(prop::collection::vec(finite_log_likelihood(), 25), 1..12),
    ) {
        let mut b = b0;
        check_belief(&b)?;
        let n = b.num_modes();
        for step in &steps {
            let ll = &step[..n];
            let predicted = b.posterior_entropy_after(ll, gamma);
            // Finite log-likelihoods always leave some evidence (Z > 0).
            let info = b.update(ll, gamma);
            prop_assert!(info.is_ok(), "{info:?}");
            prop_assert!(info.unwrap().log_evidence.is_finite());
            check_belief(&b)?;
            let predicted = predicted.unwrap();
            prop_assert!((predicted - b.entropy()).abs() <= 1e-12,
                "predicted {predicted} vs {}", b.entropy());
        }
    }

    #[test]
    fn zero_likelihoods_keep_the_belief_a_belief_or_change_nothing(
        b0 in prior(),
        gamma in gamma(),
        steps in prop::collection::vec(prop::collection::vec(log_likelihood_or_zero(), 25), 1..12),
    ) {
        let mut b = b0;
        let n = b.num_modes();
        for step in &steps {
            let ll = &step[..n];
            let before = b.clone();
            let predicted = b.posterior_entropy_after(ll, gamma);
            let mut out = HierarchicalBelief::uniform(&[1]).unwrap();
            let into = before.posterior_into(ll, gamma, &mut out);
            match b.update(ll, gamma) {
                Ok(info) => {
                    prop_assert!(info.log_evidence.is_finite());
                    prop_assert!(info.intents_without_evidence < b.num_intents());
                    check_belief(&b)?;
                    let predicted = predicted.unwrap();
                    prop_assert!((predicted - b.entropy()).abs() <= 1e-12);
                    prop_assert_eq!(into, Ok(info));
                    prop_assert_eq!(&out, &b);
                }
                Err(e) => {
                    prop_assert_eq!(&e, &BeliefError::ZeroEvidence);
                    prop_assert_eq!(&b, &before);
                    prop_assert_eq!(predicted, Err(BeliefError::ZeroEvidence));
                    prop_assert_eq!(into, Err(BeliefError::ZeroEvidence));
                    prop_assert_eq!(&out, &before);
                }
            }
        }
    }
}
