//! KLD-sampling: an adaptive particle count (Fox 2003, "Adapting the sample
//! size in particle filters through KLD-sampling"; Thrun et al., Table 8.4).
//!
//! Resampling draws particles one at a time from the weighted set and counts
//! the distinct histogram bins (`bin_x_cm` x `bin_y_cm` x `bin_theta_rad`) the
//! drawn poses fall in. With `k` bins occupied, the number of samples that
//! keeps the Kullback-Leibler distance between the sample-based and the true
//! posterior below `epsilon` with probability `1 - delta` is (Wilson-Hilferty
//! approximation of the chi-square quantile, Table 8.4)
//!
//! ```text
//! M_x = (k - 1) / (2 epsilon) * (1 - 2 / (9 (k - 1)) + sqrt(2 / (9 (k - 1))) z_{1-delta})^3
//! ```
//!
//! and drawing stops once `M >= max(M_x, min_particles)` (or at
//! `max_particles`). A converged cloud occupies few bins and gets few
//! particles; a spread one gets many.
//!
//! Deviation from Table 8.4: there each new sample is also moved by the motion
//! model inside the loop; here the filter's resample step draws the samples
//! from the weighted set after the sensor update and the motion model moves
//! them at the next `predict` (the order of nav2's AMCL), so bins are counted
//! on the resampled poses. (With `hypotheses.enabled` each hypothesis draws its
//! own count this way and is then resampled low-variance to it, see
//! `hypotheses/resampling.rs`; when the hypothesis's own bins already fix
//! the count at the floor, whatever is drawn, it is not drawn at all, see
//! `KldSampler::count`.) The draws are multinomial (one counter-based random
//! number per sample), not low-variance: the count is not known in advance.
//! The loop is sequential, so the count and the particles are the same for
//! any thread count; bins are counted in a hash set reserved at construction
//! for `max_particles` keys, so the loop does not allocate. The set hashes
//! with `BinHasher` (a multiply-rotate hash like rustc's FxHash) rather than
//! the standard SipHash: on robotdata1 at the default parameters SipHash was
//! 5 % of the whole run (`perf`), and the keys are our own bin numbers, not
//! input an adversary chooses. Which bins are counted does not depend on the
//! hash, so neither do the counts.

use crate::error::ParamError;
use crate::particles::{Cloud, Particles};
use crate::pose::normalize_angle;
use crate::rng::{Purpose, Streams};
use crate::sensor::floor_i64;
use rand::Rng;
use std::collections::HashSet;
use std::hash::{BuildHasherDefault, Hasher};

pub use crate::params::KldParams;

impl Default for KldParams {
    fn default() -> Self {
        Self {
            enabled: true,
            epsilon: 0.05,
            quantile_z: 2.326,
            bin_x_cm: 50.0,
            bin_y_cm: 50.0,
            bin_theta_rad: 0.1745,
            min_particles: 2000,
            max_particles: 10_000,
        }
    }
}

impl KldParams {
    /// Range checks; the error names the dotted key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let bad = |k: &str, why: String| Err(ParamError::new(format!("filter.kld.{k}"), why));
        if !(self.epsilon > 0.0 && self.epsilon < 1.0) {
            return bad("epsilon", format!("{}: must be in (0, 1)", self.epsilon));
        }
        for (k, v) in [
            ("quantile_z", self.quantile_z),
            ("bin_x_cm", self.bin_x_cm),
            ("bin_y_cm", self.bin_y_cm),
            ("bin_theta_rad", self.bin_theta_rad),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(k, format!("{v}: must be a number greater than 0"));
            }
        }
        if self.min_particles == 0 || self.min_particles > self.max_particles {
            return bad(
                "min_particles",
                format!(
                    "{}: must be at least 1 and at most max_particles ({})",
                    self.min_particles, self.max_particles
                ),
            );
        }
        if self.max_particles > u32::MAX as usize {
            return bad(
                "max_particles",
                format!("{}: must be at most {}", self.max_particles, u32::MAX),
            );
        }
        Ok(())
    }
}

/// `M_x` of Table 8.4 for `bins` occupied bins: `(k-1)/(2 epsilon)` times the
/// Wilson-Hilferty cube (0 for fewer than two bins).
pub fn kld_bound(bins: usize, epsilon: f64, quantile_z: f64) -> f64 {
    if bins < 2 {
        return 0.0;
    }
    let k1 = (bins - 1) as f64;
    let a = 2.0 / (9.0 * k1);
    k1 / (2.0 * epsilon) * (1.0 - a + a.sqrt() * quantile_z).powi(3)
}

/// A histogram bin of a pose.
type Bin = (i64, i64, i64);

/// The bin of the pose `(x, y, t)`. `floor_i64` is `floor() as i64` without
/// the library call (the three calls were 8 % of the draws: `perf`, lfspeed2).
#[inline]
fn bin(p: &KldParams, x: f64, y: f64, t: f64) -> Bin {
    (
        floor_i64(x / p.bin_x_cm),
        floor_i64(y / p.bin_y_cm),
        floor_i64(normalize_angle(t) / p.bin_theta_rad),
    )
}

/// The bins' hash: each word folded in by rotate, xor and an odd multiply
/// (rustc's FxHash step), the high bits mixed down at the end because the
/// hash table indexes by the low bits.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct BinHasher(u64);

impl BinHasher {
    #[inline]
    fn add(&mut self, word: u64) {
        self.0 = (self.0.rotate_left(5) ^ word).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
}

impl Hasher for BinHasher {
    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.add(u64::from(b));
        }
    }

    #[inline]
    fn write_i64(&mut self, v: i64) {
        self.add(v as u64);
    }

    #[inline]
    fn finish(&self) -> u64 {
        self.0 ^ (self.0 >> 29)
    }
}

/// The buffers of KLD resampling, reserved once.
#[derive(Clone, Debug, Default)]
pub(crate) struct KldSampler {
    /// Cumulative weights of the set being resampled.
    cumulative: Vec<f64>,
    /// Guide table (Chen and Asau 1974) over `cumulative`: `guide[j]` is the
    /// first index whose cumulative weight exceeds `j / len` of the total, so
    /// a draw starts its search there instead of bisecting the whole set.
    guide: Vec<usize>,
    /// Occupied bins of the samples drawn so far.
    bins: HashSet<Bin, BuildHasherDefault<BinHasher>>,
    /// The bin of each particle of the set being resampled.
    bin_of: Vec<Bin>,
}

impl KldSampler {
    /// Room for sets of up to `n` particles and `max_particles` samples.
    pub(crate) fn new(n: usize, max_particles: usize) -> Self {
        Self {
            cumulative: Vec::with_capacity(n),
            guide: Vec::with_capacity(n),
            bin_of: Vec::with_capacity(n),
            bins: HashSet::with_capacity_and_hasher(max_particles, BuildHasherDefault::default()),
        }
    }

    /// Draws the next set into `cloud.scratch` (multinomial by weight, one
    /// stream value per sample), as many as KLD-sampling asks for, then swaps
    /// it in with uniform weights. Returns the new count.
    pub(crate) fn resample(
        &mut self,
        cloud: &mut Cloud,
        p: &KldParams,
        seed: u64,
        step: u64,
    ) -> usize {
        cloud.scratch.clear_poses(p.max_particles);
        let draw = Draw {
            at: 0,
            floor: p.min_particles,
            cap: p.max_particles,
        };
        let src = &cloud.particles;
        let m = self.draw(src, 0, &src.weight, &mut cloud.scratch, draw, p, seed, step);
        cloud.scratch.resize(m);
        std::mem::swap(&mut cloud.particles, &mut cloud.scratch);
        cloud.particles.set_uniform_weights();
        cloud.log_likelihood.truncate(m);
        m
    }

    /// KLD-sampling of one set: draws from the particles `start..start +
    /// weights.len()` of `src` (multinomial by `weights`, which need not be
    /// normalised; sample `m` from the stream of index `draw.at + m`) into
    /// `dst[draw.at..]`, counting the occupied bins of the drawn poses, until
    /// `clamp(M_x, draw.floor, draw.cap)` are drawn. Returns how many; the
    /// poses of `dst` are cut to `draw.at` first and the draws appended
    /// (its weights are left alone). Sequential: the same for any
    /// thread count; allocates nothing within the capacity of
    /// [`KldSampler::new`].
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn draw(
        &mut self,
        src: &Particles,
        start: usize,
        weights: &[f64],
        dst: &mut Particles,
        draw: Draw,
        p: &KldParams,
        seed: u64,
        step: u64,
    ) -> usize {
        dst.truncate_poses(draw.at);
        self.fill_bins(src, start, weights.len(), p);
        let keys = (seed, step);
        self.draw_each(src, start, weights, draw, p, keys, |x, y, t| {
            dst.push_pose(x, y, t);
        })
    }

    /// How many samples [`draw`](Self::draw) draws, without writing them:
    /// the hypotheses' resampling only takes the count from KLD (it then
    /// draws the particles low-variance).
    ///
    /// Without drawing when the bins decide it: the draws can only fill bins
    /// of the set's particles, so when every number of those bins gives the
    /// floor (`clamp(M_x, floor, cap) = floor` for 1 up to the count of
    /// distinct bins in the set, checked in the set's order), the draws
    /// never raise the target and stop at the floor: the count is the
    /// floor, whatever they draw. A converged hypothesis of 2,000 particles
    /// spans a handful of bins (4-7 on average on robotdata1, 2 and 4),
    /// where `M_x` asks for tens; the 2,000 draws, each a search through the
    /// cumulative weights, were 8 % of a default robotdata1 replay after its
    /// first scan (`perf`, EPYC, one thread). A spread set falls through to
    /// the draws.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn count(
        &mut self,
        src: &Particles,
        start: usize,
        weights: &[f64],
        draw: Draw,
        p: &KldParams,
        seed: u64,
        step: u64,
    ) -> usize {
        self.fill_bins(src, start, weights.len(), p);
        if self.floor_decides(draw, p) {
            return draw.floor.min(draw.cap);
        }
        self.draw_each(src, start, weights, draw, p, (seed, step), |_, _, _| {})
    }

    /// Each particle's bin (`bin_of`) for the set `start..start + n` of
    /// `src`, in one pass before the draws: a draw then reads its particle's
    /// bin instead of dividing its pose by the bin sizes (the same function
    /// of the same pose, so the same bins). The divisions, a chain of three
    /// after each draw's search, were the largest part of the draws
    /// (`perf`, EPYC); in their own loop they overlap.
    fn fill_bins(&mut self, src: &Particles, start: usize, n: usize, p: &KldParams) {
        self.bin_of.clear();
        let r = start..start + n;
        let (xs, ys, ts) = (
            &src.x_cm[r.clone()],
            &src.y_cm[r.clone()],
            &src.theta_rad[r],
        );
        let bin_of = xs
            .iter()
            .zip(ys)
            .zip(ts)
            .map(|((&x, &y), &t)| bin(p, x, y, t));
        self.bin_of.extend(bin_of);
    }

    /// True when the draws of [`count`](Self::count) would stop at the
    /// floor whatever they draw: the set (`bin_of`) is not empty and every
    /// number of occupied bins up to its count of distinct bins keeps the
    /// target at the floor. (Leaves `bins` holding some of the set's bins;
    /// the draws clear it.)
    fn floor_decides(&mut self, draw: Draw, p: &KldParams) -> bool {
        let lo = draw.floor.min(draw.cap);
        // The draws' target after `k` occupied bins.
        let floor_at = |k: usize| {
            let bound = kld_bound(k, p.epsilon, p.quantile_z).ceil();
            (bound as usize).clamp(lo, draw.cap) == lo
        };
        if self.bin_of.is_empty() {
            return false;
        }
        self.bins.clear();
        let mut previous = None;
        for &b in &self.bin_of {
            if previous != Some(b) && self.bins.insert(b) && !floor_at(self.bins.len()) {
                return false;
            }
            previous = Some(b);
        }
        true
    }

    /// The loop of [`draw`](Self::draw) after [`fill_bins`](Self::fill_bins)
    /// of the same set: each drawn pose goes to `each`.
    #[allow(clippy::too_many_arguments)]
    fn draw_each(
        &mut self,
        src: &Particles,
        start: usize,
        weights: &[f64],
        draw: Draw,
        p: &KldParams,
        (seed, step): (u64, u64),
        mut each: impl FnMut(f64, f64, f64),
    ) -> usize {
        self.cumulative.clear();
        let mut total = 0.0;
        for &w in weights {
            total += w;
            self.cumulative.push(total);
        }
        self.fill_guide(total);
        self.bins.clear();
        let last = weights.len().saturating_sub(1);
        let Draw { at, floor, cap } = draw;
        let mut target = floor.min(cap);
        let mut m = 0;
        // `StreamRng::new(seed, Resample, step, i)` with the step's keys
        // mixed once (`rng::Streams`), not at every draw.
        let streams = Streams::new(seed, Purpose::Resample, step);
        // A draw in the same bin as the one before it cannot add a bin: no
        // hash lookup for it (a converged cloud fills a handful of bins).
        let mut previous = None;
        while m < target {
            let u: f64 = streams.at((at + m) as u64).random();
            let k = self.first_above(u, u * total).min(last);
            let i = start + k;
            each(src.x_cm[i], src.y_cm[i], src.theta_rad[i]);
            m += 1;
            let bin = self.bin_of[k];
            if previous != Some(bin) && self.bins.insert(bin) {
                let bound = kld_bound(self.bins.len(), p.epsilon, p.quantile_z).ceil();
                target = (bound as usize).clamp(floor.min(cap), cap);
            }
            previous = Some(bin);
        }
        m
    }
}

impl KldSampler {
    /// Fills `guide` for the current `cumulative` (one pass over both).
    fn fill_guide(&mut self, total: f64) {
        let (c, g) = (&self.cumulative, &mut self.guide);
        let len = c.len();
        g.clear();
        let mut i = 0;
        for j in 0..len {
            let t = j as f64 / len as f64 * total;
            while i < len && c[i] <= t {
                i += 1;
            }
            g.push(i);
        }
    }

    /// `cumulative.partition_point(|&c| c <= target)` for `target = u *
    /// total` (`u` in `[0, 1)`), found from the guide: the same index for
    /// any weights (the predicate is partitioned: the cumulative sums only
    /// grow, up to a NaN that stays), in one or two steps on average.
    #[inline]
    fn first_above(&self, u: f64, target: f64) -> usize {
        let c = &self.cumulative;
        let len = c.len();
        if len == 0 {
            return 0;
        }
        // Through i64: x86-64 converts f64 to i64 in one instruction, to
        // usize in about ten (the same index: both saturate, NaN is 0).
        let j = ((u * len as f64) as i64).max(0) as usize;
        let j = j.min(len - 1);
        let mut i = self.guide[j];
        // The guide's threshold is at most `target` but for rounding; if
        // not, search the whole set.
        if i > 0 && c[i - 1].partial_cmp(&target).is_none_or(|o| o.is_gt()) {
            return c.partition_point(|&v| v <= target);
        }
        while i < len && c[i] <= target {
            i += 1;
        }
        i
    }
}

/// Where one KLD draw writes and its bounds on the count.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Draw {
    /// First index of the destination written.
    pub at: usize,
    /// Fewest samples drawn (KLD's `M_x_min`; at most `cap`).
    pub floor: usize,
    /// Most samples drawn.
    pub cap: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        #[test]
        fn the_guide_finds_what_bisection_finds(
            weights in proptest::collection::vec(
                proptest::prop_oneof![4 => 0.0..1.0f64, 1 => proptest::strategy::Just(0.0),
                    1 => 1e-300..1e-290f64, 1 => proptest::strategy::Just(f64::NAN)],
                0..300),
            us in proptest::collection::vec(0.0..1.0f64, 1..50),
        ) {
            let mut s = KldSampler::new(weights.len(), 10);
            let mut total = 0.0;
            for &w in &weights {
                total += w;
                s.cumulative.push(total);
            }
            s.fill_guide(total);
            for u in us.into_iter().chain([0.0, 1.0 - f64::EPSILON]) {
                let want = s.cumulative.partition_point(|&c| c <= u * total);
                proptest::prop_assert_eq!(s.first_above(u, u * total), want, "u {}", u);
            }
        }
    }

    proptest::proptest! {
        /// `count` (which skips the draws when the set's bins decide) is
        /// the count of the draws, for sets in a few bins (the shortcut) and
        /// spread ones (the draws), at any floor and cap.
        #[test]
        fn the_count_is_the_draws_count(
            poses in proptest::collection::vec(
                (0.0..1.0f64, 0.0..1.0f64, -3.1..3.1f64, 0.0..1.0f64), 1..400),
            spread_cm in proptest::prop_oneof![
                proptest::strategy::Just(60.0), proptest::strategy::Just(3000.0)],
            floor in 0usize..300,
            cap in 1usize..600,
            seed in 0u64..4,
        ) {
            let p = KldParams { epsilon: 0.2, ..KldParams::default() };
            let mut src = Particles::default();
            for &(x, y, t, _) in &poses {
                src.push_pose(x * spread_cm, y * spread_cm, t * spread_cm.min(100.0) / 100.0);
            }
            // A hypothesis in the middle of the set.
            let start = poses.len() / 3;
            let weights: Vec<f64> = poses[start..].iter().map(|q| q.3 * q.3).collect();
            let draw = Draw { at: 5, floor, cap };
            let mut s = KldSampler::new(poses.len(), 600);
            let counted = s.count(&src, start, &weights, draw, &p, seed, 7);
            let mut dst = Particles::default();
            let drawn = s.draw(&src, start, &weights, &mut dst, draw, &p, seed, 7);
            proptest::prop_assert_eq!(counted, drawn);
        }
    }

    #[test]
    fn the_bound_is_the_chi_square_quantile_over_two_epsilon() {
        // chi^2 quantiles at 0.99 (tables): 10 dof 23.209, 100 dof 135.807.
        for (bins, chi2) in [(11, 23.209), (101, 135.807)] {
            let m = kld_bound(bins, 0.05, 2.326);
            let want = chi2 / (2.0 * 0.05);
            assert!(
                (m - want).abs() / want < 0.005,
                "{bins} bins: {m} vs {want}"
            );
        }
        assert_eq!(kld_bound(1, 0.05, 2.326), 0.0);
        assert!(kld_bound(50, 0.01, 2.326) > kld_bound(50, 0.05, 2.326));
    }

    #[test]
    fn bad_values_name_the_key() {
        let key = |f: fn(&mut KldParams)| {
            let mut p = KldParams::default();
            f(&mut p);
            p.validate().unwrap_err().key
        };
        assert_eq!(key(|p| p.epsilon = 0.0), "filter.kld.epsilon");
        assert_eq!(
            key(|p| p.bin_theta_rad = f64::NAN),
            "filter.kld.bin_theta_rad"
        );
        assert_eq!(
            key(|p| p.min_particles = 20_000),
            "filter.kld.min_particles"
        );
        assert!(KldParams::default().validate().is_ok());
    }
}
