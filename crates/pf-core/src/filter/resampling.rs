//! The resample step: low-variance resampling of the single cloud (to
//! `filter.particles`, or keeping a large initial set's size) with roughening
//! after it, or within each hypothesis (see [`crate::hypotheses`]).

use super::ParticleFilter;
use crate::resample::low_variance_indices;
use crate::rng::{Purpose, StreamRng};
use rand::Rng;

impl ParticleFilter {
    /// Resamples now (low-variance), whatever the ESS; advances the step.
    /// A large initial set is reduced to `filter.particles`; hypotheses are
    /// each resampled to an equal share of it, or to their own KLD count.
    pub fn resample_now(&mut self) {
        let s = self.next_step();
        self.initial_left = 0;
        if let Some(t) = &mut self.tracking {
            if t.awaits_scan() {
                return;
            }
            t.keep_all();
        }
        self.resample(s, false);
    }

    /// The resample step. The single cloud: low-variance resampling into the
    /// scratch set, then swap; draws `filter.particles` copies, or keeps the
    /// size while a large initial set has updates left; with `filter.kld`
    /// (after a large initial set's phase) as many as KLD-sampling asks for,
    /// see [`crate::kld`]. With hypotheses: each kept hypothesis within
    /// itself, to an equal share or (`filter.kld`) to its own KLD count, by
    /// its particles' likelihoods when `weighted` (after a weight step), else
    /// uniformly (see `hypotheses/resampling.rs`).
    pub(super) fn resample(&mut self, step: u64, weighted: bool) {
        if let Some(t) = &mut self.tracking {
            let kld = self.kld.as_mut();
            t.resample(
                &mut self.cloud,
                &self.params,
                self.seed,
                step,
                weighted,
                kld,
            );
            return;
        }
        let c = &mut self.cloud;
        if let Some(kld) = self.kld.as_mut().filter(|_| self.initial_left == 0) {
            kld.resample(c, &self.params.filter.kld, self.seed, step);
            crate::resample::roughen(&mut c.particles, &self.params.filter, self.seed, step);
            return;
        }
        let m_out = if self.initial_left > 0 {
            c.particles.len()
        } else {
            self.params.filter.particles
        };
        let r01: f64 = StreamRng::new(self.seed, Purpose::Resample, step, 0).random();
        let indices = &mut c.indices[..m_out];
        low_variance_indices(&c.particles.weight, r01, indices);
        c.scratch.resize(m_out);
        let (src, dst) = (&c.particles, &mut c.scratch);
        for (m, &i) in indices.iter().enumerate() {
            dst.x_cm[m] = src.x_cm[i];
            dst.y_cm[m] = src.y_cm[i];
            dst.theta_rad[m] = src.theta_rad[i];
        }
        std::mem::swap(&mut c.particles, &mut c.scratch);
        c.particles.set_uniform_weights();
        c.log_likelihood.truncate(m_out);
        crate::resample::roughen(&mut c.particles, &self.params.filter, self.seed, step);
    }
}
