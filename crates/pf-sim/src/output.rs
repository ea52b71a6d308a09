//! Writing a simulated run: the MCAP (the converter's channels, made with the converter's
//! own message functions, plus `/ground_truth`), the robotlog text and a ground-truth CSV.
//! Every file goes to a temporary file beside its target and is renamed on success.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use pf_msgs::foxglove::PoseInFrame;
use pf_msgs::{McapWriter, WriterOptions, frames, topics};
use robotlog::Record;
use robotlog2mcap::map_meta::LoadedMap;
use robotlog2mcap::{messages, provenance};
use sha2::{Digest, Sha256};

use super::engine::Simulation;

/// Name of the metadata record describing the simulation (seed, scenario, parameters).
pub const META_SIMULATION: &str = "pf.simulation";
/// Header of the ground-truth CSV: robotlog units, one row per reading.
pub const GROUND_TRUTH_HEADER: &str = "ts_s,x_cm,y_cm,theta_rad";

/// The tool name and version written into outputs.
pub fn tool() -> String {
    format!("pf-replay {} simulate", env!("CARGO_PKG_VERSION"))
}

/// The log text of a run: one canonical line per record, `\n`-terminated.
pub fn robotlog_text(sim: &Simulation) -> String {
    let mut text = String::with_capacity(sim.records.len() * 400);
    for r in &sim.records {
        text.push_str(&r.line);
        text.push('\n');
    }
    text
}

/// The ground-truth CSV: the true pose at every reading's time.
pub fn ground_truth_csv(sim: &Simulation) -> String {
    let mut text = String::with_capacity(sim.records.len() * 48);
    text.push_str(GROUND_TRUTH_HEADER);
    text.push('\n');
    for r in &sim.records {
        let t = r.truth;
        let theta = pf_core::normalize_angle(t.theta_rad);
        text.push_str(&format!(
            "{:.6},{:.6},{:.6},{:.6}\n",
            r.time_us as f64 * 1e-6,
            t.x_cm,
            t.y_cm,
            theta
        ));
    }
    text
}

/// What [`write_mcap`] needs besides the run.
#[derive(Debug)]
pub struct McapInfo<'a> {
    /// The map the run was simulated on.
    pub map: &'a LoadedMap,
    /// Its file.
    pub map_path: &'a Path,
    /// The `pf.simulation` metadata record.
    pub simulation: BTreeMap<String, String>,
    /// Every input file, recorded in the MCAP.
    pub inputs: Vec<PathBuf>,
}

/// Writes the MCAP; returns its size in bytes.
pub fn write_mcap(path: &Path, sim: &Simulation, info: &McapInfo<'_>) -> crate::Result<u64> {
    let options = WriterOptions {
        library: tool(),
        inputs: info.inputs.clone(),
        ..WriterOptions::default()
    };
    let mut out = McapWriter::create(path, &options)?;
    let mut statics = messages::StaticTransforms::default();
    for (i, r) in sim.records.iter().enumerate() {
        let time_ns = r.time_us * 1000;
        if i == 0 {
            out.write(topics::MAP, time_ns, &info.map.grid().to_grid(time_ns)?)?;
        }
        if let Some(tf) = statics.update(&r.record, time_ns) {
            out.write(topics::TF_STATIC, time_ns, &tf)?;
        }
        // As the converter: a canonical line (always, for simulated records) is left out.
        let line = if r.record.is_canonical_text(&r.line) {
            ""
        } else {
            r.line.as_str()
        };
        match &r.record {
            Record::Odometry(o) => {
                out.write(topics::ODOM, time_ns, &messages::odom_pose(o, time_ns))?;
                out.write(
                    topics::TF,
                    time_ns,
                    &messages::transforms(&r.record, time_ns),
                )?;
                out.write(
                    topics::RAW_ODOMETRY,
                    time_ns,
                    &messages::raw_odometry(o, line),
                )?;
            }
            Record::Laser(l) => {
                out.write(topics::SCAN, time_ns, &messages::scan(l, time_ns))?;
                out.write(
                    topics::TF,
                    time_ns,
                    &messages::transforms(&r.record, time_ns),
                )?;
                out.write(topics::RAW_LASER, time_ns, &messages::raw_laser(l, line))?;
            }
        }
        let t = r.truth;
        let truth = PoseInFrame::planar(
            time_ns,
            frames::MAP,
            t.x_cm / 100.0,
            t.y_cm / 100.0,
            t.theta_rad,
        );
        out.write(topics::GROUND_TRUTH, time_ns, &truth)?;
    }
    // The converter's provenance records, so `mcap2robotlog` rebuilds (and verifies) the
    // log text and the map from this file as from a converted one.
    let text = robotlog_text(sim);
    let map_digest = &info.map.digest;
    let source = BTreeMap::from([
        (provenance::keys::TOOL.to_owned(), tool()),
        // The same name whether or not the text is written, so the MCAP's bytes depend only on
        // the map, parameters, scenario, duration and seed.
        (
            provenance::keys::LOG_NAME.to_owned(),
            "(simulated)".to_owned(),
        ),
        (
            provenance::keys::TEXT_BYTES.to_owned(),
            text.len().to_string(),
        ),
        (
            provenance::keys::TEXT_SHA256.to_owned(),
            hex(&Sha256::digest(text.as_bytes())),
        ),
        (
            provenance::keys::FINAL_NEWLINE.to_owned(),
            "true".to_owned(),
        ),
        (
            provenance::keys::RECORDS.to_owned(),
            sim.records.len().to_string(),
        ),
        (
            provenance::keys::MAP_NAME.to_owned(),
            file_name(info.map_path),
        ),
        (
            provenance::keys::MAP_BYTES.to_owned(),
            map_digest.bytes.to_string(),
        ),
        (
            provenance::keys::MAP_SHA256.to_owned(),
            map_digest.sha256.clone(),
        ),
    ]);
    out.metadata(topics::META_MAP_HEADER, info.map.header_metadata())?;
    out.metadata(topics::META_SOURCE, source)?;
    out.metadata(META_SIMULATION, info.simulation.clone())?;
    Ok(out.finish()?)
}

/// Writes `bytes` to `path` through a temporary file beside it, renamed on success.
pub fn write_atomically(path: &Path, bytes: &[u8], inputs: &[PathBuf]) -> crate::Result<()> {
    pf_msgs::ensure_not_an_input(path, inputs)?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let context = |error| crate::Error::Io {
        path: path.to_owned(),
        error,
    };
    let mut temp = tempfile::Builder::new()
        .prefix(&format!(".{}.", file_name(path)))
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(context)?;
    temp.write_all(bytes).map_err(context)?;
    // A temporary file is private (0600); the result is an ordinary file.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::Permissions::from_mode(0o644);
        temp.as_file().set_permissions(mode).map_err(context)?;
    }
    temp.as_file().sync_all().map_err(context)?;
    temp.persist(path).map_err(|e| context(e.error))?;
    Ok(())
}

/// The last component of a path, for metadata.
pub fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Lower-case hex.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
