//! What made a file: sizes and SHA-256 of the sources, written to MCAP metadata.

use crate::error::{Error, Result};
use sha2::{Digest, Sha256};
use std::fs::File;
use std::io::Read;
use std::path::Path;

/// Keys of the `robotlog.source` metadata record.
pub mod keys {
    /// Tool name and version, e.g. `robotlog2mcap 0.1.0`.
    pub const TOOL: &str = "tool";
    pub const LOG_NAME: &str = "log.name";
    /// Size of the log file on disk (compressed size for a `.gz`).
    pub const LOG_BYTES: &str = "log.bytes";
    /// SHA-256 of the log file on disk.
    pub const LOG_SHA256: &str = "log.sha256";
    pub const LOG_GZIP: &str = "log.gzip";
    /// Bytes of log text read (decompressed).
    pub const TEXT_BYTES: &str = "log.text_bytes";
    /// SHA-256 of the text `mcap2robotlog` rebuilds (the kept lines); equals the text's own
    /// hash unless lenient reading skipped lines.
    pub const TEXT_SHA256: &str = "log.text_sha256";
    /// `false` when the last line had no `\n`.
    pub const FINAL_NEWLINE: &str = "log.final_newline";
    pub const RECORDS: &str = "log.records";
    pub const LENIENT: &str = "log.lenient";
    pub const SKIPPED_LINES: &str = "log.skipped_lines";
    /// `carmen` for a CARMEN log (absent for robotlog, the original format).
    pub const FORMAT: &str = "log.format";
    pub const MAP_NAME: &str = "map.name";
    pub const MAP_BYTES: &str = "map.bytes";
    pub const MAP_SHA256: &str = "map.sha256";
}

/// The tool name and version written into every MCAP header and metadata record.
pub fn tool() -> String {
    format!("robotlog2mcap {}", env!("CARGO_PKG_VERSION"))
}

/// Size and SHA-256 of a file as it is on disk.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FileDigest {
    pub bytes: u64,
    pub sha256: String,
}

impl FileDigest {
    pub fn of_file(path: &Path) -> Result<Self> {
        let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
        let mut hasher = Sha256::new();
        let mut buf = vec![0u8; 1 << 16];
        let mut bytes = 0u64;
        loop {
            let n = file.read(&mut buf).map_err(|e| Error::io(path, e))?;
            if n == 0 {
                break;
            }
            hasher.update(&buf[..n]);
            bytes += n as u64;
        }
        Ok(Self {
            bytes,
            sha256: hex(&hasher.finalize()),
        })
    }
}

/// Lower-case hex of a digest.
pub fn hex(digest: &[u8]) -> String {
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// The file name of a path, for metadata (the directory says nothing about the content).
pub fn file_name(path: &Path) -> String {
    path.file_name()
        .unwrap_or(path.as_os_str())
        .to_string_lossy()
        .into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn digests_match_sha256sum() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.txt");
        std::fs::write(&path, b"abc").unwrap();
        let d = FileDigest::of_file(&path).unwrap();
        assert_eq!(d.bytes, 3);
        assert_eq!(
            d.sha256,
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
