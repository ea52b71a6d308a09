//! One reference/run comparison, in evo's order: associate by time, align (optional),
//! absolute errors, relative errors.

use anyhow::bail;

use super::align::{Rigid2, umeyama_rigid};
use super::ape::{PoseError, ape};
use super::associate::{Association, associate};
use super::planar::PlanarPose;
use super::rpe::{RelativeErrors, rpe};
use super::stats::Stats;
use super::trajectory::{Trajectory, format_secs};

/// What a comparison needs to know (validated).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// Largest stamp difference of a matched pair, s (evo `--t_max_diff`).
    pub max_dt_s: f64,
    /// Rigid 2-D Umeyama alignment of the run onto the reference (evo `-a`).
    pub align: bool,
    /// Travelled distance of an RPE pair, m (evo `--delta D --delta_unit m`).
    pub rpe_delta_m: f64,
}

/// RPE results summarised.
#[derive(Clone, Debug, PartialEq)]
pub struct Relative {
    /// The per-pair errors.
    pub errors: RelativeErrors,
    /// Statistics of the translation errors, m.
    pub translation: Stats,
    /// Statistics of the rotation errors, deg.
    pub rotation: Stats,
}

/// Everything one run's comparison found.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    /// Which poses were matched.
    pub association: Association,
    /// The alignment applied to the run (identity without `--align`).
    pub alignment: Option<Rigid2>,
    /// The absolute error of every matched pair, in time order.
    pub errors: Vec<PoseError>,
    /// Statistics of the translation errors, m.
    pub translation: Stats,
    /// Statistics of the heading errors, deg.
    pub heading: Stats,
    /// `None` when the matched run travels less than one delta.
    pub relative: Option<Relative>,
}

fn span(t: &Trajectory) -> String {
    let (Some(first), Some(last)) = (t.poses.first(), t.poses.last()) else {
        return "no poses".to_owned();
    };
    format!(
        "{} poses, t {} .. {} s",
        t.len(),
        format_secs(first.time_ns),
        format_secs(last.time_ns)
    )
}

/// Compares `run` with `reference`. No matched pose is an error naming both time spans.
pub fn compare(
    reference: &Trajectory,
    run: &Trajectory,
    settings: &Settings,
) -> anyhow::Result<Comparison> {
    let stamps = |t: &Trajectory| t.poses.iter().map(|p| p.time_s()).collect::<Vec<_>>();
    let association = associate(&stamps(reference), &stamps(run), settings.max_dt_s);
    if association.pairs.is_empty() {
        bail!(
            "no poses matched within --max-dt {} s: reference {} {} ({}), run {} {} ({})",
            settings.max_dt_s,
            reference.path.display(),
            reference.topic,
            span(reference),
            run.path.display(),
            run.topic,
            span(run)
        );
    }
    let alignment = if settings.align {
        let pick = |t: &Trajectory, i: usize| (t.poses[i].x_m(), t.poses[i].y_m());
        let (run_xy, ref_xy): (Vec<_>, Vec<_>) = association
            .pairs
            .iter()
            .map(|&(r, e)| (pick(run, e), pick(reference, r)))
            .unzip();
        Some(
            umeyama_rigid(&run_xy, &ref_xy)
                .map_err(|e| anyhow::anyhow!("{}: {e:#}", run.path.display()))?,
        )
    } else {
        None
    };
    let errors = ape(
        reference,
        run,
        &association.pairs,
        &alignment.unwrap_or(Rigid2::IDENTITY),
    );
    let series = |f: fn(&PoseError) -> f64| errors.iter().map(f).collect::<Vec<_>>();
    let (Some(translation), Some(heading)) = (
        Stats::of(&series(|e| e.translation_m)),
        Stats::of(&series(|e| e.heading_deg)),
    ) else {
        bail!("no matched poses");
    };
    let matched_ref: Vec<PlanarPose> = errors.iter().map(|e| e.reference).collect();
    let matched_run: Vec<PlanarPose> = errors.iter().map(|e| e.run).collect();
    let relative_errors = rpe(&matched_ref, &matched_run, settings.rpe_delta_m);
    let relative = match (
        Stats::of(&relative_errors.translation_m),
        Stats::of(&relative_errors.rotation_deg),
    ) {
        (Some(translation), Some(rotation)) => Some(Relative {
            errors: relative_errors,
            translation,
            rotation,
        }),
        _ => None,
    };
    Ok(Comparison {
        association,
        alignment,
        errors,
        translation,
        heading,
        relative,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::tests::{at, trajectory};

    const SETTINGS: Settings = Settings {
        max_dt_s: 0.01,
        align: false,
        rpe_delta_m: 1.0,
    };

    /// A loop of 200 poses at 10 Hz.
    fn circuit() -> Vec<(f64, f64, f64, f64)> {
        (0..200)
            .map(|i| {
                let a = f64::from(i) * 0.05;
                (f64::from(i) * 0.1, 5.0 * a.cos(), 3.0 * a.sin(), a + 1.5)
            })
            .collect()
    }

    fn make(f: impl Fn((f64, f64, f64, f64)) -> (f64, f64, f64, f64)) -> Trajectory {
        trajectory(
            circuit()
                .into_iter()
                .map(|p| {
                    let (t, x, y, yaw) = f(p);
                    at(t, x, y, yaw)
                })
                .collect(),
        )
    }

    #[test]
    fn a_constant_one_metre_offset_has_rmse_one() {
        let reference = make(|p| p);
        let run = make(|(t, x, y, yaw)| (t, x + 0.6, y - 0.8, yaw));
        let c = compare(&reference, &run, &SETTINGS).unwrap();
        assert_eq!(c.association.pairs.len(), 200);
        let s = c.translation;
        for v in [s.rmse, s.mean, s.median, s.min, s.max, s.p95] {
            assert!((v - 1.0).abs() < 1e-12, "{s:?}");
        }
        assert!(s.std < 1e-12 && (s.sse - 200.0).abs() < 1e-9);
        assert!(c.heading.max < 1e-9);
        // A pure offset is invisible to the relative error.
        assert!(c.relative.unwrap().translation.max < 1e-12);
    }

    #[test]
    fn a_rotation_about_the_origin_aligns_to_zero() {
        let reference = make(|p| p);
        let (s, c) = 0.3f64.sin_cos();
        let run = make(|(t, x, y, yaw)| (t, c * x - s * y, s * x + c * y, yaw + 0.3));
        let unaligned = compare(&reference, &run, &SETTINGS).unwrap();
        assert!(unaligned.translation.rmse > 0.5);
        assert!((unaligned.heading.mean - 0.3f64.to_degrees()).abs() < 1e-9);
        let aligned = compare(
            &reference,
            &run,
            &Settings {
                align: true,
                ..SETTINGS
            },
        )
        .unwrap();
        assert!(
            aligned.translation.rmse < 1e-12,
            "{:?}",
            aligned.translation
        );
        assert!(aligned.heading.max < 1e-9, "{:?}", aligned.heading);
        assert!((aligned.alignment.unwrap().rotation_rad + 0.3).abs() < 1e-12);
    }

    #[test]
    fn a_time_shift_beyond_max_dt_matches_nothing() {
        let reference = make(|p| p);
        let run = make(|(t, x, y, yaw)| (t + 0.02, x, y, yaw));
        let err = compare(&reference, &run, &SETTINGS)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("no poses matched within --max-dt 0.01 s"),
            "{err}"
        );
        // Within a wider window every pose finds its (identical) partner.
        let wide = Settings {
            max_dt_s: 0.03,
            ..SETTINGS
        };
        assert_eq!(compare(&reference, &run, &wide).unwrap().errors.len(), 200);
    }
}
