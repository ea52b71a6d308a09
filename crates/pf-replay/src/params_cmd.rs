//! `pf-replay params`: print the effective parameters (defaults <- `--params` <- `--set`) as
//! JSON, the same text a `--params` file takes. With no options it prints the defaults, which
//! is how `data/params.default.json` is made.

use std::io::Write;
use std::process::ExitCode;

use anyhow::Context;

use crate::params_file::{ParamSources, to_pretty_json};

/// Arguments of `pf-replay params`.
#[derive(Debug, clap::Args)]
pub struct ParamsArgs {
    #[command(flatten)]
    pub sources: ParamSources,
}

pub fn execute(args: ParamsArgs) -> anyhow::Result<ExitCode> {
    let params = args.sources.load()?;
    let text = to_pretty_json(&params)?;
    std::io::stdout()
        .lock()
        .write_all(text.as_bytes())
        .context("writing to stdout")?;
    Ok(ExitCode::SUCCESS)
}
