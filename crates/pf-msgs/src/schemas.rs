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
}
