//! The `beliefsteer` command line: the subcommands and their one-line help, dispatch to
//! [`cmd`] (one module per subcommand), and the exit code: 0 on success, 2 for a usage error
//! (a bad option or file: [`is_usage_error`]), 1 for any other failure, with a one-line
//! `error: ...` on standard error.

use beliefsteer::config::ConfigError;
use beliefsteer::output::OutputError;
use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod bench;
mod choice;
mod cmd;
mod common;
#[cfg(feature = "records")]
mod figures;
#[cfg(feature = "records")]
mod reproduce;
#[cfg(feature = "records")]
mod resume;
#[cfg(feature = "records")]
mod sweep;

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
    #[cfg(feature = "records")]
    /// Run one episode and write its trace (CSV), metrics (JSON) and figure (PNG).
    Run(cmd::run::RunArgs),
    #[cfg(feature = "records")]
    /// Reproduce the paper's comparison: every planner on the same trials of both scenarios,
    /// per-episode records (Parquet), Tables I and II (Markdown, CSV, LaTeX) with the paper's
    /// numbers beside ours. Interrupted and started again with the same arguments, it resumes
    /// from the episodes already recorded.
    Reproduce(cmd::reproduce::ReproduceArgs),
    #[cfg(feature = "records")]
    /// Run a parameter sweep (a TOML file: a base experiment and a grid over dotted planner
    /// keys, e.g. `planner.ours.alpha = [0.05, 0.1]`); per-episode records with the point's
    /// parameters as columns (Parquet). Killed and started again, it resumes; `--shard i/n`
    /// runs a deterministic share, so machines or Slurm array tasks can split a sweep.
    Sweep(cmd::sweep::SweepArgs),
    #[cfg(feature = "records")]
    /// Aggregate a sweep directory (every shard and partial result under it): print the
    /// per-point table (Markdown), write its CSV and the heatmaps or line plots to DIR/report/.
    Report(cmd::report::ReportArgs),
    /// Measure throughput.
    #[command(subcommand)]
    Bench(cmd::bench::BenchCommand),
    /// Check the beliefs against the simulated CEI drivers: the confusion matrix of the most
    /// likely intent against the true type, for the mode library's belief and the policy
    /// belief's (shadow drivers), observed from a passive idm ego or any planner (`--ego`).
    Confusion(cmd::confusion::ConfusionArgs),
    /// Identify the mode library from the simulated CEI drivers: episodes of every type against
    /// a persistently exciting ego (random creep, hold, brake and press probes) on a training
    /// and a held-out seed, a maximum-likelihood fit of the modes and the pressure feature, the
    /// held-out one-step predictive log-likelihood of the fitted and the starting library side
    /// by side, and the fitted library written with its provenance.
    FitModes(cmd::fit_modes::FitModesArgs),
    /// Identify the policy library (the belief's shadow drivers: each type's risk bounds and
    /// preferred-speed offset) from episodes of the simulated drivers against the exciting ego
    /// on a training seed; print the held-out one-step predictive log-likelihood of the observed
    /// speeds beside the mode library's, and write the library with its provenance.
    FitPolicy(cmd::fit_policy::FitPolicyArgs),
    #[cfg(feature = "records")]
    /// Check the mode library's response to the ego's probes against the simulated drivers':
    /// each type's measured speed response to creep, brake and press (against hold) beside the
    /// library's predicted one, their sign agreement, and the belief's confusion matrices at
    /// 1 s and 3 s behind a passive and a probing ego (Markdown, CSV, figures).
    ProbeResponse(cmd::probe_response::ProbeResponseArgs),
    /// List the GPU adapters wgpu sees (name, type, API, driver, limits) and which one
    /// `--backend auto` and `--backend wgpu` would use.
    ///
    /// WGPU_BACKEND (e.g. `vulkan`, `gl`) restricts the wgpu backends looked at and
    /// WGPU_ADAPTER_NAME (a case-insensitive substring of an adapter's name) the adapters;
    /// both are honoured here as everywhere. No adapter at all is not an error here.
    GpuInfo(cmd::gpu_info::GpuInfoArgs),
    /// Run the GPU parity checks (the test suite's: Philox draws bit for bit; costs, CVaR,
    /// E[H] and their gradients against the CPU reference within f32 tolerance over random
    /// and edge-case requests; batch-split invariance; 100,000 requests in one batch; `ours`
    /// on both backends) on every adapter that computes. Exit status 1 if any check fails.
    GpuCheck(cmd::gpu_check::GpuCheckArgs),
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
    Covsteer(cmd::covsteer::CovsteerArgs),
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
        #[cfg(feature = "records")]
        None => cmd::run::run(cmd::run::RunArgs::default()),
        #[cfg(not(feature = "records"))]
        None => Err(UsageError(
            "this build is engine-only (built without the `records` feature): name a command \
             (see --help); `run`, `reproduce`, `sweep`, `report` and `probe-response` need the \
             default build"
                .into(),
        )
        .into()),
        #[cfg(feature = "records")]
        Some(Command::Run(args)) => cmd::run::run(args),
        #[cfg(feature = "records")]
        Some(Command::Reproduce(args)) => cmd::reproduce::run(args),
        #[cfg(feature = "records")]
        Some(Command::Sweep(args)) => cmd::sweep::run(args),
        #[cfg(feature = "records")]
        Some(Command::Report(args)) => cmd::report::run(args),
        Some(Command::Bench(command)) => cmd::bench::run(command),
        Some(Command::Confusion(args)) => cmd::confusion::run(args),
        Some(Command::FitModes(args)) => cmd::fit_modes::run(args),
        Some(Command::FitPolicy(args)) => cmd::fit_policy::run(args),
        #[cfg(feature = "records")]
        Some(Command::ProbeResponse(args)) => cmd::probe_response::run(args),
        Some(Command::GpuInfo(args)) => cmd::gpu_info::run(args),
        Some(Command::GpuCheck(args)) => cmd::gpu_check::run(args),
        Some(Command::Covsteer(args)) => cmd::covsteer::run(args),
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
