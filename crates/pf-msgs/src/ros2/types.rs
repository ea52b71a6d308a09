//! Serde structs of the ROS 2 messages, field for field in `.msg` order (CDR is positional).

use serde::{Deserialize, Serialize};

use super::Ros2Message;
use super::defs::{self, MsgDef};

macro_rules! ros2_type {
    ($ty:ty, $name:literal, $def:expr) => {
        impl Ros2Message for $ty {
            const TYPE_NAME: &'static str = $name;
            fn definition() -> &'static MsgDef {
                &$def
            }
        }
    };
}

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the epoch.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds (signed in ROS 2).
    pub sec: i32,
    /// Nanoseconds within the second, `< 1e9`.
    pub nanosec: u32,
}

impl Time {
    /// From nanoseconds since the epoch (saturating at `i32::MAX` seconds, the year 2038).
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: i32::try_from(ns / 1_000_000_000).unwrap_or(i32::MAX),
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    /// Nanoseconds since the epoch, `None` for a time before it.
    pub fn to_ns(self) -> Option<u64> {
        let sec = u64::try_from(self.sec).ok()?;
        Some(sec * 1_000_000_000 + u64::from(self.nanosec))
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// When the data was taken.
    pub stamp: Time,
    /// The frame the data is in.
    pub frame_id: String,
}

impl Header {
    /// A header at `time_ns` in `frame_id`.
    pub fn new(time_ns: u64, frame_id: &str) -> Self {
        Self {
            stamp: Time::from_ns(time_ns),
            frame_id: frame_id.to_owned(),
        }
    }
}

/// `std_msgs/msg/String`: text with no ROS type of its own (legacy lines, JSON diagnostics).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StringMsg {
    /// The text.
    pub data: String,
}

pub use crate::geometry::{Pose, Quaternion, Vector3};

/// `geometry_msgs/msg/Point`, metres: the same three numbers as [`Vector3`] on the wire.
pub type Point = Vector3;

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Time and frame.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

/// A row-major 6x6 covariance (x, y, z, roll, pitch, yaw), as `float64[36]`.
pub type Covariance = [f64; 36];

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Its covariance, m² and rad², row-major (x, y, z, roll, pitch, yaw).
    #[serde(with = "fixed36")]
    pub covariance: Covariance,
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        Self {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

/// `geometry_msgs/msg/PoseWithCovarianceStamped` (nav2's `/amcl_pose`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovarianceStamped {
    /// Time and frame.
    pub header: Header,
    /// The pose and its covariance.
    pub pose: PoseWithCovariance,
}

/// `geometry_msgs/msg/PoseArray`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseArray {
    /// Time and frame.
    pub header: Header,
    /// The poses.
    pub poses: Vec<Pose>,
}

/// `geometry_msgs/msg/Transform`: maps child-frame coordinates into the parent frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation, m.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Time and parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// `parent_from_child`.
    pub transform: Transform,
}

impl TransformStamped {
    /// A planar transform `parent -> child` at `time_ns`.
    pub fn planar(
        time_ns: u64,
        parent: &str,
        child: &str,
        x_m: f64,
        y_m: f64,
        yaw_rad: f64,
    ) -> Self {
        Self {
            header: Header::new(time_ns, parent),
            child_frame_id: child.to_owned(),
            transform: Transform {
                translation: Vector3 {
                    x: x_m,
                    y: y_m,
                    z: 0.0,
                },
                rotation: Quaternion::from_yaw(yaw_rad),
            },
        }
    }
}

/// `geometry_msgs/msg/Twist`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: Vector3,
    /// Angular velocity, rad/s.
    pub angular: Vector3,
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Its covariance, row-major.
    #[serde(with = "fixed36")]
    pub covariance: Covariance,
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        Self {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}

/// `sensor_msgs/msg/LaserScan`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LaserScan {
    /// Time of the first beam and the laser's frame.
    pub header: Header,
    /// Angle of the first beam, rad.
    pub angle_min: f32,
    /// Angle of the last beam, rad.
    pub angle_max: f32,
    /// Angle between beams, rad.
    pub angle_increment: f32,
    /// Time between beams, s.
    pub time_increment: f32,
    /// Time between scans, s.
    pub scan_time: f32,
    /// Shortest valid range, m.
    pub range_min: f32,
    /// Longest valid range, m.
    pub range_max: f32,
    /// Ranges, m (outside `range_min..=range_max`: no return).
    pub ranges: Vec<f32>,
    /// Intensities (empty when the device has none).
    pub intensities: Vec<f32>,
}

/// `nav_msgs/msg/Odometry`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Time and the pose's frame (`odom`).
    pub header: Header,
    /// The body frame (`base_link`), the frame of the twist.
    pub child_frame_id: String,
    /// The body's pose in `header.frame_id`.
    pub pose: PoseWithCovariance,
    /// Its velocity in `child_frame_id`.
    pub twist: TwistWithCovariance,
}

/// `nav_msgs/msg/MapMetaData`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MapMetaData {
    /// When the map was loaded.
    pub map_load_time: Time,
    /// Cell size, m.
    pub resolution: f32,
    /// Cells along x.
    pub width: u32,
    /// Cells along y.
    pub height: u32,
    /// The pose of cell (0, 0)'s corner in the map frame.
    pub origin: Pose,
}

/// `nav_msgs/msg/OccupancyGrid`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGrid {
    /// Time and frame (`map`).
    pub header: Header,
    /// Size, resolution and origin.
    pub info: MapMetaData,
    /// Row-major from the origin corner: occupancy 0..=100, -1 unknown.
    pub data: Vec<i8>,
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

/// `nav2_msgs/msg/Particle`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Particle {
    /// The particle's pose.
    pub pose: Pose,
    /// Its normalised weight.
    pub weight: f64,
}

/// `nav2_msgs/msg/ParticleCloud` (nav2 AMCL's `/particle_cloud`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ParticleCloud {
    /// Time and frame (`map`).
    pub header: Header,
    /// The particles.
    pub particles: Vec<Particle>,
}

ros2_type!(Time, "builtin_interfaces/msg/Time", defs::TIME);
ros2_type!(Header, "std_msgs/msg/Header", defs::HEADER);
ros2_type!(StringMsg, "std_msgs/msg/String", defs::STRING);
ros2_type!(Vector3, "geometry_msgs/msg/Vector3", defs::VECTOR3);
ros2_type!(Quaternion, "geometry_msgs/msg/Quaternion", defs::QUATERNION);
ros2_type!(Pose, "geometry_msgs/msg/Pose", defs::POSE);
ros2_type!(
    PoseStamped,
    "geometry_msgs/msg/PoseStamped",
    defs::POSE_STAMPED
);
ros2_type!(
    PoseWithCovariance,
    "geometry_msgs/msg/PoseWithCovariance",
    defs::POSE_WITH_COVARIANCE
);
ros2_type!(
    PoseWithCovarianceStamped,
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    defs::POSE_WITH_COVARIANCE_STAMPED
);
ros2_type!(PoseArray, "geometry_msgs/msg/PoseArray", defs::POSE_ARRAY);
ros2_type!(Transform, "geometry_msgs/msg/Transform", defs::TRANSFORM);
ros2_type!(
    TransformStamped,
    "geometry_msgs/msg/TransformStamped",
    defs::TRANSFORM_STAMPED
);
ros2_type!(Twist, "geometry_msgs/msg/Twist", defs::TWIST);
ros2_type!(
    TwistWithCovariance,
    "geometry_msgs/msg/TwistWithCovariance",
    defs::TWIST_WITH_COVARIANCE
);
ros2_type!(LaserScan, "sensor_msgs/msg/LaserScan", defs::LASER_SCAN);
ros2_type!(Odometry, "nav_msgs/msg/Odometry", defs::ODOMETRY);
ros2_type!(MapMetaData, "nav_msgs/msg/MapMetaData", defs::MAP_META_DATA);
ros2_type!(
    OccupancyGrid,
    "nav_msgs/msg/OccupancyGrid",
    defs::OCCUPANCY_GRID
);
ros2_type!(TfMessage, "tf2_msgs/msg/TFMessage", defs::TF_MESSAGE);
ros2_type!(Particle, "nav2_msgs/msg/Particle", defs::PARTICLE);
ros2_type!(
    ParticleCloud,
    "nav2_msgs/msg/ParticleCloud",
    defs::PARTICLE_CLOUD
);

/// `float64[36]` as a fixed-length CDR array (no length prefix): serde derives arrays only
/// up to 32 elements, and a tuple is what CDR writes without a count.
mod fixed36 {
    use serde::de::{Error, SeqAccess, Visitor};
    use serde::ser::SerializeTuple;
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(values: &[f64; 36], serializer: S) -> Result<S::Ok, S::Error> {
        let mut tuple = serializer.serialize_tuple(36)?;
        for value in values {
            tuple.serialize_element(value)?;
        }
        tuple.end()
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<[f64; 36], D::Error> {
        struct Fixed;
        impl<'de> Visitor<'de> for Fixed {
            type Value = [f64; 36];
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("36 float64 values")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[f64; 36], A::Error> {
                let mut values = [0.0; 36];
                for (i, value) in values.iter_mut().enumerate() {
                    *value = seq
                        .next_element()?
                        .ok_or_else(|| A::Error::invalid_length(i, &self))?;
                }
                Ok(values)
            }
        }
        deserializer.deserialize_tuple(36, Fixed)
    }
}
