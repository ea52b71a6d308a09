//! Occupancy grid map.
//!
//! Cell `(ix, iy)` spans `x in [ix*res, (ix+1)*res)`, `y in [iy*res, (iy+1)*res)`;
//! world `(0, 0)` is the lower-left corner of cell `(0, 0)`. Storage is
//! row-major with the row index being `iy`: `occupancy[iy * width + ix]`.
//! Values are P(occupied) in `[0, 1]`; any negative value means unknown.

use crate::error::{Error, Result};
use sha2::{Digest, Sha256};

/// An occupancy grid with P(occupied) per cell and negative values for unknown.
#[derive(Clone, Debug, PartialEq)]
pub struct OccupancyGrid {
    width: usize,
    height: usize,
    resolution_cm: f64,
    occupancy: Vec<f32>,
}

impl OccupancyGrid {
    /// A grid from P(occupied) values, row-major with row = y index.
    ///
    /// Rejects empty sizes, a non-positive or non-finite resolution, a
    /// length that is not `width * height`, NaN/infinite values and values
    /// above 1. Any negative value is kept as "unknown" (stored as -1).
    pub fn new(
        width: usize,
        height: usize,
        resolution_cm: f64,
        occupancy: Vec<f32>,
    ) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(invalid(format!("size {width}x{height} is empty")));
        }
        if width > u32::MAX as usize / 2 || height > u32::MAX as usize / 2 {
            return Err(invalid(format!("size {width}x{height} is too large")));
        }
        if !(resolution_cm.is_finite() && resolution_cm > 0.0) {
            return Err(invalid(format!(
                "resolution {resolution_cm} cm is not a positive number"
            )));
        }
        let expected = width
            .checked_mul(height)
            .ok_or_else(|| invalid("size overflows".into()))?;
        if occupancy.len() != expected {
            return Err(invalid(format!(
                "{} values for a {width}x{height} grid (expected {expected})",
                occupancy.len()
            )));
        }
        let mut occupancy = occupancy;
        for (i, v) in occupancy.iter_mut().enumerate() {
            if !v.is_finite() || *v > 1.0 {
                return Err(invalid(format!(
                    "cell (x {}, y {}) has occupancy {v}, expected a value in [0, 1] or negative for unknown",
                    i % width,
                    i / width
                )));
            }
            if *v < 0.0 {
                *v = -1.0;
            }
        }
        Ok(Self {
            width,
            height,
            resolution_cm,
            occupancy,
        })
    }

    /// A grid from P(free) values, the convention of the Wean Hall `wean.dat`
    /// (despite its `instruct.txt`): occupancy = 1 - free, negative stays unknown.
    /// `free` is row-major like [`OccupancyGrid::new`] (`free[iy * width + ix]`).
    ///
    /// Note on `wean.dat`'s layout: its reference reader (`bee-map.c`,
    /// `for (x..) for (y..) prob[x][y] = value`) takes each file line as one
    /// **x**. Taking the lines as rows of y instead yields the mirror image of
    /// the world that the logs' odometry and laser see: the localization check
    /// of `cargo bench -p pf-core --bench filter` converges to one consistent
    /// trajectory only with the bee-map.c reading.
    pub fn from_free_probability(
        width: usize,
        height: usize,
        resolution_cm: f64,
        free: &[f32],
    ) -> Result<Self> {
        if let Some(i) = free.iter().position(|v| v.is_finite() && *v > 1.0) {
            return Err(invalid(format!(
                "cell (x {}, y {}) has free probability {}, expected a value in [0, 1] or negative for unknown",
                i % width.max(1),
                i / width.max(1),
                free[i]
            )));
        }
        let occ = free
            .iter()
            .map(|&f| if f < 0.0 { -1.0 } else { 1.0 - f })
            .collect();
        Self::new(width, height, resolution_cm, occ)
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

    /// All cells, row-major (`iy * width + ix`).
    pub fn occupancy(&self) -> &[f32] {
        &self.occupancy
    }

    /// P(occupied) of a cell; -1 for unknown and for cells outside the grid.
    pub fn occupancy_at(&self, ix: usize, iy: usize) -> f32 {
        if ix < self.width && iy < self.height {
            self.occupancy[iy * self.width + ix]
        } else {
            -1.0
        }
    }

    /// The cell containing a world point, or `None` outside the grid (or NaN).
    pub fn cell_of(&self, x_cm: f64, y_cm: f64) -> Option<(usize, usize)> {
        let fx = (x_cm / self.resolution_cm).floor();
        let fy = (y_cm / self.resolution_cm).floor();
        // NaN fails both comparisons.
        if fx >= 0.0 && fy >= 0.0 && fx < self.width as f64 && fy < self.height as f64 {
            Some((fx as usize, fy as usize))
        } else {
            None
        }
    }

    /// World coordinates of a cell's centre, cm.
    pub fn cell_center_cm(&self, ix: usize, iy: usize) -> (f64, f64) {
        (
            (ix as f64 + 0.5) * self.resolution_cm,
            (iy as f64 + 0.5) * self.resolution_cm,
        )
    }

    /// True if the cell is known and its occupancy is below `free_threshold`.
    pub fn is_cell_free(&self, ix: usize, iy: usize, free_threshold: f64) -> bool {
        let o = self.occupancy_at(ix, iy);
        o >= 0.0 && f64::from(o) < free_threshold
    }

    /// True if the point lies in a known cell with occupancy below
    /// `free_threshold` (unknown is not free; outside the grid is not free).
    pub fn is_free(&self, x_cm: f64, y_cm: f64, free_threshold: f64) -> bool {
        self.cell_of(x_cm, y_cm)
            .is_some_and(|(ix, iy)| self.is_cell_free(ix, iy, free_threshold))
    }

    /// True if a ray stops in this cell: occupancy at or above
    /// `obstacle_threshold`, or unknown. Cells outside the grid also block.
    pub fn is_cell_blocking(&self, ix: usize, iy: usize, obstacle_threshold: f64) -> bool {
        let o = self.occupancy_at(ix, iy);
        o < 0.0 || f64::from(o) >= obstacle_threshold
    }

    /// SHA-256 of the grid's size, resolution and every cell value; the
    /// range table cache key is derived from it.
    pub fn content_hash(&self) -> [u8; 32] {
        let mut h = Sha256::new();
        h.update(b"pf-core OccupancyGrid v1");
        h.update((self.width as u64).to_le_bytes());
        h.update((self.height as u64).to_le_bytes());
        h.update(self.resolution_cm.to_bits().to_le_bytes());
        let mut buf = Vec::with_capacity(4 * 4096);
        for chunk in self.occupancy.chunks(4096) {
            buf.clear();
            for v in chunk {
                buf.extend_from_slice(&v.to_bits().to_le_bytes());
            }
            h.update(&buf);
        }
        h.finalize().into()
    }
}

fn invalid(reason: String) -> Error {
    Error::InvalidMap { reason }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> OccupancyGrid {
        OccupancyGrid::new(3, 2, 10.0, vec![0.0, 0.5, 1.0, -1.0, -0.3, 0.1]).unwrap()
    }

    #[test]
    fn indexing_row_is_y() {
        let g = grid();
        assert_eq!(g.occupancy_at(1, 0), 0.5);
        assert_eq!(g.occupancy_at(0, 1), -1.0);
        assert_eq!(g.occupancy_at(1, 1), -1.0, "negative becomes -1");
        assert_eq!(g.occupancy_at(5, 0), -1.0, "outside is unknown");
        assert_eq!(g.cell_of(29.99, 19.99), Some((2, 1)));
        assert_eq!(g.cell_of(30.0, 0.0), None);
        assert_eq!(g.cell_of(-0.01, 0.0), None);
        assert_eq!(g.cell_of(f64::NAN, 0.0), None);
    }

    #[test]
    fn free_and_blocking() {
        let g = grid();
        assert!(g.is_free(5.0, 5.0, 0.2));
        assert!(!g.is_free(15.0, 5.0, 0.2));
        assert!(!g.is_free(5.0, 15.0, 0.2), "unknown is not free");
        assert!(g.is_free(25.0, 15.0, 0.2));
        assert!(g.is_cell_blocking(2, 0, 0.5));
        assert!(g.is_cell_blocking(1, 0, 0.5));
        assert!(!g.is_cell_blocking(2, 1, 0.5));
        assert!(g.is_cell_blocking(0, 1, 0.5), "unknown blocks rays");
    }

    #[test]
    fn free_probability_convention() {
        let g = OccupancyGrid::from_free_probability(2, 1, 10.0, &[1.0, -1.0]).unwrap();
        assert_eq!(g.occupancy(), &[0.0, -1.0]);
    }

    #[test]
    fn rejects_bad_input() {
        assert!(OccupancyGrid::new(0, 1, 10.0, vec![]).is_err());
        assert!(OccupancyGrid::new(1, 1, 0.0, vec![0.0]).is_err());
        assert!(OccupancyGrid::new(2, 1, 10.0, vec![0.0]).is_err());
        assert!(OccupancyGrid::new(1, 1, 10.0, vec![f32::NAN]).is_err());
        assert!(OccupancyGrid::new(1, 1, 10.0, vec![1.5]).is_err());
        assert!(OccupancyGrid::from_free_probability(1, 1, 10.0, &[2.0]).is_err());
    }

    #[test]
    fn hash_changes_with_content() {
        let a = grid();
        let mut occ = a.occupancy().to_vec();
        occ[0] = 0.01;
        let b = OccupancyGrid::new(3, 2, 10.0, occ).unwrap();
        assert_ne!(a.content_hash(), b.content_hash());
        assert_eq!(a.content_hash(), grid().content_hash());
    }
}
