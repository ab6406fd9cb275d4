//! How a static equilibrium moves when the activations change (implicit differentiation).
//!
//! At an equilibrium the reduced nodal force vanishes, `f(q, a) = 0`. Differentiating,
//! `K dq/da_j = df/da_j` with `K = -df/dq` the static tangent the Newton solver factorises
//! (with the same inertial regularisation, so the two agree on a nearly free jaw). The
//! active force is linear in the activation, so `df/da_j` is the force of a unit activation
//! of muscle j. One sparse Cholesky of `K` and one back-substitution per muscle give every
//! node's sensitivity, with no re-solve of the equilibrium.
//!
//! Used by the inversion's linearisation (formants per activation); checked against
//! differences of the static solve in `tests/model_sensitivity.rs`. Units: cm per
//! activation unit.

use super::assembly::{MatrixValues, SpdSolver};
use super::forces::Tangent;
use super::{Model, ModelError, V3};

/// Reusable buffers of [`EquilibriumSensitivity::factorise`] for one model (one per thread).
pub struct SensitivityWorkspace {
    matrix: MatrixValues,
    solver: SpdSolver,
    maxwell: Vec<f64>,
    lengths: Vec<f64>,
    reduced: Vec<f64>,
}

impl SensitivityWorkspace {
    /// Buffers sized for `model`.
    pub fn new(model: &Model) -> Self {
        let sys = &model.system;
        let nf = model.body.fibres.len();
        SensitivityWorkspace {
            matrix: MatrixValues::zeros(&sys.pattern),
            solver: sys.solver(Tangent::Full),
            maxwell: vec![0.0; nf],
            lengths: vec![0.0; nf],
            reduced: vec![0.0; 3 * sys.dofs.n_reduced()],
        }
    }
}

/// The static tangent at one equilibrium, factorised: ready for the sensitivity of any
/// muscle.
pub struct EquilibriumSensitivity<'w> {
    ws: &'w mut SensitivityWorkspace,
}

impl<'w> EquilibriumSensitivity<'w> {
    /// Assemble and factorise the static tangent at shape `x` under `map`, with inertial
    /// regularisation `regularisation_s` (as [`super::StaticSettings::regularisation_s`]).
    /// Where the exact tangent is not definite (strongly compressed links), the clipped,
    /// semi-definite one is used, as the static solver does.
    pub fn factorise(
        model: &Model,
        ws: &'w mut SensitivityWorkspace,
        x: &[V3],
        map: &[f64],
        regularisation_s: f64,
    ) -> Result<Self, ModelError> {
        let body = &model.body;
        let sys = &model.system;
        for coeffs in super::statics::static_matrix_coefficients(regularisation_s) {
            // Equilibria are symmetric: one element of each mirror pair, in reduced
            // coordinates.
            sys.evaluate_reduced(
                body,
                x,
                None,
                map,
                None,
                &mut ws.maxwell,
                &mut ws.lengths,
                &mut ws.reduced,
                Some((&mut ws.matrix, coeffs)),
                Tangent::Full,
            );
            if ws.solver.factorize(&ws.matrix).is_ok() {
                return Ok(EquilibriumSensitivity { ws });
            }
        }
        Err(ModelError::IndefiniteTangent)
    }

    /// dx/da_j at the factorised equilibrium: every node's displacement (cm) per unit
    /// activation of muscle j, written into `dx` (one entry per node).
    pub fn of_muscle(&mut self, model: &Model, x: &[V3], muscle: usize, dx: &mut [V3]) {
        let sys = &model.system;
        let ws = &mut *self.ws;
        sys.unit_active_force_reduced(&model.body, x, muscle, &mut ws.reduced);
        ws.solver.solve_in_place(&mut ws.reduced);
        sys.dofs.expand(&ws.reduced, dx);
    }
}
