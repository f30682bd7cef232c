//! The reproduction's figures from real episodes: Fig. 1 (an `ours` merge episode), Fig. 2 (an
//! intersection snapshot), Fig. 3 (`ours` against `idm` from the same start) and the
//! time-to-merge histograms; each written as PNG and SVG, checked for size, content and that no
//! temporary file stays behind; and degenerate inputs (empty traces, one row, NaN diagnostics,
//! empty or constant histogram groups) give a figure or a `PlotError`, never a panic.
//!
//! With `FIGURES_OUT=DIR` set, the figures are also written into DIR for a look.

use beliefsteer::episode::{Trace, TraceRecorder, run_episode};
use beliefsteer::planner::PlannerKind;
use beliefsteer::scenario::{Scenario, ScenarioKind};
use beliefsteer_figures::{
    COMPARISON_SIZE, FIG1_SIZE, HISTOGRAM_SIZE, PlotError, render_comparison, render_fig1,
    render_histograms, render_snapshot, snapshot_size,
};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

struct Episodes {
    merge: Scenario,
    intersection: Scenario,
    ours_merge: Trace,
    idm_merge: Trace,
    ours_intersection: Trace,
    idm_intersection: Trace,
}

fn run(kind: PlannerKind, scenario: &Scenario) -> Trace {
    let mut planner = kind.build();
    let mut rec = TraceRecorder::default();
    run_episode(scenario, planner.as_mut(), 0, 0, &mut [&mut rec]);
    assert!(rec.trace.rows.len() >= 2);
    rec.trace
}

/// The three episodes, run once for all tests.
fn episodes() -> &'static Episodes {
    static EPISODES: OnceLock<Episodes> = OnceLock::new();
    EPISODES.get_or_init(|| {
        let merge = Scenario::builtin(ScenarioKind::MERGE);
        let intersection = Scenario::builtin(ScenarioKind::INTERSECTION);
        let ((ours_merge, idm_merge), (ours_intersection, idm_intersection)) = rayon::join(
            || {
                (
                    run(PlannerKind::Ours, &merge),
                    run(PlannerKind::Idm, &merge),
                )
            },
            || {
                (
                    run(PlannerKind::Ours, &intersection),
                    run(PlannerKind::Idm, &intersection),
                )
            },
        );
        Episodes {
            merge,
            intersection,
            ours_merge,
            idm_merge,
            ours_intersection,
            idm_intersection,
        }
    })
}

/// Width and height from a PNG's IHDR chunk, after checking the signature.
fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        bytes.len() > 33,
        "{}: {} bytes",
        path.display(),
        bytes.len()
    );
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR", "first chunk is IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

fn svg(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(text.starts_with("<svg"), "{}", &text[..text.len().min(80)]);
    text
}

fn names_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// Checks `{stem}.png` (size) and `{stem}.svg` (size, texts) and returns the SVG.
fn check_pair(stem: &Path, size: (u32, u32), texts: &[&str]) -> String {
    let png = PathBuf::from(format!("{}.png", stem.display()));
    let svg_path = PathBuf::from(format!("{}.svg", stem.display()));
    assert_eq!(png_size(&png), size, "{}", png.display());
    let png_len = std::fs::metadata(&png).unwrap().len();
    // A blank image of these sizes compresses to a few KB; a figure is far larger.
    assert!(png_len > 30_000, "{}: only {png_len} bytes", png.display());
    let text = svg(&svg_path);
    assert!(
        text.contains(&format!(r#"width="{}""#, size.0))
            && text.contains(&format!(r#"height="{}""#, size.1)),
        "{}: SVG size",
        svg_path.display()
    );
    for t in texts {
        assert!(text.contains(t), "{}: {t:?} missing", svg_path.display());
    }
    text
}

/// Also writes the figure into `$FIGURES_OUT` when that is set.
fn also_out(name: &str, draw: impl Fn(&Path) -> Result<(), PlotError>) {
    if let Some(dir) = std::env::var_os("FIGURES_OUT") {
        let dir = PathBuf::from(dir);
        std::fs::create_dir_all(&dir).unwrap();
        draw(&dir.join(name)).unwrap();
        eprintln!("wrote {}.png and .svg", dir.join(name).display());
    }
}

fn assert_refused(r: Result<(), PlotError>, what: &str) {
    match r {
        Err(e @ PlotError::Draw { .. }) => {
            assert!(e.to_string().starts_with("cannot draw "), "{what}: {e}");
        }
        Ok(()) => panic!("{what}: drawn, expected a PlotError"),
    }
}

#[test]
fn fig1_of_an_ours_merge_episode() {
    let e = episodes();
    let dir = tempfile::tempdir().unwrap();
    let stem = dir.path().join("fig1");
    render_fig1(&e.ours_merge, &e.merge, &stem).unwrap();
    let intents = ["aggressive", "neutral", "cooperative"];
    for i in intents {
        assert!(
            e.ours_merge.diagnostic_names.contains(&format!("pi_{i}")),
            "ours records pi_{i}"
        );
    }
    let text = check_pair(
        &stem,
        FIG1_SIZE,
        &[
            "Fig. 1 · merge · ours · seed 0 trial 0",
            "aggressive",
            "neutral",
            "cooperative",
            "intent belief",
            "J̄ = 10 (planner default)",
            "cvar_mixed_max",
            "|a_s|",
            "|a_d|",
            "time (s)",
            "t1 = 0.0 s",
            "t5 = ",
            "t3",
        ],
    );
    // The belief's bands: one polygon per intent per run of steps with a belief, at least.
    assert!(text.matches("<polygon").count() >= intents.len());
    assert_eq!(
        names_in(dir.path()),
        ["fig1.png", "fig1.svg"],
        "no temporaries left"
    );
    also_out("fig1_merge_ours", |p| {
        render_fig1(&e.ours_merge, &e.merge, p)
    });
}

#[test]
fn fig1_degrades_gracefully() {
    let e = episodes();
    let dir = tempfile::tempdir().unwrap();
    // A planner without belief or CVaR diagnostics: notes in those panels.
    let stem = dir.path().join("idm");
    render_fig1(&e.idm_merge, &e.merge, &stem).unwrap();
    let text = check_pair(&stem, FIG1_SIZE, &["no intent belief", "no CVaR", "J̄ = 10"]);
    assert!(text.contains("idm"));

    // NaN diagnostics at every other step, and all NaN.
    let mut holes = e.ours_merge.clone();
    for (k, r) in holes.rows.iter_mut().enumerate() {
        if k % 2 == 1
            && let Some(a) = r.action.as_mut()
        {
            a.diagnostics.iter_mut().for_each(|d| *d = f64::NAN);
        }
    }
    render_fig1(&holes, &e.merge, &dir.path().join("holes")).unwrap();
    also_out("fig1_nan_every_other_step", |p| {
        render_fig1(&holes, &e.merge, p)
    });
    also_out("fig1_idm_no_belief", |p| {
        render_fig1(&e.idm_merge, &e.merge, p)
    });
    for r in holes.rows.iter_mut() {
        if let Some(a) = r.action.as_mut() {
            a.diagnostics.iter_mut().for_each(|d| *d = f64::NAN);
            a.control.a_s = f64::NAN;
        }
    }
    render_fig1(&holes, &e.merge, &dir.path().join("all_nan")).unwrap();
    // Diagnostics vectors shorter than the names.
    let mut short = e.ours_merge.clone();
    for r in short.rows.iter_mut() {
        if let Some(a) = r.action.as_mut() {
            a.diagnostics.truncate(1);
        }
    }
    render_fig1(&short, &e.merge, &dir.path().join("short")).unwrap();

    // One row, no summary: drawn. The final row only (no action): drawn.
    let mut one = e.ours_merge.clone();
    one.rows.truncate(1);
    one.summary = None;
    render_fig1(&one, &e.merge, &dir.path().join("one")).unwrap();
    svg(&dir.path().join("one.svg"));
    let mut last = e.ours_merge.clone();
    last.rows.drain(..last.rows.len() - 1);
    render_fig1(&last, &e.merge, &dir.path().join("last")).unwrap();
    // An intersection trace drawn through Fig. 1 works too.
    render_fig1(&e.ours_intersection, &e.intersection, &dir.path().join("x")).unwrap();
    also_out("fig1_intersection_ours", |p| {
        render_fig1(&e.ours_intersection, &e.intersection, p)
    });

    // Refused: an empty trace, a stem without a file name, a directory that does not exist.
    let before = names_in(dir.path());
    assert_refused(
        render_fig1(&Trace::default(), &e.merge, &dir.path().join("empty")),
        "empty trace",
    );
    assert_refused(
        render_fig1(
            &e.ours_merge,
            &e.merge,
            &dir.path().join("missing").join("f"),
        ),
        "missing directory",
    );
    assert_refused(
        render_fig1(&e.ours_merge, &e.merge, Path::new("/")),
        "stem /",
    );
    assert_eq!(
        names_in(dir.path()),
        before,
        "nothing written by the refusals"
    );
}

#[test]
fn fig2_snapshot_of_the_intersection() {
    let e = episodes();
    let dir = tempfile::tempdir().unwrap();
    let trace = &e.ours_intersection;
    let mid = trace.rows.len() / 2;
    let stem = dir.path().join("fig2");
    render_snapshot(trace, &e.intersection, mid, &stem).unwrap();
    let t = format!("t = {:.1} s (step {mid})", trace.rows[mid].t);
    check_pair(
        &stem,
        snapshot_size(&e.intersection),
        &[
            "intersection · ours · seed 0 trial 0",
            &t,
            "conflict zone",
            "belief over intents",
            "aggressive",
            "neutral",
            "cooperative",
            "ego",
            "human 0 (interacting)",
            "m/s",
            "true type",
        ],
    );
    // The first and the last step (the final row has no diagnostics: the belief of the step
    // before), and the merge.
    let last = trace.rows.len() - 1;
    for step in [0, last] {
        let stem = dir.path().join(format!("x{step}"));
        render_snapshot(trace, &e.intersection, step, &stem).unwrap();
        check_pair(
            &stem,
            snapshot_size(&e.intersection),
            &["belief over intents", "cooperative"],
        );
    }
    let m = &e.ours_merge;
    let stem = dir.path().join("merge");
    render_snapshot(m, &e.merge, m.rows.len() / 3, &stem).unwrap();
    check_pair(
        &stem,
        snapshot_size(&e.merge),
        &["merge · ours", "belief over intents"],
    );
    // Without pi_* diagnostics: no belief box.
    let stem = dir.path().join("idm");
    render_snapshot(&e.idm_merge, &e.merge, 10, &stem).unwrap();
    let text = check_pair(&stem, snapshot_size(&e.merge), &["merge · idm"]);
    assert!(!text.contains("belief over intents"));

    // The shipped scenarios' sizes: wide for the merge, square for the intersection.
    assert_eq!(snapshot_size(&e.merge), (1400, 700));
    assert_eq!(snapshot_size(&e.intersection), (1000, 1000));

    let before = names_in(dir.path());
    assert_refused(
        render_snapshot(trace, &e.intersection, last + 1, &dir.path().join("past")),
        "step past the end",
    );
    assert_refused(
        render_snapshot(&Trace::default(), &e.intersection, 0, &dir.path().join("e")),
        "empty trace",
    );
    assert_eq!(names_in(dir.path()), before);
    // One row, no summary.
    let mut one = trace.clone();
    one.rows.truncate(1);
    one.summary = None;
    render_snapshot(&one, &e.intersection, 0, &dir.path().join("one")).unwrap();
    also_out("fig2_intersection_snapshot", |p| {
        render_snapshot(trace, &e.intersection, mid, p)
    });
    also_out("fig2_merge_snapshot", |p| {
        render_snapshot(m, &e.merge, m.rows.len() / 3, p)
    });
}

#[test]
fn fig3_compares_planners_from_the_same_start() {
    let e = episodes();
    let dir = tempfile::tempdir().unwrap();
    let traces = vec![
        ("ours".to_string(), e.ours_merge.clone()),
        ("idm".to_string(), e.idm_merge.clone()),
    ];
    let stem = dir.path().join("fig3");
    render_comparison(&traces, &e.merge, &stem).unwrap();
    check_pair(
        &stem,
        COMPARISON_SIZE,
        &[
            "Fig. 3 · merge · seed 0 trial 0",
            "ours",
            "idm",
            "human 0 (interacting), in the `ours` run",
            "speed (m/s)",
            "time (s)",
            "lateral scale",
        ],
    );
    assert_eq!(names_in(dir.path()), ["fig3.png", "fig3.svg"]);

    // One planner, five (names the paper uses, an unknown one), an intersection pair.
    render_comparison(&traces[..1], &e.merge, &dir.path().join("single")).unwrap();
    let many: Vec<(String, Trace)> = ["ours", "ap-ih", "cc-mpc", "ap-mp", "mystery"]
        .iter()
        .map(|n| (n.to_string(), e.idm_merge.clone()))
        .collect();
    let stem = dir.path().join("many");
    render_comparison(&many, &e.merge, &stem).unwrap();
    check_pair(
        &stem,
        COMPARISON_SIZE,
        &["ap-ih", "cc-mpc", "ap-mp", "mystery"],
    );
    let x = vec![
        ("ours".to_string(), e.ours_intersection.clone()),
        ("idm".to_string(), e.idm_intersection.clone()),
    ];
    let stem = dir.path().join("x");
    render_comparison(&x, &e.intersection, &stem).unwrap();
    let text = check_pair(
        &stem,
        COMPARISON_SIZE,
        &["Fig. 3 · intersection", "ours", "idm"],
    );
    assert!(
        !text.contains("lateral scale"),
        "the intersection keeps an equal aspect"
    );

    // A one-row trace and a trace with NaN positions: drawn.
    let mut one = e.idm_merge.clone();
    one.rows.truncate(1);
    one.summary = None;
    let mut nan = e.idm_merge.clone();
    for r in nan.rows.iter_mut().step_by(3) {
        r.ego.x = f64::NAN;
        r.ego.v = f64::NAN;
    }
    let odd = vec![("one".to_string(), one), ("nan".to_string(), nan)];
    render_comparison(&odd, &e.merge, &dir.path().join("odd")).unwrap();

    let before = names_in(dir.path());
    assert_refused(
        render_comparison(&[], &e.merge, &dir.path().join("none")),
        "no traces",
    );
    let with_empty = vec![
        ("ours".to_string(), e.ours_merge.clone()),
        ("empty".to_string(), Trace::default()),
    ];
    assert_refused(
        render_comparison(&with_empty, &e.merge, &dir.path().join("empty")),
        "an empty trace",
    );
    assert_eq!(names_in(dir.path()), before);
    also_out("fig3_merge_comparison", |p| {
        render_comparison(&traces, &e.merge, p)
    });
    also_out("fig3_intersection_comparison", |p| {
        render_comparison(&x, &e.intersection, p)
    });
}

#[test]
fn histograms_of_time_to_merge() {
    let e = episodes();
    let dir = tempfile::tempdir().unwrap();
    // The episodes' own times, with spread around them for a shape.
    let ttc = |t: &Trace| {
        t.summary
            .as_ref()
            .and_then(|s| s.metrics.time_to_complete)
            .unwrap_or(5.0)
    };
    let spread = |centre: f64, n: usize| -> Vec<f64> {
        (0..n)
            .map(|k| centre + 1.5 * ((k as f64 * 0.618_033_988_7).fract() - 0.5))
            .collect()
    };
    let groups = vec![
        ("ours".to_string(), spread(ttc(&e.ours_merge), 60)),
        ("idm".to_string(), spread(ttc(&e.idm_merge), 60)),
    ];
    let stem = dir.path().join("hist");
    render_histograms(&groups, "time to merge (s)", "time to merge, merge", &stem).unwrap();
    check_pair(
        &stem,
        HISTOGRAM_SIZE,
        &[
            "ours",
            "idm",
            "n = 60",
            "mean",
            "time to merge (s)",
            "count",
        ],
    );
    assert_eq!(names_in(dir.path()), ["hist.png", "hist.svg"]);

    // Degenerate groups: empty, one value, all equal, NaN and infinities, all empty.
    let odd = vec![
        ("empty".to_string(), vec![]),
        ("single".to_string(), vec![3.6]),
        ("equal".to_string(), vec![2.0; 20]),
        ("nan".to_string(), vec![f64::NAN, 1.0, f64::INFINITY, 2.0]),
    ];
    let stem = dir.path().join("odd");
    render_histograms(&odd, "time to merge (s)", "odd", &stem).unwrap();
    also_out("hist_degenerate_groups", |p| {
        render_histograms(&odd, "time to merge (s)", "degenerate groups", p)
    });
    check_pair(
        &stem,
        HISTOGRAM_SIZE,
        &[
            "n = 0",
            "n = 1",
            "n = 20",
            "2 non-finite left out",
            "no values",
        ],
    );
    for (name, groups) in [
        (
            "all_empty",
            vec![("a".to_string(), vec![]), ("b".to_string(), vec![])],
        ),
        ("one_value", vec![("a".to_string(), vec![7.0])]),
        ("zeros", vec![("a".to_string(), vec![0.0; 5])]),
        ("all_nan", vec![("a".to_string(), vec![f64::NAN; 3])]),
        (
            "tiny",
            vec![("a".to_string(), vec![1e-300, 2e-300, 5e-300])],
        ),
    ] {
        render_histograms(&groups, "x", "", &dir.path().join(name)).unwrap();
    }
    // Many groups: overlaid outlines with a legend.
    let many: Vec<(String, Vec<f64>)> = (0..11)
        .map(|k| (format!("planner-{k}"), spread(2.0 + 0.3 * k as f64, 30)))
        .collect();
    let stem = dir.path().join("many");
    render_histograms(&many, "time to cross (s)", "many", &stem).unwrap();
    check_pair(
        &stem,
        HISTOGRAM_SIZE,
        &["planner-0", "planner-10", "n = 30"],
    );

    let before = names_in(dir.path());
    assert_refused(
        render_histograms(&[], "x", "t", &dir.path().join("none")),
        "no groups",
    );
    assert_refused(
        render_histograms(
            &[("a".to_string(), vec![-1e308, 1e308])],
            "x",
            "t",
            &dir.path().join("wide"),
        ),
        "too wide",
    );
    assert_eq!(names_in(dir.path()), before);
    also_out("hist_time_to_merge", |p| {
        render_histograms(
            &groups,
            "time to merge (s)",
            "time to merge, merge · seed 0",
            p,
        )
    });
}

#[test]
fn a_failed_rename_leaves_no_temporaries() {
    let e = episodes();
    let dir = tempfile::tempdir().unwrap();
    let stem = dir.path().join("f");
    // The SVG's final name is a non-empty directory: both files are drawn, the rename of the
    // SVG fails, and the error names it.
    std::fs::create_dir(dir.path().join("f.svg")).unwrap();
    std::fs::write(dir.path().join("f.svg").join("keep"), b"x").unwrap();
    let e = render_fig1(&e.idm_merge, &e.merge, &stem).unwrap_err();
    let PlotError::Draw { path, .. } = &e;
    assert!(path.ends_with("f.svg"), "{e}");
    assert!(dir.path().join("f.svg").join("keep").exists());
    let names = names_in(dir.path());
    assert!(
        names.iter().all(|n| !n.starts_with('.')),
        "temporaries left: {names:?}"
    );
}
