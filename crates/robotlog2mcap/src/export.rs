//! MCAP -> robotlog (+ map): the way back, from the raw `/robotlog/*` records.

use crate::carmen_msgs::{RAW_LINES, RawLine};
use crate::error::{Error, Result};
use crate::map_meta::{self, RebuiltMap};
use crate::messages;
use crate::output::{AtomicFile, Sink, check_outputs, is_gzip_name};
use crate::progress::bytes_bar;
use crate::provenance::{self, hex};
use pf_msgs::custom::{RawLaser, RawOdometry};
use pf_msgs::foxglove::Grid;
use pf_msgs::ros2::Ros2Message;
use pf_msgs::ros2::types::{OccupancyGrid, StringMsg};
use pf_msgs::{MapGrid, Message, MessageReader, RawMessage, ReadOrder, read_metadata, topics};
use robotlog::{LogWriter, Record, parse_line};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::io::{self, Write};
use std::path::PathBuf;

/// What to export.
#[derive(Clone, Debug)]
pub struct ExportOptions {
    pub input: PathBuf,
    pub output: PathBuf,
    /// Also rebuild the map file from `/map`.
    pub map_out: Option<PathBuf>,
    pub progress: bool,
}

/// What an export did.
#[derive(Clone, Debug)]
pub struct ExportReport {
    pub lines: u64,
    /// Lines printed from the fields because the message carried no original text (every
    /// canonical record: the converter keeps the text of the others only).
    pub lines_from_fields: u64,
    pub output_bytes: u64,
    /// `Some(true)` when the rebuilt text hashes to the SHA-256 the converter recorded;
    /// `None` when the file records none.
    pub verified: Option<bool>,
    pub map: Option<ExportedMap>,
}

#[derive(Clone, Debug)]
pub struct ExportedMap {
    pub width: usize,
    pub height: usize,
    pub bytes: u64,
    pub verified: Option<bool>,
}

/// Rebuilds the log text (and map) recorded in `options.input`. Both outputs appear only if
/// everything succeeded.
pub fn export(options: &ExportOptions) -> Result<ExportReport> {
    let input = &options.input;
    let mut outputs = vec![options.output.as_path()];
    outputs.extend(options.map_out.as_deref());
    check_outputs(&outputs, &[input])?;
    let metadata: BTreeMap<String, BTreeMap<String, String>> =
        read_metadata(input)?.into_iter().collect();
    let source = metadata.get(topics::META_SOURCE);
    let final_newline = source
        .and_then(|s| s.get(provenance::keys::FINAL_NEWLINE))
        .is_none_or(|v| v != "false");

    // File order is the order the converter wrote the records in, also where an `O` and an
    // `L` share a timestamp.
    let mut reader = MessageReader::open_with_order(input, ReadOrder::File)?;
    let file_bytes = std::fs::metadata(input).map(|m| m.len()).unwrap_or(0);
    let bar = bytes_bar(file_bytes, options.progress);
    let mut log_file = AtomicFile::create(&options.output)?;
    let (records, text_sha256) = {
        // Hash the text before any compression: the recorded hash is the text's.
        let mut hashing = Hashing {
            inner: Sink::new(log_file.writer(), is_gzip_name(&options.output)),
            sha: Sha256::new(),
        };
        let mut writer = LogWriter::new(&mut hashing, &options.output);
        let mut records = Records {
            lines: 0,
            lines_from_fields: 0,
            grid: None,
        };
        while let Some(message) = reader.next() {
            records.take(&message?, &mut writer, options)?;
            if records.lines.is_multiple_of(512) {
                bar.set_position(reader.bytes_read());
            }
        }
        if records.lines == 0 {
            return Err(Error::content(
                input,
                "no /robotlog/odometry, /robotlog/laser or /carmen/log messages (was it \
                 written by robotlog2mcap?)",
            ));
        }
        writer.finish(final_newline)?;
        let Hashing { inner, sha } = hashing;
        inner.finish().map_err(|e| Error::io(&options.output, e))?;
        (records, hex(&sha.finalize()))
    };
    let Records {
        lines,
        lines_from_fields,
        grid,
    } = records;
    let verified = source
        .and_then(|s| s.get(provenance::keys::TEXT_SHA256))
        .map(|want| *want == text_sha256);

    let map = match &options.map_out {
        None => None,
        Some(path) => {
            let grid =
                grid.ok_or_else(|| Error::content(input, "--map-out: the file has no /map grid"))?;
            let RebuiltMap {
                map,
                text,
                verified,
            } = map_meta::rebuild(grid, metadata.get(topics::META_MAP_HEADER), input)?;
            let mut file = AtomicFile::create(path)?;
            file.write_all(&text).map_err(|e| Error::io(path, e))?;
            Some((file, map.width(), map.height(), verified))
        }
    };
    let output_bytes = log_file.commit()?;
    let map = match map {
        None => None,
        Some((file, width, height, verified)) => Some(ExportedMap {
            width,
            height,
            bytes: file.commit()?,
            verified,
        }),
    };
    bar.finish_and_clear();
    Ok(ExportReport {
        lines,
        lines_from_fields,
        output_bytes,
        verified,
        map,
    })
}

/// What the messages of the file have given so far.
struct Records {
    lines: u64,
    lines_from_fields: u64,
    grid: Option<MapGrid>,
}

impl Records {
    /// Writes a raw record as a line; keeps the first `/map` grid when a map is wanted.
    fn take<W: Write>(
        &mut self,
        message: &RawMessage,
        writer: &mut LogWriter<W>,
        options: &ExportOptions,
    ) -> Result<()> {
        let input = &options.input;
        let (record, line) = match (message.topic(), message.schema_name()) {
            (topics::RAW_ODOMETRY, RawOdometry::SCHEMA_NAME) => {
                let raw: RawOdometry = decode(message, input)?;
                (messages::odometry_record(&raw), raw.line)
            }
            (topics::RAW_LASER, RawLaser::SCHEMA_NAME) => {
                let raw: RawLaser = decode(message, input)?;
                let record = messages::laser_record(&raw).ok_or_else(|| {
                    let what = format!("{} ranges, expected 180", raw.ranges_cm.len());
                    bad_message(message, input, what)
                })?;
                (record, raw.line)
            }
            (topics::RAW_ODOMETRY | topics::RAW_LASER | RAW_LINES, StringMsg::TYPE_NAME) => {
                // A ROS 2 profile file keeps every line as it stood (std_msgs/String).
                let text: StringMsg = message.decode_ros2(self.lines)?;
                writer.write_line(&text.data)?;
                self.lines += 1;
                return Ok(());
            }
            (topics::MAP, OccupancyGrid::TYPE_NAME) if options.map_out.is_some() => {
                return Err(Error::content(
                    input,
                    "--map-out: this is a ROS 2 profile file, whose /map OccupancyGrid holds \
                     occupancy in whole percent, not the map file's values: convert the log \
                     with the default --profile json to rebuild the map",
                ));
            }
            (RAW_LINES, RawLine::SCHEMA_NAME) => {
                // A CARMEN line is its own record: written as it stood.
                let raw: RawLine = decode(message, input)?;
                writer.write_line(&raw.line)?;
                self.lines += 1;
                return Ok(());
            }
            (topics::MAP, Grid::SCHEMA_NAME)
                if options.map_out.is_some() && self.grid.is_none() =>
            {
                let grid: Grid = decode(message, input)?;
                self.grid = Some(MapGrid::from_grid(&grid)?);
                return Ok(());
            }
            _ => return Ok(()),
        };
        self.lines_from_fields += write_record(writer, &record, &line, message, input)?;
        self.lines += 1;
        Ok(())
    }
}

/// Writes the record's original line when it is there and says the same as the fields;
/// prints the fields when the line is empty. Returns 1 for a line printed from fields.
fn write_record<W: Write>(
    writer: &mut LogWriter<W>,
    record: &Record,
    line: &str,
    message: &RawMessage,
    path: &std::path::Path,
) -> Result<u64> {
    if line.is_empty() {
        writer.write_record(record)?;
        return Ok(1);
    }
    let body = line.strip_suffix('\r').unwrap_or(line);
    match parse_line(body) {
        Ok(parsed) if parsed == *record => {
            writer.write_line(line)?;
            Ok(0)
        }
        Ok(_) => Err(bad_message(
            message,
            path,
            "its `line` text disagrees with its fields".into(),
        )),
        Err(e) => Err(bad_message(
            message,
            path,
            format!("its `line` text is not a record: {}", e.kind),
        )),
    }
}

fn decode<M: Message>(message: &RawMessage, path: &std::path::Path) -> Result<M> {
    message.decode().map_err(|e| match e {
        pf_msgs::Error::Decode {
            topic,
            schema,
            log_time_ns,
            source,
            ..
        } => pf_msgs::Error::Decode {
            path: path.to_owned(),
            topic,
            schema,
            log_time_ns,
            source,
        }
        .into(),
        other => other.into(),
    })
}

fn bad_message(message: &RawMessage, path: &std::path::Path, what: String) -> Error {
    Error::content(
        path,
        format!(
            "message {} on {} at {} ns: {what}",
            message.sequence,
            message.topic(),
            message.log_time_ns
        ),
    )
}

/// Hashes what passes through, to check the rebuilt text against the recorded SHA-256.
struct Hashing<W> {
    inner: W,
    sha: Sha256,
}

impl<W: Write> Write for Hashing<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.sha.update(&buf[..n]);
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}
