//! The estimate step of a cloud that may hold several places at once
//! (`filter.estimate_radius_cm` > 0): the weighted mean of the heaviest
//! cluster, not of the whole set.
//!
//! Why: a filter that does not commit early (`filter.evidence_exponent` < 1)
//! keeps look-alike places alive for many scans, and the mean of two
//! corridors is in a wall. The multi-hypothesis component has its own answer
//! (the best hypothesis, [`crate::hypotheses`]); this is the cheap one for
//! the single cloud, O(N) per update and allocation-free:
//! 1. after each used scan, the particles' weights are summed over square
//!    bins of side `radius_cm` covering the map; the heaviest bin's weighted
//!    mean is the cluster's seed (lowest bin index on ties);
//! 2. the estimate takes [`MEAN_SHIFT_STEPS`] flat-kernel mean-shift steps
//!    from that seed (the weighted mean of the particles within `radius_cm`),
//!    and is [`crate::estimate::estimate`] of the particles within
//!    `radius_cm` of the result (`ess` is the whole set's).
//!
//! A converged cloud lies within the radius, so its estimate is the weighted
//! mean of all of it, as without this step. Sequential sums only: the same
//! result for any thread count.

use crate::estimate::{Estimate, estimate, estimate_where};
use crate::map::OccupancyGrid;
use crate::particles::{Particles, ParticlesView};

/// Mean-shift steps from the heaviest bin's mean.
const MEAN_SHIFT_STEPS: usize = 3;

/// The heaviest cluster's seed and the bins it is found with.
#[derive(Clone, Debug)]
pub(super) struct ModeFinder {
    radius_cm: f64,
    nx: usize,
    ny: usize,
    /// Weight per bin, then per bin `sum w x`, `sum w y` (3 per bin).
    sums: Vec<f64>,
    /// The last used scan's heaviest bin's weighted mean, cm; `None` after an
    /// initialisation (the whole set's mean is the estimate until a scan).
    seed: Option<(f64, f64)>,
}

impl ModeFinder {
    /// Bins over `grid` for `radius_cm`; 0 (or less) disables the step: the
    /// estimate is the whole set's.
    pub fn new(grid: &OccupancyGrid, radius_cm: f64) -> Self {
        let (nx, ny) = if radius_cm > 0.0 {
            let side = |cells: usize| {
                ((cells as f64 * grid.resolution_cm() / radius_cm).ceil() as usize).max(1)
            };
            (side(grid.width()), side(grid.height()))
        } else {
            (0, 0)
        };
        Self {
            radius_cm,
            nx,
            ny,
            sums: vec![0.0; 3 * nx * ny],
            seed: None,
        }
    }

    /// Forgets the seed (after an initialisation).
    pub fn reset(&mut self) {
        self.seed = None;
    }

    /// Finds the heaviest bin of the weighted set `p` and keeps its mean.
    pub fn observe(&mut self, p: &Particles) {
        if self.nx == 0 || p.len() == 0 {
            return;
        }
        self.sums.fill(0.0);
        let bin = |v: f64, n: usize| ((v / self.radius_cm).floor().max(0.0) as usize).min(n - 1);
        for i in 0..p.len() {
            let (x, y, w) = (p.x_cm[i], p.y_cm[i], p.weight[i]);
            if !(x.is_finite() && y.is_finite()) {
                continue;
            }
            let b = 3 * (bin(y, self.ny) * self.nx + bin(x, self.nx));
            self.sums[b] += w;
            self.sums[b + 1] += w * x;
            self.sums[b + 2] += w * y;
        }
        let mut best = 0;
        for b in (0..self.sums.len()).step_by(3) {
            if self.sums[b] > self.sums[best] {
                best = b;
            }
        }
        let w = self.sums[best];
        self.seed = (w > 0.0).then(|| (self.sums[best + 1] / w, self.sums[best + 2] / w));
    }

    /// The estimate of the heaviest cluster (see the module docs); the whole
    /// set's when the step is off or before the first used scan.
    pub fn estimate(&self, p: &ParticlesView<'_>) -> Estimate {
        let Some(mut c) = self.seed else {
            return estimate(p);
        };
        let r2 = self.radius_cm * self.radius_cm;
        let near = |c: (f64, f64), i: usize| {
            let (dx, dy) = (p.x_cm[i] - c.0, p.y_cm[i] - c.1);
            dx * dx + dy * dy <= r2
        };
        for step in 0..=MEAN_SHIFT_STEPS {
            let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
            for i in (0..p.len()).filter(|&i| near(c, i)) {
                sw += p.weight[i];
                sx += p.weight[i] * p.x_cm[i];
                sy += p.weight[i] * p.y_cm[i];
            }
            if sw <= 0.0 {
                // Nothing near the seed (the set moved or was replaced).
                return estimate(p);
            }
            if step == MEAN_SHIFT_STEPS {
                break;
            }
            c = (sx / sw, sy / sw);
        }
        estimate_where(p, |i| near(c, i))
    }
}
