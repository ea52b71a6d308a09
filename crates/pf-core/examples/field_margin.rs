//! Diagnosis of the likelihood field on a real log: per scan, the field's
//! log-likelihood at a reference track (e.g. a beam-model run that localizes)
//! against another track (the place a field run locks onto) and against a
//! global search at chosen scans, with a per-beam breakdown by where the
//! endpoint falls.
//!
//! ```text
//! cargo run --release -p pf-core --example field_margin -- \
//!     PARAMS.json wean.dat robotdata1.log TRUE.tum [OTHER.tum] [--search K,K,..] [--around K] [--beams K] [--set key=value]..
//! ```
//!
//! `TRUE.tum` / `OTHER.tum`: one row per laser line of the log (`t x_m y_m
//! z qx qy qz qw`, as `pf-replay export --format tum` writes). `--set`
//! takes `sensor.lf_*` keys and `map.*` keys of the parameter file.
//! An example (it reads files), not part of the library.

use pf_core::sensor::likelihood_field::{FieldScanLikelihood, LikelihoodField};
use pf_core::{OccupancyGrid, Params, Pose2, ScanGeometry, cast_ray};
use std::sync::Arc;

type Res<T> = std::result::Result<T, Box<dyn std::error::Error>>;

fn load_map(path: &str) -> Res<OccupancyGrid> {
    let text = std::fs::read_to_string(path)?;
    let mut lines = text.lines();
    let (w, h) = loop {
        let l = lines.next().ok_or("no global_map line")?;
        if let Some(rest) = l.strip_prefix("global_map[0]:") {
            let v: Vec<usize> = rest
                .split_whitespace()
                .map(str::parse)
                .collect::<Result<_, _>>()?;
            break (v[0], v[1]);
        }
    };
    let mut free = vec![0f32; w * h];
    for r in 0..h {
        let l = lines.next().ok_or("short map")?;
        let y = h - 1 - r;
        for (x, v) in l.split_whitespace().enumerate() {
            free[y * w + x] = v.parse()?;
        }
    }
    Ok(OccupancyGrid::from_free_probability(w, h, 10.0, &free)?)
}

fn load_scans(path: &str) -> Res<Vec<Vec<f32>>> {
    let text = std::fs::read_to_string(path)?;
    let mut out = Vec::new();
    for l in text.lines().filter(|l| l.starts_with("L ")) {
        let f: Vec<&str> = l.split_whitespace().collect();
        out.push(
            f[7..187]
                .iter()
                .map(|v| v.parse())
                .collect::<Result<_, _>>()?,
        );
    }
    Ok(out)
}

fn load_tum(path: &str) -> Res<Vec<Pose2>> {
    let text = std::fs::read_to_string(path)?;
    let mut out = Vec::new();
    for l in text.lines().filter(|l| !l.trim().is_empty()) {
        let v: Vec<f64> = l
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()?;
        let yaw = 2.0 * v[6].atan2(v[7]);
        out.push(Pose2::new(v[1] * 100.0, v[2] * 100.0, yaw));
    }
    Ok(out)
}

#[derive(Default, Clone, Copy)]
struct Bin {
    n: usize,
    lnp: f64,
}

const CLASSES: [&str; 6] = [
    "free",
    "grey",
    "obstacle",
    "unknown",
    "off-map",
    "thru-wall",
];

/// Per class of endpoint cell: count and summed endpoint ln p (free-space
/// points not included); "thru-wall" are beams whose ray hits an obstacle more than
/// 30 cm before their endpoint (counted also in their endpoint's class).
fn breakdown(
    field: &LikelihoodField,
    grid: &OccupancyGrid,
    p: &Params,
    ranges: &[f32],
    robot: Pose2,
) -> [Bin; 6] {
    let mut bins = [Bin::default(); 6];
    let g = ScanGeometry::wean();
    let laser = robot.laser_pose(p.sensor.laser_offset_cm);
    let m = field.model();
    let res = grid.resolution_cm();
    for i in (0..ranges.len()).step_by(p.sensor.beam_subsample.max(1)) {
        let z = f64::from(ranges[i]);
        if !(z >= 0.0 && z < p.sensor.max_range_cm) {
            continue;
        }
        let z = (z - p.sensor.range_bias_cm).max(0.0);
        let a = laser.theta_rad + g.beam_angle_rad(i);
        let (ex, ey) = (laser.x_cm + z * a.cos(), laser.y_cm + z * a.sin());
        let (class, lnp) = match grid.cell_of(ex, ey) {
            None => (4, m.off_map_log_p()),
            Some((ix, iy)) => {
                let o = f64::from(grid.occupancy_at(ix, iy));
                let i = iy * grid.width() + ix;
                let mut d2 = field.distances().squared_cells()[i];
                if d2 == 0 && m.surface_distance {
                    d2 = field.distances().inside_squared_cells()[i];
                }
                let lnp = m.log_probability(
                    pf_core::sensor::likelihood_field::LikelihoodFieldModel::distance_cm(d2, res),
                );
                let c = if o < 0.0 {
                    3
                } else if o >= p.map.obstacle_threshold {
                    2
                } else if o >= p.map.free_threshold {
                    1
                } else {
                    0
                };
                (c, lnp)
            }
        };
        bins[class].n += 1;
        bins[class].lnp += lnp;
        let hit = cast_ray(grid, laser.x_cm, laser.y_cm, a, z, p.map.obstacle_threshold);
        if hit < z - 30.0 {
            bins[5].n += 1;
            bins[5].lnp += lnp;
        }
    }
    bins
}

fn print_breakdown(label: &str, b: &[Bin; 6]) {
    let parts: Vec<String> = CLASSES
        .iter()
        .zip(b)
        .map(|(c, b)| format!("{c} {} ({:.1})", b.n, b.lnp))
        .collect();
    println!("  {label}: {}", parts.join(", "));
}

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut pos = Vec::new();
    let mut search: Vec<usize> = Vec::new();
    let mut sets = Vec::new();
    let mut around: Vec<usize> = Vec::new();
    let mut beams: Vec<usize> = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--search" => {
                search = it
                    .next()
                    .ok_or("--search K,..")?
                    .split(',')
                    .map(str::parse)
                    .collect::<Result<_, _>>()?
            }
            "--set" => sets.push(it.next().ok_or("--set k=v")?.clone()),
            "--around" => around.push(it.next().ok_or("--around K")?.parse()?),
            "--beams" => beams.push(it.next().ok_or("--beams K")?.parse()?),
            _ => pos.push(a.clone()),
        }
    }
    let mut json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&pos[0])?)?;
    json["sensor"]["model"] = "likelihood_field".into();
    for kv in &sets {
        let (k, v) = kv.split_once('=').ok_or("--set k=v")?;
        let (sec, key) = k.split_once('.').ok_or("section.key")?;
        json[sec][key] = serde_json::from_str(v).unwrap_or_else(|_| v.into());
    }
    let p: Params = serde_json::from_value(json)?;
    p.validate()?;
    let raw = load_map(&pos[1])?;
    let m = &p.map;
    let grid = if m.erode_cm > 0.0 {
        raw.eroded(m.erode_cm, m.obstacle_threshold, m.free_threshold)
    } else {
        raw
    };
    let scans = load_scans(&pos[2])?;
    let truth = load_tum(&pos[3])?;
    let other = pos.get(4).map(|f| load_tum(f)).transpose()?;
    let field = Arc::new(LikelihoodField::build(&grid, &p.map, &p.sensor));
    let mut s = FieldScanLikelihood::new(field.clone(), &p.sensor);
    let g = ScanGeometry::wean();
    let n = scans.len().min(truth.len());
    let (mut tot_t, mut tot_o, mut wins) = (0.0, 0.0, 0);
    let mut cls_t = [Bin::default(); 6];
    let mut cls_o = [Bin::default(); 6];
    for k in 0..n {
        s.prepare(&scans[k], &g);
        let t = s.reference(truth[k]);
        tot_t += t;
        if let Some(o) = &other {
            let ov = s.reference(o[k]);
            tot_o += ov;

            if ov > t {
                wins += 1;
            }
            let bt = breakdown(&field, &grid, &p, &scans[k], truth[k]);
            let bo = breakdown(&field, &grid, &p, &scans[k], o[k]);
            for c in 0..6 {
                cls_t[c].n += bt[c].n;
                cls_t[c].lnp += bt[c].lnp;
                cls_o[c].n += bo[c].n;
                cls_o[c].lnp += bo[c].lnp;
            }
            if k % 50 == 0 {
                println!(
                    "scan {k}: true {t:.1} other {ov:.1} margin(true-other) {:.1}; other at ({:.0},{:.0}) cm, {:.0} cm from truth",
                    t - ov,
                    o[k].x_cm,
                    o[k].y_cm,
                    (o[k].x_cm - truth[k].x_cm).hypot(o[k].y_cm - truth[k].y_cm)
                );
            }
        }
    }
    println!(
        "{n} scans, {} beams in scan 0: sum ln p at truth {tot_t:.1}",
        {
            s.prepare(&scans[0], &g);
            s.beams()
        }
    );
    if other.is_some() {
        println!(
            "other track {tot_o:.1}; truth - other {:.1}; other better on {wins} of {n} scans",
            tot_t - tot_o
        );
        print_breakdown("truth, whole log", &cls_t);
        print_breakdown("other, whole log", &cls_o);
    }
    // Per beam of scan K: its whole score (endpoint and free-space points)
    // at the reference pose and at the other track's.
    for &k in beams.iter().filter(|_| other.is_some()) {
        let o = other.as_ref().map_or(truth[k], |o| o[k]);
        println!(
            "scan {k}: per beam, reference ({:.0},{:.0},{:.3}) vs other ({:.0},{:.0},{:.3})",
            truth[k].x_cm, truth[k].y_cm, truth[k].theta_rad, o.x_cm, o.y_cm, o.theta_rad
        );
        let mut one = vec![f32::NAN; scans[k].len()];
        for i in (0..scans[k].len()).step_by(p.sensor.beam_subsample.max(1)) {
            one[i] = scans[k][i];
            s.prepare(&one, &g);
            one[i] = f32::NAN;
            if s.beams() == 0 {
                continue;
            }
            let (a, b) = (s.reference(truth[k]), s.reference(o));
            println!(
                "  beam {i:3} z {:6.0}: {a:7.2} {b:7.2} other-ref {:+.2}",
                scans[k][i],
                b - a
            );
        }
    }
    // The landscape around the reference pose: best over headings +-0.1 rad
    // per 10 cm step, relative to the reference pose's score.
    for &k in &around {
        s.prepare(&scans[k], &g);
        let t = truth[k];
        let at = |x: f64, y: f64, th: f64| s.log_likelihood(x, y, th);
        let t0 = at(t.x_cm, t.y_cm, t.theta_rad);
        println!(
            "scan {k}: around ({:.0},{:.0},{:.2}) = {t0:.1}; rows +y down, columns +x",
            t.x_cm, t.y_cm, t.theta_rad
        );
        for dy in (-6..=6).rev() {
            let row: Vec<String> = (-6..=6)
                .map(|dx| {
                    let (x, y) = (t.x_cm + 10.0 * f64::from(dx), t.y_cm + 10.0 * f64::from(dy));
                    let best = (-10..=10)
                        .map(|h| at(x, y, t.theta_rad + 0.01 * f64::from(h)))
                        .fold(f64::NEG_INFINITY, f64::max);
                    let free = if grid.is_free(x, y, p.map.free_threshold) {
                        ' '
                    } else {
                        '#'
                    };
                    format!("{:6.1}{free}", best - t0)
                })
                .collect();
            println!("  {}", row.join(""));
        }
    }
    // Global search: every free cell (robot centre P(occupied) < free_threshold)
    // on a 10 cm grid, 72 headings, then a local refinement.
    let free_thr = p.map.free_threshold;
    let mut cells = Vec::new();
    for iy in 0..grid.height() {
        for ix in 0..grid.width() {
            if grid.is_cell_free(ix, iy, free_thr) {
                cells.push(grid.cell_center_cm(ix, iy));
            }
        }
    }
    for &k in &search {
        s.prepare(&scans[k], &g);
        let t = s.log_likelihood(truth[k].x_cm, truth[k].y_cm, truth[k].theta_rad);
        let mut best: Vec<(f64, Pose2)> = Vec::new();
        for &(x, y) in &cells {
            for h in 0..72 {
                let th = h as f64 * std::f64::consts::PI / 36.0;
                let v = s.log_likelihood(x, y, th);
                best.push((v, Pose2::new(x, y, th)));
            }
            if best.len() > 400_000 {
                best.sort_by(|a, b| b.0.total_cmp(&a.0));
                best.truncate(2000);
            }
        }
        best.sort_by(|a, b| b.0.total_cmp(&a.0));
        best.truncate(2000);
        // Refine the top ones locally; keep distinct places (> 1 m apart).
        let mut places: Vec<(f64, Pose2)> = Vec::new();
        for &(_, p0) in best.iter().take(300) {
            let mut bp = p0;
            let mut bv = s.log_likelihood(p0.x_cm, p0.y_cm, p0.theta_rad);
            for step in [5.0, 2.0, 1.0] {
                for _ in 0..8 {
                    let mut improved = false;
                    for dx in [-1.0, 0.0, 1.0] {
                        for dy in [-1.0, 0.0, 1.0] {
                            for dt in [-1.0, 0.0, 1.0] {
                                let q = Pose2::new(
                                    bp.x_cm + dx * step,
                                    bp.y_cm + dy * step,
                                    bp.theta_rad + dt * step * 0.005,
                                );
                                if !grid.is_free(q.x_cm, q.y_cm, free_thr) {
                                    continue;
                                }
                                let v = s.log_likelihood(q.x_cm, q.y_cm, q.theta_rad);
                                if v > bv {
                                    bv = v;
                                    bp = q;
                                    improved = true;
                                }
                            }
                        }
                    }
                    if !improved {
                        break;
                    }
                }
            }
            if places
                .iter()
                .all(|(_, q)| (q.x_cm - bp.x_cm).hypot(q.y_cm - bp.y_cm) > 100.0)
            {
                places.push((bv, bp));
            }
        }
        places.sort_by(|a, b| b.0.total_cmp(&a.0));
        println!(
            "scan {k}: truth ({:.0},{:.0},{:.2}) {t:.1}; best places:",
            truth[k].x_cm, truth[k].y_cm, truth[k].theta_rad
        );
        print_breakdown("truth", &breakdown(&field, &grid, &p, &scans[k], truth[k]));
        for (v, q) in places.iter().take(5) {
            let d = (q.x_cm - truth[k].x_cm).hypot(q.y_cm - truth[k].y_cm);
            println!(
                "  ({:.0},{:.0},{:.2}) {v:.1} (truth - this {:.1}), {d:.0} cm from truth",
                q.x_cm,
                q.y_cm,
                q.theta_rad,
                t - v
            );
            print_breakdown("   ", &breakdown(&field, &grid, &p, &scans[k], *q));
        }
    }
    Ok(())
}
