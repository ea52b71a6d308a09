//! Diagnosis of the likelihood field on a real log: per scan, the field's
//! log-likelihood at a reference track (e.g. a beam-model run that localizes)
//! against another track (the place a field run locks onto) and against a
//! global search at chosen scans, with a per-beam breakdown by where the
//! endpoint falls.
//!
//! ```text
//! cargo run --release -p pf-core --example field_margin -- \
//!     PARAMS.json wean.dat robotdata1.log TRUE.tum [OTHER.tum] [--search K,K,..] [--window W] [--around K] [--beams K] [--set key=value]..
//! ```
//!
//! `--window W` (default 1) scores the global search's poses (and the
//! truth) on the last `W` scans up to scan K, each pose carried back along
//! the reference track's motion between those scans (the odometry a
//! multi-scan search would compose), summed. With each of the search's
//! places the exact beam model's view is printed too: its log-likelihood of
//! scan K (ranges cast on the map, the parameter file's beam-model
//! parameters) at the truth minus at that place, both first moved onto the
//! beam model's own peak by hill climbing, so that the two models' margins
//! can be compared (a pose 30 cm off the beam model's peak scores tens of
//! nats below it).
//!
//! `TRUE.tum` / `OTHER.tum`: one row per laser line of the log (`t x_m y_m
//! z qx qy qz qw`, as `pf-replay export --format tum` writes). `--set`
//! takes `sensor.lf_*` keys and `map.*` keys of the parameter file.
//! An example (it reads files), not part of the library.

use pf_core::sensor::BeamModel;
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

/// The field's log-likelihood of the scans `k + 1 - w ..= k` at a pose
/// given at scan `k`, carried back along `track`'s motion, summed.
struct Window {
    scans: Vec<FieldScanLikelihood>,
    /// Scan `j`'s reference pose relative to scan `k`'s, one per scan.
    relative: Vec<Pose2>,
}

impl Window {
    fn new(
        field: &Arc<LikelihoodField>,
        p: &Params,
        scans: &[Vec<f32>],
        track: &[Pose2],
        k: usize,
        w: usize,
    ) -> Self {
        let g = ScanGeometry::wean();
        let first = (k + 1).saturating_sub(w.max(1));
        let at_k = track[k].inverse();
        let mut out = Self {
            scans: Vec::new(),
            relative: Vec::new(),
        };
        for j in first..=k {
            let mut s = FieldScanLikelihood::new(field.clone(), &p.sensor);
            s.prepare(&scans[j], &g);
            out.scans.push(s);
            out.relative.push(at_k.compose(&track[j]));
        }
        out
    }

    fn score(&self, q: Pose2) -> f64 {
        (self.scans.iter().zip(&self.relative))
            .map(|(s, r)| {
                let o = q.compose(r);
                s.log_likelihood(o.x_cm, o.y_cm, o.theta_rad)
            })
            .sum()
    }
}

/// The beam model's log-likelihood of `ranges` at `robot`, every
/// `beam_subsample`-th beam, from exact ray casts on `grid` (no range
/// table): readings at or above the maximum range count as max readings,
/// the others shortened by `range_bias_cm`, as the filter's beam model takes them.
fn beam_log_likelihood(grid: &OccupancyGrid, p: &Params, ranges: &[f32], robot: Pose2) -> f64 {
    let model = BeamModel::new(&p.sensor);
    let g = ScanGeometry::wean();
    let s = &p.sensor;
    let laser = robot.laser_pose(s.laser_offset_cm);
    (0..ranges.len().min(g.beams))
        .step_by(s.beam_subsample.max(1))
        .filter(|&i| ranges[i] >= 0.0)
        .map(|i| {
            let raw = f64::from(ranges[i]).min(s.max_range_cm);
            let z = if raw < s.max_range_cm {
                (raw - s.range_bias_cm).max(0.0)
            } else {
                raw
            };
            let a = laser.theta_rad + g.beam_angle_rad(i);
            let e = cast_ray(
                grid,
                laser.x_cm,
                laser.y_cm,
                a,
                s.max_range_cm,
                p.map.obstacle_threshold,
            );
            model.log_probability(z, e)
        })
        .sum()
}

/// Hill climbing of `score` from `start` over the 26 neighbours in (x, y,
/// heading), at each of `steps` (cm, rad) until no neighbour improves (at
/// most 15 rounds per step), robot centres kept in free cells; the pose
/// reached and its score.
fn climb(
    grid: &OccupancyGrid,
    free_threshold: f64,
    steps: &[(f64, f64)],
    start: Pose2,
    score: impl Fn(Pose2) -> f64,
) -> (Pose2, f64) {
    let (mut bp, mut bv) = (start, score(start));
    for &(d_cm, d_rad) in steps {
        for _ in 0..15 {
            let centre = bp;
            for dx in [-1.0, 0.0, 1.0] {
                for dy in [-1.0, 0.0, 1.0] {
                    for dt in [-1.0, 0.0, 1.0] {
                        let q = Pose2::new(
                            centre.x_cm + dx * d_cm,
                            centre.y_cm + dy * d_cm,
                            centre.theta_rad + dt * d_rad,
                        );
                        if !grid.is_free(q.x_cm, q.y_cm, free_threshold) {
                            continue;
                        }
                        let v = score(q);
                        if v > bv {
                            (bp, bv) = (q, v);
                        }
                    }
                }
            }
            if bp == centre {
                break;
            }
        }
    }
    (bp, bv)
}

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut pos = Vec::new();
    let mut search: Vec<usize> = Vec::new();
    let mut sets = Vec::new();
    let mut around: Vec<usize> = Vec::new();
    let mut beams: Vec<usize> = Vec::new();
    let mut window = 1usize;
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
            "--window" => window = it.next().ok_or("--window W")?.parse()?,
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
    // Beam-model hill climbing steps: the beam model is sharp along each beam.
    let beam_steps = [(20.0, 0.04), (10.0, 0.02), (5.0, 0.01), (2.0, 0.005)];
    for &k in &search {
        s.prepare(&scans[k], &g);
        let win = Window::new(&field, &p, &scans, &truth, k, window);
        let t = win.score(truth[k]);
        let beam = |q: Pose2| beam_log_likelihood(&grid, &p, &scans[k], q);
        let beam_truth = climb(&grid, free_thr, &beam_steps, truth[k], beam).1;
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
        if window > 1 {
            for b in &mut best {
                b.0 = win.score(b.1);
            }
            best.sort_by(|a, b| b.0.total_cmp(&a.0));
        }
        // Refine the top ones locally; keep distinct places (> 1 m apart).
        let mut places: Vec<(f64, Pose2)> = Vec::new();
        let steps = [(5.0, 0.025), (2.0, 0.01), (1.0, 0.005)];
        for &(_, p0) in best.iter().take(300) {
            let (bp, bv) = climb(&grid, free_thr, &steps, p0, |q| win.score(q));
            if places
                .iter()
                .all(|(_, q)| (q.x_cm - bp.x_cm).hypot(q.y_cm - bp.y_cm) > 100.0)
            {
                places.push((bv, bp));
            }
        }
        places.sort_by(|a, b| b.0.total_cmp(&a.0));
        let near = |q: &Pose2| (q.x_cm - truth[k].x_cm).hypot(q.y_cm - truth[k].y_cm) < 100.0;
        let rank = places.iter().position(|(_, q)| near(q));
        println!(
            "scan {k} (window {window}): truth ({:.0},{:.0},{:.2}) {t:.1}; the truth's place (within 1 m) ranks {} of {}; best places:",
            truth[k].x_cm,
            truth[k].y_cm,
            truth[k].theta_rad,
            rank.map_or("none".to_string(), |r| r.to_string()),
            places.len()
        );
        print_breakdown("truth", &breakdown(&field, &grid, &p, &scans[k], truth[k]));
        for (v, q) in places.iter().take(5) {
            let d = (q.x_cm - truth[k].x_cm).hypot(q.y_cm - truth[k].y_cm);
            let beam_q = climb(&grid, free_thr, &beam_steps, *q, beam).1;
            println!(
                "  ({:.0},{:.0},{:.2}) {v:.1} (truth - this {:.1}), {d:.0} cm from truth; beam model, both at its peak: truth - this {:.1}",
                q.x_cm,
                q.y_cm,
                q.theta_rad,
                t - v,
                beam_truth - beam_q
            );
            print_breakdown("   ", &breakdown(&field, &grid, &p, &scans[k], *q));
        }
    }
    Ok(())
}
