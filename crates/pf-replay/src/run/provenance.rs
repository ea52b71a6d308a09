//! The `pf.params` metadata record: what produced a run, so `diff` and users can tell.
//!
//! Keys: `params` (the full effective parameter set as JSON, the format of `--params`),
//! `seed`, `tool` (`pf-replay <version>`), `input_file` (file name), `input_sha256`,
//! `map_file` / `map_sha256` (when `--map` was given, else empty), `odometry_source`,
//! `start_secs` / `end_secs` (empty when not given), `snapshot_every`, `snapshot_max`,
//! `passthrough`. Nothing in it depends on the machine, the thread count or the time of day,
//! so two identical runs write identical records.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use anyhow::Context;
use sha2::{Digest, Sha256};

use super::RunConfig;
use super::input::{OdometrySource, Probe};

/// The tool name and version written in the MCAP header and the metadata.
pub fn tool() -> String {
    format!("pf-replay {}", env!("CARGO_PKG_VERSION"))
}

/// Hex SHA-256 of a file's bytes.
pub fn sha256_file(path: &Path) -> anyhow::Result<String> {
    let mut file =
        std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut hasher = Sha256::new();
    let mut buffer = vec![0u8; 1 << 16];
    loop {
        let n = file
            .read(&mut buffer)
            .with_context(|| format!("reading {}", path.display()))?;
        if n == 0 {
            break;
        }
        hasher.update(&buffer[..n]);
    }
    Ok(hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect())
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

/// The `pf.params` record for a run.
pub fn params_record(
    config: &RunConfig,
    probe: &Probe,
) -> anyhow::Result<BTreeMap<String, String>> {
    let mut m = BTreeMap::new();
    let mut put = |k: &str, v: String| {
        m.insert(k.to_owned(), v);
    };
    put(
        "params",
        serde_json::to_string(&config.params).context("serialising the parameters")?,
    );
    put("seed", config.seed.to_string());
    put("tool", tool());
    put("input_file", file_name(&config.input));
    put("input_sha256", sha256_file(&config.input)?);
    match &config.map_file {
        Some(path) => {
            put("map_file", file_name(path));
            put("map_sha256", sha256_file(path)?);
        }
        None => {
            put("map_file", String::new());
            put("map_sha256", String::new());
        }
    }
    put(
        "odometry_source",
        match probe.source {
            OdometrySource::RawRecords => "raw".to_owned(),
            OdometrySource::Topics => "topics".to_owned(),
            OdometrySource::Ros2 => probe
                .ros2
                .as_ref()
                .map(|plan| plan.describe())
                .unwrap_or_default(),
        },
    );
    let secs = |v: Option<f64>| v.map(|s| s.to_string()).unwrap_or_default();
    put("start_secs", secs(config.start_secs));
    put("end_secs", secs(config.end_secs));
    put("snapshot_every", config.snapshot_every.to_string());
    put("snapshot_max", config.snapshot_max.to_string());
    put("passthrough", config.passthrough.to_string());
    Ok(m)
}
