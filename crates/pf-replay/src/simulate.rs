//! `pf-replay simulate` (not written yet).

use std::process::ExitCode;

/// Arguments of `pf-replay simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {}

pub fn execute(_args: SimulateArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("pf-replay simulate is not implemented yet")
}
