//! Conversion throughput on the real Wean Hall logs: `cargo bench -p robotlog2mcap`.
//!
//! Reports, per log, the median of several in-process runs of the library's `convert` (the
//! same code path as the binary, including the fsync and rename of the output) in MB/s of
//! log text, plus parse-only throughput for comparison, and the time to convert
//! `robotdata2.log` with `wean.dat`. Reads the data from `WEAN_DATA_DIR` or
//! `../shared/data/wean` beside the workspace; exits with a message when it is missing.
//! Environment: `BENCH_RUNS` (default 7), `BENCH_COMPRESSION` (zstd, lz4, none).

use robotlog::{LogReader, ReadOptions};
use robotlog2mcap::{ConvertOptions, convert};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const LOGS: [&str; 5] = [
    "robotdata1.log",
    "robotdata2.log",
    "robotdata3.log",
    "robotdata4.log",
    "robotdata5.log",
];

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn time_runs(runs: usize, mut f: impl FnMut()) -> Duration {
    f(); // warm the page cache and the allocator
    median(
        (0..runs)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed()
            })
            .collect(),
    )
}

fn main() {
    let dir = std::env::var_os("WEAN_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/wean"));
    if !dir.join("robotdata1.log").is_file() {
        eprintln!(
            "no Wean data in {} (set WEAN_DATA_DIR); nothing to measure",
            dir.display()
        );
        return;
    }
    let runs: usize = std::env::var("BENCH_RUNS")
        .ok()
        .and_then(|r| r.parse().ok())
        .unwrap_or(7);
    let compression = std::env::var("BENCH_COMPRESSION")
        .ok()
        .and_then(|c| c.parse().ok())
        .unwrap_or_default();
    let out = tempfile::tempdir().expect("temporary directory");
    let options = |log: &str, map: bool| ConvertOptions {
        log: dir.join(log),
        map: map.then(|| dir.join("wean.dat")),
        output: out.path().join("bench.mcap"),
        lenient: false,
        compression,
        progress: false,
    };
    println!(
        "robotlog2mcap {} conversion benchmark, {compression:?} chunks, median of {runs} runs",
        env!("CARGO_PKG_VERSION")
    );
    println!(
        "{:<16} {:>9} {:>10} {:>12} {:>12}",
        "log", "MB text", "convert ms", "convert MB/s", "parse MB/s"
    );
    let (mut total_bytes, mut total_time) = (0u64, Duration::ZERO);
    for log in LOGS {
        let bytes = std::fs::metadata(dir.join(log))
            .map(|m| m.len())
            .unwrap_or(0);
        let convert_time = time_runs(runs, || {
            convert(&options(log, false)).expect("conversion");
        });
        let parse_time = time_runs(runs, || {
            let mut r = LogReader::open(&dir.join(log), ReadOptions::default()).expect("open");
            while r.next_entry().expect("parse").is_some() {}
        });
        let mbs = |t: Duration| bytes as f64 / 1e6 / t.as_secs_f64();
        println!(
            "{log:<16} {:>9.3} {:>10.1} {:>12.1} {:>12.1}",
            bytes as f64 / 1e6,
            convert_time.as_secs_f64() * 1e3,
            mbs(convert_time),
            mbs(parse_time)
        );
        total_bytes += bytes;
        total_time += convert_time;
    }
    println!(
        "{:<16} {:>9.3} {:>10.1} {:>12.1}",
        "all five",
        total_bytes as f64 / 1e6,
        total_time.as_secs_f64() * 1e3,
        total_bytes as f64 / 1e6 / total_time.as_secs_f64()
    );
    let with_map = time_runs(runs, || {
        convert(&options("robotdata2.log", true)).expect("conversion with map");
    });
    println!(
        "robotdata2.log + wean.dat: {:.1} ms",
        with_map.as_secs_f64() * 1e3
    );
}
