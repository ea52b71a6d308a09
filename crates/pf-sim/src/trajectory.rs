//! The true motion as a function of time: straight drives, arcs (turning while driving),
//! turns in place and pauses, each with its speed profile, and (for the kidnap scenario) a
//! teleport.

use pf_core::Pose2;
use pf_core::pose::normalize_angle;

use super::profile::SpeedProfile;

/// What the robot does during one segment.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    Pause,
    /// Turn in place by `delta_rad` (signed); the profile is over the angle.
    Turn {
        delta_rad: f64,
    },
    /// Drive straight ahead; the profile is over the length (cm).
    Straight,
    /// Drive along a circle of `radius_cm`, turning by `delta_rad` (positive: left); the
    /// profile is over the arc length.
    Arc {
        delta_rad: f64,
        radius_cm: f64,
    },
}

/// One segment: starts at `start` at `t0_s`, ends at `t1_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Segment {
    t0_s: f64,
    t1_s: f64,
    start: Pose2,
    kind: Kind,
    profile: SpeedProfile,
}

impl Segment {
    fn pose_at(&self, t_s: f64) -> Pose2 {
        let s = self.profile.at(t_s.min(self.t1_s) - self.t0_s);
        let p = self.start;
        match self.kind {
            Kind::Pause => p,
            Kind::Turn { delta_rad } => Pose2::new(
                p.x_cm,
                p.y_cm,
                normalize_angle(p.theta_rad + s.copysign(delta_rad)),
            ),
            Kind::Straight => {
                let (sin, cos) = p.theta_rad.sin_cos();
                Pose2::new(p.x_cm + s * cos, p.y_cm + s * sin, p.theta_rad)
            }
            Kind::Arc {
                delta_rad,
                radius_cm,
            } => {
                let turned = (s / radius_cm).copysign(delta_rad);
                let theta = p.theta_rad + turned;
                // Chord from the start: length 2 r sin(turned / 2) along the mean heading.
                let chord = 2.0 * radius_cm * (0.5 * turned).sin().abs();
                let mean = p.theta_rad + 0.5 * turned;
                Pose2::new(
                    p.x_cm + chord * mean.cos(),
                    p.y_cm + chord * mean.sin(),
                    normalize_angle(theta),
                )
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

    fn push(&mut self, kind: Kind, profile: SpeedProfile) {
        if profile.duration_s() <= 0.0 {
            return;
        }
        let t0_s = self.end_s();
        let start = self.end_pose();
        self.segments.push(Segment {
            t0_s,
            t1_s: t0_s + profile.duration_s(),
            start,
            kind,
            profile,
        });
    }

    /// Stands still for `duration_s`.
    pub fn pause(&mut self, duration_s: f64) {
        self.push(Kind::Pause, SpeedProfile::still(duration_s));
    }

    /// Turns in place to face `heading_rad` (the short way round), from rest to rest.
    pub fn turn_to(&mut self, heading_rad: f64, rate_rad_s: f64, accel_rad_s2: f64) {
        let delta_rad = normalize_angle(heading_rad - self.end_pose().theta_rad);
        if delta_rad.abs() > 1e-9 {
            let profile = SpeedProfile::rest_to_rest(delta_rad, rate_rad_s, accel_rad_s2);
            self.push(Kind::Turn { delta_rad }, profile);
        }
    }

    /// Drives straight ahead with the given profile (over cm).
    pub fn straight(&mut self, profile: SpeedProfile) {
        self.push(Kind::Straight, profile);
    }

    /// Drives along an arc of `radius_cm` turning by `delta_rad`, at constant `speed_cm_s`.
    pub fn arc(&mut self, delta_rad: f64, radius_cm: f64, speed_cm_s: f64) {
        if radius_cm > 0.0 && delta_rad != 0.0 {
            let profile = SpeedProfile::constant(radius_cm * delta_rad.abs(), speed_cm_s);
            self.push(
                Kind::Arc {
                    delta_rad,
                    radius_cm,
                },
                profile,
            );
        }
    }

    /// Turns to face `(x_cm, y_cm)`, then drives straight there, from rest to rest.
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
        self.straight(SpeedProfile::rest_to_rest(
            length_cm,
            speed_cm_s,
            accel_cm_s2,
        ));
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
        let profile = SpeedProfile::still(0.0);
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
        // The last segment starting at or before t (a zero-length teleport wins ties).
        let i = self.segments.partition_point(|s| s.t0_s <= t_s);
        if i == 0 {
            return self.start;
        }
        self.segments[i - 1].pose_at(t_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    #[test]
    fn drive_turn_and_pose_at() {
        let mut t = Trajectory::new(Pose2::new(0.0, 0.0, 0.0));
        t.drive_to((100.0, 0.0), 40.0, 40.0, (0.5, 1.0));
        t.drive_to((100.0, 100.0), 40.0, 40.0, (0.5, 1.0));
        let end = t.end_pose();
        assert!((end.x_cm - 100.0).abs() < 1e-9 && (end.y_cm - 100.0).abs() < 1e-9);
        assert!((end.theta_rad - FRAC_PI_2).abs() < 1e-12);
        assert_eq!(t.pose_at(-1.0), Pose2::new(0.0, 0.0, 0.0));
        assert_eq!(t.pose_at(t.end_s() + 5.0), end);
        // During the turn (it starts at 3.5 s) the robot stays at (100, 0).
        let turn_mid = t.pose_at(3.5 + 1.5);
        assert!(
            (turn_mid.x_cm - 100.0).abs() < 1e-9 && turn_mid.y_cm.abs() < 1e-9,
            "{turn_mid:?}"
        );
    }

    #[test]
    fn arcs_follow_the_circle() {
        // A left quarter circle of 100 cm from the origin facing +x ends at (100, 100) facing +y.
        let mut t = Trajectory::new(Pose2::new(0.0, 0.0, 0.0));
        t.arc(FRAC_PI_2, 100.0, 25.0);
        let end = t.end_pose();
        assert!(
            (end.x_cm - 100.0).abs() < 1e-9 && (end.y_cm - 100.0).abs() < 1e-9,
            "{end:?}"
        );
        assert!((end.theta_rad - FRAC_PI_2).abs() < 1e-12);
        assert!((t.end_s() - 100.0 * FRAC_PI_2 / 25.0).abs() < 1e-9);
        // Every point is 100 cm from the centre (0, 100).
        for k in 0..=10 {
            let p = t.pose_at(t.end_s() * k as f64 / 10.0);
            assert!((p.x_cm.hypot(p.y_cm - 100.0) - 100.0).abs() < 1e-9);
        }
        // A right turn mirrors it.
        let mut r = Trajectory::new(Pose2::new(0.0, 0.0, 0.0));
        r.arc(-PI, 50.0, 25.0);
        let e = r.end_pose();
        assert!(
            e.x_cm.abs() < 1e-9 && (e.y_cm + 100.0).abs() < 1e-9,
            "{e:?}"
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
