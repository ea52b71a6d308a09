//! Semi-real runs (`pf-replay simulate --from-recording`): a corrected CARMEN log's real
//! scans at its reference poses, odometry drawn from the motion model, localized by
//! `pf-replay run` and measured against the reference poses.
//!
//! The CI test is a 60 s slice of the Freiburg 079 log (271 scans; the Intel log's first
//! minute has 21, too few to localize from with few particles), on a map built from that
//! slice, with 2000 particles. `semi_real_benchmark_on_the_four_logs` (ignored: minutes) is the issue's
//! table: each log converted, its map built from all its corrected poses, three seeds,
//! default parameters (the laser mount, 0 cm in these logs, comes from the recording's
//! `/tf_static`); `cargo test -p pf-tests --test e2e semireal:: -- --ignored --nocapture` prints it.

#![allow(clippy::unwrap_used)]

use std::ffi::OsStr;
use std::path::{Path, PathBuf};

use crate::support::laser_offset_cm_of;

use pf_eval::accuracy::{self, Accuracy};
use pf_msgs::{MessageReader, topics};

fn cli(args: &[&OsStr]) {
    let mut all: Vec<&OsStr> = vec!["pf-replay".as_ref()];
    all.extend_from_slice(args);
    let code = pf_replay::cli::run_from_args(all).unwrap();
    assert_eq!(code, std::process::ExitCode::SUCCESS);
}

fn convert(log: &Path, out: &Path) {
    robotlog2mcap::convert(&robotlog2mcap::ConvertOptions {
        log: log.to_owned(),
        map: None,
        output: out.to_owned(),
        lenient: false,
        compression: pf_msgs::Compression::Zstd,
        progress: false,
    })
    .unwrap();
}

/// The run's `/pf/pose` against the semi-real file's `/ground_truth`, from its first scan.
fn accuracy_of(sim: &Path, run: &Path) -> Accuracy {
    let truth = accuracy::read_ground_truth(sim).unwrap();
    let estimates = accuracy::read_poses(run, topics::PF_POSE).unwrap();
    accuracy::evaluate(&truth, &estimates, truth[0].time_ns, u64::MAX)
}

fn semi_real(recording: &Path, out: &Path, seed: u64, extra: &[&str]) {
    let seed = seed.to_string();
    let mut args: Vec<&OsStr> = vec![
        "simulate".as_ref(),
        "--from-recording".as_ref(),
        recording.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--seed".as_ref(),
        seed.as_ref(),
        "-q".as_ref(),
    ];
    args.extend(extra.iter().map(OsStr::new));
    cli(&args);
}

fn replay(input: &Path, map: &Path, out: &Path, seed: u64, cache: &Path, extra: &[&str]) {
    let seed = seed.to_string();
    let mut args: Vec<&OsStr> = vec![
        "run".as_ref(),
        input.as_os_str(),
        "--map".as_ref(),
        map.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--seed".as_ref(),
        seed.as_ref(),
        "--cache-dir".as_ref(),
        cache.as_os_str(),
        "-q".as_ref(),
    ];
    args.extend(extra.iter().map(OsStr::new));
    cli(&args);
}

fn build_map(input: &Path, out: &Path, pose_topic: &str) {
    cli(&[
        "map".as_ref(),
        "build".as_ref(),
        input.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--pose-topic".as_ref(),
        pose_topic.as_ref(),
    ]);
}

#[test]
fn a_semi_real_minute_of_the_freiburg_log_localizes() {
    let Some(data) = pf_tests::carmen_dir() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| -> PathBuf { dir.path().join(name) };
    convert(
        &data.join("freiburg-079-corrected.log.gz"),
        &path("fr.mcap"),
    );
    semi_real(&path("fr.mcap"), &path("a.mcap"), 3, &["--duration", "60"]);
    semi_real(&path("fr.mcap"), &path("b.mcap"), 3, &["--duration", "60"]);
    assert!(
        std::fs::read(path("a.mcap")).unwrap() == std::fs::read(path("b.mcap")).unwrap(),
        "same seed, different bytes"
    );
    pf_tests::assert_mcap_check(
        &path("a.mcap"),
        &[
            "/scan:foxglove.LaserScan",
            "/odom:foxglove.PoseInFrame",
            "/tf:foxglove.FrameTransforms",
            "/ground_truth:foxglove.PoseInFrame",
        ],
    );
    // The real scans, exactly; the odometry is not the reference (it drifts, in its own frame).
    let ranges = |file: &Path| -> Vec<Vec<f64>> {
        MessageReader::open(file)
            .unwrap()
            .map(|m| m.unwrap())
            .filter(|m| m.topic() == topics::SCAN)
            .map(|m| m.decode::<pf_msgs::foxglove::LaserScan>().unwrap().ranges)
            .collect()
    };
    let sim_scans = ranges(&path("a.mcap"));
    let real_scans = ranges(&path("fr.mcap"));
    assert!(sim_scans.len() >= 200, "{} scans in 60 s", sim_scans.len());
    assert_eq!(sim_scans[..], real_scans[..sim_scans.len()]);

    // A small map (only where the minute went), few particles.
    build_map(&path("a.mcap"), &path("map.yaml"), topics::GROUND_TRUTH);
    replay(
        &path("a.mcap"),
        &path("map.yaml"),
        &path("run.mcap"),
        3,
        dir.path(),
        &["--particles", "2000"],
    );
    // The laser mount came from the recording's `/tf_static` (the log's laser pose is its
    // robot pose), not from the default parameters' 25 cm.
    assert_eq!(laser_offset_cm_of(&path("run.mcap")), 0.0);
    let acc = accuracy_of(&path("a.mcap"), &path("run.mcap"));
    eprintln!(
        "Intel, first 60 s, seed 3, 2000 particles: {}",
        acc.describe()
    );
    assert!(
        acc.converged_after_s.is_some_and(|t| t <= 20.0)
            && acc.translation_rmse_m <= 0.10
            && acc.heading_rmse_deg <= 2.0,
        "{}",
        acc.describe()
    );
}

#[test]
#[ignore = "minutes: the issue's table (four logs, three seeds, full maps)"]
fn semi_real_benchmark_on_the_four_logs() {
    let Some(data) = pf_tests::carmen_dir() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mut rows = Vec::new();
    for log in ["intel", "aces", "csail", "freiburg-079"] {
        let recording = dir.path().join(format!("{log}.mcap"));
        convert(&data.join(format!("{log}-corrected.log.gz")), &recording);
        let map = dir.path().join(format!("{log}.yaml"));
        build_map(&recording, &map, "/reference_pose");
        for seed in 1..=3 {
            let sim = dir.path().join(format!("{log}.semi.{seed}.mcap"));
            let run = dir.path().join(format!("{log}.run.{seed}.mcap"));
            semi_real(&recording, &sim, seed, &[]);
            replay(&sim, &map, &run, seed, dir.path(), &[]);
            let acc = accuracy_of(&sim, &run);
            let row = format!(
                "| {log} | {seed} | {} | {:.3} | {:.2} | {:.3} | {} |",
                acc.converged_after_s
                    .map_or("never".to_owned(), |t| format!("{t:.1}")),
                acc.translation_rmse_m,
                acc.heading_rmse_deg,
                acc.max_translation_error_m,
                acc.converged_after_s.is_some_and(|t| t <= 20.0)
                    && acc.translation_rmse_m <= 0.10
                    && acc.heading_rmse_deg <= 2.0
            );
            eprintln!("{row}");
            rows.push(row);
            for f in [&sim, &run] {
                std::fs::remove_file(f).unwrap();
            }
        }
    }
    println!(
        "| log | seed | converged after, s | RMSE, m | heading RMSE, deg | max error, m | meets |"
    );
    println!("|---|---|---|---|---|---|---|");
    for row in rows {
        println!("{row}");
    }
}
