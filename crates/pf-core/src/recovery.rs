//! The recover step: augmented MCL (Thrun et al., Table 8.3) with
//! sensor-based resetting, so that a filter that holds a wrong place (a
//! kidnapped robot, a wrong look-alike) finds the right one again, and a
//! **challenger** that must out-explain the filter over several scans before
//! it may move it, so that a filter that is where it thinks is left alone.
//!
//! **When to look.** After each weight step the filter's marginal scan
//! likelihood `w_avg = sum_i w_i p(z | x_i)` (its previous normalised weights
//! times the new likelihoods; after resampling the mean likelihood of Table
//! 8.3) updates a long- and a short-term average,
//! `w_slow += alpha_slow (w_avg - w_slow)`, `w_fast += alpha_fast (w_avg -
//! w_fast)`. The averages are kept in the log domain (`ln w =
//! logaddexp(ln(1 - a) + ln w, ln a + ln w_avg)`) and `ln w_avg` is divided by
//! the number of used beams (our log-likelihoods are sums over ~90 beams, and
//! without that `w_fast / w_slow` is `exp(+-tens)`). Table 8.3 replaces a share
//! `max(0, 1 - w_fast / w_slow)` of the set with random poses at once; here
//! `w_fast < w_slow` only starts a challenger.
//!
//! **Why not inject at once.** On real logs `w_fast` sits below `w_slow` for
//! long stretches of a localized run (the map fits some places better than
//! others), and a pose refined onto a look-alike peak explains a single scan
//! better than the true cloud often enough: injected into the set, such
//! poses took it over. Measured with the Wean calibration (one cloud, seeds
//! 0-2): robotdata1 ended 33.8 m away (0.06 m without recovery), and a gate on
//! the estimate's beam agreement does not separate the cases either, because
//! localized real runs stay below 0.17-0.4 agreement for 5 scans in a row
//! (robotdata2: 0.17) and with such a gate (0.4, 3 scans) all three robotdata2
//! runs ended 18-70 m from where they end without recovery.
//!
//! **The challenger.** `recovery.candidates` poses uniform over free space are
//! scored with the current scan (the beam model with the map prior, the
//! score of the hypotheses' global initialisation, [`crate::hypotheses`]),
//! refined by `recovery.moves` Metropolis-Hastings moves onto the
//! likelihood's peaks (sensor-based resetting, Lenser & Veloso 2000), and
//! `recovery.challenger_particles` of them are drawn by the global
//! initialisation's tempered low-variance selection. That set is a second,
//! small particle filter: moved by the motion model with the cloud, weighed
//! with every used scan, resampled every scan. Its evidence against the
//! cloud is the running sum of `ln p(z | challenger) - ln p(z | cloud)` (both
//! marginal scan likelihoods: the log Bayes factor of the two since the
//! challenger was drawn; the scan it was drawn from does not count). Once it
//! is `recovery.win_nats` ahead after at least `recovery.min_scans` scans, the
//! cloud is replaced by a resample of it (that is "injected"); if it falls
//! `recovery.drop_nats` behind, or has not won after `recovery.max_scans`
//! scans, it is dropped, and the next `w_fast < w_slow` draws a new one. A
//! look-alike wins single scans but not a sum over many while the robot
//! moves; after a kidnap the cloud explains nothing and the challenger that
//! holds the true place wins in `min_scans` scans.
//!
//! Costs `recovery.candidates * (1 + recovery.moves)` scored poses when a
//! challenger is drawn and `recovery.challenger_particles` per used scan while
//! one lives; all buffers are sized at construction. Every draw comes from a
//! per-index stream and every sum is sequential, so the result is the same
//! for any thread count.

use crate::error::ParamError;
use crate::hypotheses::global::{Moves, largest_exponent, metropolis_moves, tempered_weights_into};
use crate::init;
use crate::map::OccupancyGrid;
use crate::estimate::estimate;
use crate::motion::OdometryStep;
use crate::particles::{Cloud, Particles};
use crate::pose::Pose2;
use crate::range_table::RangeTable;
use crate::raycast::BlockMask;
use crate::resample::low_variance_indices;
use crate::rng::{Purpose, StreamRng};
use crate::sensor::ScanLikelihood;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Parameters of the recover step (`filter.recovery.*`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RecoveryParams {
    /// Recover from a wrong place: augmented MCL's trigger (Thrun et al.
    /// Table 8.3) draws a challenger that takes over the set only once it
    /// explains the scans better (see the module docs). Default false: on
    /// the Wean logs (the Wean calibration, one cloud) it still moved a
    /// localized robotdata2 run (seed 0) 20 m away; see the README's
    /// "Recovery" for the figures. Not
    /// available with `hypotheses.enabled` (rejected). The averages are
    /// tracked and reported (`/pf/stats` `w_slow`, `w_fast`) either way.
    pub enabled: bool,
    /// Decay rate of the long-term average, `alpha_slow` (Table 8.3). Range
    /// `(0, 1)`, below `alpha_fast`. Default 0.001 (nav2 AMCL's suggested
    /// `recovery_alpha_slow`).
    pub alpha_slow: f64,
    /// Decay rate of the short-term average, `alpha_fast` (Table 8.3). Range
    /// `(0, 1)`. Default 0.1 (nav2 AMCL's suggested `recovery_alpha_fast`).
    pub alpha_fast: f64,
    /// Free-space poses scored with the scan when a challenger is drawn
    /// (sensor-based resetting). Default 4000 (2000 left 2 of 4 hard
    /// simulated demo-map kidnaps lost for more than 20 s: fewer draws find
    /// the true place later).
    pub candidates: usize,
    /// Metropolis-Hastings moves refining every candidate onto the scan's
    /// likelihood peak before the challenger is drawn from them (the moves of
    /// the hypotheses' global initialisation; 0: none). A uniform candidate
    /// is rarely within the beam model's reach of the truth (tens of nats
    /// below the peak at 30 cm / 5 deg off). Default 4.
    pub moves: usize,
    /// Proposal standard deviation of the first move, cm; move `m` uses
    /// `jitter_cm / (1 + 0.5 m)`. Default 20 (`hypotheses.init_jitter_cm`).
    pub jitter_cm: f64,
    /// Proposal standard deviation of the first move's heading, rad.
    /// Default 0.087 (5 deg, `hypotheses.init_jitter_rad`).
    pub jitter_rad: f64,
    /// Particles of the challenger. At least 1. Default 1000.
    pub challenger_particles: usize,
    /// Used scans a challenger is weighed before it may take over. At least
    /// 1. Default 5 (at 3, robotdata1 seed 1 with the Wean calibration was
    /// moved up to 12.6 m from its run without recovery; at 5 it is not).
    pub min_scans: usize,
    /// Evidence, nats (summed log marginal scan likelihood, challenger minus
    /// cloud), a challenger needs to take over, besides `win_agreement`.
    /// Finite, >= 0. Default 0 (it must explain the scans better at all).
    pub win_nats: f64,
    /// Scan fit a challenger must gain to take over: the mean, over the scans
    /// it was weighed with, of the beam agreement of its best particle minus
    /// that of the cloud's estimate (the `/pf/stats` `beam_agreement`, at
    /// `agreement_tolerance_cm`, [`crate::agreement::beam_agreement`]). The
    /// likelihood alone does not separate a kidnap from a look-alike: its
    /// nats scale with `1 / sigma_hit^2`, and on the Wean logs (sigma 20 cm) a
    /// look-alike challenger out-scored the true cloud by more than 300 nats
    /// over 10 scans, while after a simulated kidnap (sigma 100 cm) the true
    /// place led by less. The fraction of beams the map explains is the same
    /// measure for any sensor model. Range `[0, 1]`. Default 0.2.
    pub win_agreement: f64,
    /// Tolerance of the beam agreement, cm. Finite, > 0. Default 30.
    pub agreement_tolerance_cm: f64,
    /// A challenger that has not won after this many used scans is dropped
    /// (and the next `w_fast < w_slow` draws a fresh one). At least
    /// `min_scans`. Default 5: a fresh draw every 5 scans finds a kidnapped
    /// robot sooner than a challenger kept for 30 (simulated demo-map kidnaps
    /// seeds 2, 4, 7: 2 of 3 within 20 s, against 0 of 3).
    pub max_scans: usize,
    /// A challenger this many nats behind the cloud is dropped at once.
    /// Finite, > 0. Default 200.
    pub drop_nats: f64,
}

impl Default for RecoveryParams {
    fn default() -> Self {
        Self {
            enabled: false,
            alpha_slow: 0.001,
            alpha_fast: 0.1,
            candidates: 4000,
            moves: 4,
            jitter_cm: 20.0,
            jitter_rad: 0.087,
            challenger_particles: 1000,
            min_scans: 5,
            win_nats: 0.0,
            win_agreement: 0.2,
            agreement_tolerance_cm: 30.0,
            max_scans: 5,
            drop_nats: 200.0,
        }
    }
}

impl RecoveryParams {
    /// Rejects rates outside `(0, 1)` or not ordered, no candidates, an empty
    /// challenger, scan counts out of order, negative or non-finite margins.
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
        for (key, v) in [
            ("filter.recovery.candidates", self.candidates),
            ("filter.recovery.challenger_particles", self.challenger_particles),
        ] {
            if !(1..=1_000_000).contains(&v) {
                return Err(ParamError::new(key, format!("{v}: must be in 1..=1000000")));
            }
        }
        if self.moves > 100 {
            return Err(ParamError::new(
                "filter.recovery.moves",
                format!("{}: must be at most 100", self.moves),
            ));
        }
        if self.min_scans == 0 || self.max_scans < self.min_scans {
            return Err(ParamError::new(
                "filter.recovery.min_scans",
                format!(
                    "{}: must be at least 1 and at most filter.recovery.max_scans = {}",
                    self.min_scans, self.max_scans
                ),
            ));
        }
        for (key, v) in [
            ("filter.recovery.jitter_cm", self.jitter_cm),
            ("filter.recovery.jitter_rad", self.jitter_rad),
            ("filter.recovery.win_nats", self.win_nats),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ParamError::new(
                    key,
                    format!("{v}: must be finite and >= 0"),
                ));
            }
        }
        if !(0.0..=1.0).contains(&self.win_agreement) {
            return Err(ParamError::new(
                "filter.recovery.win_agreement",
                format!("{}: must be in [0, 1]", self.win_agreement),
            ));
        }
        if !(self.agreement_tolerance_cm.is_finite() && self.agreement_tolerance_cm > 0.0) {
            return Err(ParamError::new(
                "filter.recovery.agreement_tolerance_cm",
                format!("{}: must be finite and > 0", self.agreement_tolerance_cm),
            ));
        }
        if !(self.drop_nats.is_finite() && self.drop_nats > 0.0) {
            return Err(ParamError::new(
                "filter.recovery.drop_nats",
                format!("{}: must be finite and > 0", self.drop_nats),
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
/// the weighted set, summed sequentially (thread-count independent).
pub(crate) fn log_marginal(weight: &[f64], log_likelihood: &[f64]) -> f64 {
    let term = |(w, l): (&f64, &f64)| {
        if *w > 0.0 {
            w.ln() + l
        } else {
            f64::NEG_INFINITY
        }
    };
    let max = weight
        .iter()
        .zip(log_likelihood)
        .map(term)
        .fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return max;
    }
    let sum: f64 = weight
        .iter()
        .zip(log_likelihood)
        .map(|p| (term(p) - max).exp())
        .sum();
    max + sum.ln()
}

/// What the sensor-based resetting reads from the filter.
pub(crate) struct Scorer<'a> {
    pub grid: &'a OccupancyGrid,
    pub table: &'a RangeTable,
    pub scan: &'a ScanLikelihood,
    pub blocked: &'a BlockMask,
    pub free_cells: &'a [u32],
    /// The beam agreement of the current scan at a robot pose.
    pub fit: &'a dyn Fn(Pose2) -> f64,
}

/// The recover step's state and buffers.
#[derive(Clone, Debug)]
pub(crate) struct Recovery {
    averages: Averages,
    candidates: Particles,
    candidate_ll: Vec<f64>,
    candidate_w: Vec<f64>,
    /// Low-variance picks: the challenger's draw, its resampling, a takeover.
    picks: Vec<usize>,
    /// The moves' scratch.
    proposal: Particles,
    proposal_ll: Vec<f64>,
    /// The challenger's particles (weights normalised) and its scan
    /// log-likelihoods, and the resampling scratch.
    challenger: Particles,
    challenger_ll: Vec<f64>,
    challenger_scratch: Particles,
    /// A challenger is being weighed.
    active: bool,
    /// Its evidence against the cloud so far, nats.
    evidence_nats: f64,
    /// Used scans it has been weighed with.
    scans: usize,
    /// Sum over those scans of its best particle's beam agreement minus the
    /// cloud estimate's.
    agreement_gain: f64,
}

/// The challenger's motion noise comes from its own streams: `seed` mixed
/// with this (the cloud's streams are keyed by particle index too).
const CHALLENGER_SEED: u64 = 0x9E37_79B9_7F4A_7C15;

impl Recovery {
    /// Buffers for `p.candidates` candidates, the challenger and a takeover
    /// of up to `max_particles` particles (none when disabled).
    pub fn new(p: &RecoveryParams, max_particles: usize) -> Self {
        let (m, c, k) = if p.enabled {
            let c = p.challenger_particles;
            (p.candidates, c, max_particles.max(c))
        } else {
            (0, 0, 0)
        };
        Self {
            averages: Averages::unset(),
            candidates: Particles::with_len(m),
            candidate_ll: vec![0.0; m],
            candidate_w: vec![0.0; m],
            picks: vec![0; k],
            proposal: Particles::with_len(m),
            proposal_ll: vec![0.0; m],
            challenger: Particles::with_len(c),
            challenger_ll: vec![0.0; c],
            challenger_scratch: Particles::with_len(c),
            active: false,
            evidence_nats: 0.0,
            scans: 0,
            agreement_gain: 0.0,
        }
    }

    /// Forgets the averages and any challenger (a re-initialised filter
    /// starts them again).
    pub fn reset(&mut self) {
        self.averages = Averages::unset();
        self.active = false;
    }

    /// The averages after the last used scan.
    pub fn averages(&self) -> Averages {
        self.averages
    }

    /// Motion update of the challenger, if one lives: the cloud's step.
    pub fn predict(&mut self, step: &OdometryStep, seed: u64, s: u64) {
        if self.active {
            step.move_particles(&mut self.challenger, seed ^ CHALLENGER_SEED, s);
        }
    }

    /// Updates the averages with the weighed cloud (`cloud.log_likelihood`
    /// filled, weights those before this scan) and, when enabled, weighs the
    /// challenger (which may take the cloud over) or draws one; returns how
    /// many particles of the cloud were replaced (all of them, or 0).
    pub fn recover(
        &mut self,
        cloud: &mut Cloud,
        beams: usize,
        sc: &Scorer<'_>,
        p: &RecoveryParams,
        seed: u64,
        step: u64,
    ) -> usize {
        let lm = log_marginal(&cloud.particles.weight, &cloud.log_likelihood);
        self.averages.observe(lm / beams.max(1) as f64, p);
        if !p.enabled || cloud.particles.len() == 0 {
            return 0;
        }
        if self.active {
            return self.challenge(cloud, lm, sc, p, seed, step);
        }
        if self.averages.reset_share() > 0.0 {
            self.draw_challenger(sc, p, seed, step);
        }
        0
    }

    /// Weighs the challenger with the scan and adds its evidence; it takes
    /// over (returns the cloud's size), is dropped, or is resampled.
    fn challenge(
        &mut self,
        cloud: &mut Cloud,
        cloud_marginal: f64,
        sc: &Scorer<'_>,
        p: &RecoveryParams,
        seed: u64,
        step: u64,
    ) -> usize {
        let ch = &mut self.challenger;
        sc.scan.evaluate_with_prior(
            sc.table,
            sc.blocked,
            &ch.x_cm,
            &ch.y_cm,
            &ch.theta_rad,
            &mut self.challenger_ll,
        );
        let lc = log_marginal(&ch.weight, &self.challenger_ll);
        self.scans += 1;
        self.evidence_nats += lc - cloud_marginal;
        if !lc.is_finite() || self.evidence_nats <= -p.drop_nats {
            self.active = false;
            return 0;
        }
        // The challenger's posterior weights (ln w + ll - lc is normalised).
        for ((w, lw), ll) in ch.weight.iter_mut().zip(&mut ch.log_weight).zip(&self.challenger_ll) {
            *lw += ll - lc;
            *w = lw.exp();
        }
        let best = (0..ch.len()).fold(0, |b, i| if ch.weight[i] > ch.weight[b] { i } else { b });
        let cloud_pose = estimate(&cloud.particles.view()).mean;
        let best_pose = Pose2::new(ch.x_cm[best], ch.y_cm[best], ch.theta_rad[best]);
        self.agreement_gain += (sc.fit)(best_pose) - (sc.fit)(cloud_pose);
        let r01: f64 = StreamRng::new(seed, Purpose::Recovery, step, u64::MAX - 1).random();
        if self.scans >= p.min_scans
            && self.evidence_nats >= p.win_nats
            && self.agreement_gain >= p.win_agreement * self.scans as f64
        {
            // Takeover: the cloud becomes a resample of the challenger, its
            // particles with their likelihoods of this scan and uniform prior
            // weights (the posterior step then weighs them as the challenger's).
            let n = cloud.particles.len().min(self.picks.len());
            let picks = &mut self.picks[..n];
            low_variance_indices(&ch.weight, r01, picks);
            let lw = -(n as f64).ln();
            let ps = &mut cloud.particles;
            for (slot, &i) in picks.iter().enumerate() {
                ps.x_cm[slot] = ch.x_cm[i];
                ps.y_cm[slot] = ch.y_cm[i];
                ps.theta_rad[slot] = ch.theta_rad[i];
                ps.log_weight[slot] = lw;
                ps.weight[slot] = 1.0 / n as f64;
                cloud.log_likelihood[slot] = self.challenger_ll[i];
            }
            self.active = false;
            // Table 8.3's averages describe the cloud that is gone.
            self.averages = Averages::unset();
            return n;
        }
        if self.scans >= p.max_scans {
            // Not won in time: the next `w_fast < w_slow` draws a fresh one.
            self.active = false;
            return 0;
        }
        let k = ch.len();
        let picks = &mut self.picks[..k];
        low_variance_indices(&ch.weight, r01, picks);
        let dst = &mut self.challenger_scratch;
        for (m, &i) in picks.iter().enumerate() {
            dst.x_cm[m] = ch.x_cm[i];
            dst.y_cm[m] = ch.y_cm[i];
            dst.theta_rad[m] = ch.theta_rad[i];
        }
        std::mem::swap(ch, dst);
        ch.set_uniform_weights();
        0
    }

    /// Sensor-based resetting: candidates scored with the scan, refined, and
    /// the challenger drawn from them (uniform weights, no evidence yet).
    fn draw_challenger(&mut self, sc: &Scorer<'_>, p: &RecoveryParams, seed: u64, step: u64) {
        self.score_candidates(sc, seed, step);
        self.refine(sc, p, seed, step);
        let k = self.challenger.len();
        let target = 0.5 * k.min(self.candidate_ll.len()) as f64;
        let beta = largest_exponent(&self.candidate_ll, target, 1.0);
        tempered_weights_into(&self.candidate_ll, beta, &mut self.candidate_w);
        let r01: f64 = StreamRng::new(seed, Purpose::Recovery, step, u64::MAX).random();
        let picks = &mut self.picks[..k];
        low_variance_indices(&self.candidate_w, r01, picks);
        let (c, ch) = (&self.candidates, &mut self.challenger);
        for (m, &i) in picks.iter().enumerate() {
            ch.x_cm[m] = c.x_cm[i];
            ch.y_cm[m] = c.y_cm[i];
            ch.theta_rad[m] = c.theta_rad[i];
        }
        ch.set_uniform_weights();
        self.active = true;
        self.evidence_nats = 0.0;
        self.scans = 0;
        self.agreement_gain = 0.0;
    }

    /// `p.moves` Metropolis-Hastings moves (target `p(z | x)`, shrinking
    /// proposals) on every candidate.
    fn refine(&mut self, sc: &Scorer<'_>, p: &RecoveryParams, seed: u64, step: u64) {
        for mv in 0..p.moves {
            let scale = 1.0 / (1.0 + 0.5 * mv as f64);
            let moves = Moves {
                scan: sc.scan,
                table: sc.table,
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
        sc.scan.evaluate_with_prior(
            sc.table,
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
        assert!((log_marginal(&w, &ll) - plain.ln()).abs() < 1e-12);
        let shifted: Vec<f64> = ll.iter().map(|l| l - 900.0).collect();
        assert!((log_marginal(&w, &shifted) - (plain.ln() - 900.0)).abs() < 1e-9);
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

    #[test]
    fn params_are_checked() {
        let mut p = RecoveryParams::default();
        p.validate().unwrap();
        p.alpha_slow = 0.2;
        assert_eq!(p.validate().unwrap_err().key, "filter.recovery.alpha_slow");
        let p = RecoveryParams {
            challenger_particles: 0,
            ..RecoveryParams::default()
        };
        assert_eq!(
            p.validate().unwrap_err().key,
            "filter.recovery.challenger_particles"
        );
        let p = RecoveryParams {
            max_scans: 4,
            ..RecoveryParams::default()
        };
        assert_eq!(p.validate().unwrap_err().key, "filter.recovery.min_scans");
    }
}
