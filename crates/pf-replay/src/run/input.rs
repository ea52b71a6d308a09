//! What a recording holds, its map, and the odometry and scan events the filter consumes.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use pf_core::{Pose2, ScanGeometry};
use pf_msgs::custom::{RawLaser, RawOdometry};
use pf_msgs::foxglove::{LaserScan, PoseInFrame};
use pf_msgs::{MapGrid, MessageReader, RawMessage, ReadOrder, topics};

pub use super::event::{Event, TopicCount, describe_topics};
use super::ros2::{self, Plan as Ros2Plan, Ros2Events, TopicChoice};

/// A `/scan` geometry whose every beam is within this of the Wean laser's is taken as
/// exactly [`ScanGeometry::wean`]: `foxglove.LaserScan` stores only the first and last angle,
/// and the increment recomputed from them differs from `pi / 180` in the last bits, which would
/// move some beams across a heading bin boundary of the range table.
pub const SNAP_TO_WEAN_RAD: f64 = 1e-9;

/// Where the filter's odometry and ranges come from (see the `run` module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OdometrySource {
    /// `/robotlog/odometry` and `/robotlog/laser` (cm, the original records).
    RawRecords,
    /// `/odom` and `/scan` (metres).
    Topics,
    /// A ROS 2 bag: the topics and transforms of [`Probe::ros2`].
    Ros2,
}

impl OdometrySource {
    pub fn describe(self) -> &'static str {
        match self {
            Self::RawRecords => "raw robotlog records (/robotlog/odometry, /robotlog/laser)",
            Self::Topics => "/odom and /scan",
            Self::Ros2 => "a ROS 2 bag's LaserScan and Odometry topics or TF",
        }
    }
}

/// Where the map came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MapSource {
    /// The recording's `/map` channel.
    Recording,
    /// A `--map` file.
    File(PathBuf),
}

/// What the first look at a recording found.
#[derive(Debug, Clone)]
pub struct Probe {
    pub topics: Vec<TopicCount>,
    pub map: MapGrid,
    /// Where the map's cell (0, 0) corner lies in the `map` frame, m (0, 0 for `wean.dat`
    /// and a recording's `/map`). The filter works in the grid's own frame (corner at 0, 0);
    /// [`super::frame::MapShift`] moves what it writes into the `map` frame.
    pub map_origin_m: (f64, f64),
    pub map_source: MapSource,
    pub source: OdometrySource,
    /// The topics, laser mount and odometry of a ROS 2 bag (`source == Ros2`).
    pub ros2: Option<Ros2Plan>,
    /// Number of scans to filter (before any time window), for the progress bar.
    pub scan_count: u64,
    /// Problems worth a warning (not errors).
    pub warnings: Vec<String>,
}

/// Lists the channels, checks that there is something to localize with, and reads the map.
/// `choice` (`--scan-topic`, `--odom-topic`) is for ROS 2 bags only.
pub fn probe(input: &Path, map_file: Option<&Path>, choice: &TopicChoice) -> anyhow::Result<Probe> {
    let topics = list_channels(input)?;
    if ros2::is_ros2(&topics) {
        return probe_ros2(input, map_file, choice, topics);
    }
    if let Some(option) = [
        choice.scan_topic.as_ref().map(|_| "--scan-topic"),
        choice.odom_topic.as_ref().map(|_| "--odom-topic"),
    ]
    .into_iter()
    .flatten()
    .next()
    {
        bail!(
            "{}: {option} is for ROS 2 bags; this recording uses our JSON topics ({})",
            input.display(),
            describe_topics(&topics)
        );
    }
    let mut warnings = Vec::new();
    let count = |topic: &str| count_of(&topics, topic);
    let source = if count(topics::RAW_LASER) > 0 {
        OdometrySource::RawRecords
    } else {
        OdometrySource::Topics
    };
    if count(topics::SCAN) == 0 && source == OdometrySource::Topics {
        bail!(
            "{}: no {} messages (nor {}): nothing to localize with. The file has: {}",
            input.display(),
            topics::SCAN,
            topics::RAW_LASER,
            describe_topics(&topics)
        );
    }
    let (map, map_origin_m, map_source) = match map_file {
        Some(path) => map_from_file(path)?,
        None => {
            if count(topics::MAP) == 0 {
                bail!(
                    "{}: no {} message (and no --map FILE given). The file has: {}",
                    input.display(),
                    topics::MAP,
                    describe_topics(&topics)
                );
            }
            // The recording's `/map` and where its corner lies (a converted log with a ROS
            // `--map` has a non-zero origin).
            let placed = pf_maps::PlacedMap::from_mcap(input)?;
            (
                placed.grid,
                (placed.origin_x_m, placed.origin_y_m),
                MapSource::Recording,
            )
        }
    };
    if source == OdometrySource::Topics && count(topics::ODOM) == 0 {
        warnings.push(format!(
            "{}: no {} messages: the filter runs without motion updates",
            input.display(),
            topics::ODOM
        ));
    }
    let scan_topic = match source {
        OdometrySource::RawRecords => topics::RAW_LASER,
        _ => topics::SCAN,
    };
    Ok(Probe {
        scan_count: count(scan_topic),
        topics,
        map,
        map_origin_m,
        map_source,
        source,
        ros2: None,
        warnings,
    })
}

fn count_of(topics: &[TopicCount], topic: &str) -> u64 {
    topics
        .iter()
        .filter(|t| t.topic == topic)
        .map(|t| t.count)
        .sum()
}

/// A `--map` file, its origin and source.
fn map_from_file(path: &Path) -> anyhow::Result<(MapGrid, (f64, f64), MapSource)> {
    let placed = pf_maps::load_placed(path)?;
    Ok((
        placed.grid,
        (placed.origin_x_m, placed.origin_y_m),
        MapSource::File(path.to_owned()),
    ))
}

/// [`probe`] of a ROS 2 bag (see [`ros2`]).
fn probe_ros2(
    input: &Path,
    map_file: Option<&Path>,
    choice: &TopicChoice,
    topics: Vec<TopicCount>,
) -> anyhow::Result<Probe> {
    let found = ros2::probe(input, &topics, choice, map_file.is_none())?;
    let (map, map_origin_m, map_source) = match (map_file, found.map) {
        (Some(path), _) => map_from_file(path)?,
        (None, Some((grid, origin_m))) => (grid, origin_m, MapSource::Recording),
        (None, None) => bail!("{}: no map in the bag and no --map FILE", input.display()),
    };
    Ok(Probe {
        scan_count: count_of(&topics, &found.plan.scan_topic),
        topics,
        map,
        map_origin_m,
        map_source,
        source: OdometrySource::Ros2,
        ros2: Some(found.plan),
        warnings: found.warnings,
    })
}

impl Probe {
    /// The map as pf-core's occupancy grid (`input` names the recording in the error).
    pub fn grid(&self, input: &Path) -> anyhow::Result<pf_core::OccupancyGrid> {
        let map = &self.map;
        pf_core::OccupancyGrid::from_free_probability(
            map.width,
            map.height,
            map.resolution_m * 100.0,
            &map.free_probability,
        )
        .with_context(|| format!("the map of {}", input.display()))
    }
}

/// Channels and counts: from the summary where there is one, else by reading the file up to
/// its end or its damage.
fn list_channels(input: &Path) -> anyhow::Result<Vec<TopicCount>> {
    match pf_msgs::list_topics(input) {
        Ok(list) => Ok(list
            .into_iter()
            .map(|(topic, schema, count)| TopicCount {
                topic,
                schema,
                count,
            })
            .collect()),
        Err(pf_msgs::Error::Truncated { .. }) => {
            let mut found: Vec<TopicCount> = Vec::new();
            let reader = MessageReader::open_with_order(input, ReadOrder::File)?;
            for message in reader {
                let message = match message {
                    Ok(m) => m,
                    // A bag written as one chunk (rosbags, small recordings) and cut loses
                    // every message: say so rather than "no scans".
                    Err(e) if found.is_empty() => {
                        return Err(e).context("no message could be read before the damage");
                    }
                    Err(_) => break,
                };
                match found
                    .iter_mut()
                    .find(|t| t.topic == message.topic() && t.schema == message.schema_name())
                {
                    Some(t) => t.count += 1,
                    None => found.push(TopicCount {
                        topic: message.topic().to_owned(),
                        schema: message.schema_name().to_owned(),
                        count: 1,
                    }),
                }
            }
            found.sort_by(|a, b| (&a.topic, &a.schema).cmp(&(&b.topic, &b.schema)));
            Ok(found)
        }
        Err(e) => Err(e).with_context(|| format!("reading {}", input.display())),
    }
}

fn decode<M: pf_msgs::Message>(message: &RawMessage, input: &Path) -> anyhow::Result<M> {
    message
        .decode::<M>()
        .with_context(|| format!("reading {}", input.display()))
}

/// Turns messages into [`Event`]s, for either kind of recording: one event stream into one
/// pipeline.
#[derive(Debug)]
pub enum Events {
    /// Our JSON topics (stateless).
    Json(OdometrySource),
    /// A ROS 2 bag (counts messages per topic for error messages).
    Ros2(Box<Ros2Events>),
}

impl Events {
    /// The decoder for what `probe` found.
    pub fn new(probe: &Probe) -> Self {
        match &probe.ros2 {
            Some(plan) => Self::Ros2(Box::new(Ros2Events::new(plan.clone()))),
            None => Self::Json(probe.source),
        }
    }

    /// Appends the events still held back at the end of the input to `out` (a ROS 2 bag's
    /// scans waiting for later odometry).
    pub fn finish(&mut self, out: &mut Vec<Event>) {
        if let Self::Ros2(events) = self {
            events.finish(out);
        }
    }

    /// Appends the events `message` stands for to `out` (none, one, or for a ROS 2 bag
    /// those it releases: see [`ros2::at_stamp`]).
    pub fn events_of(
        &mut self,
        message: &RawMessage,
        input: &Path,
        out: &mut Vec<Event>,
    ) -> anyhow::Result<()> {
        match self {
            Self::Json(source) => out.extend(event_of(message, *source, input)?),
            Self::Ros2(events) => events.events_of(message, input, out)?,
        }
        Ok(())
    }
}

/// The event a message of our JSON topics stands for under `source`, if any.
pub fn event_of(
    message: &RawMessage,
    source: OdometrySource,
    input: &Path,
) -> anyhow::Result<Option<Event>> {
    let time_ns = message.log_time_ns;
    let event = match (source, message.topic()) {
        (OdometrySource::RawRecords, topics::RAW_ODOMETRY) => {
            let o: RawOdometry = decode(message, input)?;
            Event::Odometry {
                time_ns,
                pose: Pose2::new(o.x_cm, o.y_cm, o.theta_rad),
            }
        }
        (OdometrySource::RawRecords, topics::RAW_LASER) => {
            let l: RawLaser = decode(message, input)?;
            let ranges_cm = l.ranges_cm.iter().map(|&r| r as f32).collect();
            // The robotlog format's laser: 180 ranges, one degree apart, from -90 degrees.
            let geometry = ScanGeometry::wean();
            Event::Scan {
                time_ns,
                odom: Some(Pose2::new(l.x_cm, l.y_cm, l.theta_rad)),
                ranges_cm: check_ranges(ranges_cm, &geometry, message, input)?,
                geometry,
            }
        }
        (OdometrySource::Topics, topics::ODOM) => {
            let p: PoseInFrame = decode(message, input)?;
            let position = &p.pose.position;
            Event::Odometry {
                time_ns,
                pose: Pose2::new(
                    position.x * 100.0,
                    position.y * 100.0,
                    p.pose.orientation.yaw(),
                ),
            }
        }
        (OdometrySource::Topics, topics::SCAN) => {
            let scan: LaserScan = decode(message, input)?;
            let geometry = scan_geometry(&scan, message, input)?;
            let ranges_cm = scan.ranges.iter().map(|&r| (r * 100.0) as f32).collect();
            Event::Scan {
                time_ns,
                odom: None,
                ranges_cm: check_ranges(ranges_cm, &geometry, message, input)?,
                geometry,
            }
        }
        _ => return Ok(None),
    };
    Ok(Some(event))
}

/// The geometry of a `foxglove.LaserScan`: `ranges.len()` beams from `start_angle` to
/// `end_angle` (inclusive), snapped to [`ScanGeometry::wean`] within [`SNAP_TO_WEAN_RAD`].
fn scan_geometry(
    scan: &LaserScan,
    message: &RawMessage,
    input: &Path,
) -> anyhow::Result<ScanGeometry> {
    if !(scan.start_angle.is_finite() && scan.end_angle.is_finite()) || scan.ranges.is_empty() {
        bail!(
            "{}: {} at {} ns: {} ranges from {} to {} rad; a scan needs at least one range and \
             finite start and end angles",
            input.display(),
            message.topic(),
            message.log_time_ns,
            scan.ranges.len(),
            scan.start_angle,
            scan.end_angle
        );
    }
    let geometry =
        ScanGeometry::from_start_end(scan.ranges.len(), scan.start_angle, scan.end_angle);
    let wean = ScanGeometry::wean();
    Ok(if geometry.same_beams(&wean, SNAP_TO_WEAN_RAD) {
        wean
    } else {
        geometry
    })
}

fn check_ranges(
    ranges: Vec<f32>,
    geometry: &ScanGeometry,
    message: &RawMessage,
    input: &Path,
) -> anyhow::Result<Vec<f32>> {
    if ranges.len() != geometry.beams {
        bail!(
            "{}: {} at {} ns has {} ranges; its laser has {} beams",
            input.display(),
            message.topic(),
            message.log_time_ns,
            ranges.len(),
            geometry.beams
        );
    }
    Ok(ranges)
}
