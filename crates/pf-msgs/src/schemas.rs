//! The JSON Schemas of `schemas/`, embedded at compile time.

macro_rules! schemas {
    ($($name:literal),* $(,)?) => {
        /// Every (schema name, JSON Schema text) pair this toolkit can write.
        pub const ALL: &[(&str, &str)] = &[
            $(($name, include_str!(concat!("../../../schemas/", $name, ".json")))),*
        ];
    };
}

schemas!(
    "foxglove.PoseInFrame",
    "foxglove.LaserScan",
    "foxglove.Grid",
    "foxglove.PointCloud",
    "foxglove.FrameTransforms",
    "robotlog.Odometry",
    "robotlog.Laser",
    "pf.FilterStats",
    "pf.FilterTiming",
    "pf.DiffError",
);

/// The schema text for a name, if it is one of ours.
pub fn by_name(name: &str) -> Option<&'static str> {
    ALL.iter().find(|(n, _)| *n == name).map(|(_, s)| *s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_schema_is_self_contained_json_with_an_object_root() {
        for (name, text) in ALL {
            let v: serde_json::Value = serde_json::from_str(text).expect(name);
            assert_eq!(v["type"], "object", "{name}");
            assert_eq!(v["title"], *name, "{name}");
            assert!(!text.contains("$ref"), "{name} uses $ref");
        }
    }

    #[test]
    fn bytes_fields_are_marked_base64() {
        for name in ["foxglove.Grid", "foxglove.PointCloud"] {
            let v: serde_json::Value = serde_json::from_str(by_name(name).unwrap()).unwrap();
            assert_eq!(
                v["properties"]["data"]["contentEncoding"], "base64",
                "{name}"
            );
        }
    }

    use crate::Message;
    use crate::custom::{DiffError, FilterStats, FilterTiming, RawLaser, RawOdometry};
    use crate::foxglove::{
        FrameTransform, FrameTransforms, Grid, LaserScan, NumericType, PackedElementField,
        PointCloud, Pose, PoseInFrame, Timestamp, Vector2,
    };
    use serde_json::Value;

    /// Checks `value` (a serialised message) against `schema`: the same property names both
    /// ways (the samples fill every optional field), and each value of the schema's type.
    fn conforms(schema: &Value, value: &Value, at: &str) -> Result<(), String> {
        if let Some(choices) = schema["oneOf"].as_array() {
            return if choices.iter().any(|c| c["const"] == *value) {
                Ok(())
            } else {
                Err(format!("{at}: {value} is none of the schema's constants"))
            };
        }
        let ty = schema["type"].as_str().unwrap_or("");
        let ok = match ty {
            "object" => {
                let props = schema["properties"]
                    .as_object()
                    .ok_or(format!("{at}: object without properties"))?;
                let fields = value.as_object().ok_or(format!("{at}: not an object"))?;
                for key in props.keys() {
                    if !fields.contains_key(key) {
                        return Err(format!("{at}.{key}: in the schema, not in the Rust type"));
                    }
                }
                for (key, v) in fields {
                    let sub = props
                        .get(key)
                        .ok_or(format!("{at}.{key}: in the Rust type, not in the schema"))?;
                    conforms(sub, v, &format!("{at}.{key}"))?;
                }
                true
            }
            "array" => {
                let items = value.as_array().ok_or(format!("{at}: not an array"))?;
                for v in items {
                    conforms(&schema["items"], v, &format!("{at}[]"))?;
                }
                !items.is_empty() || at.ends_with("intensities")
            }
            "number" => value.is_number(),
            "integer" => value.is_u64() || value.is_i64(),
            "string" => value.is_string(),
            "boolean" => value.is_boolean(),
            other => return Err(format!("{at}: schema type {other:?} not handled here")),
        };
        if ok {
            Ok(())
        } else {
            Err(format!(
                "{at}: {value} is not a {ty} (or a sample array is empty)"
            ))
        }
    }

    fn check<T: Message + serde::Serialize>(sample: &T) -> Result<(), String> {
        let schema: Value = serde_json::from_str(by_name(T::SCHEMA_NAME).unwrap()).unwrap();
        let value = serde_json::to_value(sample).unwrap();
        conforms(&schema, &value, T::SCHEMA_NAME)
    }

    #[test]
    fn the_schemas_describe_the_rust_types() {
        let t = Timestamp::from_ns(1_500_000_000);
        let pose = Pose::planar(1.0, 2.0, 0.5);
        let field = PackedElementField {
            name: "x".into(),
            offset: 0,
            numeric_type: NumericType::Float32,
        };
        let results = [
            check(&PoseInFrame::planar(1, "map", 1.0, 2.0, 0.5)),
            check(&LaserScan {
                timestamp: t,
                frame_id: "laser".into(),
                pose,
                start_angle: -1.5,
                end_angle: 1.5,
                ranges: vec![1.0, 2.0],
                intensities: Vec::new(),
            }),
            check(&Grid {
                timestamp: t,
                frame_id: "map".into(),
                pose,
                column_count: 2,
                cell_size: Vector2 { x: 0.1, y: 0.1 },
                row_stride: 2,
                cell_stride: 1,
                fields: vec![field.clone()],
                data: vec![0, 100],
            }),
            check(&PointCloud {
                timestamp: t,
                frame_id: "map".into(),
                pose,
                point_stride: 4,
                fields: vec![field],
                data: vec![0; 4],
            }),
            check(&FrameTransforms {
                transforms: vec![FrameTransform::planar(1, "map", "odom", 1.0, 2.0, 0.5)],
            }),
            check(&RawOdometry {
                x_cm: 1.0,
                y_cm: 2.0,
                theta_rad: 0.5,
                ts_s: 1.5,
                line: "O 1 2 0.5 1.5".into(),
            }),
            check(&RawLaser {
                x_cm: 1.0,
                y_cm: 2.0,
                theta_rad: 0.5,
                laser_x_cm: 26.0,
                laser_y_cm: 2.0,
                laser_theta_rad: 0.5,
                ranges_cm: vec![100.0],
                ts_s: 1.5,
                line: "L ...".into(),
            }),
            check(&FilterStats {
                timestamp: t,
                update_index: 3,
                particle_count: 100,
                ess: 50.0,
                ess_fraction: 0.5,
                max_weight: 0.1,
                mean_log_likelihood: -3.0,
                beam_agreement: 0.9,
                resampled: true,
                skipped: false,
                hypotheses: 1,
                sensor_model: "beam".into(),
                w_slow: -2.0,
                w_fast: -1.5,
                injected: 0,
                spawned: 0,
                position_std_m: 0.1,
                heading_std_rad: 0.01,
            }),
            check(&FilterTiming {
                timestamp: t,
                motion_ms: 1.0,
                sensor_ms: 2.0,
                resample_ms: 0.5,
                total_ms: 3.5,
            }),
            check(&DiffError {
                timestamp: t,
                run: "run.mcap".into(),
                translation_error_m: 0.1,
                heading_error_deg: 1.0,
                dt_s: 0.0,
            }),
        ];
        let errors: Vec<String> = results.into_iter().filter_map(Result::err).collect();
        assert!(
            errors.is_empty(),
            "schemas/ and the Rust types differ:\n{}",
            errors.join("\n")
        );
        // Every schema was checked above.
        assert_eq!(ALL.len(), 10);
    }

    #[test]
    fn a_drifted_schema_is_caught() {
        let schema: Value = serde_json::from_str(by_name("pf.DiffError").unwrap()).unwrap();
        let mut value = serde_json::to_value(DiffError {
            timestamp: Timestamp::from_ns(0),
            run: "r".into(),
            translation_error_m: 0.1,
            heading_error_deg: 1.0,
            dt_s: 0.0,
        })
        .unwrap();
        value["extra_m"] = Value::from(1.0);
        let e = conforms(&schema, &value, "pf.DiffError").unwrap_err();
        assert!(
            e.contains("extra_m") && e.contains("not in the schema"),
            "{e}"
        );
        value.as_object_mut().unwrap().remove("extra_m");
        value.as_object_mut().unwrap().remove("dt_s");
        let e = conforms(&schema, &value, "pf.DiffError").unwrap_err();
        assert!(
            e.contains("dt_s") && e.contains("not in the Rust type"),
            "{e}"
        );
    }
}
