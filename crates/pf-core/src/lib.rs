//! # pf-core: Monte Carlo Localization on an occupancy grid
//!
//! The pure filter: plain data in, plain data out; no files, no MCAP, no CLI.
//! Units are those of the CMU robotlog data: **cm, rad, s**. It follows Thrun,
//! Burgard & Fox, *Probabilistic Robotics* (2005), as the reference report does:
//!
//! | step | module | textbook |
//! |---|---|---|
//! | map, free space, obstacles, thinning (`map.erode_cm`) | [`map`] | occupancy grid |
//! | ray casting | [`raycast`] | Amanatides & Woo traversal |
//! | expected ranges | [`range_table`] | precomputed ray casts, u16 cm |
//! | motion | [`motion`] | `sample_motion_model_odometry`, Table 5.6 |
//! | sensor | [`sensor`] | `beam_range_finder_model`, Table 6.1 |
//! | initialisation | [`init`] | uniform in free space / Gaussian |
//! | resampling | [`resample`] | low-variance sampler, Table 4.4 |
//! | adaptive particle count (`filter.kld`) | [`kld`] | KLD-sampling, Table 8.4 |
//! | estimate | [`estimate`] | weighted / circular mean, covariance, ESS |
//! | laser geometry (beam angles, from the recording) | [`scan`] | `sensor_msgs/LaserScan` layout |
//! | the filter: one step composed of the above | [`filter`] | MCL, Table 8.2 |
//! | multi-hypothesis tracking, a component of the filter (`hypotheses.enabled`, on by default) | [`hypotheses`] | mixture tracking, global init from the first scan |
//!
//! ```
//! use pf_core::{OccupancyGrid, Params, ParticleFilter, Pose2, RangeTable, RangeTableConfig, ScanGeometry};
//! use std::sync::Arc;
//!
//! // A 10 m x 6 m room with 10 cm cells, walls around it.
//! let (w, h) = (100, 60);
//! let occ = (0..w * h)
//!     .map(|i| if i % w == 0 || i % w == w - 1 || i / w == 0 || i / w == h - 1 { 1.0 } else { 0.0 })
//!     .collect();
//! let grid = Arc::new(OccupancyGrid::new(w, h, 10.0, occ)?);
//! let mut params = Params::default();
//! params.filter.particles = 500;
//! let table = Arc::new(RangeTable::build(&grid, &RangeTableConfig::from_params(&params)));
//! let mut pf = ParticleFilter::new(&params, grid, table, 42)?;
//! pf.init_gaussian(Pose2::new(300.0, 300.0, 0.0), [[100.0, 0.0, 0.0], [0.0, 100.0, 0.0], [0.0, 0.0, 0.01]]);
//! pf.predict(Pose2::new(0.0, 0.0, 0.0), Pose2::new(10.0, 0.0, 0.0));
//! let laser = ScanGeometry::wean(); // 180 beams, 1 degree apart, from -90 degrees
//! let scan = pf.expected_scan(&laser, Pose2::new(310.0, 300.0, 0.0)); // a perfect scan
//! let report = pf.update(&laser, &scan);
//! assert!(report.resampled);
//! let est = pf.estimate();
//! assert!((est.mean.x_cm - 310.0).abs() < 30.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Every public item carries its own documentation (`cargo doc -p pf-core --open`).
//!
//! ## Design decisions (details in each module)
//! * **Motion** ([`motion`]): Table 5.6 with `sample(b^2)` drawing a normal of
//!   *variance* `b^2`, i.e. std `sqrt(alpha1 rot1^2 + alpha2 trans^2)` etc.;
//!   `rot1 = 0` below `motion.min_translation_cm`; backward motion as
//!   negative translation.
//! * **Beam model** ([`sensor`]): hit = Gaussian density with the truncation
//!   normaliser `eta = 1`; short = truncated exponential with its `eta`;
//!   `lambda_short` per metre (0.15 per cm); sum of logs, each clamped at -50.
//! * **Range table** ([`range_table`]): u16 cm per (cell, 1-degree bin) for
//!   free cells dilated by laser offset + 20 cm (83k cells, 62 MB on Wean),
//!   ranges from the laser cell's centre, unknown and off-map cells block rays;
//!   cache bytes carry magic, version, SHA-256 key of map + config, SHA-256
//!   checksum.
//! * **Fast sensor path** ([`sensor::ScanLikelihood`]): per-scan `f32` rows of
//!   `ln p` indexed by the (integer) table range; within 4e-6 nats per beam of
//!   the f64 reference (proptested).
//! * **Map prior**: robot centres in obstacles / unknown / off the map, and
//!   lasers outside the table, score `ln(z_rand/max_range) - ln 1000` per beam.
//! * **Resampling**: low-variance, when `ESS < resample_ess_fraction * N`
//!   (default 1.0 = every used scan); scans while standing still are skipped.
//!   With `filter.kld.enabled` ([`kld`]) each resampling draws the
//!   KLD-sampling count instead (multinomial draws, bins counted in a
//!   reserved hash set).
//! * **Laser geometry** ([`scan`]): every scan comes with its
//!   [`ScanGeometry`] (beam count, start angle, increment), taken from the
//!   recording by the caller; nothing assumes 180 beams.
//! * **Multi-hypothesis tracking** ([`hypotheses`], `hypotheses.enabled`): the
//!   same particle set as a mixture of hypotheses, resampled within each (to
//!   its own KLD count with `filter.kld`), initialised globally from the
//!   first used scan; the estimate is the best hypothesis's mean. On by
//!   default (`data/params.report.json` turns it off for the report's
//!   single cloud).
//! * **Global localization** ([`filter`]): `init_uniform_free` draws
//!   `filter.initial_particles` (200,000), reduced to `filter.particles` by the
//!   first used scan's resampling (KLD-sampling's large initial set, fixed
//!   size; first update ~50 ms on Wean); every resampling is followed by
//!   roughening, Gaussian 1 cm / 0.005 rad (Gordon et al. 1993). Neither is in
//!   the report: `initial_particles = 0` and `roughen_* = 0` give its filter.
//!
//! ## Determinism
//! The same parameters, seed and sequence of calls give bit-identical
//! particles and weights for any number of rayon threads: see [`filter`].

#![warn(missing_docs)]

pub mod agreement;
pub mod distance_field;
pub mod error;
pub mod estimate;
pub mod filter;
pub mod hypotheses;
pub mod init;
pub mod kld;
pub mod map;
pub mod motion;
pub mod params;
mod particles;
pub mod pose;
pub mod range_table;
pub mod raycast;
pub mod recovery;
pub mod resample;
pub mod rng;
pub mod scan;
pub mod sensor;

pub use error::{Error, ParamError, Result};
pub use estimate::Estimate;
pub use filter::{ParticleFilter, UpdateReport};
pub use hypotheses::{Hypothesis, HypothesisParams};
pub use map::OccupancyGrid;
pub use params::{FilterParams, MapParams, MotionParams, Params, SensorParams};
pub use particles::ParticlesView;
pub use pose::{Pose2, angle_diff, normalize_angle};
pub use range_table::{RangeTable, RangeTableConfig, TableBytes};
pub use raycast::cast_ray;
pub use scan::ScanGeometry;
