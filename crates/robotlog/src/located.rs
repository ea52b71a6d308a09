//! Where a parse error of a line-oriented format is: its own module so that the error type
//! (`error.rs`) and the line reader (`lines.rs`, which reads through `source.rs`, which
//! reports I/O through `error.rs`) both use it without importing each other in a loop.
//! Re-exported as `robotlog::lines::{Located, LineError}`.

use std::fmt;
use std::path::{Path, PathBuf};

/// An error `kind` located in a file: what every parse error of a line-oriented format
/// carries (robotlog's and CARMEN's `ParseError` are this with their own kinds).
#[derive(Clone, Debug, PartialEq)]
pub struct Located<K> {
    pub path: PathBuf,
    /// 1-based line number.
    pub line: u64,
    /// 1-based byte column of the offending field, when one field is to blame.
    pub column: Option<usize>,
    pub kind: K,
}

impl<K: fmt::Display> fmt::Display for Located<K> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.path.display(), self.line)?;
        if let Some(column) = self.column {
            write!(f, ":{column}")?;
        }
        write!(f, ": {}", self.kind)
    }
}

impl<K: fmt::Display + fmt::Debug> std::error::Error for Located<K> {}

/// A problem in one line before it is placed in a file: the column to blame and what.
#[derive(Clone, Debug, PartialEq)]
pub struct LineError<K> {
    /// 1-based byte column of the offending field, if one field is to blame.
    pub column: Option<usize>,
    pub kind: K,
}

impl<K> LineError<K> {
    /// Places the error at `line` of `path`.
    pub fn at(self, path: &Path, line: u64) -> Located<K> {
        Located {
            path: path.to_owned(),
            line,
            column: self.column,
            kind: self.kind,
        }
    }
}
