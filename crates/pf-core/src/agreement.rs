//! What the map predicts at a pose and how well a scan agrees with it: the
//! diagnostics behind `/pf/expected_scan` and `/pf/stats.beam_agreement`,
//! shared by both filters. Exact ray casts (not the quantised table), so they
//! also check the table's view of the map.

use crate::filter::SCAN_BEAMS;
use crate::map::OccupancyGrid;
use crate::params::Params;
use crate::pose::Pose2;
use crate::raycast::cast_ray;
use crate::sensor::{beam_angle_rad, usable};

/// The [`SCAN_BEAMS`] ranges (cm) the map predicts for a robot pose, cast from
/// its laser pose.
pub fn expected_scan(grid: &OccupancyGrid, params: &Params, robot_pose: Pose2) -> Vec<f32> {
    let s = &params.sensor;
    let laser = robot_pose.laser_pose(s.laser_offset_cm);
    (0..SCAN_BEAMS)
        .map(|i| cast_beam(grid, params, laser, i, SCAN_BEAMS) as f32)
        .collect()
}

/// The exact ray cast of beam `i` of `n` from `laser`, cm.
fn cast_beam(grid: &OccupancyGrid, params: &Params, laser: Pose2, i: usize, n: usize) -> f64 {
    cast_ray(
        grid,
        laser.x_cm,
        laser.y_cm,
        laser.theta_rad + beam_angle_rad(i, n),
        params.sensor.max_range_cm,
        params.map.obstacle_threshold,
    )
}

/// Fraction of the used beams (every `sensor.beam_subsample`-th, usable
/// readings only) within `tolerance_cm` of the ray cast from the laser pose of
/// `robot_pose`. Readings are taken as the beam model sees them: above max
/// range counts as max range, and readings below it are shortened by
/// `sensor.range_bias_cm` (clamped at 0). 0 if no beam is usable.
pub fn beam_agreement(
    grid: &OccupancyGrid,
    params: &Params,
    robot_pose: Pose2,
    ranges_cm: &[f32],
    tolerance_cm: f64,
) -> f64 {
    let s = &params.sensor;
    let laser = robot_pose.laser_pose(s.laser_offset_cm);
    let n = ranges_cm.len();
    let (mut used, mut agree) = (0usize, 0usize);
    for i in (0..n).step_by(s.beam_subsample.max(1)) {
        if !usable(ranges_cm[i]) {
            continue;
        }
        let raw = f64::from(ranges_cm[i]).min(s.max_range_cm);
        let z = if raw < s.max_range_cm {
            (raw - s.range_bias_cm).max(0.0)
        } else {
            raw
        };
        used += 1;
        if (z - cast_beam(grid, params, laser, i, n)).abs() <= tolerance_cm {
            agree += 1;
        }
    }
    if used == 0 {
        0.0
    } else {
        agree as f64 / used as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A closed 6 m x 6 m room of 10 cm cells.
    fn room() -> OccupancyGrid {
        let n = 60;
        let occupancy = (0..n * n)
            .map(|i| {
                let (x, y) = (i % n, i / n);
                if x == 0 || y == 0 || x == n - 1 || y == n - 1 {
                    1.0
                } else {
                    0.0
                }
            })
            .collect();
        OccupancyGrid::new(n, n, 10.0, occupancy).unwrap()
    }

    #[test]
    fn readings_are_compared_as_the_beam_model_sees_them() {
        let grid = room();
        let mut params = Params::default();
        let pose = Pose2::new(300.0, 300.0, 0.3);
        let expected = expected_scan(&grid, &params, pose);
        assert_eq!(expected.len(), SCAN_BEAMS);
        assert_eq!(beam_agreement(&grid, &params, pose, &expected, 0.5), 1.0);
        // Readings 30 cm long: they disagree, unless the model takes the bias off.
        let long: Vec<f32> = expected.iter().map(|r| r + 30.0).collect();
        assert_eq!(beam_agreement(&grid, &params, pose, &long, 20.0), 0.0);
        params.sensor.range_bias_cm = 30.0;
        assert_eq!(beam_agreement(&grid, &params, pose, &long, 0.5), 1.0);
        assert_eq!(beam_agreement(&grid, &params, pose, &[], 20.0), 0.0);
    }
}
