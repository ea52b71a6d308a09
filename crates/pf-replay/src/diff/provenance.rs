//! What produced a run: the `pf.params` metadata record `pf-replay run` writes (keys
//! `params` = the full parameter set as JSON text, `seed`, `tool`, `input_sha256`), and
//! what differs between the reference's record and a run's.
//!
//! Parameters are compared as flattened dotted keys (`sensor.z_hit`; array elements as
//! `key[i]`), each leaf rendered as compact JSON, so `15` and `15.0` differ only if the
//! writer wrote them differently. The record's other keys (how the run was made:
//! `start_secs`, `odometry_source`, `map_sha256`, ...) are compared too, as `meta.<key>`;
//! file names (`input_file`, `map_file`) are not, since the same bytes may go by two names:
//! `input_sha256` says whether the input differs. A file without the record (ground truth from the
//! simulator, a recording from elsewhere) is reported as such, not as an error.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;
use serde_json::Value;

/// The provenance of one file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Provenance {
    /// Whether the file has a `pf.params` record at all.
    pub present: bool,
    pub seed: Option<String>,
    pub tool: Option<String>,
    pub input_sha256: Option<String>,
    /// Flattened parameters; a `params` value that is not JSON is kept whole under `params`;
    /// the record's other keys as `meta.<key>`.
    pub params: BTreeMap<String, String>,
    /// Problems worth telling the user (unparsable params, several records).
    pub notes: Vec<String>,
}

/// Reads the first `pf.params` record of `path`.
pub fn read(path: &Path) -> anyhow::Result<Provenance> {
    let records: Vec<_> = pf_msgs::read_metadata(path)?
        .into_iter()
        .filter(|(name, _)| name == pf_msgs::topics::META_PARAMS)
        .collect();
    let Some((_, values)) = records.first() else {
        return Ok(Provenance::default());
    };
    let mut p = Provenance {
        present: true,
        seed: values.get("seed").cloned(),
        tool: values.get("tool").cloned(),
        input_sha256: values.get("input_sha256").cloned(),
        ..Provenance::default()
    };
    if records.len() > 1 {
        p.notes.push(format!(
            "{}: {} pf.params records, using the first",
            path.display(),
            records.len()
        ));
    }
    const NOT_COMPARED: [&str; 6] = [
        "params",
        "seed",
        "tool",
        "input_sha256",
        "input_file",
        "map_file",
    ];
    for (key, value) in values {
        if !NOT_COMPARED.contains(&key.as_str()) {
            p.params.insert(format!("meta.{key}"), value.clone());
        }
    }
    if let Some(text) = values.get("params") {
        match serde_json::from_str::<Value>(text) {
            Ok(value) => flatten("", &value, &mut p.params),
            Err(e) => {
                p.notes.push(format!(
                    "{}: pf.params \"params\" is not JSON ({e}); compared as text",
                    path.display()
                ));
                p.params.insert("params".to_owned(), text.clone());
            }
        }
    }
    Ok(p)
}

/// Flattens `value` into dotted keys below `prefix`.
pub fn flatten(prefix: &str, value: &Value, out: &mut BTreeMap<String, String>) {
    let join = |key: &str| {
        if prefix.is_empty() {
            key.to_owned()
        } else {
            format!("{prefix}.{key}")
        }
    };
    match value {
        Value::Object(map) if !map.is_empty() => {
            for (k, v) in map {
                flatten(&join(k), v, out);
            }
        }
        Value::Array(items) if !items.is_empty() => {
            for (i, v) in items.iter().enumerate() {
                flatten(&format!("{prefix}[{i}]"), v, out);
            }
        }
        leaf => {
            out.insert(prefix.to_owned(), leaf.to_string());
        }
    }
}

/// One parameter whose value differs (`None`: the key is missing on that side).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ParamChange {
    pub key: String,
    pub reference: Option<String>,
    pub run: Option<String>,
}

/// How a run's provenance differs from the reference's.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ProvenanceDiff {
    pub reference_has_params: bool,
    pub run_has_params: bool,
    pub reference_seed: Option<String>,
    pub run_seed: Option<String>,
    pub seed_differs: bool,
    /// Parameters that differ (only when both files have a record).
    pub changed: Vec<ParamChange>,
    /// Whether the files replayed different input recordings (`input_sha256`).
    pub input_differs: bool,
    /// Whether different tool versions wrote them.
    pub tool_differs: bool,
}

pub fn compare(reference: &Provenance, run: &Provenance) -> ProvenanceDiff {
    let mut changed = Vec::new();
    if reference.present && run.present {
        let keys: std::collections::BTreeSet<&String> =
            reference.params.keys().chain(run.params.keys()).collect();
        for key in keys {
            let (a, b) = (reference.params.get(key), run.params.get(key));
            if a != b {
                changed.push(ParamChange {
                    key: key.clone(),
                    reference: a.cloned(),
                    run: b.cloned(),
                });
            }
        }
    }
    // Only a difference when both sides state a value: a file without the record has no
    // seed to differ from.
    let differs = |a: &Option<String>, b: &Option<String>| a.is_some() && b.is_some() && a != b;
    ProvenanceDiff {
        reference_has_params: reference.present,
        run_has_params: run.present,
        reference_seed: reference.seed.clone(),
        run_seed: run.seed.clone(),
        seed_differs: differs(&reference.seed, &run.seed),
        changed,
        input_differs: differs(&reference.input_sha256, &run.input_sha256),
        tool_differs: differs(&reference.tool, &run.tool),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_params(json: &str, seed: &str) -> Provenance {
        let mut params = BTreeMap::new();
        flatten("", &serde_json::from_str(json).unwrap(), &mut params);
        Provenance {
            present: true,
            seed: Some(seed.to_owned()),
            params,
            ..Provenance::default()
        }
    }

    #[test]
    fn nested_params_flatten_to_dotted_keys() {
        let p = with_params(
            r#"{"sensor":{"z_hit":15,"name":"a"},"v":[1,2],"e":{}}"#,
            "1",
        );
        let keys: Vec<_> = p.params.keys().map(String::as_str).collect();
        assert_eq!(keys, ["e", "sensor.name", "sensor.z_hit", "v[0]", "v[1]"]);
        assert_eq!(p.params["sensor.name"], "\"a\"");
    }

    #[test]
    fn a_record_is_read_with_its_settings() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        let mut out =
            pf_msgs::McapWriter::create(&path, &pf_msgs::WriterOptions::default()).unwrap();
        let record = [
            ("params", r#"{"filter":{"particles":5}}"#),
            ("seed", "7"),
            ("tool", "pf-replay 0.1.0"),
            ("input_file", "log1.mcap"),
            ("input_sha256", "abc"),
            ("start_secs", "2.5"),
        ];
        let record = record.map(|(k, v)| (k.to_owned(), v.to_owned()));
        out.metadata(pf_msgs::topics::META_PARAMS, BTreeMap::from(record))
            .unwrap();
        out.finish().unwrap();
        let p = read(&path).unwrap();
        assert!(p.present && p.notes.is_empty());
        assert_eq!(p.seed.as_deref(), Some("7"));
        assert_eq!(p.input_sha256.as_deref(), Some("abc"));
        let keys: Vec<_> = p.params.keys().map(String::as_str).collect();
        assert_eq!(keys, ["filter.particles", "meta.start_secs"]);
        let none = read(&path.with_file_name("none.mcap"));
        assert!(none.is_err(), "a missing file is an error, not 'no record'");
    }

    #[test]
    fn changed_keys_and_seed_are_listed() {
        let a = with_params(
            r#"{"sensor":{"z_hit":15,"z_max":1.5},"filter":{"particles":10}}"#,
            "1",
        );
        let b = with_params(r#"{"sensor":{"z_hit":20,"z_max":1.5},"extra":true}"#, "2");
        let d = compare(&a, &b);
        assert!(d.seed_differs);
        let keys: Vec<_> = d.changed.iter().map(|c| c.key.as_str()).collect();
        assert_eq!(keys, ["extra", "filter.particles", "sensor.z_hit"]);
        assert_eq!(d.changed[2].reference.as_deref(), Some("15"));
        assert_eq!(d.changed[2].run.as_deref(), Some("20"));
        let none = compare(&a, &Provenance::default());
        assert!(none.changed.is_empty() && !none.run_has_params);
    }
}
