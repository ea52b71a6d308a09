use std::path::PathBuf;

/// Errors of the MCAP layer. Every variant names the file it concerns.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{path}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a readable MCAP file")]
    Mcap {
        path: PathBuf,
        #[source]
        source: mcap::McapError,
    },
    #[error(
        "{path}: this is not an MCAP file (it does not start with the MCAP magic bytes{found}); \
         convert a robotlog text log with robotlog2mcap first: robotlog2mcap LOG --map MAP -o \
         OUT.mcap"
    )]
    NotMcap {
        path: PathBuf,
        /// What the file starts with instead, e.g. `; it starts with text "O 49.02..."`.
        found: String,
    },
    #[error("{path}: file is damaged after {messages_read} messages (byte {offset}): {reason}")]
    Truncated {
        path: PathBuf,
        messages_read: u64,
        offset: u64,
        reason: String,
    },
    #[error("{path}: message on {topic} at {log_time_ns} ns is not a valid {schema}")]
    Decode {
        path: PathBuf,
        topic: String,
        schema: String,
        log_time_ns: u64,
        #[source]
        source: serde_json::Error,
    },
    #[error("encoding a {schema} message")]
    Encode {
        schema: &'static str,
        #[source]
        source: serde_json::Error,
    },
    #[error("{path}: refusing to write over an input file")]
    WouldOverwriteInput { path: PathBuf },
    #[error("{what}")]
    Invalid { what: String },
}

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;
