//! `pf-replay simulate`: the command line of [`pf_sim`] (a robot run on a map, with ground
//! truth), plus `--stats` to print how the run compares with real logs.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::builder::TypedValueParser;
use pf_sim::{DEFAULT_DURATION_S, Scenario, SimJob, SimParams, stats};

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
    #[arg(
        long,
        default_value = "nominal",
        value_parser = clap::builder::PossibleValuesParser::new(Scenario::NAMES)
            .try_map(|s: String| s.parse::<Scenario>())
    )]
    pub scenario: Scenario,
    /// Simulator parameters (JSON, any subset of keys; see `crates/pf-sim/src/params.rs`).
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

impl SimulateArgs {
    /// The job these arguments describe (the parameter file read and checked).
    pub fn job(&self) -> anyhow::Result<SimJob> {
        let params = match &self.params {
            Some(path) => SimParams::from_file(path)?,
            None => SimParams::default(),
        };
        let mut other_inputs: Vec<PathBuf> = self.params.iter().cloned().collect();
        other_inputs.extend(self.compare.iter().cloned());
        Ok(SimJob {
            map: self.map.clone(),
            output: self.output.clone(),
            robotlog: self.robotlog.clone(),
            ground_truth: self.ground_truth.clone(),
            seed: self.seed,
            duration_s: self.duration,
            scenario: self.scenario,
            params,
            other_inputs,
        })
    }
}

/// Runs `pf-replay simulate`.
pub fn execute(args: SimulateArgs) -> anyhow::Result<ExitCode> {
    let job = args.job()?;
    let outcome = pf_sim::run(&job)?;
    let sim = &outcome.simulation;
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
            outcome.mcap_bytes as f64 / 1e6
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
