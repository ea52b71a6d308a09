//! The filter a run uses: pf-core's plain particle filter (the report's algorithm, the
//! default) or its multi-hypothesis filter (`hypotheses.enabled`, `data/params.wean.json`),
//! behind one interface.

use std::sync::Arc;
use std::time::Duration;

use pf_core::{
    Estimate, HypothesisFilter, OccupancyGrid, ParamError, Params, ParticleFilter, ParticlesView,
    Pose2, RangeTable, UpdateReport,
};

/// Either filter.
#[derive(Debug)]
pub enum Localizer {
    Hypotheses(Box<HypothesisFilter>),
    Plain(Box<ParticleFilter>),
}

impl Localizer {
    pub fn new(
        params: &Params,
        grid: Arc<OccupancyGrid>,
        table: Arc<RangeTable>,
        seed: u64,
    ) -> Result<Self, ParamError> {
        Ok(if params.hypotheses.enabled {
            Self::Hypotheses(Box::new(HypothesisFilter::new(params, grid, table, seed)?))
        } else {
            // `new` initialises the particles uniformly over free space.
            Self::Plain(Box::new(ParticleFilter::new(params, grid, table, seed)?))
        })
    }

    pub fn predict(&mut self, odom_prev: Pose2, odom_now: Pose2) {
        match self {
            Self::Hypotheses(f) => f.predict(odom_prev, odom_now),
            Self::Plain(f) => f.predict(odom_prev, odom_now),
        }
    }

    pub fn update(&mut self, ranges_cm: &[f32]) -> UpdateReport {
        match self {
            Self::Hypotheses(f) => f.update(ranges_cm),
            Self::Plain(f) => f.update(ranges_cm),
        }
    }

    pub fn estimate(&self) -> Estimate {
        match self {
            Self::Hypotheses(f) => f.estimate(),
            Self::Plain(f) => f.estimate(),
        }
    }

    pub fn particles(&self) -> ParticlesView<'_> {
        match self {
            Self::Hypotheses(f) => f.particles(),
            Self::Plain(f) => f.particles(),
        }
    }

    /// Wall-clock time the last update spent resampling (timing only).
    pub fn last_resample_time(&self) -> Duration {
        match self {
            Self::Hypotheses(f) => f.last_resample_time(),
            Self::Plain(f) => f.last_resample_time(),
        }
    }

    pub fn len(&self) -> usize {
        match self {
            Self::Hypotheses(f) => f.len(),
            Self::Plain(f) => f.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn expected_scan(&self, robot_pose: Pose2) -> Vec<f32> {
        match self {
            Self::Hypotheses(f) => f.expected_scan(robot_pose),
            Self::Plain(f) => f.expected_scan(robot_pose),
        }
    }

    pub fn beam_agreement(&self, robot_pose: Pose2, ranges_cm: &[f32], tolerance_cm: f64) -> f64 {
        match self {
            Self::Hypotheses(f) => f.beam_agreement(robot_pose, ranges_cm, tolerance_cm),
            Self::Plain(f) => f.beam_agreement(robot_pose, ranges_cm, tolerance_cm),
        }
    }

    /// Number of hypotheses alive (1 for the plain filter).
    pub fn hypothesis_count(&self) -> usize {
        match self {
            Self::Hypotheses(f) => f.hypothesis_count(),
            Self::Plain(_) => 1,
        }
    }
}
