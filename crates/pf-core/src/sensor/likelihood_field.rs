//! Likelihood-field range finder model (Thrun et al., Section 6.4, Table 6.3
//! `likelihood_field_range_finder_model`), over the map's exact distance
//! transform ([`crate::distance_field`]); no ray casting at run time.
//!
//! For each used beam `i` with reading `z_i` (every `beam_subsample`-th,
//! `range_bias_cm` subtracted as the beam model does) the endpoint is
//!
//! ```text
//! x_end = x_laser + z_i cos(theta + a_i),   y_end = y_laser + z_i sin(theta + a_i)
//! ln p_i = max(ln(z_hit * N(d; 0, sigma_hit^2) + z_rand / z_max), LOG_P_MIN)
//! ```
//!
//! where the laser sits `laser_offset_cm` ahead of the robot centre, `a_i` is
//! the beam's angle from the scan's [`ScanGeometry`], `d` is the distance
//! from the centre of the endpoint's cell to the near edge of the nearest
//! obstacle cell ([`LikelihoodFieldModel::distance_cm`]: the exact centre
//! distance of the transform minus half a cell), clamped to
//! `lf_max_distance_cm` (AMCL's
//! `laser_likelihood_max_dist`), `N` the Gaussian density per cm and
//! `z_max` the maximum range `max_range_cm`, so both terms are densities per
//! cm like the beam model's. The scan's log-likelihood is `sum_i ln p_i`
//! plus the free-space points' terms below.
//!
//! **Two additions to Table 6.3**, both measured on robotdata1 with
//! `cargo run --release -p pf-core --example field_margin` (the field's score
//! along the beam model's track against the place a field run settled on and
//! against a global search) and both on by default:
//! * *surface distance* (`sensor.lf_surface_distance`): inside an obstacle
//!   `d` is the endpoint cell's depth, its distance to the nearest open cell
//!   ([`crate::distance_field::DistanceField::inside_squared_cells`]), not 0.
//!   With 0 a robot facing into a pillar or into the Wean map's dark
//!   unexplored areas (P(occupied) 0.6-1, obstacles at the 0.5 threshold)
//!   had all 90 endpoints inside obstacles and scored each as a perfect hit:
//!   28 nats over the true pose at the first scan, where the filter settled;
//! * *free-space points* (`sensor.lf_free_back_cm`, `sensor.lf_free_fraction`):
//!   per used beam up to two points on the beam (50 cm before the endpoint
//!   and half way), which the laser saw empty, each scoring
//!   `ln p(d_free) - ln p(0)` with `d_free` the point's distance to the
//!   nearest free cell (0 in free space, about -3.7 nats deep in walls or
//!   unknown space; grey cells capped by `sensor.lf_free_grey_cm`). Table 6.3 "sees through walls": with the surface
//!   distance alone, the track a field run settled on (3-15 m off, its beams
//!   crossing corridor walls and ending near the walls behind) still beat
//!   the truth on 95 of 713 scans; with the points on none, and the filter
//!   localizes robotdata1. Two more lookups per beam, no ray casting.
//!
//! **Decisions** (AMCL's `likelihood_field` model, nav2 `amcl/sensors/laser`):
//! * max-range readings are skipped, as Table 6.3 and AMCL do, and so are
//!   readings within [`NEAR_MAX_SIGMAS`] `sigma_hit` below the maximum range
//!   ([`LikelihoodFieldModel::is_max_reading`]); NaN and negative readings
//!   are ignored;
//! * unknown cells are obstacles for the endpoints
//!   (`sensor.lf_unknown_is_obstacle`, default true; AMCL's are not), as
//!   the beam model's ray casts and the simulator's laser stop in them, and
//!   never free (a free-space point there pays);
//! * a free-space point in a grey cell (P(occupied) between
//!   `map.free_threshold` and `map.obstacle_threshold`, which rays pass)
//!   counts at most `sensor.lf_free_grey_cm` (default 0) from free space;
//! * an endpoint off the map scores the random floor only,
//!   `ln(z_rand / z_max)` (AMCL uses the clamped maximum distance there,
//!   which is the floor plus a hit tail of `exp(-50)` with its defaults);
//! * the textbook product `prod_i p_i` (a sum of logs), **not** AMCL's
//!   `p = 1 + sum_i p_i^3`. The cube sum is a heuristic that bounds how much
//!   one scan can separate particles (AMCL's beams are not independent);
//!   it is not a likelihood, cannot be compared with the beam model's scores
//!   nor combined with the multi-hypothesis filter's log-domain hypothesis
//!   weights and exponent, and a product of per-beam terms in the log domain
//!   is what the filter's normalisation, ESS and `mean_log_likelihood`
//!   assume for both models. Overconfidence is handled where the filter
//!   already handles it for the beam model (beam subsampling, the
//!   hypotheses' likelihood exponent);
//! * a robot whose laser is anywhere (even off the map) is scored; the filter's
//!   map prior ([`super::SensorModel::evaluate_with_prior`]) gives robots in
//!   obstacles, unknown or off the map [`LikelihoodFieldModel::outside_log_p`]
//!   per beam, the same `ln(floor) - ln 1000` as the beam model's outside score.
//!
//! **Fast path** ([`FieldScanLikelihood`]): the per-cell `ln p` does not
//! depend on the scan, so [`LikelihoodField`] stores it per cell once (and
//! the free-space points' per cell in a second grid, summed by the same loop
//! over the points' own offsets), quantised to a `u16` code per cell
//! (`likelihood_field/cells.rs`: 1.28 MB per grid for the Wean map, and the
//! codes add up exactly in integers). Per scan each used point's place in
//! the laser frame, in cells, is precomputed and rounded to `f32`; per
//! particle one `sin_cos`, then per point two `f32` multiply-adds (not
//! fused), a bounds test and the cell's code. On x86-64 CPUs with AVX2
//! (checked at run time) that loop runs eight points per instruction with
//! one masked gather (`likelihood_field/avx2.rs`), the same integer sums
//! (tested; [`FieldScanLikelihood::set_simd`] turns it off). Measured
//! (RESULTS.md, 2026-12-18 "lfvec") against the previous design (`f64`
//! geometry four points per instruction, `f32` cells summed in `f64` in a
//! fixed tree): 2.7x on a converged cloud, 7x on a uniform one.
//! **Snapped** (`sensor.lf_heading_bins` > 0, off by default; `snap.rs`):
//! the laser at its cell's centre and the heading at the nearest bin, as
//! the beam model's range table has them, so particles sharing a (cell,
//! bin) share one evaluation (a memo per chunk, as the beam model's) and a
//! miss is integer offsets and gathers. 4x the continuous field on a
//! converged cloud at 360 bins, but robotdata5's seeds then part by 0.068 m
//! (0.018 m at 3600 bins, where the memo hits too rarely to pay); see
//! `docs/localization.md`, "Sensor models: the likelihood field, measured".
//! **Tolerance vs [`FieldScanLikelihood::reference`]** (f64 trigonometry per
//! beam, [`crate::OccupancyGrid::cell_of`], the distance transform and
//! `exp`/`ln` per point): per cell read, endpoint or free-space point, the
//! code's quantisation, at most [`LikelihoodField::max_cell_error`]
//! (2.8e-5 nats for the defaults on the Wean map); and the `f32` geometry
//! puts a point within about `2^-21` times its coordinates (in cells: laser
//! place plus range; 0.01 cm on the Wean map) of a cell boundary in either
//! cell. Proptested on random maps, poses and scans, whole-cm axis-aligned
//! poses included, against the reference's bounds over those cells.

#[cfg(target_arch = "x86_64")]
mod avx2;
mod cells;
mod snap;

use super::{LOG_P_MIN, usable};
use crate::distance_field::DistanceField;
use crate::map::OccupancyGrid;
use crate::params::{MapParams, SensorParams};
use crate::pose::Pose2;
use crate::scan::ScanGeometry;
use cells::{Dims, Laser, QuantisedGrid};
use std::f64::consts::PI;
use std::sync::Arc;

/// Largest squared distance (cells^2) the tables distinguish: distances
/// beyond 255.998 cells count as that (25.6 m at 10 cm cells; only matters if
/// `lf_max_distance_cm` is larger).
pub const MAX_SQUARED_CELLS: u32 = u16::MAX as u32 - 1;

/// A reading at least `max_range_cm - NEAR_MAX_SIGMAS * lf_sigma_hit_cm` is a
/// max-range (no-return) reading, skipped like one at `max_range_cm`. Not a
/// parameter; not in the textbook (Table 6.3 skips `z = z_max` only).
///
/// Why: a laser's range noise also blurs its no-return value, as the
/// simulator's does (its `symmetric` scenario's laser reaches 8 m; a beam
/// with nothing within reach reads 81.79-81.82 m against the 81.83 m
/// maximum). Scored as a reading, such a beam's endpoint is off the map
/// wherever the robot is, but its free-space point half way (40.9 m out)
/// falls in a wall at one place and in free space at another: on Wean
/// `symmetric` seed 5 six such beams gave a look-alike 18 m from the truth
/// 3.7 nats each, 22 nats in all, its whole margin at the first scan
/// (`examples/field_margin.rs --beams 0`), and the hypotheses never held the
/// true place (6/10 localized by 60 s). The Wean logs read exactly 8183 cm
/// for no return (none of their 533,520 readings lies in 8000-8182 cm), so
/// they are unchanged.
pub const NEAR_MAX_SIGMAS: f64 = 3.0;

/// The likelihood field's parameters in the units the maths uses (cm).
#[derive(Clone, Debug, PartialEq)]
pub struct LikelihoodFieldModel {
    /// `z_hit` weight (`sensor.lf_z_hit`).
    pub z_hit: f64,
    /// `z_rand` weight (`sensor.lf_z_rand`).
    pub z_rand: f64,
    /// `sigma_hit`, cm (`sensor.lf_sigma_hit_cm`).
    pub sigma_hit_cm: f64,
    /// Distance clamp, cm (`sensor.lf_max_distance_cm`).
    pub max_distance_cm: f64,
    /// Maximum range `z_max`, cm (`sensor.max_range_cm`).
    pub max_range_cm: f64,
    /// `d` of an endpoint inside an obstacle is its depth, the distance to
    /// the nearest open cell (`sensor.lf_surface_distance`), not 0.
    pub surface_distance: bool,
    /// A free-space point this far before each endpoint, cm; 0: none
    /// (`sensor.lf_free_back_cm`).
    pub free_back_cm: f64,
    /// A free-space point at this fraction of each reading; 0: none
    /// (`sensor.lf_free_fraction`).
    pub free_fraction: f64,
    /// A free-space point in a grey cell counts as at most this far from
    /// free space, cm (`sensor.lf_free_grey_cm`).
    pub free_grey_cm: f64,
    /// Unknown cells are obstacles for the endpoints' distances
    /// (`sensor.lf_unknown_is_obstacle`).
    pub unknown_is_obstacle: bool,
}

impl LikelihoodFieldModel {
    /// From the validated sensor parameters.
    pub fn new(p: &SensorParams) -> Self {
        Self {
            z_hit: p.lf_z_hit,
            z_rand: p.lf_z_rand,
            sigma_hit_cm: p.lf_sigma_hit_cm,
            max_distance_cm: p.lf_max_distance_cm,
            max_range_cm: p.max_range_cm,
            surface_distance: p.lf_surface_distance,
            free_back_cm: p.lf_free_back_cm,
            free_fraction: p.lf_free_fraction,
            free_grey_cm: p.lf_free_grey_cm,
            unknown_is_obstacle: p.lf_unknown_is_obstacle,
        }
    }

    /// True if the (raw) reading `z_cm` counts as a max-range reading and is
    /// skipped: `z_cm >= max_range_cm - NEAR_MAX_SIGMAS * sigma_hit_cm`
    /// (see [`NEAR_MAX_SIGMAS`]).
    pub fn is_max_reading(&self, z_cm: f64) -> bool {
        z_cm >= self.max_range_cm - NEAR_MAX_SIGMAS * self.sigma_hit_cm
    }

    /// The free-space points of a (range-biased) reading `z_cm`, as ranges
    /// along the beam: `z - free_back_cm` and `free_fraction * z`, each only
    /// if enabled and ahead of the laser.
    pub fn free_points(&self, z_cm: f64) -> [Option<f64>; 2] {
        let back = z_cm - self.free_back_cm;
        let part = self.free_fraction * z_cm;
        [
            (self.free_back_cm > 0.0 && back > 0.0).then_some(back),
            (self.free_fraction > 0.0 && part > 0.0).then_some(part),
        ]
    }

    /// `ln p` of a free-space point `distance_cm` from the nearest free
    /// cell: `ln p(d) - ln p(0)` with `p` the mixture of
    /// [`log_probability`](Self::log_probability), i.e. 0 in free space and down to the hit
    /// term's whole gain (about -3.7 nats with the defaults) deep in
    /// non-free space.
    pub fn free_log_probability(&self, distance_cm: f64) -> f64 {
        self.log_probability(distance_cm) - self.log_probability(0.0)
    }

    /// [`free_log_probability`](Self::free_log_probability) of a point off
    /// the map (the clamped distance).
    pub fn off_map_free_log_p(&self) -> f64 {
        self.free_log_probability(self.max_distance_cm)
    }

    /// The random floor `z_rand / z_max`, per cm.
    pub fn floor(&self) -> f64 {
        self.z_rand / self.max_range_cm
    }

    /// `max(ln(z_hit N(d; 0, sigma^2) + z_rand / z_max), LOG_P_MIN)` for an
    /// endpoint `distance_cm` from the nearest obstacle (clamped to
    /// `max_distance_cm`).
    pub fn log_probability(&self, distance_cm: f64) -> f64 {
        let d = distance_cm.min(self.max_distance_cm);
        let s = self.sigma_hit_cm;
        let hit = (-(d * d) / (2.0 * s * s)).exp() / (s * (2.0 * PI).sqrt());
        (self.z_hit * hit + self.floor()).ln().max(LOG_P_MIN)
    }

    /// `ln p` of an endpoint off the map: the floor only.
    pub fn off_map_log_p(&self) -> f64 {
        self.floor().ln().max(LOG_P_MIN)
    }

    /// Per-beam score of an impossible robot pose (the filter's map prior):
    /// `ln(z_rand / z_max) - ln(1000)`, clamped at [`LOG_P_MIN`], as the beam
    /// model's [`super::BeamModel::outside_log_p`].
    pub fn outside_log_p(&self) -> f64 {
        (self.off_map_log_p() - 1000f64.ln()).max(LOG_P_MIN)
    }

    /// The distance `d` of a cell whose centre is `squared_cells` (cells^2,
    /// [`crate::distance_field::NO_OBSTACLE`] for none) from the nearest
    /// obstacle cell's centre, on a grid of `resolution_cm`: the centre
    /// distance minus half a cell (at least 0), i.e. to the obstacle cell's
    /// near edge, exact for obstacles along a row or column.
    ///
    /// Why not the centre distance (AMCL's): an endpoint on a wall's face
    /// lands in the wall cell (`d = 0`) or in the free cell before it, which
    /// the centre distance puts a whole cell away although the points in it
    /// are 0 to 1 cell from the face. Measured on the simulated demo run
    /// (`cargo bench -p pf-core --bench filter -- lf_localization`,
    /// tracking, 5 seeds): second-half RMSE 8 cm with the centre distance,
    /// 7 cm with this (the beam model: 1 cm); see RESULTS.md. The rest of
    /// that bias is the model's: endpoints inside a wall cost nothing.
    pub fn distance_cm(squared_cells: u32, resolution_cm: f64) -> f64 {
        let d2 = squared_cells.min(MAX_SQUARED_CELLS);
        (f64::from(d2).sqrt() - 0.5).max(0.0) * resolution_cm
    }

    /// `ln p` of a cell `squared_cells` from the nearest obstacle (see
    /// [`distance_cm`](Self::distance_cm)).
    fn log_probability_squared(&self, squared_cells: u32, resolution_cm: f64) -> f64 {
        self.log_probability(Self::distance_cm(squared_cells, resolution_cm))
    }
}

/// The likelihood field of one map: each cell's `ln p` for these
/// parameters, quantised (`likelihood_field/cells.rs`). Built once (it does not depend on the
/// scan), shared by [`Arc`] between filters.
#[derive(Clone, Debug)]
pub struct LikelihoodField {
    model: LikelihoodFieldModel,
    distances: DistanceField,
    /// The endpoints' `ln p` per cell.
    cells: QuantisedGrid,
    /// The free-space points' `ln p` per cell.
    free_cells: QuantisedGrid,
    /// The free-space points' squared distance (cells^2) to free space per
    /// cell, grey cells capped ([`free_squared_cells`]).
    free_squared: Vec<u32>,
}

impl LikelihoodField {
    /// The field of `grid` (the model map, after `map.erode_cm`) with
    /// `map.obstacle_threshold` (and `map.free_threshold` for the free-space
    /// points).
    pub fn build(grid: &OccupancyGrid, map: &MapParams, params: &SensorParams) -> Self {
        let model = LikelihoodFieldModel::new(params);
        let distances = DistanceField::build_with_unknown(
            grid,
            map.obstacle_threshold,
            map.free_threshold,
            model.unknown_is_obstacle,
        );
        let res = grid.resolution_cm();
        // Smallest squared distance whose distance reaches the clamp: every
        // larger one has the same ln p.
        let mut cap = ((model.max_distance_cm / res).powi(2).floor())
            .min(f64::from(MAX_SQUARED_CELLS)) as u32;
        while cap < MAX_SQUARED_CELLS
            && LikelihoodFieldModel::distance_cm(cap, res) < model.max_distance_cm
        {
            cap += 1;
        }
        let surface: Vec<u32>;
        let squared = if model.surface_distance {
            surface = distances
                .squared_cells()
                .iter()
                .zip(distances.inside_squared_cells())
                .map(|(&out, &inside)| if out == 0 { inside } else { out })
                .collect();
            &surface[..]
        } else {
            distances.squared_cells()
        };
        let lnp = |d2: u32| model.log_probability_squared(d2, res);
        let cells = QuantisedGrid::new(squared, cap, lnp, model.off_map_log_p());
        let free_lnp =
            |d2: u32| model.free_log_probability(LikelihoodFieldModel::distance_cm(d2, res));
        let free_squared = free_squared_cells(grid, map, &distances, model.free_grey_cm);
        let free_cells =
            QuantisedGrid::new(&free_squared, cap, free_lnp, model.off_map_free_log_p());
        Self {
            model,
            distances,
            cells,
            free_cells,
            free_squared,
        }
    }

    /// The model's parameters.
    pub fn model(&self) -> &LikelihoodFieldModel {
        &self.model
    }

    /// The distance transform under the field.
    pub fn distances(&self) -> &DistanceField {
        &self.distances
    }

    /// Bytes per cell of the stored codes (2: `likelihood_field/cells.rs`).
    pub fn bytes_per_cell(&self) -> usize {
        2
    }

    /// Bytes of the cell codes (the endpoints' and the free-space points').
    pub fn memory_bytes(&self) -> usize {
        self.cells.memory_bytes() + self.free_cells.memory_bytes()
    }

    /// The most one cell read (endpoint or free-space point) differs from
    /// the model's `ln p` by the quantisation (`likelihood_field/cells.rs`): half a code step
    /// of the coarser grid.
    pub fn max_cell_error(&self) -> f64 {
        self.cells.max_error().max(self.free_cells.max_error())
    }

    /// The cell index of `(x_cm, y_cm)` by [`OccupancyGrid::cell_of`]
    /// semantics, `None` off the map.
    fn reference_cell(&self, x_cm: f64, y_cm: f64) -> Option<usize> {
        let d = &self.distances;
        let res = d.resolution_cm();
        let (fx, fy) = ((x_cm / res).floor(), (y_cm / res).floor());
        (fx >= 0.0 && fy >= 0.0 && fx < d.width() as f64 && fy < d.height() as f64)
            .then(|| fy as usize * d.width() + fx as usize)
    }

    /// The reference `ln p` of a free-space point: the free cells'
    /// transform, `exp`/`ln`.
    fn reference_free_log_p(&self, x_cm: f64, y_cm: f64) -> f64 {
        self.reference_cell_free_log_p(self.reference_cell(x_cm, y_cm))
    }

    /// [`reference_free_log_p`](Self::reference_free_log_p) of cell `i`
    /// (`None`: off the map).
    fn reference_cell_free_log_p(&self, i: Option<usize>) -> f64 {
        match i {
            Some(i) => {
                let res = self.distances.resolution_cm();
                let d2 = self.free_squared[i];
                self.model
                    .free_log_probability(LikelihoodFieldModel::distance_cm(d2, res))
            }
            None => self.model.off_map_free_log_p(),
        }
    }

    /// The reference `ln p` of an endpoint: its cell by
    /// [`OccupancyGrid::cell_of`] semantics, the distance transform, `exp`/`ln`.
    fn reference_log_p(&self, x_cm: f64, y_cm: f64) -> f64 {
        self.reference_cell_log_p(self.reference_cell(x_cm, y_cm))
    }

    /// [`reference_log_p`](Self::reference_log_p) of cell `i` (`None`: off
    /// the map).
    fn reference_cell_log_p(&self, i: Option<usize>) -> f64 {
        let d = &self.distances;
        let res = d.resolution_cm();
        if let Some(i) = i {
            let mut d2 = d.squared_cells()[i];
            if d2 == 0 && self.model.surface_distance {
                // Inside an obstacle: its depth.
                d2 = d.inside_squared_cells()[i];
            }
            self.model.log_probability_squared(d2, res)
        } else {
            self.model.off_map_log_p()
        }
    }
}

/// Every cell's squared distance (cells^2) to the nearest free cell
/// ([`DistanceField::free_squared_cells`]), in grey cells (known, P(occupied)
/// in `[map.free_threshold, map.obstacle_threshold)`) at most the largest
/// squared distance whose [`LikelihoodFieldModel::distance_cm`] is within
/// `grey_cm`.
fn free_squared_cells(
    grid: &OccupancyGrid,
    map: &MapParams,
    distances: &DistanceField,
    grey_cm: f64,
) -> Vec<u32> {
    let res = grid.resolution_cm();
    // distance_cm(d2) = (sqrt(d2) - 0.5) * res <= grey_cm.
    let cells = grey_cm / res + 0.5;
    let cap = if cells * cells >= f64::from(MAX_SQUARED_CELLS) {
        MAX_SQUARED_CELLS
    } else {
        (cells * cells).floor() as u32
    };
    grid.occupancy()
        .iter()
        .zip(distances.free_squared_cells())
        .map(|(&o, &d2)| {
            let o = f64::from(o);
            if o >= map.free_threshold && o < map.obstacle_threshold {
                d2.min(cap)
            } else {
                d2
            }
        })
        .collect()
}

/// `1.5 * 2^52`: `(x + ROUND) - ROUND` is `x` rounded to an integer, and the
/// low 51 bits of `x + ROUND` hold that integer (for `|x| < 2^51`).
/// (The snapped model's floor, `snap.rs`.)
const ROUND: f64 = 6_755_399_441_055_744.0;

/// `floor(x)` for `|x| < 2^51` in plain arithmetic (no SSE4.1 `roundsd`
/// on the baseline x86-64 target; `f64::floor` is a library call there).
#[inline(always)]
fn floor_small(x: f64) -> f64 {
    let r = (x + ROUND) - ROUND;
    if r > x { r - 1.0 } else { r }
}

/// The likelihood field prepared for one scan; evaluate it for many poses.
#[derive(Clone, Debug)]
pub struct FieldScanLikelihood {
    field: Arc<LikelihoodField>,
    laser_offset_cm: f64,
    range_bias_cm: f64,
    subsample: usize,
    inv_resolution: f64,
    width: usize,
    height: usize,
    // Per scan:
    geometry: ScanGeometry,
    ranges: Vec<f32>,
    /// Each used beam's endpoint in the laser frame, in cells: ahead, left
    /// (for the snapped model's offsets).
    forward: Vec<f64>,
    left: Vec<f64>,
    /// The used beams' free-space points, likewise.
    free_forward: Vec<f64>,
    free_left: Vec<f64>,
    /// The same four rounded to `f32`, for the per-particle loop.
    forward32: Vec<f32>,
    left32: Vec<f32>,
    free_forward32: Vec<f32>,
    free_left32: Vec<f32>,
    outside_total: f64,
    /// The CPU runs the AVX2 kernel (`avx2.rs`); same results either way.
    avx2: bool,
    /// `sensor.lf_heading_bins` > 0: the snapped model (`snap.rs`).
    snap: Option<snap::Snap>,
}

impl FieldScanLikelihood {
    /// Uses only every `factor`-th of the beams it used
    /// (`sensor.beam_subsample` times `factor`) from the next
    /// [`prepare`](Self::prepare) on.
    pub(crate) fn thin_beams(&mut self, factor: usize) {
        self.subsample *= factor.max(1);
    }

    /// The model over `field` for these (validated) sensor parameters (the
    /// field must have been built with the same `lf_*` and `max_range_cm`).
    pub fn new(field: Arc<LikelihoodField>, params: &SensorParams) -> Self {
        let d = field.distances();
        Self {
            inv_resolution: 1.0 / d.resolution_cm(),
            width: d.width(),
            height: d.height(),
            field,
            laser_offset_cm: params.laser_offset_cm,
            range_bias_cm: params.range_bias_cm,
            subsample: params.beam_subsample.max(1),
            geometry: ScanGeometry::wean(),
            ranges: Vec::new(),
            forward: Vec::new(),
            left: Vec::new(),
            free_forward: Vec::new(),
            free_left: Vec::new(),
            forward32: Vec::new(),
            left32: Vec::new(),
            free_forward32: Vec::new(),
            free_left32: Vec::new(),
            outside_total: 0.0,
            avx2: crate::sensor::avx2_available(),
            snap: (params.lf_heading_bins > 0).then(|| snap::Snap::new(params.lf_heading_bins)),
        }
    }

    /// `sensor.lf_heading_bins`: 0 for the continuous model.
    pub fn heading_bins(&self) -> usize {
        self.snap.as_ref().map_or(0, snap::Snap::bins)
    }

    /// Uses the AVX2 kernel where the CPU has it (`true`, the default) or
    /// always the portable loop (`false`; for tests and benchmarks: both
    /// give the same results bit for bit).
    pub fn set_simd(&mut self, enabled: bool) {
        self.avx2 = enabled && crate::sensor::avx2_available();
    }

    /// True if [`log_likelihood`](Self::log_likelihood) runs the AVX2 kernel
    /// (x86-64 CPU with AVX2, SIMD not turned off).
    pub fn simd(&self) -> bool {
        self.avx2
    }

    /// The field.
    pub fn field(&self) -> &Arc<LikelihoodField> {
        &self.field
    }

    /// Number of beams used in the current scan (max-range readings are not).
    pub fn beams(&self) -> usize {
        self.forward.len()
    }

    /// Number of cells read per pose: the used beams' endpoints and their
    /// free-space points.
    pub fn points(&self) -> usize {
        self.forward.len() + self.free_forward.len()
    }

    /// [`LikelihoodFieldModel::outside_log_p`] per used beam of the scan.
    pub fn outside_log_likelihood(&self) -> f64 {
        self.outside_total
    }

    /// The (range-biased) reading of beam `i`, or `None` if it is not used.
    fn used_reading(&self, i: usize) -> Option<f64> {
        let z = self.ranges[i];
        (usable(z) && !self.field.model.is_max_reading(f64::from(z))).then(|| {
            let z = f64::from(z);
            if self.range_bias_cm > 0.0 {
                (z - self.range_bias_cm).max(0.0)
            } else {
                z
            }
        })
    }

    /// Prepares for a scan (`ranges_cm[i]` = beam `i`, pointing where
    /// `geometry` says). Reuses its buffers: after the first scan of a given
    /// size it does not allocate. Beams beyond `geometry.beams` are ignored.
    pub fn prepare(&mut self, ranges_cm: &[f32], geometry: &ScanGeometry) {
        self.geometry = *geometry;
        self.ranges.clear();
        self.ranges
            .extend_from_slice(&ranges_cm[..ranges_cm.len().min(geometry.beams)]);
        self.forward.clear();
        self.left.clear();
        self.free_forward.clear();
        self.free_left.clear();
        for i in (0..self.ranges.len()).step_by(self.subsample) {
            if let Some(z) = self.used_reading(i) {
                let (s, c) = geometry.beam_angle_rad(i).sin_cos();
                let k = self.inv_resolution;
                self.forward.push(z * k * c);
                self.left.push(z * k * s);
                for r in self.field.model.free_points(z).into_iter().flatten() {
                    self.free_forward.push(r * k * c);
                    self.free_left.push(r * k * s);
                }
            }
        }
        let to32 = |v: &[f64], out: &mut Vec<f32>| {
            out.clear();
            out.extend(v.iter().map(|&x| x as f32));
        };
        to32(&self.forward, &mut self.forward32);
        to32(&self.left, &mut self.left32);
        to32(&self.free_forward, &mut self.free_forward32);
        to32(&self.free_left, &mut self.free_left32);
        self.outside_total = self.forward.len() as f64 * self.field.model.outside_log_p();
        let points = self.points();
        if let Some(snap) = &mut self.snap {
            snap.reset(points);
        }
    }

    /// Log-likelihood of the prepared scan for one robot pose: the
    /// endpoints' sum, then the free-space points' (if any).
    /// With `sensor.lf_heading_bins` the snapped model's (`snap.rs`).
    #[inline]
    pub fn log_likelihood(&self, x_cm: f64, y_cm: f64, theta_rad: f64) -> f64 {
        if let Some(snap) = &self.snap {
            return self.snapped_log_likelihood(snap, x_cm, y_cm, theta_rad);
        }
        let (s, c) = theta_rad.sin_cos();
        let k = self.inv_resolution;
        let laser = Laser {
            x: ((x_cm + self.laser_offset_cm * c) * k) as f32,
            y: ((y_cm + self.laser_offset_cm * s) * k) as f32,
            s: s as f32,
            c: c as f32,
        };
        let (f, l) = (&self.forward32[..], &self.left32[..]);
        let ends = self.sum_cells(&self.field.cells, laser, f, l);
        if self.free_forward32.is_empty() {
            return ends;
        }
        let (f, l) = (&self.free_forward32[..], &self.free_left32[..]);
        ends + self.sum_cells(&self.field.free_cells, laser, f, l)
    }

    /// The grid's size.
    fn dims(&self) -> Dims {
        Dims {
            width: self.width,
            height: self.height,
        }
    }

    /// `sum_k ln p(cell of point k)` over `grid` for the points `(forward[k],
    /// left[k])` (cells, laser frame) of `laser`: the codes' integer sum (the
    /// AVX2 kernel where it runs, else the portable loop; the same integer),
    /// then its `ln p`.
    #[inline(always)]
    fn sum_cells(&self, grid: &QuantisedGrid, laser: Laser, forward: &[f32], left: &[f32]) -> f64 {
        let dims = self.dims();
        #[cfg(target_arch = "x86_64")]
        let sum = avx2::sum_codes(grid, dims, laser, forward, left, self.avx2);
        #[cfg(not(target_arch = "x86_64"))]
        let sum = None;
        let sum = sum.unwrap_or_else(|| cells::sum_codes(grid, dims, laser, forward, left));
        grid.total(forward.len(), sum)
    }

    /// Log-likelihoods of all poses (parallel over fixed chunks of particles,
    /// so thread-count independent); memoised by (cell, bin) with
    /// `sensor.lf_heading_bins` (`snap.rs`).
    pub fn evaluate(&self, x_cm: &[f64], y_cm: &[f64], theta_rad: &[f64], out: &mut [f64]) {
        self.evaluate_with_prior(|_, _| false, x_cm, y_cm, theta_rad, out);
    }

    /// [`evaluate`](Self::evaluate) with the map prior: a pose whose robot
    /// centre `blocked(x, y)` accepts scores
    /// [`outside_log_likelihood`](Self::outside_log_likelihood).
    pub fn evaluate_with_prior<B: Fn(f64, f64) -> bool + Sync>(
        &self,
        blocked: B,
        x_cm: &[f64],
        y_cm: &[f64],
        theta_rad: &[f64],
        out: &mut [f64],
    ) {
        if let Some(snap) = &self.snap {
            return self.evaluate_snapped(snap, &blocked, x_cm, y_cm, theta_rad, out);
        }
        super::par_fill_with_prior(out, &blocked, x_cm, y_cm, self.outside_total, |i| {
            self.log_likelihood(x_cm[i], y_cm[i], theta_rad[i])
        });
    }

    /// The reference: Table 6.3's loop for one robot pose on the prepared
    /// scan, in f64 with `cos`/`sin`/`exp`/`ln` per beam.
    /// With `sensor.lf_heading_bins` the snapped model's (`snap.rs`).
    pub fn reference(&self, robot: Pose2) -> f64 {
        if let Some(snap) = &self.snap {
            return self.snapped_reference(snap, robot);
        }
        let laser = robot.laser_pose(self.laser_offset_cm);
        let (mut sum, mut free) = (0.0, 0.0);
        for i in (0..self.ranges.len()).step_by(self.subsample) {
            let Some(z) = self.used_reading(i) else {
                continue;
            };
            let a = laser.theta_rad + self.geometry.beam_angle_rad(i);
            sum += self
                .field
                .reference_log_p(laser.x_cm + z * a.cos(), laser.y_cm + z * a.sin());
            for r in self.field.model.free_points(z).into_iter().flatten() {
                free += self
                    .field
                    .reference_free_log_p(laser.x_cm + r * a.cos(), laser.y_cm + r * a.sin());
            }
        }
        sum + free
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn room(
        w: usize,
        h: usize,
        extra: &[(usize, usize)],
        unknown: &[(usize, usize)],
    ) -> OccupancyGrid {
        let mut occ = vec![0.0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                if x == 0 || y == 0 || x == w - 1 || y == h - 1 {
                    occ[y * w + x] = 1.0;
                }
            }
        }
        for &(x, y) in extra {
            occ[y * w + x] = 0.8;
        }
        for &(x, y) in unknown {
            occ[y * w + x] = -1.0;
        }
        OccupancyGrid::new(w, h, 10.0, occ).unwrap()
    }

    fn lf_params() -> SensorParams {
        SensorParams {
            model: super::super::SensorModelKind::LikelihoodField,
            ..SensorParams::default()
        }
    }

    #[test]
    fn floor_small_is_floor() {
        for x in [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.0,
            3.0,
            7.999999999,
            8.0,
            -7.0,
            1e-300,
            -1e-300,
            123456.5,
            2f64.powi(50) + 1.0,
            -(2f64.powi(50)) - 0.5,
        ] {
            assert_eq!(floor_small(x), x.floor(), "{x}");
        }
    }

    proptest! {
        #[test]
        fn floor_small_matches_floor(x in -1e12..1e12f64) {
            prop_assert_eq!(floor_small(x), x.floor());
        }
    }

    #[test]
    fn hand_computed_beam() {
        // 20 x 10 room with a ring wall; laser at (55, 55) cm facing +x, one
        // 25 cm beam straight ahead: endpoint cell (8, 5), 4 cells below the
        // top wall row y = 9 (5 from y = 0, 8 from x = 0, 11 from x = 19).
        let g = room(20, 10, &[], &[]);
        let p = lf_params();
        let f = Arc::new(LikelihoodField::build(&g, &MapParams::default(), &p));
        let mut s = FieldScanLikelihood::new(f.clone(), &p);
        s.prepare(&[25.0], &ScanGeometry::new(1, 0.0, 0.0));
        assert_eq!(s.beams(), 1);
        let robot = Pose2::new(55.0 - 25.0, 55.0, 0.0);
        let want = f.model().log_probability(35.0);
        assert!((s.reference(robot) - want).abs() < 1e-12);
        let err = f.max_cell_error();
        assert!(err < 4e-5, "{err}");
        assert!((s.log_likelihood(robot.x_cm, robot.y_cm, 0.0) - want).abs() <= err * 3.0);
        let m = f.model();
        let n0 = 1.0 / (20.0 * (2.0 * PI).sqrt());
        let floor = 2.0 / 8183.0;
        assert!((m.log_probability(0.0) - (0.5 * n0 + floor).ln()).abs() < 1e-12);
        assert!((m.log_probability(1e9) - m.log_probability(200.0)).abs() < 1e-15);
        assert_eq!(m.off_map_log_p(), floor.ln());
        assert!((m.outside_log_p() - (floor.ln() - 1000f64.ln())).abs() < 1e-12);
    }

    #[test]
    fn max_range_nan_and_negative_readings_are_skipped() {
        let g = room(20, 10, &[], &[]);
        let p = SensorParams {
            beam_subsample: 1,
            ..lf_params()
        };
        let f = Arc::new(LikelihoodField::build(&g, &MapParams::default(), &p));
        let mut s = FieldScanLikelihood::new(f, &p);
        // 8183 is the maximum; 8130 is within 3 sigma_hit (20 cm) below it,
        // 8120 is not.
        let ranges = [100.0, 8183.0, 9000.0, f32::NAN, -1.0, 50.0, 8130.0, 8120.0];
        s.prepare(&ranges, &ScanGeometry::from_start_end(8, -1.0, 1.0));
        assert_eq!(s.beams(), 3);
        assert_eq!(
            s.outside_log_likelihood(),
            3.0 * s.field().model().outside_log_p()
        );
    }

    #[test]
    fn off_map_endpoints_score_the_floor_and_unknown_is_not_an_obstacle() {
        let g = room(20, 10, &[], &[(10, 5)]);
        let p = SensorParams {
            lf_unknown_is_obstacle: false,
            ..lf_params()
        };
        let f = Arc::new(LikelihoodField::build(&g, &MapParams::default(), &p));
        let mut s = FieldScanLikelihood::new(f.clone(), &p);
        s.prepare(&[5000.0], &ScanGeometry::new(1, 0.0, 0.0));
        let v = s.log_likelihood(50.0, 50.0, 0.0);
        // Both free-space points (4950 and 2500 cm along) are off the map too.
        let m = f.model();
        let want = m.off_map_log_p() + 2.0 * m.off_map_free_log_p();
        assert!(
            (v - want).abs() <= 3.0 * f.max_cell_error(),
            "{v} vs {want}"
        );
        assert!(
            (m.off_map_free_log_p() - (m.off_map_log_p() - m.log_probability(0.0))).abs() < 1e-12
        );
        // The unknown cell (10, 5) is 4 cells from the ring, not 0.
        assert_eq!(f.distances().distance_cm(10, 5), Some(40.0));
    }

    #[test]
    fn an_endpoint_on_unknown_space_is_a_hit_by_default() {
        // Regression (simulated Wean `nominal` seed 8): beams ending where
        // the map turns unknown, where the ray casts stop, scored the floor.
        let unknown: Vec<(usize, usize)> = (1..9).map(|y| (15, y)).collect();
        let g = room(20, 10, &[], &unknown);
        // Laser at x = 55 cm facing +x: a 100 cm beam ends in cell 15.
        let robot = Pose2::new(55.0 - 25.0, 55.0, 0.0);
        let plain = SensorParams {
            beam_subsample: 1,
            lf_free_back_cm: 0.0,
            lf_free_fraction: 0.0,
            ..lf_params()
        };
        let (hit, f) = one_beam(&g, &plain, robot, 100.0);
        // Cell 15 is 1 cell deep in the unknown strip: (1 - 0.5) cells.
        // (Within the cells' quantisation: one endpoint read.)
        assert!((hit - f.model().log_probability(5.0)).abs() <= f.max_cell_error() + 1e-9);
        let amcl = SensorParams {
            lf_unknown_is_obstacle: false,
            ..plain
        };
        // Without: the nearest obstacle is the ring wall, 4 cells away.
        let (far, f) = one_beam(&g, &amcl, robot, 100.0);
        assert!((far - f.model().log_probability(35.0)).abs() <= f.max_cell_error() + 1e-9);
        assert!(hit > far + 1.0, "{hit} vs {far}");
    }

    #[test]
    fn a_free_space_point_in_a_grey_cell_costs_at_most_lf_free_grey_cm() {
        // Regression (Wean map, real and simulated runs): a beam crossing a
        // grey area (P(occupied) 0.2-0.5, which the ray casts pass) paid for
        // its free-space points like one crossing a wall.
        let mut occ = vec![0.0f32; 40 * 10];
        for y in 0..10 {
            for x in 0..40 {
                if x == 0 || y == 0 || x == 39 || y == 9 {
                    occ[y * 40 + x] = 1.0;
                } else if (10..30).contains(&x) {
                    occ[y * 40 + x] = 0.3;
                }
            }
        }
        let g = OccupancyGrid::new(40, 10, 10.0, occ).unwrap();
        // Laser at x = 55 cm facing +x; a 330 cm beam ends on the wall at
        // x 385: its points at 280 cm (x 335, free) and 165 cm (x 220, cell
        // 22 of the grey strip, 8 cells from the free cell 30: 75 cm).
        let robot = Pose2::new(55.0 - 25.0, 55.0, 0.0);
        let with = |grey_cm: f64| SensorParams {
            beam_subsample: 1,
            lf_free_grey_cm: grey_cm,
            ..lf_params()
        };
        let (free, f) = one_beam(&g, &with(0.0), robot, 330.0);
        let (capped, fc) = one_beam(&g, &with(20.0), robot, 330.0);
        let (full, ff) = one_beam(&g, &with(200.0), robot, 330.0);
        let m = f.model();
        // Each sum reads three quantised cells (the endpoint and two points).
        let tol =
            |other: &LikelihoodField| 3.0 * (f.max_cell_error() + other.max_cell_error()) + 1e-9;
        // Capped at 20 cm: the largest squared distance within it, 6 cells^2
        // ((sqrt 6 - 0.5) cells = 19.5 cm).
        let cap_cm = LikelihoodFieldModel::distance_cm(6, 10.0);
        assert!(cap_cm <= 20.0 && LikelihoodFieldModel::distance_cm(7, 10.0) > 20.0);
        assert!((capped - free - m.free_log_probability(cap_cm)).abs() <= tol(&fc));
        assert!((full - free - m.free_log_probability(75.0)).abs() <= tol(&ff));
        assert!(full < capped && capped < free);
    }

    /// A 60 x 20 room split by a 6-cell-thick block (x 20..26) with its
    /// own ring wall: beams ending deep in the block, and beams crossing it.
    fn split_room() -> OccupancyGrid {
        let block: Vec<(usize, usize)> = (20..26)
            .flat_map(|x| (1..19).map(move |y| (x, y)))
            .collect();
        room(60, 20, &block, &[])
    }

    /// One beam of `z_cm` straight ahead of `robot` on `g`: the fast score
    /// (checked against the reference) and the field.
    fn one_beam(
        g: &OccupancyGrid,
        p: &SensorParams,
        robot: Pose2,
        z_cm: f32,
    ) -> (f64, Arc<LikelihoodField>) {
        let f = Arc::new(LikelihoodField::build(g, &MapParams::default(), p));
        let mut s = FieldScanLikelihood::new(f.clone(), p);
        s.prepare(&[z_cm], &ScanGeometry::new(1, 0.0, 0.0));
        let fast = s.log_likelihood(robot.x_cm, robot.y_cm, robot.theta_rad);
        let tol = s.points() as f64 * f.max_cell_error() + 1e-9;
        assert!((fast - s.reference(robot)).abs() <= tol);
        (fast, f)
    }

    #[test]
    fn a_robot_facing_into_a_thick_block_does_not_score_every_beam_as_a_hit() {
        // Regression (robotdata1): with d = 0 in every obstacle cell, a robot
        // whose beams all end inside a pillar or a dark unexplored area scored
        // each beam as a perfect hit and beat the true pose.
        let g = split_room();
        let plain = SensorParams {
            beam_subsample: 1,
            lf_free_back_cm: 0.0,
            lf_free_fraction: 0.0,
            ..lf_params()
        };
        let zero = SensorParams {
            lf_surface_distance: false,
            ..plain.clone()
        };
        // Laser at x = 170 cm facing +x: a 60 cm beam ends at 230 cm, three
        // cells (x 20, 21, 22 -> cell 23) inside the block that starts at 200.
        let robot = Pose2::new(170.0 - 25.0, 95.0, 0.0);
        let (v_zero, f) = one_beam(&g, &zero, robot, 60.0);
        assert!((v_zero - f.model().log_probability(0.0)).abs() <= f.max_cell_error());
        // Cell 23 is 3 cells from the open cell 26: (3 - 0.5) cells = 25 cm.
        let (v_surface, f) = one_beam(&g, &plain, robot, 60.0);
        assert_eq!(f.distances().inside_squared_cells()[9 * 60 + 23], 9);
        assert!((v_surface - f.model().log_probability(25.0)).abs() <= f.max_cell_error());
        assert!(v_surface < v_zero - 0.5, "{v_surface} vs {v_zero}");
    }

    #[test]
    fn a_beam_through_a_wall_pays_for_its_free_space_points() {
        // From x = 100 cm facing +x a 495 cm beam crosses the block (200-260
        // cm) and ends on the ring wall at 595 cm: a good endpoint, but one of
        // its free-space points lands inside the block.
        let g = split_room();
        let on = SensorParams {
            beam_subsample: 1,
            lf_free_back_cm: 50.0,
            lf_free_fraction: 0.3,
            ..lf_params()
        };
        let off = SensorParams {
            lf_free_back_cm: 0.0,
            lf_free_fraction: 0.0,
            ..on.clone()
        };
        let robot = Pose2::new(100.0 - 25.0, 95.0, 0.0);
        let score = |p: &SensorParams, z: f32| one_beam(&g, p, robot, z);
        // Points at 495 - 50 = 445 cm (x 545, free) and 0.3 * 495 = 148.5 cm
        // (x 248.5, cell 24 inside the block: 2 cells from the free cell 26,
        // 1.5 cells = 15 cm from free space).
        let (v_on, f) = score(&on, 495.0);
        let (v_off, _) = score(&off, 495.0);
        let m = f.model();
        // Four cells read in all (one endpoint each, two free-space points).
        let tol = 4.0 * f.max_cell_error();
        assert!((v_off - v_on + m.free_log_probability(15.0)).abs() <= tol);
        assert!(m.free_log_probability(15.0) < -0.1);
        // A beam that stops at the block's face (100 cm -> x 200) has its
        // points (50 and 30 cm along) in free space: they cost nothing.
        let (face_on, _) = score(&on, 100.0);
        let (face_off, _) = score(&off, 100.0);
        assert!((face_on - face_off).abs() <= tol);
        assert_eq!(m.free_log_probability(0.0), 0.0);
        assert!(m.off_map_free_log_p() < -3.5);
    }

    #[test]
    fn every_cell_is_within_its_quantisation_error() {
        let g = room(30, 20, &[(7, 7), (20, 12)], &[(3, 3)]);
        let p = lf_params();
        let f = LikelihoodField::build(&g, &MapParams::default(), &p);
        assert_eq!(f.bytes_per_cell(), 2);
        assert_eq!(f.memory_bytes(), 2 * 2 * (30 * 20 + 2));
        let err = f.max_cell_error();
        for i in 0..30 * 20 {
            let ends = f.cells.value(f.cells.code(i));
            let free = f.free_cells.value(f.free_cells.code(i));
            assert!((ends - f.reference_cell_log_p(Some(i))).abs() <= err);
            assert!((free - f.reference_cell_free_log_p(Some(i))).abs() <= err);
        }
        // Free space is exactly 0 for a free-space point.
        assert_eq!(f.free_cells.value(f.free_cells.code(5 * 30 + 5)), 0.0);
    }

    #[test]
    fn avx2_kernel_equals_the_portable_loop() {
        // Poses on and off a 30 x 20 map, endpoints on cell boundaries
        // (whole-cell readings from whole-cell poses), beam counts that leave
        // every remainder of a block of eight.
        let g = room(30, 20, &[(7, 7), (20, 12)], &[(3, 3)]);
        let p = SensorParams {
            beam_subsample: 1,
            ..lf_params()
        };
        let f = Arc::new(LikelihoodField::build(&g, &MapParams::default(), &p));
        for beams in [1, 7, 8, 9, 16, 181, 361] {
            let scan: Vec<f32> = (0..beams).map(|i| (i * 10 % 400) as f32).collect();
            let geometry = ScanGeometry::from_start_end(beams, -PI, PI);
            let mut s = FieldScanLikelihood::new(f.clone(), &p);
            s.prepare(&scan, &geometry);
            assert_eq!(s.simd(), crate::sensor::avx2_available());
            let mut portable = s.clone();
            portable.set_simd(false);
            assert!(!portable.simd());
            for i in 0..400 {
                let (x, y) = ((i % 40) as f64 * 10.0 - 50.0, (i / 40) as f64 * 25.0 - 30.0);
                let t = i as f64 * 0.25 - 3.0;
                let (a, b) = (s.log_likelihood(x, y, t), portable.log_likelihood(x, y, t));
                assert_eq!(a.to_bits(), b.to_bits(), "{beams} beams at ({x}, {y}, {t})");
            }
        }
    }

    /// The reference's bounds for one pose when each point may land in any
    /// cell within `eps(point)` cells of it (x and y), the `f32` geometry's
    /// rounding: the sums of the smallest and of the largest reference
    /// `ln p` over those cells (off the map where they are).
    fn reference_bounds(s: &FieldScanLikelihood, robot: Pose2) -> (f64, f64) {
        let f = s.field();
        let res = f.distances().resolution_cm();
        let laser = robot.laser_pose(s.laser_offset_cm);
        let (w, h) = (s.width as f64, s.height as f64);
        let (mut lo, mut hi) = (0.0, 0.0);
        let mut add = |x_cm: f64, y_cm: f64, z_cm: f64, free: bool| {
            let (gx, gy) = (x_cm / res, y_cm / res);
            // 2^-20 (16 units in the last place of f32) of the magnitudes
            // the f32 arithmetic rounds: the laser's cell coordinates and the
            // point's range, in cells.
            let eps =
                2f64.powi(-20) * ((laser.x_cm.abs() + laser.y_cm.abs() + 2.0 * z_cm) / res + 1.0);
            let (mut a, mut b) = (f64::INFINITY, f64::NEG_INFINITY);
            for cx in [(gx - eps).floor(), (gx + eps).floor()] {
                for cy in [(gy - eps).floor(), (gy + eps).floor()] {
                    let i = (cx >= 0.0 && cy >= 0.0 && cx < w && cy < h)
                        .then(|| cy as usize * s.width + cx as usize);
                    let v = if free {
                        f.reference_cell_free_log_p(i)
                    } else {
                        f.reference_cell_log_p(i)
                    };
                    (a, b) = (a.min(v), b.max(v));
                }
            }
            lo += a;
            hi += b;
        };
        for i in (0..s.ranges.len()).step_by(s.subsample) {
            let Some(z) = s.used_reading(i) else {
                continue;
            };
            let a = laser.theta_rad + s.geometry.beam_angle_rad(i);
            add(laser.x_cm + z * a.cos(), laser.y_cm + z * a.sin(), z, false);
            for r in f.model().free_points(z).into_iter().flatten() {
                add(laser.x_cm + r * a.cos(), laser.y_cm + r * a.sin(), r, true);
            }
        }
        (lo, hi)
    }

    #[test]
    fn the_true_pose_scores_best() {
        // A simulated scan (exact ray casts, 361 half-degree beams) from a
        // pose in an L-shaped room scores higher there than 20 cm or 5 deg off.
        let g = room(60, 40, &[(30, 20), (31, 20), (30, 21), (31, 21)], &[]);
        let sp = SensorParams {
            beam_subsample: 1,
            ..lf_params()
        };
        let geometry = ScanGeometry::from_start_end(361, -PI / 2.0, PI / 2.0);
        let truth = Pose2::new(150.0, 120.0, 0.3);
        let laser = truth.laser_pose(sp.laser_offset_cm);
        let scan: Vec<f32> = (0..361)
            .map(|i| {
                crate::cast_ray(
                    &g,
                    laser.x_cm,
                    laser.y_cm,
                    laser.theta_rad + geometry.beam_angle_rad(i),
                    sp.max_range_cm,
                    0.5,
                ) as f32
            })
            .collect();
        let f = Arc::new(LikelihoodField::build(&g, &MapParams::default(), &sp));
        let mut s = FieldScanLikelihood::new(f, &sp);
        s.prepare(&scan, &geometry);
        let at = |p: Pose2| s.log_likelihood(p.x_cm, p.y_cm, p.theta_rad);
        let best = at(truth);
        for off in [
            Pose2::new(20.0, 0.0, 0.0),
            Pose2::new(-20.0, 0.0, 0.0),
            Pose2::new(0.0, 20.0, 0.0),
            Pose2::new(0.0, -20.0, 0.0),
            Pose2::new(0.0, 0.0, 0.09),
            Pose2::new(0.0, 0.0, -0.09),
        ] {
            let p = Pose2::new(
                truth.x_cm + off.x_cm,
                truth.y_cm + off.y_cm,
                truth.theta_rad + off.theta_rad,
            );
            assert!(at(p) < best - 10.0, "{off:?}: {} vs {best}", at(p));
        }
    }

    /// A random map: `w x h` cells of 5-20 cm, obstacles, unknown and free.
    fn map() -> impl Strategy<Value = OccupancyGrid> {
        (5usize..40, 5usize..40, 5.0..20.0f64).prop_flat_map(|(w, h, res)| {
            prop::collection::vec(
                prop_oneof![6 => Just(0.0f32), 1 => Just(1.0f32), 1 => Just(-1.0f32), 1 => 0.0f32..1.0],
                w * h,
            )
            .prop_map(move |occ| OccupancyGrid::new(w, h, res, occ).unwrap())
        })
    }

    fn reading() -> impl Strategy<Value = f32> {
        prop_oneof![
            6 => 0.0f32..600.0,
            1 => Just(8183.0f32),
            1 => Just(-1.0f32),
            1 => Just(f32::NAN),
        ]
    }

    proptest! {
        #[test]
        fn fast_matches_reference(
            grid in map(),
            ranges in prop::collection::vec(reading(), 1..400),
            poses in prop::collection::vec((-50.0..450.0f64, -50.0..450.0f64, -7.0..7.0f64), 1..10),
            sub in 1usize..4,
            start in -3.2..0.0f64,
            span in 0.0..6.3f64,
            sigma in 3.0..100.0f64,
            max_distance in 5.0..400.0f64,
            z in (0.0..1.0f64, 0.001..1.0f64),
            bias in prop::sample::select(vec![0.0, 6.0]),
            surface in any::<bool>(),
            free_back in prop::sample::select(vec![0.0, 30.0, 50.0]),
            free_fraction in prop::sample::select(vec![0.0, 0.25, 0.5]),
            bins in prop::sample::select(vec![0usize, 0, 1, 7, 360, 720]),
            grey in prop::sample::select(vec![0.0, 20.0, 200.0]),
            unknown in any::<bool>(),
        ) {
            let p = SensorParams {
                lf_free_grey_cm: grey,
                lf_unknown_is_obstacle: unknown,
                lf_heading_bins: bins,
                lf_surface_distance: surface,
                lf_free_back_cm: free_back,
                lf_free_fraction: free_fraction,
                beam_subsample: sub,
                lf_sigma_hit_cm: sigma,
                lf_max_distance_cm: max_distance,
                lf_z_hit: z.0,
                lf_z_rand: z.1,
                range_bias_cm: bias,
                ..lf_params()
            };
            let f = Arc::new(LikelihoodField::build(&grid, &MapParams::default(), &p));
            let mut s = FieldScanLikelihood::new(f.clone(), &p);
            let geometry = ScanGeometry::from_start_end(ranges.len(), start, start + span);
            s.prepare(&ranges, &geometry);
            // Half a code step per cell read (`cells.rs`).
            let tol = f.max_cell_error() * s.points() as f64 + 1e-9;
            let mut portable = s.clone();
            portable.set_simd(false);
            // Also whole-cm, axis-aligned poses: points on cell boundaries.
            let rounded = poses.iter().map(|&(x, y, _)| (x.round(), y.round(), 0.0));
            for (x, y, t) in poses.clone().into_iter().chain(rounded) {
                let fast = s.log_likelihood(x, y, t);
                // The AVX2 kernel (where it runs) is the portable loop bit for bit.
                prop_assert_eq!(fast.to_bits(), portable.log_likelihood(x, y, t).to_bits());
                let pose = Pose2::new(x, y, t);
                let slow = s.reference(pose);
                if bins == 0 {
                    // The continuous model's f32 geometry: a point within
                    // rounding of a cell boundary may read the neighbour.
                    let (lo, hi) = reference_bounds(&s, pose);
                    prop_assert!(lo <= slow + 1e-9 && slow <= hi + 1e-9);
                    prop_assert!(fast >= lo - tol && fast <= hi + tol, "({x}, {y}, {t}): fast {fast} ref {slow} in [{lo}, {hi}] tol {tol}");
                } else {
                    prop_assert!((fast - slow).abs() <= tol, "({x}, {y}, {t}): fast {fast} ref {slow} tol {tol}");
                }
            }
            // The batch (memoised when snapped, with the map prior) gives
            // each pose's own value bit for bit, AVX2 or not.
            let (xs, ys, ts): (Vec<f64>, Vec<f64>, Vec<f64>) = poses
                .iter()
                .flat_map(|&(x, y, t)| [(x, y, t), (x + 0.01, y, t + 1e-4), (x, y, t)])
                .fold((vec![], vec![], vec![]), |mut v, (x, y, t)| {
                    v.0.push(x);
                    v.1.push(y);
                    v.2.push(t);
                    v
                });
            let blocked = |x: f64, _y: f64| x < 0.0;
            for model in [&s, &portable] {
                let mut out = vec![0.0; xs.len()];
                model.evaluate_with_prior(blocked, &xs, &ys, &ts, &mut out);
                for i in 0..xs.len() {
                    let want = if blocked(xs[i], ys[i]) {
                        model.outside_log_likelihood()
                    } else {
                        model.log_likelihood(xs[i], ys[i], ts[i])
                    };
                    prop_assert_eq!(out[i].to_bits(), want.to_bits(), "pose {}", i);
                }
            }
        }
    }
}
