//! Beam range finder model (Thrun et al., Section 6.3, Table 6.1) with the
//! reference report's definitions, and the filter's fast evaluation of it.
//!
//! For a measured range `z` and the range `e` the map predicts (from the
//! [`RangeTable`], i.e. from the laser position):
//!
//! ```text
//! p(z | e) = z_hit*p_hit + z_short*p_short + z_max*p_max + z_rand*p_rand
//! p_hit   = eta_hit * N(z; e, sigma_hit^2),   0 <= z <= max_range,  eta_hit taken as 1
//! p_short = eta * lambda * exp(-lambda z),    0 <= z <= e,  eta = 1 / (1 - exp(-lambda e))
//! p_max   = 1,                                z >= max_range
//! p_rand  = 1 / max_range,                    0 <= z < max_range
//! ```
//!
//! **Which normaliser is 1.** In Table 6.1 / eq. (6.4-6.6) `p_hit = eta N(z; e,
//! sigma^2)` where `N` is the Gaussian *density* (with its `1/sqrt(2 pi
//! sigma^2)`) and `eta` renormalises it over `[0, max_range]`; likewise
//! `p_short` has its own `eta`. "p_hit with its normaliser taken as 1" is read
//! as `eta_hit = 1`: the truncation correction is dropped (it is below
//! 1.0014 for expected ranges at least 3 sigma inside `[0, max_range]`), the
//! density keeps `1/sqrt(2 pi sigma^2)`. Only this reading makes the report's
//! Table 1 weights balanced: with sigma 100 cm the hit peak is
//! `15 * 0.00399 = 0.060` per cm against the random floor
//! `500 / 8183 = 0.061` per cm, all components being densities in 1/cm
//! (hence lambda_short in 1/cm inside the maths). Dropping the
//! `1/sqrt(2 pi sigma^2)` as well would make a perfect hit worth
//! `ln(15.06 / 0.061) = 5.5` nats per beam instead of `ln 2 = 0.7`, i.e. a
//! 90-beam scan would separate particles by up to ~500 nats instead of ~60.
//!
//! The mixture weights are the report's unnormalised `z_*`. A scan's
//! log-likelihood is `sum_beams ln p(z_i | e_i)` over every
//! `beam_subsample`-th beam, so nothing underflows; each `ln p` is clamped
//! below at [`LOG_P_MIN`] so a zero-probability beam cannot produce `-inf`.
//!
//! Conventions:
//! * beam `i` points at [`ScanGeometry::beam_angle_rad`]`(i)` relative to the
//!   laser heading, the geometry of the recording (the Wean logs: `-90 + i`
//!   degrees, [`ScanGeometry::wean`]);
//! * readings above `max_range_cm` count as `max_range_cm`; NaN or negative
//!   readings are ignored (they add 0 to every particle);
//! * a particle whose laser cell is not in the table (inside walls / off the
//!   map, see [`RangeTable`]) scores [`BeamModel::outside_log_p`] per beam:
//!   1000 times less likely than a reading the map explains not at all.
//!
//! [`log_likelihood_reference`] is the plain pseudo-code loop (f64 `exp` and
//! `ln` per particle and beam). [`ScanLikelihood`] is the fast path; see its
//! docs for the lookup table and its tolerance.
//!
//! **Two models, one trait.** [`SensorModel`] is what the filter asks of a
//! sensor model (prepare a scan with its [`ScanGeometry`], score poses,
//! fill a particle set's log-likelihoods in parallel, the outside score).
//! [`BeamSensor`] (this beam model over its range table) and
//! [`FieldScanLikelihood`] (the likelihood field, Table 6.3,
//! [`likelihood_field`]) implement it; [`Sensor`] is the enum over both
//! that `sensor.model` selects ([`Sensor::new`]).

mod fast;
pub mod likelihood_field;

pub use fast::ScanLikelihood;
pub(crate) use fast::floor_i64;
pub use likelihood_field::{FieldScanLikelihood, LikelihoodField, LikelihoodFieldModel};

use crate::error::ParamError;
use crate::map::OccupancyGrid;
use crate::params::{Params, SensorParams};
use crate::pose::Pose2;
use crate::range_table::RangeTable;
use crate::raycast::BlockMask;
use crate::scan::ScanGeometry;
use rayon::prelude::*;
use std::f64::consts::PI;
use std::sync::Arc;

/// True if this CPU runs the sensor models' AVX2 kernels (`sensor/fast/avx2.rs`,
/// `sensor/likelihood_field/avx2.rs`); checked once per model. Same results either way.
pub(crate) fn avx2_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Lower clamp of a single beam's `ln p`.
pub const LOG_P_MIN: f64 = -50.0;

/// Particles per rayon task of [`par_fill`].
const CHUNK: usize = 256;

pub use crate::params::SensorModelKind;

impl SensorModelKind {
    /// The name used in parameter files and diagnostics.
    pub fn name(self) -> &'static str {
        match self {
            Self::Beam => "beam",
            Self::LikelihoodField => "likelihood_field",
        }
    }
}

/// What the filter needs from a sensor model. Implemented by the beam model
/// ([`BeamSensor`]) and the likelihood field ([`FieldScanLikelihood`]);
/// [`Sensor`] is the enum over both that the filter holds, so the hot loop
/// ([`evaluate`](Self::evaluate)) is statically dispatched, one `match` per
/// scan.
pub trait SensorModel: Sync {
    /// `"beam"` or `"likelihood_field"` ([`SensorModelKind::name`]).
    fn name(&self) -> &'static str;
    /// Prepares for a scan: `ranges_cm[i]` is beam `i`, pointing where
    /// `geometry` says. Does not allocate after the first scan of a size.
    fn prepare(&mut self, ranges_cm: &[f32], geometry: &ScanGeometry);
    /// Number of beams of the prepared scan that take part (0: skip the scan).
    fn beams(&self) -> usize;
    /// Per-beam log-likelihood of an impossible pose (the map prior).
    fn outside_log_p(&self) -> f64;
    /// [`outside_log_p`](Self::outside_log_p) times [`beams`](Self::beams).
    fn outside_log_likelihood(&self) -> f64 {
        self.beams() as f64 * self.outside_log_p()
    }
    /// Log-likelihood of the prepared scan for one robot pose.
    fn log_likelihood(&self, robot: Pose2) -> f64;
    /// The slow, obviously-correct f64 evaluation of the same.
    fn reference(&self, robot: Pose2) -> f64;
    /// Log-likelihoods of all particles, in parallel over fixed chunks (the
    /// result does not depend on the thread count).
    fn evaluate(&self, x_cm: &[f64], y_cm: &[f64], theta_rad: &[f64], out: &mut [f64]) {
        par_fill(out, |i| {
            self.log_likelihood(Pose2::new(x_cm[i], y_cm[i], theta_rad[i]))
        });
    }
    /// [`evaluate`](Self::evaluate) with the map prior: a particle for which
    /// `blocked(x, y)` holds scores [`outside_log_likelihood`](Self::outside_log_likelihood).
    fn evaluate_with_prior<B: Fn(f64, f64) -> bool + Sync>(
        &self,
        blocked: B,
        x_cm: &[f64],
        y_cm: &[f64],
        theta_rad: &[f64],
        out: &mut [f64],
    ) {
        par_fill_with_prior(
            out,
            &blocked,
            x_cm,
            y_cm,
            self.outside_log_likelihood(),
            |i| self.log_likelihood(Pose2::new(x_cm[i], y_cm[i], theta_rad[i])),
        );
    }
}

/// The beam model ([`ScanLikelihood`]) with the range table it reads.
#[derive(Clone, Debug)]
pub struct BeamSensor {
    scan: ScanLikelihood,
    table: Arc<RangeTable>,
}

impl BeamSensor {
    /// The beam model for these (validated) parameters over `table`.
    pub fn new(params: &SensorParams, table: Arc<RangeTable>) -> Self {
        Self {
            scan: ScanLikelihood::new(params),
            table,
        }
    }

    /// Uses the AVX2 kernel where the CPU has it (the default) or always the
    /// portable loop: the same results bit for bit
    /// ([`ScanLikelihood::set_simd`]).
    pub fn set_simd(&mut self, enabled: bool) {
        self.scan.set_simd(enabled);
    }

    /// The fast per-scan evaluation.
    pub fn scan_likelihood(&self) -> &ScanLikelihood {
        &self.scan
    }

    /// The range table.
    pub fn table(&self) -> &Arc<RangeTable> {
        &self.table
    }
}

impl SensorModel for BeamSensor {
    fn name(&self) -> &'static str {
        SensorModelKind::Beam.name()
    }
    fn prepare(&mut self, ranges_cm: &[f32], geometry: &ScanGeometry) {
        self.scan.prepare(&self.table, geometry, ranges_cm);
    }
    fn beams(&self) -> usize {
        self.scan.beams()
    }
    fn outside_log_p(&self) -> f64 {
        self.scan.model().outside_log_p()
    }
    fn outside_log_likelihood(&self) -> f64 {
        self.scan.outside_log_likelihood()
    }
    fn log_likelihood(&self, robot: Pose2) -> f64 {
        self.scan
            .log_likelihood(&self.table, robot.x_cm, robot.y_cm, robot.theta_rad)
    }
    fn reference(&self, robot: Pose2) -> f64 {
        self.scan.reference(&self.table, robot)
    }
}

impl SensorModel for FieldScanLikelihood {
    fn name(&self) -> &'static str {
        SensorModelKind::LikelihoodField.name()
    }
    fn prepare(&mut self, ranges_cm: &[f32], geometry: &ScanGeometry) {
        FieldScanLikelihood::prepare(self, ranges_cm, geometry);
    }
    fn beams(&self) -> usize {
        FieldScanLikelihood::beams(self)
    }
    fn outside_log_p(&self) -> f64 {
        self.field().model().outside_log_p()
    }
    fn outside_log_likelihood(&self) -> f64 {
        FieldScanLikelihood::outside_log_likelihood(self)
    }
    fn log_likelihood(&self, robot: Pose2) -> f64 {
        FieldScanLikelihood::log_likelihood(self, robot.x_cm, robot.y_cm, robot.theta_rad)
    }
    fn reference(&self, robot: Pose2) -> f64 {
        FieldScanLikelihood::reference(self, robot)
    }
    fn evaluate(&self, x_cm: &[f64], y_cm: &[f64], theta_rad: &[f64], out: &mut [f64]) {
        FieldScanLikelihood::evaluate(self, x_cm, y_cm, theta_rad, out);
    }
    fn evaluate_with_prior<B: Fn(f64, f64) -> bool + Sync>(
        &self,
        blocked: B,
        x_cm: &[f64],
        y_cm: &[f64],
        theta_rad: &[f64],
        out: &mut [f64],
    ) {
        FieldScanLikelihood::evaluate_with_prior(self, blocked, x_cm, y_cm, theta_rad, out);
    }
}

/// The sensor model `sensor.model` selects: what the filter holds.
#[derive(Clone, Debug)]
pub enum Sensor {
    /// `"beam"`.
    Beam(BeamSensor),
    /// `"likelihood_field"`.
    LikelihoodField(FieldScanLikelihood),
}

impl Sensor {
    /// Validates `params` and builds the model `sensor.model` names over
    /// `grid` (the model map, after `map.erode_cm`). `table` is only called
    /// for the beam model, so a likelihood-field run never builds or loads
    /// the range table; the likelihood field computes the map's distance
    /// transform here (milliseconds, see [`crate::distance_field`]).
    pub fn new(
        params: &Params,
        grid: &OccupancyGrid,
        table: impl FnOnce() -> Arc<RangeTable>,
    ) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(match params.sensor.model {
            SensorModelKind::Beam => Self::Beam(BeamSensor::new(&params.sensor, table())),
            SensorModelKind::LikelihoodField => Self::likelihood_field(params, grid),
        })
    }

    /// The likelihood field of `grid` (the model map) for `params`
    /// (validated), whatever `sensor.model` says.
    pub fn likelihood_field(params: &Params, grid: &OccupancyGrid) -> Self {
        let field = LikelihoodField::build(grid, &params.map, &params.sensor);
        Self::LikelihoodField(FieldScanLikelihood::new(Arc::new(field), &params.sensor))
    }

    /// Which model this is.
    pub fn kind(&self) -> SensorModelKind {
        match self {
            Self::Beam(_) => SensorModelKind::Beam,
            Self::LikelihoodField(_) => SensorModelKind::LikelihoodField,
        }
    }

    /// The range table, for the beam model; `None` for the likelihood field.
    pub fn range_table(&self) -> Option<&Arc<RangeTable>> {
        match self {
            Self::Beam(b) => Some(&b.table),
            Self::LikelihoodField(_) => None,
        }
    }

    /// A copy prepared for `ranges_cm` / `geometry` (the scan this one was
    /// prepared for) with only every `factor`-th of the beams this one uses:
    /// a cheaper, coarser score (the global initialisation's first pass).
    pub(crate) fn thinned(
        &self,
        factor: usize,
        ranges_cm: &[f32],
        geometry: &ScanGeometry,
    ) -> Self {
        let mut s = self.clone();
        match &mut s {
            Self::Beam(b) => b.scan.thin_beams(factor),
            Self::LikelihoodField(f) => f.thin_beams(factor),
        }
        s.prepare(ranges_cm, geometry);
        s
    }

    /// The one call every step that scores poses makes (the filter's weight
    /// step, the hypotheses' global initialisation and its Metropolis moves,
    /// the recover step's candidates): the log-likelihood of the prepared scan
    /// for every pose, with the map prior `blocked` (a robot centre in a
    /// blocking cell scores [`SensorModel::outside_log_likelihood`]).
    ///
    /// The beam model runs [`ScanLikelihood::evaluate_with_prior`], the code
    /// path the filter had before the models were interchangeable, so its
    /// results are bit for bit those of before.
    pub(crate) fn score_with_prior(
        &self,
        blocked: &BlockMask,
        x_cm: &[f64],
        y_cm: &[f64],
        theta_rad: &[f64],
        out: &mut [f64],
    ) {
        match self {
            Self::Beam(b) => b
                .scan
                .evaluate_with_prior(&b.table, blocked, x_cm, y_cm, theta_rad, out),
            Self::LikelihoodField(f) => f.evaluate_with_prior(
                |x, y| blocked.blocks_point(x, y),
                x_cm,
                y_cm,
                theta_rad,
                out,
            ),
        }
    }
}

impl Sensor {
    /// [`score_with_prior`](Self::score_with_prior) of one chunk of
    /// particles, the same values. The beam model scores particle by
    /// particle on the calling thread; the likelihood field (whose snapped
    /// evaluation first collects the heading bins its poses need) runs its
    /// whole evaluation on the chunk. The filter's fused motion and weight
    /// pass moves a chunk and scores it while it is in cache, in one
    /// parallel region, when [`scores_by_chunk`](Self::scores_by_chunk).
    pub(crate) fn score_chunk_with_prior(
        &self,
        blocked: &BlockMask,
        x_cm: &[f64],
        y_cm: &[f64],
        theta_rad: &[f64],
        out: &mut [f64],
    ) {
        match self {
            Self::Beam(b) => {
                let t = &b.table;
                b.scan
                    .evaluate_chunk(t, Some(blocked), x_cm, y_cm, theta_rad, out);
            }
            Self::LikelihoodField(_) => {
                self.score_with_prior(blocked, x_cm, y_cm, theta_rad, out);
            }
        }
    }

    /// How far ahead of the robot the beam model's laser sits (its table
    /// row is that cell's), 0 for the likelihood field.
    pub(crate) fn laser_offset_cm(&self) -> f64 {
        match self {
            Self::Beam(b) => b.scan.laser_offset_cm(),
            Self::LikelihoodField(_) => 0.0,
        }
    }

    /// Whether [`score_chunk_with_prior`](Self::score_chunk_with_prior)
    /// scores a chunk on the calling thread (the beam model).
    pub(crate) fn scores_by_chunk(&self) -> bool {
        matches!(self, Self::Beam(_))
    }

    /// Whether the prepared scan is scored through a memo (the beam model on
    /// an aligned scan), so that a parallel task wants several chunks; a scan
    /// scored particle by particle (a half-degree laser on a 1-degree table)
    /// is worth a task per chunk.
    pub(crate) fn memoises(&self) -> bool {
        match self {
            Self::Beam(b) => b.scan.memoises(&b.table),
            Self::LikelihoodField(_) => false,
        }
    }
}

/// Forwards a [`SensorModel`] method to the variant's implementation.
macro_rules! each {
    ($self:expr, $m:ident => $e:expr) => {
        match $self {
            Sensor::Beam($m) => $e,
            Sensor::LikelihoodField($m) => $e,
        }
    };
}

impl SensorModel for Sensor {
    fn name(&self) -> &'static str {
        self.kind().name()
    }
    fn prepare(&mut self, ranges_cm: &[f32], geometry: &ScanGeometry) {
        each!(self, m => m.prepare(ranges_cm, geometry))
    }
    fn beams(&self) -> usize {
        each!(self, m => SensorModel::beams(m))
    }
    fn outside_log_p(&self) -> f64 {
        each!(self, m => m.outside_log_p())
    }
    fn outside_log_likelihood(&self) -> f64 {
        each!(self, m => SensorModel::outside_log_likelihood(m))
    }
    fn log_likelihood(&self, robot: Pose2) -> f64 {
        each!(self, m => SensorModel::log_likelihood(m, robot))
    }
    fn reference(&self, robot: Pose2) -> f64 {
        each!(self, m => SensorModel::reference(m, robot))
    }
    fn evaluate(&self, x_cm: &[f64], y_cm: &[f64], theta_rad: &[f64], out: &mut [f64]) {
        each!(self, m => SensorModel::evaluate(m, x_cm, y_cm, theta_rad, out))
    }
    fn evaluate_with_prior<B: Fn(f64, f64) -> bool + Sync>(
        &self,
        blocked: B,
        x_cm: &[f64],
        y_cm: &[f64],
        theta_rad: &[f64],
        out: &mut [f64],
    ) {
        each!(self, m => m.evaluate_with_prior(blocked, x_cm, y_cm, theta_rad, out))
    }
}

/// `out[i] = score(i)` for every particle, in parallel over fixed chunks of
/// [`CHUNK`] particles (each value depends only on its index, so the result
/// does not depend on the thread count).
pub(crate) fn par_fill(out: &mut [f64], score: impl Fn(usize) -> f64 + Sync) {
    out.par_chunks_mut(CHUNK).enumerate().for_each(|(c, out)| {
        let start = c * CHUNK;
        for (j, o) in out.iter_mut().enumerate() {
            *o = score(start + j);
        }
    });
}

/// [`par_fill`] with the map prior: `outside` for a particle whose centre
/// `blocked(x, y)` accepts, `score(i)` for the others.
pub(crate) fn par_fill_with_prior<B: Fn(f64, f64) -> bool + Sync>(
    out: &mut [f64],
    blocked: &B,
    x_cm: &[f64],
    y_cm: &[f64],
    outside: f64,
    score: impl Fn(usize) -> f64 + Sync,
) {
    par_fill(out, |i| {
        if blocked(x_cm[i], y_cm[i]) {
            outside
        } else {
            score(i)
        }
    });
}

/// The beam model's parameters in the units the maths uses (cm, per cm).
#[derive(Clone, Debug, PartialEq)]
pub struct BeamModel {
    /// `z_hit` weight.
    pub z_hit: f64,
    /// `z_short` weight.
    pub z_short: f64,
    /// `z_max` weight.
    pub z_max: f64,
    /// `z_rand` weight.
    pub z_rand: f64,
    /// `sigma_hit`, cm.
    pub sigma_hit_cm: f64,
    /// `lambda_short`, per cm.
    pub lambda_short_per_cm: f64,
    /// Maximum range, cm.
    pub max_range_cm: f64,
}

impl BeamModel {
    /// From the validated sensor parameters.
    pub fn new(p: &SensorParams) -> Self {
        Self {
            z_hit: p.z_hit,
            z_short: p.z_short,
            z_max: p.z_max,
            z_rand: p.z_rand,
            sigma_hit_cm: p.sigma_hit_cm,
            lambda_short_per_cm: p.lambda_short_per_cm(),
            max_range_cm: p.max_range_cm,
        }
    }

    /// `p(z | e)` exactly as in the module docs (`z` already clamped to the
    /// maximum range by the caller, or not: values above count as max).
    pub fn probability(&self, z_cm: f64, expected_cm: f64) -> f64 {
        let z = z_cm.min(self.max_range_cm);
        let e = expected_cm;
        let inside = (0.0..=self.max_range_cm).contains(&z);
        let p_hit = if inside { self.hit_density(z - e) } else { 0.0 };
        let l = self.lambda_short_per_cm;
        let p_short = if z >= 0.0 && z <= e && e > 0.0 {
            l * (-l * z).exp() / (1.0 - (-l * e).exp())
        } else {
            0.0
        };
        let p_max = if z >= self.max_range_cm { 1.0 } else { 0.0 };
        let p_rand = if z >= 0.0 && z < self.max_range_cm {
            1.0 / self.max_range_cm
        } else {
            0.0
        };
        self.z_hit * p_hit + self.z_short * p_short + self.z_max * p_max + self.z_rand * p_rand
    }

    /// The hit Gaussian density `N(d; 0, sigma_hit^2)` at `d = z - e`, per cm
    /// (the truncation normaliser `eta` taken as 1).
    #[inline]
    pub fn hit_density(&self, d_cm: f64) -> f64 {
        let s = self.sigma_hit_cm;
        (-(d_cm * d_cm) / (2.0 * s * s)).exp() / (s * (2.0 * PI).sqrt())
    }

    /// `max(ln p(z | e), LOG_P_MIN)`.
    pub fn log_probability(&self, z_cm: f64, expected_cm: f64) -> f64 {
        self.probability(z_cm, expected_cm).ln().max(LOG_P_MIN)
    }

    /// Per-beam log-likelihood of a particle whose laser is outside the
    /// table: `ln(z_rand / max_range) - ln(1000)` (clamped at [`LOG_P_MIN`]).
    pub fn outside_log_p(&self) -> f64 {
        ((self.z_rand / self.max_range_cm).ln().max(LOG_P_MIN) - 1000f64.ln()).max(LOG_P_MIN)
    }
}

/// True if a reading takes part in the likelihood (not NaN, not negative).
pub(crate) fn usable(z: f32) -> bool {
    z >= 0.0
}

/// Reference: the per-beam loop of the pseudo-code for one robot pose.
/// `ranges_cm[i]` is beam `i` of `geometry` (readings beyond
/// `geometry.beams` are ignored); every `subsample`-th beam is used.
pub fn log_likelihood_reference(
    model: &BeamModel,
    table: &RangeTable,
    robot: Pose2,
    laser_offset_cm: f64,
    geometry: &ScanGeometry,
    ranges_cm: &[f32],
    subsample: usize,
) -> f64 {
    let laser = robot.laser_pose(laser_offset_cm);
    let n = ranges_cm.len().min(geometry.beams);
    let mut sum = 0.0;
    for i in (0..n).step_by(subsample.max(1)) {
        let z = ranges_cm[i];
        if !usable(z) {
            continue;
        }
        let theta = laser.theta_rad + geometry.beam_angle_rad(i);
        sum += match table.lookup_cm(laser.x_cm, laser.y_cm, theta) {
            Some(e) => model.log_probability(f64::from(z), f64::from(e)),
            None => model.outside_log_p(),
        };
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> BeamModel {
        // The expected values below are worked out for Table 1 (sigma_hit 100 cm).
        BeamModel::new(&SensorParams::report())
    }

    #[test]
    fn components() {
        let m = model();
        let floor = 500.0 / 8183.0;
        let hit = |d: f64| 15.0 * (-(d * d) / 20000.0).exp() / (100.0 * (2.0 * PI).sqrt());
        let short = |z: f64, e: f64| 2.0 * 0.15 * (-0.15 * z).exp() / (1.0 - (-0.15 * e).exp());
        // Far from the expected range: only the random component (+ a 1e-107 hit tail).
        assert!((m.probability(7000.0, 100.0) - floor).abs() < 1e-12);
        // On the expected range: hit (Gaussian density, eta = 1) + rand + short.
        assert!(
            (m.probability(500.0, 500.0) - (hit(0.0) + floor + short(500.0, 500.0))).abs() < 1e-15
        );
        assert!((hit(0.0) - 0.0598413).abs() < 1e-6, "15 / (100 sqrt(2 pi))");
        // Max reading: max component, no rand; hit and short too if the map says max.
        assert!((m.probability(8183.0, 300.0) - 1.5).abs() < 1e-12);
        let want = hit(0.0) + 1.5 + short(8183.0, 8183.0);
        assert!((m.probability(9000.0, 8183.0) - want).abs() < 1e-15);
        // A short reading: truncated exponential with its normaliser.
        assert!(
            (m.probability(3.0, 200.0) - (short(3.0, 200.0) + hit(197.0) + floor)).abs() < 1e-15
        );
        assert!(m.outside_log_p() < floor.ln() - 6.9);
    }

    #[test]
    fn wean_beam_angles_are_the_former_minus_90_plus_i_degrees() {
        // Bit for bit the angles the filter used before the geometry came
        // from the data (`-PI / 2 + i * (PI / 180)`), so Wean results stay.
        let g = ScanGeometry::wean();
        for i in 0..180 {
            assert_eq!(g.beam_angle_rad(i), -PI / 2.0 + i as f64 * (PI / 180.0));
        }
    }

    /// A 40 x 30 room (10 cm cells) with a pillar, and parameters for `kind`.
    fn sensor(kind: SensorModelKind) -> (Sensor, OccupancyGrid) {
        let (w, h) = (40, 30);
        let occ = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let ring = x == 0 || y == 0 || x == w - 1 || y == h - 1;
                if ring || ((15..18).contains(&x) && (10..14).contains(&y)) {
                    1.0
                } else {
                    0.0
                }
            })
            .collect();
        let grid = OccupancyGrid::new(w, h, 10.0, occ).unwrap();
        let mut params = Params::default();
        params.sensor.model = kind;
        let cfg = crate::RangeTableConfig::from_params(&params);
        let s = Sensor::new(&params, &grid, || Arc::new(RangeTable::build(&grid, &cfg))).unwrap();
        (s, grid)
    }

    #[test]
    fn sensor_new_builds_the_selected_model() {
        let (beam, _) = sensor(SensorModelKind::Beam);
        assert_eq!(beam.name(), "beam");
        let (lf, _) = sensor(SensorModelKind::LikelihoodField);
        assert_eq!(lf.name(), "likelihood_field");
        assert_eq!(lf.kind(), SensorModelKind::LikelihoodField);
        let mut params = Params::default();
        params.sensor.model = SensorModelKind::LikelihoodField;
        params.sensor.lf_sigma_hit_cm = -1.0;
        let g = OccupancyGrid::new(2, 2, 10.0, vec![0.0; 4]).unwrap();
        let e = Sensor::new(&params, &g, || {
            unreachable!("no table for the likelihood field")
        });
        assert_eq!(e.unwrap_err().key, "sensor.lf_sigma_hit_cm");
        params.sensor.lf_sigma_hit_cm = 20.0;
        assert!(Sensor::new(&params, &g, || unreachable!()).is_ok());
    }

    #[test]
    fn the_beam_sensor_gives_scan_likelihood_results_unchanged() {
        let (mut s, grid) = sensor(SensorModelKind::Beam);
        let Sensor::Beam(b) = &s else { unreachable!() };
        let table = b.table().clone();
        let mut plain = ScanLikelihood::new(&SensorParams::default());
        let ranges: Vec<f32> = (0..180).map(|i| 40.0 + (i * 13 % 300) as f32).collect();
        plain.prepare(&table, &ScanGeometry::wean(), &ranges);
        s.prepare(&ranges, &ScanGeometry::wean());
        assert_eq!(s.beams(), plain.beams());
        assert_eq!(s.outside_log_likelihood(), plain.outside_log_likelihood());
        let xs: Vec<f64> = (0..700).map(|i| 15.0 + (i % 37) as f64 * 10.0).collect();
        let ys: Vec<f64> = (0..700).map(|i| 15.0 + (i % 27) as f64 * 10.0).collect();
        let th: Vec<f64> = (0..700).map(|i| i as f64 * 0.1).collect();
        let (mut a, mut b2) = (vec![0.0; 700], vec![0.0; 700]);
        plain.evaluate(&table, &xs, &ys, &th, &mut a);
        s.evaluate(&xs, &ys, &th, &mut b2);
        assert_eq!(a, b2);
        let blocked = crate::raycast::BlockMask::new(&grid, 0.5);
        plain.evaluate_with_prior(&table, &blocked, &xs, &ys, &th, &mut a);
        s.evaluate_with_prior(|x, y| blocked.blocks_point(x, y), &xs, &ys, &th, &mut b2);
        assert_eq!(a, b2);
    }

    #[test]
    fn both_models_fill_the_same_values_for_any_thread_count() {
        for kind in [SensorModelKind::Beam, SensorModelKind::LikelihoodField] {
            let (mut s, grid) = sensor(kind);
            let geometry = ScanGeometry::from_start_end(361, -PI / 2.0, PI / 2.0);
            let ranges: Vec<f32> = (0..361).map(|i| 30.0 + (i * 7 % 250) as f32).collect();
            s.prepare(&ranges, &geometry);
            assert!(s.beams() > 100);
            let n = 3000;
            let xs: Vec<f64> = (0..n).map(|i| -20.0 + (i * 7 % 440) as f64).collect();
            let ys: Vec<f64> = (0..n).map(|i| -20.0 + (i * 13 % 340) as f64).collect();
            let th: Vec<f64> = (0..n).map(|i| i as f64 * 0.37).collect();
            let blocked = crate::raycast::BlockMask::new(&grid, 0.5);
            let fill = |threads: usize| {
                let mut out = vec![0.0; n];
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap()
                    .install(|| {
                        s.evaluate_with_prior(
                            |x, y| blocked.blocks_point(x, y),
                            &xs,
                            &ys,
                            &th,
                            &mut out,
                        )
                    });
                out
            };
            let one = fill(1);
            assert_eq!(one, fill(3), "{}", s.name());
            for i in 0..n {
                let p = Pose2::new(xs[i], ys[i], th[i]);
                let want = if blocked.blocks_point(xs[i], ys[i]) {
                    s.outside_log_likelihood()
                } else {
                    s.log_likelihood(p)
                };
                assert_eq!(one[i], want);
                // The beam model's f32 table rounding. The field's f32
                // geometry may read a neighbouring cell for a point on a cell
                // boundary (these whole-cm poses have some): its proptest
                // checks it against the reference's bounds
                // (`likelihood_field.rs`, `fast_matches_reference`).
                if kind == SensorModelKind::Beam {
                    assert!(
                        (s.log_likelihood(p) - s.reference(p)).abs()
                            < 4e-6 * s.beams() as f64 + 1e-9
                    );
                }
            }
        }
    }

    #[test]
    fn no_minus_infinity() {
        let m = BeamModel {
            z_rand: 0.0,
            z_max: 0.0,
            z_short: 0.0,
            ..model()
        };
        assert_eq!(m.log_probability(10.0, 8000.0), LOG_P_MIN);
    }
}
