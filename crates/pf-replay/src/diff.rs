//! `pf-replay diff`: compare the pose channel of one or more runs with a reference, with
//! the numbers evo (`evo_ape`, `evo_rpe`, `evo_res`) gives on the same data.
//!
//! The numbers come from [`pf_eval`] (association, alignment, APE, RPE, statistics, in
//! evo's order; see its docs); this module reads the files, checks the options, lists what
//! made the two files differ (`pf.params` metadata: [`provenance`]) and writes the report
//! ([`table`] or JSON), the per-pose CSV ([`csv`]), the `/diff/error` MCAP ([`mcap_out`])
//! and the picture ([`plot`]).
//!
//! Exit status: 0 when every run's APE translation RMSE is within `--tolerance-m` (or no
//! tolerance is given), 1 when some run is beyond it, 2 on any error (no matched poses
//! included).
//!
//! ```no_run
//! // Same as `pf-replay diff sim.mcap run.mcap --ref-topic /ground_truth --tolerance-m 0.3`.
//! let code = pf_replay::cli::run_from_args([
//!     "pf-replay", "diff", "sim.mcap", "run.mcap", "--ref-topic", "/ground_truth",
//!     "--tolerance-m", "0.3",
//! ]);
//! ```

pub mod csv;
pub mod mcap_out;
pub mod output;
pub mod plot;
pub mod provenance;
pub mod report;
pub mod table;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};

use pf_eval::compare::{Comparison, Settings, compare};
use pf_eval::planar::PlanarPose;
use pf_eval::trajectory::{self, Trajectory};
use pf_eval::{align, ape};

use self::output::Output;
use self::report::{Report, RunReport};

/// Default of `--max-dt`, s (evo's `--t_max_diff` default).
pub const DEFAULT_MAX_DT_S: f64 = 0.01;
/// Default of `--rpe-delta`, m.
pub const DEFAULT_RPE_DELTA_M: f64 = 1.0;

/// Arguments of `pf-replay diff`.
#[derive(Debug, clap::Args)]
pub struct DiffArgs {
    /// The reference recording (another run, or a simulation with /ground_truth).
    #[arg(value_name = "REF.mcap")]
    pub reference: PathBuf,
    /// The runs to compare with the reference: one row of results each.
    #[arg(value_name = "RUN.mcap", required = true)]
    pub runs: Vec<PathBuf>,
    /// Pose channel of the runs: foxglove.PoseInFrame, or a ROS 2 PoseWithCovarianceStamped
    /// (`/amcl_pose` of `run --profile ros2`), PoseStamped or Odometry.
    #[arg(long, default_value = pf_msgs::topics::PF_POSE)]
    pub topic: String,
    /// Pose channel of the reference [default: --topic].
    #[arg(long, value_name = "TOPIC")]
    pub ref_topic: Option<String>,
    /// Largest time difference of a matched pair, seconds (evo's --t_max_diff).
    #[arg(long = "max-dt", value_name = "SECS", default_value_t = DEFAULT_MAX_DT_S)]
    pub max_dt_secs: f64,
    /// Align each run onto the reference first (rigid 2-D Umeyama, no scale; evo's -a).
    #[arg(long)]
    pub align: bool,
    /// Distance travelled between the poses of a relative-error pair, metres
    /// (evo_rpe --delta D --delta_unit m).
    #[arg(long = "rpe-delta", value_name = "METRES", default_value_t = DEFAULT_RPE_DELTA_M)]
    pub rpe_delta_m: f64,
    /// Exit 1 when a run's APE translation RMSE exceeds this, metres.
    #[arg(long = "tolerance-m", value_name = "X")]
    pub tolerance_m: Option<f64>,
    /// Print the report as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write every matched pair's errors, with times, to this CSV file.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Draw the trajectories over the map and the errors over time into this PNG (the name
    /// must end in .png).
    #[arg(long, value_name = "FILE.png")]
    pub plot: Option<PathBuf>,
    /// Write the per-pose errors as /diff/error (pf.DiffError) to this MCAP.
    #[arg(long, value_name = "DIFF.mcap")]
    pub out: Option<PathBuf>,
    /// No progress bar while reading (it only shows on a terminal anyway).
    #[arg(short, long)]
    pub quiet: bool,
}

/// Checks the numbers clap cannot: finite and in range.
fn settings(args: &DiffArgs) -> anyhow::Result<Settings> {
    if !(args.max_dt_secs.is_finite() && args.max_dt_secs >= 0.0) {
        bail!(
            "--max-dt must be a finite number >= 0, got {}",
            args.max_dt_secs
        );
    }
    if !(args.rpe_delta_m.is_finite() && args.rpe_delta_m > 0.0) {
        bail!(
            "--rpe-delta must be a finite number > 0, got {}",
            args.rpe_delta_m
        );
    }
    if let Some(tol) = args.tolerance_m {
        if !(tol.is_finite() && tol >= 0.0) {
            bail!("--tolerance-m must be a finite number >= 0, got {tol}");
        }
    }
    Ok(Settings {
        max_dt_s: args.max_dt_secs,
        align: args.align,
        rpe_delta_m: args.rpe_delta_m,
    })
}

/// Short names for the runs: file names, or the paths as given when file names repeat.
fn run_names(runs: &[PathBuf]) -> Vec<String> {
    let names: Vec<String> = runs
        .iter()
        .map(|p| {
            p.file_name().map_or_else(
                || p.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            )
        })
        .collect();
    let unique = names
        .iter()
        .collect::<std::collections::BTreeSet<_>>()
        .len()
        == names.len();
    if unique {
        names
    } else {
        runs.iter().map(|p| p.display().to_string()).collect()
    }
}

/// Things worth a line on stderr that do not change the numbers.
fn notes(t: &Trajectory, reference_frames: &[String]) -> Vec<String> {
    let mut notes = Vec::new();
    let where_ = format!("{} {}", t.path.display(), t.topic);
    if t.header_mismatches > 0 {
        notes.push(format!(
            "{where_}: {} of {} poses carry a message timestamp that differs from their log \
             time (by up to {:.6} s); the diff uses log time",
            t.header_mismatches,
            t.len(),
            t.max_header_offset_s
        ));
    }
    if t.max_abs_z_m > 1e-6 {
        notes.push(format!(
            "{where_}: z reaches {:.6} m; the comparison is planar and ignores z",
            t.max_abs_z_m
        ));
    }
    if t.frame_ids.len() > 1 {
        notes.push(format!(
            "{where_}: poses in several frames: {:?}",
            t.frame_ids
        ));
    }
    if !reference_frames.is_empty() && !t.frame_ids.is_empty() && t.frame_ids != reference_frames {
        notes.push(format!(
            "{where_}: frame {:?} differs from the reference's {:?}",
            t.frame_ids, reference_frames
        ));
    }
    notes
}

/// Runs `pf-replay diff`, the report on stdout.
pub fn execute(args: DiffArgs) -> anyhow::Result<ExitCode> {
    execute_to(args, &mut std::io::stdout().lock())
}

/// Reads a pose channel with [`trajectory::load_with_progress`], showing a progress bar over
/// the file's bytes on a terminal unless `quiet`.
pub fn load(
    path: &Path,
    topic: &str,
    with_map: bool,
    quiet: bool,
) -> anyhow::Result<trajectory::Recording> {
    let size = std::fs::metadata(path).map_or(0, |m| m.len());
    let bar = crate::progress::bar(size, "bytes", quiet);
    let recording =
        trajectory::load_with_progress(path, topic, with_map, &mut |n| bar.set_position(n));
    bar.finish_and_clear();
    Ok(recording?)
}

/// [`execute`] with the report written to `report_out` instead of stdout (notes still go
/// to stderr), for callers that want the table or JSON as data.
pub fn execute_to(args: DiffArgs, report_out: &mut dyn Write) -> anyhow::Result<ExitCode> {
    let settings = settings(&args)?;
    let ref_topic = args.ref_topic.clone().unwrap_or_else(|| args.topic.clone());
    let mut inputs = vec![args.reference.clone()];
    inputs.extend(args.runs.iter().cloned());
    for output in [&args.csv, &args.plot, &args.out].into_iter().flatten() {
        pf_msgs::ensure_not_an_input(output, &inputs)?;
    }
    if let Some(plot) = &args.plot {
        crate::render::check_png_name(plot)?;
    }

    let reference = load(&args.reference, &ref_topic, args.plot.is_some(), args.quiet)?;
    let ref_provenance = provenance::read(&args.reference)?;
    let mut stderr_notes = notes(&reference.trajectory, &[]);
    stderr_notes.extend(ref_provenance.notes.iter().cloned());

    let names = run_names(&args.runs);
    let mut runs: Vec<(Trajectory, Comparison)> = Vec::new();
    let mut rows = Vec::new();
    for (path, name) in args.runs.iter().zip(&names) {
        let run = load(path, &args.topic, false, args.quiet)?.trajectory;
        stderr_notes.extend(notes(&run, &reference.trajectory.frame_ids));
        let comparison = compare(&reference.trajectory, &run, &settings)?;
        let run_provenance = provenance::read(path)?;
        stderr_notes.extend(run_provenance.notes.iter().cloned());
        let diff = provenance::compare(&ref_provenance, &run_provenance);
        rows.push(RunReport::new(
            name,
            &run,
            &comparison,
            &settings,
            diff,
            args.tolerance_m,
        ));
        runs.push((run, comparison));
    }
    let report = Report::new(&reference.trajectory, &settings, args.tolerance_m, rows);
    for note in &stderr_notes {
        eprintln!("note: {note}");
    }

    let errors: Vec<(&str, &[ape::PoseError])> = names
        .iter()
        .zip(&runs)
        .map(|(n, (_, c))| (n.as_str(), c.errors.as_slice()))
        .collect();
    let wrote = |path: &std::path::Path, what: &str| {
        if !args.quiet {
            eprintln!("wrote {}: {what}", path.display());
        }
    };
    if let Some(path) = &args.csv {
        Output::write_with(path, &inputs, |w| Ok(csv::write(w, &errors)?))?;
        wrote(path, "the error of every matched pose (CSV)");
    }
    if let Some(path) = &args.out {
        mcap_out::write(path, &inputs, &report, &errors)?;
        wrote(path, "the errors as /diff/error messages (MCAP)");
    }
    if let Some(path) = &args.plot {
        write_plot(path, &inputs, &reference, &names, &runs)?;
        wrote(path, "the tracks and the error over time (PNG)");
    }

    let text = if args.json {
        serde_json::to_string_pretty(&report)? + "\n"
    } else {
        table::render(&report)
    };
    report_out
        .write_all(text.as_bytes())
        .and_then(|()| report_out.flush())
        .context("writing the report")?;
    Ok(match report.within_tolerance {
        Some(false) => ExitCode::from(1),
        _ => ExitCode::SUCCESS,
    })
}

fn write_plot(
    path: &Path,
    inputs: &[PathBuf],
    reference: &trajectory::Recording,
    names: &[String],
    runs: &[(Trajectory, Comparison)],
) -> anyhow::Result<()> {
    let point = |p: &trajectory::StampedPose, pose: PlanarPose| (p.time_s(), pose.x_m, pose.y_m);
    let reference_path: Vec<_> = reference
        .trajectory
        .poses
        .iter()
        .map(|p| point(p, PlanarPose::of(p)))
        .collect();
    let plot_runs: Vec<plot::PlotRun<'_>> = names
        .iter()
        .zip(runs)
        .map(|(name, (run, c))| {
            let alignment = c.alignment.unwrap_or(align::Rigid2::IDENTITY);
            plot::PlotRun {
                name,
                errors: &c.errors,
                path: run
                    .poses
                    .iter()
                    .map(|p| point(p, PlanarPose::of(p).transformed(&alignment)))
                    .collect(),
            }
        })
        .collect();
    plot::write(
        path,
        inputs,
        reference.map.as_ref(),
        &reference_path,
        &plot_runs,
    )
}
