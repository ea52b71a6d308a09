//! Which beams of a scan say something about the range model, and what the map expected for
//! them: ray cast with pf-core's `cast_ray` from the laser pose the run estimated.
//!
//! A beam is used when
//! - its reading and its expected range are both below the max range (and above
//!   [`BeamRules::min_range_cm`]);
//! - the surface it hits is one flat piece of wall: two more rays, [`BeamRules::lateral_cm`]
//!   either side at the hit, land on a line through the beam's own hit (within
//!   [`BeamRules::collinear_cm`]). That drops corners, door frames, edges where the beam
//!   passes one obstacle and hits another, and gives the surface's direction;
//! - it meets that surface at most [`BeamRules::max_incidence_rad`] from head on (grazing
//!   beams change range wildly with a tiny angle error);
//! - its residual is within [`BeamRules::gate_cm`] plus [`BeamRules::gate_fraction`] of the
//!   range (people, clutter and the map's missing furniture are not what we measure).
//!
//! A scan is used only when it is well localized: at least [`BeamRules::min_agreement`] of
//! its candidate beams are within [`BeamRules::agreement_cm`] of the expected range.

use pf_core::{OccupancyGrid, Pose2, ScanGeometry, cast_ray};

/// The thresholds of beam and scan selection (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeamRules {
    /// Shortest usable expected range, cm. Default 30.
    pub min_range_cm: f64,
    /// Distance, at the hit, of the two side rays that find the surface, cm. Default 30.
    pub lateral_cm: f64,
    /// How far the beam's hit may lie off the line through the side hits, cm. Default 6.
    pub collinear_cm: f64,
    /// Largest incidence angle, rad. Default 65 degrees.
    pub max_incidence_rad: f64,
    /// Residual gate: `gate_cm + gate_fraction * expected`. Defaults 60 cm and 0.03.
    pub gate_cm: f64,
    /// See `gate_cm`.
    pub gate_fraction: f64,
    /// A beam agrees when its residual is within this, cm. Default 30.
    pub agreement_cm: f64,
    /// Share of agreeing candidate beams for a scan to count as well localized. Default 0.7.
    pub min_agreement: f64,
    /// Fewest candidate beams for a scan to count. Default 20.
    pub min_beams: usize,
}

impl Default for BeamRules {
    fn default() -> Self {
        Self {
            min_range_cm: 30.0,
            lateral_cm: 30.0,
            collinear_cm: 6.0,
            max_incidence_rad: 65f64.to_radians(),
            gate_cm: 60.0,
            gate_fraction: 0.03,
            agreement_cm: 30.0,
            min_agreement: 0.7,
            min_beams: 20,
        }
    }
}

/// One usable beam.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Beam {
    /// Beam angle in the laser's frame, rad.
    pub angle_rad: f64,
    /// Range the map predicts, cm.
    pub expected_cm: f64,
    /// The reading, cm.
    pub measured_cm: f64,
    /// Angle between the beam and the surface normal, rad (0 = head on).
    pub incidence_rad: f64,
}

/// The usable beams of one scan and whether the scan is well localized.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanBeams {
    /// The beams that passed every rule.
    pub beams: Vec<Beam>,
    /// Share of candidate beams within `agreement_cm`.
    pub agreement: f64,
    /// Whether the scan is used (agreement and beam count).
    pub well_localized: bool,
}

/// The map the run's sensor model used, and how it casts rays.
#[derive(Clone, Copy, Debug)]
pub struct Caster<'a> {
    /// The model map (after the run's `map.erode_cm`).
    pub grid: &'a OccupancyGrid,
    /// The run's `sensor.max_range_cm`.
    pub max_range_cm: f64,
    /// The run's `map.obstacle_threshold`.
    pub obstacle_threshold: f64,
}

impl Caster<'_> {
    /// The map's range along the beam at `angle_rad` (laser frame) from `from`, cm.
    pub fn range(&self, from: Pose2, angle_rad: f64) -> f64 {
        cast_ray(
            self.grid,
            from.x_cm,
            from.y_cm,
            from.theta_rad + angle_rad,
            self.max_range_cm,
            self.obstacle_threshold,
        )
    }

    /// The expected range and incidence of the beam at `angle_rad` from `laser`, if the beam
    /// hits one flat piece of wall (see the module docs).
    pub fn flat_hit(&self, laser: Pose2, angle_rad: f64, rules: &BeamRules) -> Option<(f64, f64)> {
        let r0 = self.range(laser, angle_rad);
        if !(r0 >= rules.min_range_cm && r0 < self.max_range_cm) {
            return None;
        }
        let delta = (rules.lateral_cm / r0).atan();
        let point = |a: f64, r: f64| {
            let (s, c) = (laser.theta_rad + a).sin_cos();
            (laser.x_cm + r * c, laser.y_cm + r * s)
        };
        let (rm, rp) = (
            self.range(laser, angle_rad - delta),
            self.range(laser, angle_rad + delta),
        );
        if rm >= self.max_range_cm || rp >= self.max_range_cm {
            return None;
        }
        let (p0, pm, pp) = (
            point(angle_rad, r0),
            point(angle_rad - delta, rm),
            point(angle_rad + delta, rp),
        );
        let t = (pp.0 - pm.0, pp.1 - pm.1);
        let length = t.0.hypot(t.1);
        if length < 1e-9 || length > 8.0 * rules.lateral_cm {
            return None;
        }
        let off_line = ((p0.0 - pm.0) * t.1 - (p0.1 - pm.1) * t.0).abs() / length;
        if off_line > rules.collinear_cm {
            return None;
        }
        // cos(incidence) = |beam x tangent| for unit vectors.
        let (s, c) = (laser.theta_rad + angle_rad).sin_cos();
        let cos_incidence = ((c * t.1 - s * t.0) / length).abs().min(1.0);
        let incidence = cos_incidence.acos();
        (incidence <= rules.max_incidence_rad).then_some((r0, incidence))
    }

    /// The usable beams of a scan taken from `laser` (see the module docs).
    pub fn scan(
        &self,
        laser: Pose2,
        geometry: &ScanGeometry,
        ranges_cm: &[f32],
        rules: &BeamRules,
    ) -> ScanBeams {
        let mut beams = Vec::new();
        let (mut candidates, mut agreeing) = (0usize, 0usize);
        for (i, &z) in ranges_cm.iter().enumerate().take(geometry.beams) {
            let z = f64::from(z);
            if !(z.is_finite() && z > 0.0 && z < self.max_range_cm - 1.0) {
                continue;
            }
            let angle_rad = geometry.beam_angle_rad(i);
            let Some((expected_cm, incidence_rad)) = self.flat_hit(laser, angle_rad, rules) else {
                continue;
            };
            candidates += 1;
            let d = z - expected_cm;
            if d.abs() <= rules.agreement_cm {
                agreeing += 1;
            }
            if d.abs() <= rules.gate_cm + rules.gate_fraction * expected_cm {
                beams.push(Beam {
                    angle_rad,
                    expected_cm,
                    measured_cm: z,
                    incidence_rad,
                });
            }
        }
        let agreement = if candidates > 0 {
            agreeing as f64 / candidates as f64
        } else {
            0.0
        };
        ScanBeams {
            beams,
            agreement,
            well_localized: candidates >= rules.min_beams && agreement >= rules.min_agreement,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 20 m x 20 m room (10 cm cells) with walls on the border cells and a pillar.
    fn room() -> OccupancyGrid {
        let n = 200;
        let occ: Vec<f32> = (0..n * n)
            .map(|i| {
                let (x, y) = (i % n, i / n);
                let border = x == 0 || y == 0 || x == n - 1 || y == n - 1;
                let pillar = (150..160).contains(&x) && (150..160).contains(&y);
                if border || pillar { 1.0 } else { 0.0 }
            })
            .collect();
        OccupancyGrid::new(n, n, 10.0, occ).unwrap()
    }

    fn caster(grid: &OccupancyGrid) -> Caster<'_> {
        Caster {
            grid,
            max_range_cm: 8183.0,
            obstacle_threshold: 0.5,
        }
    }

    #[test]
    fn a_head_on_wall_has_zero_incidence_and_the_known_range() {
        let g = room();
        let c = caster(&g);
        let laser = Pose2::new(1000.0, 1000.0, 0.0);
        let (r, inc) = c.flat_hit(laser, 0.0, &BeamRules::default()).unwrap();
        assert!((r - 990.0).abs() < 1e-9, "{r}");
        assert!(inc.abs() < 1e-9, "{inc}");
        let (r, inc) = c.flat_hit(laser, 0.5, &BeamRules::default()).unwrap();
        assert!((r - 990.0 / 0.5f64.cos()).abs() < 1e-6, "{r}");
        assert!((inc - 0.5).abs() < 1e-9, "{inc}");
    }

    #[test]
    fn grazing_beams_and_corners_are_not_used() {
        let g = room();
        let c = caster(&g);
        let rules = BeamRules::default();
        // 90 cm below the top wall, 15 degrees up: it meets the wall 75 degrees off its normal.
        let near_wall = Pose2::new(1000.0, 1900.0, 0.0);
        assert_eq!(c.flat_hit(near_wall, 15f64.to_radians(), &rules), None);
        assert!(c.flat_hit(near_wall, 40f64.to_radians(), &rules).is_some());
        let laser = Pose2::new(1000.0, 1000.0, 0.0);
        // Straight into the room's corner.
        let corner = (990.0f64).atan2(990.0);
        assert_eq!(c.flat_hit(laser, corner, &rules), None);
        // The pillar's edge: one side ray passes it and hits the far wall.
        let edge = (1500.0f64 - 1000.0).atan2(1500.0 - 1000.0);
        assert_eq!(c.flat_hit(laser, edge, &rules), None);
    }

    #[test]
    fn a_scan_is_well_localized_when_its_beams_agree() {
        let g = room();
        let c = caster(&g);
        let rules = BeamRules::default();
        let geometry = ScanGeometry::wean();
        let laser = Pose2::new(500.0, 700.0, 0.3);
        let expected: Vec<f32> = (0..geometry.beams)
            .map(|i| c.range(laser, geometry.beam_angle_rad(i)) as f32)
            .collect();
        let good = c.scan(laser, &geometry, &expected, &rules);
        assert!(good.well_localized && good.agreement == 1.0, "{good:?}");
        assert!(good.beams.len() > 100, "{}", good.beams.len());
        let shifted = Pose2::new(560.0, 700.0, 0.3);
        let bad = c.scan(shifted, &geometry, &expected, &rules);
        assert!(!bad.well_localized, "{}", bad.agreement);
    }
}
