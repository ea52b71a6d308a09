//! `pf-replay demo`: the main job on the data the repository ships, in one command.
//!
//! 1. convert `data/demo/demo.log` + `demo_map.dat` to MCAP with the `robotlog2mcap` library;
//! 2. write the ground truth (`demo.gt.csv`) as a `/ground_truth` MCAP;
//! 3. replay the recording through the filter with default parameters (`pf-replay run`);
//! 4. compare the estimate with the ground truth (`pf-replay diff`, evo-style APE/RPE) and
//!    report convergence time and post-convergence RMSE ([`accuracy`]);
//! 5. print accuracy, speed and where the outputs are (default `out/demo/`).
//!
//! The data is made by code in this repository ([`data`], `--regenerate`).

pub mod accuracy;
pub mod data;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use pf_msgs::foxglove::PoseInFrame;
use pf_msgs::{McapWriter, WriterOptions, frames, topics};

use crate::cli::{Cli, Command};

/// Arguments of `pf-replay demo`.
#[derive(Debug, Clone, clap::Args)]
pub struct DemoArgs {
    /// The demo data (default: `data/demo` of this checkout).
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// Where the outputs go.
    #[arg(long, value_name = "DIR", default_value = "out/demo")]
    pub out: PathBuf,
    /// Rebuild the demo data from code first (floor plan and simulated run), overwriting the
    /// files in the data directory.
    #[arg(long)]
    pub regenerate: bool,
    /// Seed of the filter.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads for the filter (default: one per core).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// No progress bars.
    #[arg(short, long)]
    pub quiet: bool,
}

/// What the demo measured.
#[derive(Debug, Clone)]
pub struct DemoReport {
    pub accuracy: accuracy::Accuracy,
    pub replay: crate::run::RunSummary,
    pub run_output: PathBuf,
}

fn parse_run(args: &[String]) -> anyhow::Result<crate::run::RunArgs> {
    match Cli::try_parse_from(args)?.command {
        Command::Run(run) => Ok(run),
        _ => anyhow::bail!("internal: not a run command"),
    }
}

/// Writes the true poses of a ground-truth CSV as `/ground_truth` (and the map as `/map`, so
/// the file shows on its own in a viewer).
fn write_ground_truth_mcap(csv: &Path, map: &Path, out: &Path) -> anyhow::Result<()> {
    let truth = accuracy::read_ground_truth_csv(csv)?;
    let (loaded, _) = crate::simulate::load_map(map)?;
    let options = WriterOptions {
        library: format!("pf-replay {} demo", env!("CARGO_PKG_VERSION")),
        inputs: vec![csv.to_owned(), map.to_owned()],
        ..WriterOptions::default()
    };
    let mut w = McapWriter::create(out, &options)?;
    let t0 = truth.first().map_or(0, |p| p.time_ns);
    w.write(topics::MAP, t0, &loaded.grid().to_grid(t0)?)?;
    for p in &truth {
        let msg = PoseInFrame::planar(p.time_ns, frames::MAP, p.x_m, p.y_m, p.yaw_rad);
        w.write(topics::GROUND_TRUTH, p.time_ns, &msg)?;
    }
    w.finish()?;
    Ok(())
}

/// Runs the demo and returns its figures (printing as it goes).
pub fn run_demo(args: &DemoArgs) -> anyhow::Result<DemoReport> {
    let data_dir = args.data.clone().unwrap_or_else(data::default_dir);
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let files = if args.regenerate {
        data::regenerate(&data_dir, &args.out.join("demo.sim.mcap"), args.quiet)?
    } else {
        data::DemoFiles::in_dir(&data_dir)
    };
    files.check()?;

    let recording = args.out.join("demo.mcap");
    let convert = robotlog2mcap::convert(&robotlog2mcap::ConvertOptions {
        log: files.log.clone(),
        map: Some(files.map.clone()),
        output: recording.clone(),
        lenient: false,
        compression: pf_msgs::Compression::Zstd,
        progress: !args.quiet,
    })
    .with_context(|| format!("converting {}", files.log.display()))?;
    println!(
        "1. converted {} + {} -> {} ({}, {:.1} s of log, {:.1} MB)",
        files.log.display(),
        files.map.display(),
        recording.display(),
        convert.counts.describe(),
        convert.last_ts_secs - convert.first_ts_secs,
        convert.output_bytes as f64 / 1e6
    );

    let truth_mcap = args.out.join("demo.gt.mcap");
    write_ground_truth_mcap(&files.ground_truth, &files.map, &truth_mcap)?;
    println!(
        "2. ground truth {} -> {}",
        files.ground_truth.display(),
        truth_mcap.display()
    );

    let run_output = args.out.join("demo.pf.mcap");
    let mut run_args: Vec<String> = ["pf-replay", "run"].iter().map(|s| s.to_string()).collect();
    run_args.extend([
        recording.display().to_string(),
        "-o".into(),
        run_output.display().to_string(),
        "--seed".into(),
        args.seed.to_string(),
    ]);
    if args.quiet {
        run_args.push("--quiet".into());
    }
    let config = crate::run::RunConfig::from_args(parse_run(&run_args)?)?;
    let threads = args.threads;
    let replay = crate::run::with_threads(threads, || crate::run::replay(&config))?;
    let particles = config.params.filter.particles;
    let evals_per_s = replay.beam_evaluations as f64 / replay.filter_time.as_secs_f64().max(1e-9);
    println!(
        "3. replayed {} scans ({:.1} s of log) with {particles} particles in {:.2} s wall: \
         {:.0}x real time, {:.2e} particle-beam evaluations/s in the filter (range table {} \
         in {:.2} s)",
        replay.scans,
        replay.log_span_secs,
        replay.wall.as_secs_f64(),
        replay.times_real_time(),
        evals_per_s,
        replay.table_outcome.label(),
        replay.table_time.as_secs_f64()
    );

    println!(
        "4. pf-replay diff {} {} --ref-topic /ground_truth:",
        truth_mcap.display(),
        run_output.display()
    );
    let plot = args.out.join("demo.diff.png");
    crate::cli::run_from_args([
        "pf-replay".to_owned(),
        "diff".into(),
        truth_mcap.display().to_string(),
        run_output.display().to_string(),
        "--ref-topic".into(),
        topics::GROUND_TRUTH.into(),
        "--plot".into(),
        plot.display().to_string(),
    ])?;

    let truth = accuracy::read_ground_truth_csv(&files.ground_truth)?;
    let estimates = accuracy::read_poses(&run_output, topics::PF_POSE)?;
    let start_ns = truth.first().map_or(0, |p| p.time_ns);
    let acc = accuracy::evaluate(&truth, &estimates, start_ns, u64::MAX);
    println!("5. accuracy: {}", acc.describe());
    if let Some(t) = acc.converged_after_s {
        println!(
            "   Why two RMSE figures: the APE rmse of step 4 covers every estimate, including \
             the first {t:.1} s while the filter was still converging (its max is that start); \
             this one covers only the estimates after convergence (error below {} m from then \
             to the end).",
            accuracy::CONVERGED_M
        );
    }
    println!(
        "   outputs in {}: demo.mcap (recording), demo.pf.mcap (filter output: /pf/pose, \
         /pf/particles, ...; open it in Foxglove or Lichtblick), demo.gt.mcap, demo.diff.png",
        args.out.display()
    );
    Ok(DemoReport {
        accuracy: acc,
        replay,
        run_output,
    })
}

pub fn execute(args: DemoArgs) -> anyhow::Result<ExitCode> {
    run_demo(&args)?;
    Ok(ExitCode::SUCCESS)
}
