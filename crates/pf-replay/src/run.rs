//! `pf-replay run` (not written yet).

use std::process::ExitCode;

/// Arguments of `pf-replay run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {}

pub fn execute(_args: RunArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("pf-replay run is not implemented yet")
}
