//! `pf-replay demo`: the main job on the data the repository ships, in one command.
//!
//! 1. convert `data/demo/demo.log` + `demo_map.dat` to MCAP with the `robotlog2mcap` library;
//! 2. write the ground truth (`demo.gt.csv`) as a `/ground_truth` MCAP;
//! 3. replay the recording through the filter with default parameters (`pf-replay run`);
//! 4. compare the estimate with the ground truth (`pf-replay diff`, evo-style APE/RPE) and
//!    report convergence time and post-convergence RMSE ([`pf_eval::accuracy`]);
//! 5. print accuracy, speed and where the outputs are (default `out/demo/`).
//!
//! The data is made by code in this repository ([`data`], `--regenerate`). Each step calls
//! the library function its subcommand calls, with typed arguments.

pub mod data;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use pf_eval::accuracy;
use pf_msgs::foxglove::{PoseInFrame, Timestamp};
use pf_msgs::{McapWriter, WriterOptions, frames, topics};

use crate::diff::DiffArgs;
use crate::params_file::ParamSources;
use crate::run::RunArgs;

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
    /// Convergence and RMSE against the ground truth.
    pub accuracy: accuracy::Accuracy,
    /// What the replay did.
    pub replay: crate::run::RunSummary,
    /// The filter's output MCAP.
    pub run_output: PathBuf,
}

/// Writes the true poses of a ground-truth CSV as `/ground_truth` (and the map as `/map`, so
/// the file shows on its own in a viewer).
fn write_ground_truth_mcap(csv: &Path, map: &Path, out: &Path) -> anyhow::Result<()> {
    let truth = accuracy::read_ground_truth_csv(csv)?;
    let (loaded, _) = pf_sim::load_map(map)?;
    let options = WriterOptions {
        library: format!("pf-replay {} demo", env!("CARGO_PKG_VERSION")),
        inputs: vec![csv.to_owned(), map.to_owned()],
        ..WriterOptions::default()
    };
    let mut w = McapWriter::create(out, &options)?;
    let t0 = truth.first().map_or(0, |p| p.time_ns);
    w.write(topics::MAP, t0, &loaded.grid().to_grid(t0)?)?;
    for p in &truth {
        let msg = PoseInFrame {
            timestamp: Timestamp::from_ns(p.time_ns),
            frame_id: frames::MAP.to_owned(),
            pose: p.pose,
        };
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
    let config = crate::run::RunConfig::from_args(RunArgs {
        input: recording.clone(),
        output: Some(run_output.clone()),
        params: ParamSources::default(),
        seed: args.seed,
        particles: None,
        threads: None,
        snapshot_every: crate::run::DEFAULT_SNAPSHOT_EVERY,
        snapshot_max: crate::run::DEFAULT_SNAPSHOT_MAX,
        no_passthrough: false,
        allow_truncated: false,
        window: Default::default(),
        source: Default::default(),
        quiet: args.quiet,
        profile: Default::default(),
        live: Default::default(),
    })?;
    let threads = args.threads;
    let replay = crate::run::with_threads(threads, || crate::run::replay(&config))?;
    let particles = replay.particles.describe();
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
    crate::diff::execute(DiffArgs {
        reference: truth_mcap.clone(),
        runs: vec![run_output.clone()],
        topic: topics::PF_POSE.to_owned(),
        ref_topic: Some(topics::GROUND_TRUTH.to_owned()),
        max_dt_secs: crate::diff::DEFAULT_MAX_DT_S,
        align: false,
        rpe_delta_m: crate::diff::DEFAULT_RPE_DELTA_M,
        tolerance_m: None,
        json: false,
        csv: None,
        plot: Some(plot),
        out: None,
        quiet: args.quiet,
    })?;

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

/// Runs `pf-replay demo`.
pub fn execute(args: DemoArgs) -> anyhow::Result<ExitCode> {
    run_demo(&args)?;
    Ok(ExitCode::SUCCESS)
}
