//! End-to-end tests of CARMEN logs through `robotlog2mcap` and `mcap2log`: the four shared
//! Radish logs convert to MCAP that passes mcap-check and come back byte for byte; the
//! scans carry their real angles; bad input fails naming file, line and column, leaving
//! nothing behind, or is skipped and counted with `--lenient`.

#![allow(clippy::unwrap_used)]

use std::io::Read;
use std::path::{Path, PathBuf};

use pf_msgs::foxglove::{LaserScan, PoseInFrame};
use pf_msgs::{MessageReader, topics};
use robotlog2mcap::carmen_msgs::{RAW_LINES, REFERENCE_POSE};
use robotlog2mcap::{ConvertOptions, ConvertReport, ExportOptions, InputOptions, LogFormat};

/// The shared logs: name, scans, beams.
const LOGS: [(&str, u64, usize); 4] = [
    ("intel-corrected.log.gz", 910, 180),
    ("aces-corrected.log.gz", 440, 180),
    ("csail-corrected.log.gz", 406, 361),
    ("freiburg-079-corrected.log.gz", 4791, 360),
];

const TOPICS: [&str; 5] = [
    "/scan:foxglove.LaserScan",
    "/odom:foxglove.PoseInFrame",
    "/tf:foxglove.FrameTransforms",
    "/reference_pose:foxglove.PoseInFrame",
    "/carmen/log:carmen.Line",
];

fn options(log: &Path, output: &Path, lenient: bool) -> ConvertOptions {
    ConvertOptions {
        log: log.to_owned(),
        map: None,
        output: output.to_owned(),
        lenient,
        compression: pf_msgs::Compression::Zstd,
        progress: false,
    }
}

fn convert(log: &Path, output: &Path) -> robotlog2mcap::Result<ConvertReport> {
    robotlog2mcap::convert(&options(log, output, false))
}

fn text_of(path: &Path) -> Vec<u8> {
    let mut source = robotlog::Source::open(path).unwrap();
    let mut text = Vec::new();
    source.reader.read_to_end(&mut text).unwrap();
    text
}

#[test]
#[cfg_attr(
    not(has_carmen_data),
    ignore = "needs ../shared/data/carmen or CARMEN_DATA_DIR"
)]
fn the_four_radish_logs_round_trip_byte_for_byte_and_pass_mcap_check() {
    let Some(dir) = pf_tests::carmen_dir() else {
        return;
    };
    let out = pf_tests::output_dir("carmen_round_trip");
    for (name, scans, beams) in LOGS {
        let log = dir.join(name);
        let stem = name.trim_end_matches(".log.gz");
        let mcap = out.join(&format!("{stem}.mcap"));
        let report = convert(&log, &mcap).unwrap();
        assert_eq!(report.counts.get(topics::SCAN), scans, "{name}");
        assert_eq!(report.counts.get(REFERENCE_POSE), scans, "{name}");
        let carmen = report.carmen.as_ref().unwrap();
        assert_eq!(carmen.timing.scan_pose_copies, scans, "{name}");
        assert_eq!(carmen.lasers[&1].1.beams, beams, "{name}");
        pf_tests::assert_mcap_check(&mcap, &TOPICS);

        let back = out.join(&format!("{stem}.log"));
        let exported = robotlog2mcap::export(&ExportOptions {
            input: mcap.clone(),
            output: back.clone(),
            map_out: None,
            progress: false,
        })
        .unwrap();
        assert_eq!(exported.verified, Some(true), "{name}");
        assert!(
            std::fs::read(&back).unwrap() == text_of(&log),
            "{name} differs"
        );
        std::fs::remove_file(&back).unwrap();
    }
}

#[test]
#[cfg_attr(
    not(has_carmen_data),
    ignore = "needs ../shared/data/carmen or CARMEN_DATA_DIR"
)]
fn scans_carry_their_real_angles_and_reference_poses_follow_the_scans() {
    let Some(dir) = pf_tests::carmen_dir() else {
        return;
    };
    let out = pf_tests::output_dir("carmen_angles");
    let half_pi = std::f64::consts::FRAC_PI_2;
    // (log, first beam, last beam) in radians; CSAIL states its fov as 3.14159 in a PARAM.
    let cases = [
        (
            "aces-corrected.log.gz",
            -half_pi,
            half_pi - 1f64.to_radians(),
            1e-12,
        ),
        ("csail-corrected.log.gz", -half_pi, half_pi, 2e-6),
    ];
    for (name, start, end, tolerance) in cases {
        let mcap = out.join(&format!("{name}.mcap"));
        convert(&dir.join(name), &mcap).unwrap();
        let mut scan = None;
        let mut reference = None;
        let mut lines = 0;
        for m in MessageReader::open(&mcap).unwrap() {
            let m = m.unwrap();
            match m.topic() {
                topics::SCAN if scan.is_none() => {
                    scan = Some((m.log_time_ns, m.decode::<LaserScan>().unwrap()))
                }
                REFERENCE_POSE if reference.is_none() => {
                    reference = Some((m.log_time_ns, m.decode::<PoseInFrame>().unwrap()))
                }
                RAW_LINES => lines += 1,
                _ => {}
            }
        }
        let (scan_ns, scan) = scan.unwrap();
        assert!(
            (scan.start_angle - start).abs() < tolerance,
            "{name}: {}",
            scan.start_angle
        );
        assert!(
            (scan.end_angle - end).abs() < tolerance,
            "{name}: {}",
            scan.end_angle
        );
        assert_eq!(scan.frame_id, "laser");
        let (reference_ns, pose) = reference.unwrap();
        assert_eq!((reference_ns, pose.frame_id.as_str()), (scan_ns, "map"));
        assert!(lines > 0);
    }
}

/// Writes `text` as a log in a fresh directory; returns (dir guard, log, output).
fn bad_log(text: &[u8]) -> (tempfile::TempDir, PathBuf, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("bad.log");
    std::fs::write(&log, text).unwrap();
    let output = dir.path().join("bad.mcap");
    (dir, log, output)
}

fn carmen_error(text: &[u8]) -> String {
    let (_dir, log, output) = bad_log(text);
    let input = InputOptions {
        format: Some(LogFormat::Carmen),
        ..InputOptions::default()
    };
    let err = robotlog2mcap::convert_with(&options(&log, &output, false), &input).unwrap_err();
    assert!(
        !output.exists(),
        "a failed conversion left {}",
        output.display()
    );
    err.to_string()
}

const GOOD: &str = "ODOM 0 0 0 0 0 0 1.5 h 1.5\n";

#[test]
fn each_kind_of_bad_line_is_an_error_naming_file_line_and_column() {
    let cases: [(String, &str); 8] = [
        (
            format!("{GOOD}ODOM 0 0 0 0 0\n"),
            ":2:15: `ODOM` has 6 fields, expected 7 or 10",
        ),
        (
            format!("{GOOD}ODOM 0 zero 0 0 0 0 2 h 2\n"),
            ":2:8: field 3 (`y`): expected a number",
        ),
        (
            format!("{GOOD}ODOM 0 NaN 0 0 0 0 2 h 2\n"),
            ":2:8: field 3 (`y`): expected a finite number",
        ),
        (
            format!("{GOOD}FLASER 3 1 2 0 0 0 0 0 0 2 h 2\n"),
            ":2:8: `FLASER`: field 2 (`num_readings`) says 3",
        ),
        (
            format!("ODOM 0 0 0 0 0 0 9 h 9\n{GOOD}"),
            ":2:18: timestamp 1.5 s is 7.5 s earlier than 9 s on line 1",
        ),
        (format!("{GOOD}ODOM 0 0 0"), ":2:11: truncated last line"),
        (
            format!("{GOOD}\u{7f}ELF\u{1}\u{2}\n"),
            ":2:1: \"\\u{7f}ELF\\u{1}\\u{2}\" is not a message name",
        ),
        (String::new(), "empty file"),
    ];
    for (text, want) in cases {
        let message = carmen_error(text.as_bytes());
        assert!(message.contains(want), "{text:?}: {message}");
        assert!(message.contains("bad.log"), "{message}");
    }
    let message = carmen_error(b"ODOM 0 0 0 0 0 0 1 h 1\n\xff\xfe\x00binary\n");
    assert!(
        message.contains(":2:1: the line is not valid UTF-8"),
        "{message}"
    );
}

#[test]
fn lenient_conversion_skips_and_counts_and_the_rest_round_trips() {
    let (_dir, log, output) =
        bad_log(b"# c\nODOM 0 0 0 0 0 0 1 h 1\nODOM x\nODOM 0 0 0 0 0 0 2 h 2\n");
    let report = robotlog2mcap::convert(&options(&log, &output, true)).unwrap();
    let carmen = report.carmen.unwrap();
    assert_eq!(carmen.skipped.skipped_lines, 1);
    assert_eq!(carmen.skipped.first_errors[0].line, 3);
    assert_eq!(report.counts.records(), 3);
    let back = output.with_extension("log");
    let exported = robotlog2mcap::export(&ExportOptions {
        input: output,
        output: back.clone(),
        map_out: None,
        progress: false,
    })
    .unwrap();
    assert_eq!(exported.verified, Some(true));
    assert_eq!(
        std::fs::read(back).unwrap(),
        b"# c\nODOM 0 0 0 0 0 0 1 h 1\nODOM 0 0 0 0 0 0 2 h 2\n"
    );
}

#[test]
fn the_format_is_detected_from_the_content() {
    let (_dir, log, _) = bad_log(b"# a CARMEN log\nODOM 0 0 0 0 0 0 1 h 1\n");
    assert_eq!(LogFormat::detect(&log).unwrap(), LogFormat::Carmen);
    let (_dir, log, _) = bad_log(b"O 1 2 3 4\n");
    assert_eq!(LogFormat::detect(&log).unwrap(), LogFormat::Robotlog);
}
