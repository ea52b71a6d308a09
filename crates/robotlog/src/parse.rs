//! Parsing one line of text into a [`Record`], without file context.

use crate::error::ParseErrorKind;
use crate::lines::{column_of, shorten as truncate};
use crate::record::{LASER_BEAMS, LASER_FIELDS, Laser, ODOMETRY_FIELDS, Odometry, Pose, Record};

/// Largest timestamp accepted: the whole seconds must fit the unsigned 32-bit `sec` of a
/// Foxglove time (and so the nanoseconds an unsigned 64-bit MCAP log time).
pub const MAX_TIMESTAMP_SECS: f64 = u32::MAX as f64;

const ODOMETRY_LAYOUT: &str = "O x y theta ts";
const LASER_LAYOUT: &str = "L x y theta xl yl thetal r1 .. r180 ts";

/// A problem in one line, before it is placed in a file.
pub type LineError = crate::lines::LineError<ParseErrorKind>;

fn line_error(column: Option<usize>, kind: ParseErrorKind) -> LineError {
    LineError { column, kind }
}

/// Parses one line (without its `\n`; a trailing `\r` is tolerated) into a record.
///
/// Fields are separated by ASCII whitespace. Numbers use Rust's float syntax (`12`, `-1.5`,
/// `1e3`); NaN and infinities are rejected, as are negative ranges and timestamps outside
/// 0..=[`MAX_TIMESTAMP_SECS`]. The field count is checked before any value, so a cut line
/// reports its length rather than a confusing value error.
pub fn parse_line(line: &str) -> Result<Record, LineError> {
    let mut tokens = line.split_ascii_whitespace();
    let first = tokens
        .next()
        .ok_or(line_error(None, ParseErrorKind::EmptyLine))?;
    let (letter, expected, layout) = match first {
        "O" => ('O', ODOMETRY_FIELDS, ODOMETRY_LAYOUT),
        "L" => ('L', LASER_FIELDS, LASER_LAYOUT),
        other => {
            let kind = ParseErrorKind::UnknownRecordType {
                found: truncate(other),
            };
            return Err(line_error(Some(column_of(line, other)), kind));
        }
    };
    // One pass: keep the expected fields, count the rest, remember the first surplus one.
    let mut kept = [""; LASER_FIELDS];
    let (mut found, mut first_extra) = (1, None);
    for token in tokens {
        if found < expected {
            kept[found] = token;
        } else if found == expected {
            first_extra = Some(token);
        }
        found += 1;
    }
    if found != expected {
        // Point at the first surplus field, or just past the end of a short line.
        let column = match first_extra {
            Some(extra) => column_of(line, extra),
            None => line.trim_end().len() + 1,
        };
        let kind = ParseErrorKind::WrongFieldCount {
            record: letter,
            expected,
            found,
            layout,
        };
        return Err(line_error(Some(column), kind));
    }
    let tokens = kept[1..expected].iter().copied();
    let mut fields = Fields {
        line,
        tokens,
        index: 1,
        laser: letter == 'L',
    };
    if letter == 'O' {
        let pose = fields.pose()?;
        let ts_secs = fields.timestamp()?;
        return Ok(Record::Odometry(Odometry { pose, ts_secs }));
    }
    let robot = fields.pose()?;
    let laser = fields.pose()?;
    let mut ranges_cm = [0.0; LASER_BEAMS];
    for r in ranges_cm.iter_mut() {
        *r = fields.range()?;
    }
    let ts_secs = fields.timestamp()?;
    Ok(Record::Laser(Box::new(Laser {
        robot,
        laser,
        ranges_cm,
        ts_secs,
    })))
}

/// Walks the numeric fields of a line whose field count is already known to be right.
struct Fields<'a, I> {
    line: &'a str,
    tokens: I,
    /// 0-based index of the next token (the record letter was token 0).
    index: usize,
    laser: bool,
}

impl<'a, I: Iterator<Item = &'a str>> Fields<'a, I> {
    fn number(&mut self) -> Result<(f64, &'a str), LineError> {
        // The count was checked, so a missing token cannot happen; report it as one anyway.
        let tok = self.tokens.next().unwrap_or("");
        let field = self.index + 1;
        self.index += 1;
        let column = Some(column_of(self.line, tok));
        match crate::number::parse_f64(tok) {
            Some(v) if v.is_finite() => Ok((v, tok)),
            Some(_) => Err(line_error(
                column,
                ParseErrorKind::NotFinite {
                    field,
                    name: self.name_of(field),
                    found: truncate(tok),
                },
            )),
            None => Err(line_error(
                column,
                ParseErrorKind::NotANumber {
                    field,
                    name: self.name_of(field),
                    found: truncate(tok),
                },
            )),
        }
    }

    fn name_of(&self, field: usize) -> String {
        field_name(self.laser, field)
    }

    fn pose(&mut self) -> Result<Pose, LineError> {
        Ok(Pose {
            x_cm: self.number()?.0,
            y_cm: self.number()?.0,
            theta_rad: self.number()?.0,
        })
    }

    fn range(&mut self) -> Result<f64, LineError> {
        let (v, tok) = self.number()?;
        if v < 0.0 {
            let field = self.index;
            let kind = ParseErrorKind::NegativeRange {
                field,
                name: self.name_of(field),
                found: v,
            };
            return Err(line_error(Some(column_of(self.line, tok)), kind));
        }
        Ok(v)
    }

    fn timestamp(&mut self) -> Result<f64, LineError> {
        let (v, tok) = self.number()?;
        if !(0.0..=MAX_TIMESTAMP_SECS).contains(&v) {
            let kind = ParseErrorKind::TimestampOutOfRange {
                field: self.index,
                found: v,
                max: MAX_TIMESTAMP_SECS,
            };
            return Err(line_error(Some(column_of(self.line, tok)), kind));
        }
        Ok(v)
    }
}

/// The name of 1-based field `field` of an `O` (`laser == false`) or `L` line.
fn field_name(laser: bool, field: usize) -> String {
    const POSE: [&str; 6] = ["x", "y", "theta", "xl", "yl", "thetal"];
    match field {
        1 => "type".into(),
        f @ 2..=7 if laser || f <= 4 => POSE[f - 2].into(),
        f if laser && f < 8 + LASER_BEAMS => format!("r{}", f - 7),
        _ => "ts".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn laser_line(ranges: &str) -> String {
        format!("L 1.0 2.0 0.5 26.0 2.0 0.5 {ranges} 3.25")
    }

    fn ranges(n: usize) -> String {
        vec!["100"; n].join(" ")
    }

    fn err(line: &str) -> LineError {
        parse_line(line).unwrap_err()
    }

    #[test]
    fn odometry_and_laser_lines_parse() {
        let Record::Odometry(o) = parse_line("O 49.021999 19.049999 -2.857103 0.000000").unwrap()
        else {
            panic!("not odometry")
        };
        assert_eq!(
            o.pose,
            Pose {
                x_cm: 49.021999,
                y_cm: 19.049999,
                theta_rad: -2.857103
            }
        );
        let Record::Laser(l) = parse_line(&laser_line(&ranges(180))).unwrap() else {
            panic!("not laser")
        };
        assert_eq!(l.laser.x_cm, 26.0);
        assert_eq!(l.ranges_cm, [100.0; LASER_BEAMS]);
        assert_eq!(l.ts_secs, 3.25);
    }

    #[test]
    fn unusual_spellings_and_crlf_whitespace_are_accepted() {
        let r = parse_line("O\t+1e2  -0.5 .25 7 ").unwrap();
        assert_eq!(
            r.robot_pose(),
            Pose {
                x_cm: 100.0,
                y_cm: -0.5,
                theta_rad: 0.25
            }
        );
    }

    #[test]
    fn a_short_laser_line_reports_its_field_count() {
        let e = err(&laser_line(&ranges(179)));
        assert!(matches!(
            e.kind,
            ParseErrorKind::WrongFieldCount {
                record: 'L',
                expected: 188,
                found: 187,
                ..
            }
        ));
    }

    #[test]
    fn a_long_odometry_line_points_at_the_first_extra_field() {
        let e = err("O 1 2 3 4 5");
        assert_eq!(e.column, Some(11));
        assert_eq!(
            e.kind.to_string(),
            "`O` record has 6 fields, expected 5: `O x y theta ts`"
        );
    }

    #[test]
    fn a_non_number_names_its_field_and_column() {
        let e = err("O 1 2 abc 4");
        assert_eq!(e.column, Some(7));
        assert_eq!(
            e.kind.to_string(),
            "field 4 (`theta`): expected a number, found \"abc\""
        );
        let e = err(&laser_line(&format!("{} x {}", ranges(9), ranges(170))));
        assert!(
            matches!(e.kind, ParseErrorKind::NotANumber { field: 17, ref name, .. } if name == "r10")
        );
    }

    #[test]
    fn nan_and_infinity_are_rejected() {
        for bad in ["NaN", "inf", "-infinity", "1e999"] {
            let e = err(&format!("O 1 {bad} 3 4"));
            assert!(
                matches!(e.kind, ParseErrorKind::NotFinite { field: 3, ref name, .. } if name == "y"),
                "{bad}: {e:?}"
            );
        }
    }

    #[test]
    fn a_negative_range_is_rejected() {
        let e = err(&laser_line(&format!("-5 {}", ranges(179))));
        assert_eq!(
            e.kind,
            ParseErrorKind::NegativeRange {
                field: 8,
                name: "r1".into(),
                found: -5.0
            }
        );
        assert_eq!(e.column, Some(28));
    }

    #[test]
    fn timestamps_must_be_non_negative() {
        let e = err("O 1 2 3 -0.5");
        assert!(matches!(
            e.kind,
            ParseErrorKind::TimestampOutOfRange { field: 5, .. }
        ));
        assert!(parse_line("O 1 2 3 -0").is_ok());
    }

    #[test]
    fn unknown_and_empty_lines_are_rejected() {
        assert!(
            matches!(err("X 1 2").kind, ParseErrorKind::UnknownRecordType { ref found } if found == "X")
        );
        assert!(matches!(
            err("o 1 2 3 4").kind,
            ParseErrorKind::UnknownRecordType { .. }
        ));
        assert_eq!(err("   ").kind, ParseErrorKind::EmptyLine);
    }

    /// A pose value as the Wean logs write it: a whole number of micro-units.
    fn micro(range: std::ops::Range<i64>) -> impl Strategy<Value = f64> {
        range.prop_map(|n| n as f64 / 1e6)
    }

    fn pose() -> impl Strategy<Value = Pose> {
        let xy = || micro(-100_000_000_000..100_000_000_000);
        (xy(), xy(), micro(-7_000_000..7_000_000)).prop_map(|(x_cm, y_cm, theta_rad)| Pose {
            x_cm,
            y_cm,
            theta_rad,
        })
    }

    fn range_cm() -> impl Strategy<Value = f64> {
        prop_oneof![(0u32..9000).prop_map(f64::from), micro(0..9_000_000_000)]
    }

    fn record() -> impl Strategy<Value = Record> {
        let ts = || micro(0..4_000_000_000_000_000);
        let odometry =
            (pose(), ts()).prop_map(|(pose, ts_secs)| Record::Odometry(Odometry { pose, ts_secs }));
        let laser = (
            pose(),
            pose(),
            proptest::collection::vec(range_cm(), LASER_BEAMS),
            ts(),
        )
            .prop_map(|(robot, laser, r, ts_secs)| {
                let mut ranges_cm = [0.0; LASER_BEAMS];
                ranges_cm.copy_from_slice(&r);
                Record::Laser(Box::new(Laser {
                    robot,
                    laser,
                    ranges_cm,
                    ts_secs,
                }))
            });
        prop_oneof![odometry, laser]
    }

    /// One number spelt in one of the ways a hand-edited or foreign log might: the six
    /// decimals of C's `%f`, Rust's shortest form, exponent form, a leading zero or plus,
    /// a seventh decimal, negative zero.
    fn spelling(n: i64, style: u8) -> String {
        let v = n as f64 / 1e6;
        match style {
            0 | 1 => format!("{v:.6}"),
            2 => format!("{v}"),
            3 => format!("{v:e}"),
            4 => format!("0{v:.6}"),
            5 => format!("+{v:.6}"),
            6 => format!("{v:.7}"),
            7 if n == 0 => "-0.000000".to_owned(),
            7 if n % 1_000_000 == 0 => format!("{}", n / 1_000_000),
            _ => format!("-0{}", n.unsigned_abs()),
        }
    }

    /// A line of `fields` numbers (micro-units, magnitudes below 2^32 units) after `letter`,
    /// canonical but for up to two fields in another spelling or after another separator,
    /// and maybe an odd ending.
    fn spelt_line(letter: char, fields: usize) -> impl Strategy<Value = String> {
        let number = prop_oneof![
            -3_000_000_000_000_000i64..3_000_000_000_000_000,
            0i64..9_000_000_000,
            (0i64..9000).prop_map(|n| n * 1_000_000),
        ];
        let odd = (0..fields, 0u8..9, 0u8..4);
        (
            proptest::collection::vec(number, fields),
            proptest::collection::vec(odd, 0..3),
            0u8..8,
        )
            .prop_map(move |(numbers, odd, end)| {
                let mut line = letter.to_string();
                for (i, &n) in numbers.iter().enumerate() {
                    // Ranges are never negative.
                    let is_range = letter == 'L' && (6..6 + LASER_BEAMS).contains(&i);
                    let n = if is_range { n.abs() } else { n };
                    let (style, sep) = odd
                        .iter()
                        .find(|o| o.0 == i)
                        .map_or((0, 3), |&(_, style, sep)| (style, sep));
                    line.push_str(match sep {
                        0 => "  ",
                        1 => "\t",
                        _ => " ",
                    });
                    // Whole ranges are canonical as integers.
                    if is_range && style == 0 && n % 1_000_000 == 0 {
                        line.push_str(&(n / 1_000_000).to_string());
                    } else {
                        line.push_str(&spelling(n, style));
                    }
                }
                line.push_str(match end {
                    0 => " ",
                    1 => "\r",
                    _ => "",
                });
                line
            })
    }

    proptest! {
        #[test]
        fn the_canonical_test_agrees_with_printing(
            line in prop_oneof![
                spelt_line('O', ODOMETRY_FIELDS - 1),
                spelt_line('L', LASER_FIELDS - 1),
            ]
        ) {
            if let Ok(r) = parse_line(&line) {
                prop_assert_eq!(r.is_canonical_text(&line), r.to_canonical() == line, "{}", line);
            }
        }

        #[test]
        fn any_valid_record_prints_and_parses_back_to_itself(r in record()) {
            let text = r.to_canonical();
            let back = parse_line(&text).unwrap();
            prop_assert_eq!(&back, &r);
            prop_assert_eq!(&back.to_canonical(), &text);
            // Beyond 2^32 the test declines to judge six-decimal fields; never wrongly true.
            let large = |p: &Pose| [p.x_cm, p.y_cm, p.theta_rad].iter().any(|v| v.abs() >= 4.294_967_296e9);
            let judged = match &r {
                Record::Odometry(o) => !large(&o.pose) && o.ts_secs < 4.294_967_296e9,
                Record::Laser(l) => {
                    !large(&l.robot) && !large(&l.laser) && l.ts_secs < 4.294_967_296e9
                        && l.ranges_cm.iter().all(|r| r.fract() == 0.0 || *r < 4.294_967_296e9)
                }
            };
            prop_assert_eq!(back.is_canonical_text(&text), judged);
        }

        #[test]
        fn no_input_panics(line in "\\PC{0,300}") {
            let _ = parse_line(&line);
        }

        #[test]
        fn near_miss_lines_do_not_panic(
            r in record(), cut in 0usize..2000, junk in "[ -~]{0,8}"
        ) {
            let mut text = r.to_canonical();
            let cut = text.char_indices().map(|(i, _)| i).find(|&i| i >= cut).unwrap_or(text.len());
            text.insert_str(cut, &junk);
            let _ = parse_line(&text);
        }
    }
}
