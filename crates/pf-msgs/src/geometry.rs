//! The geometry both wire profiles share: a vector, a quaternion and a pose, one set of
//! plain structs. The Foxglove JSON schemas (`foxglove.Vector3`, `foxglove.Quaternion`,
//! `foxglove.Pose`) and the ROS 2 messages (`geometry_msgs/msg/Vector3`, `Point`,
//! `Quaternion`, `Pose`) have the same fields in the same order, so one serde derive gives
//! both wires: serde_json writes the fields by name, CDR writes them by position. Re-exported
//! as [`crate::foxglove`]'s and [`crate::ros2::types`]' structs.

use serde::{Deserialize, Serialize};

/// `foxglove.Vector3`, and `geometry_msgs/msg/Vector3` (and `Point`) in ROS 2.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `foxglove.Quaternion` and `geometry_msgs/msg/Quaternion` (unit, `w` last).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w (the scalar part).
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Quaternion {
    /// No rotation.
    pub const IDENTITY: Self = Self {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    /// A rotation of `yaw_rad` about +z.
    pub fn from_yaw(yaw_rad: f64) -> Self {
        let (s, c) = (0.5 * yaw_rad).sin_cos();
        Self {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }

    /// The rotation about +z (exact for planar rotations, the z-yaw of any other).
    pub fn yaw(&self) -> f64 {
        (2.0 * (self.w * self.z + self.x * self.y))
            .atan2(1.0 - 2.0 * (self.y * self.y + self.z * self.z))
    }
}

/// `foxglove.Pose` and `geometry_msgs/msg/Pose`: a position and an orientation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position, m.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Pose {
    /// A pose in the x-y plane.
    pub fn planar(x_m: f64, y_m: f64, yaw_rad: f64) -> Self {
        Self {
            position: Vector3 {
                x: x_m,
                y: y_m,
                z: 0.0,
            },
            orientation: Quaternion::from_yaw(yaw_rad),
        }
    }
}
