//! The ROS 2 profile of a run's outputs (`pf-replay run --profile ros2`): nav2 AMCL's topics
//! and types, every channel CDR, so `ros2 bag play`, rosbags and Foxglove's ROS 2 panels
//! read the whole file.
//!
//! | topic | type | content |
//! |---|---|---|
//! | `/amcl_pose` | `geometry_msgs/msg/PoseWithCovarianceStamped` | the estimate, frame `map`, its x/y/yaw covariance (m², rad²) |
//! | `/particle_cloud` | `nav2_msgs/msg/ParticleCloud` | the snapshot particles with their weights (nav2's type, not a PoseArray, so the weights survive) |
//! | `/tf` | `tf2_msgs/msg/TFMessage` | `map -> odom` and `odom -> base_link` in one message, as the JSON profile |
//! | `/tf_static` | `tf2_msgs/msg/TFMessage` | `base_link -> laser`, transient-local |
//! | `/map` | `nav_msgs/msg/OccupancyGrid` | the `--map` file (passthrough), transient-local |
//! | `/pf/expected_scan` | `sensor_msgs/msg/LaserScan` | the ranges the map predicts, frame `laser` (placed by the output's own TF at the estimate) |
//! | `/pf/stats`, `/pf/timing` | `std_msgs/msg/String` | the same JSON as the JSON profile's `pf.FilterStats` / `pf.FilterTiming` (schemas in `schemas/`) |
//!
//! Our diagnostics travel as JSON inside `std_msgs/String` rather than as a custom message:
//! `ros2 bag play` can only publish types installed on the machine, and every ROS 2
//! installation has `std_msgs`, while a `pf_msgs/msg/FilterStats` would need a package of
//! ours built first. The JSON keeps the documented schema.
//!
//! Passthrough copies only the input's CDR channels (a ROS 2 bag's `/scan`, `/odom`, ...): a
//! JSON channel would make the file mixed, which ROS tools cannot read; a note on stderr says
//! what was left out.

use std::collections::BTreeSet;

use pf_maps::PlacedMap;
use pf_msgs::foxglove::FrameTransforms;
use pf_msgs::ros2::types::{
    Header, Particle, ParticleCloud, Pose, PoseWithCovarianceStamped, StringMsg, TfMessage,
};
use pf_msgs::ros2::{self, Durability};
use pf_msgs::{ChannelInfo, RawMessage, frames, topics};

use super::Sinks;

use super::{OutputProfile, StepTimes, UpdateOutput, snapshot};

/// nav2 AMCL's estimate topic.
pub const AMCL_POSE: &str = "/amcl_pose";
/// nav2 AMCL's particle topic.
pub const PARTICLE_CLOUD: &str = "/particle_cloud";

/// Writes the ROS 2 profile; remembers which input channels passthrough left out.
#[derive(Debug, Default)]
pub struct Ros2Outputs {
    skipped_topics: BTreeSet<String>,
}

const CM_PER_M: f64 = 100.0;

/// `/amcl_pose` for an update: the estimate (as `/pf/pose`) and its covariance, cm² -> m².
pub fn amcl_pose(u: &UpdateOutput) -> PoseWithCovarianceStamped {
    let pose = u.pose_message();
    let c = &u.estimate.cov;
    let mut message = PoseWithCovarianceStamped {
        header: Header::new(u.time_ns, frames::MAP),
        ..Default::default()
    };
    message.pose.pose = pose.pose;
    // Row-major 6x6 over (x, y, z, roll, pitch, yaw): x, y and yaw are rows/columns 0, 1, 5.
    // The upper triangle is mirrored: the estimate's sums leave the two halves an ulp apart,
    // and a ROS covariance is symmetric.
    let index = [0usize, 1, 5];
    let scale = [CM_PER_M, CM_PER_M, 1.0];
    for (i, (&row, &si)) in index.iter().zip(&scale).enumerate() {
        for (j, (&col, &sj)) in index.iter().zip(&scale).enumerate() {
            let value = c[i.min(j)][i.max(j)] / (si * sj);
            message.pose.covariance[row * 6 + col] = if value.is_finite() { value } else { 0.0 };
        }
    }
    message
}

fn json_string<T: serde::Serialize>(value: &T) -> pf_msgs::Result<StringMsg> {
    let data = serde_json::to_string(value).map_err(|e| pf_msgs::Error::Invalid {
        what: format!("encoding a diagnostics message as JSON: {e}"),
    })?;
    Ok(StringMsg { data })
}

impl OutputProfile for Ros2Outputs {
    fn static_tf(
        &mut self,
        out: &mut Sinks,
        time_ns: u64,
        statics: &FrameTransforms,
    ) -> anyhow::Result<()> {
        let statics = TfMessage::from(statics);
        out.write_ros2_with(
            topics::TF_STATIC,
            time_ns,
            &statics,
            Durability::TransientLocal,
        )
    }

    fn map(
        &mut self,
        out: &mut Sinks,
        time_ns: u64,
        map: &PlacedMap,
        _percent_only: bool,
    ) -> anyhow::Result<()> {
        let grid =
            ros2::convert::occupancy_grid(&map.grid, map.origin_x_m, map.origin_y_m, time_ns);
        out.write_ros2_with(topics::MAP, time_ns, &grid, Durability::TransientLocal)?;
        Ok(())
    }

    fn update(&mut self, out: &mut Sinks, mut u: UpdateOutput) -> anyhow::Result<()> {
        u.resolve();
        let u = &u;
        out.write_ros2(AMCL_POSE, u.time_ns, &amcl_pose(u))?;
        if let Some(tf) = u.tf_message() {
            out.write_ros2(topics::TF, u.time_ns, &TfMessage::from(&tf))?;
        }
        let mut expected = u.expected_scan_message();
        expected.frame_id = frames::LASER.to_owned();
        let max_m = (u.expected_ranges_cm.iter().copied().fold(0.0f32, f32::max)) / 100.0;
        let scan = ros2::convert::laser_scan(&expected, 0.0, max_m.max(0.0));
        out.write_ros2(topics::PF_EXPECTED_SCAN, u.time_ns, &scan)?;
        out.write_ros2(
            topics::PF_STATS,
            u.time_ns,
            &json_string(&u.stats_message())?,
        )
    }

    fn particles(
        &mut self,
        out: &mut Sinks,
        time_ns: u64,
        p: snapshot::Particles<'_>,
        max_points: usize,
    ) -> anyhow::Result<()> {
        let particles = snapshot::select(p.weight, max_points)
            .into_iter()
            .map(|(i, weight)| Particle {
                pose: Pose::planar(
                    p.x_cm[i] / CM_PER_M,
                    p.y_cm[i] / CM_PER_M,
                    pf_core::normalize_angle(p.theta_rad[i]),
                ),
                weight,
            })
            .collect();
        let cloud = ParticleCloud {
            header: Header::new(time_ns, frames::MAP),
            particles,
        };
        out.write_ros2(PARTICLE_CLOUD, time_ns, &cloud)
    }

    fn timing(&mut self, out: &mut Sinks, time_ns: u64, times: &StepTimes) -> anyhow::Result<()> {
        let text = json_string(&times.message(time_ns))?;
        out.write_ros2(topics::PF_TIMING, time_ns, &text)
    }

    /// CDR channels only: a bag holds nothing else.
    fn carries(&self, channel: &ChannelInfo) -> bool {
        channel.message_encoding == ros2::MESSAGE_ENCODING
    }

    fn passthrough(&mut self, out: &mut Sinks, message: &RawMessage) -> anyhow::Result<()> {
        if self.carries(&message.channel) {
            out.write_raw(message)
        } else {
            if !self.skipped_topics.contains(message.topic()) {
                self.skipped_topics.insert(message.topic().to_owned());
            }
            Ok(())
        }
    }

    /// The input's map may be a JSON grid: write the filter's map as an OccupancyGrid.
    fn rewrites_map(&self) -> bool {
        true
    }

    fn notes(&self) -> Vec<String> {
        if self.skipped_topics.is_empty() {
            return Vec::new();
        }
        let topics: Vec<&str> = self.skipped_topics.iter().map(String::as_str).collect();
        vec![format!(
            "--profile ros2: the input's JSON channels {} were not copied (a ROS 2 file is all \
             CDR); convert the recording with robotlog2mcap --profile ros2 to keep them",
            topics.join(", ")
        )]
    }
}
