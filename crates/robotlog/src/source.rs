//! Opening an input file: plain text or gzip (by extension or by magic bytes), with a shared
//! counter of the bytes read from disk for progress bars.

use crate::error::{Error, Result};
use flate2::read::MultiGzDecoder;
use std::fs::File;
use std::io::{self, BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];
const BUFFER_BYTES: usize = 256 * 1024;

/// Counts bytes read from the underlying file (compressed bytes for a `.gz`), shareable with
/// a progress bar on another thread.
#[derive(Clone, Debug, Default)]
pub struct ByteCounter(Arc<AtomicU64>);

impl ByteCounter {
    /// Bytes read so far.
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// An opened input: a buffered reader of the decompressed text and facts about the file.
pub struct Source {
    pub path: PathBuf,
    pub reader: Box<dyn BufRead + Send>,
    /// Whether the file is gzip-compressed.
    pub gzip: bool,
    /// Size of the file on disk (compressed size for gzip).
    pub file_bytes: u64,
    /// Bytes read from disk so far.
    pub counter: ByteCounter,
}

impl std::fmt::Debug for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Source")
            .field("path", &self.path)
            .field("gzip", &self.gzip)
            .field("file_bytes", &self.file_bytes)
            .finish_non_exhaustive()
    }
}

impl Source {
    /// Opens `path`, decompressing transparently when its name ends in `.gz` or it starts with
    /// the gzip magic bytes.
    pub fn open(path: &Path) -> Result<Self> {
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        let file_bytes = file.metadata().map_err(|e| Error::io(path, e))?.len();
        let counter = ByteCounter::default();
        let mut raw = BufReader::with_capacity(
            BUFFER_BYTES,
            Counting {
                inner: file,
                counter: counter.clone(),
            },
        );
        let magic = raw.fill_buf().map_err(|e| Error::io(path, e))?;
        let by_name = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("gz"));
        let gzip = by_name || magic.starts_with(&GZIP_MAGIC);
        let reader: Box<dyn BufRead + Send> = if gzip {
            Box::new(BufReader::with_capacity(
                BUFFER_BYTES,
                MultiGzDecoder::new(raw),
            ))
        } else {
            Box::new(raw)
        };
        Ok(Self {
            path: path.to_owned(),
            reader,
            gzip,
            file_bytes,
            counter,
        })
    }
}

struct Counting<R> {
    inner: R,
    counter: ByteCounter,
}

impl<R: Read> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.counter.0.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use flate2::{Compression, write::GzEncoder};
    use std::io::Write;

    fn read_all(path: &Path) -> (Vec<u8>, bool) {
        let mut s = Source::open(path).unwrap();
        let mut out = Vec::new();
        s.reader.read_to_end(&mut out).unwrap();
        assert_eq!(s.counter.get(), s.file_bytes);
        (out, s.gzip)
    }

    #[test]
    fn gzip_is_detected_by_magic_even_without_the_extension() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.txt");
        let mut gz = GzEncoder::new(Vec::new(), Compression::fast());
        gz.write_all(b"O 1 2 3 4\n").unwrap();
        std::fs::write(&path, gz.finish().unwrap()).unwrap();
        assert_eq!(read_all(&path), (b"O 1 2 3 4\n".to_vec(), true));
    }

    #[test]
    fn plain_text_passes_through() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.log");
        std::fs::write(&path, b"O 1 2 3 4\n").unwrap();
        assert_eq!(read_all(&path), (b"O 1 2 3 4\n".to_vec(), false));
    }

    #[test]
    fn a_missing_file_names_its_path() {
        let err = Source::open(Path::new("/nonexistent/robot.log")).unwrap_err();
        assert!(
            err.to_string().starts_with("/nonexistent/robot.log: "),
            "{err}"
        );
    }
}
