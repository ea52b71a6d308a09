//! The filter's frame and the `map` frame. pf-core's grid has its cell (0, 0) corner at
//! (0, 0); a map whose origin is elsewhere (a ROS YAML map built from a CARMEN log has a
//! negative one) is handed to the filter as it is, and everything the filter writes in
//! `map` is moved by the map's origin here, at the one place where filter poses become
//! messages. Translating at this boundary (rather than giving pf-core's grid an origin)
//! keeps the grid, the ray casters, the range table and its cache key untouched: a table
//! depends only on the cells, which a translation does not change.

use pf_core::{Estimate, Pose2};

/// A translation from the filter's grid frame to the `map` frame, cm.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MapShift {
    /// `map` x of the grid's corner, cm.
    pub x_cm: f64,
    /// `map` y of the grid's corner, cm.
    pub y_cm: f64,
}

impl MapShift {
    /// The shift of a map whose cell (0, 0) corner is at `origin_m` in `map`.
    pub fn from_origin_m(origin_m: (f64, f64)) -> Self {
        Self {
            x_cm: origin_m.0 * 100.0,
            y_cm: origin_m.1 * 100.0,
        }
    }

    /// True for the zero shift (`wean.dat`, a recording's `/map`).
    pub fn is_zero(&self) -> bool {
        self.x_cm == 0.0 && self.y_cm == 0.0
    }

    /// A filter x, cm, in `map`. Exactly the input for the zero shift (so `-0.0` stays
    /// `-0.0` and outputs of origin-0 maps stay byte-identical).
    pub fn x(&self, x_cm: f64) -> f64 {
        if self.x_cm == 0.0 {
            x_cm
        } else {
            x_cm + self.x_cm
        }
    }

    /// A filter y, cm, in `map` (see [`MapShift::x`]).
    pub fn y(&self, y_cm: f64) -> f64 {
        if self.y_cm == 0.0 {
            y_cm
        } else {
            y_cm + self.y_cm
        }
    }

    /// A filter pose in `map`.
    pub fn pose(&self, p: Pose2) -> Pose2 {
        Pose2 {
            x_cm: self.x(p.x_cm),
            y_cm: self.y(p.y_cm),
            ..p
        }
    }

    /// A filter estimate in `map` (the covariance does not change under a translation).
    pub fn estimate(&self, e: Estimate) -> Estimate {
        Estimate {
            mean: self.pose(e.mean),
            best: self.pose(e.best),
            ..e
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_shift_keeps_negative_zero() {
        let s = MapShift::default();
        assert!(s.is_zero());
        assert_eq!(s.x(-0.0).to_bits(), (-0.0f64).to_bits());
    }

    #[test]
    fn shift_moves_the_pose_by_the_origin() {
        let s = MapShift::from_origin_m((-12.5, 3.0));
        let p = s.pose(Pose2::new(100.0, 50.0, 1.0));
        assert_eq!((p.x_cm, p.y_cm, p.theta_rad), (-1150.0, 350.0, 1.0));
    }
}
