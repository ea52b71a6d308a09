//! From the command line and the sweep file to the list of runs: parameter points (named
//! presets x the cartesian product of the grid), inputs, seeds, each run's key, the shard.
//!
//! Every parameter set is loaded and validated (unknown keys, wrong types, out-of-range values,
//! named by key) before the first run starts.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use pf_core::Params;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use sha2::{Digest, Sha256};

use crate::params_file::ParamSources;

/// A sweep file (JSON). Paths in it are relative to the file. Every field is optional; the
/// command line adds to it (inputs, `--grid`, `--set`) or replaces it (`--seeds`, `--params`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SweepFile {
    /// Recordings to replay.
    pub inputs: Vec<PathBuf>,
    /// Base parameter file (`--params`).
    pub params: Option<PathBuf>,
    /// Base overrides by dotted key (`--set`), applied to every run.
    pub set: BTreeMap<String, Value>,
    /// Swept values by dotted key (`--grid`).
    pub grid: BTreeMap<String, Vec<Value>>,
    /// Named parameter sets, each crossed with the grid: dotted key -> value.
    pub presets: BTreeMap<String, BTreeMap<String, Value>>,
    /// Seeds: a list, or a string like `"0..3"` (`--seeds`).
    pub seeds: Option<Value>,
}

impl SweepFile {
    /// Reads a sweep file; its relative paths are made relative to its folder.
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading sweep file {}", path.display()))?;
        let mut file: Self = serde_json::from_str(&text)
            .map_err(|e| anyhow::anyhow!("{}:{}:{}: {e}", path.display(), e.line(), e.column()))?;
        let dir = path.parent().unwrap_or(Path::new(""));
        for p in file.inputs.iter_mut().chain(file.params.iter_mut()) {
            if p.is_relative() {
                *p = dir.join(&*p);
            }
        }
        Ok(file)
    }
}

/// One swept parameter's value, as given (`--grid` text or a sweep-file JSON value).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Assignment {
    /// Dotted key, as for `--set`.
    pub key: String,
    /// The value as `--set` would take it.
    pub value: String,
}

/// One parameter set of the sweep: a preset (if any) and one value per grid key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// The named preset, if the sweep has presets.
    pub preset: Option<String>,
    /// The grid values, in grid order.
    pub values: Vec<Assignment>,
}

impl Point {
    /// Short human name: `preset=wean sensor.sigma_hit_cm=20`, or `base` for no variation.
    pub fn label(&self) -> String {
        let mut parts: Vec<String> = self.preset.iter().map(|p| format!("preset={p}")).collect();
        parts.extend(self.values.iter().map(|a| format!("{}={}", a.key, a.value)));
        if parts.is_empty() {
            "base".to_owned()
        } else {
            parts.join(" ")
        }
    }
}

/// A value of a sweep file as `--set` text: strings bare, everything else as JSON.
fn as_set_text(value: &Value) -> String {
    match value {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Parses `--grid KEY=V1,V2,...`.
pub fn parse_grid(text: &str) -> anyhow::Result<(String, Vec<String>)> {
    let Some((key, values)) = text.split_once('=') else {
        bail!("--grid {text:?}: expected KEY=V1,V2,..., e.g. sensor.sigma_hit_cm=10,20,40");
    };
    let values: Vec<String> = values.split(',').map(|v| v.trim().to_owned()).collect();
    if values.iter().any(String::is_empty) {
        bail!("--grid {text:?}: an empty value");
    }
    Ok((key.trim().to_owned(), values))
}

/// Parses `--seeds`: `0..4` (0, 1, 2, 3: Rust's half-open range), `0..=4`, or `0,3,7`.
pub fn parse_seeds(text: &str) -> anyhow::Result<Vec<u64>> {
    let number = |s: &str| {
        s.trim()
            .parse::<u64>()
            .with_context(|| format!("--seeds {text:?}: {s:?} is not a seed (an integer >= 0)"))
    };
    let seeds: Vec<u64> = if let Some((a, b)) = text.split_once("..=") {
        (number(a)?..=number(b)?).collect()
    } else if let Some((a, b)) = text.split_once("..") {
        (number(a)?..number(b)?).collect()
    } else {
        text.split(',').map(number).collect::<anyhow::Result<_>>()?
    };
    if seeds.is_empty() {
        bail!("--seeds {text:?}: no seed (a range a..b holds a up to b - 1)");
    }
    let mut unique = seeds.clone();
    unique.sort_unstable();
    unique.dedup();
    if unique.len() != seeds.len() {
        bail!("--seeds {text:?}: a seed appears twice");
    }
    Ok(seeds)
}

/// Seeds of a sweep file: a list of integers or a `--seeds` string.
pub fn seeds_of_value(value: &Value) -> anyhow::Result<Vec<u64>> {
    match value {
        Value::String(s) => parse_seeds(s),
        Value::Array(a) => {
            let text: Vec<String> = a.iter().map(as_set_text).collect();
            parse_seeds(&text.join(","))
        }
        Value::Number(n) => parse_seeds(&n.to_string()),
        other => bail!("sweep file seeds: expected a list or a string like \"0..3\", got {other}"),
    }
}

/// `--shard i/n`: this process runs the i-th (0-based) of every n runs, in key order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || format!("{s:?}: expected I/N with 0 <= I < N, e.g. 0/4");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

/// The grid and presets, merged from the command line and the file.
#[derive(Debug, Clone, Default)]
pub struct Space {
    /// Named presets (sorted by name), each a list of `--set` assignments; empty: no presets.
    pub presets: Vec<(String, Vec<String>)>,
    /// Grid keys in order (command line first, then the file's, sorted) and their values.
    pub grid: Vec<(String, Vec<String>)>,
}

impl Space {
    /// Merges `--grid` arguments and a sweep file; a key in both is an error.
    pub fn new(cli_grid: &[String], file: &SweepFile) -> anyhow::Result<Self> {
        let mut grid = Vec::new();
        for text in cli_grid {
            grid.push(parse_grid(text)?);
        }
        for (key, values) in &file.grid {
            if values.is_empty() {
                bail!("sweep file grid {key}: an empty list of values");
            }
            grid.push((key.clone(), values.iter().map(as_set_text).collect()));
        }
        let mut seen = std::collections::BTreeSet::new();
        for (key, _) in &grid {
            if !seen.insert(key.clone()) {
                bail!("grid key {key} is given twice (--grid and the sweep file, or twice)");
            }
        }
        let presets = file
            .presets
            .iter()
            .map(|(name, sets)| {
                let sets = sets
                    .iter()
                    .map(|(k, v)| format!("{k}={}", as_set_text(v)))
                    .collect();
                (name.clone(), sets)
            })
            .collect();
        Ok(Self { presets, grid })
    }

    /// Every point: presets (or none) x the cartesian product of the grid, first key slowest.
    pub fn points(&self) -> Vec<(Point, Vec<String>)> {
        let presets: Vec<(Option<String>, Vec<String>)> = if self.presets.is_empty() {
            vec![(None, Vec::new())]
        } else {
            self.presets
                .iter()
                .map(|(n, s)| (Some(n.clone()), s.clone()))
                .collect()
        };
        let mut combos: Vec<Vec<Assignment>> = vec![Vec::new()];
        for (key, values) in &self.grid {
            combos = combos
                .iter()
                .flat_map(|c| {
                    values.iter().map(move |v| {
                        let mut c = c.clone();
                        c.push(Assignment {
                            key: key.clone(),
                            value: v.clone(),
                        });
                        c
                    })
                })
                .collect();
        }
        let mut points = Vec::new();
        for (preset, preset_sets) in &presets {
            for combo in &combos {
                let mut sets = preset_sets.clone();
                sets.extend(combo.iter().map(|a| format!("{}={}", a.key, a.value)));
                points.push((
                    Point {
                        preset: preset.clone(),
                        values: combo.clone(),
                    },
                    sets,
                ));
            }
        }
        points
    }
}

/// One parameter set, loaded and validated.
#[derive(Debug, Clone)]
pub struct ParamSet {
    pub point: Point,
    pub params: Params,
    /// The parameters as canonical JSON (serde order of `Params`, no spaces): what the key
    /// hashes, so two spellings of the same set share rows.
    pub canonical_json: String,
    /// A `--set` or grid value gives `sensor.laser_offset_cm` (it then wins over each
    /// recording's mount, see [`crate::run::mount`]).
    pub laser_offset_set: bool,
}

/// Loads every point on top of `base` (defaults <- `--params` <- `--set`), validated.
pub fn load_sets(base: &ParamSources, space: &Space) -> anyhow::Result<Vec<ParamSet>> {
    space
        .points()
        .into_iter()
        .map(|(point, sets)| {
            let mut sources = base.clone();
            sources.set.extend(sets);
            let params = sources
                .load()
                .with_context(|| format!("parameter set {}", point.label()))?;
            let canonical_json =
                serde_json::to_string(&params).context("serialising a parameter set")?;
            Ok(ParamSet {
                laser_offset_set: sources.sets_key(crate::run::mount::OFFSET_KEY),
                point,
                params,
                canonical_json,
            })
        })
        .collect()
}

/// Everything a run's result depends on; its SHA-256 (of the JSON) is the run's key.
#[derive(Debug, Clone, Serialize)]
pub struct KeyParts<'a> {
    /// Bumped when a result file's meaning changes.
    pub format: u32,
    /// The binary: name, version and the SHA-256 of the executable ([`super::tool_identity`]).
    pub tool: &'a str,
    pub input_sha256: &'a str,
    pub reference_sha256: Option<&'a str>,
    /// The `--map` file's SHA-256, if one is given.
    pub map_sha256: Option<&'a str>,
    /// Canonical parameter JSON.
    pub params: &'a str,
    pub seed: u64,
    pub start_secs: Option<f64>,
    pub end_secs: Option<f64>,
    pub snapshot_every: u64,
    /// `--scan-topic` and `--odom-topic` (ROS 2 bags); left out of the JSON when not given,
    /// so the keys of runs without them are those of before the options.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scan_topic: Option<&'a str>,
    /// See `scan_topic`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub odom_topic: Option<&'a str>,
}

impl KeyParts<'_> {
    /// Hex SHA-256 of the parts' JSON.
    pub fn key(&self) -> anyhow::Result<String> {
        let json = serde_json::to_string(self).context("serialising a run key")?;
        Ok(hex(&Sha256::digest(json.as_bytes())))
    }
}

/// Lower-case hex of bytes.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The runs of shard `shard` among `keys` (indices into `keys`): sorted by key, every
/// `count`-th from `index`.
pub fn shard_indices(keys: &[String], shard: Option<Shard>) -> Vec<usize> {
    let mut order: Vec<usize> = (0..keys.len()).collect();
    let Some(shard) = shard else {
        return order;
    };
    order.sort_by(|&a, &b| keys[a].cmp(&keys[b]));
    let mut mine: Vec<usize> = order
        .into_iter()
        .enumerate()
        .filter(|(rank, _)| rank % shard.count == shard.index)
        .map(|(_, i)| i)
        .collect();
    // Run in plan order (inputs, sets, seeds), whatever the key order.
    mine.sort_unstable();
    mine
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_ranges_and_lists() {
        assert_eq!(parse_seeds("0..4").unwrap(), vec![0, 1, 2, 3]);
        assert_eq!(parse_seeds("0..=2").unwrap(), vec![0, 1, 2]);
        assert_eq!(parse_seeds("0,3,7").unwrap(), vec![0, 3, 7]);
        assert_eq!(parse_seeds("5").unwrap(), vec![5]);
        for bad in ["3..3", "a", "1,1", "-1", ""] {
            assert!(parse_seeds(bad).is_err(), "{bad}");
        }
        assert_eq!(
            seeds_of_value(&serde_json::json!([1, 2])).unwrap(),
            vec![1, 2]
        );
    }

    #[test]
    fn a_sweep_file_with_presets_lists_and_relative_paths() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.json");
        std::fs::write(
            &path,
            r#"{"inputs": ["a.mcap"], "params": "p.json", "seeds": "0..3",
                "set": {"filter.particles": 500},
                "grid": {"sensor.sigma_hit_cm": [10, 20]},
                "presets": {"thin": {"map.erode_cm": 10}, "plain": {}}}"#,
        )
        .unwrap();
        let file = SweepFile::read(&path).unwrap();
        assert_eq!(file.inputs, vec![dir.path().join("a.mcap")]);
        assert_eq!(file.params, Some(dir.path().join("p.json")));
        assert_eq!(
            seeds_of_value(file.seeds.as_ref().unwrap()).unwrap(),
            vec![0, 1, 2]
        );
        let labels: Vec<String> = Space::new(&[], &file)
            .unwrap()
            .points()
            .iter()
            .map(|(p, _)| p.label())
            .collect();
        assert_eq!(
            labels,
            [
                "preset=plain sensor.sigma_hit_cm=10",
                "preset=plain sensor.sigma_hit_cm=20",
                "preset=thin sensor.sigma_hit_cm=10",
                "preset=thin sensor.sigma_hit_cm=20"
            ]
        );
        std::fs::write(&path, r#"{"grids": {}}"#).unwrap();
        let e = SweepFile::read(&path).unwrap_err();
        assert!(format!("{e:#}").contains("s.json:1:"), "{e:#}");
    }

    #[test]
    fn shards_partition_the_runs() {
        let keys: Vec<String> = ["d", "a", "c", "b", "e"].map(String::from).to_vec();
        let s = |i, n| shard_indices(&keys, Some(Shard { index: i, count: n }));
        // Key order: a(1) b(3) c(2) d(0) e(4); shard 0/2 takes a, c, e.
        assert_eq!(s(0, 2), vec![1, 2, 4]);
        assert_eq!(s(1, 2), vec![0, 3]);
        assert_eq!(shard_indices(&keys, None), vec![0, 1, 2, 3, 4]);
        assert!("2/2".parse::<Shard>().is_err());
        assert!("0/0".parse::<Shard>().is_err());
        assert_eq!("1/3".parse::<Shard>(), Ok(Shard { index: 1, count: 3 }));
    }

    #[test]
    fn the_grid_is_a_cartesian_product_checked_against_the_schema() {
        let file = SweepFile {
            presets: BTreeMap::from([
                ("a".to_owned(), BTreeMap::new()),
                (
                    "b".to_owned(),
                    BTreeMap::from([("filter.particles".to_owned(), serde_json::json!(300))]),
                ),
            ]),
            grid: BTreeMap::from([(
                "sensor.z_hit".to_owned(),
                vec![serde_json::json!(1), serde_json::json!(2.5)],
            )]),
            ..SweepFile::default()
        };
        let space = Space::new(&["sensor.sigma_hit_cm=10,20,40".to_owned()], &file).unwrap();
        let sets = load_sets(&ParamSources::default(), &space).unwrap();
        assert_eq!(sets.len(), 2 * 3 * 2);
        assert_eq!(
            sets[3].point.label(),
            "preset=a sensor.sigma_hit_cm=20 sensor.z_hit=2.5"
        );
        assert_eq!(sets[3].params.sensor.sigma_hit_cm, 20.0);
        assert_eq!(sets[7].params.filter.particles, 300);
        let bad = Space::new(
            &["sensor.sigma_hit=10,20".to_owned()],
            &SweepFile::default(),
        );
        let e = load_sets(&ParamSources::default(), &bad.unwrap()).unwrap_err();
        assert!(
            format!("{e:#}").contains("sensor.sigma_hit: unknown"),
            "{e:#}"
        );
        let twice = Space::new(&["sensor.z_hit=1".to_owned()], &file);
        assert!(twice.is_err());
    }
}
