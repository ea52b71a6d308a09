//! The converter's error type.

use std::path::PathBuf;

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can stop a conversion. Every variant names the file concerned.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A bad log or map file (the inner error names file, line and column).
    #[error(transparent)]
    Text(#[from] robotlog::Error),
    /// A bad CARMEN log (the inner error names file, line and column).
    #[error(transparent)]
    Carmen(#[from] carmen::Error),
    /// The MCAP side failed.
    #[error(transparent)]
    Mcap(#[from] pf_msgs::Error),
    /// A bad map file (the inner error names the file, and the key or line).
    #[error(transparent)]
    Map(#[from] pf_maps::Error),
    /// (The I/O error is part of the message, not a `source()`, so that `{:#}` chains do
    /// not print it twice.)
    #[error("{}: {error}", path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{}: refusing to write over an input file ({})", output.display(), input.display())]
    WouldOverwriteInput { output: PathBuf, input: PathBuf },
    #[error("{}: given as two different outputs", path.display())]
    DuplicateOutput { path: PathBuf },
    #[error("{}: {what}", path.display())]
    BadContent { path: PathBuf, what: String },
}

impl Error {
    pub(crate) fn io(path: impl Into<PathBuf>, error: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            error,
        }
    }

    pub(crate) fn content(path: impl Into<PathBuf>, what: impl Into<String>) -> Self {
        Self::BadContent {
            path: path.into(),
            what: what.into(),
        }
    }
}
