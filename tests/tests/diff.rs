//! End-to-end tests of `pf-replay diff` and `pf-replay export` on small MCAP files written
//! here: exit codes 0/1/2, the JSON report, per-pose CSV, the plot, the /diff/error MCAP
//! (mcap-check --strict) and TUM export.

// The fixture writers below are test code too: a failure should panic with the error.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use pf_msgs::foxglove::PoseInFrame;
use pf_msgs::{MapGrid, McapWriter, WriterOptions, frames, topics};
use serde_json::Value;

/// `(t s, x m, y m, yaw rad)` of a loop of `n` poses at 10 Hz starting at `t0_s`.
fn circuit(n: usize, t0_s: f64) -> Vec<(f64, f64, f64, f64)> {
    (0..n)
        .map(|i| {
            let a = i as f64 * 0.04;
            let t = t0_s + i as f64 * 0.1;
            (t, 5.0 + 3.0 * a.cos(), 4.0 + 2.0 * a.sin(), a + 1.6)
        })
        .collect()
}

/// Writes poses on `topic` (and a 10 x 8 m map when `with_map`), plus a `pf.params` record
/// when `params` is given as `(params JSON, seed)`.
fn write_poses(
    path: &Path,
    topic: &str,
    poses: &[(f64, f64, f64, f64)],
    with_map: bool,
    params: Option<(&str, &str)>,
) {
    let mut out = McapWriter::create(path, &WriterOptions::default()).unwrap();
    if let Some((json, seed)) = params {
        let record = BTreeMap::from([
            ("params".to_owned(), json.to_owned()),
            ("seed".to_owned(), seed.to_owned()),
            ("tool".to_owned(), "pf-replay test".to_owned()),
            ("input_sha256".to_owned(), "ab".repeat(32)),
        ]);
        out.metadata(topics::META_PARAMS, record).unwrap();
    }
    if with_map {
        let (w, h) = (100, 80);
        let free = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                if x == 0 || y == 0 || x == w - 1 || y == h - 1 {
                    0.0
                } else {
                    1.0
                }
            })
            .collect();
        let map = MapGrid {
            width: w,
            height: h,
            resolution_m: 0.1,
            free_probability: free,
        };
        out.write(topics::MAP, 0, &map.to_grid(0).unwrap()).unwrap();
    }
    for &(t, x, y, yaw) in poses {
        let ns = pf_msgs::ns_from_secs(t);
        out.write(topic, ns, &PoseInFrame::planar(ns, frames::MAP, x, y, yaw))
            .unwrap();
    }
    out.finish().unwrap();
}

/// Runs `pf-replay diff ARGS` as the command line would, capturing the report; an error
/// comes back as its message with context (what the binary prints before exiting 2).
fn diff(args: &[&str]) -> (Result<ExitCode, String>, String) {
    let argv = ["pf-replay", "diff"].iter().chain(args);
    let mut out = Vec::new();
    let code = pf_replay::cli::diff_from_args_to(argv, &mut out).map_err(|e| format!("{e:#}"));
    (code, String::from_utf8(out).unwrap())
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

struct Fixture {
    _dir: pf_tests::OutputDir,
    reference: PathBuf,
    near: PathBuf,
    far: PathBuf,
}

/// Ground truth with a map; a run 0.3 m off (seed 2, z_hit 20) and one 1.2 m off, both at
/// stamps 4 ms after the reference's.
fn fixture(name: &str) -> Fixture {
    let dir = pf_tests::output_dir(name);
    let reference = dir.join("ref.mcap");
    let near = dir.join("near.mcap");
    let far = dir.join("far.mcap");
    let truth = circuit(150, 1.0);
    write_poses(&reference, topics::GROUND_TRUTH, &truth, true, None);
    let params_1 = r#"{"sensor":{"z_hit":15,"z_max":1.5},"filter":{"particles":1000}}"#;
    let params_2 = r#"{"sensor":{"z_hit":20,"z_max":1.5},"filter":{"particles":1000}}"#;
    let shifted = |dx: f64| -> Vec<_> {
        truth
            .iter()
            .map(|&(t, x, y, yaw)| (t + 0.004, x + dx, y, yaw))
            .collect()
    };
    write_poses(
        &near,
        topics::PF_POSE,
        &shifted(0.3),
        false,
        Some((params_2, "2")),
    );
    write_poses(
        &far,
        topics::PF_POSE,
        &shifted(1.2),
        false,
        Some((params_1, "1")),
    );
    Fixture {
        _dir: dir,
        reference,
        near,
        far,
    }
}

#[test]
fn the_exit_code_follows_the_tolerance() {
    let f = fixture("diff_tolerance");
    let base = [s(&f.reference), s(&f.near), "--ref-topic", "/ground_truth"];
    let (code, table) = diff(&[&base[..], &["--tolerance-m", "0.5"]].concat());
    assert_eq!(code.unwrap(), ExitCode::SUCCESS);
    assert!(
        table.contains("APE translation (m)") && table.contains("within"),
        "{table}"
    );
    let (code, table) = diff(&[&base[..], &["--tolerance-m", "0.2"]].concat());
    assert_eq!(code.unwrap(), ExitCode::from(1));
    assert!(table.contains("BEYOND (0.300000 m)"), "{table}");
    // Without a tolerance there is nothing to be beyond.
    assert_eq!(diff(&base).0.unwrap(), ExitCode::SUCCESS);
    // Several runs: one row each; one beyond is enough for exit 1.
    let (code, table) = diff(&[
        s(&f.reference),
        s(&f.near),
        s(&f.far),
        "--ref-topic",
        "/ground_truth",
        "--tolerance-m",
        "0.5",
    ]);
    assert_eq!(code.unwrap(), ExitCode::from(1));
    assert!(table.contains("near.mcap: within") && table.contains("far.mcap: BEYOND"));
}

#[test]
fn errors_exit_2_with_a_clear_message() {
    let f = fixture("diff_errors");
    // Stamps 4 ms apart never match within 1 ms.
    let (result, _) = diff(&[
        s(&f.reference),
        s(&f.near),
        "--ref-topic",
        "/ground_truth",
        "--max-dt",
        "0.001",
    ]);
    let message = result.unwrap_err();
    assert!(
        message.contains("no poses matched within --max-dt 0.001 s"),
        "{message}"
    );
    let code = pf_replay::cli::main_with_args([
        "pf-replay",
        "diff",
        s(&f.reference),
        s(&f.near),
        "--ref-topic",
        "/ground_truth",
        "--max-dt",
        "0.001",
    ]);
    assert_eq!(code, ExitCode::from(2));
    // The reference has no /pf/pose: the error names what it does have.
    let (result, _) = diff(&[s(&f.reference), s(&f.near)]);
    let message = result.unwrap_err();
    assert!(
        message.contains("no poses on /pf/pose") && message.contains("/ground_truth"),
        "{message}"
    );
    // An output over an input is refused and the input is left alone.
    let before = std::fs::read(&f.near).unwrap();
    let (result, _) = diff(&[
        s(&f.reference),
        s(&f.near),
        "--ref-topic",
        "/ground_truth",
        "--csv",
        s(&f.near),
    ]);
    assert!(result.unwrap_err().contains("refusing"));
    assert_eq!(std::fs::read(&f.near).unwrap(), before);
}

#[test]
fn the_json_report_has_counts_stats_and_what_differs() {
    let f = fixture("diff_json");
    let (code, text) = diff(&[
        s(&f.far),
        s(&f.near),
        "--json",
        "--max-dt",
        "0.001",
        "--rpe-delta",
        "0.5",
    ]);
    assert_eq!(code.unwrap(), ExitCode::SUCCESS);
    let report: Value = serde_json::from_str(&text).unwrap();
    let run = &report["runs"][0];
    assert_eq!(run["association"]["matched"], 150);
    assert_eq!(run["association"]["ref_unmatched"], 0);
    let ape = &run["ape_translation_m"];
    for key in ["rmse", "mean", "median", "min", "max", "p95"] {
        assert!(
            (ape[key].as_f64().unwrap() - 0.9).abs() < 1e-9,
            "{key}: {ape}"
        );
    }
    assert!(ape["std"].as_f64().unwrap() < 1e-9);
    assert!((ape["sse"].as_f64().unwrap() - 150.0 * 0.81).abs() < 1e-6);
    assert!(run["ape_heading_deg"]["max"].as_f64().unwrap() < 1e-9);
    // A constant offset has no relative error.
    assert!(run["rpe"]["pairs"].as_u64().unwrap() > 10);
    assert!(run["rpe"]["translation_m"]["max"].as_f64().unwrap() < 1e-9);
    let p = &run["provenance"];
    assert_eq!(
        (p["reference_seed"].as_str(), p["run_seed"].as_str()),
        (Some("1"), Some("2"))
    );
    assert_eq!(p["seed_differs"], true);
    let changed = p["changed"].as_array().unwrap();
    assert_eq!(changed.len(), 1, "{changed:?}");
    assert_eq!(changed[0]["key"], "sensor.z_hit");
    assert_eq!(
        (changed[0]["reference"].as_str(), changed[0]["run"].as_str()),
        (Some("15"), Some("20"))
    );
    assert_eq!(report["settings"]["max_dt_s"], 0.001);
    assert!(report["within_tolerance"].is_null());
}

#[test]
fn align_removes_a_rotation_about_the_origin() {
    let dir = pf_tests::output_dir("diff_align");
    let (reference, run) = (dir.join("ref.mcap"), dir.join("run.mcap"));
    let truth = circuit(120, 0.0);
    write_poses(&reference, topics::PF_POSE, &truth, false, None);
    let (sn, cs) = 0.2f64.sin_cos();
    let rotated: Vec<_> = truth
        .iter()
        .map(|&(t, x, y, yaw)| (t, cs * x - sn * y, sn * x + cs * y, yaw + 0.2))
        .collect();
    write_poses(&run, topics::PF_POSE, &rotated, false, None);
    let (code, text) = diff(&[s(&reference), s(&run), "--json", "--tolerance-m", "0.01"]);
    assert_eq!(code.unwrap(), ExitCode::from(1));
    let unaligned: Value = serde_json::from_str(&text).unwrap();
    assert!(
        unaligned["runs"][0]["ape_translation_m"]["rmse"]
            .as_f64()
            .unwrap()
            > 0.5
    );
    let (code, text) = diff(&[
        s(&reference),
        s(&run),
        "--json",
        "--align",
        "--tolerance-m",
        "0.01",
    ]);
    assert_eq!(code.unwrap(), ExitCode::SUCCESS);
    let aligned: Value = serde_json::from_str(&text).unwrap();
    let run = &aligned["runs"][0];
    assert!(run["ape_translation_m"]["rmse"].as_f64().unwrap() < 1e-9);
    assert!(run["ape_heading_deg"]["max"].as_f64().unwrap() < 1e-6);
    let rotation = run["alignment"]["rotation_deg"].as_f64().unwrap();
    assert!((rotation + 0.2f64.to_degrees()).abs() < 1e-9, "{rotation}");
}

#[test]
fn csv_plot_and_mcap_outputs() {
    let f = fixture("diff_outputs");
    let (csv, png, mcap) = (
        f._dir.join("errors.csv"),
        f._dir.join("diff.png"),
        f._dir.join("diff.mcap"),
    );
    let (code, _) = diff(&[
        s(&f.reference),
        s(&f.near),
        s(&f.far),
        "--ref-topic",
        "/ground_truth",
        "--csv",
        s(&csv),
        "--plot",
        s(&png),
        "--out",
        s(&mcap),
    ]);
    assert_eq!(code.unwrap(), ExitCode::SUCCESS);
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<_> = text.lines().collect();
    assert_eq!(lines.len(), 1 + 2 * 150);
    assert!(lines[0].starts_with("run,ref_time_s,run_time_s,dt_s,"));
    let first: Vec<_> = lines[1].split(',').collect();
    assert_eq!(&first[..3], ["near.mcap", "1.000000000", "1.004000000"]);
    assert!((first[10].parse::<f64>().unwrap() - 0.3).abs() < 1e-9);

    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let height = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    assert!(width >= 700 && height > 500, "{width} x {height}");

    pf_tests::assert_mcap_check(&mcap, &["/diff/error:pf.DiffError"]);
    let topics = pf_msgs::list_topics(&mcap).unwrap();
    assert_eq!(
        topics,
        [("/diff/error".to_owned(), "pf.DiffError".to_owned(), 300)]
    );
    // Nothing but the outputs (no temporary files) is left beside them.
    let leftovers: Vec<_> = std::fs::read_dir(&f._dir.path)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn export_writes_tum_that_matches_the_recording() {
    let f = fixture("diff_export");
    let tum = f._dir.join("near.tum");
    let code = pf_replay::cli::run_from_args([
        "pf-replay",
        "export",
        s(&f.near),
        "--topic",
        "/pf/pose",
        "--format",
        "tum",
        "-o",
        s(&tum),
    ])
    .unwrap();
    assert_eq!(code, ExitCode::SUCCESS);
    let text = std::fs::read_to_string(&tum).unwrap();
    let lines: Vec<_> = text.lines().collect();
    assert_eq!(lines.len(), 150);
    let fields: Vec<f64> = lines[0].split(' ').map(|v| v.parse().unwrap()).collect();
    assert_eq!(fields.len(), 8);
    assert!(lines[0].starts_with("1.004000000 "), "{}", lines[0]);
    let (t, x, y, yaw) = circuit(150, 1.0)[0];
    assert!((fields[0] - (t + 0.004)).abs() < 1e-9);
    assert_eq!((fields[1], fields[2], fields[3]), (x + 0.3, y, 0.0));
    assert!((2.0 * fields[6].atan2(fields[7]) - yaw).abs() < 1e-12);
    let csv = f._dir.join("near.csv");
    pf_replay::cli::run_from_args([
        "pf-replay",
        "export",
        s(&f.near),
        "--format",
        "csv",
        "-o",
        s(&csv),
    ])
    .unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("time_ns,time_s,x_m,y_m,z_m,yaw_rad,qx,qy,qz,qw\n1004000000,"));
    // A missing topic is an error naming the topics there are.
    let err = pf_replay::cli::run_from_args([
        "pf-replay",
        "export",
        s(&f.reference),
        "--format",
        "tum",
        "-o",
        s(&tum),
    ])
    .unwrap_err();
    assert!(format!("{err:#}").contains("/ground_truth"));
}
