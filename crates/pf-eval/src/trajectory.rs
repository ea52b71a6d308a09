//! Pose channels read from MCAP: one trajectory per (file, topic), stamped with log time.
//!
//! A pose's time is the message's MCAP `log_time`, not the `timestamp` inside the
//! `foxglove.PoseInFrame`: log time is what every MCAP reader orders by and what the filter
//! writes as the time of the scan it used. When the two disagree the pose is kept at its log
//! time and the disagreement is counted ([`Trajectory::header_mismatches`]) so the caller can
//! say so. Poses are sorted by log time (stable, so equal stamps keep file order).
//!
//! The comparison is planar: x, y and the yaw of the orientation. `z`, roll and pitch are
//! kept for export but not compared; [`Trajectory::max_abs_z_m`] tells the caller whether
//! anything was ignored.

use std::path::{Path, PathBuf};

use crate::error::invalid as bail;
use pf_msgs::foxglove::{Grid, Pose, PoseInFrame};
use pf_msgs::ros2::{Ros2Message, types as ros2};
use pf_msgs::{MapGrid, Message, MessageReader, topics};

/// One pose at one time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StampedPose {
    /// The message's log time, ns.
    pub time_ns: u64,
    /// The `timestamp` field of the message, ns (only reported, never used for matching).
    pub header_time_ns: u64,
    /// The pose as the message holds it (metres; z and the full orientation kept for export).
    pub pose: Pose,
}

impl StampedPose {
    /// A planar pose (z 0, rotation about z only) whose header stamp is its log time.
    pub fn planar(time_ns: u64, x_m: f64, y_m: f64, yaw_rad: f64) -> Self {
        Self {
            time_ns,
            header_time_ns: time_ns,
            pose: Pose::planar(x_m, y_m, yaw_rad),
        }
    }

    /// x, m.
    pub fn x_m(&self) -> f64 {
        self.pose.position.x
    }

    /// y, m.
    pub fn y_m(&self) -> f64 {
        self.pose.position.y
    }

    /// Rotation about z, rad (from the orientation quaternion).
    pub fn yaw_rad(&self) -> f64 {
        self.pose.orientation.yaw()
    }

    /// The time in seconds as a TUM file states it and a parser reads it back.
    pub fn time_s(&self) -> f64 {
        secs_exact(self.time_ns)
    }
}

/// Nanoseconds to seconds, correctly rounded: `ns / 1e9` is the double nearest to the
/// decimal `sec.nnnnnnnnn` that `export --format tum` writes, so association here sees
/// bit for bit the stamps evo reads from our TUM files. (`ns * 1e-9` can differ in the
/// last bit, which matters for a stamp difference exactly at `--max-dt`.)
pub fn secs_exact(ns: u64) -> f64 {
    ns as f64 / 1e9
}

/// `sec.nnnnnnnnn`, exact.
pub fn format_secs(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

/// The poses of one topic of one file, sorted by log time.
#[derive(Clone, Debug)]
pub struct Trajectory {
    /// The file read.
    pub path: PathBuf,
    /// The topic read.
    pub topic: String,
    /// The `frame_id`s seen, in order of first appearance.
    pub frame_ids: Vec<String>,
    /// The poses, sorted by log time.
    pub poses: Vec<StampedPose>,
    /// Poses whose message `timestamp` differs from their log time.
    pub header_mismatches: usize,
    /// The largest such difference, s.
    pub max_header_offset_s: f64,
    /// The largest |z| of any pose, m (ignored by the planar comparison).
    pub max_abs_z_m: f64,
}

impl Trajectory {
    /// Number of poses.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether there are no poses.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Builds a trajectory from poses (sorted here), e.g. for tests.
    pub fn from_poses(path: &Path, topic: &str, mut poses: Vec<StampedPose>) -> Self {
        poses.sort_by_key(|p| p.time_ns);
        let mismatched = poses.iter().filter(|p| p.header_time_ns != p.time_ns);
        let max_header_offset_s = mismatched
            .clone()
            .map(|p| (secs_exact(p.header_time_ns) - p.time_s()).abs())
            .fold(0.0, f64::max);
        let max_abs_z_m = poses
            .iter()
            .map(|p| p.pose.position.z.abs())
            .fold(0.0, f64::max);
        Self {
            path: path.to_owned(),
            topic: topic.to_owned(),
            frame_ids: Vec::new(),
            header_mismatches: mismatched.count(),
            max_header_offset_s,
            max_abs_z_m,
            poses,
        }
    }
}

/// What [`load`] read from one file.
#[derive(Clone, Debug)]
pub struct Recording {
    /// The poses of the topic.
    pub trajectory: Trajectory,
    /// The first `/map` grid, when asked for and present.
    pub map: Option<MapGrid>,
}

/// Reads the pose messages on `topic` of `path` (any of [`POSE_TYPES`]) in one pass, and the
/// first `/map` grid when `with_map` is set. No message on `topic` is an error that lists
/// the topics the file does have. This is the one pose-channel reader: `diff`, `export` and
/// the demo's accuracy all read through it.
pub fn load(path: &Path, topic: &str, with_map: bool) -> crate::Result<Recording> {
    load_with_progress(path, topic, with_map, &mut |_| {})
}

/// [`load`], calling `bytes_read` with how far into the file reading has got (for a
/// progress bar).
pub fn load_with_progress(
    path: &Path,
    topic: &str,
    with_map: bool,
    bytes_read: &mut dyn FnMut(u64),
) -> crate::Result<Recording> {
    let mut reader = MessageReader::open(path)?;
    let mut poses = Vec::new();
    let mut frame_ids: Vec<String> = Vec::new();
    let mut map = None;
    let mut index = 0u64;
    while let Some(message) = reader.next() {
        let message = message?;
        bytes_read(reader.bytes_read());
        if message.topic() == topic {
            index += 1;
            let Some((header_time_ns, frame_id, pose)) = read_pose(&message, index, path)? else {
                bail!(
                    "{}: topic {topic} carries {:?} messages; poses are read from {}",
                    path.display(),
                    message.schema_name(),
                    POSE_TYPES.join(", ")
                );
            };
            if !frame_ids.contains(&frame_id) {
                frame_ids.push(frame_id);
            }
            poses.push(StampedPose {
                time_ns: message.log_time_ns,
                header_time_ns,
                pose,
            });
        } else if with_map && map.is_none() && message.topic() == topics::MAP {
            let grid: Grid = message.decode().map_err(|source| crate::Error::Decode {
                context: format!("reading {}", path.display()),
                source,
            })?;
            let grid = MapGrid::from_grid(&grid).map_err(|source| crate::Error::Decode {
                context: format!("reading the map of {}", path.display()),
                source,
            })?;
            map = Some(grid);
        }
    }
    if poses.is_empty() {
        let topics = pf_msgs::list_topics(path)?
            .into_iter()
            .map(|(t, s, n)| format!("{t} ({s}, {n})"))
            .collect::<Vec<_>>();
        let have = if topics.is_empty() {
            "no messages at all".to_owned()
        } else {
            format!("topics: {}", topics.join(", "))
        };
        bail!("{}: no poses on {topic} ({have})", path.display());
    }
    let mut trajectory = Trajectory::from_poses(path, topic, poses);
    trajectory.frame_ids = frame_ids;
    Ok(Recording { trajectory, map })
}

/// The message types a pose channel may carry: ours (`foxglove.PoseInFrame`, JSON) and the
/// ROS 2 ones (CDR) that `pf-replay run --profile ros2` writes (`/amcl_pose`) and bags carry
/// (a reference pose, an odometry or ground-truth topic).
pub const POSE_TYPES: [&str; 4] = [
    PoseInFrame::SCHEMA_NAME,
    ros2::PoseWithCovarianceStamped::TYPE_NAME,
    ros2::PoseStamped::TYPE_NAME,
    ros2::Odometry::TYPE_NAME,
];

/// The header stamp (ns), frame and pose of a pose message of one of [`POSE_TYPES`], or
/// `None` for another type. `index` (1-based, on its topic) names the message in errors.
/// The one decoder of a pose channel: [`load`] and `map build` read through it.
pub fn read_pose(
    message: &pf_msgs::RawMessage,
    index: u64,
    path: &Path,
) -> crate::Result<Option<(u64, String, Pose)>> {
    let decode = |source| crate::Error::Decode {
        context: format!("reading {}", path.display()),
        source,
    };
    // A ROS 2 stamp before the epoch (negative seconds) has no ns value; it is only reported.
    let stamp = |h: ros2::Header| (h.stamp.to_ns().unwrap_or(0), h.frame_id);
    let (stamp, frame_id, pose) = match message.schema_name() {
        PoseInFrame::SCHEMA_NAME => {
            let p: PoseInFrame = message.decode().map_err(decode)?;
            (p.timestamp.to_ns(), p.frame_id, p.pose)
        }
        ros2::PoseWithCovarianceStamped::TYPE_NAME => {
            let p: ros2::PoseWithCovarianceStamped = message.decode_ros2(index).map_err(decode)?;
            let (t, f) = stamp(p.header);
            (t, f, p.pose.pose)
        }
        ros2::PoseStamped::TYPE_NAME => {
            let p: ros2::PoseStamped = message.decode_ros2(index).map_err(decode)?;
            let (t, f) = stamp(p.header);
            (t, f, p.pose)
        }
        ros2::Odometry::TYPE_NAME => {
            let p: ros2::Odometry = message.decode_ros2(index).map_err(decode)?;
            let (t, f) = stamp(p.header);
            (t, f, p.pose.pose)
        }
        _ => return Ok(None),
    };
    Ok(Some((stamp, frame_id, pose)))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A pose at `t_s` seconds (header stamp = log time).
    pub(crate) fn at(t_s: f64, x_m: f64, y_m: f64, yaw_rad: f64) -> StampedPose {
        StampedPose::planar(pf_msgs::ns_from_secs(t_s), x_m, y_m, yaw_rad)
    }

    pub(crate) fn trajectory(poses: Vec<StampedPose>) -> Trajectory {
        Trajectory::from_poses(Path::new("test.mcap"), "/pf/pose", poses)
    }

    #[test]
    fn seconds_are_the_decimal_a_tum_file_states() {
        for ns in [0u64, 1, 999_999_999, 1_234_567_890_123, 86_400_000_000_001] {
            let text = format_secs(ns);
            assert_eq!(text.parse::<f64>().unwrap(), secs_exact(ns), "{text}");
        }
        assert_eq!(format_secs(1_000_000_005), "1.000000005");
    }

    #[test]
    fn poses_are_sorted_and_header_offsets_counted() {
        let mut late = at(2.0, 0.0, 0.0, 0.0);
        late.header_time_ns += 50_000_000;
        let t = trajectory(vec![late, at(1.0, 1.0, 0.0, 0.0)]);
        assert_eq!(t.poses[0].x_m(), 1.0);
        assert_eq!(t.header_mismatches, 1);
        assert!((t.max_header_offset_s - 0.05).abs() < 1e-9);
    }
}
