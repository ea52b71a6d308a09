//! Ray casting on the grid: Amanatides & Woo (1987) voxel traversal.
//!
//! A ray starts at a world point and visits the cells it crosses in order,
//! one axis step at a time (a 4-connected path, so it cannot slip between two
//! occupied cells that touch at a corner). At an exact corner crossing it
//! steps in y first. The result is the distance to the boundary where the
//! ray enters the first blocking cell, clipped to `max_range_cm`.
//!
//! Blocking cells: occupancy `>= obstacle_threshold`, **unknown** cells and
//! everything outside the grid. Unknown is treated as an obstacle because in
//! the Wean map it is the unmapped outside of the building: a real beam that
//! leaves the mapped area hits something there, not nothing, and treating it
//! as free would predict max-range readings the laser never reports. A ray
//! that starts in a blocking cell has range 0.

mod fast;

pub(crate) use fast::BlockMask;

use crate::map::OccupancyGrid;

/// Range (cm) from `(x_cm, y_cm)` along `theta_rad` to the first blocking
/// cell, at most `max_range_cm`. See the module docs for what blocks.
pub fn cast_ray(
    grid: &OccupancyGrid,
    x_cm: f64,
    y_cm: f64,
    theta_rad: f64,
    max_range_cm: f64,
    obstacle_threshold: f64,
) -> f64 {
    let w = grid.width();
    traverse(
        [w, grid.height()],
        grid.resolution_cm(),
        [x_cm, y_cm],
        theta_rad,
        max_range_cm,
        |ix, iy| grid.is_cell_blocking(ix, iy, obstacle_threshold),
    )
}

/// The traversal. `blocked` is only called for cells inside `size`.
#[inline]
fn traverse(
    size: [usize; 2],
    res: f64,
    origin: [f64; 2],
    theta_rad: f64,
    max_range_cm: f64,
    blocked: impl Fn(usize, usize) -> bool,
) -> f64 {
    let [x, y] = origin;
    if !(x.is_finite() && y.is_finite() && theta_rad.is_finite())
        || max_range_cm.is_nan()
        || max_range_cm <= 0.0
    {
        return 0.0;
    }
    let fx = (x / res).floor();
    let fy = (y / res).floor();
    if fx < 0.0 || fy < 0.0 || fx >= size[0] as f64 || fy >= size[1] as f64 {
        return 0.0;
    }
    let (mut ix, mut iy) = (fx as usize, fy as usize);
    if blocked(ix, iy) {
        return 0.0;
    }
    let (dy, dx) = theta_rad.sin_cos();
    let axis = |d: f64| -> (isize, f64, f64) {
        // (step, 1/|d| as the t per cm along this axis, offset of the next boundary in cells)
        if d > 0.0 {
            (1, 1.0 / d, 1.0)
        } else if d < 0.0 {
            (-1, 1.0 / d, 0.0)
        } else {
            (0, f64::INFINITY, 0.0)
        }
    };
    let (step_x, inv_dx, off_x) = axis(dx);
    let (step_y, inv_dy, off_y) = axis(dy);
    // t of the next boundary, computed from the boundary's integer index each
    // time (no accumulated drift): t = (boundary - origin) / d.
    let t_at = |i: usize, off: f64, o: f64, inv: f64| {
        if inv.is_infinite() {
            f64::INFINITY
        } else {
            ((i as f64 + off) * res - o) * inv
        }
    };
    let mut t_max_x = t_at(ix, off_x, x, inv_dx);
    let mut t_max_y = t_at(iy, off_y, y, inv_dy);
    loop {
        let t;
        if t_max_x < t_max_y {
            t = t_max_x;
            let nx = ix as isize + step_x;
            if nx < 0 || nx as usize >= size[0] {
                return t.min(max_range_cm);
            }
            ix = nx as usize;
            t_max_x = t_at(ix, off_x, x, inv_dx);
        } else {
            t = t_max_y;
            let ny = iy as isize + step_y;
            if ny < 0 || ny as usize >= size[1] {
                return t.min(max_range_cm);
            }
            iy = ny as usize;
            t_max_y = t_at(iy, off_y, y, inv_dy);
        }
        if t >= max_range_cm {
            return max_range_cm;
        }
        if blocked(ix, iy) {
            return t;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// 100 x 100 cells of 10 cm, walls on the outer ring of cells: the free
    /// interior is x, y in [10, 990) cm.
    pub(crate) fn box_map() -> OccupancyGrid {
        let n = 100;
        let mut occ = vec![0.0f32; n * n];
        for i in 0..n {
            occ[i] = 1.0;
            occ[(n - 1) * n + i] = 1.0;
            occ[i * n] = 1.0;
            occ[i * n + n - 1] = 1.0;
        }
        OccupancyGrid::new(n, n, 10.0, occ).unwrap()
    }

    /// Exact distance from (x, y) inside the box to its inner wall faces.
    fn box_distance(x: f64, y: f64, th: f64) -> f64 {
        let (s, c) = th.sin_cos();
        let tx = if c > 1e-15 {
            (990.0 - x) / c
        } else if c < -1e-15 {
            (10.0 - x) / c
        } else {
            f64::INFINITY
        };
        let ty = if s > 1e-15 {
            (990.0 - y) / s
        } else if s < -1e-15 {
            (10.0 - y) / s
        } else {
            f64::INFINITY
        };
        tx.min(ty)
    }

    #[test]
    fn hits_known_walls_in_all_octants() {
        let g = box_map();
        for &(x, y) in &[(505.0, 505.0), (123.4, 876.5), (15.0, 15.0), (333.3, 444.4)] {
            for k in 0..64 {
                // 64 headings: every octant, plus the axis and diagonal directions.
                let th = -PI + k as f64 * (2.0 * PI / 64.0);
                let want = box_distance(x, y, th);
                let got = cast_ray(&g, x, y, th, 8183.0, 0.5);
                assert!(
                    (got - want).abs() < 1e-9,
                    "({x},{y}) th {th}: got {got}, want {want}"
                );
            }
        }
    }

    #[test]
    fn along_grid_lines() {
        let g = box_map();
        // Origin on a cell boundary (x = 500 is a grid line), rays along it.
        for (th, want) in [
            (PI / 2.0, 485.0),
            (-PI / 2.0, 495.0),
            (0.0, 490.0),
            (PI, 490.0),
        ] {
            let got = cast_ray(&g, 500.0, 505.0, th, 8183.0, 0.5);
            assert!((got - want).abs() < 1e-9, "th {th}: {got} vs {want}");
        }
        // y = 500 is a grid line too: rays along it.
        for (th, want) in [(0.0, 485.0), (PI, 495.0)] {
            let got = cast_ray(&g, 505.0, 500.0, th, 8183.0, 0.5);
            assert!((got - want).abs() < 1e-9, "th {th}: {got} vs {want}");
        }
        // Origin on a grid corner, along the diagonal through grid corners.
        let got = cast_ray(&g, 500.0, 500.0, PI / 4.0, 8183.0, 0.5);
        assert!((got - 490.0 * 2f64.sqrt()).abs() < 1e-9, "{got}");
        let got = cast_ray(&g, 500.0, 500.0, -3.0 * PI / 4.0, 8183.0, 0.5);
        assert!((got - 490.0 * 2f64.sqrt()).abs() < 1e-9, "{got}");
    }

    #[test]
    fn single_cell_obstacle_and_clipping() {
        let mut occ = vec![0.0f32; 50 * 10];
        occ[5 * 50 + 40] = 0.9; // cell (40, 5): x in [400, 410)
        let g = OccupancyGrid::new(50, 10, 10.0, occ).unwrap();
        assert!((cast_ray(&g, 55.0, 55.0, 0.0, 8183.0, 0.5) - 345.0).abs() < 1e-9);
        assert_eq!(
            cast_ray(&g, 55.0, 55.0, 0.0, 100.0, 0.5),
            100.0,
            "clipped at max range"
        );
        assert!(
            (cast_ray(&g, 55.0, 55.0, 0.0, 8183.0, 0.95) - 445.0).abs() < 1e-9,
            "threshold; map edge blocks"
        );
    }

    #[test]
    fn unknown_blocks_and_start_inside_obstacle() {
        let mut occ = vec![0.0f32; 20];
        occ[10] = -1.0;
        let g = OccupancyGrid::new(20, 1, 10.0, occ).unwrap();
        assert!((cast_ray(&g, 5.0, 5.0, 0.0, 8183.0, 0.5) - 95.0).abs() < 1e-9);
        assert_eq!(cast_ray(&g, 105.0, 5.0, 0.0, 8183.0, 0.5), 0.0);
        assert_eq!(cast_ray(&g, -5.0, 5.0, 0.0, 8183.0, 0.5), 0.0);
        assert_eq!(cast_ray(&g, f64::NAN, 5.0, 0.0, 8183.0, 0.5), 0.0);
    }

    #[test]
    fn diagonal_wall_does_not_leak() {
        // Cells (i, i) occupied: an 8-connected diagonal wall.
        let n = 30;
        let mut occ = vec![0.0f32; n * n];
        for i in 0..n {
            occ[i * n + i] = 1.0;
        }
        let g = OccupancyGrid::new(n, n, 10.0, occ).unwrap();
        // From below the diagonal, heading up-left across it: must stop at the wall.
        let r = cast_ray(&g, 205.0, 55.0, 3.0 * PI / 4.0, 8183.0, 0.5);
        assert!(r < 120.0, "{r}");
    }
}
