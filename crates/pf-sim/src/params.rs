//! Simulator parameters (`--params SIM.json`): how the robot drives, how noisy its odometry
//! and laser are, and how often they report.
//!
//! Every group is `#[serde(default, deny_unknown_fields)]`, like the filter's parameters: a
//! file may give any subset of keys and a misspelt key is an error. The defaults were chosen
//! to look like the Wean Hall logs (measured with `pf-replay simulate --stats --compare
//! robotdataN.log`, see `stats.rs`); they are *not* the filter's parameters, which stay
//! separate so a test can replay a simulation with the filter's defaults.

use crate::error::{Error, Result};
use pf_core::MotionParams;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// All simulator parameters.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
#[serde(default, deny_unknown_fields)]
pub struct SimParams {
    /// How the robot drives.
    pub drive: DriveParams,
    /// Odometry noise and drift.
    pub odometry: OdometryParams,
    /// Laser noise.
    pub laser: LaserParams,
    /// Reading intervals.
    pub timing: TimingParams,
    /// The kidnap scenario.
    pub kidnap: KidnapParams,
    /// The symmetric scenario (left out of the serialised parameters at its defaults, so
    /// simulations made before it existed keep their bytes).
    #[serde(skip_serializing_if = "SymmetricParams::is_default")]
    pub symmetric: SymmetricParams,
}

/// The robot's motion: speeds, accelerations, how far it keeps from walls.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct DriveParams {
    /// Cruise speed of a straight segment, m/s, drawn uniformly from this range per segment.
    /// Default [0.36, 0.42] (the Wean logs drive at 37-41 cm/s).
    pub speed_m_s: [f64; 2],
    /// Linear acceleration and deceleration, m/s^2. Default 0.4.
    pub accel_m_s2: f64,
    /// Peak turn rate of a turn in place, rad/s. Default 0.7 (Wean: 90th percentile 0.2-0.7,
    /// maximum 0.7-0.9).
    pub turn_rate_rad_s: f64,
    /// Angular acceleration of a turn in place, rad/s^2. Default 1.2.
    pub turn_accel_rad_s2: f64,
    /// Corners of a planned path turning by at most this are driven as arcs (turning while
    /// driving, as the Wean robot mostly does: 14-29% of the time vs 1-3% turning in place);
    /// sharper ones stop and turn in place. Degrees. Default 100.
    pub arc_max_turn_deg: f64,
    /// Radius of a corner's arc, cm (smaller where the path's segments are short). Default 80.
    pub arc_radius_cm: f64,
    /// Turn rate limit on an arc, rad/s: the arc is driven at `radius * this` at most.
    /// Default 0.45.
    pub arc_turn_rate_rad_s: f64,
    /// The robot never drives where the nearest wall is closer than this, cm. Default 45.
    pub min_clearance_cm: f64,
    /// The planner prefers cells at least this far from walls, cm; closer cells cost more.
    /// Default 90 (the middle of a 2 m corridor).
    pub preferred_clearance_cm: f64,
    /// Waypoints are cells at least this far from walls, cm. Default 75 (the Wean logs have
    /// almost no readings under 50 cm: the robot does not stop right in front of things).
    pub waypoint_clearance_cm: f64,
    /// A new waypoint is at least this far (straight line) from the robot, m. Default 4.
    pub waypoint_min_distance_m: f64,
    /// Pause at each waypoint, s, drawn uniformly from [0, this]. Default 3 (Wean: 3-8% of
    /// the time still).
    pub max_pause_s: f64,
}

impl Default for DriveParams {
    fn default() -> Self {
        Self {
            speed_m_s: [0.36, 0.42],
            accel_m_s2: 0.4,
            turn_rate_rad_s: 0.7,
            turn_accel_rad_s2: 1.2,
            arc_max_turn_deg: 100.0,
            arc_radius_cm: 80.0,
            arc_turn_rate_rad_s: 0.45,
            min_clearance_cm: 45.0,
            preferred_clearance_cm: 90.0,
            waypoint_clearance_cm: 75.0,
            waypoint_min_distance_m: 4.0,
            max_pause_s: 3.0,
        }
    }
}

/// Odometry: the true motion between two readings corrupted by pf-core's
/// `sample_motion_model_odometry` with these alphas, plus a systematic drift.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryParams {
    /// Motion-model noise per reading (cm, rad; Thrun et al. Table 5.6 `alpha1..4`, variances).
    /// Default alpha1 5e-4, alpha2 2e-7, alpha3 2e-3, alpha4 5e-4: per 2.7 cm step that is a
    /// 0.12 cm length jitter and 0.001 rad heading jitter, below the Wean logs' (0.18 cm and
    /// 0.0015 rad from consecutive-step differences, which also hold real speed changes).
    pub alpha1: f64,
    /// See `alpha1`.
    pub alpha2: f64,
    /// See `alpha1`.
    pub alpha3: f64,
    /// See `alpha1`.
    pub alpha4: f64,
    /// Systematic scale error of the odometry's distances (0.005 = reads 0.5% long).
    /// Default 0.005.
    pub scale_error: f64,
    /// Systematic heading drift per metre driven, rad/m. Default 0.003 (0.17 deg/m).
    pub heading_drift_rad_per_m: f64,
    /// The odometry frame's origin is this far (uniform in a square, cm) from the start pose,
    /// and rotated uniformly at random, like a robot whose odometry started elsewhere.
    /// Default 300.
    pub frame_offset_cm: f64,
}

impl Default for OdometryParams {
    fn default() -> Self {
        Self {
            alpha1: 5e-4,
            alpha2: 2e-7,
            alpha3: 2e-3,
            alpha4: 5e-4,
            scale_error: 0.005,
            heading_drift_rad_per_m: 0.003,
            frame_offset_cm: 300.0,
        }
    }
}

impl OdometryParams {
    /// The motion-model part, in pf-core's type.
    pub fn motion(&self) -> MotionParams {
        MotionParams {
            alpha1: self.alpha1,
            alpha2: self.alpha2,
            alpha3: self.alpha3,
            alpha4: self.alpha4,
            ..MotionParams::default()
        }
    }
}

/// The laser: the generative beam model (Thrun et al. Section 6.3) with the mixture as
/// probabilities. Every beam is first ray cast in the map from the true laser pose.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct LaserParams {
    /// Probability of a correct reading with Gaussian noise. Default 0.965.
    pub p_hit: f64,
    /// Probability of an unexpected short reading (people, clutter). Default 0.01 (Wean:
    /// at most 0.13% of readings are below 50 cm).
    pub p_short: f64,
    /// Probability of a failed (max-range) reading. Default 0.01 (Wean: 0.5-4%).
    pub p_max: f64,
    /// Probability of a random reading, uniform over the range. Default 0.015.
    pub p_rand: f64,
    /// Standard deviation of a correct reading, cm. Default 4.
    pub sigma_hit_cm: f64,
    /// Rate of the short readings' exponential, per metre. Default 0.3 (mean 3.3 m, cut at
    /// the true range).
    pub lambda_short_per_m: f64,
    /// Maximum range and the no-return value, cm. Default 8183 (the Wean logs').
    pub max_range_cm: f64,
    /// The laser sits this far ahead of the robot's centre, cm. Default 25.
    pub offset_cm: f64,
    /// Mounting yaw: the laser's zero beam points this far counter-clockwise of the robot's
    /// heading, rad. Default 0. For calibration tests (`pf-replay calibrate`).
    #[serde(skip_serializing_if = "is_zero")]
    pub yaw_rad: f64,
    /// Range scale error: a hit reads `range_scale * true + range_bias_cm` before the noise.
    /// Default 1.
    #[serde(skip_serializing_if = "is_one")]
    pub range_scale: f64,
    /// Range bias, cm: added to every hit before the noise (see `range_scale`). Default 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub range_bias_cm: f64,
    /// Cells with occupancy (1 - free probability) at or above this stop a beam; unknown
    /// cells do too (pf-core `cast_ray`). Default 0.5, the filter's.
    pub obstacle_threshold: f64,
}

impl Default for LaserParams {
    fn default() -> Self {
        Self {
            p_hit: 0.965,
            p_short: 0.01,
            p_max: 0.01,
            p_rand: 0.015,
            sigma_hit_cm: 4.0,
            lambda_short_per_m: 0.3,
            max_range_cm: 8183.0,
            offset_cm: 25.0,
            yaw_rad: 0.0,
            range_scale: 1.0,
            range_bias_cm: 0.0,
            obstacle_threshold: 0.5,
        }
    }
}

// The calibration errors are left out of the serialised parameters (and so of the
// `pf.simulation` record) at their defaults, so simulations made before they existed keep
// their bytes.
fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn is_one(v: &f64) -> bool {
    *v == 1.0
}

/// When readings happen. Timestamps are whole microseconds (the logs print six decimals).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct TimingParams {
    /// Odometry period, s. Default 0.07 (Wean: median 0.070-0.080).
    pub odometry_period_s: f64,
    /// Probability that an odometry reading is missing (a 0.14 s gap, as in the Wean logs).
    /// Default 0.1.
    pub odometry_drop_probability: f64,
    /// Laser period, s. Default 0.2 (Wean log 1: median 0.2).
    pub scan_period_s: f64,
    /// Each interval is the period plus uniform jitter in [-this, +this], s. Default 0.006.
    pub jitter_s: f64,
}

impl Default for TimingParams {
    fn default() -> Self {
        Self {
            odometry_period_s: 0.07,
            odometry_drop_probability: 0.1,
            scan_period_s: 0.2,
            jitter_s: 0.006,
        }
    }
}

/// The `kidnap` scenario.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct KidnapParams {
    /// When the robot is carried away, as a fraction of the duration. Default 0.5.
    pub at_fraction: f64,
    /// It lands at least this far from where it was, m. Default 10.
    pub min_jump_m: f64,
}

impl Default for KidnapParams {
    fn default() -> Self {
        Self {
            at_fraction: 0.5,
            min_jump_m: 10.0,
        }
    }
}

/// The `symmetric` scenario.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SymmetricParams {
    /// In this scenario the laser returns nothing from surfaces farther than this, m (those
    /// beams read the no-return value `laser.max_range_cm`, so the filter needs no other
    /// parameters). Default 8: a short-range indoor laser (a SICK LMS 2xx in its 8 m
    /// millimetre mode). With the Wean logs' full 81.83 m the start is not ambiguous on
    /// either map: from the middle of the longest corridor the laser sees both of its ends
    /// and every door along it, and the filter is localized from the first scan (issue 11).
    /// `laser.max_range_cm` (or more) gives the full range back.
    pub laser_reach_m: f64,
}

impl Default for SymmetricParams {
    fn default() -> Self {
        Self { laser_reach_m: 8.0 }
    }
}

impl SymmetricParams {
    fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

impl SimParams {
    /// Reads a JSON file (any subset of keys) over the defaults and validates it.
    pub fn from_file(path: &Path) -> Result<Self> {
        let in_file = |what: String| Error::ParamFile {
            path: path.to_owned(),
            what,
        };
        let text = std::fs::read_to_string(path)
            .map_err(|e| in_file(format!("reading simulator parameters: {e}")))?;
        let params: Self = serde_json::from_str(&text)
            .map_err(|e| in_file(format!("invalid simulator parameters: {e}")))?;
        params.validate().map_err(|e| in_file(e.to_string()))?;
        Ok(params)
    }

    /// Checks every value; the error names the dotted key.
    pub fn validate(&self) -> Result<()> {
        let d = &self.drive;
        let o = &self.odometry;
        let l = &self.laser;
        let t = &self.timing;
        let positive = [
            ("drive.speed_m_s", d.speed_m_s[0]),
            ("drive.accel_m_s2", d.accel_m_s2),
            ("drive.turn_rate_rad_s", d.turn_rate_rad_s),
            ("drive.turn_accel_rad_s2", d.turn_accel_rad_s2),
            ("drive.arc_radius_cm", d.arc_radius_cm),
            ("drive.arc_turn_rate_rad_s", d.arc_turn_rate_rad_s),
            ("drive.min_clearance_cm", d.min_clearance_cm),
            ("drive.preferred_clearance_cm", d.preferred_clearance_cm),
            ("drive.waypoint_clearance_cm", d.waypoint_clearance_cm),
            ("laser.sigma_hit_cm", l.sigma_hit_cm),
            ("laser.lambda_short_per_m", l.lambda_short_per_m),
            ("laser.max_range_cm", l.max_range_cm),
            ("laser.obstacle_threshold", l.obstacle_threshold),
            ("timing.odometry_period_s", t.odometry_period_s),
            ("timing.scan_period_s", t.scan_period_s),
            ("symmetric.laser_reach_m", self.symmetric.laser_reach_m),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::param(key, format!("{v}: must be a positive number")));
            }
        }
        let non_negative = [
            ("drive.waypoint_min_distance_m", d.waypoint_min_distance_m),
            ("drive.max_pause_s", d.max_pause_s),
            ("drive.arc_max_turn_deg", d.arc_max_turn_deg),
            ("odometry.alpha1", o.alpha1),
            ("odometry.alpha2", o.alpha2),
            ("odometry.alpha3", o.alpha3),
            ("odometry.alpha4", o.alpha4),
            ("odometry.frame_offset_cm", o.frame_offset_cm),
            ("laser.p_hit", l.p_hit),
            ("laser.p_short", l.p_short),
            ("laser.p_max", l.p_max),
            ("laser.p_rand", l.p_rand),
            ("laser.offset_cm", l.offset_cm),
            ("timing.jitter_s", t.jitter_s),
            ("kidnap.min_jump_m", self.kidnap.min_jump_m),
        ];
        for (key, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::param(
                    key,
                    format!("{v}: must be a non-negative number"),
                ));
            }
        }
        for (key, v) in [
            ("odometry.scale_error", o.scale_error),
            (
                "odometry.heading_drift_rad_per_m",
                o.heading_drift_rad_per_m,
            ),
        ] {
            if !(v.is_finite() && v.abs() < 0.5) {
                return Err(Error::param(
                    key,
                    format!("{v}: must be a number in (-0.5, 0.5)"),
                ));
            }
        }
        if !(d.speed_m_s[1].is_finite() && d.speed_m_s[1] >= d.speed_m_s[0]) {
            return Err(Error::param(
                "drive.speed_m_s",
                format!("{:?}: expected [min, max] with min <= max", d.speed_m_s),
            ));
        }
        if d.min_clearance_cm < l.offset_cm {
            return Err(Error::param(
                "drive.min_clearance_cm",
                format!(
                    "{}: must be at least laser.offset_cm ({}) so the laser never sits \
                     inside a wall",
                    d.min_clearance_cm, l.offset_cm
                ),
            ));
        }
        for (key, v, limit) in [
            ("laser.yaw_rad", l.yaw_rad, 0.5),
            ("laser.range_scale", l.range_scale - 1.0, 0.5),
            ("laser.range_bias_cm", l.range_bias_cm, 100.0),
        ] {
            if !(v.is_finite() && v.abs() < limit) {
                return Err(Error::param(
                    key,
                    format!("must be within {limit} of its default (got {v} from it)"),
                ));
            }
        }
        let total = l.p_hit + l.p_short + l.p_max + l.p_rand;
        if (total - 1.0).abs() > 1e-6 {
            return Err(Error::param(
                "laser.p_hit + p_short + p_max + p_rand",
                format!("{total}: must be 1"),
            ));
        }
        if l.max_range_cm > f64::from(u16::MAX) {
            return Err(Error::param(
                "laser.max_range_cm",
                format!("{}: above {} cm", l.max_range_cm, u16::MAX),
            ));
        }
        if !(0.0..1.0).contains(&t.odometry_drop_probability) {
            return Err(Error::param(
                "timing.odometry_drop_probability",
                format!("{}: must be in [0, 1)", t.odometry_drop_probability),
            ));
        }
        for (key, period) in [
            ("timing.odometry_period_s", t.odometry_period_s),
            ("timing.scan_period_s", t.scan_period_s),
        ] {
            if t.jitter_s >= period / 2.0 {
                return Err(Error::param(
                    "timing.jitter_s",
                    format!("{}: must be below half of {key}", t.jitter_s),
                ));
            }
            if period > 5.0 {
                return Err(Error::param(key, format!("{period}: at most 5 s")));
            }
        }
        if !(self.kidnap.at_fraction > 0.0 && self.kidnap.at_fraction < 1.0) {
            return Err(Error::param(
                "kidnap.at_fraction",
                format!("{}: must be in (0, 1)", self.kidnap.at_fraction),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip() {
        let p = SimParams::default();
        p.validate().unwrap();
        let json = serde_json::to_string(&p).unwrap();
        assert_eq!(serde_json::from_str::<SimParams>(&json).unwrap(), p);
    }

    #[test]
    fn a_subset_of_keys_is_enough_and_typos_are_refused() {
        let p: SimParams = serde_json::from_str(r#"{"laser": {"sigma_hit_cm": 2}}"#).unwrap();
        assert_eq!(p.laser.sigma_hit_cm, 2.0);
        assert_eq!(p.laser.p_hit, 0.965);
        assert!(serde_json::from_str::<SimParams>(r#"{"laser": {"sigma_hit": 2}}"#).is_err());
    }

    #[test]
    fn bad_values_name_their_key() {
        let mut p = SimParams::default();
        p.laser.p_hit = 0.5;
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("laser.p_hit"), "{e}");
        let mut p = SimParams::default();
        p.timing.scan_period_s = -1.0;
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("timing.scan_period_s"), "{e}");
    }
}
