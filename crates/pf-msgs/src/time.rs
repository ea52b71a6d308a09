/// Seconds (as in robotlog `ts`) to nanoseconds, rounded to the nearest nanosecond.
/// Negative and non-finite inputs map to 0: MCAP times are unsigned.
pub fn ns_from_secs(secs: f64) -> u64 {
    if secs.is_finite() && secs > 0.0 {
        (secs * 1e9).round() as u64
    } else {
        0
    }
}

/// Nanoseconds to seconds.
pub fn secs_from_ns(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robotlog_timestamps_round_trip_to_the_microsecond() {
        for ts in [0.025863, 134.998162, 240.284176, 1e-6] {
            let back = secs_from_ns(ns_from_secs(ts));
            assert!((back - ts).abs() < 1e-9, "{ts} -> {back}");
        }
        assert_eq!(ns_from_secs(-1.0), 0);
        assert_eq!(ns_from_secs(f64::NAN), 0);
    }
}
