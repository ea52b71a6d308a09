//! Streaming reader of CARMEN logs: one [`Entry`] per line, strict or lenient, with the
//! time each message takes in the output.
//!
//! ## Timestamps
//! A message's time is its `ipc_timestamp`. Real logs are not in time order, so the reader
//! allows three things and counts each ([`TimingSummary`]); everything else that goes back in
//! time is a [`ParseErrorKind::TimestampBackwards`] error:
//! - **Scan-pose copies.** In the Radish corrected logs every `FLASER` is followed by an
//!   `ODOM` that repeats the scan's pose with zero velocities and a stamp that was never
//!   set (0, `1.19877e-71`, `-0.958593`, ...): the scan matcher's copy of the corrected pose.
//!   Such a line takes the scan's time, whatever its stamp says.
//! - **Jitter.** Messages from different processes arrive out of order: the Intel log goes
//!   back by up to 0.89 s. A stamp up to [`ReadOptions::max_backstep_secs`] (1 s by default)
//!   behind the latest one takes the latest time.
//! - **Coarse stamps.** The CSAIL log prints its stamps with six significant digits
//!   (`1.13486e+09`): one unit of the last digit is 10,000 s, so its 406 scans share two
//!   distinct stamps, and its `PARAM` lines (printed in full, `1134863807.658747`) are
//!   "later" than the data after them. A stamp behind the latest by less than the printed
//!   precision of either is not a contradiction and takes the latest time. Equal times are
//!   kept in file order (counted in [`TimingSummary::equal_times`]); nothing is invented to
//!   spread them.
//!
//! Lines without a stamp (comments, `PARAM name value`, the Radish `NEFF` lines) take the
//! latest time. So do `PARAM` and `NEFF` lines that have one: `PARAM` stamps come from the
//! parameter server's clock (absolute time in the Freiburg log, whose data are stamped from
//! the logger's start), and the CSAIL `NEFF` stamps were never set (`0`). Such lines before
//! the first stamp that counts (the header) take that first stamp's time, so a log's time
//! range is that of its data. So [`Entry::time_secs`] never decreases.

use crate::error::{Error, ParseError, ParseErrorKind, Result};
use crate::message::{Message, Pose, Record};
use crate::parse::{LineError, parse_line};
use robotlog::MAX_TIMESTAMP_SECS;
use robotlog::lines::{Ending, LineFault, MAX_LINE_BYTES, TextFile, column_of};
use std::collections::VecDeque;
use std::io::BufRead;
use std::path::Path;

/// How to read.
#[derive(Clone, Debug, PartialEq)]
pub struct ReadOptions {
    /// Skip bad lines (counting them) instead of stopping at the first.
    pub lenient: bool,
    /// How many skipped lines' errors to keep for the summary.
    pub max_kept_errors: usize,
    /// How far a stamp may go back behind the latest one (out-of-order arrival), s.
    pub max_backstep_secs: f64,
}

impl Default for ReadOptions {
    fn default() -> Self {
        Self {
            lenient: false,
            max_kept_errors: 5,
            max_backstep_secs: 1.0,
        }
    }
}

/// How an entry got its time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Timing {
    /// Its own stamp.
    Stamped,
    /// The line has no stamp that orders it (none, or a `PARAM`/`NEFF` stamp): the latest
    /// time, or the first stamp's for the lines before it.
    Unstamped,
    /// Its stamp was behind the latest by `back_secs`, within jitter or printed precision.
    Clamped { back_secs: f64 },
    /// A scan-pose copy right after a scan: the scan's time.
    ScanPoseCopy,
}

/// How the entries got their times, over the whole file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TimingSummary {
    pub unstamped: u64,
    pub clamped: u64,
    /// The largest step back that was clamped, s.
    pub max_clamped_secs: f64,
    pub scan_pose_copies: u64,
    /// Entries with the same time as the entry before them.
    pub equal_times: u64,
    /// The coarsest printed stamp precision seen, s (10,000 for the CSAIL log).
    pub coarsest_stamp_secs: f64,
}

/// One good line.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// 1-based line number.
    pub line: u64,
    pub record: Record,
    /// The line exactly as in the file, without its `\n` (a `\r` stays).
    pub text: String,
    /// The message's time, s; never less than the entry before.
    pub time_secs: f64,
    pub timing: Timing,
}

/// Reads a CARMEN log (plain or gzip) line by line. See the module docs for the timestamp
/// rules; a complete last line without `\n` is accepted (`LogReader::file().ends_with_newline()`),
/// a cut one is a [`ParseErrorKind::TruncatedLastLine`]; an empty file is an error.
pub struct LogReader {
    file: TextFile<ParseError>,
    max_backstep_secs: f64,
    /// The latest stamp: (time, line, printed precision).
    latest: Option<(f64, u64, f64)>,
    last_time: Option<f64>,
    /// The previous entry's laser pose, if it was a scan.
    last_scan_pose: Option<Pose>,
    timing: TimingSummary,
    /// Header lines waiting for the first stamp that counts.
    pending: VecDeque<Entry>,
    /// Entries ready to be returned, in file order.
    ready: VecDeque<Entry>,
}

/// Most header lines held back waiting for the first stamp; beyond, they keep time 0.
const MAX_PENDING: usize = 10_000;

impl std::fmt::Debug for LogReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogReader")
            .field("file", &self.file)
            .finish_non_exhaustive()
    }
}

impl LogReader {
    /// Opens a log, gzip-compressed or not.
    pub fn open(path: &Path, options: ReadOptions) -> Result<Self> {
        let file = TextFile::open(path, options.lenient, options.max_kept_errors)?;
        Ok(Self::with_file(file, &options))
    }

    /// Reads from any buffered reader; `path` names it in errors.
    pub fn from_reader(reader: Box<dyn BufRead + Send>, path: &Path, options: ReadOptions) -> Self {
        let file = TextFile::from_reader(reader, path, options.lenient, options.max_kept_errors);
        Self::with_file(file, &options)
    }

    fn with_file(file: TextFile<ParseError>, options: &ReadOptions) -> Self {
        Self {
            file,
            max_backstep_secs: options.max_backstep_secs,
            latest: None,
            last_time: None,
            last_scan_pose: None,
            timing: TimingSummary::default(),
            pending: VecDeque::new(),
            ready: VecDeque::new(),
        }
    }

    /// The file: path, sizes, bytes read, whether it ended with a newline, what lenient
    /// reading skipped.
    pub fn file(&self) -> &TextFile<ParseError> {
        &self.file
    }

    /// How the entries so far got their times.
    pub fn timing(&self) -> &TimingSummary {
        &self.timing
    }

    /// The next good entry, `Ok(None)` at the end.
    pub fn next_entry(&mut self) -> Result<Option<Entry>> {
        loop {
            if let Some(entry) = self.ready.pop_front() {
                if self.last_time == Some(entry.time_secs) {
                    self.timing.equal_times += 1;
                }
                self.last_time = Some(entry.time_secs);
                return Ok(Some(entry));
            }
            match self.next_parsed()? {
                Some(entry)
                    if self.latest.is_none()
                        && entry.timing == Timing::Unstamped
                        && self.pending.len() < MAX_PENDING =>
                {
                    self.pending.push_back(entry);
                }
                Some(entry) => {
                    let time_secs = entry.time_secs;
                    self.ready.extend(self.pending.drain(..).map(|mut e| {
                        e.time_secs = time_secs;
                        e
                    }));
                    self.ready.push_back(entry);
                }
                None if self.pending.is_empty() => return Ok(None),
                None => self.ready.extend(self.pending.drain(..)),
            }
        }
    }

    /// The next good line, timed but maybe held back.
    fn next_parsed(&mut self) -> Result<Option<Entry>> {
        loop {
            let line = self.file.next_line().map_err(|error| Error::Io {
                path: self.file.path().to_owned(),
                error,
            })?;
            let Some(line) = line else {
                let path = self.file.path().to_owned();
                return match self.file.finish() {
                    Ending::Records => Ok(None),
                    Ending::Empty => Err(Error::Empty { path }),
                    Ending::NoValidRecords { skipped, first } => Err(Error::NoValidRecords {
                        path,
                        skipped,
                        first: Box::new(first),
                    }),
                };
            };
            let result = match line.text {
                Ok(text) => self.check(text, line.number, line.terminated),
                Err(LineFault::NotUtf8 { column }) => Err(LineError {
                    column: Some(column),
                    kind: ParseErrorKind::NotUtf8,
                }),
                Err(LineFault::TooLong) => Err(LineError {
                    column: None,
                    kind: ParseErrorKind::LineTooLong {
                        max: MAX_LINE_BYTES,
                    },
                }),
            };
            match result {
                Ok(entry) => {
                    self.file.accept();
                    self.accept(&entry);
                    return Ok(Some(entry));
                }
                Err(e) => {
                    if let Some(e) = self.file.reject(e.at(self.file.path(), line.number)) {
                        return Err(e.into());
                    }
                }
            }
        }
    }

    fn accept(&mut self, entry: &Entry) {
        let t = &mut self.timing;
        let resolution = entry
            .record
            .stamp
            .as_ref()
            .map_or(0.0, |s| s.printed_resolution_secs);
        if !matches!(entry.timing, Timing::ScanPoseCopy | Timing::Unstamped) {
            t.coarsest_stamp_secs = t.coarsest_stamp_secs.max(resolution);
        }
        match entry.timing {
            Timing::Stamped => {
                if self.latest.is_none_or(|(ts, ..)| entry.time_secs >= ts) {
                    self.latest = Some((entry.time_secs, entry.line, resolution));
                }
            }
            Timing::Unstamped => t.unstamped += 1,
            Timing::Clamped { back_secs } => {
                t.clamped += 1;
                t.max_clamped_secs = t.max_clamped_secs.max(back_secs);
            }
            Timing::ScanPoseCopy => t.scan_pose_copies += 1,
        }
        self.last_scan_pose = match &entry.record.message {
            Message::Laser(l) => l.laser_pose,
            _ => None,
        };
    }

    fn check(&self, text: String, line: u64, terminated: bool) -> Result<Entry, LineError> {
        let body = text.strip_suffix('\r').unwrap_or(&text);
        let record = parse_line(body).map_err(|mut e| {
            if !terminated {
                e.kind = ParseErrorKind::TruncatedLastLine(Box::new(e.kind));
            }
            e
        })?;
        let latest_secs = self.latest.map_or(0.0, |l| l.0);
        let ordering_stamp = match record.message {
            Message::Param { .. } | Message::Neff { .. } => None,
            _ => record.stamp.as_ref(),
        };
        let (time_secs, timing) = match ordering_stamp {
            None => (latest_secs, Timing::Unstamped),
            Some(stamp) => {
                let ts = stamp.ipc_secs;
                if self.is_scan_pose_copy(&record.message) {
                    if ts == latest_secs {
                        (ts, Timing::Stamped)
                    } else {
                        (latest_secs, Timing::ScanPoseCopy)
                    }
                } else {
                    let column = stamp_column(body);
                    if !(0.0..=MAX_TIMESTAMP_SECS).contains(&ts) {
                        return Err(LineError {
                            column,
                            kind: ParseErrorKind::TimestampOutOfRange {
                                field: body.split_ascii_whitespace().count() - 2,
                                name: "ipc_timestamp",
                                found: ts,
                                max: MAX_TIMESTAMP_SECS,
                            },
                        });
                    }
                    match self.latest {
                        Some((previous_ts, previous_line, previous_resolution))
                            if ts < previous_ts =>
                        {
                            let back_secs = previous_ts - ts;
                            let allowed = self
                                .max_backstep_secs
                                .max(previous_resolution)
                                .max(stamp.printed_resolution_secs);
                            if back_secs > allowed {
                                return Err(LineError {
                                    column,
                                    kind: ParseErrorKind::TimestampBackwards {
                                        ts,
                                        back_secs,
                                        previous_ts,
                                        previous_line,
                                        tolerance_secs: self.max_backstep_secs,
                                    },
                                });
                            }
                            (previous_ts, Timing::Clamped { back_secs })
                        }
                        _ => (ts, Timing::Stamped),
                    }
                }
            }
        };
        Ok(Entry {
            line,
            record,
            text,
            time_secs,
            timing,
        })
    }

    /// An `ODOM` right after a scan that repeats the scan's pose with zero velocities.
    fn is_scan_pose_copy(&self, message: &Message) -> bool {
        match (message, self.last_scan_pose) {
            (
                Message::Odom {
                    pose,
                    tv_m_s,
                    rv_rad_s,
                    accel_m_s2,
                },
                Some(scan),
            ) => *pose == scan && *tv_m_s == 0.0 && *rv_rad_s == 0.0 && *accel_m_s2 == 0.0,
            _ => false,
        }
    }
}

/// Column of the `ipc_timestamp` field: the third field from the end.
fn stamp_column(body: &str) -> Option<usize> {
    let tokens: Vec<&str> = body.split_ascii_whitespace().collect();
    let i = tokens.len().checked_sub(3)?;
    Some(column_of(body, tokens[i]))
}

impl Iterator for LogReader {
    type Item = Result<Entry>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_entry().transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reader(text: &[u8], options: ReadOptions) -> LogReader {
        LogReader::from_reader(
            Box::new(std::io::Cursor::new(text.to_vec())),
            Path::new("t.log"),
            options,
        )
    }

    fn read_all(text: &str) -> Result<Vec<Entry>> {
        reader(text.as_bytes(), ReadOptions::default()).collect()
    }

    fn parse_error(text: &[u8]) -> ParseError {
        match reader(text, ReadOptions::default()).collect::<Result<Vec<_>>>() {
            Err(Error::Parse(e)) => *e,
            other => panic!("expected a parse error, got {other:?}"),
        }
    }

    const SCAN: &str = "FLASER 2 1.5 81.91 0.6 -0.03 -0.35 0.6 -0.03 -0.35 32.9 pippo 32.9";

    #[test]
    fn a_scan_pose_copy_takes_the_scans_time() {
        let text = format!(
            "ODOM 0 0 0 0 0 0 32.8 pippo 32.8\n{SCAN}\nODOM 0.6 -0.03 -0.35 0 0 0 6.1e-62 pippo 6.1e-62\nNEFF 15\n\
             ODOM 0.6 -0.03 -0.35 0 0 0 33.0 pippo 33.0\n"
        );
        let entries = read_all(&text).unwrap();
        let times: Vec<f64> = entries.iter().map(|e| e.time_secs).collect();
        assert_eq!(times, [32.8, 32.9, 32.9, 32.9, 33.0]);
        assert_eq!(entries[2].timing, Timing::ScanPoseCopy);
        assert_eq!(entries[3].timing, Timing::Unstamped);
    }

    #[test]
    fn jitter_is_clamped_and_a_real_step_back_is_an_error() {
        let text = "ODOM 0 0 0 0 0 0 2684.65 p 2684.65\nODOM 0 0 0 0 0 0 2683.76 p 2683.76\n";
        let mut r = reader(text.as_bytes(), ReadOptions::default());
        let times: Vec<f64> = r.by_ref().map(|e| e.unwrap().time_secs).collect();
        assert_eq!(times, [2684.65, 2684.65]);
        assert_eq!(r.timing().clamped, 1);
        let e = parse_error(b"ODOM 0 0 0 0 0 0 5 p 5\nODOM 0 0 0 0 0 0 3 p 3\n");
        assert_eq!((e.line, e.column), (2, Some(18)));
        assert!(
            matches!(
                e.kind,
                ParseErrorKind::TimestampBackwards {
                    previous_line: 1,
                    ..
                }
            ),
            "{e}"
        );
        // A copy of a pose that is not the scan's is no excuse.
        let text = format!("{SCAN}\nODOM 0.7 -0.03 -0.35 0 0 0 0 pippo 0\n");
        assert!(read_all(&text).is_err());
    }

    #[test]
    fn six_significant_digit_stamps_are_not_a_step_back() {
        let text = "ODOM 0 0 0 0 0 0 1134863807.6 pippo 1134863807.6\n\
                    ODOM 0 0 0 0 0 0 1.13486e+09 pippo 1.13486e+09\n\
                    ODOM 0 0 0 0 0 0 1.13487e+09 pippo 1.13487e+09\n";
        let mut r = reader(text.as_bytes(), ReadOptions::default());
        let times: Vec<f64> = r.by_ref().map(|e| e.unwrap().time_secs).collect();
        assert_eq!(times, [1134863807.6, 1134863807.6, 1.13487e9]);
        assert_eq!(r.timing().coarsest_stamp_secs, 1e4);
        assert_eq!(r.timing().equal_times, 1);
    }

    #[test]
    fn header_lines_take_the_first_data_stamp_and_param_clocks_do_not_count() {
        let text = "# formats\nPARAM robot_length 0.54 1071078718.46 merci 1071078718.46\n\
                    ODOM 0 0 0 0 0 0 0.015885 pippo 0.015885\nNEFF 27.6 0 pippo 0\n";
        let entries = read_all(text).unwrap();
        let times: Vec<f64> = entries.iter().map(|e| e.time_secs).collect();
        assert_eq!(times, [0.015885; 4]);
        assert_eq!(read_all("# only a comment\n").unwrap()[0].time_secs, 0.0);
    }

    #[test]
    fn bad_files_name_file_line_and_column() {
        assert!(matches!(read_all(""), Err(Error::Empty { .. })));
        let e = parse_error(b"ODOM 0 0 0 0 0 0 1 p 1\nODOM 0 0 0 0 0");
        assert_eq!(e.line, 2);
        assert!(
            e.to_string().starts_with("t.log:2:15: truncated last line"),
            "{e}"
        );
        let e = parse_error(b"\x1f\x8b\x08\x00binary\xff\n");
        assert!(
            matches!(
                e.kind,
                ParseErrorKind::NotUtf8 | ParseErrorKind::BadMessageName { .. }
            ),
            "{e}"
        );
        let e = parse_error(b"ODOM 0 0 0 0 0 0 -1 p -1\n");
        assert!(
            matches!(e.kind, ParseErrorKind::TimestampOutOfRange { field: 8, .. }),
            "{e}"
        );
    }

    #[test]
    fn lenient_reading_skips_and_counts() {
        let text = "ODOM 0 0 0 0 0 0 1 p 1\nODOM x\nODOM 0 0 0 0 0 0 2 p 2\n";
        let mut r = reader(
            text.as_bytes(),
            ReadOptions {
                lenient: true,
                ..ReadOptions::default()
            },
        );
        let lines: Vec<u64> = r.by_ref().map(|e| e.unwrap().line).collect();
        assert_eq!(lines, [1, 3]);
        assert_eq!(r.file().summary().skipped_lines, 1);
        let mut r = reader(
            b"x\n",
            ReadOptions {
                lenient: true,
                ..ReadOptions::default()
            },
        );
        assert!(matches!(
            r.next_entry(),
            Err(Error::NoValidRecords { skipped: 1, .. })
        ));
    }

    /// Lines of a plausible log, some of them broken, some stamps going back.
    fn log_text() -> impl proptest::strategy::Strategy<Value = String> {
        use proptest::prelude::*;
        let line = prop_oneof![
            (0u32..5000).prop_map(|t| format!("ODOM 0 0 0 0 0 0 {t} h {t}")),
            (0u32..5000).prop_map(|t| format!("FLASER 2 1 2 0 0 0 0 0 0 {t} h {t}")),
            Just("ODOM 0 0 0 0 0 0 0 pippo 0".to_owned()),
            Just("NEFF 15".to_owned()),
            Just("# comment".to_owned()),
            "[ -~]{0,30}",
        ];
        (proptest::collection::vec(line, 0..30), any::<bool>()).prop_map(|(lines, newline)| {
            let mut text = lines.join("\n");
            if newline && !text.is_empty() {
                text.push('\n');
            }
            text
        })
    }

    proptest::proptest! {
        #[test]
        fn times_never_decrease_and_kept_lines_rebuild_the_text(text in log_text(), lenient in proptest::bool::ANY) {
            let options = ReadOptions { lenient, ..ReadOptions::default() };
            let mut r = reader(text.as_bytes(), options);
            let (mut out, mut last, mut failed) = (String::new(), f64::NEG_INFINITY, false);
            loop {
                match r.next_entry() {
                    Ok(Some(e)) => {
                        proptest::prop_assert!(e.time_secs >= last);
                        last = e.time_secs;
                        out += &e.text;
                        out.push('\n');
                    }
                    Ok(None) => break,
                    Err(_) => {
                        failed = true;
                        break;
                    }
                }
            }
            if !r.file().ends_with_newline() {
                out.pop();
            }
            if !failed && r.file().summary().skipped_lines == 0 {
                proptest::prop_assert_eq!(out, text);
            }
        }
    }
}
