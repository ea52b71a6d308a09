//! Filter parameters. Defaults are the reference report's Table 1.
//!
//! Every struct is `#[serde(default, deny_unknown_fields)]`: a JSON file may
//! give any subset of keys, a misspelt key is an error. [`Params::validate`]
//! checks ranges once, naming the dotted key (`sensor.sigma_hit_cm`); after a
//! successful [`crate::ParticleFilter::new`] no filter step can fail.

use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// All parameters of the localizer, grouped as in the JSON file.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Odometry motion model.
    pub motion: MotionParams,
    /// Sensor models (beam range finder, likelihood field).
    pub sensor: SensorParams,
    /// Particle set and resampling.
    pub filter: FilterParams,
    /// Map interpretation and the range lookup table.
    pub map: MapParams,
    /// Multi-hypothesis tracking ([`crate::hypotheses`]), a component of the filter.
    pub hypotheses: HypothesisParams,
}

/// `sample_motion_model_odometry` (Thrun, Burgard, Fox, *Probabilistic
/// Robotics*, Table 5.6). Each noise term is Gaussian with the textbook's
/// **variance** `alpha_i * delta^2 + ...` (standard deviation = its square
/// root); see [`crate::motion`]. Lengths are in cm, so e.g. `alpha2` converts
/// cm^2 of translation into rad^2 of rotation variance.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct MotionParams {
    /// Rotation variance per rotation^2 (rad^2/rad^2). Textbook `alpha1`. Default 0.0001.
    pub alpha1: f64,
    /// Rotation variance per translation^2 (rad^2/cm^2). Textbook `alpha2`. Default 0.0001.
    pub alpha2: f64,
    /// Translation variance per translation^2 (cm^2/cm^2). Textbook `alpha3`. Default 0.005.
    pub alpha3: f64,
    /// Translation variance per rotation^2 (cm^2/rad^2). Textbook `alpha4`. Default 0.005.
    pub alpha4: f64,
    /// Below this odometry translation (cm) the first rotation `delta_rot1`
    /// is taken as 0 and the whole turn goes into `delta_rot2` (atan2 of a
    /// near-zero vector is noise). Not in the textbook. Default 0.01 cm.
    pub min_translation_cm: f64,
}

impl Default for MotionParams {
    fn default() -> Self {
        Self {
            alpha1: 0.0001,
            alpha2: 0.0001,
            alpha3: 0.005,
            alpha4: 0.005,
            min_translation_cm: 0.01,
        }
    }
}

/// Beam range finder model (Thrun et al., Table 6.1 `beam_range_finder_model`)
/// with the report's definitions: per beam
/// `p = z_hit*p_hit + z_short*p_short + z_max*p_max + z_rand*p_rand`, the
/// mixture weights unnormalised as in the report. See [`crate::sensor`].
/// `model` selects it or the likelihood field (Table 6.3,
/// [`crate::sensor::likelihood_field`]), whose own keys start with `lf_`;
/// `max_range_cm`, `beam_subsample`, `laser_offset_cm` and `range_bias_cm`
/// apply to both.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SensorParams {
    /// Weight of the hit (measurement noise) component. Textbook `z_hit`. Default 15.
    pub z_hit: f64,
    /// Weight of the short (unexpected object) component. Textbook `z_short`. Default 2.
    pub z_short: f64,
    /// Weight of the max-range (failure) component. Textbook `z_max`. Default 1.5.
    pub z_max: f64,
    /// Weight of the random-measurement component. Textbook `z_rand`. Default 500.
    pub z_rand: f64,
    /// Standard deviation of the hit Gaussian, cm. Textbook `sigma_hit`. Default 20 cm;
    /// Table 1 (`data/params.report.json`, [`SensorParams::report`]) has 100 cm. Not
    /// specific to one map: on the simulator's demo and Wean maps (default filter, issue 11's
    /// closing note) 20 and 100 both localize every `nominal` and `symmetric` run, 20 with
    /// equal or lower RMSE; on the five real Wean logs (with their calibration,
    /// `data/params.wean.json`, and the default filter) 100 leaves robotdata2 and 5 ending
    /// 12 m from the place every seed of 20 cm agrees on, and robotdata3 seeds 0.18 m apart.
    pub sigma_hit_cm: f64,
    /// Rate of the short-reading exponential, **per metre**. Textbook
    /// `lambda_short`. Default 15 per m (= 0.15 per cm: mean 6.7 cm).
    ///
    /// The report gives "15" without a unit. All components of the mixture
    /// are densities per cm of range ([`crate::sensor`]); read per cm, the
    /// exponential would have a mean of 0.07 cm, below the laser's 1 cm
    /// resolution, i.e. a spike at exactly 0. Per metre gives a few-cm scale
    /// for things right in front of the laser. With Table 1 the component
    /// outweighs the random floor only for readings under 11 cm and is
    /// negligible (< 1e-7 of it) beyond 1.2 m. Measured: robotdata1.log has
    /// no reading under 20 cm (33 of 128,340 under 50 cm), and the bench's
    /// localization check gives the same result with either unit for the
    /// seeds that converge (`cargo bench -p pf-core --bench filter`).
    pub lambda_short_per_m: f64,
    /// Maximum range of the laser, cm: readings at or beyond it are "max"
    /// readings (the likelihood field also skips those within 3
    /// `lf_sigma_hit_cm` below it, see
    /// [`crate::sensor::likelihood_field::NEAR_MAX_SIGMAS`]), ray casts are
    /// clipped to it. Textbook `z_max` (the range).
    /// Default 8183 cm (the Wean logs' no-return value).
    pub max_range_cm: f64,
    /// Use every k-th beam (beams 0, k, 2k, ...). Default 2 (90 of 180 beams).
    pub beam_subsample: usize,
    /// Distance of the laser ahead of the robot centre, cm. Default 25 cm
    /// (Wean `instruct.txt`).
    pub laser_offset_cm: f64,
    /// Subtracted from every reading below `max_range_cm` before the beam
    /// model compares it with the map (clamped at 0), cm. The Wean map draws
    /// walls into the corridors: corridors are about 218 cm wide in the map
    /// and about 250 cm in the scans, 16 cm per side; at well-localised poses
    /// the readings exceed the map's ranges by 15-25 cm (mode +20 cm on
    /// robotdata1). With a sharp `sigma_hit_cm` that offset alone costs the
    /// true pose more than a look-alike place. 0 leaves the readings alone
    /// (maps that match the world, e.g. the simulator's). Default 0 (Table 1
    /// has no such term); `data/params.wean.json` thins the map by one cell
    /// (`map.erode_cm` 10) and takes the remaining 6 cm here. Measured with
    /// the erosion (survey, seeds 0-9): 0, 6, 10 and 17 cm all keep every log's
    /// seeds within 5 cm, 25 cm loses robotdata2.
    pub range_bias_cm: f64,
    /// Which sensor model weighs the particles: `"beam"` (Table 6.1 over the
    /// range table, the report's model) or `"likelihood_field"` (Table 6.3
    /// over the map's distance transform, no ray casting at run time; uses the
    /// `lf_*` keys below). Not in the textbook (a choice between its models).
    /// Default `"beam"`. See [`SensorModelKind`].
    pub model: SensorModelKind,
    /// Likelihood field: weight of the hit component, Thrun et al. Table 6.3
    /// `z_hit` (AMCL `laser_z_hit`). Default 0.5.
    ///
    /// The likelihood field has its own mixture weights rather than reusing
    /// `z_hit` / `z_rand`: those are the report's unnormalised beam-model
    /// weights (15 and 500), balanced against the beam model's short and max
    /// components and kept exact for `data/params.report.json`. Table 6.3's
    /// `z_hit + z_rand` is 1 (max readings are skipped, not scored); with
    /// AMCL's 0.5 / 0.5 and 20 cm a perfect endpoint is worth
    /// `ln(1 + 0.5 N(0; 0, 20^2) / (0.5 / 8183)) = 5.1` nats over one in
    /// empty space (AMCL's own defaults, whose Gaussian has no normaliser
    /// and whose `z_rand / z_max` is per metre of a 100 m range: 4.6 nats).
    /// Keeping both sets lets one file switch `model` without silently
    /// reusing values tuned for the other model.
    pub lf_z_hit: f64,
    /// Likelihood field: weight of the random-measurement component (its
    /// density is `1 / max_range_cm`, per cm). Table 6.3 `z_random` (AMCL
    /// `laser_z_rand`). Default 2.
    ///
    /// Only the ratio `lf_z_hit / lf_z_rand` matters (scaling both adds the
    /// same constant to every particle's score): 0.5 / 2 is Table 6.3's
    /// normalised 0.2 / 0.8. A perfect endpoint is worth
    /// `ln(1 + 0.5 N(0; 0, 20^2) / (2 / 8183)) = 3.7` nats over one in empty
    /// space (5.1 with AMCL's 0.5 / 0.5).
    ///
    /// Why 2 (measured, `--params data/params.wean.json --set
    /// sensor.model=likelihood_field`, seeds 0-2, worst pair of the mean over
    /// the second half): with 0.5 robotdata5's seeds part by 0.061 m (at
    /// 71-80 s, in a corridor whose length only a door recess and the far
    /// wall fix, the seeds lock 0.1-0.35 m apart); with 2 the five logs
    /// agree within 0.039/0.015/0.029/0.012/0.024 m. With 5 they agree
    /// within 0.025 m but the simulated Wean kidnap (recovery on) falls to
    /// 8 of 10; with 2 it is 9 of 10 on both maps, 10 of 10 with 0.5.
    pub lf_z_rand: f64,
    /// Likelihood field: standard deviation of the Gaussian of an endpoint's
    /// distance to the nearest obstacle, cm. Table 6.3 `sigma_hit` (AMCL
    /// `laser_sigma_hit`, 0.2 m). Default 20 cm. Separate from
    /// `sigma_hit_cm` because Table 1's 100 cm (the beam model's range noise)
    /// would blur the field across a 2 m corridor.
    pub lf_sigma_hit_cm: f64,
    /// Likelihood field: distances to the nearest obstacle are clamped to
    /// this, cm (AMCL `laser_likelihood_max_dist`, 2.0 m). Beyond about 4
    /// `lf_sigma_hit_cm` the hit term is negligible anyway; the clamp bounds
    /// the lookup table. Not in the textbook. Default 200 cm.
    pub lf_max_distance_cm: f64,
    /// Likelihood field: `d` is the distance to the nearest obstacle
    /// *surface* from either side, so an endpoint inside an obstacle region
    /// scores its depth (the distance to the nearest open cell) instead of
    /// Table 6.3's and AMCL's 0 (false). Not in the textbook. Default true.
    ///
    /// Why: a real endpoint lies on a surface; one deep inside a thick wall,
    /// a pillar or the Wean map's dark unexplored areas (P(occupied) 0.6-1,
    /// obstacles at `map.obstacle_threshold` 0.5) means the beam went
    /// through it. With 0 there, a robot facing into such an area scored
    /// every beam as a perfect hit: on robotdata1's first scan that beat the
    /// true pose by 28 nats, and the field never localized the log.
    pub lf_surface_distance: bool,
    /// Likelihood field: a free-space point this far before each endpoint,
    /// cm; 0 turns it off. Not in the textbook (Table 6.3 ignores the space
    /// a beam crossed: "the sensor can see through walls"). Default 50 cm.
    ///
    /// Each used beam adds up to two points along the beam, here and at
    /// `lf_free_fraction` of the reading, that the laser saw empty. Each
    /// scores `ln p(d) - ln p(0)` with `p` the field's mixture and `d` the
    /// point's distance to the nearest free cell (P(occupied) below
    /// `map.free_threshold`): 0 in free space, down to about -3.7 nats (the
    /// hit term's whole gain) deep in walls, grey or unknown space or off
    /// the map. Two more lookups per beam, no ray casting.
    ///
    /// Why: on robotdata1 a pose whose beams cross the corridor walls and end
    /// near the walls behind them scores as well as the truth. Over the log
    /// the track a field run settled on (3-15 m off) beat the beam model's
    /// track on 95 of 713 scans without these points and on none with both.
    pub lf_free_back_cm: f64,
    /// Likelihood field: a free-space point at this fraction of each reading
    /// (see `lf_free_back_cm`); 0 turns it off. Not in the textbook.
    /// Default 0.5.
    pub lf_free_fraction: f64,
    /// Likelihood field: a free-space point in a grey cell (known, P(occupied)
    /// at least `map.free_threshold` and below `map.obstacle_threshold`: a
    /// cell the beam model's rays pass) counts as at most this far from free
    /// space, cm; points in obstacles, unknown cells or off the map keep
    /// their whole distance to free space. Not in the textbook. Default 0
    /// (grey cells cost nothing); `lf_max_distance_cm` (200) scores grey
    /// like any other non-free cell, as before 2026-12-18.
    ///
    /// Why 0 (measured 2026-12-18, lfacc; `--params data/params.wean.json
    /// --set sensor.model=likelihood_field`, recovery on, seeds 0-2): the
    /// Wean map has 110,000 grey cells (rooms, erosion's wall edges) against
    /// 48,000 free ones. Where a robot looks across grey space its true pose
    /// paid up to 3.7 nats per point, the fit dipped (simulated Wean
    /// `nominal` seed 8, 0.04 m from the truth: 1.3 nats per beam), the
    /// recovery's lost trigger fired and its search moved the run 9-26 m:
    /// robotdata2, 3 and 4 had 552/1126, 255/621 and 243/300 second-half
    /// estimates more than 1 m from the beam model's track (every seed
    /// alike). With 0: none on any log, seeds agree within
    /// 0.034/0.017/0.037/0.021/0.015 m. 50 stops none of the jumps. Inside
    /// walls the distance stays the one to *free* space: measured to the
    /// nearest open cell instead, a robot 6 m up the corridor of robotdata1
    /// beat the truth at the first scan and the run stayed there.
    pub lf_free_grey_cm: f64,
    /// Likelihood field: unknown cells count as obstacles for the endpoints'
    /// distances (and, with `lf_surface_distance`, an endpoint deep in
    /// unknown space scores its depth), as the beam model's ray casts, its
    /// range table and the simulator's laser stop in them. Table 6.3 and
    /// AMCL count only known obstacles. Not in the textbook. Default true.
    ///
    /// Why (measured 2026-12-18, lfacc, with `lf_free_grey_cm` 0, default
    /// filter, recovery on): on the simulated Wean `nominal` seed 8 the robot
    /// drives a strip of free cells between a 7 m grey area and unknown space
    /// (x 57-61 m, y 22-28 m); 25 of 90 true endpoints lie on the unknown
    /// border and scored the floor, the fit dipped, a search moved the run
    /// 24 m at 60 s. With true it stays within 0.05 m (Wean nominal 10/10,
    /// RMSE 0.009-0.068 m; was 8/10). The real logs keep their agreement
    /// (above); robotdata1-5's beams rarely end in unknown space.
    pub lf_unknown_is_obstacle: bool,
    /// Likelihood field: 0 scores every particle at its own pose; `N > 0`
    /// snaps it the way the beam model's range table does: the laser to the
    /// centre of its cell and the heading to the nearest of `N` bins (the
    /// laser offset taken along the bin's heading), so that particles sharing
    /// a (cell, bin) share one evaluation (a memo per chunk of particles, as
    /// the beam model's) and each bin's beam endpoints are whole-cell offsets
    /// computed once per scan. Not in the textbook (a speed choice, like the
    /// beam model's 1-degree table). Default 0 (see `docs/localization.md`,
    /// "Sensor models: the likelihood field, measured", for the measurements).
    pub lf_heading_bins: usize,
}

/// Largest `sensor.lf_heading_bins` (0.1-degree bins; the per-scan offset
/// tables stay a few MB).
pub const MAX_LF_HEADING_BINS: usize = 3_600;

impl Default for SensorParams {
    fn default() -> Self {
        Self {
            z_hit: 15.0,
            z_short: 2.0,
            z_max: 1.5,
            z_rand: 500.0,
            sigma_hit_cm: 20.0,
            lambda_short_per_m: 15.0,
            max_range_cm: 8183.0,
            beam_subsample: 2,
            laser_offset_cm: 25.0,
            range_bias_cm: 0.0,
            model: SensorModelKind::Beam,
            lf_z_hit: 0.5,
            lf_z_rand: 2.0,
            lf_sigma_hit_cm: 20.0,
            lf_max_distance_cm: 200.0,
            lf_surface_distance: true,
            lf_free_back_cm: 50.0,
            lf_free_fraction: 0.5,
            lf_free_grey_cm: 0.0,
            lf_unknown_is_obstacle: true,
            lf_heading_bins: 0,
        }
    }
}

impl SensorParams {
    /// The reference report's Table 1 sensor model: `sigma_hit_cm` 100 (the
    /// default is 20), no range bias (named so tests say what they rely on).
    pub fn report() -> Self {
        Self {
            sigma_hit_cm: 100.0,
            range_bias_cm: 0.0,
            ..Self::default()
        }
    }

    /// `lambda_short` converted to per cm.
    pub fn lambda_short_per_cm(&self) -> f64 {
        self.lambda_short_per_m / 100.0
    }
}

/// Particle set size and resampling policy.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct FilterParams {
    /// Number of particles `M`. Default 10,000.
    pub particles: usize,
    /// Size of the particle set drawn by global initialisation
    /// ([`crate::ParticleFilter::init_uniform_free`], also what
    /// [`crate::ParticleFilter::new`] starts from); the set keeps this size
    /// for the first `initial_updates` used scans and is then reduced to
    /// `particles` by low-variance resampling. Not in Table 1 (the report
    /// starts with `M` uniform particles): with 10,000 particles spread over
    /// Wean's free space the chance that one starts within ~30 cm and ~15 deg
    /// of the truth is small, and resampling every scan then locks onto a
    /// look-alike place. Starting larger and letting the first scan weight
    /// the set is the "large initial set" of KLD-sampling (Fox 2003;
    /// Thrun et al. Sec. 8.3.7) with a fixed size. Values below `particles`
    /// (e.g. 0) mean "no larger initial set". Initialisation from a pose
    /// (`init_gaussian`) always uses `particles`. Default 200,000.
    pub initial_particles: usize,
    /// Number of used scans the `initial_particles` set is kept for before
    /// it is reduced to `particles` (at the end of that update). Range
    /// `1..=1000`. Default 1.
    pub initial_updates: usize,
    /// Roughening: after every resampling each copy is moved by independent
    /// Gaussian noise with this standard deviation in x and in y, cm
    /// (Gordon, Salmond, Smith 1993, "roughening"; not in the textbook's
    /// Table 8.2 nor in the report: set both to 0 for the report's filter).
    /// Why: the beam model is sharp enough that one scan can give a single
    /// particle nearly all the weight, and Table 1's motion noise is tiny
    /// (about 1 cm of spread per second of driving), so a cloud that
    /// collapsed onto a particle 30-50 cm from the truth crept back at about
    /// 1 cm/s (measured on simulated runs: 10-40 s). With 1 cm the cloud
    /// re-spreads after every scan and settles within about 2 s. It is
    /// process noise, so more is not better on real data, where the map
    /// does not fit the scans exactly: on robotdata1.log 2 cm moved the
    /// second half of the trajectory 1.4 m (RMSE) off the one the
    /// unroughened filter's converging seeds share and lowered beam
    /// agreement from 0.53 to 0.49; 1 cm stays within 0.13-0.25 m of it
    /// (0.52), 0.5 cm is too little for the simulated runs. Default 1 cm.
    pub roughen_xy_cm: f64,
    /// Roughening noise of the heading, rad (see `roughen_xy_cm`).
    /// Default 0.005 rad (0.29 deg).
    pub roughen_theta_rad: f64,
    /// Resample (low-variance, Thrun Table 4.4) after a sensor update when the
    /// effective sample size `1 / sum w^2` is below this fraction of `M`.
    /// `1.0` (the default) means **every** sensor update, as the report does;
    /// `0.0` never resamples. Range `[0, 1]`.
    pub resample_ess_fraction: f64,
    /// A sensor update is skipped (reported as `skipped`) unless the odometry
    /// moved more than this distance, cm, or turned more than
    /// `update_min_rotation_rad`, since the last applied update; the first scan
    /// after initialisation is always used. ROS amcl's `update_min_d`.
    /// Default 0: only scans taken while the robot stands exactly still are
    /// skipped. Re-weighting with the same scan of the same place over and
    /// over counts one piece of evidence many times and, with resampling
    /// every scan, wipes out the particle diversity (the Wean logs start with
    /// 1-27 identical stationary scans).
    pub update_min_translation_cm: f64,
    /// See `update_min_translation_cm`; rad. ROS amcl's `update_min_a`. Default 0.
    pub update_min_rotation_rad: f64,
    /// Tempering of the single cloud's weight step: each particle's weight is
    /// multiplied by `p(z | x)^evidence_exponent` (the scan log-likelihood
    /// times this). The beams of one scan are not independent (neighbouring
    /// beams see the same wall), so the product over ~90 beams overstates
    /// the evidence of one scan; AMCL's `max_beams` and the hypotheses'
    /// `hypotheses.evidence_exponent` discount it the same way. 1 is Table
    /// 8.2 (the report's filter). Range `(0, 1]`. Default 1.
    pub evidence_exponent: f64,
    /// The single cloud's estimate: 0 is the weighted mean of the whole set
    /// (the report's); above 0 the weighted mean of its heaviest cluster, the
    /// particles within this distance (cm) of a mode found by mean shift
    /// (see `filter/mode.rs`), so that a cloud still holding two look-alike
    /// places reports one of them, not a pose between them. Default 0.
    pub estimate_radius_cm: f64,
    /// The map prior of the weight step (on the map as given, before
    /// `map.erode_cm`): false (the report's) makes a
    /// particle impossible only where its robot centre is in a blocking cell
    /// (`map.obstacle_threshold`, unknown, off the map); true also where the
    /// cell is not free (`P(occupied) >= map.free_threshold`). Wean's map
    /// surrounds its corridors with large grey areas (P(occupied) 0.2-0.5)
    /// that are neither: the beam model's ray casts pass through them and
    /// rule them out, but the likelihood field sees only the few obstacle
    /// cells inside them, and on robotdata1 its estimate settled there
    /// (15-30 m from the truth, 20-60 % of the estimates outside free
    /// space). Default false.
    pub free_space_prior: bool,
    /// KLD-sampling: an adaptive particle count at every resampling, in
    /// place of `particles` (see [`crate::kld`]). On by default.
    pub kld: KldParams,
    /// Recovery from a wrong or lost estimate: augmented MCL with
    /// sensor-based resetting (see [`crate::recovery`]). On by default
    /// (off in `data/params.report.json`).
    pub recovery: RecoveryParams,
}

impl Default for FilterParams {
    fn default() -> Self {
        Self {
            particles: 10_000,
            initial_particles: 200_000,
            initial_updates: 1,
            roughen_xy_cm: 1.0,
            roughen_theta_rad: 0.005,
            resample_ess_fraction: 1.0,
            update_min_translation_cm: 0.0,
            update_min_rotation_rad: 0.0,
            evidence_exponent: 1.0,
            estimate_radius_cm: 0.0,
            free_space_prior: false,
            kld: KldParams::default(),
            recovery: RecoveryParams::default(),
        }
    }
}

/// How the occupancy grid is read, and the range table's resolution.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct MapParams {
    /// A cell is free (particles may be initialised there) when it is known
    /// and its P(occupied) is below this. Default 0.2 (Wean: corridors are 0,
    /// large grey areas start at 0.21).
    pub free_threshold: f64,
    /// A ray stops in a cell whose P(occupied) is at least this, or that is
    /// unknown or outside the grid. Default 0.5.
    pub obstacle_threshold: f64,
    /// Heading bins of the range table over 360 degrees. Default 360 (1 degree);
    /// a multiple of 360 keeps the 1-degree beams on bin centres.
    pub heading_bins: usize,
    /// The table covers free cells dilated by `laser_offset_cm +
    /// table_margin_cm` (rounded up to whole cells), so a particle up to this
    /// far outside free space still has a laser cell in the table. Default 20 cm.
    pub table_margin_cm: f64,
    /// Thin the map's known obstacles by this much before the sensor models
    /// and the ray casts use the map (ray casts, the range table, the
    /// likelihood field, the initial cloud's free cells, the diagnostics),
    /// cm; the map prior (`filter.free_space_prior`) keeps the map as given,
    /// since a robot centre stands in no mapped obstacle. See
    /// [`crate::OccupancyGrid::eroded`]. Default 0 (the map as given);
    /// `data/params.wean.json` sets 10 (one cell), because the Wean walls stand
    /// about 16 cm inside the corridors the laser sees.
    pub erode_cm: f64,
}

impl Default for MapParams {
    fn default() -> Self {
        Self {
            free_threshold: 0.2,
            obstacle_threshold: 0.5,
            heading_bins: 360,
            table_margin_cm: 20.0,
            erode_cm: 0.0,
        }
    }
}

impl Params {
    /// Checks every value; the error names the first offending dotted key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let m = &self.motion;
        for (key, v) in [
            ("motion.alpha1", m.alpha1),
            ("motion.alpha2", m.alpha2),
            ("motion.alpha3", m.alpha3),
            ("motion.alpha4", m.alpha4),
            ("motion.min_translation_cm", m.min_translation_cm),
        ] {
            non_negative(key, v)?;
        }
        let s = &self.sensor;
        for (key, v) in [
            ("sensor.z_hit", s.z_hit),
            ("sensor.z_short", s.z_short),
            ("sensor.z_max", s.z_max),
            ("sensor.z_rand", s.z_rand),
        ] {
            non_negative(key, v)?;
        }
        if s.z_hit + s.z_short + s.z_max + s.z_rand <= 0.0 {
            return Err(ParamError::new(
                "sensor.z_hit",
                "all mixture weights z_hit, z_short, z_max, z_rand are 0",
            ));
        }
        positive("sensor.sigma_hit_cm", s.sigma_hit_cm)?;
        positive("sensor.lambda_short_per_m", s.lambda_short_per_m)?;
        positive("sensor.max_range_cm", s.max_range_cm)?;
        if s.max_range_cm > f64::from(u16::MAX) {
            return Err(ParamError::new(
                "sensor.max_range_cm",
                format!(
                    "{} is above {} cm (the table stores u16 cm)",
                    s.max_range_cm,
                    u16::MAX
                ),
            ));
        }
        if s.beam_subsample == 0 {
            return Err(ParamError::new(
                "sensor.beam_subsample",
                "0: must be at least 1",
            ));
        }
        finite("sensor.laser_offset_cm", s.laser_offset_cm)?;
        non_negative("sensor.range_bias_cm", s.range_bias_cm)?;
        non_negative("sensor.lf_z_hit", s.lf_z_hit)?;
        non_negative("sensor.lf_z_rand", s.lf_z_rand)?;
        if s.lf_z_hit + s.lf_z_rand <= 0.0 {
            return Err(ParamError::new(
                "sensor.lf_z_hit",
                "both likelihood-field weights lf_z_hit and lf_z_rand are 0",
            ));
        }
        positive("sensor.lf_sigma_hit_cm", s.lf_sigma_hit_cm)?;
        positive("sensor.lf_max_distance_cm", s.lf_max_distance_cm)?;
        non_negative("sensor.lf_free_back_cm", s.lf_free_back_cm)?;
        non_negative("sensor.lf_free_grey_cm", s.lf_free_grey_cm)?;
        if s.lf_heading_bins > MAX_LF_HEADING_BINS {
            return Err(ParamError::new(
                "sensor.lf_heading_bins",
                format!("{}: at most {MAX_LF_HEADING_BINS}", s.lf_heading_bins),
            ));
        }
        if !(0.0..1.0).contains(&s.lf_free_fraction) {
            return Err(ParamError::new(
                "sensor.lf_free_fraction",
                format!("{}: must be at least 0 and below 1", s.lf_free_fraction),
            ));
        }
        let f = &self.filter;
        if f.particles == 0 || f.particles > u32::MAX as usize {
            return Err(ParamError::new(
                "filter.particles",
                format!("{}: must be between 1 and {}", f.particles, u32::MAX),
            ));
        }
        if f.initial_particles > u32::MAX as usize {
            return Err(ParamError::new(
                "filter.initial_particles",
                format!("{}: must be at most {}", f.initial_particles, u32::MAX),
            ));
        }
        if !(1..=1000).contains(&f.initial_updates) {
            return Err(ParamError::new(
                "filter.initial_updates",
                format!("{}: must be in 1..=1000", f.initial_updates),
            ));
        }
        f.kld.validate()?;
        f.recovery.validate()?;
        if f.recovery.enabled
            && self.hypotheses.enabled
            && f.recovery.entry_nats >= self.hypotheses.prune_nats
        {
            return Err(ParamError::new(
                "filter.recovery.entry_nats",
                format!(
                    "{} must be below hypotheses.prune_nats = {} (a spawned hypothesis \
                     would be pruned as it enters)",
                    f.recovery.entry_nats, self.hypotheses.prune_nats
                ),
            ));
        }
        if !(f.evidence_exponent > 0.0 && f.evidence_exponent <= 1.0) {
            return Err(ParamError::new(
                "filter.evidence_exponent",
                format!("{}: must be in (0, 1]", f.evidence_exponent),
            ));
        }
        non_negative("filter.estimate_radius_cm", f.estimate_radius_cm)?;
        non_negative("filter.roughen_xy_cm", f.roughen_xy_cm)?;
        non_negative("filter.roughen_theta_rad", f.roughen_theta_rad)?;
        unit_interval(
            "filter.resample_ess_fraction",
            f.resample_ess_fraction,
            true,
        )?;
        let mp = &self.map;
        unit_interval("map.free_threshold", mp.free_threshold, false)?;
        unit_interval("map.obstacle_threshold", mp.obstacle_threshold, false)?;
        if mp.free_threshold > mp.obstacle_threshold {
            return Err(ParamError::new(
                "map.free_threshold",
                format!(
                    "{} is above map.obstacle_threshold {}: free cells would block rays",
                    mp.free_threshold, mp.obstacle_threshold
                ),
            ));
        }
        if !(4..=u16::MAX as usize).contains(&mp.heading_bins) {
            return Err(ParamError::new(
                "map.heading_bins",
                format!("{}: must be in 4..=65535", mp.heading_bins),
            ));
        }
        non_negative("map.table_margin_cm", mp.table_margin_cm)?;
        non_negative("map.erode_cm", mp.erode_cm)?;
        if mp.erode_cm > 100.0 {
            return Err(ParamError::new(
                "map.erode_cm",
                format!("{}: must be at most 100 cm", mp.erode_cm),
            ));
        }
        self.hypotheses.validate()?;
        Ok(())
    }
}

fn finite(key: &str, v: f64) -> Result<(), ParamError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ParamError::new(
            key,
            format!("{v}: must be a finite number"),
        ))
    }
}

fn non_negative(key: &str, v: f64) -> Result<(), ParamError> {
    finite(key, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(ParamError::new(key, format!("{v}: must not be negative")))
    }
}

fn positive(key: &str, v: f64) -> Result<(), ParamError> {
    finite(key, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(ParamError::new(key, format!("{v}: must be greater than 0")))
    }
}

fn unit_interval(key: &str, v: f64, zero_ok: bool) -> Result<(), ParamError> {
    finite(key, v)?;
    let ok = if zero_ok {
        (0.0..=1.0).contains(&v)
    } else {
        v > 0.0 && v <= 1.0
    };
    if ok {
        Ok(())
    } else {
        let lo = if zero_ok { "[0" } else { "(0" };
        Err(ParamError::new(key, format!("{v}: must be in {lo}, 1]")))
    }
}

// The parameter types of the filter's components. They are declared here so that `params`
// imports no filter module; their `Default` and validation stay beside the code they configure
// (`sensor`, `hypotheses`, `recovery`, `kld`), which re-exports them.

/// `sensor.model`: which sensor model weighs the particles.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum SensorModelKind {
    /// Beam range finder model over the range table (Table 6.1, the report's).
    #[default]
    Beam,
    /// Likelihood field over the map's distance transform (Table 6.3).
    LikelihoodField,
}

/// Parameters of multi-hypothesis tracking (`hypotheses.*`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct HypothesisParams {
    /// The filter tracks a mixture of hypotheses when true, else one cloud
    /// (the report's filter, `data/params.report.json`). Default true: any
    /// map with look-alike places needs it; on the real Wean logs the single
    /// cloud locks onto a look-alike corridor of robotdata2-5 however it is
    /// tempered (issue 11's notes).
    pub enabled: bool,
    /// Most hypotheses kept at once. Default 16.
    pub max: usize,
    /// Particles within this distance (cm) and `radius_rad` of a cluster's
    /// best particle belong to it at initialisation. Default 60 cm.
    pub radius_cm: f64,
    /// See `radius_cm`, rad. Default 0.6 (34 deg).
    pub radius_rad: f64,
    /// A hypothesis whose log weight falls this far below the best one's is
    /// dropped, nats. Default 60.
    pub prune_nats: f64,
    /// Exponent on the scan likelihood in the hypothesis weights and in the
    /// resampling weights (1 = beams independent). Default 0.5.
    pub evidence_exponent: f64,
    /// Candidate poses scored at global initialisation. Default 200,000:
    /// on the five Wean logs (seeds 0-2, default filter with the Wean
    /// calibration) 200,000 localize all of them as 1,000,000 did, and the
    /// first scan costs about 0.15 s of CPU instead of 0.8 s.
    pub init_candidates: usize,
    /// Metropolis-Hastings moves per annealing stage. Default 2.
    ///
    /// The annealing resamples across places (unless `init_within_places`),
    /// so of two exact look-alikes the one whose particles climb to their
    /// peak later can lose them all before the clusters form. On the
    /// simulator's `twin` map (`symmetric` scenario, seeds 1-40, the other
    /// defaults) 2 moves keep only one twin after the first scan in 4 of 40
    /// runs (2 of them then track the wrong one to the end); 6 moves keep
    /// both in all 40. 6 is not the default because on robotdata2 (seeds
    /// 0-2, `data/params.wean.json`) it puts 1 of 1126 second-half estimates
    /// outside free space, and so does every value from 3 to 8 (the replay
    /// test asks for none); 2 puts none there.
    pub init_moves: usize,
    /// Proposal standard deviation of the first stage's moves, cm (shrinks
    /// as `1 / (1 + 0.3 stage)`). Default 20 cm.
    pub init_jitter_cm: f64,
    /// See `init_jitter_cm`, rad. Default 0.087 (5 deg).
    pub init_jitter_rad: f64,
    /// Clusters holding less than this fraction of the particles after
    /// initialisation are dropped. Default 0.0005.
    pub min_share: f64,
    /// With `filter.kld.enabled`: fewest particles a kept hypothesis is
    /// resampled to (its KLD count's floor, raised from the equal share of
    /// `filter.kld.min_particles`; never above the equal share of
    /// `filter.kld.max_particles`), so that a hypothesis that is behind but
    /// converged stays precisely tracked until the evidence turns. Unused
    /// with a fixed count (each hypothesis gets an equal share of
    /// `filter.particles`). Default 200.
    pub min_particles: usize,
    /// The first scan's annealing runs within places (`hypotheses/global.rs`
    /// step 4) when true, else across all of them (the scheme before).
    /// Default false. Within places, on the simulator's `twin` map
    /// (`symmetric`, seeds 1-40) 38 of 40 runs keep both twins through the
    /// first 5 s, against 34; the beam model's Wean seed agreement (seeds
    /// 0-2, `data/params.wean.json`) stays within 0.05 m. Not the default
    /// because on robotdata2 1 to 3 of the 1,126 second-half estimates of
    /// seeds 0 and 2 then graze an occupied corner cell at (38.96, 23.39) m,
    /// about 1 cm inside it (the replay test asks for none).
    pub init_within_places: bool,
    /// The share of the first scan's candidates that a coarse score (every
    /// third used beam) passes on to the full score; 0 scores all of them
    /// fully (the scheme before). Range `[0, 1]`; at least twice
    /// `filter.particles` are passed on. Default 0.2: the candidates cost
    /// about a third of their full score plus a fifth (robotdata1, 200,000
    /// candidates), and the Wean logs keep their seed agreement and free
    /// space (defaults + `data/params.wean.json`, seeds 0-2: 0.016 / 0.025
    /// / 0.039 / 0.023 / 0.023 m, every second-half estimate free; with 0:
    /// 0.024 / 0.023 / 0.037 / 0.020 / 0.017 m).
    pub init_coarse_keep: f64,
}

/// Parameters of the recover step (`filter.recovery.*`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RecoveryParams {
    /// Inject particles when the short-term average likelihood falls below
    /// the long-term one (augmented MCL, Thrun et al. Table 8.3), by at least
    /// `trigger_nats`. Default true. With `hypotheses.enabled` the recover
    /// step spawns hypotheses instead of injecting particles (see
    /// [`crate::recovery`]). The averages are tracked and reported
    /// (`/pf/stats` `w_slow`, `w_fast`) either way.
    pub enabled: bool,
    /// Decay rate of the long-term average, `alpha_slow` (Table 8.3). Range
    /// `(0, 1)`, below `alpha_fast`. Default 0.001 (nav2 AMCL's suggested
    /// `recovery_alpha_slow`).
    pub alpha_slow: f64,
    /// Decay rate of the short-term average, `alpha_fast` (Table 8.3). Range
    /// `(0, 1)`. Default 0.3 (nav2 AMCL suggests 0.1): the short-term average
    /// then follows a kidnapped robot's drop within 3 s (simulated Wean and
    /// demo kidnaps), see `trigger_nats`.
    pub alpha_fast: f64,
    /// Free-space poses scored with the scan at each update that injects
    /// (sensor-based resetting), or the candidates of the recover step's
    /// global search with `hypotheses.enabled`. Default 50,000: with 2000 the
    /// search missed the right place of 2 of 10 simulated Wean kidnaps (about
    /// 0.3 candidates per 0.5 m x 20 deg basin of the Wean map's free space).
    /// It is paid only at a search.
    pub candidates: usize,
    /// Largest share of the set replaced at one update. Range `(0, 1]`.
    /// Default 0.5.
    pub max_share: f64,
    /// Metropolis-Hastings moves refining every candidate onto the scan's
    /// likelihood peak before the injected ones are drawn from them (the moves of the hypotheses'
    /// global initialisation; 0: none). A uniform candidate is rarely within
    /// the beam model's reach of the truth (tens of nats below the peak at
    /// 30 cm / 5 deg off), so unrefined it loses against a cloud that has
    /// settled on a look-alike place. Default 4.
    pub moves: usize,
    /// Proposal standard deviation of the first move, cm; move `m` uses
    /// `jitter_cm / (1 + 0.5 m)`. Default 20 (`hypotheses.init_jitter_cm`).
    pub jitter_cm: f64,
    /// Proposal standard deviation of the first move's heading, rad.
    /// Default 0.087 (5 deg, `hypotheses.init_jitter_rad`).
    pub jitter_rad: f64,
    /// An injected particle is weighed with its scan log-likelihood minus
    /// this, nats: the log prior odds against the robot being somewhere the
    /// motion model did not take it. Without it, on real logs (where
    /// `w_fast < w_slow` for much of a localized run, because the map fits
    /// some places better than others) a candidate refined onto a look-alike
    /// peak out-scored the true cloud for single scans and the estimate
    /// jumped 6-24 m away for seconds at a time (robotdata3, seed 1, with the
    /// Wean calibration: at 30 it still did, at 60 it agrees with the run
    /// without recovery). But on simulated kidnaps (default sensor model, its
    /// broad `sigma_hit_cm`) the kidnapped cloud scores less than 60 nats
    /// below the truth, and at 60 only 1 of the first 6 runs re-converged
    /// (at 0: all of them). Default 0 (the figures in `docs/localization.md`,
    /// "History: before recovery was on by default").
    pub penalty_nats: f64,
    /// Inject (or search) only when the short-term average has fallen at
    /// least this far below the long-term one, nats per used beam (`ln
    /// w_slow - ln w_fast`); then the share is Table 8.3's. With the default
    /// `alpha_fast`, a localized real Wean run (beam model, Wean calibration,
    /// robotdata1-5) dips at most 0.39-0.71 below (the map fits some places
    /// worse: a closed door, people), a simulated kidnapped robot 0.6-1.4
    /// within 3 s of the jump. Default 0.8 (0: Table 8.3, any dip). The
    /// likelihood field's per-beam fit varies more: its real runs dip up to
    /// 2.3, so with it the default searches on real runs too
    /// (`agreement_gain` keeps what those searches find out).
    pub trigger_nats: f64,
    /// `trigger_nats` for the likelihood field (`sensor.model =
    /// likelihood_field`) with `hypotheses.enabled`: its search runs when
    /// `ln w_slow - ln w_fast` reaches this many nats per used beam; the beam
    /// model reads `trigger_nats`. Default 0.6. Why (measured 2026-12-18,
    /// fieldglobal; defaults + Wean calibration, re-found within 20 s of the
    /// seam, `recovery::splice_survey` with the field): at 0.8 the field met the whole-log
    /// splice `1-3` (log 3 starts where log 1 ends, turned 180 degrees, and
    /// stands still for 5 s) only after its fit had sunk for 5 s, and that
    /// search's scan fits a corridor look-alike 6 m away better than the
    /// right place (both models: the beam model too by 3-5 nats), which then
    /// took the estimate for good on all six seeds; at 0.6 the search runs a
    /// few scans sooner, where the right place wins. Whole splices, seeds
    /// 0-5: 28/36 -> 33/36 (`1-3` 0/6 -> 6/6, `5-1` seed 2 and `1-5` seeds 3
    /// and 5 change); cut splices 12/36 -> 13/36. See `docs/localization.md`,
    /// "Sensor models: the likelihood field, measured", for the rest of what it measured.
    pub field_trigger_nats: f64,
    /// With `hypotheses.enabled`: a hypothesis spawned by the recover step
    /// enters with the log weight of the best hypothesis minus this, nats
    /// (the log prior odds against the robot having been carried there), so
    /// it becomes the estimate only once its tempered evidence has
    /// out-explained the incumbent by this much. Must be below
    /// `hypotheses.prune_nats`. Default 55.
    pub entry_nats: f64,
    /// With `hypotheses.enabled`: a cluster of the recover step's global
    /// search joins the mixture only if its best particle explains the scan
    /// at least this many nats per used beam better than the best
    /// hypothesis's best particle does (both scored with this scan, map prior
    /// included). And while the last search found such a cluster, the search
    /// repeats every `search_gap` used scans whatever `w_fast / w_slow` say,
    /// so a lost robot keeps searching until no place fits the scan much
    /// better than the one it holds. 0: no gate on the fit. Default 0: at
    /// 1.0 it keeps the beam model's closed-door look-alike out (see below)
    /// but also the right place after the real cut splice `2@59-4@24`
    /// (`recovery::splice_survey`; never re-found, 32.6 m off at the end,
    /// seeds 0-2, where at 0 it is re-found in 0.9 s). Measured at the first
    /// search of each run (Wean calibration for the real logs): simulated
    /// kidnaps (seeds 1-10, demo and Wean maps) gain 0.96-1.58 (beam) and
    /// 1.02-4.11 (likelihood field) per beam; on localized real runs the
    /// closed-door look-alike of robotdata2 gains 0.63-0.98 (beam, searches
    /// forced by `trigger_nats` 0.6), and the field's searches on robotdata3
    /// and robotdata5, which moved those runs, 0.55-0.98 and 0.64-0.77.
    pub gain_nats: f64,
    /// With `hypotheses.enabled`: a cluster of the recover step's global
    /// search joins the mixture only if the share of used beams its best
    /// particle's ray casts agree with (within 30 cm, `/pf/stats`
    /// `beam_agreement`) is at least this much higher than the best
    /// hypothesis's best particle's: a check of the map's geometry that does
    /// not depend on the sensor model's nats scale. Default 0.15. Measured
    /// (as for `gain_nats`): the first search that found the right place
    /// after a simulated kidnap gained +0.40 to +0.96 (both models, demo and
    /// Wean maps, seeds 1-10); the places the likelihood field preferred on
    /// localized real runs (robotdata2-5, gains up to 1.45 nats per beam,
    /// which took robotdata2 and robotdata4 18-25 m away with recovery on)
    /// -0.66 to +0.07: the field fits them better, the map's geometry does
    /// not. Real kidnaps agree less better than simulated ones: after the
    /// cut splice `2@59-4@24` (`recovery::splice_survey`) the field re-finds
    /// the robot at 0.15 (37.8 s after the seam, seed 0) and never at 0.25.
    /// The beam model's closed-door look-alike gains +0.48 to +0.52 (only
    /// `gain_nats` 1.0 keeps it out). 0: no gate.
    pub agreement_gain: f64,
    /// With `hypotheses.enabled`: also run the recover step's global search
    /// every this many used scans, whatever `w_fast / w_slow` say (0: only
    /// when they trigger). Default 0.
    pub search_every: usize,
    /// With `hypotheses.enabled`: at least this many used scans between two
    /// global searches (0 counts as 1). The averages are not restarted after
    /// a search (`w_slow` keeps its long memory), so while the robot is lost
    /// the trigger stays on and the search repeats every `search_gap` used
    /// scans until a spawned hypothesis explains the scans again. Default 5.
    pub search_gap: usize,
    /// With `hypotheses.enabled`: particles of the recover step's global
    /// search (the `filter.particles` of the hypotheses' global
    /// initialisation, run with `recovery.candidates` candidates and
    /// `recovery.moves` moves per annealing stage); its clusters that no
    /// hypothesis tracks yet become hypotheses. Default 2000.
    pub search_particles: usize,
    /// With `hypotheses.enabled`: a spawned hypothesis that has not become
    /// the best one within this many used scans is dropped (see
    /// `hypotheses/spawn.rs`), so it must gain `entry_nats` at a rate of at
    /// least `entry_nats / probation_updates` tempered nats per scan. At
    /// least 1. Default 2.
    pub probation_updates: usize,
    /// With `hypotheses.enabled`: a spawned hypothesis passes its probation
    /// once it out-weighs the hypothesis that was the best when it was
    /// spawned (the incumbent), not only once it is the best itself, so
    /// every newcomer that beats a failing incumbent stays until the
    /// posterior (`hypotheses.prune_nats`) separates them (issue 11 item 6).
    /// Against a right incumbent nothing changes: no newcomer beats it.
    /// Default false. Why: measured on the six real cut splices
    /// (`recovery::splice_survey`, defaults + Wean calibration, seeds 0-2),
    /// re-found within 20 s: beam 9/18 -> 12/18 (`4@24-2@59` 0/3 -> 3/3, in
    /// 10.8-11.8 s), likelihood field 6/18 -> 0/18 (along the x ~ 40 m
    /// corridor 16 newcomers 1-6 m apart survive and a wrong one wins; the
    /// field then re-finds 13/18 within 110 s, against 11/18 ever with
    /// false). `1@50-3@99` and `5@51-1@33` fail with both: for 10 s after
    /// the first search the right place fits the scans worse than a corridor
    /// look-alike (beam agreement 0.66-0.77 against 0.86-0.91).
    pub probation_vs_incumbent: bool,
    /// With `hypotheses.enabled`: the recover step keeps the last this many
    /// used scans with their odometry, and a spawned hypothesis enters with
    /// its **recent evidence** against the incumbent (`recovery/window.rs`):
    /// its 32 best particles and the best hypothesis's, carried back along
    /// the odometry, are scored with each kept scan, and the largest tempered
    /// lead (`hypotheses.evidence_exponent`) of the newcomer's paths over the
    /// incumbent's on the most recent of those scans (a one-sided CUSUM, at
    /// least 0) is added to its entry weight. 0 turns it off (every newcomer
    /// enters at the best log weight minus `entry_nats`). Default 30 (about
    /// 4 s of driving on the Wean logs). Why: on a real kidnap the search
    /// runs on one scan, and the probation then judges its places on two
    /// more; a corridor look-alike 6 m from the right place fits those three
    /// a few nats better, the right place is dropped, and it fits the next
    /// 20 s 650-1220 nats better (cut splice `4@24-2@59`, beam). Measured
    /// (defaults + Wean calibration, seeds 0-2, re-found within 20 s): beam
    /// cut splices 9/18 -> 12/18, whole splices 18/18 either way. **Read
    /// with `sensor.model = beam` only**: with the likelihood field it made
    /// the cut splices 6/18 -> 3/18 and the whole ones 14/18 -> 9/18 (the
    /// field's fit of the earlier scans favours a heading-flipped place
    /// 1.6 m off on `1@50-3@99`), so the field ignores it. See `docs/localization.md`,
    /// "Recent evidence for newcomers".
    pub window_scans: usize,
    /// With `hypotheses.enabled`: search only at a scan taken after the robot
    /// moved at least this far since the previous used scan, cm. Why: a robot
    /// standing still sees the same scan again and again, and each copy is
    /// counted as new evidence (with `filter.update_min_translation_cm` 0, as
    /// in `data/params.wean.json`): robotdata2 stands at (40.9, 44.8) m for
    /// tens of seconds where a look-alike 18 m away fits 60 nats better per
    /// scan, and a newcomer spawned there took the estimate. nav2 AMCL and
    /// Beluga gate every update on motion (`update_min_d`) for the same
    /// reason. Default 2.
    pub min_travel_cm: f64,
}

/// Parameters of KLD-sampling (`filter.kld.*`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct KldParams {
    /// Adapt the particle count by KLD-sampling at every resampling. Default
    /// true (false: a fixed `filter.particles`, the report's filter). A fresh set
    /// still has `filter.particles` (or `filter.initial_particles`)
    /// particles; every resampling after that, including the large initial
    /// set's reduction, draws the KLD count. With `hypotheses.enabled` each
    /// kept hypothesis draws its own count (see [`crate::hypotheses`]).
    pub enabled: bool,
    /// Bound on the Kullback-Leibler distance, `epsilon` (Thrun et al.,
    /// Table 8.4). Range `(0, 1)`. Default 0.05 (nav2 AMCL's `pf_err`).
    pub epsilon: f64,
    /// Upper `1 - delta` quantile of the standard normal, `z_{1-delta}`
    /// (Table 8.4). Default 2.326 (`delta = 0.01`). Must be positive.
    pub quantile_z: f64,
    /// Bin size in x, cm (Table 8.4's histogram `H`). Default 50.
    pub bin_x_cm: f64,
    /// Bin size in y, cm. Default 50.
    pub bin_y_cm: f64,
    /// Bin size in heading, rad. Default 0.1745 (10 deg).
    pub bin_theta_rad: f64,
    /// Fewest particles after resampling (`M_x_min`). Default 2000: on
    /// robotdata1 (issue 11's closing note) seeds agreed to 5.5 cm, as with
    /// the fixed 10,000, where 500 left them 14.4 cm apart.
    pub min_particles: usize,
    /// Most particles after resampling. Default 10,000 (`filter.particles`'s
    /// default: never more than the fixed filter uses).
    pub max_particles: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_table_1_but_sigma_hit_and_valid() {
        let p = Params::default();
        p.validate().unwrap();
        assert_eq!(
            [
                p.motion.alpha1,
                p.motion.alpha2,
                p.motion.alpha3,
                p.motion.alpha4
            ],
            [0.0001, 0.0001, 0.005, 0.005]
        );
        assert_eq!(
            [
                p.sensor.z_hit,
                p.sensor.z_short,
                p.sensor.z_max,
                p.sensor.z_rand
            ],
            [15.0, 2.0, 1.5, 500.0]
        );
        // Table 1 has 100 cm (`SensorParams::report`); see `sigma_hit_cm`.
        assert_eq!(p.sensor.sigma_hit_cm, 20.0);
        assert_eq!(SensorParams::report().sigma_hit_cm, 100.0);
        assert_eq!(p.sensor.lambda_short_per_m, 15.0);
        assert_eq!(p.sensor.beam_subsample, 2);
        assert_eq!(p.filter.particles, 10_000);
        assert_eq!(p.filter.initial_particles, 200_000);
        assert_eq!(p.filter.initial_updates, 1);
        assert_eq!(p.filter.roughen_xy_cm, 1.0);
        assert_eq!(p.sensor.max_range_cm, 8183.0);
        assert_eq!(p.sensor.laser_offset_cm, 25.0);
        assert_eq!(p.map.erode_cm, 0.0, "the map as given");
        // The recommended filter: hypotheses with KLD-sampling within them.
        assert!(p.hypotheses.enabled && p.filter.kld.enabled);
    }

    #[test]
    fn json_roundtrip_partial_and_unknown_keys() {
        let p = Params::default();
        let s = serde_json::to_string(&p).unwrap();
        assert_eq!(serde_json::from_str::<Params>(&s).unwrap(), p);
        let q: Params = serde_json::from_str(r#"{"sensor": {"sigma_hit_cm": 50}}"#).unwrap();
        assert_eq!(q.sensor.sigma_hit_cm, 50.0);
        assert_eq!(q.sensor.z_hit, 15.0);
        assert!(serde_json::from_str::<Params>(r#"{"sensor": {"sigma_hit": 50}}"#).is_err());
        assert!(serde_json::from_str::<Params>(r#"{"sensr": {}}"#).is_err());
        let lf: Params =
            serde_json::from_str(r#"{"sensor": {"model": "likelihood_field"}}"#).unwrap();
        assert_eq!(lf.sensor.model, SensorModelKind::LikelihoodField);
        let e = serde_json::from_str::<Params>(r#"{"sensor": {"model": "field"}}"#).unwrap_err();
        assert!(e.to_string().contains("likelihood_field"), "{e}");
    }

    fn key_of(f: impl FnOnce(&mut Params)) -> String {
        let mut p = Params::default();
        f(&mut p);
        p.validate().unwrap_err().key
    }

    #[test]
    fn validate_names_the_key() {
        assert_eq!(
            key_of(|p| p.sensor.sigma_hit_cm = -1.0),
            "sensor.sigma_hit_cm"
        );
        assert_eq!(
            key_of(|p| p.sensor.sigma_hit_cm = 0.0),
            "sensor.sigma_hit_cm"
        );
        assert_eq!(key_of(|p| p.motion.alpha3 = f64::NAN), "motion.alpha3");
        assert_eq!(key_of(|p| p.filter.particles = 0), "filter.particles");
        assert_eq!(
            key_of(|p| p.sensor.beam_subsample = 0),
            "sensor.beam_subsample"
        );
        assert_eq!(
            key_of(|p| p.sensor.lambda_short_per_m = f64::INFINITY),
            "sensor.lambda_short_per_m"
        );
        assert_eq!(
            key_of(|p| p.sensor.max_range_cm = 70000.0),
            "sensor.max_range_cm"
        );
        assert_eq!(
            key_of(|p| p.filter.resample_ess_fraction = 1.5),
            "filter.resample_ess_fraction"
        );
        assert_eq!(
            key_of(|p| p.filter.evidence_exponent = 0.0),
            "filter.evidence_exponent"
        );
        assert_eq!(
            key_of(|p| p.filter.estimate_radius_cm = -1.0),
            "filter.estimate_radius_cm"
        );
        assert_eq!(key_of(|p| p.map.heading_bins = 0), "map.heading_bins");
        assert_eq!(key_of(|p| p.map.erode_cm = -1.0), "map.erode_cm");
        assert_eq!(key_of(|p| p.map.erode_cm = 150.0), "map.erode_cm");
        assert_eq!(key_of(|p| p.map.erode_cm = f64::NAN), "map.erode_cm");
        assert_eq!(
            key_of(|p| p.filter.roughen_xy_cm = -1.0),
            "filter.roughen_xy_cm"
        );
        assert_eq!(
            key_of(|p| p.filter.initial_updates = 0),
            "filter.initial_updates"
        );
        assert_eq!(
            key_of(|p| p.filter.initial_particles = usize::MAX),
            "filter.initial_particles"
        );
        assert_eq!(key_of(|p| p.map.free_threshold = 0.9), "map.free_threshold");
        assert_eq!(key_of(|p| p.sensor.z_rand = -0.5), "sensor.z_rand");
        assert_eq!(key_of(|p| p.sensor.lf_z_hit = -1.0), "sensor.lf_z_hit");
        assert_eq!(
            key_of(|p| p.sensor.lf_z_rand = f64::NAN),
            "sensor.lf_z_rand"
        );
        assert_eq!(
            key_of(|p| {
                p.sensor.lf_z_hit = 0.0;
                p.sensor.lf_z_rand = 0.0;
            }),
            "sensor.lf_z_hit"
        );
        assert_eq!(
            key_of(|p| p.sensor.lf_sigma_hit_cm = 0.0),
            "sensor.lf_sigma_hit_cm"
        );
        assert_eq!(
            key_of(|p| p.sensor.lf_max_distance_cm = -3.0),
            "sensor.lf_max_distance_cm"
        );
        assert_eq!(
            key_of(|p| p.sensor.lf_free_back_cm = -1.0),
            "sensor.lf_free_back_cm"
        );
        assert_eq!(
            key_of(|p| p.sensor.lf_free_fraction = 1.0),
            "sensor.lf_free_fraction"
        );
        let e = Params {
            sensor: SensorParams {
                sigma_hit_cm: -1.0,
                ..Default::default()
            },
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("sensor.sigma_hit_cm"), "{e}");
    }
}
