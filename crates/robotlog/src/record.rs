//! The two record types of a robotlog file and their canonical text form.

use std::fmt::{self, Write as _};

/// Number of range readings in an `L` record.
pub const LASER_BEAMS: usize = 180;
/// Fields of an `O` line: `O x y theta ts`.
pub const ODOMETRY_FIELDS: usize = 5;
/// Fields of an `L` line: `L x y theta xl yl thetal r1..r180 ts`.
pub const LASER_FIELDS: usize = 8 + LASER_BEAMS;

/// A planar pose in the robot's odometry frame, in robotlog units.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose {
    pub x_cm: f64,
    pub y_cm: f64,
    pub theta_rad: f64,
}

/// An `O` line: the robot's odometry pose at time `ts_secs` (0 at the start of the run).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Odometry {
    pub pose: Pose,
    pub ts_secs: f64,
}

/// An `L` line: one laser scan with the robot and laser poses interpolated to its time.
#[derive(Clone, Debug, PartialEq)]
pub struct Laser {
    /// The robot's pose in the odometry frame.
    pub robot: Pose,
    /// The laser's pose in the odometry frame (about 25 cm ahead of the robot's centre).
    pub laser: Pose,
    /// Ranges in cm, beam `i` at `-90 + i` degrees (right to left, counter-clockwise).
    pub ranges_cm: [f64; LASER_BEAMS],
    pub ts_secs: f64,
}

/// One record of a robotlog file.
#[derive(Clone, Debug, PartialEq)]
pub enum Record {
    Odometry(Odometry),
    /// Boxed: a scan is 1.5 kB, an odometry record 32 bytes.
    Laser(Box<Laser>),
}

impl Record {
    /// The record's timestamp in seconds.
    pub fn ts_secs(&self) -> f64 {
        match self {
            Self::Odometry(o) => o.ts_secs,
            Self::Laser(l) => l.ts_secs,
        }
    }

    /// The robot pose of the record (odometry pose, or the robot pose of a scan).
    pub fn robot_pose(&self) -> Pose {
        match self {
            Self::Odometry(o) => o.pose,
            Self::Laser(l) => l.robot,
        }
    }

    /// The record letter, `O` or `L`.
    pub fn letter(&self) -> char {
        match self {
            Self::Odometry(_) => 'O',
            Self::Laser(_) => 'L',
        }
    }

    /// Appends the canonical text of the record (no line terminator) to `out`.
    ///
    /// Canonical means the way the Wean Hall logs are written: fields separated by one space,
    /// poses and timestamps with six decimals (C's `%f`), ranges as integers when they are
    /// whole numbers (six decimals otherwise). Every line of the five Wean logs is canonical,
    /// so for them printing the parsed record reproduces the file byte for byte; other
    /// spellings (`1e2`, `+5`, tabs) parse fine and the reader keeps their text, see
    /// [`crate::Entry::text`].
    pub fn write_canonical(&self, out: &mut String) {
        // Writing to a String cannot fail.
        let _ = self.write_canonical_fmt(out);
    }

    fn write_canonical_fmt(&self, out: &mut String) -> fmt::Result {
        match self {
            Self::Odometry(o) => {
                out.push('O');
                write_pose(out, &o.pose)?;
                write!(out, " {:.6}", o.ts_secs)
            }
            Self::Laser(l) => {
                out.push('L');
                write_pose(out, &l.robot)?;
                write_pose(out, &l.laser)?;
                for &r in l.ranges_cm.iter() {
                    write_range(out, r)?;
                }
                write!(out, " {:.6}", l.ts_secs)
            }
        }
    }

    /// Whether `text` is exactly the canonical text of the record
    /// ([`Record::write_canonical`]), decided without printing. `text` must be the line
    /// the record was parsed from ([`crate::Entry::is_canonical`] pairs them for you):
    /// then its spelling alone settles it. Conservative: it may say `false` for a
    /// canonical line (six-decimal fields of magnitude 2^32 or more), never `true` for
    /// one that is not. The converter and the simulator leave out the text of canonical
    /// records (their fields rebuild it) and keep it for the rest.
    pub fn is_canonical_text(&self, text: &str) -> bool {
        let (letter, rest) = text.as_bytes().split_at_checked(1).unwrap_or_default();
        if letter != [self.letter() as u8] {
            return false;
        }
        let mut t = Tokens(rest);
        let canonical = match self {
            Self::Odometry(o) => {
                let p = &o.pose;
                t.fixed6(p.x_cm) && t.fixed6(p.y_cm) && t.fixed6(p.theta_rad) && t.fixed6(o.ts_secs)
            }
            Self::Laser(l) => {
                [&l.robot, &l.laser]
                    .iter()
                    .all(|p| t.fixed6(p.x_cm) && t.fixed6(p.y_cm) && t.fixed6(p.theta_rad))
                    && l.ranges_cm.iter().all(|&r| t.range(r))
                    && t.fixed6(l.ts_secs)
            }
        };
        canonical && t.0.is_empty()
    }

    /// The canonical text of the record, see [`Record::write_canonical`].
    pub fn to_canonical(&self) -> String {
        let mut s = String::with_capacity(match self {
            Self::Odometry(_) => 48,
            Self::Laser(_) => 900,
        });
        self.write_canonical(&mut s);
        s
    }
}

impl fmt::Display for Record {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.to_canonical())
    }
}

fn write_pose(out: &mut String, p: &Pose) -> fmt::Result {
    write!(out, " {:.6} {:.6} {:.6}", p.x_cm, p.y_cm, p.theta_rad)
}

/// Whole ranges below 2^53 print exactly as integers. (`r as i64` rather than `fract`,
/// which is a libm call on baseline x86-64; the same for these magnitudes.)
fn is_whole_range(r: f64) -> bool {
    r.abs() < 9.0e15 && (r as i64) as f64 == r
}

/// The fields after the record letter, each after exactly one space.
struct Tokens<'a>(&'a [u8]);

impl<'a> Tokens<'a> {
    fn next(&mut self) -> Option<&'a [u8]> {
        let rest = self.0.strip_prefix(b" ")?;
        let end = rest.iter().position(|&b| b == b' ').unwrap_or(rest.len());
        let (token, rest) = rest.split_at(end);
        self.0 = rest;
        Some(token)
    }

    /// The next field is `v` printed with `{:.6}`.
    fn fixed6(&mut self, v: f64) -> bool {
        self.next().is_some_and(|t| is_fixed6(t, v))
    }

    /// The next field is range `r` as [`write_range`] prints it.
    fn range(&mut self, r: f64) -> bool {
        self.next().is_some_and(|t| {
            if is_whole_range(r) {
                is_integer(t)
            } else {
                is_fixed6(t, r)
            }
        })
    }
}

/// `t` is how `{}` prints an `i64`: `0`, or digits without a leading zero, maybe after `-`.
fn is_integer(t: &[u8]) -> bool {
    match t {
        [b'0'] => true,
        [b'-', b'1'..=b'9', rest @ ..] | [b'1'..=b'9', rest @ ..] => {
            rest.iter().all(u8::is_ascii_digit)
        }
        _ => false,
    }
}

/// `t` is how `{:.6}` prints `v`, where `v` was parsed from `t`. For `t` of that shape
/// (optional `-`, an integer part without a leading zero, six decimals) the nearest double
/// `v` lies within half an ulp of the decimal, less than half of 1e-6 when |v| < 2^32, so
/// rounding `v` to six decimals gives `t` back.
fn is_fixed6(t: &[u8], v: f64) -> bool {
    let Some((int, frac)) = t.split_at_checked(t.len().wrapping_sub(7)) else {
        return false;
    };
    v.abs() < 4_294_967_296.0
        && frac[0] == b'.'
        && frac[1..].iter().all(u8::is_ascii_digit)
        && (is_integer(int) || int == b"-0")
}

fn write_range(out: &mut String, r: f64) -> fmt::Result {
    if is_whole_range(r) {
        write!(out, " {}", r as i64)
    } else {
        write!(out, " {r:.6}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn odometry_prints_like_the_wean_logs() {
        let r = Record::Odometry(Odometry {
            pose: Pose {
                x_cm: 49.021999,
                y_cm: 19.049999,
                theta_rad: -2.857103,
            },
            ts_secs: 0.0,
        });
        assert_eq!(r.to_canonical(), "O 49.021999 19.049999 -2.857103 0.000000");
    }

    #[test]
    fn laser_ranges_print_as_integers_when_whole() {
        let mut ranges_cm = [66.0; LASER_BEAMS];
        ranges_cm[1] = 12.5;
        let r = Record::Laser(Box::new(Laser {
            robot: Pose {
                x_cm: 1.0,
                y_cm: 2.0,
                theta_rad: 3.0,
            },
            laser: Pose {
                x_cm: 4.0,
                y_cm: 5.0,
                theta_rad: 6.0,
            },
            ranges_cm,
            ts_secs: 0.025466,
        }));
        let text = r.to_canonical();
        assert!(text.starts_with(
            "L 1.000000 2.000000 3.000000 4.000000 5.000000 6.000000 66 12.500000 66 "
        ));
        assert!(text.ends_with(" 66 0.025466"));
        assert_eq!(text.split(' ').count(), LASER_FIELDS);
    }
}
