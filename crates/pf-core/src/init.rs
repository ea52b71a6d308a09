//! Particle initialisation: uniform over free space, or Gaussian about a pose.

use crate::map::OccupancyGrid;
use crate::pose::{Pose2, normalize_angle};
use crate::rng::StandardNormal;
use crate::rng::{Purpose, StreamRng};
use rand::Rng;
use rayon::prelude::*;
use std::f64::consts::PI;

const CHUNK: usize = 512;

/// Fewest particles a rayon task of the cheap per-particle loops gets (the
/// motion model, the memoised beam model, the weight normalisation): a
/// smaller set runs on the calling thread. Chunk boundaries do not move, so
/// results are the same either way. A converged default run (KLD, 2,000
/// particles) otherwise handed two or four tasks of 10-50 us each to the
/// other thread per step, and on a busy machine waiting for that thread to
/// be scheduled made `--threads 2` slower than `--threads 1` (robotdata1,
/// defaults + Wean calibration: 1.23-1.67 s wall against 0.71-0.76 s at
/// load 3).
pub(crate) const MIN_PARTICLES_PER_TASK: usize = 4096;

/// Row-major indices of the free cells (known, occupancy `< free_threshold`).
pub fn free_cells(grid: &OccupancyGrid, free_threshold: f64) -> Vec<u32> {
    grid.occupancy()
        .iter()
        .enumerate()
        .filter(|(_, o)| **o >= 0.0 && f64::from(**o) < free_threshold)
        .map(|(i, _)| i as u32)
        .collect()
}

/// Fills the arrays with poses drawn uniformly over the free area (a free
/// cell uniformly, then a uniform point inside it) and headings uniform in
/// `[-pi, pi)`. Particle `i` uses stream `(seed, Init, step, i)`.
///
/// The particles are then ordered by cell (row-major), which does not change
/// the distribution but lets the first sensor update walk through the range
/// table in address order instead of jumping around 60 MB at random (the
/// bench's "uniform" kernel lines measure both orders). Later, low-variance
/// resampling keeps survivors in this order with their copies adjacent.
pub(crate) fn uniform_free(
    cells: &[u32],
    grid: &OccupancyGrid,
    seed: u64,
    step: u64,
    x: &mut [f64],
    y: &mut [f64],
    th: &mut [f64],
) {
    let (w, res) = (grid.width(), grid.resolution_cm());
    for_each_particle(x, y, th, |i, px, py, pt| {
        let mut rng = StreamRng::new(seed, Purpose::Init, step, i as u64);
        draw_free_pose(&mut rng, cells, w, res, px, py, pt);
    });
    sort_by_cell(grid, x, y, th);
}

/// One pose uniform over the free area: a free cell of `cells` (row-major
/// indices in a grid `width` cells wide, `res_cm` per cell) uniformly, a
/// uniform point inside it, a heading uniform in `[-pi, pi)`.
pub(crate) fn draw_free_pose(
    rng: &mut StreamRng,
    cells: &[u32],
    width: usize,
    res_cm: f64,
    x: &mut f64,
    y: &mut f64,
    th: &mut f64,
) {
    let c = cells[rng.random_range(0..cells.len())] as usize;
    *x = ((c % width) as f64 + rng.random::<f64>()) * res_cm;
    *y = ((c / width) as f64 + rng.random::<f64>()) * res_cm;
    *th = rng.random_range(-PI..PI);
}

/// Reorders particles by grid cell (ties by index: deterministic).
fn sort_by_cell(grid: &OccupancyGrid, x: &mut [f64], y: &mut [f64], th: &mut [f64]) {
    let res = grid.resolution_cm();
    let w = grid.width() as u64;
    let mut order: Vec<(u64, u32)> = (0..x.len())
        .map(|i| (((y[i] / res) as u64) * w + (x[i] / res) as u64, i as u32))
        .collect();
    order.sort_unstable();
    for a in [x, y, th] {
        let copy = a.to_vec();
        for (dst, &(_, i)) in a.iter_mut().zip(&order) {
            *dst = copy[i as usize];
        }
    }
}

/// Lower Cholesky factor of the symmetric part of `cov`. Pivots that are not
/// positive (or NaN) are taken as 0, so a singular or slightly indefinite
/// covariance gives a degenerate (not a failing) distribution.
pub fn cholesky3(cov: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut a = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let v = 0.5 * (cov[i][j] + cov[j][i]);
            a[i][j] = if v.is_finite() { v } else { 0.0 };
        }
    }
    let mut l = [[0.0; 3]; 3];
    for j in 0..3 {
        let d = a[j][j] - (0..j).map(|k| l[j][k] * l[j][k]).sum::<f64>();
        if d.is_nan() || d <= 0.0 {
            continue;
        }
        let ljj = d.sqrt();
        l[j][j] = ljj;
        for i in j + 1..3 {
            l[i][j] = (a[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>()) / ljj;
        }
    }
    l
}

/// Fills the arrays with `mean + L n`, `n` standard normal, `L` from
/// [`cholesky3`]. Particle `i` uses stream `(seed, Init, step, i)`.
pub(crate) fn gaussian(
    mean: Pose2,
    cov: [[f64; 3]; 3],
    seed: u64,
    step: u64,
    x: &mut [f64],
    y: &mut [f64],
    th: &mut [f64],
) {
    let l = cholesky3(cov);
    for_each_particle(x, y, th, |i, px, py, pt| {
        let mut rng = StreamRng::new(seed, Purpose::Init, step, i as u64);
        let n: [f64; 3] = [
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
        ];
        let d = |r: usize| l[r][0] * n[0] + l[r][1] * n[1] + l[r][2] * n[2];
        *px = mean.x_cm + d(0);
        *py = mean.y_cm + d(1);
        *pt = normalize_angle(mean.theta_rad + d(2));
    });
}

/// Runs `f(index, x, y, theta)` for every particle, in parallel chunks.
pub(crate) fn for_each_particle(
    x: &mut [f64],
    y: &mut [f64],
    th: &mut [f64],
    f: impl Fn(usize, &mut f64, &mut f64, &mut f64) + Sync,
) {
    x.par_chunks_mut(CHUNK)
        .zip(y.par_chunks_mut(CHUNK))
        .zip(th.par_chunks_mut(CHUNK))
        .enumerate()
        .with_min_len(MIN_PARTICLES_PER_TASK / CHUNK)
        .for_each(|(c, ((xs, ys), ts))| {
            for (j, ((px, py), pt)) in xs
                .iter_mut()
                .zip(ys.iter_mut())
                .zip(ts.iter_mut())
                .enumerate()
            {
                f(c * CHUNK + j, px, py, pt);
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_lands_in_free_cells_only() {
        // Left half free, right half occupied, one unknown column.
        let (w, h) = (20, 10);
        let occ: Vec<f32> = (0..w * h)
            .map(|i| {
                if i % w == 3 {
                    -1.0
                } else if i % w < 10 {
                    0.0
                } else {
                    1.0
                }
            })
            .collect();
        let g = OccupancyGrid::new(w, h, 10.0, occ).unwrap();
        let cells = free_cells(&g, 0.2);
        assert_eq!(cells.len(), 9 * h);
        let n = 5000;
        let (mut x, mut y, mut t) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        uniform_free(&cells, &g, 3, 0, &mut x, &mut y, &mut t);
        for i in 0..n {
            assert!(g.is_free(x[i], y[i], 0.2), "({}, {})", x[i], y[i]);
            assert!((-PI..PI).contains(&t[i]));
        }
        let mean_t = t.iter().sum::<f64>() / n as f64;
        assert!(mean_t.abs() < 0.1, "{mean_t}");
    }

    #[test]
    fn gaussian_moments() {
        let cov = [[400.0, 100.0, 0.0], [100.0, 100.0, 0.0], [0.0, 0.0, 0.04]];
        let n = 40_000;
        let (mut x, mut y, mut t) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        gaussian(
            Pose2::new(100.0, 200.0, 3.0),
            cov,
            5,
            1,
            &mut x,
            &mut y,
            &mut t,
        );
        let mx = x.iter().sum::<f64>() / n as f64;
        let my = y.iter().sum::<f64>() / n as f64;
        let cxy = x
            .iter()
            .zip(&y)
            .map(|(a, b)| (a - mx) * (b - my))
            .sum::<f64>()
            / n as f64;
        let cxx = x.iter().map(|a| (a - mx).powi(2)).sum::<f64>() / n as f64;
        assert!((mx - 100.0).abs() < 0.5 && (my - 200.0).abs() < 0.3);
        assert!(
            (cxx - 400.0).abs() < 15.0 && (cxy - 100.0).abs() < 6.0,
            "{cxx} {cxy}"
        );
        assert!(t.iter().all(|v| *v > -PI && *v <= PI));
    }

    #[test]
    fn cholesky_degenerate() {
        let l = cholesky3([[4.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -1.0]]);
        assert_eq!(l, [[2.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]);
        let l = cholesky3([[f64::NAN; 3]; 3]);
        assert_eq!(l, [[0.0; 3]; 3]);
    }
}
