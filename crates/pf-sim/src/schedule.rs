//! When the simulated sensors report: two independent streams (odometry and laser) with
//! jittered periods and occasional missing odometry readings, in whole microseconds.

use rand::Rng;

use super::params::TimingParams;

/// Which sensor reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Sensor {
    /// An odometry (`O`) reading.
    Odometry,
    /// A laser (`L`) reading.
    Laser,
}

/// One reading's time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Event {
    /// Time, us since the start.
    pub time_us: u64,
    /// Which reading.
    pub sensor: Sensor,
}

impl Event {
    /// Time, s.
    pub fn time_s(&self) -> f64 {
        self.time_us as f64 * 1e-6
    }
}

fn us(s: f64) -> u64 {
    (s * 1e6).round().max(0.0) as u64
}

/// Every reading in `[0, duration_s]`, sorted by time (odometry first at equal times). Each
/// stream starts within its first period, like the Wean logs (first readings at 0.03-0.7 s).
pub fn schedule(timing: &TimingParams, duration_s: f64, rng: &mut impl Rng) -> Vec<Event> {
    let end_us = us(duration_s);
    let mut events = Vec::new();
    let jitter = |rng: &mut dyn rand::RngCore| {
        if timing.jitter_s > 0.0 {
            rng.random_range(-timing.jitter_s..=timing.jitter_s)
        } else {
            0.0
        }
    };
    for (sensor, period_s) in [
        (Sensor::Odometry, timing.odometry_period_s),
        (Sensor::Laser, timing.scan_period_s),
    ] {
        let mut t_s = rng.random_range(0.0..period_s);
        while us(t_s) <= end_us {
            let dropped = sensor == Sensor::Odometry
                && !events.is_empty()
                && rng.random_bool(timing.odometry_drop_probability);
            if !dropped {
                events.push(Event {
                    time_us: us(t_s),
                    sensor,
                });
            }
            t_s += period_s + jitter(rng);
        }
    }
    events.sort();
    events.dedup_by(|b, a| a.time_us == b.time_us && a.sensor == b.sensor);
    events
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn rates_match_the_periods() {
        let timing = TimingParams::default();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let events = schedule(&timing, 100.0, &mut rng);
        let odom = events
            .iter()
            .filter(|e| e.sensor == Sensor::Odometry)
            .count();
        let laser = events.len() - odom;
        // 100 s / 0.07 s with 10% dropped; 100 s / 0.2 s.
        assert!((1200..1360).contains(&odom), "{odom}");
        assert!((490..510).contains(&laser), "{laser}");
        assert!(events.windows(2).all(|w| w[0] <= w[1]));
        assert!(events.last().unwrap().time_us <= 100_000_000);
        assert!(events[0].time_us < 200_000);
    }

    #[test]
    fn same_seed_same_schedule() {
        let timing = TimingParams::default();
        let a = schedule(&timing, 10.0, &mut ChaCha8Rng::seed_from_u64(9));
        let b = schedule(&timing, 10.0, &mut ChaCha8Rng::seed_from_u64(9));
        assert_eq!(a, b);
    }
}
