//! `pf-replay diff` (not written yet).

use std::process::ExitCode;

/// Arguments of `pf-replay diff`.
#[derive(Debug, clap::Args)]
pub struct DiffArgs {}

pub fn execute(_args: DiffArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("pf-replay diff is not implemented yet")
}
