//! `pf-replay run`: replay a recording through the particle filter and write what it believed
//! to a new MCAP.
//!
//! The command line ([`RunArgs`]) is parsed once into a checked [`RunConfig`]; [`replay`]
//! does the work and returns a [`RunSummary`] (also used by `bench`). The steps live in
//! submodules: [`input`] (what the recording holds, the map, turning messages into odometry
//! and scan events), [`odometry`] (odometry bookkeeping and the REP-105 `map -> odom`
//! transform), [`outputs`] (the messages written per update), [`snapshot`] (particle clouds),
//! [`provenance`] (the `pf.params` metadata), [`sinks`] (the file and, with `--live`, the
//! [`live`] view, fed the same messages), [`mount`] (which laser mount the run uses: `--set`,
//! else the recording's, else the parameters') and [`pipeline`] (the loop itself).
//!
//! The filter reads odometry in one of two ways, chosen by what the recording holds:
//! - the raw robotlog records (`/robotlog/odometry`, `/robotlog/laser`, cm) when present:
//!   every `O` line's pose, and the robot pose each `L` line carries (the odometry pose at the
//!   scan time, as the original homework uses it), then the scan's ranges from the same record;
//! - otherwise `/odom` (metres) for odometry and `/scan` (metres) for ranges, each scan
//!   taking the latest odometry pose;
//! - in a ROS 2 bag, a `LaserScan` topic, the `odom -> base_link` transforms or an
//!   `Odometry` topic, and the laser mount from TF ([`ros2`]); every scan takes the odometry
//!   at its own stamp (the sample of that stamp or the interpolation around it).
//!
//! The motion update runs once before each scan, with the odometry composed since the last
//! one (as nav2's AMCL and Beluga do; [`odometry::OdometryTracker`]), and only if the robot
//! moved: an unchanged pose means the robot did not move, and sampling the motion model for a
//! zero motion would only add the `alpha` noise's floor (zero here) and waste time. The
//! sensor update runs on every scan.

pub mod event;
pub mod file_thread;
pub mod frame;
pub mod input;
pub mod live;
pub mod mount;
pub mod odometry;
pub mod outputs;
pub mod pipeline;
pub mod provenance;
pub mod read_ahead;
pub mod ros2;
pub mod sinks;
pub mod snapshot;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, bail};
use pf_core::{Params, Pose2};

use self::ros2::TopicChoice;
use crate::params_file::ParamSources;
use crate::table_cache::CacheOutcome;
use robotlog2mcap::wire::Profile;

pub use pipeline::{replay, replay_with_bar};

/// Default of `--snapshot-every`.
pub const DEFAULT_SNAPSHOT_EVERY: u64 = 1;
/// Default of `--snapshot-max`.
pub const DEFAULT_SNAPSHOT_MAX: usize = 1000;

/// Arguments of `pf-replay run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// The recording to replay (MCAP from `robotlog2mcap`, the simulator or any tool using the
    /// same topics). Never modified.
    #[arg(value_name = "IN.mcap")]
    pub input: PathBuf,
    /// Where to write the result. Written to a temporary file beside it and renamed at the
    /// end; may not be the input. Needed unless `--live` is given: `--live` without `-o` only
    /// serves the replay and writes no file.
    #[arg(short, long, value_name = "OUT.mcap", required_unless_present = "live")]
    pub output: Option<PathBuf>,
    #[command(flatten)]
    pub params: ParamSources,
    /// Seed of the filter's random streams. The same input, parameters and seed give the same
    /// output, whatever `--threads` is.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Number of particles (shorthand for `--set filter.particles=N`, applied last): the count
    /// with `filter.kld.enabled=false`. With KLD on (the default) the count after every
    /// resampling is KLD's, between `filter.kld.min_particles` and `filter.kld.max_particles`
    /// (set those to change it), and this only sizes the global initialisation's selection.
    /// The summary line prints the counts the run used.
    #[arg(long, value_name = "N")]
    pub particles: Option<usize>,
    /// Worker threads for the filter (default: one per core). Changes speed, never results.
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    #[command(flatten)]
    pub window: WindowArgs,
    /// Write a `/pf/particles` snapshot every K-th sensor update (1 = every update, 0 = never).
    #[arg(long, value_name = "K", default_value_t = DEFAULT_SNAPSHOT_EVERY)]
    pub snapshot_every: u64,
    /// At most M particles per snapshot, chosen by a systematic (low-variance) subsample by
    /// weight; a particle drawn k times appears once with weight k / M. 0 = all particles
    /// with their own weights (full fidelity; with `--snapshot-every 1` that is every
    /// particle of every update, a large file).
    #[arg(long, value_name = "M", default_value_t = DEFAULT_SNAPSHOT_MAX)]
    pub snapshot_max: usize,
    /// Do not copy the input's channels (map, scans, odometry, transforms) into the output;
    /// it then holds only what the filter produced.
    #[arg(long)]
    pub no_passthrough: bool,
    /// A damaged or cut input is read up to the damage; with this flag that is a warning and
    /// exit status 0, without it the output is still written but the exit status is 2.
    #[arg(long)]
    pub allow_truncated: bool,
    #[command(flatten)]
    pub source: SourceArgs,
    /// The outputs' wire profile: `json` (Foxglove schemas, `/pf/*`; the default) or `ros2`
    /// (nav2's conventions, all CDR: `/amcl_pose`, `/particle_cloud`, `/tf`; see README).
    #[arg(long, value_enum, default_value = "json")]
    pub profile: Profile,
    /// No progress bar and no summary line (warnings and errors are still printed).
    #[arg(short, long)]
    pub quiet: bool,
    #[command(flatten)]
    pub live: live::LiveArgs,
}

/// How a replay reads its recording: the map and, in a ROS 2 bag, the topics. One declaration
/// for `run`, `sweep` and `calibrate` (`#[command(flatten)]`).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SourceArgs {
    /// Use this map instead of the recording's `/map`: a `wean.dat`-format file (`.gz`
    /// accepted) or a ROS map_server `.yaml` (+ its PGM/PNG image), any origin; a replay's
    /// output `/map` is then this map.
    #[arg(long, value_name = "MAP")]
    pub map: Option<PathBuf>,
    /// ROS 2 bags: the `sensor_msgs/msg/LaserScan` topic to localize with (needed when the bag
    /// has several).
    #[arg(long, value_name = "TOPIC")]
    pub scan_topic: Option<String>,
    /// ROS 2 bags: the `nav_msgs/msg/Odometry` topic (default: the only one, or `/odom`; used
    /// when `/tf` has no `odom -> base_link`, or with `--odom-from topic`).
    #[arg(long, value_name = "TOPIC")]
    pub odom_topic: Option<String>,
    /// ROS 2 bags: odometry from `tf` (`odom -> base_link` on `/tf`, as AMCL looks it up) or
    /// from an Odometry `topic`. Default: `tf` when `/tf` carries `odom -> base_link`, else
    /// the topic. Either way each scan takes the odometry at its own stamp (README).
    #[arg(long, value_enum, value_name = "SOURCE")]
    pub odom_from: Option<ros2::OdomFrom>,
}

impl SourceArgs {
    /// `--scan-topic`, `--odom-topic` and `--odom-from`.
    pub fn topics(&self) -> TopicChoice {
        TopicChoice {
            scan_topic: self.scan_topic.clone(),
            odom_topic: self.odom_topic.clone(),
            odom_from: self.odom_from,
        }
    }
}

/// Which part of the recording a replay filters, and where its range tables are cached. One
/// declaration for `run` and `sweep` (`#[command(flatten)]`).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct WindowArgs {
    /// Start filtering this many seconds after the recording's first message (odometry and
    /// scans before it are skipped; the filter initialises at the first one after it).
    #[arg(long, value_name = "SECS")]
    pub start: Option<f64>,
    /// Stop this many seconds after the recording's first message.
    #[arg(long, value_name = "SECS")]
    pub end: Option<f64>,
    /// Directory of the range-table cache (default: `$PF_CACHE_DIR`, else the user cache
    /// directory + `pf-toolkit`).
    #[arg(long, value_name = "DIR")]
    pub cache_dir: Option<PathBuf>,
}

impl WindowArgs {
    /// Checks `--start` and `--end`: seconds >= 0, the end after the start.
    pub fn check(&self) -> anyhow::Result<()> {
        for (name, v) in [("--start", self.start), ("--end", self.end)] {
            if let Some(v) = v {
                if !(v.is_finite() && v >= 0.0) {
                    bail!("{name} {v}: expected a number of seconds >= 0");
                }
            }
        }
        if let (Some(s), Some(e)) = (self.start, self.end) {
            if e <= s {
                bail!("--end {e} is not after --start {s}");
            }
        }
        Ok(())
    }
}

/// A checked run configuration (parameters loaded and validated, options consistent).
#[derive(Debug, Clone)]
pub struct RunConfig {
    pub input: PathBuf,
    /// The output file; `None` only with `live` (served, not written).
    pub output: Option<PathBuf>,
    pub params: Params,
    pub seed: u64,
    /// `sensor.laser_offset_cm` was given with `--set` (or a sweep's grid): it then wins over
    /// the recording's own mount ([`mount`]).
    pub laser_offset_set: bool,
    pub threads: Option<usize>,
    pub start_secs: Option<f64>,
    pub end_secs: Option<f64>,
    pub snapshot_every: u64,
    /// 0 = all particles.
    pub snapshot_max: usize,
    pub passthrough: bool,
    pub map_file: Option<PathBuf>,
    /// `--scan-topic` and `--odom-topic` (ROS 2 bags).
    pub topics: TopicChoice,
    pub cache_dir: Option<PathBuf>,
    pub quiet: bool,
    /// The outputs' wire profile.
    pub profile: Profile,
    /// Serve the replay live too (`--live`).
    pub live: Option<live::LiveConfig>,
}

impl RunConfig {
    /// Loads the parameters and checks the options.
    pub fn from_args(args: RunArgs) -> anyhow::Result<Self> {
        let mut sources = args.params.clone();
        if let Some(n) = args.particles {
            sources.set.push(format!("filter.particles={n}"));
        }
        let params = sources.load()?;
        if args.output.is_none() && args.live.live.is_none() {
            bail!("give the output file with -o OUT.mcap (or --live to only watch the replay)");
        }
        if args.threads == Some(0) {
            bail!("--threads 0: give at least 1 (or leave it out for one per core)");
        }
        args.window.check()?;
        Ok(Self {
            input: args.input,
            output: args.output,
            params,
            seed: args.seed,
            laser_offset_set: sources.sets_key(mount::OFFSET_KEY),
            threads: args.threads,
            start_secs: args.window.start,
            end_secs: args.window.end,
            snapshot_every: args.snapshot_every,
            snapshot_max: args.snapshot_max,
            passthrough: !args.no_passthrough,
            topics: args.source.topics(),
            map_file: args.source.map,
            cache_dir: crate::table_cache::resolve_dir(args.window.cache_dir.as_deref()),
            quiet: args.quiet,
            profile: args.profile,
            live: args.live.config()?,
        })
    }
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunSummary {
    /// Sensor updates (scans filtered).
    pub scans: u64,
    /// Odometry poses seen, and how many of them moved the robot (motion updates).
    pub odometry_poses: u64,
    pub motion_updates: u64,
    /// Log time from the first to the last filtered message, seconds.
    pub log_span_secs: f64,
    /// Wall time of the whole run (reading, table, filter, writing).
    pub wall: Duration,
    /// Time to get the range table, and how.
    pub table_time: Duration,
    pub table_outcome: CacheOutcome,
    /// Wall time inside the filter (predict + update).
    pub filter_time: Duration,
    /// Wall time reading the input: fetching each message (waiting for the input's thread,
    /// which decompresses the chunks, [`read_ahead`]) and
    /// decoding the ones the filter uses into events. The rest of `wall` is the range table,
    /// the filter and writing the output.
    pub read_time: Duration,
    /// The last estimate (robot pose in the map, cm), if any scan was filtered.
    pub final_estimate: Option<Pose2>,
    pub final_position_std_cm: f64,
    pub output_bytes: u64,
    /// Particle-beam likelihood evaluations (particles x used beams, summed over updates).
    pub beam_evaluations: u64,
    /// The damage that ended reading early, if any.
    pub truncated: Option<String>,
    /// The laser mount used and which source won ([`mount::MountChoice::describe`]).
    pub laser_mount: String,
    /// Particles in use after each sensor update: what KLD sampling and the hypotheses
    /// actually kept, which `filter.particles` alone does not say when KLD is on.
    pub particles: ParticleCounts,
}

/// The particle count over a run's sensor updates (after each update).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ParticleCounts {
    /// Fewest particles after an update.
    pub min: usize,
    /// Most particles after an update.
    pub max: usize,
    /// Mean over the updates.
    pub mean: f64,
}

impl ParticleCounts {
    /// `2000` when the count never changed, else `2000-3363 (mean 2010)`.
    pub fn describe(&self) -> String {
        if self.min == self.max {
            format!("{}", self.min)
        } else {
            format!("{}-{} (mean {:.0})", self.min, self.max, self.mean)
        }
    }
}

impl RunSummary {
    /// How many times faster than the recording the run was.
    pub fn times_real_time(&self) -> f64 {
        let wall = self.wall.as_secs_f64();
        if wall > 0.0 {
            self.log_span_secs / wall
        } else {
            0.0
        }
    }

    /// The one-line summary printed at the end of a run.
    pub fn line(&self, output: Option<&std::path::Path>) -> String {
        let estimate = match self.final_estimate {
            Some(p) => format!(
                "final estimate x {:.2} m, y {:.2} m, yaw {:.1} deg (position std {:.2} m)",
                p.x_cm / 100.0,
                p.y_cm / 100.0,
                pf_core::pose::normalize_angle(p.theta_rad).to_degrees(),
                self.final_position_std_cm / 100.0
            ),
            None => "no estimate".to_owned(),
        };
        let wrote = match output {
            Some(path) => format!(
                "wrote {} ({:.1} MB)",
                path.display(),
                self.output_bytes as f64 / 1e6
            ),
            None => "no file written (--live without -o)".to_owned(),
        };
        format!(
            "{} scans over {:.1} s in {:.2} s wall ({:.0}x real time; table {} in {:.2} s; \
             reading {:.2} s, filter {:.2} s); particles {}; {}; {estimate}; {wrote}",
            self.scans,
            self.log_span_secs,
            self.wall.as_secs_f64(),
            self.times_real_time(),
            self.table_outcome.label(),
            self.table_time.as_secs_f64(),
            self.read_time.as_secs_f64(),
            self.filter_time.as_secs_f64(),
            self.particles.describe(),
            self.laser_mount,
        )
    }
}

pub fn execute(args: RunArgs) -> anyhow::Result<ExitCode> {
    let allow_truncated = args.allow_truncated;
    let config = RunConfig::from_args(args)?;
    let summary = with_threads(config.threads, || replay(&config))?;
    if !config.quiet {
        eprintln!("pf-replay run: {}", summary.line(config.output.as_deref()));
    }
    if let Some(damage) = &summary.truncated {
        if !allow_truncated {
            let held = match &config.output {
                Some(path) => format!("{} holds the run up to the damage", path.display()),
                None => "the run went up to the damage".to_owned(),
            };
            bail!("the input is damaged ({damage}); {held}. Pass --allow-truncated to accept that");
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Runs `f` on a rayon pool of `threads` workers, or (`None`) of rayon's
/// default size (`RAYON_NUM_THREADS`, else one per core), or on the pool it
/// is already running on.
///
/// Why `f` runs on a worker of the pool and not on the calling thread: every
/// parallel step started from outside a pool is handed to a worker and waited
/// for, two thread wake-ups per step, even for a converged KLD cloud that
/// fits in one task; on a worker such a step runs in place.
pub fn with_threads<T: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> anyhow::Result<T> + Send,
) -> anyhow::Result<T> {
    if threads.is_none() && rayon::current_thread_index().is_some() {
        return f();
    }
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        pool = pool.num_threads(n);
    }
    pool.build()
        .context("starting the worker threads")?
        .install(f)
}
