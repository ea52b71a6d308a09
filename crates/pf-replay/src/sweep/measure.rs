//! What one run's output says about the filter, read back from the MCAP `pf-replay run`
//! wrote: the estimate track and the per-update statistics, and the measures the sweep
//! report and the replay tests judge a run by (one definition of each, used by both).
//!
//! - [`free_fraction`]: the share of estimates that lie in a free map cell;
//! - [`mean_from`]: the mean of a per-update value over the updates from some index on;
//! - [`mean_distance`] and [`worst_pair`]: how far apart the estimates of runs with different
//!   seeds are (the seed agreement of the survey: the worst pair's mean distance over the
//!   second half of the updates).

use std::path::Path;

use anyhow::{Context, bail};
use pf_msgs::custom::FilterStats;
use pf_msgs::foxglove::PoseInFrame;
use pf_msgs::{MessageReader, topics};
use serde::{Deserialize, Serialize};

pub use pf_eval::agreement::{
    free_fraction, mean_distance, mean_from, seed_agreement_m, worst_pair,
};

/// A map cell counts as free at this probability of being free or more (pf-core's default
/// free threshold of 0.2 occupancy).
pub const MIN_FREE_PROBABILITY: f32 = 0.8;

/// The estimate after each update, in `map` (metres), with the update's statistics.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Track {
    /// Log time of each update, ns.
    pub time_ns: Vec<u64>,
    /// Estimated robot position, m.
    pub x_m: Vec<f64>,
    pub y_m: Vec<f64>,
    /// `/pf/stats` `mean_log_likelihood` of each update.
    pub mean_log_likelihood: Vec<f64>,
    /// `/pf/stats` `beam_agreement` of each update (share of beams within 30 cm).
    pub beam_agreement: Vec<f64>,
    /// `/pf/stats` `particle_count` of each update.
    pub particles: Vec<u64>,
}

impl Track {
    /// Number of updates.
    pub fn len(&self) -> usize {
        self.time_ns.len()
    }

    /// Whether no update was written.
    pub fn is_empty(&self) -> bool {
        self.time_ns.is_empty()
    }

    /// Reads `/pf/pose` and `/pf/stats` of a `pf-replay run` output.
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let mut track = Self::default();
        let reader = MessageReader::open(path)?;
        for message in reader {
            let message = message.with_context(|| format!("reading {}", path.display()))?;
            let what = || {
                format!(
                    "{} {} at {} ns",
                    path.display(),
                    message.topic(),
                    message.log_time_ns
                )
            };
            match message.topic() {
                topics::PF_POSE => {
                    let p: PoseInFrame = message.decode().with_context(what)?;
                    track.time_ns.push(message.log_time_ns);
                    track.x_m.push(p.pose.position.x);
                    track.y_m.push(p.pose.position.y);
                }
                topics::PF_STATS => {
                    let s: FilterStats = message.decode().with_context(what)?;
                    track.mean_log_likelihood.push(s.mean_log_likelihood);
                    track.beam_agreement.push(s.beam_agreement);
                    track.particles.push(s.particle_count);
                }
                _ => {}
            }
        }
        if track.x_m.len() != track.beam_agreement.len() {
            bail!(
                "{}: {} /pf/pose messages but {} /pf/stats messages; not a complete run output",
                path.display(),
                track.x_m.len(),
                track.beam_agreement.len()
            );
        }
        Ok(track)
    }

    /// Positions as `(x, y)` pairs, m.
    pub fn xy_m(&self) -> Vec<(f64, f64)> {
        self.x_m
            .iter()
            .copied()
            .zip(self.y_m.iter().copied())
            .collect()
    }
}
