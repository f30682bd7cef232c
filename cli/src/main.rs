//! The `beliefsteer` command line.

use anyhow::Context as _;
use beliefsteer::backend::{Backend, BackendChoice, BackendError};
use beliefsteer::config::ConfigError;
use beliefsteer::episode::{TraceRecorder, run_episode};
use beliefsteer::output::{self, OutputError};
use beliefsteer::planner::PlannerKind;
use beliefsteer::scenario::{Scenario, ScenarioConfig, ScenarioKind};
use choice::choice;
use clap::{Args, Parser, Subcommand};

mod bench;
mod choice;
mod figures;
mod reproduce;
mod sweep;
use std::path::PathBuf;
use std::process::ExitCode;

/// Risk-aware interactive driving: multimodal belief-space covariance steering with active
/// probing, in a lane merge and an unsignalled intersection.
#[derive(Parser)]
#[command(name = "beliefsteer", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run one episode and write its trace (CSV), metrics (JSON) and figure (PNG).
    Run(RunArgs),
    /// Reproduce the paper's comparison: every planner on the same trials of both scenarios,
    /// per-episode records (Parquet), Tables I and II (Markdown, CSV, LaTeX) with the paper's
    /// numbers beside ours. Interrupted and started again with the same arguments, it resumes
    /// from the episodes already recorded.
    Reproduce(ReproduceArgs),
    /// Run a parameter sweep (a TOML file: a base experiment and a grid over dotted planner
    /// keys, e.g. `planner.ours.alpha = [0.05, 0.1]`); per-episode records with the point's
    /// parameters as columns (Parquet). Killed and started again, it resumes; `--shard i/n`
    /// runs a deterministic share, so machines or Slurm array tasks can split a sweep.
    Sweep(SweepArgs),
    /// Aggregate a sweep directory (every shard and partial result under it): print the
    /// per-point table (Markdown), write its CSV and the heatmaps or line plots to DIR/report/.
    Report(ReportArgs),
    /// Measure throughput.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Check the mode library against the simulated CEI drivers: the confusion matrix of the
    /// belief's most likely intent against the true type, observed from a passive idm ego.
    Confusion(ConfusionArgs),
    /// List the GPU adapters wgpu sees (name, type, API, driver, limits) and which one
    /// `--backend auto` and `--backend wgpu` would use.
    ///
    /// WGPU_BACKEND (e.g. `vulkan`, `gl`) restricts the wgpu backends looked at and
    /// WGPU_ADAPTER_NAME (a case-insensitive substring of an adapter's name) the adapters;
    /// both are honoured here as everywhere. No adapter at all is not an error here.
    GpuInfo(GpuInfoArgs),
    // ---- covsteer subcommand (begin) ----
    /// Solve a feedback covariance-steering problem (a lossless SDP); print the policy as JSON.
    ///
    /// The problem is x_{k+1} = A x_k + B u_k + D w_k, w_k ~ N(0, I), x_0 ~ N(mu0, sigma0), with
    /// the policy u_k = K_k (x_k - mu_k) + v_k for k = 0..N-1, steering the mean to mu_N = mu_n
    /// and the covariance to Sigma_N = sigma_n ("equal") or Sigma_N <= sigma_n ("bound"), at
    /// least expected cost sum_{k<N} E[x_k^T Q x_k + u_k^T R u_k].
    ///
    /// PROBLEM is a TOML file with exactly these keys (matrices as arrays of rows, vectors as
    /// arrays; n states, m inputs, p noise channels):
    ///
    ///   A = [[1.0, 0.1], [0.0, 1.0]]          # n x n
    ///   B = [[0.005], [0.1]]                  # n x m
    ///   D = [[0.0], [0.05]]                   # n x p (W = D D^T)
    ///   sigma0 = [[1.0, 0.0], [0.0, 0.5]]     # n x n, symmetric positive definite
    ///   sigma_n = [[0.05, 0.0], [0.0, 0.05]]  # n x n, symmetric positive definite
    ///   mu0 = [1.0, 0.0]                      # n
    ///   mu_n = [0.0, 0.0]                     # n
    ///   Q = [[1.0, 0.0], [0.0, 0.0]]          # n x n, symmetric positive semidefinite
    ///   R = [[1.0]]                           # m x m, symmetric positive definite
    ///   horizon = 20                          # N >= 1
    ///   terminal = "equal"                    # or "bound"
    ///
    /// Examples: experiments/covsteer/*.toml. The JSON on stdout has status (clarabel's, e.g.
    /// "Solved"), status_mean, status_covariance, cost, cost_mean, cost_covariance,
    /// lossless_gap, gains (K_0..K_{N-1}, arrays of rows), feedforward (v_0..v_{N-1}), means
    /// (mu_0..mu_N) and covariances (Sigma_0..Sigma_N).
    ///
    /// Exit codes: 0 solved; 1 not solved (infeasible or a solver failure: the JSON is still
    /// printed, with the status); 2 bad input (unreadable file, not TOML, a missing or unknown
    /// key, a wrong shape, a covariance that is not symmetric positive definite), with a
    /// one-line error naming the key.
    #[command(verbatim_doc_comment)]
    Covsteer(CovsteerArgs),
    // ---- covsteer subcommand (end) ----
}

#[derive(Args)]
struct RunArgs {
    /// Scenario to run (the paper's built-in file of that kind). Ignored in favour of the file's
    /// own `scenario` key when --config is given; giving both with different kinds is an error.
    #[arg(long, value_parser = choice::<ScenarioKind>())]
    scenario: Option<ScenarioKind>,
    /// A scenario file of the same form as experiments/paper_merge.toml or
    /// experiments/paper_intersection.toml, used in place of the built-in one.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Planner driving the ego.
    #[arg(long, value_parser = choice::<PlannerKind>(), default_value_t = PlannerKind::Ours)]
    planner: PlannerKind,
    /// A planner parameter file of the form of experiments/planner.toml (an `[ours]` table,
    /// every key optional, the paper's defaults otherwise).
    #[arg(long, value_name = "FILE")]
    planner_config: Option<PathBuf>,
    /// Experiment seed; with --trial it fixes the initial condition and the sensor noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Trial index under the seed.
    #[arg(long, default_value_t = 0)]
    trial: u32,
    /// Output directory (created if missing). Files are named
    /// SCENARIO-PLANNER-sSEED-tTRIAL.{trace.csv,metrics.json,png}.
    #[arg(long, value_name = "DIR", default_value = "results/run")]
    out: PathBuf,
    /// Skip the figure.
    #[arg(long)]
    no_plot: bool,
    /// Where the planner's Monte Carlo evaluator runs: auto (a hardware GPU adapter if wgpu sees
    /// one, else the CPU), cpu, or wgpu (any adapter, software ones included; none is an error).
    /// Overrides the planner file's `backend` key (default auto). Ignored by idm.
    #[arg(long, value_parser = choice::<BackendChoice>(), value_name = "BACKEND")]
    backend: Option<BackendChoice>,
}

/// The planners of the default reproduction: the baselines, ours, the ablations.
const REPRODUCE_PLANNERS: &str = "ap-ih,cc-mpc,ap-mp,ours,ours-noprobe,ours-nocvar,ours-flat";

#[derive(Args)]
struct ReproduceArgs {
    /// Output directory: records/ (one Parquet file per scenario and planner), tables/.
    #[arg(long, value_name = "DIR", default_value = "results")]
    out: PathBuf,
    /// Trials per scenario and planner (the paper: 500).
    #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    trials: u32,
    /// Scenarios (repeat the flag for several; both when omitted).
    #[arg(long, value_parser = choice::<ScenarioKind>())]
    scenario: Vec<ScenarioKind>,
    /// Planners, comma separated.
    #[arg(value_parser = choice::<PlannerKind>(), long, value_delimiter = ',', default_value = REPRODUCE_PLANNERS)]
    planners: Vec<PlannerKind>,
    /// Where the Monte Carlo evaluator runs (see `run --help`); overrides the planner file.
    #[arg(long, value_parser = choice::<BackendChoice>(), value_name = "BACKEND")]
    backend: Option<BackendChoice>,
    /// B, episodes in lockstep (default: 256 on wgpu, the threads on the CPU).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=4096))]
    jobs: Option<u32>,
    /// Experiment seed of the evaluation trials (tuning used seed 0).
    #[arg(long, default_value_t = reproduce::EVALUATION_SEED)]
    seed: u64,
    /// A planner parameter file (experiments/planner.toml's form).
    #[arg(long, value_name = "FILE")]
    planner_config: Option<PathBuf>,
    /// Also keep every episode's per-step trace, as Parquet under OUT/traces/ (one file per
    /// scenario and planner; large: about 100 rows per episode).
    #[arg(long)]
    traces: bool,
    /// Skip the figures (OUT/figures/).
    #[arg(long)]
    no_figures: bool,
}

#[derive(Args)]
struct SweepArgs {
    /// The sweep file (see experiments/sweeps/).
    #[arg(value_name = "FILE")]
    file: PathBuf,
    /// Output directory (default: results/sweeps/NAME).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Trials per point, scenario and planner, overriding the file's (a quick look).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    trials: Option<u32>,
    /// Run share i of n of the work (0-based: 0/2 and 1/2 split a sweep in two).
    #[arg(long, value_name = "I/N", default_value = "0/1")]
    shard: sweep::Shard,
    /// Where the Monte Carlo evaluator runs (see `run --help`).
    #[arg(long, value_parser = choice::<BackendChoice>(), value_name = "BACKEND")]
    backend: Option<BackendChoice>,
    /// B, episodes in lockstep (default: 256 on wgpu, the threads on the CPU).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=4096))]
    jobs: Option<u32>,
}

#[derive(Args)]
struct ReportArgs {
    /// A sweep's output directory.
    #[arg(value_name = "DIR")]
    dir: PathBuf,
}

#[derive(Args)]
struct ConfusionArgs {
    /// Scenario (both when omitted).
    #[arg(long, value_parser = choice::<ScenarioKind>())]
    scenario: Option<ScenarioKind>,
    /// Episodes per true type.
    #[arg(long, default_value_t = 100)]
    episodes: u32,
    /// Seconds of observation before the belief's verdict.
    #[arg(long, default_value_t = 3.0)]
    after: f64,
    /// Experiment seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// A mode library file of the form of experiments/modes.toml (the shipped one by default).
    #[arg(long, value_name = "FILE")]
    modes: Option<PathBuf>,
    /// Intent persistence gamma of the belief update.
    #[arg(long, default_value_t = 0.95)]
    gamma: f64,
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Episodes per second of the world on one core (no planner cost worth speaking of with idm),
    /// and the peak memory.
    World(BenchWorldArgs),
    /// Planner time per MPC step on one core (median, 95th percentile, and for `ours` the split
    /// between evaluation and QP solving), and the CPU evaluator's throughput.
    Planner(BenchPlannerArgs),
    /// The evaluators side by side in sample-steps per second (requests x S x 30 steps over the
    /// median batch time, after a warm-up batch): the CPU on one thread and on all threads, and
    /// wgpu on every adapter that computes, over S and batch sizes.
    ///
    /// Requests: CVaR and its gradient (no entropy) at varied merge snapshots, keys distinct per
    /// request and fresh per batch. On each device the cells run from the least work up; a cell
    /// whose estimated time (from the fastest rate measured so far on that device) exceeds
    /// --budget-s is skipped and reported as over budget. Progress goes to standard error, the
    /// table (Markdown, or JSON with --json) to standard output.
    Evaluator(BenchEvaluatorArgs),
}

#[derive(Args)]
struct GpuInfoArgs {
    /// Print JSON: `adapters` (every field of each adapter), `auto` and `wgpu` (the backend and
    /// adapter index each choice would take, or the error), and `env`.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct BenchEvaluatorArgs {
    /// Samples per request (S), comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = [100, 1000, 10000], value_name = "S,...")]
    samples: Vec<usize>,
    /// Requests per batch, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = [9, 900, 90000], value_name = "N,...")]
    requests: Vec<usize>,
    /// Timed batches per cell (the median is reported), after one warm-up batch.
    #[arg(long, default_value_t = 3)]
    repeats: u32,
    /// Only the CPU rows (cpu) or only the wgpu rows (wgpu; no adapter is an error); every row
    /// when omitted or auto.
    #[arg(long, value_parser = choice::<BackendChoice>(), value_name = "BACKEND")]
    backend: Option<BackendChoice>,
    /// Skip any cell estimated to take longer than this (seconds, warm-up included) on its
    /// device.
    #[arg(long, default_value_t = 20.0, value_name = "SECONDS")]
    budget_s: f64,
    /// Print the table as JSON instead of Markdown.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct BenchPlannerArgs {
    /// Episodes to time.
    #[arg(long, default_value_t = 5)]
    episodes: u32,
    /// Scenario.
    #[arg(long, value_parser = choice::<ScenarioKind>(), default_value_t = ScenarioKind::Merge)]
    scenario: ScenarioKind,
    /// Planner.
    #[arg(long, value_parser = choice::<PlannerKind>(), default_value_t = PlannerKind::Ours)]
    planner: PlannerKind,
    /// A planner parameter file (see `run --help`).
    #[arg(long, value_name = "FILE")]
    planner_config: Option<PathBuf>,
    /// Experiment seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Evaluator batches to time (median reported).
    #[arg(long, default_value_t = 20)]
    repeats: u32,
    /// Where the planner's evaluator runs (see `run --help`); overrides the planner file's
    /// `backend` key.
    #[arg(long, value_parser = choice::<BackendChoice>(), value_name = "BACKEND")]
    backend: Option<BackendChoice>,
}

#[derive(Args)]
struct BenchWorldArgs {
    /// Episodes per scenario and timed pass.
    #[arg(long, default_value_t = 500)]
    episodes: u32,
    /// Timed passes (the median is reported), after one warm-up pass.
    #[arg(long, default_value_t = 3)]
    repeats: u32,
    /// Scenario (both when omitted).
    #[arg(long, value_parser = choice::<ScenarioKind>())]
    scenario: Option<ScenarioKind>,
    /// Planner.
    #[arg(long, value_parser = choice::<PlannerKind>(), default_value_t = PlannerKind::Idm)]
    planner: PlannerKind,
    /// Experiment seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Also write the figures as JSON to this file.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

// ---- covsteer subcommand (begin) ----
#[derive(Args)]
struct CovsteerArgs {
    /// The problem file (TOML; see `beliefsteer covsteer --help` for the keys).
    #[arg(value_name = "PROBLEM.toml")]
    problem: PathBuf,
}

fn covsteer(args: CovsteerArgs) -> anyhow::Result<()> {
    use beliefsteer::steering::covsteer;
    use std::io::Write as _;
    let problem = covsteer::CovSteerProblem::from_path(&args.problem)?;
    let solution = covsteer::solve(&problem)?;
    // A closed pipe (`| head`) is not an error worth a panic.
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{}", solution.to_json_string()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            return Err(anyhow::Error::new(e).context("writing the solution to stdout"));
        }
        _ => {}
    }
    if solution.is_solved() {
        Ok(())
    } else {
        Err(anyhow::anyhow!(
            "{}: not solved: status {} (mean: {}, covariance: {})",
            args.problem.display(),
            solution.status,
            solution.status_mean,
            solution.status_covariance
        ))
    }
}
// ---- covsteer subcommand (end) ----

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

/// A mistake in what the user asked for: exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct UsageError(String);

fn is_usage_error(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        // Every configuration file (scenarios, planner, modes, covsteer problems, sweeps).
        c.is::<ConfigError>() || c.is::<OutputError>() || c.is::<UsageError>()
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        None => run(RunArgs {
            scenario: None,
            config: None,
            planner: PlannerKind::Ours,
            planner_config: None,
            seed: 0,
            trial: 0,
            out: PathBuf::from("results/run"),
            no_plot: false,
            backend: None,
        }),
        Some(Command::Run(args)) => run(args),
        Some(Command::Reproduce(args)) => reproduce_cmd(args),
        Some(Command::Sweep(args)) => sweep_cmd(args),
        Some(Command::Report(args)) => report_cmd(args),
        Some(Command::Bench(BenchCommand::World(args))) => bench_world(args),
        Some(Command::Bench(BenchCommand::Planner(args))) => bench_planner(args),
        Some(Command::Bench(BenchCommand::Evaluator(args))) => bench_evaluator(args),
        Some(Command::Confusion(args)) => confusion(args),
        Some(Command::GpuInfo(args)) => gpu_info(args),
        Some(Command::Covsteer(args)) => covsteer(args), // covsteer subcommand
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line: the outermost context and its causes.
            let msg = e
                .chain()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(": ");
            eprintln!("error: {msg}");
            if is_usage_error(&e) {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

fn load_scenario(
    scenario: Option<ScenarioKind>,
    config: Option<&PathBuf>,
) -> anyhow::Result<Scenario> {
    let cfg = match config {
        Some(path) => {
            let cfg = ScenarioConfig::from_path(path)?;
            if let Some(kind) = scenario
                && kind != cfg.kind()
            {
                return Err(UsageError(format!(
                    "--scenario {kind} contradicts {}, which describes scenario \"{}\" (drop --scenario or pick the matching file)",
                    path.display(),
                    cfg.kind()
                ))
                .into());
            }
            cfg
        }
        None => ScenarioConfig::builtin(scenario.unwrap_or(ScenarioKind::Merge)),
    };
    Ok(Scenario::new(cfg))
}

fn load_planner_config(
    path: Option<&PathBuf>,
) -> anyhow::Result<beliefsteer::planner::PlannerConfig> {
    match path {
        None => Ok(beliefsteer::planner::PlannerConfig::default()),
        Some(p) => Ok(beliefsteer::planner::PlannerConfig::from_path(p)?),
    }
}

/// Resolves a backend choice (no adapter for `wgpu` is a usage error; a device that fails is
/// not).
fn resolve_backend(choice: BackendChoice) -> anyhow::Result<Backend> {
    match Backend::resolve(choice) {
        Ok(b) => Ok(b),
        Err(e @ BackendError::NoAdapter { .. }) => Err(UsageError(e.to_string()).into()),
        Err(e) => Err(e.into()),
    }
}

/// The backend a planner evaluates on: the flag, else the planner file's key, resolved and
/// announced on standard error (`describe` from within `pool` when given: its thread count).
/// Planners that do not evaluate get the CPU, unannounced.
fn planner_backend(
    planner: PlannerKind,
    flag: Option<BackendChoice>,
    config: &beliefsteer::planner::PlannerConfig,
    pool: Option<&rayon::ThreadPool>,
) -> anyhow::Result<Backend> {
    if !planner.evaluates() {
        return Ok(Backend::Cpu);
    }
    let backend = resolve_backend(flag.unwrap_or(config.backend))?;
    // A model the backend cannot hold is refused before anything runs.
    backend
        .check(
            &config.ours.risk(),
            &beliefsteer::belief::ModeLibrary::builtin(),
        )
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
fn experiment_backend(
    planners: &[PlannerKind],
    flag: Option<BackendChoice>,
    config: &beliefsteer::planner::PlannerConfig,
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

fn reproduce_cmd(args: ReproduceArgs) -> anyhow::Result<()> {
    let started = std::time::Instant::now();
    let planner_config = load_planner_config(args.planner_config.as_ref())?;
    let scenarios = if args.scenario.is_empty() {
        vec![ScenarioKind::Merge, ScenarioKind::Intersection]
    } else {
        let mut v = args.scenario.clone();
        v.dedup();
        v
    };
    let mut planners = args.planners.clone();
    planners.dedup();
    let evaluates = planners.iter().any(|p| p.evaluates());
    let (backend, batch) = experiment_backend(&planners, args.backend, &planner_config, args.jobs)?;
    output::prepare_dir(&args.out)?;
    let plan = reproduce::Plan {
        out: args.out.clone(),
        scenarios,
        planners,
        trials: args.trials,
        seed: args.seed,
        batch,
        config: planner_config,
        traces: args.traces,
        figures: !args.no_figures,
    };
    let tables = reproduce::reproduce(&plan, &backend)?;
    for t in &tables {
        out!(
            "\n## {} ({} trials per planner, seed {})\n\n{}\nTests against ours (p-values):\n\n{}",
            t.scenario,
            args.trials,
            args.seed,
            t.markdown(),
            t.p_values_markdown()
        );
    }
    err!(
        "reproduce: {} in {:.1} s ({}; B = {batch}); records in {}, tables in {}{}",
        if evaluates {
            "done"
        } else {
            "done (no planner evaluates)"
        },
        started.elapsed().as_secs_f64(),
        backend.describe(),
        args.out.join("records").display(),
        args.out.join("tables").display(),
        if args.no_figures {
            String::new()
        } else {
            format!(", figures in {}", args.out.join("figures").display())
        }
    );
    Ok(())
}

fn sweep_cmd(args: SweepArgs) -> anyhow::Result<()> {
    let mut sw = beliefsteer::experiment::sweep::Sweep::from_path(&args.file)?;
    if let Some(t) = args.trials {
        sw.trials = t;
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results/sweeps").join(&sw.name));
    output::prepare_dir(&out)?;
    let (backend, batch) =
        experiment_backend(&sw.planners, args.backend, &sw.points[0].config, args.jobs)?;
    err!(
        "sweep `{}`: {} points x {} scenarios x {} planners x {} trials = {} episodes; {}",
        sw.name,
        sw.points.len(),
        sw.scenarios.len(),
        sw.planners.len(),
        sw.trials,
        sw.episodes(),
        if args.shard == sweep::Shard::WHOLE {
            "all of them here".to_string()
        } else {
            format!("shard {}/{} here", args.shard.index, args.shard.count)
        }
    );
    let r = sweep::sweep(&sw, &out, args.shard, &backend, batch)?;
    let rate = r.episodes_run as f64 / r.seconds.max(1e-9);
    err!(
        "sweep: {} of this shard's {} episodes run in {:.1} s ({:.2} episodes/s, {:.1} points/h); records in {}",
        r.episodes_run,
        r.episodes_in_shard,
        r.seconds,
        rate,
        3600.0 * rate / (sw.scenarios.len() * sw.planners.len()) as f64 / f64::from(sw.trials),
        out.join("records").display()
    );
    Ok(())
}

fn report_cmd(args: ReportArgs) -> anyhow::Result<()> {
    let (md, figs, episodes) = sweep::report(&args.dir)?;
    out!("{md}");
    err!(
        "report: {episodes} episodes; {} and {} figures (PNG and SVG) in {}",
        "points.md, points.csv",
        figs.len(),
        args.dir.join("report").display()
    );
    Ok(())
}

fn run(args: RunArgs) -> anyhow::Result<()> {
    let scenario = load_scenario(args.scenario, args.config.as_ref())?;
    output::prepare_dir(&args.out)?;
    let planner_config = load_planner_config(args.planner_config.as_ref())?;
    let backend = planner_backend(args.planner, args.backend, &planner_config, None)?;
    let mut planner = args.planner.build_on(&planner_config, &backend);
    let mut recorder = TraceRecorder::default();
    let summary = run_episode(
        &scenario,
        planner.as_mut(),
        args.seed,
        args.trial,
        &mut [&mut recorder],
    );
    let stem = format!(
        "{}-{}-s{}-t{}",
        scenario.kind(),
        args.planner,
        args.seed,
        args.trial
    );
    let csv = args.out.join(format!("{stem}.trace.csv"));
    let json = args.out.join(format!("{stem}.metrics.json"));
    output::write_atomic(&csv, recorder.trace.to_csv().as_bytes())?;
    let metrics = serde_json::to_string_pretty(&summary).context("serialising the metrics")?;
    output::write_atomic(&json, format!("{metrics}\n").as_bytes())?;
    let mut wrote = vec![csv.display().to_string(), json.display().to_string()];
    if !args.no_plot {
        let png = args.out.join(format!("{stem}.png"));
        beliefsteer_figures::render_episode(&recorder.trace, &scenario, &png)
            .map_err(|e| UsageError(e.to_string()))?;
        wrote.push(png.display().to_string());
    }
    let m = &summary.metrics;
    let done = match scenario.kind() {
        ScenarioKind::Merge => "time to merge",
        ScenarioKind::Intersection => "time to cross",
    };
    let t = m
        .time_to_complete
        .map_or("-".to_string(), |t| format!("{t:.2} s"));
    out!(
        "{} · {} · seed {} trial {} · human {}: {} ({done} {t}, min gap {}, mean speed {:.2} m/s, long. jerk {:.3} m/s^3, ang. jerk {:.4} rad/s^3, {:.3} ms/step)",
        summary.scenario,
        summary.planner,
        summary.seed,
        summary.trial,
        summary.human_type.name(),
        m.outcome.name(),
        m.min_gap.map_or("-".to_string(), |g| format!("{g:.2} m")),
        m.mean_velocity,
        m.mean_abs_long_jerk,
        m.mean_abs_angular_jerk,
        m.planner_ms_mean
    );
    out!("wrote {}", wrote.join(", "));
    Ok(())
}

fn bench_world(args: BenchWorldArgs) -> anyhow::Result<()> {
    let kinds: Vec<ScenarioKind> = match args.scenario {
        Some(k) => vec![k],
        None => ScenarioKind::ALL.to_vec(),
    };
    if args.episodes == 0 {
        return Err(UsageError("--episodes 0: must be at least 1".into()).into());
    }
    let rows = bench::world(&kinds, args.planner, args.episodes, args.repeats, args.seed);
    let peak = bench::peak_memory_mib();
    out!("| scenario | planner | episodes | steps | median s | episodes/s | steps/s | success |");
    out!("|---|---|---:|---:|---:|---:|---:|---:|");
    for r in &rows {
        out!(
            "| {} | {} | {} | {} | {:.3} | {:.0} | {:.0} | {:.1}% |",
            r.scenario,
            r.planner,
            r.episodes,
            r.steps,
            r.seconds,
            r.episodes_per_second,
            r.steps_per_second,
            100.0 * r.success_rate
        );
    }
    match peak {
        Some(p) => out!("peak resident memory: {p:.1} MiB (one thread)"),
        None => out!("peak resident memory: unknown on this platform"),
    }
    if let Some(path) = args.json {
        let doc = serde_json::json!({ "rows": rows, "peak_memory_mib": peak });
        output::write_atomic(&path, format!("{doc:#}\n").as_bytes())?;
    }
    Ok(())
}

fn bench_planner(args: BenchPlannerArgs) -> anyhow::Result<()> {
    if args.episodes == 0 {
        return Err(UsageError("--episodes 0: must be at least 1".into()).into());
    }
    let config = load_planner_config(args.planner_config.as_ref())?;
    // The planner runs on a one-thread pool: say so.
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .context("making a one-thread pool")?;
    let backend = planner_backend(args.planner, args.backend, &config, Some(&one))?;
    let b = bench::planner_on(
        args.scenario,
        args.planner,
        &config,
        &backend,
        args.episodes,
        args.seed,
    );
    out!(
        "| scenario | planner | episodes | steps | median ms | p95 ms | max ms | median eval ms | median QP ms | success |"
    );
    out!("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    out!(
        "| {} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.0}% |",
        b.scenario,
        b.planner,
        b.episodes,
        b.steps,
        b.median_ms,
        b.p95_ms,
        b.max_ms,
        b.median_eval_ms,
        b.median_qp_ms,
        100.0 * b.success_rate
    );
    for threads in [1, 0] {
        let (rate, secs) = bench::evaluator(args.scenario, threads, args.repeats);
        let label = if threads == 1 {
            "1 thread".to_string()
        } else {
            format!("{} threads", rayon::current_num_threads())
        };
        out!(
            "CPU evaluator ({label}): {rate:.3e} sample-steps/s (median batch of 9 modes x 100 samples x 30 steps: {:.2} ms)",
            1e3 * secs
        );
    }
    if let Backend::Wgpu(ctx) = &backend {
        let (rate, secs) = bench::evaluator_on(args.scenario, &backend, args.repeats)?;
        out!(
            "wgpu evaluator ({}): {rate:.3e} sample-steps/s (median batch of 9 modes x 100 samples x 30 steps: {:.2} ms)",
            ctx.describe(),
            1e3 * secs
        );
    }
    Ok(())
}

fn bench_evaluator(args: BenchEvaluatorArgs) -> anyhow::Result<()> {
    for &s in &args.samples {
        let p = beliefsteer::risk::RiskParams {
            samples: s,
            ..Default::default()
        };
        if p.validate().is_err() {
            return Err(UsageError(format!("--samples {s}: must be in [1, 524288]")).into());
        }
    }
    const MAX_REQUESTS: usize = 1_000_000;
    for &n in &args.requests {
        if !(1..=MAX_REQUESTS).contains(&n) {
            return Err(
                UsageError(format!("--requests {n}: must be in [1, {MAX_REQUESTS}]")).into(),
            );
        }
    }
    if args.samples.is_empty() || args.requests.is_empty() {
        return Err(
            UsageError("--samples and --requests: need at least one value each".into()).into(),
        );
    }
    if args.repeats == 0 {
        return Err(UsageError("--repeats 0: must be at least 1".into()).into());
    }
    if !(args.budget_s.is_finite() && args.budget_s > 0.0) {
        return Err(UsageError(format!(
            "--budget-s {}: must be a number of seconds > 0",
            args.budget_s
        ))
        .into());
    }
    let (cpu, wgpu) = match args.backend {
        None | Some(BackendChoice::Auto) => (true, true),
        Some(BackendChoice::Cpu) => (true, false),
        Some(BackendChoice::Wgpu) => (false, true),
    };
    if args.backend == Some(BackendChoice::Wgpu)
        && !beliefsteer::gpu::adapters().iter().any(|r| r.compute)
    {
        // No adapter computes: the same error as everywhere else.
        resolve_backend(BackendChoice::Wgpu)?;
    }
    let options = bench::EvaluatorBenchOptions {
        samples: args.samples,
        requests: args.requests,
        repeats: args.repeats,
        budget_s: args.budget_s,
        cpu,
        wgpu,
    };
    let bench = bench::evaluator_table(&options, &mut |r| {
        let what = match (&r.skipped, r.sample_steps_per_second, r.ms_per_batch) {
            (Some(why), _, _) => match r.estimated_s {
                Some(e) if why == "over budget" => format!("skipped: over budget (est. {e:.0} s)"),
                _ => format!("skipped: {why}"),
            },
            (None, Some(x), Some(ms)) => format!("{x:.3e} sample-steps/s, {ms:.2} ms per batch"),
            _ => "-".into(),
        };
        err!(
            "bench evaluator: {} {} · S {} · {} requests: {what}",
            r.backend,
            r.device,
            r.samples,
            r.requests
        );
    });
    if args.json {
        let doc = serde_json::to_string_pretty(&bench).context("serialising the table")?;
        out!("{doc}");
    } else {
        out!(
            "evaluator throughput ({} snapshots, horizon {}, median of {} batches after a warm-up; budget {} s per cell)",
            bench.scenario,
            bench.horizon,
            bench.repeats,
            bench.budget_s
        );
        out!("");
        out!("{}", bench.to_markdown().trim_end());
    }
    Ok(())
}

fn gpu_info(args: GpuInfoArgs) -> anyhow::Result<()> {
    use beliefsteer::gpu::{adapters, pick};
    let reports = adapters();
    let env_var = |k: &str| std::env::var(k).ok();
    let (backend_env, name_env) = (env_var("WGPU_BACKEND"), env_var("WGPU_ADAPTER_NAME"));
    let no_adapter = BackendError::NoAdapter {
        backend: backend_env.clone().unwrap_or_else(|| "(unset)".into()),
        name: name_env.clone().unwrap_or_else(|| "(unset)".into()),
    }
    .to_string();
    let auto = pick(&reports, true);
    let wgpu = pick(&reports, false);
    let named = |i: usize| {
        reports
            .iter()
            .find(|r| r.index == i)
            .map_or(String::new(), |r| {
                format!("{} ({}, {})", r.name, r.device_type, r.backend)
            })
    };
    if args.json {
        let doc = serde_json::json!({
            "adapters": reports,
            "auto": {
                "backend": if auto.is_some() { "wgpu" } else { "cpu" },
                "adapter": auto,
            },
            "wgpu": {
                "backend": if wgpu.is_some() { "wgpu" } else { "none" },
                "adapter": wgpu,
                "error": if wgpu.is_none() { Some(no_adapter.clone()) } else { None },
            },
            "env": {
                "WGPU_BACKEND": backend_env,
                "WGPU_ADAPTER_NAME": name_env,
            },
        });
        out!("{doc:#}");
        return Ok(());
    }
    match reports.len() {
        0 => out!("no wgpu adapters"),
        1 => out!("1 wgpu adapter:"),
        n => out!("{n} wgpu adapters:"),
    }
    for r in &reports {
        out!("[{}] {}", r.index, r.name);
        out!(
            "    type {} ({}), backend {}, driver {} ({}), compute shaders: {}",
            r.device_type,
            if r.hardware { "hardware" } else { "software" },
            r.backend,
            if r.driver.is_empty() { "-" } else { &r.driver },
            if r.driver_info.is_empty() {
                "-"
            } else {
                &r.driver_info
            },
            if r.compute { "yes" } else { "no" }
        );
        // The limits: every `max_*` field of the report, in its order.
        let limits: Vec<String> = match serde_json::to_value(r) {
            Ok(serde_json::Value::Object(m)) => m
                .iter()
                .filter(|(k, _)| k.starts_with("max_"))
                .map(|(k, v)| format!("{k} {v}"))
                .collect(),
            _ => Vec::new(),
        };
        out!("    limits: {}", limits.join(", "));
    }
    match auto {
        Some(i) => out!("--backend auto: wgpu on adapter {i}, {}", named(i)),
        None => out!("--backend auto: cpu (no hardware adapter that computes)"),
    }
    match wgpu {
        Some(i) => out!("--backend wgpu: adapter {i}, {}", named(i)),
        None => out!("--backend wgpu: none (error: {no_adapter})"),
    }
    if let Some(v) = &backend_env {
        out!("WGPU_BACKEND={v}: only these wgpu backends are looked at");
    }
    if let Some(v) = &name_env {
        out!("WGPU_ADAPTER_NAME={v}: only adapters whose name contains it (any case) are listed");
    }
    Ok(())
}

fn confusion(args: ConfusionArgs) -> anyhow::Result<()> {
    if args.episodes == 0 {
        return Err(UsageError("--episodes 0: must be at least 1".into()).into());
    }
    if !(args.after.is_finite() && args.after > 0.0) {
        return Err(UsageError(format!(
            "--after {}: must be a number of seconds > 0",
            args.after
        ))
        .into());
    }
    if !(0.0..=1.0).contains(&args.gamma) {
        return Err(UsageError(format!("--gamma {}: must be in [0, 1]", args.gamma)).into());
    }
    let library = match &args.modes {
        Some(p) => beliefsteer::belief::ModeLibrary::from_path(p)?,
        None => beliefsteer::belief::ModeLibrary::builtin(),
    };
    let kinds: Vec<ScenarioKind> = match args.scenario {
        Some(k) => vec![k],
        None => ScenarioKind::ALL.to_vec(),
    };
    for kind in kinds {
        let m = beliefsteer::experiment::confusion::confusion_matrix(
            kind,
            &library,
            args.episodes,
            args.after,
            args.seed,
            args.gamma,
        );
        out!("{}", m.to_markdown());
    }
    Ok(())
}
