//! The shipped demo data (`data/demo/`): where it is, and how it is made again from code.
//!
//! `pf-replay demo --regenerate` rebuilds all three files deterministically: the floor plan
//! from [`pf_sim::floorplan`] with [`FLOORPLAN_SEED`], and a `nominal` run of
//! [`RUN_DURATION_S`] seconds on it with [`RUN_SEED`] and the default simulator parameters.

use std::path::{Path, PathBuf};

use anyhow::Context;
use robotlog::MapFile;

use pf_sim::floorplan::{self, FloorPlanConfig};
use pf_sim::{Scenario, SimJob, SimParams, output};

/// The floor plan (wean.dat format).
pub const MAP_FILE: &str = "demo_map.dat";
/// The simulated run (robotlog text).
pub const LOG_FILE: &str = "demo.log";
/// Its true poses.
pub const GROUND_TRUTH_FILE: &str = "demo.gt.csv";
/// Seed of the floor plan.
pub const FLOORPLAN_SEED: u64 = 2024;
/// Seed of the simulated run.
pub const RUN_SEED: u64 = 7;
/// Length of the simulated run, s.
pub const RUN_DURATION_S: f64 = 180.0;

/// The demo data directory: `data/demo` under the current directory if it is there (a
/// checkout's root), else the one of the workspace this binary was built from.
pub fn default_dir() -> PathBuf {
    let here = PathBuf::from("data/demo");
    if here.is_dir() {
        return here;
    }
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    std::fs::canonicalize(&workspace)
        .unwrap_or(workspace)
        .join("data/demo")
}

/// The three files of a data directory.
#[derive(Clone, Debug)]
pub struct DemoFiles {
    pub map: PathBuf,
    pub log: PathBuf,
    pub ground_truth: PathBuf,
}

impl DemoFiles {
    pub fn in_dir(dir: &Path) -> Self {
        Self {
            map: dir.join(MAP_FILE),
            log: dir.join(LOG_FILE),
            ground_truth: dir.join(GROUND_TRUTH_FILE),
        }
    }

    /// Fails with a hint when a file is missing.
    pub fn check(&self) -> anyhow::Result<()> {
        for p in [&self.map, &self.log, &self.ground_truth] {
            if !p.is_file() {
                anyhow::bail!(
                    "demo data {} is missing (run `pf-replay demo --regenerate` to make it, or \
                     give --data DIR)",
                    p.display()
                );
            }
        }
        Ok(())
    }
}

/// Writes the floor plan, then simulates the run on it (its MCAP goes to `scratch_mcap`,
/// which is not part of the shipped data).
pub fn regenerate(dir: &Path, scratch_mcap: &Path, quiet: bool) -> anyhow::Result<DemoFiles> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let files = DemoFiles::in_dir(dir);
    let plan = floorplan::generate(&FloorPlanConfig {
        seed: FLOORPLAN_SEED,
        ..FloorPlanConfig::default()
    });
    let map = MapFile::new(
        plan.width,
        plan.height,
        plan.resolution_cm,
        plan.free_probability,
    )?;
    output::write_atomically(&files.map, &map.to_text(), &[])?;
    let outcome = pf_sim::run(&SimJob {
        map: files.map.clone(),
        output: scratch_mcap.to_owned(),
        robotlog: Some(files.log.clone()),
        ground_truth: Some(files.ground_truth.clone()),
        seed: RUN_SEED,
        duration_s: RUN_DURATION_S,
        scenario: Scenario::Nominal,
        params: SimParams::default(),
        other_inputs: Vec::new(),
    })?;
    if !quiet {
        println!(
            "simulated {RUN_DURATION_S} s (nominal, seed {RUN_SEED}): {} readings -> {} ({:.1} MB)",
            outcome.simulation.records.len(),
            scratch_mcap.display(),
            outcome.mcap_bytes as f64 / 1e6
        );
    }
    Ok(files)
}
