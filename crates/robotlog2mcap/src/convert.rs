//! robotlog (+ map) -> MCAP, streaming, in one pass over the log.
//!
//! Two threads: one reads, parses and serialises every message to JSON
//! ([`produce`](produce::produce)), the other writes and compresses. Messages travel in
//! order, so the output does not depend on timing. On two free cores the stages overlap and
//! the writer (mostly zstd) bounds the wall time; `benches/RESULTS.md` has the split.

mod carmen;
mod produce;

pub use carmen::CarmenReport;

use crate::error::{Error, Result};
use crate::map_meta::LoadedMap;
use crate::output::check_outputs;
use crate::progress::bytes_bar;
use crate::provenance::{FileDigest, file_name, keys, tool};
use crate::summary::TopicCounts;
use crate::wire::Profile;
use pf_msgs::{Compression, McapWriter, WriterOptions, topics};
use robotlog::{LenientSummary, LogReader, ReadOptions};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::mpsc::sync_channel;
use std::time::{Duration, Instant};

/// Batches in flight between the two threads.
const QUEUE_BATCHES: usize = 16;

/// What to convert, already validated by the CLI.
#[derive(Clone, Debug)]
pub struct ConvertOptions {
    /// The `.log` or `.log.gz` file.
    pub log: PathBuf,
    /// The `wean.dat`-style map, if any.
    pub map: Option<PathBuf>,
    pub output: PathBuf,
    /// Skip bad lines instead of stopping at the first.
    pub lenient: bool,
    pub compression: Compression,
    /// Draw a progress bar (only ever on a terminal).
    pub progress: bool,
}

/// The log formats the converter reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    /// CMU robotlog (`O`/`L` lines, cm): the Wean Hall logs.
    Robotlog,
    /// CARMEN (`FLASER`, `ODOM`, ... lines, m): the Radish logs.
    Carmen,
}

impl LogFormat {
    /// The format of the log at `path` from its first line (decompressed): CARMEN when it is
    /// a `#` comment or starts with a CARMEN message name, robotlog otherwise.
    pub fn detect(path: &std::path::Path) -> Result<Self> {
        let mut source = robotlog::Source::open(path)?;
        let head =
            std::io::BufRead::fill_buf(&mut source.reader).map_err(|e| Error::io(path, e))?;
        Ok(if ::carmen::looks_like_carmen(head) {
            Self::Carmen
        } else {
            Self::Robotlog
        })
    }
}

/// How to read the log, beyond [`ConvertOptions`]: the format and the CARMEN-only settings;
/// and the wire profile to write.
#[derive(Clone, Debug, PartialEq)]
pub struct InputOptions {
    /// JSON (the default) or ROS 2 messages ([`crate::wire`]).
    pub profile: Profile,
    /// `None`: detect from the content ([`LogFormat::detect`]).
    pub format: Option<LogFormat>,
    /// Beam angles for `FLASER`/`RLASER` scans, replacing the inferred ones.
    pub geometry: ::carmen::GeometryOverride,
    /// How far a CARMEN stamp may go back (out-of-order arrival), s.
    pub max_backstep_secs: f64,
}

impl Default for InputOptions {
    fn default() -> Self {
        Self {
            profile: Profile::Json,
            format: None,
            geometry: ::carmen::GeometryOverride::default(),
            max_backstep_secs: ::carmen::ReadOptions::default().max_backstep_secs,
        }
    }
}

/// What a conversion did.
#[derive(Clone, Debug)]
pub struct ConvertReport {
    pub counts: TopicCounts,
    pub first_ts_secs: f64,
    pub last_ts_secs: f64,
    /// Bytes of log text read (decompressed).
    pub text_bytes: u64,
    pub output_bytes: u64,
    pub skipped: LenientSummary,
    /// `Some(canonical)` when a map was converted: whether its text is rebuilt exactly.
    pub map_canonical: Option<bool>,
    pub elapsed: Duration,
    /// What the CARMEN reader did, for a CARMEN log (its skipped lines are here, not in
    /// [`ConvertReport::skipped`]).
    pub carmen: Option<CarmenReport>,
}

/// Converts one log (and map) to MCAP, detecting the log's format. On any error nothing is
/// left under the output name.
pub fn convert(options: &ConvertOptions) -> Result<ConvertReport> {
    convert_with(options, &InputOptions::default())
}

/// [`convert`] with the format and CARMEN settings given.
pub fn convert_with(options: &ConvertOptions, input: &InputOptions) -> Result<ConvertReport> {
    refuse_mcap(&options.log)?;
    let format = match input.format {
        Some(f) => f,
        None => LogFormat::detect(&options.log)?,
    };
    match format {
        LogFormat::Robotlog => convert_robotlog(options, input.profile),
        LogFormat::Carmen => carmen::convert(options, input),
    }
}

/// The first bytes of every MCAP file (the MCAP specification's magic).
const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// An MCAP given as the log (`robotlog2mcap out.mcap ...`, the way back mixed up) is named as
/// such, instead of "line 1, column 1: not valid UTF-8 text".
fn refuse_mcap(path: &Path) -> Result<()> {
    let mut source = robotlog::Source::open(path)?;
    let head = std::io::BufRead::fill_buf(&mut source.reader).map_err(|e| Error::io(path, e))?;
    if head.starts_with(MCAP_MAGIC) {
        return Err(Error::content(
            path,
            "this is an MCAP file, not a text log: robotlog2mcap reads robotlog or CARMEN \
             text (`.log`, `.log.gz`); `mcap2log` turns an MCAP it wrote back into its log",
        ));
    }
    Ok(())
}

/// The `robotlog.source` metadata record: what the log was and what the way back must
/// rebuild. A plain log read without skipping anything hashes to its own text; otherwise
/// the file is hashed as it is on disk.
#[allow(clippy::too_many_arguments)]
pub(crate) fn source_metadata(
    options: &ConvertOptions,
    gzip: bool,
    skipped_lines: u64,
    text_bytes: u64,
    text_sha256: &str,
    final_newline: bool,
    records: u64,
) -> Result<BTreeMap<String, String>> {
    let log_digest = if !gzip && skipped_lines == 0 {
        FileDigest {
            bytes: text_bytes,
            sha256: text_sha256.to_owned(),
        }
    } else {
        FileDigest::of_file(&options.log)?
    };
    Ok(BTreeMap::from([
        (keys::TOOL.into(), tool()),
        (keys::LOG_NAME.into(), file_name(&options.log)),
        (keys::LOG_BYTES.into(), log_digest.bytes.to_string()),
        (keys::LOG_SHA256.into(), log_digest.sha256),
        (keys::LOG_GZIP.into(), gzip.to_string()),
        (keys::TEXT_BYTES.into(), text_bytes.to_string()),
        (keys::TEXT_SHA256.into(), text_sha256.to_owned()),
        (keys::FINAL_NEWLINE.into(), final_newline.to_string()),
        (keys::RECORDS.into(), records.to_string()),
        (keys::LENIENT.into(), options.lenient.to_string()),
        (keys::SKIPPED_LINES.into(), skipped_lines.to_string()),
    ]))
}

/// The inputs (log and map), checked against the output, and the map read: a bad map
/// fails before anything is written.
pub(crate) fn inputs_and_map(options: &ConvertOptions) -> Result<(Vec<&Path>, Option<LoadedMap>)> {
    let mut inputs = vec![options.log.as_path()];
    inputs.extend(options.map.as_deref());
    check_outputs(&[&options.output], &inputs)?;
    let map = options.map.as_deref().map(LoadedMap::read).transpose()?;
    Ok((inputs, map))
}

/// Adds the map's name, size and hash to `source` and writes its header record.
pub(crate) fn record_map(
    out: &mut McapWriter,
    source: &mut BTreeMap<String, String>,
    map: Option<&LoadedMap>,
    path: Option<&Path>,
) -> Result<()> {
    if let (Some(map), Some(path)) = (map, path) {
        source.insert(keys::MAP_NAME.into(), file_name(path));
        source.insert(keys::MAP_BYTES.into(), map.digest.bytes.to_string());
        source.insert(keys::MAP_SHA256.into(), map.digest.sha256.clone());
        out.metadata(topics::META_MAP_HEADER, map.header_metadata())?;
    }
    Ok(())
}

fn convert_robotlog(options: &ConvertOptions, profile: Profile) -> Result<ConvertReport> {
    let started = Instant::now();
    let (inputs, map) = inputs_and_map(options)?;
    let read_options = ReadOptions {
        lenient: options.lenient,
        ..ReadOptions::default()
    };
    let reader = LogReader::open(&options.log, read_options)?;
    let writer_options = WriterOptions {
        compression: options.compression,
        library: tool(),
        inputs: inputs.iter().map(|p| p.to_path_buf()).collect(),
        profile: profile.header_profile(),
    };
    let mut out = McapWriter::create(&options.output, &writer_options)?;
    let bar = bytes_bar(reader.file_bytes(), options.progress);
    let bytes_read = reader.byte_counter();

    let (tx, rx) = sync_channel(QUEUE_BATCHES);
    let (written, produced) = std::thread::scope(|scope| {
        let producer = scope.spawn(|| produce::produce(reader, map.as_ref(), profile, tx));
        let mut written = Ok(());
        for batch in rx.iter() {
            written = batch.and_then(|batch| {
                batch
                    .iter()
                    .try_for_each(|m| out.write_raw(m))
                    .map_err(Error::from)
            });
            if written.is_err() {
                break;
            }
            bar.set_position(bytes_read.get());
        }
        // Hanging up stops the producer if we stopped early.
        drop(rx);
        (written, producer.join())
    });
    let produced =
        produced.map_err(|_| Error::content(&options.log, "the reading thread panicked"))?;
    written?;
    let reader = &produced.reader;
    let first_ts_secs = produced
        .first_ts_secs
        .ok_or_else(|| Error::content(&options.log, "no records"))?;

    let mut source = source_metadata(
        options,
        reader.is_gzip(),
        reader.summary().skipped_lines,
        reader.text_bytes(),
        &produced.text_sha256,
        reader.ends_with_newline(),
        produced.counts.records(),
    )?;
    record_map(&mut out, &mut source, map.as_ref(), options.map.as_deref())?;
    out.metadata(topics::META_SOURCE, source)?;
    let output_bytes = out.finish()?;
    bar.finish_and_clear();
    Ok(ConvertReport {
        counts: produced.counts,
        first_ts_secs,
        last_ts_secs: produced.last_ts_secs,
        text_bytes: reader.text_bytes(),
        output_bytes,
        skipped: reader.summary().clone(),
        map_canonical: map.map(|m| m.canonical),
        elapsed: started.elapsed(),
        carmen: None,
    })
}
