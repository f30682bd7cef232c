//! `beliefsteer reproduce`: records, traces, tables and figures, and an interrupted run (killed
//! part-way, then started again with the same arguments) ends with exactly the tables and traces
//! of an uninterrupted one.

use beliefsteer_analysis::polars::prelude::*;
use beliefsteer_analysis::records;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

fn cmd(out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_beliefsteer"));
    c.args([
        "reproduce",
        "--trials",
        "6",
        "--scenario",
        "merge",
        "--planners",
        "ours,idm",
    ])
    .args(["--backend", "cpu", "--jobs", "2", "--traces", "--out"])
    .arg(out)
    .env("XDG_RUNTIME_DIR", std::env::temp_dir());
    c
}

fn tables(out: &Path) -> Vec<(String, String)> {
    let dir = out.join("tables");
    let mut v: Vec<(String, String)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read_to_string(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

/// The traces of a run without the timing columns (`*_ms`: wall times differ between runs).
fn traces(out: &Path, group: &str) -> DataFrame {
    let df = records::read_parquet(&out.join("traces").join(format!("{group}.parquet"))).unwrap();
    let timing: Vec<String> = df
        .get_column_names()
        .iter()
        .filter(|c| c.ends_with("_ms"))
        .map(|c| c.to_string())
        .collect();
    assert!(timing.iter().any(|c| c == "planner_ms"), "{timing:?}");
    df.drop_many(timing)
}

/// Every figure of a merge-only run exists as PNG and SVG, and the index names the episode the
/// rule picks from the records.
fn check_figures(out: &Path, recs: &[beliefsteer::experiment::runner::EpisodeRecord]) {
    let dir = out.join("figures");
    for stem in ["fig1_merge", "fig3_merge_comparison", "hist_time_to_merge"] {
        for ext in ["png", "svg"] {
            let f = dir.join(format!("{stem}.{ext}"));
            let len = std::fs::metadata(&f).map(|m| m.len()).unwrap_or(0);
            assert!(len > 1000, "{}: {len} bytes", f.display());
        }
    }
    let ours: Vec<_> = recs.iter().filter(|r| r.planner == "ours").collect();
    let pick = ours
        .iter()
        .filter(|r| r.success && r.human_type == "cooperative")
        .map(|r| r.trial)
        .min()
        .or_else(|| ours.iter().filter(|r| r.success).map(|r| r.trial).min())
        .unwrap_or(0);
    let index = std::fs::read_to_string(dir.join("index.md")).unwrap();
    assert!(
        index.contains(&format!("seed 2026 trial {pick} ")),
        "trial {pick}: {index}"
    );
    assert!(
        index.contains("not drawn: Fig. 2: the intersection did not run"),
        "{index}"
    );
    // The re-run episodes' traces sit beside the figures, one per planner drawn.
    let csv = dir.join(format!("traces/merge-ours-s2026-t{pick}.trace.csv"));
    let text = std::fs::read_to_string(&csv).unwrap();
    let r = ours.iter().find(|r| r.trial == pick).unwrap();
    assert_eq!(
        text.lines().count(),
        1 + r.steps as usize + 1,
        "header, steps, final row"
    );
}

/// The Python interpreter with polars, pandas and pyarrow (`BELIEFSTEER_PYTHON`, default
/// `python3`); `None` (a skip, said on stderr) when it lacks them, except under `CI=true`, where
/// that fails the test.
fn python() -> Option<String> {
    let py = std::env::var("BELIEFSTEER_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&py)
        .args(["-c", "import polars, pandas, pyarrow"])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        return Some(py);
    }
    let why = format!("{py} cannot import polars, pandas and pyarrow (set BELIEFSTEER_PYTHON)");
    assert!(std::env::var("CI").as_deref() != Ok("true"), "{why}");
    eprintln!("skipped the Python check: {why}");
    None
}

/// Python's polars and pandas read the records and traces, with the values Rust wrote.
fn python_reads(out: &Path, recs: &[beliefsteer::experiment::runner::EpisodeRecord]) {
    let Some(py) = python() else {
        return;
    };
    let trials: Vec<u32> = recs.iter().map(|r| r.trial).collect();
    let success = recs.iter().filter(|r| r.success).count();
    let velocity: f64 = recs.iter().map(|r| r.mean_velocity).sum();
    let rows: u32 = recs.iter().map(|r| r.steps + 1).sum();
    let belief0 = &recs[0].final_belief;
    let script = r#"
import json, sys
import pandas as pd
import polars as pl
out, want = sys.argv[1], json.loads(sys.argv[2])
path = f"{out}/records/merge-ours.parquet"
a, b = pl.read_parquet(path), pd.read_parquet(path)
assert a.height == len(b) == len(want["trials"]), (a.height, len(b))
assert a["trial"].to_list() == b["trial"].tolist() == want["trials"]
assert int(a["success"].sum()) == int(b["success"].sum()) == want["success"]
assert abs(a["mean_velocity"].sum() - want["velocity"]) < 1e-9
assert abs(b["mean_velocity"].sum() - want["velocity"]) < 1e-9
intents = ["aggressive", "neutral", "cooperative"]
assert [a[f"belief_{n}"][0] for n in intents] == want["belief0"]
assert [float(b[f"belief_{n}"][0]) for n in intents] == want["belief0"]
assert pl.read_parquet(f"{out}/records/merge-idm.parquet")["final_entropy"].is_nan().all()
t = pl.read_parquet(f"{out}/traces/merge-ours.parquet")
u = pd.read_parquet(f"{out}/traces/merge-ours.parquet")
assert t.height == len(u) == want["rows"], (t.height, len(u))
assert t["pi_cooperative"].null_count() < t.height
assert u["fallback"].isna().sum() <= len(u)
print("python ok")
"#;
    let want = serde_json::json!({
        "trials": trials,
        "success": success,
        "velocity": velocity,
        "rows": rows,
        "belief0": belief0,
    });
    let o = Command::new(&py)
        .args(["-c", script])
        .arg(out)
        .arg(want.to_string())
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("python ok"));
}

#[test]
fn an_interrupted_reproduction_resumes_to_the_same_tables() {
    let whole = tempfile::tempdir().unwrap();
    let st = cmd(whole.path()).output().unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let stdout = String::from_utf8_lossy(&st.stdout);
    assert!(
        stdout.contains("## merge (6 trials per planner"),
        "{stdout}"
    );
    assert!(stdout.contains("| Success rate (95% CI) |"), "{stdout}");
    for f in ["records/merge-ours.parquet", "records/merge-idm.parquet"] {
        assert!(whole.path().join(f).is_file(), "{f}");
    }
    assert!(!whole.path().join("parts").exists());
    let want = tables(whole.path());
    let names: Vec<&str> = want.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "table1_merge.csv",
            "table1_merge.md",
            "table1_merge.tex",
            "table1_merge_by_type.csv",
            "table1_merge_by_type.md",
            "table1_merge_pvalues.md"
        ]
    );
    // The outcomes by the human's type: one row per planner and type met, 6 episodes each.
    let by_type = &want[4].1;
    let rows: Vec<&str> = by_type.lines().skip(2).collect();
    let episodes: u32 = rows
        .iter()
        .filter(|l| l.starts_with("| ours |"))
        .map(|l| l.split('|').nth(3).unwrap().trim().parse::<u32>().unwrap())
        .sum();
    assert_eq!(episodes, 6, "{by_type}");
    // The table holds both planners and the paper's block.
    let md = &want[1].1;
    assert!(
        md.contains("| Metric | ours | idm | paper: ap-ih |"),
        "{md}"
    );
    // One trace row per state of every episode, sorted by trial and step.
    let recs = records::from_frame(
        &records::read_parquet(&whole.path().join("records/merge-ours.parquet")).unwrap(),
    )
    .unwrap();
    let tr = traces(whole.path(), "merge-ours");
    let trial = tr.column("trial").unwrap().u32().unwrap().clone();
    let step = tr.column("step").unwrap().u32().unwrap().clone();
    let mut expect = Vec::new();
    for r in &recs {
        expect.extend((0..=r.steps).map(|s| (r.trial, s)));
    }
    let got: Vec<(u32, u32)> = trial
        .iter()
        .zip(step.iter())
        .map(|(t, s)| (t.unwrap(), s.unwrap()))
        .collect();
    assert_eq!(got, expect);
    // The belief diagnostics of ours are columns of its trace.
    for c in [
        "pi_aggressive",
        "pi_neutral",
        "pi_cooperative",
        "h0_s",
        "ego_x",
    ] {
        assert!(tr.column(c).is_ok(), "{c}");
    }
    assert!(!whole.path().join("trace-parts").exists());
    check_figures(whole.path(), &recs);
    python_reads(whole.path(), &recs);

    // Killed once the first part is committed, then run again.
    let cut = tempfile::tempdir().unwrap();
    let mut child = cmd(cut.path()).spawn().unwrap();
    let parts = cut.path().join("parts");
    let started = Instant::now();
    let mut killed = false;
    while started.elapsed() < Duration::from_secs(300) {
        if let Ok(Some(_)) = child.try_wait() {
            break;
        }
        let committed = std::fs::read_dir(&parts)
            .map(|d| {
                d.flatten().any(|g| {
                    std::fs::read_dir(g.path()).is_ok_and(|mut f| {
                        f.any(|e| {
                            e.is_ok_and(|e| e.path().extension().is_some_and(|x| x == "parquet"))
                        })
                    })
                })
            })
            .unwrap_or(false);
        if committed {
            child.kill().unwrap();
            killed = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.wait();
    assert!(killed, "the run ended before any part was committed");
    assert!(
        !cut.path().join("tables").exists(),
        "killed before the tables"
    );
    let st = cmd(cut.path()).output().unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    assert_eq!(tables(cut.path()), want);
    for g in ["merge-ours", "merge-idm"] {
        assert!(
            traces(cut.path(), g).equals_missing(&traces(whole.path(), g)),
            "{g}: the resumed run's traces differ"
        );
    }
    check_figures(cut.path(), &recs);
}

/// Records made with other planner parameters are not mixed into a run: a changed planner file
/// is refused with a usage error naming the planner, the same one resumes, and a planner new to
/// the directory is added.
#[test]
fn a_changed_configuration_is_refused_not_mixed() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let run = |planners: &str, config: Option<&Path>| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_beliefsteer"));
        c.args([
            "reproduce",
            "--trials",
            "1",
            "--scenario",
            "merge",
            "--planners",
            planners,
        ])
        .args(["--backend", "cpu", "--no-figures", "--out"])
        .arg(&out)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir());
        if let Some(f) = config {
            c.arg("--planner-config").arg(f);
        }
        c.output().unwrap()
    };
    let first = run("idm,ours", None);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let manifest = std::fs::read_to_string(out.join("reproduce.json")).unwrap();
    assert!(
        manifest.contains("\"ours\"") && manifest.contains("\"merge\""),
        "{manifest}"
    );
    // Another alpha for ours: refused, naming ours and what to do, and nothing is written.
    let file = dir.path().join("planner.toml");
    std::fs::write(&file, "[ours]\nalpha = 0.1\n").unwrap();
    let before = std::fs::read(out.join("records/merge-ours.parquet")).unwrap();
    let refused = run("ours", Some(&file));
    let err = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{err}");
    assert!(
        err.contains("the ours episodes ran with other planner parameters"),
        "{err}"
    );
    assert!(err.contains("its own --out"), "{err}");
    assert_eq!(
        std::fs::read(out.join("records/merge-ours.parquet")).unwrap(),
        before
    );
    // The other planners' parameters do not matter to idm's episodes, and a planner new to the
    // directory is added to the manifest.
    let more = run("idm,cc-mpc", Some(&file));
    assert!(
        more.status.success(),
        "{}",
        String::from_utf8_lossy(&more.stderr)
    );
    let manifest = std::fs::read_to_string(out.join("reproduce.json")).unwrap();
    assert!(manifest.contains("\"cc-mpc\""), "{manifest}");
    // The original configuration resumes.
    let again = run("idm,ours", None);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
}
