//! Tests of the composed filter on a hand-made 20 m x 12 m world.

use super::*;
use crate::estimate::estimate;
use crate::params::FilterParams;
use crate::pose::angle_diff;
use crate::sensor::ScanLikelihood;
use std::f64::consts::PI;
use std::sync::OnceLock;

/// The Wean laser: 180 beams, one degree apart, from -90 degrees.
fn laser() -> ScanGeometry {
    ScanGeometry::wean()
}

/// Outer walls, an L-shaped inner wall, asymmetric pillars, an unknown patch.
fn world() -> (Arc<OccupancyGrid>, Arc<RangeTable>) {
    static W: OnceLock<(Arc<OccupancyGrid>, Arc<RangeTable>)> = OnceLock::new();
    W.get_or_init(|| {
        let (w, h) = (200, 120);
        let mut occ = vec![0.0f32; w * h];
        let mut set = |x0: usize, x1: usize, y0: usize, y1: usize, v: f32| {
            for y in y0..y1 {
                for x in x0..x1 {
                    occ[y * w + x] = v;
                }
            }
        };
        set(0, w, 0, 2, 1.0);
        set(0, w, h - 2, h, 1.0);
        set(0, 2, 0, h, 1.0);
        set(w - 2, w, 0, h, 1.0);
        set(60, 63, 0, 70, 1.0); // L: vertical part
        set(60, 120, 67, 70, 1.0); // L: horizontal part
        set(150, 156, 30, 36, 1.0);
        set(30, 33, 90, 104, 1.0);
        set(170, 180, 90, 93, 0.8);
        set(100, 110, 20, 24, 0.3); // grey: neither free nor blocking
        set(180, 198, 2, 15, -1.0); // unknown corner
        let grid = Arc::new(OccupancyGrid::new(w, h, 10.0, occ).unwrap());
        let table = Arc::new(RangeTable::build(
            &grid,
            &RangeTableConfig::from_params(&Params::default()),
        ));
        (grid, table)
    })
    .clone()
}

/// One feature at a time: the single cloud (hypotheses are tested in
/// `hypotheses/tests.rs`), a fixed count and no recovery (the tests of KLD
/// and recovery switch them on).
fn params(particles: usize) -> Params {
    let mut filter = FilterParams {
        particles,
        ..Default::default()
    };
    filter.kld.enabled = false;
    filter.recovery.enabled = false;
    let mut p = Params {
        filter,
        // Exact synthetic scans: the report's sensor model, no Wean range bias.
        sensor: crate::params::SensorParams::report(),
        ..Default::default()
    };
    p.hypotheses.enabled = false;
    p
}

fn filter(particles: usize, seed: u64) -> ParticleFilter {
    let (g, t) = world();
    ParticleFilter::new(&params(particles), g, t, seed).unwrap()
}

/// A ground-truth trajectory through the free space of `world()`.
fn trajectory(steps: usize) -> Vec<Pose2> {
    // Along y = 300 from x = 700 to 1400 (right of the L wall, left of the
    // pillar), turning left by 90 degrees, then up towards y = 850.
    let mut out = Vec::new();
    let mut p = Pose2::new(700.0, 300.0, 0.0);
    for k in 0..steps {
        out.push(p);
        let (ds, dth) = if k < 28 {
            (25.0, 0.0)
        } else if k < 34 {
            (5.0, PI / 12.0)
        } else {
            (20.0, 0.0)
        };
        p = Pose2::new(
            p.x_cm + ds * p.theta_rad.cos(),
            p.y_cm + ds * p.theta_rad.sin(),
            p.theta_rad + dth,
        );
    }
    out
}

/// The map's scan at a pose with deterministic pseudo-noise of a few cm.
fn scan(pf: &ParticleFilter, pose: Pose2, k: usize) -> Vec<f32> {
    scan_of(pf, &laser(), pose, k)
}

/// [`scan`] for another laser.
fn scan_of(pf: &ParticleFilter, geometry: &ScanGeometry, pose: Pose2, k: usize) -> Vec<f32> {
    pf.expected_scan(geometry, pose)
        .iter()
        .enumerate()
        .map(|(i, &r)| r + (((i * 31 + k * 17) % 11) as f32 - 5.0))
        .collect()
}

fn bits(pf: &ParticleFilter) -> Vec<u64> {
    let v = pf.particles();
    [v.x_cm, v.y_cm, v.theta_rad, v.weight, v.log_weight]
        .iter()
        .flat_map(|s| s.iter().map(|x| x.to_bits()))
        .collect()
}

/// Runs `f` on a rayon pool of `threads` threads.
fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

#[test]
fn bit_identical_for_1_2_4_threads() {
    let truth = trajectory(12);
    let run = |threads: usize, fraction: f64| {
        on_threads(threads, || {
            let (g, t) = world();
            let mut p = params(3000);
            p.filter.resample_ess_fraction = fraction;
            let mut pf = ParticleFilter::new(&p, g, t, 99).unwrap();
            let mut reports = Vec::new();
            for k in 1..truth.len() {
                pf.predict(truth[k - 1], truth[k]);
                let s = scan(&pf, truth[k], k);
                reports.push(pf.update(&laser(), &s));
            }
            (bits(&pf), reports, pf.estimate())
        })
    };
    for fraction in [1.0, 0.5] {
        let one = run(1, fraction);
        assert!(one.1.iter().any(|r| r.resampled));
        assert_eq!(one, run(2, fraction), "2 threads, fraction {fraction}");
        assert_eq!(one, run(4, fraction), "4 threads, fraction {fraction}");
    }
    // A different seed gives different particles.
    let other = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(|| {
            let (g, t) = world();
            bits(&ParticleFilter::new(&params(3000), g, t, 100).unwrap())
        });
    assert_ne!(other, bits(&filter(3000, 99)));
}

#[test]
fn better_pose_scores_higher() {
    let pf = filter(10, 1);
    let truth = Pose2::new(1000.0, 400.0, 0.3);
    let z = scan(&pf, truth, 0);
    let table = pf.range_table().expect("the beam model's table");
    let mut s = ScanLikelihood::new(&pf.params().sensor);
    s.prepare(table, &laser(), &z);
    let score = |p: Pose2| s.log_likelihood(table, p.x_cm, p.y_cm, p.theta_rad);
    let best = score(truth);
    for off in [
        Pose2::new(1030.0, 400.0, 0.3),
        Pose2::new(1000.0, 360.0, 0.3),
        Pose2::new(1000.0, 400.0, 0.4),
        Pose2::new(1000.0, 400.0, 0.3 + PI),
        Pose2::new(1500.0, 900.0, 0.3),
    ] {
        assert!(best > score(off) + 1.0, "{off:?}: {} vs {best}", score(off));
    }
    // In the filter: particles at the true pose end up with more weight.
    let mut pf = filter(200, 1);
    let mut p = params(200);
    p.filter.resample_ess_fraction = 0.0;
    pf.params = p;
    let xs: Vec<f64> = (0..200)
        .map(|i| if i % 2 == 0 { 1000.0 } else { 1040.0 })
        .collect();
    pf.set_poses(&xs, &[400.0; 200], &[0.3; 200]).unwrap();
    let r = pf.update(&laser(), &z);
    assert!(!r.resampled && !r.skipped);
    let v = pf.particles();
    assert!(
        v.weight[0] > 100.0 * v.weight[1],
        "{} vs {}",
        v.weight[0],
        v.weight[1]
    );
    assert!((v.weight.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    assert!((100.0..102.0).contains(&r.ess), "{}", r.ess);
}

#[test]
fn particles_in_walls_or_off_the_map_get_very_low_weight() {
    let mut pf = filter(4, 1);
    let z = scan(&pf, Pose2::new(400.0, 500.0, 0.0), 0);
    // Free; inside the L wall; off the map; in the unknown corner.
    pf.set_poses(
        &[375.0, 615.0, -500.0, 1900.0],
        &[500.0, 300.0, 50.0, 60.0],
        &[0.0; 4],
    )
    .unwrap();
    pf.params.filter.resample_ess_fraction = 0.0;
    pf.update(&laser(), &z);
    let v = pf.particles();
    assert!(v.weight[0] > 0.999999, "{:?}", v.weight);
    for i in 1..4 {
        assert!(
            v.log_weight[i] < v.log_weight[0] - 300.0,
            "{i}: {:?}",
            v.log_weight
        );
        assert!(v.weight[i].is_finite());
    }
}

#[test]
fn tracks_from_a_known_start() {
    let truth = trajectory(60);
    let mut pf = filter(2000, 5);
    pf.init_gaussian(
        truth[0],
        [[400.0, 0.0, 0.0], [0.0, 400.0, 0.0], [0.0, 0.0, 0.01]],
    );
    let mut worst: f64 = 0.0;
    for k in 1..truth.len() {
        pf.predict(truth[k - 1], truth[k]);
        let s = scan(&pf, truth[k], k);
        pf.update(&laser(), &s);
        let e = pf.estimate();
        let err = (e.mean.x_cm - truth[k].x_cm).hypot(e.mean.y_cm - truth[k].y_cm);
        if k > 5 {
            worst = worst.max(err);
            assert!(
                angle_diff(e.mean.theta_rad, truth[k].theta_rad).abs() < 0.1,
                "step {k}: {e:?}"
            );
        }
    }
    assert!(worst < 25.0, "worst position error {worst} cm");
}

#[test]
fn localizes_globally_in_an_asymmetric_room() {
    let truth = trajectory(40);
    let mut pf = filter(20_000, 2);
    for k in 1..truth.len() {
        pf.predict(truth[k - 1], truth[k]);
        let s = scan(&pf, truth[k], k);
        pf.update(&laser(), &s);
    }
    let e = pf.estimate();
    let last = truth[truth.len() - 1];
    let err = (e.mean.x_cm - last.x_cm).hypot(e.mean.y_cm - last.y_cm);
    assert!(err < 30.0, "error {err} cm, estimate {e:?}");
    assert!(pf.beam_agreement(&laser(), e.mean, &scan(&pf, last, 0), 20.0) > 0.9);
}

#[test]
fn localizes_globally_and_tracks_with_half_degree_lasers() {
    // 361 beams from -90 to +90 degrees and 360 over a full turn: beams that
    // fall between the range table's 1-degree heading bins (see the README's "Replaying
    // through the filter"; measured in docs/measurements.md).
    for (geometry, seed) in [
        (ScanGeometry::from_start_end(361, -PI / 2.0, PI / 2.0), 2),
        (ScanGeometry::new(360, -PI, PI / 180.0), 3),
    ] {
        let truth = trajectory(40);
        let mut pf = filter(20_000, seed);
        for k in 1..truth.len() {
            pf.predict(truth[k - 1], truth[k]);
            let s = scan_of(&pf, &geometry, truth[k], k);
            assert_eq!(s.len(), geometry.beams);
            assert!(!pf.update(&geometry, &s).skipped);
        }
        let e = pf.estimate();
        let last = truth[truth.len() - 1];
        let err = (e.mean.x_cm - last.x_cm).hypot(e.mean.y_cm - last.y_cm);
        assert!(err < 30.0, "{geometry:?}: error {err} cm, estimate {e:?}");
        assert!(angle_diff(e.mean.theta_rad, last.theta_rad).abs() < 0.05);
        let agreement =
            pf.beam_agreement(&geometry, e.mean, &scan_of(&pf, &geometry, last, 0), 20.0);
        assert!(agreement > 0.9, "{agreement}");
    }
}

#[test]
fn a_known_start_with_hypotheses_is_one_hypothesis() {
    let (g, t) = world();
    let mut p = params(1000);
    p.hypotheses.enabled = true;
    let mut pf = ParticleFilter::new(&p, g, t, 6).unwrap();
    assert!(
        pf.is_empty() && pf.hypotheses().is_empty(),
        "waits for a scan"
    );
    let truth = trajectory(20);
    pf.init_gaussian(
        truth[0],
        [[400.0, 0.0, 0.0], [0.0, 400.0, 0.0], [0.0, 0.0, 0.01]],
    );
    assert_eq!(pf.len(), 1000);
    assert_eq!(pf.hypothesis_count(), 1);
    for k in 1..truth.len() {
        pf.predict(truth[k - 1], truth[k]);
        let s = scan(&pf, truth[k], k);
        assert!(pf.update(&laser(), &s).resampled);
    }
    let e = pf.estimate();
    let last = truth[truth.len() - 1];
    assert!(
        (e.mean.x_cm - last.x_cm).hypot(e.mean.y_cm - last.y_cm) < 25.0,
        "{e:?}"
    );
    assert_eq!(pf.len(), 1000);
    pf.resample_now();
    assert!((pf.particles().weight.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    // Back to global localization: the next scan initialises the hypotheses.
    pf.init_uniform_free();
    assert!(pf.is_empty() && pf.hypothesis_count() == 0);
    assert!(!pf.update(&laser(), &scan(&pf, last, 0)).skipped);
    assert_eq!(pf.len(), 1000);
    assert!(pf.hypothesis_count() >= 1);
}

#[test]
fn stationary_scans_are_skipped() {
    let mut pf = filter(500, 3);
    let z = scan(&pf, Pose2::new(400.0, 500.0, 0.0), 0);
    assert!(
        !pf.update(&laser(), &z).skipped,
        "first scan after init is used"
    );
    let before = bits(&pf);
    let r = pf.update(&laser(), &z);
    assert!(r.skipped && !r.resampled);
    assert_eq!(bits(&pf), before);
    pf.predict(Pose2::new(0.0, 0.0, 0.0), Pose2::new(0.0, 0.0, 0.0));
    assert!(pf.update(&laser(), &z).skipped, "no motion");
    pf.predict(Pose2::new(0.0, 0.0, 0.0), Pose2::new(1.0, 0.0, 0.0));
    let used = pf.update(&laser(), &z);
    assert!(!used.skipped && used.log_w_slow.is_finite() && used.log_w_fast.is_finite());
    let r = pf.update(&laser(), &z);
    assert!(r.skipped);
    assert_eq!(
        (r.log_w_slow.to_bits(), r.log_w_fast.to_bits()),
        (used.log_w_slow.to_bits(), used.log_w_fast.to_bits()),
        "a skipped update reports the last used scan's averages"
    );
    pf.init_uniform_free();
    assert!(
        !pf.update(&laser(), &z).skipped,
        "fresh particles take the next scan"
    );
    assert!(pf.update(&laser(), &[f32::NAN; 180]).skipped || pf.update(&laser(), &[]).skipped);
}

#[test]
fn constructor_errors_name_the_key() {
    let (g, t) = world();
    let mut p = params(10);
    p.map.heading_bins = 720;
    assert_eq!(
        ParticleFilter::new(&p, g.clone(), t.clone(), 1)
            .unwrap_err()
            .key,
        "range_table"
    );
    p = params(10);
    p.sensor.sigma_hit_cm = f64::NAN;
    assert_eq!(
        ParticleFilter::new(&p, g, t, 1).unwrap_err().key,
        "sensor.sigma_hit_cm"
    );
    let full = Arc::new(OccupancyGrid::new(4, 4, 10.0, vec![1.0; 16]).unwrap());
    let ft = Arc::new(RangeTable::build(
        &full,
        &RangeTableConfig::from_params(&params(10)),
    ));
    assert_eq!(
        ParticleFilter::new(&params(10), full, ft, 1)
            .unwrap_err()
            .key,
        "map.free_threshold"
    );
}

#[test]
fn uniform_init_is_in_free_space_and_resample_keeps_count() {
    let mut pf = filter(5000, 8);
    let (g, _) = world();
    let v = pf.particles();
    assert!((0..v.len()).all(|i| g.is_free(v.x_cm[i], v.y_cm[i], 0.2)));
    pf.resample_now();
    assert_eq!(pf.len(), 5000);
    assert!((pf.estimate().ess - 5000.0).abs() < 1e-6);
}

#[test]
fn expected_scan_and_agreement() {
    let pf = filter(10, 1);
    // Robot at (300, 300) facing +x: laser at (325, 300); beam 90 points ahead
    // to the L wall at x = 600, beam 0 to the right (-y) to the wall at y = 20.
    let s = pf.expected_scan(&laser(), Pose2::new(300.0, 300.0, 0.0));
    assert_eq!(s.len(), 180);
    assert!((s[90] - 275.0).abs() < 1e-3, "{}", s[90]);
    assert!((s[0] - 280.0).abs() < 1e-3, "{}", s[0]);
    assert_eq!(
        pf.beam_agreement(&laser(), Pose2::new(300.0, 300.0, 0.0), &s, 0.5),
        1.0
    );
    let shifted: Vec<f32> = s.iter().map(|r| r + 30.0).collect();
    assert_eq!(
        pf.beam_agreement(&laser(), Pose2::new(300.0, 300.0, 0.0), &shifted, 20.0),
        0.0
    );
    assert_eq!(
        pf.beam_agreement(&laser(), Pose2::new(300.0, 300.0, 0.0), &[], 20.0),
        0.0
    );
}

#[test]
fn expected_scan_and_agreement_together_are_the_two_apart() {
    let pf = filter(10, 1);
    let detached = pf.expected_scans();
    let s = pf.expected_scan(&laser(), Pose2::new(300.0, 300.0, 0.0));
    // Readings near, at and beyond the tolerance, unusable ones, a short scan.
    let mut readings: Vec<f32> = s
        .iter()
        .enumerate()
        .map(|(i, r)| r + [0.0, 19.9, 20.0, 25.0, -40.0][i % 5])
        .collect();
    readings[4] = f32::NAN;
    readings[6] = -1.0;
    readings[8] = 1e9;
    for pose in [
        Pose2::new(300.0, 300.0, 0.0),
        Pose2::new(250.0, 180.0, 2.5),
        Pose2::new(-50.0, 300.0, 1.0),
    ] {
        for r in [&readings[..], &readings[..77], &[]] {
            for tol in [0.5, 20.0, 30.0] {
                let (e, a) = detached.expected_scan_and_agreement(&laser(), pose, r, tol);
                assert_eq!(e, pf.expected_scan(&laser(), pose));
                let apart = pf.beam_agreement(&laser(), pose, r, tol);
                assert_eq!(a.to_bits(), apart.to_bits(), "{pose:?} {} {tol}", r.len());
            }
        }
    }
}

#[test]
fn non_finite_odometry_is_ignored() {
    let mut pf = filter(300, 4);
    let before = bits(&pf);
    pf.predict(Pose2::new(0.0, 0.0, 0.0), Pose2::new(f64::NAN, 0.0, 0.0));
    pf.predict(
        Pose2::new(0.0, 0.0, 0.0),
        Pose2::new(0.0, f64::INFINITY, 0.0),
    );
    pf.predict(Pose2::new(0.0, 0.0, f64::NAN), Pose2::new(1.0, 0.0, 0.0));
    assert_eq!(bits(&pf), before);
    pf.init_gaussian(
        Pose2::new(f64::NAN, 0.0, 0.0),
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.1]],
    );
    assert_eq!(bits(&pf), before);
    let e = pf
        .try_init_gaussian(Pose2::new(0.0, f64::INFINITY, 0.0), [[0.0; 3]; 3])
        .unwrap_err();
    assert_eq!(e.key, "init.mean");
    let z = scan(&pf, Pose2::new(1000.0, 400.0, 0.0), 0);
    let r = pf.update(&laser(), &z);
    assert!(r.ess.is_finite() && r.mean_log_likelihood.is_finite());
}

#[test]
fn a_large_initial_set_is_reduced_after_the_first_used_scan() {
    let mut p = params(500);
    p.filter.initial_particles = 20_000;
    p.filter.initial_updates = 2;
    let (g, t) = world();
    let mut pf = ParticleFilter::new(&p, g, t, 4).unwrap();
    assert_eq!(pf.len(), 20_000);
    let truth = trajectory(3);
    assert!(pf.update(&laser(), &scan(&pf, truth[0], 0)).resampled);
    assert_eq!(pf.len(), 20_000, "kept for initial_updates = 2 scans");
    pf.predict(truth[0], truth[1]);
    assert!(pf.update(&laser(), &scan(&pf, truth[1], 1)).resampled);
    assert_eq!(pf.len(), 500);
    assert!((pf.particles().weight.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    // From a pose, and after a reduction, the set has filter.particles.
    pf.init_uniform_free();
    assert_eq!(pf.len(), 20_000);
    pf.init_gaussian(
        truth[0],
        [[100.0, 0.0, 0.0], [0.0, 100.0, 0.0], [0.0, 0.0, 0.01]],
    );
    assert_eq!(pf.len(), 500);
    // Smaller than filter.particles: no large set.
    p.filter.initial_particles = 0;
    let (g, t) = world();
    assert_eq!(ParticleFilter::new(&p, g, t, 4).unwrap().len(), 500);
}

#[test]
fn roughening_spreads_copies_by_the_given_deviation() {
    let spread = |xy_cm: f64, th_rad: f64| {
        let mut p = params(4000);
        p.filter.initial_particles = 0;
        p.filter.roughen_xy_cm = xy_cm;
        p.filter.roughen_theta_rad = th_rad;
        let (g, t) = world();
        let mut pf = ParticleFilter::new(&p, g, t, 2).unwrap();
        pf.set_poses(&[1000.0; 4000], &[400.0; 4000], &[0.3; 4000])
            .unwrap();
        pf.resample_now();
        let v = pf.particles();
        let sd =
            |a: &[f64], m: f64| (a.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 4000.0).sqrt();
        (sd(v.x_cm, 1000.0), sd(v.y_cm, 400.0), sd(v.theta_rad, 0.3))
    };
    assert_eq!(spread(0.0, 0.0), (0.0, 0.0, 0.0));
    let (sx, sy, st) = spread(2.0, 0.01);
    assert!(
        (sx - 2.0).abs() < 0.1 && (sy - 2.0).abs() < 0.1,
        "{sx} {sy}"
    );
    assert!((st - 0.01).abs() < 0.0005, "{st}");
}

#[test]
fn the_single_cloud_and_the_hypotheses_model_the_eroded_map() {
    let (grid, _) = world();
    let mut p = Params::default();
    p.hypotheses.enabled = false;
    p.filter.particles = 500;
    p.filter.initial_particles = 0;
    p.hypotheses.init_candidates = 5_000;
    p.map.erode_cm = 10.0;
    let table = Arc::new(RangeTable::build(&grid, &RangeTableConfig::from_params(&p)));
    let thin = grid.eroded(10.0, p.map.obstacle_threshold, p.map.free_threshold);
    // The pillar at x 150..156 loses a cell on each side: from (1400, 330)
    // looking east the wall is 10 cm further away.
    let pose = Pose2::new(1400.0 - p.sensor.laser_offset_cm, 330.0, 0.0);
    let pf = ParticleFilter::new(&p, grid.clone(), table.clone(), 1).unwrap();
    assert_eq!(**pf.grid(), thin);
    let east = pf.expected_scan(&laser(), pose)[90];
    assert!((east - 110.0).abs() < 1.0, "{east}");
    p.hypotheses.enabled = true;
    let hf = ParticleFilter::new(&p, grid.clone(), table, 1).unwrap();
    assert_eq!(**hf.grid(), thin);
    assert_eq!(
        hf.expected_scan(&laser(), pose),
        pf.expected_scan(&laser(), pose)
    );
    p.hypotheses.enabled = false;
    // A table built without the erosion is refused.
    let stale = Arc::new(RangeTable::build(
        &grid,
        &RangeTableConfig::from_params(&Params::default()),
    ));
    let e = ParticleFilter::new(&p, grid, stale, 1).unwrap_err();
    assert_eq!(e.key, "range_table");
}

/// [`params`] with KLD-sampling on (no large initial set).
fn kld_params(particles: usize) -> Params {
    let mut p = params(particles);
    p.filter.initial_particles = 0;
    p.filter.kld.enabled = true;
    p.filter.kld.min_particles = 300;
    p.filter.kld.max_particles = 15_000;
    p
}

#[test]
fn kld_sampling_shrinks_a_converged_cloud_and_keeps_a_uniform_one_large() {
    let (g, t) = world();
    let p = kld_params(15_000);
    let mut pf = ParticleFilter::new(&p, g, t, 3).unwrap();
    assert_eq!(pf.len(), 15_000);
    // Uniform over the whole world (thousands of bins): the bound exceeds the cap.
    pf.resample_now();
    assert_eq!(pf.len(), 15_000, "uniform cloud");
    // Converged: every particle at one pose; roughening keeps it in a bin or few.
    pf.set_poses(&[1000.0; 15_000], &[400.0; 15_000], &[0.3; 15_000])
        .unwrap();
    pf.resample_now();
    assert_eq!(pf.len(), 300, "converged cloud: min_particles");
    assert!((pf.particles().weight.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    // Tracking on from there: the count adapts and stays small.
    let truth = trajectory(20);
    pf.init_gaussian(
        truth[0],
        [[400.0, 0.0, 0.0], [0.0, 400.0, 0.0], [0.0, 0.0, 0.01]],
    );
    for k in 1..truth.len() {
        pf.predict(truth[k - 1], truth[k]);
        let s = scan(&pf, truth[k], k);
        pf.update(&laser(), &s);
    }
    assert!(pf.len() < 2_000, "{} particles on a tracked pose", pf.len());
    let e = pf.estimate();
    let last = truth[truth.len() - 1];
    assert!(
        (e.mean.x_cm - last.x_cm).hypot(e.mean.y_cm - last.y_cm) < 25.0,
        "{e:?}"
    );
}

#[test]
fn kld_sampling_is_bit_identical_for_1_and_2_threads() {
    let truth = trajectory(15);
    let run = |threads: usize| {
        on_threads(threads, || {
            let (g, t) = world();
            let mut pf = ParticleFilter::new(&kld_params(15_000), g, t, 8).unwrap();
            let mut counts = Vec::new();
            for k in 1..truth.len() {
                pf.predict(truth[k - 1], truth[k]);
                let s = scan(&pf, truth[k], k);
                pf.update(&laser(), &s);
                counts.push(pf.len());
            }
            (bits(&pf), counts, pf.estimate())
        })
    };
    let (a, ca, ea) = run(1);
    let (b, cb, eb) = run(2);
    assert_eq!(ca, cb);
    assert!(ca.iter().any(|&n| n < 15_000), "the count adapts: {ca:?}");
    assert_eq!(a, b);
    assert_eq!(ea, eb);
}

/// Recovery on the synthetic world with Table 8.3's trigger (any dip of
/// `w_fast` below `w_slow`, nav2's `alpha_fast` 0.1) and 2000 candidates: the
/// world's broad default sensor model drops less than the default
/// `trigger_nats` (0.8 nats per beam, set for the Wean map) after a kidnap.
/// The defaults are held by the simulator's kidnap test (`tests/tests/simulate.rs`).
fn recovery_params(particles: usize, enabled: bool) -> Params {
    let mut p = params(particles);
    let r = &mut p.filter.recovery;
    r.enabled = enabled;
    r.trigger_nats = 0.0;
    r.alpha_fast = 0.1;
    r.candidates = 2000;
    p
}

/// Tracks `trajectory()` from its known start for 15 steps, then the robot is
/// carried to the other side of the L wall and driven left along y = 900 (the
/// odometry does not see the jump). Returns, per step after the jump, the
/// position error (cm) and the particles injected, plus the final particles.
fn kidnapped_run(p: &Params, seed: u64) -> (Vec<(f64, usize)>, Vec<u64>) {
    let (g, t) = world();
    let mut pf = ParticleFilter::new(p, g, t, seed).unwrap();
    let a = trajectory(15);
    pf.init_gaussian(
        a[0],
        [[400.0, 0.0, 0.0], [0.0, 400.0, 0.0], [0.0, 0.0, 0.01]],
    );
    for k in 1..a.len() {
        pf.predict(a[k - 1], a[k]);
        pf.update(&laser(), &scan(&pf, a[k], k));
    }
    let b: Vec<Pose2> = (0..30)
        .map(|k| Pose2::new(1300.0 - 25.0 * k as f64, 900.0, PI))
        .collect();
    let mut out = Vec::new();
    for k in 1..b.len() {
        pf.predict(b[k - 1], b[k]);
        let r = pf.update(&laser(), &scan(&pf, b[k], 100 + k));
        let e = pf.estimate().mean;
        out.push(((e.x_cm - b[k].x_cm).hypot(e.y_cm - b[k].y_cm), r.injected));
    }
    (out, bits(&pf))
}

/// `with` re-converges after the kidnap (something injected, the last 10
/// steps within 30 cm), `without` injects nothing and stays lost.
fn assert_recovers(with: &Params, without: &Params) {
    let (with, _) = kidnapped_run(with, 3);
    let (without, _) = kidnapped_run(without, 3);
    assert!(with.iter().any(|&(_, n)| n > 0), "{with:?}");
    assert!(
        with[with.len() - 10..].iter().all(|&(e, _)| e < 30.0),
        "with recovery: {with:?}"
    );
    assert!(without.iter().all(|&(_, n)| n == 0));
    assert!(
        without[without.len() - 1].0 > 100.0,
        "without recovery: {without:?}"
    );
}

#[test]
fn recovery_finds_a_kidnapped_robot_and_without_it_the_filter_stays_lost() {
    assert_recovers(&recovery_params(2000, true), &recovery_params(2000, false));
}

#[test]
fn recovery_is_bit_identical_for_1_and_2_threads() {
    let p = recovery_params(2000, true);
    let a = on_threads(1, || kidnapped_run(&p, 4));
    let b = on_threads(2, || kidnapped_run(&p, 4));
    assert!(a.0.iter().any(|&(_, n)| n > 0));
    assert_eq!(a, b);
}

#[test]
fn a_filter_that_is_where_it_thinks_injects_little_and_is_not_moved() {
    let truth = trajectory(60);
    let (g, t) = world();
    let mut pf = ParticleFilter::new(&recovery_params(2000, true), g, t, 5).unwrap();
    pf.init_gaussian(
        truth[0],
        [[400.0, 0.0, 0.0], [0.0, 400.0, 0.0], [0.0, 0.0, 0.01]],
    );
    let mut worst: f64 = 0.0;
    for k in 1..truth.len() {
        pf.predict(truth[k - 1], truth[k]);
        pf.update(&laser(), &scan(&pf, truth[k], k));
        let e = pf.estimate().mean;
        if k > 5 {
            worst = worst.max((e.x_cm - truth[k].x_cm).hypot(e.y_cm - truth[k].y_cm));
        }
    }
    assert!(worst < 25.0, "worst position error {worst} cm");
}

fn hypothesis_recovery_params(enabled: bool) -> Params {
    let mut p = recovery_params(2000, enabled);
    p.hypotheses.enabled = true;
    p.hypotheses.init_candidates = 20_000;
    // The synthetic world's default sensor model is broad: a right newcomer
    // gains less per scan than on the Wean map, so give it longer.
    p.filter.recovery.entry_nats = 20.0;
    p.filter.recovery.probation_updates = 10;
    p
}

/// With hypotheses the recover step spawns hypotheses from a global search
/// (`hypotheses/spawn.rs`); a newcomer that out-explains the lost incumbent
/// within its probation becomes the estimate.
#[test]
fn recovery_with_hypotheses_spawns_the_kidnapped_robot_back() {
    assert_recovers(
        &hypothesis_recovery_params(true),
        &hypothesis_recovery_params(false),
    );
}

#[test]
fn hypothesis_recovery_is_bit_identical_for_1_and_2_threads() {
    let p = hypothesis_recovery_params(true);
    let a = on_threads(1, || kidnapped_run(&p, 4));
    let b = on_threads(2, || kidnapped_run(&p, 4));
    assert!(a.0.iter().any(|&(_, n)| n > 0));
    assert_eq!(a, b);
}

#[test]
fn an_entry_penalty_the_pruning_would_remove_is_refused() {
    let (g, t) = world();
    let mut p = hypothesis_recovery_params(true);
    p.filter.recovery.entry_nats = p.hypotheses.prune_nats;
    assert_eq!(
        ParticleFilter::new(&p, g, t, 1).unwrap_err().key,
        "filter.recovery.entry_nats"
    );
}

fn lf_params(particles: usize) -> Params {
    let mut p = params(particles);
    p.sensor.model = crate::sensor::SensorModelKind::LikelihoodField;
    p
}

/// A likelihood-field filter: no range table at all.
fn lf_filter(particles: usize, seed: u64) -> ParticleFilter {
    let (g, _) = world();
    ParticleFilter::with_table(&lf_params(particles), g, None, seed).unwrap()
}

#[test]
fn the_likelihood_field_weighs_without_a_range_table() {
    let pf = lf_filter(100, 1);
    assert_eq!(pf.sensor_model(), "likelihood_field");
    assert!(pf.range_table().is_none());
    assert_eq!(filter(100, 1).sensor_model(), "beam");
    // A given table is not read (nor checked) by the likelihood field.
    let (g, t) = world();
    let mut other = lf_params(100);
    other.map.heading_bins = 8;
    assert!(ParticleFilter::new(&other, g.clone(), t, 1).is_ok());
    let e = ParticleFilter::with_table(&params(100), g, None, 1).unwrap_err();
    assert_eq!(e.key, "range_table");
}

#[test]
fn the_likelihood_field_tracks_and_localizes_globally_in_the_filter() {
    let truth = trajectory(40);
    let mut tracked = lf_filter(2000, 5);
    tracked.init_gaussian(
        truth[0],
        [[400.0, 0.0, 0.0], [0.0, 400.0, 0.0], [0.0, 0.0, 0.01]],
    );
    let mut global = lf_filter(20_000, 2);
    for k in 1..truth.len() {
        for pf in [&mut tracked, &mut global] {
            pf.predict(truth[k - 1], truth[k]);
            let s = scan(pf, truth[k], k);
            pf.update(&laser(), &s);
        }
    }
    let last = truth[truth.len() - 1];
    for (pf, what) in [(&tracked, "tracked"), (&global, "global")] {
        let e = pf.estimate();
        let err = (e.mean.x_cm - last.x_cm).hypot(e.mean.y_cm - last.y_cm);
        assert!(err < 30.0, "{what}: error {err} cm, estimate {e:?}");
    }
}

#[test]
fn the_likelihood_field_filter_is_bit_identical_for_1_and_2_threads() {
    // Continuous, and snapped to heading bins (memoised by cell and bin).
    for bins in [0, 360] {
        likelihood_field_thread_check(bins);
    }
}

fn likelihood_field_thread_check(bins: usize) {
    let truth = trajectory(8);
    let run = |threads: usize| {
        on_threads(threads, || {
            let (g, _) = world();
            let mut p = lf_params(3000);
            p.sensor.lf_heading_bins = bins;
            let mut pf = ParticleFilter::with_table(&p, g, None, 9).unwrap();
            for k in 1..truth.len() {
                pf.predict(truth[k - 1], truth[k]);
                let s = scan(&pf, truth[k], k);
                pf.update(&laser(), &s);
            }
            bits(&pf)
        })
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn a_kidnap_drop_below_the_trigger_injects_nothing() {
    let mut p = recovery_params(2000, true);
    p.filter.recovery.trigger_nats = 1000.0;
    let (run, _) = kidnapped_run(&p, 3);
    assert!(run.iter().all(|&(_, n)| n == 0), "{run:?}");
}

/// The log weights a free particle and one `(dx, dy)` cm away get from one
/// scan taken at the free one's pose, with `edit` applied to the parameters.
fn two_particle_log_weights(edit: impl Fn(&mut Params), far: (f64, f64)) -> [f64; 2] {
    let (g, t) = world();
    let mut p = params(2);
    p.filter.resample_ess_fraction = 0.0;
    edit(&mut p);
    let mut pf = ParticleFilter::new(&p, g, t, 1).unwrap();
    let z = scan(&pf, Pose2::new(400.0, 500.0, 0.0), 0);
    pf.set_poses(&[400.0, far.0], &[500.0, far.1], &[0.0, 0.0])
        .unwrap();
    pf.update(&laser(), &z);
    let v = pf.particles();
    [v.log_weight[0], v.log_weight[1]]
}

#[test]
fn the_evidence_exponent_scales_the_scan_log_likelihood() {
    let full = two_particle_log_weights(|_| {}, (450.0, 540.0));
    let quarter = two_particle_log_weights(|p| p.filter.evidence_exponent = 0.25, (450.0, 540.0));
    let (d1, d4) = (full[0] - full[1], quarter[0] - quarter[1]);
    assert!(d1 > 4.0, "{full:?}");
    assert!((d4 - 0.25 * d1).abs() < 1e-9 * d1, "{d1} {d4}");
}

#[test]
fn the_free_space_prior_rules_out_grey_cells() {
    // (1050, 220) cm is in the grey patch: P(occupied) 0.3.
    let off = two_particle_log_weights(|_| {}, (1050.0, 220.0));
    let on = two_particle_log_weights(|p| p.filter.free_space_prior = true, (1050.0, 220.0));
    assert!(on[1] < off[1] - 100.0, "{off:?} {on:?}");
}

#[test]
fn the_map_prior_keeps_the_obstacles_that_erosion_thins() {
    // The L's vertical wall covers cells x 60-62; `map.erode_cm` 10 turns its
    // edge cell 60 grey for the sensor model, but a robot centre there
    // (605 cm) stays impossible; one cell to the west (595 cm) is free.
    let field = |p: &mut Params| {
        p.sensor.model = crate::params::SensorModelKind::LikelihoodField;
        p.map.erode_cm = 10.0;
    };
    let free = two_particle_log_weights(field, (595.0, 305.0));
    let edge = two_particle_log_weights(field, (605.0, 305.0));
    assert!(edge[1] < free[1] - 100.0, "{free:?} {edge:?}");
}

#[test]
fn the_cluster_estimate_reports_the_heavier_place_and_a_converged_cloud_as_before() {
    let (g, t) = world();
    let mut p = params(5);
    p.filter.estimate_radius_cm = 100.0;
    p.filter.resample_ess_fraction = 0.0;
    let mut pf = ParticleFilter::new(&p, g, t, 1).unwrap();
    // Three particles at one place, two at another; one scan fits both.
    let (x, y) = (
        [450.0, 460.0, 440.0, 1500.0, 1510.0],
        [550.0, 555.0, 545.0, 900.0, 905.0],
    );
    pf.set_poses(&x, &y, &[0.0; 5]).unwrap();
    let plain = estimate(&pf.particles());
    // No scan yet: the whole set's mean, which lies between the places and
    // outside free space, so it moves to the nearest free particle.
    let res = pf.grid.resolution_cm();
    let moved = crate::estimate::in_free_space(plain, &pf.particles(), res, |x, y| {
        pf.not_free.blocks_point(x, y)
    });
    assert_ne!(moved.mean, plain.mean);
    assert_eq!(pf.estimate(), moved, "no scan yet");
    pf.mode.observe(&pf.cloud.particles);
    let e = pf.estimate();
    assert!(
        (e.mean.x_cm - 450.0).abs() < 1e-9 && (e.mean.y_cm - 550.0).abs() < 1e-9,
        "{e:?}"
    );
    assert!((plain.mean.x_cm - 872.0).abs() < 1e-9, "{plain:?}");
    // A converged cloud: the same as the whole set's mean.
    let (x, y) = (
        [400.0, 410.0, 390.0, 420.0, 380.0],
        [500.0, 505.0, 495.0, 490.0, 510.0],
    );
    pf.set_poses(&x, &y, &[0.0; 5]).unwrap();
    pf.mode.observe(&pf.cloud.particles);
    assert_eq!(pf.estimate(), estimate(&pf.particles()));
}

/// Tracks `trajectory()` and then the kidnapped leg of `kidnapped_run` (with
/// a standing-still step), calling `predict` then `update`, or (`fused`)
/// `predict_and_update`. Returns the particles, reports and estimates.
/// Reports and estimates as text: a report before the first used scan holds
/// NaN averages, which `==` would call different.
fn motion_and_scans(p: &Params, fused: bool) -> (Vec<u64>, String) {
    let (g, t) = world();
    let mut pf = ParticleFilter::with_table(p, g, Some(t), 5).unwrap();
    if !p.hypotheses.enabled {
        let cov = [[400.0, 0.0, 0.0], [0.0, 400.0, 0.0], [0.0, 0.0, 0.01]];
        pf.init_gaussian(trajectory(1)[0], cov);
    }
    let mut poses = trajectory(15);
    poses.push(poses[14]);
    poses.extend((0..20).map(|k| Pose2::new(1300.0 - 25.0 * k as f64, 900.0, PI)));
    let (mut reports, mut estimates) = (Vec::new(), Vec::new());
    for k in 1..poses.len() {
        let s = scan(&pf, poses[k], k);
        reports.push(if fused {
            pf.predict_and_update(poses[k - 1], poses[k], &laser(), &s)
        } else {
            pf.predict(poses[k - 1], poses[k]);
            pf.update(&laser(), &s)
        });
        estimates.push(pf.estimate());
    }
    (bits(&pf), format!("{reports:?} {estimates:?}"))
}

/// The fused motion and weight pass changes nothing: the beam model (single
/// cloud, KLD, recovery, hypotheses, skipped scans) and the likelihood field
/// (which moves first, then weighs), fused on 2 threads against separate
/// calls on 1.
#[test]
fn predict_and_update_is_predict_then_update_bit_for_bit() {
    let mut gated = params(1000);
    gated.filter.update_min_translation_cm = 30.0;
    let mut hypotheses = hypothesis_recovery_params(true);
    hypotheses.hypotheses.init_candidates = 5000;
    let cases = [
        ("beam", params(1000)),
        ("gated", gated),
        ("kld", kld_params(1000)),
        ("recovery", recovery_params(1000, true)),
        ("hypotheses", hypotheses),
        ("field", lf_params(1000)),
    ];
    for (name, p) in &cases {
        let separate = on_threads(1, || motion_and_scans(p, false));
        assert!(separate.1.contains("skipped: false"), "{name}");
        let fused = on_threads(2, || motion_and_scans(p, true));
        assert_eq!(separate, fused, "{name}");
    }
    assert!(
        motion_and_scans(&cases[1].1, true)
            .1
            .contains("skipped: true")
    );
}

/// The posterior that takes the recover step's terms as its weights gives
/// the bits of the one that computes them: a uniform set (as after a
/// resampling) and one whose weights differ, against the plain pass.
#[test]
fn the_posterior_reuses_the_recover_steps_terms_bit_for_bit() {
    let n = 3000;
    let ll: Vec<f64> = (0..n)
        .map(|i| -400.0 - (i as f64 * 0.37).sin() * 40.0)
        .collect();
    let uneven: Vec<f64> = (0..n).map(|i| ((i % 13 + 1) as f64).recip()).collect();
    for (uniform, weights) in [(true, vec![1.0; n]), (false, uneven)] {
        let total: f64 = weights.iter().sum();
        let mut c = Cloud::with_len(n);
        for (i, w) in weights.iter().enumerate() {
            c.particles.weight[i] = w / total;
            c.particles.log_weight[i] = (w / total).ln();
        }
        c.log_likelihood.copy_from_slice(&ll);
        let mut plain = c.clone();
        let before = c.particles.weight.clone();
        crate::recovery::log_marginal(&c.particles.weight, &c.log_likelihood, &mut c.terms);
        normalise_log_weights(&mut c, 1.0, true);
        normalise_log_weights(&mut plain, 1.0, false);
        // Taken: the terms' buffer now holds the weights before.
        assert_eq!(c.terms == before, uniform);
        let bits = |c: &Cloud| -> Vec<u64> {
            let p = &c.particles;
            p.weight
                .iter()
                .chain(&p.log_weight)
                .map(|v| v.to_bits())
                .collect()
        };
        assert_eq!(bits(&c), bits(&plain));
    }
}
