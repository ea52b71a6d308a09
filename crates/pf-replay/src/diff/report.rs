//! The result of a diff as data: what `--json` prints and the table is made from.

use serde::Serialize;

use pf_eval::compare::{Comparison, Settings};
use pf_eval::stats::Stats;
use pf_eval::trajectory::Trajectory;

use super::provenance::ProvenanceDiff;

/// How poses were read and matched, stated in every report.
pub const TIME_SOURCE: &str = "MCAP log_time of each message (the message timestamp is not used)";
pub const ASSOCIATION: &str = "evo associate_trajectories: nearest stamp of the longer trajectory \
for each pose of the shorter one (the run if equal), within max_dt_s, no interpolation; \
a pose may be matched more than once";
pub const TOLERANCE_METRIC: &str = "ape_translation_m.rmse";

/// A file and topic that was read.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Source {
    pub path: String,
    pub topic: String,
    pub poses: usize,
    pub frame_ids: Vec<String>,
    /// Poses whose message timestamp differs from their log time.
    pub header_time_mismatches: usize,
}

impl Source {
    pub fn of(t: &Trajectory) -> Self {
        Self {
            path: t.path.display().to_string(),
            topic: t.topic.clone(),
            poses: t.len(),
            frame_ids: t.frame_ids.clone(),
            header_time_mismatches: t.header_mismatches,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SettingsReport {
    pub time_source: &'static str,
    pub association: &'static str,
    pub max_dt_s: f64,
    pub align: bool,
    pub rpe_delta_m: f64,
    pub tolerance_m: Option<f64>,
    pub tolerance_metric: &'static str,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AssociationReport {
    pub matched: usize,
    pub ref_unmatched: usize,
    pub run_unmatched: usize,
    /// Pairs whose partner was already matched by an earlier pose (evo keeps them).
    pub repeated_partners: usize,
    pub max_abs_dt_s: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AlignmentReport {
    pub rotation_deg: f64,
    pub translation_m: [f64; 2],
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RpeReport {
    pub delta_m: f64,
    pub pairs: usize,
    pub translation_m: Stats,
    pub rotation_deg: Stats,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunReport {
    pub name: String,
    pub source: Source,
    pub association: AssociationReport,
    pub alignment: Option<AlignmentReport>,
    pub ape_translation_m: Stats,
    pub ape_heading_deg: Stats,
    /// `null` when the matched run travels less than one `rpe_delta_m`.
    pub rpe: Option<RpeReport>,
    pub provenance: ProvenanceDiff,
    /// `null` without `--tolerance-m`.
    pub within_tolerance: Option<bool>,
}

impl RunReport {
    pub fn new(
        name: &str,
        run: &Trajectory,
        c: &Comparison,
        settings: &Settings,
        provenance: ProvenanceDiff,
        tolerance_m: Option<f64>,
    ) -> Self {
        let a = &c.association;
        Self {
            name: name.to_owned(),
            source: Source::of(run),
            association: AssociationReport {
                matched: a.pairs.len(),
                ref_unmatched: a.ref_unmatched,
                run_unmatched: a.run_unmatched,
                repeated_partners: a.reused,
                max_abs_dt_s: c.errors.iter().map(|e| e.dt_s().abs()).fold(0.0, f64::max),
            },
            alignment: c.alignment.map(|t| AlignmentReport {
                rotation_deg: t.rotation_rad.to_degrees(),
                translation_m: [t.tx_m, t.ty_m],
            }),
            ape_translation_m: c.translation,
            ape_heading_deg: c.heading,
            rpe: c.relative.as_ref().map(|r| RpeReport {
                delta_m: settings.rpe_delta_m,
                pairs: r.errors.pairs.len(),
                translation_m: r.translation,
                rotation_deg: r.rotation,
            }),
            provenance,
            within_tolerance: tolerance_m.map(|tol| c.translation.rmse <= tol),
        }
    }
}

/// The whole diff.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    pub tool: String,
    pub reference: Source,
    pub settings: SettingsReport,
    pub runs: Vec<RunReport>,
    /// Every run within tolerance; `null` without `--tolerance-m`.
    pub within_tolerance: Option<bool>,
}

impl Report {
    pub fn new(
        reference: &Trajectory,
        settings: &Settings,
        tolerance_m: Option<f64>,
        runs: Vec<RunReport>,
    ) -> Self {
        let within_tolerance =
            tolerance_m.map(|_| runs.iter().all(|r| r.within_tolerance == Some(true)));
        Self {
            tool: format!("pf-replay {}", env!("CARGO_PKG_VERSION")),
            reference: Source::of(reference),
            settings: SettingsReport {
                time_source: TIME_SOURCE,
                association: ASSOCIATION,
                max_dt_s: settings.max_dt_s,
                align: settings.align,
                rpe_delta_m: settings.rpe_delta_m,
                tolerance_m,
                tolerance_metric: TOLERANCE_METRIC,
            },
            runs,
            within_tolerance,
        }
    }
}
