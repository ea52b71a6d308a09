//! The map crate's error type: every variant names the file concerned.

use std::path::PathBuf;

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can go wrong reading, writing or building a map.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A bad `wean.dat`-format file (the inner error names file, line and column).
    #[error(transparent)]
    Wean(#[from] robotlog::Error),
    /// Reading an MCAP's `/map` failed.
    #[error(transparent)]
    Mcap(#[from] pf_msgs::Error),
    /// Reading or writing a file failed. (The I/O error is part of the message, not a
    /// `source()`, so that `{:#}` chains do not print it twice.)
    #[error("{}: {error}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        error: std::io::Error,
    },
    /// A map YAML file that is not YAML or lacks a key (the message has the line and
    /// column where serde found it).
    #[error("{}: map YAML: {what}", path.display())]
    Yaml {
        /// The YAML file.
        path: PathBuf,
        /// serde's message.
        what: String,
    },
    /// A map YAML key with a value map_server would not accept.
    #[error("{}: `{key}`: {what}", path.display())]
    Key {
        /// The YAML file.
        path: PathBuf,
        /// The key, as in the file.
        key: &'static str,
        /// What was wrong with its value.
        what: String,
    },
    /// A bad PGM or PNG image.
    #[error("{}: {what}", path.display())]
    Image {
        /// The image file.
        path: PathBuf,
        /// What was wrong.
        what: String,
    },
    /// A map that cannot be used as asked (a grid the filter cannot hold, no `/map`, ...).
    #[error("{}: {what}", path.display())]
    Content {
        /// The map file.
        path: PathBuf,
        /// What was wrong.
        what: String,
    },
}

impl Error {
    pub(crate) fn io(path: impl Into<PathBuf>, error: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            error,
        }
    }

    pub(crate) fn content(path: impl Into<PathBuf>, what: impl Into<String>) -> Self {
        Self::Content {
            path: path.into(),
            what: what.into(),
        }
    }

    pub(crate) fn image(path: impl Into<PathBuf>, what: impl Into<String>) -> Self {
        Self::Image {
            path: path.into(),
            what: what.into(),
        }
    }

    pub(crate) fn key(
        path: impl Into<PathBuf>,
        key: &'static str,
        what: impl Into<String>,
    ) -> Self {
        Self::Key {
            path: path.into(),
            key,
            what: what.into(),
        }
    }
}
