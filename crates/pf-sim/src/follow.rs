//! Driving a planned polyline: moderate corners become arcs (turning while driving, as the
//! Wean robot mostly does), sharp ones (or arcs that would come too close to a wall) become
//! stops with a turn in place. Speeds along the whole leg are planned with a forward and a
//! backward pass so that the acceleration limit holds everywhere and the robot is at rest at
//! both ends and at every turn in place.

use pf_core::Pose2;
use pf_core::pose::normalize_angle;

use super::profile::SpeedProfile;
use super::trajectory::Trajectory;

/// How a leg is driven.
#[derive(Clone, Copy, Debug)]
pub struct FollowConfig {
    /// Top speed, cm/s.
    pub speed_cm_s: f64,
    /// Linear acceleration, cm/s^2.
    pub accel_cm_s2: f64,
    /// Top turn rate, rad/s.
    pub turn_rate_rad_s: f64,
    /// Angular acceleration, rad/s^2.
    pub turn_accel_rad_s2: f64,
    /// Radius of a corner's arc, cm (smaller when the segments are short).
    pub arc_radius_cm: f64,
    /// Corners turning more than this are taken in place, rad.
    pub arc_max_turn_rad: f64,
    /// Turn rate limit while driving an arc, rad/s (sets the arc's speed).
    pub arc_rate_rad_s: f64,
}

/// Arcs tighter than this are taken as turns in place instead, cm.
const MIN_ARC_RADIUS_CM: f64 = 15.0;
/// The slowest speed an arc is driven at, cm/s.
const MIN_ARC_SPEED_CM_S: f64 = 2.0;

#[derive(Clone, Copy, Debug)]
enum Piece {
    Straight {
        length_cm: f64,
    },
    Arc {
        delta_rad: f64,
        radius_cm: f64,
        max_speed_cm_s: f64,
    },
    TurnInPlace {
        heading_rad: f64,
    },
}

/// The points of an arc starting at `start` (for the clearance check).
fn arc_points(start: Pose2, delta_rad: f64, radius_cm: f64) -> Vec<(f64, f64)> {
    let mut t = Trajectory::new(start);
    t.arc(delta_rad, radius_cm, 1.0);
    (0..=8)
        .map(|k| t.pose_at(t.end_s() * k as f64 / 8.0))
        .map(|p| (p.x_cm, p.y_cm))
        .collect()
}

/// Appends driving through `points` (the first is where the robot is) to `traj`;
/// `is_clear(x, y)` says whether the robot may be at a point.
pub fn follow(
    traj: &mut Trajectory,
    points: &[(f64, f64)],
    cfg: &FollowConfig,
    is_clear: impl Fn(f64, f64) -> bool,
) {
    let mut pts: Vec<(f64, f64)> = Vec::with_capacity(points.len());
    for &p in points {
        if pts
            .last()
            .is_none_or(|q: &(f64, f64)| (p.0 - q.0).hypot(p.1 - q.1) >= 1.0)
        {
            pts.push(p);
        }
    }
    if pts.len() < 2 {
        return;
    }
    let n = pts.len() - 1;
    let heading: Vec<f64> = (0..n)
        .map(|i| (pts[i + 1].1 - pts[i].1).atan2(pts[i + 1].0 - pts[i].0))
        .collect();
    let length: Vec<f64> = (0..n)
        .map(|i| (pts[i + 1].0 - pts[i].0).hypot(pts[i + 1].1 - pts[i].1))
        .collect();

    // Corners: an arc (tangent length, piece) or a turn in place.
    let mut corners: Vec<(f64, Piece)> = Vec::with_capacity(n.saturating_sub(1));
    for j in 1..n {
        let delta = normalize_angle(heading[j] - heading[j - 1]);
        let half_tan = (0.5 * delta.abs()).tan();
        let mut radius = cfg.arc_radius_cm;
        if half_tan > 1e-9 {
            radius = radius.min(0.45 * length[j - 1].min(length[j]) / half_tan);
        }
        let tangent = radius * half_tan;
        let (s, c) = heading[j - 1].sin_cos();
        let start = Pose2::new(
            pts[j].0 - tangent * c,
            pts[j].1 - tangent * s,
            heading[j - 1],
        );
        let arc_ok = delta.abs() <= cfg.arc_max_turn_rad
            && radius >= MIN_ARC_RADIUS_CM
            && arc_points(start, delta, radius)
                .iter()
                .all(|&(x, y)| is_clear(x, y));
        corners.push(if arc_ok {
            let max_speed_cm_s = (cfg.arc_rate_rad_s * radius).min(cfg.speed_cm_s);
            (
                tangent,
                Piece::Arc {
                    delta_rad: delta,
                    radius_cm: radius,
                    max_speed_cm_s,
                },
            )
        } else {
            (
                0.0,
                Piece::TurnInPlace {
                    heading_rad: heading[j],
                },
            )
        });
    }
    let mut pieces = vec![Piece::TurnInPlace {
        heading_rad: heading[0],
    }];
    for i in 0..n {
        let before = if i > 0 { corners[i - 1].0 } else { 0.0 };
        let after = if i + 1 < n { corners[i].0 } else { 0.0 };
        pieces.push(Piece::Straight {
            length_cm: (length[i] - before - after).max(0.0),
        });
        if i + 1 < n {
            pieces.push(corners[i].1);
        }
    }

    // Boundary speeds: pieces[k] runs from speed[k] to speed[k + 1].
    let mut speed = vec![cfg.speed_cm_s; pieces.len() + 1];
    speed[0] = 0.0;
    speed[pieces.len()] = 0.0;
    let a = cfg.accel_cm_s2;
    for (k, piece) in pieces.iter().enumerate() {
        match *piece {
            Piece::TurnInPlace { .. } => {
                speed[k] = 0.0;
                speed[k + 1] = 0.0;
            }
            Piece::Arc { max_speed_cm_s, .. } => {
                speed[k] = speed[k].min(max_speed_cm_s);
                speed[k + 1] = speed[k + 1].min(max_speed_cm_s);
            }
            Piece::Straight { .. } => {}
        }
    }
    for k in 0..pieces.len() {
        speed[k + 1] = speed[k + 1].min(match pieces[k] {
            Piece::Straight { length_cm } => (speed[k] * speed[k] + 2.0 * a * length_cm).sqrt(),
            _ => speed[k],
        });
    }
    for k in (0..pieces.len()).rev() {
        speed[k] = speed[k].min(match pieces[k] {
            Piece::Straight { length_cm } => {
                (speed[k + 1] * speed[k + 1] + 2.0 * a * length_cm).sqrt()
            }
            _ => speed[k + 1],
        });
    }

    for (k, piece) in pieces.iter().enumerate() {
        match *piece {
            Piece::TurnInPlace { heading_rad } => {
                traj.turn_to(heading_rad, cfg.turn_rate_rad_s, cfg.turn_accel_rad_s2)
            }
            Piece::Straight { length_cm } => traj.straight(SpeedProfile::new(
                length_cm,
                speed[k],
                speed[k + 1],
                cfg.speed_cm_s,
                a,
            )),
            Piece::Arc {
                delta_rad,
                radius_cm,
                ..
            } => traj.arc(delta_rad, radius_cm, speed[k].max(MIN_ARC_SPEED_CM_S)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> FollowConfig {
        FollowConfig {
            speed_cm_s: 40.0,
            accel_cm_s2: 40.0,
            turn_rate_rad_s: 0.7,
            turn_accel_rad_s2: 1.2,
            arc_radius_cm: 80.0,
            arc_max_turn_rad: 100f64.to_radians(),
            arc_rate_rad_s: 0.5,
        }
    }

    /// Samples the trajectory every 10 ms: (max speed, max speed change per step).
    fn motion_limits(t: &Trajectory) -> (f64, f64) {
        let dt = 0.01;
        let steps = (t.end_s() / dt) as usize;
        let mut prev_v = 0.0;
        let (mut vmax, mut dvmax) = (0.0f64, 0.0f64);
        for k in 0..steps {
            let (a, b) = (t.pose_at(k as f64 * dt), t.pose_at((k + 1) as f64 * dt));
            let v = (b.x_cm - a.x_cm).hypot(b.y_cm - a.y_cm) / dt;
            vmax = vmax.max(v);
            dvmax = dvmax.max((v - prev_v).abs());
            prev_v = v;
        }
        (vmax, dvmax)
    }

    #[test]
    fn a_right_angle_becomes_an_arc_and_speeds_stay_smooth() {
        let mut t = Trajectory::new(Pose2::new(0.0, 0.0, 0.0));
        follow(
            &mut t,
            &[(0.0, 0.0), (500.0, 0.0), (500.0, 500.0)],
            &config(),
            |_, _| true,
        );
        let end = t.end_pose();
        assert!(
            (end.x_cm - 500.0).abs() < 1e-6 && (end.y_cm - 500.0).abs() < 1e-6,
            "{end:?}"
        );
        assert!((end.theta_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        let (vmax, dvmax) = motion_limits(&t);
        assert!(vmax <= 40.0 + 1e-6, "{vmax}");
        // 40 cm/s^2 over 10 ms is 0.4 cm/s; the arc's chord sampling adds a little.
        assert!(dvmax < 0.6, "{dvmax}");
        // It never stops at the corner: the slowest moment after the start is the arc speed.
        let mid = t.pose_at(t.end_s() / 2.0);
        let later = t.pose_at(t.end_s() / 2.0 + 0.1);
        assert!((later.x_cm - mid.x_cm).hypot(later.y_cm - mid.y_cm) > 1.0);
        // The arc cuts the corner: no point comes within 20 cm of (500, 0).
        for k in 0..=1000 {
            let p = t.pose_at(t.end_s() * k as f64 / 1000.0);
            assert!((p.x_cm - 500.0).hypot(p.y_cm) > 20.0, "{p:?}");
        }
    }

    #[test]
    fn sharp_or_blocked_corners_turn_in_place() {
        // A U-turn (180 degrees) cannot be an arc.
        let mut t = Trajectory::new(Pose2::new(0.0, 0.0, 0.0));
        follow(
            &mut t,
            &[(0.0, 0.0), (300.0, 0.0), (0.0, 1.0)],
            &config(),
            |_, _| true,
        );
        let corner = t.pose_at(t.end_s() / 2.0);
        assert!(
            (corner.x_cm - 300.0).abs() < 1.0,
            "stops at the corner: {corner:?}"
        );
        // A right angle whose arc would leave the free space is taken in place too.
        let mut t = Trajectory::new(Pose2::new(0.0, 0.0, 0.0));
        follow(
            &mut t,
            &[(0.0, 0.0), (500.0, 0.0), (500.0, 500.0)],
            &config(),
            |x, y| x <= 500.0 && y <= 0.0 || x >= 499.9,
        );
        let passes_corner = (0..=1000).any(|k| {
            let p = t.pose_at(t.end_s() * k as f64 / 1000.0);
            (p.x_cm - 500.0).hypot(p.y_cm) < 1e-6
        });
        assert!(passes_corner);
    }
}
