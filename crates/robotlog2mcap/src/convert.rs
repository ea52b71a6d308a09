//! robotlog (+ map) -> MCAP, streaming, in one pass over the log.
//!
//! Two threads: one reads, parses and serialises every message to JSON
//! ([`produce`](produce::produce)), the other writes and compresses. Messages travel in
//! order, so the output does not depend on timing. On two free cores the stages overlap and
//! the writer (mostly zstd) bounds the wall time; `benches/RESULTS.md` has the split.

mod produce;

use crate::error::{Error, Result};
use crate::map_meta::LoadedMap;
use crate::output::check_outputs;
use crate::progress::bytes_bar;
use crate::provenance::{FileDigest, file_name, keys, tool};
use crate::summary::TopicCounts;
use pf_msgs::{Compression, McapWriter, WriterOptions, topics};
use robotlog::{LenientSummary, LogReader, ReadOptions};
use std::collections::BTreeMap;
use std::path::PathBuf;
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
}

/// Converts one log (and map) to MCAP. On any error nothing is left under the output name.
pub fn convert(options: &ConvertOptions) -> Result<ConvertReport> {
    let started = Instant::now();
    let mut inputs = vec![options.log.as_path()];
    inputs.extend(options.map.as_deref());
    check_outputs(&[&options.output], &inputs)?;
    // The map first: a bad map fails before anything is written.
    let map = options.map.as_deref().map(LoadedMap::read).transpose()?;
    let read_options = ReadOptions {
        lenient: options.lenient,
        ..ReadOptions::default()
    };
    let reader = LogReader::open(&options.log, read_options)?;
    let writer_options = WriterOptions {
        compression: options.compression,
        library: tool(),
        inputs: inputs.iter().map(|p| p.to_path_buf()).collect(),
    };
    let mut out = McapWriter::create(&options.output, &writer_options)?;
    let bar = bytes_bar(reader.file_bytes(), options.progress);
    let bytes_read = reader.byte_counter();

    let (tx, rx) = sync_channel(QUEUE_BATCHES);
    let (written, produced) = std::thread::scope(|scope| {
        let producer = scope.spawn(|| produce::produce(reader, map.as_ref(), tx));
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

    // A plain log read without skipping anything hashes to its own text; otherwise hash
    // the file as it is on disk.
    let log_digest = if !reader.is_gzip() && reader.summary().skipped_lines == 0 {
        FileDigest {
            bytes: reader.text_bytes(),
            sha256: produced.text_sha256.clone(),
        }
    } else {
        FileDigest::of_file(&options.log)?
    };
    let mut source = BTreeMap::from([
        (keys::TOOL.into(), tool()),
        (keys::LOG_NAME.into(), file_name(&options.log)),
        (keys::LOG_BYTES.into(), log_digest.bytes.to_string()),
        (keys::LOG_SHA256.into(), log_digest.sha256),
        (keys::LOG_GZIP.into(), reader.is_gzip().to_string()),
        (keys::TEXT_BYTES.into(), reader.text_bytes().to_string()),
        (keys::TEXT_SHA256.into(), produced.text_sha256.clone()),
        (
            keys::FINAL_NEWLINE.into(),
            reader.ends_with_newline().to_string(),
        ),
        (keys::RECORDS.into(), produced.counts.records().to_string()),
        (keys::LENIENT.into(), options.lenient.to_string()),
        (
            keys::SKIPPED_LINES.into(),
            reader.summary().skipped_lines.to_string(),
        ),
    ]);
    if let (Some(map), Some(path)) = (&map, &options.map) {
        source.insert(keys::MAP_NAME.into(), file_name(path));
        source.insert(keys::MAP_BYTES.into(), map.digest.bytes.to_string());
        source.insert(keys::MAP_SHA256.into(), map.digest.sha256.clone());
        out.metadata(topics::META_MAP_HEADER, map.header_metadata())?;
    }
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
    })
}
