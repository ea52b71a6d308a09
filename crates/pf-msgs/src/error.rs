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
    /// Writing an output file failed (no such directory, no permission, a full disk). The
    /// partial file is removed; a file already under that name is left as it was.
    #[error("writing {path} failed (nothing was written under that name)")]
    Write {
        /// The output file.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// The file is not MCAP, or the mcap crate could not read it.
    #[error("{path}: not a readable MCAP file")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the mcap crate said.
        #[source]
        source: mcap::McapError,
    },
    /// The file does not start with the MCAP magic bytes.
    #[error(
        "{path}: this is not an MCAP file (it does not start with the MCAP magic bytes{found}); \
         convert a robotlog or CARMEN text log with robotlog2mcap first: robotlog2mcap LOG --map MAP -o \
         OUT.mcap"
    )]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// What the file starts with instead, e.g. `; it starts with text "O 49.02..."`.
        found: String,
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
    #[error(
        "{}message on {topic} at {log_time_ns} ns is not a valid {schema}",
        file_prefix(path)
    )]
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
    /// A ROS 2 (CDR) message could not be decoded as its type.
    #[error("message {message_index} on {topic}: not a valid CDR {type_name}: {reason}")]
    Ros2Decode {
        /// The message's topic.
        topic: String,
        /// The message's index, as the caller counts (usually within its topic, from 0).
        message_index: u64,
        /// The ROS 2 type it was decoded as.
        type_name: &'static str,
        /// What was wrong.
        reason: String,
    },
    /// A ROS 2 message could not be encoded as CDR.
    #[error("encoding a {type_name} message as CDR: {reason}")]
    Ros2Encode {
        /// The ROS 2 type.
        type_name: &'static str,
        /// What the encoder said.
        reason: String,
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

/// `"PATH: "`, or nothing for an empty path: [`crate::RawMessage::decode`] does not know its
/// file, and the caller names it (a `: message on ...` with nothing before the colon read as a
/// missing word).
fn file_prefix(path: &std::path::Path) -> String {
    if path.as_os_str().is_empty() {
        String::new()
    } else {
        format!("{}: ", path.display())
    }
}
