//! `beliefsteer covsteer`: solves the feedback covariance-steering SDP of a TOML problem file and
//! prints the policy as one line of JSON; an unsolved problem still prints its JSON, then fails
//! (exit code 1), and a bad file is a usage error (exit code 2).

use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct CovsteerArgs {
    /// The problem file (TOML; see `beliefsteer covsteer --help` for the keys).
    #[arg(value_name = "PROBLEM.toml")]
    problem: PathBuf,
}

pub fn run(args: CovsteerArgs) -> anyhow::Result<()> {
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
