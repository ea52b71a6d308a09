//! The recent scans, for judging the recover step's newcomers on more than
//! one scan (`filter.recovery.window_scans`).
//!
//! The search ([`crate::recovery`]) proposes places that fit the *current*
//! scan. Which of them is right shows over the scans before it: a corridor
//! look-alike fits one scan as well as the true place but stops fitting
//! within a few metres. The filter keeps its last `window_scans` used scans
//! with the odometry at each, so a pose proposed now can be carried back
//! along the odometry (`pose_then = pose_now * (odom_now^-1 * odom_then)`)
//! and scored with each earlier scan: the place's **recent evidence**.
//!
//! A newcomer (its [`GROUP_PARTICLES`] best particles by the search's scan)
//! is compared with the incumbent (the best hypothesis's, carried back the
//! same way) over the most recent `j` scans, `j` in `0..=K`: each group's
//! tempered evidence `ln mean_i exp(e * sum of its particle i's path
//! log-likelihoods)`, the posterior step's formula over a path ([`leads`]),
//! and the newcomer's lead is the largest difference over `j`: a one-sided
//! CUSUM (Page 1954), the log-likelihood ratio of "the newcomer has been
//! right since some scan of the window" against "the incumbent has been
//! right all along", at least 0. Why the largest suffix and not the whole
//! window: when the search fires soon after a kidnap, the older scans of the
//! window were taken before it, where the incumbent was right and every
//! newcomer is wrong; they must not count against the newcomers.
//!
//! Only rare searches read it; keeping it costs one copy of each used scan
//! (allocated once per slot: none once the window is full).

use crate::hypotheses::tempered_evidence;
use crate::particles::Particles;
use crate::pose::Pose2;
use crate::raycast::BlockMask;
use crate::scan::ScanGeometry;
use crate::sensor::{Sensor, SensorModel};

/// One used scan of the window.
#[derive(Clone, Debug)]
struct PastScan {
    /// The odometry pose at the scan (the composed odometry steps, cm, rad).
    odom: Pose2,
    geometry: ScanGeometry,
    ranges_cm: Vec<f32>,
}

/// The last `window_scans` used scans, a ring (no allocation once every slot
/// has held a scan of the log's beam count).
#[derive(Clone, Debug)]
pub(crate) struct ScanWindow {
    scans: Vec<PastScan>,
    /// Capacity (`filter.recovery.window_scans`); 0: nothing is kept.
    cap: usize,
    /// Slot of the next push.
    next: usize,
    /// The odometry composed from every step since the start.
    odom: Pose2,
}

impl ScanWindow {
    /// A window of `cap` scans (0: off).
    pub(crate) fn new(cap: usize) -> Self {
        Self {
            scans: Vec::with_capacity(cap),
            cap,
            next: 0,
            odom: Pose2::new(0.0, 0.0, 0.0),
        }
    }

    /// Forgets the scans (a re-initialised filter).
    pub(crate) fn clear(&mut self) {
        self.scans.clear();
        self.next = 0;
    }

    /// The number of scans held.
    pub(crate) fn len(&self) -> usize {
        self.scans.len()
    }

    /// The `k`-th most recent held scan (`k < len()`).
    fn recent(&self, k: usize) -> &PastScan {
        let n = self.scans.len();
        &self.scans[(self.next + n - 1 - k) % n]
    }

    /// One odometry step (`prev -> now`, the two readings of the motion
    /// update): composed onto the window's own odometry, so a jump of the
    /// odometry frame between steps does not matter.
    pub(crate) fn moved(&mut self, prev: &Pose2, now: &Pose2) {
        if self.cap > 0 {
            self.odom = self.odom.compose(&prev.relative_to(now));
        }
    }

    /// Keeps a used scan (the oldest goes when the window is full).
    pub(crate) fn push(&mut self, geometry: &ScanGeometry, ranges_cm: &[f32]) {
        if self.cap == 0 {
            return;
        }
        if self.scans.len() < self.cap {
            self.scans.push(PastScan {
                odom: self.odom,
                geometry: *geometry,
                ranges_cm: ranges_cm.to_vec(),
            });
        } else {
            let s = &mut self.scans[self.next];
            s.odom = self.odom;
            s.geometry = *geometry;
            s.ranges_cm.clear();
            s.ranges_cm.extend_from_slice(ranges_cm);
        }
        self.next = (self.next + 1) % self.cap;
    }

    /// `poses` (now) carried back along the odometry to each held scan,
    /// newest first: `out[k][i]` is pose `i` at the `k`-th most recent scan.
    pub(crate) fn carried_back(&self, poses: &[Pose2]) -> Vec<Vec<Pose2>> {
        (0..self.scans.len())
            .map(|k| {
                let rel = self.odom.relative_to(&self.recent(k).odom);
                poses.iter().map(|p| p.compose(&rel)).collect()
            })
            .collect()
    }

    /// The log-likelihood of each held scan (newest first) at each of
    /// `poses` (now) carried back along the odometry, with the map prior:
    /// `out[k][i]`. `sensor` is the filter's model (cloned and prepared for
    /// each past scan).
    pub(crate) fn evidence(
        &self,
        sensor: &Sensor,
        blocked: &BlockMask,
        poses: &[Pose2],
    ) -> Vec<Vec<f64>> {
        let back = self.carried_back(poses);
        let mut past = sensor.clone();
        let mut p = Particles::with_len(poses.len());
        back.iter()
            .enumerate()
            .map(|(k, at)| {
                let s = self.recent(k);
                past.prepare(&s.ranges_cm, &s.geometry);
                for (i, q) in at.iter().enumerate() {
                    p.x_cm[i] = q.x_cm;
                    p.y_cm[i] = q.y_cm;
                    p.theta_rad[i] = q.theta_rad;
                }
                let mut ll = vec![0.0; poses.len()];
                past.score_with_prior(blocked, &p.x_cm, &p.y_cm, &p.theta_rad, &mut ll);
                ll
            })
            .collect()
    }
}

/// The most particles of a hypothesis (its best by this scan's
/// log-likelihood) whose recent evidence is computed: a cluster of the search
/// is often one particle, and the best 32 of a large one stand for it.
pub(crate) const GROUP_PARTICLES: usize = 32;

/// The indices of the (at most) [`GROUP_PARTICLES`] largest of `ll`, ties
/// to the lower index.
pub(crate) fn best_indices(ll: &[f64]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..ll.len()).collect();
    idx.sort_by(|&a, &b| ll[b].total_cmp(&ll[a]).then(a.cmp(&b)));
    idx.truncate(GROUP_PARTICLES);
    idx
}

/// The leads of groups `1..` over group 0 (the incumbent) from `ev[k][i]`
/// (scan `k`, newest first; particle `i`), `groups` the particles of each
/// group: with `T_g(j) = ln mean_{i in g} exp(e * sum_{k < j} ev[k][i])`,
/// the tempered evidence of the group's particle paths over the most recent
/// `j` scans (the posterior step's `ln mean exp(e * ll)`, over a path),
/// a group's lead is `max_j (T_g(j) - T_0(j))`, `j` in `0..=K`, so at
/// least 0. Returns one lead per group, 0 for group 0.
pub(crate) fn leads(ev: &[Vec<f64>], groups: &[std::ops::Range<usize>], e: f64) -> Vec<f64> {
    let n = groups.iter().map(|g| g.end).max().unwrap_or(0);
    let mut path = vec![0.0; n];
    let mut best = vec![0.0f64; groups.len()];
    let tempered =
        |path: &[f64], g: &std::ops::Range<usize>| tempered_evidence(&path[g.clone()], e);
    for scan in ev {
        for (p, l) in path.iter_mut().zip(scan) {
            *p += l;
        }
        let t0 = tempered(&path, &groups[0]);
        for (g, b) in groups.iter().zip(best.iter_mut()).skip(1) {
            let d = tempered(&path, g) - t0;
            if d.is_finite() {
                *b = b.max(d);
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The newcomer's lead over the incumbent from per-scan differences
    /// `ll_newcomer - ll_incumbent`, newest first: the largest sum over the most
    /// recent `j` of them, `j` in `0..=len` (so at least 0).
    fn lead(diffs_newest_first: impl IntoIterator<Item = f64>) -> f64 {
        let mut sum = 0.0;
        let mut best = 0.0f64;
        for d in diffs_newest_first {
            sum += d;
            best = best.max(sum);
        }
        best
    }

    /// One particle per group: the lead is the best recent sum of the
    /// tempered differences ([`lead`]); a group's mean is over its particles'
    /// paths.
    #[test]
    fn group_leads_are_the_best_recent_tempered_sums() {
        // Scans newest first; particles: incumbent 0, newcomer 1, newcomer 2-3.
        let ev = vec![
            vec![-10.0, -5.0, -4.0, -30.0],
            vec![-10.0, -6.0, -4.0, -30.0],
            vec![-10.0, -40.0, -4.0, -30.0],
        ];
        let g = [0..1, 1..2, 2..4];
        let l = leads(&ev, &g, 0.5);
        assert_eq!(l[0], 0.0);
        assert!(
            (l[1] - 0.5 * lead([5.0, 4.0, -30.0])).abs() < 1e-12,
            "{l:?}"
        );
        // Group 2: ln mean(exp(0.5 * -4j), exp(0.5 * -30j)) against 0.5 * -10j.
        let t = |j: f64| {
            let (a, b) = (0.5 * -4.0 * j, 0.5 * -30.0 * j);
            a + ((1.0 + (b - a).exp()) / 2.0).ln() - 0.5 * -10.0 * j
        };
        assert!((l[2] - t(3.0)).abs() < 1e-12, "{l:?} vs {}", t(3.0));
        assert_eq!(best_indices(&[1.0, 3.0, 3.0, 2.0]), vec![1, 2, 3, 0]);
    }

    proptest::proptest! {
        /// With one particle per group, [`leads`] is the tempered [`lead`]
        /// of the per-scan differences against group 0.
        #[test]
        fn one_particle_groups_lead_by_the_best_recent_sum(
            ev in proptest::collection::vec(
                proptest::collection::vec(-300.0f64..-50.0, 4), 0..12),
            e in 0.1f64..1.0,
        ) {
            let g = [0..1, 1..2, 2..3, 3..4];
            let l = leads(&ev, &g, e);
            for k in 1..4 {
                let want = e * lead(ev.iter().map(|s| s[k] - s[0]));
                proptest::prop_assert!((l[k] - want).abs() < 1e-9, "{} vs {}", l[k], want);
            }
        }
    }

    #[test]
    fn the_lead_is_the_best_recent_sum_and_never_negative() {
        assert_eq!(lead([]), 0.0);
        assert_eq!(lead([-3.0, -1.0]), 0.0);
        // Right since two scans ago, wrong before (a kidnap inside the window).
        assert_eq!(lead([5.0, 4.0, -20.0, -20.0]), 9.0);
        assert_eq!(lead([5.0, -1.0, 4.0, -20.0]), 8.0);
    }

    /// A robot driving a known path: a pose carried back along the odometry
    /// is where the robot was at each earlier scan, exactly (zero noise),
    /// whatever frame the odometry readings are in.
    #[test]
    fn carrying_back_along_odometry_finds_the_earlier_poses() {
        let truth = [
            Pose2::new(100.0, 200.0, 0.3),
            Pose2::new(150.0, 230.0, 0.5),
            Pose2::new(190.0, 280.0, 1.2),
            Pose2::new(180.0, 340.0, 2.0),
        ];
        // Odometry in its own frame: the truth seen from an offset frame.
        let frame = Pose2::new(-500.0, 40.0, -1.0);
        let odom: Vec<Pose2> = truth.iter().map(|t| frame.compose(t)).collect();
        let geometry = ScanGeometry::from_start_end(3, -1.0, 1.0);
        let mut w = ScanWindow::new(3);
        for k in 0..truth.len() {
            if k > 0 {
                w.moved(&odom[k - 1], &odom[k]);
            }
            if k < truth.len() - 1 {
                w.push(&geometry, &[100.0, 200.0, 300.0]);
            }
        }
        // Held: scans 0, 1, 2 (cap 3); now at 3.
        assert_eq!(w.len(), 3);
        let back = w.carried_back(&[truth[3]]);
        for (k, at) in back.iter().enumerate() {
            let want = truth[2 - k];
            let got = at[0];
            assert!(
                (got.x_cm - want.x_cm).abs() < 1e-9
                    && (got.y_cm - want.y_cm).abs() < 1e-9
                    && crate::pose::angle_diff(got.theta_rad, want.theta_rad).abs() < 1e-12,
                "scan {k}: {got:?} vs {want:?}"
            );
        }
        // A fourth push drops the oldest.
        w.push(&geometry, &[1.0, 2.0, 3.0]);
        assert_eq!(w.len(), 3);
        let back = w.carried_back(&[truth[3]]);
        assert!((back[1][0].x_cm - truth[2].x_cm).abs() < 1e-9);
        w.clear();
        assert_eq!(w.len(), 0);
    }
}
