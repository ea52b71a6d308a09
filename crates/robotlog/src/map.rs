//! The `wean.dat` occupancy map format (CARMEN/BeeSoft `global_map`).
//!
//! ```text
//! robot_specifications->global_mapsize_x                 8000
//! robot_specifications->resolution                       10
//! ...                                                    (any header lines, kept verbatim)
//! global_map[0]: 800 800                                 (WIDTH HEIGHT)
//! -1.000 -1.000 0.998 ...                                (HEIGHT rows of WIDTH values)
//! ```
//!
//! Each file row holds one y and the column index is x, but the rows run from the **top**
//! of the map down, as in an image: file row `r` holds the cells `(0..WIDTH, HEIGHT - 1 - r)`.
//! [`MapFile::free_probability`] is stored the other way up, row-major from y = 0 (the
//! map's lower-left corner), which is what the filter and `foxglove.Grid` use.
//!
//! Why: read with file row r as y = r, the Wean map is the mirror image of the world the
//! logs see (a mirror can't be undone by the odometry frame's rotation). Scans then never
//! agree with it for long: on `robotdata1.log` no two of five seeds reached a common
//! trajectory, at most 59% of beams within 50 cm of the map; read as here (or transposed,
//! as `bee-map.c` does, which differs only by a rotation) the converged seeds agree and 70%
//! of beams fit. The course's own Python reader flips the rows (`np.flipud`) the same way, and
//! the original tool's screenshot `wean.gif` shows the map with this handedness. The known
//! part then spans x 3000-7200 cm, y 400-7600 cm.
//!
//! Despite the original `instruct.txt`, the values of
//! `wean.dat` are the probability that a cell is **free** (corridors 1, walls 0); negative
//! values (`-1`) mark unknown cells. Values are kept as `f32`, which reproduces three-decimal
//! text exactly.

mod parse;

use crate::error::{Error, Result};
use crate::source::Source;
use std::io::{self, Write};
use std::path::Path;

/// Largest width or height accepted, checked before anything is allocated.
pub const MAX_MAP_SIDE: usize = 20_000;
/// The header key holding the cell size in cm.
pub const RESOLUTION_KEY: &str = "robot_specifications->resolution";

/// A parsed map file: its header lines, size and cell values.
#[derive(Clone, Debug, PartialEq)]
pub struct MapFile {
    header_lines: Vec<String>,
    size_line: String,
    width: usize,
    height: usize,
    free_probability: Vec<f32>,
}

impl MapFile {
    /// Reads a map file (plain or gzip).
    pub fn open(path: &Path) -> Result<Self> {
        let source = Source::open(path)?;
        parse::parse(source.reader, path)
    }

    /// Parses map text from any reader; `path` names it in errors.
    pub fn from_reader(reader: impl io::BufRead, path: &Path) -> Result<Self> {
        parse::parse(reader, path)
    }

    /// A map with the same header layout as `wean.dat` for the given cell size.
    pub fn new(
        width: usize,
        height: usize,
        resolution_cm: f64,
        free_probability: Vec<f32>,
    ) -> Result<Self> {
        let header_lines = vec![
            format!(
                "{:<55}{}",
                "robot_specifications->global_mapsize_x",
                width as f64 * resolution_cm
            ),
            format!(
                "{:<55}{}",
                "robot_specifications->global_mapsize_y",
                height as f64 * resolution_cm
            ),
            format!("{RESOLUTION_KEY:<55}{resolution_cm}"),
            format!("{:<55}0", "robot_specifications->autoshifted_x"),
            format!("{:<55}0", "robot_specifications->autoshifted_y"),
            String::new(),
        ];
        Self::with_header(width, height, header_lines, None, free_probability)
    }

    /// A map with the given header lines (verbatim, without `\n`) and size line (default
    /// `global_map[0]: WIDTH HEIGHT`), e.g. to rebuild a file byte for byte.
    pub fn with_header(
        width: usize,
        height: usize,
        header_lines: Vec<String>,
        size_line: Option<String>,
        free_probability: Vec<f32>,
    ) -> Result<Self> {
        let invalid = |reason: String| Err(Error::InvalidMap { reason });
        if width == 0 || height == 0 || width > MAX_MAP_SIDE || height > MAX_MAP_SIDE {
            return invalid(format!(
                "size {width} x {height} outside 1..={MAX_MAP_SIDE}"
            ));
        }
        if free_probability.len() != width * height {
            return invalid(format!(
                "{} values for {width} x {height} cells",
                free_probability.len()
            ));
        }
        if let Some(bad) = free_probability
            .iter()
            .find(|v| !v.is_finite() || **v > 1.0)
        {
            return invalid(format!("value {bad} is neither a probability nor negative"));
        }
        if header_lines.iter().any(|l| l.contains('\n')) {
            return invalid("a header line contains '\\n'".into());
        }
        let size_line = size_line.unwrap_or_else(|| format!("global_map[0]: {width} {height}"));
        if parse::size_of_line(&size_line) != Some((width as u64, height as u64)) {
            return invalid(format!(
                "size line {size_line:?} does not say {width} {height}"
            ));
        }
        Ok(Self {
            header_lines,
            size_line,
            width,
            height,
            free_probability,
        })
    }

    /// Number of cells along x (values per file row).
    pub fn width(&self) -> usize {
        self.width
    }

    /// Number of cells along y (file rows).
    pub fn height(&self) -> usize {
        self.height
    }

    /// Row-major values from y = 0 up, `free_probability()[y * width + x]` (the file's rows
    /// are the other way up).
    pub fn free_probability(&self) -> &[f32] {
        &self.free_probability
    }

    pub fn into_free_probability(self) -> Vec<f32> {
        self.free_probability
    }

    /// The value of cell `(x, y)`, `None` outside the map.
    pub fn value(&self, x: usize, y: usize) -> Option<f32> {
        (x < self.width && y < self.height).then(|| self.free_probability[y * self.width + x])
    }

    /// The lines before the size line, verbatim without `\n` (blank lines included).
    pub fn header_lines(&self) -> &[String] {
        &self.header_lines
    }

    /// The `global_map[0]: W H` line, verbatim.
    pub fn size_line(&self) -> &str {
        &self.size_line
    }

    /// The value of a `key value` header line, e.g. [`RESOLUTION_KEY`].
    pub fn header_value(&self, key: &str) -> Option<&str> {
        self.header_lines.iter().find_map(|line| {
            let mut words = line.split_ascii_whitespace();
            (words.next() == Some(key)).then(|| words.next()).flatten()
        })
    }

    /// The cell size in cm from the header, if it states a positive one.
    pub fn resolution_cm(&self) -> Option<f64> {
        let r: f64 = self.header_value(RESOLUTION_KEY)?.parse().ok()?;
        (r.is_finite() && r > 0.0).then_some(r)
    }

    /// Writes the map: header lines and size line verbatim, then one row per line with each
    /// value as `%.3f` followed by a space, as `wean.dat` does. A map read from such a file
    /// is written back byte for byte.
    pub fn write_to(&self, mut out: impl Write) -> io::Result<()> {
        for line in &self.header_lines {
            out.write_all(line.as_bytes())?;
            out.write_all(b"\n")?;
        }
        out.write_all(self.size_line.as_bytes())?;
        out.write_all(b"\n")?;
        let mut row_text = Vec::with_capacity(self.width * 7 + 1);
        // Top row (largest y) first, as the format has it.
        for row in self.free_probability.chunks(self.width).rev() {
            row_text.clear();
            for &v in row {
                write_3dp(v, &mut row_text);
                row_text.push(b' ');
            }
            row_text.push(b'\n');
            out.write_all(&row_text)?;
        }
        Ok(())
    }

    /// The map's text, see [`MapFile::write_to`].
    pub fn to_text(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.free_probability.len() * 7 + 4096);
        // Writing to a Vec cannot fail.
        let _ = self.write_to(&mut out);
        out
    }
}

/// Appends `v` as `format!("{v:.3}")` does (round half to even on the exact value, `-` kept
/// for negative values that round to zero), ten times faster: `v * 1000` is exact in `f64`
/// for any `f32`, so rounding it to an integer is the decimal rounding itself.
fn write_3dp(v: f32, out: &mut Vec<u8>) {
    let scaled = (f64::from(v) * 1000.0).abs().round_ties_even();
    if scaled.is_nan() || scaled >= 9.0e15 {
        // Huge or not finite (not in a valid map, but printable all the same).
        let _ = write!(out, "{v:.3}");
        return;
    }
    if v.is_sign_negative() {
        out.push(b'-');
    }
    let n = scaled as u64;
    crate::number::write_u64(n / 1000, out);
    let frac = (n % 1000) as u16;
    out.extend_from_slice(&[
        b'.',
        b'0' + (frac / 100) as u8,
        b'0' + (frac / 10 % 10) as u8,
        b'0' + (frac % 10) as u8,
    ]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn three_dp(v: f32) -> String {
        let mut out = Vec::new();
        write_3dp(v, &mut out);
        String::from_utf8(out).unwrap()
    }

    #[test]
    fn fast_three_decimals_match_format_on_every_map_value_and_tie() {
        for k in -1000..=1000 {
            let v = k as f32 / 1000.0;
            assert_eq!(three_dp(v), format!("{v:.3}"), "{v}");
        }
        // Exact binary ties (odd multiples of 0.0005 that f32 holds exactly) and signs.
        for v in [
            0.0625f32, 0.1875, -0.0625, 0.0005, -0.0004, -0.0, 0.0, 2.5e-4, 1e30, -1e30,
        ] {
            assert_eq!(three_dp(v), format!("{v:.3}"), "{v}");
        }
    }

    proptest! {
        #[test]
        fn fast_three_decimals_match_format(v in -2.0f32..2.0) {
            prop_assert_eq!(three_dp(v), format!("{v:.3}"));
        }

        #[test]
        fn fast_three_decimals_match_format_on_any_bits(bits in any::<u32>()) {
            let v = f32::from_bits(bits);
            prop_assert_eq!(three_dp(v), format!("{v:.3}"));
        }
    }

    #[test]
    fn a_new_map_has_the_wean_header_layout() {
        let map = MapFile::new(2, 1, 10.0, vec![-1.0, 0.5]).unwrap();
        let text = String::from_utf8(map.to_text()).unwrap();
        assert_eq!(
            text,
            "robot_specifications->global_mapsize_x                 20\n\
             robot_specifications->global_mapsize_y                 10\n\
             robot_specifications->resolution                       10\n\
             robot_specifications->autoshifted_x                    0\n\
             robot_specifications->autoshifted_y                    0\n\
             \n\
             global_map[0]: 2 1\n\
             -1.000 0.500 \n"
        );
        assert_eq!(map.resolution_cm(), Some(10.0));
        assert_eq!(map.value(1, 0), Some(0.5));
        assert_eq!(map.value(2, 0), None);
    }

    #[test]
    fn inconsistent_maps_are_refused() {
        assert!(MapFile::new(2, 2, 10.0, vec![0.0; 3]).is_err());
        assert!(MapFile::new(0, 2, 10.0, vec![]).is_err());
        assert!(MapFile::new(1, 1, 10.0, vec![1.5]).is_err());
        assert!(
            MapFile::with_header(1, 1, vec![], Some("global_map[0]: 2 1".into()), vec![0.0])
                .is_err()
        );
    }
}
