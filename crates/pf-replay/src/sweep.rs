//! `pf-replay sweep`: replay several inputs with many parameter sets and seeds, resumably, and
//! `pf-replay sweep report`: what the runs did, per input and parameter set over its seeds.
//!
//! A sweep is the cartesian product of named presets (sweep file), grid values (`--grid
//! KEY=V1,V2,...` with the dotted keys of `--set`, or the sweep file's `grid`), inputs and
//! seeds. Every parameter set is checked against the schema before the first run. Each run
//! calls the replay pipeline ([`crate::run::replay_with_bar`]) on its own rayon pool and
//! writes one result file, `OUT/runs/<key>.json` ([`row::RunRow`]), atomically (temporary
//! file + rename in the same folder); the key is the SHA-256 of the canonical parameters, the
//! input's SHA-256, the seed, the time window and the binary ([`tool_identity`]). Rerunning
//! the same command skips runs whose file is there; killing it loses only the runs in
//! flight; a changed binary or parameter set gets new keys, so old rows are never taken for
//! new ones. `--shard i/n` runs the i-th of every n runs in key order, for job arrays.
//!
//! ```no_run
//! // Same as `pf-replay sweep r1.mcap r2.mcap --grid sensor.sigma_hit_cm=10,20,40 --seeds 0..3
//! // -o sweep-out`, then `pf-replay sweep report sweep-out`.
//! pf_replay::cli::run_from_args([
//!     "pf-replay", "sweep", "r1.mcap", "r2.mcap", "--grid", "sensor.sigma_hit_cm=10,20,40",
//!     "--seeds", "0..3", "-o", "sweep-out",
//! ]);
//! pf_replay::cli::run_from_args(["pf-replay", "sweep", "report", "sweep-out"]);
//! ```

pub mod exec;
pub mod measure;
pub mod plan;
pub mod plot;
pub mod report;
pub mod row;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::OnceLock;

use anyhow::Context as _;

use crate::diff::output::Output;
use crate::params_file::ParamSources;
use crate::run::{SourceArgs, WindowArgs};

/// Arguments of `pf-replay sweep`.
#[derive(Debug, Clone, clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    pub command: Option<SweepCommand>,
    #[command(flatten)]
    pub run: SweepRunArgs,
}

/// Subcommands of `pf-replay sweep`.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum SweepCommand {
    /// Merge the result folders (shards) of sweeps and write the report.
    Report(report::ReportArgs),
}

/// When to keep a run's MCAP output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Keep {
    /// Delete every output once measured.
    None,
    /// Keep the outputs of runs that failed (a damaged input: the output up to the damage).
    Failed,
    /// Keep every output (`OUT/mcap/`).
    All,
}

/// Default of `--snapshot-every` for sweeps: no particle clouds (nothing measured uses them).
pub const DEFAULT_SNAPSHOT_EVERY: u64 = 0;

/// Arguments of a sweep (everything but `report`).
#[derive(Debug, Clone, clap::Args)]
pub struct SweepRunArgs {
    /// Recordings to replay (added to the sweep file's `inputs`).
    #[arg(value_name = "IN.mcap")]
    pub inputs: Vec<PathBuf>,
    /// The result folder: `runs/<key>.json` per finished run, `mcap/` for kept outputs.
    #[arg(short, long, value_name = "DIR", required = true)]
    pub out: Option<PathBuf>,
    /// Sweep file (JSON): `inputs`, `params`, `set`, `grid`, `presets`, `seeds`.
    #[arg(long, value_name = "SWEEP.json")]
    pub file: Option<PathBuf>,
    /// Base parameters of every run (then the preset, then the grid values).
    #[command(flatten)]
    pub params: ParamSources,
    /// A swept parameter and its values, e.g. `--grid sensor.sigma_hit_cm=10,20,40`;
    /// repeatable (the runs are the cartesian product).
    #[arg(long, value_name = "KEY=V1,V2,...")]
    pub grid: Vec<String>,
    /// Seeds: `0..4` (0 to 3), `0..=4` or `0,3,7` [default: the file's, else 0].
    #[arg(long, value_name = "SEEDS")]
    pub seeds: Option<String>,
    /// Runs at once [default: one per core, each with one filter thread; see the measurement in
    /// docs/measurements.md].
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// Filter threads of each run [default: 1].
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Which runs' MCAP outputs to keep in `DIR/mcap/`.
    #[arg(long, value_enum, default_value_t = Keep::None)]
    pub keep: Keep,
    /// Run only the i-th (0-based) of every n runs, in key order (`--shard
    /// $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT`).
    #[arg(long, value_name = "I/N")]
    pub shard: Option<plan::Shard>,
    /// Compare each input's runs with this run of it (APE/RPE on `/pf/pose`); give one per
    /// input, in the inputs' order. Inputs with `/ground_truth` or `/reference_pose` need none.
    #[arg(long, value_name = "REF.mcap")]
    pub reference: Vec<PathBuf>,
    /// The map and the ROS 2 topics of every input (as for `pf-replay run`; part of the run
    /// key).
    #[command(flatten)]
    pub source: SourceArgs,
    /// The time window of every input and the range-table cache (as for `pf-replay run`).
    #[command(flatten)]
    pub window: WindowArgs,
    /// `/pf/particles` every K-th update in the outputs (0 = none).
    #[arg(long, value_name = "K", default_value_t = DEFAULT_SNAPSHOT_EVERY)]
    pub snapshot_every: u64,
    /// Run again the runs whose result file records a failure.
    #[arg(long)]
    pub retry_failed: bool,
    /// Print the runs (done or to do) and stop.
    #[arg(long)]
    pub list: bool,
    /// No progress display and no summary.
    #[arg(short, long)]
    pub quiet: bool,
}

/// Runs `pf-replay sweep` or `pf-replay sweep report`.
pub fn execute(args: SweepArgs) -> anyhow::Result<ExitCode> {
    match args.command {
        Some(SweepCommand::Report(r)) => execute_report(r),
        None => exec::execute(args.run),
    }
}

/// The binary that computes results: tool name, version and the first 16 hex digits of the
/// running executable's SHA-256 (so a rebuilt binary never reuses an old binary's rows).
pub fn tool_identity() -> String {
    static IDENTITY: OnceLock<String> = OnceLock::new();
    IDENTITY
        .get_or_init(|| {
            let exe_hash = std::env::current_exe()
                .map_err(anyhow::Error::from)
                .and_then(|exe| crate::run::provenance::sha256_file(&exe))
                .map_or_else(|_| "unknown-exe".to_owned(), |h| h[..16].to_owned());
            format!("{} exe {exe_hash}", crate::run::provenance::tool())
        })
        .clone()
}

fn write_text(path: &Path, text: &str) -> anyhow::Result<()> {
    Output::write_with(path, &[], |w| Ok(w.write_all(text.as_bytes())?))
}

/// Runs `pf-replay sweep report`: [`report::build`], then the files of [`report`] and [`plot`].
pub fn execute_report(args: report::ReportArgs) -> anyhow::Result<ExitCode> {
    let report = report::build(&args.dirs, args.rank_by)?;
    let out = match &args.out {
        Some(out) => out.clone(),
        None => args.dirs[0].join("report"),
    };
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let md = report::markdown(&report);
    write_text(&out.join("report.md"), &md)?;
    write_text(&out.join("report.csv"), &report::csv(&report))?;
    write_text(
        &out.join("report.json"),
        &(serde_json::to_string_pretty(&report)? + "\n"),
    )?;
    let mut pictures = Vec::new();
    if !args.no_plots {
        for key in report::swept_keys(&report.groups) {
            let path = out.join(format!("{}.png", key.replace(['.', '/'], "_")));
            plot::write(&path, &report.groups, &key)?;
            pictures.push(path);
        }
    }
    if !args.quiet {
        print!("{md}");
        eprintln!(
            "wrote {}: report.md, report.csv, report.json{}",
            out.display(),
            if pictures.is_empty() {
                String::new()
            } else {
                format!(" and {} PNG (one per swept parameter)", pictures.len())
            }
        );
        for note in &report.notes {
            eprintln!("note: {note}");
        }
    }
    Ok(ExitCode::SUCCESS)
}
