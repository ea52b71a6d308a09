//! `pf-replay`: replay recordings through the particle filter, compare runs, simulate.

use std::process::ExitCode;

fn main() -> ExitCode {
    pf_replay::cli::main_with_args(std::env::args_os())
}
