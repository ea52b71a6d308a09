//! Multi-hypothesis Monte Carlo localization (`hypotheses.enabled`, on in
//! `data/params.wean.json`).
//!
//! The same motion and beam models as [`crate::ParticleFilter`], but the
//! particle set is a **mixture of hypotheses** (Vermaak, Doucet & Pérez,
//! "Maintaining multimodality through mixture tracking", ICCV 2003): each
//! hypothesis is a cluster of particles with its own weight, and resampling
//! happens *within* a hypothesis, never across. One filter step:
//!
//! 1. motion: [`crate::motion`] on every particle (as the plain filter);
//! 2. weights: the scan log-likelihood `ll_i` of every particle (map prior:
//!    a centre in an obstacle scores like a laser outside the table);
//! 3. hypothesis weights: `log pi_h += e * log mean_{i in h} exp(ll_i)` with
//!    `e = hypotheses.evidence_exponent`; renormalise; drop hypotheses more
//!    than `hypotheses.prune_nats` below the best; merge hypotheses whose means
//!    coincide;
//! 4. resampling (`hypotheses/resampling.rs`): low-variance within each
//!    hypothesis by `exp(e * ll_i)`, every surviving hypothesis getting an
//!    equal share of `filter.particles`, then roughening (`filter.roughen_*`).
//!
//! The first used scan initialises the hypotheses globally (see
//! `hypotheses/global.rs`): many candidates, tempered selection, annealed refinement,
//! clustering.
//!
//! **Why** (measured on the Wean logs, `pf-replay` survey, see the replay
//! tests): the Wean corridors repeat, so a scan fits several places about as
//! well; which one is right shows only after metres of driving. A single
//! resampled cloud keeps whichever look-alike leads after the first few scans
//! (one scan is worth tens of nats with 90 beams) and the right place dies out
//! before the evidence turns. Keeping each place as a hypothesis with an equal
//! share of particles lets it stay precisely tracked while it is behind, and
//! the exponent `e < 1` accounts for the beams of a scan not being
//! independent (the same object seen by neighbouring beams).
//!
//! The estimate is the mean of the most probable hypothesis, not of the
//! mixture (a mean between two corridors is in a wall).
//!
//! Same seed, parameters and calls: bit-identical particles for any rayon
//! thread count (per-particle random streams, sums in fixed chunks).

mod global;
mod resampling;

use crate::agreement;
use crate::error::ParamError;
use crate::estimate::{Estimate, estimate};
use crate::filter::{UpdateReport, checked_model_map};
use crate::map::OccupancyGrid;
use crate::motion::{OdometryStep, Travel};
use crate::params::Params;
use crate::particles::{Particles, ParticlesView};
use crate::pose::Pose2;
use crate::range_table::RangeTable;
use crate::raycast::BlockMask;
use crate::resample::effective_sample_size;
use crate::sensor::ScanLikelihood;
use resampling::Buffers;
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Hypotheses whose means are this close (cm, rad) are merged.
const MERGE_CM: f64 = 50.0;
const MERGE_RAD: f64 = 0.2;

/// Parameters of the multi-hypothesis filter (`hypotheses.*`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct HypothesisParams {
    /// `pf-replay run` uses the multi-hypothesis filter when true, else the
    /// plain [`crate::ParticleFilter`]. Default false (the report's filter);
    /// `data/params.wean.json` turns it on.
    pub enabled: bool,
    /// Most hypotheses kept at once. Default 16.
    pub max: usize,
    /// Particles within this distance (cm) and `radius_rad` of a cluster's
    /// best particle belong to it at initialisation. Default 60 cm.
    pub radius_cm: f64,
    /// See `radius_cm`, rad. Default 0.6 (34 deg).
    pub radius_rad: f64,
    /// A hypothesis whose log weight falls this far below the best one's is
    /// dropped, nats. Default 60.
    pub prune_nats: f64,
    /// Exponent on the scan likelihood in the hypothesis weights and in the
    /// resampling weights (1 = beams independent). Default 0.5.
    pub evidence_exponent: f64,
    /// Candidate poses scored at global initialisation. Default 1,000,000.
    pub init_candidates: usize,
    /// Metropolis-Hastings moves per annealing stage. Default 2.
    pub init_moves: usize,
    /// Proposal standard deviation of the first stage's moves, cm (shrinks
    /// as `1 / (1 + 0.3 stage)`). Default 20 cm.
    pub init_jitter_cm: f64,
    /// See `init_jitter_cm`, rad. Default 0.087 (5 deg).
    pub init_jitter_rad: f64,
    /// Clusters holding less than this fraction of the particles after
    /// initialisation are dropped. Default 0.0005.
    pub min_share: f64,
}

impl Default for HypothesisParams {
    fn default() -> Self {
        Self {
            enabled: false,
            max: 16,
            radius_cm: 60.0,
            radius_rad: 0.6,
            prune_nats: 60.0,
            evidence_exponent: 0.5,
            init_candidates: 1_000_000,
            init_moves: 2,
            init_jitter_cm: 20.0,
            init_jitter_rad: 0.087,
            min_share: 0.0005,
        }
    }
}

impl HypothesisParams {
    /// Range checks; the error names the dotted key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let bad = |k: &str, why: String| Err(ParamError::new(format!("hypotheses.{k}"), why));
        if self.max == 0 || self.max > 1024 {
            return bad("max", format!("{}: must be in 1..=1024", self.max));
        }
        for (k, v) in [
            ("radius_cm", self.radius_cm),
            ("radius_rad", self.radius_rad),
            ("prune_nats", self.prune_nats),
            ("evidence_exponent", self.evidence_exponent),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(k, format!("{v}: must be a number greater than 0"));
            }
        }
        if self.evidence_exponent > 1.0 {
            return bad(
                "evidence_exponent",
                format!("{}: must be at most 1", self.evidence_exponent),
            );
        }
        for (k, v) in [
            ("init_jitter_cm", self.init_jitter_cm),
            ("init_jitter_rad", self.init_jitter_rad),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(k, format!("{v}: must not be negative"));
            }
        }
        if !(0.0..1.0).contains(&self.min_share) {
            return bad(
                "min_share",
                format!("{}: must be in [0, 1)", self.min_share),
            );
        }
        if self.init_candidates > 50_000_000 {
            return bad(
                "init_candidates",
                format!("{}: must be at most 50,000,000", self.init_candidates),
            );
        }
        if self.init_moves > 100 {
            return bad(
                "init_moves",
                format!("{}: must be at most 100", self.init_moves),
            );
        }
        Ok(())
    }
}

/// One hypothesis: particles `start..start + len` of the set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hypothesis {
    /// First particle.
    pub start: usize,
    /// Number of particles.
    pub len: usize,
    /// Normalised log weight (`sum exp = 1` over the hypotheses).
    pub log_weight: f64,
}

/// Multi-hypothesis MCL on one map; see the module docs.
#[derive(Clone, Debug)]
pub struct HypothesisFilter {
    params: Params,
    grid: Arc<OccupancyGrid>,
    table: Arc<RangeTable>,
    seed: u64,
    step: u64,
    scan: ScanLikelihood,
    blocked: BlockMask,
    free_cells: Vec<u32>,
    particles: Particles,
    scratch: Particles,
    log_likelihood: Vec<f64>,
    hyps: Vec<Hypothesis>,
    moved: Travel,
    /// Reused buffers, so that a steady-state step does not allocate.
    buffers: Buffers,
    /// Wall-clock time the last `update` spent resampling (timing only).
    last_resample_time: Duration,
}

impl HypothesisFilter {
    /// Validates the parameters and checks the table as
    /// [`crate::ParticleFilter::new`] does. The particles are placed by the
    /// first used scan ([`HypothesisFilter::update`]); until then the set is
    /// empty and the estimate is the origin.
    pub fn new(
        params: &Params,
        grid: Arc<OccupancyGrid>,
        table: Arc<RangeTable>,
        seed: u64,
    ) -> Result<Self, ParamError> {
        let (grid, free_cells) = checked_model_map(params, grid, &table)?;
        Ok(Self {
            blocked: BlockMask::new(&grid, params.map.obstacle_threshold),
            scan: ScanLikelihood::new(&params.sensor),
            params: params.clone(),
            grid,
            table,
            seed,
            step: 0,
            free_cells,
            particles: Particles::with_len(0),
            scratch: Particles::with_len(0),
            log_likelihood: Vec::new(),
            hyps: Vec::new(),
            moved: Travel::default(),
            buffers: Buffers::default(),
            last_resample_time: Duration::ZERO,
        })
    }

    fn next_step(&mut self) -> u64 {
        self.step += 1;
        self.step
    }

    /// Motion update of every particle (nothing before the first scan).
    pub fn predict(&mut self, odom_prev: Pose2, odom_now: Pose2) {
        let s = self.next_step();
        let step = OdometryStep::new(odom_prev, odom_now, &self.params.motion);
        if !step.moves() || self.hyps.is_empty() {
            return;
        }
        self.moved.add(&step);
        step.move_particles(&mut self.particles, self.seed, s);
    }

    /// Sensor update (or, for the first used scan, global initialisation).
    /// Skipped, as in [`crate::ParticleFilter::update`], when the robot has not
    /// moved enough since the last used scan or no beam is usable.
    pub fn update(&mut self, ranges_cm: &[f32]) -> UpdateReport {
        let s = self.next_step();
        self.last_resample_time = Duration::ZERO;
        if !(self.hyps.is_empty() || self.moved.enough(&self.params.filter)) {
            return self.report(0.0, true, false);
        }
        self.scan.prepare(&self.table, ranges_cm);
        if self.scan.beams() == 0 {
            return self.report(0.0, true, false);
        }
        self.moved = Travel::default();
        if self.hyps.is_empty() {
            let cx = global::Context {
                grid: &self.grid,
                table: &self.table,
                scan: &self.scan,
                free_cells: &self.free_cells,
                blocked: &self.blocked,
                params: &self.params.hypotheses,
                particles: self.params.filter.particles,
                seed: self.seed,
                step: s,
            };
            let (particles, hyps) = global::initialise(&cx);
            self.particles = particles;
            self.hyps = hyps;
            self.scratch = Particles::with_len(self.params.filter.particles);
            self.log_likelihood = vec![0.0; self.params.filter.particles];
            self.buffers
                .reserve(self.params.filter.particles, self.params.hypotheses.max);
            self.hyps.reserve(self.params.hypotheses.max);
            self.buffers.hyps.clear();
            self.buffers.hyps.extend_from_slice(&self.hyps);
            let start = Instant::now();
            self.resample(s, false);
            self.last_resample_time = start.elapsed();
            return self.report(0.0, false, true);
        }
        self.weigh();
        let mean_ll =
            self.log_likelihood.iter().sum::<f64>() / self.log_likelihood.len().max(1) as f64;
        let e = self.params.hypotheses.evidence_exponent;
        for h in &mut self.hyps {
            let ll = &self.log_likelihood[h.start..h.start + h.len];
            let max = ll.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let mean = ll.iter().map(|l| (e * (l - max)).exp()).sum::<f64>() / h.len as f64;
            h.log_weight += e * max + mean.ln();
        }
        normalise(&mut self.hyps);
        // The posterior before resampling, for the report.
        self.set_mixture_weights(true);
        let report = self.report(mean_ll, false, true);
        let prune = self.params.hypotheses.prune_nats;
        let best = self
            .hyps
            .iter()
            .map(|h| h.log_weight)
            .fold(f64::NEG_INFINITY, f64::max);
        self.buffers.hyps.clear();
        self.buffers.hyps.extend(
            self.hyps
                .iter()
                .copied()
                .filter(|h| h.log_weight > best - prune),
        );
        let start = Instant::now();
        self.resample(s, true);
        self.last_resample_time = start.elapsed();
        report
    }

    /// Wall-clock time the last [`update`](Self::update) spent resampling
    /// within the hypotheses (zero when it did not). Timing only: not reproducible.
    pub fn last_resample_time(&self) -> Duration {
        self.last_resample_time
    }

    /// Scan log-likelihood of every particle, with the map prior.
    fn weigh(&mut self) {
        let p = &self.particles;
        self.log_likelihood.resize(p.len(), 0.0);
        self.scan.evaluate_with_prior(
            &self.table,
            &self.blocked,
            &p.x_cm,
            &p.y_cm,
            &p.theta_rad,
            &mut self.log_likelihood,
        );
    }

    /// The report from the current (pre-resampling) weights.
    fn report(&self, mean_ll: f64, skipped: bool, resampled: bool) -> UpdateReport {
        UpdateReport::of_weights(&self.particles.weight, mean_ll, resampled, skipped)
    }

    fn estimate_of(&self, h: &Hypothesis) -> Estimate {
        let r = h.start..h.start + h.len;
        let p = &self.particles;
        estimate(&ParticlesView {
            x_cm: &p.x_cm[r.clone()],
            y_cm: &p.y_cm[r.clone()],
            theta_rad: &p.theta_rad[r.clone()],
            weight: &p.weight[r.clone()],
            log_weight: &p.log_weight[r],
        })
    }

    /// The estimate of the most probable hypothesis (`ess` is the mixture's).
    pub fn estimate(&self) -> Estimate {
        match self.best_hypothesis() {
            Some(h) => Estimate {
                ess: effective_sample_size(&self.particles.weight),
                ..self.estimate_of(&h)
            },
            None => estimate(&self.particles.view()),
        }
    }

    /// The most probable hypothesis, if initialised.
    pub fn best_hypothesis(&self) -> Option<Hypothesis> {
        self.hyps
            .iter()
            .copied()
            .max_by(|a, b| a.log_weight.total_cmp(&b.log_weight))
    }

    /// The hypotheses (particle ranges and weights).
    pub fn hypotheses(&self) -> &[Hypothesis] {
        &self.hyps
    }

    /// Number of live hypotheses (0 before the first used scan).
    pub fn hypothesis_count(&self) -> usize {
        self.hyps.len()
    }

    /// All particles with weights `pi_h / len_h` (summing to 1).
    pub fn particles(&self) -> ParticlesView<'_> {
        self.particles.view()
    }

    /// Number of particles (0 before the first scan).
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    /// True before the first used scan.
    pub fn is_empty(&self) -> bool {
        self.particles.len() == 0
    }

    /// The validated parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// As [`crate::ParticleFilter::expected_scan`].
    pub fn expected_scan(&self, robot_pose: Pose2) -> Vec<f32> {
        agreement::expected_scan(&self.grid, &self.params, robot_pose)
    }

    /// As [`crate::ParticleFilter::beam_agreement`].
    pub fn beam_agreement(&self, robot_pose: Pose2, ranges_cm: &[f32], tolerance_cm: f64) -> f64 {
        agreement::beam_agreement(
            &self.grid,
            &self.params,
            robot_pose,
            ranges_cm,
            tolerance_cm,
        )
    }
}

/// Renormalises log weights (log-sum-exp).
fn normalise(hyps: &mut [Hypothesis]) {
    let max = hyps
        .iter()
        .map(|h| h.log_weight)
        .fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        let u = -(hyps.len().max(1) as f64).ln();
        hyps.iter_mut().for_each(|h| h.log_weight = u);
        return;
    }
    let lse = max
        + hyps
            .iter()
            .map(|h| (h.log_weight - max).exp())
            .sum::<f64>()
            .ln();
    hyps.iter_mut().for_each(|h| h.log_weight -= lse);
}

#[cfg(test)]
mod tests;
