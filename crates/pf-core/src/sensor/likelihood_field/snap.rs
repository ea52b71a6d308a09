//! The snapped likelihood field (`sensor.lf_heading_bins` = `N` > 0): each
//! particle is scored with its laser at the centre of the laser's cell and
//! its heading at the nearest of `N` bins, as the beam model's range table
//! scores it (Table 6.1 over a table of cells x 1-degree bins).
//!
//! ```text
//! b      = round(theta N / 2 pi) mod N,        phi_b = 2 pi b / N
//! (cx, cy) = cell of (x + offset cos phi_b, y + offset sin phi_b)
//! endpoint k's cell = (cx + dx_k(b), cy + dy_k(b)),
//! dx_k(b) = floor(1/2 + f_k cos phi_b - l_k sin phi_b),  dy_k(b) = floor(1/2 + f_k sin phi_b + l_k cos phi_b)
//! ```
//!
//! with `(f_k, l_k)` the point's place in the laser frame in cells (ahead,
//! left; [`FieldScanLikelihood`]'s per-scan vectors), likewise for the
//! free-space points. A laser cell off the map scores
//! [`FieldScanLikelihood::outside_log_likelihood`], as a laser outside the
//! beam model's table does.
//!
//! **Why** (`cargo bench -p pf-core --bench filter -- sensor_models`,
//! RESULTS.md): the score is now a function of `(cell, bin)`, so
//! 1. particles sharing a `(cell, bin)` share one evaluation: every chunk of
//!    [`MEMO_CHUNK`] particles keeps the last sum of each key in a
//!    direct-mapped memo of [`MEMO_SLOTS`] (the beam model's scheme,
//!    `sensor/fast.rs`); a converged cloud holds a few dozen keys;
//! 2. a miss costs no trigonometry nor floating-point cell arithmetic: per
//!    scan the whole-cell offsets `(dx_k, dy_k)` of every point are computed
//!    once for each bin the particles use (`Offsets`), and a miss adds them
//!    to `(cx, cy)`, bounds-checks in integers and gathers the cells
//!    (eight points per AVX2 instruction, `avx2.rs`).
//!
//! The values are the same bits whichever path computes them (memo hit,
//! table, [`FieldScanLikelihood::log_likelihood`]'s direct loop, AVX2 or
//! portable; tested), and each depends only on its particle, so the result
//! does not depend on the thread count. The reference
//! ([`FieldScanLikelihood::reference`]) computes the same snapped geometry
//! with `f64::floor` and the distance transform with `exp`/`ln` per point.

use super::cells::{Dims, QuantisedGrid};
use super::{FieldScanLikelihood, floor_small};
use rayon::prelude::*;
use std::f64::consts::TAU;
use std::sync::{Mutex, PoisonError};

/// Particles per rayon task of the memoised evaluation.
const MEMO_CHUNK: usize = 1024;
/// Slots of its memo (a power of two; 8 KB on the stack).
const MEMO_SLOTS: usize = 512;

/// The memo slot of a `(cell, bin)` key: Fibonacci hashing, so that the
/// keys of neighbouring cells and bins spread over the slots.
#[inline]
fn memo_slot(key: u64) -> usize {
    (key.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> (64 - MEMO_SLOTS.trailing_zeros())) as usize
}

/// Per scan: each bin's whole-cell offsets of every point (the endpoints,
/// then the free-space points), computed for the bins particles use.
#[derive(Clone, Debug, Default)]
struct Offsets {
    /// Points per bin.
    points: usize,
    /// `dx`, `dy` of bin `b`'s point `k` at `b * points + k`.
    dx: Vec<i32>,
    dy: Vec<i32>,
    /// The bin's offsets are computed for this scan.
    ready: Vec<bool>,
    /// Bins a batch needs (scratch).
    needed: Vec<bool>,
}

/// The snapping: the bins' headings and the per-scan offset tables.
#[derive(Debug)]
pub(super) struct Snap {
    bins: usize,
    /// `(sin, cos)` of each bin's heading `2 pi b / bins`.
    dir: Vec<(f64, f64)>,
    /// Behind a mutex because the filter scores through `&self`: a batch
    /// fills the bins it needs first, then reads the tables from every
    /// thread. Locked once per batch.
    offsets: Mutex<Offsets>,
}

impl Clone for Snap {
    fn clone(&self) -> Self {
        let offsets = self.offsets.lock().unwrap_or_else(PoisonError::into_inner);
        Self {
            bins: self.bins,
            dir: self.dir.clone(),
            offsets: Mutex::new(offsets.clone()),
        }
    }
}

impl Snap {
    /// `bins` heading bins (> 0).
    pub(super) fn new(bins: usize) -> Self {
        Self {
            bins,
            dir: (0..bins)
                .map(|b| (TAU * b as f64 / bins as f64).sin_cos())
                .collect(),
            offsets: Mutex::new(Offsets {
                ready: vec![false; bins],
                needed: vec![false; bins],
                ..Offsets::default()
            }),
        }
    }

    /// Number of heading bins.
    pub(super) fn bins(&self) -> usize {
        self.bins
    }

    /// A new scan of `points` points: every bin's offsets are stale. Does not
    /// allocate after the first scan of a size.
    pub(super) fn reset(&mut self, points: usize) {
        let o = self
            .offsets
            .get_mut()
            .unwrap_or_else(PoisonError::into_inner);
        o.points = points;
        o.dx.resize(self.bins * points, 0);
        o.dy.resize(self.bins * points, 0);
        o.ready.fill(false);
    }
}

/// Row-major index of cell `(x, y)` on a `width x height` grid, or the
/// sentinel `width * height` off it.
#[inline(always)]
fn snapped_index(width: usize, height: usize, x: i32, y: i32) -> usize {
    if (x as u32 as usize) < width && (y as u32 as usize) < height {
        y as usize * width + x as usize
    } else {
        width * height
    }
}

/// The sum of the codes of the cells `(cx + dx_k, cy + dy_k)`, the off-map
/// code off the grid (the portable loop; the AVX2 kernel gives the same
/// integer).
pub(super) fn sum_offsets_portable(
    grid: &QuantisedGrid,
    dims: Dims,
    (cx, cy): (i32, i32),
    dx: &[i32],
    dy: &[i32],
) -> u64 {
    let (w, h) = (dims.width, dims.height);
    dx.iter()
        .zip(dy)
        .map(|(&a, &b)| {
            let i = snapped_index(w, h, cx.wrapping_add(a), cy.wrapping_add(b));
            u64::from(grid.code(i))
        })
        .sum()
}

impl FieldScanLikelihood {
    /// The snapped laser cell and heading bin of a robot pose, `None` if
    /// the laser cell is off the map.
    #[inline(always)]
    fn snap_key(
        &self,
        snap: &Snap,
        x_cm: f64,
        y_cm: f64,
        theta_rad: f64,
    ) -> Option<(i32, i32, usize)> {
        let bins = snap.bins as f64;
        let t = floor_small(theta_rad * (bins / TAU) + 0.5);
        // Saturating casts: NaN gives bin 0 (and a NaN position below gives
        // `None`), a huge heading some bin.
        let b = (t as i64).rem_euclid(snap.bins as i64) as usize;
        let (s, c) = snap.dir[b];
        let k = self.inv_resolution;
        let fx = floor_small((x_cm + self.laser_offset_cm * c) * k);
        let fy = floor_small((y_cm + self.laser_offset_cm * s) * k);
        let inside =
            (fx >= 0.0) & (fx < self.width as f64) & (fy >= 0.0) & (fy < self.height as f64);
        inside.then_some((fx as i32, fy as i32, b))
    }

    /// The whole-cell offset of a point `(f, l)` (laser frame, cells) for a
    /// bin of heading `(s, c)`.
    #[inline(always)]
    fn snapped_offset((s, c): (f64, f64), f: f64, l: f64) -> (i32, i32) {
        (
            floor_small(0.5 + (f * c - l * s)) as i32,
            floor_small(0.5 + (f * s + l * c)) as i32,
        )
    }

    /// The snapped score of laser cell `(cx, cy)` and bin `b`, each point's
    /// offset computed on the spot (one pose: no tables needed).
    fn snapped_direct(&self, snap: &Snap, cx: i32, cy: i32, b: usize) -> f64 {
        let dir = snap.dir[b];
        let (w, h) = (self.width, self.height);
        let part = |grid: &QuantisedGrid, forward: &[f64], left: &[f64]| {
            let codes = forward
                .iter()
                .zip(left)
                .map(|(&f, &l)| {
                    let (dx, dy) = Self::snapped_offset(dir, f, l);
                    let i = snapped_index(w, h, cx.wrapping_add(dx), cy.wrapping_add(dy));
                    u64::from(grid.code(i))
                })
                .sum();
            grid.total(forward.len(), codes)
        };
        let ends = part(&self.field.cells, &self.forward, &self.left);
        if self.free_forward.is_empty() {
            return ends;
        }
        ends + part(&self.field.free_cells, &self.free_forward, &self.free_left)
    }

    /// The same from the bin's offset table `(dx, dy)` (endpoints first).
    fn snapped_table(&self, cx: i32, cy: i32, dx: &[i32], dy: &[i32]) -> f64 {
        let n = self.forward.len();
        let ends = self.sum_offsets(&self.field.cells, cx, cy, &dx[..n], &dy[..n]);
        if self.free_forward.is_empty() {
            return ends;
        }
        ends + self.sum_offsets(&self.field.free_cells, cx, cy, &dx[n..], &dy[n..])
    }

    /// `sum_k ln p(cell (cx + dx_k, cy + dy_k))` over `grid`: the codes'
    /// sum by the AVX2 kernel where it runs, else the portable loop (the
    /// same integer).
    #[inline(always)]
    fn sum_offsets(&self, grid: &QuantisedGrid, cx: i32, cy: i32, dx: &[i32], dy: &[i32]) -> f64 {
        let dims = self.dims();
        #[cfg(target_arch = "x86_64")]
        let sum = super::avx2::sum_offsets(grid, dims, (cx, cy), dx, dy, self.avx2);
        #[cfg(not(target_arch = "x86_64"))]
        let sum = None;
        let sum = sum.unwrap_or_else(|| sum_offsets_portable(grid, dims, (cx, cy), dx, dy));
        grid.total(dx.len(), sum)
    }

    /// The snapped log-likelihood of one robot pose.
    pub(super) fn snapped_log_likelihood(
        &self,
        snap: &Snap,
        x_cm: f64,
        y_cm: f64,
        theta_rad: f64,
    ) -> f64 {
        match self.snap_key(snap, x_cm, y_cm, theta_rad) {
            Some((cx, cy, b)) => self.snapped_direct(snap, cx, cy, b),
            None => self.outside_total,
        }
    }

    /// Log-likelihoods of all poses, memoised by `(cell, bin)`; a pose
    /// `blocked(x, y)` accepts scores [`outside_log_likelihood`](Self::outside_log_likelihood).
    pub(super) fn evaluate_snapped(
        &self,
        snap: &Snap,
        blocked: &(impl Fn(f64, f64) -> bool + Sync),
        x_cm: &[f64],
        y_cm: &[f64],
        theta_rad: &[f64],
        out: &mut [f64],
    ) {
        let mut guard = snap.offsets.lock().unwrap_or_else(PoisonError::into_inner);
        let o = &mut *guard;
        // The bins this batch uses that this scan has not computed yet.
        o.needed.fill(false);
        let mut any = false;
        for ((&x, &y), &t) in x_cm.iter().zip(y_cm).zip(theta_rad) {
            if let Some((_, _, b)) = self.snap_key(snap, x, y, t) {
                if !o.ready[b] {
                    o.needed[b] = true;
                    any = true;
                }
            }
        }
        let points = o.points;
        if any && points > 0 {
            let (needed, dir) = (&o.needed, &snap.dir);
            let (ends, free) = (
                (&self.forward, &self.left),
                (&self.free_forward, &self.free_left),
            );
            o.dx.par_chunks_mut(points)
                .zip(o.dy.par_chunks_mut(points))
                .enumerate()
                .filter(|(b, _)| needed[*b])
                .for_each(|(b, (dx, dy))| {
                    let pts = ends.0.iter().zip(ends.1).chain(free.0.iter().zip(free.1));
                    for ((dx, dy), (&f, &l)) in dx.iter_mut().zip(dy.iter_mut()).zip(pts) {
                        (*dx, *dy) = Self::snapped_offset(dir[b], f, l);
                    }
                });
            for (ready, &needed) in o.ready.iter_mut().zip(&o.needed) {
                *ready |= needed;
            }
        }
        let o = &*o;
        let (width, bins) = (self.width as u64, snap.bins as u64);
        let outside = self.outside_total;
        out.par_chunks_mut(MEMO_CHUNK)
            .enumerate()
            .for_each(|(c, out)| {
                let mut memo = [(u64::MAX, 0.0f64); MEMO_SLOTS];
                for (j, v) in out.iter_mut().enumerate() {
                    let i = c * MEMO_CHUNK + j;
                    let (x, y) = (x_cm[i], y_cm[i]);
                    *v = match self.snap_key(snap, x, y, theta_rad[i]) {
                        Some((cx, cy, b)) if !blocked(x, y) => {
                            let key = (cy as u64 * width + cx as u64) * bins + b as u64;
                            let slot = &mut memo[memo_slot(key)];
                            if slot.0 != key {
                                let r = b * points..(b + 1) * points;
                                let sum = self.snapped_table(cx, cy, &o.dx[r.clone()], &o.dy[r]);
                                *slot = (key, sum);
                            }
                            slot.1
                        }
                        _ => outside,
                    };
                }
            });
    }

    /// The reference of the snapped model for one robot pose: the bin and
    /// cell by `f64::floor`, each used beam's points recomputed from its
    /// reading and angle, and `ln p` from the distance transform.
    pub(super) fn snapped_reference(&self, snap: &Snap, robot: crate::pose::Pose2) -> f64 {
        let bins = snap.bins as f64;
        let b = ((robot.theta_rad * (bins / TAU) + 0.5).floor() as i64).rem_euclid(snap.bins as i64)
            as usize;
        let (s, c) = snap.dir[b];
        let k = self.inv_resolution;
        let lx = ((robot.x_cm + self.laser_offset_cm * c) * k).floor();
        let ly = ((robot.y_cm + self.laser_offset_cm * s) * k).floor();
        if !(lx >= 0.0 && ly >= 0.0 && lx < self.width as f64 && ly < self.height as f64) {
            return self.outside_total;
        }
        let (cx, cy) = (lx as i64, ly as i64);
        let cell = |f: f64, l: f64| {
            let x = cx + (0.5 + (f * c - l * s)).floor() as i64;
            let y = cy + (0.5 + (f * s + l * c)).floor() as i64;
            (x >= 0 && y >= 0 && x < self.width as i64 && y < self.height as i64)
                .then(|| y as usize * self.width + x as usize)
        };
        let (mut sum, mut free) = (0.0, 0.0);
        for i in (0..self.ranges.len()).step_by(self.subsample) {
            let Some(z) = self.used_reading(i) else {
                continue;
            };
            let (sa, ca) = self.geometry.beam_angle_rad(i).sin_cos();
            sum += self
                .field
                .reference_cell_log_p(cell(z * k * ca, z * k * sa));
            for r in self.field.model.free_points(z).into_iter().flatten() {
                free += self
                    .field
                    .reference_cell_free_log_p(cell(r * k * ca, r * k * sa));
            }
        }
        sum + free
    }
}
