//! Feedback covariance steering (`beliefsteer::steering::covsteer`): agreement with an
//! independent cvxpy formulation (`analysis/reference/covsteer_cvxpy.py`, recorded in
//! `analysis/reference/covsteer_reference.json`), the closed-loop behaviour of the recovered
//! policy, the lossless relaxation and infeasible problems (the `covsteer` command is tested in
//! `cli/tests/covsteer_cli.rs`).
//!
//! Tolerances. Both sides stop an interior-point method at relative duality gaps of 1e-8
//! (ours, clarabel's defaults) and 1e-10 (the reference), so their optimal costs should agree to
//! about 1e-8 relative; SCS, a different algorithm, agrees with the reference to 1e-5 or better
//! on every recorded problem. The cost check uses 1e-4 relative: four orders of magnitude above
//! the solvers' accuracy, so that it does not flake across BLAS builds or platforms, and still
//! far below any modelling mistake (a missing factor of 2 on a cross term, a wrong triangle
//! scaling or a dropped term moves the cost by percent). The measured worst case is printed.

use beliefsteer::steering::covsteer::{CovSteerProblem, Terminal, propagate, solve};
use nalgebra::{DMatrix, DVector};
use serde_json::Value;
use std::path::PathBuf;

const COST_RTOL: f64 = 1e-4;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn reference() -> Value {
    let path = root().join("analysis/reference/covsteer_reference.json");
    let text = std::fs::read_to_string(&path).expect("the reference file is committed");
    serde_json::from_str(&text).expect("valid JSON")
}

/// The problem of a reference record, written as a problem file and read back with
/// `from_toml_str` (so the file reader is exercised on every problem too).
fn problem_of(record: &Value) -> CovSteerProblem {
    let text = toml::to_string(&record["problem"]).expect("a TOML table");
    let name = record["name"].as_str().unwrap();
    CovSteerProblem::from_toml_str(&text, name).unwrap_or_else(|e| panic!("{e}"))
}

fn matrix(v: &Value) -> DMatrix<f64> {
    let rows: Vec<Vec<f64>> = serde_json::from_value(v.clone()).unwrap();
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    DMatrix::from_row_slice(rows.len(), rows[0].len(), &flat)
}

fn example(name: &str) -> CovSteerProblem {
    CovSteerProblem::from_path(&root().join("experiments/covsteer").join(name))
        .unwrap_or_else(|e| panic!("{e}"))
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

fn min_eig(m: &DMatrix<f64>) -> f64 {
    ((m + m.transpose()) * 0.5).symmetric_eigenvalues().min()
}

#[test]
fn costs_match_the_cvxpy_reference() {
    let doc = reference();
    let records = doc["problems"].as_array().unwrap();
    assert!(records.len() >= 20, "{} records", records.len());
    let (mut worst, mut worst_name) = (0.0f64, String::new());
    let mut worst_terminal = 0.0f64;
    let mut compared = 0;
    let mut infeasible = Vec::new();
    for rec in records {
        let name = rec["name"].as_str().unwrap();
        let sol = solve(&problem_of(rec)).unwrap();
        if !rec["feasible"].as_bool().unwrap() {
            assert_ne!(
                sol.status, "Solved",
                "{name}: cvxpy says {} / {}, we say Solved",
                rec["status_mean"], rec["status_covariance"]
            );
            infeasible.push(format!("{name}: {}", sol.status));
            continue;
        }
        assert_eq!(sol.status, "Solved", "{name}");
        let reference = rec["cost"].as_f64().unwrap();
        let e = rel(sol.cost, reference);
        assert!(
            e <= COST_RTOL,
            "{name}: cost {} vs cvxpy {reference} (rel {e:e})",
            sol.cost
        );
        for part in ["cost_mean", "cost_covariance"] {
            let ours = if part == "cost_mean" {
                sol.cost_mean
            } else {
                sol.cost_covariance
            };
            let theirs = rec[part].as_f64().unwrap();
            assert!(
                (ours - theirs).abs() <= COST_RTOL * reference.abs().max(1.0),
                "{name}: {part} {ours} vs {theirs}"
            );
        }
        if let Some(cf) = rec.get("closed_form_cost").and_then(Value::as_f64) {
            assert!(
                rel(sol.cost, cf) < 1e-6,
                "{name}: {} vs closed form {cf}",
                sol.cost
            );
        }
        let sn_ref = matrix(&rec["terminal_covariance"]);
        let sn = sol.covariances.last().unwrap();
        let te = (sn - &sn_ref).norm() / sn_ref.norm();
        assert!(te < 1e-3, "{name}: terminal covariance differs by {te:e}");
        worst_terminal = worst_terminal.max(te);
        if e > worst {
            (worst, worst_name) = (e, name.to_string());
        }
        compared += 1;
    }
    assert!(compared >= 20, "only {compared} feasible problems compared");
    assert!(infeasible.len() >= 2, "{infeasible:?}");
    println!("not solvable per cvxpy, and not solved here: {infeasible:?}");
    println!(
        "{compared} problems: max relative cost error vs cvxpy {worst:.2e} ({worst_name}), max relative terminal covariance difference {worst_terminal:.2e}"
    );
}

/// Every feasible reference problem and both examples: the recovered gains, propagated in
/// closed loop, reach the terminal target; the mean reaches mu_n; the relaxation is lossless.
#[test]
fn recovered_policy_reaches_the_targets_and_the_relaxation_is_lossless() {
    let doc = reference();
    let mut problems: Vec<(String, CovSteerProblem)> = doc["problems"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["feasible"].as_bool().unwrap())
        .map(|r| (r["name"].as_str().unwrap().to_string(), problem_of(r)))
        .collect();
    for f in ["double_integrator.toml", "car_following_bound.toml"] {
        problems.push((f.to_string(), example(f)));
    }
    let mut worst_gap = 0.0f64;
    for (name, p) in &problems {
        let sol = solve(p).unwrap();
        assert_eq!(sol.status, "Solved", "{name}");
        let nh = p.horizon;
        assert_eq!(sol.gains.len(), nh);
        assert_eq!(sol.feedforward.len(), nh);
        assert_eq!(sol.means.len(), nh + 1);
        assert_eq!(sol.covariances.len(), nh + 1);
        assert_eq!(sol.gains[0].shape(), (p.m(), p.n()));

        // Lossless: Y_k = U_k Sigma_k^{-1} U_k^T, checked here from the raw blocks.
        for k in 0..nh {
            let sk = &sol.covariances[k];
            let uk = &sol.cross_covariances[k];
            let yk = &sol.input_covariances[k];
            let implied = uk * sk.clone().try_inverse().unwrap() * uk.transpose();
            let gap = (yk - &implied).norm();
            let scale = sol
                .input_covariances
                .iter()
                .map(|y| y.norm())
                .fold(0.0, f64::max)
                .max(1e-12);
            assert!(gap / scale < 1e-5, "{name}: step {k}: lossless gap {gap:e}");
            // And K_k = U_k Sigma_k^{-1}.
            assert!((&sol.gains[k] * sk - uk).norm() <= 1e-9 * (1.0 + uk.norm()));
        }
        assert!(sol.lossless_gap < 1e-5, "{name}: {}", sol.lossless_gap);
        worst_gap = worst_gap.max(sol.lossless_gap);

        // Closed loop: Sigma_{k+1} = (A + B K_k) Sigma_k (A + B K_k)^T + W.
        let (means, covs) = propagate(p, &sol.gains, &sol.feedforward);
        let scale = p.sigma_n.norm();
        for (k, (ours, sdp)) in covs.iter().zip(&sol.covariances).enumerate() {
            let d = (ours - sdp).norm() / ours.norm();
            assert!(
                d < 1e-5,
                "{name}: step {k}: propagated vs SDP covariance {d:e}"
            );
        }
        let last = &covs[nh];
        match p.terminal {
            Terminal::Equal => {
                let e = (last - &p.sigma_n).norm() / scale;
                assert!(
                    e < 1e-5,
                    "{name}: ||Sigma_N - sigma_n|| / ||sigma_n|| = {e:e}"
                );
            }
            Terminal::Bound => {
                let lo = min_eig(&(&p.sigma_n - last));
                assert!(
                    lo > -1e-6 * scale,
                    "{name}: sigma_n - Sigma_N has eigenvalue {lo:e}"
                );
            }
        }
        let mu_err = (&means[nh] - &p.mu_n).norm();
        assert!(
            mu_err < 1e-6 * (1.0 + p.mu_n.norm()),
            "{name}: mean misses by {mu_err:e}"
        );
        assert!((&sol.means[nh] - &p.mu_n).norm() < 1e-6 * (1.0 + p.mu_n.norm()));
    }
    println!(
        "{} problems: largest lossless gap {worst_gap:.2e}",
        problems.len()
    );
}

/// The double integrator really is steered: the terminal covariance is the tight target, much
/// smaller than open loop would leave it.
#[test]
fn double_integrator_tightens_the_covariance() {
    let p = example("double_integrator.toml");
    let sol = solve(&p).unwrap();
    assert_eq!(sol.status, "Solved");
    let zero_gains = vec![DMatrix::zeros(p.m(), p.n()); p.horizon];
    let (_, open) = propagate(&p, &zero_gains, &sol.feedforward);
    let open_trace = open.last().unwrap().trace();
    let closed_trace = sol.covariances.last().unwrap().trace();
    assert!(
        (closed_trace - p.sigma_n.trace()).abs() < 1e-6,
        "{closed_trace}"
    );
    assert!(
        open_trace > 20.0 * closed_trace,
        "{open_trace} vs {closed_trace}"
    );
}

fn infeasible_b_zero() -> CovSteerProblem {
    let a = DMatrix::from_row_slice(2, 2, &[1.0, 0.1, 0.0, 1.0]);
    // mu_n = A^N mu0 so that only the covariance part is infeasible.
    let mu0 = DVector::from_vec(vec![1.0, 0.5]);
    let mu_n = a.pow(10) * &mu0;
    CovSteerProblem {
        a,
        b: DMatrix::zeros(2, 1),
        d: DMatrix::from_row_slice(2, 1, &[0.0, 0.05]),
        sigma0: DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.5])),
        sigma_n: DMatrix::from_diagonal(&DVector::from_vec(vec![0.05, 0.05])),
        mu0,
        mu_n,
        q: DMatrix::identity(2, 2),
        r: DMatrix::identity(1, 1),
        horizon: 10,
        terminal: Terminal::Equal,
    }
}

#[test]
fn infeasible_problems_report_a_status_and_do_not_panic() {
    // B = 0, equality target below the open-loop covariance.
    let sol = solve(&infeasible_b_zero()).unwrap();
    assert_eq!(sol.status_mean, "Solved");
    assert!(
        sol.status_covariance.contains("Infeasible"),
        "{}",
        sol.status_covariance
    );
    assert_eq!(sol.status, sol.status_covariance);
    assert!(!sol.is_solved());
    assert!(sol.cost.is_nan() && sol.gains.is_empty() && sol.covariances.is_empty());
    assert!(!sol.feedforward.is_empty());
    let json = sol.to_json();
    assert!(json["cost"].is_null());
    assert_eq!(json["status"], sol.status.as_str());

    // The same with an unreachable terminal mean too: both parts fail.
    let mut p = infeasible_b_zero();
    p.mu_n[0] += 1.0;
    let sol = solve(&p).unwrap();
    assert!(
        sol.status_mean.contains("Infeasible"),
        "{}",
        sol.status_mean
    );
    assert_ne!(sol.status, "Solved");

    // A bound below the process noise W (Sigma_N >= W always).
    let mut p = infeasible_b_zero();
    p.b = DMatrix::from_row_slice(2, 1, &[0.005, 0.1]);
    p.d = DMatrix::from_row_slice(2, 1, &[0.0, 0.5]);
    p.sigma_n = DMatrix::from_diagonal(&DVector::from_vec(vec![0.5, 0.1]));
    p.terminal = Terminal::Bound;
    let sol = solve(&p).unwrap();
    assert!(
        sol.status_covariance.contains("Infeasible"),
        "{}",
        sol.status_covariance
    );
}

#[test]
fn invalid_problems_are_errors_naming_the_field() {
    let mut p = infeasible_b_zero();
    p.sigma_n[(0, 1)] = 0.3; // not symmetric
    let e = solve(&p).unwrap_err().to_string();
    assert!(e.contains("`sigma_n`") && e.contains("symmetric"), "{e}");
    let mut p = infeasible_b_zero();
    p.r = DMatrix::zeros(1, 1);
    let e = solve(&p).unwrap_err().to_string();
    assert!(e.contains("`R`") && e.contains("positive definite"), "{e}");
    let mut p = infeasible_b_zero();
    p.q = -DMatrix::identity(2, 2);
    let e = solve(&p).unwrap_err().to_string();
    assert!(e.contains("`Q`") && e.contains("semidefinite"), "{e}");
    let mut p = infeasible_b_zero();
    p.mu0 = DVector::zeros(3);
    let e = solve(&p).unwrap_err().to_string();
    assert!(e.contains("`mu0`") && e.contains("n = 2"), "{e}");
    let mut p = infeasible_b_zero();
    p.d = DMatrix::zeros(3, 1);
    let e = solve(&p).unwrap_err().to_string();
    assert!(e.contains("`D`") && e.contains("3x1"), "{e}");
}
