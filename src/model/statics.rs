//! Static equilibrium under a constant MAP: the shape the model settles to, found by Newton's
//! method with a backtracking (Armijo) line search on the potential energy, far faster than
//! integrating the dynamics until still.
//!
//! Newton's linear model is poor for two stiff nonlinearities: a rotation of the bony jaw and
//! hyoid, linearised, stretches their rigid links (~1e8 dyne/cm) to second order, and a
//! sliding condyle leaves its curved path (penalty 1e9 dyne/cm) to second order. Every trial
//! point of the line search therefore gets second-order corrections (exact rotation of the
//! rigid groups, the condyle put back at the linearly predicted gap), and each
//! factorisation is reused for a few chord steps while they contract. None of this changes
//! the equilibrium, only the path to it.
//!
//! At equilibrium the Maxwell branches are relaxed (their dashpots have crept to zero
//! force), so the forces are the links' springs, the passive and active muscle branches,
//! the volume and condyle penalties and contact. All of them derive from a potential, and
//! the assembled tangent is checked against finite differences in the tests.

use super::assembly::{MatrixValues, SpdSolver};
use super::forces::{MatrixCoefficients, System, Tangent};
use super::mesh::{hyoid_node, jaw_node, tongue_node, PLANES, RAYS};
use super::{Map, Model, ModelError, V3};
use std::cell::RefCell;
use std::rc::Rc;
use std::sync::{Arc, Weak};

/// Settings of the static solver.
#[derive(Debug, Clone, Copy)]
pub struct StaticSettings {
    /// Newton iterations at most.
    pub max_iterations: usize,
    /// Converged when the largest node update is below this (cm) ...
    pub tolerance_cm: f64,
    /// ... and the residual force of every reduced coordinate, divided by its own stiffness
    /// (the diagonal of the static Newton matrix at the rest shape), is below this (cm). The update size alone is fooled
    /// by a step that a failing line search cut to nothing or that the stall damping shrank;
    /// this Jacobi estimate of the remaining error is not.
    pub residual_tolerance_cm: f64,
    /// Backtracking halvings per iteration at most.
    pub max_line_search: usize,
    /// Consecutive iterations whose Newton step the line search cuts below 1/16 after which
    /// the solve is given up as [`StaticStatus::Stalled`] (`usize::MAX`: never).
    pub stall_limit: usize,
    /// A small inertial regularisation (s): the matrix is K + M / tau^2 with this tau, which
    /// keeps a nearly free jaw definite without changing the equilibrium.
    pub regularisation_s: f64,
}

impl Default for StaticSettings {
    fn default() -> Self {
        StaticSettings {
            max_iterations: 60,
            tolerance_cm: 1e-5,
            residual_tolerance_cm: RESIDUAL_TOLERANCE_CM,
            max_line_search: 12,
            stall_limit: STALL_LIMIT,
            regularisation_s: 1.0,
        }
    }
}

/// How a static solve ended (not an input error).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StaticStatus {
    /// Both the update and the scaled residual met their tolerances.
    Converged,
    /// Stopped at the iteration limit; the shape is the last iterate.
    MaxIterations,
    /// The Newton matrix lost definiteness (should not happen with the clipped tangents).
    NumericalError,
    /// Stopped early: the energy no longer decreased while the residual criterion was still
    /// unmet; the shape is the last iterate.
    Stalled,
}

/// A static equilibrium.
#[derive(Debug, Clone)]
pub struct StaticSolution {
    /// How the solve ended.
    pub status: StaticStatus,
    /// Position of every node (cm), symmetric; the last iterate unless converged.
    pub positions: Vec<V3>,
    /// Newton iterations done.
    pub iterations: usize,
    /// Euclidean norm of the residual force at the end (dyne).
    pub residual: f64,
    /// Largest residual force of a reduced coordinate divided by its stiffness (cm), the
    /// quantity [`StaticSettings::residual_tolerance_cm`] bounds.
    pub scaled_residual_cm: f64,
    /// Tongue nodes in contact with the shell at the returned shape.
    pub contacts: usize,
}

/// Default [`StaticSettings::residual_tolerance_cm`]: ten times the update tolerance, since
/// the Jacobi estimate ignores the coupling that the Newton step accounts for.
pub const RESIDUAL_TOLERANCE_CM: f64 = 1e-4;
/// Default [`StaticSettings::stall_limit`]. Solves with such runs of cut steps cycle between
/// two shapes (the damping at its largest, each step cut to a thousandth): in a 600-entry
/// codebook sample, all that had ten also failed with no limit, in 60 iterations. On 1024
/// warm-started codebook entries, limits of 10, 6 and 4 left 71, 70 and 70 unconverged, with
/// 6.08, 5.72 and 5.59 iterations per entry; 6 keeps a margin.
pub const STALL_LIMIT: usize = 6;

/// Chord steps (same factorisation, new forces) after each Newton step at most.
const CHORD_STEPS: usize = 6;
/// A chord step is taken only while it is at most this fraction of the previous step.
const CHORD_CONTRACTION: f64 = 0.8;
/// A Newton step cut below this fraction by the line search counts as a stall.
const STALLED_ALPHA: f64 = 1.0 / 16.0;
/// Largest scale of the inertial regularisation while stalled.
const MAX_DAMP: f64 = 1e6;

thread_local! {
    /// The last solver of this thread with the system it was built for: the symbolic
    /// factorisation costs about as much as a numeric one, so warm solves reuse it.
    static SOLVER_CACHE: RefCell<Option<(Weak<System>, SpdSolver)>> = const { RefCell::new(None) };
}

/// A solver for `system`'s pattern: the cached one when it belongs to this very system.
fn take_solver(system: &Arc<System>) -> SpdSolver {
    let cached = SOLVER_CACHE.with(|c| c.borrow_mut().take());
    match cached {
        Some((weak, solver)) if weak.upgrade().is_some_and(|s| Arc::ptr_eq(&s, system)) => solver,
        _ => system.solver(Tangent::Full),
    }
}

fn return_solver(system: &Arc<System>, solver: SpdSolver) {
    SOLVER_CACHE.with(|c| *c.borrow_mut() = Some((Arc::downgrade(system), solver)));
}

/// A system and its [`residual_scale`].
type ScaleEntry = (Weak<System>, Rc<Vec<f64>>);

thread_local! {
    /// [`residual_scale`] of the last system of this thread (one assembly per thread, not per
    /// solve).
    static SCALE_CACHE: RefCell<Option<ScaleEntry>> = const { RefCell::new(None) };
}

fn cached_residual_scale(model: &Model) -> Rc<Vec<f64>> {
    SCALE_CACHE.with(|c| {
        let mut slot = c.borrow_mut();
        if let Some((weak, scale)) = slot.as_ref() {
            if weak
                .upgrade()
                .is_some_and(|s| Arc::ptr_eq(&s, &model.system))
            {
                return scale.clone();
            }
        }
        let scale = Rc::new(residual_scale(model));
        *slot = Some((Arc::downgrade(&model.system), scale.clone()));
        scale
    })
}

/// The stiffness (dyne/cm) of each reduced coordinate that scales the residual criterion:
/// the diagonal of the static Newton matrix (unit inertial regularisation) at the rest shape
/// with no activation. Taken at a fixed shape so that the criterion does not depend on where a
/// solve started.
pub fn residual_scale(model: &Model) -> Vec<f64> {
    let (body, sys) = (&model.body, &model.system);
    let nr = 3 * sys.dofs.n_reduced();
    let mut matrix = MatrixValues::zeros(&sys.pattern);
    let mut force = vec![V3::zeros(); body.rest.len()];
    let mut maxwell = vec![0.0; body.fibres.len()];
    let mut lengths = vec![0.0; body.fibres.len()];
    let coeffs = MatrixCoefficients {
        mass: 1.0,
        damping: 0.0,
        stiffness: 1.0,
        exact_geometric: true,
    };
    sys.evaluate(
        body,
        &body.rest,
        None,
        &model.rest_map(),
        None,
        &mut maxwell,
        &mut lengths,
        &mut force,
        Some((&mut matrix, coeffs)),
    );
    (0..nr)
        .map(|i| {
            let (r, k) = (i / 3, i % 3);
            sys.pattern
                .slot(r, r)
                .map(|s| matrix.values[s.base as usize + k * s.stride as usize + k])
                .unwrap_or(1.0)
                .max(f64::MIN_POSITIVE)
        })
        .collect()
}

/// Replace the linearised rotation of a rigid group (reduced node indices `group`, fitted
/// on its first `fit` members) in the sagittal plane by the exact one: from q to q + s the
/// best-fit rotation angle theta of the fitted nodes is found, and every node of the group
/// gets (R(theta) - I - theta J)(x - c), the second-order part of the rotation that the
/// Newton step (linear in theta) leaves out and that stretches the stiff links.
fn rotation_correction(q: &[f64], trial: &mut [f64], group: &[usize], fit: usize) {
    let n = fit as f64;
    let (mut cq, mut cp) = ([0.0; 2], [0.0; 2]);
    for &r in &group[..fit] {
        for k in 0..2 {
            cq[k] += q[3 * r + k] / n;
            cp[k] += trial[3 * r + k] / n;
        }
    }
    let (mut cross, mut dot) = (0.0, 0.0);
    for &r in &group[..fit] {
        let a = [q[3 * r] - cq[0], q[3 * r + 1] - cq[1]];
        let b = [trial[3 * r] - cp[0], trial[3 * r + 1] - cp[1]];
        cross += a[0] * b[1] - a[1] * b[0];
        dot += a[0] * b[0] + a[1] * b[1];
    }
    let theta = cross.atan2(dot);
    let (c1, s1) = (theta.cos() - 1.0, theta.sin() - theta);
    for &r in group {
        let a = [q[3 * r] - cq[0], q[3 * r + 1] - cq[1]];
        trial[3 * r] += c1 * a[0] - s1 * a[1];
        trial[3 * r + 1] += s1 * a[0] + c1 * a[1];
    }
}

/// The static Newton matrix K + M / tau^2 (tau: [`StaticSettings::regularisation_s`]): with
/// the exact geometric stiffness, and with it clipped to the positive semi-definite part
/// (the fallback where the exact one is not definite).
pub(crate) fn static_matrix_coefficients(regularisation_s: f64) -> [MatrixCoefficients; 2] {
    let tau = regularisation_s;
    let exact = MatrixCoefficients {
        mass: 1.0 / (tau * tau),
        damping: 0.0,
        stiffness: 1.0,
        exact_geometric: true,
    };
    let clipped = MatrixCoefficients {
        exact_geometric: false,
        ..exact
    };
    [exact, clipped]
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Solve for the static equilibrium of `map`, starting from `initial` (default: the rest
/// shape).
pub fn static_equilibrium(
    model: &Model,
    map: &Map,
    initial: Option<&[V3]>,
    settings: &StaticSettings,
) -> Result<StaticSolution, ModelError> {
    model.check_map(map)?;
    let body = &model.body;
    let sys = &model.system;
    let n = body.rest.len();
    let nr = 3 * sys.dofs.n_reduced();
    let mut x: Vec<V3> = initial
        .map(|v| v.to_vec())
        .unwrap_or_else(|| body.rest.clone());
    if x.len() != n {
        return Err(ModelError::Parameter(format!(
            "initial shape has {} nodes, the model {}",
            x.len(),
            n
        )));
    }
    let mut q = vec![0.0; nr];
    sys.dofs.restrict(&x, &mut q);
    let mut q_try = q.clone();
    let mut maxwell = vec![0.0; body.fibres.len()];
    let mut lengths = vec![0.0; body.fibres.len()];
    let mut rhs = vec![0.0; nr];
    let mut matrix = MatrixValues::zeros(&sys.pattern);
    let mut solver = take_solver(&model.system);
    let [coeffs, clipped] = static_matrix_coefficients(settings.regularisation_s);
    let mut status = StaticStatus::MaxIterations;
    let mut iterations = 0;
    let mut contacts = 0;
    // Forces (projected into `rhs`) and, optionally, the matrix at reduced coordinates q.
    let mut assemble =
        |q: &[f64],
         x: &mut Vec<V3>,
         rhs: &mut [f64],
         matrix: Option<(&mut MatrixValues, MatrixCoefficients)>| {
            sys.dofs.expand(q, x);
            // Equilibria are symmetric: one element of each mirror pair, straight into
            // reduced coordinates (half the work of the full network projected).
            sys.evaluate_reduced(
                body,
                x,
                None,
                map,
                None,
                &mut maxwell,
                &mut lengths,
                rhs,
                matrix,
                Tangent::Full,
            )
        };
    assemble(&q, &mut x, &mut rhs, Some((&mut matrix, coeffs)));
    let mut residual = norm(&rhs);
    let stiffness = cached_residual_scale(model);
    let scaled_of = |rhs: &[f64]| {
        rhs.iter()
            .zip(stiffness.iter())
            .fold(0.0f64, |m, (r, k)| m.max(r.abs() / k))
    };
    let mut scaled_residual = scaled_of(&rhs);
    // The condyle path constraint h(q) = y_c - p(x_c) on the reduced coordinates of the
    // condyles (both sides share them), with its slope.
    let cr = 3 * sys.dofs.target[body.condyles[0]].reduced;
    let gap_of = |q: &[f64]| -> (f64, f64) {
        let (yp, slope) = body.condyle_path_y(0, q[cr]);
        (q[cr + 1] - yp, slope)
    };
    let energy_at = |q: &[f64], x: &mut Vec<V3>| {
        sys.dofs.expand(q, x);
        sys.energy_symmetric(body, x, map)
    };
    // Rigid groups: the jaw (fitted on its own points, applied also to the tongue's inner
    // ring, which the bony links tie to the symphysis) and the hyoid.
    let reduced = |n: usize| sys.dofs.target[n].reduced;
    let mut jaw_group: Vec<usize> = Vec::new();
    for side in 0..2 {
        for k in 0..4 {
            jaw_group.push(reduced(jaw_node(side, k)));
        }
    }
    jaw_group.sort_unstable();
    jaw_group.dedup();
    let jaw_fit = jaw_group.len();
    for plane in 0..PLANES {
        for ray in 0..RAYS {
            let r = reduced(tongue_node(plane, ray, 0));
            if !jaw_group.contains(&r) {
                jaw_group.push(r);
            }
        }
    }
    let mut hyoid_group: Vec<usize> = Vec::new();
    for side in 0..2 {
        for k in 0..4 {
            hyoid_group.push(reduced(hyoid_node(side, k)));
        }
    }
    hyoid_group.sort_unstable();
    hyoid_group.dedup();
    let hyoid_fit = hyoid_group.len();
    let mut step = vec![0.0; nr];
    let mut scratch = vec![0.0; nr];
    let mut w = vec![0.0; nr];
    let mut e_cur = energy_at(&q, &mut x);
    // Levenberg-Marquardt-like scale of the inertial regularisation: raised only while the
    // line search stalls (a Newton direction that is barely a descent direction), back to
    // the plain `regularisation_s` as soon as full steps are accepted again. It changes the
    // steps, never the equilibrium.
    let mut damp = 1.0f64;
    let mut stalled_run = 0usize;
    for iter in 0..settings.max_iterations {
        if !residual.is_finite() {
            return Err(ModelError::Diverged {
                time_s: 0.0,
                reason: "non-finite force in the static solve".into(),
            });
        }
        let mut factored = solver.factorize(&matrix).is_ok();
        if !factored && damp > 1.0 {
            damp = 1.0;
            assemble(&q, &mut x, &mut scratch, Some((&mut matrix, coeffs)));
            factored = solver.factorize(&matrix).is_ok();
        }
        if !factored {
            // The exact tangent is indefinite here (strongly compressed links): fall back to
            // the clipped, positive semi-definite one for this iteration.
            assemble(&q, &mut x, &mut scratch, Some((&mut matrix, clipped)));
            if solver.factorize(&matrix).is_err() {
                status = StaticStatus::NumericalError;
                break;
            }
        }
        iterations = iter + 1;
        // w = K^-1 grad(h): the cheapest way, in the Newton metric, to move the condyle across
        // its path (for the second-order correction below).
        let (_, slope_c) = gap_of(&q);
        w.iter_mut().for_each(|v| *v = 0.0);
        w[cr] = -slope_c;
        w[cr + 1] = 1.0;
        solver.solve_in_place(&mut w);
        let gw = -slope_c * w[cr] + w[cr + 1];
        let mut first_alpha = 1.0;
        let mut prev_largest = f64::INFINITY;
        let mut converged = false;
        // A Newton step, then up to CHORD_STEPS chord steps with the same factorisation (a
        // force evaluation and a solve cost about a tenth of an assembly and factorisation)
        // while they contract well.
        for inner in 0..=CHORD_STEPS {
            if inner > 0 {
                assemble(&q, &mut x, &mut rhs, None);
            }
            step.copy_from_slice(&rhs);
            solver.solve_in_place(&mut step);
            let largest = step.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if inner > 0 && (largest > CHORD_CONTRACTION * prev_largest || largest.is_nan()) {
                break;
            }
            let contracted = inner == 0 || largest <= 0.5 * prev_largest;
            prev_largest = largest;
            // Backtracking on the potential energy (Armijo): the forces are minus its gradient,
            // so `rhs . step` is the energy decrease rate along the Newton direction.
            let e0 = e_cur;
            let slope: f64 = rhs.iter().zip(&step).map(|(r, s)| r * s).sum();
            let (h0, _) = gap_of(&q);
            let gd = -slope_c * step[cr] + step[cr + 1];
            let trials = if inner == 0 {
                settings.max_line_search
            } else {
                1
            };
            let mut alpha = 1.0;
            let mut accepted = false;
            for _ in 0..trials {
                for i in 0..nr {
                    q_try[i] = q[i] + alpha * step[i];
                }
                // The jaw and hyoid turn by up to a few degrees per step: keep them rigid.
                rotation_correction(&q, &mut q_try, &jaw_group, jaw_fit);
                rotation_correction(&q, &mut q_try, &hyoid_group, hyoid_fit);
                if gw > 0.0 {
                    // Second-order correction of the condyle path: the linearised step
                    // predicts the gap h0 + alpha g.d, but the cubic path's curvature makes
                    // the actual one differ by ~ kappa dx^2 / 2, which the 1e9 dyne/cm penalty
                    // turns into an energy barrier forcing tiny steps whenever the condyle
                    // slides. Remove the difference along w (a 1D Newton iteration).
                    let target = h0 + alpha * gd;
                    for _ in 0..3 {
                        let delta = gap_of(&q_try).0 - target;
                        if delta.abs() < 1e-12 {
                            break;
                        }
                        let c = -delta / gw;
                        for i in 0..nr {
                            q_try[i] += c * w[i];
                        }
                    }
                }
                let e = energy_at(&q_try, &mut x);
                if e.is_finite() && e <= e0 - 1e-4 * alpha * slope {
                    accepted = true;
                    e_cur = e;
                    break;
                }
                alpha *= 0.5;
            }
            if !accepted {
                if inner > 0 {
                    break;
                }
                // No decrease: keep the smallest step tried (the residual is at round-off level
                // or the tangent is poor there); convergence is then judged by the update size.
                for i in 0..nr {
                    q_try[i] = q[i] + alpha * step[i];
                }
                e_cur = energy_at(&q_try, &mut x);
            }
            if inner == 0 {
                first_alpha = alpha;
            }
            let moved = q
                .iter()
                .zip(&q_try)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            std::mem::swap(&mut q, &mut q_try);
            // A chord step only counts as converged when it contracts fast (its error is then
            // below its size).
            if moved < settings.tolerance_cm && contracted {
                converged = true;
                break;
            }
        }
        if converged {
            let diag = assemble(&q, &mut x, &mut rhs, None);
            contacts = diag.contacts;
            residual = norm(&rhs);
            scaled_residual = scaled_of(&rhs);
            if scaled_residual <= settings.residual_tolerance_cm {
                status = StaticStatus::Converged;
                break;
            }
            // A small update but a large residual: the step was cut, not converged. Go on.
        }
        stalled_run = if first_alpha < STALLED_ALPHA {
            stalled_run + 1
        } else {
            0
        };
        if stalled_run >= settings.stall_limit {
            status = StaticStatus::Stalled;
            break;
        }
        damp = if first_alpha >= 1.0 {
            (damp * 0.1).max(1.0)
        } else if first_alpha < STALLED_ALPHA {
            (damp * 100.0).min(MAX_DAMP)
        } else {
            damp
        };
        let damped = MatrixCoefficients {
            mass: coeffs.mass * damp,
            ..coeffs
        };
        let diag = assemble(&q, &mut x, &mut rhs, Some((&mut matrix, damped)));
        contacts = diag.contacts;
        residual = norm(&rhs);
        scaled_residual = scaled_of(&rhs);
    }
    if status != StaticStatus::Converged {
        // Report the residual of the shape returned (the loop may have left after a step).
        let diag = assemble(&q, &mut x, &mut rhs, None);
        contacts = diag.contacts;
        residual = norm(&rhs);
        scaled_residual = scaled_of(&rhs);
    }
    sys.dofs.expand(&q, &mut x);
    return_solver(&model.system, solver);
    Ok(StaticSolution {
        status,
        positions: x,
        iterations,
        residual,
        scaled_residual_cm: scaled_residual,
        contacts,
    })
}
