//! The laser's table cell without an exact `sin_cos` per particle.
//!
//! The beam model reads a particle's table row from the cell its laser is
//! in, `(x + offset cos theta, y + offset sin theta)`, and nothing else of
//! that point. A polynomial `sin`/`cos` within [`SIN_COS_ERROR`] of libm's
//! puts the point within [`slack_cm`] of where libm's values put it; when
//! every point that close lies in one cell, that cell is libm's, so the row
//! (and every log-likelihood) is the same bits. Only a point within about
//! `1e-9` of its coordinates' size from a cell edge (about one particle in
//! a million on the Wean map) takes libm's `sin_cos` as before.
//!
//! Why: libm's `sin_cos` was about a third of the weight step's
//! instructions with the report params (robotdata1, 10,000 particles).

use std::f64::consts::FRAC_2_PI;

/// `|sin_cos(theta) - libm's|` is below this on each component where
/// [`sin_cos`] answers (at most 3e-14 from the Taylor remainders and
/// rounding, see there; libm's own error is under 1e-16).
pub(crate) const SIN_COS_ERROR: f64 = 1e-13;

/// Largest `|theta|` [`sin_cos`] answers for (rad); particles' headings
/// are in `(-pi, pi]`.
const MAX_ABS_THETA: f64 = 64.0;

/// `pi / 2` in two parts (fdlibm's `pio2_1`, 33 bits, so `k * PIO2_HI` is
/// exact for `|k| < 2^20`, and `pio2_1t`).
const PIO2_HI: f64 = 1.570_796_326_734_125_6;
const PIO2_LO: f64 = 6.077_100_506_506_192e-11;

/// `(sin theta, cos theta)` within [`SIN_COS_ERROR`] each, for `|theta| <=`
/// [`MAX_ABS_THETA`]; `None` otherwise (and for NaN).
///
/// `theta = k pi/2 + r` with `|r| <= pi/4` (plus rounding), then Taylor
/// series to `r^13` (sine) and `r^14` (cosine): alternating, so the
/// truncation error is below the first omitted term, `(pi/4)^15 / 15! =
/// 2.1e-14` and `(pi/4)^16 / 16! = 1.1e-15`; the reduction adds about 1e-15
/// and the evaluation a few 1e-16.
#[inline]
pub(crate) fn sin_cos(theta: f64) -> Option<(f64, f64)> {
    if theta.is_nan() || theta.abs() > MAX_ABS_THETA {
        return None;
    }
    // round(theta * 2/pi) without a library call: the argument is positive.
    let k = (theta * FRAC_2_PI + 0.5 + 64.0) as i64 - 64;
    let kf = k as f64;
    let r = (theta - kf * PIO2_HI) - kf * PIO2_LO;
    let r2 = r * r;
    let s = r + r
        * r2
        * (-1.0 / 6.0
            + r2 * (1.0 / 120.0
                + r2 * (-1.0 / 5040.0
                    + r2 * (1.0 / 362_880.0
                        + r2 * (-1.0 / 39_916_800.0 + r2 * (1.0 / 6_227_020_800.0))))));
    let c = 1.0
        + r2 * (-0.5
            + r2 * (1.0 / 24.0
                + r2 * (-1.0 / 720.0
                    + r2 * (1.0 / 40_320.0
                        + r2 * (-1.0 / 3_628_800.0
                            + r2 * (1.0 / 479_001_600.0 + r2 * (-1.0 / 87_178_291_200.0)))))));
    Some(match k & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    })
}

/// How far (cm, on each axis) the laser point from [`sin_cos`]'s values can
/// be from the one libm's values give, with margin: `1e-9 (1 + |x| + |y| +
/// |offset|)` against at most `|offset| SIN_COS_ERROR` plus a few roundings
/// of numbers of that size (`2^-53` each).
#[inline]
pub(crate) fn slack_cm(x_cm: f64, y_cm: f64, offset_cm: f64) -> f64 {
    SLACK * (1.0 + x_cm.abs() + y_cm.abs() + offset_cm.abs())
}

/// [`slack_cm`]'s factor, `1e-9`: ten thousand times [`SIN_COS_ERROR`].
const SLACK: f64 = 1e4 * SIN_COS_ERROR;

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn sin_cos_is_libms_within_the_bound_over_its_range() {
        let mut worst = 0.0f64;
        let n = 200_000;
        for i in 0..=n {
            let theta = -MAX_ABS_THETA + 2.0 * MAX_ABS_THETA * i as f64 / n as f64;
            let (s, c) = sin_cos(theta).unwrap();
            let (ls, lc) = theta.sin_cos();
            worst = worst.max((s - ls).abs()).max((c - lc).abs());
        }
        // Quadrant edges and the headings particles have.
        for k in -41..=41 {
            for d in [-1e-12, 0.0, 1e-12] {
                let theta = k as f64 * std::f64::consts::FRAC_PI_4 + d;
                let (s, c) = sin_cos(theta).unwrap();
                let (ls, lc) = theta.sin_cos();
                worst = worst.max((s - ls).abs()).max((c - lc).abs());
            }
        }
        assert!(worst < SIN_COS_ERROR / 2.0, "{worst:e}");
        for theta in [f64::NAN, f64::INFINITY, -65.0, 1e300] {
            assert_eq!(sin_cos(theta), None, "{theta}");
        }
    }

    proptest! {
        #[test]
        fn sin_cos_is_libms_within_the_bound(theta in -MAX_ABS_THETA..MAX_ABS_THETA) {
            let (s, c) = sin_cos(theta).unwrap();
            let (ls, lc) = theta.sin_cos();
            prop_assert!((s - ls).abs() < SIN_COS_ERROR && (c - lc).abs() < SIN_COS_ERROR);
        }
    }
}
