//! pf-sim: a simulated robot run on a map, with ground truth (`pf-replay simulate` is its
//! command line).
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
//! [`output`] (files) and [`stats`] (does it look like a real log?). [`recorded`] is the
//! semi-real mode: a recording's real scans along its reference poses, simulated odometry. [`run`] does one whole
//! job (simulate and write the files); [`simulate`] only simulates.
//!
//! ```
//! use pf_sim::{Scenario, SimParams, floorplan};
//!
//! // The demo's generated floor plan, then 5 s of a plain run on it.
//! let plan = floorplan::generate(&floorplan::FloorPlanConfig::default());
//! let grid = pf_core::OccupancyGrid::from_free_probability(
//!     plan.width,
//!     plan.height,
//!     plan.resolution_cm,
//!     &plan.free_probability,
//! )?;
//! let sim = pf_sim::simulate(&grid, &SimParams::default(), Scenario::Nominal, 5.0, 1)?;
//! assert!(!sim.records.is_empty());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![warn(missing_docs)]

pub mod clearance;
pub mod engine;
pub mod error;
pub mod floorplan;
pub mod follow;
pub mod laser;
pub mod odometry;
pub mod output;
pub mod params;
pub mod planner;
pub mod profile;
pub mod recorded;
pub mod route;
pub mod scenario;
pub mod schedule;
pub mod stats;
pub mod trajectory;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use pf_core::OccupancyGrid;
use robotlog2mcap::map_meta::LoadedMap;

pub use engine::{SimRecord, Simulation, simulate};
pub use error::{Error, Result};
pub use params::SimParams;
pub use scenario::Scenario;

/// Default run length, s.
pub const DEFAULT_DURATION_S: f64 = 120.0;
/// Longest run accepted, s (3 hours: the run is held in memory, about 2.5 kB per scan,
/// before it is written).
pub const MAX_DURATION_S: f64 = 10_800.0;

/// One simulated run and the files it goes to.
#[derive(Debug, Clone)]
pub struct SimJob {
    /// The map (wean.dat format, `.gz` accepted).
    pub map: PathBuf,
    /// The MCAP to write: the converter's channels plus `/ground_truth`.
    pub output: PathBuf,
    /// Also write the run as robotlog text (`O` and `L` lines).
    pub robotlog: Option<PathBuf>,
    /// Also write the true poses as CSV (`ts_s,x_cm,y_cm,theta_rad`, one row per reading).
    pub ground_truth: Option<PathBuf>,
    /// Seed of every random choice (route, timing, noise).
    pub seed: u64,
    /// Length of the run, s, in `(0, MAX_DURATION_S]`.
    pub duration_s: f64,
    /// What happens in the run.
    pub scenario: Scenario,
    /// Simulator parameters.
    pub params: SimParams,
    /// Files besides the map that went into the run (a parameter file, logs compared with
    /// it): recorded in the MCAP and never overwritten by an output.
    pub other_inputs: Vec<PathBuf>,
}

/// What [`run`] made.
#[derive(Debug)]
pub struct SimOutcome {
    /// The run itself.
    pub simulation: Simulation,
    /// Size of the MCAP written, bytes.
    pub mcap_bytes: u64,
}

impl SimJob {
    /// Checks the duration and that no output is an input or named twice.
    fn check(&self) -> Result<Vec<PathBuf>> {
        let duration = self.duration_s;
        if !(duration.is_finite() && duration > 0.0 && duration <= MAX_DURATION_S) {
            return Err(Error::job(format!(
                "--duration {duration}: expected seconds in (0, {MAX_DURATION_S}]"
            )));
        }
        let mut inputs = vec![self.map.clone()];
        inputs.extend(self.other_inputs.iter().cloned());
        let outputs: Vec<&Path> = std::iter::once(self.output.as_path())
            .chain(self.robotlog.as_deref())
            .chain(self.ground_truth.as_deref())
            .collect();
        for (i, a) in outputs.iter().enumerate() {
            pf_msgs::ensure_not_an_input(a, &inputs)?;
            if outputs[..i].contains(a) {
                return Err(Error::job(format!(
                    "{} is named as two outputs",
                    a.display()
                )));
            }
        }
        Ok(inputs)
    }
}

/// Loads a map file as the simulator and the filter see it.
pub fn load_map(path: &Path) -> Result<(LoadedMap, OccupancyGrid)> {
    // The error names the file already.
    let map = LoadedMap::read(path)?;
    let grid = OccupancyGrid::from_free_probability(
        map.map.width(),
        map.map.height(),
        map.resolution_cm(),
        map.map.free_probability(),
    )
    .map_err(|error| Error::Grid {
        path: path.to_owned(),
        error,
    })?;
    Ok((map, grid))
}

/// Simulates `job` and writes its files (each atomically). The same job gives the same bytes.
pub fn run(job: &SimJob) -> Result<SimOutcome> {
    let inputs = job.check()?;
    let (map, grid) = load_map(&job.map)?;
    let sim = simulate(&grid, &job.params, job.scenario, job.duration_s, job.seed)?;

    let params_json = serde_json::to_string(&job.params)?;
    let simulation = BTreeMap::from([
        ("tool".to_owned(), output::tool()),
        ("seed".to_owned(), job.seed.to_string()),
        ("scenario".to_owned(), job.scenario.name().to_owned()),
        ("duration_s".to_owned(), job.duration_s.to_string()),
        ("map.name".to_owned(), output::file_name(&job.map)),
        ("map.sha256".to_owned(), map.digest.sha256.clone()),
        ("params".to_owned(), params_json),
        ("kidnap_times_s".to_owned(), format!("{:?}", sim.kidnaps_s)),
    ]);
    let info = output::McapInfo {
        map: &map,
        map_path: &job.map,
        simulation,
        inputs: inputs.clone(),
    };
    let mcap_bytes = output::write_mcap(&job.output, &sim, &info)?;
    if let Some(path) = &job.robotlog {
        output::write_atomically(path, output::robotlog_text(&sim).as_bytes(), &inputs)?;
    }
    if let Some(path) = &job.ground_truth {
        output::write_atomically(path, output::ground_truth_csv(&sim).as_bytes(), &inputs)?;
    }
    Ok(SimOutcome {
        simulation: sim,
        mcap_bytes,
    })
}
