//! Global initialisation of the hypotheses (`hypotheses.enabled`) from the
//! filter's first used scan.
//!
//! 1. **Candidates:** `hypotheses.init_candidates` poses uniform over the free
//!    cells (uniform heading), each scored with the scan's log-likelihood and
//!    the map prior (see [`score`]; the annealing's moves can leave free space).
//! 2. **Selection:** `filter.particles` of them by low-variance resampling of
//!    `exp(beta0 * ll)`, `beta0` the largest exponent in `(0, 1]` that keeps
//!    the effective sample size of the candidates at least `filter.particles`
//!    (a tempered selection: every region that explains the scan reasonably
//!    well keeps some particles, not only the single best-sampled one).
//! 3. **Annealing** (a sequential Monte Carlo sampler, Del Moral et al. 2006):
//!    the exponent is raised to 1 in steps that keep the ESS at half the set,
//!    each step resampling and then moving every particle by
//!    `hypotheses.init_moves` Metropolis-Hastings steps (Gaussian proposal of
//!    `init_jitter_*`, shrinking with the stage) that target `p(z | x)^beta`.
//!    This refines the candidates onto the precise peaks of the likelihood:
//!    with a sharp beam model a candidate 30 cm / 5 degrees off the truth
//!    scores tens of nats below it, so without refinement the best-sampled
//!    look-alike place wins.
//! 4. **Clusters:** greedily around the best remaining particle, within
//!    `hypotheses.radius_cm` and `hypotheses.radius_rad`, at most
//!    `hypotheses.max`; a cluster's prior weight is its share of particles.

use super::Hypothesis;
use crate::hypotheses::HypothesisParams;
use crate::init;
use crate::map::OccupancyGrid;
use crate::particles::Particles;
use crate::pose::{angle_diff, normalize_angle};
use crate::raycast::BlockMask;
use crate::resample::low_variance_indices;
use crate::rng::{Purpose, StreamRng};
use crate::sensor::Sensor;
use rand::Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;

/// Values per rayon task in the reductions (fixed, so sums do not depend on
/// the thread count).
const CHUNK: usize = 4096;

/// Effective sample size of `exp(beta * (l - max))`, summed in fixed chunks
/// (one chunk, the recover step's candidates: sequentially, without
/// allocating; the same sums either way).
fn tempered_ess(beta: f64, l: &[f64], max: f64) -> f64 {
    let sums = |c: &[f64]| {
        c.iter().fold((0.0, 0.0), |(s1, s2), v| {
            let w = (beta * (v - max)).exp();
            (s1 + w, s2 + w * w)
        })
    };
    if l.len() <= CHUNK {
        let (s1, s2) = sums(l);
        return if s2 > 0.0 { s1 * s1 / s2 } else { 0.0 };
    }
    let parts: Vec<(f64, f64)> = l.par_chunks(CHUNK).map(sums).collect();
    let (s1, s2) = parts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    if s2 > 0.0 { s1 * s1 / s2 } else { 0.0 }
}

/// The largest exponent in `(0, cap]` whose tempered ESS is at least `target`.
pub(crate) fn largest_exponent(l: &[f64], target: f64, cap: f64) -> f64 {
    let max = l.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() || tempered_ess(cap, l, max) >= target {
        return cap;
    }
    let (mut lo, mut hi) = (0.0, cap);
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        if tempered_ess(mid, l, max) >= target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo.max(1e-9 * cap)
}

/// Normalised weights `exp(beta * (l - max))`.
pub(super) fn tempered_weights(l: &[f64], beta: f64) -> Vec<f64> {
    let mut w = vec![0.0; l.len()];
    tempered_weights_into(l, beta, &mut w);
    w
}

/// [`tempered_weights`] into `out` (same length as `l`), without allocating.
pub(crate) fn tempered_weights_into(l: &[f64], beta: f64, out: &mut [f64]) {
    let max = l.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    for (w, v) in out.iter_mut().zip(l) {
        *w = (beta * (v - max)).exp();
    }
    let sum: f64 = out.iter().sum();
    out.iter_mut().for_each(|v| *v /= sum);
}

/// Everything the initialisation reads.
pub(crate) struct Context<'a> {
    pub grid: &'a OccupancyGrid,
    /// The sensor model, prepared for the scan.
    pub sensor: &'a Sensor,
    pub free_cells: &'a [u32],
    /// The map prior (see [`score`]).
    pub blocked: &'a BlockMask,
    pub params: &'a HypothesisParams,
    pub particles: usize,
    pub seed: u64,
    pub step: u64,
}

/// Scores poses with the prepared scan, in parallel (per-index, so the result
/// does not depend on the thread count), with the map prior the tracking uses
/// (the filter's weight step): a robot centre in a blocking cell
/// (an obstacle, unknown, or off the map) scores like a laser outside the
/// table. Without it the annealing's moves climb into walls and unknown space,
/// where the table's rows (cast from inside an obstacle) can fit a scan better
/// than the true place: on robotdata3 two such spurious peaks took all but 5
/// of the 10,000 particles (seed 0) or all of them (seed 2, which then tracked
/// a copy of the trajectory 18 m away).
pub(super) fn score(cx: &Context<'_>, x: &[f64], y: &[f64], t: &[f64], out: &mut [f64]) {
    cx.sensor.score_with_prior(cx.blocked, x, y, t, out);
}

/// [`score`] of every pose of `p` into `out`, evaluated in the order of
/// their map cells (a counting sort by cell) and written back in `p`'s order.
/// Each score depends only on its pose, so the values are the ones `score`
/// gives in `p`'s order; in cell order neighbouring poses read neighbouring
/// table rows. The candidates are uniform over the map, so in their own
/// order every one read its 720-byte row of the 62 MB table from memory:
/// on robotdata1 (defaults, 200,000 candidates) scoring them was a quarter
/// of the whole run.
fn score_in_cell_order(cx: &Context<'_>, p: &Particles, out: &mut [f64]) {
    let (w, h, res) = (cx.grid.width(), cx.grid.height(), cx.grid.resolution_cm());
    // Off-map poses (none are drawn, but be total) share the last bucket.
    let cells = w * h;
    let cell = |i: usize| {
        let (fx, fy) = (p.x_cm[i] / res, p.y_cm[i] / res);
        if fx >= 0.0 && fy >= 0.0 && (fx as usize) < w && (fy as usize) < h {
            fy as usize * w + fx as usize
        } else {
            cells
        }
    };
    let n = p.len();
    let keys: Vec<usize> = (0..n).map(cell).collect();
    let mut start = vec![0usize; cells + 2];
    for &k in &keys {
        start[k + 2] += 1;
    }
    for c in 2..start.len() {
        start[c] += start[c - 1];
    }
    // `start[k + 1]` is now where bucket `k` begins; fill it as a cursor.
    let mut order = vec![0usize; n];
    for (i, &k) in keys.iter().enumerate() {
        order[start[k + 1]] = i;
        start[k + 1] += 1;
    }
    drop((keys, start));
    let mut sorted = Particles::with_len(n);
    for (k, &i) in order.iter().enumerate() {
        sorted.x_cm[k] = p.x_cm[i];
        sorted.y_cm[k] = p.y_cm[i];
        sorted.theta_rad[k] = p.theta_rad[i];
    }
    let mut ll = vec![0.0; n];
    score(cx, &sorted.x_cm, &sorted.y_cm, &sorted.theta_rad, &mut ll);
    for (k, &i) in order.iter().enumerate() {
        out[i] = ll[k];
    }
}

/// Runs steps 1-4 and returns the particles (grouped by hypothesis) and the
/// hypotheses.
pub(crate) fn initialise(cx: &Context<'_>) -> (Particles, Vec<Hypothesis>) {
    let n = cx.particles;
    let m0 = cx.params.init_candidates.max(n);
    let (w, res) = (cx.grid.width(), cx.grid.resolution_cm());
    let mut cand = Particles::with_len(m0);
    init::for_each_particle(
        &mut cand.x_cm,
        &mut cand.y_cm,
        &mut cand.theta_rad,
        |i, x, y, t| {
            let mut rng = StreamRng::new(cx.seed, Purpose::GlobalInit, cx.step, i as u64);
            init::draw_free_pose(&mut rng, cx.free_cells, w, res, x, y, t);
        },
    );
    let mut ll = vec![0.0; m0];
    score_in_cell_order(cx, &cand, &mut ll);
    let beta0 = largest_exponent(&ll, n as f64, 1.0);
    let weights = tempered_weights(&ll, beta0);
    let mut idx = vec![0usize; n];
    let r01: f64 = StreamRng::new(cx.seed, Purpose::Resample, cx.step, 0).random();
    low_variance_indices(&weights, r01, &mut idx);
    let mut p = Particles::with_len(n);
    let mut cur = vec![0.0; n];
    for (m, &i) in idx.iter().enumerate() {
        p.x_cm[m] = cand.x_cm[i];
        p.y_cm[m] = cand.y_cm[i];
        p.theta_rad[m] = cand.theta_rad[i];
        cur[m] = ll[i];
    }
    drop((cand, ll, weights));
    anneal(cx, &mut p, &mut cur, beta0);
    cluster(cx, p, &cur)
}

/// Step 3: raise the exponent from `beta0` to 1 with resampling and MH moves.
fn anneal(cx: &Context<'_>, p: &mut Particles, cur: &mut Vec<f64>, beta0: f64) {
    let n = p.len();
    let hp = cx.params;
    let mut beta = beta0;
    let mut stage = 0u64;
    let mut idx = vec![0usize; n];
    let mut next = Particles::with_len(n);
    let mut prop = Particles::with_len(n);
    let mut prop_ll = vec![0.0; n];
    let mut next_ll = vec![0.0; n];
    while beta < 1.0 && stage < 64 {
        stage += 1;
        let step = cx.step * 1000 + stage * 16;
        let d_beta = largest_exponent(cur, 0.5 * n as f64, 1.0 - beta);
        beta = if 1.0 - beta - d_beta < 1e-12 {
            1.0
        } else {
            beta + d_beta
        };
        let weights = tempered_weights(cur, d_beta);
        let r01: f64 = StreamRng::new(cx.seed, Purpose::Resample, step, 0).random();
        low_variance_indices(&weights, r01, &mut idx);
        for (m, &i) in idx.iter().enumerate() {
            next.x_cm[m] = p.x_cm[i];
            next.y_cm[m] = p.y_cm[i];
            next.theta_rad[m] = p.theta_rad[i];
            next_ll[m] = cur[i];
        }
        std::mem::swap(p, &mut next);
        std::mem::swap(cur, &mut next_ll);
        let scale = 1.0 / (1.0 + 0.3 * stage as f64);
        let (sd_xy, sd_th) = (hp.init_jitter_cm * scale, hp.init_jitter_rad * scale);
        let moves = Moves {
            sensor: cx.sensor,
            blocked: cx.blocked,
            seed: cx.seed,
            purpose: Purpose::GlobalInit,
            step: step + 1,
            moves: hp.init_moves,
            sd_xy_cm: sd_xy,
            sd_rad: sd_th,
            beta,
        };
        metropolis_moves(&moves, p, cur, &mut prop, &mut prop_ll);
    }
}

/// Metropolis-Hastings moves that target `p(z | x)^beta` (the scan's
/// likelihood with the map prior): used by the annealing above and by the
/// recover step ([`crate::recovery`]) to refine poses onto the likelihood's
/// peaks.
pub(crate) struct Moves<'a> {
    pub sensor: &'a Sensor,
    pub blocked: &'a BlockMask,
    pub seed: u64,
    /// Stream purpose of the proposals (acceptances use [`Purpose::Accept`]).
    pub purpose: Purpose,
    /// Move `mv` draws from streams at step `step + mv`.
    pub step: u64,
    pub moves: usize,
    /// Standard deviations of the Gaussian proposal, cm and rad.
    pub sd_xy_cm: f64,
    pub sd_rad: f64,
    pub beta: f64,
}

/// Runs `m.moves` moves on the first `cur.len()` poses of `p` (`cur` their
/// scores), with `prop` / `prop_ll` (at least as long) as scratch. Per-index
/// streams: the same for any thread count; allocates nothing.
pub(crate) fn metropolis_moves(
    m: &Moves<'_>,
    p: &mut Particles,
    cur: &mut [f64],
    prop: &mut Particles,
    prop_ll: &mut [f64],
) {
    let n = cur.len();
    let prop_ll = &mut prop_ll[..n];
    for mv in 0..m.moves as u64 {
        let (x, y, t) = (&p.x_cm, &p.y_cm, &p.theta_rad);
        init::for_each_particle(
            &mut prop.x_cm[..n],
            &mut prop.y_cm[..n],
            &mut prop.theta_rad[..n],
            |i, px, py, pt| {
                let mut rng = StreamRng::new(m.seed, m.purpose, m.step + mv, i as u64);
                let d: [f64; 3] = [
                    rng.sample(StandardNormal),
                    rng.sample(StandardNormal),
                    rng.sample(StandardNormal),
                ];
                *px = x[i] + m.sd_xy_cm * d[0];
                *py = y[i] + m.sd_xy_cm * d[1];
                *pt = normalize_angle(t[i] + m.sd_rad * d[2]);
            },
        );
        m.sensor.score_with_prior(
            m.blocked,
            &prop.x_cm[..n],
            &prop.y_cm[..n],
            &prop.theta_rad[..n],
            prop_ll,
        );
        for i in 0..n {
            let u: f64 = StreamRng::new(m.seed, Purpose::Accept, m.step + mv, i as u64).random();
            if u.ln() < m.beta * (prop_ll[i] - cur[i]) {
                p.x_cm[i] = prop.x_cm[i];
                p.y_cm[i] = prop.y_cm[i];
                p.theta_rad[i] = prop.theta_rad[i];
                cur[i] = prop_ll[i];
            }
        }
    }
}

/// Step 4: greedy clusters around the best particles; particles grouped by
/// cluster, prior weights from the shares.
fn cluster(cx: &Context<'_>, p: Particles, cur: &[f64]) -> (Particles, Vec<Hypothesis>) {
    let n = p.len();
    let hp = cx.params;
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| cur[b].total_cmp(&cur[a]).then(a.cmp(&b)));
    let mut label = vec![usize::MAX; n];
    let mut centres = 0usize;
    for &i in &order {
        if label[i] != usize::MAX {
            continue;
        }
        if centres == hp.max {
            break;
        }
        let (cx0, cy0, ct0) = (p.x_cm[i], p.y_cm[i], p.theta_rad[i]);
        for (j, l) in label.iter_mut().enumerate() {
            if *l == usize::MAX
                && (p.x_cm[j] - cx0).hypot(p.y_cm[j] - cy0) < hp.radius_cm
                && angle_diff(p.theta_rad[j], ct0).abs() < hp.radius_rad
            {
                *l = centres;
            }
        }
        centres += 1;
    }
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); centres];
    for (i, &l) in label.iter().enumerate() {
        if l != usize::MAX {
            members[l].push(i);
        }
    }
    let assigned: usize = members.iter().map(Vec::len).sum();
    let min = (hp.min_share * n as f64).ceil().max(1.0) as usize;
    members.retain(|m| m.len() >= min);
    let mut out = Particles::with_len(n);
    let mut hyps = Vec::with_capacity(members.len());
    let mut k = 0;
    for m in &members {
        let start = k;
        for &i in m {
            out.x_cm[k] = p.x_cm[i];
            out.y_cm[k] = p.y_cm[i];
            out.theta_rad[k] = p.theta_rad[i];
            k += 1;
        }
        hyps.push(Hypothesis {
            start,
            len: m.len(),
            log_weight: (m.len() as f64 / assigned as f64).ln(),
        });
    }
    out.resize(k);
    // `resize` reset the weights; keep the poses (resize keeps the prefix).
    (out, hyps)
}
