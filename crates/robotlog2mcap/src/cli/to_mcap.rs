//! `robotlog2mcap LOG [--map MAP] -o OUT.mcap [--format robotlog|carmen] [--lenient]
//! [--profile json|ros2] [--compression zstd|lz4|none] [--laser-fov-deg F] [--laser-step-deg S] [--quiet]`

use crate::convert::{ConvertOptions, ConvertReport, InputOptions, LogFormat, convert_with};
use crate::summary::human_bytes;
use anyhow::Context as _;
use clap::Parser;
use pf_msgs::Compression;
use std::ffi::OsString;
use std::path::PathBuf;
use std::process::ExitCode;

/// Convert a CMU robotlog or CARMEN log (and an occupancy map) to MCAP, losslessly:
/// Foxglove schemas for viewers (/map, /odom, /scan, /tf; for CARMEN also /reference_pose
/// and /ground_truth) plus the raw records (/robotlog/odometry and /robotlog/laser, or
/// /carmen/log) from which mcap2log rebuilds the log byte for byte.
#[derive(Debug, Parser)]
#[command(name = "robotlog2mcap", version)]
pub struct Args {
    /// The log file (`.log`, or gzip-compressed `.log.gz`): robotlog or CARMEN.
    pub log: PathBuf,
    /// The log's format; detected from its first line when not given.
    #[arg(long, value_enum)]
    pub format: Option<LogFormat>,
    /// The occupancy map, written once to /map: a `wean.dat`-format file (`.gz` accepted) or
    /// a ROS map_server `.yaml` (+ its PGM/PNG image; `mode` trinary/scale/raw, `negate`,
    /// origin yaw in quarter turns), placed at its origin.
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
    /// CARMEN `FLASER`/`RLASER`: the laser's field of view, degrees (the first beam is at
    /// minus half of it). Default: the log's PARAM `laser_front_laser_fov`, else 180.
    #[arg(long)]
    pub laser_fov_deg: Option<f64>,
    /// CARMEN `FLASER`/`RLASER`: degrees between beams. Default: the log's PARAM
    /// `laser_front_laser_resolution`, else from the count (180 or 181 beams: 1; 360 or 361: 0.5).
    #[arg(long)]
    pub laser_step_deg: Option<f64>,
    /// CARMEN: how far a timestamp may go back behind the latest (messages arriving out of
    /// order), s; further is an error.
    #[arg(long, default_value_t = 1.0)]
    pub max_backstep_secs: f64,
    /// The wire profile: `json` (JSON with Foxglove schemas, the default) or `ros2` (ROS 2
    /// CDR messages, for `ros2 bag play` and nav2; see the crate docs' `wire` module).
    #[arg(long, value_enum, default_value = "json")]
    pub profile: crate::wire::Profile,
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
    let options = ConvertOptions {
        log: args.log.clone(),
        map: args.map.clone(),
        output: args.output.clone(),
        lenient: args.lenient,
        compression: args.compression,
        progress: !args.quiet,
    };
    let input = InputOptions {
        profile: args.profile,
        format: args.format,
        geometry: carmen::GeometryOverride {
            fov_rad: args.laser_fov_deg.map(f64::to_radians),
            step_rad: args.laser_step_deg.map(f64::to_radians),
        },
        max_backstep_secs: args.max_backstep_secs,
    };
    let report = convert_with(&options, &input).with_context(|| {
        format!(
            "converting {} to {}",
            args.log.display(),
            args.output.display()
        )
    })?;
    if args.map.is_none() {
        // Printed even with --quiet: the output cannot be replayed without a map. After the
        // conversion, so that a failed one prints only its error.
        eprintln!(
            "warning: no --map: the output has no /map, so a viewer shows the scans without \
             walls and `pf-replay run` needs `--map MAP` (the log's map file, e.g. wean.dat, \
             or one made from the log with `pf-replay map build`)"
        );
    }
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
    if let Some(c) = &report.carmen {
        print_carmen(args, c);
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

/// Skipped lines always; the lasers and how the timestamps were read unless `--quiet`.
fn print_carmen(args: &Args, c: &crate::CarmenReport) {
    if c.skipped.skipped_lines > 0 {
        eprintln!(
            "warning: skipped {} bad line(s) of {}; the first {}:",
            c.skipped.skipped_lines,
            args.log.display(),
            c.skipped.first_errors.len()
        );
        for e in &c.skipped.first_errors {
            eprintln!("  {e}");
        }
    }
    if args.quiet {
        return;
    }
    for (id, (topic, g)) in &c.lasers {
        eprintln!(
            "laser {id} -> {topic}: {} beams from {:.2} to {:.2} deg, {:.3} deg apart ({})",
            g.beams,
            g.start_angle_rad.to_degrees(),
            g.end_angle_rad().to_degrees(),
            g.angle_step_rad.to_degrees(),
            match g.source {
                carmen::GeometrySource::Message => "as the log's laser messages state",
                carmen::GeometrySource::Inferred { from_params: true } => {
                    "from the beam count and the log's PARAM lines"
                }
                carmen::GeometrySource::Inferred { from_params: false } => {
                    "guessed from the beam count: a 180 degree field of view"
                }
                carmen::GeometrySource::Override => "from --laser-fov-deg / --laser-step-deg",
            }
        );
    }
    let t = &c.timing;
    let clamped = if t.clamped == 0 {
        "no stamp was behind the latest".to_owned()
    } else {
        format!(
            "{} stamps up to {:.3} s behind were clamped",
            t.clamped, t.max_clamped_secs
        )
    };
    eprintln!(
        "timestamps: {} scan-pose copies took their scan's time, {} lines without a usable \
         stamp took the latest, {clamped}; {} messages share the time of the one before{}",
        t.scan_pose_copies,
        t.unstamped,
        t.equal_times,
        if t.coarsest_stamp_secs > 1.0 {
            format!(" (stamps printed to {} s only)", t.coarsest_stamp_secs)
        } else {
            String::new()
        }
    );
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
