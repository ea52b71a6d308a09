//! Planar poses in metres and the few operations the error metrics need. The SE(2) maths
//! and the angle convention are `pf_core::pose`'s ([`se2`]), shared with the filter's
//! centimetre `Pose2`: one implementation, two unit-named faces.

use pf_core::pose::{normalize_angle, se2};

use super::align::Rigid2;
use super::trajectory::StampedPose;

/// A pose in the plane: position (m) and heading (rad).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanarPose {
    /// x, m.
    pub x_m: f64,
    /// y, m.
    pub y_m: f64,
    /// Heading, rad.
    pub yaw_rad: f64,
}

impl PlanarPose {
    /// A pose from its parts.
    pub fn new(x_m: f64, y_m: f64, yaw_rad: f64) -> Self {
        Self { x_m, y_m, yaw_rad }
    }

    /// The planar part of a stamped pose (x, y and the yaw of its orientation).
    pub fn of(p: &StampedPose) -> Self {
        Self::new(p.x_m(), p.y_m(), p.yaw_rad())
    }

    /// The pose moved by `t` (position transformed, heading rotated).
    pub fn transformed(&self, t: &Rigid2) -> Self {
        let (x_m, y_m) = t.apply(self.x_m, self.y_m);
        Self::new(x_m, y_m, self.yaw_rad + t.rotation_rad)
    }

    /// `self^-1 * other`: where `other` sits in this pose's frame.
    pub fn between(&self, other: &Self) -> Self {
        let (x_m, y_m, yaw_rad) = se2::between(self.triple(), other.triple());
        Self::new(x_m, y_m, yaw_rad)
    }

    fn triple(&self) -> (f64, f64, f64) {
        (self.x_m, self.y_m, self.yaw_rad)
    }

    /// Euclidean distance, summed as `numpy.linalg.norm` sums it (not `hypot`), so that a
    /// travelled distance compared with a threshold rounds as evo's does.
    pub fn distance_m(&self, other: &Self) -> f64 {
        let (dx, dy) = (other.x_m - self.x_m, other.y_m - self.y_m);
        (dx * dx + dy * dy).sqrt()
    }
}

/// The absolute angle between two headings, degrees in `[0, 180]`: the rotation angle of
/// `R_a^T R_b`, as evo's `so3_log_angle` gives it.
pub fn angle_between_deg(a_rad: f64, b_rad: f64) -> f64 {
    normalize_angle(b_rad - a_rad).abs().to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn relative_pose_is_expressed_in_the_first_frame() {
        let a = PlanarPose::new(1.0, 1.0, PI / 2.0);
        let b = PlanarPose::new(1.0, 3.0, PI);
        let r = a.between(&b);
        assert!((r.x_m - 2.0).abs() < 1e-12 && r.y_m.abs() < 1e-12);
        assert!((r.yaw_rad - PI / 2.0).abs() < 1e-12);
    }

    #[test]
    fn angles_wrap_around() {
        assert!((angle_between_deg(3.1, -3.1) - (2.0 * PI - 6.2).to_degrees()).abs() < 1e-9);
        assert!((angle_between_deg(0.0, PI) - 180.0).abs() < 1e-9);
        assert_eq!(angle_between_deg(0.5, 0.5), 0.0);
    }
}
