//! Every message type this crate writes passes Foxglove's own readers and schemas
//! (`mcap-check --strict`, from `../shared/tools/mcap-check`).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;

use pf_msgs::custom::{DiffError, FilterStats, FilterTiming, RawLaser, RawOdometry};
use pf_msgs::foxglove::{
    FrameTransform, FrameTransforms, LaserScan, PointCloud, Pose, PoseInFrame, Timestamp,
};
use pf_msgs::{MapGrid, McapWriter, WriterOptions, frames, topics};

fn checker() -> Option<PathBuf> {
    let path = std::env::var_os("MCAP_CHECK")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("../../../shared/tools/mcap-check/dist/mcap-check.cjs")
        });
    let node = Command::new("node")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if path.exists() && node {
        return Some(path);
    }
    assert!(
        std::env::var("CI").is_err(),
        "mcap-check or node missing under CI: {}",
        path.display()
    );
    eprintln!(
        "skipping: mcap-check ({}) or node not found",
        path.display()
    );
    None
}

#[test]
fn every_message_type_passes_mcap_check_strict() {
    let Some(check) = checker() else { return };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("all.mcap");
    let mut out = McapWriter::create(&path, &WriterOptions::default()).unwrap();
    out.metadata(
        "pf.test",
        BTreeMap::from([("seed".to_owned(), "1".to_owned())]),
    )
    .unwrap();
    let map = MapGrid {
        width: 4,
        height: 3,
        resolution_m: 0.1,
        free_probability: vec![
            1.0, 0.0, -1.0, 0.5, 0.25, 0.75, 1.0, 1.0, 0.0, 0.0, 0.0, -1.0,
        ],
    };
    out.write(topics::MAP, 0, &map.to_grid(0).unwrap()).unwrap();
    for i in 0..10u64 {
        let t = 1_000_000 + i * 100_000_000;
        let ts = Timestamp::from_ns(t);
        out.write(
            topics::ODOM,
            t,
            &PoseInFrame::planar(t, frames::ODOM, 0.1 * i as f64, 0.0, 0.2),
        )
        .unwrap();
        let scan = LaserScan {
            timestamp: ts,
            frame_id: frames::LASER.to_owned(),
            pose: Pose::default(),
            start_angle: -std::f64::consts::FRAC_PI_2,
            end_angle: std::f64::consts::FRAC_PI_2,
            ranges: vec![1.5; 180],
            intensities: vec![],
        };
        out.write(topics::SCAN, t, &scan).unwrap();
        let tf = FrameTransforms {
            transforms: vec![FrameTransform::planar(
                t,
                frames::ODOM,
                frames::BASE_LINK,
                0.1,
                0.2,
                0.3,
            )],
        };
        out.write(topics::TF, t, &tf).unwrap();
        let raw = RawOdometry {
            x_cm: 1.0,
            y_cm: 2.0,
            theta_rad: 0.1,
            ts_s: 0.5,
            line: "O 1 2 0.1 0.5".into(),
        };
        out.write(topics::RAW_ODOMETRY, t, &raw).unwrap();
        let laser = RawLaser {
            x_cm: 1.0,
            y_cm: 2.0,
            theta_rad: 0.1,
            laser_x_cm: 26.0,
            laser_y_cm: 2.0,
            laser_theta_rad: 0.1,
            ranges_cm: vec![100.0; 180],
            ts_s: 0.5,
            line: "L ...".into(),
        };
        out.write(topics::RAW_LASER, t, &laser).unwrap();
        let rows: Vec<[f32; 5]> = (0..20).map(|k| [k as f32, 1.0, 0.0, 0.5, 0.05]).collect();
        let cloud = PointCloud::from_f32_rows(
            t,
            frames::MAP,
            &["x", "y", "z", "yaw", "weight"],
            rows.iter().map(|r| &r[..]),
        )
        .unwrap();
        out.write(topics::PF_PARTICLES, t, &cloud).unwrap();
        let stats = FilterStats {
            timestamp: ts,
            update_index: i,
            particle_count: 20,
            ess: 10.0,
            ess_fraction: 0.5,
            max_weight: 0.1,
            mean_log_likelihood: -3.0,
            beam_agreement: 0.9,
            resampled: true,
            skipped: false,
            hypotheses: 1,
            sensor_model: "beam".to_owned(),
            w_slow: -3.0,
            w_fast: -3.1,
            injected: 5,
            spawned: 0,
            position_std_m: 0.2,
            heading_std_rad: 0.05,
        };
        out.write(topics::PF_STATS, t, &stats).unwrap();
        let timing = FilterTiming {
            timestamp: ts,
            motion_ms: 0.1,
            sensor_ms: 1.0,
            resample_ms: 0.1,
            total_ms: 1.2,
        };
        out.write(topics::PF_TIMING, t, &timing).unwrap();
        let diff = DiffError {
            timestamp: ts,
            run: "b".into(),
            translation_error_m: 0.1,
            heading_error_deg: 1.0,
            dt_s: 0.0,
        };
        out.write(topics::DIFF_ERROR, t, &diff).unwrap();
    }
    out.finish().unwrap();
    let output = Command::new("node")
        .arg(&check)
        .arg("--strict")
        .arg(&path)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(output.status.success(), "{text}");
}

/// Runs `mcap-check --strict` (plus `args`) on `path`, failing with its report.
fn run_checker(check: &PathBuf, path: &std::path::Path, args: &[&str]) -> String {
    let output = Command::new("node")
        .arg(check)
        .arg("--strict")
        .args(args)
        .arg(path)
        .output()
        .expect("node runs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(output.status.success(), "{text}");
    text
}

#[test]
fn every_ros2_type_passes_mcap_check_strict() {
    use pf_msgs::ros2::{self, Durability, types::*};
    let Some(check) = checker() else { return };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ros2.mcap");
    let options = WriterOptions {
        profile: ros2::PROFILE.to_owned(),
        ..WriterOptions::default()
    };
    let mut out = McapWriter::create(&path, &options).unwrap();
    let grid = OccupancyGrid {
        header: Header::new(0, frames::MAP),
        info: MapMetaData {
            resolution: 0.1,
            width: 4,
            height: 3,
            origin: Pose::planar(-0.2, -0.1, 0.0),
            ..Default::default()
        },
        data: vec![0, 100, -1, 50, 25, 75, 0, 0, 100, 100, 100, -1],
    };
    out.write_ros2_with(topics::MAP, 0, &grid, Durability::TransientLocal)
        .unwrap();
    let mount = TfMessage {
        transforms: vec![TransformStamped::planar(
            0,
            frames::BASE_LINK,
            frames::LASER,
            0.25,
            0.0,
            0.0,
        )],
    };
    out.write_ros2_with(topics::TF_STATIC, 0, &mount, Durability::TransientLocal)
        .unwrap();
    for i in 0..10u64 {
        let t = 1_000_000 + i * 100_000_000;
        let scan = LaserScan {
            header: Header::new(t, frames::LASER),
            angle_min: -1.5,
            angle_max: 1.5,
            angle_increment: 3.0 / 359.0,
            scan_time: 0.1,
            range_min: 0.0,
            range_max: 50.0,
            ranges: vec![1.5; 360],
            ..Default::default()
        };
        out.write_ros2(topics::SCAN, t, &scan).unwrap();
        let odom = Odometry {
            header: Header::new(t, frames::ODOM),
            child_frame_id: frames::BASE_LINK.to_owned(),
            pose: PoseWithCovariance {
                pose: Pose::planar(0.1 * i as f64, 0.0, 0.2),
                covariance: [0.0; 36],
            },
            twist: TwistWithCovariance::default(),
        };
        out.write_ros2(topics::ODOM, t, &odom).unwrap();
        let tf = TfMessage {
            transforms: vec![TransformStamped::planar(
                t,
                frames::ODOM,
                frames::BASE_LINK,
                0.1,
                0.2,
                0.3,
            )],
        };
        out.write_ros2(topics::TF, t, &tf).unwrap();
        let mut amcl = PoseWithCovarianceStamped {
            header: Header::new(t, frames::MAP),
            ..Default::default()
        };
        amcl.pose.pose = Pose::planar(1.0, 2.0, 0.5);
        amcl.pose.covariance[0] = 0.1;
        out.write_ros2("/amcl_pose", t, &amcl).unwrap();
        let poses = PoseArray {
            header: Header::new(t, frames::MAP),
            poses: vec![Pose::planar(1.0, 2.0, 0.5); 5],
        };
        out.write_ros2("/particles", t, &poses).unwrap();
        let cloud = ParticleCloud {
            header: Header::new(t, frames::MAP),
            particles: vec![
                Particle {
                    pose: Pose::planar(1.0, 2.0, 0.5),
                    weight: 0.2,
                };
                5
            ],
        };
        out.write_ros2("/particle_cloud", t, &cloud).unwrap();
        let goal = PoseStamped {
            header: Header::new(t, frames::MAP),
            pose: Pose::planar(3.0, 1.0, -0.5),
        };
        out.write_ros2("/goal", t, &goal).unwrap();
        let text = StringMsg {
            data: format!("L {i} 1 2 3"),
        };
        out.write_ros2("/robotlog/lines", t, &text).unwrap();
    }
    out.finish().unwrap();
    let text = run_checker(
        &check,
        &path,
        &[
            "--require-topic",
            "/scan:sensor_msgs/msg/LaserScan",
            "--require-topic",
            "/particle_cloud:nav2_msgs/msg/ParticleCloud",
        ],
    );
    assert!(!text.contains("WARN"), "{text}");
}
