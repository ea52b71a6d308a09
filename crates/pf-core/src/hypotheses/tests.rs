//! Multi-hypothesis tracking, through the one filter with `hypotheses.enabled`.

use super::*;
use crate::ParticleFilter;
use crate::map::OccupancyGrid;
use crate::params::Params;
use crate::pose::Pose2;
use crate::range_table::{RangeTable, RangeTableConfig};
use crate::scan::ScanGeometry;
use crate::sensor::ScanLikelihood;
use std::sync::Arc;

fn laser() -> ScanGeometry {
    ScanGeometry::wean()
}

/// A 12 m x 6 m room with a wall stub, so poses are not all alike.
fn room() -> (Arc<OccupancyGrid>, Params, Arc<RangeTable>) {
    let (w, h) = (120, 60);
    let mut occ = vec![0.0f32; w * h];
    for iy in 0..h {
        for ix in 0..w {
            let edge = ix == 0 || iy == 0 || ix == w - 1 || iy == h - 1;
            let stub = (40..42).contains(&ix) && iy < 30;
            if edge || stub {
                occ[iy * w + ix] = 1.0;
            }
        }
    }
    let grid = Arc::new(OccupancyGrid::new(w, h, 10.0, occ).unwrap());
    let mut p = Params::default();
    p.hypotheses.enabled = true;
    p.filter.kld.enabled = false;
    p.filter.recovery.enabled = false;
    p.filter.particles = 2000;
    p.hypotheses.init_candidates = 50_000;
    p.sensor.sigma_hit_cm = 20.0;
    p.sensor.range_bias_cm = 0.0; // exact synthetic scans
    p.map.heading_bins = 360;
    let table = Arc::new(RangeTable::build(&grid, &RangeTableConfig::from_params(&p)));
    (grid, p, table)
}

fn run(seed: u64, threads: usize) -> (Vec<f64>, Estimate) {
    let (grid, p, table) = room();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut f = ParticleFilter::new(&p, grid, table, seed).unwrap();
        let mut truth = Pose2::new(250.0, 450.0, 0.3);
        let mut odom = Pose2::new(0.0, 0.0, 0.0);
        for _ in 0..30 {
            let scan = f.expected_scan(&laser(), truth);
            f.update(&laser(), &scan);
            let next_truth = Pose2::new(
                truth.x_cm + 10.0 * truth.theta_rad.cos(),
                truth.y_cm + 10.0 * truth.theta_rad.sin(),
                truth.theta_rad,
            );
            let next_odom = Pose2::new(odom.x_cm + 10.0, odom.y_cm, odom.theta_rad);
            f.predict(odom, next_odom);
            truth = next_truth;
            odom = next_odom;
        }
        let scan = f.expected_scan(&laser(), truth);
        f.update(&laser(), &scan);
        let e = f.estimate();
        let mut all = f.particles().x_cm.to_vec();
        all.extend_from_slice(f.particles().weight);
        all.push(truth.x_cm);
        all.push(truth.y_cm);
        (all, e)
    })
}

#[test]
fn localizes_globally_in_a_room_from_perfect_scans() {
    let (all, e) = run(3, 2);
    let (tx, ty) = (all[all.len() - 2], all[all.len() - 1]);
    let d = (e.mean.x_cm - tx).hypot(e.mean.y_cm - ty);
    assert!(
        d < 20.0,
        "estimate {:?} is {d:.1} cm from the truth ({tx}, {ty})",
        e.mean
    );
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let (a, ea) = run(7, 1);
    let (b, eb) = run(7, 2);
    assert_eq!(a, b);
    assert_eq!(ea, eb);
}

#[test]
fn weights_sum_to_one_and_hypotheses_cover_the_set() {
    let (grid, p, table) = room();
    let mut f = ParticleFilter::new(&p, grid, table, 1).unwrap();
    assert!(f.is_empty());
    let scan = f.expected_scan(&laser(), Pose2::new(900.0, 300.0, 2.0));
    let r = f.update(&laser(), &scan);
    assert!(r.resampled && !r.skipped);
    assert_eq!(f.len(), p.filter.particles);
    let total: usize = f.hypotheses().iter().map(|h| h.len).sum();
    assert_eq!(total, f.len());
    let s: f64 = f.particles().weight.iter().sum();
    assert!((s - 1.0).abs() < 1e-9, "{s}");
    // No motion since: the next scan is skipped.
    assert!(f.update(&laser(), &scan).skipped);
}

#[test]
fn bad_hypothesis_parameters_name_the_key() {
    let mut p = Params::default();
    p.hypotheses.evidence_exponent = 1.5;
    assert_eq!(
        p.validate().unwrap_err().key,
        "hypotheses.evidence_exponent"
    );
    let mut p = Params::default();
    p.hypotheses.max = 0;
    assert_eq!(p.validate().unwrap_err().key, "hypotheses.max");
    let mut p = Params::default();
    p.sensor.range_bias_cm = -1.0;
    assert_eq!(p.validate().unwrap_err().key, "sensor.range_bias_cm");
}

#[test]
fn largest_exponent_meets_its_target() {
    let l: Vec<f64> = (0..1000).map(|i| -(i as f64) * 0.5).collect();
    let b = global::largest_exponent(&l, 100.0, 1.0);
    let w = global::tempered_weights(&l, b);
    let ess = effective_sample_size(&w);
    assert!((ess - 100.0).abs() < 2.0, "beta {b} ess {ess}");
    assert_eq!(global::largest_exponent(&[0.0; 10], 5.0, 1.0), 1.0);
}

#[test]
fn the_range_bias_is_the_same_as_shorter_readings() {
    let (grid, mut p, table) = room();
    let pose = Pose2::new(500.0, 300.0, 1.0);
    let f = ParticleFilter::new(&p, grid.clone(), table.clone(), 0).unwrap();
    let scan = f.expected_scan(&laser(), pose);
    p.sensor.range_bias_cm = 17.0;
    let mut biased = ScanLikelihood::new(&p.sensor);
    biased.prepare(&table, &laser(), &scan);
    p.sensor.range_bias_cm = 0.0;
    let mut plain = ScanLikelihood::new(&p.sensor);
    let max = p.sensor.max_range_cm as f32;
    let shorter: Vec<f32> = scan
        .iter()
        .map(|&z| if z < max { (z - 17.0).max(0.0) } else { z })
        .collect();
    plain.prepare(&table, &laser(), &shorter);
    for (x, y, t) in [
        (500.0, 300.0, 1.0),
        (480.0, 310.0, 0.9),
        (900.0, 200.0, -2.0),
    ] {
        let (a, b) = (
            biased.log_likelihood(&table, x, y, t),
            plain.log_likelihood(&table, x, y, t),
        );
        assert_eq!(a, b);
        assert_eq!(
            biased.reference(&table, Pose2::new(x, y, t)),
            plain.reference(&table, Pose2::new(x, y, t))
        );
    }
}
