//! `pf-replay simulate`: the command line of [`pf_sim`] (a robot run on a map, with ground
//! truth), plus `--stats` to print how the run compares with real logs, and
//! `--from-recording` for a semi-real run ([`pf_sim::recorded`]: a recording's real scans at
//! its reference poses, with simulated odometry).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::builder::TypedValueParser;
use pf_sim::recorded::RecordedJob;
use pf_sim::{DEFAULT_DURATION_S, Scenario, SimJob, SimParams, stats};

/// Arguments of `pf-replay simulate`.
#[derive(Debug, Clone, clap::Args)]
pub struct SimulateArgs {
    /// The map: a `wean.dat`-format file (header lines, `global_map[0]: W H`, W*H
    /// probabilities that a cell is free, -1 unknown; `.gz` accepted) or a ROS map_server
    /// `.yaml` (+ PGM/PNG; simulated in the grid's own frame, its corner at 0, 0).
    /// Not used with `--from-recording`.
    #[arg(long, value_name = "MAP", required_unless_present = "from_recording")]
    pub map: Option<PathBuf>,
    /// A semi-real run instead: keep this recording's real scans (`/scan`) along its
    /// reference trajectory (`/reference_pose` of a converted corrected CARMEN log, else
    /// `/ground_truth`), which becomes the output's `/ground_truth`, and draw drifting
    /// odometry from the motion model (the `odometry` keys of `--params`). Replay the output
    /// with `pf-replay run OUT.mcap --map MAP.yaml`.
    #[arg(long, value_name = "IN.mcap", conflicts_with_all = ["map", "scenario", "robotlog", "ground_truth", "stats", "compare"])]
    pub from_recording: Option<PathBuf>,
    /// With `--from-recording`: the reference pose topic (default `/reference_pose` if the
    /// recording has it, else `/ground_truth`).
    #[arg(long, value_name = "TOPIC", requires = "from_recording")]
    pub reference_topic: Option<String>,
    /// With `--from-recording`: seconds between scans when most of the recording's stamps do
    /// not increase (the CSAIL log's are printed to 10,000 s): the scans are then given new
    /// times. A few stamps that do not increase are moved to 1 ms after the one before.
    #[arg(long, value_name = "SECS", default_value_t = pf_sim::recorded::DEFAULT_SCAN_PERIOD_S, requires = "from_recording")]
    pub scan_period: f64,
    /// With `--from-recording`: the longest true motion between two odometry readings, cm
    /// (the scans can be a metre apart; odometry comes every few cm, as a robot's does).
    #[arg(long, value_name = "CM", default_value_t = pf_sim::recorded::DEFAULT_ODOMETRY_STEP_CM, requires = "from_recording")]
    pub odometry_step_cm: f64,
    /// With `--from-recording`: the largest turn between two odometry readings, rad.
    #[arg(long, value_name = "RAD", default_value_t = pf_sim::recorded::DEFAULT_ODOMETRY_STEP_RAD, requires = "from_recording")]
    pub odometry_step_rad: f64,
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
    /// Length of the run, s (default 120; with `--from-recording`, the whole recording).
    #[arg(long, value_name = "SECS")]
    pub duration: Option<f64>,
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
    fn params(&self) -> anyhow::Result<SimParams> {
        Ok(match &self.params {
            Some(path) => SimParams::from_file(path)?,
            None => SimParams::default(),
        })
    }

    /// The job these arguments describe (the parameter file read and checked).
    pub fn job(&self) -> anyhow::Result<SimJob> {
        let params = self.params()?;
        let Some(map) = &self.map else {
            anyhow::bail!("--map MAP is required (unless --from-recording is given)");
        };
        let mut other_inputs: Vec<PathBuf> = self.params.iter().cloned().collect();
        other_inputs.extend(self.compare.iter().cloned());
        Ok(SimJob {
            map: map.clone(),
            output: self.output.clone(),
            robotlog: self.robotlog.clone(),
            ground_truth: self.ground_truth.clone(),
            seed: self.seed,
            duration_s: self.duration.unwrap_or(DEFAULT_DURATION_S),
            scenario: self.scenario,
            params,
            other_inputs,
        })
    }

    /// The semi-real job of `--from-recording IN`.
    pub fn recorded_job(&self, input: &std::path::Path) -> anyhow::Result<RecordedJob> {
        Ok(RecordedJob {
            input: input.to_owned(),
            output: self.output.clone(),
            reference_topic: self.reference_topic.clone(),
            seed: self.seed,
            odometry: self.params()?.odometry,
            scan_period_s: self.scan_period,
            duration_s: self.duration,
            odometry_step: pf_sim::recorded::OdometryStep {
                max_cm: self.odometry_step_cm,
                max_rad: self.odometry_step_rad,
            },
        })
    }
}

/// Runs `pf-replay simulate`.
pub fn execute(args: SimulateArgs) -> anyhow::Result<ExitCode> {
    if let Some(input) = &args.from_recording {
        let outcome = pf_sim::recorded::run_recorded(&args.recorded_job(input)?)?;
        if !args.quiet {
            println!(
                "semi-real run of {} (seed {}): {} real scans at the poses of {} (paired {}; \
                 scan times: {}), {:.1} s, simulated odometry -> {} ({:.1} MB)",
                input.display(),
                args.seed,
                outcome.scans,
                outcome.reference_topic,
                if outcome.paired_by_index {
                    "by index"
                } else {
                    "by time"
                },
                outcome.retiming.describe(),
                outcome.duration_s,
                args.output.display(),
                outcome.mcap_bytes as f64 / 1e6
            );
        }
        return Ok(ExitCode::SUCCESS);
    }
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
            job.duration_s,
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
