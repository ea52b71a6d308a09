//! The laser mount of a ROS 2 bag in the plane, and what it does to a scan's beams.
//!
//! pf-core models a laser `laser_offset_cm` straight ahead of the robot centre whose beams
//! point at the scan geometry's angles relative to the robot heading. A TF mount
//! `base_link -> laser` maps onto that as: its forward offset becomes `laser_offset_cm`, its
//! heading is added to every beam angle, and a laser mounted upside down (its z axis pointing
//! down, a roll of pi) sees the world mirrored: its beam at angle `b` points at `-b` in
//! `base_link`, so its ranges are reversed and its angles mirrored, giving a geometry that
//! sweeps counter-clockwise like any other. A sideways offset has no place in pf-core's
//! model; it is reported so the caller can warn.

use pf_core::ScanGeometry;

use super::tf::Rigid;

/// A laser whose z axis is within this of straight up or down (cosine) is taken as level.
const LEVEL_COS: f64 = 0.999;

/// A `sensor_msgs/LaserScan` whose `angle_max` is within this of `angle_min + (n - 1) *
/// angle_increment` is laid out from `angle_min` to `angle_max` (both as stored, so that a
/// mirrored geometry is exactly the mirror); otherwise from `angle_min` by the increment.
const CONSISTENT_END_RAD: f64 = 1e-4;

/// A scan geometry within this of [`ScanGeometry::wean`] is taken as exactly it: the ROS
/// message stores its angles as float32, ~1e-7 rad off, which would move beams across a
/// heading bin of the range table.
pub const SNAP_TO_WEAN_F32_RAD: f64 = 1e-6;

/// The planar laser mount, from `base_link -> laser frame`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LaserMount {
    /// Forward offset of the laser from `base_link`, cm (pf-core's `laser_offset_cm`).
    pub forward_cm: f64,
    /// Sideways offset (left positive), cm; pf-core cannot model it.
    pub left_cm: f64,
    /// Where the laser's x axis points in `base_link`, rad.
    pub heading_rad: f64,
    /// The laser's z axis points down (rolled by pi): beam order is reversed.
    pub upside_down: bool,
}

impl LaserMount {
    /// The mount of `base_from_laser`; an error (in words) for a laser not level.
    pub fn from_rigid(base_from_laser: &Rigid) -> Result<Self, String> {
        let z = base_from_laser.rotate([0.0, 0.0, 1.0]);
        if z[2].abs() < LEVEL_COS {
            return Err(format!(
                "the laser is tilted: its z axis is ({:.3}, {:.3}, {:.3}) in base_link; a 2-D \
                 laser must be level (z up) or upside down (z down)",
                z[0], z[1], z[2]
            ));
        }
        let x = base_from_laser.rotate([1.0, 0.0, 0.0]);
        let t = base_from_laser.translation_m;
        Ok(Self {
            forward_cm: t[0] * 100.0,
            left_cm: t[1] * 100.0,
            heading_rad: x[1].atan2(x[0]),
            upside_down: z[2] < 0.0,
        })
    }

    /// The beams of a scan of `beams` ranges with the message's `angle_min`, `angle_max`
    /// and `angle_increment` (laser frame), in `base_link`, and whether its ranges must be
    /// reversed to match them.
    pub fn geometry(
        &self,
        beams: usize,
        angle_min: f32,
        angle_max: f32,
        angle_increment: f32,
    ) -> (ScanGeometry, bool) {
        let (min, max, inc) = (
            f64::from(angle_min),
            f64::from(angle_max),
            f64::from(angle_increment),
        );
        let last = beams.saturating_sub(1) as f64;
        let end = if (min + last * inc - max).abs() <= CONSISTENT_END_RAD {
            max
        } else {
            min + last * inc
        };
        let h = self.heading_rad;
        // Adding a zero heading must leave the angles' bits alone.
        let turn = |a: f64| if h == 0.0 { a } else { a + h };
        let geometry = if self.upside_down {
            ScanGeometry::from_start_end(beams, turn(-end), turn(-min))
        } else {
            ScanGeometry::from_start_end(beams, turn(min), turn(end))
        };
        let wean = ScanGeometry::wean();
        let geometry = if geometry.same_beams(&wean, SNAP_TO_WEAN_F32_RAD) {
            wean
        } else {
            geometry
        };
        (geometry, self.upside_down)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn rigid(x: f64, y: f64, roll: f64, yaw: f64) -> Rigid {
        let (cr, sr) = ((roll / 2.0).cos(), (roll / 2.0).sin());
        let (cy, sy) = ((yaw / 2.0).cos(), (yaw / 2.0).sin());
        Rigid::new([x, y, 0.3], [sr * cy, sr * sy, cr * sy, cr * cy]).unwrap()
    }

    #[test]
    fn a_level_laser_ahead_keeps_its_angles() {
        let m = LaserMount::from_rigid(&rigid(0.25, 0.0, 0.0, 0.0)).unwrap();
        assert!((m.forward_cm - 25.0).abs() < 1e-12 && m.left_cm.abs() < 1e-12);
        assert!(!m.upside_down && m.heading_rad == 0.0);
        let (g, reversed) = m.geometry(181, -1.5, 1.5, 3.0 / 180.0);
        assert!(!reversed);
        assert_eq!(g, ScanGeometry::from_start_end(181, -1.5, 1.5));
    }

    #[test]
    fn the_wean_laser_from_float32_angles_is_the_wean_laser() {
        let m = LaserMount::from_rigid(&rigid(0.25, 0.0, 0.0, 0.0)).unwrap();
        let w = ScanGeometry::wean();
        let (g, _) = m.geometry(
            180,
            w.start_angle_rad as f32,
            w.end_angle_rad() as f32,
            w.angle_increment_rad as f32,
        );
        assert_eq!(g, w);
    }

    #[test]
    fn an_upside_down_laser_mirrors_its_beams() {
        let m = LaserMount::from_rigid(&rigid(0.1, 0.0, PI, 0.0)).unwrap();
        assert!(m.upside_down && m.heading_rad.abs() < 1e-12, "{m:?}");
        let inc = (PI / 180.0) as f32;
        // Reported from -angle_max to -angle_min of the level laser, reversed.
        let (g, reversed) = m.geometry(181, -(PI / 2.0) as f32, (PI / 2.0) as f32, inc);
        assert!(reversed);
        let level = LaserMount::from_rigid(&rigid(0.1, 0.0, 0.0, 0.0)).unwrap();
        let (l, _) = level.geometry(181, -(PI / 2.0) as f32, (PI / 2.0) as f32, inc);
        assert_eq!(g, l, "a symmetric laser upside down has the same beams");
        let (g, _) = m.geometry(181, -1.0, 2.0, (3.0 / 180.0) as f32);
        assert_eq!((g.start_angle_rad, g.end_angle_rad()), (-2.0, 1.0));
    }

    #[test]
    fn a_turned_laser_turns_its_beams_and_a_tilted_one_is_refused() {
        let m = LaserMount::from_rigid(&rigid(-0.1, 0.05, 0.0, PI)).unwrap();
        assert!((m.heading_rad.abs() - PI).abs() < 1e-12);
        assert!((m.forward_cm + 10.0).abs() < 1e-9 && (m.left_cm - 5.0).abs() < 1e-9);
        let (g, _) = m.geometry(3, -0.5, 0.5, 0.5);
        assert!((g.start_angle_rad - (m.heading_rad - 0.5)).abs() < 1e-12);
        let tilted = LaserMount::from_rigid(&rigid(0.0, 0.0, 0.5, 0.0)).unwrap_err();
        assert!(tilted.contains("tilted"), "{tilted}");
    }

    #[test]
    fn an_inconsistent_angle_max_is_replaced_by_the_increment() {
        let m = LaserMount::from_rigid(&Rigid::IDENTITY).unwrap();
        // A driver that sets angle_max = angle_min + n * increment.
        let (g, _) = m.geometry(4, 0.0, 4.0, 1.0);
        assert_eq!(g, ScanGeometry::new(4, 0.0, 1.0));
    }
}
