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

    /// The map with its known obstacles thinned by `radius_cm` (`map.erode_cm`):
    /// every known cell at or above `obstacle_threshold` whose centre lies within
    /// `radius_cm` of the centre of a known cell below it becomes grey (occupancy
    /// halfway between `free_threshold` and `obstacle_threshold`): rays pass it,
    /// but the initial cloud is not sampled there, and the filter's map prior
    /// keeps the map as given (a robot centre stands in no mapped obstacle).
    /// Decided on the original cells in one pass, so the result does not depend
    /// on the scan order. Unknown cells stay unknown and erode nothing; a
    /// radius below one cell returns the map unchanged.
    ///
    /// **Why** (measured on `wean.dat`): the mapped walls stand about 16 cm
    /// inside the corridors the laser sees (218 cm against 250 cm), and small
    /// mapped objects the laser does not see sit where the robot later drives.
    /// The robot then has to pass through obstacles that its prior forbids.
    pub fn eroded(&self, radius_cm: f64, obstacle_threshold: f64, free_threshold: f64) -> Self {
        let r = if radius_cm.is_finite() && radius_cm > 0.0 {
            (radius_cm / self.resolution_cm).floor() as isize
        } else {
            0
        };
        if r == 0 {
            return self.clone();
        }
        let grey = ((free_threshold + obstacle_threshold) / 2.0) as f32;
        let r2 = (radius_cm / self.resolution_cm).powi(2);
        let offsets: Vec<(isize, isize)> = (-r..=r)
            .flat_map(|dy| (-r..=r).map(move |dx| (dx, dy)))
            .filter(|&(dx, dy)| (dx != 0 || dy != 0) && ((dx * dx + dy * dy) as f64) <= r2)
            .collect();
        let (w, h) = (self.width as isize, self.height as isize);
        let open = |x: isize, y: isize| {
            x >= 0 && y >= 0 && x < w && y < h && {
                let o = self.occupancy[(y * w + x) as usize];
                o >= 0.0 && f64::from(o) < obstacle_threshold
            }
        };
        let mut occupancy = self.occupancy.clone();
        for y in 0..h {
            for x in 0..w {
                let o = self.occupancy[(y * w + x) as usize];
                if f64::from(o) >= obstacle_threshold
                    && offsets.iter().any(|&(dx, dy)| open(x + dx, y + dy))
                {
                    occupancy[(y * w + x) as usize] = grey;
                }
            }
        }
        Self {
            width: self.width,
            height: self.height,
            resolution_cm: self.resolution_cm,
            occupancy,
        }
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

    /// A 9x5 room: a wall 3 cells thick along y = 0..3 below a free row,
    /// unknown at the bottom, and a one-cell obstacle in the free area.
    fn room() -> OccupancyGrid {
        let mut occ = vec![0.0f32; 9 * 5];
        for x in 0..9 {
            occ[x] = -1.0; // y = 0: unknown
            occ[9 + x] = 1.0; // y = 1..=2: wall
            occ[18 + x] = 1.0;
        }
        occ[4 * 9 + 6] = 0.9; // a small object at (6, 4)
        OccupancyGrid::new(9, 5, 10.0, occ).unwrap()
    }

    #[test]
    fn erosion_thins_known_obstacles_from_the_free_side_only() {
        let g = room();
        let e = g.eroded(10.0, 0.5, 0.2);
        for x in 0..9 {
            assert_eq!(e.occupancy_at(x, 0), -1.0, "unknown stays unknown");
            assert_eq!(e.occupancy_at(x, 1), 1.0, "the row next to unknown stays");
            assert!(
                !e.is_cell_blocking(x, 2, 0.5),
                "the wall's free face is thinned"
            );
            assert!(
                !e.is_cell_free(x, 2, 0.2),
                "an eroded cell is grey, not free"
            );
        }
        assert!(!e.is_cell_blocking(6, 4, 0.5), "the small object is gone");
        assert_eq!(e.occupancy_at(6, 3), 0.0, "free cells are untouched");
        // 14.1 cm to the diagonal neighbour: a 12 cm radius still only takes
        // cells with an open 4-neighbour.
        let mut occ = vec![1.0f32; 9];
        occ[0] = 0.0;
        let corner = OccupancyGrid::new(3, 3, 10.0, occ).unwrap();
        let e = corner.eroded(12.0, 0.5, 0.2);
        assert!(!e.is_cell_blocking(1, 0, 0.5) && !e.is_cell_blocking(0, 1, 0.5));
        assert!(e.is_cell_blocking(1, 1, 0.5), "diagonal at 14.1 cm > 12 cm");
        assert!(!corner.eroded(15.0, 0.5, 0.2).is_cell_blocking(1, 1, 0.5));
        // 20 cm takes both rows of the wall (the free row is 20 cm from y = 1).
        let e2 = g.eroded(20.0, 0.5, 0.2);
        assert!(!e2.is_cell_blocking(4, 1, 0.5) && !e2.is_cell_blocking(4, 2, 0.5));
        assert_eq!(g.eroded(0.0, 0.5, 0.2), g);
        assert_eq!(g.eroded(9.9, 0.5, 0.2), g, "below one cell: unchanged");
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
