//! Semi-real runs: a recording's real scans along its reference trajectory, with odometry
//! drawn from the motion model (`pf-replay simulate --from-recording IN.mcap`).
//!
//! A corrected CARMEN log holds scans taken at scan-matched poses but no raw odometry (its
//! `ODOM` lines follow the corrected trajectory too), so the filter has nothing to correct.
//! This mode keeps every `/scan` exactly, takes each scan's reference pose (the converter's
//! `/reference_pose`, or `/ground_truth`) as the truth, and makes the odometry the
//! simulator makes ([`crate::odometry::OdometrySim`]: the true motion with a scale error, a
//! heading drift and pf-core's odometry motion noise, in a frame offset and rotated from the
//! map). The output is written like [`crate::run`]'s: `/odom` and `/tf` (`odom -> base_link`),
//! the scan, and `/ground_truth` (frame `map`) at every scan, so `pf-replay run --map MAP.yaml` localizes it and `pf-replay diff --ref-topic
//! /ground_truth` (or the tests' accuracy) measures it against the reference poses.
//!
//! Odometry comes at the rate a robot's does, not once per scan: the Radish logs' scans are
//! up to 1.8 m and 78 degrees apart (ACES, CSAIL; their `ODOM` lines come every 4-16 cm), and
//! both the simulator's odometry noise and the filter's motion model are variances per
//! reading that grow with the square of the step (Thrun et al. Table 5.6), tuned for steps
//! of a few cm (the Wean logs' 2.7 cm). One reading per metre-long gap would make the
//! filter spread its cloud by about 1 rad of heading per scan (`alpha2` 1e-4 rad^2/cm^2 at
//! 100 cm), where the same metre in 5 cm readings spreads it by 0.22 rad. So between two
//! scans the true motion is cut into steps of at most [`OdometryStep`] along the straight
//! line between their reference poses (heading turned evenly), each an odometry reading at
//! a time in between; the true pose is still known only at the scans.
//!
//! Pairing scans with reference poses: by index when the channels have as many messages (the
//! converter writes one reference pose per scan; the CSAIL log's stamps are printed to 10,000
//! s, so only the index pairs them), else each scan takes the pose nearest in time within
//! [`MAX_PAIRING_DT_S`]. Times: the scans' own, unless they do not increase strictly
//! ([`Retiming`]: a few are nudged, as in the Intel log; most, as in the CSAIL log, and every
//! scan `i` is given `t0 + i * scan_period_s`); the output's metadata says which.
//! The laser mount is the recording's (`base_link -> laser` on `/tf_static`, or on `/tf` in
//! conversions made before the mount moved there; zero if absent), kept on `/tf_static`,
//! where `pf-replay run` takes it from.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use pf_core::Pose2;
use pf_msgs::foxglove::{FrameTransform, FrameTransforms, LaserScan, PoseInFrame, Timestamp};
use pf_msgs::{McapWriter, MessageReader, ReadOrder, WriterOptions, frames, topics};

use super::odometry::OdometrySim;
use super::params::OdometryParams;

/// The topic of a converted CARMEN log's per-scan reference poses.
pub const REFERENCE_POSE: &str = "/reference_pose";
/// A scan pairs with a reference pose at most this far away in time, s (when the channels'
/// counts differ).
pub const MAX_PAIRING_DT_S: f64 = 0.1;
/// Default interval given to scans whose recorded stamps do not increase, s.
pub const DEFAULT_SCAN_PERIOD_S: f64 = 1.0;

/// The longest true motion between two odometry readings (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryStep {
    /// At most this far, cm. Default [`DEFAULT_ODOMETRY_STEP_CM`].
    pub max_cm: f64,
    /// At most this much turn, rad. Default [`DEFAULT_ODOMETRY_STEP_RAD`].
    pub max_rad: f64,
}

/// Default [`OdometryStep::max_cm`]: the Radish logs' `ODOM` lines come every 3.4-4.3 cm
/// (CSAIL 16 cm), the Wean logs' every 2.7 cm.
pub const DEFAULT_ODOMETRY_STEP_CM: f64 = 5.0;
/// Default [`OdometryStep::max_rad`] (about 3 degrees).
pub const DEFAULT_ODOMETRY_STEP_RAD: f64 = 0.05;

impl Default for OdometryStep {
    fn default() -> Self {
        Self {
            max_cm: DEFAULT_ODOMETRY_STEP_CM,
            max_rad: DEFAULT_ODOMETRY_STEP_RAD,
        }
    }
}

impl OdometryStep {
    /// How many readings the motion `from -> to` takes (at least 1).
    pub fn count(&self, from: Pose2, to: Pose2) -> u64 {
        let trans_cm = (to.x_cm - from.x_cm).hypot(to.y_cm - from.y_cm);
        let turn_rad = pf_core::angle_diff(to.theta_rad, from.theta_rad).abs();
        let n = (trans_cm / self.max_cm)
            .ceil()
            .max((turn_rad / self.max_rad).ceil());
        // A NaN pose (rejected upstream) or a zero motion: one reading.
        if n.is_finite() && n >= 1.0 {
            n as u64
        } else {
            1
        }
    }
}

/// The pose `k / n` of the way from `from` to `to`: position on the straight line, heading
/// turned the shorter way; exactly `to` at `k == n`.
fn between(from: Pose2, to: Pose2, k: u64, n: u64) -> Pose2 {
    if k >= n {
        return to;
    }
    let f = k as f64 / n as f64;
    Pose2::new(
        from.x_cm + f * (to.x_cm - from.x_cm),
        from.y_cm + f * (to.y_cm - from.y_cm),
        from.theta_rad + f * pf_core::angle_diff(to.theta_rad, from.theta_rad),
    )
}

/// One semi-real run and where it goes.
#[derive(Debug, Clone)]
pub struct RecordedJob {
    /// The recording: `/scan` and a reference pose channel.
    pub input: PathBuf,
    /// The MCAP to write.
    pub output: PathBuf,
    /// The reference poses' topic; `None`: [`REFERENCE_POSE`] if the recording has it, else
    /// `/ground_truth`.
    pub reference_topic: Option<String>,
    /// Seed of the odometry noise and of the odometry frame's placement.
    pub seed: u64,
    /// The odometry's noise and drift (the simulator's `odometry` parameters).
    pub odometry: OdometryParams,
    /// Interval given to the scans when their stamps do not increase strictly, s.
    pub scan_period_s: f64,
    /// Keep only the scans of the recording's first this many seconds (after retiming).
    pub duration_s: Option<f64>,
    /// The longest motion between two odometry readings.
    pub odometry_step: OdometryStep,
}

/// What [`run_recorded`] made.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedOutcome {
    /// Scans written (each with its odometry and true pose).
    pub scans: usize,
    /// The reference topic used.
    pub reference_topic: String,
    /// Whether scans were paired with reference poses by index (else by time).
    pub paired_by_index: bool,
    /// Whether and how the scans were given new times.
    pub retiming: Retiming,
    /// First to last scan, s.
    pub duration_s: f64,
    /// Size of the MCAP written, bytes.
    pub mcap_bytes: u64,
}

/// How the output's scan times came from the recording's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Retiming {
    /// The recording's stamps, which increase strictly.
    None,
    /// This many scans whose stamp was not after the one before (a few, as in the Intel log,
    /// whose converter clamps small steps back) moved to [`NUDGE_NS`] after it.
    Nudged(usize),
    /// Most stamps do not increase (the CSAIL log's): every scan `i` at `t0 + i * period`.
    Uniform {
        /// Seconds between scans.
        period_s: f64,
    },
}

/// How far after the one before a scan whose stamp does not increase is moved, ns (1 ms).
pub const NUDGE_NS: u64 = 1_000_000;

impl Retiming {
    /// For people and the output's metadata.
    pub fn describe(&self) -> String {
        match self {
            Self::None => "the recording's".to_owned(),
            Self::Nudged(n) => format!(
                "the recording's, {n} scans not after the one before moved to 1 ms after it"
            ),
            Self::Uniform { period_s } => {
                format!("retimed {period_s} s apart (the recording's stamps do not increase)")
            }
        }
    }
}

/// The output's scan times for the recording's `stamps` (see [`Retiming`]).
fn scan_times(stamps: &[u64], period_s: f64) -> (Vec<u64>, Retiming) {
    let stuck = stamps.windows(2).filter(|w| w[1] <= w[0]).count();
    if stuck == 0 {
        return (stamps.to_vec(), Retiming::None);
    }
    let t0 = stamps[0];
    if 2 * stuck >= stamps.len() {
        let period_ns = (period_s * 1e9).round() as u64;
        let times = (0..stamps.len() as u64)
            .map(|i| t0 + i * period_ns)
            .collect();
        return (times, Retiming::Uniform { period_s });
    }
    let mut times = Vec::with_capacity(stamps.len());
    for &t in stamps {
        let t = match times.last() {
            Some(&prev) if t <= prev => prev + NUDGE_NS,
            _ => t,
        };
        times.push(t);
    }
    (times, Retiming::Nudged(stuck))
}

/// A reference pose: x, m; y, m; heading, rad.
type RefPose = (f64, f64, f64);

struct Scan {
    time_ns: u64,
    message: LaserScan,
}

/// What the recording holds for this mode.
struct Recording {
    scans: Vec<Scan>,
    /// Per reference topic candidate: (log time, pose in m, rad).
    references: BTreeMap<String, Vec<(u64, RefPose)>>,
    /// `base_link -> laser` as the recording's first `/tf_static` or `/tf` with it states it.
    mount: Option<FrameTransform>,
}

fn read_recording(path: &Path, reference_topics: &[&str]) -> Result<Recording> {
    let mut rec = Recording {
        scans: Vec::new(),
        references: BTreeMap::new(),
        mount: None,
    };
    // File order: equal stamps (the CSAIL log's) keep the order the log has them in. The
    // reader's errors name the file (and the topic and time where a message is bad).
    for message in MessageReader::open_with_order(path, ReadOrder::File)? {
        let message = message?;
        let topic = message.topic();
        if topic == topics::SCAN {
            let scan: LaserScan = message.decode()?;
            rec.scans.push(Scan {
                time_ns: message.log_time_ns,
                message: scan,
            });
        } else if reference_topics.contains(&topic) {
            let p: PoseInFrame = message.decode()?;
            let pose = (
                p.pose.position.x,
                p.pose.position.y,
                p.pose.orientation.yaw(),
            );
            rec.references
                .entry(topic.to_owned())
                .or_default()
                .push((message.log_time_ns, pose));
        } else if (topic == topics::TF_STATIC || topic == topics::TF) && rec.mount.is_none() {
            let tf: FrameTransforms = message.decode()?;
            rec.mount = tf.transforms.into_iter().find(|t| {
                t.parent_frame_id == frames::BASE_LINK && t.child_frame_id == frames::LASER
            });
        }
    }
    Ok(rec)
}

/// The reference pose of each scan: by index if the counts agree, else nearest in time.
/// `None` for a scan with no pose within [`MAX_PAIRING_DT_S`].
fn pair(scans: &[Scan], poses: &[(u64, RefPose)]) -> (Vec<Option<RefPose>>, bool) {
    if scans.len() == poses.len() {
        return (poses.iter().map(|p| Some(p.1)).collect(), true);
    }
    let mut sorted = poses.to_vec();
    // Stable: equal stamps keep file order.
    sorted.sort_by_key(|p| p.0);
    let max_ns = (MAX_PAIRING_DT_S * 1e9) as u64;
    let paired = scans
        .iter()
        .map(|s| {
            let i = sorted.partition_point(|p| p.0 < s.time_ns);
            [i.checked_sub(1), Some(i)]
                .into_iter()
                .flatten()
                .filter_map(|j| sorted.get(j))
                .min_by_key(|p| p.0.abs_diff(s.time_ns))
                .filter(|p| p.0.abs_diff(s.time_ns) <= max_ns)
                .map(|p| p.1)
        })
        .collect();
    (paired, false)
}

/// `/odom` and `/tf` (`odom -> base_link`) of one odometry reading.
fn write_odometry(out: &mut McapWriter, odom: Pose2, time_ns: u64) -> Result<()> {
    let theta = pf_core::normalize_angle(odom.theta_rad);
    let (ox, oy) = (odom.x_cm / 100.0, odom.y_cm / 100.0);
    out.write(
        topics::ODOM,
        time_ns,
        &PoseInFrame::planar(time_ns, frames::ODOM, ox, oy, theta),
    )?;
    let tf = FrameTransform::planar(time_ns, frames::ODOM, frames::BASE_LINK, ox, oy, theta);
    out.write(
        topics::TF,
        time_ns,
        &FrameTransforms {
            transforms: vec![tf],
        },
    )?;
    Ok(())
}

/// Makes the semi-real run of `job` and writes it (atomically). The same job gives the same
/// bytes.
pub fn run_recorded(job: &RecordedJob) -> Result<RecordedOutcome> {
    if !(job.scan_period_s.is_finite() && job.scan_period_s > 0.0) {
        return Err(Error::job(format!(
            "--scan-period {}: expected a positive number of seconds",
            job.scan_period_s
        )));
    }
    if let Some(d) = job.duration_s.filter(|d| !(d.is_finite() && *d > 0.0)) {
        return Err(Error::job(format!(
            "--duration {d}: expected a positive number of seconds"
        )));
    }
    let step = job.odometry_step;
    if !(step.max_cm.is_finite()
        && step.max_cm > 0.0
        && step.max_rad.is_finite()
        && step.max_rad > 0.0)
    {
        return Err(Error::job(format!(
            "odometry step {} cm, {} rad: expected positive numbers",
            step.max_cm, step.max_rad
        )));
    }
    pf_msgs::ensure_not_an_input(&job.output, std::slice::from_ref(&job.input))?;
    let candidates: Vec<&str> = match &job.reference_topic {
        Some(t) => vec![t.as_str()],
        None => vec![REFERENCE_POSE, topics::GROUND_TRUTH],
    };
    let rec = read_recording(&job.input, &candidates)?;
    let Some((topic, poses)) = candidates
        .iter()
        .find_map(|t| rec.references.get(*t).map(|p| (*t, p)))
    else {
        return Err(Error::recording(
            &job.input,
            format!(
                "no reference poses on {}: a semi-real run needs the poses its scans were \
                 taken at (a converted corrected CARMEN log's /reference_pose, or \
                 /ground_truth)",
                candidates.join(" or ")
            ),
        ));
    };
    if rec.scans.is_empty() {
        return Err(Error::recording(
            &job.input,
            format!("no {} messages", topics::SCAN),
        ));
    }
    let (paired, by_index) = pair(&rec.scans, poses);
    let kept: Vec<(&Scan, RefPose)> = rec
        .scans
        .iter()
        .zip(paired)
        .filter_map(|(s, p)| Some((s, p?)))
        .collect();
    if kept.len() < 2 {
        return Err(Error::recording(
            &job.input,
            format!(
                "{} of {} scans have a pose on {topic} within {MAX_PAIRING_DT_S} s; need 2",
                kept.len(),
                rec.scans.len()
            ),
        ));
    }
    let t0 = kept[0].0.time_ns;
    let stamps: Vec<u64> = kept.iter().map(|k| k.0.time_ns).collect();
    let (times, retiming) = scan_times(&stamps, job.scan_period_s);
    let end_ns = job
        .duration_s
        .map(|d| t0.saturating_add((d * 1e9).round() as u64));

    let options = WriterOptions {
        library: crate::output::tool(),
        inputs: vec![job.input.clone()],
        ..WriterOptions::default()
    };
    let mut out = McapWriter::create(&job.output, &options)?;
    let mount = rec.mount.clone().unwrap_or_else(|| {
        FrameTransform::planar(t0, frames::BASE_LINK, frames::LASER, 0.0, 0.0, 0.0)
    });
    let mut statics = FrameTransforms {
        transforms: vec![mount],
    };
    for t in &mut statics.transforms {
        t.timestamp = Timestamp::from_ns(t0);
    }
    out.write(topics::TF_STATIC, t0, &statics)?;

    let odometry = OdometrySim::new(&job.odometry);
    let mut rng = crate::engine::odometry_stream(job.seed);
    // (odometry pose, true pose, time) at the last reading.
    let mut previous: Option<(Pose2, Pose2, u64)> = None;
    let mut written = 0usize;
    let mut last_ns = t0;
    for (i, (scan, (x_m, y_m, yaw_rad))) in kept.iter().enumerate() {
        let time_ns = times[i];
        if end_ns.is_some_and(|end| time_ns > end) {
            break;
        }
        let truth = Pose2::new(x_m * 100.0, y_m * 100.0, *yaw_rad);
        let odom = match previous {
            None => {
                let odom = odometry.first(&mut rng);
                write_odometry(&mut out, odom, time_ns)?;
                odom
            }
            Some((mut odom, truth_prev, prev_ns)) => {
                // The readings between the scans, then the one at the scan.
                let n = step.count(truth_prev, truth);
                let mut at = truth_prev;
                for k in 1..=n {
                    let next = between(truth_prev, truth, k, n);
                    odom = odometry.step(odom, at, next, &mut rng);
                    at = next;
                    let t = prev_ns + ((time_ns - prev_ns) as u128 * k as u128 / n as u128) as u64;
                    write_odometry(&mut out, odom, t)?;
                }
                odom
            }
        };
        previous = Some((odom, truth, time_ns));
        let mut message = scan.message.clone();
        message.timestamp = Timestamp::from_ns(time_ns);
        out.write(topics::SCAN, time_ns, &message)?;
        let truth_msg = PoseInFrame::planar(time_ns, frames::MAP, *x_m, *y_m, *yaw_rad);
        out.write(topics::GROUND_TRUTH, time_ns, &truth_msg)?;
        written += 1;
        last_ns = time_ns;
    }
    let simulation = BTreeMap::from([
        ("tool".to_owned(), crate::output::tool()),
        ("mode".to_owned(), "from-recording".to_owned()),
        ("recording".to_owned(), crate::output::file_name(&job.input)),
        ("seed".to_owned(), job.seed.to_string()),
        ("reference_topic".to_owned(), topic.to_owned()),
        (
            "paired".to_owned(),
            if by_index { "by index" } else { "by time" }.to_owned(),
        ),
        ("scan_times".to_owned(), retiming.describe()),
        (
            "odometry_step".to_owned(),
            format!("at most {} cm, {} rad", step.max_cm, step.max_rad),
        ),
        (
            "odometry_params".to_owned(),
            serde_json::to_string(&job.odometry)?,
        ),
    ]);
    out.metadata(crate::output::META_SIMULATION, simulation)?;
    let mcap_bytes = out.finish()?;
    Ok(RecordedOutcome {
        scans: written,
        reference_topic: topic.to_owned(),
        paired_by_index: by_index,
        retiming,
        duration_s: (last_ns - t0) as f64 * 1e-9,
        mcap_bytes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan(time_ns: u64) -> Scan {
        Scan {
            time_ns,
            message: LaserScan {
                timestamp: Timestamp::from_ns(time_ns),
                frame_id: "laser".into(),
                pose: pf_msgs::foxglove::Pose::planar(0.0, 0.0, 0.0),
                start_angle: 0.0,
                end_angle: 0.0,
                ranges: vec![1.0],
                intensities: Vec::new(),
            },
        }
    }

    #[test]
    fn stamps_that_do_not_increase_are_nudged_or_replaced() {
        let ms = NUDGE_NS;
        assert_eq!(scan_times(&[1, 2, 3], 1.0), (vec![1, 2, 3], Retiming::None));
        let (t, r) = scan_times(&[10 * ms, 20 * ms, 20 * ms, 19 * ms, 40 * ms], 1.0);
        assert_eq!(t, [10 * ms, 20 * ms, 21 * ms, 22 * ms, 40 * ms]);
        assert_eq!(r, Retiming::Nudged(2));
        let (t, r) = scan_times(&[7, 7, 7, 8], 0.5);
        assert_eq!(t, [7, 7 + 500 * ms, 7 + 1000 * ms, 7 + 1500 * ms]);
        assert_eq!(r, Retiming::Uniform { period_s: 0.5 });
    }

    #[test]
    fn equal_counts_pair_by_index_even_with_equal_stamps() {
        let scans = [scan(5), scan(5), scan(5)];
        let poses = [
            (5, (1.0, 0.0, 0.0)),
            (5, (2.0, 0.0, 0.0)),
            (5, (3.0, 0.0, 0.0)),
        ];
        let (paired, by_index) = pair(&scans, &poses);
        assert!(by_index);
        let xs: Vec<f64> = paired.iter().map(|p| p.unwrap().0).collect();
        assert_eq!(xs, [1.0, 2.0, 3.0]);
    }

    #[test]
    fn other_counts_pair_by_nearest_time_within_the_bound() {
        let s = 1_000_000_000;
        let scans = [scan(s), scan(2 * s), scan(10 * s)];
        let poses = [
            (s + 50_000_000, (1.0, 0.0, 0.0)),
            (2 * s - 1, (2.0, 0.0, 0.0)),
        ];
        let (paired, by_index) = pair(&scans, &poses);
        assert!(!by_index);
        assert_eq!(paired[0].map(|p| p.0), Some(1.0));
        assert_eq!(paired[1].map(|p| p.0), Some(2.0));
        assert_eq!(paired[2], None);
    }

    #[test]
    fn a_long_gap_between_scans_is_cut_into_odometry_steps() {
        let step = OdometryStep::default();
        let from = Pose2::new(0.0, 0.0, 3.0);
        // 150 cm: 30 steps of 5 cm; a turn of 1.0 rad across +-pi: 20 steps of 0.05 rad.
        assert_eq!(step.count(from, Pose2::new(150.0, 0.0, 3.0)), 30);
        let turned = Pose2::new(0.0, 0.0, 3.0 + 1.0 - std::f64::consts::TAU);
        assert_eq!(step.count(from, turned), 20);
        assert_eq!(step.count(from, from), 1);
        let to = Pose2::new(150.0, -20.0, 3.0 + 1.0 - std::f64::consts::TAU);
        assert_eq!(
            between(from, to, 30, 30),
            to,
            "exactly the scan's pose at the end"
        );
        let mid = between(from, to, 15, 30);
        assert_eq!((mid.x_cm, mid.y_cm), (75.0, -10.0));
        assert!(
            (mid.theta_rad - 3.5).abs() < 1e-12,
            "the shorter way: {}",
            mid.theta_rad
        );
    }
}
