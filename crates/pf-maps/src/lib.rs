//! pf-maps: occupancy maps in the formats people hold them in, and maps built from a
//! log's scans at known poses.
//!
//! - [`placed`]: one entry point for every `--map`, [`load_placed`] (the grid and where its
//!   lower-left corner lies), for
//!   the Wean `wean.dat` format and ROS map_server YAML + PGM/PNG ([`ros`] has map_server's
//!   reading rules, [`image`] the PGM/PNG codecs); [`PlacedMap::from_mcap`] reads an MCAP's
//!   `/map`; [`write_ros_map`] writes files that map_server and nav2 load.
//! - [`occupancy`]: occupancy grid mapping with known poses (Probabilistic Robotics, Tables
//!   9.1 and 9.2: log odds, inverse range sensor model), pure computation.
//!
//! Units: metres and radians, as on the wire (pf-core's grid takes `resolution_m * 100`).
//! Depends on robotlog (the `wean.dat` reader) and pf-msgs (the grid types, the MCAP reader);
//! the converter and pf-replay use it, pf-core does not (no I/O there).
//!
//! ```
//! use pf_maps::occupancy::{LaserPose, LogOddsGrid, MappingParams};
//!
//! // One beam of 2 m straight ahead, three times: the wall cell ends up occupied.
//! let params = MappingParams { resolution_m: 0.1, ..MappingParams::default() };
//! let mut grid = LogOddsGrid::covering((0.0, 0.0), (3.0, 1.0), params);
//! let laser = LaserPose { x_m: 0.05, y_m: 0.55, theta_rad: 0.0 };
//! for _ in 0..3 {
//!     grid.integrate(laser, 0.0, 0.0, &[2.0]);
//! }
//! let occupancy = grid.occupancy();
//! assert!(occupancy[5 * grid.width + 20] > 0.9);
//! assert!(occupancy[5 * grid.width + 10] < 0.3);
//! ```

#![warn(missing_docs)]

pub mod error;
pub mod image;
pub mod occupancy;
pub mod placed;
pub mod ros;

pub use error::{Error, Result};
pub use placed::{
    PlacedMap, free_from_percent, is_ros_yaml, load_placed, percent_from_free, write_ros_map,
};
pub use ros::MapMode;

/// Cell size assumed when a `wean.dat`-format header does not state one (the Wean map's
/// 10 cm).
pub const DEFAULT_RESOLUTION_CM: f64 = 10.0;

/// The tool named in the files this crate writes.
pub fn tool() -> String {
    format!("pf-maps {}", env!("CARGO_PKG_VERSION"))
}
