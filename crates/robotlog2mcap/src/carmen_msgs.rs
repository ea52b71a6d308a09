//! The MCAP side of a CARMEN log: its topics, its raw-line record and the viewer messages
//! made from its scans and poses (metres already: no unit conversion, only frames).

use carmen::{Laser, Pose, ScanGeometry};
use pf_msgs::foxglove::{FrameTransform, LaserScan, Pose as FoxglovePose, PoseInFrame, Timestamp};
use pf_msgs::{Message, frames};
use serde::{Deserialize, Serialize};

/// Every line of the log, exactly (`carmen.Line`), in file order: the way back.
pub const RAW_LINES: &str = "/carmen/log";
/// The robot pose each laser message states (`foxglove.PoseInFrame`, frame `map`): in a
/// corrected log (the Radish `*-corrected` files) the scan-matched trajectory, a reference
/// for `pf-replay diff --ref-topic /reference_pose`.
pub const REFERENCE_POSE: &str = "/reference_pose";
/// Metadata record describing the lasers: topic, frame, beams, angles, max range, where the
/// geometry came from; and how the timestamps were read.
pub const META_LASERS: &str = "carmen.lasers";

/// One line of a CARMEN log (`/carmen/log`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RawLine {
    /// The message name (`#` for a comment).
    pub message: String,
    /// 1-based line number in the source.
    pub line_number: u64,
    /// The line without its `\n`.
    pub line: String,
}

impl Message for RawLine {
    const SCHEMA_NAME: &'static str = "carmen.Line";

    fn schema_json() -> &'static str {
        include_str!("../../../schemas/carmen.Line.json")
    }
}

/// Topic and frame of laser `id` (1 front, 2 rear, 3, 4): `/scan` and `laser` for the
/// front laser, `/scan/laser2` and `laser2` for the others.
pub fn laser_topic_and_frame(id: u8) -> (String, String) {
    if id == 1 {
        (pf_msgs::topics::SCAN.to_owned(), frames::LASER.to_owned())
    } else {
        (format!("/scan/laser{id}"), format!("laser{id}"))
    }
}

/// The scan as a `foxglove.LaserScan` in the laser's frame. Ranges are the log's, in metres,
/// "no return" readings included at the value the log gives them (at or beyond the laser's
/// maximum range): `foxglove.LaserScan` has no range limits and Lichtblick draws every
/// finite range (it hides only NaN, which JSON cannot carry), so there is no value that
/// means "nothing there" to the viewer; the maximum range of each laser is in the
/// `carmen.lasers` metadata for the consumers that need it.
pub fn scan(laser: &Laser, geometry: &ScanGeometry, frame: &str, time_ns: u64) -> LaserScan {
    LaserScan {
        timestamp: Timestamp::from_ns(time_ns),
        frame_id: frame.to_owned(),
        pose: FoxglovePose::default(),
        start_angle: geometry.start_angle_rad,
        end_angle: geometry.end_angle_rad(),
        ranges: laser.ranges_m.clone(),
        intensities: if laser.remissions.len() == laser.ranges_m.len() {
            laser.remissions.clone()
        } else {
            Vec::new()
        },
    }
}

/// A planar pose in `frame`.
pub fn pose_in(frame: &str, pose: &Pose, time_ns: u64) -> PoseInFrame {
    PoseInFrame::planar(time_ns, frame, pose.x_m, pose.y_m, pose.theta_rad)
}

/// `odom -> base_link` at `robot`.
pub fn odom_from_base(robot: &Pose, time_ns: u64) -> FrameTransform {
    FrameTransform::planar(
        time_ns,
        frames::ODOM,
        frames::BASE_LINK,
        robot.x_m,
        robot.y_m,
        robot.theta_rad,
    )
}

/// `base_link -> <laser frame>`: the laser pose seen from the robot pose (both as the
/// scan states them in the odometry frame), rounded to 0.1 mm and 1e-6 rad to hide the
/// float noise of the log's printed poses.
pub fn base_from_laser(robot: &Pose, laser: &Pose, frame: &str, time_ns: u64) -> FrameTransform {
    let (sin, cos) = robot.theta_rad.sin_cos();
    let (dx, dy) = (laser.x_m - robot.x_m, laser.y_m - robot.y_m);
    let round = |v: f64, step: f64| (v / step).round() * step + 0.0;
    let yaw = (laser.theta_rad - robot.theta_rad + std::f64::consts::PI)
        .rem_euclid(std::f64::consts::TAU)
        - std::f64::consts::PI;
    FrameTransform::planar(
        time_ns,
        frames::BASE_LINK,
        frame,
        round(cos * dx + sin * dy, 1e-4),
        round(-sin * dx + cos * dy, 1e-4),
        round(yaw, 1e-6),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use carmen::{GeometryOverride, LaserParams};

    #[test]
    fn a_361_beam_scan_spans_minus_to_plus_90_degrees() {
        let record = carmen::parse_line(&format!(
            "FLASER 361 {} 1 2 0 1 2 0 5 h 5",
            vec!["2.5"; 361].join(" ")
        ))
        .unwrap();
        let carmen::Message::Laser(l) = record.message else {
            panic!()
        };
        let g = LaserParams::default()
            .geometry(&l, &GeometryOverride::default())
            .unwrap();
        let s = scan(&l, &g, "laser", 5);
        assert!((s.start_angle + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((s.end_angle - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(s.ranges.len(), 361);
    }

    #[test]
    fn a_laser_ahead_of_the_robot_is_a_forward_offset() {
        let robot = Pose {
            x_m: 1.0,
            y_m: 1.0,
            theta_rad: std::f64::consts::FRAC_PI_2,
        };
        let laser = Pose {
            x_m: 1.0,
            y_m: 1.25,
            theta_rad: std::f64::consts::FRAC_PI_2,
        };
        let tf = base_from_laser(&robot, &laser, "laser", 0);
        assert_eq!((tf.translation.x, tf.translation.y), (0.25, 0.0));
        assert_eq!(tf.rotation.yaw(), 0.0);
    }
}
