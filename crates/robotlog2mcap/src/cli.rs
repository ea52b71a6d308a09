//! The two command lines, one file each, sharing how they end: errors printed with their
//! whole cause chain, exit code 0 on success and 2 on error.

pub mod to_log;
pub mod to_mcap;

use std::process::ExitCode;

/// Exit code of a failed run (1 is reserved for "ran fine, found a difference").
pub const EXIT_ERROR: u8 = 2;

fn finish(result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(EXIT_ERROR)
        }
    }
}
