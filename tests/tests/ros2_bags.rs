//! `pf-replay run` on ROS 2 bags written by an independent writer (the Python `rosbags`
//! library, `tests/fixtures/ros2/generate.py`): each fixture replays and localizes, the laser
//! mount comes from TF (upside down too), and bad bags fail with errors that say what is
//! missing.

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use crate::support;
use support::*;

use pf_msgs::ros2::types::PoseStamped;
use pf_msgs::{McapWriter, MessageReader, RawMessage, WriterOptions};

/// Particles for the room fixtures: global localization in an 8 m x 6 m room.
const PARTICLES: &str = "2000";

fn fixture(name: &str) -> PathBuf {
    pf_tests::workspace_root()
        .join("tests/fixtures/ros2")
        .join(name)
}

/// `pf-replay run FIXTURE -o OUT --particles N EXTRA...`.
fn run(input: &Path, output: &Path, extra: &[&str]) -> anyhow::Result<ExitCode> {
    let mut args = vec!["--particles", PARTICLES, "--seed", "1"];
    args.extend_from_slice(extra);
    run_replay(input, output, &args)
}

/// The last `/ground_truth` pose of a fixture (x, y in metres).
fn final_truth(path: &Path) -> (f64, f64) {
    let mut last = None;
    let mut index = 0;
    for m in MessageReader::open(path).unwrap() {
        let m = m.unwrap();
        if m.topic() == "/ground_truth" {
            let p: PoseStamped = m.decode_ros2(index).unwrap();
            index += 1;
            last = Some((p.pose.position.x, p.pose.position.y));
        }
    }
    last.unwrap()
}

/// Replays a room fixture and checks that the final estimate is within `tolerance_m` of the
/// truth; returns the track.
fn localizes(name: &str, extra: &[&str], tolerance_m: f64) -> Track {
    let dir = pf_tests::output_dir(&format!("ros2_bags_{}", name.replace(".mcap", "")));
    let input = fixture(name);
    let output = dir.join(&name.replace(".mcap", ".pf.mcap"));
    let code = run(&input, &output, extra).unwrap();
    assert_eq!(code, ExitCode::SUCCESS);
    let track = read_track(&output);
    assert_eq!(track.len(), 30, "one update per scan");
    let (tx, ty) = final_truth(&input);
    let (x, y) = *track.xy_m.last().unwrap();
    let error_m = ((x - tx).powi(2) + (y - ty).powi(2)).sqrt();
    assert!(
        error_m < tolerance_m,
        "{name}: final estimate ({x:.2}, {y:.2}) m is {error_m:.2} m from the truth ({tx:.2}, \
         {ty:.2})"
    );
    pf_tests::assert_mcap_check(&output, &["/pf/pose:foxglove.PoseInFrame"]);
    track
}

#[test]
fn a_541_beam_laser_localizes() {
    localizes("room_541.mcap", &[], 0.3);
}

#[test]
fn a_laser_reached_through_tf_static_links_localizes_on_a_map_with_an_origin() {
    localizes("room_tf_chain.mcap", &[], 0.3);
}

#[test]
fn an_upside_down_laser_gives_the_same_estimates_as_a_level_one() {
    let level = localizes("room_tf_odom.mcap", &[], 0.3);
    let flipped = localizes("room_upside_down.mcap", &[], 0.3);
    assert_eq!(level.time_ns, flipped.time_ns);
    assert_eq!(level.xy_m, flipped.xy_m, "same beams, same numbers");
    assert_eq!(level.yaw_rad, flipped.yaw_rad);
}

#[test]
fn several_scan_topics_need_a_choice() {
    let dir = pf_tests::output_dir("ros2_bags_several");
    let input = fixture("room_two_lasers.mcap");
    let output = dir.join("two.pf.mcap");
    let err = format!("{:#}", run(&input, &output, &[]).unwrap_err());
    assert!(
        err.contains("/scan_front") && err.contains("/scan_rear") && err.contains("--scan-topic"),
        "{err}"
    );
    let err = format!(
        "{:#}",
        run(&input, &output, &["--scan-topic", "/scan_side"]).unwrap_err()
    );
    assert!(
        err.contains("/scan_side") && err.contains("/scan_front"),
        "{err}"
    );
    for topic in ["/scan_front", "/scan_rear"] {
        let code = run(&input, &output, &["--scan-topic", topic]).unwrap();
        assert_eq!(code, ExitCode::SUCCESS, "{topic}");
        assert_eq!(read_track(&output).len(), 10);
    }
}

/// `pf-replay sweep` takes `run`'s `--scan-topic` (one flattened declaration): without it a
/// bag with two lasers is refused before any run; with it the choice is made.
#[test]
fn a_sweep_on_a_bag_with_two_lasers_takes_the_scan_topic() {
    let dir = pf_tests::output_dir("ros2_bags_sweep");
    let input = fixture("room_two_lasers.mcap");
    let out = dir.join("sweep");
    let _ = std::fs::remove_dir_all(&out);
    let sweep = |extra: &[&str]| {
        let mut args = vec![
            "pf-replay".to_owned(),
            "sweep".to_owned(),
            input.display().to_string(),
            "-o".to_owned(),
            out.display().to_string(),
            "--quiet".to_owned(),
            "--cache-dir".to_owned(),
            table_cache_dir().display().to_string(),
        ];
        args.extend(
            [
                "--set",
                "filter.particles=300",
                "--set",
                "filter.kld.enabled=false",
            ]
            .iter()
            .chain(extra)
            .map(|s| (*s).to_owned()),
        );
        pf_replay::cli::run_from_args(args)
    };
    let err = format!("{:#}", sweep(&["--seeds", "0..2"]).unwrap_err());
    assert!(err.contains("--scan-topic"), "{err}");
    // With the topic the sweep runs, and its reference is the bag's
    // geometry_msgs/PoseStamped /ground_truth, read like our own pose channels.
    sweep(&["--seeds", "0..2", "--scan-topic", "/scan_front"]).unwrap();
    let mut rows = Vec::new();
    for entry in std::fs::read_dir(out.join("runs")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "json") {
            rows.push(pf_replay::sweep::row::RunRow::read(&path).unwrap());
        }
    }
    assert_eq!(rows.len(), 2, "one row per seed");
    for row in rows {
        assert_eq!(row.error, None);
        let ape = row.measures.and_then(|m| m.ape_rmse_m);
        assert!(ape.is_some_and(|a| a.is_finite()), "{ape:?}");
    }
}

/// Copies `input` to `output` through `edit`, which may drop (None) or change a message.
fn rewrite(input: &Path, output: &Path, mut edit: impl FnMut(RawMessage) -> Option<RawMessage>) {
    let mut out = McapWriter::create(output, &WriterOptions::default()).unwrap();
    for m in MessageReader::open(input).unwrap() {
        if let Some(m) = edit(m.unwrap()) {
            out.write_raw(&m).unwrap();
        }
    }
    out.finish().unwrap();
}

#[test]
fn a_bag_without_the_laser_mount_names_the_frames() {
    // A damaged input, not one of our outputs: kept out of PF_TEST_OUT, which CI checks.
    let temp = tempfile::tempdir().unwrap();
    let dir = temp.path();
    let bag = dir.join("no_mount.mcap");
    rewrite(&fixture("room_tf_odom.mcap"), &bag, |m| {
        (m.topic() != "/tf_static").then_some(m)
    });
    let err = format!("{:#}", run(&bag, &dir.join("out.mcap"), &[]).unwrap_err());
    assert!(
        err.contains("no transform from base_link to the laser frame laser of /scan"),
        "{err}"
    );
}

#[test]
fn a_bag_without_a_scan_topic_lists_what_it_has() {
    // A damaged input, not one of our outputs: kept out of PF_TEST_OUT, which CI checks.
    let temp = tempfile::tempdir().unwrap();
    let dir = temp.path();
    let bag = dir.join("no_scan.mcap");
    rewrite(&fixture("room_tf_odom.mcap"), &bag, |m| {
        (m.topic() != "/scan").then_some(m)
    });
    let err = format!("{:#}", run(&bag, &dir.join("out.mcap"), &[]).unwrap_err());
    assert!(
        err.contains("no sensor_msgs/msg/LaserScan topic")
            && err.contains("/tf (tf2_msgs/msg/TFMessage, 30 messages)"),
        "{err}"
    );
}

#[test]
fn an_undecodable_scan_names_topic_and_message() {
    // A damaged input, not one of our outputs: kept out of PF_TEST_OUT, which CI checks.
    let temp = tempfile::tempdir().unwrap();
    let dir = temp.path();
    let bag = dir.join("bad_scan.mcap");
    let mut scans = 0;
    rewrite(&fixture("room_tf_odom.mcap"), &bag, |mut m| {
        if m.topic() == "/scan" {
            scans += 1;
            if scans == 3 {
                m.data.truncate(40);
            }
        }
        Some(m)
    });
    let err = format!("{:#}", run(&bag, &dir.join("out.mcap"), &[]).unwrap_err());
    assert!(
        err.contains("message 2 on /scan") && err.contains("sensor_msgs/msg/LaserScan"),
        "{err}"
    );
}

#[test]
fn stamps_far_from_the_log_time_are_an_error_naming_the_topic() {
    // A damaged input, not one of our outputs: kept out of PF_TEST_OUT, which CI checks.
    let temp = tempfile::tempdir().unwrap();
    let dir = temp.path();
    let bag = dir.join("skewed.mcap");
    rewrite(&fixture("room_tf_odom.mcap"), &bag, |mut m| {
        if m.topic() == "/scan" {
            m.log_time_ns += 10_000_000_000;
        }
        Some(m)
    });
    let err = format!("{:#}", run(&bag, &dir.join("out.mcap"), &[]).unwrap_err());
    assert!(
        err.contains("message 0 on /scan") && err.contains("differ by 10.000 s"),
        "{err}"
    );
}

/// rosbags writes a small bag as one chunk: cut, it has no message left, and says so (a bag
/// of many chunks is replayed up to the damage by the same reader as a JSON recording, see
/// `replay_ci.rs`).
#[test]
fn a_cut_bag_says_it_is_damaged() {
    // A damaged input, not one of our outputs: kept out of PF_TEST_OUT, which CI checks.
    let temp = tempfile::tempdir().unwrap();
    let dir = temp.path();
    let bytes = std::fs::read(fixture("room_541.mcap")).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 5]).unwrap();
    let err = format!(
        "{:#}",
        run(&cut, &dir.join("cut.pf.mcap"), &[]).unwrap_err()
    );
    assert!(
        err.contains("no message could be read before the damage")
            && err.contains("cut.mcap: file is damaged after 0 messages"),
        "{err}"
    );
}

#[test]
fn json_only_options_are_refused_on_a_json_recording() {
    let dir = pf_tests::output_dir("ros2_bags_json_only");
    // A JSON recording (one /odom pose): refused before its missing scans are noticed.
    let json = dir.join("json.mcap");
    let mut out = McapWriter::create(&json, &WriterOptions::default()).unwrap();
    let pose = pf_msgs::foxglove::PoseInFrame::planar(0, "odom", 0.0, 0.0, 0.0);
    out.write(pf_msgs::topics::ODOM, 0, &pose).unwrap();
    out.finish().unwrap();
    let err = format!(
        "{:#}",
        run(&json, &dir.join("out.mcap"), &["--scan-topic", "/scan"]).unwrap_err()
    );
    assert!(err.contains("--scan-topic is for ROS 2 bags"), "{err}");
}

#[test]
fn the_wean_slice_replays_with_the_mount_from_tf() {
    let dir = pf_tests::output_dir("ros2_bags_wean");
    let output = dir.join("wean_slice.pf.mcap");
    let code = run_replay(
        &fixture("wean_slice.mcap"),
        &output,
        &["--particles", "500", "--seed", "1"],
    )
    .unwrap();
    assert_eq!(code, ExitCode::SUCCESS);
    assert_eq!(read_track(&output).len(), 60);
    let params = pf_msgs::read_metadata(&output)
        .unwrap()
        .into_iter()
        .find(|(name, _)| name == pf_msgs::topics::META_PARAMS)
        .unwrap()
        .1;
    let used: serde_json::Value = serde_json::from_str(&params["params"]).unwrap();
    assert_eq!(used["sensor"]["laser_offset_cm"], 25.0, "from /tf_static");
    // The bag has both /odom and `odom -> base_link` on /tf: TF is the default, as for AMCL.
    assert!(
        params["odometry_source"].contains("/tf odom -> base_link"),
        "{params:?}"
    );
    pf_tests::assert_mcap_check(&output, &["/scan:sensor_msgs/msg/LaserScan"]);
}
