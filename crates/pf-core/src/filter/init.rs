//! Initialisation of the filter's particle set: uniform over free space (or,
//! with hypotheses, waiting for the first scan's global initialisation), a
//! Gaussian about a known pose, or given poses.

use super::ParticleFilter;
use crate::error::ParamError;
use crate::init;
use crate::pose::Pose2;

impl ParticleFilter {
    /// Re-initialises for global localization. The single cloud: uniformly
    /// over free cells with uniform headings, with
    /// `max(filter.initial_particles, filter.particles)` particles; a set
    /// larger than `filter.particles` is kept for `filter.initial_updates`
    /// used scans, then reduced by low-variance resampling (see
    /// [`crate::FilterParams::initial_particles`]). With `hypotheses.enabled`:
    /// the set is emptied and the next used scan initialises the hypotheses
    /// globally (see [`crate::hypotheses`]).
    pub fn init_uniform_free(&mut self) {
        let s = self.next_step();
        self.fresh = true;
        self.recovery.reset();
        self.mode.reset();
        if let Some(t) = &mut self.tracking {
            t.reset();
            self.cloud.set_len(0);
            return;
        }
        let f = &self.params.filter;
        let n = f.particles.max(f.initial_particles);
        self.initial_left = if n > f.particles {
            f.initial_updates
        } else {
            0
        };
        self.cloud.set_len(n);
        let p = &mut self.cloud.particles;
        init::uniform_free(
            &self.free_cells,
            &self.grid,
            self.seed,
            s,
            &mut p.x_cm,
            &mut p.y_cm,
            &mut p.theta_rad,
        );
        p.set_uniform_weights();
    }

    /// Re-initialises from a Gaussian about `mean` with covariance `cov` over
    /// `(x cm, y cm, theta rad)` (with hypotheses: as one hypothesis). A
    /// singular or indefinite covariance is handled by
    /// [`crate::init::cholesky3`] (degenerate directions get no spread, NaN
    /// entries count as 0). A non-finite `mean` leaves the particles
    /// unchanged; [`ParticleFilter::try_init_gaussian`] reports it.
    pub fn init_gaussian(&mut self, mean: Pose2, cov: [[f64; 3]; 3]) {
        let _ = self.try_init_gaussian(mean, cov);
    }

    /// [`ParticleFilter::init_gaussian`] that rejects a non-finite mean
    /// (key `init.mean`) instead of ignoring it.
    pub fn try_init_gaussian(&mut self, mean: Pose2, cov: [[f64; 3]; 3]) -> Result<(), ParamError> {
        if !(mean.x_cm.is_finite() && mean.y_cm.is_finite() && mean.theta_rad.is_finite()) {
            return Err(ParamError::new(
                "init.mean",
                format!("{mean:?} is not finite"),
            ));
        }
        let s = self.next_step();
        self.recovery.reset();
        self.mode.reset();
        self.set_known_len(self.params.filter.particles);
        let p = &mut self.cloud.particles;
        init::gaussian(
            mean,
            cov,
            self.seed,
            s,
            &mut p.x_cm,
            &mut p.y_cm,
            &mut p.theta_rad,
        );
        p.set_uniform_weights();
        self.fresh = true;
        Ok(())
    }

    /// Replaces the particle poses (weights become uniform; with hypotheses
    /// they become one hypothesis), e.g. to restore a saved state. The slices
    /// must have `filter.particles` elements (this ends a large initial set's
    /// phase) or [`ParticleFilter::len`] elements (the current size).
    pub fn set_poses(
        &mut self,
        x_cm: &[f64],
        y_cm: &[f64],
        theta_rad: &[f64],
    ) -> Result<(), ParamError> {
        let n = x_cm.len();
        let target = self.params.filter.particles;
        if (n != target && n != self.len()) || y_cm.len() != n || theta_rad.len() != n {
            return Err(ParamError::new(
                "filter.particles",
                format!(
                    "{target} particles, got {} / {} / {} poses",
                    x_cm.len(),
                    y_cm.len(),
                    theta_rad.len()
                ),
            ));
        }
        if n != self.len() {
            self.initial_left = 0;
        }
        if n != self.len() || self.tracking.is_some() {
            self.set_known_len(n);
        }
        let p = &mut self.cloud.particles;
        p.x_cm.copy_from_slice(x_cm);
        p.y_cm.copy_from_slice(y_cm);
        p.theta_rad.copy_from_slice(theta_rad);
        p.set_uniform_weights();
        self.fresh = true;
        self.recovery.reset();
        self.mode.reset();
        Ok(())
    }

    /// Sizes the set for `n` known poses; with hypotheses, all of them one
    /// hypothesis.
    fn set_known_len(&mut self, n: usize) {
        self.cloud.set_len(n);
        if let Some(t) = &mut self.tracking {
            t.cover(&mut self.cloud, n, self.params.hypotheses.max);
        }
    }
}
