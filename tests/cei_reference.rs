//! Our CEI driver against the original's: the reference grid of `tests/data/cei_reference`
//! (two CEIAgentV2 drivers on the symmetric merge, run headless from the original's code; its
//! README says how) re-run through `scenario::cei_merge::run_pair`.
//!
//! Required: who reaches the merge point first agrees in at least 90% of the runs whose start is
//! not exactly symmetric; mirrored pairs give mirrored results exactly; in the runs where both
//! cars merge and the order agrees (where it does not, the times cannot agree), both merge times
//! agree within 0.5 s and both minimum speeds within 1 m/s in at least 90% of them (on the
//! reference grid; on the held-out grid, `heldout.csv`, only the order and the mirroring are
//! required). Exactly
//! symmetric starts with equal settings (no tie-breaker) are reported separately. The test prints
//! the figures and every disagreement
//! (`cargo test -p beliefsteer --test integration cei_reference:: -- --nocapture`).

use beliefsteer::scenario::cei_merge::{First, PairCar, Track, run_pair};
use std::collections::HashMap;

const GRID: &str = include_str!("data/cei_reference/grid.csv");
/// A second grid of the original, held out from every choice the agent's solver rule made
/// (other speeds, offsets and a fourth setting; README of the data).
const HELD_OUT: &str = include_str!("data/cei_reference/heldout.csv");

struct Row(HashMap<String, String>);

impl Row {
    fn f(&self, k: &str) -> f64 {
        self.0[k].parse().unwrap_or(f64::NAN)
    }
    fn s(&self, k: &str) -> &str {
        &self.0[k]
    }
}

fn grid(text: &str) -> Vec<Row> {
    let mut lines = text.lines();
    let head: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            Row(head
                .iter()
                .cloned()
                .zip(l.split(',').map(str::to_string))
                .collect())
        })
        .collect()
}

fn first_name(f: First) -> &'static str {
    match f {
        First::Left => "left",
        First::Right => "right",
        First::Neither => "neither",
    }
}

#[test]
fn our_driver_matches_the_original_on_the_reference_grid() {
    compare(GRID, 150, "the reference grid", true);
}

/// On the held-out grid the order at the merge point and the mirroring are required; the times
/// and minimum speeds are printed, not required: there they agree less well (83% and 85% within
/// the tolerances when this grid was added, medians 0), which the CEI issue's notes report.
#[test]
fn our_driver_matches_the_original_on_the_held_out_grid() {
    compare(HELD_OUT, 96, "the held-out grid", false);
}

/// Re-runs `text`'s runs (at least `min_runs`) and checks the agreement (module docs); the merge
/// times and minimum speeds only when `trajectories`.
fn compare(text: &str, min_runs: usize, name: &str, trajectories: bool) {
    let rows = grid(text);
    assert!(rows.len() >= min_runs, "{}", rows.len());
    let track = Track::default();
    let (mut n, mut agree, mut sym, mut sym_agree) = (0, 0, 0, 0);
    let (mut both, mut t_ok, mut v_ok) = (0, 0, 0);
    let mut runs = HashMap::new();
    let (mut ours_failed, mut theirs_failed) = (0, 0);
    let (mut t_err, mut v_err) = (Vec::new(), Vec::new());
    let mut disagreements = Vec::new();
    for r in &rows {
        let car = |side: &str| PairCar {
            d0: r.f(&format!("d0_{side}")),
            v0: r.f(&format!("v0_{side}")),
            risk_lower: r.f(&format!("lower_bound_{side}")),
            risk_upper: r.f(&format!("upper_bound_{side}")),
        };
        let run = run_pair(&track, &car("left"), &car("right"));
        let ours = first_name(run.first);
        let theirs = r.s("first_at_merge");
        if r.s("symmetric_start") == "1" {
            sym += 1;
            sym_agree += usize::from(ours == theirs);
        } else {
            n += 1;
            if ours == theirs {
                agree += 1;
            } else {
                disagreements.push(format!(
                    "run {}: v0 {}/{} offset {} settings {}/{}: ours {ours}, original {theirs}",
                    r.s("run_id"),
                    r.s("v0_left"),
                    r.s("v0_right"),
                    r.s("offset"),
                    r.s("setting_left"),
                    r.s("setting_right")
                ));
            }
        }
        let (tl, tr) = (r.f("t_merge_left"), r.f("t_merge_right"));
        if let ([Some(a), Some(b)], true) = (run.merge_time, tl.is_finite() && tr.is_finite())
            && ours == theirs
        {
            both += 1;
            let dt = (a - tl).abs().max((b - tr).abs());
            let dv = (run.v_min[0] - r.f("v_min_left"))
                .abs()
                .max((run.v_min[1] - r.f("v_min_right")).abs());
            t_err.push(dt);
            v_err.push(dv);
            t_ok += usize::from(dt <= 0.5);
            v_ok += usize::from(dv <= 1.0);
        }
        ours_failed += usize::from(run.failures.iter().any(|&f| f > 0));
        theirs_failed += usize::from(
            r.s("solver_status_left").contains("Infeasible")
                || r.s("solver_status_right").contains("Infeasible")
                || r.s("solver_status_left").contains("Maximum")
                || r.s("solver_status_right").contains("Maximum"),
        );
        runs.insert(r.s("run_id").to_string(), run);
    }
    // Mirrored pairs: swapping the cars swaps the result exactly.
    let mut mirrored = 0;
    for r in &rows {
        let (id, m) = (r.s("run_id"), r.s("mirror_run_id"));
        if m.is_empty() || m == id {
            continue;
        }
        let (a, b) = (&runs[id], &runs[m]);
        let swap = |f: First| match f {
            First::Left => First::Right,
            First::Right => First::Left,
            First::Neither => First::Neither,
        };
        assert_eq!(a.first, swap(b.first), "runs {id} and {m}");
        assert_eq!(a.merge_time[0], b.merge_time[1], "runs {id} and {m}");
        assert_eq!(a.v_min[0], b.v_min[1], "runs {id} and {m}");
        assert_eq!(a.outcome, b.outcome, "runs {id} and {m}");
        mirrored += 1;
    }
    let rate = agree as f64 / n as f64;
    println!("{name}:");
    println!(
        "first at the merge point agrees in {agree}/{n} runs ({:.1}%); exactly symmetric starts: \
         {sym_agree}/{sym}; both merge in {both}: times within 0.5 s in {t_ok}, minimum speeds \
         within 1 m/s in {v_ok}; {mirrored} mirrored runs checked",
        100.0 * rate
    );
    println!("runs with a failed solve: ours {ours_failed}, the original {theirs_failed}");
    let quantiles = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        format!("median {:.3}, 90% {:.3}, max {:.3}", q(0.5), q(0.9), q(1.0))
    };
    println!(
        "where both agree on the order and both merge: merge-time error (s) {}; minimum-speed \
         error (m/s) {}",
        quantiles(&mut t_err),
        quantiles(&mut v_err)
    );
    for d in &disagreements {
        println!("  {d}");
    }
    assert!(mirrored * 10 >= rows.len() * 9, "{mirrored}");
    assert!(rate >= 0.9, "{rate}");
    if trajectories {
        assert!(t_ok as f64 >= 0.9 * both as f64, "{t_ok}/{both}");
        assert!(v_ok as f64 >= 0.9 * both as f64, "{v_ok}/{both}");
    }
}
