//! One finished run's result file (`runs/<key>.json` in the sweep folder): what ran, and what
//! its output says (the [`Measures`], computed from the output MCAP exactly as for a single
//! `pf-replay run`'s output).

use std::path::Path;

use anyhow::Context;
use pf_eval::compare::{Settings, compare};
use pf_eval::trajectory::Trajectory;
use pf_msgs::MapGrid;
use serde::{Deserialize, Serialize};

use super::measure::{self, MIN_FREE_PROBABILITY, Track};
use super::plan::Point;

/// Version of the result file format (part of the run key).
pub const FORMAT: u32 = 1;

/// The comparison settings of APE/RPE: `pf-replay diff`'s defaults (no alignment).
pub fn diff_settings() -> Settings {
    Settings {
        max_dt_s: crate::diff::DEFAULT_MAX_DT_S,
        align: false,
        rpe_delta_m: crate::diff::DEFAULT_RPE_DELTA_M,
    }
}

/// What a run is, as the report groups runs: its input, parameter set, binary, time window
/// and reference. One struct in both the result file ([`RunRow`]) and the report's group
/// (`report::Group`), flattened into each (its fields sit at the top level of their JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunIdentity {
    /// The input's file name and SHA-256.
    pub input_name: String,
    /// See `input_name`.
    pub input_sha256: String,
    /// The parameter set's label and the set as swept.
    pub label: String,
    /// See `label`.
    pub point: Point,
    /// SHA-256 of the canonical parameter JSON.
    pub params_sha256: String,
    /// The binary that ran it ([`super::tool_identity`]).
    pub tool: String,
    /// `--start` and `--end`, s.
    pub start_secs: Option<f64>,
    /// See `start_secs`.
    pub end_secs: Option<f64>,
    /// The pose channel APE/RPE compare against (`/ground_truth`, `/reference_pose` of the
    /// input, or `REF.mcap /pf/pose` of a `--reference` run), if any.
    pub reference: Option<String>,
}

/// One run of a sweep and its result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRow {
    /// [`FORMAT`].
    pub format: u32,
    /// SHA-256 of what the result depends on ([`super::plan::KeyParts`]).
    pub key: String,
    /// What the run is (input, parameter set, binary, window, reference).
    #[serde(flatten)]
    pub id: RunIdentity,
    /// The input as given on the command line.
    pub input: String,
    /// SHA-256 of the reference's file, if any.
    pub reference_sha256: Option<String>,
    /// SHA-256 of the `--map` file the run used instead of the input's `/map`, if any.
    pub map_sha256: Option<String>,
    /// The full effective parameters.
    pub params: serde_json::Value,
    pub seed: u64,
    /// Filter threads of this run (changes speed, never results).
    pub threads: usize,
    /// Wall time of the run (replay and writing), s.
    pub wall_secs: f64,
    /// Log time from the first to the last filtered message, s.
    pub log_span_secs: f64,
    /// The error that stopped the run, if it failed (then `measures` is `None`).
    pub error: Option<String>,
    /// What the output says; `None` for a failed run.
    pub measures: Option<Measures>,
}

impl RunRow {
    /// Reads a result file.
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| {
            anyhow::anyhow!(
                "{}:{}:{}: not a sweep result file: {e}",
                path.display(),
                e.line(),
                e.column()
            )
        })
    }

    /// How many times faster than the recording the run was.
    pub fn times_real_time(&self) -> f64 {
        if self.wall_secs > 0.0 {
            self.log_span_secs / self.wall_secs
        } else {
            0.0
        }
    }
}

/// What one run's output says. A pure function of the output's `/pf/pose` and `/pf/stats`,
/// the input's map and the reference: equal for equal outputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Measures {
    /// Sensor updates written.
    pub updates: usize,
    /// Means over all updates of `/pf/stats` `mean_log_likelihood` and `beam_agreement`.
    pub mean_log_likelihood: f64,
    pub beam_agreement: f64,
    /// Share of all estimates in a free map cell ([`measure::free_fraction`]).
    pub free_share: f64,
    /// Mean `/pf/stats` `particle_count` (varies only with KLD sampling).
    pub particles_mean: f64,
    /// Whether KLD sampling was on.
    pub kld: bool,
    /// APE (translation RMSE, m; heading RMSE, deg) and RPE (translation RMSE over 1 m of
    /// travel, m) against the reference, as `pf-replay diff` computes them.
    pub ape_rmse_m: Option<f64>,
    pub ape_heading_rmse_deg: Option<f64>,
    pub rpe_rmse_m: Option<f64>,
    /// The damage that ended reading the input early, if any.
    pub truncated: Option<String>,
    /// The last estimate, m.
    pub final_xy_m: Option<(f64, f64)>,
    /// Every update's estimate and statistics (seed agreement needs the positions).
    pub track: Track,
}

/// The map a run's estimates are judged against.
#[derive(Debug, Clone)]
pub struct JudgeMap {
    pub map: MapGrid,
    /// Where the map's cell (0, 0) corner lies in `map`, m.
    pub origin_m: (f64, f64),
}

impl Measures {
    /// Reads `output` (a `pf-replay run` output) and measures it.
    pub fn of_output(
        output: &Path,
        map: &JudgeMap,
        reference: Option<&Trajectory>,
        kld: bool,
        truncated: Option<String>,
    ) -> anyhow::Result<Self> {
        let track = Track::read(output)?;
        let (ape_rmse_m, ape_heading_rmse_deg, rpe_rmse_m) = match reference {
            None => (None, None, None),
            Some(reference) => {
                let run = pf_eval::trajectory::load(output, pf_msgs::topics::PF_POSE, false)?;
                let c =
                    compare(reference, &run.trajectory, &diff_settings()).with_context(|| {
                        format!("comparing {} with its reference", output.display())
                    })?;
                (
                    Some(c.translation.rmse),
                    Some(c.heading.rmse),
                    c.relative.map(|r| r.translation.rmse),
                )
            }
        };
        let xy = track.xy_m();
        let particles: Vec<f64> = track.particles.iter().map(|&n| n as f64).collect();
        Ok(Self {
            updates: track.len(),
            mean_log_likelihood: measure::mean_from(&track.mean_log_likelihood, 0),
            beam_agreement: measure::mean_from(&track.beam_agreement, 0),
            free_share: measure::free_fraction(&xy, &map.map, map.origin_m, MIN_FREE_PROBABILITY),
            particles_mean: measure::mean_from(&particles, 0),
            kld,
            ape_rmse_m,
            ape_heading_rmse_deg,
            rpe_rmse_m,
            truncated,
            final_xy_m: xy.last().copied(),
            track,
        })
    }
}
