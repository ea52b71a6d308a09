//! Lossless conversion between CMU robotlog text logs (plus their `wean.dat` map) and MCAP.
//!
//! Two binaries, thin over this library: `robotlog2mcap LOG [--map MAP] -o OUT.mcap` and
//! `mcap2robotlog IN.mcap -o OUT.log [--map-out MAP]`. The MCAP side goes through `pf-msgs`.
//!
//! What a converted file holds (log time = publish time = the record's `ts` in ns):
//!
//! | topic | schema | content |
//! |---|---|---|
//! | `/map` | `foxglove.Grid` | the map once, at the first timestamp, frame `map`, 0.1 m cells, row 0 = y 0; int8 `occupancy` (0-100, -1 unknown) and float32 `free_probability` (the file's value) |
//! | `/odom` | `foxglove.PoseInFrame` | each `O` record, frame `odom`, metres |
//! | `/scan` | `foxglove.LaserScan` | each `L` record, 180 ranges in metres, frame `laser`, -pi/2 .. +pi/2 |
//! | `/tf` | `foxglove.FrameTransforms` | `odom -> base_link` for every record (a scan's own interpolated robot pose) |
//! | `/tf_static` | `foxglove.FrameTransforms` | the whole static set in each message: `map -> odom` as the identity (the odometry frame, not localized, so a viewer with fixed frame `map` shows the map) and `base_link -> laser` (the mount, from the log's laser pose); written at the first record and again only when the mount changes |
//! | `/robotlog/odometry`, `/robotlog/laser` | `robotlog.Odometry`, `robotlog.Laser` | the record in cm with its exact original line |
//!
//! Metadata `robotlog.source` names the sources (name, size, SHA-256), the tool and version,
//! the SHA-256 of the text the way back rebuilds, and whether the last line had a newline;
//! `robotlog.map_header` keeps the map's header lines. `mcap2robotlog` writes each record's
//! original line (checked against its fields) and verifies the result against that hash.
//!
//! ```no_run
//! use robotlog2mcap::{ConvertOptions, ExportOptions, convert, export};
//! use std::path::PathBuf;
//! # fn main() -> robotlog2mcap::Result<()> {
//! let report = convert(&ConvertOptions {
//!     log: "robotdata1.log".into(),
//!     map: Some("wean.dat".into()),
//!     output: "robotdata1.mcap".into(),
//!     lenient: false,
//!     compression: pf_msgs::Compression::Zstd,
//!     progress: false,
//! })?;
//! println!("{}", report.counts.describe());
//! let back = export(&ExportOptions {
//!     input: "robotdata1.mcap".into(),
//!     output: "copy.log".into(),
//!     map_out: Some(PathBuf::from("copy.dat")),
//!     progress: false,
//! })?;
//! assert_eq!(back.verified, Some(true));
//! # Ok(()) }
//! ```

pub mod carmen_msgs;
pub mod cli;
mod convert;
mod error;
mod export;
mod fast_json;
pub mod map_io;
pub mod map_meta;
pub mod messages;
mod output;
mod progress;
pub mod provenance;
mod summary;
pub mod wire;

pub use convert::{
    CarmenReport, ConvertOptions, ConvertReport, InputOptions, LogFormat, convert, convert_with,
};
pub use error::{Error, Result};
pub use export::{ExportOptions, ExportReport, ExportedMap, export};
pub use summary::{TopicCounts, human_bytes};
