//! Pose estimate from the weighted particle set.

use crate::particles::ParticlesView;
use crate::pose::{Pose2, angle_diff};
use crate::resample::effective_sample_size;

/// What the filter believes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// Weighted mean: arithmetic in x, y; circular in heading
    /// (`atan2(sum w sin th, sum w cos th)`).
    pub mean: Pose2,
    /// The particle with the largest weight (lowest index on ties).
    pub best: Pose2,
    /// Weighted covariance of `(x cm, y cm, theta rad)` about `mean`,
    /// `sum w d d^T` with heading differences wrapped to `(-pi, pi]`.
    pub cov: [[f64; 3]; 3],
    /// Effective sample size `1 / sum w^2`.
    pub ess: f64,
}

/// Computes the estimate (sequential sums: the same result for any thread count).
pub fn estimate(p: &ParticlesView<'_>) -> Estimate {
    estimate_where(p, |_| true)
}

/// [`estimate`] of the particles `keep` accepts (by index): mean, best and
/// covariance of those, renormalised; `ess` is the whole set's.
pub(crate) fn estimate_where(p: &ParticlesView<'_>, keep: impl Fn(usize) -> bool) -> Estimate {
    let (mut sx, mut sy, mut ss, mut sc, mut sw) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut best = 0;
    let weight = |i: usize| if keep(i) { p.weight[i] } else { 0.0 };
    // The previous particle's `sin_cos` is reused when its heading repeats
    // (bit for bit, so the same values): right after a resampling the copies
    // of a particle sit side by side, and the estimate's `sin_cos` per
    // particle was 5 % of a robotdata1 replay with the report params
    // (`perf`, lfspeed2).
    let mut last: Option<(u64, (f64, f64))> = None;
    for i in 0..p.len() {
        let w = weight(i);
        sx += w * p.x_cm[i];
        sy += w * p.y_cm[i];
        let theta = p.theta_rad[i].to_bits();
        let (s, c) = match last {
            Some((t, sc)) if t == theta => sc,
            _ => {
                let sc = p.theta_rad[i].sin_cos();
                last = Some((theta, sc));
                sc
            }
        };
        ss += w * s;
        sc += w * c;
        sw += w;
        if w > weight(best) {
            best = i;
        }
    }
    if p.is_empty() {
        let z = Pose2::new(0.0, 0.0, 0.0);
        return Estimate {
            mean: z,
            best: z,
            cov: [[0.0; 3]; 3],
            ess: 0.0,
        };
    }
    let sw = if sw > 0.0 { sw } else { 1.0 };
    let mean = Pose2::new(sx / sw, sy / sw, ss.atan2(sc));
    let mut cov = [[0.0; 3]; 3];
    for i in 0..p.len() {
        let w = weight(i) / sw;
        let d = [
            p.x_cm[i] - mean.x_cm,
            p.y_cm[i] - mean.y_cm,
            angle_diff(p.theta_rad[i], mean.theta_rad),
        ];
        for a in 0..3 {
            for b in 0..3 {
                cov[a][b] += w * d[a] * d[b];
            }
        }
    }
    Estimate {
        mean,
        best: Pose2::new(p.x_cm[best], p.y_cm[best], p.theta_rad[best]),
        cov,
        ess: effective_sample_size(p.weight),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn circular_mean_and_covariance() {
        let x = [0.0, 10.0, 20.0, 30.0];
        let y = [5.0; 4];
        let th = [PI - 0.1, -PI + 0.1, PI - 0.2, -PI + 0.2];
        let w = [0.25; 4];
        let lw = [0.25f64.ln(); 4];
        let e = estimate(&ParticlesView {
            x_cm: &x,
            y_cm: &y,
            theta_rad: &th,
            weight: &w,
            log_weight: &lw,
        });
        assert!((e.mean.x_cm - 15.0).abs() < 1e-12);
        assert!(
            (e.mean.theta_rad.abs() - PI).abs() < 1e-12,
            "{}",
            e.mean.theta_rad
        );
        assert!((e.cov[0][0] - 125.0).abs() < 1e-9);
        assert!(e.cov[1][1].abs() < 1e-12);
        assert!(
            (e.cov[2][2] - (0.01 + 0.01 + 0.04 + 0.04) / 4.0).abs() < 1e-12,
            "{}",
            e.cov[2][2]
        );
        assert!((e.ess - 4.0).abs() < 1e-12);
        assert_eq!(e.cov[0][2], e.cov[2][0]);
    }

    #[test]
    fn best_is_max_weight() {
        let x = [1.0, 2.0, 3.0];
        let w = [0.2, 0.5, 0.3];
        let lw = w.map(f64::ln);
        let e = estimate(&ParticlesView {
            x_cm: &x,
            y_cm: &x,
            theta_rad: &x,
            weight: &w,
            log_weight: &lw,
        });
        assert_eq!(e.best, Pose2::new(2.0, 2.0, 2.0));
    }
}
