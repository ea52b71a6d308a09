//! Writing MCAP files with the project's conventions.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, ErrorKind};
#[cfg(unix)]
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

use tempfile::TempPath;

use crate::{Error, MESSAGE_ENCODING, Message, Result, SCHEMA_ENCODING};

/// Chunk compression.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Compression {
    /// Zstandard (the default: smallest files).
    #[default]
    Zstd,
    /// LZ4 (faster, larger).
    Lz4,
    /// Uncompressed chunks.
    None,
}

impl std::str::FromStr for Compression {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "zstd" => Ok(Self::Zstd),
            "lz4" => Ok(Self::Lz4),
            "none" => Ok(Self::None),
            other => Err(format!(
                "unknown compression {other:?}: expected zstd, lz4 or none"
            )),
        }
    }
}

/// How to write a file.
#[derive(Clone, Debug)]
pub struct WriterOptions {
    /// Chunk compression.
    pub compression: Compression,
    /// The MCAP header's `library`: the tool and version that wrote the file.
    pub library: String,
    /// Files the run reads: the output may not be any of them.
    pub inputs: Vec<PathBuf>,
    /// The MCAP header's `profile`: empty for our JSON files, [`crate::ros2::PROFILE`] for
    /// a file of ROS 2 messages only.
    pub profile: String,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compression: Compression::Zstd,
            library: format!("pf-msgs {}", env!("CARGO_PKG_VERSION")),
            inputs: Vec::new(),
            profile: String::new(),
        }
    }
}

/// An MCAP file being written. Everything goes to a temporary file beside the target, which
/// [`McapWriter::finish`] renames into place; dropping the writer without finishing removes
/// it, so no half-written file ever stands under the final name.
pub struct McapWriter {
    path: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    temp: Option<TempPath>,
    channels: HashMap<(String, String), u16>,
    sequences: HashMap<u16, u32>,
    buffer: Vec<u8>,
}

impl std::fmt::Debug for McapWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapWriter")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl McapWriter {
    /// Starts writing `path` (through a temporary file beside it).
    pub fn create(path: &Path, options: &WriterOptions) -> Result<Self> {
        ensure_not_an_input(path, &options.inputs)?;
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        if !dir.is_dir() {
            let what = format!("{} is not an existing directory", dir.display());
            return Err(write_failed(
                path,
                std::io::Error::new(ErrorKind::NotFound, what),
            ));
        }
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let prefix = format!(".{name}.");
        let mut builder = tempfile::Builder::new();
        builder.prefix(&prefix).suffix(".tmp");
        // The usual mode for a new file (0666 less the umask), not the temp file's 0600.
        #[cfg(unix)]
        builder.permissions(std::fs::Permissions::from_mode(0o666));
        // tempfile's error names the temporary file, which the user never gave; its kind
        // ("permission denied", "read-only filesystem") is what matters.
        let temp = builder
            .tempfile_in(dir)
            .map_err(|e| write_failed(path, std::io::Error::from(e.kind())))?;
        let (file, temp) = temp.into_parts();
        let compression = match options.compression {
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::None => None,
        };
        let writer = mcap::WriteOptions::new()
            .compression(compression)
            .library(options.library.clone())
            .profile(options.profile.clone())
            // One thread: identical bytes on every machine, and the cores stay with the filter.
            .compression_threads(0)
            // zstd level 1: a third less CPU than the default level 3 for files as small or
            // smaller (measured on the Wean logs, crates/robotlog2mcap/benches/RESULTS.md).
            .compression_level(1)
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|source| mcap_write_failed(path, source))?;
        Ok(Self {
            path: path.to_owned(),
            writer: Some(writer),
            temp: Some(temp),
            channels: HashMap::new(),
            sequences: HashMap::new(),
            buffer: Vec::with_capacity(4096),
        })
    }

    /// The final path of the file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn mcap_err(&self, source: mcap::McapError) -> Error {
        mcap_write_failed(&self.path, source)
    }

    fn writer(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>> {
        self.writer.as_mut().ok_or_else(|| Error::Invalid {
            what: "writer already finished".into(),
        })
    }

    pub(crate) fn channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &[u8],
        encoding: (&str, &str),
        metadata: &BTreeMap<String, String>,
    ) -> Result<u16> {
        if let Some(&id) = self
            .channels
            .get(&(topic.to_owned(), schema_name.to_owned()))
        {
            return Ok(id);
        }
        let (schema_encoding, message_encoding) = encoding;
        let writer = self.writer()?;
        let ids = writer
            .add_schema(schema_name, schema_encoding, schema)
            .and_then(|schema_id| writer.add_channel(schema_id, topic, message_encoding, metadata));
        let id = ids.map_err(|e| self.mcap_err(e))?;
        self.channels
            .insert((topic.to_owned(), schema_name.to_owned()), id);
        Ok(id)
    }

    pub(crate) fn write_bytes(
        &mut self,
        channel_id: u16,
        log_time_ns: u64,
        publish_time_ns: u64,
        data: &[u8],
    ) -> Result<()> {
        let sequence = self.sequences.entry(channel_id).or_insert(0);
        *sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: *sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        let result = self.writer()?.write_to_known_channel(&header, data);
        result.map_err(|e| self.mcap_err(e))
    }

    /// Writes one message; `log_time` and `publish_time` are both `time_ns`.
    pub fn write<M: Message>(&mut self, topic: &str, time_ns: u64, message: &M) -> Result<()> {
        let mut buffer = std::mem::take(&mut self.buffer);
        let result = encode_json(message, &mut buffer)
            .and_then(|()| self.write_encoded(&Encoded::json::<M>(topic, time_ns, &buffer)));
        self.buffer = buffer;
        result
    }

    /// Copies a message read from another file, unchanged (passthrough).
    pub fn write_raw(&mut self, message: &crate::RawMessage) -> Result<()> {
        self.write_encoded(&Encoded::raw(message))
    }

    /// Writes a message encoded once for every writer of it (the file and the live view).
    /// The first message on a topic and schema fixes its channel.
    pub fn write_encoded(&mut self, m: &Encoded<'_>) -> Result<()> {
        let id = self.channel(
            m.topic,
            m.schema_name,
            m.schema,
            (m.schema_encoding, m.message_encoding),
            m.metadata,
        )?;
        self.write_bytes(id, m.log_time_ns, m.publish_time_ns, m.data)
    }

    /// Adds a metadata record.
    pub fn metadata(&mut self, name: &str, values: BTreeMap<String, String>) -> Result<()> {
        let record = mcap::records::Metadata {
            name: name.to_owned(),
            metadata: values,
        };
        let result = self.writer()?.write_metadata(&record);
        result.map_err(|e| self.mcap_err(e))
    }

    /// Writes the summary and moves the file into place. Returns the file size in bytes.
    pub fn finish(mut self) -> Result<u64> {
        let path = self.path.clone();
        let io = |source| write_failed(&path, source);
        let mut writer = self.writer.take().ok_or_else(|| Error::Invalid {
            what: "writer already finished".into(),
        })?;
        writer.finish().map_err(|e| self.mcap_err(e))?;
        let file = writer
            .into_inner()
            .into_inner()
            .map_err(|e| io(e.into_error()))?;
        file.sync_all().map_err(io)?;
        drop(file);
        let temp = self.temp.take().ok_or_else(|| Error::Invalid {
            what: "writer already finished".into(),
        })?;
        temp.persist(&path).map_err(|e| io(e.error))?;
        std::fs::metadata(&path)
            .map(|m| m.len())
            .map_err(|source| Error::Io { path, source })
    }
}

/// A failed write of `path`, in the system's words.
fn write_failed(path: &Path, source: std::io::Error) -> Error {
    Error::Write {
        path: path.to_owned(),
        source,
    }
}

/// A failed write of `path` reported by the mcap crate: its I/O errors (a full disk) are the
/// system's, not a sign of a bad MCAP file.
fn mcap_write_failed(path: &Path, source: mcap::McapError) -> Error {
    match source {
        mcap::McapError::Io(e) => write_failed(path, e),
        other => write_failed(path, std::io::Error::other(other)),
    }
}

/// Refuses an output path that names one of the inputs (also through links).
pub fn ensure_not_an_input(output: &Path, inputs: &[PathBuf]) -> Result<()> {
    let Ok(out_meta) = std::fs::metadata(output) else {
        return Ok(());
    };
    for input in inputs {
        if let Ok(in_meta) = std::fs::metadata(input) {
            if same_file(&out_meta, &in_meta) {
                return Err(Error::WouldOverwriteInput {
                    path: output.to_owned(),
                });
            }
        }
    }
    Ok(())
}

#[cfg(unix)]
fn same_file(a: &std::fs::Metadata, b: &std::fs::Metadata) -> bool {
    use std::os::unix::fs::MetadataExt;
    a.dev() == b.dev() && a.ino() == b.ino()
}

#[cfg(not(unix))]
fn same_file(a: &std::fs::Metadata, b: &std::fs::Metadata) -> bool {
    a.len() == b.len() && a.modified().ok() == b.modified().ok()
}

/// No channel metadata (our JSON channels have none).
static NO_METADATA: BTreeMap<String, String> = BTreeMap::new();

/// One message already encoded, with what its channel needs: encode once, then hand the same
/// bytes to every writer ([`McapWriter::write_encoded`], the live view).
#[derive(Clone, Copy, Debug)]
pub struct Encoded<'a> {
    /// The topic.
    pub topic: &'a str,
    /// The schema's name, its encoding and its text.
    pub schema_name: &'a str,
    /// See `schema_name`.
    pub schema_encoding: &'a str,
    /// See `schema_name`.
    pub schema: &'a [u8],
    /// The message encoding (`json`, `cdr`).
    pub message_encoding: &'a str,
    /// The channel's metadata (a ROS 2 topic's offered QoS).
    pub metadata: &'a BTreeMap<String, String>,
    /// Log time, ns.
    pub log_time_ns: u64,
    /// Publish time, ns.
    pub publish_time_ns: u64,
    /// The encoded message.
    pub data: &'a [u8],
}

impl<'a> Encoded<'a> {
    /// A message of ours in JSON (`data` from [`encode_json`]) at `time_ns` (log and publish).
    pub fn json<M: Message>(topic: &'a str, time_ns: u64, data: &'a [u8]) -> Self {
        Self {
            topic,
            schema_name: M::SCHEMA_NAME,
            schema_encoding: SCHEMA_ENCODING,
            schema: M::schema_json().as_bytes(),
            message_encoding: MESSAGE_ENCODING,
            metadata: &NO_METADATA,
            log_time_ns: time_ns,
            publish_time_ns: time_ns,
            data,
        }
    }

    /// A message read from another file, as it was.
    pub fn raw(message: &'a crate::RawMessage) -> Self {
        Self {
            log_time_ns: message.log_time_ns,
            publish_time_ns: message.publish_time_ns,
            data: &message.data,
            ..Self::channel_only(&message.channel)
        }
    }

    /// The channel of an input file with no message (empty `data`, time 0): for a sink that
    /// makes its channels before their first message.
    pub fn channel_only(c: &'a crate::ChannelInfo) -> Self {
        Self {
            topic: &c.topic,
            schema_name: &c.schema_name,
            schema_encoding: &c.schema_encoding,
            schema: &c.schema_data,
            message_encoding: &c.message_encoding,
            metadata: &c.metadata,
            log_time_ns: 0,
            publish_time_ns: 0,
            data: &[],
        }
    }
}

/// Encodes `message` as our JSON channels hold it into `buffer` (cleared first).
pub fn encode_json<M: Message>(message: &M, buffer: &mut Vec<u8>) -> Result<()> {
    buffer.clear();
    serde_json::to_writer(&mut *buffer, message).map_err(|source| Error::Encode {
        schema: M::SCHEMA_NAME,
        source,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)] // a failure is a test failure

    use super::*;

    /// The error as `pf-replay` prints it (`{:#}` of anyhow: every source, joined by ": ").
    fn chain(e: &Error) -> String {
        let mut text = e.to_string();
        let mut source = std::error::Error::source(e);
        while let Some(s) = source {
            text.push_str(&format!(": {s}"));
            source = s.source();
        }
        text
    }

    fn names_in(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn an_output_in_a_missing_directory_is_a_write_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("no-such-dir").join("run.mcap");
        let e = McapWriter::create(&out, &WriterOptions::default()).expect_err("no directory");
        let text = chain(&e);
        assert!(matches!(e, Error::Write { .. }), "{text}");
        assert!(text.contains(&out.display().to_string()), "{text}");
        assert!(text.contains("is not an existing directory"), "{text}");
        assert!(!text.contains("not a readable MCAP"), "{text}");
        assert!(names_in(dir.path()).is_empty());
    }

    /// Regression: a full disk during a replay was reported as "not a readable MCAP file".
    #[test]
    fn a_full_disk_is_reported_as_a_write_error_with_the_systems_words() {
        let out = Path::new("/data/run.mcap");
        let full = std::io::Error::from_raw_os_error(28); // ENOSPC on Linux and macOS
        let text = chain(&mcap_write_failed(out, mcap::McapError::Io(full)));
        assert!(text.starts_with("writing /data/run.mcap failed"), "{text}");
        assert!(text.contains("os error 28"), "{text}");
        assert!(!text.contains("readable"), "{text}");
    }

    #[test]
    fn a_writer_dropped_before_finishing_leaves_nothing_behind() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run.mcap");
        let mut writer = McapWriter::create(&out, &WriterOptions::default()).unwrap();
        let tf = crate::foxglove::FrameTransforms { transforms: vec![] };
        writer.write("/tf", 1, &tf).unwrap();
        assert_eq!(names_in(dir.path()).len(), 1, "the temporary file");
        drop(writer); // what an error part-way through a run does
        assert!(names_in(dir.path()).is_empty());
    }

    #[test]
    fn an_output_that_is_an_input_is_refused_and_the_input_kept() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("in.mcap");
        std::fs::write(&input, b"the input").unwrap();
        let options = WriterOptions {
            inputs: vec![input.clone()],
            ..WriterOptions::default()
        };
        let same = dir.path().join(".").join("in.mcap");
        let e = McapWriter::create(&same, &options).expect_err("the input");
        assert!(matches!(e, Error::WouldOverwriteInput { .. }), "{e}");
        assert_eq!(std::fs::read(&input).unwrap(), b"the input");
        assert_eq!(names_in(dir.path()), ["in.mcap"]);
    }
}
