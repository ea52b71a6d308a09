//! Low-variance (systematic) resampling, Thrun et al. Table 4.4, the
//! effective sample size, and roughening after resampling.

use crate::init;
use crate::params::FilterParams;
use crate::particles::Particles;
use crate::pose::normalize_angle;
use crate::rng::StandardNormal;
use crate::rng::{Purpose, Streams};
use rand::Rng;

/// Roughening (`filter.roughen_*`): independent Gaussian noise of standard
/// deviation `roughen_xy_cm` on x and y and `roughen_theta_rad` on the heading
/// of every particle after resampling, from the stream `(seed, Roughen, step,
/// i)`, so the result does not depend on the thread count. Nothing when both
/// deviations are 0 (the report's filter).
pub(crate) fn roughen(particles: &mut Particles, f: &FilterParams, seed: u64, step: u64) {
    let (sd_xy, sd_th) = (f.roughen_xy_cm, f.roughen_theta_rad);
    if sd_xy <= 0.0 && sd_th <= 0.0 {
        return;
    }
    let p = particles;
    // The streams keyed once per step (`rng::Streams`), as the motion's.
    let streams = Streams::new(seed, Purpose::Roughen, step);
    init::for_each_particle(&mut p.x_cm, &mut p.y_cm, &mut p.theta_rad, |i, x, y, t| {
        let mut rng = streams.at(i as u64);
        let n: [f64; 3] = [
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
        ];
        *x += sd_xy * n[0];
        *y += sd_xy * n[1];
        *t = normalize_angle(*t + sd_th * n[2]);
    });
}

/// Effective sample size `1 / sum w_i^2` of normalised weights.
pub fn effective_sample_size(weights: &[f64]) -> f64 {
    let s2: f64 = weights.iter().map(|w| w * w).sum();
    if s2 > 0.0 { 1.0 / s2 } else { 0.0 }
}

/// Table 4.4 in O(N + M): `out[m]` is the index of the particle that copy
/// `m` comes from, for `M = out.len()` draws at `u_m = (r + m) / M` through the
/// cumulative weights. `r01` is one uniform draw in `[0, 1)` (the textbook's
/// `r = rand(0, 1/M)` is `r01 / M`). `weights` must be normalised; if they sum
/// to slightly less than 1 the last particles absorb the rounding (no index
/// past the end is ever produced). Indices come out sorted, so copies of the
/// same particle are adjacent (good for the sensor update's cache locality).
pub fn low_variance_indices(weights: &[f64], r01: f64, out: &mut [usize]) {
    let n = weights.len();
    let m_total = out.len();
    if n == 0 || m_total == 0 {
        return;
    }
    let inv_m = 1.0 / m_total as f64;
    let r = r01.clamp(0.0, 1.0) * inv_m;
    let mut c = weights[0];
    let mut i = 0;
    for (m, o) in out.iter_mut().enumerate() {
        let u = r + m as f64 * inv_m;
        while u > c && i + 1 < n {
            i += 1;
            c += weights[i];
        }
        *o = i;
    }
}

/// Reference: for each `m`, the smallest `i` with `sum_{j<=i} w_j >= u_m`
/// (same definition, O(N * M)).
pub fn low_variance_indices_reference(weights: &[f64], r01: f64, m_total: usize) -> Vec<usize> {
    let r = r01 / m_total as f64;
    (0..m_total)
        .map(|m| {
            let u = r + m as f64 / m_total as f64;
            let mut c = 0.0;
            for (i, w) in weights.iter().enumerate() {
                c += w;
                if u <= c {
                    return i;
                }
            }
            weights.len() - 1
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn one_dominant_weight_is_copied_everywhere() {
        let mut w = vec![0.0; 1000];
        w[417] = 1.0;
        let mut out = vec![0; 1000];
        low_variance_indices(&w, 0.999, &mut out);
        assert!(out.iter().all(|&i| i == 417));
        // Dominant but not exclusive: 0.99 of the mass -> 990 copies (+-1).
        let mut w = vec![0.01 / 999.0; 1000];
        w[3] = 0.99;
        low_variance_indices(&w, 0.5, &mut out);
        let copies = out.iter().filter(|&&i| i == 3).count();
        assert!((989..=991).contains(&copies), "{copies}");
    }

    #[test]
    fn low_variance_copies_are_floor_or_ceil() {
        let w = [0.1, 0.25, 0.05, 0.6];
        for r in [0.0, 0.3, 0.77, 0.9999] {
            let mut out = vec![0; 20];
            low_variance_indices(&w, r, &mut out);
            for (i, wi) in w.iter().enumerate() {
                let k = out.iter().filter(|&&j| j == i).count() as f64;
                assert!((k - wi * 20.0).abs() <= 1.0, "r {r} i {i} k {k}");
            }
        }
    }

    #[test]
    fn ess() {
        assert!((effective_sample_size(&[0.25; 4]) - 4.0).abs() < 1e-12);
        assert!((effective_sample_size(&[1.0, 0.0, 0.0]) - 1.0).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn matches_reference(raw in prop::collection::vec(0.0..1.0f64, 1..60), r in 0.0..1.0f64, m in 1usize..80) {
            let s: f64 = raw.iter().sum();
            prop_assume!(s > 1e-6);
            let w: Vec<f64> = raw.iter().map(|v| v / s).collect();
            let mut out = vec![0; m];
            low_variance_indices(&w, r, &mut out);
            prop_assert_eq!(out, low_variance_indices_reference(&w, r, m));
        }
    }
}
