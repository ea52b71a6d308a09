//! Odometry bookkeeping between filter steps, and the REP-105 `map -> odom` transform.

use pf_core::Pose2;

/// The odometry poses seen, deciding when a motion update is due.
///
/// Motion is composed between sensor updates, as nav2's AMCL and Beluga do: odometry poses
/// are only recorded as they arrive ([`OdometryTracker::advance`]), and before each scan the
/// filter moves its particles once, by the odometry from the pose it last moved them to up to
/// the latest ([`OdometryTracker::due`]; Table 5.6 on that composed `prev -> now`). robotdata1
/// has about three odometry poses per scan, so this samples the motion model a third as often.
/// Nothing is published per odometry message, so the outputs are still written per scan,
/// with all the motion up to that scan applied.
#[derive(Debug, Clone, Default)]
pub struct OdometryTracker {
    /// The latest odometry pose.
    last: Option<Pose2>,
    /// The odometry pose the particles were last moved to.
    applied: Option<Pose2>,
    poses: u64,
    moves: u64,
}

impl OdometryTracker {
    /// Records a new odometry pose.
    pub fn advance(&mut self, pose: Pose2) {
        self.poses += 1;
        self.last = Some(pose);
        self.applied.get_or_insert(pose);
    }

    /// The motion update due before a scan: `(previous, now)` from the pose the particles were
    /// last moved to up to the latest pose, if they differ (the pair is then consumed). An
    /// unchanged pose (the robot stood still) gives no motion update, on purpose: sampling a
    /// zero motion would only jitter particles by the noise floor of the motion model.
    pub fn due(&mut self) -> Option<(Pose2, Pose2)> {
        let now = self.last?;
        let previous = self.applied.replace(now)?;
        if previous == now {
            return None;
        }
        self.moves += 1;
        Some((previous, now))
    }

    /// The latest odometry pose.
    pub fn latest(&self) -> Option<Pose2> {
        self.last
    }

    /// Odometry poses seen.
    pub fn poses(&self) -> u64 {
        self.poses
    }

    /// Motion updates issued (at most one per scan).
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
        assert_eq!(t.due(), None);
        let a = Pose2::new(1.0, 2.0, 0.1);
        t.advance(a);
        assert_eq!(t.due(), None);
        t.advance(a);
        assert_eq!(t.due(), None);
        let b = Pose2::new(1.5, 2.0, 0.1);
        t.advance(b);
        assert_eq!(t.due(), Some((a, b)));
        assert_eq!(t.due(), None, "consumed");
        assert_eq!((t.poses(), t.moves()), (3, 1));
        assert_eq!(t.latest(), Some(b));
    }

    #[test]
    fn odometry_between_scans_is_composed_into_one_motion_update() {
        let mut t = OdometryTracker::default();
        let poses = [
            Pose2::new(0.0, 0.0, 0.0),
            Pose2::new(5.0, 0.0, 0.1),
            Pose2::new(9.0, 1.0, 0.2),
        ];
        poses.iter().for_each(|&p| t.advance(p));
        assert_eq!(t.due(), Some((poses[0], poses[2])));
        // Away and back again between two scans: no net motion, no update.
        t.advance(poses[0]);
        t.advance(poses[2]);
        assert_eq!(t.due(), None, "ended where the particles already are");
        assert_eq!((t.poses(), t.moves()), (5, 1));
    }
}
