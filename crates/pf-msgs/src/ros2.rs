//! The ROS 2 wire profile: CDR messages (`message_encoding = "cdr"`) described by `ros2msg`
//! schemas, as `ros2 bag record -s mcap` writes them.
//!
//! [`types`] holds serde structs of the standard messages we read and write, each a
//! [`Ros2Message`] with its ROS type name and its full schema text. [`encode`] and [`decode`]
//! turn them into CDR bytes and back (little-endian CDR with the 4-byte encapsulation header,
//! through the `cdr-encoding` crate); [`McapWriter::write_ros2`] writes them with the profile's
//! channel metadata (`offered_qos_profiles`, transient-local for latched topics such as `/map`).
//!
//! ```
//! use pf_msgs::ros2::{self, types::{Header, PoseStamped, Pose}};
//! # fn main() -> pf_msgs::Result<()> {
//! let pose = PoseStamped { header: Header::new(1_500_000_000, "map"), pose: Pose::planar(1.0, 2.0, 0.5) };
//! let bytes = ros2::encode(&pose)?;
//! let back: PoseStamped = ros2::decode(&bytes, "/goal", 0)?;
//! assert_eq!(back, pose);
//! # Ok(()) }
//! ```

pub mod convert;
pub mod defs;
pub mod types;

use std::collections::BTreeMap;

use byteorder::LittleEndian;
use serde::{Serialize, de::DeserializeOwned};

use crate::{Error, McapWriter, RawMessage, Result};

/// The message encoding of ROS 2 channels.
pub const MESSAGE_ENCODING: &str = "cdr";
/// The schema encoding of ROS 2 schemas.
pub const SCHEMA_ENCODING: &str = "ros2msg";
/// The MCAP header profile of a file whose channels are all ROS 2.
pub const PROFILE: &str = "ros2";
/// The channel metadata key rosbag2 stores the publisher's QoS under.
pub const QOS_METADATA_KEY: &str = "offered_qos_profiles";

/// CDR encapsulation header: plain CDR, little-endian (`CDR_LE`), no options.
const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// CDR encapsulation header: plain CDR, big-endian (`CDR_BE`).
const CDR_BE_HEADER: [u8; 2] = [0x00, 0x00];

/// A ROS 2 message type: its serde struct, type name and `.msg` definition.
pub trait Ros2Message: Serialize + DeserializeOwned {
    /// The type name as MCAP schemas carry it, e.g. `sensor_msgs/msg/LaserScan`.
    const TYPE_NAME: &'static str;

    /// The type's `.msg` definition and its dependencies.
    fn definition() -> &'static defs::MsgDef;

    /// The full `ros2msg` schema text (dependencies after `===` + `MSG:` lines).
    fn schema_text() -> String {
        Self::definition().full_text()
    }
}

/// Encodes `message` as CDR (little-endian, with the encapsulation header).
pub fn encode<M: Ros2Message>(message: &M) -> Result<Vec<u8>> {
    let mut bytes = Vec::with_capacity(256);
    bytes.extend_from_slice(&CDR_LE_HEADER);
    cdr_encoding::to_writer::<M, LittleEndian, _>(&mut bytes, message).map_err(|e| {
        Error::Ros2Encode {
            type_name: M::TYPE_NAME,
            reason: e.to_string(),
        }
    })?;
    Ok(bytes)
}

/// Decodes CDR `bytes` (encapsulation header first; either byte order) as `M`. `topic` and
/// `message_index` only name the message in the error.
pub fn decode<M: Ros2Message>(bytes: &[u8], topic: &str, message_index: u64) -> Result<M> {
    let fail = |reason: String| Error::Ros2Decode {
        topic: topic.to_owned(),
        message_index,
        type_name: M::TYPE_NAME,
        reason,
    };
    if bytes.len() < 4 {
        return Err(fail(format!(
            "{} bytes: shorter than the 4-byte CDR encapsulation header",
            bytes.len()
        )));
    }
    let (header, body) = bytes.split_at(4);
    let decoded = if header[..2] == CDR_LE_HEADER[..2] {
        cdr_encoding::from_bytes::<M, LittleEndian>(body)
    } else if header[..2] == CDR_BE_HEADER {
        cdr_encoding::from_bytes::<M, byteorder::BigEndian>(body)
    } else {
        return Err(fail(format!(
            "encapsulation header {:02x} {:02x} is not plain CDR (00 01 little-endian or 00 00 \
             big-endian); XCDR2 is not supported",
            header[0], header[1]
        )));
    };
    let (message, used) = decoded.map_err(|e| fail(e.to_string()))?;
    // What follows the message may only be final padding to a 4-byte boundary.
    let rest = &body[used..];
    if rest.len() >= 4 || rest.iter().any(|&b| b != 0) {
        return Err(fail(format!(
            "{} bytes left over after the message (of {}): not this type?",
            rest.len(),
            bytes.len()
        )));
    }
    Ok(message)
}

impl RawMessage {
    /// Decodes a CDR message as `M`; `message_index` (the caller's count) names it in errors.
    /// Refuses a channel that is not CDR or whose schema is another type.
    pub fn decode_ros2<M: Ros2Message>(&self, message_index: u64) -> Result<M> {
        let c = &self.channel;
        if c.message_encoding != MESSAGE_ENCODING || c.schema_name != M::TYPE_NAME {
            return Err(Error::Ros2Decode {
                topic: c.topic.clone(),
                message_index,
                type_name: M::TYPE_NAME,
                reason: format!(
                    "the channel is {:?} encoded {:?}",
                    c.schema_name, c.message_encoding
                ),
            });
        }
        decode(&self.data, &c.topic, message_index)
    }
}

/// Durability of a topic's publisher, as `ros2 bag play` re-offers it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Durability {
    /// Late subscribers get nothing old (sensor streams).
    Volatile,
    /// Late subscribers get the last message (latched: `/map`, `/tf_static`).
    TransientLocal,
}

/// The `offered_qos_profiles` YAML rosbag2 (jazzy) stores for a reliable keep-last
/// publisher, infinite deadline, lifespan and lease as rosbag2 prints them.
pub fn offered_qos_yaml(durability: Durability) -> String {
    let (durability, depth) = match durability {
        Durability::Volatile => ("volatile", 10),
        Durability::TransientLocal => ("transient_local", 1),
    };
    let infinite = "\n    sec: 9223372036\n    nsec: 854775807";
    format!(
        "- history: keep_last\n  depth: {depth}\n  reliability: reliable\n  durability: \
         {durability}\n  deadline:{infinite}\n  lifespan:{infinite}\n  liveliness: automatic\n  \
         liveliness_lease_duration:{infinite}\n  avoid_ros_namespace_conventions: false"
    )
}

/// The channel metadata of a ROS 2 topic with `durability`, as rosbag2 records it (the
/// [`QOS_METADATA_KEY`] entry), for every writer of ROS 2 channels (the file, the live view).
pub fn channel_metadata(durability: Durability) -> BTreeMap<String, String> {
    BTreeMap::from([(QOS_METADATA_KEY.to_owned(), offered_qos_yaml(durability))])
}

impl McapWriter {
    /// Writes one ROS 2 message on `topic` (log and publish time `time_ns`) with a volatile
    /// QoS profile in the channel metadata.
    pub fn write_ros2<M: Ros2Message>(
        &mut self,
        topic: &str,
        time_ns: u64,
        message: &M,
    ) -> Result<()> {
        self.write_ros2_with(topic, time_ns, message, Durability::Volatile)
    }

    /// [`McapWriter::write_ros2`] with the topic's durability: transient-local for latched
    /// topics (`/map`, `/tf_static`). The first message on a topic fixes its channel.
    pub fn write_ros2_with<M: Ros2Message>(
        &mut self,
        topic: &str,
        time_ns: u64,
        message: &M,
        durability: Durability,
    ) -> Result<()> {
        let bytes = Ros2Bytes::encode(message, durability)?;
        self.write_encoded(&bytes.at(topic, time_ns))
    }
}

/// A ROS 2 message CDR-encoded once ([`encode`]), with its schema and its channel's QoS
/// metadata ([`channel_metadata`]), for every writer of it (the file, the live view).
#[derive(Clone, Debug)]
pub struct Ros2Bytes {
    type_name: &'static str,
    schema: String,
    metadata: BTreeMap<String, String>,
    data: Vec<u8>,
}

impl Ros2Bytes {
    /// Encodes `message` for a topic of `durability`.
    pub fn encode<M: Ros2Message>(message: &M, durability: Durability) -> Result<Self> {
        Ok(Self {
            type_name: M::TYPE_NAME,
            schema: M::schema_text(),
            metadata: channel_metadata(durability),
            data: encode(message)?,
        })
    }

    /// The message on `topic` at `time_ns` (log and publish time).
    pub fn at<'a>(&'a self, topic: &'a str, time_ns: u64) -> crate::Encoded<'a> {
        crate::Encoded {
            topic,
            schema_name: self.type_name,
            schema_encoding: SCHEMA_ENCODING,
            schema: self.schema.as_bytes(),
            message_encoding: MESSAGE_ENCODING,
            metadata: &self.metadata,
            log_time_ns: time_ns,
            publish_time_ns: time_ns,
            data: &self.data,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::types::*;
    use super::*;

    fn round_trip<M: Ros2Message + PartialEq + std::fmt::Debug>(message: M) {
        let bytes = encode(&message).expect("encodes");
        let back: M = decode(&bytes, "/t", 3).expect("decodes");
        assert_eq!(back, message);
    }

    fn scan(beams: usize) -> LaserScan {
        LaserScan {
            header: Header::new(1_234_567_890_123, "laser"),
            angle_min: -std::f32::consts::FRAC_PI_2,
            angle_max: std::f32::consts::FRAC_PI_2,
            angle_increment: std::f32::consts::PI / (beams as f32 - 1.0),
            time_increment: 0.0,
            scan_time: 0.2,
            range_min: 0.01,
            range_max: 50.0,
            ranges: (0..beams).map(|i| i as f32 * 0.25).collect(),
            intensities: Vec::new(),
        }
    }

    #[test]
    fn every_type_round_trips() {
        round_trip(scan(360));
        round_trip(StringMsg {
            data: "L 1 2 3".into(),
        });
        let mut pose = PoseWithCovarianceStamped {
            header: Header::new(7, "map"),
            ..Default::default()
        };
        pose.pose.pose = Pose::planar(1.0, -2.0, 0.3);
        pose.pose.covariance[0] = 0.25;
        pose.pose.covariance[35] = 0.01;
        round_trip(pose);
        round_trip(Odometry {
            header: Header::new(9, "odom"),
            child_frame_id: "base_link".into(),
            pose: PoseWithCovariance {
                pose: Pose::planar(3.0, 4.0, -1.0),
                covariance: [0.5; 36],
            },
            twist: TwistWithCovariance::default(),
        });
        round_trip(TfMessage {
            transforms: vec![
                TransformStamped::planar(5, "odom", "base_link", 1.0, 2.0, 0.1),
                TransformStamped::planar(5, "map", "odom", 0.0, 0.0, 0.0),
            ],
        });
        round_trip(OccupancyGrid {
            header: Header::new(0, "map"),
            info: MapMetaData {
                resolution: 0.1,
                width: 3,
                height: 2,
                origin: Pose::planar(-1.0, -2.0, 0.0),
                ..Default::default()
            },
            data: vec![0, 100, -1, 50, 0, 0],
        });
        round_trip(PoseArray {
            header: Header::new(1, "map"),
            poses: vec![Pose::planar(1.0, 2.0, 3.0); 3],
        });
        round_trip(ParticleCloud {
            header: Header::new(1, "map"),
            particles: vec![
                Particle {
                    pose: Pose::planar(1.0, 2.0, 3.0),
                    weight: 0.5,
                };
                2
            ],
        });
        round_trip(PoseStamped {
            header: Header::new(2, "map"),
            pose: Pose::planar(0.5, 0.5, 0.5),
        });
    }

    /// The bytes of a small message, worked out by hand from the CDR rules: alignment counts
    /// from the end of the encapsulation header.
    #[test]
    fn pose_stamped_bytes_are_plain_cdr() {
        let message = PoseStamped {
            header: Header {
                stamp: Time { sec: 1, nanosec: 2 },
                frame_id: "map".into(),
            },
            pose: Pose::default(),
        };
        let bytes = encode(&message).expect("encodes");
        let mut expected = vec![0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 4, 0, 0, 0];
        expected.extend_from_slice(b"map\0");
        // Offset 16 after the header: already 8-aligned, so no padding before the f64s.
        for v in [0.0f64, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0] {
            expected.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(bytes, expected);
    }

    #[test]
    fn big_endian_decodes_too() {
        let message = StringMsg { data: "ab".into() };
        let bytes = [0u8, 0, 0, 0, 0, 0, 0, 3, b'a', b'b', 0];
        assert_eq!(
            decode::<StringMsg>(&bytes, "/t", 0).expect("decodes"),
            message
        );
    }

    #[test]
    fn errors_name_topic_index_and_type() {
        let bytes = encode(&scan(10)).expect("encodes");
        let error = decode::<LaserScan>(&bytes[..30], "/scan", 17).expect_err("truncated");
        let text = error.to_string();
        assert!(text.contains("/scan") && text.contains("17"), "{text}");
        assert!(text.contains("sensor_msgs/msg/LaserScan"), "{text}");
        let error = decode::<LaserScan>(&[0, 7, 0, 0, 1], "/scan", 0).expect_err("XCDR2");
        assert!(error.to_string().contains("not plain CDR"), "{error}");
        let pose = PoseStamped::default();
        let error =
            decode::<Header>(&encode(&pose).expect("encodes"), "/s", 0).expect_err("wrong type");
        assert!(error.to_string().contains("left over"), "{error}");
    }

    #[test]
    fn schema_text_lists_each_dependency_once_after_the_separator() {
        let text = Odometry::schema_text();
        assert!(text.starts_with("std_msgs/Header header\nstring child_frame_id\n"));
        for dep in [
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/PoseWithCovariance",
            "geometry_msgs/Pose",
            "geometry_msgs/Point",
            "geometry_msgs/Quaternion",
            "geometry_msgs/TwistWithCovariance",
            "geometry_msgs/Twist",
            "geometry_msgs/Vector3",
        ] {
            let line = format!("{}MSG: {dep}\n", defs::SEPARATOR);
            assert_eq!(text.matches(&line).count(), 1, "{dep} in\n{text}");
        }
        assert_eq!(text.matches("MSG: ").count(), 9);
        assert_eq!(StringMsg::schema_text(), "string data\n");
    }

    #[test]
    fn planar_quaternions_keep_their_yaw() {
        for yaw in [-3.0, -1.0, 0.0, 0.5, 3.1] {
            assert!((Quaternion::from_yaw(yaw).yaw() - yaw).abs() < 1e-12);
        }
        assert_eq!(Time::from_ns(1_500_000_001).to_ns(), Some(1_500_000_001));
    }
}
