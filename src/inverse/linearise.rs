//! Sensitivity of the formants to the muscle activations at a static equilibrium.
//!
//! The shape's sensitivity `dx/da_j` comes from implicit differentiation of the equilibrium
//! (one sparse Cholesky of the static tangent and one back-substitution per muscle;
//! [`crate::model::sensitivity`]), with no re-solve of the equilibrium. The formants'
//! sensitivity then follows by central differences of the cheap area-function → formant map
//! along `dx/da_j` (the OO activation also drives the lip tube directly, and that enters the
//! same difference). The formants of both sides are followed from the equilibrium's by a few
//! Muller steps ([`crate::acoustics::FormantSolver::formants_near`]) instead of the full grid
//! search: on a 1.2 s excerpt of arctic_a0007 that saved 28 % of the linearisation's
//! instructions (callgrind), and the difference is of a smooth map (the grid search's
//! starting triple jumps when a peak crosses a grid point).
//!
//! [`formant_jacobian_by_resolve`] is the slow reference: central differences of the whole
//! static solve. Tests compare the two.

use crate::acoustics::{area_function_of, AreaFunction};
use crate::codebook::{ModelForward, N_FORMANTS};
use crate::model::sensitivity::{EquilibriumSensitivity, SensitivityWorkspace};
use crate::model::V3;

use super::InverseError;

/// Step of the central differences along the shape sensitivity (activation units).
pub const SHAPE_STEP: f64 = 0.02;

/// Reusable buffers of [`Linearisation::compute`] for one model (one per thread).
pub struct LinearisationWorkspace {
    sensitivity: SensitivityWorkspace,
}

impl LinearisationWorkspace {
    /// Buffers sized for `forward`'s model.
    pub fn new(forward: &ModelForward) -> Self {
        LinearisationWorkspace {
            sensitivity: SensitivityWorkspace::new(&forward.model),
        }
    }
}

/// The first-order model of the formants around one equilibrium.
#[derive(Debug, Clone)]
pub struct Linearisation {
    /// F1-F4 at the equilibrium (Hz).
    pub formants: [f64; N_FORMANTS],
    /// Muscles the columns refer to (indices into the MAP).
    pub muscles: Vec<usize>,
    /// dF_k / da_j (Hz per activation unit), one row per muscle of `muscles`.
    pub d_formants: Vec<[f64; N_FORMANTS]>,
    /// dx / da_j (cm per activation unit), full node field per muscle: predicts the next
    /// equilibrium, a warm start for the static solver.
    pub d_positions: Vec<Vec<V3>>,
}

fn area_at(forward: &ModelForward, x: &[V3], map: &[f64]) -> Result<AreaFunction, InverseError> {
    let shape = forward.grid().area_function(&forward.model, x, map)?;
    if shape.closure {
        return Err(InverseError::Linearisation("the tract is closed".into()));
    }
    Ok(area_function_of(&shape)?)
}

fn formants_of(
    forward: &ModelForward,
    af: &AreaFunction,
) -> Result<[f64; N_FORMANTS], InverseError> {
    forward
        .formants_of(af)
        .map(|(f, _)| f)
        .ok_or_else(|| InverseError::Linearisation("fewer than four formants".into()))
}

/// The formants of the two sides of a central difference around a tract with formants
/// `base`: both followed from `base` ([`ModelForward::formants_near_of`], a fraction of the
/// full search's cost and a smooth function of the shape), or, if that fails on either side,
/// both by the full search. Never one of each: the two searches differ by up to a fraction of
/// a hertz (wide resonances), which must not enter a difference.
fn formants_pair(
    forward: &ModelForward,
    sides: [&AreaFunction; 2],
    base: &[f64; N_FORMANTS],
) -> Result<[[f64; N_FORMANTS]; 2], InverseError> {
    let near = |af: &AreaFunction| forward.formants_near_of(af, base).map(|(f, _)| f);
    if let (Some(plus), Some(minus)) = (near(sides[0]), near(sides[1])) {
        return Ok([plus, minus]);
    }
    Ok([
        formants_of(forward, sides[0])?,
        formants_of(forward, sides[1])?,
    ])
}

impl Linearisation {
    /// Linearise at equilibrium `x` of `map` for the muscles `muscles` (formant differences
    /// over [`SHAPE_STEP`]).
    pub fn compute(
        forward: &ModelForward,
        ws: &mut LinearisationWorkspace,
        x: &[V3],
        map: &[f64],
        muscles: &[usize],
    ) -> Result<Linearisation, InverseError> {
        Self::compute_with_step(forward, ws, x, map, muscles, SHAPE_STEP)
    }

    /// [`Linearisation::compute`] with the formant differences taken over `step` activation
    /// units along the shape sensitivity. The area-function map has small kinks (grid lines
    /// crossing contours), so a step of a few hundredths gives the slope that matters for a
    /// Gauss-Newton step better than an infinitesimal one.
    pub fn compute_with_step(
        forward: &ModelForward,
        ws: &mut LinearisationWorkspace,
        x: &[V3],
        map: &[f64],
        muscles: &[usize],
        step: f64,
    ) -> Result<Linearisation, InverseError> {
        if !(step.is_finite() && step > 0.0 && step <= 0.5) {
            return Err(InverseError::Settings(format!("difference step {step}")));
        }
        let model = &forward.model;
        let tau = forward.static_settings().regularisation_s;
        let mut sensitivity =
            EquilibriumSensitivity::factorise(model, &mut ws.sensitivity, x, map, tau).map_err(
                |_| InverseError::Linearisation("the static tangent is not definite".into()),
            )?;
        let base_af = area_at(forward, x, map)?;
        let formants = formants_of(forward, &base_af)?;
        let mut d_formants = Vec::with_capacity(muscles.len());
        let mut d_positions = Vec::with_capacity(muscles.len());
        let mut perturbed = map.to_vec();
        let mut x_plus = x.to_vec();
        let mut x_minus = x.to_vec();
        let mut dx = vec![V3::zeros(); x.len()];
        for &j in muscles {
            sensitivity.of_muscle(model, x, j, &mut dx);
            perturbed.copy_from_slice(map);
            // Central difference of area function -> formants along the sensitivity. Near a
            // bound the activation is clamped; the difference is one-sided there.
            let hi = (map[j] + step).min(1.0);
            let lo = (map[j] - step).max(0.0);
            for (i, p) in x.iter().enumerate() {
                x_plus[i] = p + dx[i] * (hi - map[j]);
                x_minus[i] = p + dx[i] * (lo - map[j]);
            }
            // At a bound the clamped side is the equilibrium itself (same shape, same
            // activations).
            let af_plus = if hi == map[j] {
                None
            } else {
                perturbed[j] = hi;
                Some(area_at(forward, &x_plus, &perturbed)?)
            };
            let af_minus = if lo == map[j] {
                None
            } else {
                perturbed[j] = lo;
                Some(area_at(forward, &x_minus, &perturbed)?)
            };
            let [f_plus, f_minus] = formants_pair(
                forward,
                [
                    af_plus.as_ref().unwrap_or(&base_af),
                    af_minus.as_ref().unwrap_or(&base_af),
                ],
                &formants,
            )?;
            let mut row = [0.0; N_FORMANTS];
            for k in 0..N_FORMANTS {
                row[k] = (f_plus[k] - f_minus[k]) / (hi - lo);
            }
            d_formants.push(row);
            d_positions.push(dx.clone());
        }
        Ok(Linearisation {
            formants,
            muscles: muscles.to_vec(),
            d_formants,
            d_positions,
        })
    }

    /// Predicted equilibrium after the activation change `delta` (one value per column).
    pub fn predict_positions(&self, x: &[V3], delta: &[f64]) -> Vec<V3> {
        let mut out = x.to_vec();
        for (dx, &d) in self.d_positions.iter().zip(delta) {
            if d != 0.0 {
                for (o, v) in out.iter_mut().zip(dx) {
                    *o += v * d;
                }
            }
        }
        out
    }
}

/// Slow reference Jacobian: central differences of the full static solve + formants, step
/// `h` (activation units). Returns one row per muscle of `muscles`.
pub fn formant_jacobian_by_resolve(
    forward: &ModelForward,
    x: &[V3],
    map: &[f64],
    muscles: &[usize],
    h: f64,
) -> Result<Vec<[f64; N_FORMANTS]>, InverseError> {
    let mut rows = Vec::new();
    for &j in muscles {
        let mut plus = map.to_vec();
        let mut minus = map.to_vec();
        plus[j] = (map[j] + h).min(1.0);
        minus[j] = (map[j] - h).max(0.0);
        let (ep, _) = forward.evaluate_from(&plus, Some(x));
        let (em, _) = forward.evaluate_from(&minus, Some(x));
        if !ep.flags.is_valid() || !em.flags.is_valid() {
            return Err(InverseError::Linearisation(
                "a perturbed equilibrium failed".into(),
            ));
        }
        let mut row = [0.0; N_FORMANTS];
        for k in 0..N_FORMANTS {
            row[k] = (ep.formants[k] - em.formants[k]) / (plus[j] - minus[j]);
        }
        rows.push(row);
    }
    Ok(rows)
}
