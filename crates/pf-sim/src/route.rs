//! Where the robot may drive and the route it takes: random waypoints on cells with
//! clearance, joined by the grid planner, driven by [`follow`] (arcs and turns in place).

use std::collections::VecDeque;

use crate::error::{Error, Result};
use pf_core::{OccupancyGrid, Pose2};
use rand::Rng;
use rand::seq::IndexedRandom;

use super::clearance::Clearance;
use super::follow::{FollowConfig, follow};
use super::params::DriveParams;
use super::planner::{Planner, PlannerConfig};
use super::trajectory::Trajectory;

/// The map as the robot's drive sees it.
#[derive(Debug)]
pub struct World<'a> {
    /// The map.
    pub grid: &'a OccupancyGrid,
    /// Its distance transform.
    pub clearance: Clearance,
    drive: DriveParams,
    /// Cells (index `iy * width + ix`) of the largest connected region the robot can drive
    /// in, with at least the waypoint clearance.
    waypoints: Vec<usize>,
}

impl<'a> World<'a> {
    /// Free cells are those with occupancy below `free_threshold`; everything else (walls,
    /// grey cells, unknown) is kept away from.
    pub fn new(grid: &'a OccupancyGrid, free_threshold: f64, drive: &DriveParams) -> Result<Self> {
        let (w, h) = (grid.width(), grid.height());
        let blocked: Vec<bool> = (0..w * h)
            .map(|i| !grid.is_cell_free(i % w, i / w, free_threshold))
            .collect();
        let clearance = Clearance::new(w, h, grid.resolution_cm(), &blocked);
        let passable: Vec<bool> = (0..w * h)
            .map(|i| clearance.at(i % w, i / w) >= drive.min_clearance_cm)
            .collect();
        let region = largest_region(w, h, &passable);
        let waypoints: Vec<usize> = region
            .into_iter()
            .filter(|&i| clearance.at(i % w, i / w) >= drive.waypoint_clearance_cm)
            .collect();
        if waypoints.len() < 10 {
            return Err(Error::Map {
                what: format!(
                    "the map has no room to drive: fewer than 10 cells are {} cm from any \
                     wall (drive.waypoint_clearance_cm) in one connected free region",
                    drive.waypoint_clearance_cm
                ),
            });
        }
        Ok(Self {
            grid,
            clearance,
            drive: drive.clone(),
            waypoints,
        })
    }

    fn planner(&self) -> Planner<'_> {
        Planner::new(
            &self.clearance,
            PlannerConfig {
                min_clearance_cm: self.drive.min_clearance_cm,
                preferred_clearance_cm: self.drive.preferred_clearance_cm,
            },
        )
    }

    fn cell_center(&self, i: usize) -> (f64, f64) {
        self.clearance
            .center_cm(i % self.grid.width(), i / self.grid.width())
    }

    /// All waypoint cells' centres (cm).
    pub fn waypoint_centers(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.waypoints.iter().map(|&i| self.cell_center(i))
    }

    /// A random waypoint at least `min_distance_cm` from `from` (if one is found in a few
    /// tries), with a random heading.
    pub fn random_pose(
        &self,
        from: Option<(f64, f64)>,
        min_distance_cm: f64,
        rng: &mut impl Rng,
    ) -> Pose2 {
        let mut best = None;
        for _ in 0..200 {
            let Some(&cell) = self.waypoints.choose(rng) else {
                break;
            };
            let p = self.cell_center(cell);
            best = Some(p);
            match from {
                Some(f) if (p.0 - f.0).hypot(p.1 - f.1) < min_distance_cm => continue,
                _ => break,
            }
        }
        let (x, y) = best.unwrap_or_else(|| self.cell_center(self.waypoints[0]));
        Pose2::new(
            x,
            y,
            rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
        )
    }

    /// Appends driving to random waypoints (or first to `first_goal`) until the trajectory
    /// lasts at least `until_s`.
    pub fn drive(
        &self,
        traj: &mut Trajectory,
        until_s: f64,
        mut first_goal: Option<(f64, f64)>,
        rng: &mut impl Rng,
    ) -> Result<()> {
        let d = &self.drive;
        let planner = self.planner();
        let res = self.grid.resolution_cm();
        let cell = |p: (f64, f64)| ((p.0 / res) as usize, (p.1 / res) as usize);
        let mut failures = 0;
        while traj.end_s() < until_s {
            let started_s = traj.end_s();
            let here = traj.end_pose();
            let goal = match first_goal.take() {
                Some(g) => g,
                None => {
                    let p = self.random_pose(
                        Some((here.x_cm, here.y_cm)),
                        d.waypoint_min_distance_m * 100.0,
                        rng,
                    );
                    (p.x_cm, p.y_cm)
                }
            };
            let Some(path) = planner.plan(cell((here.x_cm, here.y_cm)), cell(goal)) else {
                failures += 1;
                if failures > 100 {
                    return Err(Error::Plan {
                        what: format!(
                            "no path found from ({:.0}, {:.0}) cm to 100 waypoints in a row",
                            here.x_cm, here.y_cm
                        ),
                    });
                }
                continue;
            };
            failures = 0;
            let mut points = planner.smooth(&path);
            // The plan starts at the centre of the robot's cell; start where the robot is.
            points[0] = (here.x_cm, here.y_cm);
            let config = FollowConfig {
                speed_cm_s: rng.random_range(d.speed_m_s[0]..=d.speed_m_s[1]) * 100.0,
                accel_cm_s2: d.accel_m_s2 * 100.0,
                turn_rate_rad_s: d.turn_rate_rad_s,
                turn_accel_rad_s2: d.turn_accel_rad_s2,
                arc_radius_cm: d.arc_radius_cm,
                arc_max_turn_rad: d.arc_max_turn_deg.to_radians(),
                arc_rate_rad_s: d.arc_turn_rate_rad_s,
            };
            let min_clearance_cm = d.min_clearance_cm;
            follow(traj, &points, &config, |x, y| {
                self.clearance.at_point(x, y) >= min_clearance_cm
            });
            if d.max_pause_s > 0.0 {
                traj.pause(rng.random_range(0.0..=d.max_pause_s));
            }
            if traj.end_s() <= started_s {
                // The goal was the robot's own cell: stand a moment so time moves on.
                traj.pause(1.0);
            }
        }
        Ok(())
    }
}

/// The cells of the largest 4-connected region of `passable` cells.
fn largest_region(w: usize, h: usize, passable: &[bool]) -> Vec<usize> {
    let mut label = vec![u32::MAX; w * h];
    let mut best: Vec<usize> = Vec::new();
    let mut queue = VecDeque::new();
    for seed in 0..w * h {
        if !passable[seed] || label[seed] != u32::MAX {
            continue;
        }
        let mut region = Vec::new();
        label[seed] = seed as u32;
        queue.push_back(seed);
        while let Some(c) = queue.pop_front() {
            region.push(c);
            let (x, y) = (c % w, c / w);
            let mut visit = |n: usize| {
                if passable[n] && label[n] == u32::MAX {
                    label[n] = seed as u32;
                    queue.push_back(n);
                }
            };
            if x > 0 {
                visit(c - 1);
            }
            if x + 1 < w {
                visit(c + 1);
            }
            if y > 0 {
                visit(c - w);
            }
            if y + 1 < h {
                visit(c + w);
            }
        }
        if region.len() > best.len() {
            best = region;
        }
    }
    best.sort_unstable();
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn largest_region_picks_the_big_one() {
        // Two free areas split by a wall column at x = 3: 3 columns vs 6 columns.
        let (w, h) = (10, 4);
        let passable: Vec<bool> = (0..w * h).map(|i| i % w != 3).collect();
        let r = largest_region(w, h, &passable);
        assert_eq!(r.len(), 6 * 4);
        assert!(r.iter().all(|&i| i % w > 3));
    }
}
