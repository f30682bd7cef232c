//! Algorithm 1 exists twice on the CPU: the belief the planner keeps
//! ([`HierarchicalBelief`], f64, with refusals and allocation-free shortcuts) and the generic
//! update over [`Real`] that the lookahead differentiates ([`update_log`], [`entropy_log`],
//! run on dual numbers inside the `E[H]` estimate). They must be one algorithm: this property
//! test runs both on random beliefs, log-likelihoods (impossible modes included) and
//! persistence factors gamma, in f64 and on dual numbers, and compares the posteriors and their
//! entropies (Eq. 4). The WGSL copy is tied to the CPU by the evaluator's parity tests.

use beliefsteer::autodiff::{Dual, Real};
use beliefsteer::belief::HierarchicalBelief;
use beliefsteer::risk::entropy::{entropy_lin, entropy_log, update_lin, update_log};
use proptest::prelude::*;

/// A belief shape (1 to 5 intents of 1 to 5 modes: up to 25 modes, beyond the 16 that
/// `update_lin` keeps on the stack), its intent probabilities and mode weights (some exactly
/// zero), per-mode log-likelihoods (some `-inf`, some far below the others) and gamma (1 half
/// the time).
fn case() -> impl Strategy<Value = (Vec<f64>, Vec<Vec<f64>>, Vec<f64>, f64)> {
    prop::collection::vec(1usize..=5, 1..=5)
        .prop_flat_map(|shape| {
            let n: usize = shape.iter().sum();
            let weights =
                |k: usize| prop::collection::vec(prop_oneof![1 => Just(0.0), 6 => 0.01f64..1.0], k);
            let pi = weights(shape.len());
            let w: Vec<_> = shape.iter().map(|&k| weights(k)).collect();
            let logl = prop::collection::vec(
                prop_oneof![
                    1 => Just(f64::NEG_INFINITY),
                    1 => -900.0f64..-700.0,
                    8 => -12.0f64..3.0,
                ],
                n,
            );
            let gamma = prop_oneof![Just(1.0), 0.5f64..1.0, Just(0.95)];
            (pi, w, logl, gamma)
        })
        .prop_map(|(pi, w, logl, gamma)| {
            // Normalise, with every distribution keeping at least one positive entry.
            let norm = |mut v: Vec<f64>| {
                if v.iter().all(|x| *x == 0.0) {
                    v[0] = 1.0;
                }
                let s: f64 = v.iter().sum();
                v.iter().map(|x| x / s).collect::<Vec<f64>>()
            };
            (norm(pi), w.into_iter().map(norm).collect(), logl, gamma)
        })
}

fn close(a: f64, b: f64) -> bool {
    if a == f64::NEG_INFINITY || b == f64::NEG_INFINITY {
        return a == b || (a.max(b) < -700.0);
    }
    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn the_belief_and_the_differentiable_update_agree(
        (pi, w, logl, gamma) in case()
    ) {
        let prior = HierarchicalBelief::from_probabilities(&pi, &w).unwrap();
        let shape = prior.shape().to_vec();
        let mut belief = prior.clone();
        let reference = belief.update(&logl, gamma);

        // The generic update in f64.
        let mut lp: Vec<f64> = prior.log_pi().to_vec();
        let mut lw: Vec<f64> = prior.log_w_flat().to_vec();
        update_log(&mut lp, &mut lw, &shape, &logl, gamma);

        // And on dual numbers (the lookahead's type): the same values.
        let mut dp: Vec<Dual<2>> = lp_of(&prior).iter().map(|&x| Dual::cst(x)).collect();
        let mut dw: Vec<Dual<2>> = prior.log_w_flat().iter().map(|&x| Dual::cst(x)).collect();
        let dl: Vec<Dual<2>> = logl.iter().map(|&x| Dual::cst(x)).collect();
        update_log(&mut dp, &mut dw, &shape, &dl, gamma);

        match reference {
            Ok(_) => {
                for (i, (a, b)) in belief.log_pi().iter().zip(&lp).enumerate() {
                    prop_assert!(close(*a, *b), "log pi[{i}]: belief {a}, generic {b}");
                    prop_assert!(close(*a, dp[i].val()), "log pi[{i}] on duals");
                }
                for (j, (a, b)) in belief.log_w_flat().iter().zip(&lw).enumerate() {
                    prop_assert!(close(*a, *b), "log w[{j}]: belief {a}, generic {b}");
                    prop_assert!(close(*a, dw[j].val()), "log w[{j}] on duals");
                }
                let h = belief.entropy();
                let hg = entropy_log(&lp, &lw);
                prop_assert!((h - hg).abs() <= 1e-12 * (1.0 + h), "entropy {h} vs {hg}");
                prop_assert!((h - entropy_log(&dp, &dw).val()).abs() <= 1e-12 * (1.0 + h));
                // The lookahead's form on probabilities says the same, in f64 and on duals.
                let mut pp: Vec<f64> = prior.log_pi().iter().map(|x| x.exp()).collect();
                let mut pw: Vec<f64> = prior.log_w_flat().iter().map(|x| x.exp()).collect();
                update_lin(&mut pp, &mut pw, &shape, &logl, gamma);
                let mut qp: Vec<Dual<2>> = pp_of(&prior).iter().map(|&x| Dual::cst(x)).collect();
                let mut qw: Vec<Dual<2>> =
                    prior.log_w_flat().iter().map(|&x| Dual::cst(x.exp())).collect();
                update_lin(&mut qp, &mut qw, &shape, &dl, gamma);
                for (i, a) in belief.log_pi().iter().enumerate() {
                    let (b, c) = (pp[i], qp[i].val());
                    prop_assert!((a.exp() - b).abs() <= 1e-12, "pi[{i}]: belief {}, lin {b}", a.exp());
                    prop_assert!((b - c).abs() <= 1e-14, "pi[{i}] on duals: {b} vs {c}");
                }
                for (j, a) in belief.log_w_flat().iter().enumerate() {
                    let (b, c) = (pw[j], qw[j].val());
                    prop_assert!((a.exp() - b).abs() <= 1e-12, "w[{j}]: belief {}, lin {b}", a.exp());
                    prop_assert!((b - c).abs() <= 1e-14, "w[{j}] on duals: {b} vs {c}");
                }
                let hl = entropy_lin(&pp, &pw);
                prop_assert!((h - hl).abs() <= 1e-11 * (1.0 + h), "entropy {h} vs lin {hl}");
                // The allocation-free shortcut of the E[H] loop says the same.
                let after = prior.posterior_entropy_after(&logl, gamma).unwrap();
                prop_assert!((h - after).abs() <= 1e-12 * (1.0 + h), "shortcut {after} vs {h}");
            }
            Err(_) => {
                // The belief refuses only when no intent of nonzero probability can explain
                // the evidence; the generic update then has no finite intent left either.
                prop_assert!(
                    lp.iter().all(|x| !x.is_finite()),
                    "the belief refused, the generic update gave {lp:?}"
                );
            }
        }
    }
}

fn pp_of(b: &HierarchicalBelief) -> Vec<f64> {
    b.log_pi().iter().map(|x| x.exp()).collect()
}

fn lp_of(b: &HierarchicalBelief) -> Vec<f64> {
    b.log_pi().to_vec()
}

#[test]
fn a_hand_worked_update_is_the_same_in_both() {
    // pi = (0.5, 0.5), w_0 = (0.5, 0.5), w_1 = (0.8, 0.2), l = (0.2, 0.6 | 0.1, 0.4), gamma = 1:
    // L = (0.4, 0.16), Z = 0.28, pi' = (0.2/0.28, 0.08/0.28), w_0' = (0.25, 0.75),
    // w_1' = (0.5, 0.5).
    let b = HierarchicalBelief::from_probabilities(&[0.5, 0.5], &[[0.5, 0.5], [0.8, 0.2]]).unwrap();
    let logl: Vec<f64> = [0.2f64, 0.6, 0.1, 0.4].iter().map(|x| x.ln()).collect();
    let mut lp = b.log_pi().to_vec();
    let mut lw = b.log_w_flat().to_vec();
    update_log(&mut lp, &mut lw, b.shape(), &logl, 1.0);
    let want_pi = [0.2 / 0.28, 0.08 / 0.28];
    let want_w = [0.25, 0.75, 0.5, 0.5];
    for (g, w) in lp.iter().zip(want_pi) {
        assert!((g.exp() - w).abs() < 1e-15, "{} vs {w}", g.exp());
    }
    for (g, w) in lw.iter().zip(want_w) {
        assert!((g.exp() - w).abs() < 1e-15, "{} vs {w}", g.exp());
    }
}
