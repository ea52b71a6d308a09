//! Argument parsing and dispatch. Exit codes: 0 ok, 1 a `diff` beyond tolerance, 2 an error.

use std::ffi::OsString;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Replay robot recordings (MCAP) through a Monte Carlo localizer and inspect the results.
#[derive(Debug, Parser)]
#[command(name = "pf-replay", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the main job on the shipped demo: convert, replay, diff against ground truth.
    Demo(crate::demo::DemoArgs),
    /// Replay a recording through the filter and write what it believed to a new MCAP.
    Run(crate::run::RunArgs),
    /// Print the effective parameters (defaults, file, overrides) as JSON.
    Params(crate::params_cmd::ParamsArgs),
    /// Compare estimate channels of runs against a reference (evo-style APE/RPE).
    Diff(crate::diff::DiffArgs),
    /// Export a pose channel to TUM or CSV.
    Export(crate::export::ExportArgs),
    /// Simulate a robot run on a map, with ground truth.
    Simulate(crate::simulate::SimulateArgs),
    /// Measure the filter's throughput on real data.
    Bench(crate::bench::BenchArgs),
    /// Map files: export any map as ROS map_server YAML + PGM, build one from a recording's
    /// scans, write a generated floor plan.
    Map(crate::map_cmd::MapArgs),
    /// List (`--list`) or clear (`--clear`) the range-table cache.
    Cache(crate::cache_cmd::CacheArgs),
    /// Draw a replay output as a movie (GIF or PNG frames): map, particles, scans, path, stats.
    Render(crate::render_cmd::RenderArgs),
    /// Replay inputs x parameter sets x seeds, resumably (`sweep report DIR...` summarises).
    Sweep(crate::sweep::SweepArgs),
    /// Estimate range bias, scale, the map's wall offset and the laser mount from a run.
    Calibrate(crate::calibrate::CalibrateArgs),
}

/// Parses `args` (the first one is the program name) and runs the command.
pub fn run_from_args<I, T>(args: I) -> anyhow::Result<ExitCode>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = Cli::try_parse_from(args)?;
    dispatch(cli)
}

/// Parses a whole `pf-replay diff ...` command line and runs it like
/// [`crate::diff::execute_to`] (the report to `report_out`), for tests that speak argv.
pub fn diff_from_args_to<I, T>(
    args: I,
    report_out: &mut dyn std::io::Write,
) -> anyhow::Result<ExitCode>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    match Cli::try_parse_from(args)?.command {
        Command::Diff(args) => crate::diff::execute_to(args, report_out),
        _ => anyhow::bail!("not a diff command line"),
    }
}

/// Runs a parsed command.
pub fn dispatch(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Demo(args) => crate::demo::execute(args),
        Command::Run(args) => crate::run::execute(args),
        Command::Params(args) => crate::params_cmd::execute(args),
        Command::Diff(args) => crate::diff::execute(args),
        Command::Export(args) => crate::export::execute(args),
        Command::Simulate(args) => crate::simulate::execute(args),
        Command::Bench(args) => crate::bench::execute(args),
        Command::Map(args) => crate::map_cmd::execute(args),
        Command::Cache(args) => crate::cache_cmd::execute(args),
        Command::Render(args) => crate::render_cmd::execute(args),
        Command::Sweep(args) => crate::sweep::execute(args),
        Command::Calibrate(args) => crate::calibrate::execute(args),
    }
}

/// The binary's entry point: prints errors with their context chain and maps them to exit 2.
pub fn main_with_args<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    match dispatch(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
