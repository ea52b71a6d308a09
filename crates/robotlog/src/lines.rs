//! Reading a text log line by line, the part every line-oriented log format shares: a bound
//! on the line length (a binary file without newlines must not fill memory), UTF-8 checking,
//! counting lines and bytes, telling a cut last line from a complete one, and the lenient
//! bookkeeping of skipped lines. The robotlog reader and the `carmen` crate's reader both sit
//! on it, each with its own record parser and error kinds.

pub use crate::located::{LineError, Located};
use crate::source::{ByteCounter, Source};
use std::fmt;
use std::io::{self, BufRead, Read};
use std::path::{Path, PathBuf};

/// Longest line accepted, in bytes; a real robotlog `L` line is under 1 kB, a 361-beam
/// CARMEN `FLASER` line under 3 kB. Guards memory against a binary file without newlines.
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// Why a line's bytes are not usable text.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LineFault {
    /// Not UTF-8; `column` is the 1-based byte column of the first bad byte.
    NotUtf8 { column: usize },
    /// Longer than [`MAX_LINE_BYTES`] (the rest of it was skipped without buffering).
    TooLong,
}

/// One line as read.
#[derive(Clone, Debug, PartialEq)]
pub struct Line {
    /// 1-based line number.
    pub number: u64,
    /// The text without its `\n` (a `\r` stays), or why it is unusable.
    pub text: Result<String, LineFault>,
    /// Whether the line ended with `\n` (only the last line of a file may not).
    pub terminated: bool,
}

/// Splits a reader into [`Line`]s.
pub struct LineReader {
    reader: Box<dyn BufRead + Send>,
    lines: u64,
    text_bytes: u64,
    ends_with_newline: bool,
}

impl std::fmt::Debug for LineReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LineReader")
            .field("lines", &self.lines)
            .field("text_bytes", &self.text_bytes)
            .finish_non_exhaustive()
    }
}

impl LineReader {
    /// Reads lines from `reader`.
    pub fn new(reader: Box<dyn BufRead + Send>) -> Self {
        Self {
            reader,
            lines: 0,
            text_bytes: 0,
            ends_with_newline: true,
        }
    }

    /// Lines read so far.
    pub fn lines(&self) -> u64 {
        self.lines
    }

    /// Bytes of text read so far.
    pub fn text_bytes(&self) -> u64 {
        self.text_bytes
    }

    /// Whether the last line read ended with `\n` (meaningful at the end).
    pub fn ends_with_newline(&self) -> bool {
        self.ends_with_newline
    }

    /// The next line, `None` at the end of the input.
    pub fn next_line(&mut self) -> io::Result<Option<Line>> {
        let mut buf = Vec::with_capacity(1024);
        let limit = MAX_LINE_BYTES as u64 + 1;
        let n = (&mut self.reader).take(limit).read_until(b'\n', &mut buf)?;
        if n == 0 {
            return Ok(None);
        }
        self.lines += 1;
        self.text_bytes += n as u64;
        let mut terminated = buf.last() == Some(&b'\n');
        let text = if !terminated && n as u64 == limit {
            let (skipped, rest_terminated) = self.skip_rest_of_line()?;
            self.text_bytes += skipped;
            terminated = rest_terminated;
            Err(LineFault::TooLong)
        } else {
            if terminated {
                buf.pop();
            }
            String::from_utf8(buf).map_err(|e| LineFault::NotUtf8 {
                column: e.utf8_error().valid_up_to() + 1,
            })
        };
        if !terminated {
            self.ends_with_newline = false;
        }
        Ok(Some(Line {
            number: self.lines,
            text,
            terminated,
        }))
    }

    /// Consumes the remainder of an over-long line without buffering it.
    fn skip_rest_of_line(&mut self) -> io::Result<(u64, bool)> {
        let mut skipped = 0u64;
        loop {
            let chunk = self.reader.fill_buf()?;
            if chunk.is_empty() {
                return Ok((skipped, false));
            }
            if let Some(i) = chunk.iter().position(|&b| b == b'\n') {
                self.reader.consume(i + 1);
                return Ok((skipped + i as u64 + 1, true));
            }
            let len = chunk.len();
            self.reader.consume(len);
            skipped += len as u64;
        }
    }
}

/// The lines a lenient reader skipped, with the first few errors (`E` is the reader's parse
/// error type).
#[derive(Clone, Debug, PartialEq)]
pub struct LenientSummary<E = crate::ParseError> {
    pub skipped_lines: u64,
    /// The first few errors, in file order.
    pub first_errors: Vec<E>,
}

impl<E> Default for LenientSummary<E> {
    fn default() -> Self {
        Self {
            skipped_lines: 0,
            first_errors: Vec::new(),
        }
    }
}

impl<E> LenientSummary<E> {
    /// Counts one skipped line, keeping its error while fewer than `max_kept` are kept.
    pub fn skip(&mut self, error: E, max_kept: usize) {
        self.skipped_lines += 1;
        if self.first_errors.len() < max_kept {
            self.first_errors.push(error);
        }
    }
}

/// How a text file ended, for the reader to turn into its own error.
#[derive(Clone, Debug, PartialEq)]
pub enum Ending<E> {
    /// At least one good line, or the reading already ended (with an error it returned).
    Records,
    /// No bytes at all.
    Empty,
    /// Lenient reading skipped every line.
    NoValidRecords { skipped: u64, first: E },
}

/// What a reader of a line-oriented log keeps about its file, whatever the format: where it
/// is, its lines, how many were good, and the lenient bookkeeping. Strict mode stops at the
/// first bad line; lenient mode skips and counts.
pub struct TextFile<E> {
    path: PathBuf,
    lines: LineReader,
    counter: ByteCounter,
    file_bytes: u64,
    gzip: bool,
    lenient: bool,
    max_kept_errors: usize,
    records: u64,
    summary: LenientSummary<E>,
    first_error: Option<E>,
    done: bool,
}

impl<E> fmt::Debug for TextFile<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("TextFile")
            .field("path", &self.path)
            .field("line", &self.lines.lines())
            .finish_non_exhaustive()
    }
}

impl<E: Clone> TextFile<E> {
    /// Opens a plain or gzip file.
    pub fn open(path: &Path, lenient: bool, max_kept_errors: usize) -> crate::Result<Self> {
        let source = Source::open(path)?;
        let mut file = Self::from_reader(source.reader, path, lenient, max_kept_errors);
        file.counter = source.counter;
        file.file_bytes = source.file_bytes;
        file.gzip = source.gzip;
        Ok(file)
    }

    /// Reads from any buffered reader; `path` names it in errors.
    pub fn from_reader(
        reader: Box<dyn BufRead + Send>,
        path: &Path,
        lenient: bool,
        max_kept_errors: usize,
    ) -> Self {
        Self {
            path: path.to_owned(),
            lines: LineReader::new(reader),
            counter: ByteCounter::default(),
            file_bytes: 0,
            gzip: false,
            lenient,
            max_kept_errors,
            records: 0,
            summary: LenientSummary::default(),
            first_error: None,
            done: false,
        }
    }

    /// The next line, `None` at the end or after a strict error.
    pub fn next_line(&mut self) -> io::Result<Option<Line>> {
        if self.done {
            return Ok(None);
        }
        self.lines.next_line()
    }

    /// Counts a good line.
    pub fn accept(&mut self) {
        self.records += 1;
    }

    /// A bad line: strict mode returns the error (and stops), lenient mode counts it.
    pub fn reject(&mut self, error: E) -> Option<E> {
        if !self.lenient {
            self.done = true;
            return Some(error);
        }
        self.summary.skip(error.clone(), self.max_kept_errors);
        self.first_error.get_or_insert(error);
        None
    }

    /// Called at the end of the input: whether anything was read.
    pub fn finish(&mut self) -> Ending<E> {
        if std::mem::replace(&mut self.done, true) || self.records > 0 {
            return Ending::Records;
        }
        match self.first_error.take() {
            None => Ending::Empty,
            Some(first) => Ending::NoValidRecords {
                skipped: self.summary.skipped_lines,
                first,
            },
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Bytes read from disk so far (compressed bytes for gzip); clone it for a progress bar.
    pub fn byte_counter(&self) -> ByteCounter {
        self.counter.clone()
    }

    /// Size of the file on disk (0 for [`TextFile::from_reader`]).
    pub fn file_bytes(&self) -> u64 {
        self.file_bytes
    }

    pub fn is_gzip(&self) -> bool {
        self.gzip
    }

    /// Bytes of (decompressed) text read so far.
    pub fn text_bytes(&self) -> u64 {
        self.lines.text_bytes()
    }

    /// Lines read so far.
    pub fn lines(&self) -> u64 {
        self.lines.lines()
    }

    /// Whether the last line ended with `\n` (meaningful once the input is exhausted).
    pub fn ends_with_newline(&self) -> bool {
        self.lines.ends_with_newline()
    }

    /// What lenient reading skipped.
    pub fn summary(&self) -> &LenientSummary<E> {
        &self.summary
    }
}

/// 1-based byte column of `token`, a subslice of `line`.
pub fn column_of(line: &str, token: &str) -> usize {
    (token.as_ptr() as usize).saturating_sub(line.as_ptr() as usize) + 1
}

/// `s`, cut to 40 characters (with `...`), to keep error messages short when a field is a
/// megabyte of garbage.
pub fn shorten(s: &str) -> String {
    const MAX: usize = 40;
    match s.char_indices().nth(MAX) {
        Some((i, _)) => format!("{}...", &s[..i]),
        None => s.to_owned(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lines(bytes: &[u8]) -> Vec<Line> {
        let mut r = LineReader::new(Box::new(std::io::Cursor::new(bytes.to_vec())));
        std::iter::from_fn(|| r.next_line().unwrap()).collect()
    }

    #[test]
    fn lines_keep_a_carriage_return_and_know_a_missing_newline() {
        let l = lines(b"a\r\nb");
        assert_eq!(l[0].text.as_deref(), Ok("a\r"));
        assert!(l[0].terminated && !l[1].terminated);
        assert_eq!(l[1].number, 2);
    }

    #[test]
    fn bad_bytes_and_long_lines_are_faults() {
        let l = lines(b"ab\xff\n");
        assert_eq!(l[0].text, Err(LineFault::NotUtf8 { column: 3 }));
        let mut long = vec![b'x'; MAX_LINE_BYTES * 2];
        long.extend_from_slice(b"\nok\n");
        let l = lines(&long);
        assert_eq!(l[0].text, Err(LineFault::TooLong));
        assert!(l[0].terminated);
        assert_eq!(l[1].text.as_deref(), Ok("ok"));
    }
}
