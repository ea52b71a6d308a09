//! `pf-replay bench`: end-to-end timings of `run` on a real recording.
//!
//! Runs the same replay as `pf-replay run` (reading, range table, filter, writing) and
//! reports, for the given recording and parameters:
//! - the first run with a **cold** table (a fresh cache directory: the table is built),
//! - `--runs` further runs with the table **from the cache** (minimum and median wall time),
//! - the speed as a multiple of real time, the filter's throughput in particle-beam
//!   evaluations per second (particles x used beams x scans / time inside predict+update),
//! - the output size, and with `--full-fidelity` also the size of an output that keeps every
//!   particle of every update,
//! - the process's peak resident memory (`VmHWM`, Linux).
//!
//! Timings are measured, never asserted: tests do not call this.
//!
//! ```text
//! cargo run --release -p robotlog2mcap -- ../shared/data/wean/robotdata1.log \
//!     --map ../shared/data/wean/wean.dat -o /tmp/robotdata1.mcap
//! cargo run --release -p pf-replay -- bench /tmp/robotdata1.mcap
//! ```

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;

use crate::params_file::ParamSources;
use crate::run::{self, RunConfig, RunSummary};

/// Arguments of `pf-replay bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// A converted recording (e.g. `robotlog2mcap robotdata1.log --map wean.dat -o IN.mcap`).
    #[arg(value_name = "IN.mcap")]
    pub input: PathBuf,
    #[command(flatten)]
    pub params: ParamSources,
    /// Number of particles (shorthand for `--set filter.particles=N`): the count with
    /// `filter.kld.enabled=false`; with KLD on (the default) see `pf-replay run --help`.
    #[arg(long, value_name = "N")]
    pub particles: Option<usize>,
    /// Worker threads (default: one per core).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Runs with the table from the cache, after the cold one.
    #[arg(long, value_name = "N", default_value_t = 3)]
    pub runs: usize,
    /// Seed of every run.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also run once keeping every particle of every update, to report that output's size.
    #[arg(long)]
    pub full_fidelity: bool,
}

fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

/// Peak resident set size of this process in bytes (Linux `VmHWM`), if known.
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

pub fn execute(args: BenchArgs) -> anyhow::Result<ExitCode> {
    let mut sources = args.params.clone();
    if let Some(n) = args.particles {
        sources.set.push(format!("filter.particles={n}"));
    }
    let params = sources.load()?;
    let work = tempfile::tempdir().context("creating a scratch directory")?;
    let config = |name: &str, snapshot_max: usize| RunConfig {
        input: args.input.clone(),
        output: Some(work.path().join(name)),
        params: params.clone(),
        seed: args.seed,
        laser_offset_set: sources.sets_key(run::mount::OFFSET_KEY),
        threads: args.threads,
        start_secs: None,
        end_secs: None,
        snapshot_every: run::DEFAULT_SNAPSHOT_EVERY,
        snapshot_max,
        passthrough: true,
        map_file: None,
        topics: run::ros2::TopicChoice::default(),
        cache_dir: Some(work.path().join("cache")),
        quiet: true,
        profile: Default::default(),
        live: None,
    };
    let replay = |c: &RunConfig| run::with_threads(c.threads, || run::replay(c));

    let cold = replay(&config("cold.mcap", run::DEFAULT_SNAPSHOT_MAX))?;
    let mut warm: Vec<RunSummary> = Vec::new();
    for i in 0..args.runs {
        warm.push(replay(&config(
            &format!("warm{i}.mcap"),
            run::DEFAULT_SNAPSHOT_MAX,
        ))?);
    }
    let full = if args.full_fidelity {
        Some(replay(&config("full.mcap", 0))?)
    } else {
        None
    };

    let threads = args.threads.unwrap_or_else(rayon::current_num_threads);
    println!(
        "pf-replay bench: {} ({} scans, {:.1} s of log), {} particles, {} beams used of 180, \
         {threads} threads, seed {}",
        args.input.display(),
        cold.scans,
        cold.log_span_secs,
        cold.particles.describe(),
        180usize.div_ceil(params.sensor.beam_subsample.max(1)),
        args.seed
    );
    println!(
        "  cold table : {:.3} s wall (table built in {:.3} s), {:.0}x real time",
        secs(cold.wall),
        secs(cold.table_time),
        cold.times_real_time()
    );
    if !warm.is_empty() {
        let mut walls: Vec<f64> = warm.iter().map(|s| secs(s.wall)).collect();
        walls.sort_by(f64::total_cmp);
        let median = walls[walls.len() / 2];
        let best = warm
            .iter()
            .min_by(|a, b| a.wall.cmp(&b.wall))
            .unwrap_or(&cold);
        println!(
            "  warm table : min {:.3} s, median {median:.3} s wall over {} runs (table read in \
             {:.3} s), {:.0}x real time",
            walls[0],
            walls.len(),
            secs(best.table_time),
            best.log_span_secs / walls[0].max(1e-9)
        );
        println!(
            "  filter     : {:.3} s in predict+update, {:.3e} particle-beam evaluations/s",
            secs(best.filter_time),
            best.beam_evaluations as f64 / secs(best.filter_time).max(1e-9)
        );
    }
    println!(
        "  output     : {:.1} MB (snapshots every {} update(s), at most {} particles)",
        cold.output_bytes as f64 / 1e6,
        run::DEFAULT_SNAPSHOT_EVERY,
        run::DEFAULT_SNAPSHOT_MAX
    );
    if let Some(full) = &full {
        println!(
            "  full fidelity output (every particle of every update): {:.1} MB",
            full.output_bytes as f64 / 1e6
        );
    }
    match peak_rss_bytes() {
        Some(b) => println!("  peak RSS   : {:.0} MB", b as f64 / 1e6),
        None => println!("  peak RSS   : unknown (no /proc/self/status)"),
    }
    if let Some(p) = cold.final_estimate {
        println!(
            "  final estimate: x {:.2} m, y {:.2} m (position std {:.2} m)",
            p.x_cm / 100.0,
            p.y_cm / 100.0,
            cold.final_position_std_cm / 100.0
        );
    }
    Ok(ExitCode::SUCCESS)
}
