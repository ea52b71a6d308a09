//! The true motion as a function of time: straight drives and turns in place with trapezoidal
//! speed profiles, pauses, and (for the kidnap scenario) a teleport.

use pf_core::Pose2;
use pf_core::pose::normalize_angle;

/// What the robot does during one segment.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    Pause,
    /// Turn in place by `delta_rad` (signed).
    Turn {
        delta_rad: f64,
    },
    /// Drive straight ahead (the profile holds the length, cm).
    Drive,
}

/// One segment: starts at `start` at `t0_s`, ends at `t1_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Segment {
    t0_s: f64,
    t1_s: f64,
    start: Pose2,
    kind: Kind,
    profile: Trapezoid,
}

/// A trapezoidal (or triangular) velocity profile covering `distance` (any unit).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Trapezoid {
    distance: f64,
    peak: f64,
    accel: f64,
    t_accel: f64,
    t_total: f64,
}

impl Trapezoid {
    fn new(distance: f64, max_speed: f64, accel: f64) -> Self {
        let d = distance.abs();
        if d <= 0.0 {
            return Self {
                distance: 0.0,
                peak: 0.0,
                accel,
                t_accel: 0.0,
                t_total: 0.0,
            };
        }
        let (peak, t_accel, t_total) = if d >= max_speed * max_speed / accel {
            let t_accel = max_speed / accel;
            (
                max_speed,
                t_accel,
                2.0 * t_accel + (d - max_speed * t_accel) / max_speed,
            )
        } else {
            let peak = (d * accel).sqrt();
            (peak, peak / accel, 2.0 * peak / accel)
        };
        Self {
            distance: d,
            peak,
            accel,
            t_accel,
            t_total,
        }
    }

    /// Distance covered after `tau` seconds.
    fn at(&self, tau: f64) -> f64 {
        let tau = tau.clamp(0.0, self.t_total);
        if tau < self.t_accel {
            0.5 * self.accel * tau * tau
        } else if tau <= self.t_total - self.t_accel {
            0.5 * self.accel * self.t_accel * self.t_accel + self.peak * (tau - self.t_accel)
        } else {
            let rest = self.t_total - tau;
            self.distance - 0.5 * self.accel * rest * rest
        }
    }
}

impl Segment {
    fn pose_at(&self, t_s: f64) -> Pose2 {
        let s = self.profile.at(t_s - self.t0_s);
        let p = self.start;
        match self.kind {
            Kind::Pause => p,
            Kind::Turn { delta_rad } => Pose2::new(
                p.x_cm,
                p.y_cm,
                normalize_angle(p.theta_rad + s.copysign(delta_rad)),
            ),
            Kind::Drive => {
                let (sin, cos) = p.theta_rad.sin_cos();
                Pose2::new(p.x_cm + s * cos, p.y_cm + s * sin, p.theta_rad)
            }
        }
    }

    /// The pose at `t1_s` (exact at a full segment's end: the profile ends on its distance).
    fn end_pose(&self) -> Pose2 {
        self.pose_at(self.t1_s)
    }
}

/// A piecewise trajectory, built segment by segment.
#[derive(Clone, Debug)]
pub struct Trajectory {
    start: Pose2,
    segments: Vec<Segment>,
    /// Times at which the pose jumps (kidnaps); the new pose holds from that time on.
    jumps_s: Vec<f64>,
}

impl Trajectory {
    /// A robot standing at `start` at time 0.
    pub fn new(start: Pose2) -> Self {
        Self {
            start,
            segments: Vec::new(),
            jumps_s: Vec::new(),
        }
    }

    /// The end time of the last segment, s.
    pub fn end_s(&self) -> f64 {
        self.segments.last().map_or(0.0, |s| s.t1_s)
    }

    /// The pose at the end of the last segment.
    pub fn end_pose(&self) -> Pose2 {
        self.segments.last().map_or(self.start, Segment::end_pose)
    }

    fn push(&mut self, kind: Kind, profile: Trapezoid) {
        let t0_s = self.end_s();
        let start = self.end_pose();
        self.segments.push(Segment {
            t0_s,
            t1_s: t0_s + profile.t_total,
            start,
            kind,
            profile,
        });
    }

    /// Stands still for `duration_s`.
    pub fn pause(&mut self, duration_s: f64) {
        if duration_s > 0.0 {
            let profile = Trapezoid {
                t_total: duration_s,
                ..Trapezoid::new(0.0, 1.0, 1.0)
            };
            self.push(Kind::Pause, profile);
        }
    }

    /// Turns in place to face `heading_rad` (the short way round).
    pub fn turn_to(&mut self, heading_rad: f64, rate_rad_s: f64, accel_rad_s2: f64) {
        let delta_rad = normalize_angle(heading_rad - self.end_pose().theta_rad);
        if delta_rad.abs() > 1e-9 {
            self.push(
                Kind::Turn { delta_rad },
                Trapezoid::new(delta_rad, rate_rad_s, accel_rad_s2),
            );
        }
    }

    /// Turns to face `(x_cm, y_cm)`, then drives straight there.
    pub fn drive_to(
        &mut self,
        target: (f64, f64),
        speed_cm_s: f64,
        accel_cm_s2: f64,
        turn: (f64, f64),
    ) {
        let p = self.end_pose();
        let (dx, dy) = (target.0 - p.x_cm, target.1 - p.y_cm);
        let length_cm = dx.hypot(dy);
        if length_cm < 1e-6 {
            return;
        }
        self.turn_to(dy.atan2(dx), turn.0, turn.1);
        self.push(
            Kind::Drive,
            Trapezoid::new(length_cm, speed_cm_s, accel_cm_s2),
        );
    }

    /// Cuts the trajectory at `t_s`: the robot stops dead there (an emergency stop).
    pub fn truncate_at(&mut self, t_s: f64) {
        self.segments.retain(|s| s.t0_s < t_s);
        self.jumps_s.retain(|&j| j < t_s);
        if let Some(last) = self.segments.last_mut() {
            last.t1_s = last.t1_s.min(t_s);
        }
    }

    /// From the current end time on, the robot stands at `pose` (carried there).
    pub fn teleport(&mut self, pose: Pose2) {
        let t = self.end_s();
        self.jumps_s.push(t);
        let profile = Trapezoid {
            t_total: 0.0,
            ..Trapezoid::new(0.0, 1.0, 1.0)
        };
        self.segments.push(Segment {
            t0_s: t,
            t1_s: t,
            start: pose,
            kind: Kind::Pause,
            profile,
        });
    }

    /// True if a teleport happens in `(t0_s, t1_s]`.
    pub fn jumps_between(&self, t0_s: f64, t1_s: f64) -> bool {
        self.jumps_s.iter().any(|&j| j > t0_s && j <= t1_s)
    }

    /// The teleport times, s.
    pub fn jumps_s(&self) -> &[f64] {
        &self.jumps_s
    }

    /// The true pose at time `t_s` (the start before 0, the end pose after the end).
    pub fn pose_at(&self, t_s: f64) -> Pose2 {
        // The last segment starting at or before t (zero-length teleport segments win ties).
        let i = self.segments.partition_point(|s| s.t0_s <= t_s);
        if i == 0 {
            return self.start;
        }
        let s = &self.segments[i - 1];
        if t_s >= s.t1_s {
            s.end_pose()
        } else {
            s.pose_at(t_s)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn trapezoid_reaches_the_distance_smoothly() {
        let long = Trapezoid::new(400.0, 40.0, 40.0);
        assert!(
            (long.t_total - 11.0).abs() < 1e-12,
            "1 s up, 9 s cruise, 1 s down"
        );
        assert_eq!(long.at(0.0), 0.0);
        assert!((long.at(1.0) - 20.0).abs() < 1e-12);
        assert!((long.at(long.t_total) - 400.0).abs() < 1e-12);
        let short = Trapezoid::new(10.0, 40.0, 40.0);
        assert!((short.peak - 20.0).abs() < 1e-12, "triangular");
        assert!((short.at(short.t_total) - 10.0).abs() < 1e-12);
        let mut prev = 0.0;
        for k in 0..=100 {
            let s = long.at(k as f64 * 0.11);
            assert!(s >= prev && s - prev <= 40.0 * 0.11 + 1e-9);
            prev = s;
        }
    }

    #[test]
    fn drive_turn_and_pose_at() {
        let mut t = Trajectory::new(Pose2::new(0.0, 0.0, 0.0));
        t.drive_to((100.0, 0.0), 40.0, 40.0, (0.5, 1.0));
        t.drive_to((100.0, 100.0), 40.0, 40.0, (0.5, 1.0));
        let end = t.end_pose();
        assert!((end.x_cm - 100.0).abs() < 1e-9 && (end.y_cm - 100.0).abs() < 1e-9);
        assert!((end.theta_rad - FRAC_PI_2).abs() < 1e-12);
        assert_eq!(t.pose_at(-1.0), Pose2::new(0.0, 0.0, 0.0));
        let mid = t.pose_at(t.end_s() + 5.0);
        assert_eq!(mid, end);
        // During the turn the robot stays at (100, 0).
        let turn_mid = t.pose_at(3.5 + 1.5);
        assert!(
            (turn_mid.x_cm - 100.0).abs() < 1e-9 && turn_mid.y_cm.abs() < 1e-9,
            "{turn_mid:?}"
        );
    }

    #[test]
    fn truncate_and_teleport() {
        let mut t = Trajectory::new(Pose2::new(0.0, 0.0, 0.0));
        t.drive_to((1000.0, 0.0), 40.0, 40.0, (0.5, 1.0));
        let at = t.pose_at(5.0);
        t.truncate_at(5.0);
        assert!((t.end_s() - 5.0).abs() < 1e-12);
        assert_eq!(t.end_pose(), at);
        t.pause(1.0);
        t.teleport(Pose2::new(-50.0, 7.0, 1.0));
        t.pause(1.0);
        assert_eq!(t.pose_at(5.5), at);
        assert_eq!(t.pose_at(6.0), Pose2::new(-50.0, 7.0, 1.0));
        assert!(t.jumps_between(5.9, 6.0) && !t.jumps_between(6.0, 6.5));
    }
}
