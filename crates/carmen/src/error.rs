//! The crate's error type: every parse error names the file, the line, the column (when one
//! field is to blame) and what was expected.

use std::io;
use std::path::PathBuf;

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong reading a CARMEN log.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The operating system refused to open or read the file.
    #[error("{}: {error}", path.display())]
    Io { path: PathBuf, error: io::Error },
    /// A line is malformed.
    #[error(transparent)]
    Parse(Box<ParseError>),
    /// The file holds no bytes at all.
    #[error("{}: empty file: expected CARMEN log lines (`ODOM ...`, `FLASER ...`)", path.display())]
    Empty { path: PathBuf },
    /// Lenient reading skipped every line.
    #[error("{}: no valid message: all {skipped} lines were bad; the first: {first}", path.display())]
    NoValidRecords {
        path: PathBuf,
        skipped: u64,
        first: Box<ParseError>,
    },
}

impl Error {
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

impl From<robotlog::Error> for Error {
    fn from(e: robotlog::Error) -> Self {
        match e {
            robotlog::Error::Io { path, error } => Self::Io { path, error },
            other => Self::Io {
                path: PathBuf::new(),
                error: io::Error::other(other.to_string()),
            },
        }
    }
}

/// A malformed line, located in its file: path, 1-based line, 1-based byte column (when one
/// field is to blame) and the [`ParseErrorKind`].
pub type ParseError = robotlog::lines::Located<ParseErrorKind>;

/// What exactly is wrong. Field numbers are 1-based and count the message name as field 1.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ParseErrorKind {
    #[error("empty line: expected a CARMEN message (`NAME fields...`) or a `#` comment")]
    EmptyLine,
    #[error("the line is not valid UTF-8 text")]
    NotUtf8,
    #[error("line longer than {max} bytes: expected a CARMEN text line")]
    LineTooLong { max: usize },
    #[error(
        "{found:?} is not a message name: expected an upper-case word such as `ODOM` or `FLASER`"
    )]
    BadMessageName { found: String },
    #[error("`{message}` has {found} fields, expected {expected}: `{layout}`")]
    WrongFieldCount {
        message: String,
        expected: String,
        found: usize,
        layout: &'static str,
    },
    #[error(
        "`{message}`: field {field} (`{name}`) says {declared} but the line has {found} fields, \
         which fits {fits}: `{layout}`"
    )]
    CountMismatch {
        message: String,
        field: usize,
        name: &'static str,
        declared: usize,
        found: usize,
        fits: String,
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
    #[error(
        "field {field} (`{name}`): expected a count (a whole number up to {max}), found {found:?}"
    )]
    NotACount {
        field: usize,
        name: &'static str,
        found: String,
        max: usize,
    },
    #[error("field {field} (`{name}`): expected a range >= 0 m, found {found}")]
    NegativeRange {
        field: usize,
        name: String,
        found: f64,
    },
    #[error("field {field} (`{name}`): expected a timestamp from 0 to {max} s, found {found}")]
    TimestampOutOfRange {
        field: usize,
        name: &'static str,
        found: f64,
        max: f64,
    },
    #[error(
        "timestamp {ts} s is {back_secs} s earlier than {previous_ts} s on line {previous_line}: \
         expected timestamps that do not go back by more than {tolerance_secs} s \
         (or by more than the printed precision of the two stamps)"
    )]
    TimestampBackwards {
        ts: f64,
        back_secs: f64,
        previous_ts: f64,
        previous_line: u64,
        tolerance_secs: f64,
    },
    #[error("truncated last line (no newline at the end of the file): {0}")]
    TruncatedLastLine(Box<ParseErrorKind>),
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
