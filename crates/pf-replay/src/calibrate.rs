//! `pf-replay calibrate`: what a localized run says about the map and the laser.
//!
//! From a run (`pf-replay run` output: `/pf/pose`, `/pf/stats` and its `pf.params`
//! provenance), the scans and odometry of its input and the map it used:
//!
//! 1. every well-localized scan's usable beams ([`pf_calib::beams`]: flat walls, not grazing, not max
//!    range) against the range the map predicts at the estimate, with the run's own map
//!    thinning (`map.erode_cm`) and laser mount;
//! 2. the distribution of measured minus expected range per range band, beam angle and
//!    incidence angle;
//! 3. a robust fit of `measured = scale * (expected + wall_offset / cos(incidence)) + bias`
//!    ([`pf_calib::fit`]): the laser's range scale and bias and the map's wall offset, told apart by how
//!    the residual grows with range and with `1 / cos(incidence)`;
//! 4. the laser mount (forward offset, yaw) from the laser's motion against odometry
//!    ([`pf_calib::mount`]; the residuals cannot show it, the estimate absorbs it);
//! 5. recommended parameters, and with `--write` a parameter file for `pf-replay run --params`.
//!
//! The input is `--input`, else the run itself when it holds the input's channels (the
//! default `run` copies them); the map is `--map`, else the input's `/map`. A given input is
//! checked against the run's recorded `input_sha256`.
//!
//! This module reads the run, its input and its map; the estimators are the `pf-calib`
//! crate's ([`pf_calib::estimate`]).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use pf_core::{Params, Pose2};
use pf_msgs::foxglove::PoseInFrame;
use pf_msgs::{MessageReader, topics};

use crate::run::SourceArgs;
use crate::run::input::{self, Event};
pub use pf_calib::{
    Band, CONFOUNDED, Calibration, MOUNT_RMS_LIMIT_CM, REFINE_ROUNDS, Scan, beams, fit, mount,
    refine,
};

/// Arguments of `pf-replay calibrate`.
#[derive(Debug, Clone, clap::Args)]
pub struct CalibrateArgs {
    /// A localized run (`pf-replay run ... -o RUN.pf.mcap`).
    #[arg(value_name = "RUN.pf.mcap")]
    pub run: PathBuf,
    /// The recording the run replayed (default: the run itself, which holds the input's
    /// channels unless it was made with `--no-passthrough`).
    #[arg(long, value_name = "IN.mcap")]
    pub input: Option<PathBuf>,
    /// The map the run used, when it was given to `run` as `--map` (default: the input's
    /// `/map`), and the topics (calibrate reads no ROS 2 bags yet: it says so).
    #[command(flatten)]
    pub source: SourceArgs,
    /// Write the run's parameters with the recommended values to this file (the format of
    /// `pf-replay run --params`).
    #[arg(long, value_name = "PARAMS.json")]
    pub write: Option<PathBuf>,
    /// Use every K-th scan (1 = all).
    #[arg(long, value_name = "K", default_value_t = 1)]
    pub every: usize,
    /// Pair scans this far apart in odometry for the mount fit, cm of travel (or 0.5 rad of
    /// turning, whichever comes first).
    #[arg(long, value_name = "CM", default_value_t = 150.0)]
    pub pair_cm: f64,
    /// Use the run's estimates as they are, without matching each scan to the map first
    /// (see `calibrate::refine`; for comparison).
    #[arg(long)]
    pub no_refine: bool,
}

/// Runs `pf-replay calibrate`.
pub fn execute(args: CalibrateArgs) -> anyhow::Result<ExitCode> {
    let calibration = calibrate(&args)?;
    print!("{}", report(&calibration));
    if let Some(path) = &args.write {
        let mut inputs = vec![args.run.clone()];
        inputs.extend(args.input.iter().cloned());
        inputs.extend(args.source.map.iter().cloned());
        let text = crate::params_file::to_pretty_json(&calibration.recommended)?;
        crate::diff::output::Output::write_with(path, &inputs, |w| {
            std::io::Write::write_all(w, text.as_bytes())?;
            Ok(())
        })?;
        println!("wrote {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// Reads the run, its input and map, and estimates the range model and the mount.
pub fn calibrate(args: &CalibrateArgs) -> anyhow::Result<Calibration> {
    if args.every == 0 {
        bail!("--every 0: give 1 (every scan) or more");
    }
    let run = &args.run;
    let record = run_record(run)?;
    let run_params: Params = serde_json::from_str(record.get("params").map_or("", |s| s))
        .with_context(|| {
            format!(
                "{}: the pf.params record's \"params\" is not a parameter set of this version",
                run.display()
            )
        })?;
    let input_path = resolve_input(args, &record)?;
    if args.source.map.is_none() && record.get("map_file").is_some_and(|m| !m.is_empty()) {
        bail!(
            "{}: the run was made with --map {}; give the same map as --map",
            run.display(),
            record.get("map_file").map_or("", |s| s)
        );
    }
    let probe = input::probe(
        &input_path,
        args.source.map.as_deref(),
        &args.source.topics(),
    )?;
    if probe.source == input::OdometrySource::Ros2 {
        bail!(
            "{}: calibrate reads the JSON recordings of robotlog2mcap and \
             pf-replay simulate; ROS 2 bags are not supported yet",
            input_path.display()
        );
    }
    let map = &probe.map;
    let grid = probe.grid(&input_path)?;
    let m = &run_params.map;
    let grid = if m.erode_cm > 0.0 {
        grid.eroded(m.erode_cm, m.obstacle_threshold, m.free_threshold)
    } else {
        grid
    };
    let shift = (probe.map_origin_m.0 * 100.0, probe.map_origin_m.1 * 100.0);
    let estimates = read_estimates(run, shift)?;
    let scans = read_scans(&input_path, probe.source, &estimates, args.every)?;
    if scans.is_empty() {
        bail!(
            "{}: no scan of {} has an estimate at its time in {}: is this the run's input?",
            input_path.display(),
            probe.source.describe(),
            run.display()
        );
    }

    let options = pf_calib::Options {
        pair_cm: args.pair_cm,
        refine_rounds: if args.no_refine { 0 } else { REFINE_ROUNDS },
    };
    Ok(pf_calib::estimate(
        &grid,
        map.resolution_m * 100.0,
        run_params,
        &scans,
        &options,
    ))
}

/// The run's `pf.params` metadata record.
fn run_record(run: &Path) -> anyhow::Result<BTreeMap<String, String>> {
    let records =
        pf_msgs::read_metadata(run).with_context(|| format!("reading {}", run.display()))?;
    records
        .into_iter()
        .find(|(name, _)| name == topics::META_PARAMS)
        .map(|(_, values)| values)
        .with_context(|| {
            format!(
                "{}: no {} metadata record: not an output of pf-replay run",
                run.display(),
                topics::META_PARAMS
            )
        })
}

/// `--input` (checked against the run's `input_sha256`), else the run itself if it holds the
/// input's scans.
fn resolve_input(
    args: &CalibrateArgs,
    record: &BTreeMap<String, String>,
) -> anyhow::Result<PathBuf> {
    let recorded = record.get("input_file").map_or("", |s| s);
    if let Some(path) = &args.input {
        if let Some(want) = record.get("input_sha256").filter(|s| !s.is_empty()) {
            let got = crate::run::provenance::sha256_file(path)?;
            if &got != want {
                bail!(
                    "{}: sha256 {got}, but {} replayed {recorded} with sha256 {want}",
                    path.display(),
                    args.run.display()
                );
            }
        }
        return Ok(path.clone());
    }
    let has_scans = pf_msgs::list_topics(&args.run)
        .map(|list| {
            list.iter()
                .any(|(t, _, n)| (t == topics::RAW_LASER || t == topics::SCAN) && *n > 0)
        })
        .unwrap_or(false);
    if !has_scans {
        bail!(
            "{}: holds no scans (made with --no-passthrough?); give the recording it replayed \
             ({recorded}) as --input",
            args.run.display()
        );
    }
    Ok(args.run.clone())
}

/// `/pf/pose` by log time, moved from `map` into the filter's grid frame (`shift_cm` is the
/// grid corner's place in `map`).
fn read_estimates(run: &Path, shift_cm: (f64, f64)) -> anyhow::Result<BTreeMap<u64, Pose2>> {
    let mut estimates = BTreeMap::new();
    for message in MessageReader::open(run)? {
        let message = message.with_context(|| format!("reading {}", run.display()))?;
        if message.topic() == topics::PF_POSE {
            let p: PoseInFrame = message.decode().with_context(|| {
                format!(
                    "{}: {} at {} ns",
                    run.display(),
                    topics::PF_POSE,
                    message.log_time_ns
                )
            })?;
            estimates.insert(
                message.log_time_ns,
                Pose2::new(
                    p.pose.position.x * 100.0 - shift_cm.0,
                    p.pose.position.y * 100.0 - shift_cm.1,
                    p.pose.orientation.yaw(),
                ),
            );
        }
    }
    if estimates.is_empty() {
        bail!(
            "{}: no {} messages: run pf-replay run first",
            run.display(),
            topics::PF_POSE
        );
    }
    Ok(estimates)
}

/// Every `every`-th scan of `input` that has an estimate at its log time, with the odometry
/// pose at its time.
fn read_scans(
    input: &Path,
    source: input::OdometrySource,
    estimates: &BTreeMap<u64, Pose2>,
    every: usize,
) -> anyhow::Result<Vec<Scan>> {
    let mut scans = Vec::new();
    let mut latest_odom = None;
    let mut seen = 0usize;
    for message in MessageReader::open(input)? {
        let message = message.with_context(|| format!("reading {}", input.display()))?;
        match input::event_of(&message, source, input)? {
            Some(Event::Odometry { pose, .. }) => latest_odom = Some(pose),
            Some(Event::Scan {
                time_ns,
                odom,
                geometry,
                ranges_cm,
            }) => {
                let Some(&estimate) = estimates.get(&time_ns) else {
                    continue;
                };
                seen += 1;
                if (seen - 1).is_multiple_of(every) {
                    scans.push(Scan {
                        estimate,
                        odom: odom.or(latest_odom),
                        geometry,
                        ranges_cm,
                    });
                }
            }
            None => {}
        }
    }
    Ok(scans)
}

/// The printed report.
pub fn report(c: &Calibration) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "scans with an estimate {}, well localized {}; beams used {}",
        c.scans, c.scans_used, c.beams_used
    );
    for (title, bands) in [
        ("expected range", &c.by_range),
        ("beam angle", &c.by_angle),
        ("incidence", &c.by_incidence),
    ] {
        let _ = writeln!(
            s,
            "\nmeasured - expected by {title}:\n  {:<14} {:>8} {:>9} {:>9} {:>9}",
            "", "beams", "p25 cm", "median cm", "p75 cm"
        );
        for b in bands.iter().filter(|b| b.count > 0) {
            let _ = writeln!(
                s,
                "  {:<14} {:>8} {:>9.1} {:>9.1} {:>9.1}",
                b.label, b.count, b.p25_cm, b.median_cm, b.p75_cm
            );
        }
    }
    let run = &c.run_params;
    let _ = writeln!(s);
    for (title, fit) in [
        ("range model", c.range),
        ("range model, scale held at 1", c.range_unit_scale),
    ] {
        let Some(r) = fit else { continue };
        let _ = writeln!(
            s,
            "{title} (robust fit, {} beams, spread {:.1} cm):\n  range scale {:.5} +- {:.5}\n  \
             range bias {:+.2} +- {:.2} cm (the laser's, at every angle)\n  wall offset {:+.2} +- \
             {:.2} cm beyond the run's map.erode_cm {} (walls drawn {:.1} cm into the free space \
             in the unthinned map)\n  correlations: bias-wall {:.2}, scale-wall {:.2}",
            r.samples,
            r.sigma_cm,
            r.scale,
            r.std_error[0],
            r.bias_cm,
            r.std_error[1],
            r.wall_offset_cm,
            r.std_error[2],
            run.map.erode_cm,
            run.map.erode_cm + r.wall_offset_cm,
            r.bias_wall_correlation,
            r.scale_wall_correlation
        );
    }
    if let Some(m) = c.mount {
        let _ = writeln!(
            s,
            "laser mount (from {} scan pairs against odometry, rms {:.1} cm):\n  forward offset \
             {:.1} cm (run: {})\n  yaw {:+.3} deg ({:+.5} rad)\n  odometry distance scale {:.4}",
            m.pairs,
            m.rms_cm,
            m.offset_cm,
            run.sensor.laser_offset_cm,
            m.yaw_rad.to_degrees(),
            m.yaw_rad,
            m.odometry_scale
        );
    }
    let rec = &c.recommended;
    let _ = writeln!(s, "\nrecommended:");
    for (key, was, now) in [
        ("map.erode_cm", run.map.erode_cm, rec.map.erode_cm),
        (
            "sensor.range_bias_cm",
            run.sensor.range_bias_cm,
            rec.sensor.range_bias_cm,
        ),
        (
            "sensor.laser_offset_cm",
            run.sensor.laser_offset_cm,
            rec.sensor.laser_offset_cm,
        ),
    ] {
        let _ = writeln!(s, "  --set {key}={now}   (run: {was})");
    }
    for note in &c.notes {
        let _ = writeln!(s, "note: {note}");
    }
    s
}
