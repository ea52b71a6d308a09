//! Where a scan's beams point: stated by `RAWLASERn`/`ROBOTLASERn`, inferred for the
//! old-format `FLASER`/`RLASER`, which carry only a beam count.
//!
//! The inference follows how CARMEN's laser driver fills its configuration: the first beam
//! is at `-fov / 2` and neighbouring beams are `resolution` apart. `FLASER` lines state
//! neither, so the field of view is taken as 180 degrees (every SICK LMS/PLS of the Radish
//! logs) and the resolution from the count: an even count spans the field of view without
//! its far edge (180 beams: -90, -89, ..., +89 degrees; 360: -90, -89.5, ..., +89.5), an odd
//! count includes both edges (181: -90 .. +90 in 1 degree steps; 361: in half degrees).
//! `PARAM laser_front_laser_fov` (radians, or degrees when above 2 pi) and
//! `laser_front_laser_resolution` (degrees) replace either guess where a log states them
//! (`rear` for `RLASER`), `laser_front_laser_flipped 1` reverses the beam order, and a
//! [`GeometryOverride`] from the command line replaces both.

use crate::message::{Laser, LaserKind};
use std::f64::consts::{PI, TAU};

/// Where a scan's beams point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanGeometry {
    /// Bearing of the first beam in the laser frame, rad (counter-clockwise, 0 ahead).
    pub start_angle_rad: f64,
    /// Angle from one beam to the next, rad (negative for a flipped laser).
    pub angle_step_rad: f64,
    pub beams: usize,
    /// Readings at or beyond this are "no return", m, where the log says.
    pub max_range_m: Option<f64>,
    pub source: GeometrySource,
}

impl ScanGeometry {
    /// Bearing of the last beam, rad.
    pub fn end_angle_rad(&self) -> f64 {
        self.start_angle_rad + self.angle_step_rad * self.beams.saturating_sub(1) as f64
    }
}

/// Where a [`ScanGeometry`] came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GeometrySource {
    /// The message states it (`RAWLASERn`, `ROBOTLASERn`).
    Message,
    /// Inferred from the beam count, with whatever `PARAM` lines said.
    Inferred { from_params: bool },
    /// Given on the command line.
    Override,
}

/// A geometry for the old-format lasers given by the user.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GeometryOverride {
    /// Field of view, rad: the first beam is at `-fov / 2`.
    pub fov_rad: Option<f64>,
    /// Angle between beams, rad.
    pub step_rad: Option<f64>,
}

/// Why no geometry could be given.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{beams} beams {angle_step_deg} degrees apart span more than a full turn")]
pub struct GeometryError {
    pub beams: usize,
    pub angle_step_deg: f64,
}

/// What the `PARAM` lines seen so far say about the front (0) and rear (1) laser.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LaserParams {
    fov_rad: [Option<f64>; 2],
    resolution_rad: [Option<f64>; 2],
    flipped: [bool; 2],
    max_range_m: [Option<f64>; 2],
}

impl LaserParams {
    /// Takes note of one `PARAM name value`; returns whether it concerns laser geometry.
    pub fn observe(&mut self, name: &str, value: &str) -> bool {
        let (side, key) = if let Some(k) = name.strip_prefix("laser_front_laser_") {
            (0, k)
        } else if let Some(k) = name.strip_prefix("laser_rear_laser_") {
            (1, k)
        } else {
            match name {
                "robot_front_laser_max" => (0, "max"),
                "robot_rear_laser_max" => (1, "max"),
                _ => return false,
            }
        };
        let number = robotlog::parse_f64(value).filter(|v| v.is_finite() && *v > 0.0);
        match key {
            "fov" => {
                self.fov_rad[side] = number.map(|v| if v > TAU + 1e-3 { v.to_radians() } else { v })
            }
            "resolution" => self.resolution_rad[side] = number.map(f64::to_radians),
            "flipped" => self.flipped[side] = value == "1" || value == "on",
            "max" => self.max_range_m[side] = number,
            _ => return false,
        }
        true
    }

    /// The geometry of `laser`.
    pub fn geometry(
        &self,
        laser: &Laser,
        user: &GeometryOverride,
    ) -> Result<ScanGeometry, GeometryError> {
        let beams = laser.ranges_m.len();
        if let Some(c) = &laser.config {
            return Ok(ScanGeometry {
                start_angle_rad: c.start_angle_rad,
                angle_step_rad: c.angular_resolution_rad,
                beams,
                max_range_m: Some(c.max_range_m),
                source: GeometrySource::Message,
            });
        }
        let side = usize::from(laser.kind == LaserKind::Rear);
        let from_user = user.fov_rad.is_some() || user.step_rad.is_some();
        let fov_param = self.fov_rad[side];
        let step_param = self.resolution_rad[side];
        let fov = user.fov_rad.or(fov_param).unwrap_or(PI);
        let step = user.step_rad.or(step_param).unwrap_or(if beams % 2 == 1 {
            fov / (beams.max(2) - 1) as f64
        } else {
            fov / beams.max(1) as f64
        });
        if step.abs() * beams.saturating_sub(1) as f64 > TAU + 1e-9 {
            return Err(GeometryError {
                beams,
                angle_step_deg: step.to_degrees(),
            });
        }
        let (start, step) = if self.flipped[side] {
            (fov / 2.0, -step)
        } else {
            (-fov / 2.0, step)
        };
        Ok(ScanGeometry {
            start_angle_rad: start,
            angle_step_rad: step,
            beams,
            max_range_m: self.max_range_m[side],
            source: if from_user {
                GeometrySource::Override
            } else {
                GeometrySource::Inferred {
                    from_params: fov_param.is_some() || step_param.is_some(),
                }
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flaser(beams: usize) -> Laser {
        Laser {
            kind: LaserKind::Front,
            config: None,
            ranges_m: vec![1.0; beams],
            remissions: Vec::new(),
            laser_pose: None,
            robot_pose: None,
            robot_extra: None,
        }
    }

    fn degrees(g: &ScanGeometry) -> (f64, f64, f64) {
        let r = |v: f64| (v.to_degrees() * 1e9).round() / 1e9;
        (
            r(g.start_angle_rad),
            r(g.angle_step_rad),
            r(g.end_angle_rad()),
        )
    }

    #[test]
    fn the_four_radish_counts_give_the_known_fans() {
        let p = LaserParams::default();
        let none = GeometryOverride::default();
        let g = |n| degrees(&p.geometry(&flaser(n), &none).unwrap());
        assert_eq!(g(180), (-90.0, 1.0, 89.0));
        assert_eq!(g(181), (-90.0, 1.0, 90.0));
        assert_eq!(g(360), (-90.0, 0.5, 89.5));
        assert_eq!(g(361), (-90.0, 0.5, 90.0));
    }

    #[test]
    fn params_and_the_command_line_override_the_guess() {
        let mut p = LaserParams::default();
        assert!(p.observe("laser_front_laser_fov", "100"));
        assert!(p.observe("laser_front_laser_resolution", "0.25"));
        assert!(!p.observe("robot_length", "0.5"));
        let g = p
            .geometry(&flaser(401), &GeometryOverride::default())
            .unwrap();
        assert_eq!(degrees(&g), (-50.0, 0.25, 50.0));
        assert_eq!(g.source, GeometrySource::Inferred { from_params: true });
        let user = GeometryOverride {
            fov_rad: Some(PI),
            step_rad: Some(1f64.to_radians()),
        };
        let g = p.geometry(&flaser(181), &user).unwrap();
        assert_eq!(
            (degrees(&g), g.source),
            ((-90.0, 1.0, 90.0), GeometrySource::Override)
        );
        assert!(p.observe("laser_front_laser_flipped", "1"));
        let g = p.geometry(&flaser(181), &user).unwrap();
        assert_eq!(degrees(&g), (90.0, -1.0, -90.0));
        p.observe("laser_front_laser_resolution", "5");
        assert!(
            p.geometry(&flaser(100), &GeometryOverride::default())
                .is_err()
        );
    }
}
