//! Speed along a segment: accelerate from a start speed, cruise, decelerate to an end speed,
//! with a bounded acceleration (a trapezoid, or a triangle when the segment is short).

/// A speed profile covering `distance` (cm or rad) in `duration_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpeedProfile {
    distance: f64,
    v0: f64,
    v1: f64,
    peak: f64,
    accel: f64,
    t_accel: f64,
    t_cruise: f64,
    duration_s: f64,
}

impl SpeedProfile {
    /// From rest to rest.
    pub fn rest_to_rest(distance: f64, max_speed: f64, accel: f64) -> Self {
        Self::new(distance, 0.0, 0.0, max_speed, accel)
    }

    /// From speed `v0` to `v1` (both at most `max_speed`) over `distance`. If the distance is
    /// too short to change speed that much, the end speed is what the acceleration allows.
    pub fn new(distance: f64, v0: f64, v1: f64, max_speed: f64, accel: f64) -> Self {
        let d = distance.abs();
        let v0 = v0.clamp(0.0, max_speed);
        let v1 = v1
            .clamp(0.0, (v0 * v0 + 2.0 * accel * d).sqrt())
            .min(max_speed);
        let v0 = v0.min((v1 * v1 + 2.0 * accel * d).sqrt());
        if d <= 0.0 {
            return Self::constant(0.0, v0.max(v1));
        }
        let peak = ((2.0 * accel * d + v0 * v0 + v1 * v1) / 2.0)
            .sqrt()
            .min(max_speed)
            .max(v0.max(v1));
        let t_accel = (peak - v0) / accel;
        let t_decel = (peak - v1) / accel;
        let d_ramps =
            (peak * peak - v0 * v0) / (2.0 * accel) + (peak * peak - v1 * v1) / (2.0 * accel);
        let t_cruise = if peak > 0.0 {
            ((d - d_ramps) / peak).max(0.0)
        } else {
            0.0
        };
        Self {
            distance: d,
            v0,
            v1,
            peak,
            accel,
            t_accel,
            t_cruise,
            duration_s: t_accel + t_cruise + t_decel,
        }
    }

    /// Constant `speed` over `distance`.
    pub fn constant(distance: f64, speed: f64) -> Self {
        let d = distance.abs();
        let duration_s = if speed > 0.0 { d / speed } else { 0.0 };
        Self {
            distance: d,
            v0: speed,
            v1: speed,
            peak: speed,
            accel: 1.0,
            t_accel: 0.0,
            t_cruise: duration_s,
            duration_s,
        }
    }

    /// Standing still for `duration_s`.
    pub fn still(duration_s: f64) -> Self {
        Self {
            duration_s,
            t_cruise: duration_s,
            ..Self::constant(0.0, 0.0)
        }
    }

    /// Length of the profile, s.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// Speed at its end (unit of the profile's speeds).
    pub fn end_speed(&self) -> f64 {
        self.v1
    }

    /// Distance covered after `tau` seconds (the full distance from `duration_s` on).
    pub fn at(&self, tau: f64) -> f64 {
        if tau >= self.duration_s {
            return self.distance;
        }
        let tau = tau.max(0.0);
        if tau < self.t_accel {
            self.v0 * tau + 0.5 * self.accel * tau * tau
        } else if tau < self.t_accel + self.t_cruise {
            let d_accel = self.v0 * self.t_accel + 0.5 * self.accel * self.t_accel * self.t_accel;
            d_accel + self.peak * (tau - self.t_accel)
        } else {
            let rest = self.duration_s - tau;
            self.distance - (self.v1 * rest + 0.5 * self.accel * rest * rest)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rest_to_rest_trapezoid_and_triangle() {
        let long = SpeedProfile::rest_to_rest(400.0, 40.0, 40.0);
        assert!(
            (long.duration_s() - 11.0).abs() < 1e-12,
            "1 s up, 9 s cruise, 1 s down"
        );
        assert_eq!(long.at(0.0), 0.0);
        assert!((long.at(1.0) - 20.0).abs() < 1e-12);
        assert_eq!(long.at(long.duration_s()), 400.0);
        let short = SpeedProfile::rest_to_rest(10.0, 40.0, 40.0);
        assert!((short.peak - 20.0).abs() < 1e-12, "triangular");
        assert!((short.at(short.duration_s() - 1e-12) - 10.0).abs() < 1e-9);
    }

    #[test]
    fn moving_ends_are_continuous_and_monotone() {
        let p = SpeedProfile::new(200.0, 20.0, 10.0, 40.0, 40.0);
        assert!((p.at(1e-6) - 20.0 * 1e-6).abs() < 1e-9, "starts at 20 cm/s");
        let eps = 1e-6;
        let end_speed = (p.at(p.duration_s()) - p.at(p.duration_s() - eps)) / eps;
        assert!((end_speed - 10.0).abs() < 1e-3, "{end_speed}");
        let mut prev = 0.0;
        for k in 0..=200 {
            let s = p.at(k as f64 * p.duration_s() / 200.0);
            assert!(s >= prev - 1e-12 && s <= 200.0 + 1e-9);
            prev = s;
        }
        // Too short to stop from 40 cm/s: the start speed is lowered to what can stop.
        let q = SpeedProfile::new(5.0, 40.0, 0.0, 40.0, 40.0);
        assert!((q.v0 - 20.0).abs() < 1e-9);
        assert!((q.at(q.duration_s() - 1e-12) - 5.0).abs() < 1e-9);
    }
}
