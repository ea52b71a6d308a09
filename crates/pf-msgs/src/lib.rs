//! The MCAP side of the toolkit: the one crate that knows channels, schemas and topics.
//!
//! Every message written to MCAP is JSON (`message_encoding = "json"`) described by a
//! self-contained JSON Schema (`schema_encoding = "jsonschema"`) from the workspace's
//! `schemas/` folder, embedded at compile time, except in the ROS 2 profile ([`ros2`]: CDR
//! messages with `ros2msg` schemas, for ROS tools). Viewer-facing messages use the Foxglove
//! well-known schemas ([`foxglove`]) in SI units; our own records and diagnostics live in
//! [`custom`]. [`McapWriter`] writes with the project's conventions (zstd chunks, full summary,
//! indexes, temp file renamed on success) and [`MessageReader`] streams messages back in
//! log-time order, also from files without an index or cut short.
//!
//! ```no_run
//! use pf_msgs::{foxglove::PoseInFrame, topics, McapWriter, WriterOptions};
//! # fn main() -> pf_msgs::Result<()> {
//! let mut out = McapWriter::create("run.mcap".as_ref(), &WriterOptions::default())?;
//! let pose = PoseInFrame::planar(1_500_000_000, "map", 1.0, 2.0, 0.5);
//! out.write(topics::PF_POSE, 1_500_000_000, &pose)?;
//! out.finish()?;
//! for message in pf_msgs::MessageReader::open("run.mcap".as_ref())? {
//!     let message = message?;
//!     if message.topic() == topics::PF_POSE {
//!         let pose: PoseInFrame = message.decode()?;
//!         println!("{} {:?}", message.log_time_ns, pose.pose.position);
//!     }
//! }
//! # Ok(()) }
//! ```

#![warn(missing_docs)]

pub mod custom;
mod error;
pub mod foxglove;
pub mod geometry;
mod map_grid;
mod reader;
pub mod ros2;
pub mod schemas;
mod time;
pub mod topics;
mod writer;

pub use error::{Error, Result};
pub use map_grid::MapGrid;
pub use reader::{ChannelInfo, MessageReader, RawMessage, ReadOrder, list_topics, read_metadata};
pub use time::{ns_from_secs, secs_from_ns};
pub use topics::frames;
pub use writer::{
    Compression, Encoded, McapWriter, WriterOptions, encode_json, ensure_not_an_input,
};

use serde::{Serialize, de::DeserializeOwned};

/// A message type with a schema in `schemas/`.
pub trait Message: Serialize + DeserializeOwned {
    /// The schema name, e.g. `foxglove.PoseInFrame`.
    const SCHEMA_NAME: &'static str;

    /// The JSON Schema text embedded in the binary.
    fn schema_json() -> &'static str {
        schemas::by_name(Self::SCHEMA_NAME).unwrap_or("{}")
    }
}

/// The message encoding of every channel this toolkit writes.
pub const MESSAGE_ENCODING: &str = "json";
/// The schema encoding of every schema this toolkit writes.
pub const SCHEMA_ENCODING: &str = "jsonschema";
