//! The two wire profiles of a converted recording: the same messages as JSON with Foxglove
//! schemas (the default, for Foxglove / Lichtblick) or as ROS 2 CDR (`--profile ros2`, for
//! `ros2 bag play`, nav2 and other ROS tools).
//!
//! Every message is made once, in its JSON-profile struct (SI units, REP-105 frames); the ROS
//! 2 profile converts that struct (`pf_msgs::ros2::convert`), so both carry the same numbers
//! (ROS 2's `LaserScan` ranges are float32, the only narrowing).
//!
//! | topic | ROS 2 type |
//! |---|---|
//! | `/map` | `nav_msgs/msg/OccupancyGrid` (transient-local QoS, latched) |
//! | `/odom` | `nav_msgs/msg/Odometry` (`odom -> base_link`) |
//! | `/scan`, `/scan/laserN` | `sensor_msgs/msg/LaserScan` |
//! | `/tf`, `/tf_static` (transient-local) | `tf2_msgs/msg/TFMessage` |
//! | `/reference_pose`, `/ground_truth` (CARMEN) | `geometry_msgs/msg/PoseStamped` |
//! | `/robotlog/odometry`, `/robotlog/laser`, `/carmen/log` | `std_msgs/msg/String`: each original line, exactly |

use std::collections::BTreeMap;
use std::sync::Arc;

use pf_msgs::foxglove::{FrameTransforms, PoseInFrame};
use pf_msgs::ros2::types::{PoseStamped, StringMsg, TfMessage};
use pf_msgs::ros2::{self, Durability, Ros2Message};
use pf_msgs::{ChannelInfo, Message, topics};

/// Which wire profile to write.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Profile {
    /// JSON messages with JSON Schemas (Foxglove well-known schemas where there is one).
    #[default]
    Json,
    /// ROS 2 messages: CDR with `ros2msg` schemas, MCAP header profile `ros2`.
    Ros2,
}

impl Profile {
    /// The MCAP header's profile.
    pub fn header_profile(self) -> String {
        match self {
            Self::Json => String::new(),
            Self::Ros2 => ros2::PROFILE.to_owned(),
        }
    }
}

/// Transient-local (latched) for the topics a late subscriber still needs.
pub fn durability(topic: &str) -> Durability {
    if topic == topics::MAP || topic == topics::TF_STATIC {
        Durability::TransientLocal
    } else {
        Durability::Volatile
    }
}

/// The channel of `topic` in `profile`: JSON message `M`, or its ROS 2 form `R`.
pub fn channel<M: Message, R: Ros2Message>(profile: Profile, topic: &str) -> Arc<ChannelInfo> {
    Arc::new(match profile {
        Profile::Json => ChannelInfo {
            id: 0,
            topic: topic.to_owned(),
            message_encoding: pf_msgs::MESSAGE_ENCODING.to_owned(),
            metadata: BTreeMap::new(),
            schema_name: M::SCHEMA_NAME.to_owned(),
            schema_encoding: pf_msgs::SCHEMA_ENCODING.to_owned(),
            schema_data: M::schema_json().as_bytes().to_vec(),
        },
        Profile::Ros2 => ChannelInfo {
            id: 0,
            topic: topic.to_owned(),
            message_encoding: ros2::MESSAGE_ENCODING.to_owned(),
            metadata: ros2::channel_metadata(durability(topic)),
            schema_name: R::TYPE_NAME.to_owned(),
            schema_encoding: ros2::SCHEMA_ENCODING.to_owned(),
            schema_data: R::schema_text().into_bytes(),
        },
    })
}

/// `/tf` and `/tf_static` in ROS 2.
pub fn tf(transforms: &FrameTransforms) -> TfMessage {
    transforms.into()
}

/// A pose topic other than `/odom` in ROS 2 (reference and true poses).
pub fn pose_stamped(pose: &PoseInFrame) -> PoseStamped {
    PoseStamped {
        header: ros2::types::Header {
            stamp: pose.timestamp.into(),
            frame_id: pose.frame_id.clone(),
        },
        pose: pose.pose,
    }
}

/// A legacy text line (no ROS type of its own) in ROS 2.
pub fn line(text: &str) -> StringMsg {
    StringMsg {
        data: text.to_owned(),
    }
}

/// The longest range of the Wean lasers, m (8183 cm: pf-core's default `max_range_cm`).
pub const WEAN_RANGE_MAX_M: f32 = 81.83;

/// `range_max` of a CARMEN laser whose log states none, m: the largest "no return" value
/// the SICK scanners of the Radish logs write (shared/data/carmen/README.md), so no reading
/// lies beyond it.
pub const SICK_RANGE_MAX_M: f32 = 81.91;
