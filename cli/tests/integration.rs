//! The command's integration tests, one module per file beside this one, in one test binary
//! (linked once, and the harness shares its threads among all of them). A file's tests are
//! selected by their module: `cargo test -p beliefsteer-cli --test integration sweep::`.

mod cli;
mod covsteer_cli;
mod reproduce;
mod sweep;
