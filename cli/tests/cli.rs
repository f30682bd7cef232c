//! The command line: outputs, and bad input gets one line naming the field, the value and what
//! is allowed, with exit code 2 (never a panic).

use std::path::Path;
use std::process::{Command, Output};

fn beliefsteer(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_beliefsteer"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("the binary runs")
}

/// Exit code 2 and a single-line message on stderr containing every `needle`.
fn assert_usage_error(out: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "expected {n:?} in {err:?}");
    }
}

fn assert_one_line(out: &Output) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err:?}");
}

/// The paper's merge file with `from` replaced by `to`, written into `dir`.
fn edited(dir: &Path, from: &str, to: &str) -> String {
    let text = beliefsteer::scenario::ScenarioKind::MERGE.builtin_text();
    assert!(text.contains(from), "{from}");
    let path = dir.join("edited.toml");
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    path.display().to_string()
}

#[test]
fn run_writes_trace_metrics_and_figure() {
    let dir = tempfile::tempdir().unwrap();
    let out = beliefsteer(
        &[
            "run",
            "--scenario",
            "intersection",
            "--planner",
            "idm",
            "--seed",
            "3",
            "--trial",
            "2",
            "--out",
            "o",
        ],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let o = dir.path().join("o");
    let csv = std::fs::read_to_string(o.join("intersection-idm-s3-t2.trace.csv")).unwrap();
    let metrics: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(o.join("intersection-idm-s3-t2.metrics.json")).unwrap(),
    )
    .unwrap();
    let png = std::fs::read(o.join("intersection-idm-s3-t2.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    // One CSV row per step plus the header and the final state.
    let steps = metrics["metrics"]["steps"].as_u64().unwrap() as usize;
    assert_eq!(csv.lines().count(), steps + 2);
    assert_eq!(metrics["seed"], 3);
    assert_eq!(metrics["trial"], 2);
    assert_eq!(metrics["scenario"], "intersection");
    // No temporary files are left behind.
    for e in std::fs::read_dir(&o).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        assert!(!name.starts_with('.'), "{name}");
    }
}

#[test]
fn no_arguments_runs_the_default_merge() {
    let dir = tempfile::tempdir().unwrap();
    let out = beliefsteer(&[], dir.path());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.starts_with("merge · ours · seed 0 trial 0"),
        "{stdout}"
    );
    assert!(
        dir.path()
            .join("results/run/merge-ours-s0-t0.trace.csv")
            .exists()
    );
}

#[test]
fn a_config_file_replaces_the_builtin_scenario() {
    let dir = tempfile::tempdir().unwrap();
    // A longer ramp and no traffic: still a valid merge.
    let text = beliefsteer::scenario::ScenarioKind::MERGE
        .builtin_text()
        .replace("ramp_end = 90.0", "ramp_end = 150.0")
        .replace("count = 2", "count = 0");
    std::fs::write(dir.path().join("m.toml"), text).unwrap();
    let out = beliefsteer(
        &[
            "run",
            "--config",
            "m.toml",
            "--planner",
            "idm",
            "--out",
            "o",
            "--no-plot",
        ],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(dir.path().join("o/merge-idm-s0-t0.trace.csv")).unwrap();
    // Only the interacting human: no h1 columns.
    assert!(csv.lines().next().unwrap().contains("h0_s") && !csv.contains("h1_s"));
    // --scenario contradicting the file is refused.
    let out = beliefsteer(
        &["run", "--config", "m.toml", "--scenario", "intersection"],
        dir.path(),
    );
    assert_usage_error(&out, &["--scenario intersection", "m.toml", "merge"]);
}

#[test]
fn a_file_that_is_not_toml() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("bad.toml"),
        "scenario = \"merge\"\n[sim\ndt = 0.1\n",
    )
    .unwrap();
    let out = beliefsteer(&["run", "--config", "bad.toml"], dir.path());
    assert_usage_error(&out, &["bad.toml", "not valid TOML", "line 2"]);
    assert_one_line(&out);
}

#[test]
fn a_missing_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = beliefsteer(&["run", "--config", "nope.toml"], dir.path());
    assert_usage_error(&out, &["nope.toml", "cannot read"]);
}

#[test]
fn an_unknown_field() {
    let dir = tempfile::tempdir().unwrap();
    let f = edited(dir.path(), "dt = 0.1", "dt = 0.1\ndtt = 0.2");
    let out = beliefsteer(&["run", "--config", &f], dir.path());
    assert_usage_error(&out, &["sim.dtt", "unknown field", "expected one of"]);
    assert_one_line(&out);
}

#[test]
fn a_missing_field() {
    let dir = tempfile::tempdir().unwrap();
    let f = edited(dir.path(), "ramp_end = 90.0", "");
    let out = beliefsteer(&["run", "--config", &f], dir.path());
    assert_usage_error(&out, &["road", "missing field `ramp_end`"]);
    assert_one_line(&out);
}

#[test]
fn a_value_of_the_wrong_type() {
    let dir = tempfile::tempdir().unwrap();
    let f = edited(dir.path(), "count = 2", "count = \"two\"");
    let out = beliefsteer(&["run", "--config", &f], dir.path());
    assert_usage_error(&out, &["traffic.count", "two"]);
}

#[test]
fn a_negative_speed_range() {
    let dir = tempfile::tempdir().unwrap();
    let f = edited(
        dir.path(),
        "ego_speed = [7.0, 10.0]",
        "ego_speed = [-7.0, 10.0]",
    );
    let out = beliefsteer(&["run", "--config", &f], dir.path());
    assert_usage_error(
        &out,
        &["initial.ego_speed", "[-7, 10]", "0 <= low <= high <= 20"],
    );
    assert_one_line(&out);
}

#[test]
fn an_empty_range() {
    let dir = tempfile::tempdir().unwrap();
    let f = edited(
        dir.path(),
        "human_speed = [8.0, 12.0]",
        "human_speed = [12.0, 8.0]",
    );
    let out = beliefsteer(&["run", "--config", &f], dir.path());
    assert_usage_error(&out, &["initial.human_speed", "[12, 8]", "empty range"]);
    let f = edited(dir.path(), "human_speed = [8.0, 12.0]", "human_speed = []");
    let out = beliefsteer(&["run", "--config", &f], dir.path());
    assert_usage_error(&out, &["initial.human_speed", "two numbers", "0 number(s)"]);
}

#[test]
fn a_non_positive_dt() {
    let dir = tempfile::tempdir().unwrap();
    for bad in ["dt = 0.0", "dt = -0.1"] {
        let f = edited(dir.path(), "dt = 0.1", bad);
        let out = beliefsteer(&["run", "--config", &f], dir.path());
        assert_usage_error(&out, &["sim.dt", "must be in (0, 1] s"]);
        assert_one_line(&out);
    }
}

#[test]
fn inconsistent_risk_thresholds() {
    let dir = tempfile::tempdir().unwrap();
    let f = edited(dir.path(), "risk_upper = 0.85", "risk_upper = 0.2");
    let out = beliefsteer(&["run", "--config", &f], dir.path());
    assert_usage_error(
        &out,
        &[
            "human.aggressive.risk_upper",
            "0.2",
            "at least human.aggressive.risk_lower (0.3)",
        ],
    );
    assert_one_line(&out);
    // A plan step that does not divide the belief interval (0.25 s).
    let f = edited(dir.path(), "plan_step = 0.05", "plan_step = 0.1");
    let out = beliefsteer(&["run", "--config", &f], dir.path());
    assert_usage_error(
        &out,
        &["human.plan_step", "0.1", "divide the belief interval"],
    );
    assert_one_line(&out);
    // A memory that is not a whole number of steps.
    let f = edited(dir.path(), "memory = 2.0", "memory = 2.05");
    let out = beliefsteer(&["run", "--config", &f], dir.path());
    assert_usage_error(
        &out,
        &["human.memory", "2.05", "whole number of sim.dt (0.1 s)"],
    );
    assert_one_line(&out);
}

#[test]
fn an_unknown_scenario_in_a_file_and_on_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let f = edited(
        dir.path(),
        "scenario = \"merge\"",
        "scenario = \"roundabout\"",
    );
    let out = beliefsteer(&["run", "--config", &f], dir.path());
    assert_usage_error(
        &out,
        &["scenario", "roundabout", "\"merge\", \"intersection\""],
    );
    let out = beliefsteer(&["run", "--scenario", "roundabout"], dir.path());
    assert_usage_error(&out, &["roundabout", "merge", "intersection"]);
}

#[test]
fn an_unknown_planner() {
    let dir = tempfile::tempdir().unwrap();
    let out = beliefsteer(&["run", "--planner", "magic"], dir.path());
    assert_usage_error(&out, &["magic", "idm"]);
}

/// `bench planner` times several planners on several scenarios in one run, one row each (a
/// planner with QPs once per QP solver asked for), with each median as a ratio to the first
/// planner's on the same scenario and solver, and to the same planner's with the first solver;
/// an unknown planner or solver in a list is a usage error naming it.
#[test]
fn bench_planner_times_planners_side_by_side() {
    let dir = tempfile::tempdir().unwrap();
    let out = beliefsteer(
        &[
            "bench",
            "planner",
            "--planner",
            "ap-ih,idm",
            "--scenario",
            "merge,intersection",
            "--episodes",
            "1",
            "--repeats",
            "1",
            "--backend",
            "cpu",
            "--qp-solver",
            "dense,clarabel",
        ],
        dir.path(),
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    let rows: Vec<Vec<&str>> = text
        .lines()
        .filter(|l| l.starts_with("| merge |") || l.starts_with("| intersection |"))
        .map(|l| l.trim_matches('|').split('|').map(str::trim).collect())
        .collect();
    let order: Vec<(&str, &str, &str)> = rows.iter().map(|r| (r[0], r[1], r[2])).collect();
    assert_eq!(
        order,
        [
            ("merge", "ap-ih", "dense"),
            ("merge", "ap-ih", "clarabel"),
            ("merge", "idm", "-"),
            ("intersection", "ap-ih", "dense"),
            ("intersection", "ap-ih", "clarabel"),
            ("intersection", "idm", "-"),
        ],
        "{text}"
    );
    // The table rounds to 0.01: a ratio is that of the unrounded medians. With both printed
    // medians m and b off by at most h = 0.005, the true ratio lies within
    // h (1 + m/b) / (b - h) of m/b (the worst case is (m + h)/(b - h)), and the printed ratio
    // within h of the true one; the bound grows with the ratio, as a slow planner's ratio to
    // a fast one's step does.
    let close = |ratio: &str, median: f64, base: f64| {
        let ratio: f64 = ratio.parse().unwrap();
        let h = 0.005;
        let r = median / base;
        // A base printed as 0.00 bounds nothing.
        base <= h || (ratio - r).abs() <= h + h * (1.0 + r) / (base - h) + 1e-9
    };
    let median = |r: &[&str]| -> f64 { r[5].parse().unwrap() };
    for r in &rows {
        // The first planner's row of the same scenario and solver (idm's: the first solver's).
        let solver = if r[2] == "-" { "dense" } else { r[2] };
        let base = rows
            .iter()
            .find(|b| b[0] == r[0] && b[2] == solver)
            .unwrap();
        assert!(close(r[11], median(r), median(base)), "{r:?}");
        if r[1] == "ap-ih" {
            assert_eq!(r[11], "1.00", "{r:?}");
            let dense = rows
                .iter()
                .find(|b| b[0] == r[0] && b[1] == r[1] && b[2] == "dense")
                .unwrap();
            assert!(close(r[12], median(r), median(dense)), "{r:?}");
        } else {
            // idm has no evaluator, no QP and no solver to compare.
            assert_eq!((r[8], r[9], r[12]), ("-", "-", "-"), "{r:?}");
        }
    }
    let bad = beliefsteer(&["bench", "planner", "--planner", "ours,magic"], dir.path());
    assert_usage_error(&bad, &["magic"]);
    let bad = beliefsteer(
        &["bench", "planner", "--qp-solver", "dense,osqp"],
        dir.path(),
    );
    assert_usage_error(&bad, &["osqp"]);
}

/// `bench episodes` times the reproduction's planners and a sweep's points through the runner on
/// their first trials, and projects each to its full size at the measured rate; a sweep file
/// that does not exist is refused, naming it, before anything is timed.
#[test]
fn bench_episodes_projects_reproduce_and_sweep_to_full_size() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("tiny.toml"),
        "name = \"tiny\"\nscenarios = [\"merge\"]\nplanners = [\"cc-mpc\"]\ntrials = 30\nseed = 7\n\n[grid]\n\"planner.cc-mpc.eps\" = [0.05, 0.1]\n",
    )
    .unwrap();
    let json = dir.path().join("episodes.json");
    let out = beliefsteer(
        &[
            "bench",
            "episodes",
            "--trials",
            "2",
            "--planners",
            "idm,ap-ih",
            "--sweep",
            "tiny.toml",
            "--json",
            json.to_str().unwrap(),
        ],
        dir.path(),
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let rows = doc["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "{doc}");
    // (run, shape, episodes timed, full episodes): 2 planners x 2 scenarios at 500 trials, and
    // 2 points x 1 scenario x 1 planner at the sweep's 30.
    let expected = [
        ("reproduce", "2 planners x 2 scenarios", 8, 2000),
        ("sweep tiny", "2 points x 1 scenarios x 1 planners", 4, 60),
    ];
    for (r, (run, shape, episodes, full)) in rows.iter().zip(expected) {
        assert_eq!(r["run"], run, "{r}");
        assert_eq!(r["shape"], shape, "{r}");
        assert_eq!(r["episodes"], episodes, "{r}");
        assert_eq!(r["full_episodes"], full, "{r}");
        let (secs, rate, projected) = (
            r["seconds"].as_f64().unwrap(),
            r["episodes_per_second"].as_f64().unwrap(),
            r["projected_seconds"].as_f64().unwrap(),
        );
        assert!(secs > 0.0, "{r}");
        assert!(
            (rate * secs - f64::from(episodes)).abs() < 1e-6 * f64::from(episodes),
            "{r}"
        );
        assert!(
            (projected * rate - f64::from(full)).abs() < 1e-6 * f64::from(full),
            "{r}"
        );
    }
    assert_eq!(
        text.lines()
            .filter(|l| l.starts_with("| reproduce |") || l.starts_with("| sweep tiny |"))
            .count(),
        2,
        "{text}"
    );
    let missing = beliefsteer(
        &["bench", "episodes", "--sweep", "nowhere.toml"],
        dir.path(),
    );
    let err = String::from_utf8_lossy(&missing.stderr);
    assert!(
        !missing.status.success() && err.contains("nowhere.toml"),
        "{err}"
    );
    assert!(
        !err.contains("panicked") && !err.contains("episodes,"),
        "{err}"
    );
}

#[test]
fn an_output_directory_that_cannot_be_written() {
    let dir = tempfile::tempdir().unwrap();
    // A regular file where the directory should be.
    std::fs::write(dir.path().join("taken"), "x").unwrap();
    let out = beliefsteer(&["run", "--out", "taken/sub"], dir.path());
    assert_usage_error(&out, &["cannot create output directory", "taken/sub"]);
    assert_one_line(&out);
    assert_eq!(
        std::fs::read_to_string(dir.path().join("taken")).unwrap(),
        "x"
    );
}

#[test]
fn every_subcommand_explains_its_options() {
    let dir = tempfile::tempdir().unwrap();
    for args in [
        &["--help"][..],
        &["run", "--help"],
        &["bench", "--help"],
        &["bench", "world", "--help"],
        &["bench", "planner", "--help"],
        &["bench", "evaluator", "--help"],
        &["bench", "episodes", "--help"],
        &["gpu-info", "--help"],
        &["confusion", "--help"],
        &["fit-policy", "--help"],
        &["covsteer", "--help"],
    ] {
        let out = beliefsteer(args, dir.path());
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("Usage:"), "{text}");
    }
    let out = beliefsteer(&["run", "--help"], dir.path());
    let text = String::from_utf8_lossy(&out.stdout);
    for opt in [
        "--planner-config",
        "--scenario",
        "--config",
        "--planner",
        "--seed",
        "--trial",
        "--out",
        "--no-plot",
        "--backend",
    ] {
        assert!(text.contains(opt), "{opt} missing from run --help");
    }
}

#[test]
fn a_planner_config_file_is_read_and_checked() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("p.toml"),
        "[ours]\nsamples = 20\nsqp_iterations = 1\n",
    )
    .unwrap();
    let out = beliefsteer(
        &[
            "run",
            "--planner",
            "ours",
            "--planner-config",
            "p.toml",
            "--trial",
            "2",
            "--out",
            "o",
            "--no-plot",
        ],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(dir.path().join("o/merge-ours-s0-t2.trace.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for col in [
        "pi_aggressive",
        ",w_cooperative_",
        "entropy",
        "expected_entropy",
        ",cvar_neutral_",
        "slack_max",
        "qp_failures",
        "effort",
    ] {
        assert!(header.contains(col), "{col} missing from {header}");
    }
    std::fs::write(dir.path().join("bad.toml"), "[ours]\nalpha = 1.5\n").unwrap();
    let out = beliefsteer(
        &["run", "--planner", "ours", "--planner-config", "bad.toml"],
        dir.path(),
    );
    assert_usage_error(&out, &["bad.toml", "ours.alpha", "1.5", "(0, 1)"]);
    assert_one_line(&out);
}

/// The binary with environment variables set. `XDG_RUNTIME_DIR` points at `cwd`: the graphics
/// drivers that wgpu loads print a complaint on stderr when it is unset, which is not ours.
fn beliefsteer_env(args: &[&str], cwd: &Path, env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_beliefsteer"));
    c.args(args).current_dir(cwd).env("XDG_RUNTIME_DIR", cwd);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("the binary runs")
}

#[test]
fn backend_wgpu_without_an_adapter_is_a_usage_error() {
    let dir = tempfile::tempdir().unwrap();
    let none = [("WGPU_ADAPTER_NAME", "no-such-adapter")];
    for args in [
        &["run", "--backend", "wgpu", "--no-plot", "--out", "o"][..],
        &["bench", "planner", "--backend", "wgpu", "--episodes", "1"],
        &[
            "bench",
            "evaluator",
            "--backend",
            "wgpu",
            "--samples",
            "100",
        ],
    ] {
        let out = beliefsteer_env(args, dir.path(), &none);
        assert_usage_error(
            &out,
            &["backend `wgpu`", "no-such-adapter", "--backend cpu"],
        );
        assert_one_line(&out);
        assert!(out.stdout.is_empty(), "{args:?}");
    }
    // The planner file's key asks for it just as the flag does; the flag overrides the key.
    std::fs::write(dir.path().join("p.toml"), "backend = \"wgpu\"\n").unwrap();
    let out = beliefsteer_env(
        &[
            "run",
            "--planner-config",
            "p.toml",
            "--no-plot",
            "--out",
            "o",
        ],
        dir.path(),
        &none,
    );
    assert_usage_error(&out, &["backend `wgpu`", "no-such-adapter"]);
    assert_one_line(&out);
    let out = beliefsteer_env(
        &[
            "run",
            "--planner",
            "idm",
            "--planner-config",
            "p.toml",
            "--backend",
            "cpu",
            "--no-plot",
            "--out",
            "o",
        ],
        dir.path(),
        &none,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn an_unknown_backend_is_a_usage_error() {
    let dir = tempfile::tempdir().unwrap();
    for args in [
        &["run", "--backend", "bogus"][..],
        &["bench", "evaluator", "--backend", "bogus"],
    ] {
        let out = beliefsteer(args, dir.path());
        assert_usage_error(&out, &["bogus", "auto", "cpu", "wgpu"]);
    }
    std::fs::write(dir.path().join("p.toml"), "backend = \"bogus\"\n").unwrap();
    let out = beliefsteer(&["run", "--planner-config", "p.toml"], dir.path());
    assert_usage_error(&out, &["p.toml", "backend", "bogus", "auto"]);
    assert_one_line(&out);
}

#[test]
fn gpu_info_lists_the_adapters() {
    let dir = tempfile::tempdir().unwrap();
    let out = beliefsteer_env(&["gpu-info", "--json"], dir.path(), &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let adapters = doc["adapters"].as_array().expect("an array of adapters");
    for a in adapters {
        for key in [
            "index",
            "name",
            "device_type",
            "backend",
            "hardware",
            "compute",
        ] {
            assert!(a.get(key).is_some(), "{key} missing from {a}");
        }
    }
    assert!(["cpu", "wgpu"].contains(&doc["auto"]["backend"].as_str().unwrap()));
    assert!(["wgpu", "none"].contains(&doc["wgpu"]["backend"].as_str().unwrap()));
    // No adapter at all is no error for gpu-info; it says so.
    let none = [("WGPU_ADAPTER_NAME", "no-such-adapter")];
    let out = beliefsteer_env(&["gpu-info", "--json"], dir.path(), &none);
    assert!(out.status.success());
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(doc["adapters"].as_array().map(Vec::len), Some(0));
    assert_eq!(doc["auto"]["backend"], "cpu");
    assert_eq!(doc["wgpu"]["backend"], "none");
    assert_eq!(doc["env"]["WGPU_ADAPTER_NAME"], "no-such-adapter");
    let out = beliefsteer_env(&["gpu-info"], dir.path(), &none);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("no wgpu adapters"), "{text}");
    assert!(text.contains("--backend auto: cpu"), "{text}");
    assert!(text.contains("--backend wgpu: none"), "{text}");
}

#[test]
fn bench_evaluator_reports_sample_steps_per_second() {
    let dir = tempfile::tempdir().unwrap();
    let out = beliefsteer_env(
        &[
            "bench",
            "evaluator",
            "--samples",
            "100",
            "--requests",
            "9",
            "--repeats",
            "1",
            "--backend",
            "cpu",
            "--json",
        ],
        dir.path(),
        &[],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = doc["rows"].as_array().unwrap();
    // `--backend cpu`: the fast evaluator's rows and the reference's, fresh and cached draws.
    let mut kinds: Vec<(&str, &str)> = rows
        .iter()
        .map(|r| (r["backend"].as_str().unwrap(), r["draws"].as_str().unwrap()))
        .collect();
    kinds.sort_unstable();
    kinds.dedup();
    assert_eq!(
        kinds,
        [
            ("cpu", "cached"),
            ("cpu", "fresh"),
            ("reference", "cached"),
            ("reference", "fresh")
        ]
    );
    for r in rows {
        let ratio = r["ratio_vs_reference"].as_f64().unwrap();
        if r["backend"] == "reference" {
            assert_eq!(ratio, 1.0, "{r}");
        } else {
            assert!(ratio > 0.0 && ratio.is_finite(), "{r}");
        }
        assert_eq!(
            (r["samples"].as_u64(), r["requests"].as_u64()),
            (Some(100), Some(9))
        );
        let rate = r["sample_steps_per_second"].as_f64().unwrap();
        assert!(rate > 0.0 && rate.is_finite(), "{r}");
        assert!(r["ms_per_batch"].as_f64().unwrap() > 0.0, "{r}");
    }
    // A tiny budget skips everything but the first cell, and says so.
    let out = beliefsteer_env(
        &[
            "bench",
            "evaluator",
            "--samples",
            "100",
            "--requests",
            "9,900",
            "--repeats",
            "1",
            "--backend",
            "cpu",
            "--budget-s",
            "0.000001",
        ],
        dir.path(),
        &[],
    );
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("skipped: over budget"), "{text}");
    for (args, needles) in [
        (&["--samples", "0"][..], &["--samples 0", "[1, 524288]"][..]),
        (&["--requests", "0"], &["--requests 0"]),
        (&["--repeats", "0"], &["--repeats 0"]),
        (&["--budget-s", "0"], &["--budget-s 0"]),
    ] {
        let mut a = vec!["bench", "evaluator", "--backend", "cpu"];
        a.extend_from_slice(args);
        let out = beliefsteer(&a, dir.path());
        assert_usage_error(&out, needles);
        assert_one_line(&out);
    }
}

#[test]
fn fit_modes_writes_a_library_with_its_provenance_and_refuses_reserved_seeds() {
    let dir = tempfile::tempdir().unwrap();
    for (args, needle) in [
        (
            vec!["fit-modes", "--train-seed", "0"],
            "--train-seed 0: that is the tuning seed",
        ),
        (
            vec!["fit-modes", "--held-out-seed", "2026"],
            "--held-out-seed 2026: that is the evaluation seed",
        ),
        (
            vec!["fit-modes", "--train-seed", "5", "--held-out-seed", "5"],
            "must differ from --train-seed",
        ),
        (
            vec!["fit-modes", "--episodes", "1"],
            "--episodes 1: must be at least 2",
        ),
        (
            vec!["probe-response", "--episodes", "0"],
            "--episodes 0: must be at least 1",
        ),
    ] {
        let out = beliefsteer(&args, dir.path());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    let out = beliefsteer(
        &[
            "fit-modes",
            "--episodes",
            "3",
            "--rounds",
            "1",
            "--em-iterations",
            "1",
            "--out",
            "lib/fitted.toml",
        ],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("| all | all | 18 |"), "{table}");
    let text = std::fs::read_to_string(dir.path().join("lib/fitted.toml")).unwrap();
    assert!(text.contains("[provenance]"), "{text}");
    assert!(
        text.contains("command = \"beliefsteer fit-modes --episodes 3 --rounds 1 --em-iterations 1 --out lib/fitted.toml\""),
        "{text}"
    );
    // The written library is a planner file's `modes`.
    std::fs::write(dir.path().join("p.toml"), "modes = \"lib/fitted.toml\"\n").unwrap();
    let out = beliefsteer(
        &[
            "run",
            "--planner",
            "ours",
            "--planner-config",
            "p.toml",
            "--backend",
            "cpu",
            "--out",
            "o",
            "--no-plot",
        ],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn fit_policy_writes_a_library_that_confusion_reads_and_refuses_bad_options() {
    let dir = tempfile::tempdir().unwrap();
    for (args, needle) in [
        (
            vec!["fit-policy", "--train-seed", "2026"],
            "--train-seed 2026: that is the evaluation seed",
        ),
        (
            vec!["fit-policy", "--episodes", "1"],
            "--episodes 1: must be at least 2",
        ),
        (
            vec!["fit-policy", "--accel-sd", "0"],
            "--accel-sd 0: must be in (0, 10] m/s^2",
        ),
        (
            vec!["fit-policy", "--outlier-share", "1"],
            "--outlier-share 1: must be in [0, 1)",
        ),
    ] {
        let out = beliefsteer(&args, dir.path());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    let out = beliefsteer(
        &["fit-policy", "--episodes", "2", "--out", "lib/policy.toml"],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(
        table.contains("| intersection | cooperative | 2 |"),
        "{table}"
    );
    let text = std::fs::read_to_string(dir.path().join("lib/policy.toml")).unwrap();
    assert!(
        text.contains("command = \"beliefsteer fit-policy --episodes 2 --out lib/policy.toml\""),
        "{text}"
    );
    let out = beliefsteer(
        &[
            "confusion",
            "--scenario",
            "intersection",
            "--episodes",
            "2",
            "--policy",
            "lib/policy.toml",
        ],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let md = String::from_utf8_lossy(&out.stdout);
    assert!(md.contains("intersection · mode library"), "{md}");
    assert!(
        md.contains("intersection · policy belief (shadow drivers)"),
        "{md}"
    );
    // A file that is not a policy library is refused with its field.
    std::fs::write(
        dir.path().join("bad.toml"),
        text.replace("outlier_share = 0.05", "outlier_share = -1.0"),
    )
    .unwrap();
    let out = beliefsteer(&["confusion", "--policy", "bad.toml"], dir.path());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("outlier_share"), "{err}");
}

#[test]
fn fit_modes_refuses_seeds_its_file_cannot_hold() {
    let dir = tempfile::tempdir().unwrap();
    let out = beliefsteer(
        &["fit-modes", "--train-seed", "9223372036854775808"],
        dir.path(),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--train-seed 9223372036854775808: must be at most 9223372036854775807"),
        "{err}"
    );
}

/// `gpu-check` without an adapter, or naming one that does not exist, is a usage error that says
/// what to do; it writes no JSON.
#[test]
fn gpu_check_without_an_adapter_is_a_usage_error() {
    let dir = tempfile::tempdir().unwrap();
    let none = [("WGPU_ADAPTER_NAME", "no-such-adapter")];
    let out = beliefsteer_env(&["gpu-check", "--json", "c.json"], dir.path(), &none);
    assert_usage_error(&out, &["no wgpu adapter that computes", "gpu-info"]);
    assert_one_line(&out);
    let out = beliefsteer_env(
        &["gpu-check", "--adapter", "99", "--json", "c.json"],
        dir.path(),
        &[],
    );
    assert_usage_error(&out, &["--adapter 99", "no such adapter"]);
    assert_one_line(&out);
    assert!(!dir.path().join("c.json").exists());
}

#[test]
fn a_planner_in_a_scenario_its_policy_library_lacks_is_noted_and_runs_on_the_mode_library() {
    let dir = tempfile::tempdir().unwrap();
    let note = |out: &Output| -> String {
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        err.lines()
            .filter(|l| l.starts_with("note: "))
            .collect::<Vec<_>>()
            .join("\n")
    };
    // The shipped policy library has the paper's two scenarios, not the symmetric merge.
    let args = [
        "run",
        "--scenario",
        "cei-merge",
        "--planner",
        "ours",
        "--out",
        "o",
    ];
    let n = note(&beliefsteer(&args, dir.path()));
    for needle in [
        "note: the shipped planner file: the policy library (intents = \"policy\") has no types for scenario \"cei-merge\" (it has merge, intersection)",
        "ours weights its intents there by the mode library's own update",
    ] {
        assert!(n.contains(needle), "expected {needle:?} in {n:?}");
    }
    assert_eq!(n.lines().count(), 1, "{n}");
    // Nothing to say where the library has the scenario, or for a planner without a belief.
    for args in [
        [
            "run",
            "--scenario",
            "merge",
            "--planner",
            "ours",
            "--out",
            "o",
        ],
        [
            "run",
            "--scenario",
            "cei-merge",
            "--planner",
            "cei",
            "--out",
            "o",
        ],
    ] {
        assert_eq!(note(&beliefsteer(&args, dir.path())), "", "{args:?}");
    }
    // A sweep point names its file and point.
    std::fs::write(
        dir.path().join("s.toml"),
        "name = \"s\"\nscenarios = [\"intersection\"]\nplanners = [\"ap-ih\"]\ntrials = 1\n\
         planner_config = \"only_merge.toml\"\n[grid]\n\"planner.ap-ih.gamma\" = [0.9]\n",
    )
    .unwrap();
    let mut merge_only = beliefsteer::belief::policy::PolicyLibrary::builtin();
    merge_only.scenarios.retain(|s| s.name == "merge");
    std::fs::write(
        dir.path().join("merge_only_policy.toml"),
        merge_only.to_toml("only the merge"),
    )
    .unwrap();
    std::fs::write(
        dir.path().join("only_merge.toml"),
        "intents = \"merge_only_policy.toml\"\n",
    )
    .unwrap();
    let n = note(&beliefsteer(
        &["sweep", "s.toml", "--out", "so"],
        dir.path(),
    ));
    assert!(
        n.contains("note: s.toml (point p000): the policy library (intents = \"merge_only_policy.toml\") has no types for scenario \"intersection\" (it has merge): ap-ih weights"),
        "{n}"
    );
}
