//! Our own schemas: raw robotlog records and filter diagnostics.

use serde::{Deserialize, Serialize};

use crate::Message;
use crate::foxglove::Timestamp;

/// A robotlog `O` record in its original units (the original text line only where the fields do not rebuild it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RawOdometry {
    /// Robot x in the odometry frame, cm.
    pub x_cm: f64,
    /// Robot y in the odometry frame, cm.
    pub y_cm: f64,
    /// Robot heading in the odometry frame, rad.
    pub theta_rad: f64,
    /// Timestamp, seconds since the start of the run.
    pub ts_s: f64,
    /// The line as it stood in the file, without its terminator; empty (and left out of
    /// the JSON) when the fields print back to it exactly (see the schema).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub line: String,
}

impl Message for RawOdometry {
    const SCHEMA_NAME: &'static str = "robotlog.Odometry";
}

/// A robotlog `L` record in its original units (the original text line only where the fields do not rebuild it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RawLaser {
    /// Robot x at the scan, cm.
    pub x_cm: f64,
    /// Robot y at the scan, cm.
    pub y_cm: f64,
    /// Robot heading at the scan, rad.
    pub theta_rad: f64,
    /// Laser x at the scan, cm.
    pub laser_x_cm: f64,
    /// Laser y at the scan, cm.
    pub laser_y_cm: f64,
    /// Laser heading at the scan, rad.
    pub laser_theta_rad: f64,
    /// The 180 ranges, cm, in beam order.
    pub ranges_cm: Vec<f64>,
    /// Timestamp, seconds since the start of the run.
    pub ts_s: f64,
    /// The line as it stood in the file, without its terminator; empty (and left out of
    /// the JSON) when the fields print back to it exactly (see the schema).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub line: String,
}

impl Message for RawLaser {
    const SCHEMA_NAME: &'static str = "robotlog.Laser";
}

/// Filter diagnostics after one sensor update (`/pf/stats`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FilterStats {
    /// Time of the scan this update used.
    pub timestamp: Timestamp,
    /// Sensor updates before this one (0 for the first).
    pub update_index: u64,
    /// Particles in use after this update (with hypotheses: 0 before the first used scan).
    pub particle_count: u64,
    /// Effective sample size before resampling, `1 / sum w^2`.
    pub ess: f64,
    /// `ess / particle_count`.
    pub ess_fraction: f64,
    /// Largest normalised weight.
    pub max_weight: f64,
    /// Mean over particles of the scan's log-likelihood, nats.
    pub mean_log_likelihood: f64,
    /// Fraction of used beams within the agreement tolerance of the expected range at the
    /// estimate.
    pub beam_agreement: f64,
    /// Whether this update resampled.
    pub resampled: bool,
    /// The scan was not used (robot standing still): nothing changed.
    pub skipped: bool,
    /// Live hypotheses with multi-hypothesis tracking; 1 for a single cloud.
    pub hypotheses: u64,
    /// The sensor model that weighed the particles (`beam`).
    pub sensor_model: String,
    /// Long-term average likelihood of augmented MCL, `ln w_slow`, nats per
    /// used beam (log domain; tracked even with recovery off).
    pub w_slow: f64,
    /// Short-term average likelihood, `ln w_fast`, nats per used beam.
    pub w_fast: f64,
    /// Particles injected by the recover step at this update.
    pub injected: u64,
    /// Hypotheses spawned by the recover step at this update (with multi-hypothesis tracking;
    /// `injected` counts their particles). Absent in files written before it: 0.
    #[serde(default)]
    pub spawned: u64,
    /// Square root of the trace of the position covariance, m.
    pub position_std_m: f64,
    /// Standard deviation of the heading, rad (from the estimate's covariance).
    pub heading_std_rad: f64,
}

impl Message for FilterStats {
    const SCHEMA_NAME: &'static str = "pf.FilterStats";
}

/// Wall-clock time of the filter steps for one scan (`/pf/timing`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FilterTiming {
    /// Time of the scan.
    pub timestamp: Timestamp,
    /// Motion update, ms; 0 when it ran inside the sensor update (the beam model moves and
    /// scores each chunk of particles in one pass), whose `sensor_ms` then includes it.
    pub motion_ms: f64,
    /// Sensor update, ms (with the motion update when that ran inside it).
    pub sensor_ms: f64,
    /// Resampling, ms.
    pub resample_ms: f64,
    /// The whole step, ms.
    pub total_ms: f64,
}

impl Message for FilterTiming {
    const SCHEMA_NAME: &'static str = "pf.FilterTiming";
}

/// The error of one run against the reference at one matched time (`/diff/error`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DiffError {
    /// Log time of the run's pose.
    pub timestamp: Timestamp,
    /// Name of the run (its file name).
    pub run: String,
    /// Translation error, m.
    pub translation_error_m: f64,
    /// Absolute heading error, deg.
    pub heading_error_deg: f64,
    /// Run time minus reference time of the matched pair, s.
    pub dt_s: f64,
}

impl Message for DiffError {
    const SCHEMA_NAME: &'static str = "pf.DiffError";
}
