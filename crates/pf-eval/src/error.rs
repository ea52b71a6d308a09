//! The one error type of pf-eval.

use std::path::PathBuf;

/// What can go wrong reading trajectories or comparing them. Every variant names the file,
/// or the poses, it concerns.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Opening or reading an MCAP failed (the error names the file).
    #[error(transparent)]
    Msgs(#[from] pf_msgs::Error),
    /// Decoding a message of a file failed; `context` says which file and what was read.
    #[error("{context}")]
    Decode {
        /// Which file and what was being read.
        context: String,
        /// What the MCAP layer said.
        #[source]
        source: pf_msgs::Error,
    },
    /// Reading a text file failed.
    #[error("reading {}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// The data cannot be evaluated as asked (no poses, nothing matched, an alignment that
    /// is not determined); the text says what and where.
    #[error("{what}")]
    Invalid {
        /// What is wrong.
        what: String,
    },
}

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// An [`Error::Invalid`] from a formatted message.
macro_rules! invalid {
    ($($arg:tt)*) => {
        return Err($crate::Error::Invalid { what: format!($($arg)*) })
    };
}
pub(crate) use invalid;
