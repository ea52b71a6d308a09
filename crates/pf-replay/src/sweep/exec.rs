//! Running a sweep: plan, skip what is done, run the rest on `--jobs` workers (each run on
//! its own rayon pool of `--threads`), write each result file atomically.

use robotlog2mcap::wire::Profile;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, bail};
use pf_eval::trajectory::Trajectory;
use sha2::{Digest, Sha256};

use super::plan::{self, KeyParts, ParamSet, Space, SweepFile};
use super::row::{FORMAT, JudgeMap, Measures, RunIdentity, RunRow};
use super::{Keep, SweepRunArgs, tool_identity};
use crate::diff::output::Output;
use crate::run::{RunConfig, provenance};

/// Folder of the result files inside the sweep folder.
pub const RUNS_DIR: &str = "runs";
/// Folder of kept MCAP outputs inside the sweep folder.
pub const MCAP_DIR: &str = "mcap";

/// One input, read once.
struct InputInfo {
    path: PathBuf,
    name: String,
    sha256: String,
    map: JudgeMap,
    /// Label, SHA-256 (of a `--reference` file) and poses of the APE/RPE reference.
    reference: Option<(String, Option<String>, Trajectory)>,
}

/// One planned run.
struct Job<'a> {
    input: &'a InputInfo,
    set: &'a ParamSet,
    seed: u64,
    key: String,
}

/// The whole plan, checked.
struct Plan {
    out: PathBuf,
    inputs: Vec<InputInfo>,
    sets: Vec<ParamSet>,
    seeds: Vec<u64>,
    tool: String,
    /// SHA-256 of `--map`.
    map_sha256: Option<String>,
    args: SweepRunArgs,
}

fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// The reference of an input: `--reference` if given, else its ground truth channel.
fn reference_of(
    input: &Path,
    probe: &crate::run::input::Probe,
    given: Option<&PathBuf>,
) -> anyhow::Result<Option<(String, Option<String>, Trajectory)>> {
    if let Some(path) = given {
        let t = pf_eval::trajectory::load(path, pf_msgs::topics::PF_POSE, false)?.trajectory;
        let label = format!("{} {}", file_name(path), pf_msgs::topics::PF_POSE);
        return Ok(Some((label, Some(provenance::sha256_file(path)?), t)));
    }
    for topic in [pf_msgs::topics::GROUND_TRUTH, "/reference_pose"] {
        if probe.topics.iter().any(|t| t.topic == topic && t.count > 0) {
            let t = pf_eval::trajectory::load(input, topic, false)?.trajectory;
            return Ok(Some((format!("{} {topic}", file_name(input)), None, t)));
        }
    }
    Ok(None)
}

impl Plan {
    fn new(args: SweepRunArgs) -> anyhow::Result<Self> {
        let file = match &args.file {
            Some(path) => SweepFile::read(path)?,
            None => SweepFile::default(),
        };
        let Some(out) = args.out.clone() else {
            bail!("give the result folder with -o DIR");
        };
        let mut base = args.params.clone();
        if base.params.is_none() {
            base.params.clone_from(&file.params);
        }
        let mut file_sets: Vec<String> = file
            .set
            .iter()
            .map(|(k, v)| match v {
                serde_json::Value::String(s) => format!("{k}={s}"),
                v => format!("{k}={v}"),
            })
            .collect();
        file_sets.append(&mut base.set);
        base.set = file_sets;
        let space = Space::new(&args.grid, &file)?;
        let sets = plan::load_sets(&base, &space)?;
        let seeds = match (&args.seeds, &file.seeds) {
            (Some(text), _) => plan::parse_seeds(text)?,
            (None, Some(value)) => plan::seeds_of_value(value)?,
            (None, None) => vec![0],
        };
        let mut input_paths = file.inputs.clone();
        input_paths.extend(args.inputs.iter().cloned());
        if input_paths.is_empty() {
            bail!("no input: give recordings (IN.mcap ...) or a sweep file with \"inputs\"");
        }
        if !args.reference.is_empty() && args.reference.len() != input_paths.len() {
            bail!(
                "{} --reference files for {} inputs: give one per input, in the inputs' order",
                args.reference.len(),
                input_paths.len()
            );
        }
        args.window.check()?;
        if args.jobs == Some(0) || args.threads == Some(0) {
            bail!("--jobs and --threads take at least 1");
        }
        let mut inputs = Vec::new();
        for (i, path) in input_paths.iter().enumerate() {
            let probe =
                crate::run::input::probe(path, args.source.map.as_deref(), &args.source.topics())?;
            let reference = reference_of(path, &probe, args.reference.get(i))?;
            inputs.push(InputInfo {
                path: path.clone(),
                name: file_name(path),
                sha256: provenance::sha256_file(path)?,
                map: JudgeMap {
                    map: probe.map,
                    origin_m: probe.map_origin_m,
                },
                reference,
            });
        }
        let map_sha256 = args
            .source
            .map
            .as_deref()
            .map(provenance::sha256_file)
            .transpose()?;
        Ok(Self {
            out,
            inputs,
            sets,
            seeds,
            tool: tool_identity(),
            map_sha256,
            args,
        })
    }

    fn jobs(&self) -> anyhow::Result<Vec<Job<'_>>> {
        let mut jobs = Vec::new();
        for input in &self.inputs {
            for set in &self.sets {
                for &seed in &self.seeds {
                    let key = KeyParts {
                        format: FORMAT,
                        tool: &self.tool,
                        input_sha256: &input.sha256,
                        reference_sha256: input.reference.as_ref().and_then(|r| r.1.as_deref()),
                        map_sha256: self.map_sha256.as_deref(),
                        params: &set.canonical_json,
                        seed,
                        start_secs: self.args.window.start,
                        end_secs: self.args.window.end,
                        snapshot_every: self.args.snapshot_every,
                        scan_topic: self.args.source.scan_topic.as_deref(),
                        odom_topic: self.args.source.odom_topic.as_deref(),
                    }
                    .key()?;
                    jobs.push(Job {
                        input,
                        set,
                        seed,
                        key,
                    });
                }
            }
        }
        Ok(jobs)
    }
}

/// The result file of a run.
pub fn row_path(out: &Path, key: &str) -> PathBuf {
    out.join(RUNS_DIR).join(format!("{key}.json"))
}

/// Whether a run is done: its result file is there, readable, of this key, and (unless
/// `retry_failed`) any failure counts as done.
fn is_done(out: &Path, key: &str, retry_failed: bool) -> bool {
    match RunRow::read(&row_path(out, key)) {
        Ok(row) => row.key == key && !(retry_failed && row.error.is_some()),
        Err(_) => false,
    }
}

/// A file-name-safe short name of a run's output.
fn output_name(job: &Job<'_>) -> String {
    let stem = Path::new(&job.input.name)
        .file_stem()
        .map_or_else(|| "input".to_owned(), |s| s.to_string_lossy().into_owned());
    format!("{stem}.seed{}.{}.mcap", job.seed, &job.key[..12])
}

/// Runs one job and returns its row (a failed run gives a row with `error`).
fn run_job(
    plan: &Plan,
    job: &Job<'_>,
    threads: usize,
    bar: indicatif::ProgressBar,
) -> anyhow::Result<RunRow> {
    let mcap_dir = plan.out.join(MCAP_DIR);
    let output = mcap_dir.join(output_name(job));
    let config = RunConfig {
        input: job.input.path.clone(),
        output: Some(output.clone()),
        params: job.set.params.clone(),
        seed: job.seed,
        laser_offset_set: job.set.laser_offset_set,
        threads: Some(threads),
        start_secs: plan.args.window.start,
        end_secs: plan.args.window.end,
        snapshot_every: plan.args.snapshot_every,
        snapshot_max: crate::run::DEFAULT_SNAPSHOT_MAX,
        passthrough: true,
        map_file: plan.args.source.map.clone(),
        cache_dir: crate::table_cache::resolve_dir(plan.args.window.cache_dir.as_deref()),
        quiet: true,
        // A sweep's runs write the JSON profile, which its measures read back.
        topics: plan.args.source.topics(),
        profile: Profile::Json,
        live: None,
    };
    let start = Instant::now();
    let result =
        crate::run::with_threads(Some(threads), || crate::run::replay_with_bar(&config, bar));
    let wall_secs = start.elapsed().as_secs_f64();
    let (log_span_secs, measures, error) = match result {
        Ok(summary) => {
            let measures = Measures::of_output(
                &output,
                &job.input.map,
                job.input.reference.as_ref().map(|r| &r.2),
                job.set.params.filter.kld.enabled,
                summary.truncated.clone(),
            )?;
            (summary.log_span_secs, Some(measures), None)
        }
        Err(e) => (0.0, None, Some(format!("{e:#}"))),
    };
    let failed = error.is_some() || measures.as_ref().is_some_and(|m| m.truncated.is_some());
    let keep = match plan.args.keep {
        Keep::All => true,
        Keep::Failed => failed,
        Keep::None => false,
    };
    if !keep && output.exists() {
        std::fs::remove_file(&output).with_context(|| format!("removing {}", output.display()))?;
    }
    Ok(RunRow {
        format: FORMAT,
        key: job.key.clone(),
        id: RunIdentity {
            input_name: job.input.name.clone(),
            input_sha256: job.input.sha256.clone(),
            label: job.set.point.label(),
            point: job.set.point.clone(),
            params_sha256: plan::hex(&Sha256::digest(job.set.canonical_json.as_bytes())),
            tool: plan.tool.clone(),
            start_secs: plan.args.window.start,
            end_secs: plan.args.window.end,
            reference: job.input.reference.as_ref().map(|r| r.0.clone()),
        },
        input: job.input.path.display().to_string(),
        reference_sha256: job.input.reference.as_ref().and_then(|r| r.1.clone()),
        map_sha256: plan.map_sha256.clone(),
        params: serde_json::to_value(&job.set.params).context("serialising parameters")?,
        seed: job.seed,
        threads,
        wall_secs,
        log_span_secs,
        error,
        measures,
    })
}

/// Writes a result file atomically (temporary file beside it, then rename).
pub fn write_row(out: &Path, row: &RunRow) -> anyhow::Result<()> {
    let path = row_path(out, &row.key);
    Output::write_with(&path, &[], |w| {
        serde_json::to_writer(&mut *w, row)?;
        Ok(w.write_all(b"\n")?)
    })
}

/// The default of `--jobs` and `--threads`: all cores as parallel single-threaded runs (the
/// faster strategy on 2 cores; `docs/measurements.md`, "Sweeps: parallel strategy and a
/// resumed survey", has the measurement).
pub fn default_strategy(todo: usize) -> (usize, usize) {
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get);
    (cores.min(todo.max(1)), 1)
}

/// Runs `pf-replay sweep`.
pub fn execute(args: SweepRunArgs) -> anyhow::Result<ExitCode> {
    let quiet = args.quiet;
    let plan = Plan::new(args)?;
    let jobs = plan.jobs()?;
    let mine = plan::shard_indices(
        &jobs.iter().map(|j| j.key.clone()).collect::<Vec<_>>(),
        plan.args.shard,
    );
    let todo: Vec<&Job<'_>> = mine
        .iter()
        .map(|&i| &jobs[i])
        .filter(|j| !is_done(&plan.out, &j.key, plan.args.retry_failed))
        .collect();
    if plan.args.list {
        for &i in &mine {
            let j = &jobs[i];
            let state = if todo.iter().any(|t| t.key == j.key) {
                "todo"
            } else {
                "done"
            };
            println!(
                "{state} {} {} {} seed {}",
                &j.key[..12],
                j.input.name,
                j.set.point.label(),
                j.seed
            );
        }
        return Ok(ExitCode::SUCCESS);
    }
    std::fs::create_dir_all(plan.out.join(RUNS_DIR))
        .with_context(|| format!("creating {}", plan.out.display()))?;
    std::fs::create_dir_all(plan.out.join(MCAP_DIR))
        .with_context(|| format!("creating {}", plan.out.display()))?;
    let (default_jobs, default_threads) = default_strategy(todo.len());
    let workers = plan.args.jobs.unwrap_or(default_jobs);
    let threads = plan.args.threads.unwrap_or(default_threads);
    if !quiet {
        eprintln!(
            "pf-replay sweep: {} runs ({} inputs x {} parameter sets x {} seeds){}; {} done, {} to \
             run on {workers} workers x {threads} threads",
            jobs.len(),
            plan.inputs.len(),
            plan.sets.len(),
            plan.seeds.len(),
            plan.args.shard.map_or(String::new(), |s| format!(
                ", shard {}/{} has {}",
                s.index,
                s.count,
                mine.len()
            )),
            mine.len() - todo.len(),
            todo.len()
        );
    }

    let multi = crate::progress::multi(quiet);
    let overall = multi.add(crate::progress::bar(todo.len() as u64, "runs", quiet));
    let next = AtomicUsize::new(0);
    let failures: Mutex<Vec<String>> = Mutex::new(Vec::new());
    let fatal: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(job) = todo.get(i) else { break };
                    if fatal.lock().map(|f| f.is_some()).unwrap_or(true) {
                        break;
                    }
                    let label = format!(
                        "{} {} seed {}",
                        job.input.name,
                        job.set.point.label(),
                        job.seed
                    );
                    let bar = multi.insert_before(
                        &overall,
                        crate::progress::labelled_bar("scans", &label, quiet),
                    );
                    let result = run_job(&plan, job, threads, bar.clone())
                        .and_then(|row| write_row(&plan.out, &row).map(|()| row));
                    bar.finish_and_clear();
                    multi.remove(&bar);
                    match result {
                        Ok(row) => {
                            if let Some(e) = &row.error {
                                if let Ok(mut f) = failures.lock() {
                                    f.push(format!("{label}: {e}"));
                                }
                            }
                        }
                        Err(e) => {
                            if let Ok(mut f) = fatal.lock() {
                                f.get_or_insert(e.context(format!("run {label}")));
                            }
                        }
                    }
                    overall.inc(1);
                }
            });
        }
    });
    overall.finish_and_clear();
    if let Some(e) = fatal.into_inner().ok().flatten() {
        return Err(e);
    }
    let failures = failures.into_inner().unwrap_or_default();
    if !quiet {
        eprintln!(
            "pf-replay sweep: {} runs done in {}; `pf-replay sweep report {}` for the report",
            todo.len() - failures.len(),
            plan.out.display(),
            plan.out.display()
        );
    }
    if !failures.is_empty() {
        bail!(
            "{} of {} runs failed (their result files record why; --retry-failed runs them \
             again):\n  {}",
            failures.len(),
            todo.len(),
            failures.join("\n  ")
        );
    }
    Ok(ExitCode::SUCCESS)
}
