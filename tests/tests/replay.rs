//! End-to-end tests of `pf-replay run` on a converted Wean log: where it localizes with the
//! Wean preset (`data/params.wean.json`: the default filter, multi-hypothesis tracking with
//! KLD-sampling, plus the Wean map's calibration, its thinned walls and the range bias;
//! the report's Table 1 is `data/params.report.json`), that three seeds agree on
//! robotdata2, 3 and 5, that the `/odom` path and `--map` give the same answer as the raw
//! records and `/map`, output options, the shipped Foxglove layout. (`replay_ci.rs` holds the thread-count, mcap-check,
//! error and seed-agreement tests.) The multi-log, multi-seed survey is a
//! `pf-replay sweep` (README, "Sweeps").

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used)]

use crate::support;

use std::process::ExitCode;

use pf_msgs::topics;
use support::*;

/// `--params data/params.wean.json`.
fn wean_preset() -> String {
    pf_tests::workspace_root()
        .join("data/params.wean.json")
        .display()
        .to_string()
}

/// Where robotdata1 ends (m): the place every seed of the Wean preset converges to, and
/// the best match of the log's first scan in an exhaustive search over the whole map (10 cm,
/// 1 degree). Not ground truth (there is none for these logs): a regression bound. Before
/// the multi-hypothesis filter, runs ended in look-alike corridors 6-25 m away.
const ROBOTDATA1_FINAL_M: (f64, f64) = (41.38, 40.16);

#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn the_wean_preset_puts_robotdata1_at_the_reference_place_in_free_space() {
    let out = pf_tests::output_dir("replay-wean-default");
    let Some(input) = convert_wean_log("robotdata1.log", &out.path) else {
        return;
    };
    let output = out.join("robotdata1.wean.mcap");
    let preset = wean_preset();
    let code = run_replay(&input, &output, &["--params", &preset]).unwrap();
    assert_eq!(code, ExitCode::SUCCESS);
    let track = read_track(&output);
    let map = read_map(&input);
    assert_ends_near(&track, ROBOTDATA1_FINAL_M, "robotdata1");
    // Converged after 20 s, in free space from then on, and the scans agree with the map.
    let from = track.index_after(20.0);
    assert_eq!(free_fraction(&track, &map, from, 0.8), 1.0);
    let std = track.position_std_m[from..]
        .iter()
        .copied()
        .fold(0.0, f64::max);
    assert!(std < 0.5, "position std up to {std:.2} m after 20 s");
    let agreement = mean_from(&track.beam_agreement, from);
    assert!(agreement > 0.5, "mean beam agreement {agreement:.2}");
    pf_tests::assert_mcap_check(&output, &run_topics());
}

/// Where robotdata2, 3 and 5 end (m) with the Wean preset: the places seeds 0-9 agree on
/// (robotdata2 within 0.2 m: the robot spins in place at the end). Regression bounds, not
/// ground truth (there is none for these logs).
const ROBOTDATA2_FINAL_M: (f64, f64) = (42.55, 40.2);
const ROBOTDATA3_FINAL_M: (f64, f64) = (39.76, 40.33);
const ROBOTDATA5_FINAL_M: (f64, f64) = (43.04, 39.96);

/// Seeds 0-2 of the Wean preset on `log`: every estimate of the second half in free space,
/// the worst pair of seeds at most 0.25 m apart on average over the second half, and every
/// run ending within 0.5 m of `final_m`.
fn assert_seeds_agree(log: &str, final_m: (f64, f64)) {
    let out = pf_tests::output_dir(&format!("replay-wean-{}", log.trim_end_matches(".log")));
    let Some(input) = convert_wean_log(log, &out.path) else {
        return;
    };
    let map = read_map(&input);
    let preset = wean_preset();
    let tracks: Vec<Track> = ["0", "1", "2"]
        .iter()
        .map(|seed| {
            let output = out.join(&format!("{log}.seed{seed}.mcap"));
            let args = [
                "--params",
                preset.as_str(),
                "--seed",
                seed,
                "--snapshot-every",
                "0",
                "--no-passthrough",
            ];
            let code = run_replay(&input, &output, &args).unwrap();
            assert_eq!(code, ExitCode::SUCCESS);
            read_track(&output)
        })
        .collect();
    let v = verdict(log, &map, &tracks);
    println!("{v:?}");
    assert_eq!(
        v.free_fraction_min, 1.0,
        "{log}: estimates outside free space"
    );
    assert!(
        v.seed_distance_max_m <= 0.25,
        "{log}, seeds 0-2: worst pair {:.3} m apart over the second half",
        v.seed_distance_max_m
    );
    for track in &tracks {
        assert_ends_near(track, final_m, log);
    }
}

/// The run's last estimate is within 0.5 m of the log's reference place (m).
fn assert_ends_near(track: &Track, reference_m: (f64, f64), log: &str) {
    let (x, y) = *track.xy_m.last().unwrap();
    let d = (x - reference_m.0).hypot(y - reference_m.1);
    assert!(
        d < 0.5,
        "{log}: final estimate ({x:.2}, {y:.2}) m is {d:.2} m from the reference"
    );
}

/// The log that separated the seeds by up to 1.06 m before `map.erode_cm`: at 87-107 s the
/// robot drives past (the map says through the edge of) a small mapped object the laser does
/// not see, and the free-space prior held the cloud back behind it.
#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn the_wean_preset_localizes_robotdata2_with_seeds_that_agree() {
    assert_seeds_agree("robotdata2.log", ROBOTDATA2_FINAL_M);
}

/// A long north-south corridor with look-alike places. Seed 2 is the one that used to lose
/// the true place at initialisation (before the initialisation scored candidates with the
/// map prior, it tracked a copy of the trajectory 18 m south).
#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn the_wean_preset_localizes_robotdata3_with_seeds_that_agree() {
    assert_seeds_agree("robotdata3.log", ROBOTDATA3_FINAL_M);
}

/// Loops in the north half of the corridor; the seeds were up to 0.21 m apart before
/// `map.erode_cm`.
#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn the_wean_preset_localizes_robotdata5_with_seeds_that_agree() {
    assert_seeds_agree("robotdata5.log", ROBOTDATA5_FINAL_M);
}

/// The `/odom` + `/scan` path (metres, as from a recorder other than the converter) gives the
/// trajectory the raw robotlog records give.
#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn odom_and_scan_topics_localize_like_the_raw_records() {
    let out = pf_tests::output_dir("replay-wean-odom");
    let Some(input) = robotlog_free_copy(&out.path) else {
        return;
    };
    let output = out.join("robotdata1.odom.mcap");
    let preset = wean_preset();
    let code = run_replay(&input, &output, &["--params", &preset]).unwrap();
    assert_eq!(code, ExitCode::SUCCESS);
    let meta = pf_msgs::read_metadata(&output).unwrap();
    let params = &meta
        .iter()
        .find(|(n, _)| n == topics::META_PARAMS)
        .unwrap()
        .1;
    assert_eq!(params["odometry_source"], "topics");
    let track = read_track(&output);
    assert_ends_near(&track, ROBOTDATA1_FINAL_M, "robotdata1");
}

/// A 361-beam half-degree laser (robotdata1's scans interpolated to half a degree, see
/// `half_degree_copy`) localizes like the recorded 180-beam one: the geometry comes from
/// `/scan`'s `start_angle`, `end_angle` and `ranges.len()`, and `/pf/expected_scan` has it.
#[test]
fn a_half_degree_laser_localizes_like_the_one_degree_one() {
    let out = pf_tests::output_dir("replay-wean-half-degree");
    let Some(input) = half_degree_copy(&out.path) else {
        return;
    };
    let topics_only = out.path.join("robotdata1.topics-only.mcap");
    let preset = wean_preset();
    let (half, whole) = (out.join("half.mcap"), out.join("whole.mcap"));
    for (i, o) in [(&input, &half), (&topics_only, &whole)] {
        let code = run_replay(i, o, &["--params", &preset, "--seed", "1"]).unwrap();
        assert_eq!(code, ExitCode::SUCCESS);
    }
    pf_tests::assert_mcap_check(&half, &OUTPUT_TOPICS);
    let (a, b) = (read_track(&half), read_track(&whole));
    assert_ends_near(&a, ROBOTDATA1_FINAL_M, "robotdata1 at half a degree");
    let from = a.index_after(67.5);
    let d = mean_distance(&a, &b, from);
    assert!(
        d < 0.10,
        "{d:.3} m from the 180-beam run over the second half"
    );
    let expected = &payloads_by_topic(&half)[topics::PF_EXPECTED_SCAN];
    let scan: pf_msgs::foxglove::LaserScan = serde_json::from_slice(&expected[0].1).unwrap();
    assert_eq!(scan.ranges.len(), 361);
    assert!((scan.end_angle - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
}

/// `--map wean.dat` reads the same map as the recording's `/map`: identical estimates.
#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn a_map_file_gives_the_estimates_of_the_recorded_map() {
    let out = pf_tests::output_dir("replay-wean-map");
    let Some(input) = convert_wean_log("robotdata1.log", &out.path) else {
        return;
    };
    let Some(wean) = pf_tests::wean_dir() else {
        return;
    };
    let (a, b) = (out.join("from-channel.mcap"), out.join("from-file.mcap"));
    let window = ["--end", "15", "--particles", "2000"];
    run_replay(&input, &a, &window).unwrap();
    let map = wean.join("wean.dat");
    let mut args = window.to_vec();
    args.extend(["--map", map.to_str().unwrap()]);
    run_replay(&input, &b, &args).unwrap();
    let (pa, pb) = (payloads_by_topic(&a), payloads_by_topic(&b));
    assert!(!pa[topics::PF_POSE].is_empty());
    assert_eq!(pa[topics::PF_POSE], pb[topics::PF_POSE]);
    assert_eq!(pa[topics::MAP].len(), 1);
    assert_eq!(
        pb[topics::MAP].len(),
        1,
        "the file's map replaces the recorded one"
    );
    let meta = pf_msgs::read_metadata(&b).unwrap();
    let params = &meta
        .iter()
        .find(|(n, _)| n == topics::META_PARAMS)
        .unwrap()
        .1;
    assert_eq!(params["map_file"], "wean.dat");
}

#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn snapshot_and_window_options_shape_the_output() {
    let out = pf_tests::output_dir("replay-wean-options");
    let Some(input) = convert_wean_log("robotdata1.log", &out.path) else {
        return;
    };
    let output = out.join("options.mcap");
    let args = [
        "--start",
        "5",
        "--end",
        "12",
        "--particles",
        "1500",
        // A fixed count: KLD (on by default) would resize the cloud.
        "--set",
        "filter.kld.enabled=false",
        "--snapshot-every",
        "3",
        "--snapshot-max",
        "0",
        "--no-passthrough",
    ];
    run_replay(&input, &output, &args).unwrap();
    let by_topic = payloads_by_topic(&output);
    assert!(!by_topic.contains_key(topics::SCAN), "--no-passthrough");
    assert!(!by_topic.contains_key(topics::MAP));
    let poses = &by_topic[topics::PF_POSE];
    let clouds = &by_topic[topics::PF_PARTICLES];
    assert_eq!(clouds.len(), poses.len().div_ceil(3));
    // --snapshot-max 0: every particle (20 bytes each, base64 in JSON).
    let cloud: pf_msgs::foxglove::PointCloud = serde_json::from_slice(&clouds[0].1).unwrap();
    assert_eq!(cloud.data.len(), 1500 * 20);
    let span = (poses.last().unwrap().0 - poses[0].0) as f64 * 1e-9;
    assert!(span <= 7.0 + 1e-6, "{span} s of estimates for a 7 s window");
    pf_tests::assert_mcap_check(&output, &OUTPUT_TOPICS);
    // Without snapshots there is no particle channel.
    run_replay(
        &input,
        &output,
        &["--end", "8", "--particles", "1000", "--snapshot-every", "0"],
    )
    .unwrap();
    assert!(!payloads_by_topic(&output).contains_key(topics::PF_PARTICLES));
    // A window past the end says how long the recording is, and writes nothing.
    let late = out.join("late.mcap");
    let err = run_replay(&input, &late, &["--start", "500"]).unwrap_err();
    let err = format!("{err:#}");
    assert!(
        err.contains("--start 500 s is past the recording's end (135.0 s after its first message)"),
        "{err}"
    );
    assert!(!late.exists(), "nothing half-written");
}

#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn the_input_is_never_overwritten() {
    let out = pf_tests::output_dir("replay-wean-inplace");
    let Some(input) = convert_wean_log("robotdata1.log", &out.path) else {
        return;
    };
    let before = std::fs::read(&input).unwrap();
    let err = run_replay(&input, &input, &["--end", "5"]).unwrap_err();
    assert!(format!("{err:#}").contains("input"), "{err:#}");
    assert_eq!(std::fs::read(&input).unwrap(), before);
}

#[test]
fn the_shipped_layout_shows_every_channel_in_the_map_frame() {
    let text = std::fs::read_to_string(pf_tests::workspace_root().join("data/layout.json"))
        .expect("data/layout.json");
    let layout: serde_json::Value = serde_json::from_str(&text).unwrap();
    let panels = layout["configById"].as_object().unwrap();
    let scene = panels
        .iter()
        .find(|(k, _)| k.starts_with("3D!"))
        .expect("a 3D panel")
        .1;
    assert_eq!(scene["followTf"], "map");
    for topic in [
        "/map",
        "/scan",
        "/pf/expected_scan",
        "/pf/particles",
        "/pf/pose",
    ] {
        assert_eq!(scene["topics"][topic]["visible"], true, "{topic}");
    }
    let plot = panels
        .iter()
        .find(|(k, _)| k.starts_with("Plot!"))
        .expect("a Plot panel")
        .1;
    let paths: Vec<&str> = plot["paths"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["value"].as_str().unwrap())
        .collect();
    assert!(
        paths.iter().all(|p| p.starts_with("/pf/stats.")),
        "{paths:?}"
    );
    let stats = serde_json::to_value(pf_msgs::custom::FilterStats {
        timestamp: pf_msgs::foxglove::Timestamp::from_ns(0),
        update_index: 0,
        particle_count: 0,
        ess: 0.0,
        ess_fraction: 0.0,
        max_weight: 0.0,
        mean_log_likelihood: 0.0,
        beam_agreement: 0.0,
        resampled: false,
        skipped: false,
        hypotheses: 0,
        sensor_model: String::new(),
        w_slow: 0.0,
        w_fast: 0.0,
        injected: 0,
        spawned: 0,
        position_std_m: 0.0,
        heading_std_rad: 0.0,
    })
    .unwrap();
    for p in paths {
        let field = p.trim_start_matches("/pf/stats.");
        assert!(
            stats.get(field).is_some(),
            "the layout plots a field {field} that /pf/stats lacks"
        );
    }
}
