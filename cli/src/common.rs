//! What several subcommands share: printing that survives a closed pipe ([`out!`], [`err!`]),
//! reading the planner parameter file, and choosing (and announcing) the backend the Monte
//! Carlo evaluator runs on.

use crate::UsageError;
use beliefsteer::backend::{Backend, BackendChoice, BackendError};
use beliefsteer::planner::{PlannerConfig, PlannerKind};
use std::path::PathBuf;

/// The evaluation seed of the reproduction. Tuning (of ours and the baselines alike) used
/// experiment seed 0; evaluation uses a different one, so no planner is scored on the episodes
/// it was tuned on.
pub const EVALUATION_SEED: u64 = 2026;

/// Trials per scenario and planner of the default reproduction (the paper's 500).
pub const REPRODUCE_TRIALS: u32 = 500;

/// The planners of the default reproduction: the baselines, ours, the ablations.
pub const REPRODUCE_PLANNERS: [PlannerKind; 7] = [
    PlannerKind::ApIh,
    PlannerKind::CcMpc,
    PlannerKind::ApMp,
    PlannerKind::Ours,
    PlannerKind::OursNoprobe,
    PlannerKind::OursNocvar,
    PlannerKind::OursFlat,
];

/// `println!` that ignores a closed standard output (e.g. `beliefsteer run | head -1`) instead of
/// panicking.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

/// `eprintln!` that ignores a closed standard error instead of panicking.
macro_rules! err {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

pub(crate) use {err, out};

/// The planner parameter file at `path`, or the paper's defaults when none is given.
pub fn load_planner_config(path: Option<&PathBuf>) -> anyhow::Result<PlannerConfig> {
    match path {
        None => Ok(PlannerConfig::default()),
        Some(p) => Ok(PlannerConfig::from_path(p)?),
    }
}

/// Says on standard error, naming `source` (the planner file), every planner of `planners`
/// that carries a belief and runs in one of `scenarios` that the file's policy library has no
/// types for (it weights its intents by the mode library's own update there).
#[cfg(feature = "records")]
pub fn note_intents(
    config: &PlannerConfig,
    source: &str,
    planners: &[PlannerKind],
    scenarios: &[&str],
) {
    for &planner in planners {
        for scenario in scenarios {
            if let Some(note) = config.intents_note(planner, scenario) {
                err!("note: {source}: {note}");
            }
        }
    }
}

/// The name of a planner file as notes give it: its path, or the shipped defaults.
#[cfg(feature = "records")]
pub fn planner_file_name(path: Option<&PathBuf>) -> String {
    path.map_or_else(
        || "the shipped planner file".to_string(),
        |p| p.display().to_string(),
    )
}

/// Resolves a backend choice (no adapter for `wgpu` is a usage error; a device that fails is
/// not).
pub fn resolve_backend(choice: BackendChoice) -> anyhow::Result<Backend> {
    match Backend::resolve(choice) {
        Ok(b) => Ok(b),
        Err(e @ BackendError::NoAdapter { .. }) => Err(UsageError(e.to_string()).into()),
        Err(e) => Err(e.into()),
    }
}

/// The backend a planner evaluates on: the flag, else the planner file's key, resolved and
/// announced on standard error (`describe` from within `pool` when given: its thread count).
/// Planners that do not evaluate get the CPU, unannounced.
pub fn planner_backend(
    planner: PlannerKind,
    flag: Option<BackendChoice>,
    config: &PlannerConfig,
    pool: Option<&rayon::ThreadPool>,
) -> anyhow::Result<Backend> {
    if !planner.evaluates() {
        return Ok(Backend::Cpu);
    }
    let backend = resolve_backend(flag.unwrap_or(config.backend))?;
    // A model the backend cannot hold is refused before anything runs.
    backend
        .check(&config.ours.risk(), &config.library)
        .map_err(|e| UsageError(e.to_string()))?;
    let line = match pool {
        Some(p) => p.install(|| backend.describe()),
        None => backend.describe(),
    };
    err!("{line}");
    Ok(backend)
}

/// The backend of a many-episode run (that of its first evaluating planner, announced; the CPU
/// when none evaluates) and B, its episodes in lockstep: `--jobs`, else 256 on wgpu and the
/// threads on the CPU (where the runner runs at most that many at once anyway).
pub fn experiment_backend(
    planners: &[PlannerKind],
    flag: Option<BackendChoice>,
    config: &PlannerConfig,
    jobs: Option<u32>,
) -> anyhow::Result<(Backend, usize)> {
    let backend = match planners.iter().find(|p| p.evaluates()) {
        Some(p) => planner_backend(*p, flag, config, None)?,
        None => Backend::Cpu,
    };
    let batch = match (jobs, &backend) {
        (Some(b), _) => b as usize,
        (None, Backend::Wgpu(_)) => 256,
        (None, _) => rayon::current_num_threads(),
    };
    Ok((backend, batch))
}
