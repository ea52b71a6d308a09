//! Precomputed expected ranges: `(cell, heading bin) -> range in cm (u16)`.
//!
//! The sensor model never ray-casts per particle: it looks up the range the
//! map predicts from the **laser** position. Entry `(c, k)` is
//! [`crate::cast_ray`] from the centre of cell `c` along heading
//! `k * 360 deg / heading_bins`, rounded to whole cm and clipped to the
//! maximum range (so entries are exact integers in `0..=max_range_cm`).
//!
//! **Which cells.** Only cells a laser can occupy: the free cells
//! (known, P(occupied) `< free_threshold`) dilated by `margin_cm` (square,
//! rounded up to whole cells). The default margin is the laser offset
//! (25 cm) plus 20 cm, so a robot anywhere in free space, or up to 20 cm
//! outside it, has its laser cell in the table. On the Wean map that is
//! about 70,000 of the 640,000 cells (50 MB at 360 bins) instead of the
//! 174,000 known cells (125 MB). A lookup outside the table returns `None`;
//! the sensor model then gives the particle a very low weight.
//!
//! **Layout.** `cell_row[iy * width + ix]` is a row number or `NO_ROW`; row
//! `r` is `ranges[r * bins .. (r + 1) * bins]`, all headings of one cell
//! contiguous, so one particle's beams read one 720-byte row.
//!
//! **Cache.** [`RangeTable::to_bytes`] / [`RangeTable::from_bytes`] (format in
//! `range_table/codec.rs`): a header with magic, version, the
//! [`RangeTable::cache_key`] (SHA-256 of the map content and this config) and
//! a SHA-256 checksum, so a stale or damaged file is rejected and rebuilt.

mod codec;

use crate::map::OccupancyGrid;
use crate::params::Params;
use crate::raycast::BlockMask;
use rayon::prelude::*;
use sha2::{Digest, Sha256};
use std::f64::consts::TAU;
use std::sync::Arc;

/// Row number meaning "cell not in the table".
pub(crate) const NO_ROW: u32 = u32::MAX;

/// What a range table depends on, besides the map.
#[derive(Clone, Debug, PartialEq)]
pub struct RangeTableConfig {
    /// Heading bins over 360 degrees (`map.heading_bins`).
    pub heading_bins: usize,
    /// Ranges are clipped here, cm (`sensor.max_range_cm`).
    pub max_range_cm: f64,
    /// Ray-casting obstacle threshold (`map.obstacle_threshold`).
    pub obstacle_threshold: f64,
    /// Free-space threshold defining the covered cells (`map.free_threshold`).
    pub free_threshold: f64,
    /// Dilation of the free cells, cm (`sensor.laser_offset_cm.abs() + map.table_margin_cm`).
    pub margin_cm: f64,
    /// Obstacle thinning applied to the map before casting (`map.erode_cm`).
    pub erode_cm: f64,
}

impl RangeTableConfig {
    /// The configuration the filter expects for these parameters.
    pub fn from_params(params: &Params) -> Self {
        Self {
            heading_bins: params.map.heading_bins,
            max_range_cm: params.sensor.max_range_cm,
            obstacle_threshold: params.map.obstacle_threshold,
            free_threshold: params.map.free_threshold,
            margin_cm: params.sensor.laser_offset_cm.abs() + params.map.table_margin_cm,
            erode_cm: params.map.erode_cm,
        }
    }
}

/// Expected laser ranges for the cells a laser can occupy, all headings.
#[derive(Clone, Debug, PartialEq)]
pub struct RangeTable {
    pub(crate) width: usize,
    pub(crate) height: usize,
    pub(crate) resolution_cm: f64,
    pub(crate) heading_bins: usize,
    pub(crate) max_range_cm: f64,
    pub(crate) key: [u8; 32],
    /// Per grid cell: its row, or [`NO_ROW`].
    pub(crate) cell_row: Vec<u32>,
    /// `rows * heading_bins` ranges in whole cm.
    pub(crate) ranges: Ranges,
}

/// Bytes a table can be read from in place: a serialised table (see
/// [`RangeTable::to_bytes`]) that someone else owns, e.g. a memory-mapped
/// cache file. `as_ref` must return the same bytes every time.
pub type TableBytes = Arc<dyn AsRef<[u8]> + Send + Sync>;

/// The ranges of a table: built here, or viewed in place in the bytes they
/// were read from ([`RangeTable::from_shared_bytes`]), which saves copying
/// (and first touching) 50-60 MB per run on the Wean map.
#[derive(Clone)]
pub(crate) enum Ranges {
    Owned(Vec<u16>),
    /// `len` little-endian `u16` at byte `start` of `bytes`, 2-aligned
    /// (checked when made).
    Shared {
        bytes: TableBytes,
        start: usize,
        len: usize,
    },
}

impl Ranges {
    /// All ranges, row after row.
    #[inline]
    pub(crate) fn as_slice(&self) -> &[u16] {
        match self {
            Self::Owned(v) => v,
            Self::Shared { bytes, start, len } => {
                let b: &[u8] = (**bytes).as_ref();
                bytemuck::cast_slice(&b[*start..*start + 2 * *len])
            }
        }
    }
}

impl std::fmt::Debug for Ranges {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let how = match self {
            Self::Owned(_) => "owned",
            Self::Shared { .. } => "shared",
        };
        write!(f, "Ranges({} {how})", self.as_slice().len())
    }
}

impl PartialEq for Ranges {
    fn eq(&self, other: &Self) -> bool {
        self.as_slice() == other.as_slice()
    }
}

/// The rows of a table, for loops that look up many rows (one borrow of the
/// ranges instead of one per row).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Rows<'a> {
    ranges: &'a [u16],
    bins: usize,
}

impl<'a> Rows<'a> {
    /// All headings of one row.
    #[inline]
    pub(crate) fn row(&self, row: usize) -> &'a [u16] {
        &self.ranges[row * self.bins..(row + 1) * self.bins]
    }
}

/// Version of the table's contents (ray caster, rounding, cell selection);
/// part of the cache key, so changing the algorithm invalidates old caches.
const ALGORITHM_VERSION: u32 = 1;

impl RangeTable {
    /// Casts every ray (in parallel over cells with rayon). Invalid config
    /// values (0 bins, NaN) yield a table that is still safe to query; the
    /// filter validates its parameters before it gets here. With
    /// `cfg.erode_cm` set the rays are cast on [`OccupancyGrid::eroded`]; the
    /// key stays that of `grid` and `cfg`.
    pub fn build(grid: &OccupancyGrid, cfg: &RangeTableConfig) -> Self {
        let key = Self::cache_key(grid, cfg);
        let eroded;
        let grid = if cfg.erode_cm > 0.0 {
            eroded = grid.eroded(cfg.erode_cm, cfg.obstacle_threshold, cfg.free_threshold);
            &eroded
        } else {
            grid
        };
        let (w, h) = (grid.width(), grid.height());
        let bins = cfg.heading_bins.max(1);
        let max_range = if cfg.max_range_cm.is_finite() {
            cfg.max_range_cm.clamp(0.0, f64::from(u16::MAX))
        } else {
            0.0
        };
        let covered = covered_cells(grid, cfg);
        let mut cell_row = vec![NO_ROW; w * h];
        let mut cells = Vec::new();
        for (i, &c) in covered.iter().enumerate() {
            if c {
                cell_row[i] = cells.len() as u32;
                cells.push(i);
            }
        }
        let mask = BlockMask::new(grid, cfg.obstacle_threshold);
        let headings: Vec<f64> = (0..bins).map(|k| k as f64 * TAU / bins as f64).collect();
        let mut ranges = vec![0u16; cells.len() * bins];
        ranges
            .par_chunks_mut(bins)
            .zip(cells.par_iter())
            .for_each(|(row, &cell)| {
                let (cx, cy) = grid.cell_center_cm(cell % w, cell / w);
                for (r, &th) in row.iter_mut().zip(&headings) {
                    *r = mask.cast(cx, cy, th, max_range).round() as u16;
                }
            });
        Self {
            width: w,
            height: h,
            resolution_cm: grid.resolution_cm(),
            heading_bins: bins,
            max_range_cm: max_range,
            key,
            cell_row,
            ranges: Ranges::Owned(ranges),
        }
    }

    /// SHA-256 over the algorithm version, the cache file's format version
    /// (so that builds reading different formats keep different files in a
    /// shared cache instead of rebuilding each other's), the (uneroded) map's
    /// [`OccupancyGrid::content_hash`] and every config field.
    pub fn cache_key(grid: &OccupancyGrid, cfg: &RangeTableConfig) -> [u8; 32] {
        let mut h = Sha256::new();
        h.update(b"pf-core RangeTable");
        h.update(ALGORITHM_VERSION.to_le_bytes());
        h.update(codec::VERSION.to_le_bytes());
        h.update(grid.content_hash());
        h.update((cfg.heading_bins as u64).to_le_bytes());
        for v in [
            cfg.max_range_cm,
            cfg.obstacle_threshold,
            cfg.free_threshold,
            cfg.margin_cm,
            cfg.erode_cm,
        ] {
            h.update(v.to_bits().to_le_bytes());
        }
        h.finalize().into()
    }

    /// The key this table was built (or loaded) with.
    pub fn key(&self) -> [u8; 32] {
        self.key
    }

    /// Serialises the table (header + payload, see `range_table/codec.rs`).
    pub fn to_bytes(&self) -> Vec<u8> {
        codec::encode(self)
    }

    /// Parses bytes written by [`RangeTable::to_bytes`]. Fails with
    /// [`crate::Error::StaleRangeTable`] if they were built with another key
    /// and [`crate::Error::CorruptRangeTable`] if they are truncated, of
    /// another format/version or fail the checksum. Never panics.
    pub fn from_bytes(bytes: &[u8], key: [u8; 32]) -> crate::Result<Self> {
        codec::decode(bytes, key, None)
    }

    /// [`RangeTable::from_bytes`] that keeps `bytes` and reads the ranges in
    /// place (on little-endian CPUs, when they are 2-aligned in memory, as in
    /// a memory-mapped file; otherwise it copies them like `from_bytes`).
    /// Same checks, same errors, same table.
    pub fn from_shared_bytes(bytes: TableBytes, key: [u8; 32]) -> crate::Result<Self> {
        let view: &[u8] = (*bytes).as_ref();
        codec::decode(view, key, Some(&bytes))
    }

    /// True if the ranges are read in place from shared bytes
    /// ([`RangeTable::from_shared_bytes`]).
    pub fn is_shared(&self) -> bool {
        matches!(self.ranges, Ranges::Shared { .. })
    }

    /// Number of heading bins.
    pub fn heading_bins(&self) -> usize {
        self.heading_bins
    }

    /// Number of cells in the table.
    pub fn covered_cells(&self) -> usize {
        self.ranges.as_slice().len() / self.heading_bins
    }

    /// Bytes of memory the table holds (its ranges possibly in shared bytes).
    pub fn memory_bytes(&self) -> usize {
        size_of_val(self.cell_row.as_slice()) + size_of_val(self.ranges.as_slice())
    }

    /// Heading bin of an angle: nearest bin centre, wrapped.
    pub fn heading_bin(&self, theta_rad: f64) -> usize {
        let f = (theta_rad * (self.heading_bins as f64 / TAU) + 0.5).floor();
        // `as i64` saturates (NaN -> 0), so this cannot panic.
        (f as i64).rem_euclid(self.heading_bins as i64) as usize
    }

    /// Row of the cell containing a world point, if the table covers it.
    #[inline]
    pub(crate) fn row_of(&self, x_cm: f64, y_cm: f64) -> Option<usize> {
        // The cell is `floor(x / resolution)`: for the non-negative values that
        // can be on the table that is the truncating cast (saturating for huge
        // ones), and negative or NaN ones are off it. No `floor` call: without
        // SSE4.1 in the target it is a library call, 5 % of a robotdata1 run.
        let (fx, fy) = (x_cm / self.resolution_cm, y_cm / self.resolution_cm);
        if !(fx >= 0.0 && fy >= 0.0) {
            return None;
        }
        self.row_at(fx as i64 as usize, fy as i64 as usize)
    }

    /// The row of cell `(ix, iy)`; `None` off the table or for a cell
    /// without one.
    #[inline]
    fn row_at(&self, ix: usize, iy: usize) -> Option<usize> {
        if ix < self.width && iy < self.height {
            let r = self.cell_row[iy * self.width + ix];
            if r != NO_ROW {
                return Some(r as usize);
            }
        }
        None
    }

    /// [`row_of`](Self::row_of) for a point known only to within `tol_cm`
    /// on each axis (`tol_cm >= 1e-9 * (1 + |x_cm| + |y_cm|)`): `Some` of
    /// `row_of`'s answer for every point that close when they all have the
    /// same cell (`row_of` reads a point only through its cell), `None` when
    /// they may not (near a cell edge, negative, huge or NaN coordinates).
    ///
    /// Why it holds: the cell is `x / resolution` truncated, and for a point
    /// within `tol_cm` that quotient is within `tol_cm / resolution` plus a
    /// rounding of `2^-53` of itself of ours; more than twice
    /// `tol_cm / resolution` from both edges of the cell, it truncates to the
    /// same cell.
    #[inline]
    pub(crate) fn row_of_within(&self, x_cm: f64, y_cm: f64, tol_cm: f64) -> Option<Option<usize>> {
        let res = self.resolution_cm;
        let (fx, fy) = (x_cm / res, y_cm / res);
        let m = 2.0 * tol_cm / res;
        if !(fx >= m && fy >= m && fx < 1e15 && fy < 1e15) {
            return None;
        }
        // Through i64, not usize: x86-64 converts f64 <-> i64 in one
        // instruction, f64 <-> u64 in about ten.
        let (ix, iy) = (fx as i64, fy as i64);
        let (rx, ry) = (fx - ix as f64, fy - iy as f64);
        if rx < m || rx > 1.0 - m || ry < m || ry > 1.0 - m {
            return None;
        }
        Some(self.row_at(ix as usize, iy as usize))
    }

    /// All headings of one row.
    #[inline]
    pub(crate) fn row(&self, row: usize) -> &[u16] {
        self.rows().row(row)
    }

    /// The rows, borrowed once.
    #[inline]
    pub(crate) fn rows(&self) -> Rows<'_> {
        Rows {
            ranges: self.ranges.as_slice(),
            bins: self.heading_bins,
        }
    }

    /// True if the table covers the cell containing this point.
    pub fn covers(&self, x_cm: f64, y_cm: f64) -> bool {
        self.row_of(x_cm, y_cm).is_some()
    }

    /// Expected range (whole cm) from the laser at `(x, y)` along `theta`:
    /// the entry for the containing cell and nearest heading bin, or `None`
    /// when the table does not cover that cell.
    pub fn lookup_cm(&self, x_cm: f64, y_cm: f64, theta_rad: f64) -> Option<u16> {
        self.row_of(x_cm, y_cm)
            .map(|r| self.row(r)[self.heading_bin(theta_rad)])
    }

    /// Like [`RangeTable::lookup_cm`] as `f32`; 0 outside the table (a laser
    /// inside an obstacle or off the map sees nothing).
    pub fn expected_range_cm(&self, x_cm: f64, y_cm: f64, theta_rad: f64) -> f32 {
        self.lookup_cm(x_cm, y_cm, theta_rad).map_or(0.0, f32::from)
    }
}

/// Free cells dilated by `margin_cm` (Chebyshev, whole cells), row-major.
fn covered_cells(grid: &OccupancyGrid, cfg: &RangeTableConfig) -> Vec<bool> {
    let (w, h) = (grid.width(), grid.height());
    let free: Vec<bool> = grid
        .occupancy()
        .iter()
        .map(|&o| o >= 0.0 && f64::from(o) < cfg.free_threshold)
        .collect();
    let margin = if cfg.margin_cm.is_finite() {
        cfg.margin_cm.max(0.0)
    } else {
        0.0
    };
    let r = ((margin / grid.resolution_cm()).ceil() as usize).min(w.max(h));
    // Separable dilation: along x, then along y, with a running count.
    let dilate_1d = |src: &dyn Fn(usize) -> bool, n: usize, out: &mut dyn FnMut(usize, bool)| {
        let mut count = 0usize;
        for i in 0..(n + r) {
            if i < n && src(i) {
                count += 1;
            }
            if i > 2 * r && src(i - 2 * r - 1) {
                count -= 1;
            }
            if i >= r {
                out(i - r, count > 0);
            }
        }
    };
    let mut tmp = vec![false; w * h];
    for y in 0..h {
        dilate_1d(&|x| free[y * w + x], w, &mut |x, v| tmp[y * w + x] = v);
    }
    let mut out = vec![false; w * h];
    for x in 0..w {
        dilate_1d(&|y| tmp[y * w + x], h, &mut |y, v| out[y * w + x] = v);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::raycast::cast_ray;

    pub(crate) fn room() -> OccupancyGrid {
        // 40 x 30 cells of 10 cm; walls on the ring; unknown outside a band.
        let (w, h) = (40, 30);
        let mut occ = vec![0.0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                if x == 0 || y == 0 || x == w - 1 || y == h - 1 {
                    occ[y * w + x] = 1.0;
                }
            }
        }
        occ[15 * w + 20] = 1.0; // a pillar
        occ[5 * w + 5] = 0.3; // grey: not free, not an obstacle
        OccupancyGrid::new(w, h, 10.0, occ).unwrap()
    }

    fn cfg() -> RangeTableConfig {
        RangeTableConfig::from_params(&Params::default())
    }

    #[test]
    fn entries_equal_rounded_ray_casts_from_cell_centres() {
        let g = room();
        let t = RangeTable::build(&g, &cfg());
        assert_eq!(t.heading_bins(), 360);
        for (x, y) in [(15.0, 15.0), (123.0, 222.0), (385.0, 285.0), (205.0, 145.0)] {
            let (ix, iy) = g.cell_of(x, y).unwrap();
            let (cx, cy) = g.cell_center_cm(ix, iy);
            for k in 0..360 {
                let th = k as f64 * TAU / 360.0;
                let want = cast_ray(&g, cx, cy, th, 8183.0, 0.5).round() as u16;
                assert_eq!(t.lookup_cm(x, y, th), Some(want), "({x},{y}) bin {k}");
                // Nearest bin: +-0.49 degrees maps to the same entry.
                assert_eq!(t.lookup_cm(x, y, th + 0.0085), Some(want));
                assert_eq!(t.lookup_cm(x, y, th - 0.0085 + TAU), Some(want));
            }
        }
    }

    #[test]
    fn row_of_is_the_floored_cell() {
        let t = RangeTable::build(&room(), &cfg());
        let floored = |x: f64, y: f64| {
            let (fx, fy) = ((x / 10.0).floor(), (y / 10.0).floor());
            (fx >= 0.0 && fy >= 0.0 && fx < 40.0 && fy < 30.0)
                .then(|| t.cell_row[fy as usize * 40 + fx as usize])
                .filter(|&r| r != NO_ROW)
                .map(|r| r as usize)
        };
        let edges = [
            -1e300, -10.0, -1e-300, -0.0, 0.0, 1e-300, 9.999, 10.0, 399.99, 400.0, 1e300,
        ];
        for x in edges
            .iter()
            .copied()
            .chain((0..450).map(|i| i as f64 * 0.91 - 5.0))
        {
            for y in edges
                .iter()
                .copied()
                .chain([f64::NAN, 155.5, 299.99, 300.0])
            {
                assert_eq!(t.row_of(x, y), floored(x, y), "({x}, {y})");
                assert_eq!(t.row_of(y, x), floored(y, x), "({y}, {x})");
            }
        }
    }

    #[test]
    fn coverage_is_dilated_free_space() {
        let g = room();
        let mut c = cfg();
        c.margin_cm = 0.0;
        let t = RangeTable::build(&g, &c);
        assert!(!t.covers(5.0, 5.0), "wall not covered without margin");
        assert!(!t.covers(55.0, 55.0), "grey cell is not free");
        assert!(t.covers(15.0, 15.0));
        let t = RangeTable::build(&g, &cfg());
        assert!(t.covers(5.0, 5.0), "wall within the margin");
        assert!(t.covers(55.0, 55.0));
        assert!(!t.covers(-5.0, 5.0));
        assert_eq!(t.covered_cells(), 40 * 30);
        assert_eq!(t.expected_range_cm(-1.0, 0.0, 0.0), 0.0);
    }

    #[test]
    fn dilation_radius() {
        // One free cell in the middle of a 21 x 21 obstacle map.
        let mut occ = vec![1.0f32; 21 * 21];
        occ[10 * 21 + 10] = 0.0;
        let g = OccupancyGrid::new(21, 21, 10.0, occ).unwrap();
        let mut c = cfg();
        c.margin_cm = 25.0; // 3 cells
        let t = RangeTable::build(&g, &c);
        assert_eq!(t.covered_cells(), 49);
        assert!(t.covers(75.0, 75.0) && !t.covers(65.0, 75.0));
    }

    #[test]
    fn key_depends_on_map_and_config() {
        let g = room();
        let k = RangeTable::cache_key(&g, &cfg());
        let mut c = cfg();
        c.heading_bins = 180;
        assert_ne!(k, RangeTable::cache_key(&g, &c));
        let mut occ = g.occupancy().to_vec();
        occ[100] = 0.5;
        let g2 = OccupancyGrid::new(40, 30, 10.0, occ).unwrap();
        assert_ne!(k, RangeTable::cache_key(&g2, &cfg()));
        assert_eq!(RangeTable::build(&g, &cfg()).key(), k);
        c = cfg();
        c.erode_cm = 10.0;
        assert_ne!(k, RangeTable::cache_key(&g, &c));
    }

    #[test]
    fn erosion_casts_on_the_thinned_map_and_keys_the_original() {
        let g = room();
        let mut c = cfg();
        c.erode_cm = 10.0;
        let t = RangeTable::build(&g, &c);
        let thin = g.eroded(10.0, c.obstacle_threshold, c.free_threshold);
        let mut plain = cfg();
        plain.erode_cm = 0.0;
        let u = RangeTable::build(&thin, &plain);
        assert_eq!(t.ranges, u.ranges);
        assert_eq!(t.key(), RangeTable::cache_key(&g, &c));
        // The one-cell pillar at (20, 15) is gone; the ring wall is a cell thinner.
        let looking_at_pillar = t.expected_range_cm(155.0, 155.0, 0.0);
        assert!(looking_at_pillar > 200.0, "{looking_at_pillar}");
        // The ring is one cell thick: the ray now stops at the grid's edge.
        let west = std::f64::consts::PI;
        let wall = RangeTable::build(&g, &cfg()).expected_range_cm(105.0, 55.0, west);
        assert_eq!(wall, 95.0);
        assert_eq!(t.expected_range_cm(105.0, 55.0, west), wall + 10.0);
    }
}
