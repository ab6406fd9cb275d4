//! The rigid groups of the network (the bony jaw with the tongue's inner ring tied to its
//! symphysis, and the hyoid) and their sagittal rotations.
//!
//! The bones are stiff links (~1e4 times the tissue), so a Newton matrix assembled at one
//! configuration is badly wrong at a configuration where a bone has turned: its stiff axial
//! terms now point the wrong way and couple the bone's soft rigid-body rotation into huge
//! spurious stretching. Since the motion is symmetric, a bone turns about the z axis only, so
//! the mismatch is mostly a rotation of the bone's coordinates: [`RigidGroup::rotation_from`]
//! measures it, and a solver that reuses an old factorisation applies it to the group's
//! degrees of freedom (a co-rotated modified Newton, see `simulate.rs`).

use super::assembly::DofMap;
use super::mesh::{hyoid_node, jaw_node, tongue_node, PLANES, RAYS};

/// A set of reduced nodes moving as one rigid body in the sagittal plane.
#[derive(Debug, Clone)]
pub struct RigidGroup {
    /// Reduced node indices; the first `fit` are the bone's own points, from which its
    /// rotation is measured (the others, like the tongue's inner ring, follow it).
    pub members: Vec<usize>,
    pub fit: usize,
}

impl RigidGroup {
    /// The jaw (its eight points) with the tongue's inner ring, then the hyoid.
    pub fn of_body(dofs: &DofMap) -> [RigidGroup; 2] {
        let reduced = |n: usize| dofs.target[n].reduced;
        let own = |node: fn(usize, usize) -> usize| {
            let mut v: Vec<usize> = (0..2)
                .flat_map(|side| (0..4).map(move |k| (side, k)))
                .map(|(side, k)| reduced(node(side, k)))
                .collect();
            v.sort_unstable();
            v.dedup();
            v
        };
        let mut jaw = own(jaw_node);
        let jaw_fit = jaw.len();
        for plane in 0..PLANES {
            for ray in 0..RAYS {
                let r = reduced(tongue_node(plane, ray, 0));
                if !jaw.contains(&r) {
                    jaw.push(r);
                }
            }
        }
        let hyoid = own(hyoid_node);
        let hyoid_fit = hyoid.len();
        [
            RigidGroup {
                members: jaw,
                fit: jaw_fit,
            },
            RigidGroup {
                members: hyoid,
                fit: hyoid_fit,
            },
        ]
    }

    /// Best-fit (least-squares) sagittal rotation angle (rad, counter-clockwise in x-y) of
    /// the group's own points from reduced configuration `from` to `to`.
    pub fn rotation_from(&self, from: &[f64], to: &[f64]) -> f64 {
        let n = self.fit as f64;
        let (mut ca, mut cb) = ([0.0; 2], [0.0; 2]);
        for &r in &self.members[..self.fit] {
            for k in 0..2 {
                ca[k] += from[3 * r + k] / n;
                cb[k] += to[3 * r + k] / n;
            }
        }
        let (mut cross, mut dot) = (0.0, 0.0);
        for &r in &self.members[..self.fit] {
            let a = [from[3 * r] - ca[0], from[3 * r + 1] - ca[1]];
            let b = [to[3 * r] - cb[0], to[3 * r + 1] - cb[1]];
            cross += a[0] * b[1] - a[1] * b[0];
            dot += a[0] * b[0] + a[1] * b[1];
        }
        cross.atan2(dot)
    }

    /// Rotate the (x, y) components of the group's entries of the reduced vector `v` by
    /// `theta` (z, the left-right component, is unchanged by a sagittal rotation).
    pub fn rotate(&self, v: &mut [f64], theta: f64) {
        let (c, s) = (theta.cos(), theta.sin());
        for &r in &self.members {
            let (x, y) = (v[3 * r], v[3 * r + 1]);
            v[3 * r] = c * x - s * y;
            v[3 * r + 1] = s * x + c * y;
        }
    }
}
