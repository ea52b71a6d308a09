//! The crate's error type: every parse error names the file, the line, the column (when one
//! field is to blame) and what was expected.

use std::io;
use std::path::PathBuf;

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong reading or writing robotlog and map files.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The operating system refused to open, read or write a file.
    /// (The I/O error is part of the message, not a `source()`, so that `{:#}` chains do
    /// not print it twice.)
    #[error("{}: {error}", path.display())]
    Io { path: PathBuf, error: io::Error },
    /// A line (or a map value) is malformed.
    #[error(transparent)]
    Parse(Box<ParseError>),
    /// The file holds no bytes at all.
    #[error("{}: empty file: expected at least one `O` or `L` record", path.display())]
    Empty { path: PathBuf },
    /// A map built in code is inconsistent (e.g. a value count that is not width x height).
    #[error("invalid map: {reason}")]
    InvalidMap { reason: String },
    /// Lenient reading skipped every line: there is nothing left to convert.
    #[error("{}: no valid record: all {skipped} lines were bad; the first: {first}", path.display())]
    NoValidRecords {
        path: PathBuf,
        skipped: u64,
        first: Box<ParseError>,
    },
}

impl Error {
    pub(crate) fn io(path: impl Into<PathBuf>, error: io::Error) -> Self {
        Self::Io {
            path: path.into(),
            error,
        }
    }

    /// The parse error inside, if this is one.
    pub fn as_parse(&self) -> Option<&ParseError> {
        match self {
            Self::Parse(e) => Some(e),
            Self::NoValidRecords { first, .. } => Some(first),
            _ => None,
        }
    }
}

impl From<ParseError> for Error {
    fn from(e: ParseError) -> Self {
        Self::Parse(Box::new(e))
    }
}

/// A malformed line or value, located in its file: path, 1-based line, 1-based byte
/// column (when one field is to blame) and the [`ParseErrorKind`].
pub type ParseError = crate::located::Located<ParseErrorKind>;

/// What exactly is wrong. Field numbers are 1-based and count the record letter as field 1,
/// so in `L x y theta ...` field 2 is `x`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ParseErrorKind {
    #[error("unknown record type {found:?}: expected `O` (odometry) or `L` (laser)")]
    UnknownRecordType { found: String },
    #[error("empty line: expected an `O` or `L` record")]
    EmptyLine,
    #[error("the line is not valid UTF-8 text")]
    NotUtf8,
    #[error("line longer than {max} bytes: expected a robotlog text line")]
    LineTooLong { max: usize },
    #[error("`{record}` record has {found} fields, expected {expected}: `{layout}`")]
    WrongFieldCount {
        record: char,
        expected: usize,
        found: usize,
        layout: &'static str,
    },
    #[error("field {field} (`{name}`): expected a number, found {found:?}")]
    NotANumber {
        field: usize,
        name: String,
        found: String,
    },
    #[error("field {field} (`{name}`): expected a finite number, found {found:?}")]
    NotFinite {
        field: usize,
        name: String,
        found: String,
    },
    #[error("field {field} (`{name}`): expected a range >= 0 cm, found {found}")]
    NegativeRange {
        field: usize,
        name: String,
        found: f64,
    },
    #[error("field {field} (`ts`): expected a timestamp from 0 to {max} s, found {found}")]
    TimestampOutOfRange { field: usize, found: f64, max: f64 },
    #[error(
        "timestamp {ts} s is earlier than {previous_ts} s on line {previous_line}: \
         expected timestamps that never decrease"
    )]
    TimestampBackwards {
        ts: f64,
        previous_ts: f64,
        previous_line: u64,
    },
    #[error("truncated last line (no newline at the end of the file): {0}")]
    TruncatedLastLine(Box<ParseErrorKind>),
    #[error(
        "expected a line `global_map[0]: WIDTH HEIGHT` after the header; \
         none in the first {searched_lines} lines"
    )]
    MapMissingSize { searched_lines: u64 },
    #[error("expected `global_map[0]: WIDTH HEIGHT` with two positive integers, found {found:?}")]
    MapBadSize { found: String },
    #[error("map size {width} x {height} is beyond the limit of {max} x {max} cells")]
    MapTooLarge { width: u64, height: u64, max: u64 },
    #[error(
        "the size line promises {expected} cells ({width} x {height}) but the file ends after {found}"
    )]
    MapTooFewCells {
        expected: usize,
        found: usize,
        width: usize,
        height: usize,
    },
    #[error("more values than the {expected} cells ({width} x {height}) the size line promises")]
    MapTooManyCells {
        expected: usize,
        width: usize,
        height: usize,
    },
    #[error("map line longer than {max} bytes")]
    MapLineTooLong { max: usize },
    #[error("cell (x {x}, y {y}): expected a number, found {found:?}")]
    MapNotANumber { x: usize, y: usize, found: String },
    #[error(
        "cell (x {x}, y {y}): expected a free-space probability in [0, 1] or a negative value \
         (unknown), found {found:?}"
    )]
    MapValueOutOfRange { x: usize, y: usize, found: String },
}

impl ParseErrorKind {
    /// The kind without a [`ParseErrorKind::TruncatedLastLine`] wrapper.
    pub fn innermost(&self) -> &ParseErrorKind {
        match self {
            Self::TruncatedLastLine(inner) => inner.innermost(),
            other => other,
        }
    }
}
