//! The particle filter: composes the steps, owns the particle set.
//!
//! `predict` (motion model on every particle) and `update` (beam model,
//! normalise, resample-if) are the two steps; everything random is drawn from
//! per-particle streams keyed by `(seed, purpose, step counter, particle
//! index)` and every reduction is a sequential sum, so the same seed and the
//! same sequence of calls give bit-identical particles and weights for any
//! rayon thread count. Each call of `init_*`, `predict`, `update` and
//! `resample_now` advances the step counter.
//!
//! `update` = beam model ([`crate::sensor::ScanLikelihood`]) times a map
//! prior: a particle whose robot centre is in a blocking cell (obstacle,
//! unknown, off the map) is impossible and scores as low as one whose laser
//! is outside the range table (1000x less likely per beam than a reading the
//! map does not explain). Then the log-weights are normalised (log-sum-exp),
//! and low-variance resampling runs if `ESS < resample_ess_fraction * N`.
//! Scans taken while the robot stands still are skipped (see
//! [`crate::FilterParams::update_min_translation_cm`]).
//!
//! Two additions to the report's filter make global localization reliable
//! (both documented in [`crate::FilterParams`], both can be switched off):
//! global initialisation draws `filter.initial_particles` (200,000) and the
//! first used scan's low-variance resampling reduces them to
//! `filter.particles` (a fixed-size version of KLD-sampling's large initial
//! set), and every resampling is followed by roughening
//! (`filter.roughen_*`, 1 cm and 0.005 rad). Measured on simulated 60 s
//! nominal runs (issue 6's bound: converged within 20 s, then RMSE <=
//! 0.15 m and <= 3 deg), filter seeded like the simulation: the report's
//! filter met it for 1/5 (demo map) and 2/5 (Wean map) of seeds 1-5; the
//! large set alone 4/5 and 4/5; roughening (2 cm) alone 2/8 and 4/8 of
//! seeds 6-13; both 13/13 on each map for seeds 1-13. On robotdata1.log,
//! seeds 1-5 reach one common trajectory with both (2/5 without).

use crate::agreement;
use crate::error::ParamError;
use crate::estimate::{Estimate, estimate};
use crate::init;
use crate::map::OccupancyGrid;
use crate::motion::{OdometryStep, Travel};
use crate::params::Params;
use crate::particles::{Particles, ParticlesView};
use crate::pose::Pose2;
use crate::range_table::{RangeTable, RangeTableConfig};
use crate::raycast::BlockMask;
use crate::resample::effective_sample_size;
use crate::sensor::ScanLikelihood;
use rayon::prelude::*;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Number of beams of the Wean laser (and of [`ParticleFilter::expected_scan`]).
pub const SCAN_BEAMS: usize = 180;

const CHUNK: usize = 1024;

/// Summary of one sensor update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateReport {
    /// Effective sample size after weighting, before any resampling.
    pub ess: f64,
    /// Largest normalised weight after weighting, before any resampling.
    pub max_weight: f64,
    /// Mean over particles of the scan log-likelihood (sum over used beams).
    pub mean_log_likelihood: f64,
    /// Whether the particles were resampled.
    pub resampled: bool,
    /// The scan was not used because the robot had not moved enough since
    /// the last used scan (`filter.update_min_*`); nothing changed.
    pub skipped: bool,
}

impl UpdateReport {
    /// The report of an update whose normalised weights, before any
    /// resampling, are `weight`: both filters report this way.
    pub(crate) fn of_weights(
        weight: &[f64],
        mean_log_likelihood: f64,
        resampled: bool,
        skipped: bool,
    ) -> Self {
        Self {
            ess: effective_sample_size(weight),
            max_weight: weight.iter().copied().fold(0.0, f64::max),
            mean_log_likelihood,
            resampled,
            skipped,
        }
    }
}

/// Monte Carlo Localization on one map.
#[derive(Clone, Debug)]
pub struct ParticleFilter {
    params: Params,
    grid: Arc<OccupancyGrid>,
    table: Arc<RangeTable>,
    seed: u64,
    step: u64,
    particles: Particles,
    scratch: Particles,
    log_likelihood: Vec<f64>,
    indices: Vec<usize>,
    free_cells: Vec<u32>,
    scan: ScanLikelihood,
    /// Cells a robot centre cannot be in (obstacle, unknown, off the map).
    blocked: BlockMask,
    /// Odometry travel since the last applied update.
    moved: Travel,
    /// No scan applied since the last initialisation.
    fresh: bool,
    /// Used scans left before a large initial set (`filter.initial_particles`)
    /// is reduced to `filter.particles`; 0 when the set has its normal size.
    initial_left: usize,
    /// Wall-clock time the last `update` spent resampling (not reproducible;
    /// kept out of [`UpdateReport`] so that reports compare equal across runs).
    last_resample_time: Duration,
}

/// What both filters check before they start: the parameters are valid,
/// `table` was built for `grid` with them, and some cell is free. Returns the
/// map the model uses (`grid` thinned by `map.erode_cm`, see
/// [`OccupancyGrid::eroded`]) and its free cells (for uniform initialisation).
pub(crate) fn checked_model_map(
    params: &Params,
    grid: Arc<OccupancyGrid>,
    table: &RangeTable,
) -> Result<(Arc<OccupancyGrid>, Vec<u32>), ParamError> {
    params.validate()?;
    if table.key() != RangeTable::cache_key(&grid, &RangeTableConfig::from_params(params)) {
        return Err(ParamError::new(
            "range_table",
            "the table was built for another map or table configuration; rebuild it with \
             RangeTable::build(&grid, &RangeTableConfig::from_params(&params))",
        ));
    }
    let m = &params.map;
    let grid = if m.erode_cm > 0.0 {
        Arc::new(grid.eroded(m.erode_cm, m.obstacle_threshold, m.free_threshold))
    } else {
        grid
    };
    let free_cells = init::free_cells(&grid, m.free_threshold);
    if free_cells.is_empty() {
        return Err(ParamError::new(
            "map.free_threshold",
            format!("no map cell has occupancy below {}", m.free_threshold),
        ));
    }
    Ok((grid, free_cells))
}

impl ParticleFilter {
    /// Validates the parameters, checks that `table` was built for `grid`
    /// with these parameters, and initialises the particles uniformly in free
    /// space (step 0). Errors name the parameter (`range_table` for a table
    /// of another map/configuration, `map.free_threshold` if no cell is free).
    pub fn new(
        params: &Params,
        grid: Arc<OccupancyGrid>,
        table: Arc<RangeTable>,
        seed: u64,
    ) -> Result<Self, ParamError> {
        let (grid, free_cells) = checked_model_map(params, grid, &table)?;
        // Allocated once at the largest size the set can have.
        let n = params.filter.particles.max(params.filter.initial_particles);
        let blocked = BlockMask::new(&grid, params.map.obstacle_threshold);
        let mut pf = Self {
            params: params.clone(),
            grid,
            table,
            seed,
            step: 0,
            particles: Particles::with_len(n),
            scratch: Particles::with_len(n),
            log_likelihood: vec![0.0; n],
            indices: vec![0; n],
            initial_left: 0,
            free_cells,
            scan: ScanLikelihood::new(&params.sensor),
            moved: Travel::default(),
            fresh: true,
            blocked,
            last_resample_time: Duration::ZERO,
        };
        pf.init_uniform_free();
        Ok(pf)
    }

    /// Re-initialises uniformly over free cells with uniform headings, with
    /// `max(filter.initial_particles, filter.particles)` particles; a set
    /// larger than `filter.particles` is kept for `filter.initial_updates`
    /// used scans, then reduced by low-variance resampling (see
    /// [`crate::FilterParams::initial_particles`]).
    pub fn init_uniform_free(&mut self) {
        let s = self.next_step();
        let f = &self.params.filter;
        let n = f.particles.max(f.initial_particles);
        self.initial_left = if n > f.particles {
            f.initial_updates
        } else {
            0
        };
        self.set_len(n);
        let p = &mut self.particles;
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
        self.fresh = true;
    }

    /// Re-initialises from a Gaussian about `mean` with covariance `cov` over
    /// `(x cm, y cm, theta rad)`. A singular or indefinite covariance is
    /// handled by [`crate::init::cholesky3`] (degenerate directions get no
    /// spread, NaN entries count as 0). A non-finite `mean` leaves the
    /// particles unchanged; [`ParticleFilter::try_init_gaussian`] reports it.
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
        self.set_len(self.params.filter.particles);
        let p = &mut self.particles;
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

    /// Replaces the particle poses (weights become uniform), e.g. to restore
    /// a saved state. The slices must have `filter.particles` elements (this
    /// ends a large initial set's phase) or [`ParticleFilter::len`] elements
    /// (the current size).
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
            self.set_len(n);
            self.initial_left = 0;
        }
        let p = &mut self.particles;
        p.x_cm.copy_from_slice(x_cm);
        p.y_cm.copy_from_slice(y_cm);
        p.theta_rad.copy_from_slice(theta_rad);
        p.set_uniform_weights();
        self.fresh = true;
        Ok(())
    }

    /// Motion update: `sample_motion_model_odometry` on every particle for
    /// the odometry step `odom_prev -> odom_now`. A step with a non-finite
    /// value (NaN or infinite odometry) is ignored rather than poisoning
    /// every particle.
    pub fn predict(&mut self, odom_prev: Pose2, odom_now: Pose2) {
        let s = self.next_step();
        let step = OdometryStep::new(odom_prev, odom_now, &self.params.motion);
        if !step.moves() {
            return;
        }
        self.moved.add(&step);
        step.move_particles(&mut self.particles, self.seed, s);
    }

    /// Sensor update with one scan (`ranges_cm[i]` = beam `i`, at
    /// `-90 deg + i * 180 deg / len` from the laser heading; 180 beams in the
    /// Wean logs): weights, normalisation, then low-variance resampling if
    /// `ESS < resample_ess_fraction * N` (always when the fraction is 1).
    ///
    /// The scan is skipped (nothing changes, `skipped` is set) if the robot
    /// has not moved enough since the last used scan, see
    /// [`crate::FilterParams::update_min_translation_cm`], or if it has no
    /// usable beam.
    pub fn update(&mut self, ranges_cm: &[f32]) -> UpdateReport {
        let s = self.next_step();
        self.last_resample_time = Duration::ZERO;
        if !(self.fresh || self.moved.enough(&self.params.filter)) {
            return self.skipped_report();
        }
        self.scan.prepare(&self.table, ranges_cm);
        let n = self.particles.len();
        if self.scan.beams() == 0 {
            return self.skipped_report();
        }
        self.fresh = false;
        self.moved = Travel::default();
        let p = &mut self.particles;
        // With the map prior: a robot centre inside an obstacle, unknown or off
        // the map is impossible.
        self.scan.evaluate_with_prior(
            &self.table,
            &self.blocked,
            &p.x_cm,
            &p.y_cm,
            &p.theta_rad,
            &mut self.log_likelihood,
        );
        // Normalise in the log domain: w_i = exp(lw_i - max) / sum.
        let mut max = f64::NEG_INFINITY;
        for (lw, ll) in p.log_weight.iter_mut().zip(&self.log_likelihood) {
            *lw += ll;
            max = max.max(*lw);
        }
        p.weight
            .par_chunks_mut(CHUNK)
            .zip(p.log_weight.par_chunks(CHUNK))
            .for_each(|(w, lw)| {
                for (w, lw) in w.iter_mut().zip(lw) {
                    *w = (lw - max).exp();
                }
            });
        let sum: f64 = p.weight.iter().sum();
        let log_norm = max + sum.ln();
        let inv = 1.0 / sum;
        p.weight
            .par_chunks_mut(CHUNK)
            .zip(p.log_weight.par_chunks_mut(CHUNK))
            .for_each(|(w, lw)| {
                for (w, lw) in w.iter_mut().zip(lw) {
                    *w *= inv;
                    *lw -= log_norm;
                }
            });
        let mean_log_likelihood = self.log_likelihood.iter().sum::<f64>() / n as f64;
        let mut report = UpdateReport::of_weights(&p.weight, mean_log_likelihood, false, false);
        let frac = self.params.filter.resample_ess_fraction;
        let mut resampled = frac >= 1.0 || report.ess < frac * n as f64;
        if self.initial_left > 0 {
            self.initial_left -= 1;
            // The large initial set is reduced whatever the ESS says.
            resampled |= self.initial_left == 0;
        }
        if resampled {
            let start = Instant::now();
            self.resample(s);
            self.last_resample_time = start.elapsed();
        }
        report.resampled = resampled;
        report
    }

    fn skipped_report(&self) -> UpdateReport {
        UpdateReport::of_weights(&self.particles.weight, 0.0, false, true)
    }

    /// The current estimate.
    pub fn estimate(&self) -> Estimate {
        estimate(&self.particles.view())
    }

    /// The particle set.
    pub fn particles(&self) -> ParticlesView<'_> {
        self.particles.view()
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    /// Always false: a filter has at least one particle.
    pub fn is_empty(&self) -> bool {
        self.particles.len() == 0
    }

    /// Wall-clock time the last [`update`](Self::update) spent resampling
    /// (zero when it did not resample). Timing only: not reproducible.
    pub fn last_resample_time(&self) -> Duration {
        self.last_resample_time
    }

    /// Steps taken so far (init, predict and update calls).
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// The validated parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The range table in use.
    pub fn range_table(&self) -> &Arc<RangeTable> {
        &self.table
    }

    /// The map the model uses: the one given to [`ParticleFilter::new`],
    /// thinned by `map.erode_cm` when that is set.
    pub fn grid(&self) -> &Arc<OccupancyGrid> {
        &self.grid
    }

    /// The [`SCAN_BEAMS`] ranges (cm) the map predicts for a robot pose:
    /// exact ray casts from its laser pose (not the quantised table). See
    /// [`crate::agreement::expected_scan`].
    pub fn expected_scan(&self, robot_pose: Pose2) -> Vec<f32> {
        agreement::expected_scan(&self.grid, &self.params, robot_pose)
    }

    /// Fraction of the used beams whose reading (as the beam model sees it) is
    /// within `tolerance_cm` of the exact ray cast from the laser pose of
    /// `robot_pose`; see [`crate::agreement::beam_agreement`].
    pub fn beam_agreement(&self, robot_pose: Pose2, ranges_cm: &[f32], tolerance_cm: f64) -> f64 {
        agreement::beam_agreement(
            &self.grid,
            &self.params,
            robot_pose,
            ranges_cm,
            tolerance_cm,
        )
    }

    fn next_step(&mut self) -> u64 {
        let s = self.step;
        self.step += 1;
        s
    }
}

mod resampling;
#[cfg(test)]
mod tests;
