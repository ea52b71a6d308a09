//! Reading MCAP files: messages in log-time order with bounded memory, metadata, topics.
//!
//! A file with a summary and chunk indexes is read through the index, chunk by chunk, in
//! log-time order. A file without them (written by a streaming recorder, or cut short) is
//! read from start to end in file order; where it is damaged, the reader yields one
//! [`Error::Truncated`] naming how far it got, then stops.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufRead, BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::records::Record;
use mcap::sans_io::indexed_reader::{IndexedReadEvent, IndexedReader, IndexedReaderOptions};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader};

use crate::{Error, Message, Result};

/// A channel as stored in the file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Channel id in the file.
    pub id: u16,
    /// Topic name.
    pub topic: String,
    /// Message encoding (`json`).
    pub message_encoding: String,
    /// The channel's metadata.
    pub metadata: BTreeMap<String, String>,
    /// Schema name (e.g. `foxglove.PoseInFrame`), empty without a schema.
    pub schema_name: String,
    /// Schema encoding (`jsonschema`).
    pub schema_encoding: String,
    /// The schema's bytes.
    pub schema_data: Vec<u8>,
}

/// One message and the channel it came on.
#[derive(Clone, Debug)]
pub struct RawMessage {
    /// The channel it was written on.
    pub channel: Arc<ChannelInfo>,
    /// Log time, ns.
    pub log_time_ns: u64,
    /// Publish time, ns.
    pub publish_time_ns: u64,
    /// Sequence number.
    pub sequence: u32,
    /// The encoded message.
    pub data: Vec<u8>,
}

impl RawMessage {
    /// The channel's topic.
    pub fn topic(&self) -> &str {
        &self.channel.topic
    }

    /// The channel's schema name.
    pub fn schema_name(&self) -> &str {
        &self.channel.schema_name
    }

    /// Parses the JSON payload as `M`, naming topic, time and schema when it does not fit.
    pub fn decode<M: Message>(&self) -> Result<M> {
        serde_json::from_slice(&self.data).map_err(|source| Error::Decode {
            path: PathBuf::new(),
            topic: self.channel.topic.clone(),
            schema: M::SCHEMA_NAME.to_owned(),
            log_time_ns: self.log_time_ns,
            source,
        })
    }
}

/// The order a [`MessageReader`] delivers messages in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReadOrder {
    /// Through the index when there is one (log-time order), else file order.
    LogTime,
    /// Always from start to end, as stored.
    File,
}

enum Mode {
    Indexed {
        reader: Box<IndexedReader>,
        channels: HashMap<u16, Arc<ChannelInfo>>,
        chunk: Vec<u8>,
    },
    Linear {
        reader: Box<LinearReader>,
        schemas: HashMap<u16, (String, String, Vec<u8>)>,
        channels: HashMap<u16, Arc<ChannelInfo>>,
    },
    Done,
}

/// Streams the messages of one file. See the module docs for the order.
pub struct MessageReader {
    path: PathBuf,
    file: BufReader<File>,
    mode: Mode,
    bytes_read: u64,
    messages_read: u64,
    indexed: bool,
}

impl std::fmt::Debug for MessageReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MessageReader")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

/// Opens `path` and checks that it starts with the MCAP magic, so that a text log or any
/// other file gets "not an MCAP file" instead of "no messages".
fn open(path: &Path) -> Result<BufReader<File>> {
    let io = |source| Error::Io {
        path: path.to_owned(),
        source,
    };
    let file = File::open(path).map_err(io)?;
    let mut reader = BufReader::with_capacity(1 << 16, file);
    let start = reader.fill_buf().map_err(io)?;
    if !start.starts_with(mcap::MAGIC) {
        return Err(Error::NotMcap {
            path: path.to_owned(),
            found: describe_start(start),
        });
    }
    Ok(reader)
}

/// `; it is empty`, `; it starts with text "O 49.021999 ..."`, or nothing for binary data.
fn describe_start(start: &[u8]) -> String {
    if start.is_empty() {
        return "; it is empty".to_owned();
    }
    let head = &start[..start.len().min(40)];
    match std::str::from_utf8(head) {
        Ok(text) if text.chars().all(|c| !c.is_control() || c.is_whitespace()) => {
            let line = text.lines().next().unwrap_or_default();
            format!("; it starts with text \"{line}...\"")
        }
        _ => String::new(),
    }
}

/// The summary section, if the file has a readable one.
fn read_summary(file: &mut BufReader<File>) -> Option<mcap::Summary> {
    let mut reader = SummaryReader::new();
    while let Some(event) = reader.next_event() {
        match event.ok()? {
            SummaryReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need)).ok()?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to).ok()?;
                reader.notify_seeked(pos);
            }
        }
    }
    reader.finish()
}

fn channel_info(channel: &mcap::Channel<'_>) -> ChannelInfo {
    let schema = channel.schema.as_deref();
    ChannelInfo {
        id: channel.id,
        topic: channel.topic.clone(),
        message_encoding: channel.message_encoding.clone(),
        metadata: channel.metadata.clone(),
        schema_name: schema.map(|s| s.name.clone()).unwrap_or_default(),
        schema_encoding: schema.map(|s| s.encoding.clone()).unwrap_or_default(),
        schema_data: schema.map(|s| s.data.to_vec()).unwrap_or_default(),
    }
}

impl MessageReader {
    /// Opens a file, reading in log-time order where it has an index.
    pub fn open(path: &Path) -> Result<Self> {
        Self::open_with_order(path, ReadOrder::LogTime)
    }

    /// Opens `path` for reading in `order`.
    pub fn open_with_order(path: &Path, order: ReadOrder) -> Result<Self> {
        let mut file = open(path)?;
        let summary = match order {
            ReadOrder::LogTime => read_summary(&mut file).filter(|s| !s.chunk_indexes.is_empty()),
            ReadOrder::File => None,
        };
        let mcap_err = |source| Error::Mcap {
            path: path.to_owned(),
            source,
        };
        let mode = match summary {
            Some(summary) => {
                let channels = summary
                    .channels
                    .iter()
                    .map(|(id, c)| (*id, Arc::new(channel_info(c))))
                    .collect();
                let options = IndexedReaderOptions::new();
                let reader =
                    IndexedReader::new_with_options(&summary, options).map_err(mcap_err)?;
                Mode::Indexed {
                    reader: Box::new(reader),
                    channels,
                    chunk: Vec::new(),
                }
            }
            None => {
                file.seek(SeekFrom::Start(0)).map_err(|source| Error::Io {
                    path: path.to_owned(),
                    source,
                })?;
                Mode::Linear {
                    reader: Box::new(LinearReader::new_with_options(
                        LinearReaderOptions::default(),
                    )),
                    schemas: HashMap::new(),
                    channels: HashMap::new(),
                }
            }
        };
        let indexed = matches!(mode, Mode::Indexed { .. });
        Ok(Self {
            path: path.to_owned(),
            file,
            mode,
            bytes_read: 0,
            messages_read: 0,
            indexed,
        })
    }

    /// Whether the file is read through its index (log-time order).
    pub fn is_indexed(&self) -> bool {
        self.indexed
    }

    /// The file's channels as its summary lists them, by channel id; empty when it is read
    /// without an index (its channels are then known only as their messages come).
    pub fn summary_channels(&self) -> Vec<Arc<ChannelInfo>> {
        let Mode::Indexed { channels, .. } = &self.mode else {
            return Vec::new();
        };
        let mut list: Vec<_> = channels.values().cloned().collect();
        list.sort_by_key(|c| c.id);
        list
    }

    /// Messages delivered so far.
    pub fn messages_read(&self) -> u64 {
        self.messages_read
    }

    /// Bytes of the file consumed so far (for progress bars).
    pub fn bytes_read(&self) -> u64 {
        self.bytes_read
    }

    fn damaged(&mut self, reason: String) -> Error {
        self.mode = Mode::Done;
        Error::Truncated {
            path: self.path.clone(),
            messages_read: self.messages_read,
            offset: self.bytes_read,
            reason,
        }
    }

    fn next_indexed(&mut self) -> Option<Result<RawMessage>> {
        loop {
            let Mode::Indexed {
                reader,
                channels,
                chunk,
            } = &mut self.mode
            else {
                return None;
            };
            let event = match reader.next_event()? {
                Ok(e) => e,
                Err(e) => return Some(Err(self.damaged(e.to_string()))),
            };
            match event {
                IndexedReadEvent::ReadChunkRequest { offset, length } => {
                    chunk.resize(length, 0);
                    let read = self
                        .file
                        .seek(SeekFrom::Start(offset))
                        .and_then(|_| self.file.read_exact(chunk));
                    if let Err(e) = read {
                        return Some(Err(self.damaged(format!("chunk at byte {offset}: {e}"))));
                    }
                    self.bytes_read = self.bytes_read.max(offset + length as u64);
                    if let Err(e) = reader.insert_chunk_record_data(offset, chunk) {
                        return Some(Err(self.damaged(e.to_string())));
                    }
                }
                IndexedReadEvent::Message { header, data } => {
                    let Some(channel) = channels.get(&header.channel_id).cloned() else {
                        let id = header.channel_id;
                        return Some(Err(self.damaged(format!("message on unknown channel {id}"))));
                    };
                    let message = RawMessage {
                        channel,
                        log_time_ns: header.log_time,
                        publish_time_ns: header.publish_time,
                        sequence: header.sequence,
                        data: data.to_vec(),
                    };
                    self.messages_read += 1;
                    return Some(Ok(message));
                }
            }
        }
    }

    fn next_linear(&mut self) -> Option<Result<RawMessage>> {
        loop {
            let Mode::Linear {
                reader,
                schemas,
                channels,
            } = &mut self.mode
            else {
                return None;
            };
            let event = match reader.next_event()? {
                Ok(e) => e,
                Err(e) => return Some(Err(self.damaged(e.to_string()))),
            };
            match event {
                LinearReadEvent::ReadRequest(need) => match self.file.read(reader.insert(need)) {
                    Ok(n) => {
                        reader.notify_read(n);
                        self.bytes_read += n as u64;
                    }
                    Err(e) => return Some(Err(self.damaged(e.to_string()))),
                },
                LinearReadEvent::Record { data, opcode } => {
                    let record = match mcap::parse_record(opcode, data) {
                        Ok(r) => r,
                        Err(e) => return Some(Err(self.damaged(e.to_string()))),
                    };
                    match record {
                        Record::Schema { header, data } => {
                            schemas.insert(
                                header.id,
                                (header.name, header.encoding, data.into_owned()),
                            );
                        }
                        Record::Channel(c) => {
                            let (schema_name, schema_encoding, schema_data) =
                                schemas.get(&c.schema_id).cloned().unwrap_or_default();
                            let info = ChannelInfo {
                                id: c.id,
                                topic: c.topic,
                                message_encoding: c.message_encoding,
                                metadata: c.metadata,
                                schema_name,
                                schema_encoding,
                                schema_data,
                            };
                            channels.insert(c.id, Arc::new(info));
                        }
                        Record::Message { header, data } => {
                            let Some(channel) = channels.get(&header.channel_id).cloned() else {
                                let id = header.channel_id;
                                return Some(Err(
                                    self.damaged(format!("message on unknown channel {id}"))
                                ));
                            };
                            self.messages_read += 1;
                            return Some(Ok(RawMessage {
                                channel,
                                log_time_ns: header.log_time,
                                publish_time_ns: header.publish_time,
                                sequence: header.sequence,
                                data: data.into_owned(),
                            }));
                        }
                        _ => {}
                    }
                }
            }
        }
    }
}

impl Iterator for MessageReader {
    type Item = Result<RawMessage>;

    fn next(&mut self) -> Option<Self::Item> {
        let path = self.path.clone();
        let item = match self.mode {
            Mode::Indexed { .. } => self.next_indexed(),
            Mode::Linear { .. } => self.next_linear(),
            Mode::Done => None,
        };
        item.map(|r| {
            r.map_err(|e| match e {
                Error::Decode {
                    topic,
                    schema,
                    log_time_ns,
                    source,
                    ..
                } => Error::Decode {
                    path,
                    topic,
                    schema,
                    log_time_ns,
                    source,
                },
                other => other,
            })
        })
    }
}

/// Every metadata record of a file, in file order. Chunks are skipped without decompressing.
pub fn read_metadata(path: &Path) -> Result<Vec<(String, BTreeMap<String, String>)>> {
    let mut file = open(path)?;
    let mut reader =
        LinearReader::new_with_options(LinearReaderOptions::default().with_emit_chunks(true));
    let mut out = Vec::new();
    let damaged = |reason: String| Error::Truncated {
        path: path.to_owned(),
        messages_read: 0,
        offset: 0,
        reason,
    };
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| damaged(e.to_string()))? {
            LinearReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need)).map_err(|source| Error::Io {
                    path: path.to_owned(),
                    source,
                })?;
                reader.notify_read(n);
            }
            LinearReadEvent::Record { data, opcode } => {
                if let Record::Metadata(m) =
                    mcap::parse_record(opcode, data).map_err(|e| damaged(e.to_string()))?
                {
                    out.push((m.name, m.metadata));
                }
            }
        }
    }
    Ok(out)
}

/// The topics of a file with their schema names and message counts, from the summary when
/// there is one, else by reading the whole file.
pub fn list_topics(path: &Path) -> Result<Vec<(String, String, u64)>> {
    let mut file = open(path)?;
    if let Some(summary) = read_summary(&mut file) {
        if let Some(stats) = &summary.stats {
            let mut topics: Vec<_> = summary
                .channels
                .values()
                .map(|c| {
                    let count = stats
                        .channel_message_counts
                        .get(&c.id)
                        .copied()
                        .unwrap_or(0);
                    let schema = c
                        .schema
                        .as_ref()
                        .map(|s| s.name.clone())
                        .unwrap_or_default();
                    (c.topic.clone(), schema, count)
                })
                .collect();
            topics.sort();
            return Ok(topics);
        }
    }
    let mut counts: BTreeMap<(String, String), u64> = BTreeMap::new();
    for message in MessageReader::open_with_order(path, ReadOrder::File)? {
        let message = message?;
        *counts
            .entry((message.topic().to_owned(), message.schema_name().to_owned()))
            .or_default() += 1;
    }
    Ok(counts.into_iter().map(|((t, s), n)| (t, s, n)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::custom::FilterTiming;
    use crate::foxglove::{PoseInFrame, Timestamp};
    use crate::{McapWriter, WriterOptions, topics};

    fn write_sample(path: &Path, compression: crate::Compression) -> u64 {
        let options = WriterOptions {
            compression,
            ..WriterOptions::default()
        };
        let mut out = McapWriter::create(path, &options).unwrap();
        out.metadata("test", BTreeMap::from([("k".to_owned(), "v".to_owned())]))
            .unwrap();
        for i in 0..2000u64 {
            let t = i * 50_000_000;
            out.write(
                topics::PF_POSE,
                t,
                &PoseInFrame::planar(t, "map", i as f64, 0.0, 0.1),
            )
            .unwrap();
            let timing = FilterTiming {
                timestamp: Timestamp::from_ns(t),
                motion_ms: 1.0,
                sensor_ms: 2.0,
                resample_ms: 0.5,
                total_ms: 3.5,
            };
            out.write(topics::PF_TIMING, t, &timing).unwrap();
        }
        out.finish().unwrap()
    }

    #[test]
    fn messages_come_back_in_log_time_order_in_both_modes() {
        let dir = tempfile::tempdir().unwrap();
        for compression in [
            crate::Compression::Zstd,
            crate::Compression::Lz4,
            crate::Compression::None,
        ] {
            let path = dir.path().join("a.mcap");
            write_sample(&path, compression);
            for order in [ReadOrder::LogTime, ReadOrder::File] {
                let reader = MessageReader::open_with_order(&path, order).unwrap();
                assert_eq!(reader.is_indexed(), order == ReadOrder::LogTime);
                let messages: Vec<_> = reader.map(|m| m.unwrap()).collect();
                assert_eq!(messages.len(), 4000);
                assert!(
                    messages
                        .windows(2)
                        .all(|w| w[0].log_time_ns <= w[1].log_time_ns)
                );
                let pose: PoseInFrame = messages[2].decode().unwrap();
                assert_eq!(pose.pose.position.x, 1.0);
            }
            assert_eq!(read_metadata(&path).unwrap()[0].0, "test");
            let topics = list_topics(&path).unwrap();
            assert_eq!(topics.len(), 2);
            assert_eq!(
                topics[0],
                (
                    "/pf/pose".to_owned(),
                    "foxglove.PoseInFrame".to_owned(),
                    2000
                )
            );
        }
    }

    #[test]
    fn a_cut_file_yields_what_it_has_then_one_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mcap");
        let size = write_sample(&path, crate::Compression::None);
        let bytes = std::fs::read(&path).unwrap();
        let cut = dir.path().join("cut.mcap");
        std::fs::write(&cut, &bytes[..size as usize / 2]).unwrap();
        let reader = MessageReader::open(&cut).unwrap();
        assert!(!reader.is_indexed());
        let items: Vec<_> = reader.collect();
        let (ok, err): (Vec<_>, Vec<_>) = items.into_iter().partition(|r| r.is_ok());
        assert!(
            ok.len() > 1000,
            "read {} messages before the damage",
            ok.len()
        );
        assert_eq!(err.len(), 1);
        let message = err[0].as_ref().unwrap_err().to_string();
        assert!(
            message.contains("cut.mcap") && message.contains("damaged"),
            "{message}"
        );
    }

    #[test]
    fn an_unfinished_writer_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mcap");
        let mut out = McapWriter::create(&path, &WriterOptions::default()).unwrap();
        out.write(
            topics::PF_POSE,
            0,
            &PoseInFrame::planar(0, "map", 0.0, 0.0, 0.0),
        )
        .unwrap();
        drop(out);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn the_writer_refuses_to_overwrite_an_input() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("in.mcap");
        std::fs::write(&path, b"data").unwrap();
        let options = WriterOptions {
            inputs: vec![path.clone()],
            ..WriterOptions::default()
        };
        let err = McapWriter::create(&path, &options).unwrap_err();
        assert!(matches!(err, Error::WouldOverwriteInput { .. }));
        assert_eq!(std::fs::read(&path).unwrap(), b"data");
    }

    /// Issue 16: `pf-replay run robotdata1.log` said "no /scan messages"; every reading entry
    /// point now says what the file is not.
    #[test]
    fn a_text_log_is_not_an_mcap_file_for_every_reader() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("robotdata1.log");
        std::fs::write(&log, "O 49.021999 19.049999 -2.857103 0.025466\n").unwrap();
        let errors = [
            MessageReader::open(&log).unwrap_err(),
            read_metadata(&log).unwrap_err(),
            list_topics(&log).unwrap_err(),
        ];
        for err in errors {
            assert!(matches!(err, Error::NotMcap { .. }), "{err}");
            let text = err.to_string();
            assert!(
                text.contains("robotdata1.log: this is not an MCAP file"),
                "{text}"
            );
            assert!(text.contains("starts with text \"O 49.021999"), "{text}");
            assert!(text.contains("robotlog2mcap"), "{text}");
        }
        let empty = dir.path().join("empty.mcap");
        std::fs::write(&empty, b"").unwrap();
        let err = MessageReader::open(&empty).unwrap_err().to_string();
        assert!(err.contains("it is empty"), "{err}");
    }
}
