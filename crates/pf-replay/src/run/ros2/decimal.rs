//! A bag's numbers read back as the decimals the recording was written from.
//!
//! A ROS 2 bag stores metres (float64 poses, float32 ranges) and quaternions, while the logs
//! it was made from state centimetres and headings as short decimals (`-94.234001`, `66`,
//! `-1.342158`). Multiplying by 100 or taking `atan2` of the quaternion gives a number within
//! an ulp or two of the recording's, but not always the same bits (about 13 % of the Wean
//! positions, 16 % of its headings and 14 % of its whole-cm ranges differ), and the filter
//! then drifts off the JSON replay of the same log after a few hundred scans.
//!
//! So each value is read back as the **shortest decimal (up to a few places) whose
//! conversion is exactly the bag's value**, the conversion being the one a converter does
//! (`cm / 100`, `(x_m as f32)`, the planar quaternion `(0, 0, sin(yaw/2), cos(yaw/2))`). A
//! decimal found that way converts to the very bits the bag holds, so nothing the bag states
//! is changed; only the choice among the numbers that give those bits is made the way the
//! recording made it. Where no short decimal fits (a robot's full-precision odometry) the
//! plain product is used, as before.

use pf_msgs::ros2::types::Quaternion;

/// Most decimal places tried for positions (cm) and headings (rad): robotlog writes 6, CARMEN
/// at most 6 (in metres, i.e. 4 in cm).
const MAX_POSE_DECIMALS: usize = 9;

/// Most decimal places tried for ranges, in metres (robotlog: 2, CARMEN: 2-3).
const MAX_RANGE_DECIMALS: usize = 6;

/// `10^i` for `i` in `0..=MAX_POSE_DECIMALS + 2` (exact in f64).
const POW10: [f64; 12] = [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11];

/// Integers beyond this are not exact in f64.
const EXACT_INTEGER: f64 = 9_007_199_254_740_992.0;

/// `n / 10^decimals` for the integer `n` nearest `value * 10^decimals`: the decimal with
/// `decimals` places nearest `value`, as parsing its text gives it (one correctly rounded
/// division of two exact numbers). `None` when `n` is not exact.
fn decimal_near(value: f64, decimals: usize) -> Option<f64> {
    let scale = POW10[decimals];
    let n = (value * scale).round();
    (n.abs() < EXACT_INTEGER).then(|| n / scale)
}

/// Centimetres of a position the bag states in metres: the shortest decimal `c` with
/// `c / 100 == x_m`, else `x_m * 100`.
pub fn cm_from_m(x_m: f64) -> f64 {
    let plain = x_m * 100.0;
    (0..=MAX_POSE_DECIMALS)
        .filter_map(|d| decimal_near(plain, d))
        .find(|c| c / 100.0 == x_m)
        .unwrap_or(plain)
}

/// The heading of a planar quaternion: the shortest decimal `yaw` whose
/// [`Quaternion::from_yaw`] is exactly `q`, else `q.yaw()`.
pub fn yaw_rad_of(q: &Quaternion) -> f64 {
    let plain = q.yaw();
    if q.x != 0.0 || q.y != 0.0 {
        return plain;
    }
    (0..=MAX_POSE_DECIMALS)
        .filter_map(|d| decimal_near(plain, d))
        .find(|&yaw| Quaternion::from_yaw(yaw) == *q)
        .unwrap_or(plain)
}

/// Centimetres of a float32 range in metres: the shortest decimal `d` (metres) with
/// `d as f32 == range_m`, then `d * 100` as f32 (what reading the decimal from a JSON
/// recording gives); else `range_m * 100`. Whole-cm ranges come back as whole cm.
pub fn range_cm_from_m(range_m: f32) -> f32 {
    let r = f64::from(range_m);
    (0..=MAX_RANGE_DECIMALS)
        .filter_map(|d| decimal_near(r, d))
        .find(|&d| d as f32 == range_m)
        .map_or((r * 100.0) as f32, |d| (d * 100.0) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn whole_cm_ranges_come_back_whole() {
        for cm in 0..=8191u32 {
            let m = (f64::from(cm) / 100.0) as f32;
            assert_eq!(range_cm_from_m(m), cm as f32, "{cm} cm");
        }
        // 15 cm is one the plain product misses.
        assert_ne!((f64::from((15.0f64 / 100.0) as f32) * 100.0) as f32, 15.0);
        assert_eq!(range_cm_from_m(f32::INFINITY), f32::INFINITY);
        assert!(range_cm_from_m(f32::NAN).is_nan());
    }

    #[test]
    fn mm_ranges_come_back_as_json_reads_them() {
        for mm in [1234u32, 81_910, 5, 999] {
            let text_m = f64::from(mm) / 1000.0;
            assert_eq!(range_cm_from_m(text_m as f32), (text_m * 100.0) as f32);
        }
    }

    #[test]
    fn robotlog_positions_and_headings_come_back_exactly() {
        // Values from robotdata1's first lines; among them ones the plain product misses.
        for text in [
            "-94.234001",
            "-139.953995",
            "-88.567719",
            "0.000000",
            "4100.5",
            "-0.07",
        ] {
            let cm: f64 = text.parse().unwrap();
            assert_eq!(cm_from_m(cm / 100.0), cm, "{text}");
        }
        let mut misses = 0;
        for i in 0..20_000 {
            let cm: f64 = format!("{:.6}", f64::from(i) * 0.123_457 - 1234.0)
                .parse()
                .unwrap();
            assert_eq!(cm_from_m(cm / 100.0), cm);
            misses += usize::from((cm / 100.0) * 100.0 != cm);
        }
        assert!(misses > 1000, "the plain product misses {misses} of 20000");
        for i in -3141..=3141 {
            let yaw = f64::from(i) / 1000.0 + 0.000_123;
            let yaw: f64 = format!("{yaw:.6}").parse().unwrap();
            assert_eq!(yaw_rad_of(&Quaternion::from_yaw(yaw)), yaw, "{yaw}");
        }
    }

    #[test]
    fn full_precision_values_are_left_as_the_plain_conversion() {
        let x_m = std::f64::consts::PI;
        assert_eq!(cm_from_m(x_m), x_m * 100.0);
        let q = Quaternion::from_yaw(1.0 / 3.0);
        assert_eq!(yaw_rad_of(&q), q.yaw());
        let tilted = Quaternion {
            x: 0.1,
            ..Quaternion::from_yaw(0.5)
        };
        assert_eq!(yaw_rad_of(&tilted), tilted.yaw());
    }
}
