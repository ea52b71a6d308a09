//! Sets `cfg(has_wean_data)` when the Wean Hall data is there (`WEAN_DATA_DIR`, default
//! `../shared/data/wean` beside the workspace, holding `wean.dat`), and `cfg(has_carmen_data)`
//! when the CARMEN logs are (`CARMEN_DATA_DIR`, default `../shared/data/carmen`, holding
//! `intel-corrected.log.gz`). The tests that need them carry
//! `#[cfg_attr(not(has_wean_data), ignore = "...")]` (or `has_carmen_data`), so without the
//! data `cargo test` counts them as "ignored" in its summary instead of passing them silently.
//! Under `CI=true` missing data fails the build: CI must never pass without the real logs.

use std::path::PathBuf;

/// One data set the tests may need.
struct DataSet {
    /// The cfg set when it is there.
    cfg: &'static str,
    /// The variable that moves it, and its default folder beside the workspace.
    env: &'static str,
    default_dir: &'static str,
    /// The file whose presence means the data is there.
    marker: &'static str,
    what: &'static str,
}

const DATA: [DataSet; 2] = [
    DataSet {
        cfg: "has_wean_data",
        env: "WEAN_DATA_DIR",
        default_dir: "../../shared/data/wean",
        marker: "wean.dat",
        what: "Wean Hall data",
    },
    DataSet {
        cfg: "has_carmen_data",
        env: "CARMEN_DATA_DIR",
        default_dir: "../../shared/data/carmen",
        marker: "intel-corrected.log.gz",
        what: "CARMEN data",
    },
];

fn main() {
    println!("cargo::rerun-if-env-changed=CI");
    println!("cargo::rerun-if-changed=build.rs");
    let ci = std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "false" && v != "0");
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    for set in &DATA {
        println!("cargo::rustc-check-cfg=cfg({})", set.cfg);
        println!("cargo::rerun-if-env-changed={}", set.env);
        let default = manifest.join(set.default_dir);
        let from_env = std::env::var_os(set.env).map(PathBuf::from);
        let dir = from_env.clone().unwrap_or_else(|| default.clone());
        // Watch the data directory, or while the default one is missing its parent
        // (`../shared/data`, a few files), so that adding the data flips the cfg on the next
        // build. Never a parent of the variable's directory: cargo scans a watched directory
        // recursively (`/` for `/missing`), and a missing path would rerun this script, and
        // rebuild every test, on every build; `rerun-if-env-changed` covers that variable.
        let parent = default.parent().filter(|_| from_env.is_none());
        if let Some(watched) = [Some(dir.as_path()), parent]
            .into_iter()
            .flatten()
            .find(|d| d.is_dir())
        {
            println!("cargo::rerun-if-changed={}", watched.display());
        }
        if dir.join(set.marker).is_file() {
            println!("cargo::rustc-cfg={}", set.cfg);
            continue;
        }
        if ci {
            panic!(
                "CI=true but the {} is missing: no {} in {} (set {}). The data-dependent \
                 tests would be ignored.",
                set.what,
                set.marker,
                dir.display(),
                set.env
            );
        }
        println!(
            "cargo::warning=no {} in {} (set {}): the tests that need it are ignored",
            set.what,
            dir.display(),
            set.env
        );
    }
}
