//! Multi-hypothesis tracking (`hypotheses.enabled`, on by default, off in
//! `data/params.report.json`): a component of [`crate::ParticleFilter`].
//!
//! With it the filter's particle set is a **mixture of hypotheses** (Vermaak,
//! Doucet & Pérez, "Maintaining multimodality through mixture tracking", ICCV
//! 2003): each hypothesis is a contiguous range of particles with its own
//! weight, and resampling happens *within* a hypothesis, never across. The
//! filter's predict and weight steps are the same as for a single cloud; this
//! module supplies the steps that differ (`Tracking`):
//!
//! * posterior: hypothesis weights `log pi_h += e * log mean_{i in h}
//!   exp(ll_i)` with `e = hypotheses.evidence_exponent`; renormalise; keep
//!   the hypotheses within `hypotheses.prune_nats` of the best;
//! * resample (`hypotheses/resampling.rs`): within each kept hypothesis by
//!   `exp(e * ll_i)`: with a fixed count low-variance to an equal share of
//!   `filter.particles`; with `filter.kld` (the default) each to its own
//!   KLD-sampling count (bins of its own particles, Fox 2003), floored at
//!   `hypotheses.min_particles` and capped at an equal share of
//!   `filter.kld.max_particles`; merge hypotheses whose means
//!   coincide; then roughening (`filter.roughen_*`);
//! * estimate: the mean of the most probable hypothesis, not of the mixture
//!   (a mean between two corridors is in a wall).
//!
//! The first used scan initialises the hypotheses globally (see
//! `hypotheses/global.rs`): many candidates, tempered selection, annealed
//! refinement, clustering.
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
//! Same seed, parameters and calls: bit-identical particles for any rayon
//! thread count (per-particle random streams, sums in fixed chunks).

pub(crate) mod global;
mod resampling;
pub(crate) mod spawn;

pub(crate) use global::{Context as GlobalContext, Use as GlobalUse};

use crate::error::ParamError;
use crate::estimate::{Estimate, estimate};
use crate::params::Params;
use crate::particles::{Cloud, Particles};
use crate::resample::effective_sample_size;
use resampling::Buffers;

/// Hypotheses whose means are this close (cm, rad) are merged.
const MERGE_CM: f64 = 50.0;
const MERGE_RAD: f64 = 0.2;

pub use crate::params::HypothesisParams;

impl Default for HypothesisParams {
    fn default() -> Self {
        Self {
            enabled: true,
            max: 16,
            radius_cm: 60.0,
            radius_rad: 0.6,
            prune_nats: 60.0,
            evidence_exponent: 0.5,
            init_candidates: 200_000,
            init_moves: 2,
            init_jitter_cm: 20.0,
            init_jitter_rad: 0.087,
            min_share: 0.0005,
            min_particles: 200,
            init_within_places: false,
            init_coarse_keep: 0.2,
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
        if !(0.0..=1.0).contains(&self.init_coarse_keep) {
            return bad(
                "init_coarse_keep",
                format!("{}: must be in [0, 1]", self.init_coarse_keep),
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

/// The multi-hypothesis component of [`crate::ParticleFilter`]: the
/// hypotheses over the filter's particle set and the buffers of their steps.
#[derive(Clone, Debug, Default)]
pub(crate) struct Tracking {
    hyps: Vec<Hypothesis>,
    /// Reused buffers, so that a steady-state step does not allocate.
    buffers: Buffers,
    /// The most particles the set holds after a resampling: `filter.particles`,
    /// or with KLD the larger of it and `filter.kld.max_particles`.
    capacity: usize,
}

impl Tracking {
    /// Tracking for the filter with `params`, no hypothesis yet.
    pub(crate) fn new(params: &Params) -> Self {
        let f = &params.filter;
        let capacity = if f.kld.enabled {
            f.particles.max(f.kld.max_particles)
        } else {
            f.particles
        };
        Self {
            hyps: Vec::new(),
            buffers: Buffers::default(),
            capacity,
        }
    }

    /// The most particles the set holds after a resampling (what its buffers
    /// are reserved for).
    pub(crate) fn capacity(&self) -> usize {
        self.capacity
    }

    /// True until the hypotheses are initialised (by the first used scan).
    pub(crate) fn awaits_scan(&self) -> bool {
        self.hyps.is_empty()
    }

    /// The hypotheses (particle ranges and weights).
    pub(crate) fn hypotheses(&self) -> &[Hypothesis] {
        &self.hyps
    }

    /// The most probable hypothesis, if initialised.
    pub(crate) fn best(&self) -> Option<Hypothesis> {
        self.hyps
            .iter()
            .copied()
            .max_by(|a, b| a.log_weight.total_cmp(&b.log_weight))
    }

    /// Forgets the hypotheses: the next used scan initialises them again.
    pub(crate) fn reset(&mut self) {
        self.hyps.clear();
    }

    /// One hypothesis holding all `n` particles (a known start).
    pub(crate) fn cover(&mut self, cloud: &mut Cloud, n: usize, max: usize) {
        let room = n.max(self.capacity);
        reserve(cloud, room);
        self.buffers.reserve(room, max);
        self.hyps.reserve(max);
        self.hyps.clear();
        self.hyps.push(Hypothesis {
            start: 0,
            len: n,
            log_weight: 0.0,
        });
    }

    /// Keeps every hypothesis through the next resampling.
    pub(crate) fn keep_all(&mut self) {
        self.buffers.hyps.clear();
        self.buffers.hyps.extend_from_slice(&self.hyps);
    }

    /// Global initialisation from the scan `cx` holds (see
    /// `hypotheses/global.rs`): replaces the cloud's particles with the
    /// clusters' and sizes its buffers for `filter.particles`. An unweighted
    /// resampling must follow (it gives every hypothesis its share).
    pub(crate) fn initialise(&mut self, cx: &GlobalContext<'_>, cloud: &mut Cloud) {
        let n = cx.particles;
        let (particles, hyps) = global::initialise(cx);
        cloud.particles = particles;
        self.hyps = hyps;
        cloud.scratch = Particles::with_len(n);
        cloud.log_likelihood = vec![0.0; n];
        let room = n.max(self.capacity);
        reserve(cloud, room);
        self.buffers.reserve(room, cx.params.max);
        self.hyps.reserve(cx.params.max);
        self.keep_all();
    }

    /// The posterior step after the filter's weight step: hypothesis weights
    /// from the particles' log-likelihoods, renormalised; the particle weights
    /// become the posterior before resampling (`pi_h` times the tempered
    /// weights within the hypothesis); the hypotheses within
    /// `hypotheses.prune_nats` of the best are kept for resampling.
    ///
    /// The particles' log-weights are left as they are: the resampling that
    /// follows every posterior with hypotheses sets them. The tempered weights
    /// within each hypothesis are kept (`buffers.tempered`) for that
    /// resampling, which draws by them: the evidence, the posterior weights
    /// and the resampling's weights are one pass of `exp` instead of three
    /// (the same values: the same terms in the same order).
    pub(crate) fn posterior(&mut self, cloud: &mut Cloud, hp: &HypothesisParams) {
        let e = hp.evidence_exponent;
        let n = cloud.log_likelihood.len();
        let t = &mut self.buffers.tempered;
        t.resize(n, 0.0);
        for h in &mut self.hyps {
            let r = h.start..h.start + h.len;
            let ll = &cloud.log_likelihood[r.clone()];
            h.log_weight += tempered_weights_with_evidence(ll, e, &mut t[r]);
        }
        self.buffers.tempered_len = n;
        normalise(&mut self.hyps);
        let w = &mut cloud.particles.weight;
        for h in &self.hyps {
            let r = h.start..h.start + h.len;
            let pi = h.log_weight.exp();
            for (w, t) in w[r.clone()].iter_mut().zip(&t[r]) {
                *w = t * pi;
            }
        }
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
                .filter(|h| h.log_weight > best - hp.prune_nats),
        );
    }

    /// The estimate of the most probable hypothesis (`ess` is the mixture's);
    /// of the whole set before initialisation.
    pub(crate) fn estimate(&self, p: &Particles) -> Estimate {
        match self.best() {
            Some(h) => Estimate {
                ess: effective_sample_size(&p.weight),
                ..estimate_of(p, &h)
            },
            None => estimate(&p.view()),
        }
    }
}

/// Room for `n` particles in every per-particle buffer of `cloud` (the
/// hypotheses' resampling writes and swaps within it).
fn reserve(cloud: &mut Cloud, n: usize) {
    for p in [&mut cloud.particles, &mut cloud.scratch] {
        for a in [
            &mut p.x_cm,
            &mut p.y_cm,
            &mut p.theta_rad,
            &mut p.log_weight,
            &mut p.weight,
        ] {
            a.reserve(n.saturating_sub(a.len()));
        }
    }
    let ll = &mut cloud.log_likelihood;
    ll.reserve(n.saturating_sub(ll.len()));
}

/// The estimate of one hypothesis's particles.
fn estimate_of(p: &Particles, h: &Hypothesis) -> Estimate {
    estimate(&p.view().range(h.start..h.start + h.len))
}

/// The tempered evidence of a set of particles: `ln mean_i exp(e * ll_i)`,
/// taken relative to the largest `ll` so that the sum does not underflow
/// (`-inf` when every `ll` is). The posterior step weighs each hypothesis by
/// it; the recover step's window weighs a place's recent path by it.
pub(crate) fn tempered_evidence(ll: &[f64], e: f64) -> f64 {
    let max = ll.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return e * max;
    }
    let mean = ll.iter().map(|l| (e * (l - max)).exp()).sum::<f64>() / ll.len() as f64;
    e * max + mean.ln()
}

/// The tempered weights of a set of particles, `exp(e * (ll_i - max))`
/// normalised (as `global::tempered_weights_into` writes them), into `out`
/// (same length as `ll`), and returns its tempered evidence
/// ([`tempered_evidence`]), both bit for bit from one pass of `exp` (the
/// same terms summed in the same order; a test compares them). The
/// posterior step weighs each hypothesis and draws its particles by them.
pub(crate) fn tempered_weights_with_evidence(ll: &[f64], e: f64, out: &mut [f64]) -> f64 {
    let max = ll.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    for (w, v) in out.iter_mut().zip(ll) {
        *w = (e * (v - max)).exp();
    }
    let sum: f64 = out.iter().sum();
    out.iter_mut().for_each(|v| *v /= sum);
    if !max.is_finite() {
        return e * max;
    }
    e * max + (sum / ll.len() as f64).ln()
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
