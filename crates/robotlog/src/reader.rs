//! Streaming reader of robotlog files: one [`Entry`] per line, strict or lenient.

use crate::error::{Error, ParseError, ParseErrorKind, Result};
use crate::lines::{Ending, LineFault, TextFile};
pub use crate::lines::{LenientSummary, MAX_LINE_BYTES};
use crate::parse::{LineError, parse_line};
use crate::record::Record;
use crate::source::ByteCounter;
use std::io::BufRead;
use std::path::Path;

/// How to treat bad lines.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ReadOptions {
    /// Skip bad lines (counting them) instead of stopping at the first.
    pub lenient: bool,
    /// How many skipped lines' errors to keep for the summary.
    pub max_kept_errors: usize,
}

impl Default for ReadOptions {
    fn default() -> Self {
        Self {
            lenient: false,
            max_kept_errors: 5,
        }
    }
}

impl ReadOptions {
    /// Lenient reading keeping the first five errors.
    pub fn lenient() -> Self {
        Self {
            lenient: true,
            ..Self::default()
        }
    }
}

/// One good line: where it was, what it says and its exact text.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// 1-based line number in the file.
    pub line: u64,
    pub record: Record,
    /// The line exactly as in the file, without its `\n` (a `\r` of a CRLF file stays), so
    /// the file can be rebuilt byte for byte even where it is not canonical.
    pub text: String,
}

impl Entry {
    /// Whether [`text`](Self::text) is exactly the canonical print of
    /// [`record`](Self::record) ([`Record::write_canonical`]), so that the record alone
    /// rebuilds the line. Every line of the five Wean logs is. Conservative: never true for
    /// a line that differs (it is decided from the line's spelling, without printing).
    pub fn is_canonical(&self) -> bool {
        self.record.is_canonical_text(&self.text)
    }
}

/// Reads a robotlog file line by line.
///
/// Strict mode yields the first bad line as an error and then ends. Lenient mode skips bad
/// lines and keeps count in [`LogReader::summary`]. Timestamps must never decrease across
/// records of both types. A last line without `\n` is accepted when it is a complete record
/// ([`LogReader::ends_with_newline`] then says `false`, so a writer can reproduce the file);
/// a cut last line is a [`ParseErrorKind::TruncatedLastLine`]. An empty file, or one where
/// lenient reading kept nothing, is an error at the end.
pub struct LogReader {
    file: TextFile<ParseError>,
    last_ts: Option<(f64, u64)>,
}

impl std::fmt::Debug for LogReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogReader")
            .field("file", &self.file)
            .finish_non_exhaustive()
    }
}

impl LogReader {
    /// Opens a `.log` or `.log.gz` file.
    pub fn open(path: &Path, options: ReadOptions) -> Result<Self> {
        Ok(Self {
            file: TextFile::open(path, options.lenient, options.max_kept_errors)?,
            last_ts: None,
        })
    }

    /// Reads from any buffered reader; `path` names it in errors.
    pub fn from_reader(reader: Box<dyn BufRead + Send>, path: &Path, options: ReadOptions) -> Self {
        Self {
            file: TextFile::from_reader(reader, path, options.lenient, options.max_kept_errors),
            last_ts: None,
        }
    }

    pub fn path(&self) -> &Path {
        self.file.path()
    }

    /// Bytes read from disk so far (compressed bytes for gzip); clone it for a progress bar.
    pub fn byte_counter(&self) -> ByteCounter {
        self.file.byte_counter()
    }

    /// Size of the file on disk (0 for [`LogReader::from_reader`]).
    pub fn file_bytes(&self) -> u64 {
        self.file.file_bytes()
    }

    pub fn is_gzip(&self) -> bool {
        self.file.is_gzip()
    }

    /// Bytes of (decompressed) log text read so far.
    pub fn text_bytes(&self) -> u64 {
        self.file.text_bytes()
    }

    /// Lines read so far.
    pub fn lines(&self) -> u64 {
        self.file.lines()
    }

    /// Whether the last line ended with `\n` (meaningful once the reader is exhausted).
    pub fn ends_with_newline(&self) -> bool {
        self.file.ends_with_newline()
    }

    /// What lenient reading skipped.
    pub fn summary(&self) -> &LenientSummary {
        self.file.summary()
    }

    /// The next good entry, `Ok(None)` at the end.
    pub fn next_entry(&mut self) -> Result<Option<Entry>> {
        loop {
            let line = self
                .file
                .next_line()
                .map_err(|e| Error::io(self.path(), e))?;
            let Some(line) = line else {
                return match self.file.finish() {
                    Ending::Records => Ok(None),
                    Ending::Empty => Err(Error::Empty {
                        path: self.path().to_owned(),
                    }),
                    Ending::NoValidRecords { skipped, first } => Err(Error::NoValidRecords {
                        path: self.path().to_owned(),
                        skipped,
                        first: Box::new(first),
                    }),
                };
            };
            let result = match line.text {
                Ok(text) => self.check(text, line.number, line.terminated),
                Err(fault) => Err(line_fault(fault)),
            };
            match result {
                Ok(entry) => {
                    self.file.accept();
                    self.last_ts = Some((entry.record.ts_secs(), entry.line));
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

    fn check(&self, text: String, line: u64, terminated: bool) -> Result<Entry, LineError> {
        let body = text.strip_suffix('\r').unwrap_or(&text);
        let record = parse_line(body).map_err(|mut e| {
            if !terminated {
                e.kind = ParseErrorKind::TruncatedLastLine(Box::new(e.kind));
            }
            e
        })?;
        if let Some((previous_ts, previous_line)) = self.last_ts
            && record.ts_secs() < previous_ts
        {
            let last_field = body.trim_end().rfind(|c: char| c.is_ascii_whitespace());
            return Err(LineError {
                column: last_field.map(|i| i + 2),
                kind: ParseErrorKind::TimestampBackwards {
                    ts: record.ts_secs(),
                    previous_ts,
                    previous_line,
                },
            });
        }
        Ok(Entry { line, record, text })
    }
}

/// The error of a line whose bytes are not text.
fn line_fault(fault: LineFault) -> LineError {
    match fault {
        LineFault::NotUtf8 { column } => LineError {
            column: Some(column),
            kind: ParseErrorKind::NotUtf8,
        },
        LineFault::TooLong => LineError {
            column: None,
            kind: ParseErrorKind::LineTooLong {
                max: MAX_LINE_BYTES,
            },
        },
    }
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
    use crate::writer::LogWriter;

    fn reader(text: &str, options: ReadOptions) -> LogReader {
        let bytes = text.as_bytes().to_vec();
        LogReader::from_reader(
            Box::new(std::io::Cursor::new(bytes)),
            Path::new("t.log"),
            options,
        )
    }

    fn read_all(text: &str) -> Result<Vec<Entry>> {
        reader(text, ReadOptions::default()).collect()
    }

    fn parse_error(text: &str) -> ParseError {
        match read_all(text) {
            Err(Error::Parse(e)) => *e,
            other => panic!("expected a parse error, got {other:?}"),
        }
    }

    /// Reads and rewrites from the entries' text, as the converter does.
    fn round_trip(text: &str) -> Vec<u8> {
        let mut r = reader(text, ReadOptions::default());
        let mut w = LogWriter::new(Vec::new(), Path::new("out.log"));
        while let Some(e) = r.next_entry().unwrap() {
            w.write_line(&e.text).unwrap();
        }
        w.finish(r.ends_with_newline()).unwrap()
    }

    #[test]
    fn entries_carry_line_numbers_and_text() {
        let entries = read_all("O 1 2 3 0.5\nO 1 2 3 0.5\nO 4 5 6 1.0\n").unwrap();
        assert_eq!(entries.len(), 3);
        assert_eq!(entries[2].line, 3);
        assert_eq!(entries[2].text, "O 4 5 6 1.0");
    }

    #[test]
    fn odd_text_round_trips_byte_for_byte() {
        for text in ["O 1 2 3 4\r\nO 1e2 2 3 5\r\n", "O  1 2\t3 4\n", "O 1 2 3 4"] {
            assert_eq!(round_trip(text), text.as_bytes(), "{text:?}");
        }
    }

    #[test]
    fn a_complete_last_line_without_newline_is_accepted() {
        let mut r = reader("O 1 2 3 4\nO 1 2 3 5", ReadOptions::default());
        assert_eq!(r.by_ref().count(), 2);
        assert!(!r.ends_with_newline());
    }

    #[test]
    fn a_cut_last_line_is_a_truncation_error_naming_the_line() {
        let e = parse_error("O 1 2 3 4\nO 1 2 3 5\nO 1 2");
        assert_eq!(e.line, 3);
        assert!(matches!(
            e.kind.innermost(),
            ParseErrorKind::WrongFieldCount {
                expected: 5,
                found: 3,
                ..
            }
        ));
        assert!(
            e.to_string().starts_with("t.log:3:6: truncated last line"),
            "{e}"
        );
    }

    #[test]
    fn a_short_line_in_the_middle_is_a_plain_field_count_error() {
        let e = parse_error("O 1 2 3 4\nO 1 2\nO 1 2 3 5\n");
        assert_eq!(e.line, 2);
        assert!(matches!(e.kind, ParseErrorKind::WrongFieldCount { .. }));
    }

    #[test]
    fn timestamps_going_backwards_name_both_lines() {
        let e = parse_error("O 1 2 3 4\nO 1 2 3 5\nO 1 2 3 4.5\n");
        assert_eq!(e.line, 3);
        assert_eq!(e.column, Some(9));
        assert_eq!(
            e.kind,
            ParseErrorKind::TimestampBackwards {
                ts: 4.5,
                previous_ts: 5.0,
                previous_line: 2
            }
        );
    }

    #[test]
    fn an_empty_file_is_an_error() {
        assert!(matches!(read_all(""), Err(Error::Empty { .. })));
        assert_eq!(parse_error("\n").kind, ParseErrorKind::EmptyLine);
    }

    #[test]
    fn invalid_utf8_is_an_error() {
        let mut r = LogReader::from_reader(
            Box::new(&b"O 1 2 \xff 4\n"[..]),
            Path::new("t.log"),
            ReadOptions::default(),
        );
        let e = r.next_entry().unwrap_err();
        assert_eq!(
            e.as_parse().map(|p| (&p.kind, p.column)),
            Some((&ParseErrorKind::NotUtf8, Some(7)))
        );
    }

    #[test]
    fn an_overlong_line_is_refused_without_buffering_it() {
        let text = format!("O 1 2 3 4\n{}\nO 1 2 3 5\n", "9".repeat(MAX_LINE_BYTES * 3));
        let e = parse_error(&text);
        assert_eq!(
            (e.line, e.kind),
            (
                2,
                ParseErrorKind::LineTooLong {
                    max: MAX_LINE_BYTES
                }
            )
        );
        let mut r = reader(&text, ReadOptions::lenient());
        let lines: Vec<u64> = r.by_ref().map(|e| e.unwrap().line).collect();
        assert_eq!(lines, [1, 3]);
        assert_eq!(r.text_bytes(), text.len() as u64);
    }

    #[test]
    fn lenient_mode_skips_counts_and_keeps_the_first_errors() {
        let text = "O 1 2 3 1\nX\nO 1 2 3 0.5\nO a 2 3 2\nO 1 2 3 3\n\nL 1\nO 1 2 3 4\nO 1 2";
        let mut r = reader(
            text,
            ReadOptions {
                lenient: true,
                max_kept_errors: 3,
            },
        );
        let lines: Vec<u64> = r.by_ref().map(|e| e.unwrap().line).collect();
        assert_eq!(lines, [1, 5, 8]);
        let summary = r.summary();
        assert_eq!(summary.skipped_lines, 6);
        let kept: Vec<u64> = summary.first_errors.iter().map(|e| e.line).collect();
        assert_eq!(kept, [2, 3, 4]);
        assert!(matches!(
            summary.first_errors[1].kind,
            ParseErrorKind::TimestampBackwards { .. }
        ));
    }

    #[test]
    fn lenient_mode_with_nothing_valid_is_an_error() {
        let mut r = reader("X\nY\n", ReadOptions::lenient());
        match r.next_entry() {
            Err(Error::NoValidRecords {
                skipped: 2, first, ..
            }) => assert_eq!(first.line, 1),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn strict_mode_stops_after_the_first_error() {
        let mut r = reader("X\nO 1 2 3 4\n", ReadOptions::default());
        assert!(r.next().is_some_and(|e| e.is_err()));
        assert!(r.next().is_none());
    }
}
