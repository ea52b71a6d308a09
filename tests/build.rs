//! Sets `cfg(has_wean_data)` when the Wean Hall data is there (`WEAN_DATA_DIR`, default
//! `../shared/data/wean` beside the workspace, holding `wean.dat`). The tests that need it carry
//! `#[cfg_attr(not(has_wean_data), ignore = "...")]`, so without the data `cargo test` counts
//! them as "ignored" in its summary instead of passing them silently. Under `CI=true` missing
//! data fails the build: CI must never pass without the real logs.

use std::path::PathBuf;

fn main() {
    println!("cargo::rustc-check-cfg=cfg(has_wean_data)");
    println!("cargo::rerun-if-env-changed=WEAN_DATA_DIR");
    println!("cargo::rerun-if-env-changed=CI");
    println!("cargo::rerun-if-changed=build.rs");
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let default = manifest.join("../../shared/data/wean");
    let from_env = std::env::var_os("WEAN_DATA_DIR").map(PathBuf::from);
    let dir = from_env.clone().unwrap_or_else(|| default.clone());
    // Watch the data directory, or while the default one is missing its parent
    // (`../shared/data`, a few files), so that adding the data flips the cfg on the next
    // build. Never a parent of `WEAN_DATA_DIR`: cargo scans a watched directory recursively
    // (`/` for `/missing`), and a missing path would rerun this script, and rebuild every
    // test, on every build; `rerun-if-env-changed` covers that variable.
    let parent = default.parent().filter(|_| from_env.is_none());
    if let Some(watched) = [Some(dir.as_path()), parent]
        .into_iter()
        .flatten()
        .find(|d| d.is_dir())
    {
        println!("cargo::rerun-if-changed={}", watched.display());
    }
    if dir.join("wean.dat").is_file() {
        println!("cargo::rustc-cfg=has_wean_data");
        return;
    }
    let ci = std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "false" && v != "0");
    if ci {
        panic!(
            "CI=true but the Wean Hall data is missing: no wean.dat in {} (set WEAN_DATA_DIR). \
             The data-dependent tests would be ignored.",
            dir.display()
        );
    }
    println!(
        "cargo::warning=no Wean Hall data in {} (set WEAN_DATA_DIR): the tests that need it \
         are ignored",
        dir.display()
    );
}
