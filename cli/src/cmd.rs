//! One module per subcommand: its clap options (`*Args`, or `BenchCommand` for `bench`'s own
//! subcommands) and its `run`, which checks them, does the work (or hands it to the module that
//! does: [`crate::reproduce`], [`crate::sweep`], [`crate::bench`]) and prints the result.
//! `main` only parses the command line, dispatches here and turns the error into an exit code.

pub mod bench;
pub mod confusion;
pub mod covsteer;
pub mod fit_modes;
pub mod fit_policy;
pub mod gpu_check;
pub mod gpu_info;
#[cfg(feature = "records")]
pub mod probe_response;
#[cfg(feature = "records")]
pub mod report;
#[cfg(feature = "records")]
pub mod reproduce;
#[cfg(feature = "records")]
pub mod run;
#[cfg(feature = "records")]
pub mod sweep;
