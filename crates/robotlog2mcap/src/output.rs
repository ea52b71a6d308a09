//! Writing text outputs safely: into a temporary file beside the target, renamed into place
//! only when complete, never over an input.

use crate::error::{Error, Result};
use flate2::write::GzEncoder;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Refuses `output` if it is (or links to) one of `inputs`, or equals another output.
pub fn check_outputs(outputs: &[&Path], inputs: &[&Path]) -> Result<()> {
    for (i, output) in outputs.iter().enumerate() {
        let Ok(out) = output.canonicalize() else {
            // Does not exist yet: it cannot be an input, but two outputs may still collide.
            if outputs[..i].iter().any(|o| o == output) {
                return Err(Error::DuplicateOutput {
                    path: output.to_path_buf(),
                });
            }
            continue;
        };
        for input in inputs {
            if input.canonicalize().is_ok_and(|p| p == out) {
                return Err(Error::WouldOverwriteInput {
                    output: output.to_path_buf(),
                    input: input.to_path_buf(),
                });
            }
        }
        if outputs[..i]
            .iter()
            .any(|o| o.canonicalize().is_ok_and(|p| p == out))
        {
            return Err(Error::DuplicateOutput {
                path: output.to_path_buf(),
            });
        }
    }
    Ok(())
}

/// A text file being written; [`AtomicFile::commit`] renames it into place, dropping it
/// deletes the temporary file.
#[derive(Debug)]
pub struct AtomicFile {
    path: PathBuf,
    writer: BufWriter<tempfile::NamedTempFile>,
}

impl AtomicFile {
    pub fn create(path: &Path) -> Result<Self> {
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        let prefix = format!(".{}.", crate::provenance::file_name(path));
        let mut builder = tempfile::Builder::new();
        builder.prefix(&prefix).suffix(".tmp");
        // A temporary file is private (0600); the output gets the usual mode (umask applies).
        #[cfg(unix)]
        builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666));
        let temp = builder.tempfile_in(dir).map_err(|e| Error::io(path, e))?;
        Ok(Self {
            path: path.to_owned(),
            writer: BufWriter::with_capacity(1 << 20, temp),
        })
    }

    /// The writer to fill.
    pub fn writer(&mut self) -> &mut BufWriter<tempfile::NamedTempFile> {
        &mut self.writer
    }

    /// Flushes, syncs and renames into place; returns the file size.
    pub fn commit(self) -> Result<u64> {
        let path = self.path;
        let io = |e| Error::io(&path, e);
        let temp = self.writer.into_inner().map_err(|e| io(e.into_error()))?;
        temp.as_file().sync_all().map_err(io)?;
        let file: File = temp.persist(&path).map_err(|e| io(e.error))?;
        file.metadata().map(|m| m.len()).map_err(io)
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.writer.write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.writer.flush()
    }
}

/// Whether `path` names a gzip file (`.gz`), which text outputs are then compressed to.
pub fn is_gzip_name(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gz"))
}

/// Where text goes: straight into the file, or through gzip.
#[derive(Debug)]
pub enum Sink<W: Write> {
    Plain(W),
    Gzip(GzEncoder<W>),
}

impl<W: Write> Sink<W> {
    pub fn new(inner: W, gzip: bool) -> Self {
        if gzip {
            Self::Gzip(GzEncoder::new(inner, flate2::Compression::default()))
        } else {
            Self::Plain(inner)
        }
    }

    /// Writes the gzip trailer, if any, and flushes.
    pub fn finish(self) -> std::io::Result<()> {
        match self {
            Self::Plain(mut w) => w.flush(),
            Self::Gzip(gz) => gz.finish()?.flush(),
        }
    }
}

impl<W: Write> Write for Sink<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match self {
            Self::Plain(w) => w.write(buf),
            Self::Gzip(w) => w.write(buf),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match self {
            Self::Plain(w) => w.flush(),
            Self::Gzip(w) => w.flush(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_appears_until_commit_and_nothing_stays_on_drop() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.log");
        let mut f = AtomicFile::create(&target).unwrap();
        f.write_all(b"hello\n").unwrap();
        assert!(!target.exists());
        assert_eq!(f.commit().unwrap(), 6);
        assert_eq!(std::fs::read(&target).unwrap(), b"hello\n");
        let mut g = AtomicFile::create(&target).unwrap();
        g.write_all(b"partial").unwrap();
        drop(g);
        assert_eq!(std::fs::read(&target).unwrap(), b"hello\n");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn gzip_sinks_compress() {
        let mut sink = Sink::new(Vec::new(), is_gzip_name(Path::new("out.log.GZ")));
        sink.write_all(b"O 1 2 3 4\n").unwrap();
        let Sink::Gzip(gz) = sink else {
            panic!("not gzip")
        };
        let bytes = gz.finish().unwrap();
        let mut text = String::new();
        std::io::Read::read_to_string(&mut flate2::read::GzDecoder::new(&bytes[..]), &mut text)
            .unwrap();
        assert_eq!(text, "O 1 2 3 4\n");
    }

    #[test]
    fn an_input_is_never_an_output() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("in.log");
        std::fs::write(&input, b"x").unwrap();
        let other = dir.path().join(".").join("in.log");
        assert!(check_outputs(&[&other], &[&input]).is_err());
        assert!(check_outputs(&[&dir.path().join("new.mcap")], &[&input]).is_ok());
        let new = dir.path().join("new.log");
        assert!(check_outputs(&[&new, &new], &[&input]).is_err());
    }
}
