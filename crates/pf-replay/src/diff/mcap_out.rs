//! `--out`: the per-pose errors as an MCAP channel `/diff/error` (`pf.DiffError`) for the
//! Foxglove Plot panel, one message per matched pair at the run pose's log time, all runs on
//! the one channel told apart by the `run` field (plot
//! `/diff/error{run=="NAME"}.translation_error_m`). A `pf.diff` metadata record states what
//! was compared and how.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use pf_msgs::custom::DiffError;
use pf_msgs::foxglove::Timestamp;
use pf_msgs::{McapWriter, WriterOptions, topics};

use super::report::Report;
use pf_eval::ape::PoseError;

/// The name of the metadata record describing the diff.
pub const META_DIFF: &str = "pf.diff";

/// Writes `path`; `inputs` are never overwritten.
pub fn write(
    path: &Path,
    inputs: &[PathBuf],
    report: &Report,
    runs: &[(&str, &[PoseError])],
) -> anyhow::Result<()> {
    let options = WriterOptions {
        library: format!("pf-replay {}", env!("CARGO_PKG_VERSION")),
        inputs: inputs.to_vec(),
        ..WriterOptions::default()
    };
    let mut out = McapWriter::create(path, &options)?;
    let s = &report.settings;
    let mut meta = BTreeMap::from([
        ("tool".to_owned(), report.tool.clone()),
        ("reference".to_owned(), report.reference.path.clone()),
        ("reference_topic".to_owned(), report.reference.topic.clone()),
        ("max_dt_s".to_owned(), s.max_dt_s.to_string()),
        ("align".to_owned(), s.align.to_string()),
        ("rpe_delta_m".to_owned(), s.rpe_delta_m.to_string()),
        ("time_source".to_owned(), s.time_source.to_owned()),
    ]);
    for (i, run) in report.runs.iter().enumerate() {
        meta.insert(format!("run{i}.name"), run.name.clone());
        meta.insert(format!("run{i}.path"), run.source.path.clone());
        meta.insert(format!("run{i}.topic"), run.source.topic.clone());
    }
    out.metadata(META_DIFF, meta)?;
    // Written in time order across runs, so the file reads sequentially in log-time order.
    let mut all: Vec<(&str, &PoseError)> = runs
        .iter()
        .flat_map(|(name, errors)| errors.iter().map(move |e| (*name, e)))
        .collect();
    all.sort_by_key(|(_, e)| e.run_time_ns);
    for (name, e) in all {
        let message = DiffError {
            timestamp: Timestamp::from_ns(e.run_time_ns),
            run: name.to_owned(),
            translation_error_m: e.translation_m,
            heading_error_deg: e.heading_deg,
            dt_s: e.dt_s(),
        };
        out.write(topics::DIFF_ERROR, e.run_time_ns, &message)?;
    }
    out.finish()?;
    Ok(())
}
