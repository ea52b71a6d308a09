//! Occupancy grid mapping with known poses (Thrun, Burgard and Fox, *Probabilistic
//! Robotics*, Table 9.1, with the inverse range sensor model of Table 9.2): each cell keeps
//! the log odds of being occupied; every beam lowers it along the ray up to its range and
//! raises it at the hit.
//!
//! Table 9.2 loops over every cell of the perceptual field and finds the beam nearest its
//! bearing; here each beam walks its own cells instead (Bresenham from the laser's cell to
//! the hit's), which gives the same update for cells on a beam and leaves the cells between
//! beams (narrower than a cell within a few metres) alone. The hit cell is the obstacle of
//! thickness alpha = one cell. Pure computation, no I/O.

/// The mapping parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MappingParams {
    /// Cell size, m.
    pub resolution_m: f64,
    /// Readings at or beyond this are no hit: the ray clears cells up to it, marks none, m.
    pub max_range_m: f64,
    /// P(occupied) for the hit cell (Table 9.2's `l_occ = log(p / (1 - p))`).
    pub p_hit: f64,
    /// P(occupied) for the cells the beam passed (`l_free`).
    pub p_miss: f64,
    /// The log odds are clamped to +-this, so that a cell can change its mind.
    pub clamp_log_odds: f64,
}

impl Default for MappingParams {
    fn default() -> Self {
        Self {
            resolution_m: 0.05,
            max_range_m: 30.0,
            p_hit: 0.9,
            p_miss: 0.4,
            clamp_log_odds: 10.0,
        }
    }
}

/// A laser pose in the map frame, m and rad.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LaserPose {
    /// x, m.
    pub x_m: f64,
    /// y, m.
    pub y_m: f64,
    /// Heading, rad.
    pub theta_rad: f64,
}

/// A log-odds grid with its lower-left corner at `origin`.
#[derive(Clone, Debug, PartialEq)]
pub struct LogOddsGrid {
    /// Cells per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// x of the lower-left corner, m.
    pub origin_x_m: f64,
    /// y of the lower-left corner, m.
    pub origin_y_m: f64,
    params: MappingParams,
    log_odds: Vec<f32>,
    observed: Vec<bool>,
}

fn logit(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}

impl LogOddsGrid {
    /// An empty grid (prior 0.5 everywhere) covering `[min, max]` in x and y.
    pub fn covering(min: (f64, f64), max: (f64, f64), params: MappingParams) -> Self {
        let r = params.resolution_m;
        // A whole number of cells, rounded to the nanometre so that the YAML states
        // -19.95 rather than -399 * 0.05 = -19.950000000000003.
        let corner = |v: f64| ((v / r).floor() * r * 1e9).round() / 1e9;
        let origin = (corner(min.0), corner(min.1));
        let width = (((max.0 - origin.0) / r).ceil() as usize).max(1);
        let height = (((max.1 - origin.1) / r).ceil() as usize).max(1);
        Self {
            width,
            height,
            origin_x_m: origin.0,
            origin_y_m: origin.1,
            params,
            log_odds: vec![0.0; width * height],
            observed: vec![false; width * height],
        }
    }

    fn cell(&self, x_m: f64, y_m: f64) -> (i64, i64) {
        let r = self.params.resolution_m;
        (
            ((x_m - self.origin_x_m) / r).floor() as i64,
            ((y_m - self.origin_y_m) / r).floor() as i64,
        )
    }

    fn update(&mut self, cx: i64, cy: i64, delta: f64) {
        if cx < 0 || cy < 0 || cx >= self.width as i64 || cy >= self.height as i64 {
            return;
        }
        let i = cy as usize * self.width + cx as usize;
        let c = self.params.clamp_log_odds;
        self.log_odds[i] = (f64::from(self.log_odds[i]) + delta).clamp(-c, c) as f32;
        self.observed[i] = true;
    }

    /// Integrates one scan (Table 9.1, line 4: `l = l + inverse_sensor_model - l0`, with
    /// `l0 = 0` for the prior 0.5): `ranges[i]` at bearing `start + i * step` from the laser.
    pub fn integrate(&mut self, laser: LaserPose, start_rad: f64, step_rad: f64, ranges: &[f64]) {
        let (l_occ, l_free) = (logit(self.params.p_hit), logit(self.params.p_miss));
        let from = self.cell(laser.x_m, laser.y_m);
        for (i, &z) in ranges.iter().enumerate() {
            if !z.is_finite() || z <= 0.0 {
                continue;
            }
            let hit = z < self.params.max_range_m;
            let reach = z.min(self.params.max_range_m);
            let bearing = laser.theta_rad + start_rad + step_rad * i as f64;
            let end = self.cell(
                laser.x_m + reach * bearing.cos(),
                laser.y_m + reach * bearing.sin(),
            );
            let mut cells = Vec::new();
            bresenham(from, end, &mut cells);
            let last = cells.len().saturating_sub(1);
            for (k, &(cx, cy)) in cells.iter().enumerate() {
                if k == last && hit {
                    self.update(cx, cy, l_occ);
                } else if k < last || !hit {
                    self.update(cx, cy, l_free);
                }
            }
        }
    }

    /// P(occupied) per cell, row-major from the lowest row; -1 where no beam ever passed.
    pub fn occupancy(&self) -> Vec<f32> {
        self.log_odds
            .iter()
            .zip(&self.observed)
            .map(|(&l, &seen)| {
                if seen {
                    (1.0 - 1.0 / (1.0 + f64::from(l).exp())) as f32
                } else {
                    -1.0
                }
            })
            .collect()
    }
}

/// The cells of the digital line from `a` to `b`, both included.
fn bresenham(a: (i64, i64), b: (i64, i64), out: &mut Vec<(i64, i64)>) {
    let (dx, dy) = ((b.0 - a.0).abs(), -(b.1 - a.1).abs());
    let (sx, sy) = ((b.0 - a.0).signum(), (b.1 - a.1).signum());
    let (mut x, mut y, mut err) = (a.0, a.1, dx + dy);
    loop {
        out.push((x, y));
        if (x, y) == b {
            return;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_include_both_ends_and_step_one_cell_at_a_time() {
        let mut cells = Vec::new();
        bresenham((0, 0), (5, -2), &mut cells);
        assert_eq!(cells.first(), Some(&(0, 0)));
        assert_eq!(cells.last(), Some(&(5, -2)));
        assert_eq!(cells.len(), 6);
        for w in cells.windows(2) {
            assert!((w[1].0 - w[0].0).abs() <= 1 && (w[1].1 - w[0].1).abs() <= 1);
        }
    }

    #[test]
    fn the_corner_is_a_whole_number_of_cells_as_the_yaml_states_it() {
        let params = MappingParams {
            resolution_m: 0.05,
            ..MappingParams::default()
        };
        let grid = LogOddsGrid::covering((-19.93, -23.31), (1.0, 1.0), params);
        assert_eq!(
            format!("{}, {}", grid.origin_x_m, grid.origin_y_m),
            "-19.95, -23.35"
        );
        assert!(grid.origin_x_m <= -19.93 && grid.origin_y_m <= -23.31);
    }

    #[test]
    fn a_wall_ahead_is_occupied_and_the_way_there_free() {
        let params = MappingParams {
            resolution_m: 0.1,
            ..MappingParams::default()
        };
        let mut grid = LogOddsGrid::covering((0.0, 0.0), (3.0, 1.0), params);
        let laser = LaserPose {
            x_m: 0.05,
            y_m: 0.55,
            theta_rad: 0.0,
        };
        for _ in 0..3 {
            grid.integrate(laser, 0.0, 0.0, &[2.0]);
        }
        let occ = grid.occupancy();
        let at = |x: f64| occ[5 * grid.width + (x / 0.1) as usize];
        assert!(at(2.05) > 0.9, "{}", at(2.05));
        assert!(at(1.0) < 0.3, "{}", at(1.0));
        assert_eq!(at(2.55), -1.0);
        // A reading at max range clears but marks nothing.
        let mut grid = LogOddsGrid::covering((0.0, 0.0), (3.0, 1.0), params);
        grid.integrate(laser, 0.0, 0.0, &[81.9]);
        assert!(grid.occupancy().iter().all(|&p| p < 0.5));
    }
}
