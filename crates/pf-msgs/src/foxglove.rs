//! Serde types for the Foxglove well-known schemas we write, in SI units.
//!
//! Field names and shapes follow Foxglove's published schemas: every field is present (the
//! official JSON Schemas require nearly all of them), time is `{sec, nsec}`, enums are integers
//! and bytes are base64 strings.

use serde::{Deserialize, Serialize};

use crate::Message;

/// `time`: seconds and nanoseconds since the epoch (here: since the start of the run).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Timestamp {
    /// Whole seconds.
    pub sec: u32,
    /// Nanoseconds within the second, `< 1e9`.
    pub nsec: u32,
}

impl Timestamp {
    /// From nanoseconds since the epoch.
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000) as u32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }

    /// Nanoseconds since the epoch.
    pub fn to_ns(self) -> u64 {
        u64::from(self.sec) * 1_000_000_000 + u64::from(self.nsec)
    }
}

/// `foxglove.Vector2`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector2 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
}

pub use crate::geometry::{Pose, Quaternion, Vector3};

/// `foxglove.PoseInFrame`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseInFrame {
    /// Time of the pose.
    pub timestamp: Timestamp,
    /// The frame the pose is in (e.g. `map`).
    pub frame_id: String,
    /// The pose.
    pub pose: Pose,
}

impl PoseInFrame {
    /// A planar pose (z 0, rotation about z by `yaw_rad`) at `time_ns` in `frame_id`, metres.
    pub fn planar(time_ns: u64, frame_id: &str, x_m: f64, y_m: f64, yaw_rad: f64) -> Self {
        Self {
            timestamp: Timestamp::from_ns(time_ns),
            frame_id: frame_id.to_owned(),
            pose: Pose::planar(x_m, y_m, yaw_rad),
        }
    }
}

impl Message for PoseInFrame {
    const SCHEMA_NAME: &'static str = "foxglove.PoseInFrame";
}

/// `foxglove.LaserScan`: ranges in metres at equal steps from `start_angle` to `end_angle`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LaserScan {
    /// Time of the scan.
    pub timestamp: Timestamp,
    /// Frame of the laser (`laser`).
    pub frame_id: String,
    /// Origin of the scan in that frame.
    pub pose: Pose,
    /// Angle of the first beam, rad.
    pub start_angle: f64,
    /// Angle of the last beam, rad.
    pub end_angle: f64,
    /// Ranges, m, first to last beam.
    pub ranges: Vec<f64>,
    /// Intensities (empty: the logs have none).
    pub intensities: Vec<f64>,
}

impl Message for LaserScan {
    const SCHEMA_NAME: &'static str = "foxglove.LaserScan";
}

/// `foxglove.NumericType`, serialised as its integer value.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(into = "u8", try_from = "u8")]
pub enum NumericType {
    /// `uint8`.
    Uint8 = 1,
    /// `int8`.
    Int8 = 2,
    /// `uint16`.
    Uint16 = 3,
    /// `int16`.
    Int16 = 4,
    /// `uint32`.
    Uint32 = 5,
    /// `int32`.
    Int32 = 6,
    /// `float32`.
    Float32 = 7,
    /// `float64`.
    Float64 = 8,
}

impl NumericType {
    /// Size of one value in bytes.
    pub fn size(self) -> usize {
        match self {
            Self::Uint8 | Self::Int8 => 1,
            Self::Uint16 | Self::Int16 => 2,
            Self::Uint32 | Self::Int32 | Self::Float32 => 4,
            Self::Float64 => 8,
        }
    }
}

impl From<NumericType> for u8 {
    fn from(t: NumericType) -> u8 {
        t as u8
    }
}

impl TryFrom<u8> for NumericType {
    type Error = String;
    fn try_from(v: u8) -> Result<Self, String> {
        Ok(match v {
            1 => Self::Uint8,
            2 => Self::Int8,
            3 => Self::Uint16,
            4 => Self::Int16,
            5 => Self::Uint32,
            6 => Self::Int32,
            7 => Self::Float32,
            8 => Self::Float64,
            other => return Err(format!("unknown foxglove.NumericType {other}")),
        })
    }
}

/// `foxglove.PackedElementField`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PackedElementField {
    /// Field name (e.g. `x`).
    pub name: String,
    /// Byte offset within an element.
    pub offset: u32,
    /// Type of the value.
    #[serde(rename = "type")]
    pub numeric_type: NumericType,
}

/// `foxglove.Grid`: row-major cells, row 0 at the grid pose's origin (lowest y).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    /// Time of the grid.
    pub timestamp: Timestamp,
    /// Frame of the grid (`map`).
    pub frame_id: String,
    /// Origin of cell (0, 0) in that frame.
    pub pose: Pose,
    /// Cells per row.
    pub column_count: u32,
    /// Size of a cell, m.
    pub cell_size: Vector2,
    /// Bytes per row.
    pub row_stride: u32,
    /// Bytes per cell.
    pub cell_stride: u32,
    /// The fields of a cell.
    pub fields: Vec<PackedElementField>,
    /// The cells, row-major (base64 in the JSON).
    #[serde(with = "base64_bytes")]
    pub data: Vec<u8>,
}

impl Message for Grid {
    const SCHEMA_NAME: &'static str = "foxglove.Grid";
}

/// `foxglove.PointCloud`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointCloud {
    /// Time of the cloud.
    pub timestamp: Timestamp,
    /// Frame of the points.
    pub frame_id: String,
    /// Origin of the points in that frame.
    pub pose: Pose,
    /// Bytes per point.
    pub point_stride: u32,
    /// The fields of a point.
    pub fields: Vec<PackedElementField>,
    /// The points (base64 in the JSON).
    #[serde(with = "base64_bytes")]
    pub data: Vec<u8>,
}

impl Message for PointCloud {
    const SCHEMA_NAME: &'static str = "foxglove.PointCloud";
}

impl PointCloud {
    /// A cloud of float32 fields packed in the given order (e.g. `["x", "y", "z", "yaw"]`),
    /// one row of values per point. Rows shorter or longer than `names` are an error.
    pub fn from_f32_rows<'a>(
        time_ns: u64,
        frame_id: &str,
        names: &[&str],
        rows: impl IntoIterator<Item = &'a [f32]>,
    ) -> crate::Result<Self> {
        let mut data = Vec::new();
        for row in rows {
            if row.len() != names.len() {
                return Err(crate::Error::Invalid {
                    what: format!("point has {} values for {} fields", row.len(), names.len()),
                });
            }
            for v in row {
                data.extend_from_slice(&v.to_le_bytes());
            }
        }
        let fields = names
            .iter()
            .enumerate()
            .map(|(i, n)| PackedElementField {
                name: (*n).to_owned(),
                offset: (4 * i) as u32,
                numeric_type: NumericType::Float32,
            })
            .collect();
        Ok(Self {
            timestamp: Timestamp::from_ns(time_ns),
            frame_id: frame_id.to_owned(),
            pose: Pose::default(),
            point_stride: (4 * names.len()) as u32,
            fields,
            data,
        })
    }
}

/// `foxglove.FrameTransform`: where the child frame sits in the parent frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameTransform {
    /// Time of the transform.
    pub timestamp: Timestamp,
    /// Parent frame (e.g. `map`).
    pub parent_frame_id: String,
    /// Child frame (e.g. `odom`).
    pub child_frame_id: String,
    /// Translation of the child's origin in the parent, m.
    pub translation: Vector3,
    /// Rotation of the child in the parent.
    pub rotation: Quaternion,
}

impl FrameTransform {
    /// A planar transform: the child's origin at (x, y) in the parent, rotated by `yaw_rad`.
    pub fn planar(
        time_ns: u64,
        parent: &str,
        child: &str,
        x_m: f64,
        y_m: f64,
        yaw_rad: f64,
    ) -> Self {
        Self {
            timestamp: Timestamp::from_ns(time_ns),
            parent_frame_id: parent.to_owned(),
            child_frame_id: child.to_owned(),
            translation: Vector3 {
                x: x_m,
                y: y_m,
                z: 0.0,
            },
            rotation: Quaternion::from_yaw(yaw_rad),
        }
    }
}

/// `foxglove.FrameTransforms`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameTransforms {
    /// The transforms, all at their own timestamps.
    pub transforms: Vec<FrameTransform>,
}

impl Message for FrameTransforms {
    const SCHEMA_NAME: &'static str = "foxglove.FrameTransforms";
}

mod base64_bytes {
    use base64::Engine;
    use base64::engine::general_purpose::STANDARD;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(bytes: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&STANDARD.encode(bytes))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        let text = String::deserialize(d)?;
        STANDARD
            .decode(text.as_bytes())
            .map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_round_trips_through_the_quaternion() {
        for yaw in [-3.1, -1.0, 0.0, 0.5, 3.1] {
            assert!((Quaternion::from_yaw(yaw).yaw() - yaw).abs() < 1e-12);
        }
    }

    #[test]
    fn timestamps_split_into_sec_and_nsec() {
        let t = Timestamp::from_ns(134_998_162_000);
        assert_eq!((t.sec, t.nsec), (134, 998_162_000));
        assert_eq!(t.to_ns(), 134_998_162_000);
    }

    #[test]
    fn enums_are_integers_and_bytes_base64() {
        let cloud = PointCloud::from_f32_rows(0, "map", &["x"], [&[1.0f32][..]]).unwrap();
        let json = serde_json::to_value(&cloud).unwrap();
        assert_eq!(json["fields"][0]["type"], 7);
        assert_eq!(json["data"], "AACAPw==");
        let back: PointCloud = serde_json::from_value(json).unwrap();
        assert_eq!(back, cloud);
    }
}
