//! `pf-replay calibrate` on a simulated run with a known laser error: a range bias, a range
//! scale and a mount yaw injected into the simulator's laser are recovered from the replay
//! (within 1 cm, 0.5 % and 0.2 degrees), and the parameter file it writes is one
//! `pf-replay run --params` accepts.

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use crate::support;
use pf_replay::calibrate::{CalibrateArgs, calibrate};

fn path_str(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Simulates 120 s on the demo map with the simulator parameters `sim_json`.
fn simulate(dir: &Path, name: &str, sim_json: &str, seed: &str) -> PathBuf {
    let params = dir.join(format!("{name}.sim.json"));
    std::fs::write(&params, sim_json).unwrap();
    let out = dir.join(format!("{name}.mcap"));
    support::simulate_demo(&out, seed, "120", &["--params", path_str(&params)]);
    out
}

/// Replays `input` with the default parameters (3000 particles, no snapshots, no passthrough).
fn replay(input: &Path, out: &Path, cache: &Path) {
    let code = pf_replay::cli::run_from_args([
        "pf-replay",
        "run",
        path_str(input),
        "-o",
        path_str(out),
        "--seed",
        "1",
        "--particles",
        "3000",
        "--snapshot-every",
        "0",
        "--no-passthrough",
        "--quiet",
        "--cache-dir",
        path_str(cache),
    ])
    .unwrap();
    assert_eq!(code, ExitCode::SUCCESS);
}

fn args(run: &Path, input: &Path, write: Option<PathBuf>) -> CalibrateArgs {
    CalibrateArgs {
        run: run.to_owned(),
        input: Some(input.to_owned()),
        source: Default::default(),
        write,
        every: 1,
        pair_cm: 150.0,
        no_refine: false,
    }
}

#[test]
fn recovers_an_injected_range_bias_scale_and_mount_yaw() {
    let dir = pf_tests::output_dir("calibrate");
    let cache = pf_tests::workspace_root().join("target/pf-test-range-tables");
    let (bias_cm, scale, yaw_rad) = (5.0, 1.01, 1f64.to_radians());
    let sim = simulate(
        &dir.path,
        "injected",
        &format!(
            r#"{{"laser": {{"range_bias_cm": {bias_cm}, "range_scale": {scale}, "yaw_rad": {yaw_rad}}}}}"#
        ),
        "3",
    );
    let run = dir.join("injected.pf.mcap");
    replay(&sim, &run, &cache);
    let written = dir.join("calibrated.json");
    let c = calibrate(&args(&run, &sim, Some(written.clone()))).unwrap();
    println!("{}", pf_replay::calibrate::report(&c));
    let range = c.range.expect("a range fit");
    let mount = c.mount.expect("a mount fit");
    assert!(
        c.scans_used * 10 >= c.scans * 9,
        "{} of {}",
        c.scans_used,
        c.scans
    );
    // The demo map is exact for the simulator: its walls are where the laser sees them.
    assert!(range.wall_offset_cm.abs() < 1.0, "{range:?}");
    assert!((range.bias_cm - bias_cm).abs() < 1.0, "{range:?}");
    assert!((range.scale - scale).abs() < 0.005 * scale, "{range:?}");
    assert!(
        (mount.yaw_rad - yaw_rad).abs() < 0.2f64.to_radians(),
        "{mount:?}"
    );
    // The simulator's odometry reads 0.5 % long.
    assert!((mount.odometry_scale - 0.995).abs() < 0.002, "{mount:?}");
    assert!((mount.offset_cm - 25.0).abs() < 3.0, "{mount:?}");

    // --write: the run's parameters with the recommendations, accepted by `run --params`.
    pf_replay::calibrate::execute(args(&run, &sim, Some(written.clone()))).unwrap();
    let params = pf_replay::params_file::ParamSources {
        params: Some(written),
        set: Vec::new(),
    }
    .load()
    .unwrap();
    assert_eq!(params, c.recommended);
    // The recommendations hold the scale at 1 (the filter has no scale parameter).
    let unit = c.range_unit_scale.expect("a fit at scale 1");
    let want_bias = unit.bias_cm + unit.wall_offset_cm;
    assert!(
        (params.sensor.range_bias_cm - want_bias).abs() <= 0.051,
        "{} vs {want_bias}",
        params.sensor.range_bias_cm
    );
    assert_eq!(params.map.erode_cm, 0.0);
    assert_eq!(params.filter.particles, 3000);
}

#[test]
fn an_input_that_is_not_the_runs_is_refused() {
    let dir = pf_tests::output_dir("calibrate-refuse");
    let cache = pf_tests::workspace_root().join("target/pf-test-range-tables");
    let short = r#"{"laser": {"range_bias_cm": 1}}"#;
    let a = simulate(&dir.path, "a", short, "4");
    let b = simulate(&dir.path, "b", short, "5");
    let run = dir.join("a.pf.mcap");
    replay(&a, &run, &cache);
    let e = calibrate(&args(&run, &b, None)).unwrap_err().to_string();
    assert!(e.contains("sha256") && e.contains("a.mcap"), "{e}");
    // Without --input, a run made with --no-passthrough has no scans of its own.
    let mut no_input = args(&run, &b, None);
    no_input.input = None;
    let e = calibrate(&no_input).unwrap_err().to_string();
    assert!(e.contains("--input") && e.contains("a.mcap"), "{e}");
}
