//! Numerics of the inverse solver checked against slow references: the implicit-
//! differentiation Jacobian against finite differences of the full static solve, and the
//! clarabel QP step against projected gradient descent.

// Index loops over parallel arrays read closer to the formulas.
#![allow(clippy::needless_range_loop)]

use vtinv::codebook::{ModelForward, N_FORMANTS};
use vtinv::inverse::linearise::{
    formant_jacobian_by_resolve, Linearisation, LinearisationWorkspace,
};
use vtinv::inverse::qp::{
    objective, solve_step, solve_step_reference, Anchor, JawLimit, QpStatus, StepProblem,
};

/// Jacobian columns agree with finite differences (same step) within this fraction of the
/// column's largest entry plus an absolute floor (Hz per activation unit). What differs is
/// the linearised shape (implicit differentiation) against the re-solved one: second-order
/// shape terms, and the jaw/teeth nonlinearities.
const JACOBIAN_REL_TOL: f64 = 0.06;
const JACOBIAN_ABS_TOL_HZ: f64 = 5.0;
/// The linearised shape after a 0.02 step of the first muscle misses the re-solved one by at
/// most this fraction of the move (measured 0.027 / 0.044 / 0.158 for the three cases) plus
/// an absolute floor (cm; measured misses 1.4e-4 to 1.2e-2 cm).
const SHAPE_PREDICTION_REL_TOL: f64 = 0.2;
const SHAPE_PREDICTION_ABS_TOL_CM: f64 = 1e-4;

fn map_of(fw: &ModelForward, pairs: &[(&str, f64)]) -> Vec<f64> {
    let names = fw.model.muscle_names();
    let mut m = fw.model.rest_map();
    for (n, v) in pairs {
        m[names.iter().position(|x| x == n).unwrap()] = *v;
    }
    m
}

#[test]
fn implicit_jacobian_matches_finite_differences_of_the_static_solve() {
    let fw = ModelForward::default_male().unwrap();
    let names = fw.model.muscle_names();
    let muscles: Vec<usize> = ["GGp", "HG", "SG", "GGa", "SL", "DIG", "TEa", "OO", "GGm"]
        .iter()
        .map(|n| names.iter().position(|x| x == n).unwrap())
        .collect();
    let mut ws = LinearisationWorkspace::new(&fw);
    let cases: [&[(&str, f64)]; 3] = [
        &[("GGp", 0.6), ("OO", 0.3), ("DIG", 0.2)],
        &[("HG", 0.5), ("DIG", 0.4), ("GGa", 0.2)],
        &[("SG", 0.5), ("OO", 0.7), ("TEa", 0.2)],
    ];
    let mut worst: f64 = 0.0;
    let mut worst_miss: f64 = 0.0;
    for pairs in cases {
        let map = map_of(&fw, pairs);
        let (d, x) = fw.evaluate_from(&map, None);
        assert!(d.flags.is_valid(), "{pairs:?}: base equilibrium invalid");
        let x = x.unwrap();
        for h in [0.005] {
            let lin =
                Linearisation::compute_with_step(&fw, &mut ws, &x, &map, &muscles, h).unwrap();
            let fd = formant_jacobian_by_resolve(&fw, &x, &map, &muscles, h).unwrap();
            for (k, &j) in muscles.iter().enumerate() {
                let scale = fd[k].iter().fold(0.0f64, |m, v| m.max(v.abs()));
                for f in 0..N_FORMANTS {
                    let err = (lin.d_formants[k][f] - fd[k][f]).abs();
                    let tol = JACOBIAN_REL_TOL * scale + JACOBIAN_ABS_TOL_HZ;
                    worst = worst.max(err / tol);
                    assert!(
                        err <= tol,
                        "{pairs:?} h {h}: d F{}/d {}: implicit {:.1}, finite differences {:.1} Hz",
                        f + 1,
                        names[j],
                        lin.d_formants[k][f],
                        fd[k][f]
                    );
                }
            }
        }
        let lin = Linearisation::compute(&fw, &mut ws, &x, &map, &muscles).unwrap();
        // The shape prediction is first order: a small step lands near the re-solved shape.
        let delta: Vec<f64> = muscles
            .iter()
            .map(|_| 0.0)
            .enumerate()
            .map(|(i, _)| if i == 0 { 0.02 } else { 0.0 })
            .collect();
        let mut m2 = map.clone();
        m2[muscles[0]] += 0.02;
        let guess = lin.predict_positions(&x, &delta);
        let (_, x2) = fw.evaluate_from(&m2, Some(&x));
        let x2 = x2.unwrap();
        let moved = x
            .iter()
            .zip(&x2)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0f64, f64::max);
        let miss = guess
            .iter()
            .zip(&x2)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0f64, f64::max);
        println!(
            "{pairs:?}: shape prediction misses by {miss:.2e} cm for a move of {moved:.2e} cm"
        );
        worst_miss = worst_miss.max(miss / moved);
        assert!(
            miss < SHAPE_PREDICTION_REL_TOL * moved + SHAPE_PREDICTION_ABS_TOL_CM,
            "{pairs:?}: predicted shape misses by {miss:.2e} cm for a move of {moved:.2e} cm"
        );
    }
    println!(
        "worst Jacobian error / tolerance: {worst:.2}; worst shape miss / move {worst_miss:.3}"
    );
}

/// dF/da of the small QP problems below (Hz per activation unit, one row per muscle).
const STEP_JACOBIAN: [[f64; 4]; 4] = [
    [300.0, -400.0, -100.0, 50.0],
    [-20.0, 350.0, 200.0, -30.0],
    [150.0, -150.0, -500.0, 100.0],
    [5.0, 10.0, 40.0, 20.0],
];

/// The clarabel step's objective against the projected-gradient reference's, both ways:
/// relative (measured at most 1.1e-7, clarabel the higher: interior-point accuracy) ...
const QP_OBJECTIVE_REL_TOL: f64 = 5e-7;
/// ... plus an absolute floor for an optimum near zero (measured differences at most 2.2e-9).
const QP_OBJECTIVE_ABS_TOL: f64 = 1e-9;
/// The reference's natural residual max_j |d - P(d - grad)| at its end (P the projection on
/// the step's box): it has converged, so the comparison above is against an optimum.
/// Measured at most 2.0e-9 (0 where every component ends on a bound).
const REFERENCE_RESIDUAL_TOL: f64 = 1e-8;
/// Central-difference step of the residual's gradient (activation units).
const GRADIENT_STEP: f64 = 1e-6;
/// `QpStep::predicted` is the objective at the step, the same sum: round-off only.
const PREDICTED_REL_TOL: f64 = 1e-9;
const PREDICTED_ABS_TOL: f64 = 1e-12;
/// The step's bounds and trust region hold to round-off (activation units).
const BOX_TOL: f64 = 1e-12;

#[test]
fn clarabel_step_matches_projected_gradient_reference() {
    // A small problem with active bounds, the trust region and both regularisers, without
    // and with the shape anchor.
    let jac = STEP_JACOBIAN;
    let current = [0.3, 0.0, 0.5, 0.95];
    let previous = [0.25, 0.05, 0.5, 0.9];
    let lower = [0.0; 4];
    let upper = [1.0, 0.0, 0.8, 1.0];
    let anchor_jac = [
        [4.0, -1.0, 3.0, 0.5, 2.0, 0.0, 1.0, -0.5],
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [-2.0, 3.0, -1.0, 2.5, 0.5, 1.5, -3.0, 1.0],
        [1.0, 1.0, 2.0, -2.0, 0.0, 4.0, 0.5, 0.5],
    ];
    let anchors = [
        None,
        Some(Anchor {
            offset_mm: [1.5, -0.5, 2.0, 0.0, -1.0, 0.5, 0.3, -2.0],
            jacobian: &anchor_jac,
            weight: 1e-3,
        }),
    ];
    for (radius, anchor) in [0.05, 0.3]
        .into_iter()
        .flat_map(|r| anchors.iter().map(move |a| (r, a.clone())))
    {
        let p = StepProblem {
            current: &current,
            previous: Some(&previous),
            lower: &lower,
            upper: &upper,
            model_hz: [500.0, 1500.0, 2500.0, 3500.0],
            measured_hz: [Some(600.0), Some(1300.0), Some(2400.0), None],
            jacobian: &jac,
            weights: [1.0, 1.0, 0.5, 0.25],
            lambda_previous: 2e-3,
            lambda_effort: 1e-4,
            radius,
            anchor,
            jaw_limit: None,
        };
        let step = solve_step(&p).unwrap();
        assert_eq!(step.status, QpStatus::Solved);
        let reference = solve_step_reference(&p, 20000);
        let value = |d: &[f64]| {
            let mut lin = p.model_hz;
            for (row, &x) in jac.iter().zip(d) {
                for k in 0..4 {
                    lin[k] += row[k] * x;
                }
            }
            let a: Vec<f64> = current.iter().zip(d).map(|(x, y)| x + y).collect();
            objective(&p, &lin, &a)
        };
        // Zero exactly at a box-constrained minimum. The objective is quadratic: central
        // differences give its gradient to round-off.
        let residual = {
            let mut r: f64 = 0.0;
            for j in 0..4 {
                let (lo, hi) = (
                    (lower[j] - current[j]).max(-radius).min(0.0),
                    (upper[j] - current[j]).min(radius).max(0.0),
                );
                let (mut dp, mut dm) = (reference.clone(), reference.clone());
                dp[j] += GRADIENT_STEP;
                dm[j] -= GRADIENT_STEP;
                let g = (value(&dp) - value(&dm)) / (2.0 * GRADIENT_STEP);
                r = r.max((reference[j] - (reference[j] - g).clamp(lo, hi)).abs());
            }
            r
        };
        let (vq, vr) = (value(&step.delta), value(&reference));
        println!(
            "radius {radius}, anchor {}: clarabel {vq:.8e}, reference {vr:.8e} (relative {:.1e}), \
             reference residual {residual:.1e}",
            p.anchor.is_some(),
            (vq - vr).abs() / vr
        );
        assert!(
            residual <= REFERENCE_RESIDUAL_TOL,
            "radius {radius}: the reference did not converge (projected-gradient residual {residual:.2e})"
        );
        assert!(
            (vq - vr).abs() <= QP_OBJECTIVE_REL_TOL * vr + QP_OBJECTIVE_ABS_TOL,
            "radius {radius}: clarabel objective {vq:.8e} vs the reference {vr:.8e}"
        );
        assert!(
            (step.predicted - vq).abs() <= PREDICTED_ABS_TOL + PREDICTED_REL_TOL * vq,
            "predicted {} vs objective {vq}",
            step.predicted
        );
        for (j, d) in step.delta.iter().enumerate() {
            assert!(d.abs() <= radius + BOX_TOL, "trust region");
            let a = current[j] + d;
            assert!(a >= lower[j] - BOX_TOL && a <= upper[j] + BOX_TOL, "bounds");
        }
        // The locked muscle (upper 0) stays at 0.
        assert_eq!(current[1] + step.delta[1], 0.0);
    }
}

#[test]
fn the_tooth_row_keeps_the_linearised_incisor_below_the_teeth() {
    let jac = STEP_JACOBIAN;
    let current = [0.3, 0.2, 0.5, 0.6];
    let lower = [0.0; 4];
    let upper = [1.0; 4];
    // Incisor rise per activation unit (cm): muscles 0 and 2 close the jaw, 3 opens it.
    let rise = [0.4, 0.05, 0.3, -0.2];
    let base = StepProblem {
        current: &current,
        previous: None,
        lower: &lower,
        upper: &upper,
        model_hz: [500.0, 1500.0, 2500.0, 3500.0],
        measured_hz: [Some(600.0), Some(1300.0), Some(2400.0), None],
        jacobian: &jac,
        weights: [1.0, 1.0, 0.5, 0.25],
        lambda_previous: 0.0,
        lambda_effort: 1e-4,
        radius: 0.3,
        anchor: None,
        jaw_limit: None,
    };
    let dot = |d: &[f64]| -> f64 { d.iter().zip(&rise).map(|(a, b)| a * b).sum() };
    let free = solve_step(&base).unwrap();
    // Premise: without the row the step lifts the incisor by more than the headroom.
    let headroom = 0.02;
    assert!(
        dot(&free.delta) > 2.0 * headroom,
        "premise: rise {}",
        dot(&free.delta)
    );
    for (h, allowed) in [(headroom, headroom), (-0.05, 0.0)] {
        let limited = solve_step(&StepProblem {
            jaw_limit: Some(JawLimit {
                headroom_cm: h,
                rise_cm: &rise,
            }),
            ..base.clone()
        })
        .unwrap();
        assert_eq!(limited.status, QpStatus::Solved);
        assert!(
            dot(&limited.delta) <= allowed + 1e-7,
            "headroom {h}: the step lifts the incisor by {}",
            dot(&limited.delta)
        );
        // The free step violates the row, so the optimum lies on it (not merely inside:
        // a solver that returned no step at all would not pass).
        assert!(
            (dot(&limited.delta) - allowed).abs() < 1e-6,
            "headroom {h}: the row is not active ({} vs {allowed})",
            dot(&limited.delta)
        );
        assert!(limited.predicted < solve_step_value_at_zero(&base) - 1e-9);
    }
}

/// Objective of a step problem at d = 0 (no step).
fn solve_step_value_at_zero(p: &StepProblem<'_>) -> f64 {
    objective(p, &p.model_hz, p.current)
}
