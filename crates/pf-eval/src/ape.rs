//! Absolute pose error per matched pair, as evo's APE with `-r trans_part` (translation:
//! `|p_run - p_ref|`, m) and `-r angle_deg` (heading: the angle of `R_run^-1 R_ref`, deg),
//! after the run has been aligned when `--align` is given.

use super::align::Rigid2;
use super::planar::{PlanarPose, angle_between_deg};
use super::trajectory::Trajectory;

/// The error of one matched pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseError {
    /// Index of the pose in the reference trajectory.
    pub ref_index: usize,
    /// Index of the pose in the run.
    pub run_index: usize,
    /// Log time of the reference pose, ns.
    pub ref_time_ns: u64,
    /// Log time of the run's pose, ns.
    pub run_time_ns: u64,
    /// The reference pose.
    pub reference: PlanarPose,
    /// The run's pose, after alignment.
    pub run: PlanarPose,
    /// Distance between the two positions, m.
    pub translation_m: f64,
    /// Absolute angle between the two headings, deg in [0, 180].
    pub heading_deg: f64,
}

impl PoseError {
    /// Run time minus reference time, s.
    pub fn dt_s(&self) -> f64 {
        (i128::from(self.run_time_ns) - i128::from(self.ref_time_ns)) as f64 / 1e9
    }
}

/// The errors of the pairs `(ref index, run index)`, with the run moved by `alignment`.
pub fn ape(
    reference: &Trajectory,
    run: &Trajectory,
    pairs: &[(usize, usize)],
    alignment: &Rigid2,
) -> Vec<PoseError> {
    pairs
        .iter()
        .map(|&(r, e)| {
            let (ref_pose, run_pose) = (&reference.poses[r], &run.poses[e]);
            let a = PlanarPose::of(ref_pose);
            let b = PlanarPose::of(run_pose).transformed(alignment);
            PoseError {
                ref_index: r,
                run_index: e,
                ref_time_ns: ref_pose.time_ns,
                run_time_ns: run_pose.time_ns,
                reference: a,
                run: b,
                translation_m: a.distance_m(&b),
                heading_deg: angle_between_deg(b.yaw_rad, a.yaw_rad),
            }
        })
        .collect()
}
