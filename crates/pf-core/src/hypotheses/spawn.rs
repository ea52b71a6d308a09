//! The recover step of multi-hypothesis tracking: hypotheses spawned from a
//! global search of the current scan (see [`crate::recovery`]).
//!
//! The search's clusters that no hypothesis tracks yet join the mixture as
//! new hypotheses, each entering with the best hypothesis's log weight minus
//! `recovery.entry_nats` plus its lead on the recent scans
//! (`recovery.window_scans`, see `recovery/window.rs`; 0 without). Their
//! particles are appended to the set; the resampling that follows gives every kept hypothesis an equal share of
//! `filter.particles` again, so the newcomers' particles are taken equally
//! from the others. The posterior then decides: a newcomer becomes the
//! estimate only after its tempered evidence has out-explained the incumbent
//! by the entry penalty, and one that does not fit falls `prune_nats` behind
//! and is dropped.
//!
//! **Probation.** A newcomer that has not become the best hypothesis within
//! `recovery.probation_updates` used scans is dropped, so it must gain the
//! entry penalty at a rate of at least `entry_nats / probation_updates`
//! tempered nats per scan. Why: on the real Wean logs a look-alike 18 m along
//! the same corridor fits the scans a few nats better per scan than the
//! place the run is at for tens of seconds (robotdata1, seed 0: 114 against
//! 125 nats at the best particle; a spawned look-alike gained 1,500 tempered
//! nats over its life). Any entry penalty below `prune_nats` let it take the
//! estimate; after a kidnap the incumbent loses tens of nats per scan, so a
//! right newcomer becomes the best within a few scans.
//!
//! With `recovery.probation_vs_incumbent` a newcomer passes once it
//! out-weighs the incumbent it was spawned against (the best hypothesis at
//! its spawn), so after a kidnap every place that beats the failing
//! incumbent stays until the posterior separates them, not only the one
//! that fitted the first scans best (see that key for what it measured).

use super::{Hypothesis, HypothesisParams, Tracking, estimate_of};
use crate::particles::{Cloud, Particles};
use crate::pose::Pose2;
use std::ops::Range;

/// A spawned hypothesis on probation: found again at each update as the
/// kept hypothesis nearest its last mean.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Probation {
    mean: Pose2,
    /// The mean of the hypothesis that was the best when this one was
    /// spawned (the incumbent), found again at each update like `mean`
    /// (read with `recovery.probation_vs_incumbent`).
    rival: Pose2,
    /// Used scans left to pass.
    left: usize,
}

fn close(a: &Pose2, b: &Pose2, hp: &HypothesisParams) -> bool {
    a.is_within(b, hp.radius_cm, hp.radius_rad)
}

impl Tracking {
    /// Appends the clusters `found` / `found_hyps` (a global search, best
    /// cluster first; those `admitted`, each entering `lead` tempered nats
    /// higher) whose means are not within `hypotheses.radius_cm` and
    /// `radius_rad` of a tracked hypothesis's mean, while fewer than
    /// `hypotheses.max` are alive, after the posterior step: they are kept
    /// for the resampling that follows, which draws their particles
    /// uniformly (their log-likelihoods are set to 0: this scan's evidence
    /// is not counted for them). Returns the appended particles' range and
    /// how many hypotheses were spawned.
    pub(crate) fn spawn(
        &mut self,
        cloud: &mut Cloud,
        (found, found_hyps, admitted, lead): (&Particles, &[Hypothesis], &[bool], &[f64]),
        entry_nats: f64,
        hp: &HypothesisParams,
        probation: (&mut Vec<Probation>, usize),
    ) -> (Range<usize>, usize) {
        let start = cloud.particles.len();
        let Some(best) = self.best() else {
            return (start..start, 0);
        };
        let rival = estimate_of(&cloud.particles, &best).mean;
        // Allocates, like the search itself: the recover step is rare.
        let mut means: Vec<_> = (self.hyps.iter())
            .map(|h| estimate_of(&cloud.particles, h).mean)
            .collect();
        let mut spawned = 0;
        for ((fh, _), lead) in found_hyps
            .iter()
            .zip(admitted)
            .zip(lead)
            .filter(|((_, a), _)| **a)
        {
            if self.hyps.len() >= hp.max {
                break;
            }
            let m = estimate_of(found, fh).mean;
            if means.iter().any(|e| close(e, &m, hp)) {
                continue;
            }
            let p = &mut cloud.particles;
            let at = p.len();
            let r = fh.start..fh.start + fh.len;
            p.x_cm.extend_from_slice(&found.x_cm[r.clone()]);
            p.y_cm.extend_from_slice(&found.y_cm[r.clone()]);
            p.theta_rad.extend_from_slice(&found.theta_rad[r]);
            p.weight.resize(at + fh.len, 0.0);
            p.log_weight.resize(at + fh.len, f64::NEG_INFINITY);
            let h = Hypothesis {
                start: at,
                len: fh.len,
                log_weight: best.log_weight - entry_nats + lead,
            };
            self.hyps.push(h);
            self.buffers.hyps.push(h);
            means.push(m);
            probation.0.push(Probation {
                mean: m,
                rival,
                left: probation.1,
            });
            spawned += 1;
        }
        let end = cloud.particles.len();
        cloud.log_likelihood.resize(end, 0.0);
        (start..end, spawned)
    }

    /// The probation step, after the posterior and before a spawn: each
    /// newcomer on probation is the kept hypothesis nearest its last mean
    /// (within `hypotheses.radius_*`; none: it was pruned or merged, and its
    /// probation ends). It passes, and stays, once it is the best hypothesis,
    /// or with `vs_incumbent` (`recovery.probation_vs_incumbent`) once it
    /// out-weighs the incumbent it was spawned against (the hypothesis that
    /// was the best then, found again the same way; gone: it was pruned, so
    /// out-weighed by far) whichever hypothesis is the best. When its scans
    /// run out first it is dropped from the kept hypotheses, so the
    /// resampling that follows removes its particles. Returns how many were
    /// dropped.
    pub(crate) fn judge(
        &mut self,
        cloud: &Cloud,
        probation: &mut Vec<Probation>,
        hp: &HypothesisParams,
        vs_incumbent: bool,
    ) -> usize {
        if probation.is_empty() {
            return 0;
        }
        let best = self.best().map(|h| h.start);
        let kept = &mut self.buffers.hyps;
        let mut dropped = 0;
        probation.retain_mut(|p| {
            let Some((i, mean)) = nearest(kept, cloud, &p.mean, hp) else {
                return false;
            };
            if Some(kept[i].start) == best {
                return false;
            }
            if vs_incumbent {
                let Some((r, rival)) = nearest(kept, cloud, &p.rival, hp) else {
                    return false;
                };
                // Merged with the incumbent, or ahead of it.
                if i == r || kept[i].log_weight > kept[r].log_weight {
                    return false;
                }
                p.rival = rival;
            }
            p.mean = mean;
            p.left = p.left.saturating_sub(1);
            if p.left == 0 {
                kept.remove(i);
                dropped += 1;
                return false;
            }
            true
        });
        dropped
    }
}

/// The index and mean of the hypothesis of `hyps` whose mean is nearest
/// `to`, within `hypotheses.radius_*`.
fn nearest(
    hyps: &[Hypothesis],
    cloud: &Cloud,
    to: &Pose2,
    hp: &HypothesisParams,
) -> Option<(usize, Pose2)> {
    let d = |m: &Pose2| (m.x_cm - to.x_cm).hypot(m.y_cm - to.y_cm);
    (hyps.iter().enumerate())
        .map(|(i, h)| (i, estimate_of(&cloud.particles, h).mean))
        .filter(|(_, m)| close(m, to, hp))
        .min_by(|a, b| d(&a.1).total_cmp(&d(&b.1)))
}
