//! The `covsteer` command: a feedback covariance-steering problem file in, the solution as JSON
//! out; infeasible problems and bad input (the library's side is `tests/covsteer.rs`).

use beliefsteer::steering::covsteer::{CovSteerProblem, solve};
use nalgebra::DMatrix;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The workspace root (the examples live there).
fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("cli/ sits in the workspace")
        .to_path_buf()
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

fn beliefsteer(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_beliefsteer"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("the binary runs")
}

#[test]
fn cli_prints_the_solution_as_json() {
    for file in ["double_integrator.toml", "car_following_bound.toml"] {
        let path = format!("experiments/covsteer/{file}");
        let out = beliefsteer(&["covsteer", &path], &root());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{err}");
        let doc: Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
        for key in [
            "status",
            "cost",
            "cost_mean",
            "cost_covariance",
            "gains",
            "feedforward",
            "covariances",
            "means",
        ] {
            assert!(doc.get(key).is_some(), "{file}: no key {key}");
        }
        assert_eq!(doc["status"], "Solved");
        let p = example(file);
        let gains = doc["gains"].as_array().unwrap();
        assert_eq!(gains.len(), p.horizon);
        assert_eq!(matrix(&gains[0]).shape(), (p.m(), p.n()));
        assert_eq!(doc["covariances"].as_array().unwrap().len(), p.horizon + 1);
        let sol = solve(&p).unwrap();
        assert!(rel(doc["cost"].as_f64().unwrap(), sol.cost) < 1e-12);
    }
}

#[test]
fn cli_help_explains_the_file_format() {
    let out = beliefsteer(&["covsteer", "--help"], &root());
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    for key in [
        "A =",
        "B =",
        "D =",
        "sigma0",
        "sigma_n",
        "mu0",
        "mu_n",
        "Q =",
        "R =",
        "horizon",
        "terminal",
        "\"bound\"",
    ] {
        assert!(help.contains(key), "help lacks {key}: {help}");
    }
}

#[test]
fn cli_infeasible_problem_prints_the_status_and_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("experiments/covsteer/double_integrator.toml"))
        .unwrap();
    // B = 0: nothing can shrink the covariance.
    let start = text.find("B = [").unwrap();
    let end = start + text[start..].find("\n]\n").unwrap() + 2;
    let zero_b = "B = [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]";
    let path = dir.path().join("b0.toml");
    std::fs::write(&path, format!("{}{zero_b}{}", &text[..start], &text[end..])).unwrap();
    let out = beliefsteer(&["covsteer", path.to_str().unwrap()], dir.path());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    let doc: Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert!(
        doc["status"].as_str().unwrap().contains("Infeasible"),
        "{doc}"
    );
}

#[test]
fn cli_bad_input_is_one_line_naming_the_key_and_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read_to_string(root().join("experiments/covsteer/double_integrator.toml"))
        .unwrap();
    let cases: Vec<(String, Vec<&str>)> = vec![
        (
            format!("{good}\nspeed = 3\n"),
            vec!["unknown field `speed`"],
        ),
        (
            good.replace("horizon = 20\n", ""),
            vec!["missing field `horizon`"],
        ),
        (
            good.replace("horizon = 20", "horizon = 2.5"),
            vec!["`horizon`"],
        ),
        (
            good.replace("terminal = \"equal\"", "terminal = \"exact\""),
            vec!["terminal", "exact"],
        ),
        (
            good.replace("mu_n = [16.0, 8.0, 0.0, 0.0]", "mu_n = [16.0, 8.0]"),
            vec!["`mu_n`", "n = 4"],
        ),
        (
            good.replace("R = [\n  [1.0, 0.0],\n  [0.0, 1.0],\n]", "R = [[1.0]]"),
            vec!["`R`", "1x1", "2 x 2"],
        ),
        (
            good.replace("[1.0, 0.2, 0.0, 0.0]", "[-1.0, 0.2, 0.0, 0.0]"),
            vec!["`sigma0`", "positive definite"],
        ),
        (
            good.replace("[0.2, 0.5, 0.0, 0.0]", "[0.2, 0.5, 0.0]"),
            vec!["`sigma0`", "row 2 has 3 entries"],
        ),
        (good.replace("mu0 = [", "mu0 = [[["), vec!["not valid TOML"]),
        (
            good.replace("horizon = 20", "horizon = 0"),
            vec!["`horizon`", "at least 1"],
        ),
    ];
    for (i, (text, needles)) in cases.iter().enumerate() {
        assert_ne!(text, &good, "case {i} edits nothing");
        let path = dir.path().join(format!("bad{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let out = beliefsteer(&["covsteer", path.to_str().unwrap()], dir.path());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "case {i}: {err}");
        assert!(err.starts_with("error: "), "case {i}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "case {i}: {err:?}");
        assert!(!err.contains("panicked"), "case {i}: {err}");
        assert!(out.stdout.is_empty(), "case {i}");
        for n in needles {
            assert!(err.contains(n), "case {i}: expected {n:?} in {err:?}");
        }
    }
    let out = beliefsteer(&["covsteer", "no_such_file.toml"], dir.path());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("no_such_file.toml: cannot read"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err:?}");
}
