//! Tables I (merge) and II (intersection) from the per-episode records, built by polars.
//!
//! Rows: the paper's six metrics. Columns: the planners (the baselines, ours, then the
//! ablations, then any other planner), each cell mean +- std (sample std, n - 1) over the
//! episodes where the metric is defined, the success row with its 95% Wilson interval; then the
//! paper's own numbers in a labelled block. A companion table gives, for every planner against
//! ours, the two-proportion z-test's p-value on success and Welch t-tests' p-values on the
//! continuous metrics (unpaired), and, since every planner runs the same trials, the paired
//! tests beside them: McNemar's exact test on success, and the paired t-test and the Wilcoxon
//! signed-rank test on the per-trial differences of each metric (over the trials where both
//! planners' values are defined). Nothing is typed in except the paper's numbers ([`PAPER_MERGE`],
//! [`PAPER_INTERSECTION`]), which are labelled as the paper's.
//!
//! Metric definitions: time to merge/cross over the episodes that completed the maneuver; gap
//! over the episodes where it was defined (the minimum bumper-to-bumper gap during the
//! interaction); velocity and jerks over all episodes.

use crate::{
    Summary, TestResult, Z_95, mcnemar_exact, paired_t_test, two_proportion_z_test, welch_t_test,
    wilcoxon_signed_rank, wilson_interval,
};
use polars::prelude::*;
use std::collections::BTreeMap;

/// The continuous metrics: column, label (merge, intersection), unit.
pub const METRICS: [(&str, &str, &str, &str); 5] = [
    ("time_to_complete", "Time to merge", "Time to cross", "s"),
    ("min_gap", "Gap to vehicle", "Gap to vehicle", "m"),
    ("mean_velocity", "Velocity", "Velocity", "m/s"),
    (
        "mean_abs_long_jerk",
        "Longitudinal jerk",
        "Longitudinal jerk",
        "m/s^3",
    ),
    (
        "mean_abs_angular_jerk",
        "Angular jerk",
        "Angular jerk",
        "rad/s^3",
    ),
];

/// The column order: the baselines, ours, the ablations, the reference.
pub const PLANNER_ORDER: [&str; 8] = [
    "ap-ih",
    "cc-mpc",
    "ap-mp",
    "ours",
    "ours-noprobe",
    "ours-nocvar",
    "ours-flat",
    "idm",
];

/// One planner's numbers in one scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerStats {
    pub planner: String,
    pub episodes: u64,
    pub successes: u64,
    /// In the order of [`METRICS`].
    pub metrics: Vec<Summary>,
}

impl PlannerStats {
    pub fn success_rate(&self) -> f64 {
        self.successes as f64 / self.episodes.max(1) as f64
    }
}

/// The paper's numbers for one scenario (Table I or II): success rate and (mean, std) of each
/// metric, for AP-IH, CC-MPC, AP-MP and ours.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperTable {
    pub success: [f64; 4],
    pub metrics: [[(f64, f64); 4]; 5],
}

/// The paper's planners, in its column order.
pub const PAPER_PLANNERS: [&str; 4] = ["ap-ih", "cc-mpc", "ap-mp", "ours"];

/// Table I of the paper (lane merge, 500 runs per planner).
pub const PAPER_MERGE: PaperTable = PaperTable {
    success: [0.82, 0.87, 0.92, 0.96],
    metrics: [
        [(6.80, 1.34), (4.72, 1.65), (5.25, 1.42), (2.03, 1.38)],
        [(9.54, 3.60), (9.84, 2.10), (8.10, 2.20), (7.60, 2.29)],
        [(8.35, 1.06), (7.90, 1.08), (8.01, 1.17), (8.88, 1.02)],
        [(0.31, 0.18), (0.28, 0.19), (0.21, 0.22), (0.22, 0.16)],
        [
            (0.0152, 0.0121),
            (0.0184, 0.0110),
            (0.0176, 0.0105),
            (0.0149, 0.0098),
        ],
    ],
};

/// Table II of the paper (unsignalled four-way intersection, 500 runs per planner).
pub const PAPER_INTERSECTION: PaperTable = PaperTable {
    success: [0.78, 0.84, 0.88, 0.94],
    metrics: [
        [(8.02, 2.04), (5.78, 1.90), (6.80, 2.90), (4.14, 1.87)],
        [(6.20, 2.10), (6.80, 2.00), (6.10, 1.90), (5.70, 2.00)],
        [(4.56, 0.78), (4.73, 0.72), (4.84, 0.67), (5.11, 0.61)],
        [(0.21, 0.15), (0.20, 0.16), (0.19, 0.14), (0.16, 0.13)],
        [(0.18, 0.12), (0.15, 0.11), (0.12, 0.10), (0.14, 0.11)],
    ],
};

/// A column of `df` as u64 (nulls as 0).
fn u64_column(df: &DataFrame, name: &str) -> PolarsResult<Vec<u64>> {
    Ok(df
        .column(name)?
        .cast(&DataType::UInt64)?
        .u64()?
        .iter()
        .map(|x| x.unwrap_or(0))
        .collect())
}

/// A column of `df` as f64 (nulls as NaN).
fn f64_column(df: &DataFrame, name: &str) -> PolarsResult<Vec<f64>> {
    Ok(df
        .column(name)?
        .cast(&DataType::Float64)?
        .f64()?
        .iter()
        .map(|x| x.unwrap_or(f64::NAN))
        .collect())
}

/// A text column of `df` (nulls as "").
fn str_column(df: &DataFrame, name: &str) -> PolarsResult<Vec<String>> {
    Ok(df
        .column(name)?
        .str()?
        .iter()
        .map(|x| x.unwrap_or("").to_string())
        .collect())
}

/// A column of `df` as optional f64 (nulls as `None`; NaN stays NaN).
fn opt_f64_column(df: &DataFrame, name: &str) -> PolarsResult<Vec<Option<f64>>> {
    Ok(df
        .column(name)?
        .cast(&DataType::Float64)?
        .f64()?
        .iter()
        .collect())
}

/// The rows of `df` grouped by the text of the columns `by` (nulls as ""), groups in key order.
fn groups(df: &DataFrame, by: &[&str]) -> PolarsResult<BTreeMap<Vec<String>, Vec<usize>>> {
    let keys = by
        .iter()
        .map(|c| str_column(df, c))
        .collect::<PolarsResult<Vec<_>>>()?;
    let mut out: BTreeMap<Vec<String>, Vec<usize>> = BTreeMap::new();
    for i in 0..df.height() {
        out.entry(keys.iter().map(|k| k[i].clone()).collect())
            .or_default()
            .push(i);
    }
    Ok(out)
}

/// The mean of the non-null values of `xs` at `rows` (NaN where there are none).
fn mean_of_present(xs: &[Option<f64>], rows: &[usize]) -> f64 {
    let present: Vec<f64> = rows.iter().filter_map(|&i| xs[i]).collect();
    if present.is_empty() {
        f64::NAN
    } else {
        Summary::of(present).mean
    }
}

/// Per-planner statistics of one scenario's records (planners in [`PLANNER_ORDER`], others
/// after in name order). A metric's summary is over its finite values (undefined metrics are
/// null or NaN in the records).
pub fn planner_stats(df: &DataFrame) -> PolarsResult<Vec<PlannerStats>> {
    let success = u64_column(df, "success")?;
    let metrics = METRICS
        .iter()
        .map(|(m, ..)| f64_column(df, m))
        .collect::<PolarsResult<Vec<_>>>()?;
    let mut stats: Vec<PlannerStats> = groups(df, &["planner"])?
        .into_iter()
        .map(|(key, rows)| PlannerStats {
            planner: key[0].clone(),
            episodes: rows.len() as u64,
            successes: rows.iter().map(|&i| success[i]).sum(),
            metrics: metrics
                .iter()
                .map(|x| Summary::of(rows.iter().map(|&i| x[i])))
                .collect(),
        })
        .collect();
    let rank = |p: &str| {
        PLANNER_ORDER
            .iter()
            .position(|q| *q == p)
            .unwrap_or(PLANNER_ORDER.len())
    };
    stats.sort_by(|a, b| {
        rank(&a.planner)
            .cmp(&rank(&b.planner))
            .then(a.planner.cmp(&b.planner))
    });
    Ok(stats)
}

/// Per trial `(seed, trial)`: success and the metrics of [`METRICS`] (NaN where undefined).
pub type PerTrial = BTreeMap<(u64, u32), (bool, Vec<f64>)>;

/// The rows of `df` by trial, grouped by `key` (a row's group; `None` leaves the row out).
pub fn per_trial_by<K: Ord>(
    df: &DataFrame,
    key: impl Fn(usize) -> Option<K>,
) -> PolarsResult<BTreeMap<K, PerTrial>> {
    let seed = df.column("seed")?.cast(&DataType::UInt64)?;
    let seed = seed.u64()?;
    let trial = df.column("trial")?.cast(&DataType::UInt32)?;
    let trial = trial.u32()?;
    let success = df.column("success")?.bool()?.clone();
    let mut metrics = Vec::new();
    for (m, ..) in METRICS {
        metrics.push(df.column(m)?.cast(&DataType::Float64)?.f64()?.clone());
    }
    let mut out: BTreeMap<K, PerTrial> = BTreeMap::new();
    for i in 0..df.height() {
        let (Some(k), Some(s), Some(t)) = (key(i), seed.get(i), trial.get(i)) else {
            continue;
        };
        let values = metrics
            .iter()
            .map(|c| c.get(i).unwrap_or(f64::NAN))
            .collect();
        out.entry(k)
            .or_default()
            .insert((s, t), (success.get(i).unwrap_or(false), values));
    }
    Ok(out)
}

/// Two runs of the same trials (same seed and trial: the same start, human and noise) compared
/// pair by pair: what the paired tests read.
#[derive(Debug, Clone, PartialEq)]
pub struct Pairing {
    /// Trials both ran.
    pub pairs: usize,
    /// Pairs in which only this run succeeded, and in which only the other did.
    pub only_this: u64,
    pub only_other: u64,
    /// Per metric (in the order of [`METRICS`]): this run's value less the other's on each pair
    /// where both are defined (the time to complete: where both completed).
    pub diffs: Vec<Vec<f64>>,
}

impl Pairing {
    /// `this` against `other` on the trials both ran.
    pub fn of(this: &PerTrial, other: &PerTrial) -> Self {
        let mut p = Self {
            pairs: 0,
            only_this: 0,
            only_other: 0,
            diffs: vec![Vec::new(); METRICS.len()],
        };
        for (key, (s_this, m_this)) in this {
            let Some((s_other, m_other)) = other.get(key) else {
                continue;
            };
            p.pairs += 1;
            p.only_this += u64::from(*s_this && !*s_other);
            p.only_other += u64::from(!*s_this && *s_other);
            for (k, d) in p.diffs.iter_mut().enumerate() {
                let x = m_this[k] - m_other[k];
                if x.is_finite() {
                    d.push(x);
                }
            }
        }
        p
    }
}

/// One planner paired with `ours` on the trials both ran.
#[derive(Debug, Clone, PartialEq)]
pub struct PairedWithOurs {
    pub planner: String,
    /// This planner against `ours`.
    pub pairing: Pairing,
}

fn paired_with_ours(df: &DataFrame, stats: &[PlannerStats]) -> PolarsResult<Vec<PairedWithOurs>> {
    let planner = df.column("planner")?.str()?.clone();
    let all = per_trial_by(df, |i| planner.get(i).map(str::to_string))?;
    let Some(ours) = all.get("ours") else {
        return Ok(Vec::new());
    };
    Ok(stats
        .iter()
        .filter(|s| s.planner != "ours")
        .filter_map(|st| {
            let this = all.get(&st.planner)?;
            Some(PairedWithOurs {
                planner: st.planner.clone(),
                pairing: Pairing::of(this, ours),
            })
        })
        .collect())
}

/// One scenario's table.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioTable {
    /// `merge` or `intersection`.
    pub scenario: String,
    pub stats: Vec<PlannerStats>,
    /// Every other planner paired with `ours` (empty without `ours`).
    pub paired: Vec<PairedWithOurs>,
}

/// `x` with as many decimals as its size needs (2 at 1 and above, 3 above 0.1, 4 above 0.01),
/// in scientific notation below that (a metric that is nearly zero, such as the angular jerk of
/// a straight crossing, keeps its digits instead of printing as 0.0000).
fn num(x: f64, scale: f64) -> String {
    if !x.is_finite() {
        return "-".into();
    }
    if scale == 0.0 {
        return "0".into();
    }
    if scale < 0.01 {
        return format!("{x:.2e}");
    }
    let d = if scale >= 1.0 {
        2
    } else if scale >= 0.1 {
        3
    } else {
        4
    };
    format!("{x:.d$}")
}

fn mean_std(mean: f64, std: f64) -> String {
    if !mean.is_finite() {
        return "-".into();
    }
    let scale = mean.abs().max(if std.is_finite() { std } else { 0.0 });
    if std.is_finite() {
        format!("{} ± {}", num(mean, scale), num(std, scale))
    } else {
        num(mean, scale)
    }
}

/// A p-value as the tables print it (`< 1e-16`, scientific below 0.001, `-` when undefined).
pub fn format_p_value(t: &TestResult) -> String {
    if !t.p_value.is_finite() {
        "-".into()
    } else if t.p_value < 1e-16 {
        "< 1e-16".into()
    } else if t.p_value < 0.001 {
        format!("{:.1e}", t.p_value)
    } else {
        format!("{:.3}", t.p_value)
    }
}

impl ScenarioTable {
    pub fn new(scenario: &str, df: &DataFrame) -> PolarsResult<Self> {
        let stats = planner_stats(df)?;
        let paired = paired_with_ours(df, &stats)?;
        Ok(Self {
            scenario: scenario.to_string(),
            stats,
            paired,
        })
    }

    /// The paper's table for this scenario.
    pub fn paper(&self) -> Option<&'static PaperTable> {
        match self.scenario.as_str() {
            "merge" => Some(&PAPER_MERGE),
            "intersection" => Some(&PAPER_INTERSECTION),
            _ => None,
        }
    }

    fn label(&self, k: usize) -> String {
        let (column, merge, cross, unit) = METRICS[k];
        let name = match self.scenario.as_str() {
            "intersection" => cross,
            "merge" => merge,
            // Other scenarios name their completion generically.
            _ if column == "time_to_complete" => "Time to complete",
            _ => merge,
        };
        format!("{name} ({unit})")
    }

    fn ours(&self) -> Option<&PlannerStats> {
        self.stats.iter().find(|s| s.planner == "ours")
    }

    /// The rows as cells: header, then one row per metric.
    fn cells(&self) -> Vec<Vec<String>> {
        let paper = self.paper();
        let mut header = vec!["Metric".to_string()];
        header.extend(self.stats.iter().map(|s| s.planner.clone()));
        if paper.is_some() {
            header.extend(PAPER_PLANNERS.iter().map(|p| format!("paper: {p}")));
        }
        let mut rows = vec![header];
        let mut success = vec!["Success rate (95% CI)".to_string()];
        for s in &self.stats {
            let (lo, hi) = wilson_interval(s.successes, s.episodes, Z_95);
            success.push(format!(
                "{:.1}% [{:.1}, {:.1}] (n={})",
                100.0 * s.success_rate(),
                100.0 * lo,
                100.0 * hi,
                s.episodes
            ));
        }
        if let Some(p) = paper {
            success.extend(p.success.iter().map(|x| format!("{:.0}%", 100.0 * x)));
        }
        rows.push(success);
        for k in 0..METRICS.len() {
            let mut row = vec![self.label(k)];
            for s in &self.stats {
                row.push(mean_std(s.metrics[k].mean, s.metrics[k].std));
            }
            if let Some(p) = paper {
                row.extend(p.metrics[k].iter().map(|(m, sd)| mean_std(*m, *sd)));
            }
            rows.push(row);
        }
        rows
    }

    /// The p-values against ours: header, then success and each metric.
    fn p_cells(&self) -> Vec<Vec<String>> {
        let Some(ours) = self.ours() else {
            return Vec::new();
        };
        let others: Vec<&PlannerStats> =
            self.stats.iter().filter(|s| s.planner != "ours").collect();
        let mut header = vec!["Test against ours".to_string()];
        header.extend(others.iter().map(|s| s.planner.clone()));
        let mut rows = vec![header];
        let mut success = vec!["Success (two-proportion z)".to_string()];
        for s in &others {
            success.push(format_p_value(&two_proportion_z_test(
                s.successes,
                s.episodes,
                ours.successes,
                ours.episodes,
            )));
        }
        rows.push(success);
        for k in 0..METRICS.len() {
            let mut row = vec![format!("{} (Welch t)", self.label(k))];
            for s in &others {
                row.push(format_p_value(&welch_t_test(
                    &s.metrics[k],
                    &ours.metrics[k],
                )));
            }
            rows.push(row);
        }
        // The paired tests: every planner ran the same trials as ours.
        let paired = |s: &PlannerStats| self.paired.iter().find(|p| p.planner == s.planner);
        let cell = |s: &PlannerStats, f: &dyn Fn(&PairedWithOurs) -> TestResult| {
            paired(s).map_or("-".to_string(), |p| format_p_value(&f(p)))
        };
        let mut row = vec!["Success (McNemar exact, paired)".to_string()];
        for s in &others {
            row.push(cell(s, &|p| {
                mcnemar_exact(p.pairing.only_this, p.pairing.only_other)
            }));
        }
        rows.push(row);
        for k in 0..METRICS.len() {
            for (test, f) in [
                ("paired t", paired_t_test as fn(&[f64]) -> TestResult),
                ("Wilcoxon signed-rank", wilcoxon_signed_rank),
            ] {
                let mut row = vec![format!("{} ({test})", self.label(k))];
                for s in &others {
                    row.push(cell(s, &|p| f(&p.pairing.diffs[k])));
                }
                rows.push(row);
            }
        }
        let mut row = vec!["Pairs (same trials)".to_string()];
        for s in &others {
            row.push(paired(s).map_or("-".to_string(), |p| p.pairing.pairs.to_string()));
        }
        rows.push(row);
        rows
    }

    /// The table as Markdown.
    pub fn markdown(&self) -> String {
        markdown(&self.cells())
    }

    /// The p-values as Markdown.
    pub fn p_values_markdown(&self) -> String {
        markdown(&self.p_cells())
    }

    /// The table as LaTeX (booktabs), the paper's block after a vertical rule.
    pub fn latex(&self) -> String {
        let rows = self.cells();
        let ours_cols = self.stats.len();
        let paper_cols = rows[0].len() - 1 - ours_cols;
        let mut s = String::new();
        s.push_str(&format!(
            "\\begin{{tabular}}{{l{}{}}}\n\\toprule\n",
            "c".repeat(ours_cols),
            if paper_cols > 0 {
                format!("|{}", "c".repeat(paper_cols))
            } else {
                String::new()
            }
        ));
        let esc = |c: &str| {
            c.replace('%', "\\%")
                .replace('±', "$\\pm$")
                .replace("^3", "$^3$")
        };
        for (i, r) in rows.iter().enumerate() {
            let line: Vec<String> = r.iter().map(|c| esc(c)).collect();
            s.push_str(&line.join(" & "));
            s.push_str(" \\\\\n");
            if i == 0 {
                s.push_str("\\midrule\n");
            }
        }
        s.push_str("\\bottomrule\n\\end{tabular}\n");
        s
    }

    /// Long-format CSV: scenario, source (`this run` or `paper`), planner, metric, n, mean,
    /// std, ci_low, ci_high, p_vs_ours (unpaired: two-proportion z on success, Welch t on the
    /// metrics), p_paired_vs_ours (McNemar exact on success, paired t on the metrics),
    /// p_wilcoxon_vs_ours (the metrics' Wilcoxon signed-rank test).
    pub fn csv(&self) -> String {
        let mut s = String::from(
            "scenario,source,planner,metric,n,mean,std,ci_low,ci_high,p_vs_ours,p_paired_vs_ours,p_wilcoxon_vs_ours\n",
        );
        let ours = self.ours();
        for st in &self.stats {
            let (lo, hi) = wilson_interval(st.successes, st.episodes, Z_95);
            let versus = ours.filter(|_| st.planner != "ours");
            let paired = self.paired.iter().find(|p| p.planner == st.planner);
            let p = versus
                .map(|o| {
                    two_proportion_z_test(st.successes, st.episodes, o.successes, o.episodes)
                        .p_value
                        .to_string()
                })
                .unwrap_or_default();
            let mc = paired
                .map(|q| {
                    mcnemar_exact(q.pairing.only_this, q.pairing.only_other)
                        .p_value
                        .to_string()
                })
                .unwrap_or_default();
            s.push_str(&format!(
                "{},this run,{},success_rate,{},{},,{lo},{hi},{p},{mc},\n",
                self.scenario,
                st.planner,
                st.episodes,
                st.success_rate()
            ));
            for (k, (m, ..)) in METRICS.iter().enumerate() {
                let x = &st.metrics[k];
                let p = versus
                    .map(|o| welch_t_test(x, &o.metrics[k]).p_value.to_string())
                    .unwrap_or_default();
                let (pt, pw) = paired.map_or((String::new(), String::new()), |q| {
                    (
                        paired_t_test(&q.pairing.diffs[k]).p_value.to_string(),
                        wilcoxon_signed_rank(&q.pairing.diffs[k])
                            .p_value
                            .to_string(),
                    )
                });
                s.push_str(&format!(
                    "{},this run,{},{m},{},{},{},,,{p},{pt},{pw}\n",
                    self.scenario, st.planner, x.n, x.mean, x.std
                ));
            }
        }
        if let Some(paper) = self.paper() {
            for (j, p) in PAPER_PLANNERS.iter().enumerate() {
                s.push_str(&format!(
                    "{},paper,{p},success_rate,500,{},,,,,,\n",
                    self.scenario, paper.success[j]
                ));
                for (k, (m, ..)) in METRICS.iter().enumerate() {
                    let (mean, std) = paper.metrics[k][j];
                    s.push_str(&format!(
                        "{},paper,{p},{m},500,{mean},{std},,,,,\n",
                        self.scenario
                    ));
                }
            }
        }
        s
    }
}

/// One planner's outcomes against one human type.
#[derive(Debug, Clone, PartialEq)]
pub struct TypeRow {
    pub planner: String,
    pub human_type: String,
    pub episodes: u64,
    pub successes: u64,
    /// Episodes that ran into the time limit without completing: stand-offs (neither car goes,
    /// or the ego never finds its gap).
    pub stand_offs: u64,
    pub collisions: u64,
    /// Episodes that failed by the scenario's own rule (the merge's ramp end).
    pub ramp_ends: u64,
    /// Time to complete over the successful episodes.
    pub time: Summary,
    /// The share of episodes whose final belief names the true type (its most likely intent),
    /// from the records' [`crate::records::TRUE_TYPE_MOST_LIKELY`] column; NaN for planners
    /// without a belief or frames without the column.
    pub belief_names_type: f64,
    /// The same at the decision time ([`crate::records::TRUE_TYPE_AT_DECISION`]), over the
    /// episodes that reached one; NaN where none did or the frame lacks the column.
    pub belief_at_decision: f64,
    /// Episodes that reached a decision time (0 for frames without the column).
    pub decided: u64,
}

/// The outcomes by the interacting human's true type, per planner: where a planner's
/// failures come from. Rows: planners in [`PLANNER_ORDER`], types in the order aggressive,
/// neutral, cooperative (others after, by name).
#[derive(Debug, Clone, PartialEq)]
pub struct TypeTable {
    pub scenario: String,
    pub rows: Vec<TypeRow>,
}

impl TypeTable {
    pub fn new(scenario: &str, df: &DataFrame) -> PolarsResult<Self> {
        let outcome = str_column(df, "outcome")?;
        let time = f64_column(df, "time_to_complete")?;
        let optional = |name: &str| -> PolarsResult<Option<Vec<Option<f64>>>> {
            match df.column(name) {
                Ok(_) => opt_f64_column(df, name).map(Some),
                Err(_) => Ok(None),
            }
        };
        let verdicts = optional(crate::records::TRUE_TYPE_MOST_LIKELY)?;
        let at_decision = optional(crate::records::TRUE_TYPE_AT_DECISION)?;
        let decision_time = optional("decision_time")?;
        let mut rows: Vec<TypeRow> = groups(df, &["planner", "human_type"])?
            .into_iter()
            .map(|(key, idx)| {
                let count = |o: &str| idx.iter().filter(|&&i| outcome[i] == o).count() as u64;
                TypeRow {
                    planner: key[0].clone(),
                    human_type: key[1].clone(),
                    episodes: idx.len() as u64,
                    successes: count("success"),
                    stand_offs: count("time_limit"),
                    collisions: count("collision"),
                    ramp_ends: count("ramp_end"),
                    time: Summary::of(idx.iter().map(|&i| time[i])),
                    belief_names_type: verdicts
                        .as_ref()
                        .map_or(f64::NAN, |v| mean_of_present(v, &idx)),
                    belief_at_decision: at_decision
                        .as_ref()
                        .map_or(f64::NAN, |v| mean_of_present(v, &idx)),
                    decided: decision_time.as_ref().map_or(0, |d| {
                        idx.iter().filter(|&&i| d[i].is_some()).count() as u64
                    }),
                }
            })
            .collect();
        let rank = |p: &str| {
            PLANNER_ORDER
                .iter()
                .position(|q| *q == p)
                .unwrap_or(PLANNER_ORDER.len())
        };
        let type_rank = |t: &str| {
            ["aggressive", "neutral", "cooperative"]
                .iter()
                .position(|q| *q == t)
                .unwrap_or(3)
        };
        rows.sort_by(|a, b| {
            (
                rank(&a.planner),
                &a.planner,
                type_rank(&a.human_type),
                &a.human_type,
            )
                .cmp(&(
                    rank(&b.planner),
                    &b.planner,
                    type_rank(&b.human_type),
                    &b.human_type,
                ))
        });
        Ok(Self {
            scenario: scenario.to_string(),
            rows,
        })
    }

    fn cells(&self) -> Vec<Vec<String>> {
        let pct = |k: u64, n: u64| format!("{:.1}%", 100.0 * k as f64 / n.max(1) as f64);
        let share = |x: f64| {
            if x.is_finite() {
                format!("{:.1}%", 100.0 * x)
            } else {
                "-".to_string()
            }
        };
        let mut rows = vec![
            [
                "Planner",
                "Human type",
                "Episodes",
                "Success",
                "Stand-off (time limit)",
                "Collision",
                "Ramp end",
                "Time (s)",
                "Decided",
                "Belief names the type at the decision",
                "Final belief names the type",
            ]
            .map(String::from)
            .to_vec(),
        ];
        for r in &self.rows {
            rows.push(vec![
                r.planner.clone(),
                r.human_type.clone(),
                r.episodes.to_string(),
                pct(r.successes, r.episodes),
                pct(r.stand_offs, r.episodes),
                pct(r.collisions, r.episodes),
                pct(r.ramp_ends, r.episodes),
                mean_std(r.time.mean, r.time.std),
                pct(r.decided, r.episodes),
                share(r.belief_at_decision),
                share(r.belief_names_type),
            ]);
        }
        rows
    }

    /// The table as Markdown.
    pub fn markdown(&self) -> String {
        markdown(&self.cells())
    }

    /// CSV: scenario, planner, human_type, episodes, successes, stand_offs, collisions,
    /// ramp_ends, time_mean, time_std, decided, belief_at_decision, belief_names_type.
    pub fn csv(&self) -> String {
        let mut s = String::from(
            "scenario,planner,human_type,episodes,successes,stand_offs,collisions,ramp_ends,time_mean,time_std,decided,belief_at_decision,belief_names_type\n",
        );
        for r in &self.rows {
            s.push_str(&format!(
                "{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
                self.scenario,
                r.planner,
                r.human_type,
                r.episodes,
                r.successes,
                r.stand_offs,
                r.collisions,
                r.ramp_ends,
                r.time.mean,
                r.time.std,
                r.decided,
                r.belief_at_decision,
                r.belief_names_type
            ));
        }
        s
    }
}

fn markdown(rows: &[Vec<String>]) -> String {
    let Some(header) = rows.first() else {
        return String::new();
    };
    let mut s = format!("| {} |\n", header.join(" | "));
    s.push_str(&format!(
        "|{}\n",
        header
            .iter()
            .enumerate()
            .map(|(i, _)| if i == 0 { "---|" } else { "---:|" })
            .collect::<String>()
    ));
    for r in &rows[1..] {
        s.push_str(&format!("| {} |\n", r.join(" | ")));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_keep_their_digits_at_every_scale() {
        assert_eq!(num(6.8, 6.8), "6.80");
        assert_eq!(num(0.31, 0.31), "0.310");
        assert_eq!(num(0.0152, 0.0152), "0.0152");
        assert_eq!(num(3.4e-6, 3.4e-6), "3.40e-6");
        assert_eq!(num(0.0, 0.0), "0");
        assert_eq!(num(f64::NAN, 1.0), "-");
        assert_eq!(mean_std(2.5e-5, 1.25e-5), "2.50e-5 ± 1.25e-5");
    }

    /// The paired comparison joins on (seed, trial): discordant successes for McNemar, and the
    /// per-trial differences where both values are defined.
    #[test]
    fn planners_are_paired_with_ours_by_trial() {
        let nan = f64::NAN;
        let df = df!(
            "planner" => ["ours", "ours", "ours", "ours", "idm", "idm", "idm", "idm"],
            "seed" => [1u64, 1, 1, 2, 1, 1, 1, 3],
            "trial" => [0u32, 1, 2, 0, 2, 1, 0, 0],
            "success" => [true, true, false, true, true, false, false, true],
            "time_to_complete" => [4.0, 5.0, nan, 6.0, 7.5, nan, nan, 1.0],
            "min_gap" => [1.0, 2.0, 3.0, 4.0, 1.5, 2.5, 2.0, 9.0],
            "mean_velocity" => [5.0, 5.0, 5.0, 5.0, 6.0, 4.0, 5.5, 9.0],
            "mean_abs_long_jerk" => [1.0; 8],
            "mean_abs_angular_jerk" => [0.0; 8],
        )
        .unwrap();
        let t = ScenarioTable::new("merge", &df).unwrap();
        assert_eq!(t.paired.len(), 1);
        let p = &t.paired[0].pairing;
        // (1, 0), (1, 1), (1, 2) are pairs; idm (3, 0) and ours (2, 0) have no partner.
        assert_eq!(p.pairs, 3);
        // Trial 2: only idm succeeded; trials 0 and 1: only ours.
        assert_eq!((p.only_this, p.only_other), (1, 2));
        // Time: no trial where both completed; gap: idm - ours per trial 0, 1, 2.
        assert!(p.diffs[0].is_empty());
        assert_eq!(p.diffs[1], vec![1.0, 0.5, -1.5]);
        assert_eq!(p.diffs[2], vec![0.5, -1.0, 1.0]);
        let md = t.p_values_markdown();
        // McNemar on (1, 2): 2 P(X <= 1), X ~ Bin(3, 1/2) = 2 * 4/8 = 1.
        assert!(
            md.contains("| Success (McNemar exact, paired) | 1.000 |"),
            "{md}"
        );
        assert!(md.contains("| Pairs (same trials) | 3 |"), "{md}");
        assert!(md.contains("| Time to merge (s) (paired t) | - |"), "{md}");
        let csv = t.csv();
        assert!(csv.lines().all(|l| l.split(',').count() == 12), "{csv}");
    }

    #[test]
    fn outcomes_by_type_count_each_outcome() {
        let df = df!(
            "planner" => ["ours", "ours", "ours", "idm", "ours"],
            "human_type" => ["cooperative", "cooperative", "aggressive", "cooperative", "cooperative"],
            "outcome" => ["success", "time_limit", "collision", "success", "success"],
            "time_to_complete" => [Some(4.0), None, None, Some(7.0), Some(6.0)],
        )
        .unwrap();
        let t = TypeTable::new("intersection", &df).unwrap();
        let keys: Vec<(&str, &str)> = t
            .rows
            .iter()
            .map(|r| (r.planner.as_str(), r.human_type.as_str()))
            .collect();
        assert_eq!(
            keys,
            [
                ("ours", "aggressive"),
                ("ours", "cooperative"),
                ("idm", "cooperative")
            ]
        );
        let coop = &t.rows[1];
        assert_eq!(
            (
                coop.episodes,
                coop.successes,
                coop.stand_offs,
                coop.collisions
            ),
            (3, 2, 1, 0)
        );
        assert_eq!(coop.time.n, 2);
        assert!((coop.time.mean - 5.0).abs() < 1e-12);
        assert_eq!(t.rows[0].collisions, 1);
        let md = t.markdown();
        // Without the verdict column the belief's share is "-".
        assert!(
            md.contains(
                "| ours | cooperative | 3 | 66.7% | 33.3% | 0.0% | 0.0% | 5.00 ± 1.41 | 0.0% | - | - |"
            ),
            "{md}"
        );
        // With it (from the belief columns): ours' three cooperative episodes name the type in
        // two (the second's belief prefers neutral), idm has no belief.
        let with = df!(
            "planner" => ["ours", "ours", "ours", "idm", "ours"],
            "human_type" => ["cooperative", "cooperative", "aggressive", "cooperative", "cooperative"],
            "outcome" => ["success", "time_limit", "collision", "success", "success"],
            "time_to_complete" => [Some(4.0), None, None, Some(7.0), Some(6.0)],
            "belief_aggressive" => [Some(0.1), Some(0.2), Some(0.5), None, Some(0.3)],
            "belief_neutral" => [Some(0.2), Some(0.5), Some(0.3), None, Some(0.3)],
            "belief_cooperative" => [Some(0.7), Some(0.3), Some(0.2), None, Some(0.4)],
            "decision_time" => [Some(1.0), None, Some(2.0), Some(3.0), Some(1.5)],
            "decision_belief_aggressive" => [Some(0.6), None, Some(0.5), None, Some(0.1)],
            "decision_belief_neutral" => [Some(0.2), None, Some(0.3), None, Some(0.1)],
            "decision_belief_cooperative" => [Some(0.2), None, Some(0.2), None, Some(0.8)],
        )
        .unwrap();
        let with = crate::records::with_belief_verdict(with).unwrap();
        let v: Vec<Option<f64>> = with
            .column(crate::records::TRUE_TYPE_MOST_LIKELY)
            .unwrap()
            .f64()
            .unwrap()
            .iter()
            .collect();
        assert_eq!(v, [Some(1.0), Some(0.0), Some(1.0), None, Some(1.0)]);
        let t = TypeTable::new("intersection", &crate::records::without_beliefs(with)).unwrap();
        assert!((t.rows[1].belief_names_type - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(t.rows[0].belief_names_type, 1.0);
        assert!(t.rows[2].belief_names_type.is_nan());
        // At the decision: ours' first cooperative episode read it as aggressive, the second
        // never decided, the third read it right; idm decided without a belief.
        assert_eq!((t.rows[1].decided, t.rows[1].belief_at_decision), (2, 0.5));
        assert_eq!((t.rows[0].decided, t.rows[0].belief_at_decision), (1, 1.0));
        assert_eq!(t.rows[2].decided, 1);
        assert!(t.rows[2].belief_at_decision.is_nan());
        assert!(
            t.csv()
                .lines()
                .nth(2)
                .unwrap()
                .starts_with("intersection,ours,cooperative,3,2,1,0,0,5,")
        );
    }
}
