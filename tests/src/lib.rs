//! Shared helpers for the end-to-end tests: where the real data and the checker are, and how
//! a test that needs them behaves when they are missing (fails under `CI=true`, skips with a
//! printed reason elsewhere).

use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace root.
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "false" && v != "0")
}

/// Reports a missing prerequisite: panics under CI, prints a skip reason elsewhere.
pub fn missing(what: &str) {
    assert!(!in_ci(), "required under CI=true but missing: {what}");
    eprintln!("skipping: {what} not found");
}

/// The Wean Hall data directory (`WEAN_DATA_DIR`, default `../shared/data/wean` beside the
/// workspace), if it holds `wean.dat`.
pub fn wean_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("WEAN_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("../shared/data/wean"));
    if dir.join("wean.dat").is_file() {
        Some(dir)
    } else {
        missing(&format!(
            "Wean Hall data in {} (set WEAN_DATA_DIR)",
            dir.display()
        ));
        None
    }
}

/// The CARMEN data directory (`CARMEN_DATA_DIR`, default `../shared/data/carmen` beside the
/// workspace), if it holds the four Radish logs.
pub fn carmen_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("CARMEN_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("../shared/data/carmen"));
    if dir.join("intel-corrected.log.gz").is_file() {
        Some(dir)
    } else {
        missing(&format!(
            "CARMEN data in {} (set CARMEN_DATA_DIR)",
            dir.display()
        ));
        None
    }
}

/// The mcap-check bundle (`MCAP_CHECK`, default `../shared/tools/mcap-check/dist/mcap-check.cjs`),
/// if it and `node` are there.
pub fn mcap_checker() -> Option<PathBuf> {
    let path = std::env::var_os("MCAP_CHECK")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("../shared/tools/mcap-check/dist/mcap-check.cjs"));
    let node = Command::new("node")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if path.is_file() && node {
        Some(path)
    } else {
        missing(&format!("node and mcap-check at {}", path.display()));
        None
    }
}

/// Runs `mcap-check --strict` on `file` with one `--require-topic` per entry
/// (`"/topic:schema"`), and panics with the checker's output when it fails. Does nothing (but
/// say so) where the checker is missing outside CI.
pub fn assert_mcap_check(file: &Path, require_topics: &[&str]) {
    let Some(checker) = mcap_checker() else {
        return;
    };
    let mut cmd = Command::new("node");
    cmd.arg(&checker).arg("--strict");
    for t in require_topics {
        cmd.arg("--require-topic").arg(t);
    }
    let output = cmd.arg(file).output().expect("running node");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(
        output.status.success(),
        "mcap-check failed on {}:\n{text}",
        file.display()
    );
}

/// A directory for outputs the CI script checks again afterwards: `PF_TEST_OUT/<name>` when
/// that is set (kept), else a fresh temporary directory (removed when the guard drops).
pub fn output_dir(name: &str) -> OutputDir {
    match std::env::var_os("PF_TEST_OUT") {
        Some(root) => {
            let dir = PathBuf::from(root).join(name);
            std::fs::create_dir_all(&dir).expect("creating PF_TEST_OUT subdirectory");
            OutputDir {
                path: dir,
                _temp: None,
            }
        }
        None => {
            let temp = tempfile::tempdir().expect("creating a temporary directory");
            OutputDir {
                path: temp.path().to_path_buf(),
                _temp: Some(temp),
            }
        }
    }
}

/// See [`output_dir`].
#[derive(Debug)]
pub struct OutputDir {
    pub path: PathBuf,
    _temp: Option<tempfile::TempDir>,
}

impl OutputDir {
    pub fn join(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }
}
