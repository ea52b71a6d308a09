//! The laser mount a run uses, decided in one place for every kind of recording.
//!
//! Which wins, first match:
//! 1. `--set sensor.laser_offset_cm=V` (also a sweep's `--grid` or `--set` of that key): the
//!    user said where the laser is;
//! 2. the recording's own mount, `base_link -> <scan frame>`:
//!    - a ROS 2 bag: the TF chain on `/tf_static` or `/tf` ([`super::ros2`]);
//!    - our JSON recordings (a converted robotlog or CARMEN log, a simulated run): the
//!      `/tf_static` in effect at the first scan (the converters write it before it);
//! 3. `sensor.laser_offset_cm` of `--params` or the defaults (25 cm, the Wean robot).
//!
//! A parameter file does not outrank the recording: the shipped files hold every key, so a
//! file's 25 cm would hide a CARMEN log's 0 cm. pf-core models only a forward offset; a
//! JSON recording's sideways offset or turned laser is warned about, not applied (a ROS 2
//! bag's turned or upside-down laser is applied to the beams, see [`super::ros2::mount`]).

use std::path::Path;

use pf_msgs::foxglove::{FrameTransforms, LaserScan};
use pf_msgs::{MessageReader, ReadOrder, frames, topics};

use super::input::{OdometrySource, Probe, TopicCount};
use super::ros2::mount::LaserMount;
use super::ros2::tf::{Rigid, TfTree};

/// The `--set` key that outranks the recording's mount.
pub const OFFSET_KEY: &str = "sensor.laser_offset_cm";

/// A mount offset from a recording is rounded to 1 / this of a cm (1 um): the converters
/// round the mount to 0.1 mm in metres, and the Wean robot's 0.25 m must give exactly the
/// 25 cm the parameters hold, or the replay of a Wean log would change in its last bits.
const STEPS_PER_CM: f64 = 1e4;

/// A sideways offset or a laser heading beyond these is warned about on a JSON recording.
const LEFT_WARN_CM: f64 = 0.5;
const HEADING_WARN_RAD: f64 = 1e-3;

/// The mount a recording states and where it says so.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedMount {
    pub mount: LaserMount,
    /// Where it came from, e.g. `/tf_static base_link -> laser`.
    pub from: String,
}

/// Where the run's `sensor.laser_offset_cm` came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MountFrom {
    /// `--set sensor.laser_offset_cm`.
    Set,
    /// The recording's mount.
    Recording,
    /// `--params` or the defaults (the recording states none).
    Params,
}

/// The laser offset a run uses, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct MountChoice {
    /// The forward offset the filter uses, cm.
    pub offset_cm: f64,
    pub from: MountFrom,
    /// The recording's mount, if it states one.
    pub recorded: Option<RecordedMount>,
}

impl MountChoice {
    /// Applies the precedence of the module docs.
    pub fn decide(
        params_offset_cm: f64,
        set_by_user: bool,
        recorded: Option<RecordedMount>,
    ) -> Self {
        let (offset_cm, from) = match (&recorded, set_by_user) {
            (_, true) => (params_offset_cm, MountFrom::Set),
            (Some(r), false) => (r.mount.forward_cm, MountFrom::Recording),
            (None, false) => (params_offset_cm, MountFrom::Params),
        };
        Self {
            offset_cm,
            from,
            recorded,
        }
    }

    /// For the run summary: `laser 0.0 cm ahead (the recording's /tf_static base_link ->
    /// laser)`.
    pub fn describe(&self) -> String {
        let why = match (&self.from, &self.recorded) {
            (MountFrom::Recording, Some(r)) => format!("the recording's {}", r.from),
            (MountFrom::Set, Some(r)) => format!(
                "--set {OFFSET_KEY}, over the recording's {:.1} cm on {}",
                r.mount.forward_cm, r.from
            ),
            (MountFrom::Set, None) => format!("--set {OFFSET_KEY}"),
            _ => "the parameters; the recording states no mount".to_owned(),
        };
        format!("laser {:.1} cm ahead ({why})", self.offset_cm)
    }
}

/// The mount a probed recording states: a ROS 2 bag's from its plan, a JSON recording's
/// from its `/tf_static` ([`read_static_mount`]). Warnings go to `warnings`.
pub fn recorded(
    input: &Path,
    probe: &Probe,
    warnings: &mut Vec<String>,
) -> anyhow::Result<Option<RecordedMount>> {
    if let Some(plan) = &probe.ros2 {
        return Ok(Some(RecordedMount {
            mount: plan.mount,
            from: format!("TF {} -> {}", frames::BASE_LINK, plan.scan_frame),
        }));
    }
    let found = read_static_mount(input, &probe.topics, probe.source)?;
    if let Some(r) = &found {
        let m = &r.mount;
        if m.left_cm.abs() > LEFT_WARN_CM || m.heading_rad.abs() > HEADING_WARN_RAD || m.upside_down
        {
            warnings.push(format!(
                "{}: {} puts the laser {:.1} cm to the left, turned {:.2} deg{}; the filter \
                 uses only its forward offset ({:.1} cm)",
                input.display(),
                r.from,
                m.left_cm,
                m.heading_rad.to_degrees(),
                if m.upside_down { ", upside down" } else { "" },
                m.forward_cm
            ));
        }
    }
    Ok(found)
}

/// `base_link -> <laser frame>` as the `/tf_static` messages before a JSON recording's first
/// scan state it (`None` without `/tf_static` or without that chain). The laser frame is the
/// first `/scan`'s `frame_id`, or `laser` for raw robotlog records.
pub fn read_static_mount(
    input: &Path,
    channels: &[TopicCount],
    source: OdometrySource,
) -> anyhow::Result<Option<RecordedMount>> {
    if !channels
        .iter()
        .any(|c| c.topic == topics::TF_STATIC && c.count > 0)
    {
        return Ok(None);
    }
    let mut tree = TfTree::default();
    for message in MessageReader::open_with_order(input, ReadOrder::File)? {
        let Ok(message) = message else {
            // A damaged file: the replay reports the damage itself.
            return Ok(None);
        };
        let frame = match (message.topic(), source) {
            (topics::TF_STATIC, _) => {
                let tf: FrameTransforms = message.decode()?;
                for t in &tf.transforms {
                    let (p, r) = (&t.translation, &t.rotation);
                    if let Some(rigid) = Rigid::new([p.x, p.y, p.z], [r.x, r.y, r.z, r.w]) {
                        tree.insert(&t.parent_frame_id, &t.child_frame_id, rigid);
                    }
                }
                continue;
            }
            (topics::RAW_LASER, OdometrySource::RawRecords) => frames::LASER.to_owned(),
            (topics::SCAN, OdometrySource::Topics) => message.decode::<LaserScan>()?.frame_id,
            _ => continue,
        };
        let Some(rigid) = tree.lookup(frames::BASE_LINK, &frame) else {
            return Ok(None);
        };
        let Ok(mut mount) = LaserMount::from_rigid(&rigid) else {
            return Ok(None);
        };
        mount.forward_cm = rounded_cm(mount.forward_cm);
        return Ok(Some(RecordedMount {
            mount,
            from: format!("{} {} -> {frame}", topics::TF_STATIC, frames::BASE_LINK),
        }));
    }
    Ok(None)
}

/// `cm` on the 1 um grid (a division by an exact integer, so 25.0000000001 becomes 25).
fn rounded_cm(cm: f64) -> f64 {
    (cm * STEPS_PER_CM).round() / STEPS_PER_CM + 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recorded(cm: f64) -> Option<RecordedMount> {
        Some(RecordedMount {
            mount: LaserMount {
                forward_cm: cm,
                left_cm: 0.0,
                heading_rad: 0.0,
                upside_down: false,
            },
            from: "/tf_static base_link -> laser".into(),
        })
    }

    #[test]
    fn set_beats_the_recording_which_beats_the_parameters() {
        let c = MountChoice::decide(25.0, true, recorded(0.0));
        assert_eq!((c.offset_cm, c.from), (25.0, MountFrom::Set));
        assert!(
            c.describe().contains("over the recording's 0.0 cm"),
            "{}",
            c.describe()
        );
        let c = MountChoice::decide(25.0, false, recorded(0.0));
        assert_eq!((c.offset_cm, c.from), (0.0, MountFrom::Recording));
        let c = MountChoice::decide(25.0, false, None);
        assert_eq!((c.offset_cm, c.from), (25.0, MountFrom::Params));
    }

    #[test]
    fn a_quarter_metre_gives_exactly_25_cm() {
        // What the converters write for the Wean robot's mount, through `forward_cm`.
        let m = (0.25f64 / 1e-4).round() * 1e-4;
        assert_eq!(rounded_cm(m * 100.0), 25.0);
        assert_eq!(rounded_cm(24.999_999_999_8), 25.0);
        assert_eq!(rounded_cm(-0.0), 0.0);
    }
}
