//! End-to-end tests of `pf-replay simulate` and the shipped demo: the output is valid and
//! reproducible, it agrees with the map and with its own robotlog text, it looks like the
//! real Wean logs, and the filter localizes on it (accuracy against ground truth).

// The helpers below are test code too (clippy.toml only exempts `#[test]` functions).
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use pf_eval::accuracy::{self, Accuracy, StampedPose};
use pf_msgs::custom::{RawLaser, RawOdometry};
use pf_msgs::foxglove::{FrameTransforms, Grid, LaserScan, PoseInFrame};
use pf_msgs::{MessageReader, topics};
use pf_sim::stats;
use robotlog::{LogReader, ReadOptions, Record};

use crate::support::simulate;

/// The channels a simulation must hold (`--require-topic` of mcap-check).
const SIM_TOPICS: &[&str] = &[
    "/map:foxglove.Grid",
    "/odom:foxglove.PoseInFrame",
    "/scan:foxglove.LaserScan",
    "/tf:foxglove.FrameTransforms",
    "/robotlog/odometry:robotlog.Odometry",
    "/robotlog/laser:robotlog.Laser",
    "/ground_truth:foxglove.PoseInFrame",
];

fn demo_dir() -> PathBuf {
    pf_tests::workspace_root().join("data/demo")
}

fn demo_map() -> PathBuf {
    demo_dir().join("demo_map.dat")
}

/// `(topic, log time, data)` of every message, in log-time order.
fn messages(path: &Path) -> Vec<(String, u64, Vec<u8>)> {
    MessageReader::open(path)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.topic().to_owned(), m.log_time_ns, m.data.to_vec())
        })
        .collect()
}

fn decoded<M: pf_msgs::Message>(data: &[u8]) -> M {
    serde_json::from_slice(data).unwrap()
}

fn records(log: &Path) -> Vec<Record> {
    let mut reader = LogReader::open(log, ReadOptions::default()).unwrap();
    let mut out = Vec::new();
    while let Some(e) = reader.next_entry().unwrap() {
        out.push(e.record);
    }
    out
}

#[test]
fn same_seed_same_bytes_and_every_scenario_passes_mcap_check() {
    let dir = pf_tests::output_dir("simulate");
    let a = dir.join("nominal-a.mcap");
    let b = dir.join("nominal-b.mcap");
    simulate(&demo_map(), &a, &["--seed", "5", "--duration", "20"]);
    simulate(
        &demo_map(),
        &b,
        &[
            "--seed",
            "5",
            "--duration",
            "20",
            "--robotlog",
            dir.join("b.log").to_str().unwrap(),
        ],
    );
    assert!(
        std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
        "same seed, different bytes"
    );
    let c = dir.join("nominal-c.mcap");
    simulate(&demo_map(), &c, &["--seed", "6", "--duration", "20"]);
    assert!(
        std::fs::read(&a).unwrap() != std::fs::read(&c).unwrap(),
        "another seed, same bytes"
    );
    pf_tests::assert_mcap_check(&a, SIM_TOPICS);
    for scenario in ["symmetric", "kidnap"] {
        let out = dir.join(&format!("{scenario}.mcap"));
        simulate(
            &demo_map(),
            &out,
            &["--scenario", scenario, "--duration", "30"],
        );
        pf_tests::assert_mcap_check(&out, SIM_TOPICS);
    }
}

#[test]
fn ground_truth_at_every_reading_and_the_text_converts_to_the_same_channels() {
    let dir = pf_tests::output_dir("simulate-text");
    let sim = dir.join("sim.mcap");
    let log = dir.join("sim.log");
    let gt = dir.join("sim.gt.csv");
    simulate(
        &demo_map(),
        &sim,
        &[
            "--duration",
            "30",
            "--robotlog",
            log.to_str().unwrap(),
            "--ground-truth",
            gt.to_str().unwrap(),
        ],
    );
    let sim_messages = messages(&sim);

    // /ground_truth: one pose per odometry and scan reading, at its time, in frame map,
    // the same as the CSV's.
    let times = |topic: &str| -> Vec<u64> {
        sim_messages
            .iter()
            .filter(|m| m.0 == topic)
            .map(|m| m.1)
            .collect()
    };
    let mut reading_times = [times(topics::ODOM), times(topics::SCAN)].concat();
    reading_times.sort();
    assert_eq!(times(topics::GROUND_TRUTH), reading_times);
    let truth = accuracy::read_ground_truth(&sim).unwrap();
    let truth_csv = accuracy::read_ground_truth_csv(&gt).unwrap();
    assert_eq!(truth.len(), truth_csv.len());
    for (a, b) in truth.iter().zip(&truth_csv) {
        assert_eq!(a.time_ns, b.time_ns);
        assert!((a.x_m() - b.x_m()).abs() < 1e-7 && (a.y_m() - b.y_m()).abs() < 1e-7);
        assert!(pf_core::angle_diff(a.yaw_rad(), b.yaw_rad()).abs() < 1e-5);
    }
    let first: PoseInFrame = MessageReader::open(&sim)
        .unwrap()
        .map(|m| m.unwrap())
        .find(|m| m.topic() == topics::GROUND_TRUTH)
        .unwrap()
        .decode()
        .unwrap();
    assert_eq!(first.frame_id, "map");

    // Converting the text gives exactly the simulation's converter channels.
    let converted = dir.join("converted.mcap");
    robotlog2mcap::convert(&robotlog2mcap::ConvertOptions {
        log: log.clone(),
        map: Some(demo_map()),
        output: converted.clone(),
        lenient: false,
        compression: pf_msgs::Compression::Zstd,
        progress: false,
    })
    .unwrap();
    let without_truth: Vec<_> = sim_messages
        .into_iter()
        .filter(|m| m.0 != topics::GROUND_TRUTH)
        .collect();
    let conv = messages(&converted);
    assert_eq!(without_truth.len(), conv.len());
    // The same messages (decoded: the converter's JSON spells `2.0` as `2`).
    for (a, b) in without_truth.iter().zip(&conv) {
        assert_eq!((&a.0, a.1), (&b.0, b.1));
        let same = match a.0.as_str() {
            topics::SCAN => decoded::<LaserScan>(&a.2) == decoded::<LaserScan>(&b.2),
            topics::ODOM => decoded::<PoseInFrame>(&a.2) == decoded::<PoseInFrame>(&b.2),
            topics::TF | topics::TF_STATIC => {
                decoded::<FrameTransforms>(&a.2) == decoded::<FrameTransforms>(&b.2)
            }
            topics::RAW_ODOMETRY => decoded::<RawOdometry>(&a.2) == decoded::<RawOdometry>(&b.2),
            topics::RAW_LASER => decoded::<RawLaser>(&a.2) == decoded::<RawLaser>(&b.2),
            topics::MAP => decoded::<Grid>(&a.2) == decoded::<Grid>(&b.2),
            other => panic!("unexpected topic {other}"),
        };
        assert!(
            same,
            "{} at {} ns differs from the converted text's",
            a.0, a.1
        );
    }

    // And the way back rebuilds the text, verified against the hash the simulator recorded.
    let back = dir.join("back.log");
    let report = robotlog2mcap::export(&robotlog2mcap::ExportOptions {
        input: sim.clone(),
        output: back.clone(),
        map_out: None,
        progress: false,
    })
    .unwrap();
    assert_eq!(report.verified, Some(true));
    assert_eq!(std::fs::read(&back).unwrap(), std::fs::read(&log).unwrap());
}

#[test]
fn scans_agree_with_the_map_at_the_true_pose_and_the_path_keeps_clear_of_walls() {
    let dir = pf_tests::output_dir("simulate-geometry");
    let sim = dir.join("sim.mcap");
    simulate(&demo_map(), &sim, &["--duration", "60", "--seed", "3"]);
    let (_, grid) = pf_sim::load_map(&demo_map()).unwrap();
    let sim_params = pf_sim::SimParams::default();
    let laser = pf_sim::laser::LaserSim::new(&grid, &sim_params.laser);
    let world = pf_sim::route::World::new(&grid, 0.2, &sim_params.drive).unwrap();
    let truth = accuracy::read_ground_truth(&sim).unwrap();
    let at = |t: u64| truth.iter().find(|p| p.time_ns == t).copied().unwrap();
    let (mut close, mut beams) = (0usize, 0usize);
    for m in MessageReader::open(&sim).unwrap() {
        let m = m.unwrap();
        if m.topic() != topics::SCAN {
            continue;
        }
        let scan: LaserScan = m.decode().unwrap();
        let t = at(m.log_time_ns);
        let pose = pf_core::Pose2::new(t.x_m() * 100.0, t.y_m() * 100.0, t.yaw_rad());
        let expected = laser.expected_ranges(pose);
        for (z_m, e_cm) in scan.ranges.iter().zip(expected) {
            assert!(
                ((z_m * 100.0).round() - z_m * 100.0).abs() < 1e-9,
                "whole centimetres"
            );
            close += usize::from((z_m * 100.0 - e_cm).abs() <= 20.0);
            beams += 1;
        }
    }
    // p_hit = 0.965 with sigma 4 cm: about 96% of the beams are within 20 cm.
    let fraction = close as f64 / beams as f64;
    assert!(
        fraction > 0.94,
        "only {fraction:.3} of the beams match the map at the true pose"
    );
    // The robot keeps the minimum clearance (checked between the samples too by the planner).
    for p in &truth {
        let c = world.clearance.at_point(p.x_m() * 100.0, p.y_m() * 100.0);
        assert!(
            c >= sim_params.drive.min_clearance_cm - 10.0,
            "{p:?} is {c} cm from a wall"
        );
    }
}

#[test]
fn odometry_drifts_in_its_own_frame_and_kidnap_moves_only_the_truth() {
    let dir = pf_tests::output_dir("simulate-odometry");
    let sim = dir.join("kidnap.mcap");
    let log = dir.join("kidnap.log");
    simulate(
        &demo_map(),
        &sim,
        &[
            "--scenario",
            "kidnap",
            "--duration",
            "60",
            "--robotlog",
            log.to_str().unwrap(),
        ],
    );
    let truth = accuracy::read_ground_truth(&sim).unwrap();
    let odom: Vec<(f64, f64, f64)> = records(&log)
        .iter()
        .map(|r| {
            let p = r.robot_pose();
            (p.x_cm, p.y_cm, p.theta_rad)
        })
        .collect();
    assert_eq!(odom.len(), truth.len());
    let step = |a: (f64, f64), b: (f64, f64)| (b.0 - a.0).hypot(b.1 - a.1);
    let truth_jumps: Vec<f64> = truth
        .windows(2)
        .map(|w| step((w[0].x_m(), w[0].y_m()), (w[1].x_m(), w[1].y_m())))
        .filter(|&d| d > 1.0)
        .collect();
    assert_eq!(truth_jumps.len(), 1, "one kidnap: {truth_jumps:?}");
    assert!(truth_jumps[0] >= 10.0, "{truth_jumps:?}");
    let odom_max_step = odom
        .windows(2)
        .map(|w| step((w[0].0, w[0].1), (w[1].0, w[1].1)))
        .fold(0.0, f64::max);
    assert!(odom_max_step < 10.0, "odometry jumped {odom_max_step} cm");
    // The odometry frame is rotated and offset from the map...
    let (t0, o0) = (truth[0], odom[0]);
    let rotation = pf_core::angle_diff(o0.2, t0.yaw_rad());
    assert!((o0.0 / 100.0 - t0.x_m()).abs() > 0.5 || (o0.1 / 100.0 - t0.y_m()).abs() > 0.5);
    // ...and, mapped onto the truth at the start, drifts: before the kidnap the odometry's
    // idea of the path differs from the truth by more than a centimetre but a few percent of
    // the distance at most.
    let before: Vec<usize> = (0..truth.len())
        .take_while(|&i| {
            i == 0
                || step(
                    (truth[i - 1].x_m(), truth[i - 1].y_m()),
                    (truth[i].x_m(), truth[i].y_m()),
                ) <= 1.0
        })
        .collect();
    let last = *before.last().unwrap();
    let (s, c) = (-rotation).sin_cos();
    let (dx, dy) = ((odom[last].0 - o0.0) / 100.0, (odom[last].1 - o0.1) / 100.0);
    let (mx, my) = (t0.x_m() + c * dx - s * dy, t0.y_m() + s * dx + c * dy);
    let drift = (mx - truth[last].x_m()).hypot(my - truth[last].y_m());
    let distance: f64 = truth[..=last]
        .windows(2)
        .map(|w| step((w[0].x_m(), w[0].y_m()), (w[1].x_m(), w[1].y_m())))
        .sum();
    assert!(
        drift > 0.01 && drift < 0.05 * distance + 0.05,
        "drift {drift} m over {distance} m"
    );
}

#[test]
fn the_symmetric_scenario_starts_along_a_long_corridor() {
    let dir = pf_tests::output_dir("simulate-symmetric");
    let sim = dir.join("symmetric.mcap");
    simulate(
        &demo_map(),
        &sim,
        &["--scenario", "symmetric", "--duration", "10"],
    );
    let (_, grid) = pf_sim::load_map(&demo_map()).unwrap();
    let t = accuracy::read_ground_truth(&sim).unwrap()[0];
    let ray = |a: f64| {
        pf_core::cast_ray(
            &grid,
            t.x_m() * 100.0,
            t.y_m() * 100.0,
            t.yaw_rad() + a,
            8183.0,
            0.5,
        )
    };
    let pi = std::f64::consts::PI;
    assert!(
        ray(0.0) > 800.0 && ray(pi) > 800.0,
        "ahead {} behind {}",
        ray(0.0),
        ray(pi)
    );
    assert!(ray(pi / 2.0) + ray(-pi / 2.0) < 350.0);
}

/// `pf-replay run SIM -o RUN` with the default parameters and filter seed `seed`, no
/// snapshots, the range table cached in `cache`.
fn replay(sim: &Path, run: &Path, cache: &Path, seed: &str, extra: &[&str]) {
    let code = pf_replay::cli::run_from_args(
        [
            "pf-replay",
            "run",
            sim.to_str().unwrap(),
            "-o",
            run.to_str().unwrap(),
            "--quiet",
            "--seed",
            seed,
            "--snapshot-every",
            "0",
            "--cache-dir",
            cache.to_str().unwrap(),
        ]
        .into_iter()
        .chain(extra.iter().copied()),
    )
    .expect("run");
    assert_eq!(code, std::process::ExitCode::SUCCESS);
}

/// Issue 11 item 6 ("global localization that does not commit early"): on the `twin` floor
/// plan the symmetric start has an exact look-alike (the same pose turned 180 degrees about
/// the building's centre) that the 8 m laser cannot tell apart until the cabinets of the
/// south corridor come into sight. With the default filter every seed keeps both places as
/// hypotheses through the first 5 s, drops the wrong one once the cabinets separate them,
/// and ends at the right one (converged within 40 s, then the nominal RMSE bound). Seeds
/// 1-3, the first ones (their first estimate is on the wrong twin for seeds 2 and 3).
#[test]
fn the_twin_start_keeps_both_look_alikes_until_the_cabinets_separate_them() {
    use pf_msgs::custom::FilterStats;
    let dir = pf_tests::output_dir("simulate-twin");
    let map = dir.join("twin_map.dat");
    let code = pf_replay::cli::run_from_args([
        "pf-replay",
        "map",
        "floorplan",
        "--layout",
        "twin",
        "-o",
        map.to_str().unwrap(),
    ])
    .expect("map floorplan");
    assert_eq!(code, std::process::ExitCode::SUCCESS);
    for seed in 1u64..=3 {
        let sim = dir.join(&format!("twin-{seed}.sim.mcap"));
        let run = dir.join(&format!("twin-{seed}.pf.mcap"));
        let s = seed.to_string();
        simulate(
            &map,
            &sim,
            &["--scenario", "symmetric", "--seed", &s, "--duration", "45"],
        );
        replay(&sim, &run, &dir.join("table-cache"), &s, &[]);
        let stats: Vec<(u64, u64)> = pf_msgs::MessageReader::open(&run)
            .unwrap()
            .map(Result::unwrap)
            .filter(|m| m.topic() == topics::PF_STATS)
            .map(|m| {
                let st = m.decode::<FilterStats>().unwrap();
                (m.log_time_ns, st.hypotheses)
            })
            .collect();
        let truth = accuracy::read_ground_truth(&sim).unwrap();
        let start = truth[0].time_ns;
        let early: Vec<u64> = stats
            .iter()
            .filter(|&&(t, _)| t < start + 5_000_000_000)
            .map(|&(_, h)| h)
            .collect();
        assert!(
            early.len() >= 20 && early.iter().all(|&h| h >= 2),
            "seed {seed}: hypotheses over the first 5 s {early:?}"
        );
        assert_eq!(
            stats.last().map(|&(_, h)| h),
            Some(1),
            "seed {seed}: the look-alike is still tracked at the end"
        );
        let est = accuracy::read_poses(&run, topics::PF_POSE).unwrap();
        let a = accuracy::evaluate(&truth, &est, start, u64::MAX);
        println!("twin seed {seed}: {}", a.describe());
        assert!(a.meets(40.0), "seed {seed}: {}", a.describe());
    }
}

/// The Wean logs' figures the simulated ones are checked against, from all five logs.
fn real_stats() -> Option<Vec<stats::LogStats>> {
    let dir = pf_tests::wean_dir()?;
    Some(
        (1..=5)
            .map(|i| stats::of_file(&dir.join(format!("robotdata{i}.log"))).unwrap())
            .collect(),
    )
}

#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn simulated_logs_look_like_the_wean_logs() {
    let Some(real) = real_stats() else { return };
    let Some(wean) = pf_tests::wean_dir() else {
        return;
    };
    let dir = pf_tests::output_dir("simulate-stats");
    let log = dir.join("wean-sim.log");
    simulate(
        &wean.join("wean.dat"),
        &dir.join("wean-sim.mcap"),
        &["--duration", "180", "--robotlog", log.to_str().unwrap()],
    );
    let sim = stats::of_records("simulated", &records(&log));
    let mut all = vec![sim.clone()];
    all.extend(real.iter().cloned());
    println!("{}", stats::table(&all));
    let range = |f: &dyn Fn(&stats::LogStats) -> f64| {
        let v: Vec<f64> = real.iter().map(f).collect();
        (
            v.iter().copied().fold(f64::INFINITY, f64::min),
            v.iter().copied().fold(0.0, f64::max),
        )
    };
    let within = |name: &str, f: &dyn Fn(&stats::LogStats) -> f64, slack: f64| {
        let (lo, hi) = range(f);
        let v = f(&sim);
        assert!(
            v >= lo * (1.0 - slack) && v <= hi * (1.0 + slack),
            "{name}: simulated {v}, real {lo}..{hi}"
        );
    };
    within("odometry interval", &|s| s.odometry_dt_median_s, 0.05);
    within("scan interval (median)", &|s| s.laser_dt_median_s, 0.05);
    within("speed median", &|s| s.speed_median_cm_s, 0.05);
    within("speed p90", &|s| s.speed_p90_cm_s, 0.05);
    within("step length jitter", &|s| s.step_length_jitter_cm, 0.15);
    within("step heading jitter", &|s| s.step_heading_jitter_rad, 0.25);
    within("range median", &|s| s.range_p50_cm, 0.15);
    within("range p10", &|s| s.range_p10_cm, 0.15);
    within("max-range fraction", &|s| s.range_histogram[6], 0.5);
    // The whole histogram: total variation distance to each real log's.
    for r in &real {
        let tv: f64 = sim
            .range_histogram
            .iter()
            .zip(&r.range_histogram)
            .map(|(a, b)| (a - b).abs())
            .sum::<f64>()
            / 2.0;
        assert!(tv < 0.15, "range histogram {tv:.3} from {}'s", r.name);
    }
}

/// Simulates a nominal run, replays it with the default parameters and evaluates it.
fn replay_accuracy(map: &Path, name: &str, seed: u64, duration_s: u32) -> Accuracy {
    let dir = pf_tests::output_dir("simulate-accuracy");
    let sim = dir.join(&format!("{name}-{seed}.sim.mcap"));
    let run = dir.join(&format!("{name}-{seed}.pf.mcap"));
    let (seed_s, duration) = (seed.to_string(), duration_s.to_string());
    simulate(map, &sim, &["--seed", &seed_s, "--duration", &duration]);
    // Filter seed 0, `pf-replay run`'s default.
    replay(&sim, &run, &dir.join("table-cache"), "0", &[]);
    let truth = accuracy::read_ground_truth(&sim).unwrap();
    let estimates = accuracy::read_poses(&run, topics::PF_POSE).unwrap();
    let start = truth[0].time_ns;
    accuracy::evaluate(&truth, &estimates, start, u64::MAX)
}

/// Simulates `scenario` on the Wean map (simulator seed `seed`, `duration_s`) into output
/// folder `dir`, replays it with the default filter but `sensor.model=likelihood_field` (filter
/// seed `seed`) and evaluates it from the first ground-truth pose.
fn field_on_wean(wean: &Path, dir: &str, scenario: &str, seed: &str, duration_s: &str) -> Accuracy {
    let dir = pf_tests::output_dir(dir);
    let sim = dir.join(&format!("wean-{scenario}-{seed}.sim.mcap"));
    let run = dir.join(&format!("wean-{scenario}-{seed}.pf.mcap"));
    simulate(
        &wean.join("wean.dat"),
        &sim,
        &[
            "--scenario",
            scenario,
            "--seed",
            seed,
            "--duration",
            duration_s,
        ],
    );
    let field = ["--set", "sensor.model=likelihood_field"];
    replay(&sim, &run, &dir.join("table-cache"), seed, &field);
    let truth = accuracy::read_ground_truth(&sim).unwrap();
    let est = accuracy::read_poses(&run, topics::PF_POSE).unwrap();
    accuracy::evaluate(&truth, &est, truth[0].time_ns, u64::MAX)
}

/// Regression (issue 11, the likelihood field's nominal bound): the simulated Wean `nominal`
/// run of seed 8 drives, at 55-70 s, a strip of free cells between a 7 m grey area and unknown
/// space. The field's fit at the true pose used to dip there (free-space points in grey cells
/// paid as in walls, endpoints on the unknown border scored the floor), the recovery's search
/// fired at 58.5 s and moved the estimate 24 m. With the defaults (`sensor.lf_free_grey_cm` 0,
/// `sensor.lf_unknown_is_obstacle`) the field converges within 20 s and stays within the
/// nominal bound (RMSE at most 0.10 m and 3 degrees) to the end. 70 s of simulation, a 2,000-
/// particle field run: about 2 s of CPU.
#[test]
fn the_likelihood_field_stays_localized_beside_the_wean_maps_grey_and_unknown_space() {
    let Some(wean) = pf_tests::wean_dir() else {
        return;
    };
    let a = field_on_wean(&wean, "simulate-field-grey", "nominal", "8", "70");
    println!("wean nominal seed 8, field: {}", a.describe());
    assert!(a.meets(20.0), "{}", a.describe());
    assert!(
        a.translation_rmse_m <= 0.10 && a.heading_rmse_deg <= 3.0,
        "{}",
        a.describe()
    );
}

/// Regression (issue 11, the likelihood field on Wean `symmetric`, 6/10 localized by 60 s):
/// the scenario's laser reaches 8 m, and a beam with nothing within reach reads its no-return
/// value blurred by the range noise (81.79-81.82 m against the 81.83 m maximum). The field
/// scored those as readings: their free-space point half way (40.9 m out) is in a wall at the
/// truth and in free space at a look-alike 18 m south, which won the first scan by 22 nats, and
/// seed 5 stayed 18 m off until 57 s. Readings within `NEAR_MAX_SIGMAS` sigma_hit of the maximum
/// are now skipped as no-return readings: converged within 5 s (2.5 s), nominal RMSE
/// bound after. 15 s of simulation, a 2,000-particle field run: about 1 s of CPU.
#[test]
fn the_likelihood_field_skips_near_max_readings_and_finds_the_symmetric_wean_start() {
    let Some(wean) = pf_tests::wean_dir() else {
        return;
    };
    let a = field_on_wean(&wean, "simulate-field-symmetric", "symmetric", "5", "15");
    println!("wean symmetric seed 5, field: {}", a.describe());
    assert!(a.meets(5.0), "{}", a.describe());
}

/// Seeds of the accuracy tests: the first few, not chosen.
const ACCURACY_SEEDS: [u64; 3] = [1, 2, 3];

fn assert_localizes(map: &Path, name: &str) {
    let mut failures = Vec::new();
    for seed in ACCURACY_SEEDS {
        let a = replay_accuracy(map, name, seed, 60);
        println!("{name} seed {seed}: {}", a.describe());
        if !a.meets(20.0) {
            failures.push(format!("seed {seed}: {}", a.describe()));
        }
    }
    assert!(failures.is_empty(), "{name}: {failures:#?}");
}

/// The bound on nominal runs of the demo map: converged (error < 0.5 m for good)
/// within 20 s, then translation RMSE <= 0.15 m and heading RMSE <= 3 deg, for every seed,
/// from the default uniform start (pf-core's large initial set plus roughening).
#[test]
fn localizes_on_nominal_runs_of_the_demo_map() {
    assert_localizes(&demo_map(), "demo");
}

/// The bound on nominal runs of the Wean map.
#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn localizes_on_nominal_runs_of_the_wean_map() {
    let Some(wean) = pf_tests::wean_dir() else {
        return;
    };
    assert_localizes(&wean.join("wean.dat"), "wean");
}

/// Replays a simulated run through pf-core directly, starting from a Gaussian (1 m, 10 deg)
/// around the true start pose, with the default parameters: the tracking half of the bound.
fn tracking_accuracy(map: &Path, seed: u64) -> Accuracy {
    use pf_core::{Params, ParticleFilter, Pose2, RangeTable, RangeTableConfig};
    use pf_sim::{Scenario, SimParams};
    let (_, grid) = pf_sim::load_map(map).unwrap();
    let sim =
        pf_sim::simulate(&grid, &SimParams::default(), Scenario::Nominal, 60.0, seed).unwrap();
    let params = Params::default();
    let grid = std::sync::Arc::new(grid);
    let table = std::sync::Arc::new(RangeTable::build(
        &grid,
        &RangeTableConfig::from_params(&params),
    ));
    let mut pf = ParticleFilter::new(&params, grid, table, 0).unwrap();
    let start = sim.records[0].truth;
    pf.init_gaussian(
        start,
        [
            [100.0 * 100.0, 0.0, 0.0],
            [0.0, 100.0 * 100.0, 0.0],
            [0.0, 0.0, 0.03],
        ],
    );
    let (mut truth, mut estimates) = (Vec::new(), Vec::new());
    let mut previous: Option<Pose2> = None;
    let stamped =
        |t: u64, p: Pose2| StampedPose::planar(t, p.x_cm / 100.0, p.y_cm / 100.0, p.theta_rad);
    for r in &sim.records {
        let time_ns = r.time_us * 1000;
        truth.push(stamped(time_ns, r.truth));
        let p = r.record.robot_pose();
        let odom = Pose2::new(p.x_cm, p.y_cm, p.theta_rad);
        if let Some(prev) = previous.filter(|&q| q != odom) {
            pf.predict(prev, odom);
        }
        previous = Some(odom);
        if let Record::Laser(l) = &r.record {
            let ranges: Vec<f32> = l.ranges_cm.iter().map(|&z| z as f32).collect();
            pf.update(&pf_core::ScanGeometry::wean(), &ranges);
            estimates.push(stamped(time_ns, pf.estimate().mean));
        }
    }
    accuracy::evaluate(&truth, &estimates, truth[0].time_ns, u64::MAX)
}

fn assert_tracks(map: &Path, name: &str) {
    for seed in ACCURACY_SEEDS {
        let a = tracking_accuracy(map, seed);
        println!("{name} seed {seed}, tracking: {}", a.describe());
        assert!(a.meets(20.0), "{name} seed {seed}: {}", a.describe());
    }
}

/// Held in CI: started near the truth, the filter tracks simulated runs within the issue's
/// RMSE bound (a check of simulator and filter agreeing on maps, frames, beams and noise).
#[test]
fn tracks_nominal_runs_of_the_demo_map_from_the_true_start() {
    assert_tracks(&demo_map(), "demo");
}

#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn tracks_nominal_runs_of_the_wean_map_from_the_true_start() {
    let Some(wean) = pf_tests::wean_dir() else {
        return;
    };
    assert_tracks(&wean.join("wean.dat"), "wean");
}

/// Not a CI test: the same figures for every scenario, map and seed, printed.
/// `PF_SIM_SEEDS=1,2,3,4,5 PF_SIM_DURATION=120 cargo test --release -p pf-tests --test
/// simulate -- --ignored scenario_report --nocapture`
#[test]
#[ignore]
fn scenario_report() {
    let env = |k: &str, d: &str| std::env::var(k).unwrap_or_else(|_| d.to_owned());
    let seeds: Vec<u64> = env("PF_SIM_SEEDS", "1,2,3,4,5")
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    let duration: u32 = env("PF_SIM_DURATION", "120").parse().unwrap();
    let mut maps = vec![("demo", demo_map())];
    if let Some(w) = pf_tests::wean_dir() {
        maps.push(("wean", w.join("wean.dat")));
    }
    let dir = pf_tests::output_dir("simulate-report");
    for (name, map) in &maps {
        for scenario in ["nominal", "symmetric", "kidnap"] {
            let mut met = 0;
            for &seed in &seeds {
                let sim = dir.join(&format!("{name}-{scenario}-{seed}.sim.mcap"));
                let run = dir.join(&format!("{name}-{scenario}-{seed}.pf.mcap"));
                let (s, d) = (seed.to_string(), duration.to_string());
                simulate(
                    map,
                    &sim,
                    &["--scenario", scenario, "--seed", &s, "--duration", &d],
                );
                // Filter seed 0, `pf-replay run`'s default.
                replay(&sim, &run, &dir.join("table-cache"), "0", &[]);
                let truth = accuracy::read_ground_truth(&sim).unwrap();
                let est = accuracy::read_poses(&run, topics::PF_POSE).unwrap();
                let whole = accuracy::evaluate(&truth, &est, truth[0].time_ns, u64::MAX);
                met += usize::from(whole.meets(20.0));
                let mut line = format!("{name} {scenario} seed {seed}: {}", whole.describe());
                if scenario == "kidnap" {
                    let k = kidnap_time(&truth);
                    let before = accuracy::evaluate(&truth, &est, truth[0].time_ns, k);
                    let after = accuracy::evaluate(&truth, &est, k, u64::MAX);
                    line = format!(
                        "{line}\n    before the kidnap: {}\n    after it (from the kidnap): {}",
                        before.describe(),
                        after.describe()
                    );
                }
                println!("{line}");
            }
            println!(
                "{name} {scenario}: {met}/{} runs meet the bound\n",
                seeds.len()
            );
        }
    }
}

/// Held in CI, the cheapest of the recovery measurements (`docs/localization.md`, "Recovery"),
/// issue 11's bound
/// on it: on simulated 60 s kidnap runs of the demo map (carried at least 10 m at 30 s), seeds
/// 1-10, the default filter (recovery on) is localized before the jump on every seed
/// and re-converges within 20 s of it (error below 0.5 m for good, then the nominal RMSE bound)
/// on at least 9 of the 10.
#[test]
fn recovery_finds_the_robot_again_after_a_simulated_kidnap() {
    let dir = pf_tests::output_dir("simulate-kidnap");
    let mut recovered = Vec::new();
    let mut lost = Vec::new();
    for seed in 1u64..=10 {
        let sim = dir.join(&format!("demo-kidnap-{seed}.sim.mcap"));
        let run = dir.join(&format!("demo-kidnap-{seed}.pf.mcap"));
        let s = seed.to_string();
        simulate(
            &demo_map(),
            &sim,
            &["--scenario", "kidnap", "--seed", &s, "--duration", "60"],
        );
        replay(&sim, &run, &dir.join("table-cache"), &s, &[]);
        let truth = accuracy::read_ground_truth(&sim).unwrap();
        let est = accuracy::read_poses(&run, topics::PF_POSE).unwrap();
        let k = kidnap_time(&truth);
        assert!(k < u64::MAX, "seed {seed}: no kidnap in the ground truth");
        let before = accuracy::evaluate(&truth, &est, truth[0].time_ns, k);
        let after = accuracy::evaluate(&truth, &est, k, u64::MAX);
        println!(
            "seed {seed}: before {}; after {}",
            before.describe(),
            after.describe()
        );
        assert!(
            before.meets(20.0),
            "seed {seed} before the kidnap: {}",
            before.describe()
        );
        if after.meets(20.0) {
            recovered.push(seed);
        } else {
            lost.push(format!("seed {seed}: {}", after.describe()));
        }
    }
    assert!(
        recovered.len() >= 9,
        "{} of 10 re-converged within 20 s of the kidnap; lost: {lost:?}",
        recovered.len()
    );
}

/// The time of the one jump in a ground truth, ns.
fn kidnap_time(truth: &[StampedPose]) -> u64 {
    truth
        .windows(2)
        .find(|w| (w[1].x_m() - w[0].x_m()).hypot(w[1].y_m() - w[0].y_m()) > 1.0)
        .map_or(u64::MAX, |w| w[1].time_ns)
}

#[test]
fn the_shipped_demo_data_is_what_the_generator_makes() {
    let dir = pf_tests::output_dir("demo-data");
    let fresh = dir.join("data");
    pf_replay::demo::data::regenerate(&fresh, &dir.join("scratch.sim.mcap"), true).unwrap();
    for name in ["demo_map.dat", "demo.log", "demo.gt.csv"] {
        let shipped = std::fs::read(demo_dir().join(name)).unwrap();
        let made = std::fs::read(fresh.join(name)).unwrap();
        assert!(
            shipped == made,
            "data/demo/{name} differs from what `pf-replay demo --regenerate` makes: regenerate and \
             commit it"
        );
    }
}

#[test]
fn the_demo_runs_on_a_fresh_checkout() {
    let dir = pf_tests::output_dir("demo");
    let args = pf_replay::demo::DemoArgs {
        data: Some(demo_dir()),
        out: dir.path.clone(),
        regenerate: false,
        seed: 0,
        threads: None,
        quiet: true,
    };
    let report = pf_replay::demo::run_demo(&args).unwrap();
    assert!(report.run_output.is_file());
    pf_tests::assert_mcap_check(
        &dir.join("demo.gt.mcap"),
        &["/ground_truth:foxglove.PoseInFrame", "/map:foxglove.Grid"],
    );
    assert!(report.accuracy.estimates > 800, "{:?}", report.accuracy);
}
