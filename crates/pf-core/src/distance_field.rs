//! Exact Euclidean distance transform of a map's obstacle cells
//! (Felzenszwalb & Huttenlocher, "Distance Transforms of Sampled Functions",
//! Theory of Computing 8, 2012): for every cell, the squared distance, in
//! cells, from its centre to the centre of the nearest obstacle cell.
//!
//! The 2-D squared transform is separable: a 1-D transform along every row
//! (of the indicator "0 on an obstacle, infinite elsewhere") followed by a
//! 1-D transform along every column of that result. Each 1-D pass computes
//! the lower envelope of the parabolas `(q - p)^2 + f(p)` in O(n), so the
//! whole transform is O(cells). Squared distances between cell centres are
//! integers, and the parabola intersections are compared as exact rationals
//! in `i64`, so the result equals the brute-force minimum
//! ([`squared_distances_reference`]) exactly (proptested).
//!
//! **What counts as an obstacle**: a known cell whose P(occupied) is at least
//! `map.obstacle_threshold`, the threshold the beam model's ray casts stop
//! at. Unknown cells are **not** obstacles (as in AMCL's likelihood field: an
//! endpoint in unexplored space is scored by its distance to the nearest
//! mapped obstacle) unless [`DistanceField::build_with_unknown`] is asked to
//! count them (as the ray casts do; the likelihood field's default,
//! `sensor.lf_unknown_is_obstacle`), and nothing outside the grid is an obstacle; the
//! likelihood field decides what an endpoint off the map scores
//! ([`crate::sensor::likelihood_field`]).
//!
//! **Inside obstacles**: a second transform of the *open* cells ([`open_mask`]:
//! known and below the threshold) gives every obstacle cell its depth, the
//! distance to the nearest open cell ([`DistanceField::inside_squared_cells`]),
//! so that the likelihood field can score an endpoint by its distance to the
//! nearest obstacle *surface* from either side (`sensor.lf_surface_distance`).
//! A third, of the free cells, gives every cell its distance to free space
//! ([`DistanceField::free_squared_cells`]; the field's free-space points).
//!
//! **The grid's edge**: [`squared_distances`] counts nothing outside the grid
//! as an obstacle; [`squared_distances_beyond`] with [`Beyond::Blocked`] counts
//! the ring of cells just outside it as obstacles (the simulator's clearance:
//! the robot may not leave the map). One transform serves both.
//!
//! Speed (`cargo bench -p pf-core --bench filter -- sensor_models`,
//! "distance transform"): 12-18 ms on the 800 x 800 Wean map (a loaded 2-core
//! Xeon VM, RESULTS.md), so it is computed when the sensor model is built and
//! not cached (the range table takes seconds and is).

use crate::map::OccupancyGrid;

/// "No obstacle anywhere" (the map has no obstacle cell).
pub const NO_OBSTACLE: u32 = u32::MAX;

/// Squared distances, in cells, from every cell's centre to the nearest
/// obstacle cell's centre.
#[derive(Clone, Debug, PartialEq)]
pub struct DistanceField {
    width: usize,
    height: usize,
    resolution_cm: f64,
    squared_cells: Vec<u32>,
    inside_squared_cells: Vec<u32>,
    free_squared_cells: Vec<u32>,
}

impl DistanceField {
    /// The transforms of `grid`'s obstacle cells (known, P(occupied) at least
    /// `obstacle_threshold`), open cells (known, below it) and free cells
    /// (known, below `free_threshold`).
    pub fn build(grid: &OccupancyGrid, obstacle_threshold: f64, free_threshold: f64) -> Self {
        Self::build_with_unknown(grid, obstacle_threshold, free_threshold, false)
    }

    /// [`build`](Self::build), with the unknown cells counted as obstacles
    /// too when `unknown_is_obstacle` ([`obstacle_mask_with_unknown`]; the
    /// likelihood field's `sensor.lf_unknown_is_obstacle`). The open and free
    /// transforms do not change: unknown cells are never open.
    pub fn build_with_unknown(
        grid: &OccupancyGrid,
        obstacle_threshold: f64,
        free_threshold: f64,
        unknown_is_obstacle: bool,
    ) -> Self {
        let (w, h) = (grid.width(), grid.height());
        let obstacles = obstacle_mask_with_unknown(grid, obstacle_threshold, unknown_is_obstacle);
        let squared_cells = squared_distances(w, h, &obstacles);
        let inside_squared_cells = squared_distances(w, h, &open_mask(grid, obstacle_threshold));
        let free_squared_cells = squared_distances(w, h, &open_mask(grid, free_threshold));
        Self {
            width: w,
            height: h,
            resolution_cm: grid.resolution_cm(),
            squared_cells,
            inside_squared_cells,
            free_squared_cells,
        }
    }

    /// Number of cells along x.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Number of cells along y.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Cell edge length, cm.
    pub fn resolution_cm(&self) -> f64 {
        self.resolution_cm
    }

    /// Every cell's squared distance in cells, row-major (`iy * width + ix`);
    /// [`NO_OBSTACLE`] when the map has no obstacle.
    pub fn squared_cells(&self) -> &[u32] {
        &self.squared_cells
    }

    /// The transform of the open cells ([`open_mask`]), row-major: 0 on an
    /// open cell, and on an obstacle cell the squared distance in cells to
    /// the nearest open cell's centre, i.e. how deep inside an obstacle
    /// region the cell lies; [`NO_OBSTACLE`] when the map has no open cell.
    pub fn inside_squared_cells(&self) -> &[u32] {
        &self.inside_squared_cells
    }

    /// The transform of the free cells (known, P(occupied) below
    /// `free_threshold`), row-major: 0 on a free cell, else the squared
    /// distance in cells to the nearest free cell's centre; [`NO_OBSTACLE`]
    /// when the map has no free cell. The likelihood field's free-space
    /// points read it (`sensor.lf_free_back_cm`, `sensor.lf_free_fraction`).
    pub fn free_squared_cells(&self) -> &[u32] {
        &self.free_squared_cells
    }

    /// Distance from cell `(ix, iy)`'s centre to the nearest obstacle
    /// cell's centre, cm (infinite without obstacles). `None` off the grid.
    pub fn distance_cm(&self, ix: usize, iy: usize) -> Option<f64> {
        if ix >= self.width || iy >= self.height {
            return None;
        }
        Some(match self.squared_cells[iy * self.width + ix] {
            NO_OBSTACLE => f64::INFINITY,
            d2 => f64::from(d2).sqrt() * self.resolution_cm,
        })
    }
}

/// `true` for the obstacle cells of `grid`, row-major: known and at or above
/// `obstacle_threshold` (unknown cells are not obstacles).
pub fn obstacle_mask(grid: &OccupancyGrid, obstacle_threshold: f64) -> Vec<bool> {
    obstacle_mask_with_unknown(grid, obstacle_threshold, false)
}

/// [`obstacle_mask`], with the unknown cells as obstacles too when
/// `unknown_is_obstacle`: then the mask is exactly the cells a ray cast stops
/// in ([`OccupancyGrid::is_cell_blocking`]).
pub fn obstacle_mask_with_unknown(
    grid: &OccupancyGrid,
    obstacle_threshold: f64,
    unknown_is_obstacle: bool,
) -> Vec<bool> {
    grid.occupancy()
        .iter()
        .map(|&o| {
            if o < 0.0 {
                unknown_is_obstacle
            } else {
                f64::from(o) >= obstacle_threshold
            }
        })
        .collect()
}

/// `true` for the cells of `grid` that are known and below `threshold`,
/// row-major: with `map.obstacle_threshold` the open cells (free or grey),
/// with `map.free_threshold` the free ones. Unknown cells are neither
/// obstacles nor open: a laser sees an obstacle's surface only from open
/// space.
pub fn open_mask(grid: &OccupancyGrid, threshold: f64) -> Vec<bool> {
    grid.occupancy()
        .iter()
        .map(|&o| o >= 0.0 && f64::from(o) < threshold)
        .collect()
}

/// What the transform takes the cells beyond the grid's edge to be.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Beyond {
    /// Nothing outside the grid is an obstacle (the likelihood field's view).
    Free,
    /// The ring of cells just outside the grid is an obstacle (a robot may not
    /// leave the map: the simulator's clearance).
    Blocked,
}

/// The exact squared EDT of a `width x height` row-major obstacle mask
/// (Felzenszwalb & Huttenlocher): squared distances in cells, [`NO_OBSTACLE`]
/// everywhere when there is no obstacle. Nothing outside the grid is an
/// obstacle ([`squared_distances_beyond`] with [`Beyond::Free`]).
pub fn squared_distances(width: usize, height: usize, obstacle: &[bool]) -> Vec<u32> {
    squared_distances_beyond(width, height, obstacle, Beyond::Free)
}

/// The exact squared EDT of a `width x height` row-major obstacle mask, with
/// the cells beyond the grid's edge as `beyond` says: with
/// [`Beyond::Blocked`] each 1-D pass gets an obstacle sample just before and
/// just after its row or column, which is the ring of cells around the grid
/// (its corners never matter: a side cell is always nearer).
pub fn squared_distances_beyond(
    width: usize,
    height: usize,
    obstacle: &[bool],
    beyond: Beyond,
) -> Vec<u32> {
    assert_eq!(obstacle.len(), width * height, "mask size");
    let pad = usize::from(beyond == Beyond::Blocked);
    let n = width.max(height) + 2 * pad;
    let mut scratch = Envelope::with_capacity(n);
    let mut f = vec![0u64; n];
    let mut d = vec![0u64; n];
    // Rows: the 1-D transform of the 0 / infinity indicator (the padding
    // samples, if any, stay 0: obstacles).
    let mut rows = vec![INF; width * height];
    for y in 0..height {
        for x in 0..width {
            f[x + pad] = if obstacle[y * width + x] { 0 } else { INF };
        }
        let m = width + 2 * pad;
        scratch.transform(&f[..m], &mut d[..m]);
        rows[y * width..(y + 1) * width].copy_from_slice(&d[pad..width + pad]);
    }
    // Columns of the row result.
    let mut out = vec![NO_OBSTACLE; width * height];
    for x in 0..width {
        f[..pad].fill(0);
        for y in 0..height {
            f[y + pad] = rows[y * width + x];
        }
        f[height + pad..height + 2 * pad].fill(0);
        let m = height + 2 * pad;
        scratch.transform(&f[..m], &mut d[..m]);
        let d = &d[pad..height + pad];
        for y in 0..height {
            // Only grids over 46,340 cells a side can exceed u32; saturate.
            out[y * width + x] = if d[y] == INF {
                NO_OBSTACLE
            } else {
                u32::try_from(d[y]).unwrap_or(NO_OBSTACLE - 1)
            };
        }
    }
    out
}

/// Brute force: for each cell the minimum of `dx^2 + dy^2` over all obstacle
/// cells. O(cells x obstacles); for tests.
pub fn squared_distances_reference(width: usize, height: usize, obstacle: &[bool]) -> Vec<u32> {
    squared_distances_reference_beyond(width, height, obstacle, Beyond::Free)
}

/// Brute force of [`squared_distances_beyond`]: the obstacle cells, plus with
/// [`Beyond::Blocked`] the whole ring of cells around the grid. For tests.
pub fn squared_distances_reference_beyond(
    width: usize,
    height: usize,
    obstacle: &[bool],
    beyond: Beyond,
) -> Vec<u32> {
    let (w, h) = (width as i64, height as i64);
    let mut obstacles: Vec<(i64, i64)> = (0..width * height)
        .filter(|&i| obstacle[i])
        .map(|i| ((i % width) as i64, (i / width) as i64))
        .collect();
    if beyond == Beyond::Blocked {
        for x in -1..=w {
            obstacles.extend([(x, -1), (x, h)]);
        }
        for y in 0..h {
            obstacles.extend([(-1, y), (w, y)]);
        }
    }
    (0..width * height)
        .map(|i| {
            let (x, y) = ((i % width) as i64, (i / width) as i64);
            obstacles
                .iter()
                .map(|&(ox, oy)| ((x - ox).pow(2) + (y - oy).pow(2)) as u32)
                .min()
                .unwrap_or(NO_OBSTACLE)
        })
        .collect()
}

/// Infinity of the 1-D passes (never used in arithmetic).
const INF: u64 = u64::MAX;

/// Buffers of the 1-D lower-envelope computation.
struct Envelope {
    /// Sample positions of the parabolas in the envelope.
    v: Vec<usize>,
    /// Left boundary of parabola `k`'s interval as a rational `num / den`
    /// (`den > 0`); `None` is minus infinity.
    z: Vec<Option<(i64, i64)>>,
}

impl Envelope {
    fn with_capacity(n: usize) -> Self {
        Self {
            v: Vec::with_capacity(n),
            z: Vec::with_capacity(n + 1),
        }
    }

    /// `d[q] = min_p (q - p)^2 + f[p]` over the finite `f[p]` (INF if none).
    fn transform(&mut self, f: &[u64], d: &mut [u64]) {
        self.v.clear();
        self.z.clear();
        let height = |p: usize| f[p] as i64 + (p * p) as i64;
        for (q, &fq) in f.iter().enumerate() {
            if fq == INF {
                continue;
            }
            // Intersection of parabola q with the envelope's last one:
            // s = ((f[q] + q^2) - (f[p] + p^2)) / (2q - 2p), q > p.
            loop {
                let Some(&p) = self.v.last() else {
                    self.v.push(q);
                    self.z.push(None);
                    break;
                };
                let s = (height(q) - height(p), 2 * (q as i64 - p as i64));
                let left = self.z.last().copied().flatten();
                if left.is_some_and(|zk| rational_le(s, zk)) {
                    // Parabola p is nowhere lowest: drop it.
                    self.v.pop();
                    self.z.pop();
                } else {
                    self.v.push(q);
                    self.z.push(Some(s));
                    break;
                }
            }
        }
        if self.v.is_empty() {
            d.fill(INF);
            return;
        }
        let mut k = 0;
        for (q, out) in d.iter_mut().enumerate() {
            // Advance while the next parabola's interval starts at or before q.
            while k + 1 < self.v.len()
                && self.z[k + 1].is_some_and(|zk| rational_le(zk, (q as i64, 1)))
            {
                k += 1;
            }
            let p = self.v[k];
            let dq = q.abs_diff(p) as u64;
            *out = dq * dq + f[p];
        }
    }
}

/// `a <= b` for rationals `num / den` with positive denominators.
fn rational_le(a: (i64, i64), b: (i64, i64)) -> bool {
    i128::from(a.0) * i128::from(b.1) <= i128::from(b.0) * i128::from(a.1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn hand_made_map() {
        // 5 x 3 with one obstacle at (1, 1) and an unknown cell at (4, 0).
        let mut occ = vec![0.0f32; 15];
        occ[6] = 1.0;
        occ[4] = -1.0;
        let g = OccupancyGrid::new(5, 3, 10.0, occ).unwrap();
        let df = DistanceField::build(&g, 0.5, 0.2);
        #[rustfmt::skip]
        let want = [
            2, 1, 2, 5, 10,
            1, 0, 1, 4, 9,
            2, 1, 2, 5, 10,
        ];
        assert_eq!(df.squared_cells(), &want, "unknown is not an obstacle");
        // Only the obstacle is inside; the unknown cell is not open either.
        #[rustfmt::skip]
        let inside = [
            0, 0, 0, 0, 1,
            0, 1, 0, 0, 0,
            0, 0, 0, 0, 0,
        ];
        assert_eq!(df.inside_squared_cells(), &inside);
        // Free: all but the obstacle and the unknown cell.
        assert_eq!(df.free_squared_cells(), &inside);
        assert_eq!(df.distance_cm(3, 1), Some(20.0));
        assert_eq!(df.distance_cm(5, 0), None);
        let empty = OccupancyGrid::new(2, 2, 10.0, vec![0.4; 4]).unwrap();
        let df = DistanceField::build(&empty, 0.5, 0.2);
        assert!(df.squared_cells().iter().all(|&d| d == NO_OBSTACLE));
        assert_eq!(df.distance_cm(0, 0), Some(f64::INFINITY));
    }

    #[test]
    fn unknown_cells_can_count_as_obstacles_like_the_ray_casts() {
        // 5 x 1: unknown at 0, open cells 1-3, an obstacle at 4.
        let g = OccupancyGrid::new(5, 1, 10.0, vec![-1.0, 0.0, 0.3, 0.0, 0.9]).unwrap();
        let df = DistanceField::build_with_unknown(&g, 0.5, 0.2, true);
        assert_eq!(df.squared_cells(), &[0, 1, 4, 1, 0]);
        // The unknown cell is 1 cell from the open cell 1; open and free as before.
        assert_eq!(df.inside_squared_cells(), &[1, 0, 0, 0, 1]);
        assert_eq!(df.free_squared_cells(), &[1, 0, 1, 0, 1]);
        let mask = obstacle_mask_with_unknown(&g, 0.5, true);
        let blocking: Vec<bool> = (0..5).map(|x| g.is_cell_blocking(x, 0, 0.5)).collect();
        assert_eq!(mask, blocking);
        let plain = DistanceField::build(&g, 0.5, 0.2);
        assert_eq!(plain.squared_cells(), &[16, 9, 4, 1, 0]);
    }

    #[test]
    fn threshold_is_inclusive_like_the_ray_casts() {
        let g = OccupancyGrid::new(2, 1, 10.0, vec![0.5, 0.49]).unwrap();
        let df = DistanceField::build(&g, 0.5, 0.2);
        assert_eq!(df.squared_cells(), &[0, 1]);
        assert_eq!(df.inside_squared_cells(), &[1, 0]);
        assert_eq!(df.free_squared_cells(), &[NO_OBSTACLE, NO_OBSTACLE]);
    }

    proptest! {
        #[test]
        fn matches_brute_force_exactly(
            (w, h, mask) in (1usize..40, 1usize..40).prop_flat_map(|(w, h)| {
                (Just(w), Just(h), prop::collection::vec(prop::bool::weighted(0.08), w * h))
            }),
        ) {
            prop_assert_eq!(
                squared_distances(w, h, &mask),
                squared_distances_reference(w, h, &mask)
            );
        }

        #[test]
        fn a_blocked_edge_matches_brute_force_exactly(
            (w, h, mask) in (1usize..30, 1usize..30).prop_flat_map(|(w, h)| {
                (Just(w), Just(h), prop::collection::vec(prop::bool::weighted(0.05), w * h))
            }),
        ) {
            prop_assert_eq!(
                squared_distances_beyond(w, h, &mask, Beyond::Blocked),
                squared_distances_reference_beyond(w, h, &mask, Beyond::Blocked)
            );
        }

        #[test]
        fn matches_brute_force_with_few_obstacles(
            (w, h, cells) in (1usize..60, 1usize..60).prop_flat_map(|(w, h)| {
                (Just(w), Just(h), prop::collection::vec(0..w * h, 0..4))
            }),
        ) {
            let mut mask = vec![false; w * h];
            for c in cells {
                mask[c] = true;
            }
            prop_assert_eq!(
                squared_distances(w, h, &mask),
                squared_distances_reference(w, h, &mask)
            );
        }
    }
}
