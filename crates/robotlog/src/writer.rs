//! Writing robotlog text: canonical records or original lines, byte for byte.

use crate::error::{Error, Result};
use crate::record::Record;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// Writes robotlog lines to any [`Write`].
///
/// The `\n` of a line is written before the next line or by [`LogWriter::finish`], which is
/// how a file whose last line lacks a newline is reproduced exactly.
#[derive(Debug)]
pub struct LogWriter<W: Write> {
    out: W,
    path: PathBuf,
    pending_newline: bool,
    scratch: String,
    lines: u64,
}

impl<W: Write> LogWriter<W> {
    /// `path` names the destination in errors.
    pub fn new(out: W, path: &Path) -> Self {
        Self {
            out,
            path: path.to_owned(),
            pending_newline: false,
            scratch: String::new(),
            lines: 0,
        }
    }

    /// Writes `text` as one line, verbatim. It must not contain `\n`.
    pub fn write_line(&mut self, text: &str) -> Result<()> {
        if text.contains('\n') {
            let e = io::Error::new(io::ErrorKind::InvalidInput, "a line must not contain '\\n'");
            return Err(Error::io(&self.path, e));
        }
        self.write_raw(text.as_bytes())
    }

    /// Writes `record` in canonical form (see [`Record::write_canonical`]).
    pub fn write_record(&mut self, record: &Record) -> Result<()> {
        let mut scratch = std::mem::take(&mut self.scratch);
        scratch.clear();
        record.write_canonical(&mut scratch);
        let result = self.write_raw(scratch.as_bytes());
        self.scratch = scratch;
        result
    }

    fn write_raw(&mut self, bytes: &[u8]) -> Result<()> {
        let io = |e| Error::io(&self.path, e);
        if self.pending_newline {
            self.out.write_all(b"\n").map_err(io)?;
        }
        self.out.write_all(bytes).map_err(io)?;
        self.pending_newline = true;
        self.lines += 1;
        Ok(())
    }

    /// Lines written so far.
    pub fn lines(&self) -> u64 {
        self.lines
    }

    /// Ends the last line with `\n` when `final_newline` (the normal case), flushes and
    /// returns the inner writer.
    pub fn finish(mut self, final_newline: bool) -> Result<W> {
        if self.pending_newline && final_newline {
            self.out
                .write_all(b"\n")
                .map_err(|e| Error::io(&self.path, e))?;
        }
        self.out.flush().map_err(|e| Error::io(&self.path, e))?;
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::{Odometry, Pose};

    fn odom(ts_secs: f64) -> Record {
        Record::Odometry(Odometry {
            pose: Pose {
                x_cm: 1.0,
                y_cm: -2.5,
                theta_rad: 0.1,
            },
            ts_secs,
        })
    }

    #[test]
    fn records_and_lines_mix_and_end_with_a_newline() {
        let mut w = LogWriter::new(Vec::new(), Path::new("out.log"));
        w.write_record(&odom(0.5)).unwrap();
        w.write_line("O 1 2 3 4").unwrap();
        let out = w.finish(true).unwrap();
        assert_eq!(out, b"O 1.000000 -2.500000 0.100000 0.500000\nO 1 2 3 4\n");
    }

    #[test]
    fn a_missing_final_newline_is_reproduced() {
        let mut w = LogWriter::new(Vec::new(), Path::new("out.log"));
        w.write_line("O 1 2 3 4").unwrap();
        assert_eq!(w.finish(false).unwrap(), b"O 1 2 3 4");
    }

    #[test]
    fn a_line_with_a_newline_is_refused() {
        let mut w = LogWriter::new(Vec::new(), Path::new("out.log"));
        let err = w.write_line("O 1 2 3 4\nO 1 2 3 5").unwrap_err();
        assert!(err.to_string().starts_with("out.log: "), "{err}");
    }
}
