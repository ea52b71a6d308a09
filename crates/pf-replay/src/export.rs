//! `pf-replay export`: one pose channel as a TUM trajectory or CSV, so anyone can check
//! our numbers with evo (`evo_ape tum REF.tum RUN.tum`).
//!
//! TUM lines are `t x y z qx qy qz qw`, one space apart: `t` is the message's MCAP log time
//! in seconds with exactly 9 decimals (the same time `diff` matches on); positions and
//! quaternion components are printed in Rust's shortest form that reads back to the same
//! double, so evo computes on exactly our values. CSV adds a header, the time in ns and the
//! yaw.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use pf_eval::trajectory::{Trajectory, format_secs};

use crate::diff::output::Output;

/// Output format of `export`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// `t x y z qx qy qz qw` (TUM RGB-D), as evo reads it.
    Tum,
    /// Comma-separated with a header line.
    Csv,
}

/// Arguments of `pf-replay export`.
#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// The recording to read.
    #[arg(value_name = "IN.mcap")]
    pub input: PathBuf,
    /// The pose channel to export: foxglove.PoseInFrame, or a ROS 2 PoseWithCovarianceStamped
    /// (`/amcl_pose` of `run --profile ros2`), PoseStamped or Odometry.
    #[arg(long, default_value = pf_msgs::topics::PF_POSE)]
    pub topic: String,
    #[arg(long, value_enum)]
    pub format: Format,
    /// The file to write (replaced atomically; never the input).
    #[arg(short = 'o', long = "output", value_name = "FILE")]
    pub output: PathBuf,
    /// No progress bar while reading (it only shows on a terminal anyway).
    #[arg(short, long)]
    pub quiet: bool,
}

pub const CSV_HEADER: &str = "time_ns,time_s,x_m,y_m,z_m,yaw_rad,qx,qy,qz,qw";

/// Writes `t` in `format`.
pub fn write(w: &mut dyn Write, t: &Trajectory, format: Format) -> std::io::Result<()> {
    if format == Format::Csv {
        writeln!(w, "{CSV_HEADER}")?;
    }
    for p in &t.poses {
        let (pos, q) = (p.pose.position, p.pose.orientation);
        let time = format_secs(p.time_ns);
        match format {
            Format::Tum => writeln!(
                w,
                "{time} {} {} {} {} {} {} {}",
                pos.x, pos.y, pos.z, q.x, q.y, q.z, q.w
            )?,
            Format::Csv => writeln!(
                w,
                "{},{time},{},{},{},{},{},{},{},{}",
                p.time_ns,
                pos.x,
                pos.y,
                pos.z,
                p.yaw_rad(),
                q.x,
                q.y,
                q.z,
                q.w
            )?,
        }
    }
    Ok(())
}

pub fn execute(args: ExportArgs) -> anyhow::Result<ExitCode> {
    let inputs = vec![args.input.clone()];
    pf_msgs::ensure_not_an_input(&args.output, &inputs)?;
    let t = crate::diff::load(&args.input, &args.topic, false, args.quiet)?.trajectory;
    if t.header_mismatches > 0 {
        eprintln!(
            "note: {} of {} poses carry a message timestamp different from their log time; \
             exported times are log times",
            t.header_mismatches,
            t.len()
        );
    }
    Output::write_with(&args.output, &inputs, |w| Ok(write(w, &t, args.format)?))?;
    if !args.quiet {
        let format = match args.format {
            Format::Tum => "TUM lines `t x y z qx qy qz qw`, as evo reads them",
            Format::Csv => "CSV with a header line",
        };
        eprintln!(
            "wrote {}: {} poses of {}, {format}",
            args.output.display(),
            t.len(),
            args.topic
        );
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use pf_eval::trajectory::StampedPose;

    fn at(t_s: f64, x_m: f64, y_m: f64, yaw_rad: f64) -> StampedPose {
        StampedPose::planar(pf_msgs::ns_from_secs(t_s), x_m, y_m, yaw_rad)
    }

    fn trajectory(poses: Vec<StampedPose>) -> Trajectory {
        Trajectory::from_poses(std::path::Path::new("test.mcap"), "/pf/pose", poses)
    }

    #[test]
    fn tum_lines_have_eight_fields_and_exact_times() {
        let t = trajectory(vec![at(1.5, 0.1, -2.0, 0.0), at(0.25, 1.0, 2.0, 1.0)]);
        let mut out = Vec::new();
        write(&mut out, &t, Format::Tum).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<_> = text.lines().collect();
        assert_eq!(lines.len(), 2);
        assert!(
            lines[0].starts_with("0.250000000 1 2 0 0 0 "),
            "{}",
            lines[0]
        );
        assert_eq!(lines[1], "1.500000000 0.1 -2 0 0 0 0 1");
        for line in lines {
            let fields: Vec<f64> = line.split(' ').map(|f| f.parse().unwrap()).collect();
            assert_eq!(fields.len(), 8);
        }
        let q = t.poses[0].pose.orientation;
        assert!(text.contains(&format!("{} {}", q.z, q.w)));
    }

    #[test]
    fn csv_has_a_header_and_the_yaw() {
        let t = trajectory(vec![at(2.0, 1.0, 2.0, 0.5)]);
        let mut out = Vec::new();
        write(&mut out, &t, Format::Csv).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<_> = text.lines().collect();
        assert_eq!(lines[0], CSV_HEADER);
        assert!(
            lines[1].starts_with("2000000000,2.000000000,1,2,0,0.5"),
            "{}",
            lines[1]
        );
    }
}
