//! Parameter sweeps: a sweep file names a base experiment (scenarios, planners, trials per point,
//! the experiment seed, optionally a base planner file) and a grid over dotted planner keys,
//! as a cartesian product (`[grid]`) or an explicit list of points (`[[points]]`).
//!
//! ```toml
//! name = "alpha_lambda"
//! scenarios = ["merge", "intersection"]
//! planners = ["ours"]
//! trials = 500
//! seed = 2026
//!
//! [grid]
//! "planner.ours.alpha" = [0.05, 0.1, 0.15, 0.2]
//! "planner.ours.lambda_h" = [0.0, 0.25, 0.5, 1.0, 2.0]
//! ```
//!
//! A key is `planner.` and then a path into the planner file (`experiments/planner.toml`):
//! `planner.ours.alpha`, `planner.ours.cost.safe_gap`, `planner.cc-mpc.epsilon`; or
//! `scenario.merge.` / `scenario.intersection.` and a path into that built-in scenario file:
//! `scenario.merge.initial.ego_speed` (values may be arrays of numbers, such as intervals).
//! Every point is the base planner file (and the scenario files it touches) with its values set,
//! parsed and validated exactly as those files are,
//! so an unknown key, a value of the wrong type or one out of range is refused before anything
//! runs, with the key, the value and what is allowed. Points of a cartesian grid are ordered with
//! the last key varying fastest. Every point runs the same trials of the same seed (paired).

use crate::config::Choice;
use crate::experiment::runner::{Job, RunOptions};
use crate::planner::{PLANNER_TOML, PlannerConfig, PlannerKind};
use crate::scenario::{Scenario, ScenarioKind};
use serde::Deserialize;
use std::path::Path;

/// Why a sweep file was refused (one line, naming the file and the key): the configuration
/// loader's one error type.
pub use crate::config::ConfigError as SweepError;
use crate::config::{ConfigFile, FieldError, Source};

/// A sweep file as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSweep {
    name: Option<String>,
    #[serde(default = "both")]
    scenarios: Vec<ScenarioKind>,
    #[serde(default = "ours")]
    planners: Vec<PlannerKind>,
    trials: u32,
    #[serde(default = "evaluation_seed")]
    seed: u64,
    /// A planner file (relative to the sweep file) the points start from.
    planner_config: Option<String>,
    grid: Option<toml::Table>,
    points: Option<Vec<toml::Table>>,
}

fn both() -> Vec<ScenarioKind> {
    ScenarioKind::PAPER.to_vec()
}

fn ours() -> Vec<PlannerKind> {
    vec![PlannerKind::Ours]
}

fn evaluation_seed() -> u64 {
    2026
}

/// One value of a swept key.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Number(f64),
    Bool(bool),
    Text(String),
}

impl Value {
    fn from_toml(v: &toml::Value) -> Option<Self> {
        match v {
            toml::Value::Float(x) => Some(Self::Number(*x)),
            toml::Value::Integer(i) => Some(Self::Number(*i as f64)),
            toml::Value::Boolean(b) => Some(Self::Bool(*b)),
            toml::Value::String(s) => Some(Self::Text(s.clone())),
            // An array of numbers (an interval such as `initial.ego_speed`): kept as its text.
            toml::Value::Array(a)
                if a.iter()
                    .all(|x| matches!(x, toml::Value::Float(_) | toml::Value::Integer(_))) =>
            {
                Some(Self::Text(v.to_string()))
            }
            _ => None,
        }
    }

    /// The value as a number (`true` is 1), for tables and plots; `None` for text.
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Self::Number(x) => Some(*x),
            Self::Bool(b) => Some(f64::from(u8::from(*b))),
            Self::Text(_) => None,
        }
    }
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Number(x) => write!(f, "{x}"),
            Self::Bool(b) => write!(f, "{b}"),
            Self::Text(s) => write!(f, "{s}"),
        }
    }
}

/// One point of a sweep: its values of the swept keys and the planner parameters they make.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// Position in the sweep (0-based); also its name, `p000`, `p001`, ...
    pub index: usize,
    /// `(key, value)` in the sweep's key order.
    pub values: Vec<(String, Value)>,
    pub config: PlannerConfig,
    /// The scenario files this point changes (`scenario.*` keys), validated: the built-in file
    /// of that kind with the point's values set, as TOML text. Scenarios not listed are the
    /// built-in ones.
    pub scenario_files: Vec<(ScenarioKind, String)>,
}

impl Point {
    /// The scenario of `kind` at this point.
    pub fn scenario(&self, kind: ScenarioKind) -> Scenario {
        match self.scenario_files.iter().find(|(k, _)| *k == kind) {
            Some((_, text)) => Scenario::from_toml_str(text, "a sweep point")
                .expect("validated when the sweep was read"),
            None => Scenario::builtin(kind),
        }
    }

    pub fn name(&self) -> String {
        format!("p{:03}", self.index)
    }

    /// `planner.ours.alpha = 0.1, planner.ours.lambda_h = 0.5`.
    pub fn label(&self) -> String {
        self.values
            .iter()
            .map(|(k, v)| format!("{k} = {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// A parsed, validated sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    pub name: String,
    pub scenarios: Vec<ScenarioKind>,
    pub planners: Vec<PlannerKind>,
    pub trials: u32,
    pub seed: u64,
    /// The swept keys, in order.
    pub keys: Vec<String>,
    pub points: Vec<Point>,
}

/// Sweeps larger than this are refused (a typo in a grid should not start a year of work).
pub const MAX_POINTS: usize = 10_000;

impl Sweep {
    /// Reads and validates a sweep file (its `planner_config` relative to its folder; its name,
    /// unless it gives one, the file's stem).
    pub fn from_path(path: &Path) -> Result<Self, SweepError> {
        crate::config::read(path)
    }

    /// Parses and validates a sweep file's text; `base_dir` resolves its `planner_config`, and
    /// `default_name` names a sweep without `name`.
    pub fn from_toml_str(
        text: &str,
        source: &str,
        base_dir: &Path,
        default_name: &str,
    ) -> Result<Self, SweepError> {
        let table = crate::config::parse_table(text, source)?;
        let mut raw: RawSweep =
            crate::config::deserialize(toml::Value::Table(table)).map_err(|e| e.in_file(source))?;
        raw.name = raw.name.or_else(|| Some(default_name.to_string()));
        let src = Source {
            name: source.to_string(),
            dir: base_dir.to_path_buf(),
        };
        <Self as ConfigFile>::validate(raw, &src).map_err(|e| e.in_file(source))
    }
}

impl ConfigFile for Sweep {
    type Raw = RawSweep;

    fn validate(raw: RawSweep, source: &Source) -> Result<Self, FieldError> {
        let base_dir = source.dir.as_path();
        let default_name = source.stem();
        // Where a problem with the swept points is reported.
        let at = if raw.points.is_some() && raw.grid.is_none() {
            "points"
        } else {
            "grid"
        };
        let fail = |m: String| FieldError::message(at, m);
        if raw.trials == 0 {
            return Err(FieldError::new("trials", 0, "must be at least 1"));
        }
        if raw.scenarios.is_empty() {
            return Err(FieldError::message(
                "scenarios",
                "is empty: name at least one",
            ));
        }
        if raw.planners.is_empty() {
            return Err(FieldError::message(
                "planners",
                "is empty: name at least one",
            ));
        }
        let base_text = match &raw.planner_config {
            None => PLANNER_TOML.to_string(),
            Some(p) => {
                let path = base_dir.join(p);
                std::fs::read_to_string(&path).map_err(|e| {
                    FieldError::new(
                        "planner_config",
                        format!("{p:?}"),
                        format!("cannot read {}: {e}", path.display()),
                    )
                })?
            }
        };
        let base: toml::Table = base_text
            .parse()
            .map_err(|e: toml::de::Error| FieldError::message("planner_config", e.message()))?;
        let combos: Vec<Vec<(String, toml::Value)>> = match (&raw.grid, &raw.points) {
            (Some(_), Some(_)) => {
                return Err(FieldError::message(
                    "(top level)",
                    "both `[grid]` and `[[points]]`: give one (a cartesian grid or a list)",
                ));
            }
            (None, None) => {
                return Err(FieldError::message(
                    "(top level)",
                    "no `[grid]` or `[[points]]`: nothing to sweep",
                ));
            }
            (Some(grid), None) => cartesian(grid).map_err(fail)?,
            (None, Some(points)) => {
                if points.is_empty() {
                    return Err(fail("`[[points]]` is empty".into()));
                }
                points
                    .iter()
                    .map(|p| p.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
                    .collect()
            }
        };
        if combos.len() > MAX_POINTS {
            return Err(fail(format!(
                "{} points: at most {MAX_POINTS} per sweep",
                combos.len()
            )));
        }
        // The keys, in order of first appearance.
        let mut keys: Vec<String> = Vec::new();
        for c in &combos {
            for (k, _) in c {
                if !keys.contains(k) {
                    keys.push(k.clone());
                }
            }
        }
        let scenarios = dedup(raw.scenarios);
        let mut points = Vec::with_capacity(combos.len());
        for (index, combo) in combos.into_iter().enumerate() {
            let mut table = base.clone();
            // Scenario files this point changes, as TOML tables (the built-in file first).
            let mut scenario_tables: Vec<(ScenarioKind, toml::Table)> = Vec::new();
            let mut values = Vec::new();
            for (key, v) in combo {
                let shown = v.to_string();
                let value = Value::from_toml(&v).ok_or_else(|| {
                    fail(format!(
                        "point {index}: `{key}` = {shown}: a swept value must be a number, a \
                         boolean, a string or an array of numbers"
                    ))
                })?;
                if let Some(rest) = key.strip_prefix("scenario.") {
                    let (kind, path) = scenario_key(rest, &scenarios)
                        .map_err(|m| fail(format!("point {index}: key `{key}`: {m}")))?;
                    let at = match scenario_tables.iter().position(|(k, _)| *k == kind) {
                        Some(i) => i,
                        None => {
                            let t: toml::Table = kind
                                .builtin_text()
                                .parse()
                                .expect("the built-in scenario files are valid TOML (tested)");
                            scenario_tables.push((kind, t));
                            scenario_tables.len() - 1
                        }
                    };
                    set_path(&mut scenario_tables[at].1, &key, path, v)
                        .map_err(|m| fail(format!("point {index}: {m}")))?;
                } else {
                    set_key(&mut table, &key, v)
                        .map_err(|m| fail(format!("point {index}: {m}")))?;
                }
                values.push((key, value));
            }
            let text = toml::to_string(&table)
                .map_err(|e| fail(format!("point {index}: cannot write its planner file: {e}")))?;
            let label = values
                .iter()
                .map(|(k, v)| format!("{k} = {v}"))
                .collect::<Vec<_>>()
                .join(", ");
            let point_source = Source {
                name: format!("point {index} ({label})"),
                dir: base_dir.to_path_buf(),
            };
            let config = crate::config::parse::<PlannerConfig>(&text, &point_source)
                .map_err(|e| fail(e.to_string()))?;
            let mut scenario_files = Vec::new();
            for (kind, t) in scenario_tables {
                let text = toml::to_string(&t).map_err(|e| {
                    fail(format!(
                        "point {index}: cannot write its scenario file: {e}"
                    ))
                })?;
                Scenario::from_toml_str(&text, &format!("point {index} ({label})"))
                    .map_err(|e| fail(e.to_string()))?;
                scenario_files.push((kind, text));
            }
            points.push(Point {
                index,
                values,
                config,
                scenario_files,
            });
        }
        Ok(Self {
            name: raw.name.unwrap_or(default_name),
            scenarios,
            planners: dedup(raw.planners),
            trials: raw.trials,
            seed: raw.seed,
            keys,
            points,
        })
    }
}

impl Sweep {
    /// Episodes in the whole sweep.
    pub fn episodes(&self) -> u64 {
        self.points.len() as u64
            * self.scenarios.len() as u64
            * self.planners.len() as u64
            * u64::from(self.trials)
    }

    /// Every episode of the sweep on its trials `0..trials`, in the sweep's own order (point,
    /// scenario, planner, trial): the order its shards are dealt from.
    pub fn jobs(&self, trials: u32) -> Vec<Job> {
        let mut jobs = Vec::new();
        for p in &self.points {
            for &scenario in &self.scenarios {
                for &planner in &self.planners {
                    for trial in 0..trials {
                        jobs.push(Job {
                            scenario,
                            planner,
                            seed: self.seed,
                            trial,
                            point: p.index as u32,
                        });
                    }
                }
            }
        }
        jobs
    }

    /// Puts `jobs` in the order they run: trial-major, so that all points advance together.
    pub fn trial_major(jobs: &mut [Job]) {
        jobs.sort_by_key(|j| (j.trial, j.point, j.scenario, j.planner.name()));
    }

    /// The runner's options for this sweep: each point's planner file and the scenarios it
    /// changes, B = `batch`, no traces.
    pub fn run_options(&self, batch: usize) -> RunOptions {
        RunOptions {
            batch,
            configs: self.points.iter().map(|p| p.config.clone()).collect(),
            scenarios: self
                .points
                .iter()
                .flat_map(|p| {
                    p.scenario_files
                        .iter()
                        .map(move |(kind, _)| (p.index as u32, p.scenario(*kind)))
                })
                .collect(),
            traces: false,
        }
    }
}

fn dedup<T: PartialEq + Copy>(v: Vec<T>) -> Vec<T> {
    let mut out: Vec<T> = Vec::new();
    for x in v {
        if !out.contains(&x) {
            out.push(x);
        }
    }
    out
}

/// The cartesian product of a `[grid]` table, the last key varying fastest.
#[allow(clippy::type_complexity)]
fn cartesian(grid: &toml::Table) -> Result<Vec<Vec<(String, toml::Value)>>, String> {
    if grid.is_empty() {
        return Err("`[grid]` is empty: give at least one key".into());
    }
    let mut axes: Vec<(String, Vec<toml::Value>)> = Vec::new();
    for (key, v) in grid {
        match v {
            toml::Value::Array(values) if !values.is_empty() => {
                axes.push((key.clone(), values.clone()));
            }
            toml::Value::Array(_) => {
                return Err(format!("grid `{key}` = []: give at least one value"));
            }
            other => {
                return Err(format!(
                    "grid `{key}` = {other}: must be an array of values (write [{other}] for one)"
                ));
            }
        }
    }
    // The keys in the file's order (toml's `preserve_order`).
    let mut combos: Vec<Vec<(String, toml::Value)>> = vec![Vec::new()];
    for (key, values) in &axes {
        let mut next = Vec::with_capacity(combos.len() * values.len());
        for c in &combos {
            for v in values {
                let mut c = c.clone();
                c.push((key.clone(), v.clone()));
                next.push(c);
            }
        }
        combos = next;
        if combos.len() > MAX_POINTS {
            return Err(format!("the grid has over {MAX_POINTS} points"));
        }
    }
    Ok(combos)
}

/// `merge.initial.ego_speed` -> (merge, `initial.ego_speed`), for a scenario the sweep runs.
fn scenario_key<'a>(
    rest: &'a str,
    scenarios: &[ScenarioKind],
) -> Result<(ScenarioKind, &'a str), String> {
    let names = || {
        ScenarioKind::ALL
            .iter()
            .map(|k| format!("`{k}`"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let (name, path) = rest.split_once('.').ok_or_else(|| {
        format!(
            "a scenario key is `scenario.`, a scenario's name ({}) and a path into that \
             scenario file (for example `scenario.merge.initial.ego_speed`)",
            names()
        )
    })?;
    let kind = ScenarioKind::from_name(name)
        .ok_or_else(|| format!("no scenario `{name}` (scenarios: {})", names()))?;
    if !scenarios.contains(&kind) {
        return Err(format!("the sweep does not run the {name} scenario"));
    }
    Ok((kind, path))
}

/// Sets `planner.a.b.c` = `v` in a planner file's table.
fn set_key(table: &mut toml::Table, key: &str, v: toml::Value) -> Result<(), String> {
    let Some(path) = key.strip_prefix("planner.") else {
        return Err(format!(
            "key `{key}`: a swept key is `planner.` or `scenario.` and a path into the planner \
             or a scenario file (for example `planner.ours.alpha`)"
        ));
    };
    set_path(table, key, path, v)
}

/// Sets `path` (`a.b.c`, from `key`) = `v` in a file's table, creating tables on the way.
fn set_path(table: &mut toml::Table, key: &str, path: &str, v: toml::Value) -> Result<(), String> {
    let prefix = &key[..key.len() - path.len()];
    let parts: Vec<&str> = path.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(format!("key `{key}`: an empty part"));
    }
    let (last, tables) = parts.split_last().expect("split gives at least one part");
    let mut t = table;
    for (i, p) in tables.iter().enumerate() {
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = match entry {
            toml::Value::Table(inner) => inner,
            _ => {
                return Err(format!(
                    "key `{key}`: `{prefix}{}` is a value, not a table",
                    parts[..=i].join(".")
                ));
            }
        };
    }
    t.insert(last.to_string(), v);
    Ok(())
}
