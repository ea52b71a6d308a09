//! `pf-replay bench` (not written yet).

use std::process::ExitCode;

/// Arguments of `pf-replay bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {}

pub fn execute(_args: BenchArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("pf-replay bench is not implemented yet")
}
