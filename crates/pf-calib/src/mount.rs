//! The laser's mount (forward offset and yaw) from how the localized laser moved against
//! what odometry says the robot did: SE(2) hand-eye calibration.
//!
//! Why not from the range residuals: the filter places the *laser* where its scans fit the
//! map, so a mount yaw the filter does not know about turns the whole estimate by that yaw
//! and the residuals at the estimate show nothing. What the yaw does change is the relation
//! between the two motions: with the laser turned by `psi`, a robot driving straight ahead
//! moves, seen from the laser, at `-psi`. A forward offset shows the same way when the robot
//! turns (the laser swings on a circle about the robot's centre).
//!
//! For a mount `M = (offset, 0, yaw)` the robot poses are `R_k = L_k M^-1` (`L_k` the laser
//! poses the scans fixed, the run's estimate composed with the mount the run used), and
//! `R_a^-1 R_b` should equal the odometry increment of each pair of scans. Odometry has its
//! own errors: a distance scale (fitted, in closed form, for each candidate mount) and a
//! heading drift, taken out by turning the odometry chord by half the pair's heading
//! disagreement (a uniform drift along a straight leg turns the chord by half of it).
//! The mount minimising the summed squared translation mismatch is found by a grid search
//! that zooms in; nothing faster is needed for two parameters.

use pf_core::Pose2;

/// Two scans some way apart.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionPair {
    /// Laser pose in the map at the first scan, as the run placed it.
    pub laser_a: Pose2,
    /// Laser pose in the map at the second scan.
    pub laser_b: Pose2,
    /// Odometry's robot pose at the first scan (odometry frame).
    pub odom_a: Pose2,
    /// Odometry's robot pose at the second scan.
    pub odom_b: Pose2,
}

/// The fitted mount.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MountFit {
    /// Forward offset of the laser from the robot's centre, cm.
    pub offset_cm: f64,
    /// Yaw of the laser against the robot's heading, rad (counter-clockwise).
    pub yaw_rad: f64,
    /// Odometry's distance scale at the fit (true = scale x odometry).
    pub odometry_scale: f64,
    /// Root mean square translation mismatch per pair at the fit, cm.
    pub rms_cm: f64,
    /// Pairs used (after dropping those with a mismatch far beyond the others').
    pub pairs: usize,
}

/// Search box of the forward offset around the run's, cm.
pub const OFFSET_SEARCH_CM: f64 = 60.0;
/// Search box of the yaw, rad (about 11 degrees).
pub const YAW_SEARCH_RAD: f64 = 0.2;

/// The translation mismatch of every pair under mount `(offset_cm, yaw_rad)` with the best
/// odometry scale for it: `(scale, squared mismatch per pair)`.
pub fn mismatch(pairs: &[MotionPair], offset_cm: f64, yaw_rad: f64) -> (f64, Vec<f64>) {
    let mount_inverse = Pose2::new(offset_cm, 0.0, yaw_rad).inverse();
    let moves: Vec<((f64, f64), (f64, f64))> = pairs
        .iter()
        .map(|p| {
            let robot_a = p.laser_a.compose(&mount_inverse);
            let robot_b = p.laser_b.compose(&mount_inverse);
            let robot = robot_a.relative_to(&robot_b);
            let odom = p.odom_a.relative_to(&p.odom_b);
            let drift = pf_core::angle_diff(robot.theta_rad, odom.theta_rad) / 2.0;
            let (s, c) = drift.sin_cos();
            let chord = (c * odom.x_cm - s * odom.y_cm, s * odom.x_cm + c * odom.y_cm);
            ((robot.x_cm, robot.y_cm), chord)
        })
        .collect();
    let (dot, norm) = moves.iter().fold((0.0, 0.0), |(d, n), (r, o)| {
        (d + r.0 * o.0 + r.1 * o.1, n + o.0 * o.0 + o.1 * o.1)
    });
    let scale = if norm > 0.0 { dot / norm } else { 1.0 };
    let squared = moves
        .iter()
        .map(|(r, o)| (r.0 - scale * o.0).powi(2) + (r.1 - scale * o.1).powi(2))
        .collect();
    (scale, squared)
}

fn cost(pairs: &[MotionPair], offset_cm: f64, yaw_rad: f64) -> f64 {
    mismatch(pairs, offset_cm, yaw_rad).1.iter().sum()
}

/// Grid search over `offset_cm` in `offset_guess_cm +- OFFSET_SEARCH_CM` and `yaw_rad` in
/// `+- YAW_SEARCH_RAD`, zooming in on the best point.
fn search(pairs: &[MotionPair], offset_guess_cm: f64) -> (f64, f64) {
    let mut centre = (offset_guess_cm, 0.0);
    let mut half = (OFFSET_SEARCH_CM, YAW_SEARCH_RAD);
    const STEPS: i32 = 12;
    for _ in 0..14 {
        let mut best = (f64::INFINITY, centre);
        for i in -STEPS..=STEPS {
            for j in -STEPS..=STEPS {
                let candidate = (
                    centre.0 + half.0 * f64::from(i) / f64::from(STEPS),
                    centre.1 + half.1 * f64::from(j) / f64::from(STEPS),
                );
                let v = cost(pairs, candidate.0, candidate.1);
                if v < best.0 {
                    best = (v, candidate);
                }
            }
        }
        centre = best.1;
        half = (
            half.0 * 3.0 / f64::from(STEPS),
            half.1 * 3.0 / f64::from(STEPS),
        );
    }
    centre
}

/// Fits the mount: a first search on every pair, then again without the pairs whose mismatch
/// is more than 9 times the median squared one (3 times in distance: a filter jump, a wheel
/// slip). `None` for fewer than 10 pairs.
pub fn fit_mount(pairs: &[MotionPair], offset_guess_cm: f64) -> Option<MountFit> {
    if pairs.len() < 10 {
        return None;
    }
    let first = search(pairs, offset_guess_cm);
    let (_, squared) = mismatch(pairs, first.0, first.1);
    let mut sorted = squared.clone();
    sorted.sort_by(f64::total_cmp);
    let limit = 9.0 * pf_eval::stats::percentile_sorted(&sorted, 50.0);
    let kept: Vec<MotionPair> = pairs
        .iter()
        .zip(&squared)
        .filter(|(_, e)| **e <= limit)
        .map(|(p, _)| *p)
        .collect();
    if kept.len() < 10 {
        return None;
    }
    let (offset_cm, yaw_rad) = search(&kept, first.0);
    let (odometry_scale, squared) = mismatch(&kept, offset_cm, yaw_rad);
    Some(MountFit {
        offset_cm,
        yaw_rad,
        odometry_scale,
        rms_cm: (squared.iter().sum::<f64>() / squared.len() as f64).sqrt(),
        pairs: kept.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::TestRng;

    /// A robot driving legs and turns; the laser poses under `mount`, the odometry scaled by
    /// `odometry_scale` in a frame turned and moved away, every 15th pose.
    fn pairs(mount: Pose2, odometry_scale: f64, jitter_cm: f64, seed: u64) -> Vec<MotionPair> {
        let mut rng = TestRng::new(seed);
        let frame = Pose2::new(300.0, -200.0, 1.0);
        let mut truth = Pose2::new(1000.0, 500.0, 0.3);
        let mut odom = frame.compose(&truth);
        let mut poses = Vec::new();
        for step in 0..600 {
            let turning = (step / 40) % 2 == 1;
            let delta = if turning {
                Pose2::new(2.0, 0.0, 0.04 * if step % 160 < 80 { 1.0 } else { -1.0 })
            } else {
                Pose2::new(10.0, 0.0, 0.0)
            };
            truth = truth.compose(&delta);
            let scaled = Pose2::new(delta.x_cm / odometry_scale, 0.0, delta.theta_rad);
            odom = odom.compose(&scaled);
            let mut laser = truth.compose(&mount);
            laser.x_cm += rng.range(-jitter_cm, jitter_cm);
            laser.y_cm += rng.range(-jitter_cm, jitter_cm);
            poses.push((laser, odom));
        }
        poses
            .windows(16)
            .step_by(3)
            .map(|w| MotionPair {
                laser_a: w[0].0,
                laser_b: w[15].0,
                odom_a: w[0].1,
                odom_b: w[15].1,
            })
            .collect()
    }

    #[test]
    fn exact_motions_give_the_mount() {
        let mount = Pose2::new(31.0, 0.0, 0.02);
        let fit = fit_mount(&pairs(mount, 1.01, 0.0, 1), 25.0).unwrap();
        assert!((fit.offset_cm - 31.0).abs() < 1e-3, "{fit:?}");
        assert!((fit.yaw_rad - 0.02).abs() < 1e-6, "{fit:?}");
        assert!((fit.odometry_scale - 1.01).abs() < 1e-6, "{fit:?}");
        assert!(fit.rms_cm < 1e-3, "{fit:?}");
    }

    #[test]
    fn noisy_laser_poses_still_give_the_mount_closely() {
        let mount = Pose2::new(20.0, 0.0, -0.0175);
        let fit = fit_mount(&pairs(mount, 0.99, 2.0, 2), 25.0).unwrap();
        assert!((fit.offset_cm - 20.0).abs() < 1.0, "{fit:?}");
        assert!((fit.yaw_rad + 0.0175).abs() < 0.002, "{fit:?}");
    }

    #[test]
    fn the_grid_search_finds_the_cost_minimum() {
        let p = pairs(Pose2::new(28.0, 0.0, 0.01), 1.0, 2.0, 3);
        let (f, y) = search(&p, 25.0);
        let best = cost(&p, f, y);
        // No point of a fine brute-force grid around it is better.
        for i in -20..=20 {
            for j in -20..=20 {
                let v = cost(&p, f + f64::from(i) * 0.05, y + f64::from(j) * 1e-4);
                assert!(v >= best - 1e-9 * best, "({i}, {j}): {v} < {best}");
            }
        }
    }
}
