//! The likelihood field's per-particle beam sum with AVX2 gathers, for the
//! byte-coded and the `f32` field ([`super::CellStorage`]).
//!
//! **Same result, bit for bit, as the portable
//! `FieldScanLikelihood::sum`**: the same f64 operations in the same order
//! per beam (`(lx + c f) - s l`, `(ly + s f) + c l`, floor, the bounds test,
//! `fy * width + fx`), the same `f32` table values, and the same summation
//! tree per block of eight beams: `p_j = v_j + v_{j+4}`, then
//! `(p_0 + p_1) + (p_2 + p_3)` added to the running sum; the remainder beams
//! one by one. Rust never fuses a multiply and an add on its own, so
//! enabling AVX2 changes no rounding. Proptested against the portable path
//! (`avx2_matches_portable`).
//!
//! Why: the portable loop is compiled for baseline x86-64 (SSE2: two f64
//! lanes, no gather, `floor` by arithmetic) and spends about 8 cycles per
//! beam; here four beams' endpoint arithmetic runs per instruction and the
//! byte and table loads are two 8-lane gathers per eight beams. Measured with
//! `cargo bench -p pf-core --bench filter -- sensor_models` (RESULTS.md).
//!
//! The one `unsafe` module of pf-core: intrinsics that read memory through
//! an index vector. Memory safety is by construction and checked once per
//! call, see [`sum_cells`].
#![allow(unsafe_code)]

use std::arch::x86_64::*;

/// What the kernel reads per cell `y * width + x` (the off-map sentinel at
/// `width * height`).
#[derive(Clone, Copy, Debug)]
pub(super) enum Codes<'a> {
    /// A byte code per cell and `ln p` per code; at least three bytes after
    /// the sentinel (a 4-byte gather at the sentinel stays inside).
    U8(&'a [u8], &'a [f32; 256]),
    /// `ln p` per cell (one gather instead of two).
    F32(&'a [f32]),
}

/// The grid the kernel reads.
#[derive(Clone, Copy, Debug)]
pub(super) struct ByteGrid<'a> {
    /// Width in cells.
    pub width: usize,
    /// Height in cells.
    pub height: usize,
    /// The cells, laid out as [`Codes`] says.
    pub codes: Codes<'a>,
}

impl ByteGrid<'_> {
    /// The sentinel index, if the grid is laid out as the kernel needs
    /// (padding present, indices fit an `i32`).
    fn sentinel(&self) -> Option<usize> {
        let sentinel = self.width.checked_mul(self.height)?;
        let readable = match self.codes {
            Codes::U8(c, _) => c.len() >= sentinel + 4,
            Codes::F32(c) => c.len() > sentinel,
        };
        (sentinel < i32::MAX as usize && readable).then_some(sentinel)
    }
}

/// `sum_beams ln p(cell of endpoint)` for a laser at `(lx, ly)` cells
/// with heading `(s, c) = sin_cos(theta)`; beam `k` ends `forward[k]` cells
/// ahead and `left[k]` cells to the left. `None` if the CPU lacks AVX2 or
/// the grid is not laid out as [`ByteGrid`] says (the caller then runs the
/// portable loop).
#[inline]
#[allow(clippy::too_many_arguments)]
pub(super) fn sum_cells(
    grid: ByteGrid<'_>,
    lx: f64,
    ly: f64,
    s: f64,
    c: f64,
    forward: &[f64],
    left: &[f64],
    avx2: bool,
) -> Option<f64> {
    let sentinel = grid.sentinel()?;
    if !avx2 || forward.len() != left.len() {
        return None;
    }
    // SAFETY: AVX2 is present (`avx2` comes from `crate::sensor::avx2_available()`), and every
    // gathered cell index is at most `sentinel` (clamped in the kernel),
    // whose 4-byte read ends inside the cells (checked by `sentinel()`);
    // `U8` table indices are bytes (< 256 = lut.len()).
    Some(unsafe { sum_cells_avx2(grid, sentinel, lx, ly, s, c, forward, left) })
}

#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn sum_cells_avx2(
    grid: ByteGrid<'_>,
    sentinel: usize,
    lx: f64,
    ly: f64,
    s: f64,
    c: f64,
    forward: &[f64],
    left: &[f64],
) -> f64 {
    let k = Consts {
        width: _mm256_set1_pd(grid.width as f64),
        height: _mm256_set1_pd(grid.height as f64),
        off: _mm256_set1_pd(sentinel as f64),
        lx: _mm256_set1_pd(lx),
        ly: _mm256_set1_pd(ly),
        s: _mm256_set1_pd(s),
        c: _mm256_set1_pd(c),
    };
    let max_index = _mm256_set1_epi32(sentinel as i32);
    let byte = _mm256_set1_epi32(0xff);
    let mut sum = 0.0f64;
    let mut fwd = forward.chunks_exact(8);
    let mut lft = left.chunks_exact(8);
    for (f, l) in (&mut fwd).zip(&mut lft) {
        let (f, l) = (f.as_ptr(), l.as_ptr());
        // SAFETY: `f` and `l` hold eight values each.
        let idx = unsafe { _mm256_set_m128i(index4(&k, f.add(4), l.add(4)), index4(&k, f, l)) };
        let idx = _mm256_min_epu32(idx, max_index);
        // SAFETY: see `sum_cells`: idx <= sentinel.
        let v = unsafe { gather(grid.codes, idx, byte) };
        sum += block_sum(v);
    }
    let dims = (grid.width as f64, grid.height as f64, sentinel as f64);
    for (&f, &l) in fwd.remainder().iter().zip(lft.remainder()) {
        let i = super::cell_index(dims, lx + c * f - s * l, ly + s * f + c * l);
        sum += f64::from(match grid.codes {
            Codes::U8(codes, lut) => lut[usize::from(codes[i])],
            Codes::F32(cells) => cells[i],
        });
    }
    sum
}

/// The cells' `ln p` at eight indices.
///
/// # Safety
/// AVX2 present; every index at most the grid's sentinel, which
/// [`ByteGrid::sentinel`] checked readable (four bytes for `U8`).
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn gather(codes: Codes<'_>, idx: __m256i, byte: __m256i) -> __m256 {
    match codes {
        Codes::U8(codes, lut) => {
            // SAFETY: the caller's: idx <= sentinel, 4 bytes readable there.
            let words = unsafe { _mm256_i32gather_epi32::<1>(codes.as_ptr() as *const i32, idx) };
            let code = _mm256_and_si256(words, byte);
            // SAFETY: code < 256 = lut.len().
            unsafe { _mm256_i32gather_ps::<4>(lut.as_ptr(), code) }
        }
        // SAFETY: the caller's: idx <= sentinel < cells.len().
        Codes::F32(cells) => unsafe { _mm256_i32gather_ps::<4>(cells.as_ptr(), idx) },
    }
}

/// `(v_0 + v_4 + (v_1 + v_5)) + (v_2 + v_6 + (v_3 + v_7))` in f64: one
/// block of the portable loops' summation tree.
#[target_feature(enable = "avx2")]
#[inline]
fn block_sum(v: __m256) -> f64 {
    let p = _mm256_add_pd(
        _mm256_cvtps_pd(_mm256_castps256_ps128(v)),
        _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(v)),
    );
    // [p0 + p1, p2 + p3], then their sum.
    let h = _mm_hadd_pd(_mm256_castpd256_pd128(p), _mm256_extractf128_pd::<1>(p));
    _mm_cvtsd_f64(h) + _mm_cvtsd_f64(_mm_unpackhi_pd(h, h))
}

/// The snapped model's sum (`snap.rs`): `sum_k ln p(cell (cx + dx_k, cy +
/// dy_k))`, the sentinel off the grid. `None` if the CPU lacks AVX2 or the
/// grid is not laid out as [`ByteGrid`] says.
#[inline]
pub(super) fn sum_offsets(
    grid: ByteGrid<'_>,
    cx: i32,
    cy: i32,
    dx: &[i32],
    dy: &[i32],
    avx2: bool,
) -> Option<f64> {
    let sentinel = grid.sentinel()?;
    if !avx2 || dx.len() != dy.len() {
        return None;
    }
    // SAFETY: AVX2 is present (`avx2` comes from `crate::sensor::avx2_available()`);
    // every gathered index is a cell inside the grid or the sentinel
    // (blended in the kernel), readable as `sentinel()` checked.
    Some(unsafe { sum_offsets_avx2(grid, sentinel, cx, cy, dx, dy) })
}

#[target_feature(enable = "avx2")]
fn sum_offsets_avx2(
    grid: ByteGrid<'_>,
    sentinel: usize,
    cx: i32,
    cy: i32,
    dx: &[i32],
    dy: &[i32],
) -> f64 {
    let (w, h) = (grid.width as i32, grid.height as i32);
    let (wv, hv) = (_mm256_set1_epi32(w), _mm256_set1_epi32(h));
    let minus_one = _mm256_set1_epi32(-1);
    let off = _mm256_set1_epi32(sentinel as i32);
    let (cxv, cyv) = (_mm256_set1_epi32(cx), _mm256_set1_epi32(cy));
    let byte = _mm256_set1_epi32(0xff);
    let mut sum = 0.0f64;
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
        let idx = _mm256_blendv_epi8(off, i, inside);
        // SAFETY: idx is a cell of the grid or the sentinel.
        let v = unsafe { gather(grid.codes, idx, byte) };
        sum += block_sum(v);
    }
    for (&a, &b) in xs.remainder().iter().zip(ys.remainder()) {
        let (x, y) = (cx.wrapping_add(a), cy.wrapping_add(b));
        let i = if x >= 0 && x < w && y >= 0 && y < h {
            y as usize * grid.width + x as usize
        } else {
            sentinel
        };
        sum += f64::from(match grid.codes {
            Codes::U8(codes, lut) => lut[usize::from(codes[i])],
            Codes::F32(cells) => cells[i],
        });
    }
    sum
}

/// Per-particle constants of [`index4`], broadcast to four lanes.
struct Consts {
    width: __m256d,
    height: __m256d,
    off: __m256d,
    lx: __m256d,
    ly: __m256d,
    s: __m256d,
    c: __m256d,
}

/// Cell indices of four beams (ending `f[0..4]` ahead and `l[0..4]` left), as
/// `cell_index` computes them.
///
/// # Safety
/// AVX2 present; `f` and `l` point at four readable `f64` each.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn index4(k: &Consts, f: *const f64, l: *const f64) -> __m128i {
    // SAFETY: the caller's.
    let (f, l) = unsafe { (_mm256_loadu_pd(f), _mm256_loadu_pd(l)) };
    let gx = _mm256_sub_pd(
        _mm256_add_pd(k.lx, _mm256_mul_pd(k.c, f)),
        _mm256_mul_pd(k.s, l),
    );
    let gy = _mm256_add_pd(
        _mm256_add_pd(k.ly, _mm256_mul_pd(k.s, f)),
        _mm256_mul_pd(k.c, l),
    );
    let (fx, fy) = (_mm256_floor_pd(gx), _mm256_floor_pd(gy));
    let zero = _mm256_setzero_pd();
    let inside = _mm256_and_pd(
        _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_GE_OQ>(fx, zero),
            _mm256_cmp_pd::<_CMP_LT_OQ>(fx, k.width),
        ),
        _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_GE_OQ>(fy, zero),
            _mm256_cmp_pd::<_CMP_LT_OQ>(fy, k.height),
        ),
    );
    let i = _mm256_blendv_pd(k.off, _mm256_add_pd(_mm256_mul_pd(fy, k.width), fx), inside);
    _mm256_cvttpd_epi32(i)
}
