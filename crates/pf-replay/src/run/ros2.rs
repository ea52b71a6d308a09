//! Replaying a ROS 2 bag (rosbag2 MCAP: CDR messages, `ros2msg` schemas): which topics feed
//! the filter, the laser mount and map they imply, and the [`Event`]s their messages are.
//!
//! - Scans: any `sensor_msgs/msg/LaserScan` topic, the one `--scan-topic` names or the only
//!   one there is (several and none chosen is an error listing them).
//! - Odometry: the `odom -> base_link` transforms on `/tf` when the bag has them (AMCL's way:
//!   it looks that transform up at each scan's stamp), else a `nav_msgs/msg/Odometry` topic
//!   (the only one, or `/odom` among several); `--odom-from tf|topic` and `--odom-topic`
//!   choose. Either way each scan takes the odometry **at its own stamp** ([`at_stamp`]): the
//!   sample of that stamp, or the interpolation of the two around it; a converted Wean log
//!   thereby replays with every `L` record's own pose, as its JSON recording does.
//! - Numbers: metres, float32 ranges and quaternions are read back as the short decimals the
//!   recording was written from where one converts to exactly the bag's value ([`decimal`]),
//!   so a converted log gives the filter the very numbers of its JSON replay.
//! - The laser mount: the chain `base_link -> <scan frame>` on `/tf_static` or `/tf` (the
//!   latest transforms when the first scan comes, or the first after it), see [`mount`]; its
//!   forward offset replaces `sensor.laser_offset_cm`.
//! - The map: the first `nav_msgs/msg/OccupancyGrid` on `/map` (or the only grid topic),
//!   unless `--map` is given.
//! - Times: each message's `header.stamp` (a transform's own stamp), the log time where the
//!   stamp is zero; a stamp more than [`MAX_STAMP_SKEW_NS`] from the log time is an error
//!   naming the topic, since one of the two clocks is then wrong and the filter would
//!   order odometry and scans by the wrong one.
//!
//! The probe reads only the start of the bag (up to the first scan, its mount and the map);
//! the replay then reads every message once, in log-time order, like a JSON recording.

pub mod at_stamp;
pub mod decimal;
pub mod mount;
pub mod tf;

use std::collections::HashMap;
use std::path::Path;

use anyhow::{Context, bail};
use pf_core::Pose2;
use pf_msgs::foxglove::{FrameTransform, FrameTransforms, Quaternion, Timestamp, Vector3};
use pf_msgs::ros2::Ros2Message;
use pf_msgs::ros2::types::{
    LaserScan, OccupancyGrid, Odometry, Quaternion as RosQuaternion, TfMessage, Time,
};
use pf_msgs::{MapGrid, MessageReader, RawMessage, frames, topics};

use self::at_stamp::AtScanStamp;
use self::mount::LaserMount;
use self::tf::{Rigid, TfTree};
use super::event::{Event, TopicCount, describe_topics};

/// The most a `header.stamp` may differ from its message's log time, ns (2 s).
pub const MAX_STAMP_SKEW_NS: u64 = 2_000_000_000;

/// True if the recording is a ROS 2 bag: it has a ROS 2 message type (`pkg/msg/Type`) and
/// none of the scan channels of our JSON profile. Each message's encoding is checked when it
/// is decoded (`cdr`).
pub fn is_ros2(topics: &[TopicCount]) -> bool {
    let json_scans = [topics::RAW_LASER, topics::SCAN].map(|t| {
        topics
            .iter()
            .any(|c| c.topic == t && !c.schema.contains("/msg/"))
    });
    !json_scans.contains(&true) && topics.iter().any(|c| c.schema.contains("/msg/"))
}

/// Which topics the user chose (`--scan-topic`, `--odom-topic`, `--odom-from`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TopicChoice {
    pub scan_topic: Option<String>,
    pub odom_topic: Option<String>,
    /// `None`: TF when it carries `odom -> base_link`, else the Odometry topic.
    pub odom_from: Option<OdomFrom>,
}

/// `--odom-from`: which kind of odometry a ROS 2 replay reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum OdomFrom {
    /// The `odom -> base_link` transforms on `/tf` (what AMCL looks up).
    Tf,
    /// A `nav_msgs/msg/Odometry` topic (`--odom-topic`, the only one, or `/odom`).
    Topic,
}

/// Where a ROS 2 replay's odometry comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum OdometryFrom {
    /// A `nav_msgs/msg/Odometry` topic.
    Topic(String),
    /// `odom -> base_link` on the `tf2_msgs/msg/TFMessage` topics other than `/tf_static`.
    Tf,
    /// Neither: the filter runs on scans alone.
    Nothing,
}

/// What a ROS 2 replay reads, decided by [`probe`].
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub scan_topic: String,
    /// The scans' `header.frame_id`.
    pub scan_frame: String,
    pub odometry: OdometryFrom,
    pub mount: LaserMount,
    /// The bag's own `base_link -> scan frame` transform (3-D), for the output's `/tf_static`.
    pub base_from_laser: Rigid,
}

impl Plan {
    /// The output's `/tf_static`: the bag's laser mount as it is (so the passed-through
    /// scans, in their own frame, sit where the bag puts them).
    pub fn static_tf_message(&self, time_ns: u64) -> FrameTransforms {
        let [x, y, z] = self.base_from_laser.translation_m;
        let [qx, qy, qz, qw] = self.base_from_laser.rotation;
        FrameTransforms {
            transforms: vec![FrameTransform {
                timestamp: Timestamp::from_ns(time_ns),
                parent_frame_id: frames::BASE_LINK.to_owned(),
                child_frame_id: self.scan_frame.clone(),
                translation: Vector3 { x, y, z },
                rotation: Quaternion {
                    x: qx,
                    y: qy,
                    z: qz,
                    w: qw,
                },
            }],
        }
    }

    /// One line for the `pf.params` record and messages.
    pub fn describe(&self) -> String {
        let odometry = match &self.odometry {
            OdometryFrom::Topic(t) => t.clone(),
            OdometryFrom::Tf => format!("{} {} -> {}", topics::TF, frames::ODOM, frames::BASE_LINK),
            OdometryFrom::Nothing => "none".to_owned(),
        };
        format!(
            "ros2: scans {} (frame {}), odometry {odometry}",
            self.scan_topic, self.scan_frame
        )
    }
}

/// What the probe of a ROS 2 bag found.
#[derive(Debug, Clone)]
pub struct Ros2Probe {
    pub plan: Plan,
    /// The map and its origin (m) when it was read from the bag.
    pub map: Option<(MapGrid, (f64, f64))>,
    pub warnings: Vec<String>,
}

fn topics_of_type<'a>(topics: &'a [TopicCount], type_name: &str) -> Vec<&'a str> {
    topics
        .iter()
        .filter(|t| t.schema == type_name)
        .map(|t| t.topic.as_str())
        .collect()
}

/// A topic of `type_name`: the one `chosen` names, else the only one, else `preferred` (if
/// any) among several. `Ok(None)` when there is none and none was chosen.
fn pick_topic(
    input: &Path,
    topics: &[TopicCount],
    type_name: &str,
    chosen: Option<&str>,
    option: &str,
    preferred: Option<&str>,
) -> anyhow::Result<Option<String>> {
    let found = topics_of_type(topics, type_name);
    if let Some(chosen) = chosen {
        if found.contains(&chosen) {
            return Ok(Some(chosen.to_owned()));
        }
        bail!(
            "{}: {option} {chosen}: no {type_name} topic of that name; the {type_name} topics \
             are: {}. The file has: {}",
            input.display(),
            if found.is_empty() {
                "none".to_owned()
            } else {
                found.join(", ")
            },
            describe_topics(topics)
        );
    }
    match found.as_slice() {
        [] => Ok(None),
        [only] => Ok(Some((*only).to_owned())),
        several if preferred.is_some_and(|p| several.contains(&p)) => {
            Ok(preferred.map(str::to_owned))
        }
        several => bail!(
            "{}: {} {type_name} topics ({}): choose one with {option}",
            input.display(),
            several.len(),
            several.join(", ")
        ),
    }
}

/// Chooses the topics, then reads the bag's start for the first scan's frame, the laser
/// mount and (when `need_map`) the map.
pub fn probe(
    input: &Path,
    topics: &[TopicCount],
    choice: &TopicChoice,
    need_map: bool,
) -> anyhow::Result<Ros2Probe> {
    let mut warnings = Vec::new();
    let scan_type = LaserScan::TYPE_NAME;
    let Some(scan_topic) = pick_topic(
        input,
        topics,
        scan_type,
        choice.scan_topic.as_deref(),
        "--scan-topic",
        None,
    )?
    else {
        bail!(
            "{}: no {scan_type} topic: nothing to localize with. The file has: {}",
            input.display(),
            describe_topics(topics)
        );
    };
    if choice.odom_topic.is_some() && choice.odom_from == Some(OdomFrom::Tf) {
        bail!("--odom-topic and --odom-from tf contradict each other: choose one");
    }
    let odom_topic = pick_topic(
        input,
        topics,
        Odometry::TYPE_NAME,
        choice.odom_topic.as_deref(),
        "--odom-topic",
        Some(topics::ODOM),
    )?;
    let dynamic_tf = topics
        .iter()
        .any(|t| t.schema == TfMessage::TYPE_NAME && t.topic != topics::TF_STATIC);
    // `None`: decided by the bag's start (TF if it shows `odom -> base_link`).
    let odometry = match (choice.odom_from, &odom_topic) {
        (Some(OdomFrom::Tf), _) => Some(OdometryFrom::Tf),
        (Some(OdomFrom::Topic), None) => bail!(
            "{}: --odom-from topic: no {} topic. The file has: {}",
            input.display(),
            Odometry::TYPE_NAME,
            describe_topics(topics)
        ),
        (Some(OdomFrom::Topic), Some(topic)) => Some(OdometryFrom::Topic(topic.clone())),
        (None, Some(topic)) if choice.odom_topic.is_some() => {
            Some(OdometryFrom::Topic(topic.clone()))
        }
        (None, _) if dynamic_tf => None,
        (None, Some(topic)) => Some(OdometryFrom::Topic(topic.clone())),
        (None, None) => {
            warnings.push(format!(
                "{}: no {} topic and no {}: the filter runs without motion updates",
                input.display(),
                Odometry::TYPE_NAME,
                topics::TF
            ));
            Some(OdometryFrom::Nothing)
        }
    };
    let map_topic = if need_map {
        let topic = pick_topic(
            input,
            topics,
            OccupancyGrid::TYPE_NAME,
            None,
            "--map FILE (a map_server YAML) or a bag whose grid is on /map; or",
            Some(topics::MAP),
        )?;
        if topic.is_none() {
            bail!(
                "{}: no {} topic (and no --map FILE given). The file has: {}",
                input.display(),
                OccupancyGrid::TYPE_NAME,
                describe_topics(topics)
            );
        }
        topic
    } else {
        None
    };

    let mut tree = TfTree::default();
    let mut scan_frame: Option<String> = None;
    let mut base_from_laser: Option<Rigid> = None;
    let mut map = None;
    let mut counts: HashMap<String, u64> = HashMap::new();
    // Whether a dynamic `odom -> base_link` was seen, and the log time of the first scan.
    let mut odom_tf_seen = false;
    let mut first_scan_ns: Option<u64> = None;
    for message in MessageReader::open(input)? {
        let message = match message {
            Ok(m) => m,
            Err(e @ pf_msgs::Error::Truncated { .. }) => {
                warnings.push(format!("{e} (while looking for the laser mount and map)"));
                break;
            }
            Err(e) => return Err(e.into()),
        };
        let index = next_index(&mut counts, message.topic());
        let topic = message.topic();
        if message.schema_name() == TfMessage::TYPE_NAME {
            let tf: TfMessage = decode(&message, index, input)?;
            for t in &tf.transforms {
                let r = &t.transform.rotation;
                let p = &t.transform.translation;
                let Some(rigid) = Rigid::new([p.x, p.y, p.z], [r.x, r.y, r.z, r.w]) else {
                    bail!(
                        "{}: message {index} on {topic}: the transform {} -> {} is not a rigid \
                         transform (translation {p:?}, rotation {r:?})",
                        input.display(),
                        t.header.frame_id,
                        t.child_frame_id
                    );
                };
                tree.insert(&t.header.frame_id, &t.child_frame_id, rigid);
                odom_tf_seen |= topic != topics::TF_STATIC
                    && t.header.frame_id == frames::ODOM
                    && t.child_frame_id == frames::BASE_LINK;
            }
        } else if topic == scan_topic && scan_frame.is_none() {
            let scan: LaserScan = decode(&message, index, input)?;
            scan_frame = Some(scan.header.frame_id);
            first_scan_ns = Some(message.log_time_ns);
        } else if map_topic.as_deref() == Some(topic) && map.is_none() {
            let grid: OccupancyGrid = decode(&message, index, input)?;
            map = Some(
                map_of(&grid)
                    .with_context(|| format!("{}: message {index} on {topic}", input.display()))?,
            );
        }
        if let Some(frame) = &scan_frame {
            if base_from_laser.is_none() {
                base_from_laser = tree.lookup(frames::BASE_LINK, frame);
            }
        }
        // TF odometry shows within a few seconds of the first scan if the bag has it.
        let odometry_known = odometry.is_some()
            || odom_tf_seen
            || first_scan_ns.is_some_and(|t| message.log_time_ns > t + MAX_STAMP_SKEW_NS);
        if base_from_laser.is_some() && (map.is_some() || map_topic.is_none()) && odometry_known {
            break;
        }
    }
    let Some(scan_frame) = scan_frame else {
        bail!(
            "{}: no message on {scan_topic} could be read. The file has: {}",
            input.display(),
            describe_topics(topics)
        );
    };
    let Some(base_from_laser) = base_from_laser else {
        bail!(
            "{}: no transform from {} to the laser frame {scan_frame} of {scan_topic} on {} or \
             {} (transforms seen: {}). A bag needs the laser mount, e.g. from \
             robot_state_publisher",
            input.display(),
            frames::BASE_LINK,
            topics::TF_STATIC,
            topics::TF,
            tree.describe()
        );
    };
    let mount = LaserMount::from_rigid(&base_from_laser).map_err(|what| {
        anyhow::anyhow!(
            "{}: the mount {} -> {scan_frame}: {what}",
            input.display(),
            frames::BASE_LINK
        )
    })?;
    if mount.left_cm.abs() > 0.5 {
        warnings.push(format!(
            "{}: the laser {scan_frame} is {:.1} cm to the side of {}; the filter models only \
             a forward offset ({:.1} cm) and ignores the sideways one",
            input.display(),
            mount.left_cm,
            frames::BASE_LINK,
            mount.forward_cm
        ));
    }
    if map_topic.is_some() && map.is_none() {
        bail!(
            "{}: no message on {} could be read (and no --map FILE given)",
            input.display(),
            map_topic.unwrap_or_default()
        );
    }
    let odometry = match (odometry, odom_topic) {
        (Some(decided), _) => decided,
        (None, Some(topic)) if !odom_tf_seen => OdometryFrom::Topic(topic),
        (None, _) => OdometryFrom::Tf,
    };
    Ok(Ros2Probe {
        plan: Plan {
            scan_topic,
            scan_frame,
            odometry,
            mount,
            base_from_laser,
        },
        map,
        warnings,
    })
}

fn next_index(counts: &mut HashMap<String, u64>, topic: &str) -> u64 {
    match counts.get_mut(topic) {
        Some(n) => {
            *n += 1;
            *n - 1
        }
        None => {
            counts.insert(topic.to_owned(), 1);
            0
        }
    }
}

fn decode<M: Ros2Message>(message: &RawMessage, index: u64, input: &Path) -> anyhow::Result<M> {
    message.decode_ros2::<M>(index).with_context(|| {
        format!(
            "{}: a schema this reader cannot decode, or a damaged message",
            input.display()
        )
    })
}

/// A resolution stored as float32 (0.05 becomes 0.0500000007): the shortest decimal that
/// reads back as the same float32, so a 5 cm map has 5 cm cells.
fn f32_decimal(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(f64::from(v))
}

/// The map of an OccupancyGrid (percent, -1 unknown, row 0 at the origin) and its origin.
fn map_of(grid: &OccupancyGrid) -> anyhow::Result<(MapGrid, (f64, f64))> {
    let info = &grid.info;
    let (width, height) = (info.width as usize, info.height as usize);
    if grid.data.len() != width * height {
        bail!(
            "the grid has {} cells for {width} x {height}",
            grid.data.len()
        );
    }
    let yaw = info.origin.orientation.yaw();
    if yaw.abs() > 1e-9 {
        bail!("the grid is rotated by {yaw} rad: expected an axis-aligned grid");
    }
    if !(info.resolution.is_finite() && info.resolution > 0.0) {
        bail!("the grid's resolution is {} m", info.resolution);
    }
    let free_probability = grid
        .data
        .iter()
        .map(|&p| pf_maps::free_from_percent(p))
        .collect();
    let map = MapGrid {
        width,
        height,
        resolution_m: f32_decimal(info.resolution),
        free_probability,
    };
    Ok((map, (info.origin.position.x, info.origin.position.y)))
}

/// Turns the messages of a ROS 2 bag into filter events under a [`Plan`].
#[derive(Debug)]
pub struct Ros2Events {
    plan: Plan,
    counts: HashMap<String, u64>,
    /// Pairs each scan with the odometry at its stamp (`None` without odometry).
    at_stamp: Option<AtScanStamp>,
}

/// A planar pose the bag states in metres, in cm ([`decimal`]).
fn pose_cm(x_m: f64, y_m: f64, rotation: &RosQuaternion) -> Pose2 {
    Pose2::new(
        decimal::cm_from_m(x_m),
        decimal::cm_from_m(y_m),
        decimal::yaw_rad_of(rotation),
    )
}

impl Ros2Events {
    pub fn new(plan: Plan) -> Self {
        let at_stamp = (plan.odometry != OdometryFrom::Nothing).then(AtScanStamp::default);
        Self {
            plan,
            counts: HashMap::new(),
            at_stamp,
        }
    }

    /// The end of the bag (or of the replayed window): the scans still waiting for a later
    /// odometry pose go out with the last one.
    pub fn finish(&mut self, out: &mut Vec<Event>) {
        if let Some(at_stamp) = &mut self.at_stamp {
            at_stamp.finish(out);
        }
    }

    /// The events a message releases: a scan waits for the odometry at its stamp
    /// ([`at_stamp`]), and an odometry pose (an Odometry message or an `odom -> base_link`
    /// transform of a `/tf` message) releases the scans it completes and the odometry before
    /// them.
    pub fn events_of(
        &mut self,
        message: &RawMessage,
        input: &Path,
        out: &mut Vec<Event>,
    ) -> anyhow::Result<()> {
        let topic = message.topic();
        let is_scan = topic == self.plan.scan_topic;
        let is_odom = matches!(&self.plan.odometry, OdometryFrom::Topic(t) if t == topic);
        let is_tf = self.plan.odometry == OdometryFrom::Tf
            && topic != topics::TF_STATIC
            && message.schema_name() == TfMessage::TYPE_NAME;
        if !(is_scan || is_odom || is_tf) {
            return Ok(());
        }
        let index = next_index(&mut self.counts, topic);
        if is_scan {
            let scan: LaserScan = decode(message, index, input)?;
            let scan = self.scan_event(scan, message, index, input)?;
            match &mut self.at_stamp {
                Some(at_stamp) => at_stamp.scan(scan, out),
                None => out.push(scan),
            }
            return Ok(());
        }
        let Some(at_stamp) = &mut self.at_stamp else {
            return Ok(());
        };
        if is_odom {
            let odom: Odometry = decode(message, index, input)?;
            let p = &odom.pose.pose;
            let time_ns = stamp_ns(&odom.header.stamp, message, index, input)?;
            let pose = pose_cm(p.position.x, p.position.y, &p.orientation);
            at_stamp.sample(time_ns, pose, out);
        } else {
            let tf: TfMessage = decode(message, index, input)?;
            for t in tf.transforms.iter().filter(|t| {
                t.header.frame_id == frames::ODOM && t.child_frame_id == frames::BASE_LINK
            }) {
                let p = &t.transform.translation;
                let time_ns = stamp_ns(&t.header.stamp, message, index, input)?;
                at_stamp.sample(time_ns, pose_cm(p.x, p.y, &t.transform.rotation), out);
            }
        }
        Ok(())
    }

    fn scan_event(
        &self,
        scan: LaserScan,
        message: &RawMessage,
        index: u64,
        input: &Path,
    ) -> anyhow::Result<Event> {
        let where_ = || {
            format!(
                "{}: message {index} on {}",
                input.display(),
                message.topic()
            )
        };
        if scan.header.frame_id != self.plan.scan_frame {
            bail!(
                "{}: the scan is in frame {}, the topic's first scan in {}: one laser per topic",
                where_(),
                scan.header.frame_id,
                self.plan.scan_frame
            );
        }
        let finite = [scan.angle_min, scan.angle_max, scan.angle_increment]
            .iter()
            .all(|a| a.is_finite());
        if scan.ranges.is_empty() || !finite {
            bail!(
                "{}: {} ranges, angle_min {}, angle_max {}, angle_increment {}; a scan needs \
                 at least one range and finite angles",
                where_(),
                scan.ranges.len(),
                scan.angle_min,
                scan.angle_max,
                scan.angle_increment
            );
        }
        let (geometry, reversed) = self.plan.mount.geometry(
            scan.ranges.len(),
            scan.angle_min,
            scan.angle_max,
            scan.angle_increment,
        );
        let to_cm = |&r: &f32| decimal::range_cm_from_m(r);
        let ranges_cm = if reversed {
            scan.ranges.iter().rev().map(to_cm).collect()
        } else {
            scan.ranges.iter().map(to_cm).collect()
        };
        Ok(Event::Scan {
            time_ns: stamp_ns(&scan.header.stamp, message, index, input)?,
            odom: None,
            geometry,
            ranges_cm,
        })
    }
}

/// The time of a message: its stamp, or its log time where the stamp is zero; an error when
/// they differ by more than [`MAX_STAMP_SKEW_NS`].
fn stamp_ns(stamp: &Time, message: &RawMessage, index: u64, input: &Path) -> anyhow::Result<u64> {
    let log = message.log_time_ns;
    if *stamp == Time::default() {
        return Ok(log);
    }
    let Some(ns) = stamp.to_ns() else {
        bail!(
            "{}: message {index} on {}: header.stamp {}.{:09} s is before 1970",
            input.display(),
            message.topic(),
            stamp.sec,
            stamp.nanosec
        );
    };
    if ns.abs_diff(log) > MAX_STAMP_SKEW_NS {
        bail!(
            "{}: message {index} on {}: header.stamp {:.3} s and the log time {:.3} s differ by \
             {:.3} s (more than {} s): one of the recording's clocks is wrong (a simulated clock \
             recorded without use_sim_time?)",
            input.display(),
            message.topic(),
            pf_msgs::secs_from_ns(ns),
            pf_msgs::secs_from_ns(log),
            pf_msgs::secs_from_ns(ns.abs_diff(log)),
            MAX_STAMP_SKEW_NS / 1_000_000_000
        );
    }
    Ok(ns)
}
