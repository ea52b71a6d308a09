//! 2D poses and angle helpers (cm, rad).

use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

/// A planar pose in the map (or odometry) frame: position in cm, heading in
/// rad, counter-clockwise from the +x axis.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose2 {
    /// x position, cm.
    pub x_cm: f64,
    /// y position, cm.
    pub y_cm: f64,
    /// Heading, rad (not necessarily normalised).
    pub theta_rad: f64,
}

impl Pose2 {
    /// A pose from its parts.
    pub const fn new(x_cm: f64, y_cm: f64, theta_rad: f64) -> Self {
        Self {
            x_cm,
            y_cm,
            theta_rad,
        }
    }

    /// Pose of a laser mounted `offset_cm` ahead of this robot pose:
    /// `(x + offset cos th, y + offset sin th, th)`.
    pub fn laser_pose(&self, offset_cm: f64) -> Pose2 {
        let (s, c) = self.theta_rad.sin_cos();
        Pose2::new(
            self.x_cm + offset_cm * c,
            self.y_cm + offset_cm * s,
            self.theta_rad,
        )
    }
}

/// Wraps an angle to `(-pi, pi]`.
pub fn normalize_angle(a: f64) -> f64 {
    if a > -PI && a <= PI {
        return a;
    }
    let r = (a + PI).rem_euclid(TAU) - PI;
    // rem_euclid maps onto [-pi, pi); move -pi to +pi so the range is (-pi, pi].
    if r <= -PI { r + TAU } else { r }
}

/// Smallest signed difference `a - b`, in `(-pi, pi]`.
pub fn angle_diff(a: f64, b: f64) -> f64 {
    normalize_angle(a - b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalize_angle_range() {
        for k in -20..=20 {
            let a = k as f64 * 0.7;
            let n = normalize_angle(a);
            assert!(n > -PI && n <= PI, "{a} -> {n}");
            assert!(((a - n) / TAU - ((a - n) / TAU).round()).abs() < 1e-12);
        }
        assert_eq!(normalize_angle(-PI), PI);
        assert_eq!(normalize_angle(PI), PI);
        assert_eq!(normalize_angle(0.0), 0.0);
    }

    #[test]
    fn laser_pose_is_ahead() {
        let p = Pose2::new(100.0, 50.0, PI / 2.0).laser_pose(25.0);
        assert!((p.x_cm - 100.0).abs() < 1e-12);
        assert!((p.y_cm - 75.0).abs() < 1e-12);
    }

    #[test]
    fn angle_diff_wraps() {
        assert!((angle_diff(PI - 0.1, -PI + 0.1) + 0.2).abs() < 1e-12);
    }
}
