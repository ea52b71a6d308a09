//! Global initialisation of the hypotheses (`hypotheses.enabled`) from the
//! filter's first used scan.
//!
//! 1. **Candidates:** `hypotheses.init_candidates` poses uniform over the free
//!    cells (uniform heading), each scored with the scan's log-likelihood and
//!    the map prior (see [`score_in_cell_order`]; the annealing's moves can
//!    leave free space). With `hypotheses.init_coarse_keep` > 0 the first
//!    scan's are scored coarse to fine: all of them on every third used
//!    beam, then that share of the best with the whole scan
//!    ([`coarse_to_fine`]).
//! 2. **Selection:** `filter.particles` of the (fully scored) ones by low-variance resampling of
//!    `exp(beta0 * ll)`, `beta0` the largest exponent in `(0, 1]` that keeps
//!    their effective sample size at least `filter.particles`
//!    (a tempered selection: every region that explains the scan reasonably
//!    well keeps some particles, not only the single best-sampled one).
//! 3. **Places** (with `hypotheses.init_within_places`; else one place
//!    holds all): the selected particles clustered greedily around the best
//!    remaining one (within `hypotheses.radius_cm` and `radius_rad`, no cap:
//!    at the first Wean scan about 2,800 places, most of one particle).
//! 4. **Annealing within places** (a sequential Monte Carlo sampler, Del
//!    Moral et al. 2006, run per place): each place's exponent is raised to 1
//!    in steps that keep the place's ESS at half its particles, each step
//!    resampling within the place and then moving its particles by
//!    `hypotheses.init_moves` Metropolis-Hastings steps (Gaussian proposal of
//!    `init_jitter_*`, shrinking with the stage) that target `p(z | x)^beta`.
//!    This refines the candidates onto the precise peaks of the likelihood:
//!    with a sharp beam model a candidate 30 cm / 5 degrees off the truth
//!    scores tens of nats below it, so without refinement the best-sampled
//!    look-alike place wins. A place never loses particles to another, so two
//!    exact look-alikes both arrive (annealing across places let resampling
//!    noise and the order in which places reached their peaks take all of one
//!    look-alike's particles: on the `twin` map 6 of seeds 1-40 started with
//!    one hypothesis, 3 of them on the wrong twin for good).
//! 5. **Hypotheses:** greedy clusters of the annealed particles, at most
//!    `hypotheses.max`. Within places each enters with an equal prior and
//!    this scan's evidence counted as every later update counts it (see
//!    [`hypotheses`]), and those under `hypotheses.min_share` of the total
//!    weight are dropped; else a cluster's prior weight is its share of the
//!    particles, and those under `min_share` of them are dropped.
//!
//! The recover step's global search ([`Use::Search`]) ignores both keys: all
//! candidates fully scored, one place, clusters by share.

use super::Hypothesis;
use crate::hypotheses::HypothesisParams;
use crate::init;
use crate::map::OccupancyGrid;
use crate::particles::Particles;
use crate::pose::{angle_diff, normalize_angle};
use crate::raycast::BlockMask;
use crate::resample::low_variance_indices;
use crate::rng::{Purpose, StandardNormal, StreamRng};
use crate::scan::ScanGeometry;
use crate::sensor::Sensor;
use rand::Rng;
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

/// [`tempered_weights`] into `out` (same length as `l`), without allocating
/// (the posterior's [`super::tempered_weights_with_evidence`], its evidence
/// unused).
pub(crate) fn tempered_weights_into(l: &[f64], beta: f64, out: &mut [f64]) {
    super::tempered_weights_with_evidence(l, beta, out);
}

/// What the initialisation is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Use {
    /// The first used scan (`hypotheses.init_within_places` and
    /// `init_coarse_keep` apply).
    FirstScan,
    /// The recover step's search ([`crate::recovery`]): every candidate
    /// scored with the whole scan, annealing across places, clusters in the
    /// order of their best particles with their shares of the particles,
    /// whatever the two keys say. Within places made the search worse: simulated Wean kidnaps
    /// (seeds 1-10, defaults) 9/10 -> 7/10 re-found within 20 s, because
    /// it spawns more look-alikes of equal standing.
    Search,
}

/// Everything the initialisation reads.
pub(crate) struct Context<'a> {
    pub purpose: Use,
    pub grid: &'a OccupancyGrid,
    /// The sensor model, prepared for the scan.
    pub sensor: &'a Sensor,
    /// The scan `sensor` was prepared for (its readings, cm, and geometry).
    pub ranges_cm: &'a [f32],
    pub geometry: &'a ScanGeometry,
    pub free_cells: &'a [u32],
    /// The map prior (see [`score_in_cell_order`]).
    pub blocked: &'a BlockMask,
    pub params: &'a HypothesisParams,
    pub particles: usize,
    pub seed: u64,
    pub step: u64,
}

/// Headings the sort key of [`score_in_cell_order`] tells apart.
const KEY_HEADINGS: usize = 256;

/// Scores every pose of `p` into `out` with `sensor` (prepared for the
/// scan), in parallel (per-index, so the result does not depend on the
/// thread count), with the map prior the tracking uses (the filter's weight
/// step): a robot centre in a blocking cell (an obstacle, unknown, or off
/// the map) scores like a laser outside the table. Without it the
/// annealing's moves climb into walls and unknown space, where the table's
/// rows (cast from inside an obstacle) can fit a scan better than the true
/// place: on robotdata3 two such spurious peaks took all but 5 of the 10,000
/// particles (seed 0) or all of them (seed 2, which then tracked a copy of
/// the trajectory 18 m away).
///
/// The poses are evaluated in the order of their lasers' map cells (a
/// counting sort by cell) and written back in `p`'s order. Each score
/// depends only on its pose, so the values are the ones `p`'s order would
/// give; in cell order neighbouring poses read neighbouring table rows. The
/// candidates are uniform over the map, so in their own order every one read
/// its 720-byte row of the 62 MB table from memory: on robotdata1 (defaults,
/// 200,000 candidates) scoring them was a quarter of the whole run. The row
/// is the laser's cell's, up to `sensor.laser_offset_cm` (25 cm, 2.5 cells)
/// ahead of the robot in any direction: sorted by the robot's cell, poses
/// one after the other read rows up to three map rows (1.7 MB of table)
/// apart. The key places the laser with the heading rounded to one of
/// [`KEY_HEADINGS`] (0.3 cm off at 25 cm; a key is only an order). By the
/// laser's cell the coarse pass over robotdata1's 200,000 candidates took
/// 32-33 instead of 36-37 ms (AMD EPYC, 2 threads, `--end 0.1`).
fn score_in_cell_order(cx: &Context<'_>, sensor: &Sensor, p: &Particles, out: &mut [f64]) {
    let (w, h, res) = (cx.grid.width(), cx.grid.height(), cx.grid.resolution_cm());
    // Off-map lasers share the last bucket.
    let cells = w * h;
    let per_heading = KEY_HEADINGS as f64 / std::f64::consts::TAU;
    let offset = sensor.laser_offset_cm();
    let ahead: Vec<(f64, f64)> = (0..KEY_HEADINGS)
        .map(|k| {
            let (s, c) = (k as f64 / per_heading).sin_cos();
            (offset * c, offset * s)
        })
        .collect();
    let cell = |i: usize| {
        // Truncated, not rounded (no library call): only an order.
        let k = (p.theta_rad[i] * per_heading + 0.5) as i64;
        let (dx, dy) = ahead[k.rem_euclid(KEY_HEADINGS as i64) as usize];
        let (fx, fy) = ((p.x_cm[i] + dx) / res, (p.y_cm[i] + dy) / res);
        if fx >= 0.0 && fy >= 0.0 && (fx as usize) < w && (fy as usize) < h {
            fy as usize * w + fx as usize
        } else {
            cells
        }
    };
    let n = p.len();
    let keys: Vec<usize> = (0..n).map(cell).collect();
    // Buckets 0..=cells (the last one off the map), counted at `k + 2`.
    let mut start = vec![0usize; cells + 3];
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
    sensor.score_with_prior(
        cx.blocked,
        &sorted.x_cm,
        &sorted.y_cm,
        &sorted.theta_rad,
        &mut ll,
    );
    for (k, &i) in order.iter().enumerate() {
        out[i] = ll[k];
    }
}

/// Runs steps 1-5 and returns the particles (grouped by hypothesis) and the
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
    let keep = cx.params.init_coarse_keep;
    let (cand, ll) = if cx.purpose == Use::FirstScan && keep > 0.0 {
        coarse_to_fine(cx, cand, n, keep)
    } else {
        let mut ll = vec![0.0; m0];
        score_in_cell_order(cx, cx.sensor, &cand, &mut ll);
        (cand, ll)
    };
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
    let within = cx.purpose == Use::FirstScan && cx.params.init_within_places;
    let (mut p, mut cur, mut places) = if within {
        places(cx, &p, &cur, n)
    } else {
        let all = Place {
            start: 0,
            len: n,
            beta: 0.0,
        };
        (p, cur, vec![all])
    };
    anneal(cx, &mut p, &mut cur, &mut places, beta0);
    hypotheses(cx, &p, &cur)
}

/// Every how many of the used beams the candidates' first, coarse score
/// reads.
const COARSE_EVERY: usize = 3;

/// Scores the candidates coarsely (every [`COARSE_EVERY`]-th used beam), then
/// the best `share` of them (`hypotheses.init_coarse_keep`, at least `2 n`) (ties to the lower index) with the whole
/// scan; returns those, in their candidate order, and their full scores.
/// The rest would take a negligible share of the tempered selection: a
/// candidate far from every place that explains the scan scores hundreds of
/// nats below them with a third of the beams too.
fn coarse_to_fine(
    cx: &Context<'_>,
    cand: Particles,
    n: usize,
    share: f64,
) -> (Particles, Vec<f64>) {
    let m0 = cand.len();
    let keep = ((share * m0 as f64) as usize).max(2 * n);
    let mut ll = vec![0.0; m0];
    if keep >= m0 {
        score_in_cell_order(cx, cx.sensor, &cand, &mut ll);
        return (cand, ll);
    }
    let coarse = cx.sensor.thinned(COARSE_EVERY, cx.ranges_cm, cx.geometry);
    score_in_cell_order(cx, &coarse, &cand, &mut ll);
    let mut order: Vec<usize> = (0..m0).collect();
    order.select_nth_unstable_by(keep - 1, |&a, &b| ll[b].total_cmp(&ll[a]).then(a.cmp(&b)));
    order.truncate(keep);
    order.sort_unstable();
    let mut best = Particles::with_len(keep);
    for (k, &i) in order.iter().enumerate() {
        best.x_cm[k] = cand.x_cm[i];
        best.y_cm[k] = cand.y_cm[i];
        best.theta_rad[k] = cand.theta_rad[i];
    }
    let mut full = vec![0.0; keep];
    score_in_cell_order(cx, cx.sensor, &best, &mut full);
    (best, full)
}

/// One place of the annealing: particles `start..start + len`, annealed to
/// `beta`.
#[derive(Clone, Copy, Debug)]
struct Place {
    start: usize,
    len: usize,
    beta: f64,
}

/// Step 3: the places, the selected particles clustered greedily around the
/// best remaining one (the clusters of step 4, without the cap at
/// `hypotheses.max`), those with fewer than `min_share` of the particles
/// dropped; returns the particles grouped by place and their scores.
fn places(
    cx: &Context<'_>,
    p: &Particles,
    cur: &[f64],
    n: usize,
) -> (Particles, Vec<f64>, Vec<Place>) {
    let members = clusters(cx.params, p, cur, usize::MAX);
    let mut out = Particles::with_len(n);
    let mut out_ll = vec![0.0; n];
    let mut places = Vec::new();
    let mut k = 0;
    for m in &members {
        places.push(Place {
            start: k,
            len: m.len(),
            beta: 0.0,
        });
        for &i in m {
            out.x_cm[k] = p.x_cm[i];
            out.y_cm[k] = p.y_cm[i];
            out.theta_rad[k] = p.theta_rad[i];
            out_ll[k] = cur[i];
            k += 1;
        }
    }
    out.resize(k);
    out_ll.truncate(k);
    (out, out_ll, places)
}

/// Step 4: raise each place's exponent from `beta0` to 1 with resampling
/// within the place and MH moves. Every place keeps its particles, so two
/// look-alikes cannot lose each other by resampling noise: which places
/// survive is decided once all are refined (step 5).
fn anneal(
    cx: &Context<'_>,
    p: &mut Particles,
    cur: &mut Vec<f64>,
    places: &mut [Place],
    beta0: f64,
) {
    let n = p.len();
    let hp = cx.params;
    for pl in places.iter_mut() {
        pl.beta = beta0;
    }
    let mut idx = vec![0usize; n];
    let mut w = vec![0.0; n];
    let mut next = Particles::with_len(n);
    let mut next_ll = vec![0.0; n];
    // The moving particles, gathered: their indices, poses, scores, exponents.
    let mut active: Vec<usize> = Vec::with_capacity(n);
    let mut act = Particles::with_len(n);
    let mut act_ll = vec![0.0; n];
    let mut act_beta = vec![0.0; n];
    let mut prop = Particles::with_len(n);
    let mut prop_ll = vec![0.0; n];
    let mut stage = 0u64;
    while places.iter().any(|pl| pl.beta < 1.0) && stage < 64 {
        stage += 1;
        let step = cx.step * 1000 + stage * 16;
        active.clear();
        next.x_cm.copy_from_slice(&p.x_cm);
        next.y_cm.copy_from_slice(&p.y_cm);
        next.theta_rad.copy_from_slice(&p.theta_rad);
        next_ll.copy_from_slice(cur);
        for (k, pl) in places.iter_mut().enumerate() {
            if pl.beta >= 1.0 {
                continue;
            }
            let r = pl.start..pl.start + pl.len;
            let l = &cur[r.clone()];
            let d_beta = largest_exponent(l, 0.5 * pl.len as f64, 1.0 - pl.beta);
            pl.beta = if 1.0 - pl.beta - d_beta < 1e-12 {
                1.0
            } else {
                pl.beta + d_beta
            };
            tempered_weights_into(l, d_beta, &mut w[r.clone()]);
            let r01: f64 = StreamRng::new(cx.seed, Purpose::Resample, step, k as u64).random();
            low_variance_indices(&w[r.clone()], r01, &mut idx[r.clone()]);
            for m in r {
                let i = pl.start + idx[m];
                next.x_cm[m] = p.x_cm[i];
                next.y_cm[m] = p.y_cm[i];
                next.theta_rad[m] = p.theta_rad[i];
                next_ll[m] = cur[i];
                active.push(m);
            }
        }
        std::mem::swap(p, &mut next);
        std::mem::swap(cur, &mut next_ll);
        // Gather the places that moved this stage, move them, scatter back.
        let a = active.len();
        for (j, &i) in active.iter().enumerate() {
            act.x_cm[j] = p.x_cm[i];
            act.y_cm[j] = p.y_cm[i];
            act.theta_rad[j] = p.theta_rad[i];
            act_ll[j] = cur[i];
        }
        for pl in places.iter() {
            // Every active index of a place gets its exponent; the indices
            // are in place order, so find them by range.
            let r = pl.start..pl.start + pl.len;
            let lo = active.partition_point(|&i| i < r.start);
            let hi = active.partition_point(|&i| i < r.end);
            act_beta[lo..hi].fill(pl.beta);
        }
        let scale = 1.0 / (1.0 + 0.3 * stage as f64);
        let moves = Moves {
            sensor: cx.sensor,
            blocked: cx.blocked,
            seed: cx.seed,
            purpose: Purpose::GlobalInit,
            step: step + 1,
            moves: hp.init_moves,
            sd_xy_cm: hp.init_jitter_cm * scale,
            sd_rad: hp.init_jitter_rad * scale,
            beta: 1.0,
        };
        mh_moves(
            &moves,
            &active,
            &act_beta[..a],
            &mut act,
            &mut act_ll[..a],
            &mut prop,
            &mut prop_ll,
        );
        for (j, &i) in active.iter().enumerate() {
            p.x_cm[i] = act.x_cm[j];
            p.y_cm[i] = act.y_cm[j];
            p.theta_rad[i] = act.theta_rad[j];
            cur[i] = act_ll[j];
        }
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
    mh(m, |i| i as u64, |_| m.beta, p, cur, prop, prop_ll);
}

/// [`metropolis_moves`] with pose `i`'s streams those of index `index[i]`
/// and its target `p(z | x)^beta[i]` (`m.beta` unused).
fn mh_moves(
    m: &Moves<'_>,
    index: &[usize],
    beta: &[f64],
    p: &mut Particles,
    cur: &mut [f64],
    prop: &mut Particles,
    prop_ll: &mut [f64],
) {
    mh(m, |i| index[i] as u64, |i| beta[i], p, cur, prop, prop_ll);
}

fn mh(
    m: &Moves<'_>,
    index: impl Fn(usize) -> u64 + Sync,
    beta: impl Fn(usize) -> f64,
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
                let mut rng = StreamRng::new(m.seed, m.purpose, m.step + mv, index(i));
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
            let u: f64 = StreamRng::new(m.seed, Purpose::Accept, m.step + mv, index(i)).random();
            if u.ln() < beta(i) * (prop_ll[i] - cur[i]) {
                p.x_cm[i] = prop.x_cm[i];
                p.y_cm[i] = prop.y_cm[i];
                p.theta_rad[i] = prop.theta_rad[i];
                cur[i] = prop_ll[i];
            }
        }
    }
}

/// Greedy clusters around the best remaining particle (by `cur`), within
/// `hypotheses.radius_cm` and `radius_rad`, at most `max`; each a list of
/// particle indices in index order, best cluster first. The particles are
/// bucketed in squares at least `radius_cm` wide, so a centre looks at
/// the 3 x 3 squares around it only (the same clusters as comparing it with
/// every particle: at the first scan there are hundreds of places).
pub(super) fn clusters(
    hp: &HypothesisParams,
    p: &Particles,
    cur: &[f64],
    max: usize,
) -> Vec<Vec<usize>> {
    let n = p.len();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| cur[b].total_cmp(&cur[a]).then(a.cmp(&b)));
    let lo = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (x0, y0) = (lo(&p.x_cm), lo(&p.y_cm));
    let span = (hi(&p.x_cm) - x0).max(hi(&p.y_cm) - y0).max(0.0);
    // At most 512 x 512 squares, whatever the radius.
    let side = hp.radius_cm.max(span / 511.0).max(1e-9);
    let sq = |v: f64, o: f64| ((v - o) / side) as usize;
    let (nx, ny) = (sq(hi(&p.x_cm), x0) + 1, sq(hi(&p.y_cm), y0) + 1);
    let key = |i: usize| sq(p.y_cm[i], y0) * nx + sq(p.x_cm[i], x0);
    let mut start = vec![0usize; nx * ny + 1];
    for i in 0..n {
        start[key(i) + 1] += 1;
    }
    for c in 1..start.len() {
        start[c] += start[c - 1];
    }
    let mut fill = start.clone();
    let mut bucket = vec![0usize; n];
    for i in 0..n {
        let k = key(i);
        bucket[fill[k]] = i;
        fill[k] += 1;
    }
    drop(fill);
    let mut label = vec![usize::MAX; n];
    let mut centres = 0usize;
    for &i in &order {
        if label[i] != usize::MAX {
            continue;
        }
        if centres == max {
            break;
        }
        let (cx0, cy0, ct0) = (p.x_cm[i], p.y_cm[i], p.theta_rad[i]);
        let (bx, by) = (sq(cx0, x0), sq(cy0, y0));
        for qy in by.saturating_sub(1)..(by + 2).min(ny) {
            for qx in bx.saturating_sub(1)..(bx + 2).min(nx) {
                let k = qy * nx + qx;
                for &j in &bucket[start[k]..start[k + 1]] {
                    if label[j] == usize::MAX
                        && (p.x_cm[j] - cx0).hypot(p.y_cm[j] - cy0) < hp.radius_cm
                        && angle_diff(p.theta_rad[j], ct0).abs() < hp.radius_rad
                    {
                        label[j] = centres;
                    }
                }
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
    members
}

/// Step 5: greedy clusters of the annealed particles around the best ones
/// (at most `hypotheses.max`), most probable first. Each cluster enters with
/// the same prior and this scan's evidence counted as every later update
/// counts it (the posterior step, [`crate::hypotheses`]): `log mean
/// exp(e * ll)` over its particles, `e = hypotheses.evidence_exponent`.
/// The annealed particles sit on their peaks, so two look-alikes weigh
/// about the same, whichever took more particles. Clusters below
/// `min_share` of the total weight are dropped.
fn hypotheses(cx: &Context<'_>, p: &Particles, cur: &[f64]) -> (Particles, Vec<Hypothesis>) {
    let hp = cx.params;
    let e = hp.evidence_exponent;
    let members = clusters(hp, p, cur, hp.max);
    let best = cur.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    // Relative to the best particle, so that the sums do not underflow.
    let evidence = |m: &Vec<usize>| {
        m.iter().map(|&i| (e * (cur[i] - best)).exp()).sum::<f64>() / m.len() as f64
    };
    let first = cx.purpose == Use::FirstScan && hp.init_within_places;
    let share = |m: &Vec<usize>| m.len() as f64;
    let weight = |m: &Vec<usize>| if first { evidence(m) } else { share(m) };
    let mut sw: Vec<(f64, Vec<usize>)> = members.into_iter().map(|m| (weight(&m), m)).collect();
    let total: f64 = sw.iter().map(|(w, _)| w).sum();
    if first {
        sw.retain(|(w, _)| *w >= hp.min_share * total);
        // Stable: equal weights keep the clusters' order (best particle first).
        sw.sort_by(|a, b| b.0.total_cmp(&a.0));
    } else {
        let min = (hp.min_share * p.len() as f64).ceil().max(1.0);
        sw.retain(|(w, _)| *w >= min);
    }
    let len: usize = sw.iter().map(|(_, m)| m.len()).sum();
    let mut out = Particles::with_len(len);
    let mut hyps = Vec::with_capacity(sw.len());
    let mut k = 0;
    for (wt, m) in &sw {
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
            log_weight: (wt / total).ln(),
        });
    }
    (out, hyps)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;
    use crate::range_table::{RangeTable, RangeTableConfig};
    use crate::sensor::SensorModel;
    use std::sync::Arc;

    /// Regression: a pose whose laser lies off the map (a robot at the edge
    /// facing out) took the sort's off-map bucket, one past the counters'
    /// end (a panic); and whatever the order, each pose gets its own score.
    #[test]
    fn cell_order_scores_every_pose_as_alone_even_with_lasers_off_the_map() {
        let (w, h) = (60, 40);
        let mut occ = vec![0.0f32; w * h];
        for iy in 0..h {
            for ix in 0..w {
                if (20..22).contains(&ix) && iy < 25 {
                    occ[iy * w + ix] = 1.0;
                }
            }
        }
        let grid = OccupancyGrid::new(w, h, 10.0, occ).unwrap();
        let p = Params::default();
        let table = Arc::new(RangeTable::build(&grid, &RangeTableConfig::from_params(&p)));
        let geometry = ScanGeometry::wean();
        let ranges: Vec<f32> = (0..geometry.beams).map(|i| 100.0 + i as f32).collect();
        let mut sensor = Sensor::new(&p, &grid, || table).unwrap();
        sensor.prepare(&ranges, &geometry);
        let blocked = BlockMask::new(&grid, p.map.obstacle_threshold);
        let free = init::free_cells(&grid, p.map.free_threshold);
        let cx = Context {
            purpose: Use::FirstScan,
            grid: &grid,
            sensor: &sensor,
            ranges_cm: &ranges,
            geometry: &geometry,
            free_cells: &free,
            blocked: &blocked,
            params: &p.hypotheses,
            particles: 10,
            seed: 0,
            step: 0,
        };
        let pi = std::f64::consts::PI;
        let poses = [
            (5.0, 200.0, pi),
            (300.0, 5.0, -0.5 * pi),
            (595.0, 395.0, 0.25 * pi),
            (300.0, 300.0, 1.0),
            (301.0, 299.0, 1.0),
            (100.0, 50.0, -2.0),
            (5.0, 200.0, 0.0),
        ];
        let mut ps = Particles::with_len(poses.len());
        for (i, &(x, y, t)) in poses.iter().enumerate() {
            (ps.x_cm[i], ps.y_cm[i], ps.theta_rad[i]) = (x, y, t);
        }
        let mut out = vec![0.0; poses.len()];
        score_in_cell_order(&cx, &sensor, &ps, &mut out);
        for (i, &(x, y, t)) in poses.iter().enumerate() {
            let mut one = [0.0];
            sensor.score_with_prior(&blocked, &[x], &[y], &[t], &mut one);
            assert_eq!(out[i].to_bits(), one[0].to_bits(), "pose {i}");
        }
    }
}
