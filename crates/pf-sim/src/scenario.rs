//! Scenarios: where the robot starts and what happens to it.
//!
//! - `nominal`: a random start on a waypoint cell, then random waypoints.
//! - `symmetric`: the start is the middle of the longest straight corridor, facing along
//!   it, and the first leg drives on along the corridor, with a laser that sees only
//!   `symmetric.laser_reach_m` (8 m; farther beams read no-return). On the `twin` floor plan
//!   ([`crate::floorplan::Layout::Twin`]) the start then has an exact look-alike, the same
//!   pose turned about the building's centre, until the robot comes within sight of the
//!   cabinets in the south corridor. On other maps the start is only as ambiguous as the map
//!   makes it: on the demo's office and on the Wean map the first 8 m scan already fits one
//!   place best (issue 11's measurements).
//! - `kidnap`: like `nominal`, but at `kidnap.at_fraction` of the duration the robot stops,
//!   is carried at least `kidnap.min_jump_m` away and set down facing a random way; the
//!   odometry sees nothing of it (it stands still on both sides of the jump).

use pf_core::{Pose2, cast_ray};
use rand::Rng;

use super::params::SimParams;
use super::route::World;
use super::trajectory::Trajectory;

/// What the simulated robot does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Scenario {
    /// A plain run.
    Nominal,
    /// A start in the longest straight corridor.
    Symmetric,
    /// A kidnapping part-way.
    Kidnap,
}

impl Scenario {
    /// Every scenario, in the order of [`Scenario::NAMES`].
    pub const ALL: [Scenario; 3] = [Self::Nominal, Self::Symmetric, Self::Kidnap];
    /// The scenarios' names as the command line and the MCAP metadata spell them.
    pub const NAMES: [&'static str; 3] = ["nominal", "symmetric", "kidnap"];

    /// The name as the command line and the MCAP metadata spell it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Nominal => "nominal",
            Self::Symmetric => "symmetric",
            Self::Kidnap => "kidnap",
        }
    }
}

impl std::str::FromStr for Scenario {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|sc| sc.name() == s)
            .ok_or_else(|| format!("unknown scenario {s:?} (expected one of {:?})", Self::NAMES))
    }
}

/// How long the robot stands before and after being carried, s (longer than any reading
/// interval, so no odometry step straddles the jump with motion in it).
const KIDNAP_STILL_S: f64 = 1.0;

/// The true trajectory of a scenario, lasting at least `duration_s`.
pub fn trajectory(
    scenario: Scenario,
    world: &World<'_>,
    params: &SimParams,
    duration_s: f64,
    rng: &mut impl Rng,
) -> crate::Result<Trajectory> {
    match scenario {
        Scenario::Nominal => {
            let mut traj = Trajectory::new(world.random_pose(None, 0.0, rng));
            world.drive(&mut traj, duration_s, None, rng)?;
            Ok(traj)
        }
        Scenario::Symmetric => {
            let (start, goal) = corridor_start(world, rng);
            let mut traj = Trajectory::new(start);
            world.drive(&mut traj, duration_s, Some(goal), rng)?;
            Ok(traj)
        }
        Scenario::Kidnap => {
            let mut traj = Trajectory::new(world.random_pose(None, 0.0, rng));
            let at_s = params.kidnap.at_fraction * duration_s;
            let stop_s = (at_s - KIDNAP_STILL_S).max(0.0);
            world.drive(&mut traj, stop_s, None, rng)?;
            traj.truncate_at(stop_s);
            traj.pause(at_s - traj.end_s());
            let here = traj.end_pose();
            let landing = world.random_pose(
                Some((here.x_cm, here.y_cm)),
                params.kidnap.min_jump_m * 100.0,
                rng,
            );
            traj.teleport(landing);
            traj.pause(KIDNAP_STILL_S);
            world.drive(&mut traj, duration_s, None, rng)?;
            Ok(traj)
        }
    }
}

/// Widest corridor the symmetric start accepts, cm (wall to wall across the robot).
const MAX_CORRIDOR_WIDTH_CM: f64 = 350.0;

/// The middle of the longest straight corridor: `(start pose, first goal)`. Candidates are
/// waypoint cells; for each, headings every 3 degrees; a heading is "along a corridor" when
/// the walls to the left and right are together less than `MAX_CORRIDOR_WIDTH_CM` apart,
/// and its score is the shorter of the free distances ahead and behind. Among the best few
/// percent one is chosen at random, facing either way.
fn corridor_start(world: &World<'_>, rng: &mut impl Rng) -> (Pose2, (f64, f64)) {
    let grid = world.grid;
    let max_range = 8183.0;
    let centers: Vec<(f64, f64)> = world.waypoint_centers().collect();
    // Every k-th candidate keeps the search to a few thousand cells on big maps.
    let stride = (centers.len() / 4000).max(1);
    let mut scored: Vec<(f64, (f64, f64), f64)> = Vec::new();
    for &(x, y) in centers.iter().step_by(stride) {
        for k in 0..60 {
            let th = (k as f64 * 3.0).to_radians();
            let ray = |a: f64| cast_ray(grid, x, y, a, max_range, 0.5);
            let across =
                ray(th + std::f64::consts::FRAC_PI_2) + ray(th - std::f64::consts::FRAC_PI_2);
            if across > MAX_CORRIDOR_WIDTH_CM {
                continue;
            }
            let reach = ray(th).min(ray(th + std::f64::consts::PI));
            scored.push((reach, (x, y), th));
        }
    }
    let best = scored.iter().map(|s| s.0).fold(0.0, f64::max);
    let top: Vec<_> = scored.iter().filter(|s| s.0 >= 0.97 * best).collect();
    let Some(&&(reach, (x, y), th)) = top.get(rng.random_range(0..top.len().max(1))) else {
        // No corridor at all: fall back to a random start.
        let p = world.random_pose(None, 0.0, rng);
        return (p, (p.x_cm, p.y_cm));
    };
    let heading = if rng.random_bool(0.5) {
        th
    } else {
        th + std::f64::consts::PI
    };
    let start = Pose2::new(x, y, pf_core::pose::normalize_angle(heading));
    // Drive on along the corridor, stopping short of its end by a margin.
    let mut along = 0.75 * reach;
    let goal = loop {
        let g = (x + along * heading.cos(), y + along * heading.sin());
        if world.clearance.at_point(g.0, g.1) >= 55.0 || along <= 0.0 {
            break g;
        }
        along -= 20.0;
    };
    (start, goal)
}
