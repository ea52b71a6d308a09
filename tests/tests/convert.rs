//! End-to-end tests of `robotlog2mcap` and `mcap2robotlog`: the five Wean logs and the map
//! convert to MCAP and back byte for byte, the files pass mcap-check with every channel of
//! the contract, and bad input fails clearly, naming file and line, leaving nothing behind.

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use pf_msgs::custom::{RawLaser, RawOdometry};
use pf_msgs::foxglove::{FrameTransforms, Grid, LaserScan, PoseInFrame};
use pf_msgs::{MapGrid, MessageReader, topics};
use robotlog::MapFile;
use robotlog2mcap::provenance::{FileDigest, keys};
use robotlog2mcap::{ConvertOptions, ConvertReport, ExportOptions, ExportReport};

const LOGS: [&str; 5] = [
    "robotdata1.log",
    "robotdata2.log",
    "robotdata3.log",
    "robotdata4.log",
    "robotdata5.log",
];

/// Every channel of the contract, as `--require-topic` arguments.
const CONVERTED_TOPICS: [&str; 6] = [
    "/map:foxglove.Grid",
    "/odom:foxglove.PoseInFrame",
    "/scan:foxglove.LaserScan",
    "/tf:foxglove.FrameTransforms",
    "/robotlog/odometry:robotlog.Odometry",
    "/robotlog/laser:robotlog.Laser",
];

fn options(log: &Path, map: Option<&Path>, output: &Path) -> ConvertOptions {
    ConvertOptions {
        log: log.to_owned(),
        map: map.map(Path::to_owned),
        output: output.to_owned(),
        lenient: false,
        compression: pf_msgs::Compression::Zstd,
        progress: false,
    }
}

fn convert(log: &Path, map: Option<&Path>, output: &Path) -> robotlog2mcap::Result<ConvertReport> {
    robotlog2mcap::convert(&options(log, map, output))
}

fn export(
    input: &Path,
    output: &Path,
    map_out: Option<&Path>,
) -> robotlog2mcap::Result<ExportReport> {
    robotlog2mcap::export(&ExportOptions {
        input: input.to_owned(),
        output: output.to_owned(),
        map_out: map_out.map(Path::to_owned),
        progress: false,
    })
}

fn metadata(path: &Path, name: &str) -> BTreeMap<String, String> {
    pf_msgs::read_metadata(path)
        .unwrap()
        .into_iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("no {name} metadata in {}", path.display()))
        .1
}

fn count_lines(text: &[u8], letter: u8) -> u64 {
    text.split(|&b| b == b'\n')
        .filter(|l| l.first() == Some(&letter))
        .count() as u64
}

// ---------------------------------------------------------------------------------------
// The real data

#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn all_five_wean_logs_and_the_map_round_trip_byte_for_byte() {
    let Some(wean) = pf_tests::wean_dir() else {
        return;
    };
    let out = pf_tests::output_dir("convert");
    let rebuilt = tempfile::tempdir().unwrap();
    let map_path = wean.join("wean.dat");
    let map_text = std::fs::read(&map_path).unwrap();
    for log in LOGS {
        let source = wean.join(log);
        let mcap = out.join(&log.replace(".log", ".mcap"));
        let report = convert(&source, Some(&map_path), &mcap).unwrap();
        let text = std::fs::read(&source).unwrap();
        assert_eq!(report.text_bytes, text.len() as u64, "{log}");
        assert_eq!(report.counts.get(topics::MAP), 1);
        assert_eq!(
            report.counts.get(topics::ODOM),
            count_lines(&text, b'O'),
            "{log}"
        );
        assert_eq!(
            report.counts.get(topics::SCAN),
            count_lines(&text, b'L'),
            "{log}"
        );
        assert_eq!(
            report.counts.get(topics::TF),
            count_lines(&text, b'O') + count_lines(&text, b'L')
        );
        assert_eq!(report.map_canonical, Some(true));

        let log_back = rebuilt.path().join(log);
        let map_back = rebuilt.path().join(log.replace(".log", ".dat"));
        let back = export(&mcap, &log_back, Some(&map_back)).unwrap();
        assert_eq!(back.verified, Some(true), "{log}");
        // Every Wean line is canonical, so the converter kept no text: the fields rebuilt it.
        assert_eq!(back.lines_from_fields, back.lines, "{log}");
        assert!(
            std::fs::read(&log_back).unwrap() == text,
            "{log} did not come back byte for byte"
        );
        assert!(
            std::fs::read(&map_back).unwrap() == map_text,
            "the map did not come back byte for byte"
        );
        assert_eq!(back.map.as_ref().and_then(|m| m.verified), Some(true));

        pf_tests::assert_mcap_check(&mcap, &CONVERTED_TOPICS);
    }
}

#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn map_values_survive_the_grid_exactly() {
    let Some(wean) = pf_tests::wean_dir() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("r4.mcap");
    convert(
        &wean.join("robotdata4.log"),
        Some(&wean.join("wean.dat")),
        &mcap,
    )
    .unwrap();
    let original = MapFile::open(&wean.join("wean.dat")).unwrap();
    let grid_message = MessageReader::open(&mcap)
        .unwrap()
        .map(Result::unwrap)
        .find(|m| m.topic() == topics::MAP)
        .expect("a /map message");
    let grid: Grid = grid_message.decode().unwrap();
    assert_eq!(grid.frame_id, "map");
    assert_eq!((grid.cell_size.x, grid.cell_size.y), (0.1, 0.1));
    assert_eq!(grid.column_count, 800);
    // Once, at the first record's timestamp.
    let text = std::fs::read_to_string(wean.join("robotdata4.log")).unwrap();
    let first_ts: f64 = text
        .lines()
        .next()
        .unwrap()
        .rsplit(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(grid_message.log_time_ns, pf_msgs::ns_from_secs(first_ts));
    assert_eq!(grid.timestamp.to_ns(), grid_message.log_time_ns);
    let map = MapGrid::from_grid(&grid).unwrap();
    assert_eq!(
        (map.width, map.height),
        (original.width(), original.height())
    );
    let same = map
        .free_probability
        .iter()
        .zip(original.free_probability())
        .all(|(a, b)| a.to_bits() == b.to_bits());
    assert!(same, "a map value changed on its way through the Grid");
    // Row 0 is y = 0: the first cell of the data is the file's first value.
    assert_eq!(map.free_probability[0], original.value(0, 0).unwrap());
    // The occupancy field a viewer colours: int8 percent, -1 unknown.
    let occupancy = |x: usize, y: usize| grid.data[(y * 800 + x) * grid.cell_stride as usize] as i8;
    let (x, y) = (0..800 * 800)
        .map(|i| (i % 800, i / 800))
        .find(|&(x, y)| original.value(x, y) == Some(0.0))
        .expect("a wall cell");
    assert_eq!(occupancy(x, y), 100);
    assert_eq!(occupancy(0, 0), -1);
}

#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn the_gzip_log_converts_to_the_same_text() {
    let Some(wean) = pf_tests::wean_dir() else {
        return;
    };
    let out = pf_tests::output_dir("convert-gz");
    let gz = wean.join("robotdata1.log.gz");
    let mcap = out.join("robotdata1-gz.mcap");
    // With the map, so that every kept output has all six channels for the CI's mcap-check.
    let report = convert(&gz, Some(&wean.join("wean.dat")), &mcap).unwrap();
    let plain = std::fs::read(wean.join("robotdata1.log")).unwrap();
    assert_eq!(report.text_bytes, plain.len() as u64);
    assert_eq!(report.counts.get(topics::MAP), 1);
    let source = metadata(&mcap, topics::META_SOURCE);
    let digest = FileDigest::of_file(&gz).unwrap();
    assert_eq!(source[keys::LOG_GZIP], "true");
    assert_eq!(source[keys::LOG_BYTES], digest.bytes.to_string());
    assert_eq!(source[keys::LOG_SHA256], digest.sha256);
    let dir = tempfile::tempdir().unwrap();
    let back = dir.path().join("r1.log");
    assert_eq!(export(&mcap, &back, None).unwrap().verified, Some(true));
    assert!(std::fs::read(&back).unwrap() == plain);
    // And back to gzip when the output name says so.
    let back_gz = dir.path().join("r1.log.gz");
    assert_eq!(export(&mcap, &back_gz, None).unwrap().verified, Some(true));
    let mut source = robotlog::Source::open(&back_gz).unwrap();
    assert!(source.gzip);
    let mut text = Vec::new();
    std::io::Read::read_to_end(&mut source.reader, &mut text).unwrap();
    assert!(text == plain);
    pf_tests::assert_mcap_check(&mcap, &CONVERTED_TOPICS);
}

#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn metadata_names_the_sources_and_the_tool() {
    let Some(wean) = pf_tests::wean_dir() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("r5.mcap");
    let (log, map) = (wean.join("robotdata5.log"), wean.join("wean.dat"));
    convert(&log, Some(&map), &mcap).unwrap();
    let source = metadata(&mcap, topics::META_SOURCE);
    let (log_digest, map_digest) = (
        FileDigest::of_file(&log).unwrap(),
        FileDigest::of_file(&map).unwrap(),
    );
    assert_eq!(
        source[keys::TOOL],
        format!("robotlog2mcap {}", env!("CARGO_PKG_VERSION"))
    );
    assert_eq!(source[keys::LOG_NAME], "robotdata5.log");
    assert_eq!(source[keys::LOG_BYTES], log_digest.bytes.to_string());
    assert_eq!(source[keys::LOG_SHA256], log_digest.sha256);
    assert_eq!(source[keys::TEXT_SHA256], log_digest.sha256);
    assert_eq!(source[keys::MAP_NAME], "wean.dat");
    assert_eq!(source[keys::MAP_BYTES], map_digest.bytes.to_string());
    assert_eq!(source[keys::MAP_SHA256], map_digest.sha256);
    assert_eq!(source[keys::FINAL_NEWLINE], "true");
    let header = metadata(&mcap, topics::META_MAP_HEADER);
    assert_eq!(header["size_line"], "global_map[0]: 800 800");
    assert_eq!(header["resolution_cm"], "10");
}

/// The channel contract of issue 2, message by message, on the first records of log 1.
#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn messages_follow_the_channel_contract() {
    let Some(wean) = pf_tests::wean_dir() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("r1.mcap");
    convert(&wean.join("robotdata1.log"), None, &mcap).unwrap();
    let text = std::fs::read_to_string(wean.join("robotdata1.log")).unwrap();
    let first_laser = text.lines().find(|l| l.starts_with('L')).unwrap();
    let first_odom = text.lines().find(|l| l.starts_with('O')).unwrap();
    let field = |line: &str, i: usize| line.split(' ').nth(i).unwrap().parse::<f64>().unwrap();
    let ts_ns =
        |line: &str| pf_msgs::ns_from_secs(line.split(' ').next_back().unwrap().parse().unwrap());
    let mut seen = BTreeMap::new();
    for message in MessageReader::open(&mcap).unwrap() {
        let m = message.unwrap();
        if seen.insert(m.topic().to_owned(), ()).is_some() {
            continue;
        }
        match m.topic() {
            topics::SCAN => {
                let scan: LaserScan = m.decode().unwrap();
                assert_eq!(m.log_time_ns, ts_ns(first_laser));
                assert_eq!(scan.timestamp.to_ns(), m.log_time_ns);
                assert_eq!(scan.frame_id, "laser");
                assert_eq!(scan.ranges.len(), 180);
                assert_eq!(scan.ranges[0], field(first_laser, 7) / 100.0);
                assert_eq!(scan.start_angle, -std::f64::consts::FRAC_PI_2);
                // Beam i at -90 + i degrees: the last of 180 at +89.
                assert!((scan.end_angle.to_degrees() - 89.0).abs() < 1e-12);
                assert!(scan.intensities.is_empty());
            }
            topics::ODOM => {
                let pose: PoseInFrame = m.decode().unwrap();
                assert_eq!(m.log_time_ns, ts_ns(first_odom));
                assert_eq!(pose.frame_id, "odom");
                assert_eq!(pose.pose.position.x, field(first_odom, 1) / 100.0);
                assert!((pose.pose.orientation.yaw() - field(first_odom, 3)).abs() < 1e-12);
            }
            topics::TF => {
                // Log 1 starts with a scan: odom -> base_link at its robot pose.
                let tf: FrameTransforms = m.decode().unwrap();
                assert_eq!(tf.transforms.len(), 1);
                let base = &tf.transforms[0];
                assert_eq!(
                    (base.parent_frame_id.as_str(), base.child_frame_id.as_str()),
                    ("odom", "base_link")
                );
                assert_eq!(base.translation.x, field(first_laser, 1) / 100.0);
            }
            topics::TF_STATIC => {
                // The unlocalized map -> odom (identity) and the 25 cm mount, in one message.
                let tf: FrameTransforms = m.decode().unwrap();
                let frames: Vec<_> = tf
                    .transforms
                    .iter()
                    .map(|t| (t.parent_frame_id.as_str(), t.child_frame_id.as_str()))
                    .collect();
                assert_eq!(frames, [("map", "odom"), ("base_link", "laser")]);
                let (map, laser) = (&tf.transforms[0], &tf.transforms[1]);
                assert_eq!((map.translation.x, map.translation.y), (0.0, 0.0));
                assert_eq!((laser.translation.x, laser.translation.y), (0.25, 0.0));
            }
            topics::RAW_LASER => {
                let raw: RawLaser = m.decode().unwrap();
                assert!(raw.line.is_empty(), "a canonical line is left out");
                assert_eq!(raw.x_cm, field(first_laser, 1));
                assert_eq!(raw.ranges_cm.len(), 180);
            }
            topics::RAW_ODOMETRY => {
                let raw: RawOdometry = m.decode().unwrap();
                assert!(raw.line.is_empty(), "a canonical line is left out");
                assert_eq!(raw.ts_s, field(first_odom, 4));
            }
            other => panic!("unexpected topic {other}"),
        }
    }
    assert_eq!(seen.len(), 6);
}

// ---------------------------------------------------------------------------------------
// Synthetic input: odd spellings, bad lines, unsafe outputs. Needs no data.

fn odom(ts: &str) -> String {
    format!("O 49.021999 19.049999 -2.857103 {ts}")
}

fn laser(ts: &str) -> String {
    let ranges = vec!["66"; 180].join(" ");
    format!("L -94.234001 -139.953995 -1.342158 -88.567719 -164.303391 -1.342158 {ranges} {ts}")
}

struct Case {
    dir: tempfile::TempDir,
}

impl Case {
    fn new() -> Self {
        Self {
            dir: tempfile::tempdir().unwrap(),
        }
    }

    fn file(&self, name: &str, text: &str) -> PathBuf {
        let path = self.dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        path
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// Names in the directory (temporary files would show up here).
    fn listing(&self) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(self.dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    /// Converts `text` and expects an error; checks that nothing was left behind.
    fn convert_error(&self, text: &str) -> String {
        let log = self.file("bad.log", text);
        let before = self.listing();
        let err = convert(&log, None, &self.path("out.mcap")).unwrap_err();
        assert_eq!(
            self.listing(),
            before,
            "a conversion that failed left files behind"
        );
        err.to_string()
    }
}

#[test]
fn odd_but_valid_text_round_trips_byte_for_byte() {
    let case = Case::new();
    let texts = [
        format!("{}\r\n{}\r\n", odom("0.5"), laser("1.0")),
        format!("O 1e2 +2 .5 1\n{}\nO  1 2\t3 2.000\n", laser("1.5")),
        format!("{}\n{}", odom("0"), odom("1")), // no newline at the end
        // Canonical lines (their fields rebuild them) beside one that keeps its text.
        format!(
            "{}\n{}\nO 1e2 +2 .5 2.000000\n",
            odom("0.500000"),
            laser("1.000000")
        ),
    ];
    let from_fields = [0, 0, 0, 2];
    for (i, text) in texts.iter().enumerate() {
        let log = case.file(&format!("odd{i}.log"), text);
        let mcap = case.path(&format!("odd{i}.mcap"));
        convert(&log, None, &mcap).unwrap();
        let back = case.path(&format!("odd{i}.back"));
        let report = export(&mcap, &back, None).unwrap();
        assert_eq!(report.verified, Some(true));
        assert_eq!(report.lines_from_fields, from_fields[i], "case {i}");
        assert_eq!(std::fs::read(&back).unwrap(), text.as_bytes(), "case {i}");
    }
}

#[test]
fn each_bad_line_is_an_error_naming_file_line_and_what_was_expected() {
    let case = Case::new();
    let good = odom("0.5");
    let cases: Vec<(String, &str)> = vec![
        (
            format!("{good}\nO 1 2 3\n{good}\n"),
            "bad.log:2:8: `O` record has 4 fields, expected 5",
        ),
        (
            format!("{good}\n{}\n", laser("1").replacen(" 66", "", 1)),
            "bad.log:2:",
        ),
        (
            format!("{good}\nO 1 2 x 1\n"),
            "bad.log:2:7: field 4 (`theta`): expected a number, found \"x\"",
        ),
        (
            format!("{good}\nO 1 NaN 3 1\n"),
            "bad.log:2:5: field 3 (`y`): expected a finite number",
        ),
        (
            format!("{good}\nO 1 inf 3 1\n"),
            "expected a finite number, found \"inf\"",
        ),
        (
            format!("{good}\n{}\n", laser("1").replacen(" 66 ", " -66 ", 1)),
            "field 8 (`r1`): expected a range >= 0 cm",
        ),
        (
            format!("{good}\n{}", &laser("1")[..400]),
            "bad.log:2:401: truncated last line (no newline at the end of the file)",
        ),
        (format!("{good}\n{}\n", odom("0.25")), "bad.log:2:"),
        (
            format!("{good}\nX 1 2 3\n"),
            "bad.log:2:1: unknown record type \"X\"",
        ),
        (format!("{good}\n\n{good}\n"), "bad.log:2: empty line"),
        (String::new(), "bad.log: empty file"),
    ];
    for (text, expected) in &cases {
        let message = case.convert_error(text);
        assert!(
            message.contains(expected),
            "expected {expected:?} in {message:?}"
        );
    }
    let backwards = case.convert_error(&format!("{good}\n{}\n", odom("0.25")));
    assert!(
        backwards.contains("timestamp 0.25 s is earlier than 0.5 s on line 1"),
        "{backwards}"
    );
}

#[test]
fn a_bad_line_far_into_a_big_file_leaves_no_partial_output() {
    let case = Case::new();
    let mut text = String::new();
    for i in 0..3000 {
        text.push_str(&laser(&format!("{i}.0")));
        text.push('\n');
    }
    text.push_str("O 1 2 3 oops\n");
    let message = case.convert_error(&text);
    assert!(message.contains("bad.log:3001:"), "{message}");
}

#[test]
fn lenient_mode_skips_counts_and_rebuilds_the_good_lines() {
    let case = Case::new();
    let (a, b, c) = (odom("0.5"), laser("1"), odom("2"));
    let text = format!("{a}\nX\n{b}\nO 1 2 3 0.1\n{c}\nO 1 2 3\n");
    let log = case.file("lenient.log", &text);
    let mcap = case.path("lenient.mcap");
    let mut opts = options(&log, None, &mcap);
    opts.lenient = true;
    let report = robotlog2mcap::convert(&opts).unwrap();
    assert_eq!(report.skipped.skipped_lines, 3);
    let lines: Vec<u64> = report.skipped.first_errors.iter().map(|e| e.line).collect();
    assert_eq!(lines, [2, 4, 6]);
    assert_eq!(report.counts.records(), 3);
    let back = case.path("lenient.back");
    assert_eq!(export(&mcap, &back, None).unwrap().verified, Some(true));
    assert_eq!(
        std::fs::read_to_string(&back).unwrap(),
        format!("{a}\n{b}\n{c}\n")
    );
    let source = metadata(&mcap, topics::META_SOURCE);
    assert_eq!(source[keys::SKIPPED_LINES], "3");
    // The file's own hash, not the kept lines'.
    assert_eq!(
        source[keys::LOG_SHA256],
        FileDigest::of_file(&log).unwrap().sha256
    );
}

#[test]
fn bad_maps_are_clear_errors() {
    let case = Case::new();
    let log = case.file("ok.log", &format!("{}\n", odom("0")));
    let cases = [
        (
            "global_map[0]: 3 2\n0.1 0.2 0.3\n-1\n",
            "map.dat:3: the size line promises 6 cells (3 x 2) but the file ends after 4",
        ),
        (
            "global_map[0]: 100000 100000\n",
            "map.dat:1: map size 100000 x 100000 is beyond the limit of 20000 x 20000",
        ),
        (
            "global_map[0]: 2 1\n0.5 1.5\n",
            "map.dat:2:5: cell (x 1, y 0): expected a free-space probability",
        ),
        (
            "just some text\n",
            "map.dat:1: expected a line `global_map[0]: WIDTH HEIGHT`",
        ),
    ];
    for (text, expected) in cases {
        let map = case.file("map.dat", text);
        let err = convert(&log, Some(&map), &case.path("out.mcap"))
            .unwrap_err()
            .to_string();
        assert!(err.contains(expected), "expected {expected:?} in {err:?}");
        assert!(!case.path("out.mcap").exists());
    }
}

#[test]
fn an_input_is_never_overwritten() {
    let case = Case::new();
    let text = format!("{}\n", odom("0"));
    let log = case.file("in.log", &text);
    let map = case.file("in.dat", "global_map[0]: 1 1\n0.5 \n");
    for output in [
        log.clone(),
        case.dir.path().join(".").join("in.log"),
        map.clone(),
    ] {
        let err = convert(&log, Some(&map), &output).unwrap_err();
        assert!(
            matches!(err, robotlog2mcap::Error::WouldOverwriteInput { .. }),
            "{err}"
        );
    }
    assert_eq!(std::fs::read_to_string(&log).unwrap(), text);
    let mcap = case.path("ok.mcap");
    convert(&log, Some(&map), &mcap).unwrap();
    let before = std::fs::read(&mcap).unwrap();
    for (out, map_out) in [
        (mcap.clone(), None),
        (case.path("x.log"), Some(mcap.clone())),
    ] {
        let err = export(&mcap, &out, map_out.as_deref()).unwrap_err();
        assert!(
            matches!(err, robotlog2mcap::Error::WouldOverwriteInput { .. }),
            "{err}"
        );
    }
    assert_eq!(std::fs::read(&mcap).unwrap(), before);
    assert!(!case.path("x.log").exists());
}

#[test]
fn an_mcap_given_as_the_log_is_named_as_such() {
    // The way back mixed up (`robotlog2mcap out.mcap`) used to say "line 1, column 1: not
    // valid UTF-8 text".
    let case = Case::new();
    let log = case.file("in.log", &format!("{}\n", odom("0")));
    let mcap = case.path("in.mcap");
    convert(&log, None, &mcap).unwrap();
    let out = case.path("again.mcap");
    let err = convert(&mcap, None, &out).unwrap_err().to_string();
    assert!(
        err.contains("in.mcap") && err.contains("this is an MCAP file, not a text log"),
        "{err}"
    );
    assert!(!out.exists());
}

#[test]
fn the_cli_prints_errors_with_their_cause_and_exits_2() {
    let case = Case::new();
    let log = case.file("bad.log", "O 1 2 3\n");
    let args = robotlog2mcap::cli::to_mcap::Args {
        log: log.clone(),
        map: None,
        output: case.path("out.mcap"),
        lenient: false,
        compression: pf_msgs::Compression::Lz4,
        format: None,
        laser_fov_deg: None,
        laser_step_deg: None,
        max_backstep_secs: 1.0,
        profile: Default::default(),
        quiet: true,
    };
    let err = robotlog2mcap::cli::to_mcap::run(&args).unwrap_err();
    let message = format!("{err:#}");
    assert!(message.starts_with("converting "), "{message}");
    assert!(
        message.contains("bad.log:1:8: `O` record has 4 fields"),
        "{message}"
    );
    let code = robotlog2mcap::cli::to_mcap::main_with_args([
        "robotlog2mcap".into(),
        log.into_os_string(),
        "-o".into(),
        case.path("out.mcap").into_os_string(),
        "--quiet".into(),
    ]);
    assert_eq!(code, std::process::ExitCode::from(2));
    assert!(!case.path("out.mcap").exists());
}

#[test]
fn an_mcap_without_raw_records_cannot_become_a_log() {
    let case = Case::new();
    let mcap = case.path("poses.mcap");
    let mut w = pf_msgs::McapWriter::create(&mcap, &pf_msgs::WriterOptions::default()).unwrap();
    w.write(
        topics::ODOM,
        5,
        &PoseInFrame::planar(5, "odom", 1.0, 2.0, 0.0),
    )
    .unwrap();
    w.finish().unwrap();
    let err = export(&mcap, &case.path("out.log"), None)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("no /robotlog/odometry, /robotlog/laser or /carmen/log messages"),
        "{err}"
    );
    assert!(!case.path("out.log").exists());
}
