//! The beam model's per-particle sum with AVX2 gathers, for scans whose
//! beams sit on heading-bin centres (`ScanLikelihood`'s aligned path: every
//! Wean scan).
//!
//! **Same result, bit for bit, as the portable loop**: the same table entry,
//! row index and `f32` value per beam, summed in the same tree: four f64
//! accumulators, beam `4q + j` into accumulator `j` in order of `q`, then
//! `(acc_0 + acc_1) + (acc_2 + acc_3)`; the caller adds the last `< 4` beams
//! one by one as before. Eight beams per step: their four-lane halves are
//! added to the accumulators one after the other, which is the portable
//! order. When the number of whole quads is odd, [`Lanes`] ends with four
//! padding beams that read a `0.0` table slot (`x + 0.0 == x`; no `ln p` is
//! `-0.0`). Proptested against the portable loop (`avx2_matches_portable`).
//!
//! Why: on baseline x86-64 the portable loop spends about 6 cycles per beam
//! (a dependent chain of two loads, the clamp and the add per beam); here the
//! range-table loads and the row loads are two 8-lane gathers per eight
//! beams. Measured with `cargo bench -p pf-core --bench filter --
//! sensor_models` (RESULTS.md).
//!
//! Memory safety is by construction: every gathered index is clamped into
//! its slice in the kernel (two instructions per eight beams).
#![allow(unsafe_code)]

use std::arch::x86_64::*;

/// The aligned beams of one scan, structure of arrays in blocks of eight
/// beams: per block the eight heading-bin steps (`[0, bins)`), the eight
/// rows' first expected ranges, their last indices and where they start in
/// the lookup table. A multiple of eight long (see the module docs for the
/// padding).
#[derive(Clone, Debug, Default)]
pub(super) struct Lanes {
    blocks: Vec<i32>,
    len: usize,
}

/// `i32`s per block of [`Lanes`].
const BLOCK: usize = 32;

impl Lanes {
    /// Empties the lanes (keeps the buffer).
    pub fn clear(&mut self) {
        self.blocks.clear();
        self.len = 0;
    }

    /// Appends one beam.
    pub fn push(&mut self, step: i32, lo: i32, last: i32, base: i32) {
        let (block, lane) = (self.len / 8, self.len % 8);
        if lane == 0 {
            self.blocks.resize((block + 1) * BLOCK, 0);
        }
        for (field, v) in [step, lo, last, base].into_iter().enumerate() {
            self.blocks[block * BLOCK + field * 8 + lane] = v;
        }
        self.len += 1;
    }

    /// Number of beams, padding included.
    pub fn len(&self) -> usize {
        self.len
    }
}

/// `(acc_0 + acc_1) + (acc_2 + acc_3)` of the portable aligned loop over the
/// beams of `lanes`, for a laser in the cell of table row `row` with nearest
/// heading bin `b0`. `None` if the CPU lacks AVX2 or the inputs are not as
/// the kernel needs (the caller then runs the portable loop).
#[inline]
pub(super) fn sum_aligned(
    row: &[u16],
    b0: usize,
    lanes: &Lanes,
    lut: &[f32],
    avx2: bool,
) -> Option<f64> {
    let bins = row.len();
    let n = lanes.len();
    let fits = |v: usize| v < i32::MAX as usize;
    let ok = avx2
        && bins >= 2
        && b0 < bins
        && fits(bins)
        && !lut.is_empty()
        && fits(lut.len())
        && n.is_multiple_of(8)
        && lanes.blocks.len() == n / 8 * BLOCK;
    if !ok {
        return None;
    }
    // SAFETY: AVX2 is present (`avx2` comes from `crate::sensor::avx2_available()`); the blocks
    // hold `n / 8` whole blocks; every gather index is
    // clamped into its slice inside the kernel (see there).
    Some(unsafe { sum_aligned_avx2(row, b0, lanes, lut) })
}

#[target_feature(enable = "avx2")]
unsafe fn sum_aligned_avx2(row: &[u16], b0: usize, lanes: &Lanes, lut: &[f32]) -> f64 {
    let bins = row.len() as i32;
    let vb0 = _mm256_set1_epi32(b0 as i32);
    let vbins = _mm256_set1_epi32(bins);
    let last_bin = _mm256_set1_epi32(bins - 1);
    let last_slot = _mm256_set1_epi32(lut.len() as i32 - 1);
    let zero = _mm256_setzero_si256();
    let low16 = _mm256_set1_epi32(0xffff);
    let sixteen = _mm256_set1_epi32(16);
    let row_ptr = row.as_ptr() as *const i32;
    let lut_ptr = lut.as_ptr();
    let mut acc = _mm256_setzero_pd();
    for block in lanes.blocks.chunks_exact(BLOCK) {
        // The eight values of field `f` (0 step, 1 lo, 2 last, 3 base).
        let load = |f: usize| -> __m256i {
            let v = &block[f * 8..f * 8 + 8];
            // SAFETY: `v` holds eight i32.
            unsafe { _mm256_loadu_si256(v.as_ptr() as *const __m256i) }
        };
        // Heading bin b0 + step, wrapped once (both are below `bins`), and
        // clamped into the row for safety.
        let bin = _mm256_add_epi32(vb0, load(0));
        let wrap = _mm256_and_si256(_mm256_cmpgt_epi32(bin, last_bin), vbins);
        let bin = _mm256_min_epu32(_mm256_sub_epi32(bin, wrap), last_bin);
        // The u16 at `bin` is the high half of the 4 bytes at byte 2 bin - 2
        // (the low half at bin 0): reads stay inside the row (bins >= 2).
        let bytes = _mm256_max_epi32(
            _mm256_sub_epi32(_mm256_add_epi32(bin, bin), _mm256_set1_epi32(2)),
            zero,
        );
        let shift = _mm256_and_si256(_mm256_cmpgt_epi32(bin, zero), sixteen);
        // SAFETY: 0 <= bytes <= 2 bins - 4, so bytes..bytes + 4 is inside `row`.
        let words = unsafe { _mm256_i32gather_epi32::<1>(row_ptr, bytes) };
        let e = _mm256_and_si256(_mm256_srlv_epi32(words, shift), low16);
        // (e - lo).clamp(0, last) into the beam's row.
        let idx = _mm256_sub_epi32(e, load(1));
        let idx = _mm256_max_epi32(_mm256_min_epi32(idx, load(2)), zero);
        let slot = _mm256_add_epi32(load(3), idx);
        let slot = _mm256_min_epu32(slot, last_slot);
        // SAFETY: slot <= lut.len() - 1.
        let v = unsafe { _mm256_i32gather_ps::<4>(lut_ptr, slot) };
        acc = _mm256_add_pd(acc, _mm256_cvtps_pd(_mm256_castps256_ps128(v)));
        acc = _mm256_add_pd(acc, _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(v)));
    }
    // [acc0 + acc1, acc2 + acc3], then their sum.
    let h = _mm_hadd_pd(_mm256_castpd256_pd128(acc), _mm256_extractf128_pd::<1>(acc));
    _mm_cvtsd_f64(h) + _mm_cvtsd_f64(_mm_unpackhi_pd(h, h))
}
