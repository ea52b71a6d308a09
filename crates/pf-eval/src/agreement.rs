//! How runs agree with the map and with each other, as the Wean survey judges a localizer
//! without ground truth: the share of estimates in free space ([`free_fraction`]), means over
//! the later updates ([`mean_from`]), and the seed agreement ([`mean_distance`],
//! [`worst_pair`], [`seed_agreement_m`]: the worst pair of seeds' mean distance over the
//! second half). `pf-replay sweep report` and the replay tests use these definitions.

use pf_msgs::MapGrid;

/// Share of `points_m` (robot positions in `map`, m) that lie in a known cell of `map` with a
/// probability of being free of at least `min_free`; `origin_m` is where the map's cell
/// (0, 0) corner lies in `map`. 0 for no points.
pub fn free_fraction(
    points_m: &[(f64, f64)],
    map: &MapGrid,
    origin_m: (f64, f64),
    min_free: f32,
) -> f64 {
    if points_m.is_empty() {
        return 0.0;
    }
    let free = points_m
        .iter()
        .filter(|&&(x, y)| {
            let cx = (x - origin_m.0) / map.resolution_m;
            let cy = (y - origin_m.1) / map.resolution_m;
            cx >= 0.0
                && cy >= 0.0
                && (cx as usize) < map.width
                && (cy as usize) < map.height
                && map.free_probability[cy as usize * map.width + cx as usize] >= min_free
        })
        .count();
    free as f64 / points_m.len() as f64
}

/// Mean over `values[from..]`; NaN when that is empty.
pub fn mean_from(values: &[f64], from: usize) -> f64 {
    let v = &values[from.min(values.len())..];
    if v.is_empty() {
        return f64::NAN;
    }
    v.iter().sum::<f64>() / v.len() as f64
}

/// Mean distance (m) between two tracks' positions (same updates, `(x, y)` in m) from index
/// `from` on. `None` when the tracks do not have the same number of updates.
pub fn mean_distance(a_m: &[(f64, f64)], b_m: &[(f64, f64)], from: usize) -> Option<f64> {
    if a_m.len() != b_m.len() {
        return None;
    }
    let d: Vec<f64> = (from..a_m.len())
        .map(|i| {
            let (p, q) = (a_m[i], b_m[i]);
            ((p.0 - q.0).powi(2) + (p.1 - q.1).powi(2)).sqrt()
        })
        .collect();
    Some(mean_from(&d, 0))
}

/// The largest [`mean_distance`] over all pairs of `tracks` from index `from` on, and every
/// pair's value (pairs `(0, 1), (0, 2), .., (1, 2), ..`). `None` when two tracks differ in
/// length. 0 for fewer than two tracks.
pub fn worst_pair(tracks_m: &[Vec<(f64, f64)>], from: usize) -> Option<(f64, Vec<f64>)> {
    let mut all = Vec::new();
    for i in 0..tracks_m.len() {
        for j in i + 1..tracks_m.len() {
            all.push(mean_distance(&tracks_m[i], &tracks_m[j], from)?);
        }
    }
    Some((all.iter().copied().fold(0.0, f64::max), all))
}

/// The seed agreement of runs that differ only in their seed: [`worst_pair`] over the second
/// half of the updates (from `len / 2` of the first track on), as the Wean survey judges it.
pub fn seed_agreement_m(tracks_m: &[Vec<(f64, f64)>]) -> Option<f64> {
    let from = tracks_m.first().map_or(0, |t| t.len() / 2);
    worst_pair(tracks_m, from).map(|(worst, _)| worst)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_of_known_tracks() {
        let a = vec![(0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)];
        let b = vec![(9.0, 0.0), (9.0, 0.0), (3.0, 4.0), (0.0, 1.0)];
        let c = vec![(0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 3.0)];
        assert_eq!(mean_distance(&a, &b, 2), Some(3.0));
        assert_eq!(mean_distance(&a, &b[..3], 0), None);
        let (worst, all) = worst_pair(&[a.clone(), b.clone(), c.clone()], 2).unwrap();
        assert_eq!(all, vec![3.0, 1.5, 3.5]);
        assert_eq!(worst, 3.5);
        assert_eq!(seed_agreement_m(&[a.clone(), b, c]), Some(3.5));
        assert_eq!(seed_agreement_m(&[a]), Some(0.0));
        assert!(mean_from(&[1.0], 1).is_nan());
    }

    #[test]
    fn free_fraction_honours_the_origin() {
        // 2 x 1 cells of 1 m: cell 0 free, cell 1 occupied; the map starts at x = -1 m.
        let map = MapGrid {
            width: 2,
            height: 1,
            resolution_m: 1.0,
            free_probability: vec![1.0, 0.0],
        };
        let points = [(-0.5, 0.5), (0.5, 0.5), (5.0, 0.5), (-0.9, 0.1)];
        assert_eq!(free_fraction(&points, &map, (-1.0, 0.0), 0.8), 0.5);
        assert_eq!(free_fraction(&[], &map, (0.0, 0.0), 0.8), 0.0);
    }
}
