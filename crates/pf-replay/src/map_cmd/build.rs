//! `pf-replay map build IN.mcap -o MAP.yaml [--pose-topic T] [--resolution 0.05]`: an
//! occupancy grid from a recording's scans at known poses (a corrected CARMEN log's
//! `/reference_pose`, or a replay's `/pf/pose`), written as a ROS map (and `/map` in an
//! MCAP with `--mcap`).

use anyhow::{Context, bail};
use clap::Args;
use pf_maps::occupancy::{LaserPose, LogOddsGrid, MappingParams};
use pf_maps::{MapMode, PlacedMap, write_ros_map};
use pf_msgs::foxglove::{FrameTransforms, LaserScan};
use pf_msgs::ros2::Ros2Message;
use pf_msgs::ros2::types as ros2;
use pf_msgs::{MapGrid, McapWriter, MessageReader, ReadOrder, WriterOptions, topics};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// `pf-replay map build`.
#[derive(Debug, Args)]
pub struct BuildArgs {
    /// The recording: `/scan` (`foxglove.LaserScan` or `sensor_msgs/msg/LaserScan`),
    /// `/tf_static` or `/tf` (for the laser mount, `base_link ->` the scan's frame) and a pose
    /// topic.
    pub input: PathBuf,
    /// The YAML file to write (the PGM goes beside it).
    #[arg(short, long)]
    pub output: PathBuf,
    /// The robot poses to map from (frame `map`): `foxglove.PoseInFrame` or a ROS 2 pose
    /// (`PoseStamped`, `PoseWithCovarianceStamped`, `Odometry`).
    #[arg(long, default_value = "/reference_pose")]
    pub pose_topic: String,
    /// Cell size, m.
    #[arg(long, default_value_t = 0.05)]
    pub resolution: f64,
    /// Readings at or beyond this (m) mark no obstacle and clear only up to it.
    #[arg(long, default_value_t = 30.0)]
    pub max_range_m: f64,
    /// A scan uses the pose nearest in time, at most this far away, s.
    #[arg(long, default_value_t = 0.1)]
    pub max_dt_s: f64,
    /// Read the poses from this MCAP instead (e.g. a replay's output, `--pose-topic
    /// /pf/pose`, or `/amcl_pose` of one written with `--profile ros2`), the scans from the
    /// input.
    #[arg(long)]
    pub poses_from: Option<PathBuf>,
    /// Also write the map as `/map` (`foxglove.Grid`) into this MCAP.
    #[arg(long)]
    pub mcap: Option<PathBuf>,
}

/// Where `message` of `path` is, for errors: the file, topic and log time.
fn place(message: &pf_msgs::RawMessage, path: &Path) -> String {
    format!(
        "{}: the message on {} at log time {} ns",
        path.display(),
        message.topic(),
        message.log_time_ns
    )
}

/// A message of `path` decoded as `M`, an error naming the file (the decoder's names the
/// topic and log time).
fn decode<M: pf_msgs::Message>(message: &pf_msgs::RawMessage, path: &Path) -> anyhow::Result<M> {
    message.decode().with_context(|| path.display().to_string())
}

/// A ROS 2 (CDR) message of `path` decoded as `M`; `index` counts the topic's messages.
fn decode_ros2<M: Ros2Message>(
    message: &pf_msgs::RawMessage,
    index: u64,
    path: &Path,
) -> anyhow::Result<M> {
    message
        .decode_ros2(index)
        .with_context(|| place(message, path))
}

/// A scan of either wire profile: `foxglove.LaserScan` (angles from `start_angle` to
/// `end_angle` inclusive) or `sensor_msgs/msg/LaserScan` (`angle_min` plus `angle_increment`
/// per beam; ranges as the bag has them, as `run` reads them); its frame with the latter.
fn read_scan(
    message: &pf_msgs::RawMessage,
    index: u64,
    path: &Path,
) -> anyhow::Result<(Scan, Option<String>)> {
    if message.schema_name() == ros2::LaserScan::TYPE_NAME {
        let s: ros2::LaserScan = decode_ros2(message, index, path)?;
        let scan = Scan {
            time_ns: message.log_time_ns,
            start_rad: f64::from(s.angle_min),
            step_rad: f64::from(s.angle_increment),
            ranges: s.ranges.iter().map(|&r| f64::from(r)).collect(),
        };
        return Ok((scan, Some(s.header.frame_id)));
    }
    let s: LaserScan = decode(message, path)?;
    let n = s.ranges.len();
    let step_rad = if n > 1 {
        (s.end_angle - s.start_angle) / (n - 1) as f64
    } else {
        0.0
    };
    let scan = Scan {
        time_ns: message.log_time_ns,
        start_rad: s.start_angle,
        step_rad,
        ranges: s.ranges,
    };
    Ok((scan, None))
}

/// A laser mount in `base_link`: x m, y m, yaw rad.
type Mount = (f64, f64, f64);

/// The `base_link -> child` transforms of a `/tf` or `/tf_static` message of either wire
/// profile (`foxglove.FrameTransforms`, `tf2_msgs/msg/TFMessage`): child, (x m, y m, yaw rad).
fn base_link_children(
    message: &pf_msgs::RawMessage,
    index: u64,
    path: &Path,
) -> anyhow::Result<Vec<(String, Mount)>> {
    let planar = |x: f64, y: f64, q: &pf_msgs::geometry::Quaternion| (x, y, q.yaw());
    if message.schema_name() == ros2::TfMessage::TYPE_NAME {
        let tf: ros2::TfMessage = decode_ros2(message, index, path)?;
        return Ok(tf
            .transforms
            .iter()
            .filter(|t| t.header.frame_id == "base_link")
            .map(|t| {
                let (p, q) = (&t.transform.translation, &t.transform.rotation);
                (t.child_frame_id.clone(), planar(p.x, p.y, q))
            })
            .collect());
    }
    let tf: FrameTransforms = decode(message, path)?;
    Ok(tf
        .transforms
        .iter()
        .filter(|t| t.parent_frame_id == "base_link")
        .map(|t| {
            let (p, q) = (&t.translation, &t.rotation);
            (t.child_frame_id.clone(), planar(p.x, p.y, q))
        })
        .collect())
}

/// The poses of `topic` in another file (`--poses-from`), through the one pose-channel
/// reader: ours (`foxglove.PoseInFrame`) or a ROS 2 pose (`/amcl_pose` of `run --profile
/// ros2`), sorted by log time with equal stamps in file order.
fn read_poses(path: &Path, topic: &str, poses: &mut Vec<(u64, LaserPose)>) -> anyhow::Result<()> {
    let recording = pf_eval::trajectory::load(path, topic, false)?;
    poses.extend(
        recording
            .trajectory
            .poses
            .iter()
            .map(|p| (p.time_ns, pose_of(&p.pose))),
    );
    Ok(())
}

fn pose_of(p: &pf_msgs::geometry::Pose) -> LaserPose {
    LaserPose {
        x_m: p.position.x,
        y_m: p.position.y,
        theta_rad: p.orientation.yaw(),
    }
}

struct Scan {
    time_ns: u64,
    start_rad: f64,
    step_rad: f64,
    ranges: Vec<f64>,
}

/// Runs `pf-replay map build`.
pub fn execute(args: &BuildArgs) -> anyhow::Result<ExitCode> {
    if !(args.resolution.is_finite() && args.resolution > 0.0) {
        bail!(
            "--resolution {}: expected a positive cell size in metres",
            args.resolution
        );
    }
    let mut poses: Vec<(u64, LaserPose)> = Vec::new();
    let mut scans = Vec::new();
    // The first scan's frame (a ROS 2 scan names it; ours are in `laser`), and every
    // `base_link -> child` transform seen, the first of each child.
    let mut scan_frame: Option<String> = None;
    let mut children: Vec<(String, Mount)> = Vec::new();
    let mut counts: std::collections::HashMap<String, u64> = std::collections::HashMap::new();
    let input = &args.input;
    let pose_file = args.poses_from.as_ref().unwrap_or(input);
    if let Some(other) = &args.poses_from {
        read_poses(other, &args.pose_topic, &mut poses)?;
    }
    // File order: where stamps are equal (the CSAIL log's are printed to 10,000 s) the k-th
    // scan of a stamp goes with the k-th pose of that stamp.
    for message in MessageReader::open_with_order(input, ReadOrder::File)? {
        let message = message.with_context(|| format!("reading {}", input.display()))?;
        let topic = message.topic();
        // 1-based on its topic (names a ROS 2 message in errors); no allocation per message.
        let index = match counts.get_mut(topic) {
            Some(n) => {
                *n += 1;
                *n
            }
            None => {
                counts.insert(topic.to_owned(), 1);
                1
            }
        };
        if topic == args.pose_topic && args.poses_from.is_none() {
            // Ours or a ROS 2 pose type (a bag's `PoseStamped` reference, say).
            let Some((_, _, pose)) = pf_eval::trajectory::read_pose(&message, index, input)? else {
                bail!(
                    "{}: topic {topic} carries {:?} messages; poses are read from {}",
                    input.display(),
                    message.schema_name(),
                    pf_eval::trajectory::POSE_TYPES.join(", ")
                );
            };
            poses.push((message.log_time_ns, pose_of(&pose)));
        } else if topic == topics::SCAN {
            let (scan, frame) = read_scan(&message, index, input)?;
            if scan_frame.is_none() {
                scan_frame = Some(frame.unwrap_or_else(|| "laser".to_owned()));
            }
            scans.push(scan);
        } else if topic == topics::TF || topic == topics::TF_STATIC {
            // Our converters and the simulator state the mount on `/tf_static`; reading only
            // `/tf` mapped every Wean scan from the robot's centre, 25 cm behind the laser.
            for (child, pose) in base_link_children(&message, index, input)? {
                if !children.iter().any(|(c, _)| *c == child) {
                    children.push((child, pose));
                }
            }
        }
    }
    let laser_frame = scan_frame.as_deref().unwrap_or("laser");
    let mount = children
        .iter()
        .find(|(c, _)| c == laser_frame)
        .map(|&(_, pose)| pose);
    if poses.is_empty() {
        let hint = if args.poses_from.is_none() {
            " (only a corrected CARMEN log or a simulation has poses of its own: replay the \
             recording first, `pf-replay run IN.mcap -o RUN.pf.mcap`, then give `--poses-from \
             RUN.pf.mcap --pose-topic /pf/pose`)"
        } else {
            ""
        };
        bail!(
            "{}: no poses on {}{hint}",
            pose_file.display(),
            args.pose_topic
        );
    }
    if scans.is_empty() {
        bail!("{}: no scans on {}", input.display(), topics::SCAN);
    }
    // Stable: equal stamps keep file order.
    poses.sort_by_key(|p| p.0);
    let (mx, my, myaw) = mount.unwrap_or_else(|| {
        eprintln!(
            "warning: {}: no base_link -> {laser_frame} transform on {} or {}: each scan is \
             mapped from base_link, as if the laser sat at the robot's centre",
            input.display(),
            topics::TF_STATIC,
            topics::TF
        );
        (0.0, 0.0, 0.0)
    });
    let max_dt_ns = (args.max_dt_s * 1e9) as u64;
    let mut seen_at: std::collections::HashMap<u64, usize> = std::collections::HashMap::new();
    let placed: Vec<(LaserPose, &Scan)> = scans
        .iter()
        .filter_map(|s| {
            let i = poses.partition_point(|p| p.0 < s.time_ns);
            let k = seen_at.entry(s.time_ns).or_insert(0);
            let same = poses.get(i + *k).filter(|p| p.0 == s.time_ns);
            *k += 1;
            let near = same.or_else(|| {
                [i.checked_sub(1), Some(i)]
                    .into_iter()
                    .flatten()
                    .filter_map(|j| poses.get(j))
                    .min_by_key(|p| p.0.abs_diff(s.time_ns))
            })?;
            (near.0.abs_diff(s.time_ns) <= max_dt_ns).then(|| {
                let r = near.1;
                let (sin, cos) = r.theta_rad.sin_cos();
                let laser = LaserPose {
                    x_m: r.x_m + cos * mx - sin * my,
                    y_m: r.y_m + sin * mx + cos * my,
                    theta_rad: r.theta_rad + myaw,
                };
                (laser, s)
            })
        })
        .collect();
    if placed.is_empty() {
        bail!(
            "no scan has a pose on {} within {} s",
            args.pose_topic,
            args.max_dt_s
        );
    }
    let params = MappingParams {
        resolution_m: args.resolution,
        max_range_m: args.max_range_m,
        ..MappingParams::default()
    };
    // The grid covers every hit and the poses, plus a cell.
    let (mut lo, mut hi) = ((f64::MAX, f64::MAX), (f64::MIN, f64::MIN));
    for (laser, scan) in &placed {
        let mut extend = |x: f64, y: f64| {
            lo = (lo.0.min(x), lo.1.min(y));
            hi = (hi.0.max(x), hi.1.max(y));
        };
        extend(laser.x_m, laser.y_m);
        for (i, &z) in scan.ranges.iter().enumerate() {
            if z.is_finite() && z > 0.0 && z < args.max_range_m {
                let b = laser.theta_rad + scan.start_rad + scan.step_rad * i as f64;
                extend(laser.x_m + z * b.cos(), laser.y_m + z * b.sin());
            }
        }
    }
    let pad = args.resolution;
    let mut grid =
        LogOddsGrid::covering((lo.0 - pad, lo.1 - pad), (hi.0 + pad, hi.1 + pad), params);
    for (laser, scan) in &placed {
        grid.integrate(*laser, scan.start_rad, scan.step_rad, &scan.ranges);
    }
    let map = PlacedMap {
        grid: MapGrid {
            width: grid.width,
            height: grid.height,
            resolution_m: args.resolution,
            free_probability: grid
                .occupancy()
                .iter()
                .map(|&p| if p < 0.0 { -1.0 } else { 1.0 - p })
                .collect(),
        },
        origin_x_m: grid.origin_x_m,
        origin_y_m: grid.origin_y_m,
    };
    let image = write_ros_map(&args.output, &map, MapMode::Trinary)
        .with_context(|| format!("writing {}", args.output.display()))?;
    if let Some(path) = &args.mcap {
        let mut out = McapWriter::create(path, &WriterOptions::default())?;
        let t = placed.first().map_or(0, |p| p.1.time_ns);
        out.write(topics::MAP, t, &map.occupancy_grid_message(t)?)?;
        out.finish()?;
    }
    eprintln!(
        "{} scans of {} at poses from {} -> {} + {}: {} x {} cells of {} m, origin ({:.2}, {:.2}) m",
        placed.len(),
        input.display(),
        args.pose_topic,
        args.output.display(),
        image.display(),
        map.grid.width,
        map.grid.height,
        args.resolution,
        map.origin_x_m,
        map.origin_y_m
    );
    Ok(ExitCode::SUCCESS)
}
