//! End-to-end tests of `pf-replay sweep` and `sweep report` on a 15 s slice of robotdata1 with
//! 100 particles (cheap: about 25 short runs in all): the report equals single `pf-replay run`s
//! of the same settings, a rerun skips what is done, new values do not disturb old rows, a
//! sweep killed with SIGKILL halfway completes on a rerun with the same rows, and two shards
//! merged equal the unsharded sweep.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::support;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use pf_replay::sweep::measure;
use pf_replay::sweep::report::{self, Group, Metric};
use pf_replay::sweep::row::{JudgeMap, Measures, RunRow};
use support::{convert_wean_log, table_cache_dir};

/// The slice and the filter size of every run here.
// A fixed 100 particles (KLD off) keeps the runs cheap and their counts known.
const COMMON: [&str; 6] = [
    "--end",
    "15",
    "--set",
    "filter.particles=100",
    "--set",
    "filter.kld.enabled=false",
];

fn sweep(input: &Path, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = ["pf-replay", "sweep"].map(String::from).to_vec();
    args.push(input.display().to_string());
    args.extend(["-o".into(), out.display().to_string(), "--quiet".into()]);
    args.extend([
        "--cache-dir".into(),
        table_cache_dir().display().to_string(),
    ]);
    args.extend(COMMON.iter().chain(extra).map(|s| (*s).to_owned()));
    args
}

fn run_sweep(input: &Path, out: &Path, extra: &[&str]) {
    let code = pf_replay::cli::run_from_args(sweep(input, out, extra)).unwrap();
    assert_eq!(code, std::process::ExitCode::SUCCESS);
}

/// Result files by key, with what may differ between two computations of one run (wall
/// time, thread count) zeroed.
fn rows(dirs: &[&Path]) -> BTreeMap<String, RunRow> {
    let dirs: Vec<PathBuf> = dirs.iter().map(|d| d.to_path_buf()).collect();
    let mut notes = Vec::new();
    let rows = report::read_rows(&dirs, &mut notes).unwrap();
    assert!(notes.is_empty(), "{notes:?}");
    rows.into_iter()
        .map(|mut r| {
            r.wall_secs = 0.0;
            r.threads = 0;
            (r.key.clone(), r)
        })
        .collect()
}

/// The report's groups without wall times.
fn groups(dirs: &[&Path]) -> Vec<Group> {
    let dirs: Vec<PathBuf> = dirs.iter().map(|d| d.to_path_buf()).collect();
    let mut report = report::build(&dirs, Metric::SeedAgreementM).unwrap();
    for g in &mut report.groups {
        g.wall_secs = 0.0;
        g.times_real_time = 0.0;
        for r in &mut g.runs {
            r.wall_secs = 0.0;
            r.times_real_time = 0.0;
        }
    }
    report.groups
}

/// The modification time and bytes of every result file.
fn files(dir: &Path) -> BTreeMap<PathBuf, (std::time::SystemTime, Vec<u8>)> {
    std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            let m = std::fs::metadata(&p).unwrap().modified().unwrap();
            (p.clone(), (m, std::fs::read(&p).unwrap()))
        })
        .collect()
}

#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn the_report_equals_single_runs_and_new_values_leave_old_rows_alone() {
    let out = pf_tests::output_dir("sweep-single");
    let Some(input) = convert_wean_log("robotdata1.log", &out.path) else {
        return;
    };
    let dir = out.join("sweep");
    let grid = ["--grid", "sensor.sigma_hit_cm=20,40", "--seeds", "0,1"];
    run_sweep(&input, &dir, &grid);
    let swept = rows(&[&dir]);
    assert_eq!(swept.len(), 4);

    // The same settings as single `pf-replay run`s, measured from their outputs.
    let probe = pf_replay::run::input::probe(&input, None, &Default::default()).unwrap();
    let map = JudgeMap {
        map: probe.map,
        origin_m: probe.map_origin_m,
    };
    for sigma in ["20", "40"] {
        let mut tracks = Vec::new();
        let mut log_likelihoods = Vec::new();
        for seed in ["0", "1"] {
            let output = out.join(&format!("single-{sigma}-{seed}.mcap"));
            let set = format!("sensor.sigma_hit_cm={sigma}");
            let mut extra = COMMON.to_vec();
            extra.extend(["--set", &set, "--seed", seed, "--snapshot-every", "0"]);
            support::run_replay(&input, &output, &extra).unwrap();
            let single = Measures::of_output(&output, &map, None, false, None).unwrap();
            let row = swept
                .values()
                .find(|r| r.seed.to_string() == seed && r.id.label.ends_with(&format!("={sigma}")))
                .expect("a sweep row of these settings");
            assert_eq!(
                row.measures.as_ref(),
                Some(&single),
                "sigma {sigma} seed {seed}"
            );
            tracks.push(single.track.xy_m());
            log_likelihoods.push(single.mean_log_likelihood);
        }
        let group = groups(&[&dir])
            .into_iter()
            .find(|g| g.id.label == format!("sensor.sigma_hit_cm={sigma}"))
            .unwrap();
        assert_eq!(group.seed_agreement_m, measure::seed_agreement_m(&tracks));
        assert_eq!(
            group.mean_log_likelihood,
            measure::mean_from(&log_likelihoods, 0)
        );
    }

    // The same command again runs nothing; a third value runs only its own seeds.
    let before = files(&dir);
    run_sweep(&input, &dir, &grid);
    assert_eq!(files(&dir), before);
    let groups_before = groups(&[&dir]);
    let more = ["--grid", "sensor.sigma_hit_cm=20,40,60", "--seeds", "0,1"];
    run_sweep(&input, &dir, &more);
    let after = files(&dir);
    assert_eq!(after.len(), 6);
    for (path, file) in &before {
        assert_eq!(after.get(path), Some(file), "{} changed", path.display());
    }
    let groups_after = groups(&[&dir]);
    assert_eq!(groups_after.len(), 3);
    for g in &groups_before {
        assert!(groups_after.contains(g), "{} changed", g.id.label);
    }
    // A different base parameter set is a different run, not a reuse of these rows.
    run_sweep(
        &input,
        &dir,
        &[
            "--grid",
            "sensor.sigma_hit_cm=20",
            "--seeds",
            "0",
            "--set",
            "sensor.z_hit=2",
        ],
    );
    let groups_changed = groups(&[&dir]);
    assert_eq!(groups_changed.len(), 4);
    let twenty: Vec<&Group> = groups_changed
        .iter()
        .filter(|g| g.id.label == "sensor.sigma_hit_cm=20")
        .collect();
    assert_eq!(twenty.len(), 2, "same label, other parameters: two groups");
    assert!(twenty.iter().any(|g| g.seeds == [0, 1]) && twenty.iter().any(|g| g.seeds == [0]));

    // The written report: every format and a picture of the swept parameter.
    let code = pf_replay::cli::run_from_args([
        "pf-replay".to_owned(),
        "sweep".to_owned(),
        "report".to_owned(),
        dir.display().to_string(),
        "--quiet".to_owned(),
    ])
    .unwrap();
    assert_eq!(code, std::process::ExitCode::SUCCESS);
    for name in [
        "report.md",
        "report.csv",
        "report.json",
        "sensor_sigma_hit_cm.png",
    ] {
        assert!(dir.join("report").join(name).is_file(), "{name}");
    }
    let csv = std::fs::read_to_string(dir.join("report/report.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 4);
}

/// The kill test's child process: a sweep from `PF_SWEEP_CHILD_ARGS` (JSON list of argv).
#[test]
#[ignore = "the child process of a_killed_sweep_..., not a test of its own"]
fn sweep_child() {
    let Ok(args) = std::env::var("PF_SWEEP_CHILD_ARGS") else {
        return;
    };
    let args: Vec<String> = serde_json::from_str(&args).unwrap();
    pf_replay::cli::run_from_args(args).unwrap();
}

fn result_files(dir: &Path) -> usize {
    std::fs::read_dir(dir.join("runs")).map_or(0, |d| {
        d.filter_map(Result::ok)
            .filter(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                name.ends_with(".json") && !name.starts_with('.')
            })
            .count()
    })
}

#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn a_killed_sweep_resumes_and_two_shards_merge_to_the_same_rows() {
    let out = pf_tests::output_dir("sweep-kill");
    let Some(input) = convert_wean_log("robotdata1.log", &out.path) else {
        return;
    };
    let grid = ["--grid", "sensor.sigma_hit_cm=20,40", "--seeds", "0..3"];

    // kill -9 after two of six runs, then the same command again.
    let killed = out.join("killed");
    let mut child_args = sweep(&input, &killed, &grid);
    child_args.extend(["--jobs".to_owned(), "1".to_owned()]);
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "sweep::sweep_child",
            "--ignored",
            "--quiet",
            "--test-threads",
            "1",
        ])
        .env(
            "PF_SWEEP_CHILD_ARGS",
            serde_json::to_string(&child_args).unwrap(),
        )
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let started = Instant::now();
    while result_files(&killed) < 2 {
        assert!(child.try_wait().unwrap().is_none(), "the child ended early");
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "no result files"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let survived = result_files(&killed);
    assert!(
        (2..6).contains(&survived),
        "{survived} result files at the kill"
    );
    run_sweep(&input, &killed, &grid);
    assert_eq!(result_files(&killed), 6);

    // Two shards into two folders, merged by the report.
    let (a, b) = (out.join("shard0"), out.join("shard1"));
    run_sweep(&input, &a, &[&grid[..], &["--shard", "0/2"]].concat());
    run_sweep(&input, &b, &[&grid[..], &["--shard", "1/2"]].concat());
    assert_eq!(result_files(&a), 3);
    assert_eq!(result_files(&b), 3);
    assert_eq!(rows(&[&a, &b]), rows(&[&killed]));
    assert_eq!(groups(&[&a, &b]), groups(&[&killed]));
}
