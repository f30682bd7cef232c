//! Tests of `beliefsteer::steering::covsteer`.

use beliefsteer::steering::covsteer::*;
use nalgebra::{DMatrix, DVector};

fn scalar(terminal: Terminal, sigma_n: f64) -> CovSteerProblem {
    CovSteerProblem {
        a: DMatrix::from_element(1, 1, 1.2),
        b: DMatrix::from_element(1, 1, 0.5),
        d: DMatrix::from_element(1, 1, 0.3),
        sigma0: DMatrix::from_element(1, 1, 2.0),
        sigma_n: DMatrix::from_element(1, 1, sigma_n),
        mu0: DVector::from_element(1, 1.0),
        mu_n: DVector::from_element(1, -0.5),
        q: DMatrix::from_element(1, 1, 0.7),
        r: DMatrix::from_element(1, 1, 1.5),
        horizon: 1,
        terminal,
    }
}

#[test]
fn triangle_order_matches_clarabel() {
    // The diagonal (j, j) sits at j(j+3)/2 (DEPENDENCIES.md).
    for j in 0..6 {
        assert_eq!(tri(j, j), j * (j + 3) / 2);
    }
    assert_eq!(tri(0, 1), 1);
    assert_eq!(tri(1, 0), 1);
    assert_eq!(tri(0, 2), 3);
    assert_eq!(tri(2, 1), 4);
}

#[test]
fn one_step_scalar_matches_closed_form() {
    // N = 1, n = m = 1: Sigma_1 = (a + b K)^2 s0 + w = sn, so the cheapest |K| gives
    // K s0 = U with b U / sqrt(s0) = sqrt(sn - w) - |a| sqrt(s0), and Y = U^2 / s0.
    let p = scalar(Terminal::Equal, 0.5);
    let (a, b, w, s0, sn, q, r) = (1.2f64, 0.5f64, 0.09f64, 2.0f64, 0.5f64, 0.7, 1.5);
    let y = ((sn - w).sqrt() - a * s0.sqrt()).powi(2) / (b * b);
    let v = (-0.5 - a * 1.0) / b;
    let sol = solve(&p).unwrap();
    assert_eq!(sol.status, "Solved");
    let cov = q * s0 + r * y;
    let mean = q * 1.0 + r * v * v;
    assert!((sol.cost_covariance - cov).abs() < 1e-6 * cov, "{sol:?}");
    assert!((sol.cost_mean - mean).abs() < 1e-6 * mean, "{sol:?}");
    assert!(sol.lossless_gap < 1e-5, "{}", sol.lossless_gap);
    let (_, covs) = propagate(&p, &sol.gains, &sol.feedforward);
    assert!((covs[1][(0, 0)] - sn).abs() < 1e-6);
}

#[test]
fn bound_that_open_loop_meets_costs_nothing_extra() {
    // Open loop reaches a^2 s0 + w = 2.97 <= 4: no feedback needed, Y = 0.
    let sol = solve(&scalar(Terminal::Bound, 4.0)).unwrap();
    assert_eq!(sol.status, "Solved");
    assert!((sol.cost_covariance - 0.7 * 2.0).abs() < 1e-6, "{sol:?}");
}

#[test]
fn validation_names_field_value_and_rule() {
    let mut p = scalar(Terminal::Equal, 0.5);
    p.sigma0 = DMatrix::from_element(1, 1, -1.0);
    let e = p.validate().unwrap_err().to_string();
    assert!(
        e.contains("`sigma0` = [[-1]]") && e.contains("positive definite"),
        "{e}"
    );
    let mut p = scalar(Terminal::Equal, 0.5);
    p.b = DMatrix::zeros(2, 1);
    let e = p.validate().unwrap_err().to_string();
    assert!(
        e.contains("`B` = a 2x1 matrix") && e.contains("n = 1 rows"),
        "{e}"
    );
    let mut p = scalar(Terminal::Equal, 0.5);
    p.horizon = 0;
    assert!(p.validate().unwrap_err().to_string().contains("`horizon`"));
}

#[test]
fn toml_errors_are_one_line_and_name_the_key() {
    let good = "A = [[1.0]]\nB = [[1.0]]\nD = [[0.1]]\nsigma0 = [[1.0]]\nsigma_n = [[0.5]]\n\
                mu0 = [0.0]\nmu_n = [1.0]\nQ = [[1.0]]\nR = [[1.0]]\nhorizon = 3\nterminal = \"bound\"\n";
    let p = CovSteerProblem::from_toml_str(good, "t.toml").unwrap();
    assert_eq!(p.terminal, Terminal::Bound);
    let cases = [
        (good.replace("horizon = 3\n", ""), "`horizon`"),
        (format!("{good}extra = 1\n"), "`extra`"),
        (good.replace("[[0.5]]", "[[0.5, 1.0]]"), "`sigma_n`"),
        (
            good.replace("B = [[1.0]]", "B = [[1.0], [2.0, 3.0]]"),
            "`B`",
        ),
        (good.replace("\"bound\"", "\"loose\""), "terminal"),
        (good.replace("horizon = 3", "horizon = -3"), "`horizon`"),
        (good.replace("A = [[1.0]]", "A = [[1.0"), "not valid TOML"),
    ];
    for (text, needle) in cases {
        let e = CovSteerProblem::from_toml_str(&text, "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.toml: "), "{e}");
        assert!(e.contains(needle), "{needle}: {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
}
