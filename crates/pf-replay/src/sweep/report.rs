//! `pf-replay sweep report DIR...`: merge the result files of one or more sweep folders
//! (shards) and summarise each input and parameter set over its seeds, as CSV, JSON and
//! Markdown, with a PNG per swept parameter and a ranking of the parameter sets.
//!
//! Rows are grouped by input SHA-256, full parameter set, time window, reference, `--map` and
//! binary,
//! so rows of another binary or another parameter set are never averaged together (they make
//! a group of their own, and the report says that several binaries are present).

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, bail};
use pf_eval::summary::{self, mean, mean_some};
use serde::Serialize;

use super::exec::RUNS_DIR;
use super::measure;
use super::row::{RunIdentity, RunRow};

/// Arguments of `pf-replay sweep report`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReportArgs {
    /// Sweep folders (the `-o` of `pf-replay sweep`); shards of one sweep are merged.
    #[arg(value_name = "DIR", required = true)]
    pub dirs: Vec<PathBuf>,
    /// Where to write report.csv, report.json, report.md and the PNGs [default: DIR/report
    /// of the first DIR].
    #[arg(short, long, value_name = "OUT_DIR")]
    pub out: Option<PathBuf>,
    /// Rank the parameter sets by this metric (mean over the inputs).
    #[arg(long, value_enum, default_value_t = Metric::SeedAgreementM)]
    pub rank_by: Metric,
    /// No PNGs.
    #[arg(long)]
    pub no_plots: bool,
    /// Print nothing (the files are still written).
    #[arg(short, long)]
    pub quiet: bool,
}

/// A metric of a group, for `--rank-by` and the plots.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// Mean wall time of a run, s (lower is better).
    WallSecs,
    /// Log time over wall time (higher is better).
    TimesRealTime,
    /// Worst seed pair's mean distance over the second half, m (lower is better).
    SeedAgreementM,
    /// Mean `/pf/stats` mean log-likelihood (higher is better).
    MeanLogLikelihood,
    /// Mean share of beams within 30 cm of the map's prediction (higher is better).
    BeamAgreement,
    /// Share of estimates in free space (higher is better).
    FreeShare,
    /// Mean particle count (lower is cheaper).
    ParticlesMean,
    /// APE translation RMSE, m (lower is better).
    ApeRmseM,
    /// RPE translation RMSE, m (lower is better).
    RpeRmseM,
}

impl Metric {
    /// Every metric, in the report's column order.
    pub const ALL: [Metric; 9] = [
        Metric::WallSecs,
        Metric::TimesRealTime,
        Metric::SeedAgreementM,
        Metric::MeanLogLikelihood,
        Metric::BeamAgreement,
        Metric::FreeShare,
        Metric::ParticlesMean,
        Metric::ApeRmseM,
        Metric::RpeRmseM,
    ];

    /// The column name of the report, CSV and JSON (`--rank-by` spells it with hyphens:
    /// `seed_agreement_m` is `--rank-by seed-agreement-m`).
    pub fn name(self) -> &'static str {
        match self {
            Metric::WallSecs => "wall_secs",
            Metric::TimesRealTime => "times_real_time",
            Metric::SeedAgreementM => "seed_agreement_m",
            Metric::MeanLogLikelihood => "mean_log_likelihood",
            Metric::BeamAgreement => "beam_agreement",
            Metric::FreeShare => "free_share",
            Metric::ParticlesMean => "particles_mean",
            Metric::ApeRmseM => "ape_rmse_m",
            Metric::RpeRmseM => "rpe_rmse_m",
        }
    }

    /// Whether a larger value is better.
    pub fn higher_is_better(self) -> bool {
        matches!(
            self,
            Metric::TimesRealTime
                | Metric::MeanLogLikelihood
                | Metric::BeamAgreement
                | Metric::FreeShare
        )
    }

    /// The metric's value in `group`, if it has one.
    pub fn of(self, g: &Group) -> Option<f64> {
        let v = match self {
            Metric::WallSecs => Some(g.wall_secs),
            Metric::TimesRealTime => Some(g.times_real_time),
            Metric::SeedAgreementM => g.seed_agreement_m,
            Metric::MeanLogLikelihood => Some(g.mean_log_likelihood),
            Metric::BeamAgreement => Some(g.beam_agreement),
            Metric::FreeShare => Some(g.free_share),
            Metric::ParticlesMean => Some(g.particles_mean),
            Metric::ApeRmseM => g.ape_rmse_m,
            Metric::RpeRmseM => g.rpe_rmse_m,
        };
        v.filter(|v| v.is_finite())
    }
}

/// One run in the report (its row without the track).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunLine {
    pub key: String,
    pub seed: u64,
    pub wall_secs: f64,
    pub times_real_time: f64,
    pub error: Option<String>,
    pub updates: Option<usize>,
    pub mean_log_likelihood: Option<f64>,
    pub beam_agreement: Option<f64>,
    pub free_share: Option<f64>,
    pub particles_mean: Option<f64>,
    pub ape_rmse_m: Option<f64>,
    pub rpe_rmse_m: Option<f64>,
    pub final_xy_m: Option<(f64, f64)>,
}

/// One input and parameter set over its seeds. Means are over the runs that did not fail.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Group {
    /// What the group's runs are (all alike but for the seed).
    #[serde(flatten)]
    pub id: RunIdentity,
    /// Seeds of the runs (sorted), and how many of them failed.
    pub seeds: Vec<u64>,
    pub failed: usize,
    /// Mean wall time of a run, s, and the summed log time over the summed wall time.
    pub wall_secs: f64,
    pub times_real_time: f64,
    /// [`measure::seed_agreement_m`] of the runs' tracks (`None` for one seed or when the runs
    /// filtered different scans).
    pub seed_agreement_m: Option<f64>,
    pub mean_log_likelihood: f64,
    pub beam_agreement: f64,
    pub free_share: f64,
    pub particles_mean: f64,
    pub kld: bool,
    pub ape_rmse_m: Option<f64>,
    pub ape_heading_rmse_deg: Option<f64>,
    pub rpe_rmse_m: Option<f64>,
    pub runs: Vec<RunLine>,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// The binaries whose rows are in it (more than one: the groups keep them apart).
    pub tools: Vec<String>,
    pub groups: Vec<Group>,
    pub rank_by: Metric,
    /// Parameter sets (labels) by `rank_by` averaged over the inputs, best first.
    pub ranking: Vec<(String, f64)>,
    /// Things worth saying (duplicate keys that disagree, several binaries).
    pub notes: Vec<String>,
}

/// Reads every result file of `dirs`; a key in several folders is taken once (the first).
pub fn read_rows(dirs: &[PathBuf], notes: &mut Vec<String>) -> anyhow::Result<Vec<RunRow>> {
    let mut by_key: BTreeMap<String, RunRow> = BTreeMap::new();
    for dir in dirs {
        let runs = dir.join(RUNS_DIR);
        let entries = std::fs::read_dir(&runs)
            .with_context(|| format!("{}: not a sweep folder (no {RUNS_DIR}/)", dir.display()))?;
        let mut paths: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().is_some_and(|e| e == "json")
                    && !p
                        .file_name()
                        .is_some_and(|n| n.to_string_lossy().starts_with('.'))
            })
            .collect();
        paths.sort();
        for path in paths {
            let row = RunRow::read(&path)?;
            match by_key.get(&row.key) {
                Some(old) if old.measures != row.measures || old.error != row.error => {
                    notes.push(format!(
                        "run {} is in several folders with different results; kept the one of {}",
                        &row.key[..12],
                        old.input
                    ));
                }
                Some(_) => {}
                None => {
                    by_key.insert(row.key.clone(), row);
                }
            }
        }
    }
    Ok(by_key.into_values().collect())
}

fn run_line(row: &RunRow) -> RunLine {
    let m = row.measures.as_ref();
    RunLine {
        key: row.key.clone(),
        seed: row.seed,
        wall_secs: row.wall_secs,
        times_real_time: row.times_real_time(),
        error: row.error.clone(),
        updates: m.map(|m| m.updates),
        mean_log_likelihood: m.map(|m| m.mean_log_likelihood),
        beam_agreement: m.map(|m| m.beam_agreement),
        free_share: m.map(|m| m.free_share),
        particles_mean: m.map(|m| m.particles_mean),
        ape_rmse_m: m.and_then(|m| m.ape_rmse_m),
        rpe_rmse_m: m.and_then(|m| m.rpe_rmse_m),
        final_xy_m: m.and_then(|m| m.final_xy_m),
    }
}

/// One group's summary of `rows` (same input, parameters, window, reference and binary).
pub fn summarise(rows: &[&RunRow]) -> Option<Group> {
    let first = *rows.first()?;
    let mut rows = rows.to_vec();
    rows.sort_by_key(|r| r.seed);
    let ok: Vec<&RunRow> = rows
        .iter()
        .copied()
        .filter(|r| r.measures.is_some())
        .collect();
    let measures: Vec<&super::row::Measures> =
        ok.iter().filter_map(|r| r.measures.as_ref()).collect();
    let tracks: Vec<Vec<(f64, f64)>> = measures.iter().map(|m| m.track.xy_m()).collect();
    let same_scans = measures
        .windows(2)
        .all(|w| w[0].track.time_ns == w[1].track.time_ns);
    let seed_agreement_m = if tracks.len() >= 2 && same_scans {
        measure::seed_agreement_m(&tracks)
    } else {
        None
    };
    let log: f64 = ok.iter().map(|r| r.log_span_secs).sum();
    let wall: f64 = ok.iter().map(|r| r.wall_secs).sum();
    Some(Group {
        id: first.id.clone(),
        seeds: rows.iter().map(|r| r.seed).collect(),
        failed: rows.len() - ok.len(),
        wall_secs: mean(ok.iter().map(|r| r.wall_secs)),
        times_real_time: if wall > 0.0 { log / wall } else { 0.0 },
        seed_agreement_m,
        mean_log_likelihood: mean(measures.iter().map(|m| m.mean_log_likelihood)),
        beam_agreement: mean(measures.iter().map(|m| m.beam_agreement)),
        free_share: mean(measures.iter().map(|m| m.free_share)),
        particles_mean: mean(measures.iter().map(|m| m.particles_mean)),
        kld: measures.iter().any(|m| m.kld),
        ape_rmse_m: mean_some(measures.iter().map(|m| m.ape_rmse_m)),
        ape_heading_rmse_deg: mean_some(measures.iter().map(|m| m.ape_heading_rmse_deg)),
        rpe_rmse_m: mean_some(measures.iter().map(|m| m.rpe_rmse_m)),
        runs: rows.iter().map(|r| run_line(r)).collect(),
    })
}

/// Groups `rows` and summarises each group, sorted by input name, then label.
pub fn aggregate(rows: &[RunRow]) -> Vec<Group> {
    type GroupKey = (String, String, String, String, String, String, String);
    let mut groups: BTreeMap<GroupKey, Vec<&RunRow>> = BTreeMap::new();
    for row in rows {
        let key = (
            row.id.input_name.clone(),
            row.id.label.clone(),
            row.id.input_sha256.clone(),
            row.id.params_sha256.clone(),
            format!("{:?} {:?}", row.id.start_secs, row.id.end_secs),
            format!(
                "{:?} {:?} {:?}",
                row.id.reference, row.reference_sha256, row.map_sha256
            ),
            row.id.tool.clone(),
        );
        groups.entry(key).or_default().push(row);
    }
    groups.values().filter_map(|rows| summarise(rows)).collect()
}

/// Parameter sets by `metric` averaged over the inputs (sets lacking the metric for some
/// input are left out), best first; ties by label.
pub fn rank(groups: &[Group], metric: Metric) -> Vec<(String, f64)> {
    let inputs: std::collections::BTreeSet<&str> =
        groups.iter().map(|g| g.id.input_sha256.as_str()).collect();
    let entries = groups
        .iter()
        .map(|g| summary::Entry {
            label: g.id.label.clone(),
            set_key: format!("{} {}", g.id.params_sha256, g.id.tool),
            value: metric.of(g),
        })
        .collect();
    summary::rank(entries, inputs.len(), metric.higher_is_better())
}

/// Builds the report of the result files in `dirs`.
pub fn build(dirs: &[PathBuf], rank_by: Metric) -> anyhow::Result<Report> {
    let mut notes = Vec::new();
    let rows = read_rows(dirs, &mut notes)?;
    if rows.is_empty() {
        bail!("no finished run in {}", display_dirs(dirs));
    }
    let tools: Vec<String> = rows
        .iter()
        .map(|r| r.id.tool.clone())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    if tools.len() > 1 {
        notes.push(format!(
            "rows of {} binaries ({}); each group holds rows of one binary only",
            tools.len(),
            tools.join(", ")
        ));
    }
    let groups = aggregate(&rows);
    let ranking = rank(&groups, rank_by);
    Ok(Report {
        tools,
        groups,
        rank_by,
        ranking,
        notes,
    })
}

fn display_dirs(dirs: &[PathBuf]) -> String {
    dirs.iter()
        .map(|d| d.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Swept keys across the groups, in first-seen order (`preset` first when presets are used).
pub fn swept_keys(groups: &[Group]) -> Vec<String> {
    let mut keys: Vec<String> = Vec::new();
    if groups.iter().any(|g| g.id.point.preset.is_some()) {
        keys.push("preset".to_owned());
    }
    for g in groups {
        for a in &g.id.point.values {
            if !keys.contains(&a.key) {
                keys.push(a.key.clone());
            }
        }
    }
    keys
}

/// A group's value of a swept key (`preset` for the preset's name).
pub fn swept_value(g: &Group, key: &str) -> Option<String> {
    if key == "preset" {
        return g.id.point.preset.clone();
    }
    g.id.point
        .values
        .iter()
        .find(|a| a.key == key)
        .map(|a| a.value.clone())
}

fn fmt(v: Option<f64>, digits: usize) -> String {
    v.filter(|v| v.is_finite())
        .map_or_else(String::new, |v| format!("{v:.digits$}"))
}

/// The CSV: one line per group.
pub fn csv(report: &Report) -> String {
    let keys = swept_keys(&report.groups);
    let quote = |s: &str| {
        if s.contains([',', '"', '\n']) {
            format!("\"{}\"", s.replace('"', "\"\""))
        } else {
            s.to_owned()
        }
    };
    let mut header: Vec<String> = ["input", "label"].map(String::from).to_vec();
    header.extend(keys.iter().cloned());
    header.extend(
        ["seeds", "failed"]
            .into_iter()
            .map(String::from)
            .chain(Metric::ALL.iter().map(|m| m.name().to_owned()))
            .chain(
                [
                    "ape_heading_rmse_deg",
                    "kld",
                    "reference",
                    "params_sha256",
                    "tool",
                ]
                .map(String::from),
            ),
    );
    let mut out = header.join(",") + "\n";
    for g in &report.groups {
        let mut cells: Vec<String> = vec![quote(&g.id.input_name), quote(&g.id.label)];
        cells.extend(
            keys.iter()
                .map(|k| quote(&swept_value(g, k).unwrap_or_default())),
        );
        cells.push(g.seeds.len().to_string());
        cells.push(g.failed.to_string());
        cells.extend(Metric::ALL.iter().map(|m| fmt(m.of(g), 6)));
        cells.push(fmt(g.ape_heading_rmse_deg, 6));
        cells.push(g.kld.to_string());
        cells.push(quote(g.id.reference.as_deref().unwrap_or("")));
        cells.push(g.id.params_sha256.clone());
        cells.push(quote(&g.id.tool));
        out += &(cells.join(",") + "\n");
    }
    out
}

/// The Markdown: one table per input (a line per parameter set), then the ranking.
pub fn markdown(report: &Report) -> String {
    let mut out = String::from("# Sweep report\n\n");
    for note in &report.notes {
        out += &format!("> note: {note}\n\n");
    }
    let mut inputs: Vec<(&str, &str)> = report
        .groups
        .iter()
        .map(|g| (g.id.input_name.as_str(), g.id.input_sha256.as_str()))
        .collect();
    inputs.dedup();
    for (name, sha) in inputs {
        let groups: Vec<&Group> = report
            .groups
            .iter()
            .filter(|g| g.id.input_sha256 == sha && g.id.input_name == name)
            .collect();
        out += &format!("## {name} (sha256 {})\n\n", &sha[..sha.len().min(12)]);
        if let Some(r) = groups.iter().find_map(|g| g.id.reference.as_deref()) {
            out += &format!(
                "APE/RPE against {r} (as `pf-replay diff`: no alignment, RPE over 1 m).\n\n"
            );
        }
        out += "| parameter set | seeds | failed | wall s | x real time | seed agreement m | \
                mean log-lik | beam agreement | free share | particles | APE m | RPE m |\n";
        out += "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
        for g in groups {
            out += &format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {}{} | {} | {} |\n",
                g.id.label,
                g.seeds
                    .iter()
                    .map(u64::to_string)
                    .collect::<Vec<_>>()
                    .join(","),
                g.failed,
                fmt(Some(g.wall_secs), 2),
                fmt(Some(g.times_real_time), 1),
                fmt(g.seed_agreement_m, 3),
                fmt(Some(g.mean_log_likelihood), 3),
                fmt(Some(g.beam_agreement), 3),
                fmt(Some(g.free_share), 3),
                fmt(Some(g.particles_mean), 0),
                if g.kld { " (KLD)" } else { "" },
                fmt(g.ape_rmse_m, 3),
                fmt(g.rpe_rmse_m, 3),
            );
        }
        out += "\n";
    }
    out += &format!(
        "## Ranking by {} ({}, mean over the inputs)\n\n| rank | parameter set | {} |\n|---|---|---|\n",
        report.rank_by.name(),
        if report.rank_by.higher_is_better() {
            "higher is better"
        } else {
            "lower is better"
        },
        report.rank_by.name()
    );
    for (i, (label, v)) in report.ranking.iter().enumerate() {
        out += &format!("| {} | {label} | {v:.4} |\n", i + 1);
    }
    out
}
