//! Multi-hypothesis tracking, through the one filter with `hypotheses.enabled`.

use super::*;
use crate::ParticleFilter;
use crate::map::OccupancyGrid;
use crate::params::Params;
use crate::pose::Pose2;
use crate::range_table::{RangeTable, RangeTableConfig};
use crate::scan::ScanGeometry;
use crate::sensor::ScanLikelihood;
use std::sync::Arc;

fn laser() -> ScanGeometry {
    ScanGeometry::wean()
}

/// A 12 m x 6 m room with a wall stub, so poses are not all alike.
fn room() -> (Arc<OccupancyGrid>, Params, Arc<RangeTable>) {
    let (w, h) = (120, 60);
    let mut occ = vec![0.0f32; w * h];
    for iy in 0..h {
        for ix in 0..w {
            let edge = ix == 0 || iy == 0 || ix == w - 1 || iy == h - 1;
            let stub = (40..42).contains(&ix) && iy < 30;
            if edge || stub {
                occ[iy * w + ix] = 1.0;
            }
        }
    }
    let grid = Arc::new(OccupancyGrid::new(w, h, 10.0, occ).unwrap());
    let mut p = Params::default();
    p.hypotheses.enabled = true;
    p.filter.kld.enabled = false;
    p.filter.recovery.enabled = false;
    p.filter.particles = 2000;
    p.hypotheses.init_candidates = 50_000;
    p.sensor.sigma_hit_cm = 20.0;
    p.sensor.range_bias_cm = 0.0; // exact synthetic scans
    p.map.heading_bins = 360;
    let table = Arc::new(RangeTable::build(&grid, &RangeTableConfig::from_params(&p)));
    (grid, p, table)
}

fn run(seed: u64, threads: usize) -> (Vec<f64>, Estimate) {
    let (grid, p, table) = room();
    run_with(&p, grid, table, seed, threads).0
}

/// [`run`] with `p`; also the particle count after each update.
fn run_with(
    p: &Params,
    grid: Arc<OccupancyGrid>,
    table: Arc<RangeTable>,
    seed: u64,
    threads: usize,
) -> ((Vec<f64>, Estimate), Vec<usize>) {
    let mut counts = Vec::new();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut f = ParticleFilter::new(p, grid, table, seed).unwrap();
        let mut truth = Pose2::new(250.0, 450.0, 0.3);
        let mut odom = Pose2::new(0.0, 0.0, 0.0);
        for _ in 0..30 {
            let scan = f.expected_scan(&laser(), truth);
            f.update(&laser(), &scan);
            counts.push(f.len());
            let next_truth = Pose2::new(
                truth.x_cm + 10.0 * truth.theta_rad.cos(),
                truth.y_cm + 10.0 * truth.theta_rad.sin(),
                truth.theta_rad,
            );
            let next_odom = Pose2::new(odom.x_cm + 10.0, odom.y_cm, odom.theta_rad);
            f.predict(odom, next_odom);
            truth = next_truth;
            odom = next_odom;
        }
        let scan = f.expected_scan(&laser(), truth);
        f.update(&laser(), &scan);
        let e = f.estimate();
        let mut all = f.particles().x_cm.to_vec();
        all.extend_from_slice(f.particles().weight);
        all.push(truth.x_cm);
        all.push(truth.y_cm);
        ((all, e), counts)
    })
}

/// The room with KLD-sampling within the hypotheses.
fn room_kld() -> (Arc<OccupancyGrid>, Params, Arc<RangeTable>) {
    let (grid, mut p, table) = room();
    p.filter.kld.enabled = true;
    p.filter.kld.min_particles = 300;
    p.filter.kld.max_particles = 2000;
    p.hypotheses.min_particles = 50;
    (grid, p, table)
}

#[test]
fn kld_within_hypotheses_localizes_and_shrinks_to_about_min_particles() {
    let (grid, p, table) = room_kld();
    let ((all, e), counts) = run_with(&p, grid, table, 3, 2);
    assert_near_the_truth(&all, &e);
    let k = &p.filter.kld;
    assert!(
        counts
            .iter()
            .all(|&n| (k.min_particles..=k.max_particles).contains(&n)),
        "{counts:?}"
    );
    // Converged on one hypothesis of a few bins: about kld.min_particles.
    let last = *counts.last().unwrap();
    assert!(last < 2 * k.min_particles, "{counts:?}");
    assert_eq!(f_hypotheses_after(&p), 1);
}

/// Hypotheses left after [`run_with`]'s run (seed 3).
fn f_hypotheses_after(p: &Params) -> usize {
    let (grid, _, table) = room();
    let mut f = ParticleFilter::new(p, grid, table, 3).unwrap();
    let truth = Pose2::new(250.0, 450.0, 0.3);
    let scan = f.expected_scan(&laser(), truth);
    f.update(&laser(), &scan);
    for k in 1..=10 {
        let (a, b) = (
            Pose2::new(10.0 * (k - 1) as f64, 0.0, 0.0),
            Pose2::new(10.0 * k as f64, 0.0, 0.0),
        );
        f.predict(a, b);
        let t = Pose2::new(
            truth.x_cm + 10.0 * k as f64 * truth.theta_rad.cos(),
            truth.y_cm + 10.0 * k as f64 * truth.theta_rad.sin(),
            truth.theta_rad,
        );
        let scan = f.expected_scan(&laser(), t);
        f.update(&laser(), &scan);
    }
    f.hypothesis_count()
}

#[test]
fn kld_within_a_hypothesis_draws_more_for_a_spread_set() {
    let (grid, p, table) = room_kld();
    let k = p.filter.kld.clone();
    let mut f = ParticleFilter::new(&p, grid, table, 2).unwrap();
    let mean = Pose2::new(600.0, 300.0, 0.0);
    let count = |f: &mut ParticleFilter, sd_cm: f64, sd_rad: f64| {
        let cov = [
            [sd_cm * sd_cm, 0.0, 0.0],
            [0.0, sd_cm * sd_cm, 0.0],
            [0.0, 0.0, sd_rad * sd_rad],
        ];
        f.init_gaussian(mean, cov);
        f.resample_now();
        assert_eq!(f.hypothesis_count(), 1);
        f.len()
    };
    // 1 cm: one bin; 2 m and 1 rad: hundreds of bins, the cap.
    assert_eq!(count(&mut f, 1.0, 0.001), k.min_particles);
    assert_eq!(count(&mut f, 200.0, 1.0), k.max_particles);
    let mid = count(&mut f, 40.0, 0.1);
    assert!(k.min_particles < mid && mid < k.max_particles, "{mid}");
}

#[test]
fn kld_within_hypotheses_does_not_depend_on_the_thread_count() {
    let (grid, p, table) = room_kld();
    let a = run_with(&p, grid.clone(), table.clone(), 7, 1);
    let b = run_with(&p, grid, table, 7, 2);
    assert_eq!(a, b);
}

#[test]
fn kld_shares_keep_the_total_within_the_bounds() {
    let mut p = Params::default();
    p.filter.kld.min_particles = 2000;
    p.filter.kld.max_particles = 10_000;
    p.hypotheses.min_particles = 200;
    let sums = |p: &Params, k: usize| {
        (0..k)
            .map(|j| resampling::shares(p, true, k, j))
            .fold((0, 0), |(f, c), (a, b)| (f + a, c + b))
    };
    // One hypothesis: the single cloud's bounds.
    assert_eq!(resampling::shares(&p, true, 1, 0), (2000, 10_000));
    // 16: the floor is raised to hypotheses.min_particles (2000 / 16 = 125).
    assert_eq!(sums(&p, 16), (16 * 200, 10_000));
    // 3: equal shares of both bounds, the remainder to the first ones.
    assert_eq!(resampling::shares(&p, true, 3, 0), (667, 3334));
    assert_eq!(sums(&p, 3), (2000, 10_000));
    // More hypotheses than the cap allows at the floor: floor = cap.
    p.hypotheses.min_particles = 5000;
    assert_eq!(sums(&p, 4), (10_000, 10_000));
    // A fixed count: equal shares of filter.particles.
    assert_eq!(resampling::shares(&p, false, 3, 2), (3333, 3333));
}

proptest::proptest! {
    #[test]
    fn kld_shares_are_within_the_bounds(
        k in 1usize..64,
        min in 1usize..5000,
        extra in 0usize..20_000,
        floor in 0usize..2000,
    ) {
        let mut p = Params::default();
        p.filter.kld.min_particles = min;
        p.filter.kld.max_particles = min + extra;
        p.hypotheses.min_particles = floor;
        let (mut lo, mut hi) = (0, 0);
        for j in 0..k {
            let (f, c) = resampling::shares(&p, true, k, j);
            proptest::prop_assert!(1 <= c && f <= c);
            lo += f;
            hi += c;
        }
        if k <= min + extra {
            proptest::prop_assert!(hi <= min + extra, "caps {hi}");
        }
        proptest::prop_assert!(lo >= min.min(hi), "floors {lo}");
    }
}

#[test]
fn localizes_globally_in_a_room_from_perfect_scans() {
    let (all, e) = run(3, 2);
    assert_near_the_truth(&all, &e);
}

/// The estimate is within 20 cm of the truth [`run_with`] appends to `all`.
fn assert_near_the_truth(all: &[f64], e: &Estimate) {
    let (tx, ty) = (all[all.len() - 2], all[all.len() - 1]);
    let d = (e.mean.x_cm - tx).hypot(e.mean.y_cm - ty);
    assert!(
        d < 20.0,
        "estimate {:?} is {d:.1} cm from the truth ({tx}, {ty})",
        e.mean
    );
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let (a, ea) = run(7, 1);
    let (b, eb) = run(7, 2);
    assert_eq!(a, b);
    assert_eq!(ea, eb);
}

#[test]
fn weights_sum_to_one_and_hypotheses_cover_the_set() {
    let (grid, p, table) = room();
    let mut f = ParticleFilter::new(&p, grid, table, 1).unwrap();
    assert!(f.is_empty());
    let scan = f.expected_scan(&laser(), Pose2::new(900.0, 300.0, 2.0));
    let r = f.update(&laser(), &scan);
    assert!(r.resampled && !r.skipped);
    assert_eq!(f.len(), p.filter.particles);
    let total: usize = f.hypotheses().iter().map(|h| h.len).sum();
    assert_eq!(total, f.len());
    let s: f64 = f.particles().weight.iter().sum();
    assert!((s - 1.0).abs() < 1e-9, "{s}");
    // No motion since: the next scan is skipped.
    assert!(f.update(&laser(), &scan).skipped);
}

#[test]
fn bad_hypothesis_parameters_name_the_key() {
    let mut p = Params::default();
    p.hypotheses.evidence_exponent = 1.5;
    assert_eq!(
        p.validate().unwrap_err().key,
        "hypotheses.evidence_exponent"
    );
    let mut p = Params::default();
    p.hypotheses.max = 0;
    assert_eq!(p.validate().unwrap_err().key, "hypotheses.max");
    let mut p = Params::default();
    p.sensor.range_bias_cm = -1.0;
    assert_eq!(p.validate().unwrap_err().key, "sensor.range_bias_cm");
}

#[test]
fn largest_exponent_meets_its_target() {
    let l: Vec<f64> = (0..1000).map(|i| -(i as f64) * 0.5).collect();
    let b = global::largest_exponent(&l, 100.0, 1.0);
    let w = global::tempered_weights(&l, b);
    let ess = effective_sample_size(&w);
    assert!((ess - 100.0).abs() < 2.0, "beta {b} ess {ess}");
    assert_eq!(global::largest_exponent(&[0.0; 10], 5.0, 1.0), 1.0);
}

#[test]
fn the_range_bias_is_the_same_as_shorter_readings() {
    let (grid, mut p, table) = room();
    let pose = Pose2::new(500.0, 300.0, 1.0);
    let f = ParticleFilter::new(&p, grid.clone(), table.clone(), 0).unwrap();
    let scan = f.expected_scan(&laser(), pose);
    p.sensor.range_bias_cm = 17.0;
    let mut biased = ScanLikelihood::new(&p.sensor);
    biased.prepare(&table, &laser(), &scan);
    p.sensor.range_bias_cm = 0.0;
    let mut plain = ScanLikelihood::new(&p.sensor);
    let max = p.sensor.max_range_cm as f32;
    let shorter: Vec<f32> = scan
        .iter()
        .map(|&z| if z < max { (z - 17.0).max(0.0) } else { z })
        .collect();
    plain.prepare(&table, &laser(), &shorter);
    for (x, y, t) in [
        (500.0, 300.0, 1.0),
        (480.0, 310.0, 0.9),
        (900.0, 200.0, -2.0),
    ] {
        let (a, b) = (
            biased.log_likelihood(&table, x, y, t),
            plain.log_likelihood(&table, x, y, t),
        );
        assert_eq!(a, b);
        assert_eq!(
            biased.reference(&table, Pose2::new(x, y, t)),
            plain.reference(&table, Pose2::new(x, y, t))
        );
    }
}

/// One hypothesis of 10 particles at the origin, and a search's two clusters of 5 particles,
/// 10 m and 20 m from it.
fn incumbent_and_two_clusters() -> (
    Tracking,
    crate::particles::Cloud,
    Particles,
    [Hypothesis; 2],
) {
    let mut t = Tracking::new(&Params::default());
    let mut cloud = crate::particles::Cloud::with_len(10);
    t.cover(&mut cloud, 10, 16);
    let mut found = Particles::with_len(10);
    for i in 0..10 {
        found.x_cm[i] = if i < 5 { 1000.0 } else { 2000.0 };
    }
    let found_hyps = [0, 5].map(|start| Hypothesis {
        start,
        len: 5,
        log_weight: 0.5f64.ln(),
    });
    (t, cloud, found, found_hyps)
}

/// The recover step's gate: a search's cluster that is not admitted does
/// not join; one that is joins unless a hypothesis tracks it already.
#[test]
fn only_admitted_search_clusters_join() {
    let (mut t, mut cloud, found, found_hyps) = incumbent_and_two_clusters();
    let hp = HypothesisParams::default();
    let mut probation = Vec::new();
    let mut spawn = |t: &mut Tracking, cloud: &mut crate::particles::Cloud, admitted: &[bool]| {
        t.spawn(
            cloud,
            (&found, &found_hyps, admitted, &[0.0, 0.0]),
            55.0,
            &hp,
            (&mut probation, 2),
        )
    };
    assert_eq!(spawn(&mut t, &mut cloud, &[false, true]), (10..15, 1));
    assert_eq!(t.hypotheses().len(), 2);
    assert_eq!(cloud.particles.x_cm[10], 2000.0, "the admitted cluster");
    assert_eq!(spawn(&mut t, &mut cloud, &[false, false]), (15..15, 0));
    let mut t = Tracking::new(&Params::default());
    let mut cloud = crate::particles::Cloud::with_len(10);
    t.cover(&mut cloud, 10, 16);
    assert_eq!(spawn(&mut t, &mut cloud, &[true, true]), (10..20, 2));
}

/// `recovery.probation_vs_incumbent`: a newcomer that out-weighs the incumbent it was spawned
/// against passes its probation although another newcomer is the best; without it the
/// probation drops it when its scans run out.
#[test]
fn a_newcomer_ahead_of_the_incumbent_passes_probation_with_vs_incumbent() {
    for vs_incumbent in [false, true] {
        let (mut t, mut cloud, found, found_hyps) = incumbent_and_two_clusters();
        let hp = HypothesisParams::default();
        let mut probation = Vec::new();
        let admitted = [true, true];
        let spawned = t.spawn(
            &mut cloud,
            (&found, &found_hyps, &admitted, &[0.0, 0.0]),
            55.0,
            &hp,
            (&mut probation, 2),
        );
        assert_eq!(spawned, (10..20, 2));
        cloud.particles.weight.fill(0.05);
        // The newcomer at 10 m is the best; the one at 20 m is behind it, ahead of the incumbent.
        for (h, lw) in t.hyps.iter_mut().zip([-3.0, -0.1, -2.5]) {
            h.log_weight = lw;
        }
        let mut dropped = 0;
        for _ in 0..2 {
            t.keep_all();
            dropped += t.judge(&cloud, &mut probation, &hp, vs_incumbent);
        }
        assert_eq!(
            dropped,
            usize::from(!vs_incumbent),
            "vs_incumbent {vs_incumbent}"
        );
        assert!(probation.is_empty());
    }
}

/// The clusters by brute force: every particle compared with every centre.
fn clusters_reference(
    hp: &HypothesisParams,
    p: &Particles,
    cur: &[f64],
    max: usize,
) -> Vec<Vec<usize>> {
    let n = p.len();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| cur[b].total_cmp(&cur[a]).then(a.cmp(&b)));
    let mut label = vec![usize::MAX; n];
    let mut centres = 0;
    for &i in &order {
        if label[i] != usize::MAX || centres == max {
            continue;
        }
        for (j, l) in label.iter_mut().enumerate() {
            let near = (p.x_cm[j] - p.x_cm[i]).hypot(p.y_cm[j] - p.y_cm[i]) < hp.radius_cm
                && crate::pose::angle_diff(p.theta_rad[j], p.theta_rad[i]).abs() < hp.radius_rad;
            if *l == usize::MAX && near {
                *l = centres;
            }
        }
        centres += 1;
    }
    (0..centres)
        .map(|c| (0..n).filter(|&i| label[i] == c).collect())
        .collect()
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
    /// The bucketed greedy clustering of the global initialisation finds the
    /// brute-force clusters (poses on a small patch, so that the buckets
    /// matter, and some far away).
    #[test]
    fn bucketed_clusters_are_the_brute_force_ones(
        poses in proptest::collection::vec(
            (0.0f64..400.0, 0.0f64..300.0, -3.0f64..3.0, -50.0f64..0.0, proptest::bool::weighted(0.1)),
            1..300,
        ),
        radius_cm in 5.0f64..120.0,
        max in 1usize..40,
    ) {
        let mut p = Particles::with_len(poses.len());
        let mut cur = Vec::new();
        for (i, &(x, y, t, l, far)) in poses.iter().enumerate() {
            p.x_cm[i] = if far { x * 100.0 } else { x };
            p.y_cm[i] = y;
            p.theta_rad[i] = t;
            // Some equal scores, so that the index breaks ties.
            cur.push(l.round());
        }
        let hp = HypothesisParams { radius_cm, ..HypothesisParams::default() };
        for m in [max, usize::MAX] {
            proptest::prop_assert_eq!(
                global::clusters(&hp, &p, &cur, m),
                clusters_reference(&hp, &p, &cur, m)
            );
        }
    }
}

/// `hypotheses.init_within_places` and `init_coarse_keep` (the first scan's
/// annealing within places, its candidates scored coarse to fine): the room
/// is still localized, and the same for any thread count.
#[test]
fn the_first_scan_within_places_and_coarse_to_fine_localizes_for_any_thread_count() {
    let (grid, mut p, table) = room();
    p.hypotheses.init_within_places = true;
    p.hypotheses.init_coarse_keep = 0.2;
    let (a, ea) = run_with(&p, grid.clone(), table.clone(), 3, 1).0;
    let (b, eb) = run_with(&p, grid, table, 3, 2).0;
    assert_near_the_truth(&a, &ea);
    assert_eq!(a, b);
    assert_eq!(ea, eb);
}

proptest::proptest! {
    /// The posterior step takes a hypothesis's evidence and its resampling
    /// weights from one pass (`tempered_weights_with_evidence`): the evidence
    /// has the same bits as `tempered_evidence`, also for impossible
    /// particles (`-inf`) and an all-impossible hypothesis.
    #[test]
    fn one_pass_gives_the_evidence_and_the_weights_bit_for_bit(
        ll in proptest::collection::vec(
            proptest::prop_oneof![4 => -400.0..0.0f64, 1 => proptest::strategy::Just(f64::NEG_INFINITY)],
            0..80),
        e in 0.05..1.0f64,
    ) {
        let mut both = vec![0.0; ll.len()];
        let ev = tempered_weights_with_evidence(&ll, e, &mut both);
        proptest::prop_assert_eq!(ev.to_bits(), tempered_evidence(&ll, e).to_bits());
    }
}
