//! Particle snapshots for `/pf/particles`: all particles, or a systematic subsample by weight.
//!
//! The subsample is the low-variance sampler of Thrun et al. (Table 4.4) with a fixed offset
//! (pointers at `(j + 1/2) / M`), so it needs no random numbers and never disturbs the
//! filter's streams: `M` equally spaced pointers walk the cumulative weights, and a particle
//! hit by `k` pointers is written once with weight `k / M`. The set stays a faithful
//! weighted picture of the cloud (each particle's expected share is its weight) while holding
//! at most `M` points.

use pf_msgs::foxglove::PointCloud;

/// Field names of the cloud, all float32: position (m), z = 0, yaw (rad), normalised weight.
pub const FIELDS: [&str; 5] = ["x", "y", "z", "yaw", "weight"];

/// The particles in cm/rad with normalised weights, structure of arrays.
#[derive(Debug, Clone, Copy)]
pub struct Particles<'a> {
    pub x_cm: &'a [f64],
    pub y_cm: &'a [f64],
    pub theta_rad: &'a [f64],
    pub weight: &'a [f64],
}

/// [`Particles`] copied, to be written on another thread.
#[derive(Debug, Clone, Default)]
pub struct OwnedParticles {
    x_cm: Vec<f64>,
    y_cm: Vec<f64>,
    theta_rad: Vec<f64>,
    weight: Vec<f64>,
}

impl From<Particles<'_>> for OwnedParticles {
    fn from(p: Particles<'_>) -> Self {
        Self {
            x_cm: p.x_cm.to_vec(),
            y_cm: p.y_cm.to_vec(),
            theta_rad: p.theta_rad.to_vec(),
            weight: p.weight.to_vec(),
        }
    }
}

impl OwnedParticles {
    /// The copy, borrowed.
    pub fn view(&self) -> Particles<'_> {
        Particles {
            x_cm: &self.x_cm,
            y_cm: &self.y_cm,
            theta_rad: &self.theta_rad,
            weight: &self.weight,
        }
    }
}

/// `(index, weight)` of the points to write: every particle with its weight when
/// `max_points` is 0 or at least the particle count, else the systematic subsample.
pub fn select(weights: &[f64], max_points: usize) -> Vec<(usize, f64)> {
    let n = weights.len();
    if max_points == 0 || max_points >= n {
        return weights.iter().copied().enumerate().collect();
    }
    let total: f64 = weights.iter().sum();
    if !(total.is_finite() && total > 0.0) {
        // Degenerate weights: equally spaced particles, equal weights.
        let step = n as f64 / max_points as f64;
        return (0..max_points)
            .map(|j| (((j as f64 + 0.5) * step) as usize).min(n - 1))
            .map(|i| (i, 1.0 / max_points as f64))
            .collect();
    }
    let m = max_points as f64;
    let mut picked: Vec<(usize, f64)> = Vec::with_capacity(max_points);
    let mut cumulative = weights[0] / total;
    let mut i = 0;
    for j in 0..max_points {
        let pointer = (j as f64 + 0.5) / m;
        while pointer > cumulative && i + 1 < n {
            i += 1;
            cumulative += weights[i] / total;
        }
        match picked.last_mut() {
            Some(last) if last.0 == i => last.1 += 1.0 / m,
            _ => picked.push((i, 1.0 / m)),
        }
    }
    picked
}

/// The snapshot message at `time_ns` (frame `map`).
pub fn cloud(
    time_ns: u64,
    particles: Particles<'_>,
    max_points: usize,
) -> pf_msgs::Result<PointCloud> {
    let chosen = select(particles.weight, max_points);
    let rows: Vec<[f32; 5]> = chosen
        .iter()
        .map(|&(i, w)| {
            [
                (particles.x_cm[i] / 100.0) as f32,
                (particles.y_cm[i] / 100.0) as f32,
                0.0,
                pf_core::normalize_angle(particles.theta_rad[i]) as f32,
                w as f32,
            ]
        })
        .collect();
    PointCloud::from_f32_rows(
        time_ns,
        pf_msgs::frames::MAP,
        &FIELDS,
        rows.iter().map(|r| &r[..]),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_particles_when_unlimited() {
        let w = [0.1, 0.2, 0.7];
        assert_eq!(select(&w, 0), vec![(0, 0.1), (1, 0.2), (2, 0.7)]);
        assert_eq!(select(&w, 5).len(), 3);
    }

    #[test]
    fn subsample_follows_the_weights_and_merges_repeats() {
        // One heavy particle among many light ones.
        let mut w = vec![0.5 / 99.0; 100];
        w[42] = 0.5;
        let picked = select(&w, 10);
        let total: f64 = picked.iter().map(|p| p.1).sum();
        assert!((total - 1.0).abs() < 1e-12);
        let heavy = picked.iter().find(|p| p.0 == 42).unwrap();
        assert!((heavy.1 - 0.5).abs() < 1e-12, "{heavy:?}");
        assert!(picked.len() <= 10);
        // Indices increase (a walk over the cumulative weights).
        assert!(picked.windows(2).all(|p| p[0].0 < p[1].0));
    }

    #[test]
    fn equal_weights_spread_evenly() {
        let w = vec![1.0; 1000];
        let picked = select(&w, 10);
        assert_eq!(picked.len(), 10);
        for (j, p) in picked.iter().enumerate() {
            assert!(p.0.abs_diff(100 * j + 49) <= 1, "{j}: {p:?}");
            assert!((p.1 - 0.1).abs() < 1e-12);
        }
    }

    #[test]
    fn the_cloud_has_five_float_fields() {
        let (x, y, t, w) = ([100.0, 200.0], [50.0, 60.0], [0.0, 7.0], [0.5, 0.5]);
        let p = Particles {
            x_cm: &x,
            y_cm: &y,
            theta_rad: &t,
            weight: &w,
        };
        let c = cloud(5, p, 0).unwrap();
        assert_eq!(c.point_stride, 20);
        assert_eq!(c.data.len(), 40);
        let yaw = f32::from_le_bytes(c.data[32..36].try_into().unwrap());
        assert!((f64::from(yaw) - (7.0 - std::f64::consts::TAU)).abs() < 1e-6);
    }
}
