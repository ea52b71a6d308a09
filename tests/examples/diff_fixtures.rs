//! Writes realistic trajectories for `tests/evo_compare.sh`: a simulated ground truth and
//! three noisy estimates of it, with stamps that do not line up, so that time association,
//! alignment and the relative error all have work to do.
//!
//! `cargo run -p pf-tests --example diff_fixtures -- DIR` writes into DIR:
//! - `ref.mcap`: `/ground_truth` at 20 Hz (stamps jittered by up to 2 ms) of a figure-eight
//!   drive at 0.4-0.8 m/s for 150 s, and a `/map` of the 30 x 24 m room it happens in;
//! - `run_a.mcap`: `/pf/pose` at 10 Hz, 13.7 ms (+-3 ms) after the reference's grid,
//!   converging from a 2 m error, with a slowly varying bias, white noise and a 4 s gap;
//! - `run_b.mcap`: a noisier run (other seed, other `sensor.z_hit`) that now and then
//!   publishes a second estimate 3 ms after the first (two poses with one partner);
//! - `run_c.mcap`: run A seen in a frame rotated by 0.1 rad and shifted by (0.5, -0.3) m,
//!   which `--align` should undo.
//!
//! Deterministic: a fixed-seed SplitMix64 drives all noise.

use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use pf_msgs::foxglove::PoseInFrame;
use pf_msgs::{MapGrid, McapWriter, WriterOptions, frames, topics};

/// SplitMix64 with Box-Muller normals.
struct Noise(u64);

impl Noise {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn normal(&mut self, sigma: f64) -> f64 {
        let u = 1.0 - self.uniform();
        let v = self.uniform();
        sigma * (-2.0 * u.ln()).sqrt() * (2.0 * PI * v).cos()
    }
}

const DURATION_S: f64 = 150.0;
const STEP_S: f64 = 0.001;

/// The figure-eight: position for a curve parameter.
fn curve(phi: f64) -> (f64, f64) {
    (15.0 + 11.0 * phi.sin(), 12.0 + 7.0 * (2.0 * phi).sin())
}

/// The curve parameter at every millisecond, driven at 0.6 +- 0.2 m/s.
fn drive() -> Vec<f64> {
    let n = (DURATION_S / STEP_S) as usize + 2;
    let mut phi = Vec::with_capacity(n);
    let mut p = 0.0f64;
    for i in 0..n {
        phi.push(p);
        let t = i as f64 * STEP_S;
        let speed = 0.6 + 0.2 * (0.11 * t).sin();
        let (dx, dy) = (11.0 * p.cos(), 14.0 * (2.0 * p).cos());
        p += speed * STEP_S / dx.hypot(dy).max(1e-6);
    }
    phi
}

/// The true pose at `t` (heading along the direction of travel).
fn truth(phi: &[f64], t: f64) -> (f64, f64, f64) {
    let k = (t / STEP_S).clamp(0.0, (phi.len() - 2) as f64);
    let i = k.floor() as usize;
    let p = phi[i] + (k - i as f64) * (phi[i + 1] - phi[i]);
    let (x, y) = curve(p);
    let (dx, dy) = (11.0 * p.cos(), 14.0 * (2.0 * p).cos());
    (x, y, dy.atan2(dx))
}

fn map() -> MapGrid {
    let (w, h) = (300usize, 240usize);
    let free = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let wall = x < 3 || y < 3 || x >= w - 3 || y >= h - 3;
            let pillar = (140..160).contains(&x) && (40..60).contains(&y);
            if wall || pillar { 0.0 } else { 1.0 }
        })
        .collect();
    MapGrid {
        width: w,
        height: h,
        resolution_m: 0.1,
        free_probability: free,
    }
}

fn write(
    path: &Path,
    topic: &str,
    poses: &[(f64, f64, f64, f64)],
    extra: Extra,
) -> pf_msgs::Result<()> {
    let mut out = McapWriter::create(path, &WriterOptions::default())?;
    if let Extra::Map = extra {
        let grid = map().to_grid(0)?;
        out.write(topics::MAP, 0, &grid)?;
    }
    if let Extra::Params { z_hit, seed } = extra {
        let params = format!(
            r#"{{"motion":{{"alpha1":0.0001}},"sensor":{{"z_hit":{z_hit},"z_max":1.5}},"filter":{{"particles":10000}}}}"#
        );
        let record = BTreeMap::from([
            ("params".to_owned(), params),
            ("seed".to_owned(), seed.to_string()),
            ("tool".to_owned(), "diff_fixtures".to_owned()),
            ("input_sha256".to_owned(), "0".repeat(64)),
        ]);
        out.metadata(topics::META_PARAMS, record)?;
    }
    for &(t, x, y, yaw) in poses {
        let ns = pf_msgs::ns_from_secs(t);
        let pose = PoseInFrame::planar(ns, frames::MAP, x, y, yaw);
        out.write(topic, ns, &pose)?;
    }
    out.finish()?;
    Ok(())
}

#[derive(Clone, Copy)]
enum Extra {
    Map,
    Params { z_hit: u32, seed: u64 },
    Nothing,
}

/// An estimate at 10 Hz, `noise_m`/`noise_rad` white noise on top of a slow bias.
fn estimate(
    phi: &[f64],
    noise: &mut Noise,
    noise_m: f64,
    noise_rad: f64,
    doubles: bool,
) -> Vec<(f64, f64, f64, f64)> {
    let mut out = Vec::new();
    let mut k = 0;
    loop {
        let t = 0.0137 + k as f64 * 0.1 + (noise.uniform() - 0.5) * 0.006;
        k += 1;
        if t > DURATION_S {
            break;
        }
        if (60.0..64.0).contains(&t) {
            continue;
        }
        let (x, y, yaw) = truth(phi, t);
        let converge = 2.0 * (-t / 1.5).exp();
        let pose = |n: &mut Noise| {
            (
                x + 0.15 * (0.05 * t + 1.0).sin() + converge + n.normal(noise_m),
                y + 0.10 * (0.07 * t).cos() - 0.5 * converge + n.normal(noise_m),
                yaw + 1.5f64.to_radians() * (0.03 * t).sin() + n.normal(noise_rad),
            )
        };
        let (ex, ey, eyaw) = pose(noise);
        out.push((t, ex, ey, eyaw));
        if doubles && k % 40 == 0 {
            let (ex, ey, eyaw) = pose(noise);
            out.push((t + 0.003, ex, ey, eyaw));
        }
    }
    out
}

/// Writes the four files into `dir`; returns a one-line summary.
fn generate(dir: &Path) -> pf_msgs::Result<String> {
    let phi = drive();
    let mut noise = Noise(20_240_613);
    let reference: Vec<_> = (0..)
        .map(|i| i as f64 * 0.05 + (noise.uniform() - 0.5) * 0.004)
        .take_while(|&t| t <= DURATION_S)
        .map(|t| {
            let t = t.max(0.0);
            let (x, y, yaw) = truth(&phi, t);
            (t, x, y, yaw)
        })
        .collect();
    write(
        &dir.join("ref.mcap"),
        topics::GROUND_TRUTH,
        &reference,
        Extra::Map,
    )?;
    let run_a = estimate(&phi, &mut Noise(1), 0.04, 0.8f64.to_radians(), false);
    let params_a = Extra::Params { z_hit: 15, seed: 1 };
    write(&dir.join("run_a.mcap"), topics::PF_POSE, &run_a, params_a)?;
    let run_b = estimate(&phi, &mut Noise(2), 0.08, 1.5f64.to_radians(), true);
    let params_b = Extra::Params { z_hit: 20, seed: 2 };
    write(&dir.join("run_b.mcap"), topics::PF_POSE, &run_b, params_b)?;
    let (s, c) = 0.1f64.sin_cos();
    let run_c: Vec<_> = run_a
        .iter()
        .map(|&(t, x, y, yaw)| (t, c * x - s * y + 0.5, s * x + c * y - 0.3, yaw + 0.1))
        .collect();
    write(
        &dir.join("run_c.mcap"),
        topics::PF_POSE,
        &run_c,
        Extra::Nothing,
    )?;
    Ok(format!(
        "wrote {} reference poses and runs of {}, {}, {} poses to {}",
        reference.len(),
        run_a.len(),
        run_b.len(),
        run_c.len(),
        dir.display()
    ))
}

fn main() -> ExitCode {
    let Some(dir) = std::env::args_os().nth(1).map(PathBuf::from) else {
        eprintln!("usage: diff_fixtures DIR");
        return ExitCode::from(2);
    };
    match generate(&dir) {
        Ok(summary) => {
            println!("{summary}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
