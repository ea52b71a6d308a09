//! Parsing one line of a CARMEN log into a [`Record`], without file context.

use crate::error::ParseErrorKind;
use crate::message::{Laser, LaserConfig, LaserKind, Message, Pose, Record, Stamp};
use robotlog::lines::{column_of, shorten};

/// Most readings a laser message may declare (a 64 kB line holds at most about 32,000 fields).
pub const MAX_READINGS: usize = 32_768;

const ODOM: &str = "ODOM x y theta tv rv accel [ipc_timestamp ipc_hostname logger_timestamp]";
const TRUEPOS: &str = "TRUEPOS true_x true_y true_theta odom_x odom_y odom_theta [ipc_timestamp ipc_hostname logger_timestamp]";
const FLASER: &str = "FLASER num_readings r1..rn x y theta odom_x odom_y odom_theta [ipc_timestamp ipc_hostname logger_timestamp]";
const RAWLASER: &str = "RAWLASERn laser_type start_angle fov angular_resolution max_range accuracy remission_mode num_readings r1..rn num_remissions m1..mk [ipc_timestamp ipc_hostname logger_timestamp]";
const ROBOTLASER: &str = "ROBOTLASERn laser_type start_angle fov angular_resolution max_range accuracy remission_mode num_readings r1..rn num_remissions m1..mk laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv forward_safety_dist side_safety_dist turn_axis [ipc_timestamp ipc_hostname logger_timestamp]";
const SYNC: &str = "SYNC tagname [ipc_timestamp ipc_hostname logger_timestamp]";
const NEFF: &str = "NEFF value [ipc_timestamp ipc_hostname logger_timestamp]";
const PARAM: &str =
    "PARAM name value [ipc_hostname timestamp | ipc_timestamp ipc_hostname logger_timestamp]";
const CONFIG: [&str; 7] = [
    "laser_type",
    "start_angle",
    "fov",
    "angular_resolution",
    "max_range",
    "accuracy",
    "remission_mode",
];

/// A problem in one line, before it is placed in a file.
pub type LineError = robotlog::lines::LineError<ParseErrorKind>;

/// Parses one line (without its `\n`; a trailing `\r` is tolerated).
///
/// Fields are separated by ASCII whitespace; numbers use Rust's float syntax (`12`, `-1.5`,
/// `1.13486e+09`). NaN and infinities are rejected, as are negative ranges and counts that
/// disagree with the number of fields. A line's stamp is optional (the Radish `NEFF` lines
/// have none); when present it is the last three fields. Timestamps are only checked for
/// being finite here: whether one is acceptable depends on the lines before it
/// ([`crate::LogReader`]).
pub fn parse_line(line: &str) -> Result<Record, LineError> {
    let trimmed = line.trim_start();
    if trimmed.starts_with('#') {
        return Ok(Record {
            message: Message::Comment,
            stamp: None,
        });
    }
    let tokens: Vec<&str> = line.split_ascii_whitespace().collect();
    let Some(&name) = tokens.first() else {
        return Err(LineError {
            column: None,
            kind: ParseErrorKind::EmptyLine,
        });
    };
    let f = Fields { line, tokens };
    match name {
        "ODOM" => f.odom(),
        "TRUEPOS" => f.truepos(),
        "FLASER" => f.old_laser(LaserKind::Front),
        "RLASER" => f.old_laser(LaserKind::Rear),
        "SYNC" => f.sync(),
        "NEFF" => f.neff(),
        "PARAM" => f.param(),
        _ => {
            if let Some(kind) = numbered(name, "RAWLASER", 4).map(LaserKind::Raw) {
                return f.new_laser(kind);
            }
            if let Some(kind) = numbered(name, "ROBOTLASER", 2).map(LaserKind::Robot) {
                return f.new_laser(kind);
            }
            if is_message_name(name) {
                return Ok(f.unknown(name));
            }
            Err(LineError {
                column: Some(column_of(line, name)),
                kind: ParseErrorKind::BadMessageName {
                    found: shorten(name),
                },
            })
        }
    }
}

/// `PREFIXn` with n in 1..=max.
fn numbered(name: &str, prefix: &str, max: u8) -> Option<u8> {
    let n: u8 = name.strip_prefix(prefix)?.parse().ok()?;
    (1..=max).contains(&n).then_some(n)
}

/// An upper-case word: `[A-Z][A-Z0-9_]*`, as CARMEN names its messages.
fn is_message_name(name: &str) -> bool {
    let mut bytes = name.bytes();
    bytes.next().is_some_and(|b| b.is_ascii_uppercase())
        && bytes.all(|b| b.is_ascii_uppercase() || b.is_ascii_digit() || b == b'_')
}

/// The precision a stamp is printed with, s: one unit of its last digit.
fn printed_resolution(token: &str) -> f64 {
    let (mantissa, exponent) = match token.find(['e', 'E']) {
        Some(i) => (&token[..i], token[i + 1..].parse::<i32>().unwrap_or(0)),
        None => (token, 0),
    };
    let decimals = mantissa
        .find('.')
        .map_or(0, |i| (mantissa.len() - i - 1) as i32);
    10f64.powi(exponent - decimals)
}

/// The tokens of one line and how to read them.
struct Fields<'a> {
    line: &'a str,
    tokens: Vec<&'a str>,
}

impl<'a> Fields<'a> {
    fn name(&self) -> &'a str {
        self.tokens[0]
    }

    fn column(&self, index: usize) -> usize {
        match self.tokens.get(index) {
            Some(t) => column_of(self.line, t),
            None => self.line.trim_end().len() + 1,
        }
    }

    /// Token `index` (0-based; field `index + 1`) as a finite number.
    fn number(&self, index: usize, name: &str) -> Result<f64, LineError> {
        let tok = self.tokens[index];
        let field = index + 1;
        let column = Some(column_of(self.line, tok));
        match robotlog::parse_f64(tok) {
            Some(v) if v.is_finite() => Ok(v),
            Some(_) => Err(LineError {
                column,
                kind: ParseErrorKind::NotFinite {
                    field,
                    name: name.to_owned(),
                    found: shorten(tok),
                },
            }),
            None => Err(LineError {
                column,
                kind: ParseErrorKind::NotANumber {
                    field,
                    name: name.to_owned(),
                    found: shorten(tok),
                },
            }),
        }
    }

    fn pose(&self, index: usize, names: [&str; 3]) -> Result<Pose, LineError> {
        Ok(Pose {
            x_m: self.number(index, names[0])?,
            y_m: self.number(index + 1, names[1])?,
            theta_rad: self.number(index + 2, names[2])?,
        })
    }

    fn count(&self, index: usize, name: &'static str) -> Result<usize, LineError> {
        let tok = self.tokens[index];
        match tok.parse::<usize>() {
            Ok(n) if n <= MAX_READINGS => Ok(n),
            _ => Err(LineError {
                column: Some(column_of(self.line, tok)),
                kind: ParseErrorKind::NotACount {
                    field: index + 1,
                    name,
                    found: shorten(tok),
                    max: MAX_READINGS,
                },
            }),
        }
    }

    /// `n` readings from token `index` on, ranges when `ranges` (never negative).
    fn readings(&self, index: usize, n: usize, ranges: bool) -> Result<Vec<f64>, LineError> {
        (0..n)
            .map(|i| {
                let name = if ranges {
                    format!("r{}", i + 1)
                } else {
                    format!("m{}", i + 1)
                };
                let v = self.number(index + i, &name)?;
                if ranges && v < 0.0 {
                    return Err(LineError {
                        column: Some(self.column(index + i)),
                        kind: ParseErrorKind::NegativeRange {
                            field: index + i + 1,
                            name,
                            found: v,
                        },
                    });
                }
                Ok(v)
            })
            .collect()
    }

    /// A line of the wrong length: points at the first field past `max` fields, or just past
    /// the end of a short line.
    fn wrong_count(&self, expected: String, max: usize, layout: &'static str) -> LineError {
        LineError {
            column: Some(self.column(max)),
            kind: ParseErrorKind::WrongFieldCount {
                message: self.name().to_owned(),
                expected,
                found: self.tokens.len(),
                layout,
            },
        }
    }

    /// Checks that exactly `fixed` fields, then nothing or a stamp, make the line; returns
    /// the stamp.
    fn fixed(&self, fixed: usize, layout: &'static str) -> Result<Option<Stamp>, LineError> {
        let n = self.tokens.len();
        if n == fixed {
            Ok(None)
        } else if n == fixed + 3 {
            self.stamp(fixed).map(Some)
        } else {
            let max = if n > fixed + 3 { fixed + 3 } else { n };
            Err(self.wrong_count(format!("{fixed} or {}", fixed + 3), max, layout))
        }
    }

    fn stamp(&self, index: usize) -> Result<Stamp, LineError> {
        Ok(Stamp {
            ipc_secs: self.number(index, "ipc_timestamp")?,
            host: self.tokens[index + 1].to_owned(),
            logger_secs: self.number(index + 2, "logger_timestamp")?,
            printed_resolution_secs: printed_resolution(self.tokens[index]),
        })
    }

    fn odom(self) -> Result<Record, LineError> {
        if self.tokens.len() < 7 {
            return Err(self.wrong_count("7 or 10".into(), self.tokens.len(), ODOM));
        }
        let stamp = self.fixed(7, ODOM)?;
        let message = Message::Odom {
            pose: self.pose(1, ["x", "y", "theta"])?,
            tv_m_s: self.number(4, "tv")?,
            rv_rad_s: self.number(5, "rv")?,
            accel_m_s2: self.number(6, "accel")?,
        };
        Ok(Record { message, stamp })
    }

    fn truepos(self) -> Result<Record, LineError> {
        if self.tokens.len() < 7 {
            return Err(self.wrong_count("7 or 10".into(), self.tokens.len(), TRUEPOS));
        }
        let stamp = self.fixed(7, TRUEPOS)?;
        let message = Message::TruePos {
            truth: self.pose(1, ["true_x", "true_y", "true_theta"])?,
            odom: self.pose(4, ["odom_x", "odom_y", "odom_theta"])?,
        };
        Ok(Record { message, stamp })
    }

    fn sync(self) -> Result<Record, LineError> {
        if self.tokens.len() < 2 {
            return Err(self.wrong_count("2 or 5".into(), self.tokens.len(), SYNC));
        }
        let stamp = self.fixed(2, SYNC)?;
        let tag = self.tokens[1].to_owned();
        Ok(Record {
            message: Message::Sync { tag },
            stamp,
        })
    }

    fn neff(self) -> Result<Record, LineError> {
        if self.tokens.len() < 2 {
            return Err(self.wrong_count("2 or 5".into(), self.tokens.len(), NEFF));
        }
        let stamp = self.fixed(2, NEFF)?;
        let value = self.number(1, "value")?;
        Ok(Record {
            message: Message::Neff { value },
            stamp,
        })
    }

    fn param(self) -> Result<Record, LineError> {
        // The older logger writes `host timestamp` after a PARAM, the newer the full stamp.
        let stamp = match self.tokens.len() {
            3 => None,
            5 => {
                let ts = self.number(4, "timestamp")?;
                Some(Stamp {
                    ipc_secs: ts,
                    host: self.tokens[3].to_owned(),
                    logger_secs: ts,
                    printed_resolution_secs: printed_resolution(self.tokens[4]),
                })
            }
            6 => Some(self.stamp(3)?),
            _ => return Err(self.wrong_count("3, 5 or 6".into(), self.tokens.len().min(6), PARAM)),
        };
        let message = Message::Param {
            name: self.tokens[1].to_owned(),
            value: self.tokens[2].to_owned(),
        };
        Ok(Record { message, stamp })
    }

    fn unknown(self, name: &str) -> Record {
        // A stamp when the line ends like one: number, host, number.
        let n = self.tokens.len();
        let stamp = (n >= 4)
            .then(|| {
                let looks = |i: usize| robotlog::parse_f64(self.tokens[i]).is_some();
                (looks(n - 3) && !looks(n - 2) && looks(n - 1))
                    .then(|| self.stamp(n - 3).ok())
                    .flatten()
            })
            .flatten();
        Record {
            message: Message::Unknown {
                name: name.to_owned(),
            },
            stamp,
        }
    }

    /// A count field at `index` declaring how many fields follow it, with `after` fixed
    /// fields after those: checks that the line can hold them.
    fn check_count(
        &self,
        index: usize,
        name: &'static str,
        after_min: usize,
        layout: &'static str,
    ) -> Result<usize, LineError> {
        if self.tokens.len() <= index {
            return Err(self.wrong_count(
                format!("at least {}", index + 1 + after_min),
                self.tokens.len(),
                layout,
            ));
        }
        let n = self.count(index, name)?;
        if self.tokens.len() < index + 1 + n + after_min {
            let room = self.tokens.len().saturating_sub(index + 1 + after_min);
            return Err(self.count_mismatch(index, name, n, format!("{room} or fewer"), layout));
        }
        Ok(n)
    }

    fn count_mismatch(
        &self,
        index: usize,
        name: &'static str,
        declared: usize,
        fits: String,
        layout: &'static str,
    ) -> LineError {
        LineError {
            column: Some(self.column(index)),
            kind: ParseErrorKind::CountMismatch {
                message: self.name().to_owned(),
                field: index + 1,
                name,
                declared,
                found: self.tokens.len(),
                fits,
                layout,
            },
        }
    }

    /// The tail after `end` is nothing or a stamp; anything else means the count was wrong.
    fn tail(
        &self,
        end: usize,
        count_index: usize,
        count_name: &'static str,
        declared: usize,
        layout: &'static str,
    ) -> Result<Option<Stamp>, LineError> {
        match self.tokens.len() - end {
            0 => Ok(None),
            3 => self.stamp(end).map(Some),
            extra => {
                let fits = if extra > 3 {
                    format!(
                        "{} (with a stamp) or {}",
                        declared + extra - 3,
                        declared + extra
                    )
                } else {
                    format!("{} (without a stamp)", declared + extra)
                };
                Err(self.count_mismatch(count_index, count_name, declared, fits, layout))
            }
        }
    }

    fn old_laser(self, kind: LaserKind) -> Result<Record, LineError> {
        let n = self.check_count(1, "num_readings", 6, FLASER)?;
        let ranges_m = self.readings(2, n, true)?;
        let pose_at = 2 + n;
        let stamp = self.tail(pose_at + 6, 1, "num_readings", n, FLASER)?;
        let laser = Laser {
            kind,
            config: None,
            ranges_m,
            remissions: Vec::new(),
            laser_pose: Some(self.pose(pose_at, ["x", "y", "theta"])?),
            robot_pose: Some(self.pose(pose_at + 3, ["odom_x", "odom_y", "odom_theta"])?),
            robot_extra: None,
        };
        Ok(Record {
            message: Message::Laser(Box::new(laser)),
            stamp,
        })
    }

    fn new_laser(self, kind: LaserKind) -> Result<Record, LineError> {
        let robot = matches!(kind, LaserKind::Robot(_));
        let layout = if robot { ROBOTLASER } else { RAWLASER };
        let after = if robot { 11 } else { 0 };
        if self.tokens.len() < 9 {
            return Err(self.wrong_count(
                format!("at least {}", 10 + after),
                self.tokens.len(),
                layout,
            ));
        }
        let mut c = [0.0; 7];
        for (i, v) in c.iter_mut().enumerate() {
            *v = self.number(1 + i, CONFIG[i])?;
        }
        let config = LaserConfig {
            laser_type: c[0],
            start_angle_rad: c[1],
            fov_rad: c[2],
            angular_resolution_rad: c[3],
            max_range_m: c[4],
            accuracy_m: c[5],
            remission_mode: c[6],
        };
        let n = self.check_count(8, "num_readings", 1 + after, layout)?;
        let ranges_m = self.readings(9, n, true)?;
        let m_at = 9 + n;
        let m = self.check_count(m_at, "num_remissions", after, layout)?;
        let remissions = self.readings(m_at + 1, m, false)?;
        let rest = m_at + 1 + m;
        let stamp = self.tail(rest + after, m_at, "num_remissions", m, layout)?;
        let (laser_pose, robot_pose, robot_extra) = if robot {
            let mut extra = [0.0; 5];
            let names = [
                "tv",
                "rv",
                "forward_safety_dist",
                "side_safety_dist",
                "turn_axis",
            ];
            for (i, v) in extra.iter_mut().enumerate() {
                *v = self.number(rest + 6 + i, names[i])?;
            }
            (
                Some(self.pose(rest, ["laser_x", "laser_y", "laser_theta"])?),
                Some(self.pose(rest + 3, ["robot_x", "robot_y", "robot_theta"])?),
                Some(extra),
            )
        } else {
            (None, None, None)
        };
        let laser = Laser {
            kind,
            config: Some(config),
            ranges_m,
            remissions,
            laser_pose,
            robot_pose,
            robot_extra,
        };
        Ok(Record {
            message: Message::Laser(Box::new(laser)),
            stamp,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn err(line: &str) -> LineError {
        parse_line(line).unwrap_err()
    }

    fn flaser(n: usize, ranges: usize, tail: &str) -> String {
        format!(
            "FLASER {n} {} 1 2 0.5 1 2 0.5{tail}",
            vec!["1.5"; ranges].join(" ")
        )
    }

    #[test]
    fn the_radish_lines_parse() {
        let r =
            parse_line("ODOM 0.697032 -0.0122867 -0.23353 0 0 0 32.6483 pippo 32.6483").unwrap();
        let Message::Odom { pose, .. } = r.message else {
            panic!("{r:?}")
        };
        assert_eq!(pose.theta_rad, -0.23353);
        let stamp = r.stamp.unwrap();
        assert_eq!((stamp.ipc_secs, stamp.host.as_str()), (32.6483, "pippo"));
        assert!((stamp.printed_resolution_secs - 1e-4).abs() < 1e-12);
        let r = parse_line(&flaser(180, 180, " 1.13486e+09 pippo 1.13486e+09")).unwrap();
        let Message::Laser(l) = &r.message else {
            panic!()
        };
        assert_eq!(l.ranges_m.len(), 180);
        assert_eq!(l.robot_pose.unwrap().y_m, 2.0);
        assert_eq!(r.stamp.unwrap().printed_resolution_secs, 1e4);
        assert_eq!(
            parse_line("NEFF 15").unwrap().message,
            Message::Neff { value: 15.0 }
        );
        assert!(
            parse_line("NEFF 27.6666 0 pippo 0")
                .unwrap()
                .stamp
                .is_some()
        );
        let p = parse_line("PARAM robot_use_laser on nohost 0").unwrap();
        assert_eq!(p.stamp.unwrap().host, "nohost");
        let p =
            parse_line("PARAM robot_length 0.54 1134863807.659124 b21 1134863807.659121").unwrap();
        assert_eq!(p.stamp.unwrap().ipc_secs, 1134863807.659124);
        assert_eq!(
            parse_line("# message formats defined: PARAM")
                .unwrap()
                .message,
            Message::Comment
        );
    }

    #[test]
    fn new_laser_messages_parse_with_their_geometry() {
        let line = "ROBOTLASER1 0 -1.5708 3.14159 0.0174533 81.9 0.01 0 3 1 2 3 1 7 \
                    0.1 0.2 0.3 0 0 0.3 0.5 0.1 0.4 0.2 0 12.5 host 12.5";
        let r = parse_line(line).unwrap();
        let Message::Laser(l) = r.message else {
            panic!()
        };
        assert_eq!(l.kind, LaserKind::Robot(1));
        assert_eq!(l.config.unwrap().max_range_m, 81.9);
        assert_eq!((l.ranges_m.len(), l.remissions.as_slice()), (3, &[7.0][..]));
        assert_eq!(l.laser_pose.unwrap().theta_rad, 0.3);
        assert_eq!(l.robot_extra.unwrap()[4], 0.0);
        let raw = parse_line("RAWLASER3 0 -1.5708 3.14159 0.0174533 81.9 0.01 0 2 4 5 0").unwrap();
        assert!(
            matches!(raw.message, Message::Laser(ref l) if l.kind == LaserKind::Raw(3) && l.laser_pose.is_none())
        );
    }

    #[test]
    fn unknown_messages_are_kept_with_their_stamp() {
        let r = parse_line("LASER3 2 1 1 3.5 host 3.5").unwrap();
        assert_eq!(
            r.message,
            Message::Unknown {
                name: "LASER3".into()
            }
        );
        assert_eq!(r.stamp.unwrap().ipc_secs, 3.5);
        assert!(parse_line("GPSNMEA abc").unwrap().stamp.is_none());
        assert!(matches!(
            err("odom 1 2").kind,
            ParseErrorKind::BadMessageName { .. }
        ));
        assert!(matches!(
            err("\u{1}\u{2}junk").kind,
            ParseErrorKind::BadMessageName { .. }
        ));
    }

    #[test]
    fn a_wrong_field_count_names_the_layout() {
        let e = err("ODOM 1 2 3 4 5");
        assert!(
            matches!(e.kind, ParseErrorKind::WrongFieldCount { found: 6, .. }),
            "{e:?}"
        );
        assert!(
            e.kind.to_string().contains("expected 7 or 10"),
            "{}",
            e.kind
        );
        assert!(matches!(
            err("ODOM 1 2 3 4 5 6 7 8").kind,
            ParseErrorKind::WrongFieldCount { .. }
        ));
        assert_eq!(err("   ").kind, ParseErrorKind::EmptyLine);
    }

    #[test]
    fn a_count_that_disagrees_with_the_fields_points_at_the_count() {
        let e = err(&flaser(181, 180, " 1 h 1"));
        assert_eq!(e.column, Some(8));
        assert!(
            matches!(e.kind, ParseErrorKind::CountMismatch { declared: 181, .. }),
            "{e:?}"
        );
        let e = err(&flaser(179, 180, " 1 h 1"));
        assert!(
            e.kind.to_string().contains("fits 180 (with a stamp)"),
            "{}",
            e.kind
        );
        assert!(matches!(
            err(&flaser(3, 3, "").replace("FLASER 3", "FLASER x")).kind,
            ParseErrorKind::NotACount { .. }
        ));
        assert!(matches!(
            err("FLASER 99999999 1").kind,
            ParseErrorKind::NotACount { .. }
        ));
    }

    #[test]
    fn non_numbers_nan_and_negative_ranges_name_their_field() {
        let e = err("ODOM 1 2 abc 0 0 0");
        assert_eq!(e.column, Some(10));
        assert_eq!(
            e.kind.to_string(),
            "field 4 (`theta`): expected a number, found \"abc\""
        );
        let e = err("ODOM 1 NaN 3 0 0 0");
        assert!(matches!(e.kind, ParseErrorKind::NotFinite { field: 3, .. }));
        let e = err(&flaser(2, 2, "").replace("1.5 1.5", "1.5 -2"));
        assert!(
            matches!(e.kind, ParseErrorKind::NegativeRange { field: 4, .. }),
            "{e:?}"
        );
        assert!(matches!(
            err("ODOM 0 0 0 0 0 0 inf h 1").kind,
            ParseErrorKind::NotFinite { .. }
        ));
    }

    proptest! {
        #[test]
        fn no_input_panics(line in "\\PC{0,300}") {
            let _ = parse_line(&line);
        }

        #[test]
        fn near_miss_laser_lines_do_not_panic(n in 0usize..20, k in 0usize..20, junk in "[ -~]{0,12}") {
            let _ = parse_line(&format!("{}{junk}", flaser(n, k, " 1 h 2")));
            let _ = parse_line(&format!("ROBOTLASER1 0 0 0 0 0 0 0 {n} {} {junk}", vec!["1"; k].join(" ")));
        }
    }
}
