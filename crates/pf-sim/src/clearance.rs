//! Clearance: the distance from each cell to the nearest cell the robot may not enter, by
//! pf-core's exact Euclidean distance transform (Felzenszwalb & Huttenlocher 2012,
//! [`pf_core::distance_field`]) with the grid's edge counted as a wall.

use pf_core::distance_field::{Beyond, squared_distances_beyond};

/// Per-cell distance (cm, between cell centres) to the nearest blocked cell; cells outside
/// the grid count as blocked. Row-major like the map (`iy * width + ix`).
#[derive(Clone, Debug)]
pub struct Clearance {
    width: usize,
    height: usize,
    resolution_cm: f64,
    dist_cm: Vec<f32>,
}

impl Clearance {
    /// `blocked[iy * width + ix]` is true where the robot may not be.
    pub fn new(width: usize, height: usize, resolution_cm: f64, blocked: &[bool]) -> Self {
        // pf-core's exact transform, with the grid's edge as a wall.
        let squared = squared_distances_beyond(width, height, blocked, Beyond::Blocked);
        let dist_cm = squared
            .iter()
            .map(|&s| (f64::from(s).sqrt() * resolution_cm) as f32)
            .collect();
        Self {
            width,
            height,
            resolution_cm,
            dist_cm,
        }
    }

    /// Cells per row.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Side of a cell, cm.
    pub fn resolution_cm(&self) -> f64 {
        self.resolution_cm
    }

    /// Clearance of a cell, cm (0 outside the grid).
    pub fn at(&self, ix: usize, iy: usize) -> f64 {
        if ix < self.width && iy < self.height {
            f64::from(self.dist_cm[iy * self.width + ix])
        } else {
            0.0
        }
    }

    /// Clearance at a world point (cm), of the cell containing it; 0 outside the grid.
    pub fn at_point(&self, x_cm: f64, y_cm: f64) -> f64 {
        let (fx, fy) = (x_cm / self.resolution_cm, y_cm / self.resolution_cm);
        if fx >= 0.0 && fy >= 0.0 && fx < self.width as f64 && fy < self.height as f64 {
            self.at(fx as usize, fy as usize)
        } else {
            0.0
        }
    }

    /// The smallest clearance along the straight segment between two points (sampled every
    /// quarter cell).
    pub fn min_along(&self, a: (f64, f64), b: (f64, f64)) -> f64 {
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let steps = (len / (0.25 * self.resolution_cm)).ceil().max(1.0) as usize;
        (0..=steps)
            .map(|s| {
                let t = s as f64 / steps as f64;
                self.at_point(a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1))
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// The cell centre of `(ix, iy)`, cm.
    pub fn center_cm(&self, ix: usize, iy: usize) -> (f64, f64) {
        (
            (ix as f64 + 0.5) * self.resolution_cm,
            (iy as f64 + 0.5) * self.resolution_cm,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force: distance to the nearest blocked cell or to the ring of cells around the grid.
    fn brute(width: usize, height: usize, blocked: &[bool]) -> Vec<f64> {
        let mut out = vec![0.0; width * height];
        for iy in 0..height as i64 {
            for ix in 0..width as i64 {
                let mut best = f64::INFINITY;
                for by in -1..=height as i64 {
                    for bx in -1..=width as i64 {
                        let x_out = bx < 0 || bx >= width as i64;
                        let y_out = by < 0 || by >= height as i64;
                        // The ring just outside the grid (but not its corners) is blocked.
                        let ring = x_out != y_out;
                        let inside = !x_out && !y_out;
                        if ring || (inside && blocked[(by as usize) * width + bx as usize]) {
                            let d = (((bx - ix).pow(2) + (by - iy).pow(2)) as f64).sqrt();
                            best = best.min(d);
                        }
                    }
                }
                out[iy as usize * width + ix as usize] = best;
            }
        }
        out
    }

    #[test]
    fn matches_brute_force() {
        let (w, h) = (17, 11);
        let mut blocked = vec![false; w * h];
        for &(x, y) in &[(3, 3), (10, 7), (11, 7), (5, 9), (16, 0)] {
            blocked[y * w + x] = true;
        }
        let c = Clearance::new(w, h, 10.0, &blocked);
        let want = brute(w, h, &blocked);
        for iy in 0..h {
            for ix in 0..w {
                let got = c.at(ix, iy) / 10.0;
                let exp = want[iy * w + ix];
                assert!((got - exp).abs() < 1e-4, "({ix},{iy}): {got} vs {exp}");
            }
        }
    }

    #[test]
    fn corridor_centre_and_segments() {
        // A corridor 9 cells wide (y 1..=9) between walls at y = 0 and y = 10.
        let (w, h) = (40, 11);
        let blocked: Vec<bool> = (0..w * h).map(|i| i / w == 0 || i / w == 10).collect();
        let c = Clearance::new(w, h, 10.0, &blocked);
        assert_eq!(c.at(20, 5), 50.0);
        assert_eq!(c.at(20, 1), 10.0);
        assert_eq!(c.at(0, 5), 10.0, "the grid edge is a wall");
        assert_eq!(c.min_along((100.0, 55.0), (300.0, 55.0)), 50.0);
        assert_eq!(c.min_along((100.0, 55.0), (300.0, 15.0)), 10.0);
        assert_eq!(c.at_point(-1.0, 5.0), 0.0);
    }
}
