//! Time association exactly as evo's `associate_trajectories` (`evo.core.sync`, method
//! `nearest_time`, no offset) does it, so that our pairs are evo's pairs.
//!
//! evo starts from the trajectory with FEWER poses (the run when both have as many: evo's
//! `second_longer` is `n_run > n_ref`) and, for each of its stamps in order, looks up the
//! nearest stamp of the other trajectory by binary search (`searchsorted(side="right")`):
//! the stamp just above wins only when strictly closer than the one at or below, so ties
//! go to the earlier stamp; the match is kept when that difference is `<= max_diff`.
//! Stamps outside `[first - max_diff, last + max_diff]` of the other trajectory are skipped.
//! No interpolation. A pose of the longer trajectory may be the partner of several poses
//! of the shorter one; evo keeps such repeated pairs and so do we ([`Association::reused`]
//! counts them), which keeps every statistic identical to evo's.
//!
//! Stamps are seconds as f64 (see [`super::trajectory::secs_exact`]) and every comparison
//! is the one evo makes, in the same floating-point arithmetic. The other trajectory's stamps
//! must be sorted (evo falls back to a linear scan otherwise; our loader always sorts).

/// The matched pairs of one reference/run comparison.
#[derive(Clone, Debug, PartialEq)]
pub struct Association {
    /// (reference index, run index), in order of the shorter trajectory.
    pub pairs: Vec<(usize, usize)>,
    /// Reference poses in no pair.
    pub ref_unmatched: usize,
    /// Run poses in no pair.
    pub run_unmatched: usize,
    /// Pairs whose partner in the longer trajectory already belongs to an earlier pair.
    pub reused: usize,
    /// Whether the matching started from the reference (it had fewer poses).
    pub from_reference: bool,
}

/// evo's `matching_time_indices(stamps_1, stamps_2, max_diff)` for sorted `stamps_2`:
/// indices into both, one entry per matched stamp of `stamps_1`.
pub fn matching_time_indices(
    stamps_1: &[f64],
    stamps_2: &[f64],
    max_diff: f64,
) -> (Vec<usize>, Vec<usize>) {
    let mut matched_1 = Vec::new();
    let mut matched_2 = Vec::new();
    let (Some(&first), Some(&last)) = (stamps_2.first(), stamps_2.last()) else {
        return (matched_1, matched_2);
    };
    for (index_1, &stamp_1) in stamps_1.iter().enumerate() {
        if stamp_1 < first - max_diff || stamp_1 > last + max_diff {
            continue;
        }
        // numpy.searchsorted(stamps_2, stamp_1, side="right"), clamped to the last index.
        let index_2 = stamps_2
            .partition_point(|&s| s <= stamp_1)
            .min(stamps_2.len() - 1);
        let diff_ub = stamps_2[index_2] - stamp_1;
        let diff_lb = if index_2 > 0 {
            stamp_1 - stamps_2[index_2 - 1]
        } else {
            f64::INFINITY
        };
        let best = if diff_ub <= max_diff && diff_ub < diff_lb {
            index_2
        } else if diff_lb <= max_diff && diff_lb <= diff_ub {
            index_2 - 1
        } else {
            continue;
        };
        matched_1.push(index_1);
        matched_2.push(best);
    }
    (matched_1, matched_2)
}

/// evo's `associate_trajectories(ref, run, max_diff=max_dt_s)`; both stamp lists sorted.
pub fn associate(ref_s: &[f64], run_s: &[f64], max_dt_s: f64) -> Association {
    let run_longer = run_s.len() > ref_s.len();
    let pairs: Vec<(usize, usize)> = if run_longer {
        let (r, e) = matching_time_indices(ref_s, run_s, max_dt_s);
        r.into_iter().zip(e).collect()
    } else {
        let (e, r) = matching_time_indices(run_s, ref_s, max_dt_s);
        r.into_iter().zip(e).collect()
    };
    let mut ref_used = vec![false; ref_s.len()];
    let mut run_used = vec![false; run_s.len()];
    let mut reused = 0;
    for &(r, e) in &pairs {
        let long_seen = if run_longer { run_used[e] } else { ref_used[r] };
        reused += usize::from(long_seen);
        ref_used[r] = true;
        run_used[e] = true;
    }
    Association {
        ref_unmatched: ref_used.iter().filter(|u| !**u).count(),
        run_unmatched: run_used.iter().filter(|u| !**u).count(),
        reused,
        from_reference: run_longer,
        pairs,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_within_max_diff_ties_go_to_the_earlier_stamp() {
        let long = [0.0, 1.0, 2.0, 3.0];
        // 0.5 is as far from 0 as from 1: evo takes the lower one.
        let (a, b) = matching_time_indices(&[0.5, 1.9, 3.4, -0.6], &long, 0.5);
        assert_eq!(a, vec![0, 1, 2]);
        assert_eq!(b, vec![0, 2, 3]);
    }

    #[test]
    fn stamps_beyond_max_diff_match_nothing() {
        let (a, _) = matching_time_indices(&[0.5, 1.5], &[0.0, 1.0, 2.0], 0.4);
        assert!(a.is_empty());
        let shifted: Vec<f64> = (0..10).map(|i| f64::from(i) * 0.1 + 0.02).collect();
        let base: Vec<f64> = (0..10).map(|i| f64::from(i) * 0.1).collect();
        assert!(associate(&base, &shifted, 0.01).pairs.is_empty());
        assert_eq!(associate(&base, &shifted, 0.03).pairs.len(), 10);
    }

    #[test]
    fn the_shorter_trajectory_leads_and_partners_may_repeat() {
        // The run has fewer poses; two run stamps find the same reference pose.
        let reference = [0.0, 1.0, 2.0];
        let run = [0.99, 1.01];
        let a = associate(&reference, &run, 0.05);
        assert!(!a.from_reference);
        assert_eq!(a.pairs, vec![(1, 0), (1, 1)]);
        assert_eq!((a.reused, a.ref_unmatched, a.run_unmatched), (1, 2, 0));
        // Equal lengths: evo matches run stamps into the reference (traj_2 is "short").
        let b = associate(&[0.0, 1.0], &[0.0, 0.001], 0.01);
        assert_eq!(b.pairs, vec![(0, 0), (0, 1)]);
        assert!(!b.from_reference);
        // The reference shorter: it leads.
        let c = associate(&[1.0], &[0.0, 1.004, 2.0], 0.01);
        assert!(c.from_reference);
        assert_eq!(c.pairs, vec![(0, 1)]);
    }

    #[test]
    fn a_stamp_past_the_last_one_matches_the_last() {
        let (a, b) = matching_time_indices(&[2.005], &[0.0, 1.0, 2.0], 0.01);
        assert_eq!((a, b), (vec![0], vec![2]));
    }
}
