//! What the map predicts at a pose and how well a scan agrees with it: the
//! diagnostics behind `/pf/expected_scan` and `/pf/stats.beam_agreement`,
//! of [`crate::ParticleFilter`]. Exact ray casts (not the quantised table), so they
//! also check the table's view of the map.

use crate::map::OccupancyGrid;
use crate::params::Params;
use crate::pose::Pose2;
use crate::raycast::{BlockMask, cast_ray};
use crate::scan::ScanGeometry;
use crate::sensor::usable;
use std::sync::Arc;

/// Beams whose measured range is within this of the range the map predicts
/// count as agreeing: the tolerance of `/pf/stats` `beam_agreement` and of
/// the recover step's gate (`filter.recovery.agreement_gain`), cm.
pub const BEAM_AGREEMENT_TOLERANCE_CM: f64 = 30.0;

/// The ranges (cm) the map predicts for a robot pose, one per beam of
/// `geometry`, cast from its laser pose.
pub fn expected_scan(
    grid: &OccupancyGrid,
    params: &Params,
    geometry: &ScanGeometry,
    robot_pose: Pose2,
) -> Vec<f32> {
    expected_scan_by(&Rays::Grid(grid), params, geometry, robot_pose)
}

/// What casts the rays: [`cast_ray`] on the grid, or the same traversal bit
/// for bit on a [`BlockMask`] made with `map.obstacle_threshold` (the
/// filter keeps one: casting 180 rays per update on the grid was 5 % of a
/// default robotdata1 run).
pub(crate) enum Rays<'a> {
    Grid(&'a OccupancyGrid),
    Mask(&'a BlockMask),
}

/// [`expected_scan`] cast by `rays`.
pub(crate) fn expected_scan_by(
    rays: &Rays<'_>,
    params: &Params,
    geometry: &ScanGeometry,
    robot_pose: Pose2,
) -> Vec<f32> {
    let s = &params.sensor;
    let laser = robot_pose.laser_pose(s.laser_offset_cm);
    (0..geometry.beams)
        .map(|i| cast_beam(rays, params, laser, geometry.beam_angle_rad(i)) as f32)
        .collect()
}

/// The exact ray cast from `laser` at `beam_angle_rad` from its heading, cm.
fn cast_beam(rays: &Rays<'_>, params: &Params, laser: Pose2, beam_angle_rad: f64) -> f64 {
    let (x, y, theta) = (laser.x_cm, laser.y_cm, laser.theta_rad + beam_angle_rad);
    let max = params.sensor.max_range_cm;
    match rays {
        Rays::Grid(grid) => cast_ray(grid, x, y, theta, max, params.map.obstacle_threshold),
        Rays::Mask(mask) => mask.cast(x, y, theta, max),
    }
}

/// Fraction of the used beams (every `sensor.beam_subsample`-th of
/// `geometry`, usable readings only) within `tolerance_cm` of the ray cast
/// from the laser pose of
/// `robot_pose`. Readings are taken as the beam model sees them: above max
/// range counts as max range, and readings below it are shortened by
/// `sensor.range_bias_cm` (clamped at 0). 0 if no beam is usable.
pub fn beam_agreement(
    grid: &OccupancyGrid,
    params: &Params,
    geometry: &ScanGeometry,
    robot_pose: Pose2,
    ranges_cm: &[f32],
    tolerance_cm: f64,
) -> f64 {
    let rays = Rays::Grid(grid);
    beam_agreement_by(&rays, params, geometry, robot_pose, ranges_cm, tolerance_cm)
}

/// [`beam_agreement`] cast by `rays`.
pub(crate) fn beam_agreement_by(
    rays: &Rays<'_>,
    params: &Params,
    geometry: &ScanGeometry,
    robot_pose: Pose2,
    ranges_cm: &[f32],
    tolerance_cm: f64,
) -> f64 {
    let laser = robot_pose.laser_pose(params.sensor.laser_offset_cm);
    let mut count = Agreement::default();
    for (i, z) in agreement_beams(params, geometry, ranges_cm) {
        count.add(
            z,
            cast_beam(rays, params, laser, geometry.beam_angle_rad(i)),
            tolerance_cm,
        );
    }
    count.fraction()
}

/// [`expected_scan_by`] and [`beam_agreement_by`] from one cast per beam:
/// the agreement's beams are the expected scan's (the same laser pose and
/// angles, so the same casts bit for bit), so each ray is cast once, not
/// twice (pf-replay writes both at every update; the second cast of the
/// used beams was 1.5 % of a default robotdata1 replay, lfspeed2).
///
/// The casts run in sequence on the calling thread: about 180 casts of up to
/// 80 m per update were 5 % of a robotdata1 replay with the report params,
/// so pf-replay makes them off the filter's thread ([`ExpectedScans`]).
fn expected_scan_and_agreement_by(
    rays: &Rays<'_>,
    params: &Params,
    geometry: &ScanGeometry,
    robot_pose: Pose2,
    ranges_cm: &[f32],
    tolerance_cm: f64,
) -> (Vec<f32>, f64) {
    let laser = robot_pose.laser_pose(params.sensor.laser_offset_cm);
    let mut count = Agreement::default();
    // The used beams come in beam order, each below `geometry.beams`: each
    // meets its own cast.
    let mut used = agreement_beams(params, geometry, ranges_cm).peekable();
    let cast = |i: usize| cast_beam(rays, params, laser, geometry.beam_angle_rad(i));
    let expected = (0..geometry.beams)
        .map(|i| {
            let cast = cast(i);
            if let Some((_, z)) = used.next_if(|&(j, _)| j == i) {
                count.add(z, cast, tolerance_cm);
            }
            cast as f32
        })
        .collect();
    (expected, count.fraction())
}

/// The filter's [`expected_scan`](crate::ParticleFilter::expected_scan) and
/// [`beam_agreement`](crate::ParticleFilter::beam_agreement) at one pose,
/// the same values with each ray cast once, apart from the filter
/// ([`ParticleFilter::expected_scans`](crate::ParticleFilter::expected_scans)):
/// it shares the filter's ray mask and holds its parameters, so that another
/// thread can cast an update's expected scan while the filter goes on (the
/// replay's output thread does).
#[derive(Clone, Debug)]
pub struct ExpectedScans {
    rays: Arc<BlockMask>,
    params: Params,
}

impl ExpectedScans {
    pub(crate) fn new(rays: Arc<BlockMask>, params: Params) -> Self {
        Self { rays, params }
    }

    /// The ranges the map predicts at `robot_pose` (cm, one per beam of
    /// `geometry`) and the fraction of the used beams of `ranges_cm` within
    /// `tolerance_cm` of them.
    pub fn expected_scan_and_agreement(
        &self,
        geometry: &ScanGeometry,
        robot_pose: Pose2,
        ranges_cm: &[f32],
        tolerance_cm: f64,
    ) -> (Vec<f32>, f64) {
        expected_scan_and_agreement_by(
            &Rays::Mask(&self.rays),
            &self.params,
            geometry,
            robot_pose,
            ranges_cm,
            tolerance_cm,
        )
    }
}

/// The beams the agreement counts, in beam order, each with the reading it
/// takes ([`agreement_reading`]): every `sensor.beam_subsample`-th beam of
/// the scan (at most `geometry.beams`) whose reading is usable.
fn agreement_beams<'a>(
    params: &'a Params,
    geometry: &ScanGeometry,
    ranges_cm: &'a [f32],
) -> impl Iterator<Item = (usize, f64)> + 'a {
    let n = ranges_cm.len().min(geometry.beams);
    (0..n)
        .step_by(params.sensor.beam_subsample.max(1))
        .filter_map(move |i| agreement_reading(params, ranges_cm[i]).map(|z| (i, z)))
}

/// A reading as the agreement takes it (`None` if unusable): above max
/// range counts as max range, below it shortened by `sensor.range_bias_cm`
/// (clamped at 0).
fn agreement_reading(params: &Params, reading_cm: f32) -> Option<f64> {
    let s = &params.sensor;
    usable(reading_cm).then(|| {
        let raw = f64::from(reading_cm).min(s.max_range_cm);
        if raw < s.max_range_cm {
            (raw - s.range_bias_cm).max(0.0)
        } else {
            raw
        }
    })
}

/// Used beams and those that agree.
#[derive(Default)]
struct Agreement {
    used: usize,
    agree: usize,
}

impl Agreement {
    fn add(&mut self, z_cm: f64, cast_cm: f64, tolerance_cm: f64) {
        self.used += 1;
        if (z_cm - cast_cm).abs() <= tolerance_cm {
            self.agree += 1;
        }
    }

    /// The agreeing share, 0 if no beam is used.
    fn fraction(&self) -> f64 {
        if self.used == 0 {
            0.0
        } else {
            self.agree as f64 / self.used as f64
        }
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
        let g = ScanGeometry::wean();
        let expected = expected_scan(&grid, &params, &g, pose);
        assert_eq!(expected.len(), 180);
        assert_eq!(
            beam_agreement(&grid, &params, &g, pose, &expected, 0.5),
            1.0
        );
        // Readings 30 cm long: they disagree, unless the model takes the bias off.
        let long: Vec<f32> = expected.iter().map(|r| r + 30.0).collect();
        assert_eq!(beam_agreement(&grid, &params, &g, pose, &long, 20.0), 0.0);
        params.sensor.range_bias_cm = 30.0;
        assert_eq!(beam_agreement(&grid, &params, &g, pose, &long, 0.5), 1.0);
        assert_eq!(beam_agreement(&grid, &params, &g, pose, &[], 20.0), 0.0);
    }

    #[test]
    fn a_half_degree_laser_gets_its_own_beams() {
        let grid = room();
        let params = Params::default();
        let g = ScanGeometry::from_start_end(
            361,
            -std::f64::consts::FRAC_PI_2,
            std::f64::consts::FRAC_PI_2,
        );
        let pose = Pose2::new(300.0, 300.0, 0.0);
        let expected = expected_scan(&grid, &params, &g, pose);
        assert_eq!(expected.len(), 361);
        // Beam 180 looks straight ahead (east wall at x = 590 cm, laser 25 cm
        // ahead of the centre); the Wean laser's beam 90 does too.
        let wean = expected_scan(&grid, &params, &ScanGeometry::wean(), pose);
        assert_eq!(expected[180], wean[90]);
        assert!((f64::from(expected[180]) - (590.0 - 325.0)).abs() < 10.0);
        assert_eq!(
            beam_agreement(&grid, &params, &g, pose, &expected, 0.5),
            1.0
        );
    }
}
