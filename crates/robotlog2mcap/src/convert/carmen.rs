//! CARMEN log (+ map) -> MCAP, in one pass, in one thread: the logs are small (the largest
//! Radish log, Freiburg 079, is 9.5 MB of text) and every line becomes a few small messages.
//!
//! What a converted CARMEN log holds (log time = publish time = the entry's time, see
//! [`carmen::reader`]):
//!
//! | topic | schema | content |
//! |---|---|---|
//! | `/scan` (`/scan/laserN`) | `foxglove.LaserScan` | each scan of laser 1 (N), metres, frame `laser` (`laserN`), the beams' angles from the message or inferred ([`carmen::geometry`]) |
//! | `/odom` | `foxglove.PoseInFrame` | each `ODOM`, frame `odom` |
//! | `/tf` | `foxglove.FrameTransforms` | `odom -> base_link` for each `ODOM` and scan robot pose |
//! | `/tf_static` | `foxglove.FrameTransforms` | the whole static set, as a converted robotlog has it ([`crate::messages::StaticTransforms`]): `map -> odom` as the identity (not localized) from the first entry, and `base_link -> laser` (`laserN`) from each laser's first scan with both a laser and a robot pose; again only when a mount changes |
//! | `/reference_pose` | `foxglove.PoseInFrame` | each scan's robot pose, frame `map` (scan-matched in a corrected log) |
//! | `/ground_truth` | `foxglove.PoseInFrame` | each `TRUEPOS` true pose, frame `map` |
//! | `/carmen/log` | `carmen.Line` | every line, exactly, in file order |
//!
//! With `--profile ros2` the same topics carry ROS 2 types ([`crate::wire`]).

use super::{ConvertOptions, ConvertReport, InputOptions, source_metadata};
use crate::carmen_msgs::{self, META_LASERS, RAW_LINES, REFERENCE_POSE, RawLine};
use crate::error::{Error, Result};
use crate::progress::bytes_bar;
use crate::provenance::{hex, keys, tool};
use crate::summary::TopicCounts;
use crate::wire::{self, Profile};
use carmen::{Entry, LogReader, Message, ReadOptions, ScanGeometry};
use pf_msgs::foxglove::FrameTransforms;
use pf_msgs::ros2::{self, Ros2Message};
use pf_msgs::{McapWriter, WriterOptions, frames, ns_from_secs, topics};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::time::Instant;

/// What the CARMEN conversion learned, beyond the common report.
#[derive(Clone, Debug, Default)]
pub struct CarmenReport {
    /// How the entries got their times.
    pub timing: carmen::TimingSummary,
    /// Per laser id: the topic and the geometry of its last scan.
    pub lasers: BTreeMap<u8, (String, ScanGeometry)>,
    /// Lines a lenient read skipped.
    pub skipped: robotlog::lines::LenientSummary<carmen::ParseError>,
}

struct Stage<'a> {
    out: &'a mut McapWriter,
    profile: Profile,
    counts: TopicCounts,
    params: carmen::LaserParams,
    geometry_override: carmen::GeometryOverride,
    lasers: BTreeMap<u8, (String, ScanGeometry)>,
    text_sha: Sha256,
    statics: crate::messages::StaticTransforms,
    first: bool,
}

impl Stage<'_> {
    /// Writes `m`, or in the ROS 2 profile its ROS 2 form `ros2(m)`.
    fn write<M: pf_msgs::Message, R: Ros2Message>(
        &mut self,
        topic: &str,
        time_ns: u64,
        m: &M,
        ros2: impl FnOnce(&M) -> R,
    ) -> Result<()> {
        match self.profile {
            Profile::Json => self.out.write(topic, time_ns, m)?,
            Profile::Ros2 => {
                self.out
                    .write_ros2_with(topic, time_ns, &ros2(m), wire::durability(topic))?
            }
        }
        self.counts.add(topic);
        Ok(())
    }

    fn entry(&mut self, entry: &Entry, path: &std::path::Path) -> Result<()> {
        let t = ns_from_secs(entry.time_secs);
        // Not localized: `map -> odom` is the identity, as in a converted robotlog, so a
        // viewer with fixed frame `map` draws the scans over the map instead of "missing
        // transform from frame odom to frame map" (seen in Lichtblick on Intel). The laser
        // mount goes there too, where `pf-replay run` takes it from.
        let mount = match &entry.record.message {
            Message::Laser(laser) => match (&laser.robot_pose, &laser.laser_pose) {
                (Some(robot), Some(laser_pose)) => {
                    let (_, frame) = carmen_msgs::laser_topic_and_frame(laser.kind.laser_id());
                    Some(carmen_msgs::base_from_laser(robot, laser_pose, &frame, t))
                }
                _ => None,
            },
            _ => None,
        };
        if let Some(statics) = self.statics.update_mount(mount, t) {
            self.write(topics::TF_STATIC, t, &statics, wire::tf)?;
        }
        if !self.first {
            self.text_sha.update(b"\n");
        }
        self.first = false;
        self.text_sha.update(entry.text.as_bytes());
        match &entry.record.message {
            Message::Param { name, value } => {
                self.params.observe(name, value);
            }
            Message::Odom { pose, .. } => {
                let odom = carmen_msgs::pose_in(frames::ODOM, pose, t);
                self.write(topics::ODOM, t, &odom, ros2::convert::odometry)?;
                let tf = FrameTransforms {
                    transforms: vec![carmen_msgs::odom_from_base(pose, t)],
                };
                self.write(topics::TF, t, &tf, wire::tf)?;
            }
            Message::TruePos { truth, .. } => {
                let p = carmen_msgs::pose_in(frames::MAP, truth, t);
                self.write(topics::GROUND_TRUTH, t, &p, wire::pose_stamped)?;
            }
            Message::Laser(laser) => {
                let geometry = self
                    .params
                    .geometry(laser, &self.geometry_override)
                    .map_err(|e| Error::content(path, format!("line {}: {e}", entry.line)))?;
                let (topic, frame) = carmen_msgs::laser_topic_and_frame(laser.kind.laser_id());
                let scan = carmen_msgs::scan(laser, &geometry, &frame, t);
                // ROS 2: readings at or past the maximum are "no return" (range_max).
                let range_max_m = geometry
                    .max_range_m
                    .map_or(wire::SICK_RANGE_MAX_M, |m| m as f32);
                let to_ros2 = |s: &_| ros2::convert::laser_scan(s, 0.0, range_max_m);
                self.write(&topic, t, &scan, to_ros2)?;
                if let Some(robot) = &laser.robot_pose {
                    let transforms = vec![carmen_msgs::odom_from_base(robot, t)];
                    self.write(topics::TF, t, &FrameTransforms { transforms }, wire::tf)?;
                    let reference = carmen_msgs::pose_in(frames::MAP, robot, t);
                    self.write(REFERENCE_POSE, t, &reference, wire::pose_stamped)?;
                }
                self.lasers.insert(laser.kind.laser_id(), (topic, geometry));
            }
            _ => {}
        }
        let raw = RawLine {
            message: entry.record.message.name(),
            line_number: entry.line,
            line: entry.text.clone(),
        };
        self.write(RAW_LINES, t, &raw, |raw| wire::line(&raw.line))
    }
}

/// Converts a CARMEN log; the caller checked the format.
pub(super) fn convert(options: &ConvertOptions, input: &InputOptions) -> Result<ConvertReport> {
    let started = Instant::now();
    let (inputs, map) = super::inputs_and_map(options)?;
    let read_options = ReadOptions {
        lenient: options.lenient,
        max_backstep_secs: input.max_backstep_secs,
        ..ReadOptions::default()
    };
    let mut reader = LogReader::open(&options.log, read_options)?;
    let writer_options = WriterOptions {
        compression: options.compression,
        library: tool(),
        inputs: inputs.iter().map(|p| p.to_path_buf()).collect(),
        profile: input.profile.header_profile(),
    };
    let mut out = McapWriter::create(&options.output, &writer_options)?;
    let bar = bytes_bar(reader.file().file_bytes(), options.progress);
    let mut stage = Stage {
        out: &mut out,
        profile: input.profile,
        counts: TopicCounts::default(),
        params: carmen::LaserParams::default(),
        geometry_override: input.geometry,
        lasers: BTreeMap::new(),
        text_sha: Sha256::new(),
        statics: crate::messages::StaticTransforms::default(),
        first: true,
    };
    let (mut first_ts_secs, mut last_ts_secs) = (None, 0.0);
    while let Some(entry) = reader.next_entry()? {
        if first_ts_secs.is_none()
            && let Some(map) = &map
        {
            let t = ns_from_secs(entry.time_secs);
            let (x_m, y_m) = map.origin_m;
            let occupancy = |_: &_| ros2::convert::occupancy_grid(&map.grid(), x_m, y_m, t);
            stage.write(topics::MAP, t, &map.grid_message(t)?, occupancy)?;
        }
        first_ts_secs.get_or_insert(entry.time_secs);
        last_ts_secs = entry.time_secs;
        stage.entry(&entry, &options.log)?;
        if entry.line % 512 == 0 {
            bar.set_position(reader.file().byte_counter().get());
        }
    }
    if reader.file().ends_with_newline() {
        stage.text_sha.update(b"\n");
    }
    let Stage {
        counts,
        lasers,
        text_sha,
        ..
    } = stage;
    let text_sha256 = hex(&text_sha.finalize());
    let first_ts_secs = first_ts_secs.ok_or_else(|| Error::content(&options.log, "no records"))?;
    let skipped = reader.file().summary().clone();
    let mut source = source_metadata(
        options,
        reader.file().is_gzip(),
        skipped.skipped_lines,
        reader.file().text_bytes(),
        &text_sha256,
        reader.file().ends_with_newline(),
        counts.records(),
    )?;
    source.insert(keys::FORMAT.into(), "carmen".into());
    super::record_map(&mut out, &mut source, map.as_ref(), options.map.as_deref())?;
    out.metadata(topics::META_SOURCE, source)?;
    out.metadata(META_LASERS, lasers_metadata(&lasers, reader.timing()))?;
    let output_bytes = out.finish()?;
    bar.finish_and_clear();
    Ok(ConvertReport {
        counts,
        first_ts_secs,
        last_ts_secs,
        text_bytes: reader.file().text_bytes(),
        output_bytes,
        skipped: robotlog::LenientSummary::default(),
        map_canonical: map.map(|m| m.canonical),
        elapsed: started.elapsed(),
        carmen: Some(CarmenReport {
            timing: reader.timing().clone(),
            lasers,
            skipped,
        }),
    })
}

fn lasers_metadata(
    lasers: &BTreeMap<u8, (String, ScanGeometry)>,
    timing: &carmen::TimingSummary,
) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    for (id, (topic, g)) in lasers {
        let k = |what: &str| format!("laser{id}.{what}");
        m.insert(k("topic"), topic.clone());
        m.insert(k("beams"), g.beams.to_string());
        m.insert(k("start_angle_rad"), g.start_angle_rad.to_string());
        m.insert(k("angle_step_rad"), g.angle_step_rad.to_string());
        if let Some(max) = g.max_range_m {
            m.insert(k("max_range_m"), max.to_string());
        }
        m.insert(k("geometry"), format!("{:?}", g.source));
    }
    m.insert("timing.unstamped".into(), timing.unstamped.to_string());
    m.insert("timing.clamped".into(), timing.clamped.to_string());
    m.insert(
        "timing.max_clamped_s".into(),
        timing.max_clamped_secs.to_string(),
    );
    m.insert(
        "timing.scan_pose_copies".into(),
        timing.scan_pose_copies.to_string(),
    );
    m.insert("timing.equal_times".into(), timing.equal_times.to_string());
    m.insert(
        "timing.coarsest_stamp_s".into(),
        timing.coarsest_stamp_secs.to_string(),
    );
    m
}
