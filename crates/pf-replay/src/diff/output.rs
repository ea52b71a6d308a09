//! Output files that appear whole or not at all: written to a hidden temporary file beside
//! the target and renamed over it on success; removed if dropped before [`Output::commit`].
//! An output that names one of the inputs is refused before anything is written.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;

/// A temporary file that becomes `target` on [`Output::commit`].
#[derive(Debug)]
pub struct Output {
    target: PathBuf,
    temp: PathBuf,
    committed: bool,
}

impl Output {
    /// Reserves a temporary file beside `target`; refuses a `target` that is one of `inputs`.
    pub fn new(target: &Path, inputs: &[PathBuf]) -> anyhow::Result<Self> {
        pf_msgs::ensure_not_an_input(target, inputs)?;
        let name = target
            .file_name()
            .with_context(|| format!("{}: not a file name", target.display()))?
            .to_string_lossy();
        let dir = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        if !dir.is_dir() {
            // As `McapWriter::create` says it, not "creating a file in DIR: No such file".
            anyhow::bail!(
                "writing {} failed (nothing was written under that name): {} is not an \
                 existing directory",
                target.display(),
                dir.display()
            );
        }
        for attempt in 0..100u32 {
            let temp = dir.join(format!(".{name}.{}.{attempt}.tmp", std::process::id()));
            match File::options().write(true).create_new(true).open(&temp) {
                Ok(_) => {
                    return Ok(Self {
                        target: target.to_owned(),
                        temp,
                        committed: false,
                    });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => {
                    return Err(e).with_context(|| format!("creating a file in {}", dir.display()));
                }
            }
        }
        anyhow::bail!(
            "{}: could not create a temporary file beside it",
            target.display()
        )
    }

    /// The temporary file to write to.
    pub fn path(&self) -> &Path {
        &self.temp
    }

    /// Moves the finished temporary file into place.
    pub fn commit(mut self) -> anyhow::Result<()> {
        std::fs::rename(&self.temp, &self.target)
            .with_context(|| format!("writing {}", self.target.display()))?;
        self.committed = true;
        Ok(())
    }

    /// Writes the whole file with `write`, then commits it.
    pub fn write_with(
        target: &Path,
        inputs: &[PathBuf],
        write: impl FnOnce(&mut dyn Write) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let out = Self::new(target, inputs)?;
        let context = || format!("writing {}", target.display());
        let file = File::create(out.path()).with_context(context)?;
        let mut w = BufWriter::new(file);
        write(&mut w).with_context(context)?;
        let file = w
            .into_inner()
            .map_err(|e| e.into_error())
            .with_context(context)?;
        file.sync_all().with_context(context)?;
        out.commit()
    }
}

impl Drop for Output {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_leaves_nothing_and_a_good_one_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("a.csv");
        let err = Output::write_with(&target, &[], |w| {
            w.write_all(b"half")?;
            anyhow::bail!("boom")
        });
        assert!(err.is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        Output::write_with(&target, &[], |w| Ok(w.write_all(b"whole")?)).unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"whole");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn an_input_is_never_overwritten() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("in.mcap");
        std::fs::write(&input, b"data").unwrap();
        assert!(Output::new(&input, std::slice::from_ref(&input)).is_err());
        assert_eq!(std::fs::read(&input).unwrap(), b"data");
    }

    #[test]
    fn a_missing_directory_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("nodir").join("run.tum");
        let e = Output::new(&target, &[]).unwrap_err().to_string();
        assert!(e.contains("nodir is not an existing directory"), "{e}");
    }
}
