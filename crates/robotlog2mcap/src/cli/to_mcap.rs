//! `robotlog2mcap LOG [--map MAP] -o OUT.mcap [--lenient] [--compression zstd|lz4|none] [--quiet]`

use crate::convert::{ConvertOptions, ConvertReport, convert};
use crate::summary::human_bytes;
use anyhow::Context as _;
use clap::Parser;
use pf_msgs::Compression;
use std::ffi::OsString;
use std::path::PathBuf;
use std::process::ExitCode;

/// Convert a CMU robotlog log (and its occupancy map) to MCAP, losslessly: Foxglove
/// schemas for viewers (/map, /odom, /scan, /tf) plus the raw records (/robotlog/odometry,
/// /robotlog/laser) from which mcap2robotlog rebuilds the log byte for byte.
#[derive(Debug, Parser)]
#[command(name = "robotlog2mcap", version)]
pub struct Args {
    /// The robotlog file (`.log`, or gzip-compressed `.log.gz`).
    pub log: PathBuf,
    /// The occupancy map (`wean.dat` format), written once to /map.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// The MCAP file to write (through a temporary file, renamed when complete).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Skip bad lines (counted, the first few shown) instead of stopping at the first.
    #[arg(long)]
    pub lenient: bool,
    /// Chunk compression: zstd, lz4 or none.
    #[arg(long, default_value = "zstd")]
    pub compression: Compression,
    /// No progress bar and no summary (errors and skipped-line warnings still print).
    #[arg(short, long)]
    pub quiet: bool,
}

/// Runs the command as `main` does; `args` includes the program name.
pub fn main_with_args(args: impl IntoIterator<Item = impl Into<OsString> + Clone>) -> ExitCode {
    let args = Args::parse_from(args);
    super::finish(run(&args).map(|_| ()))
}

/// Converts and prints what the command prints.
pub fn run(args: &Args) -> anyhow::Result<ConvertReport> {
    if args.map.is_none() {
        // Printed even with --quiet: the output cannot be replayed without a map.
        eprintln!(
            "warning: no --map: the output has no /map, so a viewer shows the scans without \
             walls and `pf-replay run` needs `--map wean.dat`"
        );
    }
    let options = ConvertOptions {
        log: args.log.clone(),
        map: args.map.clone(),
        output: args.output.clone(),
        lenient: args.lenient,
        compression: args.compression,
        progress: !args.quiet,
    };
    let report = convert(&options).with_context(|| {
        format!(
            "converting {} to {}",
            args.log.display(),
            args.output.display()
        )
    })?;
    let skipped = &report.skipped;
    if skipped.skipped_lines > 0 {
        eprintln!(
            "warning: skipped {} bad line(s) of {}; the first {}:",
            skipped.skipped_lines,
            args.log.display(),
            skipped.first_errors.len()
        );
        for e in &skipped.first_errors {
            eprintln!("  {e}");
        }
    }
    if !args.quiet {
        if report.map_canonical == Some(false) {
            eprintln!(
                "note: the map's text layout is not the canonical one: --map-out will rebuild \
                 the same values, not the same bytes"
            );
        }
        eprintln!("{}", summary_line(args, &report));
    }
    Ok(report)
}

fn summary_line(args: &Args, r: &ConvertReport) -> String {
    let secs = r.elapsed.as_secs_f64();
    format!(
        "{} -> {}: {} records, t {:.3} .. {:.3} s ({:.3} s); {}; {} in {:.2} s ({:.1} MB/s of log text)",
        args.log.display(),
        args.output.display(),
        r.counts.records(),
        r.first_ts_secs,
        r.last_ts_secs,
        r.last_ts_secs - r.first_ts_secs,
        r.counts.describe(),
        human_bytes(r.output_bytes),
        secs,
        r.text_bytes as f64 / 1e6 / secs.max(1e-9),
    )
}
