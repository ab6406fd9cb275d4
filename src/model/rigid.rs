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

use nalgebra::{Matrix2, Vector2};

use super::assembly::DofMap;
use super::mesh::{hyoid_node, jaw_node, tongue_node, PLANES, RAYS};

/// A set of reduced nodes moving as one rigid body in the sagittal plane.
#[derive(Debug, Clone)]
pub struct RigidGroup {
    /// Reduced node indices; the first `fit` are the bone's own points, from which its
    /// rotation is measured (the others, like the tongue's inner ring, follow it).
    pub members: Vec<usize>,
    /// Number of leading [`RigidGroup::members`] that are the bone's own points.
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

/// The condyle path penalty (Eq. 10) in a reused factorisation.
///
/// The penalty k g g^T (g = (-slope, 1), k = [`super::params::CONDYLE_STIFFNESS`], the
/// stiffest term of the step matrix) is fixed in space, not in the jaw: a co-rotated
/// reused factorisation turns it with the jaw, and it misses the change of slope as the
/// condyle slides. At a step onset that mismatch alone made the reused factorisation fail
/// at nearly every step. Its 2x2 block is corrected exactly by a rank-2 Woodbury update:
/// with the reused operator A~ = T A0 T^T (T the groups' rotations) and the true block
/// difference D at the condyle's (x, y),
/// (A~ + E D E^T)^-1 r = y - W (I + D S)^-1 D E^T y, y = A~^-1 r, W = A~^-1 E, S = E^T W,
/// where W = T Z0 R^T and S = R S0 R^T come from Z0 = A0^-1 E, solved once per
/// factorisation (R the jaw's rotation, T^T E = E R^T since the condyle is a jaw point).
#[derive(Debug, Clone)]
pub struct CondyleCorrection {
    /// Reduced node of the condyles (one mirror pair).
    node: usize,
    /// Side whose path is used (the representative's).
    side: usize,
    /// Penalty stiffness summed over the pair in reduced coordinates (dyne/cm).
    stiffness: f64,
    /// A0^-1 e_x and A0^-1 e_y at the condyle.
    z0: [Vec<f64>; 2],
    /// Their condyle entries: s0[(i, j)] = (A0^-1 e_j)_i.
    s0: Matrix2<f64>,
    /// Path normal at the factorisation's configuration.
    g0: [f64; 2],
    scratch: Vec<f64>,
}

impl CondyleCorrection {
    /// The correction for the condyles of `body`; `weight_total` is the penalty's weight
    /// summed over the pair (2: both condyles). [`CondyleCorrection::refresh`] it after each
    /// factorisation.
    pub fn new(body: &super::mesh::Body, dofs: &DofMap, weight_total: f64) -> CondyleCorrection {
        let node = dofs.target[body.condyles[0]].reduced;
        let side = if dofs.representative[node] == body.condyles[1] {
            1
        } else {
            0
        };
        let nr = 3 * dofs.n_reduced();
        CondyleCorrection {
            node,
            side,
            stiffness: super::params::CONDYLE_STIFFNESS * weight_total,
            z0: [vec![0.0; nr], vec![0.0; nr]],
            s0: Matrix2::zeros(),
            g0: [0.0, 1.0],
            scratch: vec![0.0; nr],
        }
    }

    fn normal(&self, body: &super::mesh::Body, q: &[f64]) -> [f64; 2] {
        let (_, slope) = body.condyle_path_y(self.side, q[3 * self.node]);
        [-slope, 1.0]
    }

    /// After a factorisation at `q`: Z0 = A0^-1 E with `solve` the fresh factor's solve.
    pub fn refresh(
        &mut self,
        body: &super::mesh::Body,
        q: &[f64],
        mut solve: impl FnMut(&mut [f64]),
    ) {
        for (j, z) in self.z0.iter_mut().enumerate() {
            z.iter_mut().for_each(|v| *v = 0.0);
            z[3 * self.node + j] = 1.0;
            solve(z);
        }
        for i in 0..2 {
            for j in 0..2 {
                self.s0[(i, j)] = self.z0[j][3 * self.node + i];
            }
        }
        self.g0 = self.normal(body, q);
    }

    /// Correct `y` = A~^-1 r in place to the solution with the condyle block of
    /// configuration `q`. `theta[g]` are the rotations applied with the reused factor (the
    /// jaw's is `theta[0]`); `groups` the rigid groups they rotate.
    pub fn correct(
        &mut self,
        body: &super::mesh::Body,
        q: &[f64],
        groups: &[RigidGroup],
        theta: &[f64],
        y: &mut [f64],
    ) {
        let rot = Matrix2::new(
            theta[0].cos(),
            -theta[0].sin(),
            theta[0].sin(),
            theta[0].cos(),
        );
        let g = Vector2::from(self.normal(body, q));
        let gr = rot * Vector2::from(self.g0);
        let d = (g * g.transpose() - gr * gr.transpose()) * self.stiffness;
        let s = rot * self.s0 * rot.transpose();
        let ey = Vector2::new(y[3 * self.node], y[3 * self.node + 1]);
        // c = (I + D S)^-1 D E^T y; a (nearly) singular corrected matrix keeps the
        // uncorrected solve.
        let Some(cv) = (Matrix2::identity() + d * s)
            .try_inverse()
            .map(|m| m * d * ey)
        else {
            return;
        };
        // y -= T Z0 R^T c.
        let cr = rot.transpose() * cv;
        let v = &mut self.scratch;
        for ((vi, a), b) in v.iter_mut().zip(&self.z0[0]).zip(&self.z0[1]) {
            *vi = a * cr[0] + b * cr[1];
        }
        for (group, &t) in groups.iter().zip(theta) {
            group.rotate(v, t);
        }
        for (yi, vi) in y.iter_mut().zip(v.iter()) {
            *yi -= vi;
        }
    }
}
