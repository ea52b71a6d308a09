//! Reading CARMEN 2-D laser logs (the format of the Radish data sets: Intel lab, ACES,
//! CSAIL, Freiburg 079, ...): one message per line, `NAME fields... ipc_timestamp
//! ipc_hostname logger_timestamp`, in metres, radians and seconds. No MCAP here (that is the
//! converter, `robotlog2mcap`).
//!
//! - [`LogReader`] streams a `.log` or `.log.gz` file into [`Entry`]s: the parsed
//!   [`Record`], the line's exact text (so a file is rebuilt byte for byte from the entries)
//!   and the time the message takes (see [the timestamp rules](reader)). Bad lines are errors
//!   naming file, line, column and what was expected ([`ParseError`]);
//!   [`ReadOptions::lenient`] skips and counts them instead.
//! - Messages: `FLASER`, `RLASER`, `RAWLASER1`-`4`, `ROBOTLASER1`/`2` ([`Laser`]), `ODOM`,
//!   `TRUEPOS`, `PARAM`, `SYNC`, `NEFF`, `#` comments, and any other upper-case message name
//!   kept as [`Message::Unknown`].
//! - [`LaserParams::geometry`] gives the beams' angles: stated by the newer laser messages,
//!   inferred from the beam count for `FLASER`/`RLASER` ([`geometry`]).
//!
//! ```
//! use carmen::{LogReader, Message, ReadOptions};
//! use std::path::Path;
//!
//! # fn main() -> carmen::Result<()> {
//! let text = "ODOM 0.1 0 0 0 0 0 1.5 host 1.5\nNEFF 15\n";
//! let reader = LogReader::from_reader(Box::new(text.as_bytes()), Path::new("demo.log"),
//!     ReadOptions::default());
//! let mut rebuilt = String::new();
//! for entry in reader {
//!     let entry = entry?;
//!     if let Message::Odom { pose, .. } = &entry.record.message {
//!         assert_eq!(pose.x_m, 0.1);
//!     }
//!     assert_eq!(entry.time_secs, 1.5); // NEFF has no stamp: it takes the latest time
//!     rebuilt += &entry.text;
//!     rebuilt.push('\n');
//! }
//! assert_eq!(rebuilt, text);
//! # Ok(())
//! # }
//! ```

mod error;
pub mod geometry;
mod message;
mod parse;
pub mod reader;

pub use error::{Error, ParseError, ParseErrorKind, Result};
pub use geometry::{GeometryOverride, GeometrySource, LaserParams, ScanGeometry};
pub use message::{Laser, LaserConfig, LaserKind, Message, Pose, Record, Stamp};
pub use parse::{LineError, MAX_READINGS, parse_line};
pub use reader::{Entry, LogReader, ReadOptions, Timing, TimingSummary};

/// Whether `text` (the start of a log) looks like a CARMEN log rather than a robotlog: its
/// first line that is not blank is a `#` comment or starts with a CARMEN message name
/// (robotlog lines start with a single `O` or `L`).
pub fn looks_like_carmen(text: &[u8]) -> bool {
    let text = String::from_utf8_lossy(text);
    let Some(first) = text.lines().map(str::trim).find(|l| !l.is_empty()) else {
        return false;
    };
    if first.starts_with('#') {
        return true;
    }
    let word = first.split_ascii_whitespace().next().unwrap_or("");
    word.len() > 1
        && word
            .bytes()
            .all(|b| b.is_ascii_uppercase() || b.is_ascii_digit() || b == b'_')
}
