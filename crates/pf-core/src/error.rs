//! The crate's error type: one `thiserror` enum with a [`Result`] alias.
//!
//! Parameter problems have their own [`ParamError`] (it names the dotted
//! key), because the filter constructor only ever fails on parameters.

use thiserror::Error;

/// `Result` with [`enum@Error`] as the default error type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in pf-core outside the parameter check.
#[derive(Debug, Error)]
pub enum Error {
    /// The occupancy grid given to [`crate::OccupancyGrid::new`] is unusable.
    #[error("invalid occupancy grid: {reason}")]
    InvalidMap {
        /// What was wrong, with the offending cell where there is one.
        reason: String,
    },
    /// A serialised range table was built for another map or configuration
    /// (its key differs from the one the caller expects). Rebuild it.
    #[error("stale range table cache: built for key {found}, expected key {expected}")]
    StaleRangeTable {
        /// Hex of the key the caller expected.
        expected: String,
        /// Hex of the key stored in the bytes.
        found: String,
    },
    /// Serialised range table bytes are truncated, damaged or of another format.
    #[error("corrupt range table cache: {reason}")]
    CorruptRangeTable {
        /// What check failed.
        reason: String,
    },
    /// A parameter failed validation.
    #[error(transparent)]
    Param(#[from] ParamError),
}

impl Error {
    /// True for cache problems (stale or corrupt): the caller should rebuild
    /// the table and overwrite the cache.
    pub fn is_cache_rejection(&self) -> bool {
        matches!(
            self,
            Error::StaleRangeTable { .. } | Error::CorruptRangeTable { .. }
        )
    }
}

/// A parameter value that [`crate::Params::validate`] rejected.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("invalid parameter `{key}`: {reason}")]
pub struct ParamError {
    /// Dotted key of the parameter, e.g. `sensor.sigma_hit_cm`.
    pub key: String,
    /// Why it was rejected, including the value.
    pub reason: String,
}

impl ParamError {
    /// Builds an error for `key`.
    pub fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            reason: reason.into(),
        }
    }
}
