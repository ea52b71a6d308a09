//! The effective parameters of a run: the code's defaults, then a `--params` JSON file, then
//! each `--set dotted.key=value` in order, then [`pf_core::Params::validate`].
//!
//! The file may give any subset of keys. Every key of the file and of `--set` is checked
//! against the defaults before anything is deserialised, so a misspelt key or a value of the
//! wrong type is reported with its dotted name (`sensor.sigma_hit`: unknown key) instead of a
//! bare serde message. Range checks are pf-core's (`Params::validate`), also naming the key.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use pf_core::Params;
use serde::Deserialize;
use serde_json::{Map, Value};

/// Where the parameters come from (shared by `run`, `params` and `bench`).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ParamSources {
    /// JSON parameter file (any subset of the keys of `pf-replay params`); its values replace
    /// the defaults. Unknown keys and values of the wrong type are errors naming the key.
    #[arg(long, value_name = "PARAMS.json")]
    pub params: Option<PathBuf>,
    /// Override one parameter by its dotted key, e.g. `--set sensor.z_hit=20` or
    /// `--set filter.kld.max_particles=5000`; repeatable, applied after `--params` in order.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

impl ParamSources {
    /// Defaults <- file <- overrides, validated.
    pub fn load(&self) -> anyhow::Result<Params> {
        let mut tree = defaults_tree()?;
        if let Some(path) = &self.params {
            merge_file(&mut tree, path)?;
            // A string of the right type can still be no variant (`"model": "beams"`); serde's
            // message names only the variant, so say where it came from.
            deserialises(&tree).with_context(|| format!("parameter file {}", path.display()))?;
        }
        for assignment in &self.set {
            apply_set(&mut tree, assignment)?;
            deserialises(&tree).with_context(|| format!("--set {assignment}"))?;
        }
        let params: Params = serde_json::from_value(tree)
            .context("the merged parameters do not form a valid parameter set")?;
        params.validate()?;
        Ok(params)
    }

    /// Whether a `--set` assigns the dotted `key` (e.g. `sensor.laser_offset_cm`).
    pub fn sets_key(&self, key: &str) -> bool {
        self.set
            .iter()
            .any(|a| a.split_once('=').is_some_and(|(k, _)| k.trim() == key))
    }
}

/// Whether `tree` deserialises as parameters (serde's error otherwise).
fn deserialises(tree: &Value) -> serde_json::Result<()> {
    Params::deserialize(tree).map(|_| ())
}

/// The defaults as a JSON tree: the reference for which keys exist and what type each has.
fn defaults_tree() -> anyhow::Result<Value> {
    serde_json::to_value(Params::default()).context("serialising the default parameters")
}

fn merge_file(tree: &mut Value, path: &Path) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading parameter file {}", path.display()))?;
    let file: Value = serde_json::from_str(&text)
        .with_context(|| format!("{}: not valid JSON", path.display()))?;
    merge(tree, &file, "").with_context(|| format!("parameter file {}", path.display()))
}

/// Copies every leaf of `from` into `into`, where the key exists and the type fits.
fn merge(into: &mut Value, from: &Value, prefix: &str) -> anyhow::Result<()> {
    let (Value::Object(into), Value::Object(from)) = (&mut *into, from) else {
        let what = if prefix.is_empty() {
            "the file"
        } else {
            prefix
        };
        bail!("{what}: expected a JSON object of parameters");
    };
    for (key, value) in from {
        let dotted = join(prefix, key);
        let Some(slot) = into.get_mut(key) else {
            bail!("{}", unknown_key(&dotted, into));
        };
        if slot.is_object() {
            merge(slot, value, &dotted)?;
        } else {
            *slot = typed_like(slot, value, &dotted)?;
        }
    }
    Ok(())
}

/// Applies one `KEY=VALUE`. The value is read as the type the key has in the defaults.
fn apply_set(tree: &mut Value, assignment: &str) -> anyhow::Result<()> {
    let Some((key, raw)) = assignment.split_once('=') else {
        bail!("--set {assignment:?}: expected KEY=VALUE, e.g. sensor.z_hit=20");
    };
    let key = key.trim();
    let mut slot = &mut *tree;
    let mut walked = String::new();
    for part in key.split('.') {
        let Value::Object(map) = slot else {
            bail!("--set {key}: {walked} is a value, not a group");
        };
        walked = join(&walked, part);
        let message = unknown_key(&walked, map);
        slot = map
            .get_mut(part)
            .ok_or_else(|| anyhow::anyhow!("--set {message}"))?;
    }
    if slot.is_object() {
        bail!("--set {key}: is a group of parameters; set one of its keys, e.g. {key}.<name>");
    }
    let raw = raw.trim();
    // Numbers and booleans parse as JSON; anything else is taken as a string.
    let value = serde_json::from_str::<Value>(raw).unwrap_or_else(|_| Value::String(raw.into()));
    *slot = typed_like(slot, &value, key).map_err(|e| anyhow::anyhow!("--set {e}"))?;
    Ok(())
}

/// `value` if it has the type of `reference` (an integer default takes only non-negative
/// integers, a float default any finite number), else an error naming `key`.
fn typed_like(reference: &Value, value: &Value, key: &str) -> anyhow::Result<Value> {
    let ok = match reference {
        Value::Number(n) if n.is_u64() => value.is_u64(),
        Value::Number(n) if n.is_i64() => value.is_i64(),
        Value::Number(_) => value.is_number(),
        Value::Bool(_) => value.is_boolean(),
        Value::String(_) => value.is_string(),
        Value::Null => true,
        _ => false,
    };
    if ok {
        return Ok(value.clone());
    }
    let expected = match reference {
        Value::Number(n) if n.is_u64() => "a non-negative integer",
        Value::Number(n) if n.is_i64() => "an integer",
        Value::Number(_) => "a number",
        Value::Bool(_) => "true or false",
        Value::String(_) => "a string",
        _ => "a value of another kind",
    };
    bail!("{key}: expected {expected}, got {value}")
}

fn unknown_key(dotted: &str, siblings: &Map<String, Value>) -> String {
    let known: Vec<&str> = siblings.keys().map(String::as_str).collect();
    format!(
        "{dotted}: unknown parameter key (known here: {})",
        known.join(", ")
    )
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_owned()
    } else {
        format!("{prefix}.{key}")
    }
}

/// The parameters as pretty JSON, the format of `data/params.default.json`.
pub fn to_pretty_json(params: &Params) -> anyhow::Result<String> {
    let mut text = serde_json::to_string_pretty(params).context("serialising parameters")?;
    text.push('\n');
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sources(file: Option<&Path>, set: &[&str]) -> ParamSources {
        ParamSources {
            params: file.map(Path::to_path_buf),
            set: set.iter().map(|s| (*s).to_owned()).collect(),
        }
    }

    #[test]
    fn the_shipped_default_file_equals_the_code_defaults() {
        let shipped = include_str!("../../../data/params.default.json");
        assert_eq!(
            shipped,
            to_pretty_json(&Params::default()).unwrap(),
            "data/params.default.json drifted from pf_core::Params::default(); regenerate it \
             with `cargo run -p pf-replay -- params > data/params.default.json`"
        );
    }

    #[test]
    fn file_then_set_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.json");
        std::fs::write(&path, r#"{"sensor": {"z_hit": 20, "sigma_hit_cm": 50.5}}"#).unwrap();
        let p = sources(
            Some(&path),
            &["sensor.z_hit=30", "filter.particles=500", "sensor.z_hit=31"],
        )
        .load()
        .unwrap();
        assert_eq!(p.sensor.z_hit, 31.0);
        assert_eq!(p.sensor.sigma_hit_cm, 50.5);
        assert_eq!(p.filter.particles, 500);
        assert_eq!(p.motion, Params::default().motion);
    }

    #[test]
    fn unknown_keys_are_named() {
        let e = sources(None, &["sensor.sigma_hit=3"]).load().unwrap_err();
        assert!(
            format!("{e:#}").contains("sensor.sigma_hit: unknown"),
            "{e:#}"
        );
        let e = sources(None, &["sensr.z_hit=3"]).load().unwrap_err();
        assert!(format!("{e:#}").contains("sensr: unknown"), "{e:#}");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.json");
        std::fs::write(&path, r#"{"motion": {"alpha5": 1}}"#).unwrap();
        let e = sources(Some(&path), &[]).load().unwrap_err();
        assert!(format!("{e:#}").contains("motion.alpha5: unknown"), "{e:#}");
        assert!(format!("{e:#}").contains("p.json"), "{e:#}");
    }

    #[test]
    fn bad_values_are_named() {
        for (set, key) in [
            ("filter.particles=abc", "filter.particles"),
            ("filter.particles=1.5", "filter.particles"),
            ("filter.particles=-3", "filter.particles"),
            ("sensor.z_hit=lots", "sensor.z_hit"),
            ("sensor.sigma_hit_cm=-1", "sensor.sigma_hit_cm"),
            ("sensor=3", "sensor"),
            ("sensor.z_hit", "sensor.z_hit"),
            // A string, but no model: serde alone named only the variant.
            ("sensor.model=beams", "sensor.model"),
        ] {
            let e = sources(None, &[set]).load().unwrap_err();
            assert!(format!("{e:#}").contains(key), "{set}: {e:#}");
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.json");
        std::fs::write(&path, r#"{"filter": {"particles": "many"}}"#).unwrap();
        let e = sources(Some(&path), &[]).load().unwrap_err();
        assert!(format!("{e:#}").contains("filter.particles"), "{e:#}");
        std::fs::write(&path, r#"{"sensor": {"model": "field"}}"#).unwrap();
        let e = format!("{:#}", sources(Some(&path), &[]).load().unwrap_err());
        assert!(e.contains("p.json") && e.contains("field"), "{e}");
        std::fs::write(&path, "{").unwrap();
        assert!(sources(Some(&path), &[]).load().is_err());
    }
}
