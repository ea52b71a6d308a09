//! Simulated laser scans: 180 beams over 180 degrees (beam `i` at `-90 + i` degrees,
//! counter-clockwise), ray cast in the map from the true laser pose with pf-core's
//! `cast_ray`, then corrupted by the generative beam model (Thrun et al., Section 6.3): each
//! reading is a hit with Gaussian noise, an unexpectedly short reading, a max-range failure
//! or a uniformly random reading, with the mixture probabilities of [`LaserParams`].
//! Readings are whole centimetres, as in the Wean logs.
//!
//! For calibration tests the laser can be mounted with a yaw (`yaw_rad`) and read ranges with
//! a scale and a bias: a hit on a surface at true range `z*` reads
//! `range_scale * z* + range_bias_cm` plus the noise; max-range readings stay max-range.
//!
//! A laser with a shorter reach ([`LaserSim::with_reach`], the `symmetric` scenario's) gets
//! no return from surfaces farther than its reach: those beams read the no-return value
//! `max_range_cm`, as a real indoor laser's do (a dark surface 8 m away returns too little
//! light), so the filter's parameters need no change to replay it.

use pf_core::{OccupancyGrid, Pose2, ScanGeometry, cast_ray};
use rand::Rng;
use rand_distr::{Distribution, Normal};

use super::params::LaserParams;

/// The simulated laser: the Wean logs' (robotlog records carry its 180 ranges).
const LASER: ScanGeometry = ScanGeometry::wean();

/// Which part of the beam model produced a reading.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Component {
    /// The ray hit the map (Gaussian noise about the true range).
    Hit,
    /// An unexpected obstacle in front (exponential).
    Short,
    /// A max-range reading.
    Max,
    /// A uniformly random reading.
    Rand,
}

/// A laser over one map.
#[derive(Debug)]
pub struct LaserSim<'a> {
    grid: &'a OccupancyGrid,
    params: LaserParams,
    /// Surfaces farther than this (cm) return nothing: `max_range_cm` unless limited.
    reach_cm: f64,
}

impl<'a> LaserSim<'a> {
    /// A laser on `grid` with `params`.
    pub fn new(grid: &'a OccupancyGrid, params: &LaserParams) -> Self {
        Self {
            grid,
            params: params.clone(),
            reach_cm: params.max_range_cm,
        }
    }

    /// The same laser, returning nothing from surfaces farther than `reach_cm` (they read
    /// the no-return value, `max_range_cm`).
    pub fn with_reach(mut self, reach_cm: f64) -> Self {
        self.reach_cm = reach_cm.min(self.params.max_range_cm);
        self
    }

    /// The noise-free true ranges (cm) from a robot pose (the laser sits `offset_cm` ahead,
    /// turned by `yaw_rad`), before the range scale and bias.
    pub fn expected_ranges(&self, robot: Pose2) -> [f64; LASER.beams] {
        let mut laser = robot.laser_pose(self.params.offset_cm);
        if self.params.yaw_rad != 0.0 {
            laser.theta_rad += self.params.yaw_rad;
        }
        std::array::from_fn(|i| {
            cast_ray(
                self.grid,
                laser.x_cm,
                laser.y_cm,
                laser.theta_rad + LASER.beam_angle_rad(i),
                self.params.max_range_cm,
                self.params.obstacle_threshold,
            )
        })
    }

    /// One noisy scan (whole cm) from the true robot pose.
    pub fn scan(&self, robot: Pose2, rng: &mut impl Rng) -> [f64; LASER.beams] {
        let expected = self.expected_ranges(robot);
        let max = self.params.max_range_cm;
        std::array::from_fn(|i| {
            let z = if expected[i] > self.reach_cm {
                max
            } else {
                expected[i]
            };
            self.corrupt(self.distorted(z), rng).0
        })
    }

    /// A true range as the laser's scale and bias distort it (max range stays max range;
    /// unchanged, bit for bit, at the defaults).
    pub fn distorted(&self, z_star_cm: f64) -> f64 {
        let p = &self.params;
        if (p.range_scale == 1.0 && p.range_bias_cm == 0.0) || z_star_cm >= p.max_range_cm {
            return z_star_cm;
        }
        (p.range_scale * z_star_cm + p.range_bias_cm).clamp(0.0, p.max_range_cm - 1.0)
    }

    /// Draws one reading for a true range `z_star_cm`: `(reading in whole cm, component)`.
    pub fn corrupt(&self, z_star_cm: f64, rng: &mut impl Rng) -> (f64, Component) {
        let p = &self.params;
        let z_max = p.max_range_cm;
        let u: f64 = rng.random();
        let (z, component) = if u < p.p_hit {
            (
                sample_hit(z_star_cm, p.sigma_hit_cm, z_max, rng),
                Component::Hit,
            )
        } else if u < p.p_hit + p.p_short {
            (
                sample_short(z_star_cm, p.lambda_short_per_m / 100.0, rng),
                Component::Short,
            )
        } else if u < p.p_hit + p.p_short + p.p_max {
            (z_max, Component::Max)
        } else {
            (rng.random_range(0.0..z_max), Component::Rand)
        };
        (z.round().clamp(0.0, z_max.floor()), component)
    }
}

/// Gaussian around the true range, truncated to `[0, z_max]` (redrawn, then clamped).
fn sample_hit(z_star: f64, sigma: f64, z_max: f64, rng: &mut impl Rng) -> f64 {
    let Ok(normal) = Normal::new(z_star, sigma) else {
        return z_star;
    };
    for _ in 0..16 {
        let z = normal.sample(rng);
        if (0.0..=z_max).contains(&z) {
            return z;
        }
    }
    z_star.clamp(0.0, z_max)
}

/// Exponential with rate `lambda_per_cm`, truncated to `[0, z_star]` (inverse CDF).
fn sample_short(z_star: f64, lambda_per_cm: f64, rng: &mut impl Rng) -> f64 {
    if z_star <= 0.0 {
        return 0.0;
    }
    let u: f64 = rng.random();
    let mass = 1.0 - (-lambda_per_cm * z_star).exp();
    if mass <= 0.0 {
        // A vanishing rate: the truncated exponential is uniform.
        return u * z_star;
    }
    // u < 1 and mass <= 1, so the logarithm's argument is in (0, 1].
    (-(1.0 - u * mass).ln() / lambda_per_cm).min(z_star)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A 10 m x 10 m box (10 cm cells) with walls on the border cells.
    fn box_map() -> OccupancyGrid {
        let n = 100;
        let occ: Vec<f32> = (0..n * n)
            .map(|i| {
                if i % n == 0 || i % n == n - 1 || i / n == 0 || i / n == n - 1 {
                    1.0
                } else {
                    0.0
                }
            })
            .collect();
        OccupancyGrid::new(n, n, 10.0, occ).unwrap()
    }

    #[test]
    fn noise_free_ranges_hit_the_walls() {
        let g = box_map();
        let sim = LaserSim::new(&g, &LaserParams::default());
        // Robot at (475, 500) facing +x: the laser is at (500, 500).
        let r = sim.expected_ranges(Pose2::new(475.0, 500.0, 0.0));
        assert!((r[90] - 490.0).abs() < 1e-9, "ahead {}", r[90]);
        assert!((r[0] - 490.0).abs() < 1e-9, "right {}", r[0]);
        assert!(
            (r[45] - 490.0 * 2f64.sqrt()).abs() < 1e-6,
            "diagonal {}",
            r[45]
        );
    }

    #[test]
    fn beyond_the_reach_every_beam_reads_no_return() {
        let g = box_map();
        let noise_free = LaserParams {
            p_hit: 1.0,
            p_short: 0.0,
            p_max: 0.0,
            p_rand: 0.0,
            sigma_hit_cm: 1e-6,
            ..LaserParams::default()
        };
        // From (200, 500) facing +x the laser (at 225, 500) has the wall 265 cm behind
        // it, 765 cm ahead and 490 cm to either side.
        let robot = Pose2::new(200.0, 500.0, 0.0);
        let full = LaserSim::new(&g, &noise_free);
        let short = LaserSim::new(&g, &noise_free).with_reach(500.0);
        let expected = full.expected_ranges(robot);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let z = short.scan(robot, &mut rng);
        for (i, (&e, &z)) in expected.iter().zip(&z).enumerate() {
            if e > 500.0 {
                assert_eq!(z, noise_free.max_range_cm, "beam {i}: true {e}");
            } else {
                assert_eq!(z, e.round(), "beam {i}");
            }
        }
        assert_eq!(z[90], noise_free.max_range_cm);
        assert_eq!(z[0], 490.0);
        // The default reach is the whole range: the same draws as without it.
        let mut a = ChaCha8Rng::seed_from_u64(4);
        let mut b = ChaCha8Rng::seed_from_u64(4);
        let reach = LaserSim::new(&g, &LaserParams::default()).with_reach(1e9);
        let plain = LaserSim::new(&g, &LaserParams::default());
        assert_eq!(reach.scan(robot, &mut a), plain.scan(robot, &mut b));
    }

    #[test]
    fn mount_yaw_scale_and_bias_move_the_readings() {
        let g = box_map();
        let params = LaserParams {
            yaw_rad: 0.1,
            range_scale: 1.02,
            range_bias_cm: 3.0,
            p_hit: 1.0,
            p_short: 0.0,
            p_max: 0.0,
            p_rand: 0.0,
            sigma_hit_cm: 1e-9,
            ..LaserParams::default()
        };
        let sim = LaserSim::new(&g, &params);
        let robot = Pose2::new(475.0, 500.0, 0.0);
        // Beam 90 now points 0.1 rad left of the heading, at the wall x = 990.
        let r = sim.expected_ranges(robot);
        assert!((r[90] - 490.0 / 0.1f64.cos()).abs() < 1e-6, "{}", r[90]);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let z = sim.scan(robot, &mut rng);
        assert_eq!(z[90], (1.02 * r[90] + 3.0).round());
        assert_eq!(sim.distorted(8183.0), 8183.0);
        let plain = LaserSim::new(&g, &LaserParams::default());
        assert_eq!(plain.distorted(123.456).to_bits(), 123.456f64.to_bits());
    }

    #[test]
    fn mixture_frequencies_and_integer_ranges() {
        let g = box_map();
        let params = LaserParams::default();
        let sim = LaserSim::new(&g, &params);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let n = 100_000;
        let mut counts = [0usize; 4];
        let mut hit_err = 0.0;
        for _ in 0..n {
            let (z, c) = sim.corrupt(500.0, &mut rng);
            assert_eq!(z.fract(), 0.0);
            assert!((0.0..=8183.0).contains(&z));
            counts[c as usize] += 1;
            match c {
                Component::Hit => hit_err += (z - 500.0).powi(2),
                Component::Short => assert!(z <= 500.0),
                Component::Max => assert_eq!(z, 8183.0),
                Component::Rand => {}
            }
        }
        let freq = |k: usize| counts[k] as f64 / n as f64;
        assert!((freq(0) - params.p_hit).abs() < 0.005, "{counts:?}");
        assert!((freq(1) - params.p_short).abs() < 0.003, "{counts:?}");
        assert!((freq(2) - params.p_max).abs() < 0.002, "{counts:?}");
        assert!((freq(3) - params.p_rand).abs() < 0.002, "{counts:?}");
        let sigma = (hit_err / counts[0] as f64).sqrt();
        // Rounding to whole cm adds 1/12 cm^2 of variance.
        assert!(
            (sigma - (16.0f64 + 1.0 / 12.0).sqrt()).abs() < 0.1,
            "{sigma}"
        );
    }

    #[test]
    fn short_readings_follow_the_truncated_exponential() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let n = 50_000;
        // Rate 0.01 per cm (mean 100 cm) truncated at 300 cm: mean = 100 - 300 e^-3 / (1 - e^-3).
        let want = 100.0 - 300.0 * (-3.0f64).exp() / (1.0 - (-3.0f64).exp());
        let mean = (0..n)
            .map(|_| sample_short(300.0, 0.01, &mut rng))
            .sum::<f64>()
            / n as f64;
        assert!((mean - want).abs() < 1.5, "{mean} vs {want}");
        assert_eq!(sample_short(0.0, 0.01, &mut rng), 0.0);
    }
}
