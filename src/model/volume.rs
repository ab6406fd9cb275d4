//! Volume of a hexahedral mesh and its gradient (paper Sec. II.C).
//!
//! Four vertices of a mesh face are usually not coplanar, so a hexahedron's volume has no
//! unique definition; the paper averages the two (and only two) distinct decompositions into
//! five tetrahedra. Vertex order: 0..3 the first face counter-clockwise, 4..7 the opposite face
//! in the same order (vertex k + 4 above vertex k).

use nalgebra::Vector3;

type V3 = Vector3<f64>;

/// The two five-tetrahedron decompositions (each tetrahedron positively oriented for a
/// right-handed unit cube).
pub const DECOMPOSITIONS: [[[usize; 4]; 5]; 2] = [
    [
        [0, 1, 3, 4],
        [1, 2, 3, 6],
        [1, 4, 5, 6],
        [3, 4, 6, 7],
        [1, 3, 4, 6],
    ],
    [
        [0, 1, 2, 5],
        [0, 2, 3, 7],
        [0, 4, 5, 7],
        [2, 5, 6, 7],
        [0, 2, 7, 5],
    ],
];

fn tet_volume(a: &V3, b: &V3, c: &V3, d: &V3) -> f64 {
    (b - a).dot(&(c - a).cross(&(d - a))) / 6.0
}

/// Signed volume (average of both decompositions).
pub fn hex_volume(x: &[V3; 8]) -> f64 {
    let mut v = 0.0;
    for dec in &DECOMPOSITIONS {
        for t in dec {
            v += tet_volume(&x[t[0]], &x[t[1]], &x[t[2]], &x[t[3]]);
        }
    }
    0.5 * v
}

/// Signed volume and its gradient with respect to the 8 vertex positions.
pub fn hex_volume_gradient(x: &[V3; 8], grad: &mut [V3; 8]) -> f64 {
    for g in grad.iter_mut() {
        *g = V3::zeros();
    }
    let mut v = 0.0;
    for dec in &DECOMPOSITIONS {
        for t in dec {
            let (a, b, c, d) = (&x[t[0]], &x[t[1]], &x[t[2]], &x[t[3]]);
            let (ab, ac, ad) = (b - a, c - a, d - a);
            // d/db of ab.(ac x ad) = ac x ad, and cyclically; d/da = -(sum of the others).
            // 1/12 = 1/6 (tetrahedron) x 1/2 (mean of the two decompositions).
            let cross_b = ac.cross(&ad);
            v += ab.dot(&cross_b) / 12.0;
            let gb = cross_b / 12.0;
            let gc = ad.cross(&ab) / 12.0;
            let gd = ab.cross(&ac) / 12.0;
            grad[t[1]] += gb;
            grad[t[2]] += gc;
            grad[t[3]] += gd;
            grad[t[0]] -= gb + gc + gd;
        }
    }
    v
}

fn skew(v: &V3) -> nalgebra::Matrix3<f64> {
    nalgebra::Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Hessian of the (signed, averaged) hexahedron volume: `hess[8 * p + q]` is the 3x3 block
/// d2V / dx_p dx_q. A tetrahedron's volume is trilinear in its edge vectors
/// e_i = x_i - x_0, so d2V/de_i de_j is a skew matrix of the third edge; the blocks of the
/// apex x_0 follow from e_i's weights (-1 on x_0). Checked against
/// [`hex_volume_hessian_reference`] and finite differences of the gradient.
pub fn hex_volume_hessian(x: &[V3; 8], hess: &mut [nalgebra::Matrix3<f64>; 64]) {
    for h in hess.iter_mut() {
        *h = nalgebra::Matrix3::zeros();
    }
    // 1/6 of a tetrahedron, 1/2 of the average of two decompositions.
    let s = 1.0 / 12.0;
    for dec in &DECOMPOSITIONS {
        for t in dec {
            let a = &x[t[0]];
            let (e1, e2, e3) = (x[t[1]] - a, x[t[2]] - a, x[t[3]] - a);
            let h12 = -skew(&e3) * s;
            let h13 = skew(&e2) * s;
            let h23 = -skew(&e1) * s;
            let (h21, h31, h32) = (h12.transpose(), h13.transpose(), h23.transpose());
            // Row sums give the blocks coupling an edge end with the apex.
            let h10 = -(h12 + h13);
            let h20 = -(h21 + h23);
            let h30 = -(h31 + h32);
            let h00 = -(h10 + h20 + h30);
            let [p0, p1, p2, p3] = t.map(|v| 8 * v);
            let [q0, q1, q2, q3] = *t;
            hess[p1 + q2] += h12;
            hess[p1 + q3] += h13;
            hess[p2 + q3] += h23;
            hess[p2 + q1] += h21;
            hess[p3 + q1] += h31;
            hess[p3 + q2] += h32;
            hess[p1 + q0] += h10;
            hess[p2 + q0] += h20;
            hess[p3 + q0] += h30;
            hess[p0 + q1] += h10.transpose();
            hess[p0 + q2] += h20.transpose();
            hess[p0 + q3] += h30.transpose();
            hess[p0 + q0] += h00;
        }
    }
}

/// Reference for [`hex_volume_hessian`], term by term over the edge derivatives. Hessian of the (signed, averaged) hexahedron volume: `hess[8 * p + q]` is the 3x3 block
/// d2V / dx_p dx_q. A tetrahedron's volume is trilinear in its edge vectors, so its Hessian
/// blocks are skew matrices of the third edge.
pub fn hex_volume_hessian_reference(x: &[V3; 8], hess: &mut [nalgebra::Matrix3<f64>; 64]) {
    for h in hess.iter_mut() {
        *h = nalgebra::Matrix3::zeros();
    }
    // Edge e_i = x_{t[i+1]} - x_{t[0]}: vertex weights of each edge.
    let e_weights = |i: usize, local: usize| -> f64 {
        if local == 0 {
            -1.0
        } else if local == i + 1 {
            1.0
        } else {
            0.0
        }
    };
    for dec in &DECOMPOSITIONS {
        for t in dec {
            let (a, b, c, d) = (&x[t[0]], &x[t[1]], &x[t[2]], &x[t[3]]);
            let (e1, e2, e3) = (b - a, c - a, d - a);
            // d2(e1 . e2 x e3) / de_i de_j, scaled by 1/6 (tet) and 1/2 (average).
            let s = 1.0 / 12.0;
            let h12 = -skew(&e3) * s;
            let h13 = skew(&e2) * s;
            let h23 = -skew(&e1) * s;
            let he = |i: usize, j: usize| -> nalgebra::Matrix3<f64> {
                match (i, j) {
                    (0, 1) => h12,
                    (1, 0) => h12.transpose(),
                    (0, 2) => h13,
                    (2, 0) => h13.transpose(),
                    (1, 2) => h23,
                    (2, 1) => h23.transpose(),
                    _ => nalgebra::Matrix3::zeros(),
                }
            };
            for lp in 0..4 {
                for lq in 0..4 {
                    let mut block = nalgebra::Matrix3::zeros();
                    for i in 0..3 {
                        let wp = e_weights(i, lp);
                        if wp == 0.0 {
                            continue;
                        }
                        for j in 0..3 {
                            let wq = e_weights(j, lq);
                            if wq != 0.0 && i != j {
                                block += he(i, j) * (wp * wq);
                            }
                        }
                    }
                    hess[8 * t[lp] + t[lq]] += block;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube(scale: V3) -> [V3; 8] {
        let c = [
            (0., 0., 0.),
            (1., 0., 0.),
            (1., 1., 0.),
            (0., 1., 0.),
            (0., 0., 1.),
            (1., 0., 1.),
            (1., 1., 1.),
            (0., 1., 1.),
        ];
        c.map(|(a, b, z)| V3::new(a * scale.x, b * scale.y, z * scale.z))
    }

    #[test]
    fn box_volume_is_exact_for_both_decompositions() {
        let x = cube(V3::new(2.0, 0.5, 3.0));
        for dec in &DECOMPOSITIONS {
            let v: f64 = dec
                .iter()
                .map(|t| tet_volume(&x[t[0]], &x[t[1]], &x[t[2]], &x[t[3]]))
                .sum();
            assert!((v - 3.0).abs() < 1e-12, "{v}");
        }
        assert!((hex_volume(&x) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn hessian_matches_finite_differences_of_the_gradient() {
        let mut x = cube(V3::new(1.0, 1.2, 0.8));
        x[2] += V3::new(0.2, -0.1, 0.15);
        x[7] += V3::new(-0.1, 0.2, 0.1);
        let mut hess = [nalgebra::Matrix3::zeros(); 64];
        hex_volume_hessian(&x, &mut hess);
        let mut reference = [nalgebra::Matrix3::zeros(); 64];
        hex_volume_hessian_reference(&x, &mut reference);
        for (a, b) in hess.iter().zip(&reference) {
            assert!((a - b).abs().max() < 1e-14, "fast vs reference Hessian");
        }
        let h = 1e-6;
        for q in 0..8 {
            for dq in 0..3 {
                let (mut xp, mut xm) = (x, x);
                xp[q][dq] += h;
                xm[q][dq] -= h;
                let (mut gp, mut gm) = ([V3::zeros(); 8], [V3::zeros(); 8]);
                hex_volume_gradient(&xp, &mut gp);
                hex_volume_gradient(&xm, &mut gm);
                for p in 0..8 {
                    for dp in 0..3 {
                        let fd = (gp[p][dp] - gm[p][dp]) / (2.0 * h);
                        assert!(
                            (fd - hess[8 * p + q][(dp, dq)]).abs() < 1e-6,
                            "block ({p},{q}) entry ({dp},{dq})"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn gradient_matches_finite_differences() {
        const REL_TOL: f64 = 1e-6;
        const ABS_TOL: f64 = 1e-9;
        let mut x = cube(V3::new(1.0, 1.2, 0.8));
        // A warped hexahedron: non-planar faces.
        x[2] += V3::new(0.2, -0.1, 0.15);
        x[7] += V3::new(-0.1, 0.2, 0.1);
        let mut g = [V3::zeros(); 8];
        hex_volume_gradient(&x, &mut g);
        let h = 1e-6;
        for k in 0..8 {
            for d in 0..3 {
                let mut xp = x;
                xp[k][d] += h;
                let mut xm = x;
                xm[k][d] -= h;
                let fd = (hex_volume(&xp) - hex_volume(&xm)) / (2.0 * h);
                assert!(
                    (fd - g[k][d]).abs() <= ABS_TOL + REL_TOL * fd.abs(),
                    "vertex {k} dim {d}: {fd} vs {}",
                    g[k][d]
                );
            }
        }
    }
}
