//! Helpers of the replay tests: converting Wean logs, running `pf-replay run`, reading the
//! estimate track back from the output, judging and drawing it.

#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)] // test helpers: a failure is a test failure

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use pf_msgs::custom::FilterStats;
use pf_msgs::foxglove::{Grid, LaserScan, PoseInFrame};
use pf_msgs::{MapGrid, McapWriter, MessageReader, WriterOptions, topics};
use pf_replay::sweep::measure;

/// `pf-replay simulate -q` on `map` into `out`, with `extra` arguments (`--scenario`, `--seed`,
/// `--duration`, `--params FILE`, ...).
pub fn simulate(map: &Path, out: &Path, extra: &[&str]) {
    let mut args = vec![
        "pf-replay",
        "simulate",
        "--map",
        map.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "-q",
    ];
    args.extend_from_slice(extra);
    let code = pf_replay::cli::run_from_args(args).expect("simulate");
    assert_eq!(code, std::process::ExitCode::SUCCESS);
}

/// [`simulate`] on the shipped demo map: `seconds` of driving from `seed` into `out`, with
/// `extra` arguments (e.g. `--params FILE`).
pub fn simulate_demo(out: &Path, seed: &str, seconds: &str, extra: &[&str]) {
    let map = pf_tests::workspace_root().join("data/demo/demo_map.dat");
    let mut args = vec!["--seed", seed, "--duration", seconds];
    args.extend_from_slice(extra);
    simulate(&map, out, &args);
}

/// The `sensor.laser_offset_cm` a run recorded in its `pf.params` (the mount it used).
pub fn laser_offset_cm_of(run: &Path) -> f64 {
    let (_, params) = pf_msgs::read_metadata(run)
        .unwrap()
        .into_iter()
        .find(|(n, _)| n == topics::META_PARAMS)
        .unwrap();
    let used: serde_json::Value = serde_json::from_str(&params["params"]).unwrap();
    used["sensor"]["laser_offset_cm"].as_f64().unwrap()
}

/// The channels `pf-replay run` writes, as `--require-topic` arguments.
pub const OUTPUT_TOPICS: [&str; 6] = [
    "/pf/pose:foxglove.PoseInFrame",
    "/pf/particles:foxglove.PointCloud",
    "/pf/expected_scan:foxglove.LaserScan",
    "/tf:foxglove.FrameTransforms",
    "/pf/stats:pf.FilterStats",
    "/pf/timing:pf.FilterTiming",
];

/// Input channels passed through.
pub const PASSTHROUGH_TOPICS: [&str; 5] = [
    "/map:foxglove.Grid",
    "/scan:foxglove.LaserScan",
    "/odom:foxglove.PoseInFrame",
    "/robotlog/odometry:robotlog.Odometry",
    "/robotlog/laser:robotlog.Laser",
];

/// Every channel of a run's output, its own and the passed-through ones.
pub fn run_topics() -> Vec<&'static str> {
    let mut all = OUTPUT_TOPICS.to_vec();
    all.extend(PASSTHROUGH_TOPICS);
    all
}

/// A range-table cache shared by the tests of one checkout (the table of the Wean map takes a
/// second or two to build; every test would otherwise build it again).
pub fn table_cache_dir() -> PathBuf {
    pf_tests::workspace_root().join("target/pf-test-range-tables")
}

/// Converts `robotdataN.log` (with `wean.dat`) into `dir`, or `None` (skip) without the data.
pub fn convert_wean_log(log: &str, dir: &Path) -> Option<PathBuf> {
    let wean = pf_tests::wean_dir()?;
    let output = dir.join(log.replace(".log", ".mcap"));
    robotlog2mcap::convert(&robotlog2mcap::ConvertOptions {
        log: wean.join(log),
        map: Some(wean.join("wean.dat")),
        output: output.clone(),
        lenient: false,
        compression: pf_msgs::Compression::Zstd,
        progress: false,
    })
    .expect("converting a Wean log");
    Some(output)
}

/// `pf-replay map build INPUT -o YAML EXTRA...`.
pub fn map_build(
    input: &Path,
    yaml: &Path,
    extra: &[&std::ffi::OsStr],
) -> anyhow::Result<std::process::ExitCode> {
    let head = ["pf-replay", "map", "build"].map(std::ffi::OsStr::new);
    let args = head
        .into_iter()
        .chain([input.as_os_str(), "-o".as_ref(), yaml.as_os_str()])
        .chain(extra.iter().copied());
    pf_replay::cli::run_from_args(args)
}

/// `pf-replay run IN -o OUT --quiet --cache-dir <shared> EXTRA...`.
pub fn run_replay(
    input: &Path,
    output: &Path,
    extra: &[&str],
) -> anyhow::Result<std::process::ExitCode> {
    let cache = table_cache_dir();
    let mut args: Vec<String> = vec![
        "pf-replay".into(),
        "run".into(),
        input.display().to_string(),
        "-o".into(),
        output.display().to_string(),
        "--quiet".into(),
        "--cache-dir".into(),
        cache.display().to_string(),
    ];
    args.extend(extra.iter().map(|s| (*s).to_owned()));
    pf_replay::cli::run_from_args(args)
}

/// The estimate after each update, with its diagnostics.
#[derive(Debug, Clone, Default)]
pub struct Track {
    pub time_ns: Vec<u64>,
    /// Robot position in `map`, metres.
    pub xy_m: Vec<(f64, f64)>,
    pub yaw_rad: Vec<f64>,
    pub position_std_m: Vec<f64>,
    pub beam_agreement: Vec<f64>,
}

impl Track {
    pub fn len(&self) -> usize {
        self.xy_m.len()
    }

    /// Index of the first update at or after `secs` since the first update.
    pub fn index_after(&self, secs: f64) -> usize {
        let t0 = self.time_ns.first().copied().unwrap_or(0);
        self.time_ns
            .iter()
            .position(|&t| (t - t0) as f64 * 1e-9 >= secs)
            .unwrap_or(self.len())
    }
}

/// Reads `/pf/pose` and `/pf/stats` of a run's output.
pub fn read_track(path: &Path) -> Track {
    let mut track = Track::default();
    for message in MessageReader::open(path).expect("opening the output") {
        let message = message.expect("reading the output");
        match message.topic() {
            topics::PF_POSE => {
                let p: PoseInFrame = message.decode().unwrap();
                track.time_ns.push(message.log_time_ns);
                track.xy_m.push((p.pose.position.x, p.pose.position.y));
                track.yaw_rad.push(p.pose.orientation.yaw());
            }
            topics::PF_STATS => {
                let s: FilterStats = message.decode().unwrap();
                track.position_std_m.push(s.position_std_m);
                track.beam_agreement.push(s.beam_agreement);
            }
            _ => {}
        }
    }
    assert_eq!(track.xy_m.len(), track.position_std_m.len());
    track
}

/// The `/map` of a recording.
pub fn read_map(path: &Path) -> MapGrid {
    for message in MessageReader::open(path).unwrap() {
        let message = message.unwrap();
        if message.topic() == topics::MAP {
            let grid: Grid = message.decode().unwrap();
            return MapGrid::from_grid(&grid).unwrap();
        }
    }
    panic!("{} has no /map", path.display());
}

/// Fraction of the positions from index `from` on that lie in a free cell: known, with a
/// probability of being free of at least `min_free` (0.8 = pf-core's default free threshold
/// of 0.2 occupancy). The sweep report's definition ([`measure::free_fraction`]).
pub fn free_fraction(track: &Track, map: &MapGrid, from: usize, min_free: f32) -> f64 {
    let points = &track.xy_m[from.min(track.len())..];
    measure::free_fraction(points, map, (0.0, 0.0), min_free)
}

/// Mean over `[from, ..)` of `values` ([`measure::mean_from`]).
pub fn mean_from(values: &[f64], from: usize) -> f64 {
    measure::mean_from(values, from)
}

/// Mean distance (m) between two tracks' positions from index `from` on (same updates).
pub fn mean_distance(a: &Track, b: &Track, from: usize) -> f64 {
    assert_eq!(a.time_ns, b.time_ns, "the runs filtered different scans");
    measure::mean_distance(&a.xy_m, &b.xy_m, from).unwrap()
}

/// The largest mean pairwise distance over all pairs of tracks, and all pairs' values (the
/// sweep report's seed agreement, [`measure::worst_pair`]).
pub fn pairwise(tracks: &[Track], from: usize) -> (f64, Vec<f64>) {
    let xy: Vec<Vec<(f64, f64)>> = tracks.iter().map(|t| t.xy_m.clone()).collect();
    measure::worst_pair(&xy, from).unwrap()
}

/// Summary figures of one log: used by the CI assertion and the survey.
#[derive(Debug, Clone)]
pub struct LogVerdict {
    pub log: String,
    /// Index from which the runs are judged (the second half of the updates).
    pub judged_from: usize,
    pub free_fraction_min: f64,
    pub beam_agreement_min: f64,
    pub position_std_max_m: f64,
    pub seed_distance_max_m: f64,
    pub seed_distances_m: Vec<f64>,
}

pub fn verdict(log: &str, map: &MapGrid, tracks: &[Track]) -> LogVerdict {
    let from = tracks[0].len() / 2;
    let (seed_distance_max_m, seed_distances_m) = pairwise(tracks, from);
    let fold = |f: &dyn Fn(&Track) -> f64, init: f64, min: bool| {
        tracks
            .iter()
            .map(f)
            .fold(init, |a, b| if min { a.min(b) } else { a.max(b) })
    };
    LogVerdict {
        log: log.to_owned(),
        judged_from: from,
        free_fraction_min: fold(&|t| free_fraction(t, map, from, 0.8), 1.0, true),
        beam_agreement_min: fold(&|t| mean_from(&t.beam_agreement, from), 1.0, true),
        position_std_max_m: fold(&|t| mean_from(&t.position_std_m, from), 0.0, false),
        seed_distance_max_m,
        seed_distances_m,
    }
}

/// Decoded payloads per channel, without `/pf/timing` (the one channel with wall times).
pub fn payloads_by_topic(path: &Path) -> BTreeMap<String, Vec<(u64, Vec<u8>)>> {
    let mut by_topic: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    for message in MessageReader::open(path).unwrap() {
        let message = message.unwrap();
        if message.topic() == topics::PF_TIMING {
            continue;
        }
        by_topic
            .entry(message.topic().to_owned())
            .or_default()
            .push((message.log_time_ns, message.data.clone()));
    }
    by_topic
}

/// robotdata1 converted into `dir`, then copied without its `/robotlog/*` channels (as a
/// recording from a tool other than the converter would be).
pub fn robotlog_free_copy(dir: &Path) -> Option<PathBuf> {
    let full = convert_wean_log("robotdata1.log", dir)?;
    let stripped = dir.join("robotdata1.topics-only.mcap");
    let mut w = McapWriter::create(&stripped, &WriterOptions::default()).unwrap();
    for m in MessageReader::open(&full).unwrap() {
        let m = m.unwrap();
        if !m.topic().starts_with("/robotlog/") {
            w.write_raw(&m).unwrap();
        }
    }
    w.finish().unwrap();
    Some(stripped)
}

/// [`robotlog_free_copy`] with `/scan` turned into a 361-beam laser, half a degree apart
/// from -90 to +90 degrees: beam `2i` is the recorded beam `i`, an odd beam the mean of its
/// two recorded neighbours (the nearer one across a jump of 20 cm or more), the last two the
/// last recorded beam. A cheap stand-in for a half-degree laser's recording.
pub fn half_degree_copy(dir: &Path) -> Option<PathBuf> {
    let topics_only = robotlog_free_copy(dir)?;
    let out = dir.join("robotdata1.half-degree.mcap");
    let mut w = McapWriter::create(&out, &WriterOptions::default()).unwrap();
    for m in MessageReader::open(&topics_only).unwrap() {
        let m = m.unwrap();
        if m.topic() != topics::SCAN {
            w.write_raw(&m).unwrap();
            continue;
        }
        let mut scan: LaserScan = m.decode().unwrap();
        let r = &scan.ranges;
        assert_eq!(r.len(), 180);
        let ranges = (0..361)
            .map(|k| match (k / 2, k % 2) {
                (i, _) if i >= 179 => r[179],
                (i, 0) => r[i],
                (i, _) if (r[i] - r[i + 1]).abs() < 0.2 => 0.5 * (r[i] + r[i + 1]),
                (i, _) => r[i].min(r[i + 1]),
            })
            .collect();
        scan.ranges = ranges;
        scan.start_angle = -std::f64::consts::FRAC_PI_2;
        scan.end_angle = std::f64::consts::FRAC_PI_2;
        w.write(topics::SCAN, m.log_time_ns, &scan).unwrap();
    }
    w.finish().unwrap();
    Some(out)
}
