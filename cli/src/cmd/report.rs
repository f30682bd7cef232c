//! `beliefsteer report`'s options and output: the per-point table of a sweep directory and the
//! paired comparison of every point with the first on standard output (built by
//! [`crate::sweep::report`], which also writes them and the plots to `DIR/report/`), and what was
//! written on standard error.

use crate::common::{err, out};
use crate::sweep;
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct ReportArgs {
    /// A sweep's output directory.
    #[arg(value_name = "DIR")]
    dir: PathBuf,
}

pub fn run(args: ReportArgs) -> anyhow::Result<()> {
    let (md, figs, episodes) = sweep::report(&args.dir)?;
    out!("{md}");
    err!(
        "report: {episodes} episodes; {} and {} figures (PNG and SVG) in {}",
        "points.md, points.csv, paired.md, paired.csv",
        figs.len(),
        args.dir.join("report").display()
    );
    Ok(())
}
