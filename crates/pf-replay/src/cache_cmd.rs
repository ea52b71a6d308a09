//! `pf-replay cache`: list or clear the range-table cache (see [`crate::table_cache`]).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use crate::table_cache;

/// Arguments of `pf-replay cache`.
#[derive(Debug, clap::Args)]
pub struct CacheArgs {
    /// List the cached tables, most recently used first (the default).
    #[arg(long)]
    pub list: bool,
    /// Remove every cached table (they are rebuilt, in a few seconds each, when needed).
    #[arg(long, conflicts_with = "list")]
    pub clear: bool,
    /// The cache directory (default: `$PF_CACHE_DIR`, else the user cache directory +
    /// `pf-toolkit`).
    #[arg(long, value_name = "DIR")]
    pub cache_dir: Option<PathBuf>,
}

fn mb(bytes: u64) -> f64 {
    bytes as f64 / 1e6
}

pub fn execute(args: CacheArgs) -> anyhow::Result<ExitCode> {
    let dir = table_cache::resolve_dir(args.cache_dir.as_deref())
        .context("this platform has no user cache directory: give --cache-dir")?;
    let tables = table_cache::list(&dir)?;
    let total: u64 = tables.iter().map(|t| t.bytes).sum();
    if args.clear {
        for table in &tables {
            std::fs::remove_file(&table.path)
                .with_context(|| format!("removing {}", table.path.display()))?;
        }
        println!(
            "removed {} range tables ({:.1} MB) from {}",
            tables.len(),
            mb(total),
            dir.display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "range-table cache {}: {} tables, {:.1} MB (bound {} MB, set with {}; --clear \
         removes them)",
        dir.display(),
        tables.len(),
        mb(total),
        table_cache::max_bytes() / 1_000_000,
        table_cache::MAX_MB_ENV
    );
    for table in &tables {
        let age_s = table.modified.elapsed().map_or(0, |d| d.as_secs());
        let name = table.path.file_name().unwrap_or_default().to_string_lossy();
        println!(
            "  {:>7.1} MB  used {:>6} min ago  {name}",
            mb(table.bytes),
            age_s / 60
        );
    }
    Ok(ExitCode::SUCCESS)
}
