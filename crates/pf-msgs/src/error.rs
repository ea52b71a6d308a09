use std::path::PathBuf;

/// Errors of the MCAP layer. Every variant names the file it concerns.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading or writing a file failed.
    #[error("{path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// The file is not MCAP, or the mcap crate could not read or write it.
    #[error("{path}: not a readable MCAP file")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the mcap crate said.
        #[source]
        source: mcap::McapError,
    },
    /// The file ends or breaks part-way; what came before it was read.
    #[error("{path}: file is damaged after {messages_read} messages (byte {offset}): {reason}")]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Messages read before the damage.
        messages_read: u64,
        /// Byte offset of the damage.
        offset: u64,
        /// What is wrong there.
        reason: String,
    },
    /// A message's bytes are not the JSON its schema describes.
    #[error("{path}: message on {topic} at {log_time_ns} ns is not a valid {schema}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The message's topic.
        topic: String,
        /// The schema it was decoded as.
        schema: String,
        /// The message's log time, ns.
        log_time_ns: u64,
        /// What serde_json said.
        #[source]
        source: serde_json::Error,
    },
    /// A message could not be encoded (a non-finite number, for one).
    #[error("encoding a {schema} message")]
    Encode {
        /// The message's schema.
        schema: &'static str,
        /// What serde_json said.
        #[source]
        source: serde_json::Error,
    },
    /// An output path is one of the inputs.
    #[error("{path}: refusing to write over an input file")]
    WouldOverwriteInput {
        /// The output path.
        path: PathBuf,
    },
    /// Anything else that is wrong with the data, said in words.
    #[error("{what}")]
    Invalid {
        /// What is wrong.
        what: String,
    },
}

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;
