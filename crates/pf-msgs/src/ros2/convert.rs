//! From the plain (Foxglove-shaped, SI) message structs to their ROS 2 counterparts, so that
//! both wire profiles carry the same numbers: positions and quaternions are copied, not
//! recomputed.

use super::types::{
    Header, LaserScan, MapMetaData, OccupancyGrid, Odometry, Pose, PoseWithCovariance, TfMessage,
    Time, Transform, TransformStamped, TwistWithCovariance,
};
use crate::{MapGrid, foxglove, frames};

impl From<foxglove::Timestamp> for Time {
    fn from(t: foxglove::Timestamp) -> Self {
        Self::from_ns(t.to_ns())
    }
}

impl From<&foxglove::FrameTransform> for TransformStamped {
    fn from(t: &foxglove::FrameTransform) -> Self {
        Self {
            header: Header {
                stamp: t.timestamp.into(),
                frame_id: t.parent_frame_id.clone(),
            },
            child_frame_id: t.child_frame_id.clone(),
            transform: Transform {
                translation: t.translation,
                rotation: t.rotation,
            },
        }
    }
}

impl From<&foxglove::FrameTransforms> for TfMessage {
    fn from(t: &foxglove::FrameTransforms) -> Self {
        Self {
            transforms: t.transforms.iter().map(TransformStamped::from).collect(),
        }
    }
}

/// `nav_msgs/Odometry` for an odometry pose (`pose.frame_id`, normally `odom`) of
/// `base_link`, without covariance or twist (a log of poses has neither).
pub fn odometry(pose: &foxglove::PoseInFrame) -> Odometry {
    Odometry {
        header: Header {
            stamp: pose.timestamp.into(),
            frame_id: pose.frame_id.clone(),
        },
        child_frame_id: frames::BASE_LINK.to_owned(),
        pose: PoseWithCovariance {
            pose: pose.pose,
            covariance: [0.0; 36],
        },
        twist: TwistWithCovariance::default(),
    }
}

/// `sensor_msgs/LaserScan` for an evenly spaced scan (`ranges` in metres, angles from
/// `start_angle` to `end_angle` inclusive). Ranges become float32, the wire type ROS uses;
/// `range_max_m` is the device's limit (a reading at or past it is no return).
pub fn laser_scan(scan: &foxglove::LaserScan, range_min_m: f32, range_max_m: f32) -> LaserScan {
    let beams = scan.ranges.len();
    let increment = if beams > 1 {
        (scan.end_angle - scan.start_angle) / (beams - 1) as f64
    } else {
        0.0
    };
    LaserScan {
        header: Header {
            stamp: scan.timestamp.into(),
            frame_id: scan.frame_id.clone(),
        },
        angle_min: scan.start_angle as f32,
        angle_max: scan.end_angle as f32,
        angle_increment: increment as f32,
        time_increment: 0.0,
        scan_time: 0.0,
        range_min: range_min_m,
        range_max: range_max_m,
        ranges: scan.ranges.iter().map(|&r| r as f32).collect(),
        intensities: scan.intensities.iter().map(|&i| i as f32).collect(),
    }
}

/// `nav_msgs/OccupancyGrid` (frame `map`) for a map whose cell (0, 0) corner is at
/// (`origin_x_m`, `origin_y_m`): occupancy in percent, -1 unknown, as in the Foxglove
/// Grid's `occupancy` field.
pub fn occupancy_grid(
    map: &MapGrid,
    origin_x_m: f64,
    origin_y_m: f64,
    time_ns: u64,
) -> OccupancyGrid {
    OccupancyGrid {
        header: Header::new(time_ns, frames::MAP),
        info: MapMetaData {
            map_load_time: Time::from_ns(time_ns),
            resolution: map.resolution_m as f32,
            width: map.width as u32,
            height: map.height as u32,
            origin: Pose::planar(origin_x_m, origin_y_m, 0.0),
        },
        data: map
            .free_probability
            .iter()
            .map(|&free| crate::map_grid::occupancy_percent(free))
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transforms_keep_their_numbers() {
        let tf = foxglove::FrameTransform::planar(1_500, "odom", "base_link", 1.5, -2.0, 0.7);
        let ros: TransformStamped = (&tf).into();
        assert_eq!(ros.header.frame_id, "odom");
        assert_eq!(ros.child_frame_id, "base_link");
        assert_eq!(ros.transform.translation.x, 1.5);
        assert_eq!(ros.transform.rotation.z, tf.rotation.z);
        assert_eq!(ros.transform.rotation.yaw(), tf.rotation.yaw());
        assert_eq!(ros.header.stamp.to_ns(), Some(1_500));
    }

    #[test]
    fn scans_space_beams_from_first_to_last() {
        let scan = foxglove::LaserScan {
            timestamp: foxglove::Timestamp::from_ns(5),
            frame_id: "laser".into(),
            pose: foxglove::Pose::default(),
            start_angle: -1.0,
            end_angle: 1.0,
            ranges: vec![0.66; 5],
            intensities: vec![],
        };
        let ros = laser_scan(&scan, 0.0, 81.91);
        assert_eq!(ros.angle_increment, 0.5);
        assert_eq!(ros.ranges, vec![0.66f32; 5]);
        assert_eq!((ros.angle_min, ros.angle_max), (-1.0, 1.0));
    }

    #[test]
    fn maps_are_percent_occupied() {
        let map = MapGrid {
            width: 2,
            height: 2,
            resolution_m: 0.1,
            free_probability: vec![1.0, 0.0, -1.0, 0.25],
        };
        let grid = occupancy_grid(&map, -1.0, 2.0, 0);
        assert_eq!(grid.data, vec![0, 100, -1, 75]);
        assert_eq!((grid.info.width, grid.info.height), (2, 2));
        assert_eq!(grid.info.origin.position.x, -1.0);
    }
}
