//! Our own schemas: raw robotlog records and filter diagnostics.

use serde::{Deserialize, Serialize};

use crate::Message;
use crate::foxglove::Timestamp;

/// A robotlog `O` record in its original units (the original text line only where the fields do not rebuild it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RawOdometry {
    pub x_cm: f64,
    pub y_cm: f64,
    pub theta_rad: f64,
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
    pub x_cm: f64,
    pub y_cm: f64,
    pub theta_rad: f64,
    pub laser_x_cm: f64,
    pub laser_y_cm: f64,
    pub laser_theta_rad: f64,
    pub ranges_cm: Vec<f64>,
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
    pub timestamp: Timestamp,
    pub update_index: u64,
    /// Particles in use after this update (with hypotheses: 0 before the first used scan).
    pub particle_count: u64,
    pub ess: f64,
    pub ess_fraction: f64,
    pub max_weight: f64,
    pub mean_log_likelihood: f64,
    pub beam_agreement: f64,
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
    pub position_std_m: f64,
    pub heading_std_rad: f64,
}

impl Message for FilterStats {
    const SCHEMA_NAME: &'static str = "pf.FilterStats";
}

/// Wall-clock time of the filter steps for one scan (`/pf/timing`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FilterTiming {
    pub timestamp: Timestamp,
    pub motion_ms: f64,
    pub sensor_ms: f64,
    pub resample_ms: f64,
    pub total_ms: f64,
}

impl Message for FilterTiming {
    const SCHEMA_NAME: &'static str = "pf.FilterTiming";
}

/// The error of one run against the reference at one matched time (`/diff/error`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DiffError {
    pub timestamp: Timestamp,
    pub run: String,
    pub translation_error_m: f64,
    pub heading_error_deg: f64,
    pub dt_s: f64,
}

impl Message for DiffError {
    const SCHEMA_NAME: &'static str = "pf.DiffError";
}
