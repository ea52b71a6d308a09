//! From robotlog records to MCAP messages and back: the unit conversions (cm -> m) and the
//! frames of the channel contract, in one place.

use pf_msgs::custom::{RawLaser, RawOdometry};
use pf_msgs::foxglove::{FrameTransform, FrameTransforms, LaserScan, Pose, PoseInFrame, Timestamp};
use pf_msgs::frames;
use robotlog::{LASER_BEAMS, Laser, Odometry, Record};
use std::f64::consts::FRAC_PI_2;

/// Bearing of the first beam (rightmost), radians.
pub const SCAN_START_ANGLE_RAD: f64 = -FRAC_PI_2;
/// Bearing of the last beam (leftmost), radians: beam i is at -90 + i degrees, so the 180th
/// is at +89 degrees. Foxglove spaces ranges evenly from `start_angle` to `end_angle`, so an
/// end angle of +90 degrees would draw every beam up to 1 degree away from where the filter
/// (pf-core's `ScanGeometry::wean`) and the expected scan put it.
pub const SCAN_END_ANGLE_RAD: f64 = FRAC_PI_2 - std::f64::consts::PI / 180.0;
/// The laser mount is rounded to this step (m): the log's poses are float32-precise, so the
/// per-scan offset jitters by about 1e-6 m around the true 0.25 m.
const MOUNT_STEP_M: f64 = 1e-4;

const CM_PER_M: f64 = 100.0;

/// Centimetres to metres.
pub fn m(cm: f64) -> f64 {
    cm / CM_PER_M
}

/// `/odom`: the robot's odometry pose in frame `odom`.
pub fn odom_pose(o: &Odometry, time_ns: u64) -> PoseInFrame {
    PoseInFrame::planar(
        time_ns,
        frames::ODOM,
        m(o.pose.x_cm),
        m(o.pose.y_cm),
        o.pose.theta_rad,
    )
}

/// `/scan`: the 180 ranges in metres, frame `laser`, right to left.
pub fn scan(l: &Laser, time_ns: u64) -> LaserScan {
    LaserScan {
        timestamp: Timestamp::from_ns(time_ns),
        frame_id: frames::LASER.to_owned(),
        pose: Pose::default(),
        start_angle: SCAN_START_ANGLE_RAD,
        end_angle: SCAN_END_ANGLE_RAD,
        ranges: l.ranges_cm.iter().map(|&r| m(r)).collect(),
        intensities: Vec::new(),
    }
}

/// `odom -> base_link`: where the robot is in the odometry frame.
pub fn odom_from_base(pose: robotlog::Pose, time_ns: u64) -> FrameTransform {
    FrameTransform::planar(
        time_ns,
        frames::ODOM,
        frames::BASE_LINK,
        m(pose.x_cm),
        m(pose.y_cm),
        pose.theta_rad,
    )
}

/// `base_link -> laser`: the laser's pose in the robot frame, from the scan's own robot and
/// laser poses (about 25 cm straight ahead in the Wean logs).
pub fn base_from_laser(l: &Laser, time_ns: u64) -> FrameTransform {
    let (sin, cos) = l.robot.theta_rad.sin_cos();
    let (dx_cm, dy_cm) = (l.laser.x_cm - l.robot.x_cm, l.laser.y_cm - l.robot.y_cm);
    let forward_m = m(cos * dx_cm + sin * dy_cm);
    let left_m = m(-sin * dx_cm + cos * dy_cm);
    let yaw_rad = wrap_angle(l.laser.theta_rad - l.robot.theta_rad);
    let round = |v: f64| (v / MOUNT_STEP_M).round() * MOUNT_STEP_M + 0.0;
    FrameTransform::planar(
        time_ns,
        frames::BASE_LINK,
        frames::LASER,
        round(forward_m),
        round(left_m),
        yaw_rad,
    )
}

/// `/tf` for one record: `odom -> base_link` at its robot pose. The laser mount goes to
/// `/tf_static` ([`StaticTransforms`]).
pub fn transforms(record: &Record, time_ns: u64) -> FrameTransforms {
    FrameTransforms {
        transforms: vec![odom_from_base(record.robot_pose(), time_ns)],
    }
}

/// `map -> odom` as the identity: a converted recording is not localized, so its odometry
/// frame stands in for the map frame, and a viewer with fixed frame `map` shows the map under
/// the scans (placed by odometry alone) instead of "missing transform".
pub fn map_from_odom_unlocalized(time_ns: u64) -> FrameTransform {
    FrameTransform::planar(time_ns, frames::MAP, frames::ODOM, 0.0, 0.0, 0.0)
}

/// The `/tf_static` messages of a converted recording. Each message holds the whole static
/// set (a viewer replays only the latest after a seek): the unlocalized `map -> odom` from
/// the first record, and `base_link -> <laser frame>` of each laser from its first scan; a
/// new message only when a mount changes. The robotlog and CARMEN conversions both write
/// through it, so `pf-replay run` finds every converted log's mount in one place.
#[derive(Debug, Default, Clone)]
pub struct StaticTransforms {
    /// One per laser frame, in the order the lasers first appeared.
    mounts: Vec<FrameTransform>,
    started: bool,
}

impl StaticTransforms {
    /// The `/tf_static` message to write before `record`, if the static set changes with it.
    pub fn update(&mut self, record: &Record, time_ns: u64) -> Option<FrameTransforms> {
        let mount = match record {
            Record::Laser(l) => Some(base_from_laser(l, time_ns)),
            Record::Odometry(_) => None,
        };
        self.update_mount(mount, time_ns)
    }

    /// The `/tf_static` message to write before an entry whose laser mount is `mount`
    /// (`None`: the entry states none), if the static set changes with it.
    pub fn update_mount(
        &mut self,
        mount: Option<FrameTransform>,
        time_ns: u64,
    ) -> Option<FrameTransforms> {
        let changed = match mount {
            Some(new) => {
                match self
                    .mounts
                    .iter_mut()
                    .find(|m| m.child_frame_id == new.child_frame_id)
                {
                    Some(old)
                        if (&new.translation, &new.rotation)
                            == (&old.translation, &old.rotation) =>
                    {
                        false
                    }
                    Some(old) => {
                        *old = new;
                        true
                    }
                    None => {
                        self.mounts.push(new);
                        true
                    }
                }
            }
            None => false,
        };
        if !changed && self.started {
            return None;
        }
        self.started = true;
        let mut transforms = vec![map_from_odom_unlocalized(time_ns)];
        transforms.extend(self.mounts.iter().map(|m| FrameTransform {
            timestamp: Timestamp::from_ns(time_ns),
            ..m.clone()
        }));
        Some(FrameTransforms { transforms })
    }
}

fn wrap_angle(a: f64) -> f64 {
    let wrapped =
        (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    wrapped + 0.0
}

/// `/robotlog/odometry`: the record in its own units with its original line (empty for a
/// canonical record, which the fields rebuild).
pub fn raw_odometry(o: &Odometry, line: &str) -> RawOdometry {
    RawOdometry {
        x_cm: o.pose.x_cm,
        y_cm: o.pose.y_cm,
        theta_rad: o.pose.theta_rad,
        ts_s: o.ts_secs,
        line: line.to_owned(),
    }
}

/// `/robotlog/laser`: the record in its own units with its original line (empty for a
/// canonical record).
pub fn raw_laser(l: &Laser, line: &str) -> RawLaser {
    RawLaser {
        x_cm: l.robot.x_cm,
        y_cm: l.robot.y_cm,
        theta_rad: l.robot.theta_rad,
        laser_x_cm: l.laser.x_cm,
        laser_y_cm: l.laser.y_cm,
        laser_theta_rad: l.laser.theta_rad,
        ranges_cm: l.ranges_cm.to_vec(),
        ts_s: l.ts_secs,
        line: line.to_owned(),
    }
}

/// The record a raw odometry message describes.
pub fn odometry_record(raw: &RawOdometry) -> Record {
    let pose = robotlog::Pose {
        x_cm: raw.x_cm,
        y_cm: raw.y_cm,
        theta_rad: raw.theta_rad,
    };
    Record::Odometry(Odometry {
        pose,
        ts_secs: raw.ts_s,
    })
}

/// The record a raw laser message describes, `None` unless it has exactly 180 ranges.
pub fn laser_record(raw: &RawLaser) -> Option<Record> {
    let ranges_cm: [f64; LASER_BEAMS] = raw.ranges_cm.as_slice().try_into().ok()?;
    Some(Record::Laser(Box::new(Laser {
        robot: robotlog::Pose {
            x_cm: raw.x_cm,
            y_cm: raw.y_cm,
            theta_rad: raw.theta_rad,
        },
        laser: robotlog::Pose {
            x_cm: raw.laser_x_cm,
            y_cm: raw.laser_y_cm,
            theta_rad: raw.laser_theta_rad,
        },
        ranges_cm,
        ts_secs: raw.ts_s,
    })))
}

#[cfg(test)]
mod tests {
    use super::*;

    const WEAN_LASER: &str = "L -94.234001 -139.953995 -1.342158 -88.567719 -164.303391 -1.342158";

    fn laser() -> Laser {
        let line = format!(
            "{WEAN_LASER} {} 0.025466",
            vec!["66"; LASER_BEAMS].join(" ")
        );
        match robotlog::parse_line(&line) {
            Ok(Record::Laser(l)) => *l,
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn the_wean_laser_sits_25_cm_ahead() {
        let tf = base_from_laser(&laser(), 7);
        assert_eq!(
            (tf.translation.x, tf.translation.y, tf.translation.z),
            (0.25, 0.0, 0.0)
        );
        assert_eq!(tf.rotation.yaw(), 0.0);
        assert_eq!(
            (tf.parent_frame_id.as_str(), tf.child_frame_id.as_str()),
            ("base_link", "laser")
        );
    }

    #[test]
    fn scans_are_in_metres_in_the_laser_frame() {
        let s = scan(&laser(), 25_466_000);
        assert_eq!(s.ranges.len(), LASER_BEAMS);
        assert_eq!(s.ranges[0], 0.66);
        assert_eq!((s.timestamp.sec, s.timestamp.nsec), (0, 25_466_000));
        assert_eq!(s.frame_id, "laser");
        assert!(s.intensities.is_empty());
    }

    #[test]
    fn odometry_is_in_metres_in_the_odom_frame() {
        let o = Odometry {
            pose: robotlog::Pose {
                x_cm: 150.0,
                y_cm: -20.0,
                theta_rad: 1.0,
            },
            ts_secs: 1.5,
        };
        let p = odom_pose(&o, 1_500_000_000);
        assert_eq!((p.pose.position.x, p.pose.position.y), (1.5, -0.2));
        assert!((p.pose.orientation.yaw() - 1.0).abs() < 1e-12);
        let tf = transforms(&Record::Odometry(o), 1_500_000_000);
        assert_eq!(tf.transforms.len(), 1);
        assert_eq!(tf.transforms[0].child_frame_id, "base_link");
    }

    #[test]
    fn each_static_message_holds_the_whole_static_set() {
        let odometry = Record::Odometry(Odometry {
            pose: robotlog::Pose::default(),
            ts_secs: 0.0,
        });
        let scan = Record::Laser(Box::new(laser()));
        let frames_of = |tf: &FrameTransforms| -> Vec<(String, String)> {
            tf.transforms
                .iter()
                .map(|t| (t.parent_frame_id.clone(), t.child_frame_id.clone()))
                .collect()
        };
        let pair = |a: &str, b: &str| (a.to_owned(), b.to_owned());
        let mut statics = StaticTransforms::default();
        let first = statics
            .update(&odometry, 1)
            .expect("map -> odom at the first record");
        assert_eq!(frames_of(&first), [pair("map", "odom")]);
        assert_eq!(first.transforms[0].translation.x, 0.0);
        assert!(statics.update(&odometry, 2).is_none());
        let with_mount = statics
            .update(&scan, 3)
            .expect("the mount at the first scan");
        assert_eq!(
            frames_of(&with_mount),
            [pair("map", "odom"), pair("base_link", "laser")]
        );
        assert!(statics.update(&scan, 4).is_none(), "an unchanged mount");
        let mut moved = laser();
        moved.laser.x_cm += 10.0;
        let again = statics.update(&Record::Laser(Box::new(moved)), 5);
        assert_eq!(again.map(|t| t.transforms.len()), Some(2));
    }

    #[test]
    fn raw_messages_rebuild_the_record() {
        let l = laser();
        let raw = raw_laser(&l, "text");
        assert_eq!(laser_record(&raw), Some(Record::Laser(Box::new(l))));
        let mut short = raw;
        short.ranges_cm.pop();
        assert_eq!(laser_record(&short), None);
    }

    #[test]
    fn angles_wrap_into_minus_pi_to_pi() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI).abs() - std::f64::consts::PI).abs() < 1e-9);
        assert!((wrap_angle(-0.5 - std::f64::consts::TAU) + 0.5).abs() < 1e-12);
        assert_eq!(wrap_angle(0.0), 0.0);
    }
}
