//! Fast beam-model evaluation: per-scan lookup rows of `ln p(z_i | e)`.
//!
//! Table ranges `e` are whole cm, so for a fixed scan the log-likelihood of
//! beam `i` is a function of an integer: `row_i[e - lo_i]`, one `f32` load
//! per particle-beam instead of `exp` + `ln`. Rows only span the window
//! `[z - W, z + W]` (clamped to `[0, max range]`) where `W` is where the hit
//! Gaussian's contribution drops below `1e-7` of the `z_rand` floor (about
//! 6.6 sigma_hit = 660 cm with Table 1); outside it the value is constant up to
//! that `1e-7`, so the index is clamped to the row. Rows whose short
//! component is not negligible extend to where its normaliser `eta(e)` is 1
//! within `1e-7`.
//!
//! On x86-64 CPUs with AVX2 (checked at run time) the aligned path (beams on
//! heading-bin centres, every Wean scan) gathers eight beams' table entries
//! and row values per step (`fast/avx2.rs`), bit for bit the same sums as the
//! portable loop (proptested); [`ScanLikelihood::set_simd`] turns it off.
//!
//! Most rows are shared and built once: every integer reading `z` with a
//! negligible short component (`z >= 118 cm` with Table 1) uses the same
//! "generic" row, indexed by `e - z`; every max-range reading uses the "max"
//! row. An integer short reading `z` (below that bound) has a row of its own,
//! computed with the reference formula the first time a scan holds `z` and
//! kept for later scans (a real laser repeats the same short readings: on
//! robotdata1 recomputing them every scan was 7 % of the run). Only other
//! readings (non-integer, as from a simulator) get a row computed per scan, in
//! parallel over beams.
//!
//! **Tolerance vs [`super::log_likelihood_reference`]:** per beam at most
//! `f32` rounding of `ln p` (`|ln p| * 2^-24`, at most 3e-6 since
//! `ln p >= LOG_P_MIN = -50`) plus the `1e-7` relative tail cut-off, so
//! `|fast - reference| <= 4e-6` nats per beam (sums are in `f64`). Heading
//! bins are computed as `floor(theta/bin + beam/bin + 1/2)` instead of
//! `floor((theta + beam)/bin + 1/2)`; they can differ only when a beam lies
//! within ~1e-13 rad of a bin boundary.

#[cfg(target_arch = "x86_64")]
mod avx2;
mod laser_cell;

use super::{BeamModel, LOG_P_MIN, log_likelihood_reference, usable};
use crate::params::SensorParams;
use crate::pose::Pose2;
use crate::range_table::RangeTable;
use crate::raycast::BlockMask;
use crate::scan::ScanGeometry;
use rayon::prelude::*;
use std::f64::consts::TAU;

/// Relative size of what the row windows cut off.
const TAIL_EPS: f64 = 1e-7;

/// Most `f32` slots kept for the integer short readings' rows (8 MB); with
/// parameters needing more, the readings beyond get a row per scan instead.
/// Table 1 needs 118 rows of 1322 slots (0.6 MB).
const SHORT_ROWS_MAX_SLOTS: usize = 1 << 21;

/// Particles per rayon task of the memoised evaluation (`evaluate_where`).
const MEMO_CHUNK: usize = 1024;
/// Slots of its memo (a power of two; 8 KB on the stack).
const MEMO_SLOTS: usize = 512;

/// The memo slot of a `(row, bin)` key: Fibonacci hashing, so that the keys
/// of neighbouring cells and bins spread over the slots.
#[inline]
fn memo_slot(key: u64) -> usize {
    (key.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> (64 - MEMO_SLOTS.trailing_zeros())) as usize
}

/// `v.floor() as i64` for every `v` (NaN and the saturation included) without
/// the `floor` library call (x86-64 without SSE4.1 has no rounding
/// instruction): the truncating cast, one less where it rounded up.
#[inline]
pub(crate) fn floor_i64(v: f64) -> i64 {
    let t = v as i64;
    t.saturating_sub(i64::from(t as f64 > v))
}

/// State of one integer short reading's row (`ScanLikelihood::short_state`).
const SHORT_UNSET: u8 = 0;
const SHORT_WANTED: u8 = 1;
const SHORT_READY: u8 = 2;

#[derive(Clone, Copy, Debug)]
struct Beam {
    /// Beam angle in whole bins, in `[0, bins)` (used when all beams are aligned).
    bin_step: u32,
    /// Beam angle in bins, + 1/2 (rounding) + bins (keeps the sum positive).
    bin_offset: f64,
    base: u32,
    lo: i32,
    last: i32,
}

/// The beam model prepared for one scan; evaluate it for many particles.
#[derive(Clone, Debug)]
pub struct ScanLikelihood {
    model: BeamModel,
    laser_offset_cm: f64,
    /// `sensor.range_bias_cm`, subtracted from readings below the max range.
    range_bias_cm: f64,
    subsample: usize,
    window_cm: i32,
    /// Integer readings at or above this use the generic row.
    generic_min_cm: f64,
    /// Beyond this expected range `eta(e) = 1` within TAIL_EPS.
    eta_one_cm: i32,
    e_max: i32,
    max_row: (u32, i32, i32),
    /// Where the integer short readings' rows start in `lut`: the row of
    /// reading `z` is at `short_base + z * stride`, for `z < short_state.len()`.
    short_base: usize,
    /// Per integer short reading: [`SHORT_UNSET`], [`SHORT_WANTED`] (this
    /// scan computes it) or [`SHORT_READY`].
    short_state: Vec<u8>,
    fixed_len: usize,
    stride: usize,
    // Per scan:
    geometry: ScanGeometry,
    bins: usize,
    /// Every beam angle is a whole number of heading bins.
    aligned: bool,
    ranges: Vec<f32>,
    beams: Vec<Beam>,
    custom: Vec<(f64, i32, i32)>,
    lut: Vec<f32>,
    outside_total: f64,
    /// A `0.0` slot of `lut` (the AVX2 kernel's padding beams read it).
    zero_slot: u32,
    /// The aligned beams' whole quads for the AVX2 kernel (`fast/avx2.rs`).
    #[cfg(target_arch = "x86_64")]
    lanes: avx2::Lanes,
    /// The CPU runs the AVX2 kernel; same results either way.
    avx2: bool,
}

impl ScanLikelihood {
    /// Uses only every `factor`-th of the beams it used
    /// (`sensor.beam_subsample` times `factor`) from the next
    /// [`prepare`](Self::prepare) on.
    pub(crate) fn thin_beams(&mut self, factor: usize) {
        self.subsample *= factor.max(1);
    }

    /// Builds the shared rows for these (validated) sensor parameters.
    pub fn new(params: &SensorParams) -> Self {
        let m = BeamModel::new(params);
        let e_max = m.max_range_cm.round() as i32;
        let floor = m.z_rand / m.max_range_cm;
        let window = |floor: f64| -> i32 {
            if floor <= 0.0 {
                return e_max + 1;
            }
            let ratio = m.z_hit * m.hit_density(0.0) / (TAIL_EPS * floor);
            let w = if ratio <= 1.0 {
                1.0
            } else {
                (m.sigma_hit_cm * (2.0 * ratio.ln()).sqrt()).ceil() + 1.0
            };
            (w.min(f64::from(e_max) + 1.0)) as i32
        };
        let w = window(floor);
        let l = m.lambda_short_per_cm;
        let eta_one_cm = ((1.0 / TAIL_EPS + 1.0).ln() / l)
            .ceil()
            .min(f64::from(e_max)) as i32;
        // Smallest integer z whose short term (largest at e = z) is negligible.
        let short_at = |z: f64| m.z_short * l * (-l * z).exp() / (1.0 - (-l * z).exp());
        let generic_min_cm = if m.z_short == 0.0 {
            0.0
        } else if floor <= 0.0 {
            f64::INFINITY
        } else {
            (1..=e_max)
                .map(f64::from)
                .find(|&z| short_at(z) <= TAIL_EPS * floor)
                .unwrap_or(f64::INFINITY)
        };
        let mut lut = Vec::new();
        // Generic row: k = e - (z - W), i.e. z - e = W - k.
        for k in 0..=2 * w {
            let d = f64::from(w - k);
            let p = m.z_hit * m.hit_density(d) + floor;
            lut.push(p.ln().max(LOG_P_MIN) as f32);
        }
        // Max row: z = max range, e in [lo, e_max].
        let w_max = window(m.z_max);
        let lo = (e_max - w_max).max(0);
        let max_base = lut.len() as u32;
        for e in lo..=e_max {
            lut.push(m.log_probability(m.max_range_cm, f64::from(e)) as f32);
        }
        let zero_slot = lut.len() as u32;
        lut.push(0.0);
        let stride = ((e_max + 1).min((2 * w + 2).max(eta_one_cm + 1))) as usize;
        // Integer readings below `generic_min_cm` (and below the max range).
        let shorts = generic_min_cm.min(f64::from(e_max)).max(0.0).ceil() as usize;
        let shorts = shorts.min(SHORT_ROWS_MAX_SLOTS / stride.max(1));
        let short_base = lut.len();
        lut.resize(short_base + shorts * stride, 0.0);
        let fixed_len = lut.len();
        Self {
            laser_offset_cm: params.laser_offset_cm,
            range_bias_cm: params.range_bias_cm,
            subsample: params.beam_subsample.max(1),
            window_cm: w,
            generic_min_cm,
            eta_one_cm,
            e_max,
            max_row: (max_base, lo, e_max - lo),
            short_base,
            short_state: vec![SHORT_UNSET; shorts],
            fixed_len,
            stride,
            geometry: ScanGeometry::new(0, 0.0, 0.0),
            bins: 0,
            aligned: false,
            ranges: Vec::new(),
            beams: Vec::new(),
            custom: Vec::new(),
            lut,
            outside_total: 0.0,
            zero_slot,
            #[cfg(target_arch = "x86_64")]
            lanes: avx2::Lanes::default(),
            avx2: crate::sensor::avx2_available(),
            model: m,
        }
    }

    /// Uses the AVX2 kernel where the CPU has it (`true`, the default) or
    /// always the portable loop (`false`; for tests and benchmarks: both
    /// give the same results bit for bit).
    pub fn set_simd(&mut self, enabled: bool) {
        self.avx2 = enabled && crate::sensor::avx2_available();
    }

    /// True if the prepared scan runs the AVX2 kernel (x86-64 CPU with
    /// AVX2, beams on bin centres, SIMD not turned off).
    pub fn simd(&self) -> bool {
        self.avx2 && self.aligned
    }

    /// The beam model.
    pub fn model(&self) -> &BeamModel {
        &self.model
    }

    /// `sensor.laser_offset_cm`.
    pub(crate) fn laser_offset_cm(&self) -> f64 {
        self.laser_offset_cm
    }

    /// Number of beams used in the current scan.
    pub fn beams(&self) -> usize {
        self.beams.len()
    }

    /// Log-likelihood of the prepared scan for a particle outside the table:
    /// [`BeamModel::outside_log_p`] per used beam.
    pub fn outside_log_likelihood(&self) -> f64 {
        self.outside_total
    }

    /// Number of beams of the current scan that needed their own row.
    pub fn custom_rows(&self) -> usize {
        self.custom.len()
    }

    /// Bytes of lookup rows in use (shared + this scan's).
    pub fn lut_bytes(&self) -> usize {
        self.lut.len() * size_of::<f32>()
    }

    /// Prepares the rows for a scan: `ranges_cm[i]` is beam `i` of `geometry`
    /// (readings beyond `geometry.beams` are ignored). Reuses its buffers:
    /// after the first scan of a given size it does not allocate.
    /// The tolerance holds for a table built with the same maximum range
    /// (`RangeTableConfig::from_params` of the same parameters), whose entries
    /// never exceed it.
    pub fn prepare(&mut self, table: &RangeTable, geometry: &ScanGeometry, ranges_cm: &[f32]) {
        let m = &self.model;
        let bins = table.heading_bins();
        self.bins = bins;
        self.ranges.clear();
        // `sensor.range_bias_cm`: readings below the max range come closer by
        // the bias (stored biased, so `reference` sees what the rows see).
        let (bias, max) = (self.range_bias_cm, m.max_range_cm);
        self.geometry = *geometry;
        let ranges_cm = &ranges_cm[..ranges_cm.len().min(geometry.beams)];
        self.ranges.extend(ranges_cm.iter().map(|&z| {
            if bias > 0.0 && usable(z) && f64::from(z) < max {
                (f64::from(z) - bias).max(0.0) as f32
            } else {
                z
            }
        }));
        let ranges_cm: &[f32] = &self.ranges;
        self.beams.clear();
        self.custom.clear();
        self.lut.truncate(self.fixed_len);
        let n = ranges_cm.len();
        let per_bin = bins as f64 / TAU;
        let w = self.window_cm;
        let mut aligned = true;
        for i in (0..n).step_by(self.subsample) {
            if !usable(ranges_cm[i]) {
                continue;
            }
            let z = f64::from(ranges_cm[i]).min(m.max_range_cm);
            let in_bins = geometry.beam_angle_rad(i) * per_bin;
            // Into half a turn either side (unchanged for such beams), so that
            // `phi + bin_offset` below stays positive for any laser.
            let in_bins = in_bins - (in_bins / bins as f64).round() * bins as f64;
            let bin_offset = in_bins + 0.5 + bins as f64;
            let whole = in_bins.round();
            aligned &= (in_bins - whole).abs() < 1e-9;
            let bin_step = (whole as i64).rem_euclid(bins as i64) as u32;
            let (base, lo, last) = if z >= m.max_range_cm {
                self.max_row
            } else if z.fract() == 0.0 && z >= self.generic_min_cm {
                (0, z as i32 - w, 2 * w)
            } else if z.fract() == 0.0 && (z as usize) < self.short_state.len() {
                // Same window as a per-scan row of this `z` below.
                let zi = z as usize;
                let lo = (z as i32 - w).max(0);
                let hi = (z as i32 + w).max(self.eta_one_cm).min(self.e_max);
                if self.short_state[zi] == SHORT_UNSET {
                    self.short_state[zi] = SHORT_WANTED;
                }
                ((self.short_base + zi * self.stride) as u32, lo, hi - lo)
            } else {
                let lo = (z.floor() as i32 - w).max(0);
                let mut hi = z.ceil() as i32 + w;
                if z < self.generic_min_cm {
                    hi = hi.max(self.eta_one_cm);
                }
                let hi = hi.min(self.e_max);
                let base = (self.fixed_len + self.custom.len() * self.stride) as u32;
                self.custom.push((z, lo, hi));
                (base, lo, hi - lo)
            };
            self.beams.push(Beam {
                bin_offset,
                bin_step,
                base,
                lo,
                last,
            });
        }
        self.aligned = aligned;
        #[cfg(target_arch = "x86_64")]
        {
            // Whole quads, padded to whole blocks of eight by beams that read
            // the 0.0 slot; the remainder stays with the portable tail.
            let quads = self.beams.len() / 4 * 4;
            self.lanes.clear();
            for b in &self.beams[..quads] {
                self.lanes
                    .push(b.bin_step as i32, b.lo, b.last, b.base as i32);
            }
            while !self.lanes.len().is_multiple_of(8) {
                self.lanes.push(0, 0, 0, self.zero_slot as i32);
            }
        }
        self.outside_total = self.beams.len() as f64 * m.outside_log_p();
        let stride = self.stride;
        self.lut
            .resize(self.fixed_len + self.custom.len() * stride, 0.0);
        let model = &self.model;
        let fill = |row: &mut [f32], z: f64, lo: i32, hi: i32| {
            for (slot, e) in row.iter_mut().zip(lo..=hi) {
                *slot = model.log_probability(z, f64::from(e)) as f32;
            }
        };
        let (w, eta_one, e_max) = (self.window_cm, self.eta_one_cm, self.e_max);
        if self.short_state.contains(&SHORT_WANTED) {
            self.lut[self.short_base..self.fixed_len]
                .par_chunks_mut(stride)
                .zip(self.short_state.par_iter_mut())
                .enumerate()
                .filter(|(_, (_, state))| **state == SHORT_WANTED)
                .for_each(|(z, (row, state))| {
                    let z = z as i32;
                    fill(
                        row,
                        f64::from(z),
                        (z - w).max(0),
                        (z + w).max(eta_one).min(e_max),
                    );
                    *state = SHORT_READY;
                });
        }
        self.lut[self.fixed_len..]
            .par_chunks_mut(stride)
            .zip(self.custom.par_iter())
            .for_each(|(row, &(z, lo, hi))| fill(row, z, lo, hi));
    }

    /// Log-likelihood of the prepared scan for one robot pose. `table` must
    /// be the one passed to [`ScanLikelihood::prepare`] (with another one this
    /// falls back to the reference loop).
    #[inline]
    pub fn log_likelihood(&self, table: &RangeTable, x_cm: f64, y_cm: f64, theta_rad: f64) -> f64 {
        if table.heading_bins() != self.bins {
            return self.reference(table, Pose2::new(x_cm, y_cm, theta_rad));
        }
        let Some((r, phi)) = self.laser_row(table, x_cm, y_cm, theta_rad) else {
            return self.outside_total;
        };
        let row = table.row(r);
        if self.aligned {
            return self.sum_aligned(row, self.nearest_bin(phi));
        }
        let bins = self.bins;
        let phi = phi - (phi / bins as f64).floor() * bins as f64; // [0, bins]
        let mut sum = 0.0f64;
        for b in &self.beams {
            // phi + offset is in [0.5 bins, 2.5 bins + 0.5]: positive, so `as` floors.
            let mut k = (phi + b.bin_offset) as usize;
            while k >= bins {
                k -= bins;
            }
            sum += self.value(row, b, k);
        }
        sum
    }

    /// The table row of the laser's cell for a robot pose (`None` outside the
    /// table), and the robot heading in bins.
    #[inline(always)]
    fn laser_row(
        &self,
        table: &RangeTable,
        x_cm: f64,
        y_cm: f64,
        theta_rad: f64,
    ) -> Option<(usize, f64)> {
        let phi = theta_rad * (self.bins as f64 / TAU);
        let off = self.laser_offset_cm;
        if let Some((s, c)) = laser_cell::sin_cos(theta_rad) {
            let (lx, ly) = (x_cm + off * c, y_cm + off * s);
            let tol = laser_cell::slack_cm(lx, ly, off);
            if let Some(row) = table.row_of_within(lx, ly, tol) {
                return row.map(|r| (r, phi));
            }
        }
        self.laser_row_reference(table, x_cm, y_cm, theta_rad)
    }

    /// [`laser_row`](Self::laser_row) with libm's `sin_cos`: the definition
    /// (`laser_cell.rs` says why the two agree).
    #[cold]
    #[inline(never)]
    fn laser_row_reference(
        &self,
        table: &RangeTable,
        x_cm: f64,
        y_cm: f64,
        theta_rad: f64,
    ) -> Option<(usize, f64)> {
        let (s, c) = theta_rad.sin_cos();
        let r = table.row_of(
            x_cm + self.laser_offset_cm * c,
            y_cm + self.laser_offset_cm * s,
        )?;
        Some((r, theta_rad * (self.bins as f64 / TAU)))
    }

    /// The heading bin nearest `phi` (the heading in bins), in `[0, bins)`.
    #[inline]
    fn nearest_bin(&self, phi: f64) -> usize {
        let (b, bins) = (floor_i64(phi + 0.5), self.bins as i64);
        // A heading in (-pi, pi] is within one turn below 0: no division.
        if (0..bins).contains(&b) {
            b as usize
        } else if (-bins..0).contains(&b) {
            (b + bins) as usize
        } else {
            b.rem_euclid(bins) as usize
        }
    }

    /// `ln p` of beam `b` for table entry `row[k]`.
    #[inline]
    fn value(&self, row: &[u16], b: &Beam, k: usize) -> f64 {
        let e = i32::from(row[k]);
        let idx = (e - b.lo).clamp(0, b.last) as usize;
        f64::from(self.lut[b.base as usize + idx])
    }

    /// The aligned scan's log-likelihood from table row `row` with the robot
    /// heading in bin `b0`: beams sit on bin centres, so beam `b` reads bin
    /// `b0 + b.bin_step`. Four sums break the add latency chain.
    #[inline]
    fn sum_aligned(&self, row: &[u16], b0: usize) -> f64 {
        let bins = self.bins;
        let bin = |b: &Beam| {
            let k = b0 + b.bin_step as usize;
            if k >= bins { k - bins } else { k }
        };
        let quads = self.beams.chunks_exact(4);
        let tail = quads.remainder();
        #[cfg(target_arch = "x86_64")]
        let simd = avx2::sum_aligned(row, b0, &self.lanes, &self.lut, self.avx2);
        #[cfg(not(target_arch = "x86_64"))]
        let simd = None;
        let mut sum = simd.unwrap_or_else(|| {
            let mut acc = [0.0f64; 4];
            for q in quads {
                for (a, b) in acc.iter_mut().zip(q) {
                    *a += self.value(row, b, bin(b));
                }
            }
            (acc[0] + acc[1]) + (acc[2] + acc[3])
        });
        for b in tail {
            sum += self.value(row, b, bin(b));
        }
        sum
    }

    /// Log-likelihoods of all particles (parallel over particles; each value
    /// depends only on its particle, so the result is thread-count independent).
    pub fn evaluate(
        &self,
        table: &RangeTable,
        x_cm: &[f64],
        y_cm: &[f64],
        theta_rad: &[f64],
        out: &mut [f64],
    ) {
        self.evaluate_where(table, None, x_cm, y_cm, theta_rad, out);
    }

    /// [`evaluate`](Self::evaluate) with the map prior: a robot centre in a cell
    /// `blocked` blocks (an obstacle, unknown, off the map) is impossible and
    /// scores [`outside_log_likelihood`](Self::outside_log_likelihood), like a
    /// laser outside the table. Both filters and the multi-hypothesis global
    /// initialisation weigh their particles with this.
    pub(crate) fn evaluate_with_prior(
        &self,
        table: &RangeTable,
        blocked: &BlockMask,
        x_cm: &[f64],
        y_cm: &[f64],
        theta_rad: &[f64],
        out: &mut [f64],
    ) {
        self.evaluate_where(table, Some(blocked), x_cm, y_cm, theta_rad, out);
    }

    /// [`evaluate`](Self::evaluate), with the map prior when `blocked` is given.
    ///
    /// **Memo.** On an aligned scan a particle's log-likelihood depends only
    /// on its laser's table row and its nearest heading bin, and a converged
    /// cloud holds few such pairs (10 cm cells, 1-degree bins): every chunk of
    /// [`MEMO_CHUNK`] particles keeps the last sum of each pair in a
    /// direct-mapped memo of [`MEMO_SLOTS`] and reuses it. The values are the
    /// same bits as [`log_likelihood`](Self::log_likelihood)'s (tested), and
    /// each depends only on its particle, so the result is thread-count
    /// independent. On robotdata1 (`data/params.report.json`, 10,000
    /// particles, 1 thread) it took the whole run from 1.52 to 1.12 s of CPU;
    /// `cargo bench -p pf-core --bench filter -- sensor_models` has "memo"
    /// rows beside the per-particle ones. On a uniform cloud a miss costs a
    /// hash and a compare.
    fn evaluate_where(
        &self,
        table: &RangeTable,
        blocked: Option<&BlockMask>,
        x_cm: &[f64],
        y_cm: &[f64],
        theta_rad: &[f64],
        out: &mut [f64],
    ) {
        // Per-particle scores (not aligned) cost far more than memo hits:
        // tasks of a chunk each then.
        let memo = self.memoises(table);
        let min_chunks = if memo {
            crate::init::MIN_PARTICLES_PER_TASK / MEMO_CHUNK
        } else {
            1
        };
        out.par_chunks_mut(MEMO_CHUNK)
            .enumerate()
            .with_min_len(min_chunks)
            .for_each(|(c, out)| {
                let r = c * MEMO_CHUNK..c * MEMO_CHUNK + out.len();
                let (x, y, t) = (&x_cm[r.clone()], &y_cm[r.clone()], &theta_rad[r]);
                self.evaluate_chunk(table, blocked, x, y, t, out);
            });
    }

    /// Whether the prepared scan's evaluation is memoised (an aligned scan
    /// on a table of the scan's heading bins); otherwise every particle is
    /// scored on its own, which costs far more than a memo hit.
    pub(crate) fn memoises(&self, table: &RangeTable) -> bool {
        self.aligned && table.heading_bins() == self.bins
    }

    /// [`evaluate`](Self::evaluate) of one chunk of particles, sequentially,
    /// with the map prior when `blocked` is given, and on an aligned scan
    /// with a memo of its own (see [`evaluate_where`](Self::evaluate_where)):
    /// the same values as the parallel evaluation (each depends only on its
    /// particle). The filter's fused motion and weight pass calls it on each
    /// chunk it has just moved.
    pub(crate) fn evaluate_chunk(
        &self,
        table: &RangeTable,
        blocked: Option<&BlockMask>,
        x_cm: &[f64],
        y_cm: &[f64],
        theta_rad: &[f64],
        out: &mut [f64],
    ) {
        let memo_on = self.memoises(table);
        let (bins, rows) = (self.bins as u64, table.rows());
        let mut memo = [(u64::MAX, 0.0f64); MEMO_SLOTS];
        for (i, o) in out.iter_mut().enumerate() {
            let (x, y, theta) = (x_cm[i], y_cm[i], theta_rad[i]);
            *o = if blocked.is_some_and(|b| b.blocks_point(x, y)) {
                self.outside_total
            } else if !memo_on {
                self.log_likelihood(table, x, y, theta)
            } else if let Some((r, phi)) = self.laser_row(table, x, y, theta) {
                let b0 = self.nearest_bin(phi);
                let key = r as u64 * bins + b0 as u64;
                let slot = &mut memo[memo_slot(key)];
                if slot.0 != key {
                    *slot = (key, self.sum_aligned(rows.row(r), b0));
                }
                slot.1
            } else {
                self.outside_total
            };
        }
    }

    /// The reference loop on the prepared scan (for tests and fallbacks).
    pub fn reference(&self, table: &RangeTable, robot: Pose2) -> f64 {
        log_likelihood_reference(
            &self.model,
            table,
            robot,
            self.laser_offset_cm,
            &self.geometry,
            &self.ranges,
            self.subsample,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::OccupancyGrid;
    use crate::params::Params;
    use crate::range_table::RangeTableConfig;
    use proptest::prelude::*;
    use std::sync::OnceLock;

    /// A 60 x 40 room (10 cm cells) with a few obstacles, and its tables
    /// for the maximum ranges the tests use.
    const MAX_RANGES: [f64; 3] = [300.0, 1234.5, 8183.0];

    fn fixture(max_range_cm: f64) -> (&'static OccupancyGrid, &'static RangeTable) {
        static F: OnceLock<(OccupancyGrid, Vec<RangeTable>)> = OnceLock::new();
        let (g, tables) = F.get_or_init(|| {
            let (w, h) = (60, 40);
            let mut occ = vec![0.0f32; w * h];
            for y in 0..h {
                for x in 0..w {
                    let ring = x == 0 || y == 0 || x == w - 1 || y == h - 1;
                    let block = (20..24).contains(&x) && (10..30).contains(&y);
                    if ring || block || (x == 45 && y == 8) {
                        occ[y * w + x] = 1.0;
                    }
                    if x > 50 && y > 30 {
                        occ[y * w + x] = -1.0;
                    }
                }
            }
            let g = OccupancyGrid::new(w, h, 10.0, occ).unwrap();
            let tables = MAX_RANGES
                .iter()
                .map(|&m| {
                    let mut p = Params::default();
                    p.sensor.max_range_cm = m;
                    RangeTable::build(&g, &RangeTableConfig::from_params(&p))
                })
                .collect();
            (g, tables)
        });
        let i = MAX_RANGES.iter().position(|&m| m == max_range_cm).unwrap();
        (g, &tables[i])
    }

    /// `n` beams spread over half a turn from -90 degrees (180: the Wean laser).
    fn half_turn(n: usize) -> ScanGeometry {
        ScanGeometry::new(
            n,
            -std::f64::consts::FRAC_PI_2,
            std::f64::consts::PI / n as f64,
        )
    }

    fn check(params: &SensorParams, ranges: &[f32], poses: &[Pose2]) -> Result<(), TestCaseError> {
        check_geometry(params, &half_turn(ranges.len()), ranges, poses)
    }

    fn check_geometry(
        params: &SensorParams,
        geometry: &ScanGeometry,
        ranges: &[f32],
        poses: &[Pose2],
    ) -> Result<(), TestCaseError> {
        let (_, t) = fixture(params.max_range_cm);
        let mut s = ScanLikelihood::new(params);
        s.prepare(t, geometry, ranges);
        let tol = 4e-6 * s.beams() as f64 + 1e-9;
        let mut portable = s.clone();
        portable.set_simd(false);
        // The batch (memoised where aligned) gives each pose's own value.
        let (x, y, th): (Vec<f64>, Vec<f64>, Vec<f64>) = (
            poses.iter().map(|p| p.x_cm).collect(),
            poses.iter().map(|p| p.y_cm).collect(),
            poses.iter().map(|p| p.theta_rad).collect(),
        );
        let mut batch = vec![0.0; poses.len()];
        s.evaluate(t, &x, &y, &th, &mut batch);
        for (p, b) in poses.iter().zip(&batch) {
            let one = s.log_likelihood(t, p.x_cm, p.y_cm, p.theta_rad);
            prop_assert_eq!(b.to_bits(), one.to_bits(), "pose {:?}", p);
        }
        for p in poses {
            let fast = s.log_likelihood(t, p.x_cm, p.y_cm, p.theta_rad);
            // The AVX2 kernel (where it runs) is the portable loop bit for bit.
            let plain = portable.log_likelihood(t, p.x_cm, p.y_cm, p.theta_rad);
            prop_assert_eq!(fast.to_bits(), plain.to_bits(), "pose {:?}", p);
            let slow = s.reference(t, *p);
            prop_assert!(
                (fast - slow).abs() <= tol,
                "pose {:?}: fast {} ref {} tol {}",
                p,
                fast,
                slow,
                tol
            );
        }
        Ok(())
    }

    fn reading() -> impl Strategy<Value = f32> {
        prop_oneof![
            4 => (0u32..1200).prop_map(|v| v as f32),
            2 => 0.0f32..1200.0,
            1 => Just(8183.0f32),
            1 => 8183.0f32..9000.0,
            1 => (0u32..130).prop_map(|v| v as f32),
            1 => Just(-1.0f32),
            1 => Just(f32::NAN),
        ]
    }

    fn poses() -> impl Strategy<Value = Vec<Pose2>> {
        prop::collection::vec(
            (-20.0..620.0f64, -20.0..420.0f64, -7.0..7.0f64)
                .prop_map(|(x, y, t)| Pose2::new(x, y, t)),
            1..20,
        )
    }

    proptest! {
        /// The laser's row from the polynomial `sin_cos` is libm's, also for
        /// laser points on a cell edge or a hair either side of one.
        #[test]
        fn the_laser_row_is_the_one_libms_sin_cos_gives(
            x in -50.0..650.0f64, y in -50.0..450.0f64, theta in -7.0..7.0f64,
            snap in 0u8..4,
            d in prop_oneof![Just(0.0), -1e-12..1e-12f64, -1e-8..1e-8f64, -1e-3..1e-3f64],
        ) {
            let (_, t) = fixture(8183.0);
            let mut s = ScanLikelihood::new(&SensorParams::default());
            s.prepare(t, &half_turn(4), &[100.0; 4]);
            let (sn, cs) = theta.sin_cos();
            let off = s.laser_offset_cm;
            let edge = |v: f64| (v / t.resolution_cm).round() * t.resolution_cm + d;
            let (mut lx, mut ly) = (x + off * cs, y + off * sn);
            if snap & 1 == 1 {
                lx = edge(lx);
            }
            if snap & 2 == 2 {
                ly = edge(ly);
            }
            let (px, py) = (lx - off * cs, ly - off * sn);
            prop_assert_eq!(s.laser_row(t, px, py, theta), s.laser_row_reference(t, px, py, theta));
        }

        #[test]
        fn fast_matches_reference_default_params(
            ranges in prop::collection::vec(reading(), 1..200), poses in poses(), sub in 1usize..4,
        ) {
            let p = SensorParams { beam_subsample: sub, ..Default::default() };
            check(&p, &ranges, &poses)?;
        }

        #[test]
        fn fast_matches_reference_full_scans(
            ranges in prop::collection::vec(reading(), 180), poses in poses(), sub in 1usize..4,
        ) {
            // 180 beams: 1-degree beams on the 1-degree bins (the aligned path).
            let p = SensorParams { beam_subsample: sub, ..Default::default() };
            check(&p, &ranges, &poses)?;
        }

        #[test]
        fn fast_matches_reference_half_degree_and_other_lasers(
            ranges in prop::collection::vec(reading(), 361), poses in poses(), sub in 1usize..4,
            beams in prop::sample::select(vec![360usize, 361, 100, 181]),
            start in -3.2..0.0f64, increment in -0.02..0.02f64, half_degree in any::<bool>(),
        ) {
            // Half-degree beams on the 1-degree bins (every other beam between
            // two bins), and arbitrary start angles and increments (clockwise
            // lasers too): the unaligned path.
            let g = if half_degree {
                ScanGeometry::from_start_end(beams, -std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2)
            } else {
                ScanGeometry::new(beams, start, increment)
            };
            let p = SensorParams { beam_subsample: sub, ..Default::default() };
            check_geometry(&p, &g, &ranges, &poses)?;
        }

        #[test]
        fn fast_matches_reference_other_params(
            ranges in prop::collection::vec(reading(), 1..200), poses in poses(),
            z in prop::array::uniform4(0.0..20.0f64), sigma in 5.0..300.0f64, lambda in 0.5..200.0f64,
            max_range in prop::sample::select(MAX_RANGES.to_vec()),
        ) {
            let p = SensorParams {
                z_hit: z[0], z_short: z[1], z_max: z[2], z_rand: z[3] + 1e-3, sigma_hit_cm: sigma,
                lambda_short_per_m: lambda, max_range_cm: max_range, ..Default::default()
            };
            check(&p, &ranges, &poses)?;
        }
    }

    #[test]
    fn avx2_kernel_equals_the_portable_loop_bit_for_bit() {
        // Aligned scans of every quad count parity and remainder (subsample
        // 1-4 of 180 and 360 beams, short readings with their own rows, max
        // readings), on poses all over the room, off it and in obstacles.
        let (_, t) = fixture(8183.0);
        for (n, sub) in [
            (180, 1),
            (180, 2),
            (180, 3),
            (180, 4),
            (360, 1),
            (7, 1),
            (13, 1),
        ] {
            // One-degree beams on the one-degree bins.
            let geometry = match n {
                180 => half_turn(n),
                360 => ScanGeometry::new(n, -std::f64::consts::PI, std::f64::consts::PI / 180.0),
                _ => ScanGeometry::new(
                    n,
                    -std::f64::consts::FRAC_PI_2,
                    std::f64::consts::PI / 180.0,
                ),
            };
            let ranges: Vec<f32> = (0..n)
                .map(|i| match i % 11 {
                    0 => 8183.0,
                    1 => 37.5,
                    2 => (i % 90) as f32,
                    _ => 100.0 + (i * 37 % 900) as f32,
                })
                .collect();
            let p = SensorParams {
                beam_subsample: sub,
                ..Default::default()
            };
            let mut s = ScanLikelihood::new(&p);
            s.prepare(t, &geometry, &ranges);
            assert_eq!(
                s.simd(),
                crate::sensor::avx2_available(),
                "{n} beams / {sub}"
            );
            let mut portable = s.clone();
            portable.set_simd(false);
            for i in 0..600 {
                let (x, y) = ((i % 30) as f64 * 21.0 - 15.0, (i / 30) as f64 * 21.0 - 10.0);
                let th = i as f64 * 0.37 - 7.0;
                let (a, b) = (
                    s.log_likelihood(t, x, y, th),
                    portable.log_likelihood(t, x, y, th),
                );
                assert_eq!(a.to_bits(), b.to_bits(), "{n}/{sub} at ({x}, {y}, {th})");
            }
        }
    }

    #[test]
    fn zero_floor_uses_full_rows() {
        // No random or max component: rows cannot be windowed, still exact.
        let p = SensorParams {
            z_rand: 0.0,
            z_max: 0.0,
            ..Default::default()
        };
        let ranges: Vec<f32> = (0..180).map(|i| 50.0 + i as f32 * 3.0).collect();
        let poses: Vec<Pose2> = (0..50)
            .map(|i| Pose2::new(30.0 + i as f64 * 11.0, 200.0, i as f64 * 0.3))
            .collect();
        check(&p, &ranges, &poses).unwrap();
    }

    #[test]
    fn outside_particles_score_low_and_table_mismatch_falls_back() {
        let (g, t) = fixture(8183.0);
        let mut s = ScanLikelihood::new(&SensorParams::default());
        let ranges = vec![300.0f32; 180];
        s.prepare(t, &ScanGeometry::wean(), &ranges);
        let out = s.log_likelihood(t, -100.0, -100.0, 0.0);
        assert_eq!(out, 90.0 * s.model().outside_log_p());
        let inside = s.log_likelihood(t, 300.0, 50.0, 0.0);
        assert!(inside > out + 500.0, "{inside} vs {out}");
        let mut cfg = RangeTableConfig::from_params(&Params::default());
        cfg.heading_bins = 720;
        let t2 = RangeTable::build(g, &cfg);
        let v = s.log_likelihood(&t2, 300.0, 50.0, 0.3);
        assert!((v - s.reference(&t2, Pose2::new(300.0, 50.0, 0.3))).abs() < 1e-12);
    }

    #[test]
    fn memoised_evaluation_is_the_per_particle_value_bit_for_bit() {
        let (g, t) = fixture(8183.0);
        let mask = BlockMask::new(g, 0.5);
        let mut s = ScanLikelihood::new(&SensorParams::default());
        let ranges: Vec<f32> = (0..361).map(|i| 40.0 + (i * 7 % 500) as f32).collect();
        // Every other particle in a tight cloud (many per table row and
        // heading bin: memo hits), the others all over the room, off it and
        // in obstacles (misses, slot collisions, the prior).
        let n = 5000;
        let pose = |i: usize| {
            let k = i as f64;
            if i.is_multiple_of(2) {
                (
                    300.0 + k * 0.37 % 15.0,
                    200.0 + k * 0.61 % 15.0,
                    0.3 + k * 0.013 % 0.05,
                )
            } else {
                (
                    -20.0 + k * 7.3 % 640.0,
                    -20.0 + k * 3.7 % 440.0,
                    k * 0.77 % 7.0 - 3.5,
                )
            }
        };
        let (x, y, th): (Vec<f64>, Vec<f64>, Vec<f64>) = (
            (0..n).map(|i| pose(i).0).collect(),
            (0..n).map(|i| pose(i).1).collect(),
            (0..n).map(|i| pose(i).2).collect(),
        );
        // Aligned (memoised) and half-degree (not aligned: per particle).
        for (geometry, aligned) in [(ScanGeometry::wean(), true), (half_turn(361), false)] {
            s.prepare(t, &geometry, &ranges[..geometry.beams]);
            assert_eq!(s.aligned, aligned);
            let (mut plain, mut prior) = (vec![0.0; n], vec![0.0; n]);
            s.evaluate(t, &x, &y, &th, &mut plain);
            s.evaluate_with_prior(t, &mask, &x, &y, &th, &mut prior);
            for i in 0..n {
                let one = s.log_likelihood(t, x[i], y[i], th[i]);
                assert_eq!(plain[i].to_bits(), one.to_bits(), "particle {i}");
                let want = if mask.blocks_point(x[i], y[i]) {
                    s.outside_log_likelihood()
                } else {
                    one
                };
                assert_eq!(prior[i].to_bits(), want.to_bits(), "particle {i}");
            }
        }
    }

    #[test]
    fn floor_i64_is_floor_as_i64() {
        let mut values = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            359.5,
            -359.5,
            1e15 + 0.5,
            -1e15 - 0.5,
            9.007_199_254_740_993e15,
            -9.3e18,
            9.3e18,
            -(2f64.powi(63)),
            f64::MAX,
            f64::MIN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
        ];
        values.extend((0..2000).map(|i| (i as f64 - 1000.0) * 0.37 + 0.5));
        for v in values {
            assert_eq!(floor_i64(v), v.floor() as i64, "{v}");
        }
    }

    #[test]
    fn integer_readings_mostly_share_rows() {
        let (_, t) = fixture(8183.0);
        let mut s = ScanLikelihood::new(&SensorParams::default());
        let ranges: Vec<f32> = (0..180)
            .map(|i| match i {
                0..10 => 50.0,
                10..14 => 50.5,
                _ => 300.0 + i as f32,
            })
            .collect();
        s.prepare(t, &ScanGeometry::wean(), &ranges);
        assert_eq!(s.beams(), 90);
        assert_eq!(
            s.custom_rows(),
            2,
            "only the 2 used non-integer beams get a row of this scan; integer short \
             readings (under ~118 cm) have their own kept rows"
        );
        let bytes = s.lut_bytes();
        let pose = Pose2::new(300.0, 50.0, 0.3);
        let first = s.log_likelihood(t, pose.x_cm, pose.y_cm, pose.theta_rad);
        assert!((first - s.reference(t, pose)).abs() < 4e-6 * 90.0);
        // The next scan reuses the kept row of 50 cm: same rows, same value.
        s.prepare(t, &ScanGeometry::wean(), &vec![300.0; 180]);
        s.prepare(t, &ScanGeometry::wean(), &ranges);
        assert_eq!(s.lut_bytes(), bytes);
        let again = s.log_likelihood(t, pose.x_cm, pose.y_cm, pose.theta_rad);
        assert_eq!(again.to_bits(), first.to_bits());
    }
}
