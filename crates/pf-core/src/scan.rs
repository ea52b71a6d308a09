//! Where a planar laser's beams point: the scan geometry a recording carries.
//!
//! Beam `i` of a scan points at `start_angle_rad + i * angle_increment_rad`
//! relative to the laser's heading (counter-clockwise, REP-103), the way
//! `sensor_msgs/LaserScan` and `foxglove.LaserScan` lay out their ranges. The
//! filter takes the geometry from the recording instead of assuming one laser.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The angles of a scan's beams.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScanGeometry {
    /// Number of beams (ranges) in a scan.
    pub beams: usize,
    /// Angle of beam 0 relative to the laser heading, rad.
    pub start_angle_rad: f64,
    /// Angle between consecutive beams, rad (negative for a laser that sweeps clockwise).
    pub angle_increment_rad: f64,
}

impl ScanGeometry {
    /// A geometry from its parts.
    pub const fn new(beams: usize, start_angle_rad: f64, angle_increment_rad: f64) -> Self {
        Self {
            beams,
            start_angle_rad,
            angle_increment_rad,
        }
    }

    /// The CMU robotlog laser of the Wean Hall logs: 180 beams, one degree
    /// apart, beam 0 at -90 degrees (the last at +89 degrees).
    pub const fn wean() -> Self {
        Self::new(180, -PI / 2.0, PI / 180.0)
    }

    /// A geometry from the first and last beam's angles (inclusive, as
    /// `foxglove.LaserScan` stores them). One beam gets a zero increment.
    pub fn from_start_end(beams: usize, start_angle_rad: f64, end_angle_rad: f64) -> Self {
        let increment = if beams > 1 {
            (end_angle_rad - start_angle_rad) / (beams - 1) as f64
        } else {
            0.0
        };
        Self::new(beams, start_angle_rad, increment)
    }

    /// Angle of beam `i` relative to the laser heading, rad.
    #[inline]
    pub fn beam_angle_rad(&self, i: usize) -> f64 {
        self.start_angle_rad + i as f64 * self.angle_increment_rad
    }

    /// True if `other` has as many beams and each points within `tol_rad` of
    /// this one's (the first and the last within it: the angles are linear).
    pub fn same_beams(&self, other: &Self, tol_rad: f64) -> bool {
        self.beams == other.beams
            && (self.start_angle_rad - other.start_angle_rad).abs() <= tol_rad
            && (self.end_angle_rad() - other.end_angle_rad()).abs() <= tol_rad
    }

    /// Angle of the last beam relative to the laser heading, rad.
    pub fn end_angle_rad(&self) -> f64 {
        self.beam_angle_rad(self.beams.saturating_sub(1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wean_laser_spans_minus_90_to_plus_89_degrees() {
        let g = ScanGeometry::wean();
        assert_eq!(g.beam_angle_rad(0), -PI / 2.0);
        assert!(g.beam_angle_rad(90).abs() < 1e-15);
        assert!((g.end_angle_rad() - 89f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn same_beams_compares_every_angle() {
        let w = ScanGeometry::wean();
        let stored = ScanGeometry::from_start_end(180, -PI / 2.0, w.end_angle_rad() + 1e-12);
        assert!(stored.same_beams(&w, 1e-9) && stored != w);
        assert!(!ScanGeometry::from_start_end(180, -PI / 2.0, PI / 2.0).same_beams(&w, 1e-9));
        assert!(
            !ScanGeometry::new(181, w.start_angle_rad, w.angle_increment_rad).same_beams(&w, 1.0)
        );
    }

    #[test]
    fn from_start_end_is_inclusive() {
        let g = ScanGeometry::from_start_end(361, -PI / 2.0, PI / 2.0);
        assert!((g.angle_increment_rad - PI / 360.0).abs() < 1e-15);
        assert!((g.end_angle_rad() - PI / 2.0).abs() < 1e-12);
        assert_eq!(
            ScanGeometry::from_start_end(1, 0.3, 0.3).angle_increment_rad,
            0.0
        );
    }
}
