//! Does a simulated log look like a real one? The same statistics for any robotlog: rates,
//! speeds, odometry jitter and the range histogram (`pf-replay simulate --stats --compare
//! robotdata1.log ...` prints them side by side).
//!
//! Odometry noise cannot be seen directly without ground truth, but its effect on
//! consecutive steps can: while driving straight at a steady rate, the difference between
//! two consecutive step lengths (and heading changes) is the per-step noise times sqrt(2)
//! plus whatever the real speed changes add, so it bounds the noise from above.

use std::path::Path;

use robotlog::{LogReader, ReadOptions, Record};

/// Range histogram bin edges, cm (the last bin is the max-range reading).
pub const RANGE_BINS_CM: [f64; 7] = [0.0, 50.0, 100.0, 200.0, 400.0, 800.0, 8183.0];

/// Statistics of one log.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LogStats {
    /// The log's name (file name, or `simulated`).
    pub name: String,
    /// First to last record, s.
    pub duration_s: f64,
    /// `O` records.
    pub odometry_count: usize,
    /// `L` records.
    pub laser_count: usize,
    /// Median interval between `O` records, s.
    pub odometry_dt_median_s: f64,
    /// Median interval between `L` records, s.
    pub laser_dt_median_s: f64,
    /// Mean interval between `L` records, s.
    pub laser_dt_mean_s: f64,
    /// Median and 90th percentile of the odometry speed while moving (> 5 cm/s), cm/s.
    pub speed_median_cm_s: f64,
    /// 90th percentile of the speed while moving, cm/s.
    pub speed_p90_cm_s: f64,
    /// 90th percentile of the turn rate, rad/s.
    pub turn_rate_p90_rad_s: f64,
    /// Fractions of the time (by odometry step) spent turning in place (> 0.15 rad/s, < 5
    /// cm/s), turning while driving, standing still and driving straight.
    pub time_turning_in_place: f64,
    /// Fraction of the time turning while driving.
    pub time_turning_while_driving: f64,
    /// Fraction of the time standing still.
    pub time_still: f64,
    /// Fraction of the time driving straight.
    pub time_straight: f64,
    /// Distance driven by odometry, m.
    pub distance_m: f64,
    /// Standard deviation of the difference of consecutive step lengths, cm, and of
    /// consecutive heading changes, rad, while driving straight (see the module docs).
    pub step_length_jitter_cm: f64,
    /// Heading jitter while driving straight, rad.
    pub step_heading_jitter_rad: f64,
    /// Range percentiles, cm.
    pub range_p10_cm: f64,
    /// Median range, cm.
    pub range_p50_cm: f64,
    /// 90th percentile of the ranges, cm.
    pub range_p90_cm: f64,
    /// Fraction of readings in each bin of [`RANGE_BINS_CM`] (below 50, 50-100, ...,
    /// 800 to max, and at max range).
    pub range_histogram: [f64; 7],
}

/// Reads a `.log` or `.log.gz` file and computes its statistics.
pub fn of_file(path: &Path) -> crate::Result<LogStats> {
    // robotlog's errors name the file.
    let mut reader = LogReader::open(path, ReadOptions::default())?;
    let mut records = Vec::new();
    while let Some(entry) = reader.next_entry()? {
        records.push(entry.record);
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok(of_records(&name, &records))
}

/// The `q` quantile (0..1) of ascending `sorted`, numpy's linear definition (the one
/// `pf-replay diff` reports, so both tools mean the same by "p90").
fn percentile(sorted: &[f64], q: f64) -> f64 {
    pf_eval::stats::percentile_sorted(sorted, 100.0 * q)
}

fn sorted(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v
}

fn std_dev(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
}

fn wrap(a: f64) -> f64 {
    pf_core::normalize_angle(a)
}

/// Computes the statistics of a sequence of records.
pub fn of_records(name: &str, records: &[Record]) -> LogStats {
    let odom: Vec<(f64, f64, f64, f64)> = records
        .iter()
        .filter_map(|r| match r {
            Record::Odometry(o) => Some((o.pose.x_cm, o.pose.y_cm, o.pose.theta_rad, o.ts_secs)),
            Record::Laser(_) => None,
        })
        .collect();
    let lasers: Vec<&robotlog::Laser> = records
        .iter()
        .filter_map(|r| match r {
            Record::Laser(l) => Some(l.as_ref()),
            Record::Odometry(_) => None,
        })
        .collect();
    let dt = |t: &[f64]| sorted(t.windows(2).map(|w| w[1] - w[0]).collect());
    let odom_dt = dt(&odom.iter().map(|o| o.3).collect::<Vec<_>>());
    let laser_dt = dt(&lasers.iter().map(|l| l.ts_secs).collect::<Vec<_>>());

    let mut speeds = Vec::new();
    let mut turns = Vec::new();
    let mut distance_cm = 0.0;
    // Seconds turning in place, turning while driving, still, straight.
    let mut modes = [0.0f64; 4];
    // (step length, heading change, dt) per odometry step.
    let mut steps = Vec::new();
    for w in odom.windows(2) {
        let (a, b) = (w[0], w[1]);
        let dt = b.3 - a.3;
        let d = (b.0 - a.0).hypot(b.1 - a.1);
        let dth = wrap(b.2 - a.2);
        distance_cm += d;
        steps.push((d, dth, dt));
        if dt > 0.0 {
            let (v, w) = (d / dt, dth.abs() / dt);
            if v > 5.0 {
                speeds.push(v);
            }
            turns.push(w);
            let mode = match (w > 0.15, v > 5.0) {
                (true, false) => 0,
                (true, true) => 1,
                (false, false) => 2,
                (false, true) => 3,
            };
            modes[mode] += dt;
        }
    }
    let (mut dlen, mut dhead) = (Vec::new(), Vec::new());
    for w in steps.windows(2) {
        let ((d1, h1, t1), (d2, h2, t2)) = (w[0], w[1]);
        let straight = h1.abs() < 0.02 && h2.abs() < 0.02;
        if d1 > 1.5 && d2 > 1.5 && straight && (t1 - t2).abs() < 0.01 {
            dlen.push(d2 - d1);
            dhead.push(h2 - h1);
        }
    }
    let speeds = sorted(speeds);
    let turns = sorted(turns);
    let ranges = sorted(
        lasers
            .iter()
            .flat_map(|l| l.ranges_cm.iter().copied())
            .collect(),
    );
    let mut histogram = [0.0; 7];
    for &r in &ranges {
        let bin = if r >= RANGE_BINS_CM[6] {
            6
        } else {
            RANGE_BINS_CM[1..6]
                .iter()
                .take_while(|&&edge| r >= edge)
                .count()
        };
        histogram[bin] += 1.0;
    }
    for h in &mut histogram {
        *h /= ranges.len().max(1) as f64;
    }
    let first = records.first().map_or(0.0, Record::ts_secs);
    let last = records.last().map_or(0.0, Record::ts_secs);
    LogStats {
        name: name.to_owned(),
        duration_s: last - first,
        odometry_count: odom.len(),
        laser_count: lasers.len(),
        odometry_dt_median_s: percentile(&odom_dt, 0.5),
        laser_dt_median_s: percentile(&laser_dt, 0.5),
        laser_dt_mean_s: laser_dt.iter().sum::<f64>() / laser_dt.len().max(1) as f64,
        speed_median_cm_s: percentile(&speeds, 0.5),
        speed_p90_cm_s: percentile(&speeds, 0.9),
        turn_rate_p90_rad_s: percentile(&turns, 0.9),
        time_turning_in_place: modes[0] / modes.iter().sum::<f64>().max(1e-12),
        time_turning_while_driving: modes[1] / modes.iter().sum::<f64>().max(1e-12),
        time_still: modes[2] / modes.iter().sum::<f64>().max(1e-12),
        time_straight: modes[3] / modes.iter().sum::<f64>().max(1e-12),
        distance_m: distance_cm / 100.0,
        step_length_jitter_cm: std_dev(&dlen),
        step_heading_jitter_rad: std_dev(&dhead),
        range_p10_cm: percentile(&ranges, 0.1),
        range_p50_cm: percentile(&ranges, 0.5),
        range_p90_cm: percentile(&ranges, 0.9),
        range_histogram: histogram,
    }
}

/// A table with one column per log.
pub fn table(all: &[LogStats]) -> String {
    let mut rows: Vec<(String, Vec<String>)> = Vec::new();
    let mut row = |label: &str, f: &dyn Fn(&LogStats) -> String| {
        rows.push((label.to_owned(), all.iter().map(f).collect()));
    };
    row("log", &|s| s.name.clone());
    row("duration s", &|s| format!("{:.1}", s.duration_s));
    row("O / L records", &|s| {
        format!("{} / {}", s.odometry_count, s.laser_count)
    });
    row("O interval median s", &|s| {
        format!("{:.3}", s.odometry_dt_median_s)
    });
    row("L interval median/mean s", &|s| {
        format!("{:.3} / {:.3}", s.laser_dt_median_s, s.laser_dt_mean_s)
    });
    row("speed median/p90 cm/s", &|s| {
        format!("{:.1} / {:.1}", s.speed_median_cm_s, s.speed_p90_cm_s)
    });
    row("turn rate p90 rad/s", &|s| {
        format!("{:.2}", s.turn_rate_p90_rad_s)
    });
    row("time turning in place/driving %", &|s| {
        format!(
            "{:.0} / {:.0}",
            100.0 * s.time_turning_in_place,
            100.0 * s.time_turning_while_driving
        )
    });
    row("time still/straight %", &|s| {
        format!(
            "{:.0} / {:.0}",
            100.0 * s.time_still,
            100.0 * s.time_straight
        )
    });
    row("distance m", &|s| format!("{:.1}", s.distance_m));
    row("step length jitter cm", &|s| {
        format!("{:.3}", s.step_length_jitter_cm)
    });
    row("step heading jitter rad", &|s| {
        format!("{:.4}", s.step_heading_jitter_rad)
    });
    row("range p10/p50/p90 cm", &|s| {
        format!(
            "{:.0} / {:.0} / {:.0}",
            s.range_p10_cm, s.range_p50_cm, s.range_p90_cm
        )
    });
    let labels = [
        "<0.5 m", "0.5-1 m", "1-2 m", "2-4 m", "4-8 m", "8 m-max", "max",
    ];
    for (i, label) in labels.iter().enumerate() {
        row(&format!("ranges {label} %"), &|s| {
            format!("{:.1}", 100.0 * s.range_histogram[i])
        });
    }
    let label_w = rows.iter().map(|r| r.0.len()).max().unwrap_or(0);
    let col_w: Vec<usize> = (0..all.len())
        .map(|c| rows.iter().map(|r| r.1[c].len()).max().unwrap_or(0))
        .collect();
    let mut out = String::new();
    for (label, cells) in rows {
        out.push_str(&format!("{label:<label_w$}"));
        for (c, cell) in cells.iter().enumerate() {
            out.push_str(&format!("  {cell:>w$}", w = col_w[c]));
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use robotlog::{Laser, Odometry, Pose};

    #[test]
    fn rates_speeds_and_histogram_of_a_made_up_log() {
        let mut records = Vec::new();
        for k in 0..101 {
            let t = k as f64 * 0.1;
            // 30 cm/s along x.
            let pose = Pose {
                x_cm: 3.0 * k as f64,
                y_cm: 0.0,
                theta_rad: 0.0,
            };
            records.push(Record::Odometry(Odometry { pose, ts_secs: t }));
            if k % 2 == 0 {
                let mut ranges_cm = [150.0; 180];
                ranges_cm[0] = 8183.0;
                records.push(Record::Laser(Box::new(Laser {
                    robot: pose,
                    laser: pose,
                    ranges_cm,
                    ts_secs: t,
                })));
            }
        }
        let s = of_records("made-up", &records);
        assert_eq!((s.odometry_count, s.laser_count), (101, 51));
        assert!((s.odometry_dt_median_s - 0.1).abs() < 1e-9);
        assert!((s.laser_dt_median_s - 0.2).abs() < 1e-9);
        assert!((s.speed_median_cm_s - 30.0).abs() < 1e-6);
        assert!((s.distance_m - 3.0).abs() < 1e-9);
        assert!(s.step_length_jitter_cm < 1e-9);
        assert!((s.range_histogram[2] - 179.0 / 180.0).abs() < 1e-12);
        assert!((s.range_histogram[6] - 1.0 / 180.0).abs() < 1e-12);
        let t = table(&[s.clone(), s]);
        assert!(t.contains("made-up") && t.lines().count() == 20, "{t}");
    }
}
