//! The ROS 2 profile end to end: `robotlog2mcap --profile ros2` writes the same recording as
//! CDR messages that mcap-check (Foxglove's ROS 2 decoders) accepts and `mcap2log` turns back
//! into the log byte for byte; `pf-replay run --profile ros2` writes nav2's topics carrying
//! exactly the numbers of the JSON profile's.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use crate::support;

use pf_msgs::foxglove::{LaserScan, PoseInFrame};
use pf_msgs::ros2::types::{self as ros2, PoseWithCovarianceStamped, StringMsg};
use pf_msgs::{MessageReader, RawMessage, topics};
use robotlog2mcap::wire::Profile;
use robotlog2mcap::{ConvertOptions, ExportOptions, InputOptions};

fn convert(log: &Path, map: Option<&Path>, output: &Path, profile: Profile) {
    let options = ConvertOptions {
        log: log.to_owned(),
        map: map.map(Path::to_owned),
        output: output.to_owned(),
        lenient: false,
        compression: pf_msgs::Compression::Zstd,
        progress: false,
    };
    let input = InputOptions {
        profile,
        ..InputOptions::default()
    };
    robotlog2mcap::convert_with(&options, &input).unwrap();
}

/// `mcap2log IN -o OUT`: the rebuilt text, checked against the recorded hash.
fn export_text(input: &Path, output: &Path) -> Vec<u8> {
    let report = robotlog2mcap::export(&ExportOptions {
        input: input.to_owned(),
        output: output.to_owned(),
        map_out: None,
        progress: false,
    })
    .unwrap();
    assert_eq!(report.verified, Some(true), "{report:?}");
    std::fs::read(output).unwrap()
}

fn on_topic(file: &Path, topic: &str) -> Vec<RawMessage> {
    MessageReader::open(file)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.topic() == topic)
        .collect()
}

/// The first lines of a Wean log: a cheap but real input.
fn wean_slice(dir: &Path, lines: usize) -> Option<PathBuf> {
    let wean = pf_tests::wean_dir()?;
    let text = std::fs::read_to_string(wean.join("robotdata1.log")).unwrap();
    let slice: Vec<&str> = text.lines().take(lines).collect();
    let path = dir.join("robotdata1-slice.log");
    std::fs::write(&path, slice.join("\n") + "\n").unwrap();
    Some(path)
}

#[test]
fn a_wean_log_in_ros2_carries_the_json_numbers_and_converts_back() {
    let out = pf_tests::output_dir("ros2-convert");
    let Some(log) = wean_slice(&out.path, 400) else {
        return;
    };
    let map = pf_tests::wean_dir().unwrap().join("wean.dat");
    let (json, ros) = (out.join("slice.json.mcap"), out.join("slice.ros2.mcap"));
    convert(&log, Some(&map), &json, Profile::Json);
    convert(&log, Some(&map), &ros, Profile::Ros2);
    pf_tests::assert_mcap_check(
        &ros,
        &[
            "/map:nav_msgs/msg/OccupancyGrid",
            "/scan:sensor_msgs/msg/LaserScan",
            "/odom:nav_msgs/msg/Odometry",
            "/tf:tf2_msgs/msg/TFMessage",
            "/tf_static:tf2_msgs/msg/TFMessage",
            "/robotlog/laser:std_msgs/msg/String",
        ],
    );
    // Same scans: ROS 2 ranges are the JSON ones narrowed to float32.
    let (json_scans, ros_scans) = (on_topic(&json, topics::SCAN), on_topic(&ros, topics::SCAN));
    assert!(json_scans.len() > 50, "{} scans", json_scans.len());
    assert_eq!(json_scans.len(), ros_scans.len());
    for (i, (j, r)) in json_scans.iter().zip(&ros_scans).enumerate() {
        let j: LaserScan = j.decode().unwrap();
        let r: ros2::LaserScan = r.decode_ros2(i as u64).unwrap();
        let narrowed: Vec<f32> = j.ranges.iter().map(|&v| v as f32).collect();
        assert_eq!(r.ranges, narrowed);
        assert_eq!(r.header.stamp, ros2::Time::from(j.timestamp));
        assert_eq!(r.header.frame_id, "laser");
    }
    // Same odometry, bit for bit.
    let (json_odom, ros_odom) = (on_topic(&json, topics::ODOM), on_topic(&ros, topics::ODOM));
    assert_eq!(json_odom.len(), ros_odom.len());
    for (i, (j, r)) in json_odom.iter().zip(&ros_odom).enumerate() {
        let j: PoseInFrame = j.decode().unwrap();
        let r: ros2::Odometry = r.decode_ros2(i as u64).unwrap();
        assert_eq!(r.pose.pose, j.pose);
        assert_eq!(r.child_frame_id, "base_link");
    }
    // /map is latched the way rosbag2 records it.
    let map_channel = &on_topic(&ros, topics::MAP)[0].channel;
    let qos = &map_channel.metadata[pf_msgs::ros2::QOS_METADATA_KEY];
    assert!(qos.contains("durability: transient_local"), "{qos}");
    // And the way back gives the log, byte for byte.
    let back = export_text(&ros, &out.join("back.log"));
    assert_eq!(back, std::fs::read(&log).unwrap());
}

#[test]
fn a_carmen_log_in_ros2_passes_mcap_check_and_converts_back() {
    let Some(carmen) = pf_tests::carmen_dir() else {
        return;
    };
    let out = pf_tests::output_dir("ros2-carmen");
    let log = carmen.join("aces-corrected.log.gz");
    let ros = out.join("aces.ros2.mcap");
    convert(&log, None, &ros, Profile::Ros2);
    pf_tests::assert_mcap_check(
        &ros,
        &[
            "/scan:sensor_msgs/msg/LaserScan",
            "/reference_pose:geometry_msgs/msg/PoseStamped",
            "/carmen/log:std_msgs/msg/String",
        ],
    );
    let line: StringMsg = on_topic(&ros, "/carmen/log")[0].decode_ros2(0).unwrap();
    assert!(!line.data.is_empty());
    let back = export_text(&ros, &out.join("aces.log"));
    let mut original = Vec::new();
    std::io::Read::read_to_end(
        &mut robotlog::Source::open(&log).unwrap().reader,
        &mut original,
    )
    .unwrap();
    assert_eq!(back, original);
}

/// `pf-replay run` on a short simulated recording with `profile`.
fn replay(input: &Path, output: &Path, profile: &str) {
    let code = support::run_replay(
        input,
        output,
        &["--seed", "4", "--particles", "300", "--profile", profile],
    )
    .unwrap();
    assert_eq!(code, ExitCode::SUCCESS);
}

#[test]
fn replay_with_profile_ros2_writes_nav2_topics_with_the_json_numbers() {
    let out = pf_tests::output_dir("ros2-replay");
    let input = out.join("sim.mcap");
    support::simulate_demo(&input, "3", "15", &[]);
    let (json, ros) = (out.join("run.json.mcap"), out.join("run.ros2.mcap"));
    replay(&input, &json, "json");
    replay(&input, &ros, "ros2");
    pf_tests::assert_mcap_check(
        &ros,
        &[
            "/amcl_pose:geometry_msgs/msg/PoseWithCovarianceStamped",
            "/particle_cloud:nav2_msgs/msg/ParticleCloud",
            "/tf:tf2_msgs/msg/TFMessage",
            "/tf_static:tf2_msgs/msg/TFMessage",
            "/map:nav_msgs/msg/OccupancyGrid",
            "/pf/stats:std_msgs/msg/String",
        ],
    );
    let every = MessageReader::open(&ros).unwrap().map(Result::unwrap);
    assert!(
        every
            .map(|m| m.channel.message_encoding.clone())
            .all(|e| e == "cdr"),
        "a ros2-profile output is all CDR"
    );
    let poses = on_topic(&json, topics::PF_POSE);
    let amcl = on_topic(&ros, "/amcl_pose");
    assert!(poses.len() > 30, "{} estimates", poses.len());
    assert_eq!(poses.len(), amcl.len());
    for (i, (p, a)) in poses.iter().zip(&amcl).enumerate() {
        let p: PoseInFrame = p.decode().unwrap();
        let a: PoseWithCovarianceStamped = a.decode_ros2(i as u64).unwrap();
        assert_eq!(a.pose.pose, p.pose, "estimate {i}");
        assert_eq!(a.header.frame_id, "map");
        let c = &a.pose.covariance;
        assert!(c[0] > 0.0 && c[7] > 0.0 && c[35] > 0.0, "{c:?}");
        assert_eq!(c[1], c[6], "symmetric");
    }
    // The stats are the JSON profile's, as text.
    let (json_stats, ros_stats) = (
        on_topic(&json, topics::PF_STATS),
        on_topic(&ros, topics::PF_STATS),
    );
    for (i, (j, r)) in json_stats.iter().zip(&ros_stats).enumerate() {
        let r: StringMsg = r.decode_ros2(i as u64).unwrap();
        assert_eq!(r.data.as_bytes(), &j.data[..], "stats {i}");
    }
    // `diff` and `export` read /amcl_pose (a ROS 2 type) as the same trajectory as /pf/pose.
    let load = |path: &Path, topic| pf_eval::trajectory::load(path, topic, false).unwrap();
    let (from_json, from_ros) = (load(&json, topics::PF_POSE), load(&ros, "/amcl_pose"));
    assert_eq!(from_ros.trajectory.poses, from_json.trajectory.poses);
    assert_eq!(from_ros.trajectory.frame_ids, ["map"]);
    assert_eq!(from_ros.trajectory.header_mismatches, 0);
    // `map build --poses-from` reads it too: the same map from either run's estimates.
    assert_eq!(
        built_map(&input, &ros, "/amcl_pose", &out.join("from-amcl.yaml")),
        built_map(&input, &json, topics::PF_POSE, &out.join("from-pf.yaml"))
    );
}

/// `pf-replay map build INPUT -o YAML --poses-from POSES --pose-topic TOPIC`: the PGM beside
/// `yaml`.
fn built_map(input: &Path, poses: &Path, topic: &str, yaml: &Path) -> Vec<u8> {
    let extra = [
        "--poses-from".as_ref(),
        poses.as_os_str(),
        "--pose-topic".as_ref(),
        topic.as_ref(),
    ];
    let code = support::map_build(input, yaml, &extra).unwrap();
    assert_eq!(code, ExitCode::SUCCESS);
    std::fs::read(yaml.with_extension("pgm")).unwrap()
}

/// The `/pf/pose` estimates of a run.
fn estimates(run: &Path) -> Vec<PoseInFrame> {
    on_topic(run, topics::PF_POSE)
        .iter()
        .map(|m| m.decode().unwrap())
        .collect()
}

/// `pf-replay run` with few particles, a fixed count and a fixed seed (plus `extra`).
fn replay_fixed(input: &Path, output: &Path, extra: &[&str]) -> Vec<PoseInFrame> {
    let mut args = vec![
        "--seed",
        "7",
        "--particles",
        "300",
        // A fixed count (KLD would resize the cloud), from the first scan on.
        "--set",
        "filter.kld.enabled=false",
        "--set",
        "filter.initial_particles=300",
        // No range table to build for each map.
        "--set",
        "sensor.model=likelihood_field",
        "--no-passthrough",
    ];
    args.extend_from_slice(extra);
    let code = support::run_replay(input, output, &args).unwrap();
    assert_eq!(code, ExitCode::SUCCESS);
    estimates(output)
}

/// Largest distance between the positions of two estimate tracks, m.
fn largest_gap_m(a: &[PoseInFrame], b: &[PoseInFrame]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| {
            let (p, q) = (&p.pose.position, &q.pose.position);
            (p.x - q.x).hypot(p.y - q.y)
        })
        .fold(0.0, f64::max)
}

/// Issue 14 item 4, "same answer both ways": a Wean log converted to JSON MCAP and to a ROS 2
/// bag replays to the same `/pf/pose`, bit for bit, with the same map. The bag's scans take
/// the odometry of `/tf` at their own stamps (the default when `/tf` carries `odom ->
/// base_link`), which the converter writes for every record, and its metres, float32 ranges
/// and quaternions read back as the log's decimals. Its own `/map` holds whole percents: a
/// replay on it equals the JSON replay on the same map rounded to whole percents (a raw
/// map_server map), and the gap to the unrounded map is printed, not hidden.
#[test]
fn a_wean_log_replays_to_the_same_estimates_as_json_and_as_a_ros2_bag() {
    let out = pf_tests::output_dir("ros2-identity");
    let Some(log) = wean_slice(&out.path, 900) else {
        return;
    };
    let wean_map = pf_tests::wean_dir().unwrap().join("wean.dat");
    let (json, ros) = (out.join("slice.json.mcap"), out.join("slice.ros2.mcap"));
    convert(&log, Some(&wean_map), &json, Profile::Json);
    convert(&log, Some(&wean_map), &ros, Profile::Ros2);
    let map_arg = ["--map", wean_map.to_str().unwrap()];
    let from_json = replay_fixed(&json, &out.join("json.pf.mcap"), &map_arg);
    let from_ros = replay_fixed(&ros, &out.join("ros2.pf.mcap"), &map_arg);
    assert!(from_json.len() > 250, "{} estimates", from_json.len());
    assert_eq!(from_json.len(), from_ros.len());
    for (i, (j, r)) in from_json.iter().zip(&from_ros).enumerate() {
        assert_eq!(j, r, "estimate {i} of {}", from_json.len());
    }
    // `map build` reads the bag's scans (sensor_msgs LaserScan) and laser mount (TFMessage
    // on /tf_static) as it reads ours: the same map from the same poses, but for cells a ray
    // of float32 ranges and increments passes on the other side of a boundary.
    let poses = out.join("json.pf.mcap");
    let build = |input: &Path, name: &str| {
        built_map(
            input,
            &poses,
            topics::PF_POSE,
            &out.join(&format!("{name}.yaml")),
        )
    };
    let (map_json, map_ros) = (build(&json, "built-json"), build(&ros, "built-ros2"));
    assert_eq!(map_json.len(), map_ros.len(), "the same size");
    let apart = map_json
        .iter()
        .zip(&map_ros)
        .filter(|(a, b)| a != b)
        .count();
    assert!(
        apart * 1000 <= map_json.len(),
        "{apart} of {} bytes differ",
        map_json.len()
    );
    // Choosing the Odometry topic instead gives each scan the interpolation between the `O`
    // records around it, not the `L` record's own pose: a different input, so (in general)
    // different estimates.
    let from_topic = replay_fixed(
        &ros,
        &out.join("ros2-topic.pf.mcap"),
        &[map_arg[0], map_arg[1], "--odom-from", "topic"],
    );
    assert_eq!(from_topic.len(), from_json.len());

    // The bag's own /map: wean.dat's values as whole occupancy percents, nothing else.
    let raw = out.join("wean-percent.yaml");
    let placed = pf_maps::load_placed(&wean_map).unwrap();
    pf_maps::write_ros_map(&raw, &placed, pf_maps::MapMode::Raw).unwrap();
    let own_map = replay_fixed(&ros, &out.join("ros2-own-map.pf.mcap"), &[]);
    let percent = replay_fixed(
        &json,
        &out.join("json-percent.pf.mcap"),
        &["--map", raw.to_str().unwrap()],
    );
    assert_eq!(
        own_map, percent,
        "the bag's /map is wean.dat in whole percents"
    );
    let first_apart = own_map.iter().zip(&from_json).position(|(a, b)| a != b);
    eprintln!(
        "bag's own /map (whole percents) vs --map wean.dat: {} estimates, first different at \
         {first_apart:?}, largest gap {:.3} m, final gap {:.3} m, topic odometry vs TF: largest \
         gap {:.3} m",
        own_map.len(),
        largest_gap_m(&own_map, &from_json),
        largest_gap_m(
            &own_map[own_map.len() - 1..],
            &from_json[from_json.len() - 1..]
        ),
        largest_gap_m(&from_topic, &from_json),
    );
}
