//! The Rust version the project states (`rust-version` in `Cargo.toml`, the README) is the
//! one the lock file needs: the highest `rust-version` of every locked crate, read with
//! `cargo metadata`. Issue 16: the README said 1.85 while the locked nalgebra needs 1.87.
//! And the crates' layering (issue 15): no crate depends on one listed below it in
//! ARCHITECTURE.md.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failure is a test failure

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `1.87` or `1.87.0` as (1, 87, 0).
fn version(text: &str) -> (u64, u64, u64) {
    let mut parts = text.split('.').map(|p| p.parse::<u64>().expect(text));
    let major = parts.next().unwrap_or(0);
    let minor = parts.next().unwrap_or(0);
    (major, minor, parts.next().unwrap_or(0))
}

fn metadata() -> Value {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let run = |offline: bool| {
        let mut cmd = Command::new(&cargo);
        cmd.args(["metadata", "--format-version", "1", "--locked"])
            .current_dir(root());
        if offline {
            cmd.arg("--offline");
        }
        cmd.output().expect("running cargo metadata")
    };
    // The test runs after the build, so everything is fetched; online only if that failed.
    let mut output = run(true);
    if !output.status.success() {
        output = run(false);
    }
    assert!(
        output.status.success(),
        "cargo metadata failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).unwrap()
}

#[test]
fn the_stated_rust_version_is_the_one_the_locked_crates_need() {
    let metadata = metadata();
    let packages = metadata["packages"].as_array().unwrap();
    let needed = packages
        .iter()
        .filter(|p| !p["source"].is_null()) // crates from a registry, not ours
        .filter_map(|p| {
            let v = p["rust_version"].as_str()?;
            Some((version(v), format!("{} {}", p["name"], p["version"])))
        })
        .max()
        .expect("some locked crate states a rust-version");
    let ours: Vec<_> = packages
        .iter()
        .filter(|p| p["source"].is_null())
        .map(|p| (p["name"].as_str().unwrap(), p["rust_version"].as_str()))
        .collect();
    for (name, stated) in &ours {
        let stated = stated.unwrap_or_else(|| panic!("{name} states no rust-version"));
        assert_eq!(
            version(stated),
            needed.0,
            "{name} states rust-version {stated}, the lock file needs {:?} ({})",
            needed.0,
            needed.1
        );
    }
    let (major, minor, _) = needed.0;
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let claim = format!("Rust toolchain ({major}.{minor} or newer)");
    assert!(
        readme.contains(&claim),
        "README.md does not say \"{claim}\" (the lock file needs it for {})",
        needed.1
    );
}

/// Issue 15: no crate imports upward. ARCHITECTURE.md's code map lists the crates in layers;
/// every crate's normal dependencies on workspace crates (from `cargo metadata`) are listed
/// above it, and every crate under `crates/` is in the map.
#[test]
fn crates_depend_only_on_crates_above_them_in_the_code_map() {
    let architecture = std::fs::read_to_string(root().join("ARCHITECTURE.md")).unwrap();
    let order: Vec<&str> = architecture
        .lines()
        .filter_map(|l| l.strip_prefix("| `crates/")?.split('`').next())
        .collect();
    let metadata = metadata();
    let packages = metadata["packages"].as_array().unwrap();
    let ours: Vec<&Value> = packages
        .iter()
        .filter(|p| p["source"].is_null() && p["name"] != "pf-tests")
        .collect();
    let names: Vec<&str> = ours.iter().map(|p| p["name"].as_str().unwrap()).collect();
    for name in &names {
        assert!(
            order.contains(name),
            "crates/{name} is not in ARCHITECTURE.md's code map"
        );
    }
    let layer = |name: &str| order.iter().position(|n| *n == name).unwrap();
    for p in &ours {
        let name = p["name"].as_str().unwrap();
        for dep in p["dependencies"].as_array().unwrap() {
            let dep_name = dep["name"].as_str().unwrap();
            if dep["kind"].is_null() && names.contains(&dep_name) {
                assert!(
                    layer(dep_name) < layer(name),
                    "{name} depends on {dep_name}, which ARCHITECTURE.md lists below it"
                );
            }
        }
    }
}
