//! `pf-replay export` (not written yet).

use std::process::ExitCode;

/// Arguments of `pf-replay export`.
#[derive(Debug, clap::Args)]
pub struct ExportArgs {}

pub fn execute(_args: ExportArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("pf-replay export is not implemented yet")
}
