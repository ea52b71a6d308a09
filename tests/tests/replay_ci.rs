//! CI tests of `pf-replay run`: it localizes on a real Wean log with seeds that agree, its
//! output is reproducible across thread counts and passes mcap-check, and bad input fails
//! clearly.

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use crate::support;
use support::*;

use pf_msgs::custom::{FilterStats, FilterTiming};
use pf_msgs::{MapGrid, McapWriter, MessageReader, WriterOptions, topics};

/// `pf-replay run IN -o OUT ...` with the shared table cache (`args` start with IN -o OUT).
fn replay(args: &[&str]) -> anyhow::Result<ExitCode> {
    run_replay(Path::new(args[0]), Path::new(args[2]), &args[3..])
}

fn path_str(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A short simulated run on the shipped demo map.
fn simulated(dir: &Path, seconds: u32) -> PathBuf {
    let out = dir.join("sim.mcap");
    support::simulate_demo(&out, "3", &seconds.to_string(), &[]);
    out
}

/// Every message by topic: (log time, payload).
type Messages = BTreeMap<String, Vec<(u64, Vec<u8>)>>;

fn messages(file: &Path) -> Messages {
    let mut by_topic: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    for m in MessageReader::open(file).unwrap() {
        let m = m.unwrap();
        by_topic
            .entry(m.topic().to_owned())
            .or_default()
            .push((m.log_time_ns, m.data));
    }
    by_topic
}

/// Replays `input` with 1 and 2 threads (and `extra` arguments) into `dir`; checks that
/// every channel but `/pf/timing` is byte-identical and returns the messages of the first.
fn thread_independent(
    input: &Path,
    dir: &pf_tests::OutputDir,
    name: &str,
    extra: &[&str],
) -> (PathBuf, Messages) {
    let one = dir.join(&format!("{name}.threads1.mcap"));
    let two = dir.join(&format!("{name}.threads2.mcap"));
    for (file, threads) in [(&one, "1"), (&two, "2")] {
        let mut args = vec![
            path_str(input),
            "-o",
            path_str(file),
            "--seed",
            "5",
            "--threads",
            threads,
        ];
        args.extend(extra);
        assert_eq!(replay(&args).unwrap(), ExitCode::SUCCESS);
    }
    let (a, b) = (messages(&one), messages(&two));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (topic, msgs) in &a {
        if topic == topics::PF_TIMING {
            assert_eq!(msgs.len(), b[topic].len(), "{topic}");
            continue;
        }
        assert!(
            msgs == &b[topic],
            "{name}: {topic} differs between 1 and 2 threads"
        );
    }
    (one, a)
}

/// The `/pf/stats` of a run, after checking them against its `/pf/timing`: the timing
/// keeps the resampling apart from the sensor update (non-zero exactly when the update
/// resampled), and the parts add up to the total.
fn stats_with_their_timing(run: &Messages) -> Vec<FilterStats> {
    let (stats, timing) = (&run[topics::PF_STATS], &run[topics::PF_TIMING]);
    assert_eq!(stats.len(), timing.len());
    stats
        .iter()
        .zip(timing)
        .map(|(stats, timing)| {
            let stats: FilterStats = serde_json::from_slice(&stats.1).unwrap();
            let timing: FilterTiming = serde_json::from_slice(&timing.1).unwrap();
            assert_eq!(
                stats.resampled,
                timing.resample_ms > 0.0,
                "{stats:?} {timing:?}"
            );
            let parts = timing.motion_ms + timing.sensor_ms + timing.resample_ms;
            assert!((parts - timing.total_ms).abs() < 1e-9, "{timing:?}");
            stats
        })
        .collect()
}

#[test]
fn the_multi_hypothesis_preset_is_independent_of_the_thread_count() {
    let out = pf_tests::output_dir("replay-hypotheses");
    let input = simulated(&out.path, 20);
    let preset = pf_tests::workspace_root().join("data/params.wean.json");
    let (file, a) = thread_independent(&input, &out, "wean", &["--params", path_str(&preset)]);
    for stats in stats_with_their_timing(&a) {
        assert!(
            stats.hypotheses >= 1 || stats.update_index == 0,
            "{stats:?}"
        );
    }
    assert!(
        a[topics::PF_POSE].len() > 50,
        "{} estimates",
        a[topics::PF_POSE].len()
    );
    pf_tests::assert_mcap_check(&file, &run_topics());
}

#[test]
fn the_likelihood_field_replays_thread_independently_and_says_so_in_its_stats() {
    let out = pf_tests::output_dir("replay-likelihood-field");
    let input = simulated(&out.path, 15);
    let (file, a) = thread_independent(
        &input,
        &out,
        "lf",
        &[
            "--set",
            "sensor.model=likelihood_field",
            "--particles",
            "2000",
            "--set",
            "filter.initial_particles=20000",
        ],
    );
    let stats = stats_with_their_timing(&a);
    assert!(stats.len() > 50, "{} updates", stats.len());
    assert!(stats.iter().all(|s| s.sensor_model == "likelihood_field"));
    pf_tests::assert_mcap_check(&file, &run_topics());
}

#[test]
fn output_is_identical_for_one_and_two_threads_and_passes_mcap_check() {
    let out = pf_tests::output_dir("replay");
    let input = simulated(&out.path, 30);
    let (one, a) = thread_independent(&input, &out, "plain", &[]);
    assert!(
        a[topics::PF_POSE].len() > 100,
        "{} estimates",
        a[topics::PF_POSE].len()
    );
    for stats in stats_with_their_timing(&a) {
        assert_eq!(stats.hypotheses, 1, "a single cloud is one hypothesis");
    }
    pf_tests::assert_mcap_check(&one, &run_topics());
    // The pf.params record says what made the run.
    let meta = pf_msgs::read_metadata(&one).unwrap();
    let params = meta
        .iter()
        .find(|(n, _)| n == topics::META_PARAMS)
        .expect("pf.params");
    assert_eq!(params.1.get("seed").map(String::as_str), Some("5"));
}

/// The summary of `pf-replay run INPUT -o OUTPUT` with `set` overrides and `--particles`.
fn summary_of(
    input: &Path,
    output: &Path,
    set: &[&str],
    particles: Option<usize>,
) -> pf_replay::run::RunSummary {
    let config = pf_replay::run::RunConfig::from_args(pf_replay::run::RunArgs {
        input: input.to_owned(),
        output: Some(output.to_owned()),
        params: pf_replay::params_file::ParamSources {
            params: None,
            set: set.iter().map(|s| (*s).to_owned()).collect(),
        },
        seed: 0,
        particles,
        threads: None,
        snapshot_every: 0,
        snapshot_max: pf_replay::run::DEFAULT_SNAPSHOT_MAX,
        no_passthrough: true,
        allow_truncated: false,
        window: pf_replay::run::WindowArgs {
            cache_dir: Some(table_cache_dir()),
            ..Default::default()
        },
        source: Default::default(),
        quiet: true,
        profile: Default::default(),
        live: Default::default(),
    })
    .unwrap();
    pf_replay::run::replay(&config).unwrap()
}

#[test]
fn the_summary_reports_the_particle_counts_kld_used_not_filter_particles() {
    // `pf-replay run` and `demo` printed `filter.particles` (10,000) as "the" particle count,
    // while KLD (the default) kept 2000 and `--particles` changed nothing a user could see.
    let dir = tempfile::tempdir().unwrap();
    let input = simulated(dir.path(), 8);
    let output = dir.path().join("out.mcap");
    let kld = summary_of(&input, &output, &[], Some(20_000));
    let counts: Vec<usize> = messages(&output)[topics::PF_STATS]
        .iter()
        .map(|m| {
            serde_json::from_slice::<FilterStats>(&m.1)
                .unwrap()
                .particle_count as usize
        })
        .collect();
    let n = kld.particles;
    assert_eq!(n.min, *counts.iter().min().unwrap());
    assert_eq!(n.max, *counts.iter().max().unwrap());
    let mean = counts.iter().sum::<usize>() as f64 / counts.len() as f64;
    assert!((n.mean - mean).abs() < 1e-9, "{n:?} vs {mean}");
    assert!(n.max < 20_000, "{n:?}: KLD's count, not --particles");
    assert!(
        kld.line(None)
            .contains(&format!("particles {}", n.describe()))
    );
    let fixed = summary_of(&input, &output, &["filter.kld.enabled=false"], Some(300));
    assert_eq!((fixed.particles.min, fixed.particles.max), (300, 300));
    assert!(
        fixed.line(None).contains("; particles 300; "),
        "{}",
        fixed.line(None)
    );
}

#[test]
fn the_laser_mount_comes_from_the_recording_unless_set() {
    let dir = tempfile::tempdir().unwrap();
    // The simulator writes its robot's mount, 25 cm, on `/tf_static`, as the converters do.
    let input = simulated(dir.path(), 3);
    let file = dir.path().join("p.json");
    std::fs::write(&file, r#"{"sensor": {"laser_offset_cm": 5.0}}"#).unwrap();
    let output = dir.path().join("out.mcap");
    let run = |extra: &[&str]| {
        let mut args = vec![
            path_str(&input),
            "-o",
            path_str(&output),
            "--particles",
            "200",
        ];
        args.extend_from_slice(extra);
        assert_eq!(replay(&args).unwrap(), ExitCode::SUCCESS);
        laser_offset_cm_of(&output)
    };
    // The recording beats a parameter file (whose every key would otherwise hide it) ...
    assert_eq!(run(&["--params", path_str(&file)]), 25.0);
    // ... and `--set` beats the recording.
    assert_eq!(run(&["--set", "sensor.laser_offset_cm=10"]), 10.0);
}

#[test]
fn a_recording_without_scans_is_an_error_listing_its_topics() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("map-only.mcap");
    let mut w = McapWriter::create(&input, &WriterOptions::default()).unwrap();
    let map = MapGrid {
        width: 4,
        height: 4,
        resolution_m: 0.1,
        free_probability: vec![1.0; 16],
    };
    w.write(topics::MAP, 0, &map.to_grid(0).unwrap()).unwrap();
    w.finish().unwrap();
    let output = dir.path().join("out.mcap");
    let err = replay(&[path_str(&input), "-o", path_str(&output)]).unwrap_err();
    let text = format!("{err:#}");
    assert!(text.contains("/scan") && text.contains("/map"), "{text}");
    assert!(!output.exists());
}

#[test]
fn unknown_or_bad_overrides_are_rejected_with_the_key() {
    let err = pf_replay::cli::run_from_args(["pf-replay", "params", "--set", "sensor.z_hitt=3"])
        .unwrap_err();
    assert!(format!("{err:#}").contains("sensor.z_hitt"), "{err:#}");
    let err =
        pf_replay::cli::run_from_args(["pf-replay", "params", "--set", "sensor.sigma_hit_cm=-1"])
            .unwrap_err();
    assert!(
        format!("{err:#}").contains("sensor.sigma_hit_cm"),
        "{err:#}"
    );
}

#[test]
fn a_cut_recording_is_replayed_up_to_the_damage() {
    let dir = tempfile::tempdir().unwrap();
    let input = simulated(dir.path(), 20);
    let bytes = std::fs::read(&input).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let output = dir.path().join("out.mcap");
    let err = replay(&[path_str(&cut), "-o", path_str(&output)]).unwrap_err();
    let text = format!("{err:#}");
    assert!(
        text.contains("damaged") && text.contains("--allow-truncated"),
        "{text}"
    );
    assert!(
        !read_track(&output).xy_m.is_empty(),
        "the part before the damage is used"
    );
    let code = replay(&[path_str(&cut), "-o", path_str(&output), "--allow-truncated"]).unwrap();
    assert_eq!(code, ExitCode::SUCCESS);
    pf_tests::assert_mcap_check(&output, &["/pf/pose:foxglove.PoseInFrame"]);
}

/// The system test: on robotdata1, with the default filter and the Wean map's calibration
/// (`data/params.wean.json`), the estimate converges, stays in free space, and two seeds
/// give the same trajectory over the second half of the log (mean distance under 25 cm).
#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn localizes_robotdata1_with_seeds_that_agree() {
    let out = pf_tests::output_dir("replay-wean");
    let Some(input) = convert_wean_log("robotdata1.log", &out.path) else {
        return;
    };
    let map = read_map(&input);
    let mut tracks = Vec::new();
    for seed in ["1", "2"] {
        let output = out.join(&format!("robotdata1.seed{seed}.mcap"));
        // The defaults plus the Wean map's calibration (its wall thickness and the range bias):
        // without it the default beam model (sigma_hit 20 cm) puts robotdata1 4 m off.
        let preset = pf_tests::workspace_root().join("data/params.wean.json");
        let args = [
            path_str(&input),
            "-o",
            path_str(&output),
            "--seed",
            seed,
            "--params",
            path_str(&preset),
        ];
        let code = replay(&args).unwrap();
        assert_eq!(code, ExitCode::SUCCESS);
        tracks.push(read_track(&output));
    }
    let (a, b) = (&tracks[0], &tracks[1]);
    assert!(a.len() > 500, "{} estimates", a.len());
    let half = a.len() / 2;
    for &(x, y) in a.xy_m[half..].iter().chain(&b.xy_m[half..]) {
        let (cx, cy) = (
            (x / map.resolution_m) as usize,
            (y / map.resolution_m) as usize,
        );
        let free = map.free_probability[cy * map.width + cx];
        assert!(
            free > 0.5,
            "estimate ({x:.2}, {y:.2}) m is not in free space ({free})"
        );
    }
    // Same updates in both runs (it checks the times), positions compared one by one.
    let mean_distance_m = mean_distance(a, b, half);
    println!("robotdata1: seeds 1 and 2 are {mean_distance_m:.3} m apart over the second half");
    assert!(
        mean_distance_m < 0.25,
        "seeds disagree by {mean_distance_m:.3} m"
    );
}
