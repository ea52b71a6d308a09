//! Simulated odometry: what the wheel encoders would report, in a frame of their own.
//!
//! Between two consecutive readings the true motion (from the ground-truth trajectory) is
//! decomposed into `rot1, trans, rot2`, given a systematic error (a scale error on the
//! distance and a heading drift per metre), and then corrupted by pf-core's
//! `sample_motion_model_odometry` with the simulator's alphas, applied to the previous
//! odometry pose. The errors accumulate, so the odometry drifts away from the truth the way
//! real odometry does; the filter's own motion model, with its larger default alphas,
//! covers that.
//!
//! The odometry frame is offset and rotated from the map: the first reading is a random pose
//! near the origin (a robot whose odometry was reset somewhere else), not the true pose.

use pf_core::motion::{OdometryDelta, sample_motion_model_odometry};
use pf_core::{MotionParams, Pose2};
use rand::Rng;

use super::params::OdometryParams;

/// Generates the odometry poses for a sequence of true poses.
#[derive(Debug)]
pub struct OdometrySim {
    params: OdometryParams,
    motion: MotionParams,
}

impl OdometrySim {
    /// Odometry with `params`' noise and drift.
    pub fn new(params: &OdometryParams) -> Self {
        Self {
            params: params.clone(),
            motion: params.motion(),
        }
    }

    /// The first odometry reading: uniform in a square of `frame_offset_cm` around the odometry
    /// origin, with a uniform heading.
    pub fn first(&self, rng: &mut impl Rng) -> Pose2 {
        let r = self.params.frame_offset_cm;
        let (x, y) = if r > 0.0 {
            (rng.random_range(-r..=r), rng.random_range(-r..=r))
        } else {
            (0.0, 0.0)
        };
        let theta = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        Pose2::new(x, y, theta)
    }

    /// The next odometry reading after the robot moved `true_prev -> true_now`.
    pub fn step(
        &self,
        odom_prev: Pose2,
        true_prev: Pose2,
        true_now: Pose2,
        rng: &mut impl Rng,
    ) -> Pose2 {
        let delta = OdometryDelta::between(true_prev, true_now, self.motion.min_translation_cm);
        if delta.rot1_rad == 0.0 && delta.trans_cm == 0.0 && delta.rot2_rad == 0.0 {
            // Standing still: encoders do not tick.
            return odom_prev;
        }
        // The motion as the biased encoders measure it, written as a step from the origin.
        let trans = delta.trans_cm * (1.0 + self.params.scale_error);
        let rot2 =
            delta.rot2_rad + self.params.heading_drift_rad_per_m * delta.trans_cm.abs() / 100.0;
        let origin = Pose2::new(0.0, 0.0, 0.0);
        let (s1, c1) = delta.rot1_rad.sin_cos();
        let measured = Pose2::new(trans * c1, trans * s1, delta.rot1_rad + rot2);
        sample_motion_model_odometry(odom_prev, origin, measured, &self.motion, rng)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn exact() -> OdometryParams {
        OdometryParams {
            alpha1: 0.0,
            alpha2: 0.0,
            alpha3: 0.0,
            alpha4: 0.0,
            scale_error: 0.0,
            heading_drift_rad_per_m: 0.0,
            frame_offset_cm: 0.0,
        }
    }

    #[test]
    fn noise_free_odometry_is_the_true_motion_in_another_frame() {
        let sim = OdometrySim::new(&exact());
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        // True: from (1000, 500) facing +y, drive 100 cm then turn left 90 degrees.
        let t0 = Pose2::new(1000.0, 500.0, std::f64::consts::FRAC_PI_2);
        let t1 = Pose2::new(1000.0, 600.0, std::f64::consts::FRAC_PI_2);
        let t2 = Pose2::new(1000.0, 600.0, std::f64::consts::PI);
        // Odometry starts at the origin facing +x.
        let o0 = Pose2::new(0.0, 0.0, 0.0);
        let o1 = sim.step(o0, t0, t1, &mut rng);
        let o2 = sim.step(o1, t1, t2, &mut rng);
        assert!(
            (o1.x_cm - 100.0).abs() < 1e-9 && o1.y_cm.abs() < 1e-9,
            "{o1:?}"
        );
        assert!(
            (o2.theta_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12,
            "{o2:?}"
        );
        assert_eq!(sim.step(o2, t2, t2, &mut rng), o2, "standing still");
    }

    #[test]
    fn systematic_errors_and_noise_accumulate() {
        let params = OdometryParams {
            scale_error: 0.01,
            ..exact()
        };
        let sim = OdometrySim::new(&params);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut odom = Pose2::new(0.0, 0.0, 0.0);
        for k in 0..100 {
            let a = Pose2::new(k as f64 * 3.0, 0.0, 0.0);
            let b = Pose2::new((k + 1) as f64 * 3.0, 0.0, 0.0);
            odom = sim.step(odom, a, b, &mut rng);
        }
        assert!(
            (odom.x_cm - 303.0).abs() < 1e-9,
            "1% long over 3 m: {odom:?}"
        );

        let sim = OdometrySim::new(&OdometryParams::default());
        let mut spread = Vec::new();
        for seed in 0..200 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut odom = Pose2::new(0.0, 0.0, 0.0);
            for k in 0..370 {
                let a = Pose2::new(k as f64 * 2.7, 0.0, 0.0);
                let b = Pose2::new((k + 1) as f64 * 2.7, 0.0, 0.0);
                odom = sim.step(odom, a, b, &mut rng);
            }
            spread.push(odom.theta_rad);
        }
        let mean = spread.iter().sum::<f64>() / spread.len() as f64;
        let sd =
            (spread.iter().map(|t| (t - mean).powi(2)).sum::<f64>() / spread.len() as f64).sqrt();
        // 10 m: drift 0.003 rad/m -> 0.03 rad; noise sqrt(2 * 370 * 2e-7 * 2.7^2) = 0.033 rad.
        assert!((mean - 0.03).abs() < 0.01, "{mean}");
        assert!((sd - 0.033).abs() < 0.008, "{sd}");
    }
}
