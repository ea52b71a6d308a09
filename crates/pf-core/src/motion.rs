//! Odometry motion model: `sample_motion_model_odometry`, Thrun, Burgard &
//! Fox, *Probabilistic Robotics* (2005), Table 5.6.
//!
//! The odometry step from `u = (prev, now)` is decomposed into a rotation
//! `rot1`, a translation `trans` and a rotation `rot2`; each is perturbed
//! with zero-mean Gaussian noise and applied to the particle:
//!
//! ```text
//! rot1_hat  = rot1  - sample(alpha1*rot1^2 + alpha2*trans^2)
//! trans_hat = trans - sample(alpha3*trans^2 + alpha4*rot1^2 + alpha4*rot2^2)
//! rot2_hat  = rot2  - sample(alpha1*rot2^2 + alpha2*trans^2)
//! ```
//!
//! **Variance, not standard deviation.** In Table 5.6 `sample(b^2)` draws
//! from a zero-mean distribution with *variance* `b^2` (Section 5.4.2;
//! Table 5.4 gives the samplers for "variance b^2"). So the argument above is
//! a variance and the Gaussian's standard deviation is its square root:
//! `std_rot1 = sqrt(alpha1*rot1^2 + alpha2*trans^2)` etc. That is what this
//! module does, with a normal distribution. The issue notes that the report
//! samples with standard deviation = sqrt(variance expression): going by
//! that description this is the same formula, so the report's tuned alphas
//! keep their meaning. What we do NOT do is the other common variant (e.g.
//! the 1st-edition errata / many course slides, and ROS amcl) of using the
//! expression itself, or `alpha1*|rot1| + alpha2*|trans|`, as the standard
//! deviation; with those the Table 1 alphas would mean something else.
//! Units: translations in cm, rotations in rad, so `alpha2` is rad^2 per
//! cm^2 and `alpha4` cm^2 per rad^2.
//!
//! Two additions to the textbook, both needed on real odometry:
//! * **tiny translations**: if `trans < min_translation_cm`, `rot1 = 0` and
//!   the whole turn is `rot2` (atan2 of a near-zero vector is noise; a pure
//!   rotation in place would otherwise get a random `rot1`);
//! * **backward motion**: if the translation points more than 90 degrees away
//!   from the heading, `rot1` is turned by pi and `trans` is negative, so a
//!   robot reversing 5 cm is not modelled as "turn around, drive, turn back"
//!   (whose rotation noise would scale with pi^2).
//!
//! [`sample_motion_model_odometry`] is the reference: the pseudo-code applied
//! to one pose. [`OdometryStep`] is the fast path used by the filter: the
//! decomposition and the standard deviations are computed once per step and
//! applied to all particles; given the same noise it gives bit-identical poses.

use crate::init;
use crate::params::{FilterParams, MotionParams};
use crate::particles::Particles;
use crate::pose::{Pose2, normalize_angle};
use crate::rng::StandardNormal;
use crate::rng::{Purpose, Streams};
use rand::Rng;
use std::f64::consts::{FRAC_PI_2, PI};

/// The odometry reading between two poses as `(rot1, trans, rot2)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometryDelta {
    /// First rotation, rad, in `(-pi/2, pi/2]` after the backward-motion rule.
    pub rot1_rad: f64,
    /// Translation, cm; negative when driving backwards.
    pub trans_cm: f64,
    /// Second rotation, rad, in `(-pi, pi]`.
    pub rot2_rad: f64,
}

impl OdometryDelta {
    /// Decomposes the odometry step `prev -> now` (Table 5.6 lines 2-4 plus
    /// the tiny-translation and backward rules in the module docs).
    pub fn between(prev: Pose2, now: Pose2, min_translation_cm: f64) -> Self {
        let dx = now.x_cm - prev.x_cm;
        let dy = now.y_cm - prev.y_cm;
        let mut trans = (dx * dx + dy * dy).sqrt();
        let mut rot1 = if trans < min_translation_cm {
            0.0
        } else {
            normalize_angle(dy.atan2(dx) - prev.theta_rad)
        };
        if rot1.abs() > FRAC_PI_2 {
            rot1 = normalize_angle(rot1 - PI);
            trans = -trans;
        }
        let rot2 = normalize_angle(now.theta_rad - prev.theta_rad - rot1);
        Self {
            rot1_rad: rot1,
            trans_cm: trans,
            rot2_rad: rot2,
        }
    }

    /// Standard deviations `[rot1 (rad), trans (cm), rot2 (rad)]`: square
    /// roots of the Table 5.6 variances.
    pub fn noise_std(&self, p: &MotionParams) -> [f64; 3] {
        let (r1, t, r2) = (self.rot1_rad, self.trans_cm, self.rot2_rad);
        [
            (p.alpha1 * r1 * r1 + p.alpha2 * t * t).sqrt(),
            (p.alpha3 * t * t + p.alpha4 * r1 * r1 + p.alpha4 * r2 * r2).sqrt(),
            (p.alpha1 * r2 * r2 + p.alpha2 * t * t).sqrt(),
        ]
    }
}

/// Reference implementation: Table 5.6 for one pose, drawing three standard
/// normals from `rng` (in the order rot1, trans, rot2).
pub fn sample_motion_model_odometry(
    pose: Pose2,
    odom_prev: Pose2,
    odom_now: Pose2,
    params: &MotionParams,
    rng: &mut impl Rng,
) -> Pose2 {
    let noise: [f64; 3] = [
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
    ];
    sample_motion_model_odometry_with_noise(pose, odom_prev, odom_now, params, noise)
}

/// Table 5.6 with the three standard-normal draws given explicitly
/// (`noise = [n_rot1, n_trans, n_rot2]`, each scaled by its standard deviation).
pub fn sample_motion_model_odometry_with_noise(
    pose: Pose2,
    odom_prev: Pose2,
    odom_now: Pose2,
    params: &MotionParams,
    noise: [f64; 3],
) -> Pose2 {
    let (a1, a2, a3, a4) = (params.alpha1, params.alpha2, params.alpha3, params.alpha4);
    // Lines 2-4.
    let dx = odom_now.x_cm - odom_prev.x_cm;
    let dy = odom_now.y_cm - odom_prev.y_cm;
    let mut trans = (dx * dx + dy * dy).sqrt();
    let mut rot1 = if trans < params.min_translation_cm {
        0.0
    } else {
        normalize_angle(dy.atan2(dx) - odom_prev.theta_rad)
    };
    if rot1.abs() > FRAC_PI_2 {
        rot1 = normalize_angle(rot1 - PI);
        trans = -trans;
    }
    let rot2 = normalize_angle(odom_now.theta_rad - odom_prev.theta_rad - rot1);
    // Lines 5-7: sample(b^2) with b^2 the variance.
    let rot1_hat = rot1 - (a1 * rot1 * rot1 + a2 * trans * trans).sqrt() * noise[0];
    let trans_hat =
        trans - (a3 * trans * trans + a4 * rot1 * rot1 + a4 * rot2 * rot2).sqrt() * noise[1];
    let rot2_hat = rot2 - (a1 * rot2 * rot2 + a2 * trans * trans).sqrt() * noise[2];
    // Lines 8-10.
    let heading = pose.theta_rad + rot1_hat;
    Pose2::new(
        pose.x_cm + trans_hat * heading.cos(),
        pose.y_cm + trans_hat * heading.sin(),
        normalize_angle(pose.theta_rad + rot1_hat + rot2_hat),
    )
}

/// Odometry travel summed since the last used scan: what
/// `filter.update_min_translation_cm` and `update_min_rotation_rad` compare
/// against (single cloud and hypotheses alike).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Travel {
    /// Sum of |translation|, cm.
    trans_cm: f64,
    /// Sum of |rot1| + |rot2|, rad.
    rot_rad: f64,
}

impl Travel {
    pub(crate) fn add(&mut self, step: &OdometryStep) {
        let d = &step.delta;
        self.trans_cm += d.trans_cm.abs();
        self.rot_rad += d.rot1_rad.abs() + d.rot2_rad.abs();
    }

    /// Sum of |translation| since the last reset, cm.
    pub(crate) fn translation_cm(&self) -> f64 {
        self.trans_cm
    }

    /// Moved more than the thresholds since the last reset.
    pub(crate) fn enough(&self, f: &FilterParams) -> bool {
        self.trans_cm > f.update_min_translation_cm || self.rot_rad > f.update_min_rotation_rad
    }
}

/// One odometry step prepared for many particles (the filter's fast path).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometryStep {
    /// The decomposed odometry reading.
    pub delta: OdometryDelta,
    /// Standard deviations `[rot1, trans, rot2]`.
    pub std: [f64; 3],
}

impl OdometryStep {
    /// Decomposes `prev -> now` and computes the noise once.
    pub fn new(odom_prev: Pose2, odom_now: Pose2, params: &MotionParams) -> Self {
        let delta = OdometryDelta::between(odom_prev, odom_now, params.min_translation_cm);
        Self {
            delta,
            std: delta.noise_std(params),
        }
    }

    /// True if the odometry did not move at all: particles stay exactly put.
    pub fn is_still(&self) -> bool {
        self.delta.rot1_rad == 0.0 && self.delta.trans_cm == 0.0 && self.delta.rot2_rad == 0.0
    }

    /// True if the step moves particles: not still, and every number finite (a
    /// NaN or infinite odometry reading is ignored rather than spread to the set).
    pub fn moves(&self) -> bool {
        let d = &self.delta;
        !self.is_still()
            && [d.rot1_rad, d.trans_cm, d.rot2_rad]
                .iter()
                .chain(&self.std)
                .all(|v| v.is_finite())
    }

    /// Moves every particle with its own noise, drawn from the stream
    /// `(seed, Motion, step, i)`: the result does not depend on the thread count.
    pub(crate) fn move_particles(&self, p: &mut Particles, seed: u64, step: u64) {
        init::for_each_particle(
            &mut p.x_cm,
            &mut p.y_cm,
            &mut p.theta_rad,
            self.mover(seed, step),
        );
    }

    /// What [`move_particles`](Self::move_particles) does to particle `i`:
    /// moves it with its own noise from the stream `(seed, Motion, step, i)`
    /// (the filter's fused motion and weight pass calls it chunk by chunk).
    #[inline]
    pub(crate) fn mover(
        &self,
        seed: u64,
        step: u64,
    ) -> impl Fn(usize, &mut f64, &mut f64, &mut f64) + Sync + '_ {
        let streams = Streams::new(seed, Purpose::Motion, step);
        move |i, x, y, t| {
            let mut rng = streams.at(i as u64);
            self.apply(x, y, t, Self::draw_noise(&mut rng));
        }
    }

    /// Moves one particle in place with the given standard-normal draws.
    #[inline]
    pub fn apply(&self, x_cm: &mut f64, y_cm: &mut f64, theta_rad: &mut f64, noise: [f64; 3]) {
        let d = &self.delta;
        let rot1_hat = d.rot1_rad - self.std[0] * noise[0];
        let trans_hat = d.trans_cm - self.std[1] * noise[1];
        let rot2_hat = d.rot2_rad - self.std[2] * noise[2];
        let heading = *theta_rad + rot1_hat;
        let (s, c) = heading.sin_cos();
        *x_cm += trans_hat * c;
        *y_cm += trans_hat * s;
        *theta_rad = normalize_angle(*theta_rad + rot1_hat + rot2_hat);
    }

    /// Draws the three standard normals for one particle from its stream.
    #[inline]
    pub fn draw_noise(rng: &mut impl Rng) -> [f64; 3] {
        [
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::StreamRng;
    use proptest::prelude::*;

    fn zero_noise() -> MotionParams {
        MotionParams {
            alpha1: 0.0,
            alpha2: 0.0,
            alpha3: 0.0,
            alpha4: 0.0,
            ..Default::default()
        }
    }

    #[test]
    fn zero_noise_moves_exactly() {
        let p = zero_noise();
        // Odometry: drive 100 cm along +x, then turn +90 degrees.
        let prev = Pose2::new(0.0, 0.0, 0.0);
        let now = Pose2::new(100.0, 0.0, FRAC_PI_2);
        // A particle at (500, 200) facing +y sees the same motion in its frame.
        let mut rng = StreamRng::new(1, Purpose::Motion, 0, 0);
        let out = sample_motion_model_odometry(
            Pose2::new(500.0, 200.0, FRAC_PI_2),
            prev,
            now,
            &p,
            &mut rng,
        );
        assert!((out.x_cm - 500.0).abs() < 1e-12, "{out:?}");
        assert_eq!(out.y_cm, 300.0);
        assert_eq!(out.theta_rad, PI);
        // Same motion in the fast path, with arbitrary (ignored) noise.
        let step = OdometryStep::new(prev, now, &p);
        let (mut x, mut y, mut t) = (500.0, 200.0, FRAC_PI_2);
        step.apply(&mut x, &mut y, &mut t, [3.0, -2.0, 1.0]);
        assert_eq!(Pose2::new(x, y, t), out);
    }

    #[test]
    fn zero_noise_exact_on_axis() {
        let p = zero_noise();
        let prev = Pose2::new(10.0, 20.0, 0.0);
        let now = Pose2::new(35.0, 20.0, 0.0);
        let out = sample_motion_model_odometry_with_noise(
            Pose2::new(1.0, 2.0, 0.0),
            prev,
            now,
            &p,
            [1.0; 3],
        );
        assert_eq!(out, Pose2::new(26.0, 2.0, 0.0));
    }

    #[test]
    fn backward_and_in_place() {
        let p = zero_noise();
        // Reverse 10 cm while facing +x.
        let d =
            OdometryDelta::between(Pose2::new(0.0, 0.0, 0.0), Pose2::new(-10.0, 0.0, 0.0), 0.01);
        assert_eq!((d.rot1_rad, d.trans_cm, d.rot2_rad), (0.0, -10.0, 0.0));
        let out = sample_motion_model_odometry_with_noise(
            Pose2::new(0.0, 0.0, 0.0),
            Pose2::new(0.0, 0.0, 0.0),
            Pose2::new(-10.0, 0.0, 0.0),
            &p,
            [0.0; 3],
        );
        assert_eq!(out, Pose2::new(-10.0, 0.0, 0.0));
        // Turn in place with a sub-threshold wobble of the position.
        let d = OdometryDelta::between(
            Pose2::new(0.0, 0.0, 0.0),
            Pose2::new(0.001, -0.001, 1.0),
            0.01,
        );
        assert_eq!(d.rot1_rad, 0.0);
        assert!((d.rot2_rad - 1.0).abs() < 1e-15);
        // Backward noise scales with the small rotation, not with pi.
        let std = d.noise_std(&MotionParams::default());
        assert!(std[0] < 0.02, "{std:?}");
    }

    #[test]
    fn noise_is_variance_formula() {
        let p = MotionParams {
            alpha1: 0.01,
            alpha2: 0.0004,
            alpha3: 0.09,
            alpha4: 0.16,
            ..Default::default()
        };
        let step = OdometryStep::new(Pose2::new(0.0, 0.0, 0.0), Pose2::new(30.0, 40.0, 0.0), &p);
        let (r1, t, r2) = (step.delta.rot1_rad, 50.0, step.delta.rot2_rad);
        assert!((step.delta.trans_cm - t).abs() < 1e-12);
        assert!((step.std[0] - (0.01 * r1 * r1 + 0.0004 * t * t).sqrt()).abs() < 1e-12);
        assert!((step.std[1] - (0.09 * t * t + 0.16 * (r1 * r1 + r2 * r2)).sqrt()).abs() < 1e-12);
        assert!((step.std[2] - (0.01 * r2 * r2 + 0.0004 * t * t).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn sample_spread_matches_std() {
        // Straight 100 cm: trans std = sqrt(alpha3) * 100 = 7.07 cm with alpha3 0.005.
        let p = MotionParams::default();
        let (prev, now) = (Pose2::new(0.0, 0.0, 0.0), Pose2::new(100.0, 0.0, 0.0));
        // (rot1 std is sqrt(alpha2) * 100 = 1 rad here, so test the distance moved.)
        let n = 20_000;
        let ds: Vec<f64> = (0..n)
            .map(|i| {
                let mut r = StreamRng::new(9, Purpose::Motion, 0, i);
                let q =
                    sample_motion_model_odometry(Pose2::new(0.0, 0.0, 0.0), prev, now, &p, &mut r);
                q.x_cm.hypot(q.y_cm)
            })
            .collect();
        let m = ds.iter().sum::<f64>() / n as f64;
        let s = (ds.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n as f64).sqrt();
        assert!((m - 100.0).abs() < 0.3, "{m}");
        assert!((s - 0.005f64.sqrt() * 100.0).abs() < 0.2, "{s}");
    }

    fn pose() -> impl Strategy<Value = Pose2> {
        (-5000.0..5000.0f64, -5000.0..5000.0f64, -10.0..10.0f64)
            .prop_map(|(x, y, t)| Pose2::new(x, y, t))
    }

    proptest! {
        #[test]
        fn fast_equals_reference_given_same_noise(
            particle in pose(), prev in pose(),
            dx in -60.0..60.0f64, dy in -60.0..60.0f64, dth in -1.0..1.0f64,
            noise in prop::array::uniform3(-4.0..4.0f64),
            a in prop::array::uniform4(0.0..0.1f64),
        ) {
            let params = MotionParams { alpha1: a[0], alpha2: a[1], alpha3: a[2], alpha4: a[3], ..Default::default() };
            let now = Pose2::new(prev.x_cm + dx, prev.y_cm + dy, prev.theta_rad + dth);
            let want = sample_motion_model_odometry_with_noise(particle, prev, now, &params, noise);
            let step = OdometryStep::new(prev, now, &params);
            let (mut x, mut y, mut t) = (particle.x_cm, particle.y_cm, particle.theta_rad);
            step.apply(&mut x, &mut y, &mut t, noise);
            prop_assert_eq!(Pose2::new(x, y, t), want);
        }
    }
}
