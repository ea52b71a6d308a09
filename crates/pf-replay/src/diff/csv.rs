//! `--csv`: every matched pair of every run, one line each. Times are exact (`sec.nnnnnnnnn`
//! from the log time in ns); the run's pose is the one compared, i.e. after `--align`.

use std::io::Write;

use pf_eval::ape::PoseError;
use pf_eval::trajectory::format_secs;

pub const HEADER: &str = "run,ref_time_s,run_time_s,dt_s,ref_x_m,ref_y_m,ref_yaw_rad,\
run_x_m,run_y_m,run_yaw_rad,translation_error_m,heading_error_deg";

/// Writes the header and one line per error of each `(run name, errors)`.
pub fn write(w: &mut dyn Write, runs: &[(&str, &[PoseError])]) -> std::io::Result<()> {
    writeln!(w, "{HEADER}")?;
    for (name, errors) in runs {
        let name = quote(name);
        for e in *errors {
            writeln!(
                w,
                "{name},{},{},{},{},{},{},{},{},{},{},{}",
                format_secs(e.ref_time_ns),
                format_secs(e.run_time_ns),
                e.dt_s(),
                e.reference.x_m,
                e.reference.y_m,
                e.reference.yaw_rad,
                e.run.x_m,
                e.run.y_m,
                e.run.yaw_rad,
                e.translation_m,
                e.heading_deg
            )?;
        }
    }
    Ok(())
}

/// A CSV field, quoted when it needs to be (RFC 4180).
fn quote(field: &str) -> String {
    if field.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", field.replace('"', "\"\""))
    } else {
        field.to_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pf_eval::planar::PlanarPose;

    #[test]
    fn one_line_per_pair_with_exact_times() {
        let e = PoseError {
            ref_index: 0,
            run_index: 0,
            ref_time_ns: 1_000_000_000,
            run_time_ns: 1_005_000_000,
            reference: PlanarPose::new(0.0, 0.0, 0.0),
            run: PlanarPose::new(1.0, 0.0, 0.0),
            translation_m: 1.0,
            heading_deg: 0.0,
        };
        let mut out = Vec::new();
        write(&mut out, &[("a,b", &[e])]).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<_> = text.lines().collect();
        assert_eq!(lines.len(), 2);
        assert_eq!(
            lines[1],
            "\"a,b\",1.000000000,1.005000000,0.005,0,0,0,1,0,0,1,0"
        );
    }
}
