//! `mcap2robotlog IN.mcap -o OUT.log [--map-out MAP] [--quiet]`

use crate::export::{ExportOptions, ExportReport, export};
use crate::summary::human_bytes;
use anyhow::Context as _;
use clap::Parser;
use std::ffi::OsString;
use std::path::PathBuf;
use std::process::ExitCode;

/// Rebuild the log text (robotlog or CARMEN, and the map file) from an MCAP written by
/// robotlog2mcap, byte for byte.
#[derive(Debug, Parser)]
#[command(name = "mcap2robotlog", version)]
pub struct Args {
    /// The MCAP file written by robotlog2mcap.
    pub input: PathBuf,
    /// The log file to write (gzip-compressed when it ends in `.gz`; through a temporary
    /// file, renamed when complete).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Also rebuild the map file from /map.
    #[arg(long)]
    pub map_out: Option<PathBuf>,
    /// No progress bar and no summary (errors and warnings still print).
    #[arg(short, long)]
    pub quiet: bool,
}

/// Runs the command as `main` does; `args` includes the program name.
pub fn main_with_args(args: impl IntoIterator<Item = impl Into<OsString> + Clone>) -> ExitCode {
    let args = Args::parse_from(args);
    super::finish(run(&args).map(|_| ()))
}

/// Exports and prints what the command prints.
pub fn run(args: &Args) -> anyhow::Result<ExportReport> {
    let options = ExportOptions {
        input: args.input.clone(),
        output: args.output.clone(),
        map_out: args.map_out.clone(),
        progress: !args.quiet,
    };
    let report = export(&options).with_context(|| {
        format!(
            "rebuilding {} from {}",
            args.output.display(),
            args.input.display()
        )
    })?;
    if report.verified == Some(false) {
        eprintln!(
            "warning: {} differs from the log the MCAP was made from (SHA-256 mismatch)",
            args.output.display()
        );
    }
    if let Some(map) = &report.map
        && map.verified == Some(false)
    {
        eprintln!("warning: the rebuilt map has the original values but not the original bytes");
    }
    if !args.quiet {
        let check = |v: Option<bool>| match v {
            Some(true) => "identical to the source (SHA-256)",
            Some(false) => "DIFFERS from the source",
            None => "no source hash recorded",
        };
        let mut line = format!(
            "{} -> {}: {} lines, {}, {}",
            args.input.display(),
            args.output.display(),
            report.lines,
            human_bytes(report.output_bytes),
            check(report.verified),
        );
        // Lines printed from fields are the norm (canonical records carry no text); worth
        // a word only when no recorded hash vouches for the result.
        if report.lines_from_fields > 0 && report.verified != Some(true) {
            line += &format!(" ({} printed from fields)", report.lines_from_fields);
        }
        if let (Some(map), Some(path)) = (&report.map, &args.map_out) {
            line += &format!(
                "; map {} x {} -> {} ({}, {})",
                map.width,
                map.height,
                path.display(),
                human_bytes(map.bytes),
                check(map.verified),
            );
        }
        eprintln!("{line}");
    }
    Ok(report)
}
