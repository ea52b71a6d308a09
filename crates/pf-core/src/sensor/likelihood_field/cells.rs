//! The likelihood field's cells: each cell's `ln p` quantised to a `u16`
//! code, `ln p = top - step * code`, and the per-point sum over them.
//!
//! **Why quantised** (`cargo bench -p pf-core --bench filter --
//! sensor_models`, RESULTS.md 2026-12-18 "lfvec"): per particle the field
//! reads one cell per endpoint and free-space point, scattered, so the
//! kernel is bound by its gathers and, on a uniform cloud, by the cache.
//! Two bytes per cell make both grids of the Wean map 2 x 1.28 MB (the
//! `f32` cells were 2 x 2.56 MB; this Xeon has 2 MB of L2 per core), and
//! the codes add up in integers: the sum of a particle's codes is exact, so
//! it is the same whatever the order, lane count or thread count (the
//! portable loop, the AVX2 kernel and the snapped memo agree bit for bit
//! by construction, not by replaying one summation tree).
//!
//! **Error**: `step = (top - bottom) / 65535` over the grid's values and
//! its off-map value, so each cell's `ln p` is within `step / 2` of the
//! model's (3.4e-5 nats for the default endpoints' 4.5-nat range), and a
//! scan's sum within `points * step / 2` of the exact one
//! ([`QuantisedGrid::max_error`]). `top` is the largest value: for the
//! free-space points, 0 in free space, which stays exactly 0.

/// One quantised grid of `width x height` cells.
#[derive(Clone, Debug)]
pub(super) struct QuantisedGrid {
    /// Row-major codes, then the off-map sentinel at `width * height`, then
    /// one padding code (a 4-byte AVX2 gather at the sentinel stays inside).
    codes: Vec<u16>,
    /// `ln p` of code 0 (the grid's largest value).
    top: f64,
    /// `ln p` per code step.
    step: f64,
    /// The sentinel's index, `width * height`.
    sentinel: usize,
}

impl QuantisedGrid {
    /// The grid of the cells' squared distances `squared` (clamped to
    /// `cap`, whose `ln p` every larger distance shares): cell `i` holds the
    /// code of `lnp(min(squared[i], cap))`, the sentinel that of `off_map`.
    pub(super) fn new(squared: &[u32], cap: u32, lnp: impl Fn(u32) -> f64, off_map: f64) -> Self {
        let values: Vec<f64> = (0..=cap).map(lnp).collect();
        let (top, bottom) = values
            .iter()
            .fold((off_map, off_map), |(t, b), &v| (t.max(v), b.min(v)));
        let step = if top > bottom {
            (top - bottom) / f64::from(u16::MAX)
        } else {
            1.0
        };
        let code = |v: f64| ((top - v) / step).round().clamp(0.0, f64::from(u16::MAX)) as u16;
        let table: Vec<u16> = values.iter().map(|&v| code(v)).collect();
        let codes = squared
            .iter()
            .map(|&d2| table[d2.min(cap) as usize])
            .chain([code(off_map), 0])
            .collect();
        Self {
            codes,
            top,
            step,
            sentinel: squared.len(),
        }
    }

    /// The codes, the sentinel and its padding.
    pub(super) fn codes(&self) -> &[u16] {
        &self.codes
    }

    /// The code of cell `i` (`width * height`: off the map).
    #[inline(always)]
    pub(super) fn code(&self, i: usize) -> u16 {
        self.codes[i]
    }

    /// The off-map code.
    #[inline(always)]
    pub(super) fn off_map_code(&self) -> u16 {
        self.codes[self.sentinel]
    }

    /// `ln p` of a code.
    #[cfg(test)]
    pub(super) fn value(&self, code: u16) -> f64 {
        self.top - self.step * f64::from(code)
    }

    /// `sum_k ln p` of `points` codes whose sum is `codes`.
    #[inline(always)]
    pub(super) fn total(&self, points: usize, codes: u64) -> f64 {
        self.top * points as f64 - self.step * codes as f64
    }

    /// The most a cell's `ln p` differs from the model's: half a step.
    pub(super) fn max_error(&self) -> f64 {
        self.step / 2.0
    }

    /// Bytes of the codes.
    pub(super) fn memory_bytes(&self) -> usize {
        self.codes.len() * 2
    }
}

/// The grid's size as the per-point arithmetic compares it.
#[derive(Clone, Copy, Debug)]
pub(super) struct Dims {
    /// Width in cells.
    pub width: usize,
    /// Height in cells.
    pub height: usize,
}

/// A laser in cells (`x`, `y`) with heading `(s, c) = sin_cos(theta)`, in
/// the `f32` arithmetic of the per-point loop.
#[derive(Clone, Copy, Debug)]
pub(super) struct Laser {
    /// x, cells.
    pub x: f32,
    /// y, cells.
    pub y: f32,
    /// `sin(theta)`.
    pub s: f32,
    /// `cos(theta)`.
    pub c: f32,
}

/// The cell of a point `f` cells ahead of and `l` cells left of `laser`,
/// `None` off the map (and for NaN): `gx = (x + c f) - s l` and
/// `gy = (y + s f) + c l` in `f32`, with no fused multiply-add, so that every
/// CPU and the AVX2 kernel round alike; then the whole cells of a point
/// inside (truncation is floor there).
#[inline(always)]
pub(super) fn cell_of(dims: Dims, laser: Laser, f: f32, l: f32) -> Option<usize> {
    let gx = (laser.x + laser.c * f) - laser.s * l;
    let gy = (laser.y + laser.s * f) + laser.c * l;
    let inside = (gx >= 0.0) & (gx < dims.width as f32) & (gy >= 0.0) & (gy < dims.height as f32);
    // Through i32: Rust's saturating f32 -> usize is a slow sequence on x86-64.
    inside.then(|| gy as i32 as usize * dims.width + gx as i32 as usize)
}

/// The sum of the codes of the points `(forward[k], left[k])` seen from
/// `laser` (the portable loop; the AVX2 kernel gives the same integer).
///
/// In blocks of eight: first every point's cell (off the map: the
/// sentinel, branch-free, which the compiler vectorises), then the loads.
#[inline(always)]
pub(super) fn sum_codes(
    grid: &QuantisedGrid,
    dims: Dims,
    laser: Laser,
    forward: &[f32],
    left: &[f32],
) -> u64 {
    let index = |f: f32, l: f32| cell_of(dims, laser, f, l).unwrap_or(grid.sentinel);
    let mut sum = 0u64;
    let mut fwd = forward.chunks_exact(8);
    let mut lft = left.chunks_exact(8);
    for (f, l) in (&mut fwd).zip(&mut lft) {
        let mut idx = [0usize; 8];
        for ((i, &f), &l) in idx.iter_mut().zip(f).zip(l) {
            *i = index(f, l);
        }
        sum += idx.iter().map(|&i| u64::from(grid.code(i))).sum::<u64>();
    }
    for (&f, &l) in fwd.remainder().iter().zip(lft.remainder()) {
        sum += u64::from(grid.code(index(f, l)));
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_within_half_a_step_and_the_top_is_exact() {
        // ln p falling from 0 to -4.5 over 100 squared distances, off the map -6.
        let lnp = |d2: u32| -(f64::from(d2).sqrt() * 0.45);
        let squared: Vec<u32> = (0..300).map(|i| i % 130).collect();
        let g = QuantisedGrid::new(&squared, 100, lnp, -6.0);
        assert_eq!(g.codes().len(), 302);
        assert_eq!(g.value(g.code(0)), 0.0, "the top is exact");
        assert!((g.value(g.off_map_code()) + 6.0).abs() <= g.max_error());
        assert!((g.max_error() - 3.0 / 65535.0).abs() < 1e-15);
        for (i, &d2) in squared.iter().enumerate() {
            let want = lnp(d2.min(100));
            assert!((g.value(g.code(i)) - want).abs() <= g.max_error() * (1.0 + 1e-9));
        }
        let codes = (0..5).map(|i| u64::from(g.code(i))).sum();
        let exact: f64 = (0..5).map(|i| g.value(g.code(i))).sum();
        assert!((g.total(5, codes) - exact).abs() < 1e-12);
        // A constant grid: one value, exactly.
        let flat = QuantisedGrid::new(&squared, 100, |_| -2.0, -2.0);
        assert_eq!(flat.total(3, 0), -6.0);
    }

    #[test]
    fn cell_of_truncates_inside_and_rejects_outside() {
        let dims = Dims {
            width: 10,
            height: 5,
        };
        let at = |x: f32, y: f32| {
            cell_of(
                dims,
                Laser {
                    x,
                    y,
                    s: 0.0,
                    c: 1.0,
                },
                0.0,
                0.0,
            )
        };
        assert_eq!(at(9.99, 4.5), Some(49));
        assert_eq!(at(0.0, 0.0), Some(0));
        assert_eq!(at(3.0, 2.0), Some(23));
        for (x, y) in [
            (-0.01, 1.0),
            (10.0, 1.0),
            (1.0, 5.0),
            (f32::NAN, 1.0),
            (f32::INFINITY, 1.0),
        ] {
            assert_eq!(at(x, y), None, "({x}, {y})");
        }
    }
}
