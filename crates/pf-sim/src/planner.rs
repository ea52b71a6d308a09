//! Grid path planning: A* over 8-connected cells that keep a minimum clearance, with a cost
//! that rises near walls, then shortcut smoothing into a few straight segments.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use super::clearance::Clearance;

/// How paths are planned.
#[derive(Clone, Copy, Debug)]
pub struct PlannerConfig {
    /// Cells closer than this to a wall are not entered, cm.
    pub min_clearance_cm: f64,
    /// Cells closer than this cost more (up to 1 + `NEAR_WALL_PENALTY` times), cm.
    pub preferred_clearance_cm: f64,
}

/// Cost multiplier of a step at the minimum clearance, relative to one at the preferred
/// clearance: high enough that the robot keeps to the middle of corridors.
const NEAR_WALL_PENALTY: f64 = 6.0;

/// A planner over one clearance map.
#[derive(Debug)]
pub struct Planner<'a> {
    clearance: &'a Clearance,
    config: PlannerConfig,
}

#[derive(Clone, Copy, PartialEq)]
struct Open {
    f: f64,
    cell: usize,
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        // Min-heap on f; ties by cell index so the order is deterministic.
        other
            .f
            .total_cmp(&self.f)
            .then_with(|| other.cell.cmp(&self.cell))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl<'a> Planner<'a> {
    /// A planner over `clearance`.
    pub fn new(clearance: &'a Clearance, config: PlannerConfig) -> Self {
        Self { clearance, config }
    }

    /// True if the robot may stand in the cell.
    pub fn passable(&self, ix: usize, iy: usize) -> bool {
        self.clearance.at(ix, iy) >= self.config.min_clearance_cm
    }

    fn step_cost(&self, ix: usize, iy: usize) -> f64 {
        let c = self.clearance.at(ix, iy);
        let pref = self.config.preferred_clearance_cm;
        let span = (pref - self.config.min_clearance_cm).max(1e-9);
        1.0 + NEAR_WALL_PENALTY * ((pref - c) / span).clamp(0.0, 1.0)
    }

    /// The cheapest 8-connected cell path from `start` to `goal` (both included), or `None`
    /// if either is impassable or they are not connected. Diagonal steps may not cut a
    /// corner of an impassable cell.
    pub fn plan(&self, start: (usize, usize), goal: (usize, usize)) -> Option<Vec<(usize, usize)>> {
        let (w, h) = (self.clearance.width(), self.clearance.height());
        if !self.passable(start.0, start.1) || !self.passable(goal.0, goal.1) {
            return None;
        }
        let index = |x: usize, y: usize| y * w + x;
        let (gi, si) = (index(goal.0, goal.1), index(start.0, start.1));
        let heuristic = |c: usize| {
            let (dx, dy) = (
                (c % w).abs_diff(goal.0) as f64,
                (c / w).abs_diff(goal.1) as f64,
            );
            dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy)
        };
        let mut g = vec![f64::INFINITY; w * h];
        let mut parent = vec![usize::MAX; w * h];
        let mut closed = vec![false; w * h];
        let mut open = BinaryHeap::new();
        g[si] = 0.0;
        open.push(Open {
            f: heuristic(si),
            cell: si,
        });
        while let Some(Open { cell, .. }) = open.pop() {
            if closed[cell] {
                continue;
            }
            if cell == gi {
                let mut path = vec![goal];
                let mut c = cell;
                while c != si {
                    c = parent[c];
                    path.push((c % w, c / w));
                }
                path.reverse();
                return Some(path);
            }
            closed[cell] = true;
            let (x, y) = ((cell % w) as i64, (cell / w) as i64);
            for (dx, dy) in [
                (1, 0),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (1, -1),
                (-1, 1),
                (-1, -1),
            ] {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                    continue;
                }
                let (ux, uy) = (nx as usize, ny as usize);
                if !self.passable(ux, uy) {
                    continue;
                }
                let diagonal = dx != 0 && dy != 0;
                if diagonal
                    && !(self.passable((x + dx) as usize, y as usize)
                        && self.passable(x as usize, (y + dy) as usize))
                {
                    continue;
                }
                let n = index(ux, uy);
                if closed[n] {
                    continue;
                }
                let len = if diagonal {
                    std::f64::consts::SQRT_2
                } else {
                    1.0
                };
                let tentative = g[cell] + len * self.step_cost(ux, uy);
                if tentative < g[n] {
                    g[n] = tentative;
                    parent[n] = cell;
                    open.push(Open {
                        f: tentative + heuristic(n),
                        cell: n,
                    });
                }
            }
        }
        None
    }

    /// Shortcut smoothing: from each kept vertex, jump to the farthest later path point whose
    /// straight segment keeps the clearance of the cells it replaces (capped at the preferred
    /// clearance), so shortcuts never hug walls more than the plan did. Returns points in cm.
    pub fn smooth(&self, path: &[(usize, usize)]) -> Vec<(f64, f64)> {
        let pts: Vec<(f64, f64)> = path
            .iter()
            .map(|&(x, y)| self.clearance.center_cm(x, y))
            .collect();
        if pts.len() <= 2 {
            return pts;
        }
        let cl: Vec<f64> = path.iter().map(|&(x, y)| self.clearance.at(x, y)).collect();
        let mut out = vec![pts[0]];
        let mut i = 0;
        while i < pts.len() - 1 {
            let mut best = i + 1;
            let mut min_cl = cl[i].min(cl[i + 1]);
            for j in i + 2..pts.len() {
                min_cl = min_cl.min(cl[j]);
                let need = (0.9 * min_cl)
                    .min(self.config.preferred_clearance_cm)
                    .max(self.config.min_clearance_cm);
                if self.clearance.min_along(pts[i], pts[j]) >= need {
                    best = j;
                }
            }
            out.push(pts[best]);
            i = best;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 60 x 30 cell room (10 cm) with a wall at x = 30 from y = 0 to 22: the way from
    /// left to right goes around its top end.
    fn room() -> Clearance {
        let (w, h) = (60, 30);
        let blocked: Vec<bool> = (0..w * h).map(|i| (i % w == 30) && (i / w) < 22).collect();
        Clearance::new(w, h, 10.0, &blocked)
    }

    #[test]
    fn plans_around_a_wall_with_clearance() {
        let c = room();
        let p = Planner::new(
            &c,
            PlannerConfig {
                min_clearance_cm: 25.0,
                preferred_clearance_cm: 40.0,
            },
        );
        let path = p.plan((10, 5), (50, 5)).expect("a path");
        assert_eq!(path.first(), Some(&(10, 5)));
        assert_eq!(path.last(), Some(&(50, 5)));
        for w in path.windows(2) {
            assert!(w[0].0.abs_diff(w[1].0) <= 1 && w[0].1.abs_diff(w[1].1) <= 1);
        }
        assert!(path.iter().all(|&(x, y)| c.at(x, y) >= 25.0));
        assert!(
            path.iter().any(|&(_, y)| y >= 24),
            "goes over the wall's end"
        );
        let smooth = p.smooth(&path);
        assert!(smooth.len() >= 3 && smooth.len() < 8, "{smooth:?}");
        for w in smooth.windows(2) {
            assert!(c.min_along(w[0], w[1]) >= 25.0);
        }
    }

    #[test]
    fn no_path_when_blocked_or_disconnected() {
        let (w, h) = (40, 20);
        let blocked: Vec<bool> = (0..w * h).map(|i| i % w == 20).collect();
        let c = Clearance::new(w, h, 10.0, &blocked);
        let p = Planner::new(
            &c,
            PlannerConfig {
                min_clearance_cm: 25.0,
                preferred_clearance_cm: 40.0,
            },
        );
        assert!(p.plan((5, 10), (35, 10)).is_none());
        assert!(p.plan((20, 10), (5, 10)).is_none(), "start in a wall");
        assert!(p.plan((5, 10), (10, 10)).is_some());
    }
}
