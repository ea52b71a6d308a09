//! One simulated run: the true trajectory sampled at every reading's time, the odometry and
//! laser readings made from it, and each reading as a robotlog record with its text line.

use pf_core::{OccupancyGrid, Pose2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use robotlog::{Laser, Odometry, Record};

use super::laser::LaserSim;
use super::odometry::OdometrySim;
use super::params::SimParams;
use super::route::World;
use super::scenario::{self, Scenario};
use super::schedule::{self, Sensor};

/// Occupancy below which a cell counts as free space for driving (the filter's default
/// `map.free_threshold`).
pub const FREE_THRESHOLD: f64 = 0.2;

/// One reading: the record as the log holds it, its text, and the true pose at its time.
#[derive(Clone, Debug, PartialEq)]
pub struct SimRecord {
    /// Time of the reading, us since the start of the run.
    pub time_us: u64,
    /// Parsed back from `line`, so its numbers are exactly what the text says.
    pub record: Record,
    /// The record's text line, as the robotlog file holds it.
    pub line: String,
    /// The true robot pose in the map frame (cm, rad).
    pub truth: Pose2,
}

/// A whole run.
#[derive(Clone, Debug)]
pub struct Simulation {
    /// The readings, in time order.
    pub records: Vec<SimRecord>,
    /// When the robot was carried away (kidnap), s.
    pub kidnaps_s: Vec<f64>,
}

/// Independent random streams, so changing one model leaves the others' draws alone.
#[derive(Clone, Copy)]
enum Stream {
    Route = 0,
    Schedule = 1,
    Odometry = 2,
    Laser = 3,
}

fn stream(seed: u64, s: Stream) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(s as u64);
    rng
}

/// The odometry noise stream of `seed`, the one a simulated run draws its odometry from
/// (the semi-real mode, [`crate::recorded`], draws from it too).
pub(crate) fn odometry_stream(seed: u64) -> ChaCha8Rng {
    stream(seed, Stream::Odometry)
}

/// Runs the simulation. The same inputs and seed give the same records.
pub fn simulate(
    grid: &OccupancyGrid,
    params: &SimParams,
    scenario: Scenario,
    duration_s: f64,
    seed: u64,
) -> crate::Result<Simulation> {
    let world = World::new(grid, FREE_THRESHOLD, &params.drive)?;
    let traj = scenario::trajectory(
        scenario,
        &world,
        params,
        duration_s,
        &mut stream(seed, Stream::Route),
    )?;
    let events = schedule::schedule(
        &params.timing,
        duration_s,
        &mut stream(seed, Stream::Schedule),
    );
    let odometry = OdometrySim::new(&params.odometry);
    let laser = match scenario {
        Scenario::Symmetric => {
            LaserSim::new(grid, &params.laser).with_reach(params.symmetric.laser_reach_m * 100.0)
        }
        Scenario::Nominal | Scenario::Kidnap => LaserSim::new(grid, &params.laser),
    };
    let mut odom_rng = stream(seed, Stream::Odometry);
    let mut laser_rng = stream(seed, Stream::Laser);

    let mut records = Vec::with_capacity(events.len());
    let mut previous: Option<(f64, Pose2, Pose2)> = None;
    for event in events {
        let t_s = event.time_s();
        let truth = traj.pose_at(t_s);
        let odom = match previous {
            None => odometry.first(&mut odom_rng),
            Some((t_prev, _, odom_prev)) if traj.jumps_between(t_prev, t_s) => odom_prev,
            Some((_, truth_prev, odom_prev)) => {
                odometry.step(odom_prev, truth_prev, truth, &mut odom_rng)
            }
        };
        previous = Some((t_s, truth, odom));
        let ts_secs = event.time_us as f64 * 1e-6;
        let record = match event.sensor {
            Sensor::Odometry => Record::Odometry(Odometry {
                pose: robot_pose(odom),
                ts_secs,
            }),
            Sensor::Laser => {
                let laser_pose = odom.laser_pose(params.laser.offset_cm);
                Record::Laser(Box::new(Laser {
                    robot: robot_pose(odom),
                    laser: robot_pose(laser_pose),
                    ranges_cm: laser.scan(truth, &mut laser_rng),
                    ts_secs,
                }))
            }
        };
        let line = record.to_canonical();
        let record = robotlog::parse_line(&line).map_err(|e| crate::Error::Roundtrip {
            what: format!("{e:?}"),
            line: line.clone(),
        })?;
        records.push(SimRecord {
            time_us: event.time_us,
            record,
            line,
            truth,
        });
    }
    Ok(Simulation {
        records,
        kidnaps_s: traj.jumps_s().to_vec(),
    })
}

fn robot_pose(p: Pose2) -> robotlog::Pose {
    robotlog::Pose {
        x_cm: p.x_cm,
        y_cm: p.y_cm,
        theta_rad: pf_core::normalize_angle(p.theta_rad),
    }
}
