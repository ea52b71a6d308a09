//! Parsing map text, streaming, with every error located in the file.

use super::{MAX_MAP_SIDE, MapFile};
use crate::error::{Error, ParseError, ParseErrorKind, Result};
use std::io::{BufRead, Read};
use std::path::Path;

/// How many lines may precede `global_map[0]:` before the file is judged not to be a map.
const MAX_HEADER_LINES: u64 = 1000;
/// Longest map line accepted: a 20,000-cell row of `-1.000 ` is 140 kB.
const MAX_LINE_BYTES: u64 = 16 * 1024 * 1024;
const SIZE_PREFIX: &str = "global_map[0]:";

/// `(width, height)` of a `global_map[0]: W H` line.
pub(super) fn size_of_line(line: &str) -> Option<(u64, u64)> {
    let rest = line.trim_end_matches('\r').strip_prefix(SIZE_PREFIX)?;
    let mut words = rest.split_ascii_whitespace();
    let width = words.next()?.parse().ok()?;
    let height = words.next()?.parse().ok()?;
    (words.next().is_none() && width > 0 && height > 0).then_some((width, height))
}

struct Lines<'p, R> {
    reader: R,
    path: &'p Path,
    line: u64,
    buf: Vec<u8>,
}

impl<R: BufRead> Lines<'_, R> {
    fn error(&self, column: Option<usize>, kind: ParseErrorKind) -> Error {
        ParseError {
            path: self.path.to_owned(),
            line: self.line,
            column,
            kind,
        }
        .into()
    }

    /// The next line without `\n`, or `None` at the end of the file.
    fn next_line(&mut self) -> Result<Option<&str>> {
        self.buf.clear();
        let n = (&mut self.reader)
            .take(MAX_LINE_BYTES + 1)
            .read_until(b'\n', &mut self.buf)
            .map_err(|e| Error::io(self.path, e))?;
        if n == 0 {
            return Ok(None);
        }
        self.line += 1;
        if self.buf.last() == Some(&b'\n') {
            self.buf.pop();
        } else if n as u64 > MAX_LINE_BYTES {
            let max = MAX_LINE_BYTES as usize;
            return Err(self.error(None, ParseErrorKind::MapLineTooLong { max }));
        }
        match std::str::from_utf8(&self.buf) {
            Ok(text) => Ok(Some(text)),
            Err(e) => Err(self.error(Some(e.valid_up_to() + 1), ParseErrorKind::NotUtf8)),
        }
    }
}

pub(super) fn parse(reader: impl BufRead, path: &Path) -> Result<MapFile> {
    let mut lines = Lines {
        reader,
        path,
        line: 0,
        buf: Vec::with_capacity(8192),
    };
    let mut header_lines = Vec::new();
    let (size_line, width, height) = loop {
        if lines.line >= MAX_HEADER_LINES {
            let kind = ParseErrorKind::MapMissingSize {
                searched_lines: lines.line,
            };
            return Err(lines.error(None, kind));
        }
        let Some(text) = lines.next_line()? else {
            if lines.line == 0 {
                return Err(Error::Empty {
                    path: path.to_owned(),
                });
            }
            let kind = ParseErrorKind::MapMissingSize {
                searched_lines: lines.line,
            };
            return Err(lines.error(None, kind));
        };
        if !text.starts_with(SIZE_PREFIX) {
            header_lines.push(text.to_owned());
            continue;
        }
        let Some((w, h)) = size_of_line(text) else {
            let found = text.chars().take(80).collect();
            return Err(lines.error(Some(1), ParseErrorKind::MapBadSize { found }));
        };
        if w > MAX_MAP_SIDE as u64 || h > MAX_MAP_SIDE as u64 {
            let kind = ParseErrorKind::MapTooLarge {
                width: w,
                height: h,
                max: MAX_MAP_SIDE as u64,
            };
            return Err(lines.error(None, kind));
        }
        break (text.to_owned(), w as usize, h as usize);
    };
    let expected = width * height;
    // Memory follows the values actually present, not what the size line promises.
    let mut values = Vec::with_capacity(expected.min(1 << 20));
    while let Some(text) = lines.next_line()? {
        for token in text.split_ascii_whitespace() {
            let column = Some(token.as_ptr() as usize - text.as_ptr() as usize + 1);
            if values.len() == expected {
                let kind = ParseErrorKind::MapTooManyCells {
                    expected,
                    width,
                    height,
                };
                return Err(lines.error(column, kind));
            }
            // The file's first row is the top of the map (largest y); see the module docs.
            let (x, y) = (values.len() % width, height - 1 - values.len() / width);
            let found = || token.chars().take(40).collect::<String>();
            let v: f32 = match crate::number::parse_f32(token) {
                Some(v) => v,
                None => {
                    let kind = ParseErrorKind::MapNotANumber {
                        x,
                        y,
                        found: found(),
                    };
                    return Err(lines.error(column, kind));
                }
            };
            if !v.is_finite() || v > 1.0 {
                let kind = ParseErrorKind::MapValueOutOfRange {
                    x,
                    y,
                    found: found(),
                };
                return Err(lines.error(column, kind));
            }
            values.push(v);
        }
    }
    if values.len() < expected {
        let kind = ParseErrorKind::MapTooFewCells {
            expected,
            found: values.len(),
            width,
            height,
        };
        return Err(lines.error(None, kind));
    }
    // Store row-major from y = 0 (the file's last row) up.
    let values: Vec<f32> = values.chunks(width).rev().flatten().copied().collect();
    MapFile::with_header(width, height, header_lines, Some(size_line), values)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::{Just, Strategy, prop_oneof};

    const HEADER: &str = "robot_specifications->resolution 10\n\nglobal_map[0]: 3 2\n";

    fn parse_str(text: &str) -> Result<MapFile> {
        parse(text.as_bytes(), Path::new("m.dat"))
    }

    fn kind_of(text: &str) -> (u64, ParseErrorKind) {
        match parse_str(text) {
            Err(Error::Parse(e)) => (e.line, e.kind),
            other => panic!("expected a parse error, got {other:?}"),
        }
    }

    #[test]
    fn rows_are_y_from_the_top_and_columns_are_x() {
        let map = parse_str(&format!("{HEADER}0.1 0.2 0.3\n-1 1.0 0\n")).unwrap();
        assert_eq!((map.width(), map.height()), (3, 2));
        // The first file row is the top row, y = height - 1.
        assert_eq!(map.value(2, 1), Some(0.3));
        assert_eq!(map.value(0, 0), Some(-1.0));
        assert_eq!(map.free_probability(), [-1.0, 1.0, 0.0, 0.1, 0.2, 0.3]);
        assert_eq!(
            map.header_lines(),
            ["robot_specifications->resolution 10", ""]
        );
        assert_eq!(map.resolution_cm(), Some(10.0));
    }

    #[test]
    fn canonical_text_round_trips_byte_for_byte() {
        let text = format!("{HEADER}0.100 0.200 0.300 \n-1.000 1.000 0.000 \n");
        assert_eq!(parse_str(&text).unwrap().to_text(), text.as_bytes());
    }

    #[test]
    fn too_few_cells_is_an_error() {
        let (line, kind) = kind_of(&format!("{HEADER}0.1 0.2 0.3\n-1\n"));
        assert_eq!(line, 5);
        assert!(matches!(
            kind,
            ParseErrorKind::MapTooFewCells {
                expected: 6,
                found: 4,
                ..
            }
        ));
    }

    #[test]
    fn too_many_cells_is_an_error() {
        let (line, kind) = kind_of(&format!("{HEADER}0.1 0.2 0.3\n-1 1 1\n0.5\n"));
        assert_eq!(line, 6);
        assert!(matches!(
            kind,
            ParseErrorKind::MapTooManyCells { expected: 6, .. }
        ));
    }

    #[test]
    fn an_absurd_size_is_refused_before_allocating() {
        let (line, kind) = kind_of("global_map[0]: 4000000000 4000000000\n");
        assert_eq!(line, 1);
        assert!(matches!(kind, ParseErrorKind::MapTooLarge { .. }));
        let (_, kind) = kind_of("global_map[0]: 20001 1\n");
        assert!(matches!(kind, ParseErrorKind::MapTooLarge { .. }));
    }

    #[test]
    fn bad_values_name_their_cell() {
        let (line, kind) = kind_of(&format!("{HEADER}0.1 abc 0.3\n"));
        assert_eq!(line, 4);
        assert_eq!(
            kind,
            ParseErrorKind::MapNotANumber {
                x: 1,
                y: 1,
                found: "abc".into()
            }
        );
        let (_, kind) = kind_of(&format!("{HEADER}0.1 0.2 0.3\n1 1.5 0\n"));
        assert!(matches!(
            kind,
            ParseErrorKind::MapValueOutOfRange { x: 1, y: 0, .. }
        ));
        let (_, kind) = kind_of(&format!("{HEADER}0.1 NaN 0.3\n"));
        assert!(matches!(kind, ParseErrorKind::MapValueOutOfRange { .. }));
    }

    #[test]
    fn a_missing_or_bad_size_line_is_an_error() {
        assert!(matches!(
            kind_of("a 1\nb 2\n").1,
            ParseErrorKind::MapMissingSize { .. }
        ));
        assert!(matches!(
            kind_of("global_map[0]: 3\n").1,
            ParseErrorKind::MapBadSize { .. }
        ));
        assert!(matches!(
            kind_of("global_map[0]: 0 3\n").1,
            ParseErrorKind::MapBadSize { .. }
        ));
        assert!(matches!(parse_str(""), Err(Error::Empty { .. })));
    }

    proptest::proptest! {
        #[test]
        fn any_map_prints_and_parses_back_to_itself(
            (width, values) in (1usize..12).prop_flat_map(|w| {
                (Just(w), proptest::collection::vec(prop_oneof![Just(-1000i32), 0i32..=1000], w..w * 9))
            })
        ) {
            let height = values.len() / width;
            let cells: Vec<f32> =
                values[..width * height].iter().map(|&m| m as f32 / 1000.0).collect();
            let map = MapFile::new(width, height, 5.0, cells).unwrap();
            let text = map.to_text();
            let back = parse(&text[..], Path::new("m.dat")).unwrap();
            proptest::prop_assert_eq!(&back, &map);
            proptest::prop_assert_eq!(back.to_text(), text);
        }
    }

    #[test]
    fn errors_display_file_line_and_column() {
        let err = parse_str(&format!("{HEADER}0.1 abc 0.3\n")).unwrap_err();
        assert_eq!(
            err.to_string(),
            "m.dat:4:5: cell (x 1, y 1): expected a number, found \"abc\""
        );
    }
}
