//! The particle filter: one struct that owns the particle set and composes
//! the steps of Monte Carlo Localization (Thrun et al., Table 8.2), the way
//! Beluga's `amcl_core.hpp` composes propagate, reweight, resample-if:
//!
//! | step | where | what |
//! |---|---|---|
//! | predict | [`ParticleFilter::predict`], [`crate::motion`] | `sample_motion_model_odometry` on every particle |
//! | gate | [`ParticleFilter::update`] | skip scans taken while standing still (`filter.update_min_*`) |
//! | weight | `weigh` below, `Sensor::score_with_prior` | scan log-likelihood (`sensor.model`: beam or likelihood field) with the map prior (`filter.free_space_prior`), tempered by `filter.evidence_exponent` in the posterior |
//! | recover | `recover` below, [`crate::recovery`] | augmented MCL with sensor-based resetting (`filter.recovery`, on by default; it searches only when the fit says the filter is lost) |
//! | posterior | `posterior` below | single cloud: normalised weights; hypotheses: mixture weights, pruning |
//! | resample | `filter/resampling.rs`, `hypotheses/resampling.rs`, [`crate::kld`] | low-variance, when and to how many (fixed, or KLD-sampling) |
//! | estimate | [`ParticleFilter::estimate`], [`crate::estimate`], `filter/mode.rs` | weighted mean of the cloud, of its heaviest cluster (`filter.estimate_radius_cm`) or of the best hypothesis |
//!
//! **Multi-hypothesis tracking** (`hypotheses.enabled`, on by default) is a
//! component of this filter, not a second
//! filter: [`crate::hypotheses`] owns the hypotheses (particle ranges of the
//! one set, with weights), initialises them globally from the first used scan,
//! and supplies the posterior, resampling and estimate steps for a mixture.
//! Without it the set is one cloud (the report's filter).
//!
//! Everything random is drawn from per-particle streams keyed by `(seed,
//! purpose, step counter, particle index)` and every reduction is a sequential
//! sum (or a sum over fixed chunks), so the same seed and the same sequence of
//! calls give bit-identical particles and weights for any rayon thread count.
//! Each call of `init_*`, `predict`, `update` and `resample_now` advances the
//! step counter (`new` makes step 0).
//!
//! The weight step is the sensor model `sensor.model` selects
//! ([`crate::sensor::Sensor`]: the beam model over the range table, or the
//! likelihood field, which needs no table) times a map prior: a particle whose
//! robot centre is in a blocking cell (obstacle, unknown, off the map) is
//! impossible and scores as low as one whose laser is outside the range table
//! (1000x less likely per beam than a reading the map does not explain). The
//! hypotheses' global initialisation and the recover step score poses through
//! the same call (`Sensor::score_with_prior`). The single cloud's weights are normalised in the log
//! domain (log-sum-exp) and low-variance resampling runs if `ESS <
//! resample_ess_fraction * N`.
//!
//! Two additions to the report's filter make global localization of the single
//! cloud reliable (both documented in [`crate::FilterParams`], both can be
//! switched off): global initialisation draws `filter.initial_particles`
//! (200,000) and the first used scan's low-variance resampling reduces them to
//! `filter.particles` (a fixed-size version of KLD-sampling's large initial
//! set), and every resampling is followed by roughening (`filter.roughen_*`,
//! 1 cm and 0.005 rad). Measured on simulated 60 s nominal runs (issue 6's
//! bound: converged within 20 s, then RMSE <= 0.15 m and <= 3 deg), filter
//! seeded like the simulation: the report's filter met it for 1/5 (demo map)
//! and 2/5 (Wean map) of seeds 1-5; the large set alone 4/5 and 4/5;
//! roughening (2 cm) alone 2/8 and 4/8 of seeds 6-13; both 13/13 on each map
//! for seeds 1-13. On robotdata1.log, seeds 1-5 reach one common trajectory
//! with both (2/5 without).

mod init;
mod mode;
mod resampling;

use crate::agreement;
use crate::error::ParamError;
use crate::estimate::Estimate;
use crate::hypotheses::{GlobalContext, Tracking};
use crate::init as sampling;
use crate::kld::KldSampler;
use crate::map::OccupancyGrid;
use crate::motion::{OdometryStep, Travel};
use crate::params::Params;
use crate::particles::{Cloud, ParticlesView};
use crate::pose::Pose2;
use crate::range_table::{RangeTable, RangeTableConfig};
use crate::raycast::BlockMask;
use crate::recovery::{Recovery, Scorer};
use crate::resample::effective_sample_size;
use crate::scan::ScanGeometry;
use crate::sensor::{BeamSensor, Sensor, SensorModel, SensorModelKind};
use rayon::prelude::*;
use std::sync::Arc;
use std::time::{Duration, Instant};

const CHUNK: usize = 1024;
/// Chunks per rayon task at least ([`crate::init::MIN_PARTICLES_PER_TASK`]).
const MIN_TASK_CHUNKS: usize = crate::init::MIN_PARTICLES_PER_TASK / CHUNK;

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
    /// Particles replaced by the recover step at this update
    /// (`filter.recovery`, see [`crate::recovery`]); 0 when it is off.
    pub injected: usize,
    /// Hypotheses spawned by the recover step at this update (with
    /// `hypotheses.enabled` and `filter.recovery.enabled`; `injected` counts
    /// their particles).
    pub spawned: usize,
    /// Long-term average likelihood after this update, `ln w_slow` in nats
    /// per used beam (see [`crate::recovery`]); NaN before the first used
    /// scan. Tracked whether or not recovery is enabled.
    pub log_w_slow: f64,
    /// Short-term average likelihood, `ln w_fast`, nats per used beam.
    pub log_w_fast: f64,
}

impl UpdateReport {
    /// The report of an update whose normalised weights, before any
    /// resampling, are `weight`.
    fn of_weights(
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
            injected: 0,
            spawned: 0,
            log_w_slow: f64::NAN,
            log_w_fast: f64::NAN,
        }
    }
}

/// Monte Carlo Localization on one map; see the module docs.
#[derive(Clone, Debug)]
pub struct ParticleFilter {
    params: Params,
    grid: Arc<OccupancyGrid>,
    seed: u64,
    step: u64,
    /// The particles and their per-particle buffers.
    cloud: Cloud,
    /// Free cells of the model's map (uniform initialisation).
    free_cells: Vec<u32>,
    /// The sensor model (`sensor.model`), prepared for the current scan.
    sensor: Sensor,
    /// Cells a robot centre cannot be in (obstacle, unknown, off the map), on
    /// the map as given: `map.erode_cm` thins the walls the sensor model
    /// sees, not the space a robot can stand in.
    blocked: BlockMask,
    /// The map's non-free cells (as given, at `map.free_threshold`): the
    /// estimate's position is kept out of them when the cloud allows
    /// (`estimate::in_free_space`).
    not_free: BlockMask,
    /// The grid's blocking cells at `map.obstacle_threshold`, for the ray
    /// casts of [`ParticleFilter::expected_scan`] and
    /// [`ParticleFilter::beam_agreement`].
    rays: Arc<BlockMask>,
    /// Multi-hypothesis tracking (`hypotheses.enabled`); `None`: one cloud.
    tracking: Option<Tracking>,
    /// KLD-sampling (`filter.kld.enabled`); `None`: a fixed count.
    kld: Option<KldSampler>,
    /// The recover step's averages and buffers (`filter.recovery`).
    recovery: Recovery,
    /// The estimate step's cluster (`filter.estimate_radius_cm`).
    mode: mode::ModeFinder,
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
    /// Wall-clock time the last `predict_and_update` spent on its motion
    /// update when that ran on its own (zero when fused with the weight step).
    last_motion_time: Duration,
}

/// What the filter checks before it starts: the parameters are valid, the
/// beam model has a `table` built for `grid` with them (the likelihood field
/// needs none and ignores one), and some cell is free. Returns the map the
/// model uses (`grid` thinned by `map.erode_cm`, see [`OccupancyGrid::eroded`]),
/// its free cells (for uniform initialisation) and the sensor model.
fn checked_model(
    params: &Params,
    grid: Arc<OccupancyGrid>,
    table: Option<Arc<RangeTable>>,
) -> Result<(Arc<OccupancyGrid>, Vec<u32>, Sensor), ParamError> {
    params.validate()?;
    let table = match (params.sensor.model, table) {
        (SensorModelKind::LikelihoodField, _) => None,
        (SensorModelKind::Beam, None) => {
            return Err(ParamError::new(
                "range_table",
                "sensor.model = beam reads the range table; build it with \
                 RangeTable::build(&grid, &RangeTableConfig::from_params(&params))",
            ));
        }
        (SensorModelKind::Beam, Some(t)) => Some(t),
    };
    if let Some(table) = &table
        && table.key() != RangeTable::cache_key(&grid, &RangeTableConfig::from_params(params))
    {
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
    let free_cells = sampling::free_cells(&grid, m.free_threshold);
    if free_cells.is_empty() {
        return Err(ParamError::new(
            "map.free_threshold",
            format!("no map cell has occupancy below {}", m.free_threshold),
        ));
    }
    // The field is built over the model's map (after `map.erode_cm`).
    let sensor = match table {
        Some(t) => Sensor::Beam(BeamSensor::new(&params.sensor, t)),
        None => Sensor::likelihood_field(params, &grid),
    };
    Ok((grid, free_cells, sensor))
}

impl ParticleFilter {
    /// Validates the parameters, checks that `table` was built for `grid`
    /// with these parameters, and initialises (step 0): uniformly in free
    /// space, or, with `hypotheses.enabled`, by the first used scan (until
    /// then the set is empty and the estimate is the origin; see
    /// [`ParticleFilter::init_uniform_free`]). Errors name the parameter
    /// (`range_table` for a table of another map/configuration,
    /// `map.free_threshold` if no cell is free).
    pub fn new(
        params: &Params,
        grid: Arc<OccupancyGrid>,
        table: Arc<RangeTable>,
        seed: u64,
    ) -> Result<Self, ParamError> {
        Self::with_table(params, grid, Some(table), seed)
    }

    /// [`ParticleFilter::new`] with the range table optional: the beam model
    /// (`sensor.model = beam`) needs it (`range_table` error without), the
    /// likelihood field does not read one (a given table is ignored), so a
    /// likelihood-field filter never builds or loads the table.
    pub fn with_table(
        params: &Params,
        grid: Arc<OccupancyGrid>,
        table: Option<Arc<RangeTable>>,
        seed: u64,
    ) -> Result<Self, ParamError> {
        let given = grid.clone();
        let (grid, free_cells, sensor) = checked_model(params, grid, table)?;
        let tracking = params.hypotheses.enabled.then(|| Tracking::new(params));
        // Allocated once at the largest size the set can have (the
        // hypotheses' global initialisation brings its own set).
        let f = &params.filter;
        let n = if tracking.is_some() {
            0
        } else if f.kld.enabled {
            f.particles
                .max(f.initial_particles)
                .max(f.kld.max_particles)
        } else {
            f.particles.max(f.initial_particles)
        };
        let m = &params.map;
        let prior_threshold = if f.free_space_prior {
            m.free_threshold
        } else {
            m.obstacle_threshold
        };
        // The prior on the map as given, not the eroded one: erosion turns a
        // bar one or two cells thick grey, and the likelihood field (which
        // casts no rays) then let robotdata2's cloud stand in the bar's tip
        // (180-183 s, 31 of 1,126 second-half estimates outside free space).
        let blocked = BlockMask::new(&given, prior_threshold);
        let not_free = BlockMask::new(&given, m.free_threshold);
        let rays = Arc::new(BlockMask::new(&grid, m.obstacle_threshold));
        let mode = mode::ModeFinder::new(&grid, f.estimate_radius_cm);
        let kld = f.kld.enabled.then(|| {
            let room = tracking.as_ref().map_or(n, Tracking::capacity);
            KldSampler::new(room, f.kld.max_particles)
        });
        let mut pf = Self {
            params: params.clone(),
            grid,
            seed,
            step: 0,
            cloud: Cloud::with_len(n),
            initial_left: 0,
            free_cells,
            sensor,
            tracking,
            kld,
            // With hypotheses the recover step searches with the global
            // initialisation's own buffers; the injection buffers stay empty.
            recovery: Recovery::new(
                &f.recovery,
                if params.hypotheses.enabled { 0 } else { n },
                window_scans(params),
            ),
            mode,
            moved: Travel::default(),
            fresh: true,
            blocked,
            not_free,
            rays,
            last_resample_time: Duration::ZERO,
            last_motion_time: Duration::ZERO,
        };
        pf.init_uniform_free();
        Ok(pf)
    }

    /// Motion update: `sample_motion_model_odometry` on every particle for
    /// the odometry step `odom_prev -> odom_now`. A step with a non-finite
    /// value (NaN or infinite odometry) is ignored rather than poisoning
    /// every particle.
    pub fn predict(&mut self, odom_prev: Pose2, odom_now: Pose2) {
        let s = self.next_step();
        let step = OdometryStep::new(odom_prev, odom_now, &self.params.motion);
        if !step.moves() || self.is_empty() {
            return;
        }
        self.moved.add(&step);
        self.recovery.window.moved(&odom_prev, &odom_now);
        step.move_particles(&mut self.cloud.particles, self.seed, s);
    }

    /// Sensor update with one scan: `ranges_cm[i]` is beam `i`, at
    /// `geometry.beam_angle_rad(i)` from the laser heading (beams beyond
    /// `geometry.beams` are ignored). The steps: gate, weight, recover,
    /// posterior, resample (see the module docs); with `hypotheses.enabled`
    /// the first used scan initialises the hypotheses globally instead.
    ///
    /// The scan is skipped (nothing changes, `skipped` is set) if the robot
    /// has not moved enough since the last used scan, see
    /// [`crate::FilterParams::update_min_translation_cm`], or if it has no
    /// usable beam.
    pub fn update(&mut self, geometry: &ScanGeometry, ranges_cm: &[f32]) -> UpdateReport {
        self.update_after(None, geometry, ranges_cm)
    }

    /// [`predict`](Self::predict) then [`update`](Self::update), the same
    /// particles, weights and report bit for bit, with the motion update run
    /// inside the weight step when that step is due and the sensor model
    /// scores chunk by chunk (the beam model): each chunk of particles is
    /// moved and scored while it is in cache, in one parallel region instead
    /// of two (waking rayon's workers once per update less).
    pub fn predict_and_update(
        &mut self,
        odom_prev: Pose2,
        odom_now: Pose2,
        geometry: &ScanGeometry,
        ranges_cm: &[f32],
    ) -> UpdateReport {
        let s = self.next_step();
        let step = OdometryStep::new(odom_prev, odom_now, &self.params.motion);
        if !step.moves() || self.is_empty() {
            return self.update(geometry, ranges_cm);
        }
        self.moved.add(&step);
        self.recovery.window.moved(&odom_prev, &odom_now);
        self.update_after(Some((step, s)), geometry, ranges_cm)
    }

    /// The update, after the motion update `pending` (the step and its step
    /// counter) when given: applied within the weight step when that can
    /// fuse them, else first.
    fn update_after(
        &mut self,
        mut pending: Option<(OdometryStep, u64)>,
        geometry: &ScanGeometry,
        ranges_cm: &[f32],
    ) -> UpdateReport {
        let s = self.next_step();
        self.last_resample_time = Duration::ZERO;
        self.last_motion_time = Duration::ZERO;
        let fuse = self.sensor.scores_by_chunk()
            && !self.tracking.as_ref().is_some_and(Tracking::awaits_scan);
        if !fuse {
            self.apply_motion(pending.take());
        }
        // Gate: fresh particles take any scan; otherwise only after motion.
        if !(self.fresh || self.moved.enough(&self.params.filter)) {
            self.apply_motion(pending);
            return self.skipped_report();
        }
        self.sensor.prepare(ranges_cm, geometry);
        if self.sensor.beams() == 0 {
            self.apply_motion(pending);
            return self.skipped_report();
        }
        self.fresh = false;
        let moved_cm = self.moved.translation_cm();
        self.moved = Travel::default();
        if self.tracking.as_ref().is_some_and(Tracking::awaits_scan) {
            self.initialise_hypotheses(s, geometry, ranges_cm);
            // Every hypothesis to an equal share of `filter.particles`.
            self.timed_resampling(|f| f.resample(s, false));
            return UpdateReport::of_weights(&self.cloud.particles.weight, 0.0, true, false);
        }
        self.weigh(pending);
        let (mut injected, mut spawned) = (0, 0);
        let search = match self.tracking {
            Some(_) => self.search_due(moved_cm),
            None => {
                injected = self.recover(s);
                false
            }
        };
        // The recover step's terms are of this weight step's likelihoods
        // unless it replaced particles (single cloud only).
        let terms_fresh = self.tracking.is_none() && injected == 0;
        let (mut report, resample) = self.posterior(terms_fresh);
        if let Some(t) = &mut self.tracking {
            let p = &mut self.recovery.probation;
            let vs_incumbent = self.params.filter.recovery.probation_vs_incumbent;
            t.judge(&self.cloud, p, &self.params.hypotheses, vs_incumbent);
        }
        if search {
            (injected, spawned) = self.spawn(s, geometry, ranges_cm);
        }
        if resample {
            self.timed_resampling(|f| f.resample(s, true));
        }
        if self.tracking.is_some() {
            self.recovery.window.push(geometry, ranges_cm);
        } else {
            self.mode.observe(&self.cloud.particles);
        }
        let a = self.recovery.averages();
        report.injected = injected;
        report.spawned = spawned;
        report.log_w_slow = a.log_w_slow;
        report.log_w_fast = a.log_w_fast;
        report
    }

    /// Recover step (augmented MCL with sensor-based resetting, see
    /// [`crate::recovery`]): after the weight step and before the posterior,
    /// so that the injected particles are weighed too. Returns how many were
    /// injected. With hypotheses see `search_due` and `spawn` instead.
    fn recover(&mut self, step: u64) -> usize {
        let sc = Scorer {
            grid: &self.grid,
            sensor: &self.sensor,
            blocked: &self.blocked,
            free_cells: &self.free_cells,
        };
        let beams = self.sensor.beams();
        self.recovery.recover(
            &mut self.cloud,
            beams,
            &sc,
            &self.params.filter.recovery,
            self.seed,
            step,
        )
    }

    /// The recover step with `hypotheses.enabled`, first half (after the
    /// weight step, before the posterior, which changes the weights the
    /// averages read): updates `w_slow` / `w_fast` and says whether to search.
    fn search_due(&mut self, moved_cm: f64) -> bool {
        let beams = self.sensor.beams();
        let rp = &self.params.filter.recovery;
        let trigger = rp.search_trigger_nats(self.sensor.kind());
        self.recovery
            .search_due(&mut self.cloud, beams, rp, trigger, moved_cm)
    }

    /// The recover step with `hypotheses.enabled`, second half (after the
    /// posterior, before resampling): the hypotheses' global search on the
    /// current scan, and its clusters that no hypothesis tracks yet join the
    /// mixture (`Tracking::spawn`). They enter after this scan's evidence:
    /// the search chose them because they fit this scan, so counting it
    /// again would favour them (measured: with it, newcomers took the
    /// estimate of a localized robotdata1 run at many scans); the earlier
    /// scans of `recovery.window_scans` count instead (`window_leads`).
    /// Returns the particles added and the hypotheses spawned.
    fn spawn(&mut self, step: u64, geometry: &ScanGeometry, ranges_cm: &[f32]) -> (usize, usize) {
        let rp = &self.params.filter.recovery;
        let Some(t) = &self.tracking else {
            return (0, 0);
        };
        let hp = Recovery::search_params(&self.params.hypotheses, rp);
        let cx = GlobalContext {
            purpose: crate::hypotheses::GlobalUse::Search,
            grid: &self.grid,
            sensor: &self.sensor,
            ranges_cm,
            geometry,
            free_cells: &self.free_cells,
            blocked: &self.blocked,
            params: &hp,
            particles: rp.search_particles,
            seed: self.seed,
            step,
        };
        let (found, found_hyps) = crate::hypotheses::global::initialise(&cx);
        // The gate (`recovery.gain_nats`, `recovery.agreement_gain`): each
        // cluster's best particle against the best hypothesis's best particle,
        // both scored with this scan.
        let mut found_ll = vec![0.0; found.len()];
        self.sensor.score_with_prior(
            &self.blocked,
            &found.x_cm,
            &found.y_cm,
            &found.theta_rad,
            &mut found_ll,
        );
        let rays = agreement::Rays::Mask(&self.rays);
        let agree = |p: &crate::particles::Particles, i: usize| {
            let pose = Pose2::new(p.x_cm[i], p.y_cm[i], p.theta_rad[i]);
            let tol = agreement::BEAM_AGREEMENT_TOLERANCE_CM;
            agreement::beam_agreement_by(&rays, &self.params, geometry, pose, ranges_cm, tol)
        };
        let beams = self.sensor.beams().max(1) as f64;
        let incumbent = t.best().map(|h| {
            let i = h.start + argmax(&self.cloud.log_likelihood[h.start..h.start + h.len]);
            (
                self.cloud.log_likelihood[i],
                agree(&self.cloud.particles, i),
            )
        });
        let admitted: Vec<bool> = (found_hyps.iter())
            .map(|h| {
                let i = h.start + argmax(&found_ll[h.start..h.start + h.len]);
                incumbent.is_none_or(|(ll, a)| {
                    let gain = (found_ll[i] - ll) / beams;
                    let agreement_gain = agree(&found, i) - a;
                    crate::recovery::admits(rp, gain, agreement_gain)
                })
            })
            .collect();
        let lead = self.window_leads(&found, &found_hyps, &found_ll, &admitted);
        let better = rp.gated() && admitted.iter().any(|&a| a);
        let Some(t) = &mut self.tracking else {
            return (0, 0);
        };
        let (r, spawned) = t.spawn(
            &mut self.cloud,
            (&found, &found_hyps, &admitted, &lead),
            rp.entry_nats,
            &self.params.hypotheses,
            (&mut self.recovery.probation, rp.probation_updates),
        );
        self.recovery.found_better(better);
        (r.len(), spawned)
    }

    /// The motion update `pending` (step and step counter), if any.
    fn apply_motion(&mut self, pending: Option<(OdometryStep, u64)>) {
        if let Some((step, s)) = pending {
            let start = Instant::now();
            step.move_particles(&mut self.cloud.particles, self.seed, s);
            self.last_motion_time = start.elapsed();
        }
    }

    /// Each admitted cluster's recent evidence against the best hypothesis
    /// (`recovery.window_scans`, see `recovery/window.rs`): the lead of its
    /// best particles (by this scan) over the best hypothesis's best
    /// particles on the kept scans, in tempered nats
    /// (`hypotheses.evidence_exponent`); 0 for the others, and all 0
    /// without a window. Allocates, like the search it follows.
    fn window_leads(
        &self,
        found: &crate::particles::Particles,
        found_hyps: &[crate::hypotheses::Hypothesis],
        found_ll: &[f64],
        admitted: &[bool],
    ) -> Vec<f64> {
        use crate::recovery::window;
        let mut lead = vec![0.0; found_hyps.len()];
        let w = &self.recovery.window;
        let Some(best) = self.tracking.as_ref().and_then(Tracking::best) else {
            return lead;
        };
        if w.len() == 0 || !admitted.iter().any(|&a| a) {
            return lead;
        }
        let mut poses = Vec::new();
        let mut groups = Vec::new();
        let mut group = |p: &crate::particles::Particles, start: usize, ll: &[f64]| {
            let at = poses.len();
            for i in window::best_indices(ll) {
                let i = start + i;
                poses.push(Pose2::new(p.x_cm[i], p.y_cm[i], p.theta_rad[i]));
            }
            groups.push(at..poses.len());
        };
        let c = &self.cloud;
        group(
            &c.particles,
            best.start,
            &c.log_likelihood[best.start..best.start + best.len],
        );
        let mut which = Vec::new();
        for (k, (h, _)) in found_hyps
            .iter()
            .zip(admitted)
            .enumerate()
            .filter(|(_, (_, a))| **a)
        {
            group(found, h.start, &found_ll[h.start..h.start + h.len]);
            which.push(k);
        }
        let ev = w.evidence(&self.sensor, &self.blocked, &poses);
        let l = window::leads(&ev, &groups, self.params.hypotheses.evidence_exponent);
        for (m, &k) in which.iter().enumerate() {
            lead[k] = l[m + 1];
        }
        lead
    }

    /// Weight step: the scan log-likelihood of every particle, with the map
    /// prior, into `cloud.log_likelihood`; after the motion update `pending`
    /// when given. With a model that scores chunk by chunk the two run in
    /// one parallel pass over fixed chunks: each particle is moved from its
    /// own stream and scored from its own pose, so the values are those of
    /// the two passes one after the other, on any thread count.
    fn weigh(&mut self, pending: Option<(OdometryStep, u64)>) {
        let fused = match pending {
            Some(m) if self.sensor.scores_by_chunk() => Some(m),
            other => {
                self.apply_motion(other);
                None
            }
        };
        let c = &mut self.cloud;
        c.log_likelihood.resize(c.particles.len(), 0.0);
        let (sensor, blocked, seed) = (&self.sensor, &self.blocked, self.seed);
        let (p, out) = (&mut c.particles, &mut c.log_likelihood);
        let Some((step, s)) = fused else {
            sensor.score_with_prior(blocked, &p.x_cm, &p.y_cm, &p.theta_rad, out);
            return;
        };
        let move_one = step.mover(seed, s);
        // As the beam model's own parallel evaluation: a task per chunk
        // where each particle is scored on its own.
        let min_len = if sensor.memoises() {
            MIN_TASK_CHUNKS
        } else {
            1
        };
        p.x_cm
            .par_chunks_mut(CHUNK)
            .zip(p.y_cm.par_chunks_mut(CHUNK))
            .zip(p.theta_rad.par_chunks_mut(CHUNK))
            .zip(out.par_chunks_mut(CHUNK))
            .enumerate()
            .with_min_len(min_len)
            .for_each(|(k, (((xs, ys), ts), out))| {
                let moving = xs.iter_mut().zip(ys.iter_mut()).zip(ts.iter_mut());
                for (j, ((x, y), t)) in moving.enumerate() {
                    move_one(k * CHUNK + j, x, y, t);
                }
                sensor.score_chunk_with_prior(blocked, xs, ys, ts, out);
            });
    }

    /// Posterior step: the particle weights after the weight step, the report
    /// (from those weights, before resampling) and whether to resample.
    ///
    /// `terms_fresh`: `cloud.terms` holds the recover step's log marginal
    /// terms for the current weights and likelihoods (see
    /// `normalise_log_weights`).
    fn posterior(&mut self, terms_fresh: bool) -> (UpdateReport, bool) {
        let c = &mut self.cloud;
        let n = c.particles.len();
        let mean_ll = c.log_likelihood.iter().sum::<f64>() / n.max(1) as f64;
        if let Some(t) = &mut self.tracking {
            t.posterior(c, &self.params.hypotheses);
            let report = UpdateReport::of_weights(&c.particles.weight, mean_ll, true, false);
            // Mixture tracking resamples within every hypothesis at every update.
            return (report, true);
        }
        normalise_log_weights(c, self.params.filter.evidence_exponent, terms_fresh);
        let mut report = UpdateReport::of_weights(&c.particles.weight, mean_ll, false, false);
        let frac = self.params.filter.resample_ess_fraction;
        let mut resample = frac >= 1.0 || report.ess < frac * n as f64;
        if self.initial_left > 0 {
            self.initial_left -= 1;
            // The large initial set is reduced whatever the ESS says.
            resample |= self.initial_left == 0;
        }
        report.resampled = resample;
        (report, resample)
    }

    /// Global initialisation of the hypotheses from the prepared scan (see
    /// [`crate::hypotheses`]); resampling follows.
    fn initialise_hypotheses(&mut self, step: u64, geometry: &ScanGeometry, ranges_cm: &[f32]) {
        if let Some(t) = &mut self.tracking {
            let cx = GlobalContext {
                purpose: crate::hypotheses::GlobalUse::FirstScan,
                grid: &self.grid,
                sensor: &self.sensor,
                ranges_cm,
                geometry,
                free_cells: &self.free_cells,
                blocked: &self.blocked,
                params: &self.params.hypotheses,
                particles: self.params.filter.particles,
                seed: self.seed,
                step,
            };
            t.initialise(&cx, &mut self.cloud);
        }
    }

    /// Runs `f`, recording its wall-clock time as resampling time.
    fn timed_resampling<T>(&mut self, f: impl FnOnce(&mut Self) -> T) -> T {
        let start = Instant::now();
        let out = f(self);
        self.last_resample_time = start.elapsed();
        out
    }

    /// The report of a skipped update: nothing changed, so the averages are
    /// the last used scan's (a viewer's `w_slow` / `w_fast` plot must not
    /// drop to 0 while the robot stands still).
    fn skipped_report(&self) -> UpdateReport {
        let a = self.recovery.averages();
        UpdateReport {
            log_w_slow: a.log_w_slow,
            log_w_fast: a.log_w_fast,
            ..UpdateReport::of_weights(&self.cloud.particles.weight, 0.0, false, true)
        }
    }

    /// The current estimate: the weighted mean of the cloud, or with
    /// `hypotheses.enabled` of the most probable hypothesis (a mean between
    /// two corridors is in a wall); `ess` is always the whole set's. A mean
    /// outside the map's free cells moves to the nearest free particle of
    /// the set it is the mean of, or if none is free to the nearest free
    /// cell within [`crate::estimate::FREE_CELL_SEARCH_CM`].
    pub fn estimate(&self) -> Estimate {
        let all = self.cloud.particles.view();
        let (e, of) = match &self.tracking {
            Some(t) => (
                t.estimate(&self.cloud.particles),
                t.best()
                    .map_or(all, |h| all.range(h.start..h.start + h.len)),
            ),
            None => (self.mode.estimate(&all), all),
        };
        crate::estimate::in_free_space(e, &of, self.grid.resolution_cm(), |x, y| {
            self.not_free.blocks_point(x, y)
        })
    }

    /// The particle set (with hypotheses: weights `pi_h / len_h`, summing to 1).
    pub fn particles(&self) -> ParticlesView<'_> {
        self.cloud.particles.view()
    }

    /// Number of particles in use.
    pub fn len(&self) -> usize {
        self.cloud.particles.len()
    }

    /// True only with `hypotheses.enabled` before the first used scan.
    pub fn is_empty(&self) -> bool {
        self.cloud.particles.len() == 0
    }

    /// The hypotheses (particle ranges and weights), with
    /// `hypotheses.enabled`; empty without it and before the first used scan.
    pub fn hypotheses(&self) -> &[crate::Hypothesis] {
        self.tracking.as_ref().map_or(&[], Tracking::hypotheses)
    }

    /// Number of hypotheses alive: 1 for the single cloud; with
    /// `hypotheses.enabled` 0 before the first used scan.
    pub fn hypothesis_count(&self) -> usize {
        self.tracking.as_ref().map_or(1, |t| t.hypotheses().len())
    }

    /// The most probable hypothesis, with `hypotheses.enabled` once initialised.
    pub fn best_hypothesis(&self) -> Option<crate::Hypothesis> {
        self.tracking.as_ref().and_then(Tracking::best)
    }

    /// Name of the sensor model that weighs the particles (`sensor.model`):
    /// `beam` (the beam range finder model over the range table) or
    /// `likelihood_field` ([`crate::sensor`]).
    pub fn sensor_model(&self) -> &'static str {
        self.sensor.name()
    }

    /// The sensor model, prepared for the last used scan.
    pub fn sensor(&self) -> &Sensor {
        &self.sensor
    }

    /// Wall-clock time the last [`update`](Self::update) spent resampling
    /// (zero when it did not resample). Timing only: not reproducible.
    pub fn last_resample_time(&self) -> Duration {
        self.last_resample_time
    }

    /// Wall-clock time the last [`predict_and_update`](Self::predict_and_update)
    /// spent on its motion update when that ran on its own; zero when it ran
    /// inside the weight step (whose time then includes it) or after
    /// [`update`](Self::update). Timing only: not reproducible.
    pub fn last_motion_time(&self) -> Duration {
        self.last_motion_time
    }

    /// Steps taken so far (init, predict and update calls).
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// The validated parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The range table the beam model reads; `None` with the likelihood
    /// field (which has none).
    pub fn range_table(&self) -> Option<&Arc<RangeTable>> {
        self.sensor.range_table()
    }

    /// The map the model uses: the one given to [`ParticleFilter::new`],
    /// thinned by `map.erode_cm` when that is set.
    pub fn grid(&self) -> &Arc<OccupancyGrid> {
        &self.grid
    }

    /// The ranges (cm) the map predicts for a robot pose, one per beam of
    /// `geometry`: exact ray casts from its laser pose (not the quantised
    /// table). See [`crate::agreement::expected_scan`].
    pub fn expected_scan(&self, geometry: &ScanGeometry, robot_pose: Pose2) -> Vec<f32> {
        let rays = agreement::Rays::Mask(&self.rays);
        agreement::expected_scan_by(&rays, &self.params, geometry, robot_pose)
    }

    /// Fraction of the used beams whose reading (as the beam model sees it) is
    /// within `tolerance_cm` of the exact ray cast from the laser pose of
    /// `robot_pose`; see [`crate::agreement::beam_agreement`].
    pub fn beam_agreement(
        &self,
        geometry: &ScanGeometry,
        robot_pose: Pose2,
        ranges_cm: &[f32],
        tolerance_cm: f64,
    ) -> f64 {
        agreement::beam_agreement_by(
            &agreement::Rays::Mask(&self.rays),
            &self.params,
            geometry,
            robot_pose,
            ranges_cm,
            tolerance_cm,
        )
    }

    /// [`expected_scan`](Self::expected_scan) and
    /// [`beam_agreement`](Self::beam_agreement) at one pose from one cast per
    /// beam, on any thread ([`agreement::ExpectedScans`]: the filter's ray
    /// mask, shared, and its parameters).
    pub fn expected_scans(&self) -> agreement::ExpectedScans {
        agreement::ExpectedScans::new(self.rays.clone(), self.params.clone())
    }

    fn next_step(&mut self) -> u64 {
        let s = self.step;
        self.step += 1;
        s
    }
}

/// The recover step's scan window (`recovery.window_scans`, with
/// hypotheses): read with the beam model only. The likelihood field's fit of
/// the earlier scans misleads it (measured: its whole real splices 14/18 ->
/// 9/18 and cut splices 6/18 -> 3/18 re-found within 20 s with a window of
/// 30; on `1@50-3@99` a heading-flipped place 1.6 m off fits the earlier
/// scans better than the right one), so it keeps judging newcomers on the
/// search's scan and the probation.
fn window_scans(params: &Params) -> usize {
    let on = params.hypotheses.enabled && params.sensor.model == SensorModelKind::Beam;
    if on {
        params.filter.recovery.window_scans
    } else {
        0
    }
}

/// Index of the largest value (the first of equal ones; 0 when empty).
fn argmax(v: &[f64]) -> usize {
    let mut best = 0;
    for (i, x) in v.iter().enumerate() {
        if *x > v[best] {
            best = i;
        }
    }
    best
}

/// The single cloud's posterior: `lw_i += e * ll_i` (`e`:
/// `filter.evidence_exponent`), then normalised in the log domain: `w_i =
/// exp(lw_i - max) / sum`.
///
/// When `terms_fresh` (`c.terms` holds the recover step's
/// `exp(ln w_i + ll_i - max)` for these weights and likelihoods, see
/// [`crate::recovery`]), `e` is 1 and the weights are uniform with `lw_i ==
/// ln w_i` bit for bit (as after every resampling), those terms are the
/// `exp(lw_i - max)` this step computes, from the same values in the same
/// order: they are taken instead of computing every `exp` again. Why: with
/// the report params (resampling at every update) the two `exp` passes over
/// 10,000 particles were one. The scaling pass is sequential: two flops per
/// particle cost less than waking a worker.
fn normalise_log_weights(c: &mut Cloud, e: f64, terms_fresh: bool) {
    let p = &mut c.particles;
    let reuse = terms_fresh
        && e == 1.0
        && c.terms.len() == p.len()
        && uniform_log_consistent(&p.weight, &p.log_weight);
    let mut max = f64::NEG_INFINITY;
    for (lw, ll) in p.log_weight.iter_mut().zip(&c.log_likelihood) {
        *lw += e * ll;
        max = max.max(*lw);
    }
    if reuse && max.is_finite() {
        std::mem::swap(&mut p.weight, &mut c.terms);
    } else {
        p.weight
            .par_chunks_mut(CHUNK)
            .zip(p.log_weight.par_chunks(CHUNK))
            .with_min_len(MIN_TASK_CHUNKS)
            .for_each(|(w, lw)| {
                for (w, lw) in w.iter_mut().zip(lw) {
                    *w = (lw - max).exp();
                }
            });
    }
    let sum: f64 = p.weight.iter().sum();
    let log_norm = max + sum.ln();
    let inv = 1.0 / sum;
    for (w, lw) in p.weight.iter_mut().zip(p.log_weight.iter_mut()) {
        *w *= inv;
        *lw -= log_norm;
    }
}

/// Every weight is the same positive number `w` and every log-weight is
/// `ln w`, bit for bit (as [`crate::particles::Particles::set_uniform_weights`]
/// leaves them); false for an empty set.
fn uniform_log_consistent(weight: &[f64], log_weight: &[f64]) -> bool {
    let (Some(&w), Some(&lw)) = (weight.first(), log_weight.first()) else {
        return false;
    };
    w > 0.0
        && lw.to_bits() == w.ln().to_bits()
        && weight.iter().all(|v| v.to_bits() == w.to_bits())
        && log_weight.iter().all(|v| v.to_bits() == lw.to_bits())
}

#[cfg(test)]
mod tests;
