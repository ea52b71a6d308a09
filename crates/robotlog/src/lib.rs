//! Reading and writing the CMU robotlog text formats: the `O`/`L` log lines of the Wean Hall
//! data set and the `wean.dat` occupancy map. No MCAP here (that is `pf-msgs`).
//!
//! - [`LogReader`] streams a `.log` or `.log.gz` file line by line into [`Entry`]s: the parsed
//!   [`Record`] (cm, rad, s, as in the file) plus the line's exact text, so a file can be
//!   rebuilt byte for byte even where its spelling is unusual. Bad lines are errors naming
//!   file, line, column and what was expected ([`ParseError`]); [`ReadOptions::lenient`]
//!   skips and counts them instead.
//! - [`LogWriter`] writes original lines verbatim or records in the canonical Wean form
//!   (six-decimal floats, integer ranges).
//! - [`MapFile`] reads and writes the map format, keeping its header lines.
//!
//! ```
//! use robotlog::{LogReader, LogWriter, ReadOptions, Record};
//! use std::path::Path;
//!
//! # fn main() -> robotlog::Result<()> {
//! let text = "O 49.021999 19.049999 -2.857103 0.000000\nO 49.021999 19.049999 -2.857103 0.1\n";
//! let mut reader = LogReader::from_reader(Box::new(text.as_bytes()), Path::new("demo.log"),
//!     ReadOptions::default());
//! let mut out = LogWriter::new(Vec::new(), Path::new("copy.log"));
//! while let Some(entry) = reader.next_entry()? {
//!     if let Record::Odometry(o) = &entry.record {
//!         assert_eq!(o.pose.x_cm, 49.021999);
//!     }
//!     out.write_line(&entry.text)?; // verbatim: "0.1" stays "0.1"
//! }
//! assert_eq!(out.finish(reader.ends_with_newline())?, text.as_bytes());
//! # Ok(())
//! # }
//! ```

mod error;
pub mod lines;
mod located;
mod map;
mod number;
mod parse;
mod reader;
mod record;
mod source;
mod writer;

pub use error::{Error, ParseError, ParseErrorKind, Result};
pub use map::{MAX_MAP_SIDE, MapFile, RESOLUTION_KEY};
pub use number::{parse_f64, write_u64};
pub use parse::{LineError, MAX_TIMESTAMP_SECS, parse_line};
pub use reader::{Entry, LenientSummary, LogReader, MAX_LINE_BYTES, ReadOptions};
pub use record::{LASER_BEAMS, LASER_FIELDS, Laser, ODOMETRY_FIELDS, Odometry, Pose, Record};
pub use source::{ByteCounter, Source};
pub use writer::LogWriter;
