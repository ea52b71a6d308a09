//! `pf-replay calibrate`: what a localized run says about the map and the laser.
//!
//! From a run (`pf-replay run` output: `/pf/pose`, `/pf/stats` and its `pf.params`
//! provenance), the scans and odometry of its input and the map it used:
//!
//! 1. every well-localized scan's usable beams ([`beams`]: flat walls, not grazing, not max
//!    range) against the range the map predicts at the estimate, with the run's own map
//!    thinning (`map.erode_cm`) and laser mount;
//! 2. the distribution of measured minus expected range per range band, beam angle and
//!    incidence angle;
//! 3. a robust fit of `measured = scale * (expected + wall_offset / cos(incidence)) + bias`
//!    ([`fit`]): the laser's range scale and bias and the map's wall offset, told apart by how
//!    the residual grows with range and with `1 / cos(incidence)`;
//! 4. the laser mount (forward offset, yaw) from the laser's motion against odometry
//!    ([`mount`]; the residuals cannot show it, the estimate absorbs it);
//! 5. recommended parameters, and with `--write` a parameter file for `pf-replay run --params`.
//!
//! The input is `--input`, else the run itself when it holds the input's channels (the
//! default `run` copies them); the map is `--map`, else the input's `/map`. A given input is
//! checked against the run's recorded `input_sha256`.

pub mod beams;
pub mod fit;
pub mod mount;
pub mod refine;

/// A small seeded generator for the estimators' tests (pf-replay has no rand dependency).
#[cfg(test)]
pub(crate) struct TestRng(u64);

#[cfg(test)]
impl TestRng {
    pub(crate) fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// Uniform in [0, 1) (splitmix64).
    pub(crate) fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        (z ^ (z >> 31)) as f64 / 2f64.powi(64)
    }

    /// Uniform in [lo, hi).
    pub(crate) fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (Box-Muller).
    pub(crate) fn normal(&mut self) -> f64 {
        let u = 1.0 - self.uniform();
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use pf_core::{Params, Pose2, ScanGeometry};
use pf_msgs::foxglove::PoseInFrame;
use pf_msgs::{MessageReader, topics};
use rayon::prelude::*;

use crate::run::input::{self, Event};
use beams::{BeamRules, Caster};
use fit::{RangeFit, RangeSample};
use mount::{MotionPair, MountFit};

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
    /// `/map`).
    #[arg(long, value_name = "MAP")]
    pub map: Option<PathBuf>,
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

/// Rounds of scan matching and range fitting after the first fit at the run's estimates.
pub const REFINE_ROUNDS: usize = 2;

/// A filtered scan with the run's estimate at its time.
#[derive(Debug, Clone)]
struct Scan {
    /// The run's robot estimate, in the filter's grid frame, cm.
    estimate: Pose2,
    /// Odometry's robot pose at the scan.
    odom: Option<Pose2>,
    geometry: ScanGeometry,
    ranges_cm: Vec<f32>,
}

/// Residual statistics of one group of beams.
#[derive(Clone, Debug, PartialEq)]
pub struct Band {
    /// What the group is (`2-4 m`, `-90..-75 deg`).
    pub label: String,
    /// Beams in it.
    pub count: usize,
    /// Median, 25th and 75th percentile of measured minus expected, cm.
    pub median_cm: f64,
    /// See `median_cm`.
    pub p25_cm: f64,
    /// See `median_cm`.
    pub p75_cm: f64,
}

/// What `calibrate` found.
#[derive(Clone, Debug)]
pub struct Calibration {
    /// The parameters the run used (from its `pf.params` record).
    pub run_params: Params,
    /// Scans paired with an estimate, and how many of them were well localized.
    pub scans: usize,
    /// See `scans`.
    pub scans_used: usize,
    /// Beams in the range fit.
    pub beams_used: usize,
    /// Residuals by expected range.
    pub by_range: Vec<Band>,
    /// Residuals by beam angle.
    pub by_angle: Vec<Band>,
    /// Residuals by incidence angle.
    pub by_incidence: Vec<Band>,
    /// The range model, if the data allowed a fit.
    pub range: Option<RangeFit>,
    /// The same with the scale held at 1 (bias and wall offset only): what the parameters
    /// can express, and the better estimate when scale and wall offset are confounded.
    pub range_unit_scale: Option<RangeFit>,
    /// The mount, if the data allowed a fit.
    pub mount: Option<MountFit>,
    /// The run's parameters with the recommended values.
    pub recommended: Params,
    /// What could not be estimated or expressed as a parameter.
    pub notes: Vec<String>,
}

/// Runs `pf-replay calibrate`.
pub fn execute(args: CalibrateArgs) -> anyhow::Result<ExitCode> {
    let calibration = calibrate(&args)?;
    print!("{}", report(&calibration));
    if let Some(path) = &args.write {
        let mut inputs = vec![args.run.clone()];
        inputs.extend(args.input.iter().cloned());
        inputs.extend(args.map.iter().cloned());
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
    if args.map.is_none() && record.get("map_file").is_some_and(|m| !m.is_empty()) {
        bail!(
            "{}: the run was made with --map {}; give the same map as --map",
            run.display(),
            record.get("map_file").map_or("", |s| s)
        );
    }
    let probe = input::probe(&input_path, args.map.as_deref(), &Default::default())?;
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

    let rules = BeamRules::default();
    let caster = Caster {
        grid: &grid,
        max_range_cm: run_params.sensor.max_range_cm,
        obstacle_threshold: m.obstacle_threshold,
    };
    let offset_cm = run_params.sensor.laser_offset_cm;
    let scan_beams =
        |laser: &Pose2, s: &Scan| caster.scan(*laser, &s.geometry, &s.ranges_cm, &rules);
    let mut lasers: Vec<Pose2> = scans
        .iter()
        .map(|s| s.estimate.laser_pose(offset_cm))
        .collect();
    let mut per_scan: Vec<beams::ScanBeams> = lasers
        .par_iter()
        .zip(&scans)
        .map(|(l, s)| scan_beams(l, s))
        .collect();
    // Scans badly localized by the run stay out, whatever the matching makes of them.
    let localized_by_run: Vec<bool> = per_scan.iter().map(|b| b.well_localized).collect();
    let samples_of = |per_scan: &[beams::ScanBeams]| -> Vec<beams::Beam> {
        per_scan
            .iter()
            .zip(&localized_by_run)
            .filter(|(b, run_ok)| **run_ok && b.well_localized)
            .flat_map(|(b, _)| b.beams.iter().copied())
            .collect()
    };
    let mut used = samples_of(&per_scan);
    let mut range = fit::fit_range(&range_samples(&used), None);
    let rounds = if args.no_refine { 0 } else { REFINE_ROUNDS };
    for _ in 0..rounds {
        let model = range.map_or(refine::Model::IDENTITY, |r| refine::Model {
            scale: r.scale,
            wall_offset_cm: r.wall_offset_cm,
            bias_cm: r.bias_cm,
            sigma_cm: r.sigma_cm,
        });
        (lasers, per_scan) = lasers
            .par_iter()
            .zip(&scans)
            .zip(&per_scan)
            .zip(&localized_by_run)
            .map(|(((laser, s), b), run_ok)| {
                if !(*run_ok && b.well_localized) {
                    return (*laser, b.clone());
                }
                let refined = refine::refine(&caster, *laser, &b.beams, &model);
                (refined, scan_beams(&refined, s))
            })
            .unzip();
        used = samples_of(&per_scan);
        range = fit::fit_range(&range_samples(&used), None);
    }
    let range_unit_scale = fit::fit_range(&range_samples(&used), Some(1.0));
    let used: Vec<&beams::Beam> = used.iter().collect();
    let samples_len = used.len();

    let localized: Vec<(Pose2, Option<Pose2>)> = scans
        .iter()
        .zip(&lasers)
        .zip(per_scan.iter().zip(&localized_by_run))
        .filter(|(_, (b, run_ok))| **run_ok && b.well_localized)
        .map(|((s, l), _)| (*l, s.odom))
        .collect();
    let pairs = motion_pairs(&localized, args.pair_cm);
    let mount = mount::fit_mount(&pairs, offset_cm);

    let (recommended, notes) = recommend(
        &run_params,
        map.resolution_m * 100.0,
        range,
        range_unit_scale,
        mount,
    );
    Ok(Calibration {
        scans: scans.len(),
        scans_used: localized.len(),
        beams_used: samples_len,
        by_range: bands(&used, RANGE_BANDS_M.len() - 1, |b| {
            let r = b.expected_cm / 100.0;
            RANGE_BANDS_M.windows(2).position(|w| r >= w[0] && r < w[1])
        })
        .into_iter()
        .enumerate()
        .map(|(i, b)| b.labelled(format!("{}-{} m", RANGE_BANDS_M[i], RANGE_BANDS_M[i + 1])))
        .collect(),
        by_angle: bands(&used, 12, |b| {
            let i = ((b.angle_rad.to_degrees() + 90.0) / 15.0).floor();
            (0.0..12.0).contains(&i).then_some(i as usize)
        })
        .into_iter()
        .enumerate()
        .map(|(i, b)| {
            let from = -90 + 15 * i as i32;
            b.labelled(format!("{from}..{} deg", from + 15))
        })
        .collect(),
        by_incidence: bands(&used, 5, |b| {
            let i = (b.incidence_rad.to_degrees() / 15.0).floor();
            (0.0..5.0).contains(&i).then_some(i as usize)
        })
        .into_iter()
        .enumerate()
        .map(|(i, b)| b.labelled(format!("{}-{} deg", 15 * i, 15 * i + 15)))
        .collect(),
        run_params,
        range,
        range_unit_scale,
        mount,
        recommended,
        notes,
    })
}

/// Edges of the range bands, m.
const RANGE_BANDS_M: [f64; 8] = [0.0, 1.0, 2.0, 3.0, 5.0, 8.0, 15.0, 82.0];

impl Band {
    fn labelled(self, label: String) -> Self {
        Self { label, ..self }
    }
}

/// Residual statistics of the beams in each of `n` groups (`group` gives a beam's).
fn bands(
    beams: &[&beams::Beam],
    n: usize,
    group: impl Fn(&beams::Beam) -> Option<usize>,
) -> Vec<Band> {
    let mut values: Vec<Vec<f64>> = vec![Vec::new(); n];
    for b in beams {
        if let Some(i) = group(b).filter(|&i| i < n) {
            values[i].push(b.measured_cm - b.expected_cm);
        }
    }
    values
        .into_iter()
        .map(|mut v| {
            v.sort_by(f64::total_cmp);
            let q = |p: f64| pf_eval::stats::percentile_sorted(&v, p);
            Band {
                label: String::new(),
                count: v.len(),
                median_cm: q(50.0),
                p25_cm: q(25.0),
                p75_cm: q(75.0),
            }
        })
        .collect()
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

/// The fit's samples of the used beams.
fn range_samples(beams: &[beams::Beam]) -> Vec<RangeSample> {
    beams
        .iter()
        .map(|b| RangeSample {
            expected_cm: b.expected_cm,
            inv_cos: 1.0 / b.incidence_rad.cos(),
            measured_cm: b.measured_cm,
        })
        .collect()
}

/// Pairs of well-localized scans (laser pose, odometry pose) `pair_cm` of odometry travel
/// (or half a radian of turning) apart.
fn motion_pairs(scans: &[(Pose2, Option<Pose2>)], pair_cm: f64) -> Vec<MotionPair> {
    let mut pairs = Vec::new();
    for (i, &(laser_a, odom_a)) in scans.iter().enumerate() {
        let Some(odom_a) = odom_a else { continue };
        let mut travelled = 0.0;
        let mut previous = odom_a;
        for &(laser_b, odom_b) in &scans[i + 1..] {
            let Some(odom_b) = odom_b else { break };
            travelled += (odom_b.x_cm - previous.x_cm).hypot(odom_b.y_cm - previous.y_cm);
            previous = odom_b;
            let turned = pf_core::angle_diff(odom_b.theta_rad, odom_a.theta_rad).abs();
            if travelled >= pair_cm || turned >= 0.5 {
                pairs.push(MotionPair {
                    laser_a,
                    laser_b,
                    odom_a,
                    odom_b,
                });
                break;
            }
        }
    }
    pairs
}

/// A mount fit leaving more than this rms mismatch per pair is reported, not recommended, cm.
pub const MOUNT_RMS_LIMIT_CM: f64 = 5.0;

/// Above this |correlation| of scale and wall offset the report says they are confounded.
pub const CONFOUNDED: f64 = 0.9;

/// The run's parameters with what the fits recommend, and what they could not say.
fn recommend(
    run: &Params,
    cell_cm: f64,
    free: Option<RangeFit>,
    unit_scale: Option<RangeFit>,
    mount: Option<MountFit>,
) -> (Params, Vec<String>) {
    let mut p = run.clone();
    let mut notes = Vec::new();
    // The filter has no range-scale parameter and reads ranges at scale 1, so its bias and
    // thinning come from the fit with the scale held at 1. The free fit's scale is reported;
    // on a map whose walls are not where the laser sees them by one fixed offset (the Wean
    // map) it also takes up some of the map's errors, see the README.
    let range = unit_scale;
    if let Some(r) = free {
        if r.scale_wall_correlation.abs() > CONFOUNDED {
            notes.push(format!(
                "range scale and wall offset are hard to separate here (correlation {:.2}: the \
                 beams that meet walls obliquely are also the long ones, as in a corridor)",
                r.scale_wall_correlation
            ));
        } else if (r.scale - 1.0).abs() > 2.0 * r.std_error[0] && (r.scale - 1.0).abs() > 0.001 {
            notes.push(format!(
                "range scale {:.4}: the filter has no range-scale parameter (a reading at \
                 10 m is {:+.1} cm off); the recommendations hold the scale at 1",
                r.scale,
                (r.scale - 1.0) * 1000.0
            ));
        }
    }
    match range {
        Some(r) => {
            // The map's walls as the laser sees them, relative to the unthinned map.
            let total_wall_cm = run.map.erode_cm + r.wall_offset_cm;
            // The filter thins by whole cells; the rest of the wall offset becomes range bias
            // (exact head on, a little short of it at an angle).
            let erode_cells = (total_wall_cm / cell_cm + 1e-6).floor().max(0.0);
            p.map.erode_cm = erode_cells * cell_cm;
            let left_cm = total_wall_cm - p.map.erode_cm;
            let bias_cm = r.bias_cm + left_cm;
            p.sensor.range_bias_cm = (bias_cm * 10.0).round().max(0.0) / 10.0;
            if bias_cm < 0.0 {
                notes.push(format!(
                    "the readings are {:.1} cm short; sensor.range_bias_cm only corrects long \
                     readings (it is ignored at 0 and below), so it is set to 0",
                    -bias_cm
                ));
            }
            if r.bias_wall_correlation.abs() > 0.95 {
                notes.push(format!(
                    "bias and wall offset are hard to separate here (correlation {:.2}): the \
                     beams meet the walls at too few angles; their sum {:.1} cm is the firm figure",
                    r.bias_wall_correlation,
                    r.bias_cm + r.wall_offset_cm
                ));
            }
        }
        None => {
            notes.push("too few usable beams for a range fit (or all at one incidence)".to_owned())
        }
    }
    match mount {
        Some(m) if m.rms_cm > MOUNT_RMS_LIMIT_CM => notes.push(format!(
            "the mount fit leaves {:.1} cm rms between the laser's motion and odometry's (over \
             {MOUNT_RMS_LIMIT_CM} cm): odometry too poor to fix the mount, sensor.laser_offset_cm \
             is left as the run had it",
            m.rms_cm
        )),
        Some(m) => {
            p.sensor.laser_offset_cm = (m.offset_cm * 10.0).round() / 10.0;
            if m.yaw_rad.abs() > 0.002 {
                notes.push(format!(
                    "laser yaw {:+.2} deg: the filter has no laser-yaw parameter; its heading \
                     estimates are off by this much, its positions are not",
                    m.yaw_rad.to_degrees()
                ));
            }
        }
        None => {
            notes.push("too few well-localized scan pairs with odometry for a mount fit".to_owned())
        }
    }
    notes.push(
        "a lateral laser offset is not fitted (the parameters have none); a range bias that \
         depends on the surface (glass, dark paint) looks like a wall offset of those walls"
            .to_owned(),
    );
    (p, notes)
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
