//! Regression (session 8): a fibre segment pulled to zero length stalled the static solver.
//!
//! A fibre's length was the sum of its segments' plain lengths |d|, which has a cone at
//! |d| = 0. Under strong IL the last segment of IL (tongue nodes [1, 3] -> [0, 5] of the
//! para planes) collapses: the two anchors meet, the segment's pull flips direction as they
//! pass each other, the energy has a kink there and Newton cycled around it until the solve
//! was given up as `Stalled`. This made 595 of the default codebook's 10 000 entries
//! non-convergent and wasted 77 of the 458 warm static solves of the inversion of
//! arctic_a0007. The segments are now `sqrt(|d|^2 + delta^2)` long
//! (`model::params::fibre_segment_length`).

mod common;

use vtinv::model::mesh::tongue_node;
use vtinv::model::params::{fibre_segment_length, FIBRE_SEGMENT_SMOOTHING};
use vtinv::model::{static_equilibrium, Model, StaticSettings, StaticSolution, StaticStatus, V3};

/// Relative + absolute tolerance of the finite-difference checks of the segment length.
const FD_REL_TOL: f64 = 1e-6;
const FD_ABS_TOL: f64 = 1e-9;
/// The assembled Hessian against differences of the gradient: relative (measured 3.5e-9,
/// session 10) plus a floor in units of 1/len (the Hessian's scale; measured error x len
/// 1.25e-9, the truncation h^2 / 2 len^3 at len = delta). Both were 1e-4 until session 10.
const HESSIAN_FD_REL_TOL: f64 = 1e-8;
const HESSIAN_FD_ABS_TOL_CM: f64 = 5e-9;

/// Entry 10 of the seed-1 default codebook of session 7 (built by the kinked model), whose
/// static solve from rest stalled: IL 0.96 with GGm, HG, SL, MH and LPi.
const STALLED_MAP: [f64; 22] = [
    0.0,
    0.62847900390625,
    0.0,
    0.916096031665802,
    0.03511767461895943,
    0.40039700269699097,
    0.9645412564277649,
    0.3677273988723755,
    0.12819978594779968,
    0.2575783133506775,
    0.8798800110816956,
    0.0,
    0.9543355703353882,
    0.4052577614784241,
    0.18610921502113342,
    0.18723870813846588,
    0.0,
    0.0,
    0.0,
    0.0,
    0.0,
    0.2187613993883133,
];

/// The two anchors of IL's last segment in para plane 2: ray 1 ring 3 and ray 0 ring 5.
const COLLAPSING: [(usize, usize, usize); 2] = [(2, 1, 3), (2, 0, 5)];

/// Length of IL's last segment in para plane 2 (its anchors are these two nodes).
fn il_last_segment_cm(x: &[V3]) -> f64 {
    let [a, b] = COLLAPSING.map(|(p, r, g)| tongue_node(p, r, g));
    (x[b] - x[a]).norm()
}

#[test]
fn smoothed_segment_length_has_the_gradient_and_hessian_the_forces_use() {
    let h = 1e-6;
    let cases = [
        V3::zeros(),
        V3::new(1e-9, 0.0, 0.0),
        V3::new(0.003, -0.004, 0.001),
        V3::new(0.02, 0.01, 0.0),
        V3::new(-0.4, 0.3, 0.05),
    ];
    for d in cases {
        let (len, g) = fibre_segment_length(&d);
        assert!(
            len >= FIBRE_SEGMENT_SMOOTHING,
            "length {len} below the smoothing"
        );
        assert!(
            g.norm() < 1.0,
            "gradient longer than a unit vector at {d:?}"
        );
        // Hessian the force code assembles: (I - g g^T) / len.
        let hess = (nalgebra::Matrix3::identity() - g * g.transpose()) / len;
        for k in 0..3 {
            let mut e = V3::zeros();
            e[k] = h;
            let (lp, gp) = fibre_segment_length(&(d + e));
            let (lm, gm) = fibre_segment_length(&(d - e));
            let fd_g = (lp - lm) / (2.0 * h);
            assert!(
                (fd_g - g[k]).abs() <= FD_REL_TOL * g[k].abs() + FD_ABS_TOL,
                "d/dd{k} at {d:?}: finite difference {fd_g}, gradient {}",
                g[k]
            );
            let fd_h = (gp - gm) / (2.0 * h);
            for r in 0..3 {
                let tol = HESSIAN_FD_REL_TOL * hess[(r, k)].abs() + HESSIAN_FD_ABS_TOL_CM / len;
                assert!(
                    (fd_h[r] - hess[(r, k)]).abs() <= tol,
                    "Hessian ({r},{k}) at {d:?}: finite difference {}, assembled {}",
                    fd_h[r],
                    hess[(r, k)]
                );
            }
        }
    }
    // The plain length is recovered away from collapse: delta^2 / 2l to second order.
    let d = V3::new(0.5, 0.0, 0.0);
    let (len, _) = fibre_segment_length(&d);
    let expected = FIBRE_SEGMENT_SMOOTHING.powi(2) / (2.0 * 0.5);
    assert!((len - 0.5 - expected).abs() < 1e-6, "{len}");
}

/// The default model and the static solve of [`STALLED_MAP`] from rest.
fn stalled_map_equilibrium() -> (Model, StaticSolution) {
    let model = Model::default_male();
    let sol = static_equilibrium(
        &model,
        &STALLED_MAP.to_vec(),
        None,
        &StaticSettings::default(),
    )
    .expect("a valid MAP");
    (model, sol)
}

#[test]
fn strong_il_that_collapses_its_last_segment_reaches_equilibrium() {
    let (model, sol) = stalled_map_equilibrium();
    assert_eq!(
        sol.status,
        StaticStatus::Converged,
        "static solve ended {:?} after {} iterations (scaled residual {:.2e} cm)",
        sol.status,
        sol.iterations,
        sol.scaled_residual_cm
    );
    // The premise: this is the collapse (the segment is 3-4 mm long at rest).
    let rest = il_last_segment_cm(&model.body.rest);
    let end = il_last_segment_cm(&sol.positions);
    assert!(rest > 0.2, "IL's last segment is {rest} cm at rest");
    assert!(
        end < 0.05,
        "IL's last segment ends {end} cm long: not the collapse this test is about"
    );
}

#[test]
fn energy_is_smooth_where_a_segment_has_collapsed() {
    // Put the first anchor exactly on the second and step it through: the one-sided
    // slopes of the energy agree (a cone would differ by twice the tension, about 1e5
    // dyne here).
    let (model, sol) = stalled_map_equilibrium();
    let mut x = sol.positions.clone();
    let a = tongue_node(COLLAPSING[0].0, COLLAPSING[0].1, COLLAPSING[0].2);
    let b = tongue_node(COLLAPSING[1].0, COLLAPSING[1].1, COLLAPSING[1].2);
    let dir = (x[b] - x[a]).normalize();
    x[a] = x[b];
    assert!(il_last_segment_cm(&x) < 1e-12);
    let energy = |s: f64| {
        let mut y = x.clone();
        y[a] += dir * s;
        model.system.energy(&model.body, &y, &STALLED_MAP)
    };
    let h = 1e-5;
    let e0 = energy(0.0);
    let right = (energy(h) - e0) / h;
    let left = (e0 - energy(-h)) / h;
    // Smooth: the slopes differ by h times the curvature there, T / delta plus the tissue's
    // (1.3e7 dyne/cm measured); a cone would make them differ by ~1e5 whatever h.
    let allowed = h * 3e7;
    assert!(
        (right - left).abs() < allowed,
        "energy slopes through the collapsed segment: left {left:.4e}, right {right:.4e} erg/cm"
    );
}

#[test]
fn assembled_forces_and_tangent_are_exact_at_a_collapsed_segment() {
    // The system's own force and tangent (not the helper) at the equilibrium of the stalled
    // MAP, where IL's last segment is shorter than the smoothing: force = -grad(energy) and
    // tangent = d(force), by central differences along a direction that moves the
    // segment's two anchors towards and past each other.
    const FORCE_REL_TOL: f64 = 1e-5;
    /// At the equilibrium -f.d is only 4.3e-4, so the floor decides: the round-off of the
    /// five-point energy difference, 1.5 E eps / h = 1.8e-6 at E = 5.4e5 erg, h = 1e-4, and
    /// its truncation (measured 6.3e-6 and 6.5e-6 with the two triangular solves, session
    /// 20; the three-point difference at h = 1e-6 had 8.0e-5 and 4.9e-4, against a floor of
    /// 3e-4; was 1e-3 before session 10).
    const FORCE_ABS_TOL: f64 = 3e-5;
    /// Measured 6.4e-7 (session 10), 6.5e-7 at H (session 20; was 1e-4).
    const TANGENT_REL_TOL: f64 = 2e-6;
    /// Difference step (cm along `d`).
    const H: f64 = 1e-4;
    let (model, sol) = stalled_map_equilibrium();
    let sys = &model.system;
    let nr = sys.pattern.n;
    let mut q0 = vec![0.0; nr];
    sys.dofs.restrict(&sol.positions, &mut q0);
    let [a, b] = COLLAPSING.map(|(p, r, g)| tongue_node(p, r, g));
    let mut d: Vec<f64> = common::fd_direction(&model)
        .into_iter()
        .map(|v| 1e-2 * v)
        .collect();
    let towards = (sol.positions[b] - sol.positions[a]).normalize();
    let ra = 3 * sys.dofs.target[a].reduced;
    for c in 0..3 {
        d[ra + c] = towards[c];
    }
    let (de, fd, rel) = common::static_fd_check(&model, &STALLED_MAP, &q0, &d, H);
    println!(
        "energy slope {de:.3e} vs -f.d {fd:.3e} (difference {:.1e}); tangent relative error {rel:.1e}",
        (de - fd).abs()
    );
    common::assert_fd_check((de, fd, rel), FORCE_REL_TOL, FORCE_ABS_TOL, TANGENT_REL_TOL);
}
