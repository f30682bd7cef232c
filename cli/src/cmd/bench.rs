//! `beliefsteer bench world|planner|evaluator`: the options of each benchmark, their checks
//! (bad values are usage errors), and the tables printed; the measuring itself is
//! [`crate::bench`]'s.

use crate::UsageError;
use crate::bench;
use crate::choice::choice;
use crate::common::{
    EVALUATION_SEED, REPRODUCE_PLANNERS, REPRODUCE_TRIALS, err, experiment_backend,
    load_planner_config, out, planner_backend, resolve_backend,
};
use anyhow::Context as _;
use beliefsteer::backend::{Backend, BackendChoice};
use beliefsteer::experiment::runner::RunOptions;
use beliefsteer::experiment::sweep::Sweep;
use beliefsteer::output;
use beliefsteer::planner::PlannerKind;
use beliefsteer::scenario::ScenarioKind;
use beliefsteer::steering::qp::QpSolver;
use clap::{Args, Subcommand};
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Episodes per second of the world on one core (no planner cost worth speaking of with idm),
    /// and the peak memory.
    World(BenchWorldArgs),
    /// Planner time per MPC step on one core (median, 95th percentile, and for `ours` the split
    /// between evaluation and QP solving), and both CPU evaluators' throughput side by side.
    Planner(BenchPlannerArgs),
    /// The evaluators side by side in sample-steps per second (requests x S x 30 steps over the
    /// median batch time, after a warm-up batch): the fast CPU evaluator and the f64 reference,
    /// each on one thread and on all threads, and wgpu on every adapter that computes, over
    /// fresh and cached draws, S and batch sizes, each row with its ratio to the reference.
    ///
    /// Requests: CVaR and its gradient (no entropy) at varied merge snapshots, keys distinct per
    /// request and, with fresh draws, per batch (cached: the same keys every batch, as the
    /// planner's SCP iterations within a step). On each device the cells run from the least work up; a cell
    /// whose estimated time (from the fastest rate measured so far on that device) exceeds
    /// --budget-s is skipped and reported as over budget. Progress goes to standard error, the
    /// table (Markdown, or JSON with --json) to standard output.
    Evaluator(BenchEvaluatorArgs),
    /// Episodes per second of the default reproduction (its seven planners in both scenarios)
    /// and of a sweep (every point, scenario and planner), each on its first --trials trials of
    /// its experiment seed, through the runner that `reproduce` and `sweep` use (the same backend
    /// and B as they would choose, on all threads), and the wall time of each at full size at
    /// the rate measured. Nothing is written; the table goes to standard output.
    Episodes(BenchEpisodesArgs),
    /// Every benchmark above but `world` in one run, side by side, at sizes that take a few
    /// minutes: the evaluators (S = 100, 1,000 and 10,000; 9 and 900 requests; fresh and cached
    /// draws; each row's ratio to the reference), every planner's step time and its split on
    /// both scenarios with each QP solver (and the ratios between them), and the episodes per
    /// second of `reproduce` and of the shipped sweep with their projected wall times.
    All(BenchAllArgs),
}

#[derive(Args)]
pub struct BenchAllArgs {
    /// Skip any evaluator cell estimated to take longer than this (seconds).
    #[arg(long, default_value_t = 10.0, value_name = "SECONDS")]
    budget_s: f64,
    /// Episodes per planner, scenario and QP solver for the step times.
    #[arg(long, default_value_t = 3)]
    episodes: u32,
    /// Trials per cell for the episodes' rates.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    trials: u32,
    /// Where the planners' evaluator runs (see `run --help`; the evaluator table shows every
    /// backend whatever this says).
    #[arg(long, value_parser = choice::<BackendChoice>(), value_name = "BACKEND")]
    backend: Option<BackendChoice>,
    /// A planner parameter file (see `run --help`).
    #[arg(long, value_name = "FILE")]
    planner_config: Option<PathBuf>,
}

#[derive(Args)]
pub struct BenchWorldArgs {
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

#[derive(Args)]
pub struct BenchPlannerArgs {
    /// Episodes to time.
    #[arg(long, default_value_t = 5)]
    episodes: u32,
    /// Scenarios, comma-separated.
    #[arg(long, value_parser = choice::<ScenarioKind>(), value_delimiter = ',', default_value = "merge")]
    scenario: Vec<ScenarioKind>,
    /// Planners, comma-separated: each is timed on each scenario in turn, in one run, and its
    /// median step time is also given as a ratio to the first planner's on the same scenario.
    #[arg(long, value_parser = choice::<PlannerKind>(), value_delimiter = ',', default_value = "ours")]
    planner: Vec<PlannerKind>,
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
    /// The steering QPs' solvers, comma-separated: every planner with QPs is timed with each
    /// in turn, and its median step time given as a ratio to the first solver's (default: the
    /// planner file's `qp_solver`).
    #[arg(long, value_parser = choice::<QpSolver>(), value_delimiter = ',', value_name = "SOLVER,...")]
    qp_solver: Vec<QpSolver>,
}

#[derive(Args)]
pub struct BenchEvaluatorArgs {
    /// Samples per request (S), comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = [100, 1000, 10000], value_name = "S,...")]
    samples: Vec<usize>,
    /// Requests per batch, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = [9, 900, 90000], value_name = "N,...")]
    requests: Vec<usize>,
    /// Timed batches per cell (the median is reported), after one warm-up batch.
    #[arg(long, default_value_t = 3)]
    repeats: u32,
    /// Only the CPU rows (cpu: the fast evaluator's and the reference's, side by side), only
    /// the reference's (reference) or only the wgpu rows (wgpu; no adapter is an error); every
    /// row when omitted or auto.
    #[arg(long, value_parser = choice::<BackendChoice>(), value_name = "BACKEND")]
    backend: Option<BackendChoice>,
    /// Fresh draws (keys new to every batch), cached draws (the same keys every batch, as the
    /// planner's SCP iterations within a step), or both, comma-separated.
    #[arg(long, value_delimiter = ',', value_parser = parse_draws, default_value = "fresh,cached", value_name = "DRAWS,...")]
    draws: Vec<bench::Draws>,
    /// Skip any cell estimated to take longer than this (seconds, warm-up included) on its
    /// device.
    #[arg(long, default_value_t = 20.0, value_name = "SECONDS")]
    budget_s: f64,
    /// Print the table as JSON instead of Markdown.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct BenchEpisodesArgs {
    /// Trials timed per scenario and planner of the reproduction, and per point, scenario and
    /// planner of the sweep.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    trials: u32,
    /// The reproduction's planners, comma-separated (default: those of `reproduce`).
    #[arg(long, value_parser = choice::<PlannerKind>(), value_delimiter = ',', default_values_t = REPRODUCE_PLANNERS)]
    planners: Vec<PlannerKind>,
    /// The sweep to time.
    #[arg(
        long,
        value_name = "FILE",
        default_value = "experiments/sweeps/alpha_lambda.toml"
    )]
    sweep: PathBuf,
    /// Time the reproduction only.
    #[arg(long)]
    no_sweep: bool,
    /// Where the evaluator runs (see `run --help`); overrides the planner files.
    #[arg(long, value_parser = choice::<BackendChoice>(), value_name = "BACKEND")]
    backend: Option<BackendChoice>,
    /// B, episodes in lockstep (default as `reproduce`: 256 on wgpu, the threads on the CPU).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=4096))]
    jobs: Option<u32>,
    /// The reproduction's planner file (see `run --help`); the sweep names its own.
    #[arg(long, value_name = "FILE")]
    planner_config: Option<PathBuf>,
    /// Also write the table as JSON to this file.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

pub fn run(command: BenchCommand) -> anyhow::Result<()> {
    match command {
        BenchCommand::World(args) => world(args),
        BenchCommand::Planner(args) => planner(args),
        BenchCommand::Evaluator(args) => evaluator(args),
        BenchCommand::Episodes(args) => episodes(args),
        BenchCommand::All(args) => all(args),
    }
}

fn all(args: BenchAllArgs) -> anyhow::Result<()> {
    // The files are read (and bad ones refused) before anything is timed.
    load_planner_config(args.planner_config.as_ref())?;
    let sweep = PathBuf::from("experiments/sweeps/alpha_lambda.toml");
    Sweep::from_path(&sweep)?;
    out!("## Evaluators");
    out!("");
    evaluator(BenchEvaluatorArgs {
        samples: vec![100, 1000, 10000],
        requests: vec![9, 900],
        repeats: 3,
        backend: None,
        draws: vec![bench::Draws::Fresh, bench::Draws::Cached],
        budget_s: args.budget_s,
        json: false,
    })?;
    out!("");
    out!("## Planner steps (one core)");
    out!("");
    let planners: Vec<PlannerKind> = std::iter::once(PlannerKind::Ours)
        .chain(
            REPRODUCE_PLANNERS
                .iter()
                .copied()
                .filter(|&p| p != PlannerKind::Ours),
        )
        .chain([PlannerKind::Idm])
        .collect();
    planner(BenchPlannerArgs {
        episodes: args.episodes,
        scenario: vec![ScenarioKind::MERGE, ScenarioKind::INTERSECTION],
        planner: planners,
        planner_config: args.planner_config.clone(),
        seed: 0,
        repeats: 20,
        backend: args.backend,
        qp_solver: vec![QpSolver::Dense, QpSolver::Clarabel],
    })?;
    out!("");
    out!("## Episodes (all threads)");
    out!("");
    episodes(BenchEpisodesArgs {
        trials: args.trials,
        planners: REPRODUCE_PLANNERS.to_vec(),
        sweep,
        no_sweep: false,
        backend: args.backend,
        jobs: None,
        planner_config: args.planner_config,
        json: None,
    })
}

fn world(args: BenchWorldArgs) -> anyhow::Result<()> {
    let kinds: Vec<ScenarioKind> = match args.scenario {
        Some(k) => vec![k],
        None => ScenarioKind::PAPER.to_vec(),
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

fn planner(args: BenchPlannerArgs) -> anyhow::Result<()> {
    if args.episodes == 0 {
        return Err(UsageError("--episodes 0: must be at least 1".into()).into());
    }
    let config = load_planner_config(args.planner_config.as_ref())?;
    // The planner runs on a one-thread pool: say so.
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .context("making a one-thread pool")?;
    // The evaluating planners share one backend, resolved (and a bad one refused, announced
    // once) before anything is timed; the others need none.
    let shared = match args.planner.iter().find(|p| p.evaluates()) {
        Some(&p) => planner_backend(p, args.backend, &config, Some(&one))?,
        None => Backend::Cpu,
    };
    let backends: Vec<Backend> = args
        .planner
        .iter()
        .map(|p| {
            if p.evaluates() {
                shared.clone()
            } else {
                Backend::Cpu
            }
        })
        .collect();
    // Each planner with QPs once per solver asked for (once with the file's own when none is).
    let solvers: Vec<Option<QpSolver>> = if args.qp_solver.is_empty() {
        vec![None]
    } else {
        args.qp_solver.iter().copied().map(Some).collect()
    };
    out!(
        "| scenario | planner | QP solver | episodes | steps | median ms | p95 ms | max ms | median eval ms | median QP ms | success | median / {}'s | median / {}'s |",
        args.planner[0],
        solvers[0].map_or("the file's solver", QpSolver::name)
    );
    out!("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    // Times and ratios a planner does not have (no evaluator, no QP) print as "-".
    let ms = |v: f64| {
        if v.is_finite() {
            format!("{v:.2}")
        } else {
            "-".into()
        }
    };
    for &scenario in &args.scenario {
        // The first planner's median per solver, for the ratio column.
        let mut first: Vec<Option<f64>> = vec![None; solvers.len()];
        for (&kind, backend) in args.planner.iter().zip(&backends) {
            let mut first_solver = None;
            for (i, &solver) in solvers.iter().enumerate() {
                if i > 0 && !kind.solves_qps() {
                    continue;
                }
                let config = match solver {
                    Some(s) => config.clone().with_qp_solver(s),
                    None => config.clone(),
                };
                let b =
                    bench::planner_on(scenario, kind, &config, backend, args.episodes, args.seed);
                let base = *first[i].get_or_insert(b.median_ms);
                let own = *first_solver.get_or_insert(b.median_ms);
                let solver_name = if kind.solves_qps() {
                    solver
                        .unwrap_or_else(|| kind.qp_solver(&config))
                        .name()
                        .to_string()
                } else {
                    "-".into()
                };
                out!(
                    "| {} | {} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {} | {} | {:.0}% | {} | {} |",
                    b.scenario,
                    b.planner,
                    solver_name,
                    b.episodes,
                    b.steps,
                    b.median_ms,
                    b.p95_ms,
                    b.max_ms,
                    ms(b.median_eval_ms),
                    ms(b.median_qp_ms),
                    100.0 * b.success_rate,
                    ms(b.median_ms / base),
                    if kind.solves_qps() {
                        ms(b.median_ms / own)
                    } else {
                        "-".into()
                    }
                );
            }
        }
    }
    for &scenario in &args.scenario {
        // One thread, and all of them where there are more.
        let all = rayon::current_num_threads();
        for threads in if all > 1 { vec![1, 0] } else { vec![1] } {
            let n = if threads == 1 { 1 } else { all };
            let label = format!("{n} thread{}", if n == 1 { "" } else { "s" });
            let (fast, fast_secs) =
                bench::evaluator(scenario, &Backend::Cpu, threads, args.repeats)?;
            let (reference, ref_secs) =
                bench::evaluator(scenario, &Backend::Reference, threads, args.repeats)?;
            out!(
                "CPU evaluators ({scenario}, {label}; median batch of 9 modes x 100 samples x 30 steps, the same keys every batch): cpu ({}) {fast:.3e} sample-steps/s ({:.2} ms), reference {reference:.3e} ({:.2} ms): {:.2}x",
                beliefsteer::risk::fast::Isa::detect().name(),
                1e3 * fast_secs,
                1e3 * ref_secs,
                fast / reference
            );
        }
        if let Backend::Wgpu(ctx) = &shared {
            let (rate, secs) = bench::evaluator_on(scenario, &shared, args.repeats)?;
            out!(
                "wgpu evaluator ({scenario}, {}): {rate:.3e} sample-steps/s (median batch of 9 modes x 100 samples x 30 steps: {:.2} ms)",
                ctx.describe(),
                1e3 * secs
            );
        }
    }
    Ok(())
}

fn evaluator(args: BenchEvaluatorArgs) -> anyhow::Result<()> {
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
    let (cpu, reference, wgpu) = match args.backend {
        None | Some(BackendChoice::Auto) => (true, true, true),
        Some(BackendChoice::Cpu) => (true, true, false),
        Some(BackendChoice::Reference) => (false, true, false),
        Some(BackendChoice::Wgpu) => (false, false, true),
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
        reference,
        wgpu,
        draws: args.draws,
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
            "bench evaluator: {} draws · {} {} · S {} · {} requests: {what}",
            r.draws.name(),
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
            "evaluator throughput ({} snapshots, horizon {}, median of {} batches after a warm-up; budget {} s per cell; the fast CPU evaluator on {})",
            bench.scenario,
            bench.horizon,
            bench.repeats,
            bench.budget_s,
            bench.cpu_isa
        );
        out!("");
        out!("{}", bench.to_markdown().trim_end());
    }
    Ok(())
}

fn episodes(args: BenchEpisodesArgs) -> anyhow::Result<()> {
    // The sweep is read (and a bad file refused) before anything is timed.
    let sweep = if args.no_sweep {
        None
    } else {
        Some(Sweep::from_path(&args.sweep)?)
    };
    let config = load_planner_config(args.planner_config.as_ref())?;
    let scenarios = [ScenarioKind::MERGE, ScenarioKind::INTERSECTION];
    let mut rows = Vec::new();
    let mut planners = args.planners.clone();
    planners.dedup();
    let (backend, batch) = experiment_backend(&planners, args.backend, &config, args.jobs)?;
    let jobs = bench::reproduce_jobs(&scenarios, &planners, args.trials, EVALUATION_SEED);
    let options = RunOptions {
        batch,
        configs: vec![config],
        scenarios: Vec::new(),
        traces: false,
    };
    let timed = bench::episodes(&jobs, &backend, &options, "reproduce");
    rows.push(bench::EpisodesBenchRow::new(
        "reproduce".into(),
        format!(
            "{} planners x {} scenarios",
            planners.len(),
            scenarios.len()
        ),
        args.trials,
        REPRODUCE_TRIALS,
        (planners.len() * scenarios.len()) as u64,
        timed,
    ));
    if let Some(sw) = &sweep {
        let (backend, batch) =
            experiment_backend(&sw.planners, args.backend, &sw.points[0].config, args.jobs)?;
        let trials = args.trials.min(sw.trials);
        let (jobs, options) = bench::sweep_jobs(sw, trials, batch);
        let label = format!("sweep {}", sw.name);
        let timed = bench::episodes(&jobs, &backend, &options, &label);
        rows.push(bench::EpisodesBenchRow::new(
            label,
            format!(
                "{} points x {} scenarios x {} planners",
                sw.points.len(),
                sw.scenarios.len(),
                sw.planners.len()
            ),
            trials,
            sw.trials,
            (sw.points.len() * sw.scenarios.len() * sw.planners.len()) as u64,
            timed,
        ));
    }
    out!(
        "| run | shape | trials timed | episodes | seconds | episodes/s | success | full trials | full episodes | projected full run |"
    );
    out!("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in &rows {
        out!(
            "| {} | {} | {} | {} | {:.1} | {:.2} | {:.0}% | {} | {} | {:.1} min |",
            r.run,
            r.shape,
            r.trials,
            r.episodes,
            r.seconds,
            r.episodes_per_second,
            100.0 * r.success_rate,
            r.full_trials,
            r.full_episodes,
            r.projected_seconds / 60.0
        );
    }
    out!(
        "({} rayon threads; the first trials of each experiment seed, so the projection assumes that they cost what the rest do)",
        rayon::current_num_threads()
    );
    if let Some(path) = args.json {
        let doc = serde_json::json!({ "rows": rows, "threads": rayon::current_num_threads() });
        output::write_atomic(&path, format!("{doc:#}\n").as_bytes())?;
    }
    Ok(())
}

fn parse_draws(s: &str) -> Result<bench::Draws, String> {
    match s {
        "fresh" => Ok(bench::Draws::Fresh),
        "cached" => Ok(bench::Draws::Cached),
        _ => Err(format!("`{s}`: must be fresh or cached")),
    }
}
