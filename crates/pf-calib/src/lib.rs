//! pf-calib: what a localized run says about the map and the laser, as typed functions.
//!
//! Given a run's estimates at its scans (in the filter's grid frame, cm), the scans and the
//! odometry at them, the map as the filter's grid and the run's parameters, [`estimate`]:
//!
//! 1. takes every well-localized scan's usable beams ([`beams`]: flat walls, not grazing, not
//!    max range) against the range the map predicts at the estimate, with the run's laser
//!    mount;
//! 2. summarises measured minus expected range per range band, beam angle and incidence angle
//!    ([`Band`]);
//! 3. fits `measured = scale * (expected + wall_offset / cos(incidence)) + bias` robustly
//!    ([`fit`]): the laser's range scale and bias and the map's wall offset, told apart by how
//!    the residual grows with range and with `1 / cos(incidence)`, after matching each scan
//!    to the map ([`refine`]);
//! 4. fits the laser mount (forward offset, yaw) from the laser's motion against odometry
//!    ([`mount`]; the residuals cannot show it, the estimate absorbs it);
//! 5. recommends parameters ([`Calibration::recommended`]) and says what it could not
//!    estimate or express.
//!
//! Reading the run, its input and its map is the caller's (`pf-replay calibrate`); this crate
//! does no I/O. Units: cm and rad, as pf-core.
//!
//! ```
//! use pf_calib::fit::{RangeSample, fit_range};
//!
//! // Readings 5 cm long on every wall, head on and at 45 degrees.
//! let samples: Vec<RangeSample> = (0..200)
//!     .map(|i| {
//!         let expected_cm = 100.0 + 5.0 * i as f64;
//!         let inv_cos = if i % 2 == 0 { 1.0 } else { 2f64.sqrt() };
//!         RangeSample { expected_cm, inv_cos, measured_cm: expected_cm + 5.0 }
//!     })
//!     .collect();
//! let fit = fit_range(&samples, Some(1.0)).expect("a fit");
//! assert!((fit.bias_cm - 5.0).abs() < 1e-6 && fit.wall_offset_cm.abs() < 1e-6);
//! ```

#![warn(missing_docs)]

pub mod beams;
pub mod fit;
pub mod mount;
pub mod refine;

/// A small seeded generator for the estimators' tests (this crate has no rand dependency).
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

use pf_core::{OccupancyGrid, Params, Pose2, ScanGeometry};
use rayon::prelude::*;

use beams::{BeamRules, Caster};
use fit::{RangeFit, RangeSample};
use mount::{MotionPair, MountFit};

/// Rounds of scan matching and range fitting after the first fit at the run's estimates.
pub const REFINE_ROUNDS: usize = 2;

/// A filtered scan with the run's estimate at its time.
#[derive(Debug, Clone)]
pub struct Scan {
    /// The run's robot estimate, in the filter's grid frame, cm.
    pub estimate: Pose2,
    /// Odometry's robot pose at the scan.
    pub odom: Option<Pose2>,
    /// The scan's beam angles.
    pub geometry: ScanGeometry,
    /// The readings, cm.
    pub ranges_cm: Vec<f32>,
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

/// What [`estimate`] may vary.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// Pair scans this far apart in odometry for the mount fit, cm of travel (or 0.5 rad of
    /// turning, whichever comes first).
    pub pair_cm: f64,
    /// Rounds of scan matching and range fitting after the first fit at the run's estimates
    /// ([`REFINE_ROUNDS`]; 0 uses the estimates as they are).
    pub refine_rounds: usize,
}

/// Estimates the range model and the mount from `scans` of a run made with `run_params`, on
/// `grid` (the map as the filter saw it, thinned by the run's `map.erode_cm`) whose cells are
/// `cell_cm` wide.
pub fn estimate(
    grid: &OccupancyGrid,
    cell_cm: f64,
    run_params: Params,
    scans: &[Scan],
    options: &Options,
) -> Calibration {
    let m = &run_params.map;
    let rules = BeamRules::default();
    let caster = Caster {
        grid,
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
        .zip(scans)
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
    let rounds = options.refine_rounds;
    for _ in 0..rounds {
        let model = range.map_or(refine::Model::IDENTITY, |r| refine::Model {
            scale: r.scale,
            wall_offset_cm: r.wall_offset_cm,
            bias_cm: r.bias_cm,
            sigma_cm: r.sigma_cm,
        });
        (lasers, per_scan) = lasers
            .par_iter()
            .zip(scans)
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
    let pairs = motion_pairs(&localized, options.pair_cm);
    let mount = mount::fit_mount(&pairs, offset_cm);

    let (recommended, notes) = recommend(&run_params, cell_cm, range, range_unit_scale, mount);
    Calibration {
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
    }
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
    // map) it also takes up some of the map's errors, see docs/localization.md, "The Wean
    // map's calibration".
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
