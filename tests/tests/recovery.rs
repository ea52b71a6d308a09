//! The recover step on real Wean logs (`filter.recovery`, `crates/pf-core/src/recovery.rs`):
//! the guard a safe recovery must pass in CI (a localized run is not moved), and the
//! measurements behind the "Recovery" section of `docs/localization.md`, ignored: each log
//! with and without recovery, and real kidnaps spliced from two logs.

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used)]

use crate::support;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use pf_msgs::custom::FilterStats;
use pf_msgs::topics;
use support::*;

/// `data/params.wean.json`.
fn wean_calibration() -> String {
    pf_tests::workspace_root()
        .join("data/params.wean.json")
        .display()
        .to_string()
}

/// Position distance (m) between two tracks of the same input, update by update, from `from`.
fn distances(a: &Track, b: &Track, from: usize) -> Vec<f64> {
    a.xy_m
        .iter()
        .zip(&b.xy_m)
        .skip(from)
        .map(|(p, q)| (p.0 - q.0).hypot(p.1 - q.1))
        .collect()
}

/// One `/pf/stats` field per update (`injected`, `spawned`, ...).
fn stats_field(path: &Path, field: fn(&FilterStats) -> u64) -> Vec<u64> {
    pf_msgs::MessageReader::open(path)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.topic() == topics::PF_STATS)
        .map(|m| field(&m.decode::<FilterStats>().unwrap()))
        .collect()
}

/// The lowest beam agreement that held for `k` used scans in a row: the highest gate
/// (`filter.recovery.fit_agreement`) at which this run would have opened it (with
/// `fit_scans = k`) is just above this.
fn lowest_sustained(agreement: &[f64], k: usize) -> f64 {
    agreement
        .windows(k.max(1))
        .map(|w| w.iter().copied().fold(f64::NEG_INFINITY, f64::max))
        .fold(f64::INFINITY, f64::min)
}

/// The guard for issue 11 item 5, in CI (about 3 s): the first 40 s of robotdata2 with the
/// default recovery (on; the Wean calibration, seed 0) stay where the run without recovery is.
/// There a closed door (open in the map) makes a place 18 m along the same corridor fit the scans
/// 35-45 nats better for seconds: a recover step that searches at every dip of `w_fast` (Table
/// 8.3's trigger, `trigger_nats` 0, `alpha_fast` 0.1, 2000 candidates) moved this slice 18.6 m
/// from 18.9 s on; the default trigger (a drop of 0.8 nats per beam) does not search here
/// (2026-12-18, `docs/localization.md`, "Recovery").
#[test]
fn recovery_leaves_a_localized_real_run_where_it_is() {
    let out = pf_tests::output_dir("recovery-robotdata2");
    let Some(input) = convert_wean_log("robotdata2.log", &out.path) else {
        return;
    };
    let run = |on: bool, name: &str| {
        let set = format!("filter.recovery.enabled={on}");
        run_wean_slice(&input, &out.join(name), 40, &["--set", set.as_str()])
    };
    let (on, off) = (run(true, "on.mcap"), run(false, "off.mcap"));
    let (a, b) = (read_track(&on), read_track(&off));
    assert_eq!(a.len(), b.len());
    let from = a.index_after(5.0);
    let worst = distances(&a, &b, from).into_iter().fold(0.0, f64::max);
    println!(
        "robotdata2 0-40 s: worst distance with/without recovery after 5 s {worst:.3} m, \
         {} hypotheses spawned",
        stats_field(&on, |s| s.spawned).iter().sum::<u64>()
    );
    assert!(worst < 0.05, "recovery moved the estimate {worst:.3} m");
}

/// `input`'s first `end_s` seconds with the Wean calibration, seed 0, and `extra` arguments.
fn run_wean_slice(input: &Path, output: &Path, end_s: u32, extra: &[&str]) -> PathBuf {
    let preset = wean_calibration();
    let end = end_s.to_string();
    let mut args = vec!["--params", preset.as_str()];
    args.extend_from_slice(extra);
    args.extend(["--seed", "0", "--end", end.as_str()]);
    args.extend(["--snapshot-every", "0", "--no-passthrough"]);
    assert_eq!(run_replay(input, output, &args).unwrap(), ExitCode::SUCCESS);
    output.to_path_buf()
}

/// The search's gate, in CI (three 25 s slices of robotdata4 with the likelihood field as it was
/// before its grey-cell and unknown-border defaults, a few seconds): the field's fit of the right place drops about 1.5 nats per beam 13-16 s into the
/// log, the recover step searches, and a place 25 m away fits the scans 1.1-1.4 nats per beam
/// better; without the gate (`gain_nats` and `agreement_gain` 0) it took the estimate (from
/// 15.6 s to 57.9 s in every seed). Its beam agreement with the map is 0.4-0.6 below the
/// incumbent's, so `agreement_gain` keeps it out and the run stays where the run without recovery
/// is (2026-12-18, `docs/localization.md`, "Recovery").
#[test]
fn the_search_gate_keeps_the_fields_look_alike_out() {
    let out = pf_tests::output_dir("recovery-robotdata4-field");
    let Some(input) = convert_wean_log("robotdata4.log", &out.path) else {
        return;
    };
    // The field as it was before its grey-cell and unknown-border defaults (README "Sensor
    // models"; measured in docs/localization.md): those defaults took this dip away, the gate
    // must still hold where one occurs.
    let field = [
        "sensor.model=likelihood_field",
        "sensor.lf_free_grey_cm=200",
        "sensor.lf_unknown_is_obstacle=false",
    ];
    let run = |name: &str, sets: &[&str]| {
        let mut extra: Vec<&str> = field.iter().flat_map(|f| ["--set", f]).collect();
        for s in sets {
            extra.extend(["--set", s]);
        }
        read_track(&run_wean_slice(&input, &out.join(name), 25, &extra))
    };
    let off = run("off.mcap", &["filter.recovery.enabled=false"]);
    let gated = run("gated.mcap", &[]);
    let open = run(
        "open.mcap",
        &[
            "filter.recovery.gain_nats=0",
            "filter.recovery.agreement_gain=0",
        ],
    );
    let worst = |t: &Track| distances(t, &off, 0).into_iter().fold(0.0, f64::max);
    let (g, o) = (worst(&gated), worst(&open));
    println!(
        "robotdata4 0-25 s, field: worst distance from recovery off {g:.3} m gated, {o:.1} m without the gate"
    );
    assert!(g < 0.05, "the gated recovery moved the estimate {g:.3} m");
    assert!(
        o > 5.0,
        "without the gate the look-alike should win here ({o:.1} m): the test no longer exercises the gate"
    );
}

fn env(k: &str, d: &str) -> String {
    std::env::var(k).unwrap_or_else(|_| d.to_owned())
}

/// Extra `run` arguments of the measurements: `PF_REC_ARGS` (whitespace-separated), default
/// the Wean calibration with one cloud.
fn survey_args() -> Vec<String> {
    let default = format!(
        "--params {} --set hypotheses.enabled=false",
        wean_calibration()
    );
    env("PF_REC_ARGS", &default)
        .split_whitespace()
        .map(str::to_owned)
        .collect()
}

/// Not a CI test: each log alone, recovery on and off, seeds `PF_REC_SEEDS`: seed agreement
/// (worst pair over the second half), free space, the distance on/off, particles injected and
/// how low the beam agreement of the run without recovery went for 1, 3 and 5 scans in a row.
/// `PF_REC_LOGS=1,2,3,4,5 PF_REC_SEEDS=0,1,2 cargo test -p pf-tests --test e2e recovery:: --
/// --ignored recovery_survey --nocapture`
#[test]
#[ignore]
fn recovery_survey() {
    let out = PathBuf::from(env("PF_REC_OUT", "/tmp/pf-recovery-survey"));
    std::fs::create_dir_all(&out).unwrap();
    let extra = survey_args();
    let seeds: Vec<String> = env("PF_REC_SEEDS", "0,1,2")
        .split(',')
        .map(str::to_owned)
        .collect();
    for n in env("PF_REC_LOGS", "1,2,3,4,5").split(',') {
        let log = format!("robotdata{n}.log");
        let Some(input) = convert_wean_log(&log, &out) else {
            return;
        };
        let map = read_map(&input);
        let mut by_mode = Vec::new();
        for on in [false, true] {
            let mut tracks = Vec::new();
            let mut inj = 0;
            for seed in &seeds {
                let output = out.join(format!("robotdata{n}-{on}-seed{seed}.mcap"));
                let mut args: Vec<String> = extra.clone();
                args.extend(
                    [
                        "--seed",
                        seed,
                        "--set",
                        &format!("filter.recovery.enabled={on}"),
                        "--snapshot-every",
                        "0",
                        "--no-passthrough",
                    ]
                    .map(str::to_owned),
                );
                let args: Vec<&str> = args.iter().map(String::as_str).collect();
                run_replay(&input, &output, &args).unwrap();
                inj += stats_field(&output, |s| s.injected).iter().sum::<u64>();
                tracks.push(read_track(&output));
            }
            let v = verdict(&log, &map, &tracks);
            println!(
                "{log} recovery {on}: free {:.3}, seed distance max {:.3} m, injected {inj}, \
                 final {:?}",
                v.free_fraction_min,
                v.seed_distance_max_m,
                tracks
                    .iter()
                    .map(|t| t.xy_m.last().map(|p| format!("({:.2}, {:.2})", p.0, p.1)))
                    .collect::<Vec<_>>()
            );
            if !on {
                for (seed, t) in seeds.iter().zip(&tracks) {
                    let from = t.index_after(10.0);
                    let a = &t.beam_agreement[from..];
                    println!(
                        "{log} seed {seed} without recovery, after 10 s: beam agreement lowest \
                         {:.3}, sustained 3 scans {:.3}, 5 scans {:.3}",
                        lowest_sustained(a, 1),
                        lowest_sustained(a, 3),
                        lowest_sustained(a, 5)
                    );
                }
            }
            by_mode.push(tracks);
        }
        for (i, seed) in seeds.iter().enumerate() {
            let (off, on) = (&by_mode[0][i], &by_mode[1][i]);
            let from = off.len() / 2;
            let d = distances(on, off, from);
            println!(
                "{log} seed {seed}: on vs off over the second half: max {:.3} m, mean {:.3} m",
                d.iter().copied().fold(0.0, f64::max),
                d.iter().sum::<f64>() / d.len().max(1) as f64
            );
        }
    }
}

/// A real kidnap spliced from two Wean logs (`tests/scripts/splice_robotlogs.py`), converted
/// with the Wean map, and the second log alone (the reference).
struct Splice {
    /// `pair` with `@` spelled `at` (file names).
    name: String,
    /// The second log's number.
    second_log: String,
    spliced: PathBuf,
    second: PathBuf,
    /// The seam in the splice's clock, s.
    seam_s: f64,
    /// The splice's clock minus the second log's, ns.
    shift_ns: i64,
}

impl Splice {
    /// `pair` is `A-B` (whole logs) or `A@S-B@T` (robotdataA until S s, then robotdataB from
    /// T s); the files go to `out`.
    fn make(wean: &Path, out: &Path, pair: &str) -> Self {
        let (a, b) = pair.split_once('-').unwrap();
        let ((a, until), (b, from)) = (
            a.split_once('@').unwrap_or((a, "inf")),
            b.split_once('@').unwrap_or((b, "0")),
        );
        let name = pair.replace('@', "at");
        let (first, second) = (
            wean.join(format!("robotdata{a}.log")),
            wean.join(format!("robotdata{b}.log")),
        );
        let spliced = out.join(format!("splice{name}.log"));
        let script = pf_tests::workspace_root().join("tests/scripts/splice_robotlogs.py");
        let seam = std::process::Command::new("python3")
            .arg(&script)
            .arg(&first)
            .arg(&second)
            .arg(&spliced)
            .args(["--first-until", until, "--second-from", from])
            .output()
            .unwrap();
        assert!(seam.status.success());
        let times: Vec<f64> = String::from_utf8(seam.stdout)
            .unwrap()
            .split_whitespace()
            .map(|t| t.parse().unwrap())
            .collect();
        // The seam in the splice's clock, and SECOND's first kept record in SECOND's clock.
        let (seam_s, second_start_s) = (times[0], times[1]);
        let convert = |log: &Path, name: &str| {
            let output = out.join(name);
            robotlog2mcap::convert(&robotlog2mcap::ConvertOptions {
                log: log.to_path_buf(),
                map: Some(wean.join("wean.dat")),
                output: output.clone(),
                lenient: false,
                compression: pf_msgs::Compression::Zstd,
                progress: false,
            })
            .unwrap();
            output
        };
        Self {
            spliced: convert(&spliced, &format!("splice{name}.mcap")),
            second: convert(&second, &format!("second{b}.mcap")),
            name,
            second_log: b.to_owned(),
            seam_s,
            shift_ns: ((seam_s - second_start_s) * 1e9) as i64,
        }
    }

    /// Where a replay of the second log alone should end to cover the splice until `after_s`
    /// s past the seam: that time in the second log's clock, plus a second.
    fn second_end_s(&self, after_s: f64) -> f64 {
        self.seam_s - self.shift_ns as f64 * 1e-9 + after_s + 1.0
    }

    /// After the seam, each update of the spliced run `s` against the update of the reference
    /// `r` nearest before it in time: (seconds after the seam, position distance in m).
    fn errors(&self, s: &Track, r: &Track) -> Vec<(f64, f64)> {
        let seam_ns = (self.seam_s * 1e9) as i64;
        let mut errors = Vec::new();
        let mut j = 0;
        for (k, &t) in s.time_ns.iter().enumerate() {
            if (t as i64) < seam_ns {
                continue;
            }
            let tr = t as i64 - self.shift_ns;
            while j + 1 < r.len() && (r.time_ns[j + 1] as i64) <= tr {
                j += 1;
            }
            let (p, q) = (s.xy_m[k], r.xy_m[j]);
            errors.push((
                (t as i64 - seam_ns) as f64 * 1e-9,
                (p.0 - q.0).hypot(p.1 - q.1),
            ));
        }
        errors
    }
}

/// `input` (a splice, or its second log alone) replayed with the Wean calibration and `sets`
/// (each a `--set`, in order), seed 0, until `end_s` s, into `out/name`: its track.
fn replay_part(
    out: &pf_tests::OutputDir,
    input: &Path,
    name: &str,
    end_s: f64,
    sets: &[&str],
) -> Track {
    let preset = wean_calibration();
    let end = format!("{end_s:.1}");
    let mut args = vec!["--params", preset.as_str()];
    for s in sets {
        args.extend(["--set", s]);
    }
    args.extend(["--seed", "0", "--end", end.as_str()]);
    args.extend(["--snapshot-every", "0", "--no-passthrough"]);
    let output = out.join(name);
    assert_eq!(
        run_replay(input, &output, &args).unwrap(),
        ExitCode::SUCCESS
    );
    read_track(&output)
}

/// From when on (seconds after the seam) the error stays below 0.5 m; `None`: it does not.
fn settled(errors: &[(f64, f64)]) -> Option<f64> {
    errors
        .iter()
        .rposition(|&(_, e)| e >= 0.5)
        .map_or(Some(0.0), |i| errors.get(i + 1).map(|&(t, _)| t))
}

/// Issue 11 item 6 on a real kidnap, in CI (a few seconds): robotdata4 until 24 s, then
/// robotdata2 from 59 s (the robot carried about 25 m along the x ~ 40 m corridor), beam model,
/// Wean calibration, seed 0, 16 s after the seam. The search at the seam finds several places
/// along the corridor; the one that fits the first scans best is not the right one. With
/// `filter.recovery.probation_vs_incumbent` every newcomer that out-weighs the failing incumbent
/// stays, and the right one wins 11.2 s after the seam; without it the others were dropped two
/// scans after the search and the run stayed 25 m off (2026-12-18, also seeds 1-2: 11.8 and
/// 10.8 s, against never and after 95.6 s). Both of those runs turn off
/// `filter.recovery.window_scans` (on by default since helper cutsplice): the third run, the
/// defaults, judges the search's newcomers on the last 30 used scans carried back along the
/// odometry, so the right place enters ahead of the look-alike that fits the search's own scan
/// best, and is re-found 9.0 s after the seam (the search's scan; seeds 1-2: 8.6 and 9.5 s).
#[test]
fn newcomers_that_beat_a_kidnapped_incumbent_stay_until_the_evidence_separates_them() {
    let Some(wean) = pf_tests::wean_dir() else {
        return;
    };
    let out = pf_tests::output_dir("recovery-splice-4-2");
    let splice = Splice::make(&wean, &out.path, "4@24-2@59");
    let after_s = 16.0;
    let run = |input: &Path, name: &str, end_s: f64, sets: &[&str]| {
        replay_part(
            &out,
            input,
            name,
            end_s,
            &[&["sensor.model=beam"], sets].concat(),
        )
    };
    let reference = run(
        &splice.second,
        "second.mcap",
        splice.second_end_s(after_s),
        &["filter.recovery.enabled=false"],
    );
    let end_s = splice.seam_s + after_s;
    let no_window = "filter.recovery.window_scans=0";
    let kept = run(
        &splice.spliced,
        "kept.mcap",
        end_s,
        &["filter.recovery.probation_vs_incumbent=true", no_window],
    );
    let dropped = run(&splice.spliced, "dropped.mcap", end_s, &[no_window]);
    let windowed = run(&splice.spliced, "windowed.mcap", end_s, &[]);
    let w = splice.errors(&windowed, &reference);
    let (k, d) = (
        splice.errors(&kept, &reference),
        splice.errors(&dropped, &reference),
    );
    let last = |e: &[(f64, f64)]| e.last().map_or(f64::NAN, |&(_, e)| e);
    println!(
        "splice 4@24-2@59, beam, seed 0: within 0.5 m from {:?} s after the seam with \
         probation_vs_incumbent ({:.2} m at {after_s} s), {:?} s without ({:.1} m)",
        settled(&k),
        last(&k),
        settled(&d),
        last(&d)
    );
    assert!(
        settled(&k).is_some_and(|t| t <= 13.0),
        "with probation_vs_incumbent the kidnapped run should be re-found within 13 s: {:?}",
        settled(&k)
    );
    assert!(
        settled(&d).is_none(),
        "without probation_vs_incumbent this run used to stay lost: the test no longer shows the \
         difference ({:?})",
        settled(&d)
    );
    println!(
        "with the default window_scans: within 0.5 m from {:?} s after the seam ({:.2} m at \
         {after_s} s)",
        settled(&w),
        last(&w)
    );
    assert!(
        settled(&w).is_some_and(|t| t <= 11.0),
        "with recovery.window_scans the newcomers' recent evidence should re-find the kidnapped \
         run within 11 s of the seam (2 s after the search): {:?}",
        settled(&w)
    );
}

/// Not a CI test: real kidnaps. `PF_REC_SPLICES=3-1,1-3,...`: FIRST's log then SECOND's with
/// its odometry rebased (`tests/scripts/splice_robotlogs.py`), recovery on, judged after the
/// seam against a run of SECOND alone with the same arguments: when the estimate comes within
/// 0.5 m of it and stays there. `2@59-4@24` cuts: robotdata2's first 59 s, then robotdata4 from
/// 24 s on (the whole logs all start and end near (41.4, 40.0) m; cut ones carry the robot tens
/// of metres).
/// `PF_REC_SPLICES=3-1,2@59-4@24 PF_REC_SEEDS=1 cargo test -p pf-tests --test e2e recovery:: --
/// --ignored splice_survey --nocapture`
#[test]
#[ignore]
fn splice_survey() {
    let Some(wean) = pf_tests::wean_dir() else {
        return;
    };
    let out = PathBuf::from(env("PF_REC_OUT", "/tmp/pf-recovery-survey"));
    std::fs::create_dir_all(&out).unwrap();
    let extra = survey_args();
    let seeds: Vec<String> = env("PF_REC_SEEDS", "1")
        .split(',')
        .map(str::to_owned)
        .collect();
    for pair in env("PF_REC_SPLICES", "3-1,1-3,2-4,4-2,5-1,1-5").split(',') {
        let splice = Splice::make(&wean, &out, pair);
        for seed in &seeds {
            // The reference (the second log alone) runs without recovery: with it a
            // localized run can itself be moved (robotdata1 seeds 1-2,
            // docs/localization.md, "Recovery").
            let run = |input: &Path, name: &str, reference: bool| {
                let output = out.join(name);
                let mut args: Vec<String> = extra.clone();
                if reference {
                    args.extend(["--set", "filter.recovery.enabled=false"].map(str::to_owned));
                }
                args.extend(
                    ["--seed", seed, "--snapshot-every", "0", "--no-passthrough"]
                        .map(str::to_owned),
                );
                let args: Vec<&str> = args.iter().map(String::as_str).collect();
                run_replay(input, &output, &args).unwrap();
                read_track(&output)
            };
            let name = &splice.name;
            let s = run(
                &splice.spliced,
                &format!("splice{name}-seed{seed}.mcap"),
                false,
            );
            let r = run(
                &splice.second,
                &format!("second{}-seed{seed}.mcap", splice.second_log),
                true,
            );
            let errors = splice.errors(&s, &r);
            let settled = settled(&errors);
            let end = errors.last().map_or(f64::NAN, |&(_, e)| e);
            let before: Vec<f64> = errors.iter().map(|&(_, e)| e).collect();
            println!(
                "splice {pair} seed {seed}: {} updates after the seam; within 0.5 m for good \
                 from {} s after it; error at the end {end:.3} m, max over the last half {:.3} m",
                errors.len(),
                settled.map_or("never".to_owned(), |t| format!("{t:.1}")),
                before[before.len() / 2..]
                    .iter()
                    .copied()
                    .fold(0.0, f64::max)
            );
        }
    }
}

/// The likelihood field's search trigger on a real kidnap, in CI (two runs of 147 s and one of
/// 13 s, a few CPU seconds): robotdata1 whole, then robotdata3 (which starts where robotdata1
/// ends, the robot turned 180 degrees, and stands still for 5 s), field, Wean calibration, seed
/// 0, until 12 s after the seam. With `filter.recovery.field_trigger_nats` 0.6 (the default) the
/// search runs a few scans after the robot starts to drive and finds the right place, re-found
/// 4.8 s after the seam; with 0.8 (the beam model's `trigger_nats`) it ran only once the fit had
/// sunk further, at a scan that a corridor look-alike 6 m away fits better, and the run stayed
/// there (6.5 m off at the end of the log; seeds 0-5 alike, 2026-12-18, helper fieldglobal).
#[test]
fn the_fields_search_trigger_finds_a_turned_robot_before_a_look_alike_does() {
    let Some(wean) = pf_tests::wean_dir() else {
        return;
    };
    let out = pf_tests::output_dir("recovery-splice-1-3-field");
    let splice = Splice::make(&wean, &out.path, "1-3");
    let after_s = 12.0;
    let run = |input: &Path, name: &str, end_s: f64, sets: &[&str]| {
        let model = ["sensor.model=likelihood_field"];
        replay_part(&out, input, name, end_s, &[&model[..], sets].concat())
    };
    let reference = run(
        &splice.second,
        "second.mcap",
        splice.second_end_s(after_s),
        &["filter.recovery.enabled=false"],
    );
    let end_s = splice.seam_s + after_s;
    let default = splice.errors(
        &run(&splice.spliced, "default.mcap", end_s, &[]),
        &reference,
    );
    let late = splice.errors(
        &run(
            &splice.spliced,
            "late.mcap",
            end_s,
            &["filter.recovery.field_trigger_nats=0.8"],
        ),
        &reference,
    );
    let last = |e: &[(f64, f64)]| e.last().map_or(f64::NAN, |&(_, e)| e);
    println!(
        "splice 1-3, field, seed 0: within 0.5 m from {:?} s after the seam with the default \
         field_trigger_nats ({:.2} m at {after_s} s), {:?} s with 0.8 ({:.1} m)",
        settled(&default),
        last(&default),
        settled(&late),
        last(&late)
    );
    assert!(
        settled(&default).is_some_and(|t| t <= 8.0),
        "with the default field_trigger_nats the turned robot should be re-found within 8 s of \
         the seam: {:?}",
        settled(&default)
    );
    assert!(
        settled(&late).is_none(),
        "with the trigger at 0.8 this run used to stay at the look-alike: the test no longer \
         shows the difference ({:?})",
        settled(&late)
    );
}
