//! Summary statistics of an error series, defined as evo (`evo.core.metrics.PE`) and
//! numpy define them.
//!
//! - `rmse = sqrt(mean(e^2))`, `sse = sum(e^2)`, `mean`, `min`, `max`;
//! - `median`: the middle value, or the mean of the two middle values (`numpy.median`);
//! - `std`: population standard deviation, `sqrt(mean((e - mean)^2))` (`numpy.std`, ddof 0);
//! - `p95`: the 95th percentile with numpy's default `method="linear"`: sorted values
//!   `v[0..n]`, virtual index `h = (n - 1) * 0.95`, result `v[floor h] + (h - floor h) *
//!   (v[floor h + 1] - v[floor h])` (evo does not report a percentile; this is numpy's).

use serde::Serialize;

/// The statistics of one error series (same unit as the errors; `sse` squared).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Stats {
    /// Number of values.
    pub count: usize,
    /// `sqrt(mean(e^2))`.
    pub rmse: f64,
    /// Mean.
    pub mean: f64,
    /// Median (`numpy.median`).
    pub median: f64,
    /// Population standard deviation (`numpy.std`, ddof 0).
    pub std: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// Sum of squares.
    pub sse: f64,
    /// 95th percentile, numpy linear.
    pub p95: f64,
}

impl Stats {
    /// The statistics of `values`; `None` when there are none.
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let n = values.len() as f64;
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let sse: f64 = values.iter().map(|e| e * e).sum();
        let mean = values.iter().sum::<f64>() / n;
        let var = values.iter().map(|e| (e - mean) * (e - mean)).sum::<f64>() / n;
        Some(Self {
            count: values.len(),
            rmse: (sse / n).sqrt(),
            mean,
            median: median_sorted(&sorted),
            std: var.sqrt(),
            min: sorted[0],
            max: sorted[sorted.len() - 1],
            sse,
            p95: percentile_sorted(&sorted, 95.0),
        })
    }
}

/// `numpy.median` of ascending, non-empty `sorted`.
fn median_sorted(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    if n % 2 == 1 {
        sorted[n / 2]
    } else {
        (sorted[n / 2 - 1] + sorted[n / 2]) / 2.0
    }
}

/// `numpy.percentile(v, q)` (linear method) of ascending `sorted`, `q` in percent.
/// The interpolation is numpy's `_lerp`, including its switch to the upper end for
/// fractions >= 0.5, so results match to the last bit on ordinary data.
pub fn percentile_sorted(sorted: &[f64], q_percent: f64) -> f64 {
    let Some(&last) = sorted.last() else {
        return f64::NAN;
    };
    let h = (sorted.len() - 1) as f64 * (q_percent / 100.0);
    let below = h.floor();
    let i = below as usize;
    if i + 1 >= sorted.len() {
        return last;
    }
    let (a, b, t) = (sorted[i], sorted[i + 1], h - below);
    let diff = b - a;
    if t >= 0.5 {
        b - diff * (1.0 - t)
    } else {
        a + diff * t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_follow_numpy_linear() {
        // numpy.percentile([1, 2, 3, 4], 95) = 3.85; numpy.percentile(range(1, 21), 95) = 19.05
        assert!((percentile_sorted(&[1.0, 2.0, 3.0, 4.0], 95.0) - 3.85).abs() < 1e-12);
        let twenty: Vec<f64> = (1..=20).map(f64::from).collect();
        assert!((percentile_sorted(&twenty, 95.0) - 19.05).abs() < 1e-12);
        assert_eq!(percentile_sorted(&[7.0], 95.0), 7.0);
        assert_eq!(percentile_sorted(&twenty, 100.0), 20.0);
        assert_eq!(percentile_sorted(&twenty, 0.0), 1.0);
    }

    #[test]
    fn statistics_of_a_known_series() {
        let s = Stats::of(&[3.0, 1.0, 4.0, 2.0]).unwrap();
        assert_eq!(
            (s.count, s.min, s.max, s.median, s.mean),
            (4, 1.0, 4.0, 2.5, 2.5)
        );
        assert_eq!(s.sse, 30.0);
        assert!((s.rmse - 7.5f64.sqrt()).abs() < 1e-15);
        assert!((s.std - 1.25f64.sqrt()).abs() < 1e-15);
        assert!((s.p95 - 3.85).abs() < 1e-12);
        assert!(Stats::of(&[]).is_none());
    }

    #[test]
    fn a_constant_series_has_zero_spread() {
        let s = Stats::of(&[1.0; 7]).unwrap();
        assert_eq!(
            (s.rmse, s.mean, s.std, s.p95, s.sse),
            (1.0, 1.0, 0.0, 1.0, 7.0)
        );
    }
}
