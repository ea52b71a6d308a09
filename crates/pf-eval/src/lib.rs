//! pf-eval: how far a trajectory is from a reference, with the numbers evo (`evo_ape`,
//! `evo_rpe`, `evo_res`) gives on the same data. `pf-replay diff` is its command line; the
//! demo and the tests use it as a library.
//!
//! In evo's order: read a pose channel from MCAP ([`trajectory`], time = MCAP log time);
//! associate poses by nearest time within a tolerance exactly as evo's
//! `associate_trajectories` ([`associate`]); optionally align the run rigidly onto the
//! reference ([`align`], 2-D Umeyama without scale); take the absolute translation and
//! heading errors ([`ape`]) and the relative error over a distance travelled ([`rpe`]);
//! summarise each as evo does plus a 95th percentile ([`stats`]). [`compare`] does all of
//! that for one run. [`accuracy`] is the simulator's figure of merit (convergence time, then
//! RMSE). Poses are planar and in metres ([`planar`]); the SE(2) maths is `pf_core::pose`'s.
//!
//! ```
//! use std::path::Path;
//! use pf_eval::compare::{Settings, compare};
//! use pf_eval::trajectory::{StampedPose, Trajectory};
//!
//! // A reference driving along x at 1 m/s and a run 0.1 m to its left, every 0.1 s.
//! let poses = |dy_m: f64| -> Vec<StampedPose> {
//!     (0..50)
//!         .map(|i| StampedPose::planar(i * 100_000_000, 0.1 * i as f64, dy_m, 0.0))
//!         .collect()
//! };
//! let reference = Trajectory::from_poses(Path::new("ref.mcap"), "/ground_truth", poses(0.0));
//! let run = Trajectory::from_poses(Path::new("run.mcap"), "/pf/pose", poses(0.1));
//! let settings = Settings { max_dt_s: 0.01, align: false, rpe_delta_m: 1.0 };
//! let c = compare(&reference, &run, &settings)?;
//! assert_eq!(c.translation.count, 50);
//! assert!((c.translation.rmse - 0.1).abs() < 1e-12);
//! # Ok::<(), pf_eval::Error>(())
//! ```

#![warn(missing_docs)]

pub mod accuracy;
pub mod agreement;
pub mod align;
pub mod ape;
pub mod associate;
pub mod compare;
mod error;
pub mod planar;
pub mod rpe;
pub mod stats;
pub mod summary;
pub mod trajectory;

pub use error::{Error, Result};
