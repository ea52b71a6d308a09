//! The first stage of the conversion: read and parse the log and serialise every message to
//! JSON (or ROS 2 CDR, [`crate::wire`]), in a thread of its own, so that the writer thread
//! spends its time compressing.

use crate::error::Result;
use crate::map_meta::LoadedMap;
use crate::provenance::hex;
use crate::summary::TopicCounts;
use crate::wire::{self, Profile};
use crate::{fast_json, messages};
use pf_msgs::custom::{RawLaser, RawOdometry};
use pf_msgs::foxglove::{FrameTransforms, Grid, LaserScan, PoseInFrame};
use pf_msgs::ros2::types::{self as ros2_types, OccupancyGrid, Odometry, StringMsg, TfMessage};
use pf_msgs::ros2::{self, Ros2Message};
use pf_msgs::{ChannelInfo, Message, RawMessage, ns_from_secs, topics};
use robotlog::{Entry, LogReader, Record};
use sha2::{Digest, Sha256};
use std::sync::Arc;
use std::sync::mpsc::SyncSender;

/// Records per batch sent to the writer: large enough to make the channel cost nothing,
/// small enough to keep both threads busy.
const BATCH_RECORDS: usize = 64;

/// A batch of serialised messages in write order.
pub(super) type Batch = Vec<RawMessage>;

/// What the reading stage learned about the log.
#[derive(Debug)]
pub(super) struct Produced {
    pub reader: LogReader,
    pub counts: TopicCounts,
    /// SHA-256 of the text the kept lines rebuild.
    pub text_sha256: String,
    pub first_ts_secs: Option<f64>,
    pub last_ts_secs: f64,
}

struct Channels {
    map: Arc<ChannelInfo>,
    odom: Arc<ChannelInfo>,
    scan: Arc<ChannelInfo>,
    tf: Arc<ChannelInfo>,
    tf_static: Arc<ChannelInfo>,
    raw_odometry: Arc<ChannelInfo>,
    raw_laser: Arc<ChannelInfo>,
}

const TOPICS: usize = 7;

#[derive(Clone, Copy)]
enum Topic {
    Map,
    Odom,
    Scan,
    Tf,
    TfStatic,
    RawOdometry,
    RawLaser,
}

impl Channels {
    fn get(&self, topic: Topic) -> &Arc<ChannelInfo> {
        match topic {
            Topic::Map => &self.map,
            Topic::Odom => &self.odom,
            Topic::Scan => &self.scan,
            Topic::Tf => &self.tf,
            Topic::TfStatic => &self.tf_static,
            Topic::RawOdometry => &self.raw_odometry,
            Topic::RawLaser => &self.raw_laser,
        }
    }

    fn new(p: Profile) -> Self {
        use wire::channel;
        Self {
            map: channel::<Grid, OccupancyGrid>(p, topics::MAP),
            odom: channel::<PoseInFrame, Odometry>(p, topics::ODOM),
            scan: channel::<LaserScan, ros2_types::LaserScan>(p, topics::SCAN),
            tf: channel::<FrameTransforms, TfMessage>(p, topics::TF),
            tf_static: channel::<FrameTransforms, TfMessage>(p, topics::TF_STATIC),
            raw_odometry: channel::<RawOdometry, StringMsg>(p, topics::RAW_ODOMETRY),
            raw_laser: channel::<RawLaser, StringMsg>(p, topics::RAW_LASER),
        }
    }
}

/// The reading stage's state between records.
struct Stage<'a> {
    map: Option<&'a LoadedMap>,
    profile: Profile,
    channels: Channels,
    counts: TopicCounts,
    text_sha: Sha256,
    first_ts_secs: Option<f64>,
    last_ts_secs: f64,
    batch: Batch,
    statics: messages::StaticTransforms,
    /// JSON size of the last message per topic.
    size_hints: [usize; TOPICS],
}

impl Stage<'_> {
    /// Appends `message`, or in the ROS 2 profile its ROS 2 form `ros2(message)`.
    fn push<M: Message, R: Ros2Message>(
        &mut self,
        topic: Topic,
        time_ns: u64,
        message: &M,
        ros2: impl FnOnce(&M) -> R,
    ) -> Result<()> {
        match self.profile {
            Profile::Json => self.push_with(topic, time_ns, M::SCHEMA_NAME, |out| {
                serde_json::to_writer(out, message)
            }),
            Profile::Ros2 => {
                let data = ros2::encode(&ros2(message))?;
                self.push_data(topic, time_ns, data);
                Ok(())
            }
        }
    }

    /// Appends one message whose JSON `write` produces, into a buffer sized from the last
    /// message on the topic so that it rarely grows.
    fn push_with(
        &mut self,
        topic: Topic,
        time_ns: u64,
        schema: &'static str,
        write: impl FnOnce(&mut Vec<u8>) -> serde_json::Result<()>,
    ) -> Result<()> {
        let hint = &mut self.size_hints[topic as usize];
        let mut data = Vec::with_capacity(*hint + *hint / 8 + 64);
        write(&mut data).map_err(|source| pf_msgs::Error::Encode { schema, source })?;
        *hint = data.len();
        self.push_data(topic, time_ns, data);
        Ok(())
    }

    fn push_data(&mut self, topic: Topic, time_ns: u64, data: Vec<u8>) {
        let channel = Arc::clone(self.channels.get(topic));
        self.counts.add(&channel.topic);
        self.batch.push(RawMessage {
            channel,
            log_time_ns: time_ns,
            publish_time_ns: time_ns,
            sequence: 0,
            data,
        });
    }

    /// The messages of one entry (after the map, for the first): the viewer-facing message,
    /// the transforms, the raw record.
    fn entry(&mut self, entry: &Entry) -> Result<()> {
        let ts = entry.record.ts_secs();
        let time_ns = ns_from_secs(ts);
        if self.first_ts_secs.is_none() {
            if let Some(map) = self.map {
                let grid = map.grid_message(time_ns)?;
                let (x_m, y_m) = map.origin_m;
                let occupancy =
                    |_: &Grid| ros2::convert::occupancy_grid(&map.grid(), x_m, y_m, time_ns);
                self.push(Topic::Map, time_ns, &grid, occupancy)?;
            }
            self.first_ts_secs = Some(ts);
        } else {
            self.text_sha.update(b"\n");
        }
        self.text_sha.update(entry.text.as_bytes());
        self.last_ts_secs = ts;
        let record = &entry.record;
        // The fields rebuild a canonical line exactly: only other lines keep their text.
        let line = if entry.is_canonical() {
            ""
        } else {
            entry.text.as_str()
        };
        if let Some(statics) = self.statics.update(record, time_ns) {
            self.push(Topic::TfStatic, time_ns, &statics, wire::tf)?;
        }
        let tf = messages::transforms(record, time_ns);
        // ROS 2 keeps every original line (std_msgs/String has no fields to rebuild it from).
        let text = || wire::line(&entry.text);
        match record {
            Record::Odometry(o) => {
                let pose = messages::odom_pose(o, time_ns);
                self.push(Topic::Odom, time_ns, &pose, ros2::convert::odometry)?;
                self.push(Topic::Tf, time_ns, &tf, wire::tf)?;
                let raw = messages::raw_odometry(o, line);
                self.push(Topic::RawOdometry, time_ns, &raw, |_| text())
            }
            Record::Laser(l) if self.profile == Profile::Ros2 => {
                let scan = ros2::convert::laser_scan(
                    &messages::scan(l, time_ns),
                    0.0,
                    wire::WEAN_RANGE_MAX_M,
                );
                self.push_data(Topic::Scan, time_ns, ros2::encode(&scan)?);
                self.push(Topic::Tf, time_ns, &tf, wire::tf)?;
                self.push_data(Topic::RawLaser, time_ns, ros2::encode(&text())?);
                Ok(())
            }
            Record::Laser(l) => {
                let scan = |out: &mut Vec<u8>| fast_json::scan(l, time_ns, out);
                self.push_with(Topic::Scan, time_ns, LaserScan::SCHEMA_NAME, scan)?;
                self.push(Topic::Tf, time_ns, &tf, wire::tf)?;
                let raw = |out: &mut Vec<u8>| fast_json::raw_laser(l, line, out);
                self.push_with(Topic::RawLaser, time_ns, RawLaser::SCHEMA_NAME, raw)
            }
        }
    }
}

/// Reads the whole log, sending batches to `tx`. A read error is sent to the writer, which
/// then stops; when the writer hangs up (it failed), reading stops too.
pub(super) fn produce(
    mut reader: LogReader,
    map: Option<&LoadedMap>,
    profile: Profile,
    tx: SyncSender<Result<Batch>>,
) -> Produced {
    let mut stage = Stage {
        map,
        profile,
        channels: Channels::new(profile),
        counts: TopicCounts::default(),
        text_sha: Sha256::new(),
        first_ts_secs: None,
        last_ts_secs: 0.0,
        batch: Vec::with_capacity(BATCH_RECORDS * 3 + 1),
        statics: messages::StaticTransforms::default(),
        size_hints: [0; TOPICS],
    };
    let mut records_in_batch = 0;
    loop {
        let result = match reader.next_entry() {
            Ok(Some(entry)) => stage.entry(&entry),
            Ok(None) => break,
            Err(e) => Err(e.into()),
        };
        if let Err(e) = result {
            let _ = tx.send(Err(e));
            break;
        }
        records_in_batch += 1;
        if records_in_batch == BATCH_RECORDS {
            records_in_batch = 0;
            let full = std::mem::replace(&mut stage.batch, Vec::with_capacity(BATCH_RECORDS * 3));
            if tx.send(Ok(full)).is_err() {
                break;
            }
        }
    }
    if !stage.batch.is_empty() {
        let _ = tx.send(Ok(std::mem::take(&mut stage.batch)));
    }
    if reader.ends_with_newline() {
        stage.text_sha.update(b"\n");
    }
    Produced {
        reader,
        counts: stage.counts,
        text_sha256: hex(&stage.text_sha.finalize()),
        first_ts_secs: stage.first_ts_secs,
        last_ts_secs: stage.last_ts_secs,
    }
}
