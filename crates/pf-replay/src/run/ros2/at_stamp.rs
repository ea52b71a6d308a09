//! Each scan's odometry at the scan's own stamp, as AMCL takes it (a TF lookup of
//! `odom -> base_link` at `scan.header.stamp`, waiting until the transform is there).
//!
//! Odometry samples (from `/tf` or an Odometry topic) and scans arrive in log-time order,
//! which need not be stamp order: a scan is stamped when the laser fired and logged when it
//! arrived, so the odometry after its stamp is often in the bag before it. A scan therefore
//! waits until a sample stamped at or after it is known; then the samples stamped before it go
//! out as odometry events (in stamp order), followed by the scan carrying the pose at its
//! stamp: the sample of that very stamp when there is one (a converted log has one per scan,
//! so its scans get their own records' poses, bit for bit), else the linear interpolation of
//! the two samples around it (position linearly, heading along the shorter arc), as tf2 does.
//! Samples stamped after the scan wait for the next one. So the filter never moves backwards
//! in time, and what it sees does not depend on how late each message was logged.
//!
//! Scans still waiting at the end of the bag (no later odometry) take the last pose, which is
//! where tf2 would refuse to extrapolate; a sample stamped at or before a scan already
//! filtered comes too late and is dropped.

use std::collections::VecDeque;

use pf_core::{Pose2, angle_diff, normalize_angle};

use super::super::event::Event;

/// Odometry samples not yet used and the scans waiting for the pose at their stamp.
#[derive(Debug, Default)]
pub struct AtScanStamp {
    /// Samples not yet emitted, in stamp order (equal stamps in arrival order).
    pending: VecDeque<(u64, Pose2)>,
    /// The pose at the last emitted sample or scan: the left end of the next interpolation.
    before: Option<(u64, Pose2)>,
    /// Scans (`Event::Scan` without odometry) in arrival order.
    waiting: VecDeque<Event>,
    /// Stamp of the last scan emitted.
    last_scan_ns: Option<u64>,
}

fn stamp_of(event: &Event) -> u64 {
    match event {
        Event::Odometry { time_ns, .. } | Event::Scan { time_ns, .. } => *time_ns,
    }
}

/// The pose at `t` on the segment from `a` to `b` (`a.0 < t < b.0`).
fn interpolate(a: (u64, Pose2), b: (u64, Pose2), t: u64) -> Pose2 {
    let f = (t - a.0) as f64 / (b.0 - a.0) as f64;
    let (p, q) = (a.1, b.1);
    Pose2::new(
        p.x_cm + f * (q.x_cm - p.x_cm),
        p.y_cm + f * (q.y_cm - p.y_cm),
        normalize_angle(p.theta_rad + f * angle_diff(q.theta_rad, p.theta_rad)),
    )
}

impl AtScanStamp {
    /// An odometry sample; appends the events it releases to `out`.
    pub fn sample(&mut self, time_ns: u64, pose: Pose2, out: &mut Vec<Event>) {
        if self.last_scan_ns.is_some_and(|last| time_ns <= last) {
            return;
        }
        let at = self.pending.partition_point(|(t, _)| *t <= time_ns);
        self.pending.insert(at, (time_ns, pose));
        self.release(out);
    }

    /// A scan (its `odom` is set here); appends the events it releases to `out`.
    pub fn scan(&mut self, scan: Event, out: &mut Vec<Event>) {
        self.waiting.push_back(scan);
        self.release(out);
    }

    /// The end of the input: the waiting scans go out with the last pose.
    pub fn finish(&mut self, out: &mut Vec<Event>) {
        while let Some(scan) = self.waiting.pop_front() {
            let t = stamp_of(&scan);
            self.emit_before(t, out);
            let last = self.pending.back().copied().or(self.before);
            self.emit_scan(scan, last.map(|(_, p)| p), out);
        }
    }

    fn release(&mut self, out: &mut Vec<Event>) {
        while let Some(t) = self.waiting.front().map(stamp_of) {
            if !self.pending.iter().any(|(s, _)| *s >= t) {
                return;
            }
            self.emit_before(t, out);
            let mut pose = None;
            while let Some(&(s, p)) = self.pending.front().filter(|(s, _)| *s == t) {
                self.pending.pop_front();
                pose = Some((s, p));
            }
            // The sample of the scan's stamp, else the interpolation up to the next one (there
            // is one: checked above), else (nothing before) that next one.
            let next = self.pending.front().copied();
            let Some(pose) = pose.map(|(_, p)| p).or_else(|| match (self.before, next) {
                (Some(a), Some(b)) => Some(interpolate(a, b, t)),
                (_, b) => b.map(|(_, p)| p),
            }) else {
                return;
            };
            self.before = Some((t, pose));
            if let Some(scan) = self.waiting.pop_front() {
                self.emit_scan(scan, Some(pose), out);
            }
        }
    }

    /// The pending samples stamped before `t`, as odometry events.
    fn emit_before(&mut self, t: u64, out: &mut Vec<Event>) {
        while let Some(&(s, pose)) = self.pending.front().filter(|(s, _)| *s < t) {
            self.pending.pop_front();
            self.before = Some((s, pose));
            out.push(Event::Odometry { time_ns: s, pose });
        }
    }

    fn emit_scan(&mut self, mut scan: Event, pose: Option<Pose2>, out: &mut Vec<Event>) {
        if let Event::Scan { odom, time_ns, .. } = &mut scan {
            *odom = pose;
            self.last_scan_ns = Some(*time_ns);
        }
        out.push(scan);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pf_core::ScanGeometry;

    fn scan(time_ns: u64) -> Event {
        Event::Scan {
            time_ns,
            odom: None,
            geometry: ScanGeometry::wean(),
            ranges_cm: vec![100.0; 180],
        }
    }

    /// `(time, Some(pose) for a scan / None for odometry)` of each event.
    fn shape(events: &[Event]) -> Vec<(u64, char, Option<Pose2>)> {
        events
            .iter()
            .map(|e| match e {
                Event::Odometry { time_ns, pose } => (*time_ns, 'o', Some(*pose)),
                Event::Scan { time_ns, odom, .. } => (*time_ns, 's', *odom),
            })
            .collect()
    }

    fn at(x_cm: f64) -> Pose2 {
        Pose2::new(x_cm, 0.0, 0.0)
    }

    #[test]
    fn a_scan_takes_the_sample_of_its_own_stamp() {
        // A converted log: odometry record, then a scan followed by its own pose.
        let (mut b, mut out) = (AtScanStamp::default(), Vec::new());
        b.sample(10, at(1.0), &mut out);
        b.scan(scan(20), &mut out);
        assert!(out.is_empty(), "the scan waits for its pose");
        b.sample(20, at(2.0), &mut out);
        b.sample(30, at(3.0), &mut out);
        b.scan(scan(40), &mut out);
        b.sample(40, at(4.0), &mut out);
        b.finish(&mut out);
        assert_eq!(
            shape(&out),
            [
                (10, 'o', Some(at(1.0))),
                (20, 's', Some(at(2.0))),
                (30, 'o', Some(at(3.0))),
                (40, 's', Some(at(4.0))),
            ]
        );
    }

    #[test]
    fn a_late_scan_is_interpolated_and_later_odometry_waits() {
        let (mut b, mut out) = (AtScanStamp::default(), Vec::new());
        for t in [0, 10, 20, 30] {
            b.sample(
                t,
                Pose2::new(t as f64, 0.0, 3.0 + t as f64 * 0.01),
                &mut out,
            );
        }
        // Stamped at 15, logged after odometry up to 30.
        b.scan(scan(15), &mut out);
        let got = shape(&out);
        assert_eq!(got.len(), 3, "{got:?}");
        assert_eq!((got[0].0, got[1].0), (0, 10));
        let (t, kind, pose) = got[2];
        let pose = pose.unwrap();
        assert_eq!((t, kind), (15, 's'));
        assert!((pose.x_cm - 15.0).abs() < 1e-12);
        // 3.10 and 3.20 rad: the shorter arc passes pi.
        assert!(angle_diff(pose.theta_rad, 3.15).abs() < 1e-12, "{pose:?}");
        out.clear();
        b.sample(12, at(99.0), &mut out);
        b.finish(&mut out);
        assert!(
            out.is_empty(),
            "odometry after the last scan is not emitted: {out:?}"
        );
    }

    #[test]
    fn scans_after_the_last_odometry_take_the_last_pose() {
        let (mut b, mut out) = (AtScanStamp::default(), Vec::new());
        b.scan(scan(5), &mut out);
        b.sample(10, at(1.0), &mut out);
        b.scan(scan(20), &mut out);
        b.finish(&mut out);
        assert_eq!(
            shape(&out),
            [
                (5, 's', Some(at(1.0))),
                (10, 'o', Some(at(1.0))),
                (20, 's', Some(at(1.0)))
            ]
        );
    }
}
