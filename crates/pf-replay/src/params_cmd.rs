//! `pf-replay params_cmd` (not written yet).

use std::process::ExitCode;

/// Arguments of `pf-replay params`.
#[derive(Debug, clap::Args)]
pub struct ParamsArgs {}

pub fn execute(_args: ParamsArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("pf-replay params is not implemented yet")
}
