//! The likelihood field's per-particle sum of cell codes with AVX2
//! gathers ([`super::cells`]), eight points per instruction.
//!
//! **Same result as the portable loop**: the same `f32` operations per
//! point in the same order (`(x + c f) - s l`, `(y + s f) + c l`, no fused
//! multiply-add, the bounds test, truncation, `y * width + x`), and the
//! codes add up in integers, so any order gives the same sum; proptested
//! (`avx2_kernel_equals_the_portable_loop`).
//!
//! Why: the portable loop is compiled for baseline x86-64 (SSE2, no gather);
//! here eight points' arithmetic runs per instruction and their codes are
//! one masked gather (lanes off the map read nothing and get the off-map
//! code). Measured with `cargo bench -p pf-core --bench filter --
//! sensor_models` (RESULTS.md).
//!
//! The one `unsafe` module of the field: intrinsics that read memory
//! through an index vector. Memory safety is by construction and checked
//! once per call, see [`sum_codes`].
#![allow(unsafe_code)]

use super::cells::{Dims, Laser, QuantisedGrid};
use std::arch::x86_64::*;

/// Most points per call: each of the eight `u32` lanes then adds at most
/// `2^16` codes below `2^16`, which cannot overflow.
const MAX_POINTS: usize = 1 << 19;

/// True if the kernel may read `grid` of `dims`: every index it gathers is
/// a cell (`< width * height`) or the sentinel, two codes (four bytes) are
/// readable there, and indices fit an `i32`.
fn readable(grid: &QuantisedGrid, dims: Dims) -> bool {
    dims.width
        .checked_mul(dims.height)
        .is_some_and(|cells| cells < i32::MAX as usize && grid.codes().len() >= cells + 2)
}

/// The sum of the codes of the points `(forward[k], left[k])` seen from
/// `laser`, as [`super::cells::sum_codes`] computes it. `None` if AVX2 is
/// not to be used (`avx2` false), the grid is not laid out as [`readable`]
/// wants, or there are too many points (the caller then runs the portable
/// loop).
#[inline]
pub(super) fn sum_codes(
    grid: &QuantisedGrid,
    dims: Dims,
    laser: Laser,
    forward: &[f32],
    left: &[f32],
    avx2: bool,
) -> Option<u64> {
    if !avx2 || !readable(grid, dims) || forward.len() != left.len() || forward.len() > MAX_POINTS {
        return None;
    }
    // SAFETY: AVX2 is present (`avx2` comes from
    // `crate::sensor::avx2_available()`); every gathered lane is a cell of
    // the grid (the bounds test masks the others), two codes readable there
    // (`readable`).
    Some(unsafe { sum_codes_avx2(grid, dims, laser, forward, left) })
}

#[target_feature(enable = "avx2")]
fn sum_codes_avx2(
    grid: &QuantisedGrid,
    dims: Dims,
    laser: Laser,
    forward: &[f32],
    left: &[f32],
) -> u64 {
    let (x, y) = (_mm256_set1_ps(laser.x), _mm256_set1_ps(laser.y));
    let (s, c) = (_mm256_set1_ps(laser.s), _mm256_set1_ps(laser.c));
    let (w, h) = (
        _mm256_set1_ps(dims.width as f32),
        _mm256_set1_ps(dims.height as f32),
    );
    let width = _mm256_set1_epi32(dims.width as i32);
    let off = _mm256_set1_epi32(i32::from(grid.off_map_code()));
    let low = _mm256_set1_epi32(0xffff);
    let mut acc = _mm256_setzero_si256();
    let n = forward.len();
    // Whole blocks of eight with plain loads and no lane mask (the masked
    // loads and the per-block lane test were a fifth of the kernel's time:
    // 0.50 -> 0.41 ns per point in a stand-alone copy of it, lfspeed2), then
    // the last partial block masked.
    let whole = n - n % 8;
    let mut k = 0;
    while k < whole {
        // SAFETY: `k + 8 <= whole <= n`, inside both slices (equal lengths,
        // checked by the caller).
        let (f, l) = unsafe {
            (
                _mm256_loadu_ps(forward.as_ptr().add(k)),
                _mm256_loadu_ps(left.as_ptr().add(k)),
            )
        };
        let gx = _mm256_sub_ps(_mm256_add_ps(x, _mm256_mul_ps(c, f)), _mm256_mul_ps(s, l));
        let gy = _mm256_add_ps(_mm256_add_ps(y, _mm256_mul_ps(s, f)), _mm256_mul_ps(c, l));
        let (read, idx) = cell_indices(gx, gy, w, h, width);
        // SAFETY: the lanes `read` selects are cells of the grid, whose four
        // bytes from there are readable (`readable`); the others are not
        // read and take `off` (off the map).
        let v = unsafe {
            _mm256_mask_i32gather_epi32::<2>(off, grid.codes().as_ptr() as *const i32, idx, read)
        };
        acc = _mm256_add_epi32(acc, _mm256_and_si256(v, low));
        k += 8;
    }
    let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    while k < n {
        // The lanes past `n` load nothing, read nothing and add 0.
        let valid = _mm256_cmpgt_epi32(_mm256_set1_epi32((n - k).min(8) as i32), lane);
        // SAFETY: `k < n`, and the lanes `valid` selects are `k..min(k + 8,
        // n)`, inside both slices (equal lengths, checked by the caller).
        let (f, l) = unsafe {
            (
                _mm256_maskload_ps(forward.as_ptr().add(k), valid),
                _mm256_maskload_ps(left.as_ptr().add(k), valid),
            )
        };
        let gx = _mm256_sub_ps(_mm256_add_ps(x, _mm256_mul_ps(c, f)), _mm256_mul_ps(s, l));
        let gy = _mm256_add_ps(_mm256_add_ps(y, _mm256_mul_ps(s, f)), _mm256_mul_ps(c, l));
        let (inside, idx) = cell_indices(gx, gy, w, h, width);
        let read = _mm256_and_si256(inside, valid);
        // SAFETY: the lanes `read` selects are cells of the grid, whose four
        // bytes from there are readable (`readable`); the others are not
        // read and take `off` (valid lanes off the map) or 0 (past `n`).
        let v = unsafe {
            _mm256_mask_i32gather_epi32::<2>(
                _mm256_and_si256(off, valid),
                grid.codes().as_ptr() as *const i32,
                idx,
                read,
            )
        };
        acc = _mm256_add_epi32(acc, _mm256_and_si256(v, low));
        k += 8;
    }
    lanes_sum(acc)
}

/// Eight points' lanes inside the `w x h` grid (all bits set) and their cells
/// `gy * width + gx` (truncated; meaningless outside).
#[target_feature(enable = "avx2")]
#[inline]
fn cell_indices(
    gx: __m256,
    gy: __m256,
    w: __m256,
    h: __m256,
    width: __m256i,
) -> (__m256i, __m256i) {
    let zero = _mm256_setzero_ps();
    let inside = _mm256_and_ps(
        _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_GE_OQ>(gx, zero),
            _mm256_cmp_ps::<_CMP_LT_OQ>(gx, w),
        ),
        _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_GE_OQ>(gy, zero),
            _mm256_cmp_ps::<_CMP_LT_OQ>(gy, h),
        ),
    );
    let idx = _mm256_add_epi32(
        _mm256_mullo_epi32(_mm256_cvttps_epi32(gy), width),
        _mm256_cvttps_epi32(gx),
    );
    (_mm256_castps_si256(inside), idx)
}

/// The sum of eight `u32` lanes.
#[target_feature(enable = "avx2")]
#[inline]
fn lanes_sum(acc: __m256i) -> u64 {
    let mut lanes = [0u32; 8];
    // SAFETY: `lanes` holds 32 bytes.
    unsafe { _mm256_storeu_si256(lanes.as_mut_ptr() as *mut __m256i, acc) };
    lanes.iter().map(|&v| u64::from(v)).sum()
}

/// The snapped model's sum (`snap.rs`): the codes of the cells `(cx +
/// dx_k, cy + dy_k)`, the off-map code off the grid. `None` as
/// [`sum_codes`].
#[inline]
pub(super) fn sum_offsets(
    grid: &QuantisedGrid,
    dims: Dims,
    (cx, cy): (i32, i32),
    dx: &[i32],
    dy: &[i32],
    avx2: bool,
) -> Option<u64> {
    if !avx2 || !readable(grid, dims) || dx.len() != dy.len() || dx.len() > MAX_POINTS {
        return None;
    }
    // SAFETY: AVX2 is present (`avx2` comes from
    // `crate::sensor::avx2_available()`); every gathered index is a cell
    // inside the grid or the sentinel (blended in the kernel), readable as
    // `readable` checked.
    Some(unsafe { sum_offsets_avx2(grid, dims, cx, cy, dx, dy) })
}

#[target_feature(enable = "avx2")]
fn sum_offsets_avx2(
    grid: &QuantisedGrid,
    dims: Dims,
    cx: i32,
    cy: i32,
    dx: &[i32],
    dy: &[i32],
) -> u64 {
    let (w, h) = (dims.width as i32, dims.height as i32);
    let (wv, hv) = (_mm256_set1_epi32(w), _mm256_set1_epi32(h));
    let minus_one = _mm256_set1_epi32(-1);
    let sentinel = _mm256_set1_epi32(w * h);
    let (cxv, cyv) = (_mm256_set1_epi32(cx), _mm256_set1_epi32(cy));
    let low = _mm256_set1_epi32(0xffff);
    let mut acc = _mm256_setzero_si256();
    let mut xs = dx.chunks_exact(8);
    let mut ys = dy.chunks_exact(8);
    for (a, b) in (&mut xs).zip(&mut ys) {
        // SAFETY: `a` and `b` hold eight i32 each.
        let (a, b) = unsafe {
            (
                _mm256_loadu_si256(a.as_ptr() as *const __m256i),
                _mm256_loadu_si256(b.as_ptr() as *const __m256i),
            )
        };
        let x = _mm256_add_epi32(cxv, a);
        let y = _mm256_add_epi32(cyv, b);
        let inside = _mm256_and_si256(
            _mm256_and_si256(_mm256_cmpgt_epi32(x, minus_one), _mm256_cmpgt_epi32(wv, x)),
            _mm256_and_si256(_mm256_cmpgt_epi32(y, minus_one), _mm256_cmpgt_epi32(hv, y)),
        );
        // Off the grid the product may wrap: it is replaced by the sentinel.
        let i = _mm256_add_epi32(_mm256_mullo_epi32(y, wv), x);
        let idx = _mm256_blendv_epi8(sentinel, i, inside);
        // SAFETY: idx is a cell of the grid or the sentinel, four bytes
        // readable from there (`readable`).
        let v = unsafe { _mm256_i32gather_epi32::<2>(grid.codes().as_ptr() as *const i32, idx) };
        acc = _mm256_add_epi32(acc, _mm256_and_si256(v, low));
    }
    let tail =
        super::snap::sum_offsets_portable(grid, dims, (cx, cy), xs.remainder(), ys.remainder());
    lanes_sum(acc) + tail
}
