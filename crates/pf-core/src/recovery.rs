//! The recover step: augmented MCL (Thrun et al., Table 8.3) with
//! sensor-based resetting, so that a filter that holds a wrong place (a
//! kidnapped robot, a wrong look-alike) finds the right one again.
//!
//! **When, and how many.** After each weight step the filter's marginal scan
//! likelihood `w_avg = sum_i w_i p(z | x_i)` (its previous normalised weights
//! times the new likelihoods; after resampling the mean likelihood of Table
//! 8.3) updates a long- and a short-term average,
//! `w_slow += alpha_slow (w_avg - w_slow)`, `w_fast += alpha_fast (w_avg -
//! w_fast)`, and a share `max(0, 1 - w_fast / w_slow)` of the set (at most
//! `recovery.max_share`) is replaced.
//!
//! Two deviations from Table 8.3, both because our log-likelihoods are sums
//! over ~90 beams (a well-localized robot's scan log-likelihood moves by tens
//! of nats from one scan to the next):
//! - the averages are kept in the log domain (`ln w = logaddexp(ln(1 - a) +
//!   ln w, ln a + ln w_avg)`), and `ln w_avg` is divided by the number of used
//!   beams: the averages are of the *per-beam* geometric-mean likelihood.
//!   Without that, `w_fast / w_slow` is `exp(+-tens)` and the share jumps
//!   between 0 and 1 on a robot that is where it thinks;
//! - the replaced particles are not uniform in free space but **sensor-based
//!   resetting** (Lenser & Veloso 2000): `recovery.candidates` poses uniform
//!   over free space are scored with the current scan (the beam model with
//!   the map prior, the score of the hypotheses' global initialisation,
//!   [`crate::hypotheses`]), refined by `recovery.moves` Metropolis-Hastings
//!   moves onto the likelihood's peaks (the global initialisation's moves),
//!   and the injected poses are drawn from them by the global
//!   initialisation's tempered low-variance selection (keeping the effective
//!   sample size at half the injected count). They are injected
//!   *before* the posterior, with their scores as their likelihoods, so they
//!   are weighed like every other particle: on a robot that is where it
//!   thinks, an injected pose that explains the scan worse than the cloud gets
//!   no weight and is gone after resampling (the estimate does not move),
//!   while after a kidnap the first candidate that fits the scan takes the set.
//!
//! **With `hypotheses.enabled`** the recover step does not inject particles
//! into a cloud; it **spawns hypotheses** (`hypotheses/spawn.rs`): when a
//! search is due (the averages above trigger, or every
//! `recovery.search_every` used scans; at least `recovery.search_gap` used
//! scans after the previous search, and only at a scan taken after the
//! robot moved `recovery.min_travel_cm`), the hypotheses' global
//! initialisation runs on the current scan (`recovery.candidates`
//! candidates, `recovery.search_particles` particles,
//! `hypotheses/global.rs`), and its clusters that no hypothesis tracks yet
//! join the mixture after this scan's posterior, with the best hypothesis's
//! log weight minus `recovery.entry_nats`, plus (with the beam model) its
//! **recent evidence**: its lead over the incumbent on the last
//! `recovery.window_scans` used scans, its particles carried back along the
//! odometry (`recovery/window.rs`). A newcomer must become the best
//! hypothesis (with `recovery.probation_vs_incumbent`: out-weigh the
//! hypothesis that was the best at its spawn) within
//! `recovery.probation_updates` used scans or it is dropped.
//!
//! **The trigger means "lost".** The averages are *not* restarted after a
//! search (nav2 AMCL's `pf_update_resample` and Beluga's
//! `ThrunRecoveryProbabilityEstimator::reset` do restart them after an
//! injection): a restart sets `w_slow = w_fast`, and with the warm start the
//! two then stay equal for `1 / alpha_fast` used scans, so the trigger fired
//! about every 10 used scans through a localized real Wean run (each search
//! spawning 2-15 look-alikes, one of which a closed door let win) and was
//! blind for 2 s after a kidnap. With `w_slow`'s long memory kept, the
//! trigger is `ln w_slow - ln w_fast >= recovery.trigger_nats` (0.8 nats per
//! used beam, `alpha_fast` 0.3). Measured (`docs/localization.md`, "Recovery"), beam model:
//! localized robotdata1-5 (Wean calibration) dip at most 0.39-0.71, so no
//! search fires and their trajectories are byte-identical to recovery off;
//! simulated kidnaps reach 0.62-1.44 within 3 s of the jump and a search
//! every `search_gap` scans follows until the robot is found. The
//! likelihood field's per-beam fit varies more (real runs dip up to 2.3,
//! simulated kidnaps 0.74-3.5), so with it real runs search too; the
//! search's gate (below) keeps what it finds out. With the field the
//! hypotheses' search triggers at `recovery.field_trigger_nats` (0.6), not
//! `trigger_nats`: a robot turned on the spot (real splice `1-3`) is then
//! searched for a few scans sooner, before a corridor look-alike fits the
//! scans better than the right place. The search is 50,000 candidates (not 2000: that put about 0.3
//! candidates in the right 0.5 m x 20 deg basin of the Wean map and missed
//! 2 of 10 simulated kidnaps) because it is paid only when lost.
//!
//! **The search's gate** (`recovery.agreement_gain`, `recovery.gain_nats`).
//! A cluster the search found joins only if its best particle's beam
//! agreement with the map (the share of used beams within 30 cm of the ray
//! cast, `/pf/stats` `beam_agreement`) is at least `agreement_gain` (0.15)
//! above the best hypothesis's best particle's at the same scan. That check
//! reads the map's geometry, not the sensor model's nats: the places the
//! likelihood field preferred on localized real Wean runs fit the field up
//! to 1.45 nats per beam better but agree worse with the map (-0.66 to
//! +0.07), while the right place after a simulated kidnap agrees +0.40 to
//! +0.96 better (both models) and after the real cut splice `2@59-4@24`
//! between +0.15 and +0.25 (found at 0.15, not at 0.25). While a search
//! keeps finding a cluster that passes the gate, the next spaced scan
//! searches again whatever `w_fast / w_slow` say, so a lost robot keeps
//! searching after `w_slow` followed its fit down. `gain_nats` (off by
//! default) also asks for a better fit per beam; see its docs for why it is
//! off.
//!
//! Costs at most `recovery.candidates * (1 + recovery.moves)` scored poses
//! per update, and only when something is injected; all buffers are sized at construction. Every draw
//! comes from a per-index stream and every sum is sequential, so the result
//! is the same for any thread count.

use crate::error::ParamError;
use crate::hypotheses::HypothesisParams;
use crate::hypotheses::global::{Moves, largest_exponent, metropolis_moves, tempered_weights_into};
use crate::hypotheses::spawn::Probation;
use crate::init;
use crate::map::OccupancyGrid;
use crate::particles::{Cloud, Particles};
use crate::raycast::BlockMask;
use crate::resample::low_variance_indices;
use crate::rng::{Purpose, StreamRng};
use crate::sensor::{Sensor, SensorModelKind};
use rand::Rng;
use rayon::prelude::*;

pub(crate) mod window;

pub use crate::params::RecoveryParams;

/// Whether a cluster of the recover step's search joins the mixture: it fits
/// the scan at least `recovery.gain_nats` per used beam better than the best
/// hypothesis (`gain`, both best particles) and its beam agreement with the
/// map is at least `recovery.agreement_gain` higher (`agreement_gain`); a
/// threshold of 0 is no gate.
pub(crate) fn admits(p: &RecoveryParams, gain: f64, agreement_gain: f64) -> bool {
    let pass = |v: f64, min: f64| min <= 0.0 || v >= min;
    pass(gain, p.gain_nats) && pass(agreement_gain, p.agreement_gain)
}

impl Default for RecoveryParams {
    fn default() -> Self {
        Self {
            enabled: true,
            alpha_slow: 0.001,
            alpha_fast: 0.3,
            candidates: 50_000,
            max_share: 0.5,
            moves: 4,
            jitter_cm: 20.0,
            jitter_rad: 0.087,
            penalty_nats: 0.0,
            trigger_nats: 0.8,
            field_trigger_nats: 0.6,
            entry_nats: 55.0,
            gain_nats: 0.0,
            agreement_gain: 0.15,
            search_every: 0,
            search_gap: 5,
            search_particles: 2000,
            probation_updates: 2,
            probation_vs_incumbent: false,
            window_scans: 30,
            min_travel_cm: 2.0,
        }
    }
}

impl RecoveryParams {
    /// The search's trigger for a sensor model (with `hypotheses.enabled`):
    /// `field_trigger_nats` for the likelihood field, `trigger_nats` for the
    /// beam model.
    pub fn search_trigger_nats(&self, model: SensorModelKind) -> f64 {
        match model {
            SensorModelKind::LikelihoodField => self.field_trigger_nats,
            SensorModelKind::Beam => self.trigger_nats,
        }
    }

    /// Whether the recover step's search gates its clusters
    /// (`gain_nats` or `agreement_gain` above 0).
    pub fn gated(&self) -> bool {
        self.gain_nats > 0.0 || self.agreement_gain > 0.0
    }

    /// Rejects rates outside `(0, 1)` or not ordered, no candidates, a share
    /// outside `(0, 1]`.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (key, a) in [
            ("filter.recovery.alpha_slow", self.alpha_slow),
            ("filter.recovery.alpha_fast", self.alpha_fast),
        ] {
            if !(a > 0.0 && a < 1.0) {
                return Err(ParamError::new(key, format!("{a}: must be in (0, 1)")));
            }
        }
        if self.alpha_slow >= self.alpha_fast {
            return Err(ParamError::new(
                "filter.recovery.alpha_slow",
                format!(
                    "{} must be below filter.recovery.alpha_fast = {}",
                    self.alpha_slow, self.alpha_fast
                ),
            ));
        }
        if !(1..=1_000_000).contains(&self.candidates) {
            return Err(ParamError::new(
                "filter.recovery.candidates",
                format!("{}: must be in 1..=1000000", self.candidates),
            ));
        }
        if self.moves > 100 {
            return Err(ParamError::new(
                "filter.recovery.moves",
                format!("{}: must be at most 100", self.moves),
            ));
        }
        for (key, v) in [
            ("filter.recovery.jitter_cm", self.jitter_cm),
            ("filter.recovery.jitter_rad", self.jitter_rad),
            ("filter.recovery.penalty_nats", self.penalty_nats),
            ("filter.recovery.trigger_nats", self.trigger_nats),
            (
                "filter.recovery.field_trigger_nats",
                self.field_trigger_nats,
            ),
            ("filter.recovery.entry_nats", self.entry_nats),
            ("filter.recovery.gain_nats", self.gain_nats),
            ("filter.recovery.agreement_gain", self.agreement_gain),
            ("filter.recovery.min_travel_cm", self.min_travel_cm),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ParamError::new(
                    key,
                    format!("{v}: must be finite and >= 0"),
                ));
            }
        }
        if self.probation_updates == 0 {
            return Err(ParamError::new(
                "filter.recovery.probation_updates",
                "0: must be at least 1",
            ));
        }
        if self.window_scans > 1000 {
            return Err(ParamError::new(
                "filter.recovery.window_scans",
                format!("{}: must be at most 1000", self.window_scans),
            ));
        }
        if !(1..=1_000_000).contains(&self.search_particles) {
            return Err(ParamError::new(
                "filter.recovery.search_particles",
                format!("{}: must be in 1..=1000000", self.search_particles),
            ));
        }
        if !(self.max_share > 0.0 && self.max_share <= 1.0) {
            return Err(ParamError::new(
                "filter.recovery.max_share",
                format!("{}: must be in (0, 1]", self.max_share),
            ));
        }
        Ok(())
    }
}

/// The long- and short-term averages, log domain, nats per used beam.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Averages {
    /// `ln w_slow`; NaN before the first used scan.
    pub log_w_slow: f64,
    /// `ln w_fast`; NaN before the first used scan.
    pub log_w_fast: f64,
    /// Used scans averaged so far.
    pub updates: u64,
}

impl Averages {
    fn unset() -> Self {
        Self {
            log_w_slow: f64::NAN,
            log_w_fast: f64::NAN,
            updates: 0,
        }
    }

    /// Table 8.3's update with `ln w_avg`, warm-started: the rate is
    /// `max(alpha, 1 / updates)`, so each average is the plain mean of the
    /// scans so far until it has seen `1 / alpha` of them (the first one sets
    /// both). Table 8.3 starts both at 0 and nav2 AMCL at the first `w_avg`;
    /// either way `w_slow` trails the likelihood of a localized robot for
    /// thousands of updates (at 0.001: 20 minutes at 5 Hz), and while it does
    /// `w_fast > w_slow` whatever happens: measured on simulated 120 s kidnap
    /// runs (Wean map), the filter stayed locked on a look-alike place after
    /// the jump with `w_fast` 0.1 nats per beam *above* `w_slow`.
    fn observe(&mut self, log_w_avg: f64, p: &RecoveryParams) {
        if !log_w_avg.is_finite() {
            return;
        }
        self.updates += 1;
        if self.log_w_slow.is_nan() {
            self.log_w_slow = log_w_avg;
            self.log_w_fast = log_w_avg;
            return;
        }
        let warm = 1.0 / self.updates as f64;
        self.log_w_slow = blend(self.log_w_slow, log_w_avg, p.alpha_slow.max(warm));
        self.log_w_fast = blend(self.log_w_fast, log_w_avg, p.alpha_fast.max(warm));
    }

    /// `max(0, 1 - w_fast / w_slow)`.
    pub fn reset_share(&self) -> f64 {
        let r = self.log_w_fast - self.log_w_slow;
        if r.is_finite() {
            (1.0 - r.exp()).max(0.0)
        } else {
            0.0
        }
    }
}

/// `ln((1 - a) e^l + a e^x)`, stably.
fn blend(l: f64, x: f64, a: f64) -> f64 {
    let (u, v) = ((1.0 - a).ln() + l, a.ln() + x);
    let m = u.max(v);
    m + ((u - m).exp() + (v - m).exp()).ln()
}

/// `ln sum_i w_i exp(ll_i)`: the log marginal likelihood of the scan under
/// the weighted set. The terms are computed in parallel over fixed chunks
/// into `terms` (each from its own particle: the same values on any thread),
/// the max and the sum over them sequentially, so the result is the same
/// for any thread count, and bit for bit the one-thread loop's.
///
/// Why parallel: one `exp` per particle on the filter's thread was 8 % of a
/// robotdata1 replay with the report params (10,000 particles) while the
/// second core waited (`perf`, lfspeed2).
pub(crate) fn log_marginal(weight: &[f64], log_likelihood: &[f64], terms: &mut Vec<f64>) -> f64 {
    terms.resize(weight.len().min(log_likelihood.len()), 0.0);
    terms
        .par_chunks_mut(CHUNK)
        .zip(weight.par_chunks(CHUNK))
        .zip(log_likelihood.par_chunks(CHUNK))
        .with_min_len(MIN_TASK_CHUNKS)
        .for_each(|((t, w), l)| {
            // One `ln w` per run of equal weights: after a resampling every
            // weight is 1/N (or a hypothesis's `pi_h / len_h`), and two `ln`
            // per particle were 5 % of a robotdata1 run (report params). The
            // `ln` is outside the loop over the run: written as a cache in
            // the loop (`if w != last { last = (w, w.ln()) }`), the compiler
            // computed it for every particle anyway (callgrind: 2,000 `ln`
            // per update of a default robotdata1 run, EPYC build).
            // (`terms` is the shorter of the two sets: so is its chunk.)
            let w = &w[..t.len()];
            let mut i = 0;
            while i < w.len() {
                let wi = w[i];
                let run = w[i..].iter().take_while(|v| v.to_bits() == wi.to_bits());
                let end = i + run.count();
                let (t, l) = (&mut t[i..end], &l[i..end]);
                if wi > 0.0 {
                    let lw = wi.ln();
                    t.iter_mut().zip(l).for_each(|(t, &l)| *t = lw + l);
                } else {
                    t.fill(f64::NEG_INFINITY);
                }
                i = end;
            }
        });
    let max = terms.iter().fold(f64::NEG_INFINITY, |m, &t| m.max(t));
    if !max.is_finite() {
        return max;
    }
    terms
        .par_chunks_mut(CHUNK)
        .with_min_len(MIN_TASK_CHUNKS)
        .for_each(|t| t.iter_mut().for_each(|v| *v = (*v - max).exp()));
    let mut sum = 0.0;
    for &v in terms.iter() {
        sum += v;
    }
    max + sum.ln()
}

/// Particles per parallel chunk of [`log_marginal`], and the fewest chunks
/// per rayon task ([`crate::init::MIN_PARTICLES_PER_TASK`]: a converged KLD
/// cloud stays on the calling thread).
const CHUNK: usize = 1024;
const MIN_TASK_CHUNKS: usize = crate::init::MIN_PARTICLES_PER_TASK / CHUNK;

/// What the sensor-based resetting reads from the filter.
pub(crate) struct Scorer<'a> {
    pub grid: &'a OccupancyGrid,
    /// The sensor model, prepared for the scan.
    pub sensor: &'a Sensor,
    pub blocked: &'a BlockMask,
    pub free_cells: &'a [u32],
}

/// The recover step's state and buffers.
#[derive(Clone, Debug)]
pub(crate) struct Recovery {
    averages: Averages,
    /// Used scans since the last global search (hypotheses mode).
    since_search: u64,
    /// Whether a global search ran since the last reset (hypotheses mode).
    searched: bool,
    /// The last search found a place that passes the search's gate
    /// ([`admits`]: `recovery.gain_nats`, `recovery.agreement_gain`) against
    /// the best hypothesis (hypotheses mode): search again at the next
    /// spaced scan.
    better_found: bool,
    /// Spawned hypotheses on probation (hypotheses mode).
    pub(crate) probation: Vec<Probation>,
    /// The last used scans (`recovery.window_scans`, hypotheses mode).
    pub(crate) window: window::ScanWindow,
    candidates: Particles,
    candidate_ll: Vec<f64>,
    candidate_w: Vec<f64>,
    picks: Vec<usize>,
    /// The moves' scratch.
    proposal: Particles,
    proposal_ll: Vec<f64>,
}

impl Recovery {
    /// Buffers for `p.candidates` candidates and (when enabled) up to
    /// `max_share * max_particles` injected particles; none when
    /// `max_particles` is 0 (with hypotheses, which do not inject).
    /// `window_scans` is the scan window's length (`recovery.window_scans`
    /// with the beam model, 0 with the likelihood field: see
    /// `recovery/window.rs`).
    pub fn new(p: &RecoveryParams, max_particles: usize, window_scans: usize) -> Self {
        let (m, k) = if p.enabled && max_particles > 0 {
            let k = (p.max_share * max_particles as f64).ceil() as usize;
            (p.candidates, k.min(max_particles))
        } else {
            (0, 0)
        };
        Self {
            averages: Averages::unset(),
            since_search: 0,
            searched: false,
            better_found: false,
            probation: Vec::with_capacity(if p.enabled { 64 } else { 0 }),
            window: window::ScanWindow::new(if p.enabled { window_scans } else { 0 }),
            candidates: Particles::with_len(m),
            candidate_ll: vec![0.0; m],
            candidate_w: vec![0.0; m],
            picks: vec![0; k],
            proposal: Particles::with_len(m),
            proposal_ll: vec![0.0; m],
        }
    }

    /// Forgets the averages (a re-initialised filter starts them again).
    pub fn reset(&mut self) {
        self.averages = Averages::unset();
        self.since_search = 0;
        self.searched = false;
        self.better_found = false;
        self.probation.clear();
        self.window.clear();
    }

    /// The averages after the last used scan.
    pub fn averages(&self) -> Averages {
        self.averages
    }

    /// Updates the averages with the weighed cloud (`cloud.log_likelihood`
    /// filled, weights those before this scan) and, when enabled, injects;
    /// returns how many particles were replaced.
    pub fn recover(
        &mut self,
        cloud: &mut Cloud,
        beams: usize,
        sc: &Scorer<'_>,
        p: &RecoveryParams,
        seed: u64,
        step: u64,
    ) -> usize {
        self.observe(cloud, beams, p);
        if !p.enabled || !self.triggered(p.trigger_nats) {
            return 0;
        }
        let n = cloud.particles.len();
        let share = self.averages.reset_share().min(p.max_share);
        let k = ((share * n as f64).round() as usize).min(self.picks.len());
        if k == 0 {
            return 0;
        }
        self.score_candidates(sc, seed, step);
        self.refine(sc, p, seed, step);
        let picks = &mut self.picks[..k];
        let target = 0.5 * k.min(self.candidate_ll.len()) as f64;
        let beta = largest_exponent(&self.candidate_ll, target, 1.0);
        tempered_weights_into(&self.candidate_ll, beta, &mut self.candidate_w);
        let r01: f64 = StreamRng::new(seed, Purpose::Recovery, step, u64::MAX).random();
        low_variance_indices(&self.candidate_w, r01, picks);
        // Evenly spread slots, so every part of the set loses its share.
        let lw = -(n as f64).ln();
        let (c, ps) = (&self.candidates, &mut cloud.particles);
        for (j, &i) in picks.iter().enumerate() {
            let slot = j * n / k;
            ps.x_cm[slot] = c.x_cm[i];
            ps.y_cm[slot] = c.y_cm[i];
            ps.theta_rad[slot] = c.theta_rad[i];
            ps.log_weight[slot] = lw;
            ps.weight[slot] = 1.0 / n as f64;
            cloud.log_likelihood[slot] = self.candidate_ll[i] - p.penalty_nats;
        }
        k
    }

    /// Updates the averages with the weighed cloud (`cloud.log_likelihood`
    /// filled, weights those before this scan).
    fn observe(&mut self, cloud: &mut Cloud, beams: usize, p: &RecoveryParams) {
        let lm = log_marginal(
            &cloud.particles.weight,
            &cloud.log_likelihood,
            &mut cloud.terms,
        );
        self.averages.observe(lm / beams.max(1) as f64, p);
        self.since_search += 1;
    }

    /// Table 8.3's condition, `w_fast < w_slow`, by at least
    /// `recovery.trigger_nats` per beam.
    fn triggered(&self, trigger_nats: f64) -> bool {
        let a = self.averages;
        a.reset_share() > 0.0 && a.log_w_slow - a.log_w_fast >= trigger_nats
    }

    /// The recover step with `hypotheses.enabled`: updates the averages and
    /// says whether to run the global search at this update (the averages
    /// trigger, or `recovery.search_every` used scans have passed since the
    /// last search) and the robot moved at least `recovery.min_travel_cm`
    /// since the previous used scan (`moved_cm`); the caller spawns
    /// hypotheses from it. `trigger_nats` is the averages' trigger
    /// (`recovery.trigger_nats`, or `field_trigger_nats` with the likelihood
    /// field: [`RecoveryParams::search_trigger_nats`]).
    pub fn search_due(
        &mut self,
        cloud: &mut Cloud,
        beams: usize,
        p: &RecoveryParams,
        trigger_nats: f64,
        moved_cm: f64,
    ) -> bool {
        self.observe(cloud, beams, p);
        if !p.enabled || moved_cm < p.min_travel_cm {
            return false;
        }
        let periodic = p.search_every > 0 && self.since_search >= p.search_every as u64;
        let spaced = !self.searched || self.since_search >= p.search_gap.max(1) as u64;
        let lost = p.gated() && self.better_found;
        let due = spaced && (periodic || lost || self.triggered(trigger_nats));
        if due {
            self.since_search = 0;
            self.searched = true;
        }
        due
    }

    /// Records whether the search of this update found a place that passes
    /// the gate against the best hypothesis (then the next spaced scan
    /// searches again).
    pub fn found_better(&mut self, better: bool) {
        self.better_found = better;
    }

    /// The hypotheses' parameters for the recover step's global search:
    /// `hypotheses` with `recovery.candidates` candidates and
    /// `recovery.moves` moves per annealing stage.
    pub fn search_params(hp: &HypothesisParams, p: &RecoveryParams) -> HypothesisParams {
        HypothesisParams {
            init_candidates: p.candidates,
            init_moves: p.moves,
            init_jitter_cm: p.jitter_cm,
            init_jitter_rad: p.jitter_rad,
            ..hp.clone()
        }
    }

    /// `p.moves` Metropolis-Hastings moves (target `p(z | x)`, shrinking
    /// proposals) on every candidate.
    fn refine(&mut self, sc: &Scorer<'_>, p: &RecoveryParams, seed: u64, step: u64) {
        for mv in 0..p.moves {
            let scale = 1.0 / (1.0 + 0.5 * mv as f64);
            let moves = Moves {
                sensor: sc.sensor,
                blocked: sc.blocked,
                seed,
                purpose: Purpose::Recovery,
                // Stream steps apart from the candidates' (`step`).
                step: step.wrapping_mul(1000) + 500 + mv as u64,
                moves: 1,
                sd_xy_cm: p.jitter_cm * scale,
                sd_rad: p.jitter_rad * scale,
                beta: 1.0,
            };
            metropolis_moves(
                &moves,
                &mut self.candidates,
                &mut self.candidate_ll,
                &mut self.proposal,
                &mut self.proposal_ll,
            );
        }
    }

    /// `candidates` poses uniform over free space, scored with the scan.
    fn score_candidates(&mut self, sc: &Scorer<'_>, seed: u64, step: u64) {
        let c = &mut self.candidates;
        let (w, res) = (sc.grid.width(), sc.grid.resolution_cm());
        let cells = sc.free_cells;
        init::for_each_particle(&mut c.x_cm, &mut c.y_cm, &mut c.theta_rad, |i, x, y, t| {
            let mut rng = StreamRng::new(seed, Purpose::Recovery, step, i as u64);
            init::draw_free_pose(&mut rng, cells, w, res, x, y, t);
        });
        sc.sensor.score_with_prior(
            sc.blocked,
            &c.x_cm,
            &c.y_cm,
            &c.theta_rad,
            &mut self.candidate_ll,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blend_matches_the_plain_domain() {
        let (l, x, a) = (-2.0f64, -3.0f64, 0.1);
        let plain = (1.0 - a) * l.exp() + a * x.exp();
        assert!((blend(l, x, a) - plain.ln()).abs() < 1e-12);
        // Far below f64's range in the plain domain, still exact in logs.
        let (l, x) = (-2000.0, -2000.0 - 10.0f64);
        let want = l + ((1.0 - a) + a * (-10.0f64).exp()).ln();
        assert!((blend(l, x, a) - want).abs() < 1e-9);
    }

    #[test]
    fn log_marginal_is_the_weighted_mean_likelihood() {
        let w = [0.25, 0.25, 0.5, 0.0];
        let ll = [-1.0f64, -2.0, -3.0, 5.0];
        let plain: f64 = w.iter().zip(&ll).map(|(w, l)| w * l.exp()).sum();
        assert!((log_marginal(&w, &ll, &mut Vec::new()) - plain.ln()).abs() < 1e-12);
        let shifted: Vec<f64> = ll.iter().map(|l| l - 900.0).collect();
        assert!((log_marginal(&w, &shifted, &mut Vec::new()) - (plain.ln() - 900.0)).abs() < 1e-9);
    }

    #[test]
    fn log_marginal_is_the_sequential_loop_bit_for_bit_on_any_thread_count() {
        // Runs of equal weights (as after a resampling), zero weights, 20,000
        // particles (several rayon tasks).
        let n = 20_000;
        let w: Vec<f64> = (0..n)
            .map(|i| match i % 7 {
                0 => 0.0,
                1 | 2 => 1.0 / n as f64,
                _ => (i % 13 + 1) as f64 * 1e-5,
            })
            .collect();
        let ll: Vec<f64> = (0..n)
            .map(|i| -300.0 - (i as f64 * 0.37).sin() * 40.0)
            .collect();
        let term = |w: f64, l: f64| {
            if w > 0.0 {
                w.ln() + l
            } else {
                f64::NEG_INFINITY
            }
        };
        let mut max = f64::NEG_INFINITY;
        for (&w, &l) in w.iter().zip(&ll) {
            max = max.max(term(w, l));
        }
        let mut sum = 0.0;
        for (&w, &l) in w.iter().zip(&ll) {
            sum += (term(w, l) - max).exp();
        }
        let want = max + sum.ln();
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let got = pool.install(|| log_marginal(&w, &ll, &mut Vec::new()));
            assert_eq!(got.to_bits(), want.to_bits(), "{threads} threads");
        }
        assert_eq!(
            log_marginal(&[0.0; 3], &[1.0; 3], &mut Vec::new()),
            f64::NEG_INFINITY
        );
        // More weights than likelihoods (the terms are the shorter set's),
        // and a NaN weight (no term).
        let mut longer = w.clone();
        longer.extend([0.5; 1500]);
        let got = log_marginal(&longer, &ll[..n - 700], &mut Vec::new());
        let want = log_marginal(&w[..n - 700], &ll[..n - 700], &mut Vec::new());
        assert_eq!(got.to_bits(), want.to_bits());
        let (mut nan, mut zero) = (w.clone(), w.clone());
        (nan[5], zero[5]) = (f64::NAN, 0.0);
        let (a, b) = (&mut Vec::new(), &mut Vec::new());
        assert_eq!(
            log_marginal(&nan, &ll, a).to_bits(),
            log_marginal(&zero, &ll, b).to_bits()
        );
    }

    #[test]
    fn share_is_zero_while_the_likelihood_holds_and_grows_when_it_drops() {
        let p = RecoveryParams::default();
        let mut a = Averages::unset();
        for _ in 0..200 {
            a.observe(-3.0, &p);
        }
        assert_eq!(a.reset_share(), 0.0);
        a.observe(-2.5, &p);
        assert_eq!(a.reset_share(), 0.0, "a better scan never injects");
        for _ in 0..10 {
            a.observe(-6.0, &p);
        }
        // w_fast ~ (0.9^10 e^-3 + (1 - 0.9^10) e^-6), w_slow ~ e^-3.
        assert!(a.reset_share() > 0.5, "{}", a.reset_share());
    }

    /// A lost robot (the fit 1 nat per beam below its long-term level for 30
    /// used scans) keeps the trigger on after a search, and searches come
    /// `search_gap` used scans apart until the fit is back; a dip of 0.5 per
    /// beam never searches.
    #[test]
    fn the_trigger_stays_on_while_lost_and_searches_are_spaced() {
        let p = RecoveryParams::default();
        let beams = 90;
        let mut cloud = Cloud::with_len(1);
        let mut r = Recovery::new(&p, 1, 0);
        let mut searches = Vec::new();
        for k in 0..200 {
            let per_beam = match k {
                100..130 => -2.0,
                130..160 => -2.5,
                _ => -1.5,
            };
            cloud.log_likelihood[0] = per_beam * beams as f64;
            if r.search_due(&mut cloud, beams, &p, p.trigger_nats, 10.0) {
                searches.push(k);
            }
        }
        assert!(
            searches.iter().all(|&k| (130..165).contains(&k)),
            "{searches:?}"
        );
        assert!(searches.len() >= 4, "{searches:?}");
        assert!(
            searches.windows(2).all(|w| w[1] - w[0] == p.search_gap),
            "{searches:?}"
        );
        assert!(searches[0] <= 136, "{searches:?}");
    }

    /// The search's gate: once a search found a place that passes it, the
    /// search repeats every `search_gap` used scans while the averages are
    /// flat (a lost robot whose `w_slow` followed its fit down), and stops
    /// when a search finds none; without a gate it does not.
    #[test]
    fn a_better_place_keeps_the_search_going() {
        let beams = 90;
        let mut cloud = Cloud::with_len(1);
        cloud.log_likelihood[0] = -1.5 * beams as f64;
        for gate in [0.15, 0.0] {
            let p = RecoveryParams {
                gain_nats: 0.0,
                agreement_gain: gate,
                ..RecoveryParams::default()
            };
            let mut r = Recovery::new(&p, 1, 0);
            let mut due = Vec::new();
            for k in 0..60 {
                if k == 20 {
                    r.found_better(true);
                }
                if k == 40 {
                    r.found_better(false);
                }
                if r.search_due(&mut cloud, beams, &p, p.trigger_nats, 10.0) {
                    due.push(k);
                }
            }
            let want: Vec<usize> = if gate > 0.0 {
                (20..40).step_by(p.search_gap).collect()
            } else {
                Vec::new()
            };
            assert_eq!(due, want, "agreement_gain {gate}");
        }
    }

    #[test]
    fn a_gate_of_zero_admits_everything() {
        let mut p = RecoveryParams {
            gain_nats: 0.0,
            agreement_gain: 0.0,
            ..RecoveryParams::default()
        };
        assert!(!p.gated());
        assert!(admits(&p, -3.0, -0.5));
        p.agreement_gain = 0.25;
        assert!(p.gated());
        assert!(admits(&p, -3.0, 0.25));
        assert!(!admits(&p, 3.0, 0.2));
        p.gain_nats = 1.0;
        assert!(!admits(&p, 0.9, 0.9));
        assert!(admits(&p, 1.0, 0.9));
    }

    #[test]
    fn params_are_checked() {
        let mut p = RecoveryParams::default();
        p.validate().unwrap();
        p.alpha_slow = p.alpha_fast;
        assert_eq!(p.validate().unwrap_err().key, "filter.recovery.alpha_slow");
        let p = RecoveryParams {
            max_share: 0.0,
            ..RecoveryParams::default()
        };
        assert_eq!(p.validate().unwrap_err().key, "filter.recovery.max_share");
    }
}
