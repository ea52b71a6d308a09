//! The resample step of multi-hypothesis tracking: resampling within each
//! hypothesis, merging coinciding hypotheses, roughening and the mixture
//! weights of the particles, on buffers kept between updates so that the
//! steady state does not allocate.

use super::{Hypothesis, MERGE_CM, MERGE_RAD, Tracking, estimate_of, global, normalise};
use crate::kld::{Draw, KldSampler};
use crate::params::Params;
use crate::particles::Cloud;
use crate::pose::Pose2;
use crate::resample::low_variance_indices;
use crate::rng::{Purpose, StreamRng};
use rand::Rng;

/// Scratch space of [`Tracking`]'s steps, kept between calls.
#[derive(Clone, Debug, Default)]
pub(super) struct Buffers {
    /// The hypotheses being resampled or merged.
    pub(super) hyps: Vec<Hypothesis>,
    /// Weights within one hypothesis.
    weights: Vec<f64>,
    /// The posterior step's tempered weights within each hypothesis
    /// (normalised per hypothesis), per particle of the set.
    pub(super) tempered: Vec<f64>,
    /// `tempered` holds the weights of particles `..tempered_len` (the set
    /// at the posterior step, before any spawn appended to it); 0 once a
    /// resampling has used them.
    pub(super) tempered_len: usize,
    /// Resampled indices within one hypothesis.
    indices: Vec<usize>,
    /// Merge: each hypothesis's mean, group, and each group's first mean.
    means: Vec<Pose2>,
    group_of: Vec<usize>,
    reps: Vec<Pose2>,
}

impl Buffers {
    /// Room for `n` particles and `max` hypotheses: the steady state never
    /// needs more (initialisation makes at most `max` hypotheses, merging
    /// and pruning only remove some).
    pub(super) fn reserve(&mut self, n: usize, max: usize) {
        self.weights.reserve(n);
        self.tempered.reserve(n);
        self.indices.reserve(n);
        self.hyps.reserve(max);
        self.means.reserve(max);
        self.group_of.reserve(max);
        self.reps.reserve(max);
    }
}

impl Tracking {
    /// Resamples each kept hypothesis (`buffers.hyps`) within itself (by
    /// `exp(e * ll)` when `weighted`, else uniformly: right after
    /// initialisation), merges coinciding ones, roughens, and sets the
    /// particle weights to `pi_h / len_h`.
    ///
    /// How many particles each gets ([`shares`]): without `kld`, an equal
    /// share of `filter.particles` (low-variance). With `kld`
    /// (`filter.kld.enabled`), its own KLD-sampling count, from the bins of
    /// its own particles ([`crate::kld`]'s multinomial draws; the particles
    /// are then drawn low-variance to that count), between a floor and
    /// a cap: the cap is an equal share of `kld.max_particles`, the floor the
    /// larger of an equal share of `kld.min_particles` and
    /// `hypotheses.min_particles` (a hypothesis that is behind stays
    /// precisely tracked). So the total is within
    /// `kld.min_particles..=kld.max_particles`, and one converged hypothesis
    /// gets about `kld.min_particles`, as the single cloud does.
    pub(crate) fn resample(
        &mut self,
        cloud: &mut Cloud,
        params: &Params,
        seed: u64,
        step: u64,
        weighted: bool,
        mut kld: Option<&mut KldSampler>,
    ) {
        let e = params.hypotheses.evidence_exponent;
        let mut hyps = std::mem::take(&mut self.buffers.hyps);
        normalise(&mut hyps);
        let k = hyps.len().max(1);
        let room = if kld.is_some() {
            params.filter.kld.max_particles
        } else {
            params.filter.particles
        };
        cloud.scratch.clear_poses(room.max(k));
        self.hyps.clear();
        let mut at = 0;
        for (j, h) in hyps.iter().enumerate() {
            let (floor, cap) = shares(params, kld.is_some(), k, j);
            let src = h.start..h.start + h.len;
            let b = &mut self.buffers;
            // A hypothesis the posterior step weighed has its weights there
            // (its likelihoods have not changed since); a spawned one not.
            let w: &[f64] = if weighted && src.end <= b.tempered_len {
                &b.tempered[src.clone()]
            } else {
                let w = &mut b.weights;
                w.resize(h.len, 0.0);
                if weighted {
                    global::tempered_weights_into(&cloud.log_likelihood[src.clone()], e, w);
                } else {
                    w.fill(1.0 / h.len as f64);
                }
                w
            };
            // With KLD the count is the KLD draw's; the particles are then
            // drawn low-variance to that count (the multinomial draws only
            // count bins: `KldSampler::count` does not write them).
            // Low-variance resampling adds less noise, which the seed
            // agreement on the Wean logs shows (issue 11's closing note).
            let (len, offset) = match kld.as_deref_mut() {
                Some(sampler) => {
                    let draw = Draw { at, floor, cap };
                    let p = &params.filter.kld;
                    let len = sampler.count(&cloud.particles, h.start, w, draw, p, seed, step);
                    (len, u64::MAX - j as u64)
                }
                None => (cap, j as u64 + 1),
            };
            let idx = &mut b.indices;
            idx.resize(len, 0);
            let r01: f64 = StreamRng::new(seed, Purpose::Resample, step, offset).random();
            low_variance_indices(w, r01, idx);
            let (src, dst) = (&cloud.particles, &mut cloud.scratch);
            dst.truncate_poses(at);
            for &i in idx.iter() {
                let i = h.start + i;
                dst.push_pose(src.x_cm[i], src.y_cm[i], src.theta_rad[i]);
            }
            self.hyps.push(Hypothesis {
                start: at,
                len,
                log_weight: h.log_weight,
            });
            at += len;
        }
        cloud.scratch.resize(at);
        self.buffers.hyps = hyps;
        self.buffers.tempered_len = 0;
        std::mem::swap(&mut cloud.particles, &mut cloud.scratch);
        self.merge(cloud);
        crate::resample::roughen(&mut cloud.particles, &params.filter, seed, step);
        self.set_mixture_weights(cloud);
    }

    /// Merges hypotheses whose means are within 50 cm and 0.2 rad: the
    /// particles of a group are copied together, its weight is the sum.
    fn merge(&mut self, cloud: &mut Cloud) {
        // One hypothesis (a localized run, nearly every update) has nothing to merge with:
        // its mean, a pass over its particles with a sin_cos each, was 3 % of a default
        // robotdata1 replay.
        if self.hyps.len() < 2 {
            return;
        }
        let mut b = std::mem::take(&mut self.buffers);
        b.means.clear();
        for h in &self.hyps {
            b.means.push(estimate_of(&cloud.particles, h).mean);
        }
        let close = |a: &Pose2, b: &Pose2| a.is_within(b, MERGE_CM, MERGE_RAD);
        b.reps.clear();
        b.group_of.clear();
        for m in &b.means {
            match b.reps.iter().position(|r| close(r, m)) {
                Some(g) => b.group_of.push(g),
                None => {
                    b.group_of.push(b.reps.len());
                    b.reps.push(*m);
                }
            }
        }
        if b.reps.len() == self.hyps.len() {
            self.buffers = b;
            return;
        }
        let (src, dst) = (&cloud.particles, &mut cloud.scratch);
        dst.resize(src.len());
        let mut at = 0;
        b.hyps.clear();
        for g in 0..b.reps.len() {
            let members = || (0..self.hyps.len()).filter(|&hi| b.group_of[hi] == g);
            let start = at;
            let max = members()
                .map(|hi| self.hyps[hi].log_weight)
                .fold(f64::NEG_INFINITY, f64::max);
            let sum: f64 = members()
                .map(|hi| (self.hyps[hi].log_weight - max).exp())
                .sum();
            for hi in members() {
                let h = self.hyps[hi];
                for i in h.start..h.start + h.len {
                    dst.x_cm[at] = src.x_cm[i];
                    dst.y_cm[at] = src.y_cm[i];
                    dst.theta_rad[at] = src.theta_rad[i];
                    at += 1;
                }
            }
            b.hyps.push(Hypothesis {
                start,
                len: at - start,
                log_weight: max + sum.ln(),
            });
        }
        std::mem::swap(&mut cloud.particles, &mut cloud.scratch);
        std::mem::swap(&mut self.hyps, &mut b.hyps);
        self.buffers = b;
        normalise(&mut self.hyps);
    }

    /// Particle weights after a resampling: `pi_h / len_h`, and their
    /// logarithms. One `ln` per hypothesis (its particles share the weight),
    /// not one per particle. The hypotheses cover the whole set.
    fn set_mixture_weights(&self, cloud: &mut Cloud) {
        let p = &mut cloud.particles;
        for h in &self.hyps {
            let r = h.start..h.start + h.len;
            let w = h.log_weight.exp() / h.len as f64;
            p.weight[r.clone()].fill(w);
            p.log_weight[r].fill(w.ln());
        }
    }
}

/// The floor and cap of the particle count of kept hypothesis `j` of `k`
/// (see [`Tracking::resample`]): equal shares (the first `total % k`
/// hypotheses one more) of `filter.particles` (fixed: floor = cap) or, with
/// KLD, of `kld.min_particles` (raised to `hypotheses.min_particles`) and
/// `kld.max_particles`. The cap is at least 1, so every kept hypothesis keeps
/// a particle even when there are more hypotheses than particles.
pub(super) fn shares(params: &Params, kld: bool, k: usize, j: usize) -> (usize, usize) {
    let share = |n: usize| n / k + usize::from(j < n % k);
    if !kld {
        let n = share(params.filter.particles).max(1);
        return (n, n);
    }
    let p = &params.filter.kld;
    let cap = share(p.max_particles).max(1);
    let floor = share(p.min_particles).max(params.hypotheses.min_particles);
    (floor.min(cap), cap)
}
