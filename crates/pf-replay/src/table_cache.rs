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
//!
//! Size bound: a table of the Wean map is 62-65 MB, and each new map or table setting adds
//! one. After storing a table the cache keeps at most `$PF_CACHE_MAX_MB` megabytes (default
//! [`DEFAULT_MAX_MB`]), removing the least recently used tables first (a cache hit refreshes
//! a table's modification time) but never the one just written. `pf-replay cache --list`
//! shows the tables, `--clear` removes them.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use pf_core::{OccupancyGrid, RangeTable, RangeTableConfig};

/// Environment variable naming the cache directory (below `--cache-dir`, above the default).
pub const CACHE_DIR_ENV: &str = "PF_CACHE_DIR";

/// Environment variable bounding the cache's size, in megabytes (10^6 bytes).
pub const MAX_MB_ENV: &str = "PF_CACHE_MAX_MB";
/// Default size bound of the cache, 1 GB: fifteen tables of the Wean map, or three of the
/// Intel Research Lab map built at 5 cm (266 MB each), so that alternating maps does not
/// rebuild every time.
pub const DEFAULT_MAX_MB: u64 = 1000;

/// The size bound in bytes: `$PF_CACHE_MAX_MB` if it is a whole number, else the default.
pub fn max_bytes() -> u64 {
    std::env::var(MAX_MB_ENV)
        .ok()
        .and_then(|v| v.trim().parse::<u64>().ok())
        .unwrap_or(DEFAULT_MAX_MB)
        .saturating_mul(1_000_000)
}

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
    /// No table: the sensor model (the likelihood field) does not read one.
    NotNeeded,
}

impl CacheOutcome {
    /// A short word for summaries: "cached", "built", "rebuilt", "built (no cache)".
    pub fn label(&self) -> &'static str {
        match self {
            Self::Hit => "from cache",
            Self::Built { .. } => "built",
            Self::Rebuilt { .. } => "rebuilt",
            Self::NoCache => "built (no cache)",
            Self::NotNeeded => "not needed",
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
    match read_shared(&path) {
        Ok(bytes) => match RangeTable::from_shared_bytes(bytes, key) {
            Ok(table) => {
                // Least recently used goes first when the cache is over its bound.
                let _ = std::fs::File::options()
                    .write(true)
                    .open(&path)
                    .and_then(|f| f.set_modified(std::time::SystemTime::now()));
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
    let bytes = table.to_bytes();
    let stored = match store(dir, &path, &bytes) {
        Ok(()) => {
            match evict(dir, max_bytes(), &path) {
                Ok(removed) if !removed.is_empty() || bytes.len() as u64 > max_bytes() => warn(
                    eviction_warning(dir, max_bytes(), &removed, bytes.len() as u64),
                ),
                Ok(_) => {}
                Err(e) => warn(format!("range-table cache not trimmed: {e:#}")),
            }
            true
        }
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

/// The bytes of a cache file: memory-mapped, so the table reads its ranges in place from the
/// page cache (`RangeTable::from_shared_bytes`) instead of copying 62 MB into fresh memory
/// per run; read into memory if the file cannot be mapped.
///
/// Measured on robotdata1 (`pf-replay run`, warm cache, Xeon VM): reading the file and
/// decoding it into two new vectors took 0.09-0.2 s of the run, most of it the kernel
/// zeroing and faulting in the new pages (`perf`: `clear_page_erms`).
fn read_shared(path: &Path) -> std::io::Result<pf_core::TableBytes> {
    let file = std::fs::File::open(path)?;
    // SAFETY: a mapping is undefined behaviour only if the file changes under it. This
    // program never writes a cache file in place: tables are written to a temporary file
    // and renamed over the old name (`store`) and evicted by unlinking, and both leave the
    // mapped file unchanged. Another program truncating the file by hand could still end
    // the run with SIGBUS; it cannot make it read wrong ranges unnoticed, since the
    // checksum is checked on the mapped bytes before use.
    #[allow(unsafe_code)]
    let mapped = unsafe { memmap2::Mmap::map(&file) };
    match mapped {
        Ok(map) => Ok(std::sync::Arc::new(map)),
        Err(_) => Ok(std::sync::Arc::new(std::fs::read(path)?)),
    }
}

/// One table file of the cache.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CachedTable {
    pub path: PathBuf,
    pub bytes: u64,
    /// Last written or used.
    pub modified: std::time::SystemTime,
}

/// The tables in `dir` (files `range-table-*.bin`), most recently used first; an empty list
/// when the directory does not exist.
pub fn list(dir: &Path) -> anyhow::Result<Vec<CachedTable>> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| format!("listing {}", dir.display())),
    };
    let mut tables = Vec::new();
    for entry in entries {
        let entry = entry.with_context(|| format!("listing {}", dir.display()))?;
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if !(name.starts_with("range-table-") && name.ends_with(".bin")) {
            continue;
        }
        let meta = entry
            .metadata()
            .with_context(|| format!("reading {}", entry.path().display()))?;
        tables.push(CachedTable {
            path: entry.path(),
            bytes: meta.len(),
            modified: meta.modified().unwrap_or(std::time::UNIX_EPOCH),
        });
    }
    tables.sort_by(|a, b| b.modified.cmp(&a.modified).then(a.path.cmp(&b.path)));
    Ok(tables)
}

/// What [`evict`] did, and when the table just stored (`new_bytes`) is alone over the bound,
/// that the next table stored removes it in turn (a 0.05 m map of a CARMEN log's building
/// makes a 266 MB table: alternating it with any other map rebuilt both every time).
fn eviction_warning(dir: &Path, max_bytes: u64, removed: &[CachedTable], new_bytes: u64) -> String {
    let mut warning = format!(
        "range-table cache {} over {} MB ({MAX_MB_ENV})",
        dir.display(),
        max_bytes / 1_000_000
    );
    if !removed.is_empty() {
        warning.push_str(&format!(
            ": removed the {} least recently used tables ({:.0} MB)",
            removed.len(),
            removed.iter().map(|t| t.bytes).sum::<u64>() as f64 / 1e6
        ));
    }
    if new_bytes > max_bytes {
        warning.push_str(&format!(
            "; the new table alone is {:.0} MB, so the next one stored removes it: set \
             {MAX_MB_ENV} to at least {} plus the tables of the other maps you use",
            new_bytes as f64 / 1e6,
            new_bytes.div_ceil(1_000_000)
        ));
    }
    warning
}

/// Removes the least recently used tables of `dir` until the rest fit in `max_bytes`, never
/// `keep`; returns what it removed.
pub fn evict(dir: &Path, max_bytes: u64, keep: &Path) -> anyhow::Result<Vec<CachedTable>> {
    let tables = list(dir)?;
    let mut total: u64 = tables.iter().map(|t| t.bytes).sum();
    let mut removed = Vec::new();
    for table in tables.into_iter().rev() {
        if total <= max_bytes {
            break;
        }
        if table.path == keep {
            continue;
        }
        std::fs::remove_file(&table.path)
            .with_context(|| format!("removing {}", table.path.display()))?;
        total -= table.bytes;
        removed.push(table);
    }
    Ok(removed)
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
        assert!(
            second.table.is_shared(),
            "read in place from the mapped file"
        );
        assert_eq!(second.table.to_bytes(), first.table.to_bytes());
        // The mapping ends before the file is cut below (as it would in another process).
        drop(second);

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
    fn the_cache_keeps_the_most_recently_used_tables_within_its_bound() {
        let dir = tempfile::tempdir().unwrap();
        let epoch = std::time::UNIX_EPOCH;
        let mut paths = Vec::new();
        for (i, name) in ["a", "b", "c"].iter().enumerate() {
            let path = dir.path().join(format!("range-table-{name}.bin"));
            std::fs::write(&path, vec![0u8; 100]).unwrap();
            let when = epoch + Duration::from_secs(1000 + i as u64);
            std::fs::File::options()
                .write(true)
                .open(&path)
                .unwrap()
                .set_modified(when)
                .unwrap();
            paths.push(path);
        }
        std::fs::write(dir.path().join("other.txt"), b"not a table").unwrap();
        let listed = list(dir.path()).unwrap();
        let names: Vec<_> = listed.iter().map(|t| t.path.clone()).collect();
        assert_eq!(
            names,
            [paths[2].clone(), paths[1].clone(), paths[0].clone()]
        );
        // 300 bytes, bound 150: the oldest two go, unless one of them is the table to keep.
        let removed = evict(dir.path(), 150, &paths[0]).unwrap();
        let removed: Vec<_> = removed.into_iter().map(|t| t.path).collect();
        assert_eq!(removed, [paths[1].clone(), paths[2].clone()]);
        assert_eq!(list(dir.path()).unwrap().len(), 1);
        assert!(paths[0].is_file());
        assert!(list(&dir.path().join("missing")).unwrap().is_empty());
    }

    #[test]
    fn a_table_larger_than_the_bound_is_named_in_the_warning() {
        let removed = [CachedTable {
            path: PathBuf::from("range-table-a.bin"),
            bytes: 62_000_000,
            modified: std::time::SystemTime::UNIX_EPOCH,
        }];
        let dir = Path::new("cache");
        let w = eviction_warning(dir, 260_000_000, &removed, 100_000_000);
        assert!(
            w.contains("removed the 1 least recently used tables (62 MB)"),
            "{w}"
        );
        assert!(!w.contains("alone"), "{w}");
        let w = eviction_warning(dir, 260_000_000, &removed, 266_200_000);
        assert!(
            w.contains("the new table alone is 266 MB")
                && w.contains("PF_CACHE_MAX_MB to at least 267"),
            "{w}"
        );
        // Alone over the bound with nothing else to remove: still said.
        let w = eviction_warning(dir, 260_000_000, &[], 266_200_000);
        assert!(
            !w.contains("removed") && w.contains("alone is 266 MB"),
            "{w}"
        );
    }

    #[test]
    fn the_cli_option_wins_over_the_environment() {
        assert_eq!(
            resolve_dir(Some(Path::new("/x"))),
            Some(PathBuf::from("/x"))
        );
    }
}
