//! Relative pose error over a travelled distance, as `evo_rpe --delta D --delta_unit m`
//! (consecutive pairs, the default; pairs taken from the estimate, i.e. the run).
//!
//! Pair selection mirrors evo's `filters.filter_pairs_by_path` without `all_pairs`: walk
//! the matched run poses (after alignment, if any) in order, summing the distances between
//! consecutive positions; the first pose is always a pair end; whenever the sum reaches
//! `delta` (`>=`) the current pose becomes the next pair end and the sum restarts at 0 (the
//! overshoot is dropped, as evo drops it). Pairs are consecutive pair ends `(i, j)`. evo's
//! relative tolerance plays no part in this mode. For each pair, with reference poses `Q`
//! and run poses `P`, the error is `E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)`: translation `|t(E)|`
//! (evo `-r trans_part`, m) and rotation angle `|angle(E)|` (evo `-r angle_deg`, deg).
//! Being relative, this error does not change under a rigid alignment of the run.

use super::planar::PlanarPose;

/// Pair ends chosen by travelled distance, as evo's `filter_pairs_by_path`.
pub fn pairs_by_path(positions: &[PlanarPose], delta_m: f64) -> Vec<(usize, usize)> {
    if positions.is_empty() {
        return Vec::new();
    }
    let mut ends = vec![0];
    let mut travelled_m = 0.0;
    for i in 1..positions.len() {
        travelled_m += positions[i - 1].distance_m(&positions[i]);
        if travelled_m >= delta_m {
            ends.push(i);
            travelled_m = 0.0;
        }
    }
    ends.windows(2).map(|w| (w[0], w[1])).collect()
}

/// The relative errors of one comparison.
#[derive(Clone, Debug, PartialEq)]
pub struct RelativeErrors {
    /// Pairs of indices into the matched sequence.
    pub pairs: Vec<(usize, usize)>,
    /// Translation error of each pair's relative motion, m.
    pub translation_m: Vec<f64>,
    /// Rotation error of each pair's relative motion, deg.
    pub rotation_deg: Vec<f64>,
}

/// RPE of matched sequences `reference[k]` <-> `run[k]` over `delta_m` of run travel.
pub fn rpe(reference: &[PlanarPose], run: &[PlanarPose], delta_m: f64) -> RelativeErrors {
    let pairs = pairs_by_path(run, delta_m);
    let mut translation_m = Vec::with_capacity(pairs.len());
    let mut rotation_deg = Vec::with_capacity(pairs.len());
    for &(i, j) in &pairs {
        let q = reference[i].between(&reference[j]);
        let p = run[i].between(&run[j]);
        let e = q.between(&p);
        translation_m.push((e.x_m * e.x_m + e.y_m * e.y_m).sqrt());
        rotation_deg.push(e.yaw_rad.abs().to_degrees());
    }
    RelativeErrors {
        pairs,
        translation_m,
        rotation_deg,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(n: usize, step_m: f64) -> Vec<PlanarPose> {
        (0..n)
            .map(|i| PlanarPose::new(i as f64 * step_m, 0.0, 0.0))
            .collect()
    }

    #[test]
    fn pairs_restart_the_count_at_each_end() {
        // Steps of 0.4 m: 0.4, 0.8, 1.2 >= 1 at index 3; then again at 6, 9.
        assert_eq!(
            pairs_by_path(&line(11, 0.4), 1.0),
            vec![(0, 3), (3, 6), (6, 9)]
        );
        assert!(pairs_by_path(&line(3, 0.4), 1.0).is_empty());
    }

    #[test]
    fn a_run_that_travels_ten_percent_too_far_has_a_known_rpe() {
        // The reference moves 1 m per step; the run 1.1 m per step and turns 0.1 rad per
        // step where the reference does not: each pair (i, i+1) errs by 0.1 m and 0.1 rad.
        let reference = line(6, 1.0);
        let run: Vec<_> = (0..6)
            .map(|i| PlanarPose::new(0.0, 0.0, 0.1 * f64::from(i)))
            .scan((0.0, 0.0), |at, p| {
                let here = PlanarPose::new(at.0, at.1, p.yaw_rad);
                at.0 += 1.1 * p.yaw_rad.cos();
                at.1 += 1.1 * p.yaw_rad.sin();
                Some(here)
            })
            .collect();
        let r = rpe(&reference, &run, 1.0);
        assert_eq!(r.pairs.len(), 5);
        for (t, a) in r.translation_m.iter().zip(&r.rotation_deg) {
            assert!((t - 0.1).abs() < 1e-12, "{t}");
            assert!((a - 0.1f64.to_degrees()).abs() < 1e-9, "{a}");
        }
    }
}
