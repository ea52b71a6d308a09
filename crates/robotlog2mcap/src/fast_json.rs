//! Hand-written JSON for the two big messages of a scan, `foxglove.LaserScan` and
//! `robotlog.Laser`: 360 of the ~400 numbers of every `L` record are ranges, and printing a
//! whole number of centimetres as digits (`66`, or `0.66` m) is several times faster than
//! the general float printer. The result parses to exactly the message that
//! [`messages::scan`] and [`messages::raw_laser`] build (the reference; tested below).
//! Together with presized buffers it cut the CPU time of converting robotdata2.log from 78
//! to 63 ms (`benches/RESULTS.md`).

use crate::messages::{self, SCAN_END_ANGLE_RAD, SCAN_START_ANGLE_RAD};
use pf_msgs::foxglove::{Pose, Timestamp};
use pf_msgs::frames;
use robotlog::{Laser, write_u64};

/// Largest whole number printed as digits: below 2^53 every integer is exact.
const MAX_EXACT: f64 = 9.0e15;

/// `r` is a whole number in `0..MAX_EXACT` (`r as u64` rather than `fract`, which is a
/// libm call on baseline x86-64).
fn whole(r: f64) -> bool {
    (0.0..MAX_EXACT).contains(&r) && (r as u64) as f64 == r
}

/// Appends the `foxglove.LaserScan` JSON of `l` (see [`messages::scan`]).
pub fn scan(l: &Laser, time_ns: u64, out: &mut Vec<u8>) -> serde_json::Result<()> {
    out.extend_from_slice(b"{\"timestamp\":");
    serde_json::to_writer(&mut *out, &Timestamp::from_ns(time_ns))?;
    out.extend_from_slice(b",\"frame_id\":");
    serde_json::to_writer(&mut *out, frames::LASER)?;
    out.extend_from_slice(b",\"pose\":");
    serde_json::to_writer(&mut *out, &Pose::default())?;
    out.extend_from_slice(b",\"start_angle\":");
    serde_json::to_writer(&mut *out, &SCAN_START_ANGLE_RAD)?;
    out.extend_from_slice(b",\"end_angle\":");
    serde_json::to_writer(&mut *out, &SCAN_END_ANGLE_RAD)?;
    out.extend_from_slice(b",\"ranges\":[");
    for (i, &r_cm) in l.ranges_cm.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        if whole(r_cm) {
            centi(r_cm as u64, out);
        } else {
            serde_json::to_writer(&mut *out, &messages::m(r_cm))?;
        }
    }
    out.extend_from_slice(b"],\"intensities\":[]}");
    Ok(())
}

/// Appends the `robotlog.Laser` JSON of `l` with its line, if not empty (see
/// [`messages::raw_laser`]).
pub fn raw_laser(l: &Laser, line: &str, out: &mut Vec<u8>) -> serde_json::Result<()> {
    let fields = [
        ("{\"x_cm\":", l.robot.x_cm),
        (",\"y_cm\":", l.robot.y_cm),
        (",\"theta_rad\":", l.robot.theta_rad),
        (",\"laser_x_cm\":", l.laser.x_cm),
        (",\"laser_y_cm\":", l.laser.y_cm),
        (",\"laser_theta_rad\":", l.laser.theta_rad),
    ];
    for (key, value) in fields {
        out.extend_from_slice(key.as_bytes());
        serde_json::to_writer(&mut *out, &value)?;
    }
    out.extend_from_slice(b",\"ranges_cm\":[");
    for (i, &r_cm) in l.ranges_cm.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        if whole(r_cm) {
            write_u64(r_cm as u64, out);
        } else {
            serde_json::to_writer(&mut *out, &r_cm)?;
        }
    }
    out.extend_from_slice(b"],\"ts_s\":");
    serde_json::to_writer(&mut *out, &l.ts_secs)?;
    if !line.is_empty() {
        out.extend_from_slice(b",\"line\":");
        serde_json::to_writer(&mut *out, line)?;
    }
    out.push(b'}');
    Ok(())
}

/// `n / 100` as a decimal: `66` -> `0.66`, `530` -> `5.3`, `100` -> `1`. The text is the
/// exact value n/100, so it parses to the same double as `n as f64 / 100.0`.
fn centi(n: u64, out: &mut Vec<u8>) {
    write_u64(n / 100, out);
    let cents = (n % 100) as u8;
    if cents != 0 {
        out.push(b'.');
        out.push(b'0' + cents / 10);
        if !cents.is_multiple_of(10) {
            out.push(b'0' + cents % 10);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pf_msgs::custom::RawLaser;
    use pf_msgs::foxglove::LaserScan;
    use proptest::prelude::*;
    use robotlog::{LASER_BEAMS, Pose as LogPose};

    fn laser(ranges: &[f64]) -> Laser {
        let mut ranges_cm = [0.0; LASER_BEAMS];
        ranges_cm.copy_from_slice(ranges);
        Laser {
            robot: LogPose {
                x_cm: -94.234001,
                y_cm: -139.953995,
                theta_rad: -1.342158,
            },
            laser: LogPose {
                x_cm: -88.567719,
                y_cm: -164.303391,
                theta_rad: -1.342158,
            },
            ranges_cm,
            ts_secs: 0.025466,
        }
    }

    fn check(l: &Laser, time_ns: u64) {
        let mut fast = Vec::new();
        scan(l, time_ns, &mut fast).unwrap();
        let decoded: LaserScan = serde_json::from_slice(&fast).unwrap();
        assert_eq!(decoded, messages::scan(l, time_ns));
        let mut fast = Vec::new();
        raw_laser(l, "L \"quoted\"\\", &mut fast).unwrap();
        let decoded: RawLaser = serde_json::from_slice(&fast).unwrap();
        assert_eq!(decoded, messages::raw_laser(l, "L \"quoted\"\\"));
        // A canonical record carries no line at all.
        let mut fast = Vec::new();
        raw_laser(l, "", &mut fast).unwrap();
        assert!(!String::from_utf8_lossy(&fast).contains("line"));
        let decoded: RawLaser = serde_json::from_slice(&fast).unwrap();
        assert_eq!(decoded, messages::raw_laser(l, ""));
    }

    #[test]
    fn centimetres_print_as_exact_metres() {
        let mut out = Vec::new();
        for n in [0, 5, 10, 66, 100, 530, 8183, 123_456_789] {
            out.clear();
            centi(n, &mut out);
            let text = std::str::from_utf8(&out).unwrap();
            assert_eq!(text.parse::<f64>().unwrap(), n as f64 / 100.0, "{text}");
        }
        out.clear();
        centi(530, &mut out);
        assert_eq!(out, b"5.3");
    }

    #[test]
    fn the_fast_json_equals_the_reference_messages() {
        let mut ranges: Vec<f64> = (0..LASER_BEAMS).map(|i| (i * 47) as f64).collect();
        ranges[3] = 12.5;
        ranges[4] = 8183.0;
        check(&laser(&ranges), 25_466_000);
    }

    proptest! {
        #[test]
        fn any_scan_encodes_to_the_reference(
            ranges in proptest::collection::vec(
                prop_oneof![(0u32..100_000).prop_map(f64::from), 0.0f64..1e6], LASER_BEAMS),
            time_ns in 0u64..4_000_000_000_000_000_000,
        ) {
            check(&laser(&ranges), time_ns);
        }
    }
}
