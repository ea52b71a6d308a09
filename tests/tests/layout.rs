//! The shipped viewer layouts (`data/layout.json` for a replay of a Wean log,
//! `data/layout.demo.json` for the demo's, `data/layout.converted.json` for a converted Wean
//! recording) against the keys Lichtblick and
//! Foxglove really read (found with `../shared/tools/viewer-check`), and against the channels
//! and transforms our outputs have: the shipped demo run is converted and replayed here, so
//! the test needs no outside data.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failure is a test failure

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use pf_msgs::foxglove::FrameTransforms;
use pf_msgs::{MessageReader, frames, topics};
use serde_json::Value;

use crate::support;

/// This checkout's root (from this file's own build, so never another checkout's).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn layout(name: &str) -> Value {
    let path = root().join("data").join(name);
    let text = std::fs::read_to_string(&path).unwrap();
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The panels of a layout: (id, config).
fn panels(layout: &Value) -> Vec<(&str, &Value)> {
    let configs = layout["configById"].as_object().expect("configById");
    configs.iter().map(|(id, c)| (id.as_str(), c)).collect()
}

/// What a recording has: its topics and the frame edges of every transform message
/// (`/tf` messages listed one by one, to check that each holds the whole chain).
struct Recording {
    topics: BTreeSet<String>,
    edges: BTreeSet<(String, String)>,
    tf_messages: Vec<Vec<(String, String)>>,
}

fn read(path: &Path) -> Recording {
    let mut rec = Recording {
        topics: BTreeSet::new(),
        edges: BTreeSet::new(),
        tf_messages: Vec::new(),
    };
    for message in MessageReader::open(path).unwrap() {
        let message = message.unwrap();
        rec.topics.insert(message.topic().to_owned());
        if [topics::TF, topics::TF_STATIC].contains(&message.topic()) {
            let tf: FrameTransforms = message.decode().unwrap();
            let pairs: Vec<_> = tf
                .transforms
                .iter()
                .map(|t| (t.parent_frame_id.clone(), t.child_frame_id.clone()))
                .collect();
            rec.edges.extend(pairs.iter().cloned());
            if message.topic() == topics::TF {
                rec.tf_messages.push(pairs);
            }
        }
    }
    rec
}

/// Frames reachable from `root` through the recording's transforms (either direction).
fn connected(rec: &Recording, root: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::from([root.to_owned()]);
    loop {
        let before = seen.len();
        for (a, b) in &rec.edges {
            if seen.contains(a) || seen.contains(b) {
                seen.insert(a.clone());
                seen.insert(b.clone());
            }
        }
        if seen.len() == before {
            return seen;
        }
    }
}

/// The demo run converted (`robotlog2mcap`) and its first 10 s replayed (`pf-replay run`).
fn demo_outputs(dir: &Path) -> (PathBuf, PathBuf) {
    let demo = root().join("data/demo");
    let converted = dir.join("demo.mcap");
    robotlog2mcap::convert(&robotlog2mcap::ConvertOptions {
        log: demo.join("demo.log"),
        map: Some(demo.join("demo_map.dat")),
        output: converted.clone(),
        lenient: false,
        compression: pf_msgs::Compression::Zstd,
        progress: false,
    })
    .unwrap();
    let replayed = dir.join("demo.pf.mcap");
    support::run_replay(&converted, &replayed, &["--end", "10"]).unwrap();
    (converted, replayed)
}

/// The known (not -1) part of a layout's map, metres: (x range, y range). Measured from the
/// files: `wean.dat` x 30.6-71.0, y 0-75.8; `data/demo/demo_map.dat` x 1.0-38.9, y 1.0-23.9.
fn known_part(layout: &str) -> ((f64, f64), (f64, f64)) {
    if layout.contains("demo") {
        ((1.0, 38.9), (1.0, 23.9))
    } else {
        ((30.6, 71.0), (0.0, 75.8))
    }
}

/// Checks one layout's keys against what the viewer reads and what `rec` holds.
fn check_layout(name: &str, rec: &Recording) {
    let layout = layout(name);
    let panels = panels(&layout);
    assert!(!panels.is_empty(), "{name}: no panels");
    let mut scene_panels = 0;
    for (id, config) in &panels {
        // The viewer shows the panel type ("Plot") unless one of these is set.
        for key in ["lichtblickPanelTitle", "foxglovePanelTitle"] {
            let title = config[key].as_str().unwrap_or_default();
            assert!(!title.is_empty(), "{name} {id}: no {key}");
        }
        if id.starts_with("3D!") {
            scene_panels += 1;
            check_scene(name, id, config, rec, known_part(name));
        }
        if let Some(paths) = config["paths"].as_array() {
            for path in paths {
                let value = path["value"].as_str().unwrap();
                let topic = value.split('.').next().unwrap();
                assert!(
                    rec.topics.contains(topic),
                    "{name} {id}: plots {value} but the output has no {topic}"
                );
            }
        }
    }
    assert!(scene_panels > 0, "{name}: no 3D panel");
}

fn check_scene(
    name: &str,
    id: &str,
    config: &Value,
    rec: &Recording,
    ((x_min, x_max), (y_min, y_max)): ((f64, f64), (f64, f64)),
) {
    let camera = &config["cameraState"];
    // The 3D panel ignores `target`; the view is centred on `targetOffset`, which must be on
    // the map's known part (not the empty corner at the origin).
    let offset: Vec<f64> = camera["targetOffset"]
        .as_array()
        .expect("cameraState.targetOffset")
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(offset.len(), 3, "{name} {id}: targetOffset");
    let follows = config["followMode"].as_str().unwrap_or("follow-none") != "follow-none";
    if follows {
        // The camera follows the display frame (a converted recording's robot, wherever its
        // map lies); the offset is from that frame, so the robot sits in the middle.
        assert_eq!(
            offset, [0.0; 3],
            "{name} {id}: targetOffset off the followed frame"
        );
    } else {
        assert!(
            (x_min..=x_max).contains(&offset[0]) && (y_min..=y_max).contains(&offset[1]),
            "{name} {id}: targetOffset {offset:?} is not on the map's known part"
        );
    }
    assert_eq!(
        config["scene"]["transforms"]["enablePreloading"],
        Value::Bool(true),
        "{name} {id}: transform preloading off (the viewer raises an alert)"
    );
    // Regression: the viewer draws a line from every frame to its parent (yellow by
    // default). base_link -> odom then ran from the robot to the odometry's origin, in a
    // converted recording the map's corner: a long straight line across the view.
    assert_eq!(
        config["scene"]["transforms"]["lineWidth"].as_f64(),
        Some(0.0),
        "{name} {id}: frame-to-parent lines on"
    );
    let display_frame = config["followTf"].as_str().expect("followTf");
    let reachable = connected(rec, display_frame);
    for frame in [frames::MAP, frames::ODOM, frames::BASE_LINK, frames::LASER] {
        assert!(
            reachable.contains(frame),
            "{name} {id}: frame {frame} is not connected to the display frame {display_frame}"
        );
    }
    let mut flat_colours = BTreeMap::new();
    let topics = config["topics"].as_object().expect("topics");
    for (topic, settings) in topics {
        if settings["visible"] != Value::Bool(true) {
            continue;
        }
        assert!(
            rec.topics.contains(topic),
            "{name} {id}: shows {topic}, which the output does not have"
        );
        if settings["colorMode"] == "flat" {
            // Without a colorField the viewer replaces the flat colour by a colour map.
            assert!(
                settings["colorField"]
                    .as_str()
                    .is_some_and(|f| !f.is_empty()),
                "{name} {id}: {topic} is flat without colorField"
            );
            let colour = settings["flatColor"].as_str().expect("flatColor");
            assert!(
                colour.len() == 9 && colour.ends_with("ff"),
                "{name} {id}: {topic} colour {colour} is not opaque #rrggbbff"
            );
            let previous = flat_colours.insert(colour.to_owned(), topic.clone());
            assert!(
                previous.is_none(),
                "{name} {id}: {topic} and {previous:?} share the colour {colour}"
            );
        }
    }
    assert!(
        !flat_colours.is_empty(),
        "{name} {id}: no scan with a flat colour"
    );
}

#[test]
fn the_layouts_use_the_keys_the_viewer_reads_and_the_channels_we_write() {
    let dir = tempfile::tempdir().unwrap();
    let (converted, replayed) = demo_outputs(dir.path());
    let (converted, replayed) = (read(&converted), read(&replayed));
    check_layout("layout.json", &replayed);
    check_layout("layout.demo.json", &replayed);
    check_layout("layout.follow.json", &replayed);
    check_layout("layout.converted.json", &converted);
}

/// The follow layout (for replays on maps anywhere: CARMEN logs, ROS maps) is the shipped
/// one with the camera on the estimated robot and the map coloured by its `occupancy`
/// field, which every `/map` we write has (a run on a ROS map writes only that one).
#[test]
fn the_follow_layout_differs_from_the_shipped_one_in_the_camera_and_map_colour_only() {
    let (mut shipped, mut follow) = (layout("layout.json"), layout("layout.follow.json"));
    assert_eq!(
        follow["configById"]["3D!pfscene"]["topics"]["/map"]["colorField"],
        "occupancy"
    );
    for l in [&mut shipped, &mut follow] {
        let scene = &mut l["configById"]["3D!pfscene"];
        assert!(scene.is_object(), "no 3D!pfscene");
        for key in [
            "followTf",
            "followMode",
            "lichtblickPanelTitle",
            "foxglovePanelTitle",
        ] {
            scene[key] = Value::Null;
        }
        scene["cameraState"]["targetOffset"] = Value::Null;
        scene["topics"]["/map"] = Value::Null;
    }
    assert_eq!(shipped, follow);
}

/// The demo's layout is the shipped one with the camera on the demo map.
#[test]
fn the_demo_layout_differs_from_the_shipped_one_only_in_the_camera() {
    let (mut shipped, mut demo) = (layout("layout.json"), layout("layout.demo.json"));
    for l in [&mut shipped, &mut demo] {
        let camera = &mut l["configById"]["3D!pfscene"]["cameraState"];
        assert!(camera.is_object(), "no 3D!pfscene camera");
        camera["targetOffset"] = Value::Null;
        camera["distance"] = Value::Null;
    }
    assert_eq!(shipped, demo);
}

/// After a seek the viewer (without preloading) keeps only the latest `/tf` message, so every
/// one must hold the whole moving chain; the mount is static.
#[test]
fn every_replay_tf_message_holds_the_whole_chain() {
    let dir = tempfile::tempdir().unwrap();
    let (converted, replayed) = demo_outputs(dir.path());
    let pair = |a: &str, b: &str| (a.to_owned(), b.to_owned());
    let replay = read(&replayed);
    assert!(!replay.tf_messages.is_empty());
    for tf in &replay.tf_messages {
        assert_eq!(
            tf,
            &[pair("map", "odom"), pair("odom", "base_link")],
            "a /tf message of the replay"
        );
    }
    assert!(replay.edges.contains(&pair("base_link", "laser")));
    assert!(replay.topics.contains(topics::TF_STATIC));
    let input = read(&converted);
    for tf in &input.tf_messages {
        assert_eq!(
            tf,
            &[pair("odom", "base_link")],
            "a /tf message of the input"
        );
    }
    assert!(input.edges.contains(&pair("map", "odom")));
    assert!(input.edges.contains(&pair("base_link", "laser")));
}
