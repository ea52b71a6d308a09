//! The particle set as structure of arrays.

/// Particles: poses in three arrays plus log-weights and normalised weights.
#[derive(Clone, Debug, Default)]
pub(crate) struct Particles {
    pub x_cm: Vec<f64>,
    pub y_cm: Vec<f64>,
    pub theta_rad: Vec<f64>,
    /// Normalised log-weights (`ln w_i`, `sum w_i = 1`).
    pub log_weight: Vec<f64>,
    /// Normalised weights.
    pub weight: Vec<f64>,
}

impl Particles {
    pub fn with_len(n: usize) -> Self {
        let uniform = 1.0 / n as f64;
        Self {
            x_cm: vec![0.0; n],
            y_cm: vec![0.0; n],
            theta_rad: vec![0.0; n],
            log_weight: vec![uniform.ln(); n],
            weight: vec![uniform; n],
        }
    }

    pub fn len(&self) -> usize {
        self.x_cm.len()
    }

    /// Changes the number of particles (new ones at the origin) and makes the
    /// weights uniform. Within the capacity of the first allocation this does
    /// not allocate.
    pub fn resize(&mut self, n: usize) {
        for a in [
            &mut self.x_cm,
            &mut self.y_cm,
            &mut self.theta_rad,
            &mut self.log_weight,
            &mut self.weight,
        ] {
            a.resize(n, 0.0);
        }
        self.set_uniform_weights();
    }

    /// Empties the pose arrays for [`push_pose`](Self::push_pose), with
    /// room for `n` poses (allocates only when the capacity is smaller); the
    /// weights stay as they are until [`resize`](Self::resize) evens the
    /// arrays out again.
    ///
    /// Why: growing a set with `resize` writes every new slot before the
    /// draws overwrite it. The KLD resampling sized its scratch set to
    /// `kld.max_particles` (10,000) every update and then cut it to the
    /// ~2,000 drawn: that memset was 5 % of a default robotdata1 replay
    /// (`perf`, lfspeed2).
    pub fn clear_poses(&mut self, n: usize) {
        for a in [&mut self.x_cm, &mut self.y_cm, &mut self.theta_rad] {
            a.clear();
            a.reserve(n);
        }
    }

    /// Cuts the pose arrays to their first `n` poses (see
    /// [`clear_poses`](Self::clear_poses)).
    pub fn truncate_poses(&mut self, n: usize) {
        for a in [&mut self.x_cm, &mut self.y_cm, &mut self.theta_rad] {
            a.truncate(n);
        }
    }

    /// Appends one pose (see [`clear_poses`](Self::clear_poses)).
    #[inline]
    pub fn push_pose(&mut self, x_cm: f64, y_cm: f64, theta_rad: f64) {
        self.x_cm.push(x_cm);
        self.y_cm.push(y_cm);
        self.theta_rad.push(theta_rad);
    }

    pub fn set_uniform_weights(&mut self) {
        let uniform = 1.0 / self.len() as f64;
        self.weight.fill(uniform);
        self.log_weight.fill(uniform.ln());
    }

    pub fn view(&self) -> ParticlesView<'_> {
        ParticlesView {
            x_cm: &self.x_cm,
            y_cm: &self.y_cm,
            theta_rad: &self.theta_rad,
            weight: &self.weight,
            log_weight: &self.log_weight,
        }
    }
}

/// Read-only view of the particle set.
#[derive(Clone, Copy, Debug)]
pub struct ParticlesView<'a> {
    /// x positions, cm.
    pub x_cm: &'a [f64],
    /// y positions, cm.
    pub y_cm: &'a [f64],
    /// Headings, rad, in `(-pi, pi]` after a motion update.
    pub theta_rad: &'a [f64],
    /// Normalised weights (sum 1).
    pub weight: &'a [f64],
    /// Natural logarithms of `weight`.
    pub log_weight: &'a [f64],
}

impl ParticlesView<'_> {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.x_cm.len()
    }

    /// True if there are no particles (never the case for a filter's view).
    pub fn is_empty(&self) -> bool {
        self.x_cm.is_empty()
    }
}

impl<'a> ParticlesView<'a> {
    /// The particles `r` (e.g. one hypothesis's), weights as they are.
    pub(crate) fn range(&self, r: std::ops::Range<usize>) -> ParticlesView<'a> {
        ParticlesView {
            x_cm: &self.x_cm[r.clone()],
            y_cm: &self.y_cm[r.clone()],
            theta_rad: &self.theta_rad[r.clone()],
            weight: &self.weight[r.clone()],
            log_weight: &self.log_weight[r],
        }
    }
}

/// The particle set with the per-particle buffers the filter's steps share:
/// the scan log-likelihood of each particle (written by the weight step, read
/// by the posterior and resampling steps) and the resampling scratch space.
/// Allocated once at the largest size the set can have, so that resizing
/// within it does not allocate.
#[derive(Clone, Debug, Default)]
pub(crate) struct Cloud {
    /// The particles.
    pub particles: Particles,
    /// Where resampling writes the next set (then swapped in).
    pub scratch: Particles,
    /// Scan log-likelihood of each particle in the last weight step.
    pub log_likelihood: Vec<f64>,
    /// Resampled indices.
    pub indices: Vec<usize>,
    /// Per-particle scratch of the recover step's log marginal likelihood
    /// ([`crate::recovery`]).
    pub terms: Vec<f64>,
}

impl Cloud {
    /// `n` particles at the origin (uniform weights), room for `n`.
    pub fn with_len(n: usize) -> Self {
        Self {
            particles: Particles::with_len(n),
            scratch: Particles::with_len(n),
            log_likelihood: vec![0.0; n],
            indices: vec![0; n],
            terms: vec![0.0; n],
        }
    }

    /// Sets the number of particles and of their buffers (weights uniform).
    pub fn set_len(&mut self, n: usize) {
        self.particles.resize(n);
        self.scratch.resize(n);
        self.log_likelihood.resize(n, 0.0);
        self.terms.resize(n, 0.0);
    }
}
