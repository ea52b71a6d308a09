//! Accuracy of a replay against ground truth, the way the simulator issue states it: the
//! filter has converged once its position error drops below a threshold (0.5 m) and stays
//! there to the end; after that, the translation and heading RMSE.

use std::path::Path;

use anyhow::{Context, bail};
use pf_msgs::topics;

pub use crate::trajectory::StampedPose;

/// Position error below which the filter counts as converged, m.
pub const CONVERGED_M: f64 = 0.5;

/// Reads every `foxglove.PoseInFrame` of `topic`, in log-time order (with
/// [`crate::trajectory::load`]).
pub fn read_poses(path: &Path, topic: &str) -> anyhow::Result<Vec<StampedPose>> {
    Ok(crate::trajectory::load(path, topic, false)?
        .trajectory
        .poses)
}

/// The `/ground_truth` poses of a simulated recording.
pub fn read_ground_truth(path: &Path) -> anyhow::Result<Vec<StampedPose>> {
    read_poses(path, topics::GROUND_TRUTH)
}

/// Reads a ground-truth CSV written by `pf-replay simulate --ground-truth` (cm, rad, s).
pub fn read_ground_truth_csv(path: &Path) -> anyhow::Result<Vec<StampedPose>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if i == 0 && line.starts_with("ts_s") {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        let parsed: Option<Vec<f64>> = fields.iter().map(|f| f.trim().parse().ok()).collect();
        let v = match parsed {
            Some(v) if v.len() == 4 && v.iter().all(|x| x.is_finite()) && v[0] >= 0.0 => v,
            _ => bail!(
                "{}:{}: expected ts_s,x_cm,y_cm,theta_rad (4 finite numbers), got {line:?}",
                path.display(),
                i + 1
            ),
        };
        out.push(StampedPose::planar(
            pf_msgs::ns_from_secs(v[0]),
            v[1] / 100.0,
            v[2] / 100.0,
            v[3],
        ));
    }
    if out.is_empty() {
        bail!("{} holds no poses", path.display());
    }
    Ok(out)
}

/// The figures of one evaluation.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Accuracy {
    /// Estimates matched to a true pose.
    pub estimates: usize,
    /// Seconds from the window's start to the first estimate after which the position error
    /// stays below [`CONVERGED_M`]; `None` if it never does (or not at the end).
    pub converged_after_s: Option<f64>,
    /// After convergence (zero if never converged).
    pub translation_rmse_m: f64,
    /// Heading RMSE after convergence, deg.
    pub heading_rmse_deg: f64,
    /// Largest position error after convergence, m.
    pub max_translation_error_m: f64,
    /// Over the whole window.
    pub final_translation_error_m: f64,
}

impl Accuracy {
    /// Whether the figures meet the bounds: converged within `within_s`, RMSE at
    /// most 0.15 m and 3 degrees.
    pub fn meets(&self, within_s: f64) -> bool {
        self.converged_after_s.is_some_and(|t| t <= within_s)
            && self.translation_rmse_m <= 0.15
            && self.heading_rmse_deg <= 3.0
    }

    /// One line for people.
    pub fn describe(&self) -> String {
        match self.converged_after_s {
            Some(t) => format!(
                "converged after {t:.1} s; then translation RMSE {:.3} m, heading RMSE {:.2} deg, \
                 max error {:.3} m ({} estimates)",
                self.translation_rmse_m,
                self.heading_rmse_deg,
                self.max_translation_error_m,
                self.estimates
            ),
            None => format!(
                "did not converge (final error {:.2} m, {} estimates)",
                self.final_translation_error_m, self.estimates
            ),
        }
    }
}

/// The true pose at `time_ns`: exact when a true pose has that time (the simulator writes one
/// at every reading), else linear between the neighbours (nearest heading), `None` outside.
fn truth_at(truth: &[StampedPose], time_ns: u64) -> Option<StampedPose> {
    let i = truth.partition_point(|p| p.time_ns < time_ns);
    let after = truth.get(i)?;
    if after.time_ns == time_ns {
        return Some(*after);
    }
    let before = truth.get(i.checked_sub(1)?)?;
    let f = (time_ns - before.time_ns) as f64 / (after.time_ns - before.time_ns) as f64;
    let yaw = before.yaw_rad() + f * pf_core::angle_diff(after.yaw_rad(), before.yaw_rad());
    Some(StampedPose::planar(
        time_ns,
        before.x_m() + f * (after.x_m() - before.x_m()),
        before.y_m() + f * (after.y_m() - before.y_m()),
        yaw,
    ))
}

/// Evaluates the estimates with times in `[from_ns, until_ns)`; convergence time is
/// counted from `from_ns`.
pub fn evaluate(
    truth: &[StampedPose],
    estimates: &[StampedPose],
    from_ns: u64,
    until_ns: u64,
) -> Accuracy {
    let errors: Vec<(u64, f64, f64)> = estimates
        .iter()
        .filter(|e| e.time_ns >= from_ns && e.time_ns < until_ns)
        .filter_map(|e| {
            let t = truth_at(truth, e.time_ns)?;
            let d = (e.x_m() - t.x_m()).hypot(e.y_m() - t.y_m());
            Some((
                e.time_ns,
                d,
                pf_core::angle_diff(e.yaw_rad(), t.yaw_rad()).to_degrees(),
            ))
        })
        .collect();
    let settled = errors
        .iter()
        .rposition(|e| e.1 >= CONVERGED_M)
        .map_or(0, |i| i + 1);
    let after = &errors[settled..];
    let rms = |f: &dyn Fn(&(u64, f64, f64)) -> f64| {
        if after.is_empty() {
            0.0
        } else {
            (after.iter().map(|e| f(e).powi(2)).sum::<f64>() / after.len() as f64).sqrt()
        }
    };
    Accuracy {
        estimates: errors.len(),
        converged_after_s: after.first().map(|e| (e.0 - from_ns) as f64 * 1e-9),
        translation_rmse_m: rms(&|e| e.1),
        heading_rmse_deg: rms(&|e| e.2),
        max_translation_error_m: after.iter().map(|e| e.1).fold(0.0, f64::max),
        final_translation_error_m: errors.last().map_or(f64::NAN, |e| e.1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(t_s: f64, x_m: f64) -> StampedPose {
        StampedPose::planar((t_s * 1e9) as u64, x_m, 0.0, 0.0)
    }

    #[test]
    fn convergence_is_the_last_entry_into_the_bound() {
        let truth: Vec<_> = (0..=100)
            .map(|k| pose(k as f64 * 0.1, k as f64 * 0.1))
            .collect();
        // Error 3 m until 2 s, 0.1 m from then on except one 0.6 m blip at 3 s.
        let est: Vec<_> = (1..=100)
            .map(|k| {
                let t = k as f64 * 0.1;
                let err = if t < 2.0 {
                    3.0
                } else if k == 30 {
                    0.6
                } else {
                    0.1
                };
                pose(t, t + err)
            })
            .collect();
        let a = evaluate(&truth, &est, 0, u64::MAX);
        assert_eq!(a.estimates, 100);
        assert!((a.converged_after_s.unwrap() - 3.1).abs() < 1e-6, "{a:?}");
        assert!((a.translation_rmse_m - 0.1).abs() < 1e-9);
        assert!(a.meets(20.0) && !a.meets(3.0));
        // Never below the bound at the end.
        let lost: Vec<_> = (1..=100).map(|k| pose(k as f64 * 0.1, 50.0)).collect();
        let a = evaluate(&truth, &lost, 0, u64::MAX);
        assert_eq!(a.converged_after_s, None);
        assert!(!a.meets(20.0));
    }

    #[test]
    fn truth_is_interpolated_between_samples() {
        let truth = [pose(1.0, 0.0), pose(2.0, 1.0)];
        let t = truth_at(&truth, 1_500_000_000).unwrap();
        assert!((t.x_m() - 0.5).abs() < 1e-12);
        assert!(truth_at(&truth, 500_000_000).is_none());
        assert!(truth_at(&truth, 2_500_000_000).is_none());
    }
}
