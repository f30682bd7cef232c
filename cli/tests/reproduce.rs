//! `beliefsteer reproduce`: records and tables, and an interrupted run (killed part-way, then
//! started again with the same arguments) ends with exactly the tables of an uninterrupted one.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

fn cmd(out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_beliefsteer"));
    c.args(["reproduce", "--trials", "6", "--scenario", "merge", "--planners", "ours,idm"])
        .args(["--backend", "cpu", "--jobs", "2", "--out"])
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

#[test]
fn an_interrupted_reproduction_resumes_to_the_same_tables() {
    let whole = tempfile::tempdir().unwrap();
    let st = cmd(whole.path()).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let stdout = String::from_utf8_lossy(&st.stdout);
    assert!(stdout.contains("## merge (6 trials per planner"), "{stdout}");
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
            "table1_merge_pvalues.md"
        ]
    );
    // The table holds both planners and the paper's block.
    let md = &want[1].1;
    assert!(md.contains("| Metric | ours | idm | paper: ap-ih |"), "{md}");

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
    assert!(!cut.path().join("tables").exists(), "killed before the tables");
    let st = cmd(cut.path()).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    assert_eq!(tables(cut.path()), want);
}
