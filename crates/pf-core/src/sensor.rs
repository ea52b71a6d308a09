//! Beam range finder model (Thrun et al., Section 6.3, Table 6.1) with the
//! reference report's definitions, and the filter's fast evaluation of it.
//!
//! For a measured range `z` and the range `e` the map predicts (from the
//! [`RangeTable`], i.e. from the laser position):
//!
//! ```text
//! p(z | e) = z_hit*p_hit + z_short*p_short + z_max*p_max + z_rand*p_rand
//! p_hit   = exp(-(z - e)^2 / (2 sigma_hit^2))            0 <= z <= max_range (normaliser taken as 1)
//! p_short = eta * lambda * exp(-lambda z),               0 <= z <= e,
//!           eta = 1 / (1 - exp(-lambda e))                (truncated-exponential normaliser; 0 if e = 0)
//! p_max   = 1                                            z >= max_range
//! p_rand  = 1 / max_range                                0 <= z < max_range
//! ```
//!
//! The mixture weights are the report's unnormalised `z_*`. A scan's
//! log-likelihood is `sum_beams ln p(z_i | e_i)` over every
//! `beam_subsample`-th beam, so nothing underflows; each `ln p` is clamped
//! below at [`LOG_P_MIN`] so a zero-probability beam cannot produce `-inf`.
//!
//! Conventions:
//! * beam `i` of `n` points at `-90 deg + i * 180 deg / n` relative to the
//!   laser heading (`n = 180`: `-90 + i` degrees);
//! * readings above `max_range_cm` count as `max_range_cm`; NaN or negative
//!   readings are ignored (they add 0 to every particle);
//! * a particle whose laser cell is not in the table (inside walls / off the
//!   map, see [`RangeTable`]) scores [`BeamModel::outside_log_p`] per beam:
//!   1000 times less likely than a reading the map explains not at all.
//!
//! [`log_likelihood_reference`] is the plain pseudo-code loop (f64 `exp` and
//! `ln` per particle and beam). [`ScanLikelihood`] is the fast path; see its
//! docs for the lookup table and its tolerance.

mod fast;

pub use fast::ScanLikelihood;

use crate::params::SensorParams;
use crate::pose::Pose2;
use crate::range_table::RangeTable;
use std::f64::consts::PI;

/// Lower clamp of a single beam's `ln p`.
pub const LOG_P_MIN: f64 = -50.0;

/// Angle of beam `i` of `n` relative to the laser heading, rad.
pub fn beam_angle_rad(i: usize, n: usize) -> f64 {
    -PI / 2.0 + i as f64 * (PI / n as f64)
}

/// The beam model's parameters in the units the maths uses (cm, per cm).
#[derive(Clone, Debug, PartialEq)]
pub struct BeamModel {
    /// `z_hit` weight.
    pub z_hit: f64,
    /// `z_short` weight.
    pub z_short: f64,
    /// `z_max` weight.
    pub z_max: f64,
    /// `z_rand` weight.
    pub z_rand: f64,
    /// `sigma_hit`, cm.
    pub sigma_hit_cm: f64,
    /// `lambda_short`, per cm.
    pub lambda_short_per_cm: f64,
    /// Maximum range, cm.
    pub max_range_cm: f64,
}

impl BeamModel {
    /// From the validated sensor parameters.
    pub fn new(p: &SensorParams) -> Self {
        Self {
            z_hit: p.z_hit,
            z_short: p.z_short,
            z_max: p.z_max,
            z_rand: p.z_rand,
            sigma_hit_cm: p.sigma_hit_cm,
            lambda_short_per_cm: p.lambda_short_per_cm(),
            max_range_cm: p.max_range_cm,
        }
    }

    /// `p(z | e)` exactly as in the module docs (`z` already clamped to the
    /// maximum range by the caller, or not: values above count as max).
    pub fn probability(&self, z_cm: f64, expected_cm: f64) -> f64 {
        let z = z_cm.min(self.max_range_cm);
        let e = expected_cm;
        let inside = (0.0..=self.max_range_cm).contains(&z);
        let p_hit = if inside {
            let d = z - e;
            (-(d * d) / (2.0 * self.sigma_hit_cm * self.sigma_hit_cm)).exp()
        } else {
            0.0
        };
        let l = self.lambda_short_per_cm;
        let p_short = if z >= 0.0 && z <= e && e > 0.0 {
            l * (-l * z).exp() / (1.0 - (-l * e).exp())
        } else {
            0.0
        };
        let p_max = if z >= self.max_range_cm { 1.0 } else { 0.0 };
        let p_rand = if z >= 0.0 && z < self.max_range_cm {
            1.0 / self.max_range_cm
        } else {
            0.0
        };
        self.z_hit * p_hit + self.z_short * p_short + self.z_max * p_max + self.z_rand * p_rand
    }

    /// `max(ln p(z | e), LOG_P_MIN)`.
    pub fn log_probability(&self, z_cm: f64, expected_cm: f64) -> f64 {
        self.probability(z_cm, expected_cm).ln().max(LOG_P_MIN)
    }

    /// Per-beam log-likelihood of a particle whose laser is outside the
    /// table: `ln(z_rand / max_range) - ln(1000)` (clamped at [`LOG_P_MIN`]).
    pub fn outside_log_p(&self) -> f64 {
        ((self.z_rand / self.max_range_cm).ln().max(LOG_P_MIN) - 1000f64.ln()).max(LOG_P_MIN)
    }
}

/// True if a reading takes part in the likelihood (not NaN, not negative).
pub(crate) fn usable(z: f32) -> bool {
    z >= 0.0
}

/// Reference: the per-beam loop of the pseudo-code for one robot pose.
/// `ranges_cm[i]` is beam `i`; every `subsample`-th beam is used.
pub fn log_likelihood_reference(
    model: &BeamModel,
    table: &RangeTable,
    robot: Pose2,
    laser_offset_cm: f64,
    ranges_cm: &[f32],
    subsample: usize,
) -> f64 {
    let laser = robot.laser_pose(laser_offset_cm);
    let n = ranges_cm.len();
    let mut sum = 0.0;
    for i in (0..n).step_by(subsample.max(1)) {
        let z = ranges_cm[i];
        if !usable(z) {
            continue;
        }
        let theta = laser.theta_rad + beam_angle_rad(i, n);
        sum += match table.lookup_cm(laser.x_cm, laser.y_cm, theta) {
            Some(e) => model.log_probability(f64::from(z), f64::from(e)),
            None => model.outside_log_p(),
        };
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> BeamModel {
        BeamModel::new(&SensorParams::default())
    }

    #[test]
    fn components() {
        let m = model();
        let floor = 500.0 / 8183.0;
        // Far from the expected range: only the random component.
        assert!((m.probability(7000.0, 100.0) - floor).abs() < 1e-12);
        // On the expected range, far from 0: hit (normaliser 1) + rand + a negligible short part.
        let short = 2.0 * 0.15 * (-0.15f64 * 500.0).exp() / (1.0 - (-0.15f64 * 500.0).exp());
        assert!((m.probability(500.0, 500.0) - (15.0 + floor + short)).abs() < 1e-12);
        // Max reading: max component, no rand; hit if the map also says max.
        assert!((m.probability(8183.0, 300.0) - 1.5).abs() < 1e-12);
        assert!(
            (m.probability(9000.0, 8183.0) - (15.0 + 1.5 + 2.0 * 0.15 * (-0.15f64 * 8183.0).exp()))
                .abs()
                < 1e-12
        );
        // Short component with its normaliser.
        let want_short = 2.0 * 0.15 * (-0.15f64 * 3.0).exp() / (1.0 - (-0.15f64 * 200.0).exp());
        let hit = 15.0 * (-(197.0f64 * 197.0) / 20000.0).exp();
        assert!((m.probability(3.0, 200.0) - (want_short + hit + floor)).abs() < 1e-12);
        assert!(m.outside_log_p() < floor.ln() - 6.9);
    }

    #[test]
    fn beam_angles() {
        assert_eq!(beam_angle_rad(0, 180), -PI / 2.0);
        assert!((beam_angle_rad(90, 180)).abs() < 1e-15);
        assert!((beam_angle_rad(179, 180) - 89f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn no_minus_infinity() {
        let m = BeamModel {
            z_rand: 0.0,
            z_max: 0.0,
            z_short: 0.0,
            ..model()
        };
        assert_eq!(m.log_probability(10.0, 8000.0), LOG_P_MIN);
    }
}
