//! The filter's steady-state steps do not allocate (one cloud, and with hypotheses): predict, update (with
//! and without resampling), estimate and particle access run on a rayon
//! pool whose threads are marked, and a global allocator wrapper counts the
//! allocations made on marked threads. (Only those: the test harness's own
//! threads allocate now and then. An integration test so that the counting
//! allocator is this binary's only, and one test function so that no other
//! test's allocations land in the shared counter while it counts.)

// The allocator wrapper is the one use of `unsafe`: GlobalAlloc is an unsafe trait.
#![allow(unsafe_code)]
// The two configurations' parts are functions outside the #[test] one: a failure is a test failure.
#![allow(clippy::unwrap_used)]

use pf_core::{
    OccupancyGrid, Params, ParticleFilter, Pose2, RangeTable, RangeTableConfig, ScanGeometry,
};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Set on the threads whose allocations are counted.
    static COUNTED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

fn count() {
    if COUNTED.with(|c| c.get()) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards every call unchanged to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn steady_state_steps_do_not_allocate() {
    COUNTED.with(|c| c.set(true));
    let probe = ALLOCATIONS.load(Ordering::Relaxed);
    std::hint::black_box(vec![0u8; 16]);
    assert!(
        ALLOCATIONS.load(Ordering::Relaxed) > probe,
        "the counter counts"
    );
    single_cloud();
    multi_hypothesis_tracking();
}

/// One marked worker thread, created before counting starts: the filters run
/// in it and only its allocations count. (With two, rayon's own work stealing
/// allocates now and then: crossbeam's deque/epoch bookkeeping, measured at 0-2
/// allocations per 10 parallel loops of a bare `par_chunks_mut`; that is not
/// the filter's code.)
fn counted_pool() -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .start_handler(|_| COUNTED.with(|c| c.set(true)))
        .build()
        .unwrap()
}

fn single_cloud() {
    let (w, h) = (80, 50);
    let occ = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let wall = x == 0 || y == 0 || x == w - 1 || y == h - 1 || (x == 30 && y < 35);
            if wall { 1.0 } else { 0.0 }
        })
        .collect();
    let grid = Arc::new(OccupancyGrid::new(w, h, 10.0, occ).unwrap());
    // Recovery: the scan stays that of one pose while the odometry drives on,
    // so the fit falls and the recover step injects (checked below).
    // `field`: the likelihood field, continuous (0) or snapped to heading bins.
    for (fraction, kld, recovery, field) in [
        (1.0, false, false, None),
        (0.0, false, false, None),
        (1.0, true, false, None),
        (1.0, false, true, None),
        (1.0, false, false, Some(0)),
        (1.0, true, false, Some(360)),
    ] {
        let mut params = Params::default();
        if let Some(bins) = field {
            params.sensor.model = pf_core::params::SensorModelKind::LikelihoodField;
            params.sensor.lf_heading_bins = bins;
        }
        params.hypotheses.enabled = false;
        params.filter.particles = 4000;
        params.filter.resample_ess_fraction = fraction;
        params.filter.kld.enabled = kld;
        params.filter.kld.max_particles = 4000;
        params.filter.recovery.enabled = recovery;
        // Table 8.3's trigger (any dip), so that this world's gentle drop injects.
        params.filter.recovery.trigger_nats = 0.0;
        params.filter.recovery.alpha_fast = 0.1;
        params.filter.recovery.candidates = 2000;
        let table = Arc::new(RangeTable::build(
            &grid,
            &RangeTableConfig::from_params(&params),
        ));
        counted_pool().install(|| {
            let mut pf = ParticleFilter::new(&params, grid.clone(), table, 3).unwrap();
            let laser = ScanGeometry::wean();
            let scan = pf.expected_scan(&laser, Pose2::new(500.0, 250.0, 0.5));
            let mut odom = Pose2::new(0.0, 0.0, 0.0);
            let mut step = |pf: &mut ParticleFilter| {
                let next = Pose2::new(odom.x_cm + 3.0, odom.y_cm, odom.theta_rad + 0.01);
                pf.predict(odom, next);
                odom = next;
                let r = pf.update(&laser, &scan);
                assert!(!r.skipped);
                std::hint::black_box((pf.estimate(), pf.particles().weight[0]));
                r.injected
            };
            step(&mut pf); // warm-up: the scan buffers reach their size
            for _ in 0..20 {
                step(&mut pf); // the fit falls: recovery injects from here on
            }
            let before = ALLOCATIONS.load(Ordering::Relaxed);
            let mut injected = 0;
            for _ in 0..5 {
                injected += step(&mut pf);
            }
            let after = ALLOCATIONS.load(Ordering::Relaxed);
            assert_eq!(
                after - before,
                0,
                "allocations in 5 steps (resample fraction {fraction}, KLD {kld}, recovery \
                 {recovery}, field {field:?})"
            );
            assert_eq!(
                injected > 0,
                recovery,
                "injected in the counted steps: {injected}"
            );
        });
    }
}

/// A 10 m x 6 m room with two wall stubs: a few look-alike places, so that
/// several hypotheses live through the counted steps.
fn room() -> Arc<OccupancyGrid> {
    let (w, h) = (100, 60);
    let occ = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let edge = x == 0 || y == 0 || x == w - 1 || y == h - 1;
            let stub = (x == 33 && y < 30) || (x == 66 && y >= 30);
            if edge || stub { 1.0 } else { 0.0 }
        })
        .collect();
    Arc::new(OccupancyGrid::new(w, h, 10.0, occ).unwrap())
}

fn multi_hypothesis_tracking() {
    // KLD: each hypothesis resampled to its own count.
    for kld in [false, true] {
        hypotheses_with(kld);
    }
}

fn hypotheses_with(kld: bool) {
    let grid = room();
    let mut params = Params::default();
    params.hypotheses.enabled = true;
    params.filter.kld.enabled = kld;
    params.filter.kld.min_particles = 500;
    params.filter.kld.max_particles = 4000;
    params.hypotheses.min_particles = 100;
    params.filter.recovery.enabled = false;
    params.filter.particles = 3000;
    params.hypotheses.init_candidates = 30_000;
    params.sensor.sigma_hit_cm = 20.0;
    params.sensor.range_bias_cm = 0.0;
    let table = Arc::new(RangeTable::build(
        &grid,
        &RangeTableConfig::from_params(&params),
    ));
    counted_pool().install(|| {
        let mut f = ParticleFilter::new(&params, grid, table, 5).unwrap();
        let laser = ScanGeometry::wean();
        // The scans along the path, made before counting (`expected_scan`
        // returns a new vector).
        let poses: Vec<Pose2> = (0..7)
            .map(|k| {
                let th = 0.01 * k as f64;
                Pose2::new(200.0 + 4.0 * k as f64, 150.0 + 0.02 * k as f64, th)
            })
            .collect();
        let scans: Vec<Vec<f32>> = poses.iter().map(|&p| f.expected_scan(&laser, p)).collect();
        let step = |f: &mut ParticleFilter, k: usize| {
            let r = f.update(&laser, &scans[k]);
            assert!(!r.skipped);
            std::hint::black_box((f.estimate(), f.particles().weight[0], f.hypothesis_count()));
            let (a, b) = (poses[k], poses[(k + 1).min(6)]);
            f.predict(a, b);
        };
        // Initialisation and a warm-up step (the scan buffers reach their size).
        step(&mut f, 0);
        step(&mut f, 1);
        let hypotheses = f.hypothesis_count();
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        for k in 2..7 {
            step(&mut f, k);
        }
        let after = ALLOCATIONS.load(Ordering::Relaxed);
        assert!(hypotheses >= 1);
        assert_eq!(
            after - before,
            0,
            "allocations in 5 steps ({hypotheses} hypotheses at the start, KLD {kld})"
        );
    });
}
