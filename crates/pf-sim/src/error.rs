//! The simulator's error type: what was wrong, with the file or the parameter key.

use std::path::PathBuf;

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can stop a simulation.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A simulator parameter out of range.
    #[error("{key} = {what}")]
    Param {
        /// The dotted key (`drive.speed_m_s`).
        key: &'static str,
        /// Its value and what it must be.
        what: String,
    },
    /// A parameter file that cannot be read, parsed or validated.
    #[error("{}: {what}", path.display())]
    ParamFile {
        /// The file.
        path: PathBuf,
        /// What was wrong (a parse error names line and column, a bad value its key).
        what: String,
    },
    /// A bad job: duration, or outputs named twice.
    #[error("{what}")]
    Job {
        /// What was wrong.
        what: String,
    },
    /// The map has no room for the robot to drive.
    #[error("{what}")]
    Map {
        /// What was wrong.
        what: String,
    },
    /// No route could be planned.
    #[error("planning the route: {what}")]
    Plan {
        /// What failed.
        what: String,
    },
    /// A recording a semi-real run cannot be made from.
    #[error("{}: {what}", path.display())]
    Recording {
        /// The recording.
        path: PathBuf,
        /// What it lacks.
        what: String,
    },
    /// A simulated record that does not parse back (a bug).
    #[error("simulated line does not parse back ({what}): {line}")]
    Roundtrip {
        /// The parser's complaint.
        what: String,
        /// The line.
        line: String,
    },
    /// The map's grid was refused by pf-core.
    #[error("{}: {error}", path.display())]
    Grid {
        /// The map file.
        path: PathBuf,
        /// pf-core's reason.
        error: pf_core::Error,
    },
    /// Reading or writing a file failed.
    #[error("{}: {error}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        error: std::io::Error,
    },
    /// A bad log file (the inner error names file, line and column).
    #[error(transparent)]
    Log(#[from] robotlog::Error),
    /// The map file could not be read (the inner error names it).
    #[error("reading the map: {0}")]
    MapFile(#[from] robotlog2mcap::Error),
    /// The MCAP side failed.
    #[error(transparent)]
    Mcap(#[from] pf_msgs::Error),
    /// Serialising the parameters for the output's metadata failed.
    #[error("serialising the parameters: {0}")]
    Json(#[from] serde_json::Error),
}

impl Error {
    pub(crate) fn param(key: &'static str, what: impl Into<String>) -> Self {
        Self::Param {
            key,
            what: what.into(),
        }
    }

    pub(crate) fn job(what: impl Into<String>) -> Self {
        Self::Job { what: what.into() }
    }

    pub(crate) fn recording(path: impl Into<PathBuf>, what: impl Into<String>) -> Self {
        Self::Recording {
            path: path.into(),
            what: what.into(),
        }
    }
}
