//! A small transform tree for reading ROS 2 bags: the latest `parent -> child` transform of
//! each child frame from `/tf` and `/tf_static`, and the chain between two frames.
//!
//! This is deliberately not tf2: no time interpolation. The reader uses it only for the
//! laser mount (`base_link -> laser frame`, normally static) at the first scan; odometry
//! from TF reads each `odom -> base_link` transform as it comes. Transforms are full 3-D
//! (a laser mounted upside down is a roll of pi) and are reduced to the plane only at the end
//! (`super::mount`).

use std::collections::HashMap;

/// A rigid transform `parent_from_child`: a point `p` in the child frame is
/// `rotation * p + translation` in the parent frame. `rotation` is a unit quaternion
/// `[x, y, z, w]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rigid {
    pub translation_m: [f64; 3],
    pub rotation: [f64; 4],
}

impl Rigid {
    pub const IDENTITY: Self = Self {
        translation_m: [0.0; 3],
        rotation: [0.0, 0.0, 0.0, 1.0],
    };

    /// A transform from its parts; the quaternion is normalised (bags hold rounded ones).
    /// `None` for a zero or non-finite quaternion or a non-finite translation.
    pub fn new(translation_m: [f64; 3], rotation: [f64; 4]) -> Option<Self> {
        let norm = rotation.iter().map(|v| v * v).sum::<f64>().sqrt();
        let finite = translation_m.iter().chain(&rotation).all(|v| v.is_finite());
        if !finite || norm < 1e-9 {
            return None;
        }
        Some(Self {
            translation_m,
            rotation: rotation.map(|v| v / norm),
        })
    }

    /// `v` rotated by this transform's rotation.
    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        let [x, y, z, w] = self.rotation;
        // v + 2 * q_vec x (q_vec x v + w v)
        let c1 = [
            y * v[2] - z * v[1] + w * v[0],
            z * v[0] - x * v[2] + w * v[1],
            x * v[1] - y * v[0] + w * v[2],
        ];
        [
            v[0] + 2.0 * (y * c1[2] - z * c1[1]),
            v[1] + 2.0 * (z * c1[0] - x * c1[2]),
            v[2] + 2.0 * (x * c1[1] - y * c1[0]),
        ]
    }

    /// `self * other`: `a_from_c` from `self = a_from_b` and `other = b_from_c`.
    pub fn compose(&self, other: &Self) -> Self {
        let r = self.rotate(other.translation_m);
        let t = self.translation_m;
        let [ax, ay, az, aw] = self.rotation;
        let [bx, by, bz, bw] = other.rotation;
        Self {
            translation_m: [t[0] + r[0], t[1] + r[1], t[2] + r[2]],
            rotation: [
                aw * bx + ax * bw + ay * bz - az * by,
                aw * by - ax * bz + ay * bw + az * bx,
                aw * bz + ax * by - ay * bx + az * bw,
                aw * bw - ax * bx - ay * by - az * bz,
            ],
        }
    }
}

/// One edge of the tree.
#[derive(Clone, Debug)]
struct Edge {
    parent: String,
    parent_from_child: Rigid,
}

/// The latest transform to each child frame.
#[derive(Clone, Debug, Default)]
pub struct TfTree {
    edges: HashMap<String, Edge>,
}

/// Longest chain followed (a loop in a broken bag ends here instead of spinning).
const MAX_CHAIN: usize = 64;

impl TfTree {
    /// Records `parent -> child` (replacing the child's earlier transform).
    pub fn insert(&mut self, parent: &str, child: &str, parent_from_child: Rigid) {
        self.edges.insert(
            child.to_owned(),
            Edge {
                parent: parent.to_owned(),
                parent_from_child,
            },
        );
    }

    /// `target_from_source`, when `source`'s chain of parents reaches `target`.
    pub fn lookup(&self, target: &str, source: &str) -> Option<Rigid> {
        let mut acc = Rigid::IDENTITY;
        let mut frame = source;
        for _ in 0..MAX_CHAIN {
            if frame == target {
                return Some(acc);
            }
            let edge = self.edges.get(frame)?;
            acc = edge.parent_from_child.compose(&acc);
            frame = &edge.parent;
        }
        None
    }

    /// `parent -> child` for every known edge, sorted, for error messages.
    pub fn describe(&self) -> String {
        if self.edges.is_empty() {
            return "none".to_owned();
        }
        let mut edges: Vec<String> = self
            .edges
            .iter()
            .map(|(child, e)| format!("{} -> {child}", e.parent))
            .collect();
        edges.sort();
        edges.join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn yaw(yaw_rad: f64) -> [f64; 4] {
        [0.0, 0.0, (yaw_rad / 2.0).sin(), (yaw_rad / 2.0).cos()]
    }

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12)
    }

    #[test]
    fn a_chain_composes_parent_first() {
        let mut tree = TfTree::default();
        tree.insert(
            "base_link",
            "mount",
            Rigid::new([1.0, 0.0, 0.0], yaw(std::f64::consts::FRAC_PI_2)).unwrap(),
        );
        tree.insert(
            "mount",
            "laser",
            Rigid::new([2.0, 0.0, 0.0], yaw(0.0)).unwrap(),
        );
        let t = tree.lookup("base_link", "laser").unwrap();
        // The laser is 2 m along the mount's x, which points along base_link's y.
        assert!(close(t.translation_m, [1.0, 2.0, 0.0]), "{t:?}");
        assert!(close(t.rotate([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0]));
        assert_eq!(tree.lookup("laser", "laser"), Some(Rigid::IDENTITY));
        assert_eq!(tree.lookup("odom", "laser"), None);
        assert_eq!(tree.describe(), "base_link -> mount, mount -> laser");
    }

    #[test]
    fn a_roll_of_pi_turns_y_and_z_over() {
        let flipped = Rigid::new([0.0; 3], [1.0, 0.0, 0.0, 0.0]).unwrap();
        assert!(close(flipped.rotate([0.0, 1.0, 0.0]), [0.0, -1.0, 0.0]));
        assert!(close(flipped.rotate([0.0, 0.0, 1.0]), [0.0, 0.0, -1.0]));
        assert!(close(flipped.rotate([1.0, 0.0, 0.0]), [1.0, 0.0, 0.0]));
        assert!(Rigid::new([0.0; 3], [0.0; 4]).is_none());
        assert!(Rigid::new([f64::NAN, 0.0, 0.0], yaw(0.0)).is_none());
    }

    #[test]
    fn a_loop_in_the_tree_ends() {
        let mut tree = TfTree::default();
        tree.insert("a", "b", Rigid::IDENTITY);
        tree.insert("b", "a", Rigid::IDENTITY);
        assert_eq!(tree.lookup("c", "a"), None);
    }
}
