//! Rigid 2-D least-squares alignment (Umeyama 1991, without scale), as evo's `--align`.
//!
//! Finds the rotation `R` and translation `t` minimising `sum |ref_i - (R run_i + t)|^2`
//! over matched positions, following evo's `umeyama_alignment` step by step (means,
//! covariance `1/n sum (ref - mean_ref)(run - mean_run)^T`, SVD, the sign fix that keeps
//! `det R = +1`, `t = mean_ref - R mean_run`), in 2-D instead of 3-D. For planar data
//! (z = 0) the 3-D solution is the same rotation about z; one difference is deliberate:
//! a straight-line trajectory is degenerate for evo's 3-D test (rank 1 < 2) but is a
//! well-posed 2-D problem (rank 1 = m - 1), which we solve.

use anyhow::bail;
use nalgebra::{Matrix2, Vector2};

/// `p -> R(rotation_rad) p + t`, applied to run poses (their yaw gains `rotation_rad`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Rigid2 {
    /// Rotation, rad (counter-clockwise).
    pub rotation_rad: f64,
    /// Translation along x, m (applied after the rotation).
    pub tx_m: f64,
    /// Translation along y, m.
    pub ty_m: f64,
}

impl Rigid2 {
    /// No motion.
    pub const IDENTITY: Self = Self {
        rotation_rad: 0.0,
        tx_m: 0.0,
        ty_m: 0.0,
    };

    /// The transformed point.
    pub fn apply(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        let (s, c) = self.rotation_rad.sin_cos();
        (c * x_m - s * y_m + self.tx_m, s * x_m + c * y_m + self.ty_m)
    }
}

/// The rigid transform that best maps `run` points onto `ref_` points (same length, paired
/// by index). Fails when there are no points or they all coincide.
pub fn umeyama_rigid(run: &[(f64, f64)], ref_: &[(f64, f64)]) -> anyhow::Result<Rigid2> {
    if run.len() != ref_.len() {
        bail!(
            "alignment needs paired points, got {} and {}",
            run.len(),
            ref_.len()
        );
    }
    if run.len() < 2 {
        bail!(
            "alignment needs at least 2 matched poses, got {}",
            run.len()
        );
    }
    let n = run.len() as f64;
    let mean = |points: &[(f64, f64)]| {
        points
            .iter()
            .fold(Vector2::zeros(), |acc, &(x, y)| acc + Vector2::new(x, y))
            / n
    };
    let (mean_run, mean_ref) = (mean(run), mean(ref_));
    let mut cov = Matrix2::zeros();
    for (&(ex, ey), &(rx, ry)) in run.iter().zip(ref_) {
        cov += (Vector2::new(rx, ry) - mean_ref) * (Vector2::new(ex, ey) - mean_run).transpose();
    }
    cov /= n;
    let svd = cov.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        bail!("alignment: singular value decomposition failed");
    };
    if svd
        .singular_values
        .iter()
        .filter(|&&d| d > f64::EPSILON)
        .count()
        < 1
    {
        bail!(
            "alignment is not possible: the {} matched run positions all coincide",
            run.len()
        );
    }
    let mut s = Matrix2::identity();
    if u.determinant() * v_t.determinant() < 0.0 {
        s[(1, 1)] = -1.0;
    }
    let r = u * s * v_t;
    let t = mean_ref - r * mean_run;
    Ok(Rigid2 {
        rotation_rad: r[(1, 0)].atan2(r[(0, 0)]),
        tx_m: t.x,
        ty_m: t.y,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_path() -> Vec<(f64, f64)> {
        (0..40)
            .map(|i| {
                let a = f64::from(i) * 0.3;
                (3.0 + 2.0 * a.cos() + 0.1 * a, -1.0 + a.sin())
            })
            .collect()
    }

    #[test]
    fn a_rotated_and_shifted_copy_aligns_exactly() {
        let reference = square_path();
        let truth = Rigid2 {
            rotation_rad: 0.7,
            tx_m: -4.0,
            ty_m: 2.5,
        };
        let run: Vec<_> = reference.iter().map(|&(x, y)| truth.apply(x, y)).collect();
        let found = umeyama_rigid(&run, &reference).unwrap();
        for (&(ex, ey), &(rx, ry)) in run.iter().zip(&reference) {
            let (ax, ay) = found.apply(ex, ey);
            assert!((ax - rx).abs() < 1e-12 && (ay - ry).abs() < 1e-12);
        }
        assert!((found.rotation_rad + 0.7).abs() < 1e-12);
    }

    #[test]
    fn a_straight_line_is_not_degenerate_in_2d() {
        let reference: Vec<_> = (0..5).map(|i| (f64::from(i), 0.0)).collect();
        let run: Vec<_> = (0..5).map(|i| (0.0, f64::from(i))).collect();
        let found = umeyama_rigid(&run, &reference).unwrap();
        assert!((found.rotation_rad + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn coinciding_points_are_an_error() {
        let p = vec![(1.0, 1.0); 4];
        let err = umeyama_rigid(&p, &p).unwrap_err().to_string();
        assert!(err.contains("coincide"), "{err}");
        let err = umeyama_rigid(&p[..1], &p[..1]).unwrap_err().to_string();
        assert!(err.contains("at least 2"), "{err}");
    }
}
