//! Odometry bookkeeping between filter steps, and the REP-105 `map -> odom` transform.

use pf_core::Pose2;

/// The last odometry pose, deciding when a motion update is due.
#[derive(Debug, Clone, Default)]
pub struct OdometryTracker {
    last: Option<Pose2>,
    poses: u64,
    moves: u64,
}

impl OdometryTracker {
    /// Records a new odometry pose. Returns `(previous, now)` when a motion update is due:
    /// there was a previous pose and this one differs from it. An unchanged pose (the robot
    /// stood still) gives no motion update, on purpose: sampling a zero motion would only
    /// jitter particles by the noise floor of the motion model.
    pub fn advance(&mut self, pose: Pose2) -> Option<(Pose2, Pose2)> {
        self.poses += 1;
        let previous = self.last.replace(pose)?;
        if previous == pose {
            return None;
        }
        self.moves += 1;
        Some((previous, pose))
    }

    /// The latest odometry pose.
    pub fn latest(&self) -> Option<Pose2> {
        self.last
    }

    /// Odometry poses seen.
    pub fn poses(&self) -> u64 {
        self.poses
    }

    /// Motion updates issued.
    pub fn moves(&self) -> u64 {
        self.moves
    }
}

/// REP-105: the localizer publishes `map -> odom` such that
/// `map_from_base = map_from_odom * odom_from_base`, i.e.
/// `map_from_odom = map_from_base * inverse(odom_from_base)`.
pub fn map_from_odom(map_from_base: Pose2, odom_from_base: Pose2) -> Pose2 {
    map_from_base.compose(&odom_from_base.inverse())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Pose2, b: Pose2) -> bool {
        (a.x_cm - b.x_cm).abs() < 1e-9
            && (a.y_cm - b.y_cm).abs() < 1e-9
            && pf_core::angle_diff(a.theta_rad, b.theta_rad).abs() < 1e-12
    }

    #[test]
    fn map_from_odom_recovers_the_estimate() {
        let map_from_base = Pose2::new(4000.0, 4100.0, 2.5);
        let odom_from_base = Pose2::new(-94.2, -139.9, -1.34);
        let m_o = map_from_odom(map_from_base, odom_from_base);
        assert!(close(m_o.compose(&odom_from_base), map_from_base));
    }

    #[test]
    fn a_still_robot_gets_no_motion_update() {
        let mut t = OdometryTracker::default();
        let a = Pose2::new(1.0, 2.0, 0.1);
        assert_eq!(t.advance(a), None);
        assert_eq!(t.advance(a), None);
        let b = Pose2::new(1.5, 2.0, 0.1);
        assert_eq!(t.advance(b), Some((a, b)));
        assert_eq!((t.poses(), t.moves()), (3, 1));
        assert_eq!(t.latest(), Some(b));
    }
}
