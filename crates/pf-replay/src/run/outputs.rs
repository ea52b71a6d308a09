//! The messages written after each sensor update (SI units, frame `map`, log time = the
//! scan's time). Everything here is a pure function of the filter state, so it is as
//! reproducible as the filter; only `/pf/timing` carries wall-clock numbers.
//!
//! The pipeline hands what the filter did to an [`OutputProfile`]: [`JsonOutputs`] (the
//! default: Foxglove schemas, `/pf/*` topics) or [`ros2::Ros2Outputs`] (`--profile ros2`:
//! nav2's topics and types, all CDR). Both write the same numbers.

mod ros2;

pub use ros2::Ros2Outputs;

use std::time::Duration;

use pf_core::{Estimate, Pose2, ScanGeometry, UpdateReport};
use pf_maps::PlacedMap;
use pf_msgs::custom::{FilterStats, FilterTiming};
use pf_msgs::foxglove::{FrameTransform, FrameTransforms, LaserScan, Pose, PoseInFrame, Timestamp};
use pf_msgs::{ChannelInfo, RawMessage, frames, topics};
use robotlog2mcap::wire::Profile;

use super::sinks::Sinks;
use super::snapshot;

use super::odometry::map_from_odom;
use pf_core::normalize_angle as wrap_angle;

/// What one sensor update produced, in the filter's units (cm, rad).
#[derive(Debug, Clone)]
pub struct UpdateOutput {
    pub time_ns: u64,
    pub update_index: u64,
    pub particle_count: usize,
    /// Live hypotheses (1 for a single cloud).
    pub hypotheses: usize,
    /// Name of the sensor model in use (`/pf/stats` `sensor_model`).
    pub sensor_model: &'static str,
    pub estimate: Estimate,
    pub report: UpdateReport,
    /// The odometry pose at the scan's time (`odom -> base_link`), if known.
    pub odom: Option<Pose2>,
    /// The geometry of the scan (and of `expected_ranges_cm`).
    pub geometry: ScanGeometry,
    /// The ranges the map predicts at the estimate, one per beam of `geometry`, cm, and
    /// the share of the scan's beams that agree with them: set by [`UpdateOutput::resolve`]
    /// while `pending`.
    pub expected_ranges_cm: Vec<f32>,
    pub beam_agreement: f64,
    /// The ray casts behind the two, not made yet: the profile makes them where it writes
    /// them (the JSON profile on the output file's thread).
    pub pending: Option<PendingScan>,
    pub laser_offset_cm: f64,
}

/// The expected scan of an update, to cast ([`UpdateOutput::resolve`]).
#[derive(Debug, Clone)]
pub struct PendingScan {
    /// The filter's ray mask and parameters.
    pub scans: std::sync::Arc<pf_core::agreement::ExpectedScans>,
    /// The estimate in the filter's (grid) frame.
    pub robot_pose: Pose2,
    /// The scan's readings, cm.
    pub ranges_cm: Vec<f32>,
}

/// Replaces NaN and infinities (which JSON cannot carry) by `fallback`.
fn finite(v: f64, fallback: f64) -> f64 {
    if v.is_finite() { v } else { fallback }
}

impl UpdateOutput {
    /// Casts the expected scan and counts the agreeing beams, if still pending.
    ///
    /// Why not in the replay loop: the 180 exact ray casts per update were 4 % of the filter
    /// thread's CPU in a default robotdata1 run (AMD EPYC), and the output file's thread has
    /// time to spare. Cast there, the filter thread's CPU went 544 -> 510 ms (median of 5
    /// interleaved runs, `perf` samples per thread, load 6.5).
    pub fn resolve(&mut self) {
        if let Some(p) = self.pending.take() {
            (self.expected_ranges_cm, self.beam_agreement) = p.scans.expected_scan_and_agreement(
                &self.geometry,
                p.robot_pose,
                &p.ranges_cm,
                pf_core::agreement::BEAM_AGREEMENT_TOLERANCE_CM,
            );
        }
    }

    /// The estimate as a robot pose in `map`, metres.
    pub fn pose_message(&self) -> PoseInFrame {
        let m = self.estimate.mean;
        PoseInFrame::planar(
            self.time_ns,
            frames::MAP,
            m.x_cm / 100.0,
            m.y_cm / 100.0,
            wrap_angle(m.theta_rad),
        )
    }

    /// The update's whole transform chain in one message: `map -> odom` (REP-105) and
    /// `odom -> base_link` (the odometry pose the update used), if that pose is known. One
    /// message, so a viewer that keeps only the latest `/tf` message after a seek still
    /// places the scan where the filter saw it.
    pub fn tf_message(&self) -> Option<FrameTransforms> {
        let odom = self.odom?;
        let t = map_from_odom(self.estimate.mean, odom);
        Some(FrameTransforms {
            transforms: vec![
                FrameTransform::planar(
                    self.time_ns,
                    frames::MAP,
                    frames::ODOM,
                    t.x_cm / 100.0,
                    t.y_cm / 100.0,
                    t.theta_rad,
                ),
                FrameTransform::planar(
                    self.time_ns,
                    frames::ODOM,
                    frames::BASE_LINK,
                    odom.x_cm / 100.0,
                    odom.y_cm / 100.0,
                    wrap_angle(odom.theta_rad),
                ),
            ],
        })
    }

    /// The predicted ranges, placed at the estimated laser pose in `map`.
    pub fn expected_scan_message(&self) -> LaserScan {
        let laser = self.estimate.mean.laser_pose(self.laser_offset_cm);
        LaserScan {
            timestamp: Timestamp::from_ns(self.time_ns),
            frame_id: frames::MAP.to_owned(),
            pose: Pose::planar(
                laser.x_cm / 100.0,
                laser.y_cm / 100.0,
                wrap_angle(laser.theta_rad),
            ),
            // A LaserScan's `end_angle` is the angle of its last range.
            start_angle: self.geometry.start_angle_rad,
            end_angle: self.geometry.end_angle_rad(),
            ranges: self
                .expected_ranges_cm
                .iter()
                .map(|&r| finite(f64::from(r), 0.0) / 100.0)
                .collect(),
            intensities: Vec::new(),
        }
    }

    pub fn stats_message(&self) -> FilterStats {
        let cov = &self.estimate.cov;
        let n = self.particle_count.max(1) as f64;
        FilterStats {
            timestamp: Timestamp::from_ns(self.time_ns),
            update_index: self.update_index,
            particle_count: self.particle_count as u64,
            ess: finite(self.report.ess, 0.0),
            ess_fraction: finite(self.report.ess / n, 0.0),
            max_weight: finite(self.report.max_weight, 0.0),
            mean_log_likelihood: finite(self.report.mean_log_likelihood, -1e300),
            beam_agreement: finite(self.beam_agreement, 0.0),
            resampled: self.report.resampled,
            skipped: self.report.skipped,
            hypotheses: self.hypotheses as u64,
            sensor_model: self.sensor_model.to_owned(),
            w_slow: finite(self.report.log_w_slow, 0.0),
            w_fast: finite(self.report.log_w_fast, 0.0),
            injected: self.report.injected as u64,
            spawned: self.report.spawned as u64,
            position_std_m: finite((cov[0][0] + cov[1][1]).max(0.0).sqrt() / 100.0, 0.0),
            heading_std_rad: finite(cov[2][2].max(0.0).sqrt(), 0.0),
        }
    }
}

/// How a run's outputs go on the wire: one implementation per profile, so the pipeline
/// never asks which profile it writes.
pub trait OutputProfile: std::fmt::Debug {
    /// `/tf_static`: the laser mount the filter used (`statics`), once, at the recording's
    /// first time.
    fn static_tf(
        &mut self,
        out: &mut Sinks,
        time_ns: u64,
        statics: &FrameTransforms,
    ) -> anyhow::Result<()>;
    /// `/map`: the `--map` file, placed; `percent_only` for a ROS map (percents anyway).
    fn map(
        &mut self,
        out: &mut Sinks,
        time_ns: u64,
        map: &PlacedMap,
        percent_only: bool,
    ) -> anyhow::Result<()>;
    /// The estimate, the transforms, the expected scan and the stats of one update.
    /// A pending expected scan ([`UpdateOutput::pending`]) is for the profile to resolve.
    fn update(&mut self, out: &mut Sinks, update: UpdateOutput) -> anyhow::Result<()>;
    /// A particle snapshot of at most `max_points` (0: all).
    fn particles(
        &mut self,
        out: &mut Sinks,
        time_ns: u64,
        particles: snapshot::Particles<'_>,
        max_points: usize,
    ) -> anyhow::Result<()>;
    /// `/pf/timing`: the wall-clock time of the steps before an update.
    fn timing(&mut self, out: &mut Sinks, time_ns: u64, times: &StepTimes) -> anyhow::Result<()>;
    /// Whether this profile can carry messages of the input channel `channel` (passthrough).
    fn carries(&self, channel: &ChannelInfo) -> bool {
        let _ = channel;
        true
    }
    /// Copies an input message into the output (passthrough), if this profile can carry it.
    fn passthrough(&mut self, out: &mut Sinks, message: &RawMessage) -> anyhow::Result<()>;
    /// Whether `/map` is always written from the map the filter uses, never copied.
    fn rewrites_map(&self) -> bool {
        false
    }
    /// What the user should know after the run (e.g. input topics left out).
    fn notes(&self) -> Vec<String> {
        Vec::new()
    }
}

/// The writer of `profile`.
pub fn for_profile(profile: Profile) -> Box<dyn OutputProfile> {
    match profile {
        Profile::Json => Box::new(JsonOutputs),
        Profile::Ros2 => Box::new(Ros2Outputs::default()),
    }
}

/// The JSON profile: Foxglove well-known schemas and our `pf.*` schemas.
#[derive(Debug, Default, Clone, Copy)]
pub struct JsonOutputs;

impl OutputProfile for JsonOutputs {
    fn static_tf(
        &mut self,
        out: &mut Sinks,
        time_ns: u64,
        statics: &FrameTransforms,
    ) -> anyhow::Result<()> {
        out.write(topics::TF_STATIC, time_ns, statics)
    }

    fn map(
        &mut self,
        out: &mut Sinks,
        time_ns: u64,
        map: &PlacedMap,
        percent_only: bool,
    ) -> anyhow::Result<()> {
        // A ROS map holds percents anyway: its int8-only message is a fifth of the size
        // (mcap-check's reader overflows its stack on a built CARMEN map with both fields).
        let grid = if percent_only {
            map.occupancy_grid_message(time_ns)?
        } else {
            map.grid_message(time_ns)?
        };
        out.write(topics::MAP, time_ns, &grid)?;
        Ok(())
    }

    /// Writes `/pf/pose`, `/tf` (map -> odom -> base_link), `/pf/expected_scan` and
    /// `/pf/stats`, made and encoded on the file's thread ([`Sinks::write_with`]; the expected
    /// scan cast there too, [`UpdateOutput::resolve`]).
    fn update(&mut self, out: &mut Sinks, u: UpdateOutput) -> anyhow::Result<()> {
        let t = u.time_ns;
        let pose = u.pose_message();
        out.write_with(topics::PF_POSE, t, move || Ok(pose))?;
        if let Some(tf) = u.tf_message() {
            out.write_with(topics::TF, t, move || Ok(tf))?;
        }
        out.write_pair_with(topics::PF_EXPECTED_SCAN, topics::PF_STATS, t, move || {
            let mut u = u;
            u.resolve();
            Ok((u.expected_scan_message(), u.stats_message()))
        })
    }

    /// The snapshot is chosen and encoded on the file's thread, from a copy of the particles
    /// (copying 2,000 particles costs less than choosing 1,000 of them).
    fn particles(
        &mut self,
        out: &mut Sinks,
        time_ns: u64,
        particles: snapshot::Particles<'_>,
        max_points: usize,
    ) -> anyhow::Result<()> {
        let owned = snapshot::OwnedParticles::from(particles);
        out.write_with(topics::PF_PARTICLES, time_ns, move || {
            snapshot::cloud(time_ns, owned.view(), max_points)
        })
    }

    fn timing(&mut self, out: &mut Sinks, time_ns: u64, times: &StepTimes) -> anyhow::Result<()> {
        let timing = times.message(time_ns);
        out.write_with(topics::PF_TIMING, time_ns, move || Ok(timing))
    }

    fn passthrough(&mut self, out: &mut Sinks, message: &RawMessage) -> anyhow::Result<()> {
        out.write_raw(message)
    }
}

/// `/tf_static` of the output: the laser mount the filter used (`base_link -> laser`,
/// `laser_offset_cm` straight ahead), written once at the recording's first time. The input's
/// `/tf` and `/tf_static` are not copied: the output's own chain replaces them (a converted
/// recording's identity `map -> odom` would contradict the localizer's).
pub fn static_tf_message(time_ns: u64, laser_offset_cm: f64) -> FrameTransforms {
    FrameTransforms {
        transforms: vec![FrameTransform::planar(
            time_ns,
            frames::BASE_LINK,
            frames::LASER,
            laser_offset_cm / 100.0,
            0.0,
            0.0,
        )],
    }
}

/// Wall-clock time of the steps that led to one update.
#[derive(Debug, Clone, Copy, Default)]
pub struct StepTimes {
    pub motion: Duration,
    pub sensor: Duration,
    pub resample: Duration,
}

impl StepTimes {
    pub fn message(&self, time_ns: u64) -> FilterTiming {
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        FilterTiming {
            timestamp: Timestamp::from_ns(time_ns),
            motion_ms: ms(self.motion),
            sensor_ms: ms(self.sensor),
            resample_ms: ms(self.resample),
            total_ms: ms(self.motion + self.sensor + self.resample),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_expected_scan_spans_the_scan_geometry() {
        let estimate = Estimate {
            mean: Pose2::new(100.0, 0.0, 0.0),
            best: Pose2::new(100.0, 0.0, 0.0),
            cov: [[0.0; 3]; 3],
            ess: 1.0,
        };
        let report = UpdateReport {
            ess: 1.0,
            max_weight: 1.0,
            mean_log_likelihood: 0.0,
            resampled: false,
            skipped: false,
            injected: 0,
            spawned: 0,
            log_w_slow: -3.0,
            log_w_fast: -3.0,
        };
        let ranges = [100.0f32; 361];
        let out = |geometry: ScanGeometry, n: usize| {
            UpdateOutput {
                time_ns: 0,
                update_index: 0,
                particle_count: 1,
                hypotheses: 1,
                sensor_model: "beam",
                estimate,
                report,
                odom: None,
                geometry,
                expected_ranges_cm: ranges[..n].to_vec(),
                beam_agreement: 1.0,
                pending: None,
                laser_offset_cm: 25.0,
            }
            .expected_scan_message()
        };
        let wean = out(ScanGeometry::wean(), 180);
        assert_eq!(wean.start_angle, -std::f64::consts::FRAC_PI_2);
        assert!(
            (wean.end_angle.to_degrees() - 89.0).abs() < 1e-9,
            "last beam at +89 degrees"
        );
        let half = out(ScanGeometry::from_start_end(361, -1.5, 1.5), 361);
        assert_eq!((half.start_angle, half.ranges.len()), (-1.5, 361));
        assert!((half.end_angle - 1.5).abs() < 1e-12);
    }
}
