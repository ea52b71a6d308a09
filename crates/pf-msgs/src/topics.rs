//! Topic and frame names: the contract between the converter, the replay tool and viewers.

/// The occupancy map, once (`foxglove.Grid`, frame `map`).
pub const MAP: &str = "/map";
/// Odometry poses (`foxglove.PoseInFrame`, frame `odom`).
pub const ODOM: &str = "/odom";
/// Laser scans (`foxglove.LaserScan`, frame `laser`).
pub const SCAN: &str = "/scan";
/// Transforms (`foxglove.FrameTransforms`): `odom -> base_link`, `base_link -> laser`,
/// and from the localizer `map -> odom`.
pub const TF: &str = "/tf";
/// Raw robotlog `O` records, original units (`robotlog.Odometry`).
pub const RAW_ODOMETRY: &str = "/robotlog/odometry";
/// Raw robotlog `L` records, original units (`robotlog.Laser`).
pub const RAW_LASER: &str = "/robotlog/laser";
/// True robot pose from the simulator (`foxglove.PoseInFrame`, frame `map`).
pub const GROUND_TRUTH: &str = "/ground_truth";
/// The filter's estimate after each sensor update (`foxglove.PoseInFrame`, frame `map`).
pub const PF_POSE: &str = "/pf/pose";
/// Particle snapshots (`foxglove.PointCloud`, frame `map`).
pub const PF_PARTICLES: &str = "/pf/particles";
/// Ranges the map predicts at the estimate (`foxglove.LaserScan`, frame `map`).
pub const PF_EXPECTED_SCAN: &str = "/pf/expected_scan";
/// Filter diagnostics (`pf.FilterStats`).
pub const PF_STATS: &str = "/pf/stats";
/// Wall-clock timing of the filter steps (`pf.FilterTiming`).
pub const PF_TIMING: &str = "/pf/timing";
/// Per-pose error of a diff (`pf.DiffError`).
pub const DIFF_ERROR: &str = "/diff/error";

/// Metadata record written by the converter: source files and tool.
pub const META_SOURCE: &str = "robotlog.source";
/// Metadata record holding the map file's header lines, to rebuild it byte for byte.
pub const META_MAP_HEADER: &str = "robotlog.map_header";
/// Metadata record written by the replay tool: parameters, seed, tool, input hash.
pub const META_PARAMS: &str = "pf.params";

/// Frame names (REP-105).
pub mod frames {
    /// The map frame (REP-105).
    pub const MAP: &str = "map";
    /// The odometry frame.
    pub const ODOM: &str = "odom";
    /// The robot body frame.
    pub const BASE_LINK: &str = "base_link";
    /// The laser's frame.
    pub const LASER: &str = "laser";
}
