//! Beam range finder model (Thrun et al., Section 6.3, Table 6.1) with the
//! reference report's definitions, and the filter's fast evaluation of it.
//!
//! For a measured range `z` and the range `e` the map predicts (from the
//! [`RangeTable`], i.e. from the laser position):
//!
//! ```text
//! p(z | e) = z_hit*p_hit + z_short*p_short + z_max*p_max + z_rand*p_rand
//! p_hit   = eta_hit * N(z; e, sigma_hit^2),   0 <= z <= max_range,  eta_hit taken as 1
//! p_short = eta * lambda * exp(-lambda z),    0 <= z <= e,  eta = 1 / (1 - exp(-lambda e))
//! p_max   = 1,                                z >= max_range
//! p_rand  = 1 / max_range,                    0 <= z < max_range
//! ```
//!
//! **Which normaliser is 1.** In Table 6.1 / eq. (6.4-6.6) `p_hit = eta N(z; e,
//! sigma^2)` where `N` is the Gaussian *density* (with its `1/sqrt(2 pi
//! sigma^2)`) and `eta` renormalises it over `[0, max_range]`; likewise
//! `p_short` has its own `eta`. "p_hit with its normaliser taken as 1" is read
//! as `eta_hit = 1`: the truncation correction is dropped (it is below
//! 1.0014 for expected ranges at least 3 sigma inside `[0, max_range]`), the
//! density keeps `1/sqrt(2 pi sigma^2)`. Only this reading makes the report's
//! Table 1 weights balanced: with sigma 100 cm the hit peak is
//! `15 * 0.00399 = 0.060` per cm against the random floor
//! `500 / 8183 = 0.061` per cm, all components being densities in 1/cm
//! (hence lambda_short in 1/cm inside the maths). Dropping the
//! `1/sqrt(2 pi sigma^2)` as well would make a perfect hit worth
//! `ln(15.06 / 0.061) = 5.5` nats per beam instead of `ln 2 = 0.7`, i.e. a
//! 90-beam scan would separate particles by up to ~500 nats instead of ~60.
//!
//! The mixture weights are the report's unnormalised `z_*`. A scan's
//! log-likelihood is `sum_beams ln p(z_i | e_i)` over every
//! `beam_subsample`-th beam, so nothing underflows; each `ln p` is clamped
//! below at [`LOG_P_MIN`] so a zero-probability beam cannot produce `-inf`.
//!
//! Conventions:
//! * beam `i` points at [`ScanGeometry::beam_angle_rad`]`(i)` relative to the
//!   laser heading, the geometry of the recording (the Wean logs: `-90 + i`
//!   degrees, [`ScanGeometry::wean`]);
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
use crate::scan::ScanGeometry;
use std::f64::consts::PI;

/// Lower clamp of a single beam's `ln p`.
pub const LOG_P_MIN: f64 = -50.0;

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
        let p_hit = if inside { self.hit_density(z - e) } else { 0.0 };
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

    /// The hit Gaussian density `N(d; 0, sigma_hit^2)` at `d = z - e`, per cm
    /// (the truncation normaliser `eta` taken as 1).
    #[inline]
    pub fn hit_density(&self, d_cm: f64) -> f64 {
        let s = self.sigma_hit_cm;
        (-(d_cm * d_cm) / (2.0 * s * s)).exp() / (s * (2.0 * PI).sqrt())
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
/// `ranges_cm[i]` is beam `i` of `geometry` (readings beyond
/// `geometry.beams` are ignored); every `subsample`-th beam is used.
pub fn log_likelihood_reference(
    model: &BeamModel,
    table: &RangeTable,
    robot: Pose2,
    laser_offset_cm: f64,
    geometry: &ScanGeometry,
    ranges_cm: &[f32],
    subsample: usize,
) -> f64 {
    let laser = robot.laser_pose(laser_offset_cm);
    let n = ranges_cm.len().min(geometry.beams);
    let mut sum = 0.0;
    for i in (0..n).step_by(subsample.max(1)) {
        let z = ranges_cm[i];
        if !usable(z) {
            continue;
        }
        let theta = laser.theta_rad + geometry.beam_angle_rad(i);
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
        // The expected values below are worked out for Table 1 (sigma_hit 100 cm).
        BeamModel::new(&SensorParams::report())
    }

    #[test]
    fn components() {
        let m = model();
        let floor = 500.0 / 8183.0;
        let hit = |d: f64| 15.0 * (-(d * d) / 20000.0).exp() / (100.0 * (2.0 * PI).sqrt());
        let short = |z: f64, e: f64| 2.0 * 0.15 * (-0.15 * z).exp() / (1.0 - (-0.15 * e).exp());
        // Far from the expected range: only the random component (+ a 1e-107 hit tail).
        assert!((m.probability(7000.0, 100.0) - floor).abs() < 1e-12);
        // On the expected range: hit (Gaussian density, eta = 1) + rand + short.
        assert!(
            (m.probability(500.0, 500.0) - (hit(0.0) + floor + short(500.0, 500.0))).abs() < 1e-15
        );
        assert!((hit(0.0) - 0.0598413).abs() < 1e-6, "15 / (100 sqrt(2 pi))");
        // Max reading: max component, no rand; hit and short too if the map says max.
        assert!((m.probability(8183.0, 300.0) - 1.5).abs() < 1e-12);
        let want = hit(0.0) + 1.5 + short(8183.0, 8183.0);
        assert!((m.probability(9000.0, 8183.0) - want).abs() < 1e-15);
        // A short reading: truncated exponential with its normaliser.
        assert!(
            (m.probability(3.0, 200.0) - (short(3.0, 200.0) + hit(197.0) + floor)).abs() < 1e-15
        );
        assert!(m.outside_log_p() < floor.ln() - 6.9);
    }

    #[test]
    fn wean_beam_angles_are_the_former_minus_90_plus_i_degrees() {
        // Bit for bit the angles the filter used before the geometry came
        // from the data (`-PI / 2 + i * (PI / 180)`), so Wean results stay.
        let g = ScanGeometry::wean();
        for i in 0..180 {
            assert_eq!(g.beam_angle_rad(i), -PI / 2.0 + i as f64 * (PI / 180.0));
        }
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
