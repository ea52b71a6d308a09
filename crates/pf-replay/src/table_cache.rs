//! The on-disk cache of range lookup tables, so only the first run on a map pays for the
//! ray casts.
//!
//! Where: `--cache-dir DIR`, else `$PF_CACHE_DIR`, else the platform cache directory
//! (`dirs::cache_dir()`, e.g. `~/.cache`) + `pf-toolkit`. One file per table,
//! `range-table-<key>.bin`, where the key is [`RangeTable::cache_key`] of the map and the
//! table configuration (a different map, resolution or threshold gives another file). A file
//! whose bytes pf-core rejects (stale key, truncated, damaged, older format) is rebuilt and
//! replaced. Files are written to a temporary file in the same directory and renamed, so a
//! concurrent or interrupted run never sees half a table. A cache that cannot be written
//! (read-only directory) is a warning, not an error: the run goes on with the built table.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use pf_core::{OccupancyGrid, RangeTable, RangeTableConfig};

/// Environment variable naming the cache directory (below `--cache-dir`, above the default).
pub const CACHE_DIR_ENV: &str = "PF_CACHE_DIR";

/// The cache directory for an optional `--cache-dir`, or `None` where the platform has none.
pub fn resolve_dir(cli: Option<&Path>) -> Option<PathBuf> {
    if let Some(dir) = cli {
        return Some(dir.to_path_buf());
    }
    if let Some(dir) = std::env::var_os(CACHE_DIR_ENV).filter(|v| !v.is_empty()) {
        return Some(PathBuf::from(dir));
    }
    dirs::cache_dir().map(|d| d.join("pf-toolkit"))
}

/// How the table was obtained.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CacheOutcome {
    /// Read from the cache file.
    Hit,
    /// Not in the cache: built (and stored, unless `stored` is false).
    Built { stored: bool },
    /// The cache file was rejected (`reason`) and the table rebuilt.
    Rebuilt { reason: String, stored: bool },
    /// No cache directory: built, not stored.
    NoCache,
}

impl CacheOutcome {
    /// A short word for summaries: "cached", "built", "rebuilt", "built (no cache)".
    pub fn label(&self) -> &'static str {
        match self {
            Self::Hit => "from cache",
            Self::Built { .. } => "built",
            Self::Rebuilt { .. } => "rebuilt",
            Self::NoCache => "built (no cache)",
        }
    }
}

/// A table and where it came from.
#[derive(Debug)]
pub struct LoadedTable {
    pub table: RangeTable,
    pub outcome: CacheOutcome,
    /// The cache file (whether or not it exists now).
    pub path: Option<PathBuf>,
    /// Time to read or build the table.
    pub elapsed: Duration,
}

/// The cache file of a key.
pub fn file_for(dir: &Path, key: &[u8; 32]) -> PathBuf {
    let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
    dir.join(format!("range-table-{hex}.bin"))
}

/// Reads the table for `grid` and `config` from the cache in `dir`, or builds it (with
/// rayon, on the current pool) and stores it. `warn` receives the non-fatal problems.
pub fn load_or_build(
    grid: &OccupancyGrid,
    config: &RangeTableConfig,
    dir: Option<&Path>,
    warn: &mut dyn FnMut(String),
) -> anyhow::Result<LoadedTable> {
    let start = Instant::now();
    let Some(dir) = dir else {
        let table = RangeTable::build(grid, config);
        return Ok(LoadedTable {
            table,
            outcome: CacheOutcome::NoCache,
            path: None,
            elapsed: start.elapsed(),
        });
    };
    let key = RangeTable::cache_key(grid, config);
    let path = file_for(dir, &key);
    let mut rejected = None;
    match std::fs::read(&path) {
        Ok(bytes) => match RangeTable::from_bytes(&bytes, key) {
            Ok(table) => {
                return Ok(LoadedTable {
                    table,
                    outcome: CacheOutcome::Hit,
                    path: Some(path),
                    elapsed: start.elapsed(),
                });
            }
            Err(e) => {
                warn(format!(
                    "range table cache {} rejected ({e}); rebuilding it",
                    path.display()
                ));
                rejected = Some(e.to_string());
            }
        },
        Err(e)
            if matches!(
                e.kind(),
                std::io::ErrorKind::NotFound | std::io::ErrorKind::NotADirectory
            ) => {}
        Err(e) => warn(format!(
            "cannot read range table cache {}: {e}; rebuilding",
            path.display()
        )),
    }
    let table = RangeTable::build(grid, config);
    let stored = match store(dir, &path, &table.to_bytes()) {
        Ok(()) => true,
        Err(e) => {
            warn(format!("range table not cached: {e:#}"));
            false
        }
    };
    let outcome = match rejected {
        Some(reason) => CacheOutcome::Rebuilt { reason, stored },
        None => CacheOutcome::Built { stored },
    };
    Ok(LoadedTable {
        table,
        outcome,
        path: Some(path),
        elapsed: start.elapsed(),
    })
}

/// Writes `bytes` to `path` through a temporary file in `dir`, renamed into place.
fn store(dir: &Path, path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("creating cache directory {}", dir.display()))?;
    let mut temp = tempfile::Builder::new()
        .prefix(".range-table-")
        .suffix(".tmp")
        .tempfile_in(dir)
        .with_context(|| format!("creating a temporary file in {}", dir.display()))?;
    temp.write_all(bytes)
        .and_then(|()| temp.as_file().sync_all())
        .with_context(|| format!("writing {}", temp.path().display()))?;
    temp.persist(path)
        .map_err(|e| e.error)
        .with_context(|| format!("renaming the table into {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use pf_core::Params;

    fn small_grid() -> OccupancyGrid {
        // A 20 x 10 room: walls around, free inside.
        let (w, h) = (20, 10);
        let mut occ = vec![0.0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                if x == 0 || y == 0 || x == w - 1 || y == h - 1 {
                    occ[y * w + x] = 1.0;
                }
            }
        }
        OccupancyGrid::new(w, h, 10.0, occ).unwrap()
    }

    fn config() -> RangeTableConfig {
        let mut p = Params::default();
        p.map.heading_bins = 36;
        RangeTableConfig::from_params(&p)
    }

    #[test]
    fn miss_then_hit_then_corrupt_file_is_rebuilt() {
        let dir = tempfile::tempdir().unwrap();
        let (grid, cfg) = (small_grid(), config());
        let mut warnings = Vec::new();
        let first =
            load_or_build(&grid, &cfg, Some(dir.path()), &mut |w| warnings.push(w)).unwrap();
        assert_eq!(first.outcome, CacheOutcome::Built { stored: true });
        let path = first.path.clone().unwrap();
        assert!(path.is_file());
        let second =
            load_or_build(&grid, &cfg, Some(dir.path()), &mut |w| warnings.push(w)).unwrap();
        assert_eq!(second.outcome, CacheOutcome::Hit);
        assert_eq!(second.table.to_bytes(), first.table.to_bytes());

        // Cut the file in half: rejected, rebuilt, replaced.
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let third =
            load_or_build(&grid, &cfg, Some(dir.path()), &mut |w| warnings.push(w)).unwrap();
        assert!(matches!(
            third.outcome,
            CacheOutcome::Rebuilt { stored: true, .. }
        ));
        assert_eq!(std::fs::read(&path).unwrap(), bytes);
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        // No temporary files are left behind.
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn a_file_for_another_key_is_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let (grid, cfg) = (small_grid(), config());
        let built = load_or_build(&grid, &cfg, Some(dir.path()), &mut |_| {}).unwrap();
        // Put a table built for another configuration under this key's name.
        let mut other = Params::default();
        other.map.heading_bins = 72;
        let other_table = RangeTable::build(&grid, &RangeTableConfig::from_params(&other));
        std::fs::write(built.path.as_ref().unwrap(), other_table.to_bytes()).unwrap();
        let again = load_or_build(&grid, &cfg, Some(dir.path()), &mut |_| {}).unwrap();
        assert!(matches!(again.outcome, CacheOutcome::Rebuilt { .. }));
    }

    #[test]
    fn an_unwritable_cache_is_only_a_warning() {
        let dir = tempfile::tempdir().unwrap();
        let blocker = dir.path().join("file");
        std::fs::write(&blocker, b"x").unwrap();
        let mut warnings = Vec::new();
        let loaded = load_or_build(
            &small_grid(),
            &config(),
            Some(&blocker.join("sub")),
            &mut |w| warnings.push(w),
        )
        .unwrap();
        assert_eq!(loaded.outcome, CacheOutcome::Built { stored: false });
        assert_eq!(warnings.len(), 1);
    }

    #[test]
    fn the_cli_option_wins_over_the_environment() {
        assert_eq!(
            resolve_dir(Some(Path::new("/x"))),
            Some(PathBuf::from("/x"))
        );
    }
}
