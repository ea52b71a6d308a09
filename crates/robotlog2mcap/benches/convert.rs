//! Conversion throughput on the real Wean Hall logs: `cargo bench -p robotlog2mcap`.
//!
//! Reports, per log, the median of several in-process runs of the library's `convert` (the
//! same code path as the binary, including the fsync and rename of the output) in MB/s of
//! log text, the CPU time per run, parse-only throughput for comparison, and the time to
//! convert `robotdata2.log` with `wean.dat`. Reads the data from `WEAN_DATA_DIR` or
//! `../shared/data/wean` beside the workspace; exits with a message when it is missing.
//! Wall time depends on what else the machine runs (the conversion uses two threads); the
//! CPU time per run (from `/proc/self/stat`, Linux) much less so.
//! Environment: `BENCH_RUNS` (default 15), `BENCH_COMPRESSION` (zstd, lz4, none).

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

/// CPU time (user + system, all threads) of this process so far, from `/proc/self/stat`
/// (Linux; `None` elsewhere). Clock ticks are 10 ms: only sums over many runs mean much.
fn cpu_time() -> Option<Duration> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // After the parenthesised command name, utime and stime are the 12th and 13th fields.
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let utime: u64 = fields.get(11)?.parse().ok()?;
    let stime: u64 = fields.get(12)?.parse().ok()?;
    Some(Duration::from_millis((utime + stime) * 10))
}

/// Median wall time of `runs` runs after one warm-up, and the mean CPU time per run.
fn time_runs(runs: usize, mut f: impl FnMut()) -> (Duration, Option<Duration>) {
    f(); // warm the page cache and the allocator
    let cpu_before = cpu_time();
    let walls = (0..runs)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed()
        })
        .collect();
    let cpu = cpu_before
        .zip(cpu_time())
        .map(|(a, b)| (b - a) / runs as u32);
    (median(walls), cpu)
}

fn ms(d: Option<Duration>) -> String {
    d.map_or("?".into(), |d| format!("{:.0}", d.as_secs_f64() * 1e3))
}

fn mb_per_s(bytes: u64, d: Option<Duration>) -> String {
    d.map_or("?".into(), |d| {
        format!("{:.1}", bytes as f64 / 1e6 / d.as_secs_f64())
    })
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
    let env = |k: &str| std::env::var(k).ok();
    let runs: usize = env("BENCH_RUNS").and_then(|r| r.parse().ok()).unwrap_or(15);
    let compression = env("BENCH_COMPRESSION")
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
        "{:<16} {:>8} {:>8} {:>9} {:>7} {:>9} {:>10}",
        "log", "MB text", "wall ms", "wall MB/s", "CPU ms", "MB/CPU-s", "parse MB/s"
    );
    let (mut total_bytes, mut total_wall, mut total_cpu) =
        (0, Duration::ZERO, Some(Duration::ZERO));
    for log in LOGS {
        let bytes = std::fs::metadata(dir.join(log)).map_or(0, |m| m.len());
        let (wall, cpu) = time_runs(runs, || {
            convert(&options(log, false)).expect("conversion");
        });
        let (parse, _) = time_runs(runs, || {
            let mut r = LogReader::open(&dir.join(log), ReadOptions::default()).expect("open");
            while r.next_entry().expect("parse").is_some() {}
        });
        println!(
            "{log:<16} {:>8.3} {:>8.1} {:>9} {:>7} {:>9} {:>10}",
            bytes as f64 / 1e6,
            wall.as_secs_f64() * 1e3,
            mb_per_s(bytes, Some(wall)),
            ms(cpu),
            mb_per_s(bytes, cpu),
            mb_per_s(bytes, Some(parse)),
        );
        total_bytes += bytes;
        total_wall += wall;
        total_cpu = total_cpu.zip(cpu).map(|(a, b)| a + b);
    }
    println!(
        "{:<16} {:>8.3} {:>8.1} {:>9} {:>7} {:>9}",
        "all five",
        total_bytes as f64 / 1e6,
        total_wall.as_secs_f64() * 1e3,
        mb_per_s(total_bytes, Some(total_wall)),
        ms(total_cpu),
        mb_per_s(total_bytes, total_cpu),
    );
    let (wall, cpu) = time_runs(runs, || {
        convert(&options("robotdata2.log", true)).expect("conversion with map");
    });
    println!(
        "robotdata2.log + wean.dat: {:.1} ms wall, {} ms CPU",
        wall.as_secs_f64() * 1e3,
        ms(cpu)
    );
}
