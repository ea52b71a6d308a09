//! The `pf-replay` tool as a library: one module per subcommand, so tests and other tools
//! call exactly what the command line does.
//!
//! ```no_run
//! // Same as `pf-replay params --set sensor.z_hit=20`.
//! let code = pf_replay::cli::run_from_args(["pf-replay", "params", "--set", "sensor.z_hit=20"]);
//! ```

pub mod bench;
pub mod cache_cmd;
pub mod calibrate;
pub mod cli;
pub mod demo;
pub mod diff;
pub mod export;
pub mod map_cmd;
pub mod params_cmd;
pub mod params_file;
pub mod progress;
pub mod render;
pub mod render_cmd;
pub mod run;
pub mod simulate;
pub mod sweep;
pub mod table_cache;
