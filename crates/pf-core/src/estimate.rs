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

/// How far the estimate step looks for a free cell when the weighted mean
/// is outside free space and no particle is free, cm (see
/// [`crate::ParticleFilter::estimate`]).
pub const FREE_CELL_SEARCH_CM: f64 = 50.0;

/// `e` with its position moved into free space when the weighted mean is
/// not there: if `not_free(mean)` holds, the estimate's `x`, `y` become those
/// of the free particle of `p` (positive weight) nearest to the mean (lowest
/// index on ties), or if none is free, the centre of the free cell (side
/// `cell_cm`, `not_free` tested at cell centres) nearest to the mean within
/// [`FREE_CELL_SEARCH_CM`]; heading, `best`, `cov` (about the weighted mean)
/// and `ess` stay. Otherwise (or if nothing free is found) `e` unchanged.
///
/// Why: the weighted mean of a cloud that hugs a wall's tip or a corner can
/// lie in the wall although no particle does (robotdata2 at 180-183 s with
/// the likelihood field: a compact cloud around the end of a bar, its mean
/// in the bar), and a cloud pressed against a wall by a scan that fits the
/// map badly can step into it whole (robotdata5 at 99 s, field, seed 0: a
/// two-cell jamb, every particle in it for two scans, beam agreement 0.1).
/// A pose the map rules out is never the answer. Sequential: the same for
/// any thread count.
pub(crate) fn in_free_space(
    e: Estimate,
    p: &ParticlesView<'_>,
    cell_cm: f64,
    not_free: impl Fn(f64, f64) -> bool,
) -> Estimate {
    if !not_free(e.mean.x_cm, e.mean.y_cm) {
        return e;
    }
    let moved = |x: f64, y: f64| Estimate {
        mean: Pose2::new(x, y, e.mean.theta_rad),
        ..e
    };
    let mut nearest: Option<(f64, usize)> = None;
    for i in 0..p.len() {
        let weighs = p.weight[i] > 0.0;
        if !weighs || not_free(p.x_cm[i], p.y_cm[i]) {
            continue;
        }
        let d2 = (p.x_cm[i] - e.mean.x_cm).powi(2) + (p.y_cm[i] - e.mean.y_cm).powi(2);
        if nearest.is_none_or(|(b, _)| d2 < b) {
            nearest = Some((d2, i));
        }
    }
    if let Some((_, i)) = nearest {
        return moved(p.x_cm[i], p.y_cm[i]);
    }
    let (cx, cy) = (
        (e.mean.x_cm / cell_cm).floor(),
        (e.mean.y_cm / cell_cm).floor(),
    );
    let r = (FREE_CELL_SEARCH_CM / cell_cm).ceil() as i64;
    let mut cell: Option<(f64, f64, f64)> = None;
    for dy in -r..=r {
        for dx in -r..=r {
            let x = (cx + dx as f64 + 0.5) * cell_cm;
            let y = (cy + dy as f64 + 0.5) * cell_cm;
            let d2 = (x - e.mean.x_cm).powi(2) + (y - e.mean.y_cm).powi(2);
            if d2 <= FREE_CELL_SEARCH_CM * FREE_CELL_SEARCH_CM
                && !not_free(x, y)
                && cell.is_none_or(|(b, _, _)| d2 < b)
            {
                cell = Some((d2, x, y));
            }
        }
    }
    cell.map_or(e, |(_, x, y)| moved(x, y))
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

    #[test]
    fn a_mean_in_a_wall_moves_to_the_nearest_free_particle() {
        // Two particles either side of a wall at 4 <= x < 6: their mean (4.9)
        // is in it and moves to the nearer of them; the third has no weight.
        let x = [3.5, 7.0, 9.0];
        let y = [2.0; 3];
        let th = [0.1, 0.1, 0.1];
        let w = [0.6, 0.4, 0.0];
        let lw = w.map(f64::ln);
        let v = ParticlesView {
            x_cm: &x,
            y_cm: &y,
            theta_rad: &th,
            weight: &w,
            log_weight: &lw,
        };
        let wall = |x: f64, _y: f64| (4.0..6.0).contains(&x);
        let e = estimate(&v);
        assert!((e.mean.x_cm - 4.9).abs() < 1e-12);
        let m = in_free_space(e, &v, 1.0, wall);
        assert_eq!(m.mean, Pose2::new(3.5, 2.0, e.mean.theta_rad));
        assert_eq!((m.best, m.cov, m.ess), (e.best, e.cov, e.ess));
        // A mean in free space: unchanged.
        assert_eq!(in_free_space(e, &v, 1.0, |_, _| false), e);
        // No free particle with weight (x < 8 is not free, the one at 9 has
        // none): the nearest free cell centre (10 cm cells), (15, 5).
        let m = in_free_space(e, &v, 10.0, |x, _| x < 8.0);
        assert_eq!(m.mean, Pose2::new(15.0, 5.0, e.mean.theta_rad));
        // Nothing free within FREE_CELL_SEARCH_CM: unchanged.
        assert_eq!(in_free_space(e, &v, 10.0, |x, _| x < 60.0), e);
    }
}
