//! The range model's robust regression: measured range against the map's expected range.
//!
//! Model, per beam that hits a wall at incidence angle `phi` (0 = head on):
//!
//! ```text
//! measured = scale * (expected + wall_offset / cos(phi)) + bias
//!          = scale * expected + c / cos(phi) + bias,      c = scale * wall_offset
//! ```
//!
//! - `bias` (cm) is the laser's own: the same on every surface, whatever the angle.
//! - `wall_offset` (cm) is the map's: walls drawn that far into the free space shift the
//!   surface along its normal, which lengthens a beam by `wall_offset / cos(phi)`.
//! - `scale` is the laser's range scale.
//!
//! The model is linear in `(scale, c, bias)`, so it is fitted by iteratively reweighted least
//! squares with Huber weights ([`fit_range`], the fast path); [`huber_reference`] minimises the
//! same Huber objective by a coarse-to-fine grid search, the slow obviously-correct reference
//! the tests hold the fast path to. `bias` and `wall_offset` are told apart only by how the
//! residual grows with `1 / cos(phi)`; [`RangeFit::bias_wall_correlation`] says how well the
//! data separate them.

/// One beam that hit: what the map predicts, how obliquely it meets the wall, what was read.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RangeSample {
    /// Range the map predicts at the estimate, cm.
    pub expected_cm: f64,
    /// `1 / cos(incidence)` of the beam on the map's surface (>= 1).
    pub inv_cos: f64,
    /// The reading, cm.
    pub measured_cm: f64,
}

/// The fitted range model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RangeFit {
    /// Range scale (1 = exact).
    pub scale: f64,
    /// Laser range bias, cm (readings this much long at every angle).
    pub bias_cm: f64,
    /// Map wall offset, cm: walls drawn this far into the free space (negative: too thin).
    pub wall_offset_cm: f64,
    /// Robust spread of the residuals (1.4826 x MAD), cm.
    pub sigma_cm: f64,
    /// Standard errors of scale, bias (cm) and wall offset (cm).
    pub std_error: [f64; 3],
    /// Correlation of the bias and wall-offset estimates (near +-1: not separable).
    pub bias_wall_correlation: f64,
    /// Correlation of the scale and wall-offset estimates: in a corridor a beam's range and
    /// its `1 / cos(incidence)` grow together, so these two can be hard to tell apart.
    pub scale_wall_correlation: f64,
    /// Samples used.
    pub samples: usize,
}

/// Huber's tuning constant, in units of the residual spread (95 % efficiency at the normal).
pub const HUBER_K: f64 = 1.345;

/// The final fit keeps residuals within this many spreads of the Huber fit.
pub const CLIP_SIGMAS: f64 = 3.0;

/// Iterations of the reweighting (it converges in far fewer on our data).
const IRLS_ITERATIONS: usize = 50;

/// Fits the model robustly: OLS, then Huber IRLS with the spread re-estimated from the
/// residuals (MAD) after each round, then least squares on the residuals within
/// [`CLIP_SIGMAS`] spreads. `None` for fewer than 10 samples or a singular design
/// (for example every beam at one incidence: bias and wall offset are then one number).
/// With `fixed_scale` the scale is not fitted but held at that value (its standard error
/// and correlations are then 0).
pub fn fit_range(samples: &[RangeSample], fixed_scale: Option<f64>) -> Option<RangeFit> {
    if samples.len() < 10 {
        return None;
    }
    let mut coef = weighted_solve(samples, None, fixed_scale)?.0;
    let mut sigma = mad_sigma(samples, coef);
    for _ in 0..5 {
        coef = irls(samples, sigma, coef, fixed_scale)?;
        sigma = mad_sigma(samples, coef);
    }
    // Huber still leans towards one-sided outliers (short readings: people, clutter), so
    // finish with least squares on the residuals within CLIP_SIGMAS of the Huber fit.
    let mut inverse = [[f64::NAN; 3]; 3];
    for _ in 0..10 {
        let clip = CLIP_SIGMAS * sigma;
        let weights: Vec<f64> = samples
            .iter()
            .map(|s| f64::from(u8::from(residual(s, coef).abs() <= clip)))
            .collect();
        let (next, inv) = weighted_solve(samples, Some(&weights), fixed_scale)?;
        let converged = next == coef;
        (coef, inverse) = (next, inv);
        sigma = mad_sigma(samples, coef);
        if converged {
            break;
        }
    }
    let [scale, c, bias_cm] = coef;
    let fitted = |i: usize| i > 0 || fixed_scale.is_none();
    let var = |i: usize| {
        if fitted(i) {
            (inverse[i][i] * sigma * sigma).max(0.0)
        } else {
            0.0
        }
    };
    let correlation = |i: usize, j: usize| {
        if fitted(i) && fitted(j) {
            inverse[i][j] / (inverse[i][i] * inverse[j][j]).sqrt()
        } else {
            0.0
        }
    };
    // wall = c / scale; to first order its error is c's (scale is 1 within a few %).
    let std_error = [var(0).sqrt(), var(2).sqrt(), var(1).sqrt() / scale.abs()];
    let bias_wall_correlation = correlation(1, 2);
    let scale_wall_correlation = correlation(0, 1);
    Some(RangeFit {
        scale,
        bias_cm,
        wall_offset_cm: c / scale,
        sigma_cm: sigma,
        std_error,
        bias_wall_correlation,
        scale_wall_correlation,
        samples: samples.len(),
    })
}

/// Huber IRLS with a fixed spread `sigma` from `start`: the coefficients `[scale, c, bias]`
/// minimising `sum huber(residual, HUBER_K * sigma)`.
pub fn irls(
    samples: &[RangeSample],
    sigma: f64,
    start: [f64; 3],
    fixed_scale: Option<f64>,
) -> Option<[f64; 3]> {
    let mut coef = start;
    for _ in 0..IRLS_ITERATIONS {
        let weights = huber_weights(samples, coef, sigma);
        let (next, _) = weighted_solve(samples, Some(&weights), fixed_scale)?;
        let change = (next[0] - coef[0]).abs() * 1000.0
            + (next[1] - coef[1]).abs()
            + (next[2] - coef[2]).abs();
        coef = next;
        if change < 1e-10 {
            break;
        }
    }
    Some(coef)
}

/// The Huber objective of `coef` (what [`irls`] and [`huber_reference`] minimise).
pub fn huber_objective(samples: &[RangeSample], coef: [f64; 3], threshold: f64) -> f64 {
    samples
        .iter()
        .map(|s| {
            let e = residual(s, coef).abs();
            if e <= threshold {
                0.5 * e * e
            } else {
                threshold * (e - 0.5 * threshold)
            }
        })
        .sum()
}

/// The slow reference: minimises [`huber_objective`] (threshold `HUBER_K * sigma`) over
/// `scale` in [0.8, 1.2], `c` and `bias` in [-200, 200] cm by a grid search that zooms in on
/// the best point (the objective is convex, so the zoom cannot lose the minimum).
pub fn huber_reference(samples: &[RangeSample], sigma: f64) -> [f64; 3] {
    let threshold = HUBER_K * sigma;
    let mut centre = [1.0, 0.0, 0.0];
    let mut half = [0.2, 200.0, 200.0];
    const STEPS: i32 = 10;
    for _ in 0..40 {
        let mut best = (f64::INFINITY, centre);
        for i in -STEPS..=STEPS {
            for j in -STEPS..=STEPS {
                for k in -STEPS..=STEPS {
                    let coef = [
                        centre[0] + half[0] * f64::from(i) / f64::from(STEPS),
                        centre[1] + half[1] * f64::from(j) / f64::from(STEPS),
                        centre[2] + half[2] * f64::from(k) / f64::from(STEPS),
                    ];
                    let v = huber_objective(samples, coef, threshold);
                    if v < best.0 {
                        best = (v, coef);
                    }
                }
            }
        }
        centre = best.1;
        // Keep two grid steps either side, so the minimum stays inside the box.
        half = half.map(|h| h * 2.0 / f64::from(STEPS));
    }
    centre
}

fn residual(s: &RangeSample, [scale, c, bias]: [f64; 3]) -> f64 {
    s.measured_cm - (scale * s.expected_cm + c * s.inv_cos + bias)
}

/// Huber's weights at `coef`: 1 inside `HUBER_K * sigma`, falling as `1 / |residual|` outside.
fn huber_weights(samples: &[RangeSample], coef: [f64; 3], sigma: f64) -> Vec<f64> {
    let threshold = HUBER_K * sigma;
    samples
        .iter()
        .map(|s| {
            let a = residual(s, coef).abs();
            if a <= threshold { 1.0 } else { threshold / a }
        })
        .collect()
}

/// 1.4826 x the median absolute residual (the normal's sigma for Gaussian residuals).
fn mad_sigma(samples: &[RangeSample], coef: [f64; 3]) -> f64 {
    let mut abs: Vec<f64> = samples.iter().map(|s| residual(s, coef).abs()).collect();
    abs.sort_by(f64::total_cmp);
    (1.4826 * pf_eval::stats::percentile_sorted(&abs, 50.0)).max(1e-6)
}

/// Weighted least squares of `measured` on `[expected, inv_cos, 1]` (`None` weights: all 1).
/// Returns the coefficients and `(X^T W X)^-1`. With `fixed_scale`, `measured - scale *
/// expected` on `[inv_cos, 1]`: the first column is then zero and its diagonal one, which
/// leaves the other two untouched and makes the first coefficient 0 (replaced by the scale).
fn weighted_solve(
    samples: &[RangeSample],
    weights: Option<&[f64]>,
    fixed_scale: Option<f64>,
) -> Option<([f64; 3], [[f64; 3]; 3])> {
    let mut a = [[0.0f64; 3]; 3];
    let mut b = [0.0f64; 3];
    for (n, s) in samples.iter().enumerate() {
        let w = weights.map_or(1.0, |w| w[n]);
        let (x, y) = match fixed_scale {
            None => ([s.expected_cm, s.inv_cos, 1.0], s.measured_cm),
            Some(k) => ([0.0, s.inv_cos, 1.0], s.measured_cm - k * s.expected_cm),
        };
        for i in 0..3 {
            for j in 0..3 {
                a[i][j] += w * x[i] * x[j];
            }
            b[i] += w * x[i] * y;
        }
    }
    if fixed_scale.is_some() {
        a[0][0] = 1.0;
    }
    let inverse = invert3(a)?;
    let mut coef: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| inverse[i][j] * b[j]).sum());
    if let Some(k) = fixed_scale {
        coef[0] = k;
    }
    Some((coef, inverse))
}

/// The inverse of a symmetric positive semi-definite 3x3 matrix; `None` when (nearly)
/// singular. The matrix is first scaled to a unit diagonal (`D A D`), so the test for
/// singularity does not depend on the units of the columns (cm^2 against 1).
pub(crate) fn invert3(m: [[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    if m.iter()
        .enumerate()
        .any(|(i, row)| !(row[i].is_finite() && row[i] > 0.0))
    {
        return None;
    }
    let d: [f64; 3] = std::array::from_fn(|i| 1.0 / m[i][i].sqrt());
    let n: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| d[i] * m[i][j] * d[j]));
    let cof =
        |r0: usize, r1: usize, c0: usize, c1: usize| n[r0][c0] * n[r1][c1] - n[r0][c1] * n[r1][c0];
    let c = [
        [cof(1, 2, 1, 2), -cof(1, 2, 0, 2), cof(1, 2, 0, 1)],
        [-cof(0, 2, 1, 2), cof(0, 2, 0, 2), -cof(0, 2, 0, 1)],
        [cof(0, 1, 1, 2), -cof(0, 1, 0, 2), cof(0, 1, 0, 1)],
    ];
    let det = n[0][0] * c[0][0] + n[0][1] * c[0][1] + n[0][2] * c[0][2];
    if !(det.is_finite() && det > 1e-10) {
        return None;
    }
    // inv(A) = D inv(D A D) D; inv(N) is the transposed cofactor matrix over the determinant.
    Some(std::array::from_fn(|i| {
        std::array::from_fn(|j| d[i] * c[j][i] / det * d[j])
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::TestRng;

    /// Residuals of a laser with `scale`, `bias` on a map with `wall` offset: expected ranges
    /// 50 cm - 30 m, incidences 0 - 70 degrees, Gaussian noise `sigma` and a share `outliers`
    /// of readings short by up to 3 m.
    fn synthetic(
        n: usize,
        scale: f64,
        bias: f64,
        wall: f64,
        sigma: f64,
        outliers: f64,
        seed: u64,
    ) -> Vec<RangeSample> {
        let mut rng = TestRng::new(seed);
        (0..n)
            .map(|_| {
                let expected_cm = rng.range(50.0, 3000.0);
                let inv_cos = 1.0 / rng.range(0.0, 70f64.to_radians()).cos();
                let mut measured_cm =
                    scale * (expected_cm + wall * inv_cos) + bias + sigma * rng.normal();
                if rng.uniform() < outliers {
                    measured_cm -= rng.range(0.0, 300.0);
                }
                RangeSample {
                    expected_cm,
                    inv_cos,
                    measured_cm,
                }
            })
            .collect()
    }

    #[test]
    fn exact_data_give_the_model_exactly() {
        let samples = synthetic(200, 1.013, -4.0, 12.5, 0.0, 0.0, 1);
        let fit = fit_range(&samples, None).unwrap();
        assert!((fit.scale - 1.013).abs() < 1e-9, "{fit:?}");
        assert!((fit.bias_cm + 4.0).abs() < 1e-6, "{fit:?}");
        assert!((fit.wall_offset_cm - 12.5).abs() < 1e-6, "{fit:?}");
    }

    #[test]
    fn noisy_data_with_outliers_give_the_model_within_its_errors() {
        let samples = synthetic(20_000, 0.995, 6.0, 16.0, 5.0, 0.1, 2);
        let fit = fit_range(&samples, None).unwrap();
        for (got, want, se) in [
            (fit.scale, 0.995, fit.std_error[0]),
            (fit.bias_cm, 6.0, fit.std_error[1]),
            (fit.wall_offset_cm, 16.0, fit.std_error[2]),
        ] {
            assert!(
                (got - want).abs() < 3.0 * se + 1e-4,
                "{got} vs {want} (se {se}): {fit:?}"
            );
        }
        // The MAD spread counts the outliers too (10 % of the readings).
        assert!((fit.sigma_cm - 5.0).abs() < 1.0, "{fit:?}");
        assert!(fit.bias_wall_correlation.abs() < 0.99);
    }

    #[test]
    fn irls_agrees_with_the_grid_search_reference() {
        for seed in 0..3 {
            let samples = synthetic(300, 1.02, 3.0, -5.0, 4.0, 0.15, 10 + seed);
            let sigma = 4.0;
            let start = weighted_solve(&samples, None, None).unwrap().0;
            let fast = irls(&samples, sigma, start, None).unwrap();
            let slow = huber_reference(&samples, sigma);
            let t = HUBER_K * sigma;
            let (f, s) = (
                huber_objective(&samples, fast, t),
                huber_objective(&samples, slow, t),
            );
            assert!(
                f <= s * (1.0 + 1e-9) + 1e-9,
                "fast {f} worse than reference {s}"
            );
            assert!((fast[0] - slow[0]).abs() < 1e-4, "{fast:?} vs {slow:?}");
            assert!((fast[1] - slow[1]).abs() < 0.05, "{fast:?} vs {slow:?}");
            assert!((fast[2] - slow[2]).abs() < 0.05, "{fast:?} vs {slow:?}");
        }
    }

    #[test]
    fn a_fixed_scale_fits_bias_and_wall_offset_alone() {
        let samples = synthetic(500, 1.0, 2.0, 9.0, 0.0, 0.0, 4);
        let fit = fit_range(&samples, Some(1.0)).unwrap();
        assert_eq!(fit.scale, 1.0);
        assert_eq!(fit.std_error[0], 0.0);
        assert!((fit.bias_cm - 2.0).abs() < 1e-6, "{fit:?}");
        assert!((fit.wall_offset_cm - 9.0).abs() < 1e-6, "{fit:?}");
        // A wrong fixed scale moves the other two, as it must.
        let off = fit_range(&samples, Some(1.01)).unwrap();
        assert!((off.bias_cm - 2.0).abs() > 1.0, "{off:?}");
    }

    #[test]
    fn one_incidence_cannot_separate_bias_from_wall_offset() {
        let samples: Vec<RangeSample> = (0..100)
            .map(|i| RangeSample {
                expected_cm: 100.0 + 10.0 * f64::from(i),
                inv_cos: 1.0,
                measured_cm: 110.0 + 10.0 * f64::from(i),
            })
            .collect();
        assert_eq!(fit_range(&samples, None), None);
    }
}
