//! The table build's ray caster: the same traversal as
//! [`super::cast_ray`], bit for bit, on a padded boolean mask.
//!
//! Differences that only affect speed (measured by the table-build line of
//! `cargo bench -p pf-core --bench filter`): the mask has a border of
//! blocking cells, so the loop has no bounds test (leaving the grid is
//! entering a blocking border cell, which is where `cast_ray` stops too), and
//! the x-or-y step is chosen with selects instead of a branch, which a
//! diagonal ray mispredicts about every other step. Boundary distances are
//! computed exactly as in `cast_ray`: `(k * res - origin) / d` for integer `k`.

use crate::map::OccupancyGrid;

/// Blocking mask of a grid with a one-cell blocking border.
#[derive(Debug, Clone)]
pub(crate) struct BlockMask {
    width: usize,
    height: usize,
    resolution_cm: f64,
    /// `(height + 2) x (width + 2)`, row-major, cell `(ix, iy)` at
    /// `(iy + 1) * (width + 2) + ix + 1`.
    blocked: Vec<bool>,
}

impl BlockMask {
    pub(crate) fn new(grid: &OccupancyGrid, obstacle_threshold: f64) -> Self {
        let (w, h) = (grid.width(), grid.height());
        let stride = w + 2;
        let mut blocked = vec![true; stride * (h + 2)];
        for iy in 0..h {
            for ix in 0..w {
                blocked[(iy + 1) * stride + ix + 1] =
                    grid.is_cell_blocking(ix, iy, obstacle_threshold);
            }
        }
        Self {
            width: w,
            height: h,
            resolution_cm: grid.resolution_cm(),
            blocked,
        }
    }

    /// True if the point is in a blocking cell or off the grid.
    #[inline]
    pub(crate) fn blocks_point(&self, x: f64, y: f64) -> bool {
        // The cell is `floor(x / resolution)`; for the non-negative values
        // that can be on the grid that is the truncating cast (saturating for
        // huge ones), and negative or NaN ones are off it: no `floor` library
        // call (the target has no SSE4.1), two per particle and update.
        let (fx, fy) = (x / self.resolution_cm, y / self.resolution_cm);
        if !(fx >= 0.0 && fy >= 0.0) {
            return true;
        }
        // Through i64 (one instruction on x86-64, the u64 cast about ten;
        // both saturate past the grid): 3 % of a robotdata1 replay's
        // instructions with the report params.
        let (ix, iy) = (fx as i64 as usize, fy as i64 as usize);
        if ix < self.width && iy < self.height {
            self.blocked[(iy + 1) * (self.width + 2) + ix + 1]
        } else {
            true
        }
    }

    /// Same result as [`super::cast_ray`] on the grid the mask was made from.
    pub(crate) fn cast(&self, x: f64, y: f64, theta_rad: f64, max_range_cm: f64) -> f64 {
        let res = self.resolution_cm;
        if !(x.is_finite() && y.is_finite() && theta_rad.is_finite())
            || max_range_cm.is_nan()
            || max_range_cm <= 0.0
        {
            return 0.0;
        }
        let fx = (x / res).floor();
        let fy = (y / res).floor();
        if fx < 0.0 || fy < 0.0 || fx >= self.width as f64 || fy >= self.height as f64 {
            return 0.0;
        }
        let stride = self.width + 2;
        let mut idx = (fy as usize + 1) * stride + fx as usize + 1;
        if self.blocked[idx] {
            return 0.0;
        }
        let (dy, dx) = theta_rad.sin_cos();
        // Per axis: index step, 1/d, boundary counter (k of the next boundary k*res) and its step.
        let axis = |d: f64, f: f64, s: isize| -> (isize, f64, f64, f64) {
            if d > 0.0 {
                (s, 1.0 / d, f + 1.0, 1.0)
            } else if d < 0.0 {
                (-s, 1.0 / d, f, -1.0)
            } else {
                (0, f64::INFINITY, f, 0.0)
            }
        };
        let (sx, inv_dx, mut kx, step_kx) = axis(dx, fx, 1);
        let (sy, inv_dy, mut ky, step_ky) = axis(dy, fy, stride as isize);
        let t_of = |k: f64, o: f64, inv: f64| {
            if inv.is_infinite() {
                f64::INFINITY
            } else {
                (k * res - o) * inv
            }
        };
        let mut tx = t_of(kx, x, inv_dx);
        let mut ty = t_of(ky, y, inv_dy);
        loop {
            let go_x = tx < ty;
            let t = if go_x { tx } else { ty };
            idx = idx.wrapping_add_signed(if go_x { sx } else { sy });
            let nkx = kx + step_kx;
            let nky = ky + step_ky;
            let ntx = t_of(nkx, x, inv_dx);
            let nty = t_of(nky, y, inv_dy);
            kx = if go_x { nkx } else { kx };
            tx = if go_x { ntx } else { tx };
            ky = if go_x { ky } else { nky };
            ty = if go_x { ty } else { nty };
            if self.blocked[idx] || t >= max_range_cm {
                return t.min(max_range_cm);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::raycast::cast_ray;
    use crate::raycast::tests::box_map;
    use proptest::prelude::*;

    fn clutter() -> OccupancyGrid {
        // 64 x 48 cells of 7.5 cm with pseudo-random obstacles, grey and unknown cells.
        let (w, h) = (64, 48);
        let occ = (0..w * h)
            .map(|i: usize| match (i.wrapping_mul(2654435761) >> 7) % 23 {
                0 => 1.0,
                1 => 0.6,
                2 => 0.4,
                3 => -1.0,
                _ => 0.0,
            })
            .collect();
        OccupancyGrid::new(w, h, 7.5, occ).unwrap()
    }

    #[test]
    fn blocks_point_is_the_floored_cell_and_off_the_grid_blocks() {
        let g = clutter();
        let m = BlockMask::new(&g, 0.5);
        let floored = |x: f64, y: f64| {
            let (fx, fy) = ((x / 7.5).floor(), (y / 7.5).floor());
            !(fx >= 0.0 && fy >= 0.0 && fx < 64.0 && fy < 48.0)
                || g.is_cell_blocking(fx as usize, fy as usize, 0.5)
        };
        let edges = [
            -1e300, -7.5, -1e-300, -0.0, 0.0, 1e-300, 7.4999, 7.5, 479.99, 480.0, 1e19, 1e300,
        ];
        let inside = (0..700).map(|i| i as f64 * 0.77 - 5.0);
        for x in edges.iter().copied().chain(inside) {
            for y in edges
                .iter()
                .copied()
                .chain([f64::NAN, 155.5, 359.99, 360.0])
            {
                assert_eq!(m.blocks_point(x, y), floored(x, y), "({x}, {y})");
            }
        }
    }

    #[test]
    fn identical_to_cast_ray_on_axes_and_diagonals() {
        let g = box_map();
        let m = BlockMask::new(&g, 0.5);
        for k in 0..64 {
            let th = k as f64 * std::f64::consts::TAU / 64.0;
            for (x, y) in [
                (505.0, 505.0),
                (500.0, 500.0),
                (15.0, 985.0),
                (123.4, 567.8),
            ] {
                assert_eq!(
                    m.cast(x, y, th, 8183.0),
                    cast_ray(&g, x, y, th, 8183.0, 0.5),
                    "({x},{y}) {th}"
                );
            }
        }
    }

    proptest! {
        #[test]
        fn identical_to_cast_ray(x in -10.0..490.0f64, y in -10.0..370.0f64, th in -7.0..7.0f64,
                                 max in 1.0..600.0f64, thr in 0.3..1.0f64) {
            let g = clutter();
            let m = BlockMask::new(&g, thr);
            prop_assert_eq!(m.cast(x, y, th, max), cast_ray(&g, x, y, th, max, thr));
        }
    }
}
