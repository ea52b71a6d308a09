//! Each scan's laser pose matched to the map on its own, free of the filter's motion model.
//!
//! The filter's estimate blends scans with odometry: with an unknown mount yaw its particles
//! drive along their (wrong) heading and the scans pull them back with a lag, so the
//! estimate's track carries part of the odometry's error. Both fits need the pose the scan
//! alone gives: the mount fit compares the laser's motion with odometry (so the laser's
//! motion must not come from odometry), and the range fit's residuals should not hold the
//! filter's lag. Gauss-Newton on the scan's usable beams (chosen at the filter's estimate,
//! kept fixed) with the current range model applied to the readings: the expected range
//! `r(L)` of each beam should equal `(measured - bias) / scale - wall_offset / cos(incidence)`.
//! The derivatives are forward differences of pf-core's ray caster (a hit's range is linear
//! in the laser's position along one wall face); residuals beyond three spreads are left out.

use pf_core::Pose2;

use super::beams::{Beam, Caster};
use super::fit::invert3;

/// Range model coefficients applied to the readings: scale, wall offset (cm), bias (cm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Model {
    /// Range scale.
    pub scale: f64,
    /// Wall offset, cm.
    pub wall_offset_cm: f64,
    /// Range bias, cm.
    pub bias_cm: f64,
    /// Spread of the residuals, cm (the outlier gate is three of these, at least 9 cm).
    pub sigma_cm: f64,
}

impl Model {
    /// No correction, a 10 cm spread.
    pub const IDENTITY: Self = Self {
        scale: 1.0,
        wall_offset_cm: 0.0,
        bias_cm: 0.0,
        sigma_cm: 10.0,
    };

    /// The expected range a reading stands for under this model.
    pub fn predicted_cm(&self, beam: &Beam) -> f64 {
        (beam.measured_cm - self.bias_cm) / self.scale
            - self.wall_offset_cm / beam.incidence_rad.cos()
    }
}

/// Step of the forward differences: position cm, heading rad.
const STEP_CM: f64 = 0.5;
const STEP_RAD: f64 = 0.0005;
/// Gauss-Newton iterations at most, and the largest step of one, cm and rad.
const ITERATIONS: usize = 8;
const MAX_STEP_CM: f64 = 10.0;
const MAX_STEP_RAD: f64 = 0.02;

/// The laser pose near `start` that best fits `beams` (chosen at `start`) under `model`.
/// Returns `start` when the beams do not fix the pose (fewer than 10 inside the gate, or a
/// singular system: a featureless corridor fixes only two of the three coordinates).
pub fn refine(caster: &Caster<'_>, start: Pose2, beams: &[Beam], model: &Model) -> Pose2 {
    let gate = (3.0 * model.sigma_cm).max(9.0);
    let mut pose = start;
    for _ in 0..ITERATIONS {
        let mut a = [[0.0f64; 3]; 3];
        let mut b = [0.0f64; 3];
        let mut used = 0usize;
        for beam in beams {
            let r = caster.range(pose, beam.angle_rad);
            let e = model.predicted_cm(beam) - r;
            if e.abs() > gate || r >= caster.max_range_cm {
                continue;
            }
            let moved = |dx: f64, dy: f64, dt: f64| {
                let p = Pose2::new(pose.x_cm + dx, pose.y_cm + dy, pose.theta_rad + dt);
                caster.range(p, beam.angle_rad)
            };
            let j = [
                (moved(STEP_CM, 0.0, 0.0) - r) / STEP_CM,
                (moved(0.0, STEP_CM, 0.0) - r) / STEP_CM,
                (moved(0.0, 0.0, STEP_RAD) - r) / STEP_RAD,
            ];
            if j.iter().any(|v| !v.is_finite() || v.abs() > 1e6) {
                continue;
            }
            used += 1;
            for i in 0..3 {
                for k in 0..3 {
                    a[i][k] += j[i] * j[k];
                }
                b[i] += j[i] * e;
            }
        }
        if used < 10 {
            return start;
        }
        let Some(inverse) = invert3(a) else {
            return start;
        };
        let step: [f64; 3] = std::array::from_fn(|i| (0..3).map(|k| inverse[i][k] * b[k]).sum());
        let step = [
            step[0].clamp(-MAX_STEP_CM, MAX_STEP_CM),
            step[1].clamp(-MAX_STEP_CM, MAX_STEP_CM),
            step[2].clamp(-MAX_STEP_RAD, MAX_STEP_RAD),
        ];
        pose = Pose2::new(
            pose.x_cm + step[0],
            pose.y_cm + step[1],
            pose.theta_rad + step[2],
        );
        if step[0].hypot(step[1]) < 0.01 && step[2].abs() < 1e-5 {
            break;
        }
    }
    pose
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::beams::BeamRules;
    use pf_core::{OccupancyGrid, ScanGeometry};

    /// A 12 m x 8 m room (10 cm cells) with a box in it, so every coordinate is fixed.
    fn room() -> OccupancyGrid {
        let (w, h) = (120, 80);
        let occ: Vec<f32> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let border = x == 0 || y == 0 || x == w - 1 || y == h - 1;
                let block = (80..90).contains(&x) && (20..35).contains(&y);
                if border || block { 1.0 } else { 0.0 }
            })
            .collect();
        OccupancyGrid::new(w, h, 10.0, occ).unwrap()
    }

    #[test]
    fn a_scan_from_a_known_pose_brings_a_displaced_start_back() {
        let g = room();
        let caster = Caster {
            grid: &g,
            max_range_cm: 8183.0,
            obstacle_threshold: 0.5,
        };
        let geometry = ScanGeometry::wean();
        let truth = Pose2::new(400.0, 420.0, 0.25);
        // Readings 3 cm long on every beam, as a laser with a 3 cm bias reads them.
        let ranges: Vec<f32> = (0..geometry.beams)
            .map(|i| (caster.range(truth, geometry.beam_angle_rad(i)) + 3.0) as f32)
            .collect();
        let start = Pose2::new(404.0, 417.0, 0.26);
        let beams = caster
            .scan(start, &geometry, &ranges, &BeamRules::default())
            .beams;
        let model = Model {
            bias_cm: 3.0,
            ..Model::IDENTITY
        };
        let refined = refine(&caster, start, &beams, &model);
        assert!((refined.x_cm - truth.x_cm).abs() < 0.3, "{refined:?}");
        assert!((refined.y_cm - truth.y_cm).abs() < 0.3, "{refined:?}");
        assert!(
            (refined.theta_rad - truth.theta_rad).abs() < 5e-4,
            "{refined:?}"
        );
    }
}
