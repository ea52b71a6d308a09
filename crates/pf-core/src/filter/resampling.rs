//! Resampling of the filter's particle set: low-variance resampling (to
//! `filter.particles`, or keeping a large initial set's size), roughening
//! after it, and resizing the set within its first allocation.

use super::ParticleFilter;
use crate::resample::low_variance_indices;
use crate::rng::{Purpose, StreamRng};
use rand::Rng;

impl ParticleFilter {
    /// Resamples now (low-variance), whatever the ESS; advances the step.
    /// A large initial set is reduced to `filter.particles`.
    pub fn resample_now(&mut self) {
        let s = self.next_step();
        self.initial_left = 0;
        self.resample(s);
    }

    /// Low-variance resampling into the scratch set, then swap. Draws
    /// `filter.particles` copies, or keeps the size while a large initial set
    /// has updates left.
    pub(super) fn resample(&mut self, step: u64) {
        let m_out = if self.initial_left > 0 {
            self.particles.len()
        } else {
            self.params.filter.particles
        };
        let r01: f64 = StreamRng::new(self.seed, Purpose::Resample, step, 0).random();
        let indices = &mut self.indices[..m_out];
        low_variance_indices(&self.particles.weight, r01, indices);
        self.scratch.resize(m_out);
        let (src, dst) = (&self.particles, &mut self.scratch);
        for (m, &i) in indices.iter().enumerate() {
            dst.x_cm[m] = src.x_cm[i];
            dst.y_cm[m] = src.y_cm[i];
            dst.theta_rad[m] = src.theta_rad[i];
        }
        std::mem::swap(&mut self.particles, &mut self.scratch);
        self.particles.set_uniform_weights();
        self.log_likelihood.truncate(m_out);
        self.roughen(step);
    }

    /// Roughening (`filter.roughen_*`), see [`crate::resample::roughen`].
    fn roughen(&mut self, step: u64) {
        crate::resample::roughen(&mut self.particles, &self.params.filter, self.seed, step);
    }

    /// Sets the size of the particle set and its per-particle buffers (within
    /// the capacity allocated by `new`: no allocation).
    pub(super) fn set_len(&mut self, n: usize) {
        self.particles.resize(n);
        self.scratch.resize(n);
        self.log_likelihood.resize(n, 0.0);
    }
}
