//! `pf-replay simulate`: a robot run on a map, with ground truth.
//!
//! The robot drives a collision-free route through the map's free space (random waypoints on
//! cells with clearance, joined by an A* planner that keeps away from walls, smoothed into
//! straight segments, driving arcs through moderate corners and turning in place at sharp
//! ones) at the Wean logs' speeds. Its odometry is the true motion corrupted by pf-core's
//! odometry motion model (plus a systematic drift), in a frame offset and rotated from the
//! map. Its laser ray casts 180 beams in the map from
//! the true laser pose and corrupts them with the generative beam model. The output has the
//! converter's channels plus `/ground_truth`; optionally the robotlog text and a CSV of the
//! true poses. The same map, parameters, scenario, duration and seed give the same bytes.
//!
//! Steps, one per module: [`params`] (what can be tuned), [`floorplan`] (the demo's map),
//! [`clearance`] (distance transform), [`planner`] (A* and smoothing), [`route`] (waypoints),
//! [`follow`] (arcs, turns and speeds along a path), [`profile`] (speed profiles),
//! [`trajectory`] (the true pose over time), [`scenario`] (nominal, symmetric,
//! kidnap), [`schedule`] (reading times), [`odometry`], [`laser`], [`engine`] (one run),
//! [`output`] (files) and [`stats`] (does it look like a real log?).

pub mod clearance;
pub mod engine;
pub mod floorplan;
pub mod follow;
pub mod laser;
pub mod odometry;
pub mod output;
pub mod params;
pub mod planner;
pub mod profile;
pub mod route;
pub mod scenario;
pub mod schedule;
pub mod stats;
pub mod trajectory;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use pf_core::OccupancyGrid;
use robotlog2mcap::map_meta::LoadedMap;

pub use engine::{SimRecord, Simulation, simulate};
pub use params::SimParams;
pub use scenario::Scenario;

/// Default of `--duration`, s.
pub const DEFAULT_DURATION_S: f64 = 120.0;
/// Longest run `--duration` accepts, s (3 hours: the run is held in memory, about 2.5 kB
/// per scan, before it is written).
pub const MAX_DURATION_S: f64 = 10_800.0;

/// Arguments of `pf-replay simulate`.
#[derive(Debug, Clone, clap::Args)]
pub struct SimulateArgs {
    /// The map (wean.dat format: header lines, `global_map[0]: W H`, W*H probabilities that
    /// a cell is free, -1 unknown; `.gz` accepted).
    #[arg(long, value_name = "MAP")]
    pub map: PathBuf,
    /// The MCAP to write: the converter's channels plus `/ground_truth`.
    #[arg(short, long, value_name = "SIM.mcap")]
    pub output: PathBuf,
    /// Also write the run as robotlog text (`O` and `L` lines).
    #[arg(long, value_name = "SIM.log")]
    pub robotlog: Option<PathBuf>,
    /// Also write the true poses as CSV (`ts_s,x_cm,y_cm,theta_rad`, one row per reading).
    #[arg(long, value_name = "SIM.gt.csv")]
    pub ground_truth: Option<PathBuf>,
    /// Seed of every random choice (route, timing, noise).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Length of the run, s.
    #[arg(long, value_name = "SECS", default_value_t = DEFAULT_DURATION_S)]
    pub duration: f64,
    /// What happens: a plain run, a start in a long corridor, or a kidnapping halfway.
    #[arg(long, value_enum, default_value_t = Scenario::Nominal)]
    pub scenario: Scenario,
    /// Simulator parameters (JSON, any subset of keys; see `simulate/params.rs`).
    #[arg(long, value_name = "SIM.json")]
    pub params: Option<PathBuf>,
    /// Print statistics of the simulated log (rates, speeds, odometry jitter, ranges).
    #[arg(long)]
    pub stats: bool,
    /// Real robotlog files to print the same statistics for, side by side (implies --stats).
    #[arg(long, value_name = "LOG")]
    pub compare: Vec<PathBuf>,
    /// No progress bar and no summary line.
    #[arg(short, long)]
    pub quiet: bool,
}

/// A checked `simulate` invocation.
#[derive(Debug)]
struct SimConfig {
    args: SimulateArgs,
    params: SimParams,
    inputs: Vec<PathBuf>,
}

impl SimConfig {
    fn new(args: SimulateArgs) -> anyhow::Result<Self> {
        if !(args.duration.is_finite() && args.duration > 0.0 && args.duration <= MAX_DURATION_S) {
            bail!(
                "--duration {}: expected seconds in (0, {MAX_DURATION_S}]",
                args.duration
            );
        }
        let params = match &args.params {
            Some(path) => SimParams::from_file(path)?,
            None => SimParams::default(),
        };
        let mut inputs = vec![args.map.clone()];
        inputs.extend(args.params.iter().cloned());
        inputs.extend(args.compare.iter().cloned());
        let outputs: Vec<&Path> = std::iter::once(args.output.as_path())
            .chain(args.robotlog.as_deref())
            .chain(args.ground_truth.as_deref())
            .collect();
        for (i, a) in outputs.iter().enumerate() {
            pf_msgs::ensure_not_an_input(a, &inputs)?;
            if outputs[..i].contains(a) {
                bail!("{} is named as two outputs", a.display());
            }
        }
        Ok(Self {
            args,
            params,
            inputs,
        })
    }
}

/// Loads a map file as the simulator and the filter see it.
pub fn load_map(path: &Path) -> anyhow::Result<(LoadedMap, OccupancyGrid)> {
    // The error names the file already.
    let map = LoadedMap::read(path).context("reading the map")?;
    let grid = OccupancyGrid::from_free_probability(
        map.map.width(),
        map.map.height(),
        map.resolution_cm(),
        map.map.free_probability(),
    )
    .with_context(|| format!("{}", path.display()))?;
    Ok((map, grid))
}

pub fn execute(args: SimulateArgs) -> anyhow::Result<ExitCode> {
    let config = SimConfig::new(args)?;
    let args = &config.args;
    let (map, grid) = load_map(&args.map)?;
    let sim = simulate(
        &grid,
        &config.params,
        args.scenario,
        args.duration,
        args.seed,
    )?;

    let params_json = serde_json::to_string(&config.params)?;
    let simulation = BTreeMap::from([
        ("tool".to_owned(), output::tool()),
        ("seed".to_owned(), args.seed.to_string()),
        ("scenario".to_owned(), args.scenario.name().to_owned()),
        ("duration_s".to_owned(), args.duration.to_string()),
        ("map.name".to_owned(), output::file_name(&args.map)),
        ("map.sha256".to_owned(), map.digest.sha256.clone()),
        ("params".to_owned(), params_json),
        ("kidnap_times_s".to_owned(), format!("{:?}", sim.kidnaps_s)),
    ]);
    let info = output::McapInfo {
        map: &map,
        map_path: &args.map,
        simulation,
        inputs: config.inputs.clone(),
    };
    let bytes = output::write_mcap(&args.output, &sim, &info)?;
    if let Some(path) = &args.robotlog {
        output::write_atomically(path, output::robotlog_text(&sim).as_bytes(), &config.inputs)?;
    }
    if let Some(path) = &args.ground_truth {
        output::write_atomically(
            path,
            output::ground_truth_csv(&sim).as_bytes(),
            &config.inputs,
        )?;
    }
    if !args.quiet {
        let (odom, laser) = sim.records.iter().fold((0, 0), |(o, l), r| match r.record {
            robotlog::Record::Odometry(_) => (o + 1, l),
            robotlog::Record::Laser(_) => (o, l + 1),
        });
        println!(
            "simulated {} s ({}, seed {}): {odom} odometry, {laser} scans -> {} ({:.1} MB)",
            args.duration,
            args.scenario.name(),
            args.seed,
            args.output.display(),
            bytes as f64 / 1e6
        );
    }
    if args.stats || !args.compare.is_empty() {
        let records: Vec<robotlog::Record> = sim.records.iter().map(|r| r.record.clone()).collect();
        let mut all = vec![stats::of_records("simulated", &records)];
        for path in &args.compare {
            all.push(stats::of_file(path)?);
        }
        print!("{}", stats::table(&all));
    }
    Ok(ExitCode::SUCCESS)
}
