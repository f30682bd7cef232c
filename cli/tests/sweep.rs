//! `beliefsteer sweep` and `report`: a sweep killed part-way and resumed, and a sweep split in
//! two shards (in one process after the other, and as a real Slurm job array on a single-node
//! cluster), end with exactly the records and the per-point table of an uninterrupted
//! one-process run; bad sweep files and directories are refused with exit code 2.

use beliefsteer_analysis::polars::prelude::*;
use beliefsteer_analysis::sweeps;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

const SWEEP: &str = r#"
name = "test"
scenarios = ["merge"]
planners = ["ours"]
trials = 3
seed = 5
[grid]
"planner.ours.alpha" = [0.05, 0.2]
"planner.ours.lambda_h" = [0.0, 1.0]
"#;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_beliefsteer")
}

fn beliefsteer(args: &[&str]) -> Output {
    Command::new(bin())
        .args(args)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .expect("the binary runs")
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn sweep_file(dir: &Path) -> PathBuf {
    let f = dir.join("test.toml");
    std::fs::write(&f, SWEEP).unwrap();
    f
}

fn sweep_args<'a>(file: &'a str, out: &'a str) -> Vec<&'a str> {
    vec!["sweep", file, "--out", out, "--backend", "cpu"]
}

/// The records of a sweep directory without the timing columns.
fn records(dir: &Path) -> DataFrame {
    sweeps::scan(dir)
        .unwrap()
        .expect("records")
        .drop_many(["planner_ms_mean", "planner_ms_max"])
}

/// The uninterrupted one-process run (shared by the tests): its directory, records and table.
fn reference() -> &'static (tempfile::TempDir, DataFrame, String) {
    static R: OnceLock<(tempfile::TempDir, DataFrame, String)> = OnceLock::new();
    R.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        let f = sweep_file(d.path());
        let out = d.path().join("whole");
        let o = beliefsteer(&sweep_args(f.to_str().unwrap(), out.to_str().unwrap()));
        ok(&o);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("4 points x 1 scenarios x 1 planners x 3 trials = 12 episodes"));
        assert!(err.contains("12 of this shard's 12 episodes run"), "{err}");
        let r = beliefsteer(&["report", out.to_str().unwrap()]);
        ok(&r);
        let md = String::from_utf8_lossy(&r.stdout).into_owned();
        let csv = std::fs::read_to_string(out.join("report/points.csv")).unwrap();
        // Four points, each with its parameters and 3 episodes.
        assert_eq!(csv.lines().count(), 5, "{csv}");
        // The paired comparison with p000: three points, each on the same 3 trials, and the
        // discordant pairs account for the difference in successes exactly.
        let paired = std::fs::read_to_string(out.join("report/paired.csv")).unwrap();
        assert_eq!(paired.lines().count(), 4, "{paired}");
        let successes = |point: &str| -> i64 {
            let row = csv
                .lines()
                .find(|l| l.starts_with(&format!("merge,ours,{point},")));
            row.unwrap().split(',').nth(6).unwrap().parse().unwrap()
        };
        for line in paired.lines().skip(1) {
            let c: Vec<&str> = line.split(',').collect();
            assert_eq!(c[3], "3", "{line}");
            let (only_this, only_first): (i64, i64) =
                (c[4].parse().unwrap(), c[5].parse().unwrap());
            assert_eq!(
                successes(c[2]) - successes("p000"),
                only_this - only_first,
                "{line}"
            );
        }
        assert!(md.contains("Every point against the first (p000)"), "{md}");
        assert!(
            md.contains("| merge | ours | p001 | 0.05 | 1.0 | 3 |"),
            "{md}"
        );
        let df = records(&out);
        assert_eq!(df.height(), 12);
        let alpha = df
            .column("planner.ours.alpha")
            .unwrap()
            .f64()
            .unwrap()
            .clone();
        let point = df.column("point").unwrap().u32().unwrap().clone();
        for (a, p) in alpha.iter().zip(point.iter()) {
            let want = if p.unwrap() < 2 { 0.05 } else { 0.2 };
            assert_eq!(a, Some(want));
        }
        // Heatmaps over the two keys (success, time, gap), PNG and SVG, and lines.
        for m in ["success", "time", "gap"] {
            for ext in ["png", "svg"] {
                let f = out.join(format!("report/{m}_merge_ours.{ext}"));
                assert!(f.is_file(), "{}", f.display());
                // The dose-response lines against the fastest-varying key beside them.
                let f = out.join(format!("report/{m}_merge_ours_vs_ours.lambda_h.{ext}"));
                assert!(f.is_file(), "{}", f.display());
            }
        }
        (d, df, csv)
    })
}

#[test]
fn a_killed_sweep_resumes_to_the_same_records() {
    let (_, want, want_csv) = reference();
    let d = tempfile::tempdir().unwrap();
    let f = sweep_file(d.path());
    let out = d.path().join("cut");
    let mut child = Command::new(bin())
        .args(sweep_args(f.to_str().unwrap(), out.to_str().unwrap()))
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let parts = out.join("parts/shard-0-of-1");
    let started = Instant::now();
    let mut killed = false;
    while started.elapsed() < Duration::from_secs(300) {
        if let Ok(Some(_)) = child.try_wait() {
            break;
        }
        let committed = std::fs::read_dir(&parts).is_ok_and(|mut d| {
            d.any(|e| e.is_ok_and(|e| e.path().extension().is_some_and(|x| x == "parquet")))
        });
        if committed {
            child.kill().unwrap();
            killed = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.wait();
    assert!(killed, "the sweep ended before a part was committed");
    assert!(!out.join("records").exists(), "killed before consolidating");
    let partial = records(&out).height();
    assert!(
        partial > 0 && partial < 12,
        "{partial} episodes before the kill"
    );
    // The report reads partial results too.
    ok(&beliefsteer(&["report", out.to_str().unwrap()]));
    let o = beliefsteer(&sweep_args(f.to_str().unwrap(), out.to_str().unwrap()));
    ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&format!("{} of this shard's 12 episodes run", 12 - partial)),
        "{err}"
    );
    assert!(records(&out).equals_missing(want));
    ok(&beliefsteer(&["report", out.to_str().unwrap()]));
    assert_eq!(
        &std::fs::read_to_string(out.join("report/points.csv")).unwrap(),
        want_csv
    );
    // Run again: nothing left to do.
    let o = beliefsteer(&sweep_args(f.to_str().unwrap(), out.to_str().unwrap()));
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("0 of this shard's 12 episodes run"));
}

#[test]
fn two_shards_make_the_same_records() {
    let (_, want, want_csv) = reference();
    let d = tempfile::tempdir().unwrap();
    let f = sweep_file(d.path());
    let out = d.path().join("sharded");
    let (fs, os) = (f.to_str().unwrap(), out.to_str().unwrap());
    for shard in ["1/2", "0/2"] {
        let mut a = sweep_args(fs, os);
        a.extend(["--shard", shard]);
        let o = beliefsteer(&a);
        ok(&o);
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("6 of this shard's 6 episodes run"),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    assert!(out.join("records/shard-0-of-2.parquet").is_file());
    assert!(out.join("records/shard-1-of-2.parquet").is_file());
    assert!(records(&out).equals_missing(want));
    ok(&beliefsteer(&["report", os]));
    assert_eq!(
        &std::fs::read_to_string(out.join("report/points.csv")).unwrap(),
        want_csv
    );
    // A one-process run over the sharded directory finds everything done.
    let o = beliefsteer(&sweep_args(fs, os));
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("0 of this shard's 12 episodes run"));
}

#[test]
fn bad_sweeps_and_directories_are_usage_errors() {
    let d = tempfile::tempdir().unwrap();
    let cases: &[(&str, &[&str])] = &[
        (
            "trials = 2\n[grid]\n\"planner.ours.alpha\" = [0.05, 1.5]",
            &["point 1", "`ours.alpha` = 1.5", "(0, 1)"],
        ),
        (
            "trials = 2\n[grid]\n\"planner.ours.lamda_h\" = [0.5]",
            &["unknown field `lamda_h`"],
        ),
        ("trials = 2\n[grid]\n\"alpha\" = [0.5]", &["key `alpha`"]),
    ];
    for (i, (text, needles)) in cases.iter().enumerate() {
        let f = d.path().join(format!("bad{i}.toml"));
        std::fs::write(&f, text).unwrap();
        let out = d.path().join(format!("out{i}"));
        let o = beliefsteer(&sweep_args(f.to_str().unwrap(), out.to_str().unwrap()));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        for n in *needles {
            assert!(err.contains(n), "case {i}: {n:?} not in {err}");
        }
        assert!(!out.exists(), "nothing written for a refused sweep");
    }
    // Another sweep into a directory that holds one.
    let (dir, ..) = reference();
    let other = d.path().join("other.toml");
    std::fs::write(&other, SWEEP.replace("[0.05, 0.2]", "[0.05, 0.1]")).unwrap();
    let whole = dir.path().join("whole");
    let o = beliefsteer(&sweep_args(
        other.to_str().unwrap(),
        whole.to_str().unwrap(),
    ));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("holds another sweep"), "{err}");
    // Bad shards and a directory without a sweep.
    let f = sweep_file(d.path());
    for shard in ["2/2", "0/0", "1", "a/b"] {
        let o = beliefsteer(&["sweep", f.to_str().unwrap(), "--shard", shard]);
        assert_eq!(o.status.code(), Some(2), "{shard}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("i/n"),
            "{shard}"
        );
    }
    let o = beliefsteer(&["report", d.path().to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("not a sweep directory"), "{err}");
}

/// The repository's root (experiments/ lives there).
fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("cli/ sits in the workspace")
        .to_path_buf()
}

/// Stops the test's Slurm cluster however the test ends.
struct Cluster(PathBuf);

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new(root().join("experiments/slurm/cluster.sh"))
            .arg("stop")
            .arg(&self.0)
            .output();
    }
}

/// A real single-node Slurm cluster runs the sweep as an array of 2 shards and a dependent
/// `report`; the aggregate equals the one-process run's. Needs `slurm-wlm` and `munge` and root;
/// without them it says it skipped, and with `CI=true` it fails.
#[test]
fn a_slurm_job_array_makes_the_same_records() {
    let have = ["sbatch", "slurmctld", "slurmd", "munged"].iter().all(|b| {
        Command::new("sh")
            .args(["-c", &format!("PATH=$PATH:/usr/sbin command -v {b}")])
            .output()
            .is_ok_and(|o| o.status.success())
    });
    let root_user = Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    if !(have && root_user) {
        let why = "Slurm (slurm-wlm, munge) is not installed or the tests do not run as root";
        assert!(std::env::var("CI").as_deref() != Ok("true"), "{why}");
        eprintln!("skipped the Slurm test: {why}");
        return;
    }
    let (_, want, want_csv) = reference();
    // A short path: the cluster's Unix sockets live under it.
    let cdir = tempfile::Builder::new()
        .prefix("bs-slurm")
        .tempdir_in("/tmp")
        .unwrap();
    let cluster = Cluster(cdir.path().join("c"));
    std::fs::create_dir(&cluster.0).unwrap();
    let o = Command::new(root().join("experiments/slurm/cluster.sh"))
        .arg("start")
        .arg(&cluster.0)
        .output()
        .unwrap();
    ok(&o);
    let conf = cluster.0.join("slurm.conf");
    let work = tempfile::tempdir().unwrap();
    let f = sweep_file(work.path());
    let out = work.path().join("slurm-out");
    let o = Command::new(root().join("experiments/slurm/submit.sh"))
        .arg(&f)
        .arg(&out)
        .arg("2")
        .arg("--cpus-per-task=1")
        .env("SLURM_CONF", &conf)
        .env("BELIEFSTEER", bin())
        .env("SWEEP_ARGS", "--backend cpu")
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .current_dir(work.path())
        .output()
        .unwrap();
    ok(&o);
    let ids = String::from_utf8_lossy(&o.stdout).trim().to_string();
    let report_id = ids.split_whitespace().last().unwrap().to_string();
    // Wait for the dependent report job.
    let started = Instant::now();
    let state = loop {
        let o = Command::new("scontrol")
            .args(["show", "job", &report_id])
            .env("SLURM_CONF", &conf)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&o.stdout).into_owned();
        let state = text
            .split_whitespace()
            .find_map(|w| w.strip_prefix("JobState="))
            .unwrap_or("")
            .to_string();
        if [
            "COMPLETED",
            "FAILED",
            "CANCELLED",
            "TIMEOUT",
            "NODE_FAIL",
            "OUT_OF_MEMORY",
        ]
        .contains(&state.as_str())
        {
            break state;
        }
        assert!(
            started.elapsed() < Duration::from_secs(600),
            "the report job is still {state} after 10 minutes"
        );
        std::thread::sleep(Duration::from_millis(500));
    };
    let logs: String = ["shard-0.out", "shard-1.out", "report.out"]
        .iter()
        .map(|l| {
            format!(
                "--- {l}\n{}",
                std::fs::read_to_string(out.join("slurm").join(l)).unwrap_or_default()
            )
        })
        .collect();
    assert_eq!(state, "COMPLETED", "{logs}");
    assert!(out.join("records/shard-0-of-2.parquet").is_file(), "{logs}");
    assert!(out.join("records/shard-1-of-2.parquet").is_file(), "{logs}");
    assert!(records(&out).equals_missing(want), "{logs}");
    assert_eq!(
        &std::fs::read_to_string(out.join("report/points.csv")).unwrap(),
        want_csv
    );
    let report = std::fs::read_to_string(out.join("slurm/report.out")).unwrap();
    assert!(report.contains("| merge | ours | p003 |"), "{report}");
    drop(cluster);
}

/// With one varying key the report draws lines against it.
#[test]
fn one_varying_key_gives_line_plots() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("one.toml");
    std::fs::write(
        &f,
        "trials = 2\nscenarios = [\"merge\"]\nplanners = [\"idm\"]\n\
         [grid]\n\"planner.ours.alpha\" = [0.05, 0.1, 0.2]\n",
    )
    .unwrap();
    let out = d.path().join("out");
    ok(&beliefsteer(&sweep_args(
        f.to_str().unwrap(),
        out.to_str().unwrap(),
    )));
    let r = beliefsteer(&["report", out.to_str().unwrap()]);
    ok(&r);
    let md = String::from_utf8_lossy(&r.stdout);
    // Three points, then two of them paired with p000.
    assert_eq!(md.matches("| merge | idm |").count(), 5, "{md}");
    // idm ignores `ours.alpha`, so every pair is the same episode: no discordant success, zero
    // differences, p = 1.
    let paired = std::fs::read_to_string(out.join("report/paired.csv")).unwrap();
    assert_eq!(paired.lines().count(), 3, "{paired}");
    for line in paired.lines().skip(1) {
        let c: Vec<&str> = line.split(',').collect();
        assert_eq!(&c[3..7], ["2", "0", "0", "1"], "{line}");
        assert_eq!(&c[7..11], ["0", "2", "1", "1"], "{line}");
    }
    for m in ["success", "time", "gap"] {
        for ext in ["png", "svg"] {
            let p = out.join(format!("report/{m}_vs_ours.alpha.{ext}"));
            assert!(p.is_file(), "{}", p.display());
        }
    }
}

/// With several planners the report draws each metric by point, a line per planner; an array
/// value in a slice's file name becomes plain characters.
#[test]
fn several_planners_give_plots_by_point() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("points.toml");
    std::fs::write(
        &f,
        "trials = 1\nscenarios = [\"merge\"]\nplanners = [\"idm\", \"ap-ih\"]\n\
         [[points]]\n\"scenario.merge.road.ramp_end\" = 90.0\n\
         \"scenario.merge.traffic.headway\" = [20.0, 35.0]\n\
         \"scenario.merge.traffic.speed\" = [8.0, 12.0]\n\
         [[points]]\n\"scenario.merge.road.ramp_end\" = 45.0\n\
         \"scenario.merge.traffic.headway\" = [8.0, 14.0]\n\
         \"scenario.merge.traffic.speed\" = [12.0, 16.0]\n",
    )
    .unwrap();
    let out = d.path().join("out");
    ok(&beliefsteer(&sweep_args(
        f.to_str().unwrap(),
        out.to_str().unwrap(),
    )));
    ok(&beliefsteer(&["report", out.to_str().unwrap()]));
    for m in ["success", "time", "gap"] {
        for ext in ["png", "svg"] {
            let p = out.join(format!("report/{m}_merge_by_point.{ext}"));
            assert!(p.is_file(), "{}", p.display());
        }
    }
    // Heatmaps over the first two keys, one set per value of the third.
    for v in ["_8.0__12.0_", "_12.0__16.0_"] {
        let p = out.join(format!(
            "report/success_merge_idm_scenario.merge.traffic.speed-{v}.png"
        ));
        assert!(p.is_file(), "{}", p.display());
    }
}

/// A scenario key changes that scenario at that point: each record equals `beliefsteer run` on
/// the built-in scenario file with the same value set.
#[test]
fn scenario_keys_sweep_the_scenario() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("speeds.toml");
    std::fs::write(
        &f,
        "trials = 3\nseed = 9\nscenarios = [\"merge\"]\nplanners = [\"idm\"]\n\
         [grid]\n\"scenario.merge.initial.ego_speed\" = [[7.0, 7.5], [9.5, 10.0]]\n",
    )
    .unwrap();
    let out = d.path().join("out");
    ok(&beliefsteer(&sweep_args(
        f.to_str().unwrap(),
        out.to_str().unwrap(),
    )));
    let df = records(&out);
    let point = df.column("point").unwrap().u32().unwrap().clone();
    let trial = df.column("trial").unwrap().u32().unwrap().clone();
    let v = df.column("mean_velocity").unwrap().f64().unwrap().clone();
    let key = df
        .column("scenario.merge.initial.ego_speed")
        .unwrap()
        .str()
        .unwrap()
        .clone();
    assert_eq!(key.get(0), Some("[7.0, 7.5]"));
    let builtin = std::fs::read_to_string(root().join("experiments/paper_merge.toml")).unwrap();
    for (p, speeds) in [(0u32, "[7.0, 7.5]"), (1, "[9.5, 10.0]")] {
        let text = builtin.replace("ego_speed = [7.0, 10.0]", &format!("ego_speed = {speeds}"));
        assert_ne!(text, builtin);
        let cfg = d.path().join(format!("merge{p}.toml"));
        std::fs::write(&cfg, text).unwrap();
        for t in 0..3u32 {
            let run_dir = d.path().join(format!("run{p}{t}"));
            let o = beliefsteer(&[
                "run",
                "--planner",
                "idm",
                "--config",
                cfg.to_str().unwrap(),
                "--seed",
                "9",
                "--trial",
                &t.to_string(),
                "--no-plot",
                "--out",
                run_dir.to_str().unwrap(),
            ]);
            ok(&o);
            let json: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(run_dir.join(format!("merge-idm-s9-t{t}.metrics.json")))
                    .unwrap(),
            )
            .unwrap();
            let want = json["metrics"]["mean_velocity"].as_f64().unwrap();
            let i = (0..df.height())
                .find(|&i| point.get(i) == Some(p) && trial.get(i) == Some(t))
                .unwrap();
            assert_eq!(v.get(i), Some(want), "point {p} trial {t}");
        }
    }
}
