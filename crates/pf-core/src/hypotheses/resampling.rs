//! Resampling within each hypothesis, merging coinciding hypotheses,
//! roughening and the mixture weights of the particles (steps 3-4 of
//! [`super::HypothesisFilter`]'s update), on buffers kept between updates so
//! that the steady state does not allocate.

use super::{Hypothesis, HypothesisFilter, MERGE_CM, MERGE_RAD, global, normalise};
use crate::pose::{Pose2, angle_diff};
use crate::resample::low_variance_indices;
use crate::rng::{Purpose, StreamRng};
use rand::Rng;

/// Scratch space of [`HypothesisFilter::update`], kept between calls.
#[derive(Clone, Debug, Default)]
pub(super) struct Buffers {
    /// The hypotheses being resampled or merged.
    pub(super) hyps: Vec<Hypothesis>,
    /// Weights within one hypothesis.
    weights: Vec<f64>,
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
        self.indices.reserve(n);
        self.hyps.reserve(max);
        self.means.reserve(max);
        self.group_of.reserve(max);
        self.reps.reserve(max);
    }
}

impl HypothesisFilter {
    /// Resamples each kept hypothesis (`buffers.hyps`) to an equal share (by
    /// `exp(e * ll)` when `weighted`, else uniformly: right after
    /// initialisation), merges coinciding ones, roughens, and sets the
    /// particle weights to `pi_h / len_h`.
    pub(super) fn resample(&mut self, step: u64, weighted: bool) {
        let n = self.params.filter.particles;
        let e = self.params.hypotheses.evidence_exponent;
        let mut hyps = std::mem::take(&mut self.buffers.hyps);
        normalise(&mut hyps);
        let k = hyps.len().max(1);
        self.scratch.resize(n);
        self.hyps.clear();
        let mut at = 0;
        for (j, h) in hyps.iter().enumerate() {
            let share = n / k + usize::from(j < n % k);
            let src = h.start..h.start + h.len;
            let w = &mut self.buffers.weights;
            w.resize(h.len, 0.0);
            if weighted {
                global::tempered_weights_into(&self.log_likelihood[src.clone()], e, w);
            } else {
                w.fill(1.0 / h.len as f64);
            }
            let idx = &mut self.buffers.indices;
            idx.resize(share, 0);
            let r01: f64 =
                StreamRng::new(self.seed, Purpose::Resample, step, j as u64 + 1).random();
            low_variance_indices(w, r01, idx);
            for (m, &i) in idx.iter().enumerate() {
                self.scratch.x_cm[at + m] = self.particles.x_cm[h.start + i];
                self.scratch.y_cm[at + m] = self.particles.y_cm[h.start + i];
                self.scratch.theta_rad[at + m] = self.particles.theta_rad[h.start + i];
            }
            self.hyps.push(Hypothesis {
                start: at,
                len: share,
                log_weight: h.log_weight,
            });
            at += share;
        }
        self.buffers.hyps = hyps;
        std::mem::swap(&mut self.particles, &mut self.scratch);
        self.merge();
        self.roughen(step);
        self.set_mixture_weights(false);
    }

    /// Merges hypotheses whose means are within 50 cm and 0.2 rad: the
    /// particles of a group are copied together, its weight is the sum.
    pub(super) fn merge(&mut self) {
        let mut b = std::mem::take(&mut self.buffers);
        b.means.clear();
        for h in &self.hyps {
            b.means.push(self.estimate_of(h).mean);
        }
        let close = |a: &Pose2, b: &Pose2| {
            (a.x_cm - b.x_cm).hypot(a.y_cm - b.y_cm) < MERGE_CM
                && angle_diff(a.theta_rad, b.theta_rad).abs() < MERGE_RAD
        };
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
        self.scratch.resize(self.particles.len());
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
                    self.scratch.x_cm[at] = self.particles.x_cm[i];
                    self.scratch.y_cm[at] = self.particles.y_cm[i];
                    self.scratch.theta_rad[at] = self.particles.theta_rad[i];
                    at += 1;
                }
            }
            b.hyps.push(Hypothesis {
                start,
                len: at - start,
                log_weight: max + sum.ln(),
            });
        }
        std::mem::swap(&mut self.particles, &mut self.scratch);
        std::mem::swap(&mut self.hyps, &mut b.hyps);
        self.buffers = b;
        normalise(&mut self.hyps);
    }

    /// Roughening (`filter.roughen_*`), see [`crate::resample::roughen`].
    pub(super) fn roughen(&mut self, step: u64) {
        crate::resample::roughen(&mut self.particles, &self.params.filter, self.seed, step);
    }

    /// Particle weights: `pi_h / len_h`, times `exp(e * ll)` within the
    /// hypothesis when `with_likelihood` (the posterior before resampling).
    pub(super) fn set_mixture_weights(&mut self, with_likelihood: bool) {
        let e = self.params.hypotheses.evidence_exponent;
        let p = &mut self.particles;
        for h in &self.hyps {
            let r = h.start..h.start + h.len;
            if with_likelihood {
                let w = &mut p.weight[r.clone()];
                global::tempered_weights_into(&self.log_likelihood[r], e, w);
                let pi = h.log_weight.exp();
                for dst in w.iter_mut() {
                    *dst *= pi;
                }
            } else {
                p.weight[r].fill(h.log_weight.exp() / h.len as f64);
            }
        }
        for (lw, w) in p.log_weight.iter_mut().zip(&p.weight) {
            *lw = w.ln();
        }
    }
}
