//! pf-core benchmark on the Wean Hall data: `cargo bench -p pf-core --bench filter`.
//!
//! Prints one table: range-table build / serialise / load times and memory,
//! sensor-update throughput in particle-beam evaluations per second (10,000
//! particles, 90 and 180 beams, a real scan from `robotdata1.log`, on a
//! uniform "global localization" cloud and on a converged "tracking" cloud),
//! motion and resampling time per step, each for 1 thread and for all
//! threads, and a localization check replaying log 1 with the default
//! parameters. Data: `$WEAN_DATA_DIR`, else `../shared/data/wean` beside the
//! workspace; skipped with a message when missing. The map and log are
//! parsed here by hand (pf-core reads no files).

use pf_core::distance_field::DistanceField;
use pf_core::sensor::{
    BeamSensor, FieldScanLikelihood, LikelihoodField, ScanLikelihood, SensorModel,
};
use pf_core::{
    OccupancyGrid, Params, ParticleFilter, Pose2, RangeTable, RangeTableConfig, ScanGeometry,
    SensorParams,
};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

const PARTICLES: usize = 10_000;

fn main() {
    // `cargo bench -p pf-core --bench filter -- NAME` runs only the sections
    // whose name contains NAME: table, kernel, sensor_models, steps, memory,
    // localization.
    let only: Option<String> = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    let want = |section: &str| only.as_deref().is_none_or(|o| section.contains(o));
    let Some(dir) = data_dir() else { return };
    let grid = Arc::new(load_map(&dir.join("wean.dat")));
    let log = load_log(&dir.join("robotdata1.log"));
    let scans = log.iter().filter(|e| matches!(e, Event::Laser(..))).count();
    let all = rayon::current_num_threads();
    println!(
        "pf-core bench: Wean map {}x{} @ {} cm, robotdata1.log with {scans} scans",
        grid.width(),
        grid.height(),
        grid.resolution_cm()
    );
    println!(
        "rayon threads available: {all}; {PARTICLES} particles unless noted; load average at start: {}",
        load_average()
    );
    println!("\n{:<62} {:>7} {:>22}", "measurement", "threads", "value");

    let params = Params::default();
    let cfg = RangeTableConfig::from_params(&params);
    // Range table (the map as the guide reads it, row = y).
    for threads in thread_counts(all).into_iter().filter(|_| want("table")) {
        let t = best_of_n_builds(2, threads, &grid, &cfg);
        row(
            "table build, best of 2 (each from scratch)",
            threads,
            secs(t),
        );
    }
    let table = Arc::new(RangeTable::build(&grid, &cfg));
    row(
        &format!(
            "table memory ({} cells x {} bins x u16 + cell index)",
            table.covered_cells(),
            table.heading_bins()
        ),
        0,
        format!("{:.1} MB", table.memory_bytes() as f64 / 1e6),
    );
    let (t, bytes) = time(|| table.to_bytes());
    row(
        &format!("table to_bytes ({:.1} MB)", bytes.len() as f64 / 1e6),
        1,
        secs(t),
    );
    let t = best_of(5, || {
        assert!(RangeTable::from_bytes(&bytes, table.key()).is_ok())
    });
    row(
        "table from_bytes (checksum + decode), best of 5",
        1,
        secs(t),
    );
    drop(bytes);

    // The transposed map (file line = x): see the localization check below.
    let grid_t = Arc::new(transpose(&grid));
    let table_t = Arc::new(RangeTable::build(&grid_t, &cfg));

    // A converged cloud of PARTICLES particles: replay the log once with the
    // default parameters at a fixed count (KLD-sampling would shrink the cloud
    // to its `min_particles`, and `clone_cloud` below wants `filter.particles`).
    let mut fixed = params.clone();
    fixed.filter.kld.enabled = false;
    let run = localize(&fixed, &grid_t, &table_t, &log, 1);
    let scan = run.last_scan.clone();
    let (grid, table) = (grid_t, table_t);

    // Sensor kernel: ScanLikelihood::prepare + evaluate over all particles.
    // (One cloud: with the hypotheses on by default the filter starts empty
    // and brings its own set at the first scan.)
    let mut single = params.clone();
    single.hypotheses.enabled = false;
    let uniform =
        ParticleFilter::new(&single, grid.clone(), table.clone(), 7).expect("valid params");
    let shuffled = shuffle(&uniform);
    if want("sensor_models") {
        sensor_models(
            &params,
            &grid,
            &table,
            &scan,
            &uniform,
            &shuffled,
            &run.filter,
        );
    }
    for (cloud, name) in [
        (&uniform, "uniform (cell order)"),
        (&shuffled, "uniform shuffled"),
        (&run.filter, "converged"),
    ]
    .into_iter()
    .filter(|_| want("kernel"))
    {
        let v = cloud.particles();
        let (x, y, th) = (v.x_cm.to_vec(), v.y_cm.to_vec(), v.theta_rad.to_vec());
        for subsample in [2, 1] {
            let sp = pf_core::SensorParams {
                beam_subsample: subsample,
                ..params.sensor.clone()
            };
            let mut lik = ScanLikelihood::new(&sp);
            let mut out = vec![0.0; x.len()];
            for threads in thread_counts(all) {
                let t = pool(threads, || {
                    best_of(30, || {
                        lik.prepare(&table, &ScanGeometry::wean(), &scan);
                        lik.evaluate(&table, &x, &y, &th, &mut out);
                    })
                });
                let evals = (x.len() * lik.beams()) as f64;
                row(
                    &format!(
                        "sensor kernel, {name} cloud, {} beams ({} own rows)",
                        lik.beams(),
                        lik.custom_rows()
                    ),
                    threads,
                    format!("{} = {:.0} M/s", ms(t), evals / t.as_secs_f64() / 1e6),
                );
            }
        }
    }

    // Full filter steps on the converged cloud, at its fixed count.
    for threads in thread_counts(all).into_iter().filter(|_| want("steps")) {
        let mut no_resample = fixed.clone();
        no_resample.filter.resample_ess_fraction = 0.0;
        for (p, what) in [
            (&no_resample, "update, 90 beams, no resampling"),
            (&fixed, "update, 90 beams, resampling"),
        ] {
            let mut pf = clone_cloud(&run.filter, p, &grid, &table);
            // A tiny motion before each update so it is not skipped as stationary.
            let (a, b) = (Pose2::new(0.0, 0.0, 0.0), Pose2::new(0.001, 0.0, 0.0));
            let t = pool(threads, || {
                best_of(30, || {
                    pf.predict(a, b);
                    let _ = pf.update(&ScanGeometry::wean(), &scan);
                })
            });
            row(
                &format!("filter predict + {what}"),
                threads,
                format!(
                    "{} = {:.0} M/s",
                    ms(t),
                    (PARTICLES * 90) as f64 / t.as_secs_f64() / 1e6
                ),
            );
        }
        let mut pf = clone_cloud(&run.filter, &fixed, &grid, &table);
        let (a, b) = (Pose2::new(0.0, 0.0, 0.0), Pose2::new(4.0, 1.0, 0.02));
        let t = pool(threads, || best_of(50, || pf.predict(a, b)));
        row("filter predict (motion model), per step", threads, ms(t));
        let t = pool(threads, || best_of(50, || pf.resample_now()));
        row(
            "filter resample_now (low variance + gather), per step",
            threads,
            ms(t),
        );
        let t = pool(threads, || {
            best_of(50, || {
                std::hint::black_box(pf.estimate());
            })
        });
        row("filter estimate (mean, covariance, ESS)", threads, ms(t));
    }

    // For the memory-bandwidth comparison: a sequential read of 256 MB.
    let big = vec![1u64; if want("memory") { 32 << 20 } else { 0 }];
    for threads in thread_counts(all).into_iter().filter(|_| want("memory")) {
        let t = pool(threads, || {
            best_of(5, || {
                use rayon::prelude::*;
                let s: u64 = big.par_chunks(1 << 16).map(|c| c.iter().sum::<u64>()).sum();
                std::hint::black_box(s);
            })
        });
        row(
            "memory read bandwidth (sum of 256 MB of u64)",
            threads,
            format!("{:.1} GB/s", 268.435456 / t.as_secs_f64() / 1e3),
        );
    }
    drop(big);
    if want("lf_localization") {
        lf_localization(&params, &grid, &log);
    }
    if !want("localization") {
        println!("load average at end: {}", load_average());
        return;
    }

    println!("\nlocalization check on robotdata1.log, default parameters, global (uniform) init:");
    println!(
        "  a20/a50 = fraction of used beams within 20/50 cm of the exact ray cast at the mean pose, over the last half of the scans"
    );
    println!("  map as the guide reads wean.dat (line = y, column = x):");
    let grid_y = Arc::new(load_map(&dir.join("wean.dat")));
    let table_y = Arc::new(RangeTable::build(&grid_y, &cfg));
    for seed in 1..=5 {
        report_run(seed, &localize(&params, &grid_y, &table_y, &log, seed));
    }
    drop(table_y);
    println!("  wean.dat transposed (line = x, column = y; bee-map.c's prob[x][y] reading order):");
    report_run(1, &run);
    for seed in 2..=5 {
        report_run(seed, &localize(&params, &grid, &table, &log, seed));
    }
    let mut per_cm = params.clone();
    per_cm.sensor.lambda_short_per_m = 1500.0;
    println!("  transposed, lambda_short = 15 per cm instead of per m:");
    for seed in 1..=5 {
        report_run(seed, &localize(&per_cm, &grid, &table, &log, seed));
    }
    let mut many = params.clone();
    many.filter.particles = 30_000;
    println!("  transposed, 30,000 particles:");
    for seed in 1..=5 {
        report_run(seed, &localize(&many, &grid, &table, &log, seed));
    }
    if let Some(kb) = peak_rss_kb() {
        println!(
            "\npeak RSS of this bench process (two tables alive at times): {:.0} MB",
            kb as f64 / 1e3
        );
    }
    println!("load average at end: {}", load_average());
}

/// Both sensor models through [`SensorModel`] (`prepare` + `evaluate`, as
/// the filter calls them) on the same scan and clouds: particle-beam
/// evaluations per second, counting the beams each model uses (the
/// likelihood field skips max-range readings). Also the distance transform
/// and field build times (decides whether the field needs a cache).
fn sensor_models(
    params: &Params,
    grid: &OccupancyGrid,
    table: &Arc<RangeTable>,
    scan: &[f32],
    uniform: &ParticleFilter,
    shuffled: &ParticleFilter,
    converged: &ParticleFilter,
) {
    let all = rayon::current_num_threads();
    let thr = params.map.obstacle_threshold;
    let t = best_of(5, || {
        std::hint::black_box(DistanceField::build(grid, thr, params.map.free_threshold));
    });
    row(
        &format!(
            "distance transform (exact EDT, {}x{} cells), best of 5",
            grid.width(),
            grid.height()
        ),
        1,
        ms(t),
    );
    let mut fields = Vec::new();
    let t = best_of(5, || {
        std::hint::black_box(LikelihoodField::build(grid, &params.map, &params.sensor));
    });
    let f = Arc::new(LikelihoodField::build(grid, &params.map, &params.sensor));
    row(
        &format!(
            "likelihood field build, u16 codes ({:.2} MB, cell error <= {:.1e} nats), best of 5",
            f.memory_bytes() as f64 / 1e6,
            f.max_cell_error()
        ),
        1,
        ms(t),
    );
    fields.push((f, "u16"));
    // The cost of the free-space points (two more cells per beam): the
    // fastest storage without them (Table 6.3's endpoints only).
    let endpoints_only = SensorParams {
        lf_free_back_cm: 0.0,
        lf_free_fraction: 0.0,
        ..params.sensor.clone()
    };
    fields.push((
        Arc::new(LikelihoodField::build(grid, &params.map, &endpoints_only)),
        "u16, endpoints only,",
    ));
    let geometry = ScanGeometry::wean();
    for (cloud, name) in [
        (converged, "converged"),
        (uniform, "uniform (cell order)"),
        (shuffled, "uniform shuffled"),
    ] {
        let v = cloud.particles();
        let (x, y, th) = (v.x_cm.to_vec(), v.y_cm.to_vec(), v.theta_rad.to_vec());
        let mut out = vec![0.0; x.len()];
        let reps = if x.len() > 20_000 { 8 } else { 30 };
        let mut measure = |model: &mut (dyn FnMut(&mut Vec<f64>) -> usize + Send), what: &str| {
            for threads in thread_counts(all) {
                let mut beams = 0;
                let t = pool(threads, || best_of(reps, || beams = model(&mut out)));
                let evals = (x.len() * beams) as f64;
                row(
                    &format!("{what}, {name}, {} x {beams} beams", x.len()),
                    threads,
                    format!("{} = {:.0} M/s", ms(t), evals / t.as_secs_f64() / 1e6),
                );
            }
        };
        for simd in [true, false] {
            let mut beam = BeamSensor::new(&params.sensor, table.clone());
            beam.set_simd(simd);
            SensorModel::prepare(&mut beam, scan, &geometry);
            let what = if beam.scan_likelihood().simd() {
                "beam model avx2"
            } else {
                "beam model portable"
            };
            measure(
                &mut |out| {
                    beam.prepare(scan, &geometry);
                    beam.evaluate(&x, &y, &th, out);
                    SensorModel::beams(&beam)
                },
                what,
            );
            // What the filter's weight step runs: the same values, memoised
            // by (table row, heading bin) on aligned scans (`sensor/fast.rs`).
            measure(
                &mut |out| {
                    beam.prepare(scan, &geometry);
                    let lik = beam.scan_likelihood();
                    lik.evaluate(beam.table(), &x, &y, &th, out);
                    SensorModel::beams(&beam)
                },
                &format!("{what} + memo (the filter's path)"),
            );
        }
        // The snapped field (`sensor.lf_heading_bins`, memoised by cell and
        // bin like the beam model) on the fastest storage.
        let snapped = |bins: usize| SensorParams {
            lf_heading_bins: bins,
            ..params.sensor.clone()
        };
        for (f, what, simd, sensor) in fields
            .iter()
            .map(|(f, what)| (f, what.to_string(), true, params.sensor.clone()))
            .chain([(
                &fields[0].0,
                "u16 portable".to_string(),
                false,
                params.sensor.clone(),
            )])
            .chain([360, 3600].into_iter().flat_map(|bins| {
                [(&fields[0].0, "u16", true)].map(|(f, what, simd)| {
                    (
                        f,
                        format!("{what} snapped to {bins} bins + memo"),
                        simd,
                        snapped(bins),
                    )
                })
            }))
        {
            let mut lf = FieldScanLikelihood::new(f.clone(), &sensor);
            lf.set_simd(simd);
            let what = if lf.simd() {
                format!("{what} avx2")
            } else {
                what
            };
            measure(
                &mut |out| {
                    SensorModel::prepare(&mut lf, scan, &geometry);
                    SensorModel::evaluate(&lf, &x, &y, &th, out);
                    lf.beams()
                },
                &format!("likelihood field {what}"),
            );
            // How far the fast path is from the f64 reference on this cloud
            // (the quantised cells, and the f32 geometry's cell boundaries).
            if simd && sensor.lf_heading_bins == 0 && f.model().free_back_cm > 0.0 {
                SensorModel::prepare(&mut lf, scan, &geometry);
                let diffs: Vec<f64> = (0..x.len().min(20_000))
                    .map(|i| {
                        let fast = lf.log_likelihood(x[i], y[i], th[i]);
                        (fast - lf.reference(Pose2::new(x[i], y[i], th[i]))).abs()
                    })
                    .collect();
                let over = |t: f64| diffs.iter().filter(|&&d| d > t).count();
                row(
                    &format!(
                        "likelihood field {what} vs reference, {name}: {} poses",
                        diffs.len()
                    ),
                    1,
                    format!(
                        "mean |diff| {:.1e}, max {:.2e} nats; > 1e-2: {}, > 1e-3: {}",
                        diffs.iter().sum::<f64>() / diffs.len() as f64,
                        diffs.iter().fold(0.0f64, |a, &d| a.max(d)),
                        over(1e-2),
                        over(1e-3)
                    ),
                );
            }
        }
    }
}

/// Both sensor models in one plain MCL loop (until the filter takes
/// `sensor.model`): `ParticleFilter` moves the particles (motion model), the
/// model weighs them with the map prior, low-variance resampling plus the
/// filter's roughening every used scan hands the copies back by `set_poses`.
/// On `robotdata1.log` (no ground truth: final pose and beam agreement) and
/// on the shipped simulated demo run (`data/demo`, error against its ground
/// truth). `PF_BENCH_LF="z_hit,z_rand,sigma_cm;..."` tries other `lf_*` values;
/// `PF_BENCH_DEMO_ONLY=1` skips robotdata1.
fn lf_localization(params: &Params, grid: &Arc<OccupancyGrid>, log: &[Event]) {
    let sets = std::env::var("PF_BENCH_LF").unwrap_or_else(|_| "0.5,0.5,20".into());
    let mut variants: Vec<Params> = vec![params.clone()];
    for set in sets.split(';').filter(|s| !s.is_empty()) {
        let v: Vec<f64> = set.split(',').map(|x| x.parse().expect("number")).collect();
        let mut p = params.clone();
        p.sensor.model = pf_core::sensor::SensorModelKind::LikelihoodField;
        (
            p.sensor.lf_z_hit,
            p.sensor.lf_z_rand,
            p.sensor.lf_sigma_hit_cm,
        ) = (v[0], v[1], v[2]);
        variants.push(p);
    }
    let demo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/demo");
    let demo_grid = Arc::new(flip_rows(&load_map(&demo.join("demo_map.dat"))));
    let demo_log = load_log(&demo.join("demo.log"));
    let demo_times = load_times(&demo.join("demo.log"));
    let truth = load_truth(&demo.join("demo.gt.csv"));
    for p in &variants {
        let s = &p.sensor;
        let what = match s.model {
            pf_core::sensor::SensorModelKind::Beam => "beam model (Table 1)".to_string(),
            pf_core::sensor::SensorModelKind::LikelihoodField => {
                let m = pf_core::sensor::LikelihoodFieldModel::new(s);
                format!(
                    "likelihood field, lf_z_hit {} lf_z_rand {} lf_sigma_hit_cm {} (a hit is worth {:.1} nats over the floor)",
                    s.lf_z_hit,
                    s.lf_z_rand,
                    s.lf_sigma_hit_cm,
                    m.log_probability(0.0) - m.off_map_log_p()
                )
            }
        };
        println!("\nplain MCL loop, {what}, global init, resample + roughen every used scan:");
        let demo_only = std::env::var_os("PF_BENCH_DEMO_ONLY").is_some();
        if !demo_only {
            println!("  robotdata1.log (transposed map):");
        }
        for seed in (1..=5u64).filter(|_| !demo_only) {
            let (r, per_scan) = mcl(p, grid, log, seed, None);
            let n = r.agreement.len();
            let half = &r.agreement[n / 2..];
            let mean = |k: usize| {
                half.iter()
                    .map(|a| if k == 0 { a.0 } else { a.1 })
                    .sum::<f64>()
                    / half.len().max(1) as f64
            };
            let e = r.filter.estimate().mean;
            println!(
                "    seed {seed}: {} updates, {:.1} ms/scan; final mean ({:.0}, {:.0}) cm {:.0} deg; a20 {:.2} a50 {:.2}",
                r.updates,
                r.seconds * 1e3 / r.updates.max(1) as f64,
                e.x_cm,
                e.y_cm,
                e.theta_rad.to_degrees(),
                mean(0),
                mean(1)
            );
            drop(per_scan);
        }
        for (start, what) in [
            (None, "global init"),
            (
                Some(nearest(&truth, demo_times[0])),
                "tracking from 1 m / 10 deg around the true start",
            ),
        ] {
            println!(
                "  demo.log (simulated, 180 s; error of the mean against ground truth), {what}:"
            );
            for seed in 1..=5u64 {
                let (r, per_scan) = mcl(p, &demo_grid, &demo_log, seed, start);
                let err: Vec<(f64, f64)> = per_scan
                    .iter()
                    .map(|&(i, m)| {
                        let t = nearest(&truth, demo_times[i]);
                        let d = ((m.x_cm - t.x_cm).powi(2) + (m.y_cm - t.y_cm).powi(2)).sqrt();
                        let a = pf_core::angle_diff(m.theta_rad, t.theta_rad).abs();
                        (d, a)
                    })
                    .collect();
                let half = &err[err.len() / 2..];
                let rmse =
                    (half.iter().map(|e| e.0 * e.0).sum::<f64>() / half.len().max(1) as f64).sqrt();
                let first_ok = err.iter().position(|e| e.0 < 50.0);
                let last = err.last().copied().unwrap_or_default();
                println!(
                    "    seed {seed}: {} updates; final error {:.0} cm {:.1} deg; second-half RMSE {:.0} cm; first within 50 cm at update {}",
                    r.updates,
                    last.0,
                    last.1.to_degrees(),
                    rmse,
                    first_ok.map_or("never".to_string(), |i| i.to_string())
                );
            }
        }
    }
}

/// The plain MCL loop of [`lf_localization`] with the model `params`
/// selects; also the (event index, mean) of every used scan.
fn mcl(
    params: &Params,
    grid: &Arc<OccupancyGrid>,
    log: &[Event],
    seed: u64,
    start_near: Option<Pose2>,
) -> (Run, Vec<(usize, Pose2)>) {
    use pf_core::sensor::Sensor;
    use rand_distr::{Distribution, Normal};
    let p = params;
    let cfg = RangeTableConfig::from_params(p);
    let mut table = None;
    let mut model = Sensor::new(p, grid, || {
        table
            .get_or_insert_with(|| Arc::new(RangeTable::build(grid, &cfg)))
            .clone()
    })
    .expect("valid params");
    // ParticleFilter::new wants a table; a 4-bin one is cheap when the
    // likelihood field weighs (the beam model's own table is reused).
    let mut tp = p.clone();
    if table.is_none() {
        tp.map.heading_bins = 4;
    }
    let t = table
        .unwrap_or_else(|| Arc::new(RangeTable::build(grid, &RangeTableConfig::from_params(&tp))));
    let mut pf = ParticleFilter::new(&tp, grid.clone(), t, seed).expect("valid params");
    if let Some(p0) = start_near {
        // 1 m and 10 deg standard deviation around it.
        pf.init_gaussian(p0, [[1e4, 0.0, 0.0], [0.0, 1e4, 0.0], [0.0, 0.0, 0.03]]);
    }
    let blocked = |x: f64, y: f64| !grid.is_free(x, y, p.map.obstacle_threshold);
    let geometry = ScanGeometry::wean();
    let rough_xy = Normal::new(0.0, p.filter.roughen_xy_cm).expect("sigma");
    let rough_th = Normal::new(0.0, p.filter.roughen_theta_rad).expect("sigma");
    let mut rng = pf_core::rng::StreamRng::new(seed, pf_core::rng::Purpose::Roughen, 0, 0);
    let (mut prev, mut last_used, mut ll, mut idx) = (None, None, Vec::new(), Vec::new());
    let (mut agreement, mut per_scan, mut last_scan) = (Vec::new(), Vec::new(), Vec::new());
    let start = Instant::now();
    for (k, e) in log.iter().enumerate() {
        let (odom, ranges) = match e {
            Event::Odometry(o) => (*o, None),
            Event::Laser(o, r) => (*o, Some(r)),
        };
        if let Some(pr) = prev {
            pf.predict(pr, odom);
        }
        prev = Some(odom);
        let Some(r) = ranges else { continue };
        if last_used == Some(odom) {
            continue; // not moved since the last used scan, as the filter skips
        }
        last_used = Some(odom);
        model.prepare(r, &geometry);
        let v = pf.particles();
        ll.resize(v.len(), 0.0);
        model.evaluate_with_prior(blocked, v.x_cm, v.y_cm, v.theta_rad, &mut ll);
        let max = ll.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mut w: Vec<f64> = ll.iter().map(|l| (l - max).exp()).collect();
        let total: f64 = w.iter().sum();
        w.iter_mut().for_each(|x| *x /= total);
        idx.resize(p.filter.particles, 0);
        let r01 = rand::Rng::random::<f64>(&mut rng);
        pf_core::resample::low_variance_indices(&w, r01, &mut idx);
        let pick = |a: &[f64]| idx.iter().map(|&i| a[i]).collect::<Vec<f64>>();
        let (mut x, mut y, mut th) = (pick(v.x_cm), pick(v.y_cm), pick(v.theta_rad));
        for i in 0..x.len() {
            x[i] += rough_xy.sample(&mut rng);
            y[i] += rough_xy.sample(&mut rng);
            th[i] += rough_th.sample(&mut rng);
        }
        pf.set_poses(&x, &y, &th).expect("particle count");
        let m = pf.estimate().mean;
        per_scan.push((k, m));
        agreement.push((
            pf.beam_agreement(&geometry, m, r, 20.0),
            pf.beam_agreement(&geometry, m, r, 50.0),
        ));
        last_scan.clone_from(r);
    }
    let c = pf.estimate().cov;
    let run = Run {
        updates: agreement.len(),
        final_std: [c[0][0].sqrt(), c[1][1].sqrt(), c[2][2].sqrt()],
        seconds: start.elapsed().as_secs_f64(),
        filter: pf,
        last_scan,
        agreement,
    };
    (run, per_scan)
}

/// The map upside down (row y taken as row `height - 1 - y`): how the
/// project's reader (`robotlog::map`) orients a `wean.dat`-format file.
fn flip_rows(g: &OccupancyGrid) -> OccupancyGrid {
    let (w, h) = (g.width(), g.height());
    let occ = (0..w * h)
        .map(|i| g.occupancy_at(i % w, h - 1 - i / w))
        .collect();
    OccupancyGrid::new(w, h, g.resolution_cm(), occ).expect("valid map")
}

/// The timestamp of every event [`load_log`] returns, in order.
fn load_times(path: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(path).expect("read log");
    text.lines()
        .filter_map(|line| {
            let f: Vec<&str> = line.split_whitespace().collect();
            match f.first() {
                Some(&"O") if f.len() >= 5 => f[4].parse().ok(),
                Some(&"L") if f.len() >= 188 => f[187].parse().ok(),
                _ => None,
            }
        })
        .collect()
}

/// `demo.gt.csv`: `ts_s,x_cm,y_cm,theta_rad` per line.
fn load_truth(path: &Path) -> Vec<(f64, Pose2)> {
    let text = std::fs::read_to_string(path).expect("read ground truth");
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().expect("number")).collect();
            (v[0], Pose2::new(v[1], v[2], v[3]))
        })
        .collect()
}

fn nearest(truth: &[(f64, Pose2)], t: f64) -> Pose2 {
    let i = truth
        .partition_point(|&(ts, _)| ts < t)
        .min(truth.len() - 1);
    let j = i.saturating_sub(1);
    if (truth[j].0 - t).abs() < (truth[i].0 - t).abs() {
        truth[j].1
    } else {
        truth[i].1
    }
}

struct Run {
    filter: ParticleFilter,
    last_scan: Vec<f32>,
    seconds: f64,
    updates: usize,
    agreement: Vec<(f64, f64)>,
    final_std: [f64; 3],
}

/// Replays the log: predict on every odometry change, update on every scan.
fn localize(
    params: &Params,
    grid: &Arc<OccupancyGrid>,
    table: &Arc<RangeTable>,
    log: &[Event],
    seed: u64,
) -> Run {
    let mut pf =
        ParticleFilter::new(params, grid.clone(), table.clone(), seed).expect("valid params");
    let mut prev: Option<Pose2> = None;
    let mut last_scan = Vec::new();
    let mut agreement = Vec::new();
    let start = Instant::now();
    for e in log {
        let (odom, ranges) = match e {
            Event::Odometry(p) => (*p, None),
            Event::Laser(p, r) => (*p, Some(r)),
        };
        if let Some(pr) = prev {
            pf.predict(pr, odom);
        }
        prev = Some(odom);
        if let Some(r) = ranges {
            if pf.update(&ScanGeometry::wean(), r).skipped {
                continue;
            }
            last_scan.clone_from(r);
            let m = pf.estimate().mean;
            let w = ScanGeometry::wean();
            agreement.push((
                pf.beam_agreement(&w, m, r, 20.0),
                pf.beam_agreement(&w, m, r, 50.0),
            ));
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    let c = pf.estimate().cov;
    Run {
        updates: agreement.len(),
        final_std: [c[0][0].sqrt(), c[1][1].sqrt(), c[2][2].sqrt()],
        filter: pf,
        last_scan,
        seconds,
        agreement,
    }
}

fn report_run(seed: u64, r: &Run) {
    let n = r.agreement.len();
    let mean = |v: &[(f64, f64)], k: usize| {
        v.iter()
            .map(|a| if k == 0 { a.0 } else { a.1 })
            .sum::<f64>()
            / v.len().max(1) as f64
    };
    let e = r.filter.estimate();
    println!(
        "    seed {seed}: {} updates, {:.1} ms/scan; final mean ({:.0}, {:.0}) cm {:.0} deg, std ({:.1}, {:.1}) cm; a20 {:.2} a50 {:.2}",
        r.updates,
        r.seconds * 1e3 / r.updates.max(1) as f64,
        e.mean.x_cm,
        e.mean.y_cm,
        e.mean.theta_rad.to_degrees(),
        r.final_std[0],
        r.final_std[1],
        mean(&r.agreement[n / 2..], 0),
        mean(&r.agreement[n / 2..], 1),
    );
}

/// A filter with the same particles as `src` (weights reset) under `params`.
fn clone_cloud(
    src: &ParticleFilter,
    params: &Params,
    grid: &Arc<OccupancyGrid>,
    table: &Arc<RangeTable>,
) -> ParticleFilter {
    let mut pf = ParticleFilter::new(params, grid.clone(), table.clone(), 3).expect("valid params");
    let v = src.particles();
    pf.set_poses(v.x_cm, v.y_cm, v.theta_rad)
        .expect("same particle count");
    pf
}

enum Event {
    Odometry(Pose2),
    Laser(Pose2, Vec<f32>),
}

fn data_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("WEAN_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/wean"));
    if dir.join("wean.dat").is_file() && dir.join("robotdata1.log").is_file() {
        Some(dir)
    } else {
        println!(
            "skipping pf-core bench: no wean.dat / robotdata1.log in {} (set WEAN_DATA_DIR)",
            dir.display()
        );
        None
    }
}

/// `wean.dat`: header lines, `global_map[0]: W H`, then H lines of W values
/// (P(free), -1 unknown); line = y index, column = x index.
fn load_map(path: &Path) -> OccupancyGrid {
    let text = std::fs::read_to_string(path).expect("read wean.dat");
    let mut lines = text.lines();
    let (mut w, mut h, mut res) = (0usize, 0usize, 10.0f64);
    for line in lines.by_ref() {
        if let Some(v) = line.strip_prefix("robot_specifications->resolution") {
            res = v.trim().parse().expect("resolution");
        }
        if let Some(v) = line.strip_prefix("global_map[0]:") {
            let mut it = v
                .split_whitespace()
                .map(|s| s.parse::<usize>().expect("map size"));
            (w, h) = (it.next().expect("width"), it.next().expect("height"));
            break;
        }
    }
    let free: Vec<f32> = lines
        .flat_map(str::split_whitespace)
        .map(|s| s.parse().expect("map value"))
        .collect();
    assert_eq!(free.len(), w * h, "map values");
    OccupancyGrid::from_free_probability(w, h, res, &free).expect("valid map")
}

fn load_log(path: &Path) -> Vec<Event> {
    let text = std::fs::read_to_string(path).expect("read log");
    let mut out = Vec::new();
    for line in text.lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        let num = |i: usize| f[i].parse::<f64>().expect("number");
        match f.first() {
            Some(&"O") if f.len() >= 5 => {
                out.push(Event::Odometry(Pose2::new(num(1), num(2), num(3))))
            }
            Some(&"L") if f.len() >= 188 => {
                let ranges = (7..187).map(|i| num(i) as f32).collect();
                out.push(Event::Laser(Pose2::new(num(1), num(2), num(3)), ranges));
            }
            _ => {}
        }
    }
    out
}

/// The same particles in a pseudo-random order (the filter's uniform init
/// orders them by cell; this is the worst case for memory access).
fn shuffle(pf: &ParticleFilter) -> ParticleFilter {
    let v = pf.particles();
    let n = v.len();
    let mut order: Vec<usize> = (0..n).collect();
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    for i in (1..n).rev() {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        order.swap(i, (s % (i as u64 + 1)) as usize);
    }
    let pick = |a: &[f64]| order.iter().map(|&i| a[i]).collect::<Vec<f64>>();
    let mut out = pf.clone();
    out.set_poses(&pick(v.x_cm), &pick(v.y_cm), &pick(v.theta_rad))
        .expect("same count");
    out
}

/// The map with x and y swapped (file line index taken as x).
fn transpose(g: &OccupancyGrid) -> OccupancyGrid {
    let (w, h) = (g.width(), g.height());
    let occ = (0..w * h).map(|i| g.occupancy_at(i / h, i % h)).collect();
    OccupancyGrid::new(h, w, g.resolution_cm(), occ).expect("valid map")
}

fn best_of_n_builds(
    n: usize,
    threads: usize,
    grid: &OccupancyGrid,
    cfg: &RangeTableConfig,
) -> Duration {
    (0..n)
        .map(|_| pool(threads, || time(|| RangeTable::build(grid, cfg)).0))
        .min()
        .unwrap_or_default()
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

fn thread_counts(all: usize) -> Vec<usize> {
    if all > 1 { vec![1, all] } else { vec![1] }
}

fn pool<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> R {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool")
        .install(f)
}

fn time<R>(f: impl FnOnce() -> R) -> (Duration, R) {
    let t = Instant::now();
    let r = f();
    (t.elapsed(), r)
}

fn best_of(n: usize, mut f: impl FnMut()) -> Duration {
    f(); // warm-up
    (0..n).map(|_| time(&mut f).0).min().unwrap_or_default()
}

fn row(what: &str, threads: usize, value: impl std::fmt::Display) {
    let th = if threads == 0 {
        "-".to_string()
    } else {
        threads.to_string()
    };
    println!("{what:<62} {th:>7} {value:>22}");
}

fn secs(d: Duration) -> String {
    format!("{:.3} s", d.as_secs_f64())
}

fn ms(d: Duration) -> String {
    format!("{:.3} ms", d.as_secs_f64() * 1e3)
}

fn peak_rss_kb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
}
