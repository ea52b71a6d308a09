//! 2D poses and angle helpers (cm, rad): the one place for SE(2) maths.
//!
//! A [`Pose2`] read as a transform maps points of its own frame into its parent's:
//! `a.compose(&b)` is `a * b` (b expressed in a's frame, then a's frame in its parent),
//! [`Pose2::inverse`] undoes a transform and [`Pose2::relative_to`] is `a^-1 * b`, "where b
//! sits seen from a". The maths is unit-free: [`se2`] holds it on plain `(x, y, theta)`
//! triples so the metre-valued poses of the MCAP side (`pf_eval::planar::PlanarPose`) use
//! the very same code as these centimetre poses, without a lossy unit conversion.
//!
//! **Angles**: one convention, `(-pi, pi]`, by [`normalize_angle`]. It returns an angle that
//! is already in range unchanged (bit for bit) and otherwise reduces it with
//! `rem_euclid(2 pi)`; `-pi` maps to `+pi`. Every result angle of [`se2`] is normalised.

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

impl Pose2 {
    /// `self * other`: `other` (given in this pose's frame) in this pose's parent frame.
    pub fn compose(&self, other: &Pose2) -> Pose2 {
        let (x_cm, y_cm, theta_rad) = se2::compose(self.triple(), other.triple());
        Pose2::new(x_cm, y_cm, theta_rad)
    }

    /// The inverse transform: `p.compose(&p.inverse())` is the identity.
    pub fn inverse(&self) -> Pose2 {
        let (x_cm, y_cm, theta_rad) = se2::inverse(self.triple());
        Pose2::new(x_cm, y_cm, theta_rad)
    }

    /// `self^-1 * other`: where `other` sits in this pose's frame (the relative pose).
    pub fn relative_to(&self, other: &Pose2) -> Pose2 {
        let (x_cm, y_cm, theta_rad) = se2::between(self.triple(), other.triple());
        Pose2::new(x_cm, y_cm, theta_rad)
    }

    /// True if `other` is closer than `radius_cm` in position and `radius_rad` in heading
    /// (the hypotheses' test of two means being one place).
    pub fn is_within(&self, other: &Pose2, radius_cm: f64, radius_rad: f64) -> bool {
        (self.x_cm - other.x_cm).hypot(self.y_cm - other.y_cm) < radius_cm
            && angle_diff(self.theta_rad, other.theta_rad).abs() < radius_rad
    }

    fn triple(&self) -> (f64, f64, f64) {
        (self.x_cm, self.y_cm, self.theta_rad)
    }
}

/// SE(2) on `(x, y, theta_rad)` triples in any one length unit (both operands alike). The
/// result's angle is always [`normalize_angle`]d.
pub mod se2 {
    use super::normalize_angle;

    /// `a * b`.
    pub fn compose(a: (f64, f64, f64), b: (f64, f64, f64)) -> (f64, f64, f64) {
        let (s, c) = a.2.sin_cos();
        (
            a.0 + c * b.0 - s * b.1,
            a.1 + s * b.0 + c * b.1,
            normalize_angle(a.2 + b.2),
        )
    }

    /// `a^-1`.
    pub fn inverse(a: (f64, f64, f64)) -> (f64, f64, f64) {
        let (s, c) = a.2.sin_cos();
        (
            -(c * a.0 + s * a.1),
            -(-s * a.0 + c * a.1),
            normalize_angle(-a.2),
        )
    }

    /// `a^-1 * b`, computed directly (no intermediate inverse, so no extra rounding).
    pub fn between(a: (f64, f64, f64), b: (f64, f64, f64)) -> (f64, f64, f64) {
        let (s, c) = a.2.sin_cos();
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        (
            c * dx + s * dy,
            -s * dx + c * dy,
            normalize_angle(b.2 - a.2),
        )
    }
}

/// Wraps an angle to `(-pi, pi]` (the one convention; see the module docs).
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

    fn close(a: Pose2, b: Pose2) -> bool {
        (a.x_cm - b.x_cm).abs() < 1e-9
            && (a.y_cm - b.y_cm).abs() < 1e-9
            && angle_diff(a.theta_rad, b.theta_rad).abs() < 1e-12
    }

    #[test]
    fn compose_inverse_and_relative_agree() {
        let a = Pose2::new(4000.0, 4100.0, 2.5);
        let b = Pose2::new(-94.2, -139.9, -1.34);
        let identity = Pose2::new(0.0, 0.0, 0.0);
        assert!(close(a.compose(&a.inverse()), identity));
        assert!(close(a.inverse().compose(&a), identity));
        assert!(close(a.relative_to(&b), a.inverse().compose(&b)));
        assert!(close(a.compose(&a.relative_to(&b)), b));
        // A quarter turn then 1 m ahead is 1 m along +y.
        let p = Pose2::new(0.0, 0.0, PI / 2.0).compose(&Pose2::new(100.0, 0.0, 0.0));
        assert!(close(p, Pose2::new(0.0, 100.0, PI / 2.0)));
        assert_eq!(a.compose(&b).theta_rad, normalize_angle(2.5 - 1.34));
        assert_eq!(Pose2::new(0.0, 0.0, -PI).inverse().theta_rad, PI);
    }

    #[test]
    fn angle_diff_wraps() {
        assert!((angle_diff(PI - 0.1, -PI + 0.1) + 0.2).abs() < 1e-12);
    }
}
