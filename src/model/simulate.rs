//! Houbolt integration of the network (paper Eq. 6-7).
//!
//! With the backward differences of the Houbolt method,
//! a = (2X - 5X_n + 4X_{n-1} - X_{n-2}) / h^2 and v = (11X - 18X_n + 9X_{n-1} - 2X_{n-2}) / (6h),
//! the equation of motion at t + h, M a + B v + K X = F, multiplied by h^2 is exactly Eq. 7.
//! The links are nonlinear (their direction cosines change, Eq. 8), so each step runs Newton
//! iterations from the third-order predictor 3X_n - 3X_{n-1} + X_{n-2} on the matrix
//! (2M + 11hB/6 + h^2 K), factorised by the sparse Cholesky whose symbolic part was computed
//! once. By default that is a modified Newton method: the factorisation (of the tissue-only
//! tangent, co-rotated with the jaw and hyoid) is reused across iterations and steps while
//! the iteration contracts (see [`SimulatorSettings`]); the reference solver refactorises
//! the full tangent every iteration (tests compare the two).

use super::assembly::{MatrixValues, SpdSolver};
use super::forces::{MatrixCoefficients, MaxwellStep, Tangent};
use super::mesh::{HYOID_BASE, JAW_BASE};
use super::rigid::{CondyleCorrection, RigidGroup};
use super::{Map, Model, ModelError, V3};

/// Blocks of the Newton error estimate: tongue, jaw, hyoid.
const BLOCKS: usize = 3;
/// A block's update below this fraction of the tolerance counts as converged.
const NEGLIGIBLE_UPDATE: f64 = 1e-3;

/// Settings of the time integrator.
#[derive(Debug, Clone, Copy)]
pub struct SimulatorSettings {
    /// Time step h (s). Default 2 ms: the Houbolt scheme is unconditionally stable and
    /// second-order; 2 ms keeps the trajectory within 0.05 mm of a 0.25 ms reference (tested).
    pub step_s: f64,
    /// Newton iterations per step at most.
    pub max_newton_iterations: usize,
    /// Stop Newton when the estimated distance of the iterate to the exact solution of the
    /// step's equations is below this (cm): the largest update times eta = theta / (1 -
    /// theta), theta the observed contraction of successive updates (the previous step's for
    /// the first update), as in Hairer & Wanner's stiff integrators; estimated separately
    /// for the tongue, the jaw and the hyoid (the bones' soft modes converge at their own
    /// rate under a reused matrix). The default 0.2 um
    /// keeps the trajectory within 0.1 mm of a fully converged one (tested), well below
    /// its time-discretisation error at the default step.
    pub newton_tolerance_cm: f64,
    /// A reused factorisation is refreshed when an iteration shrinks the update by less
    /// than this factor...
    pub min_contraction: f64,
    /// ... or after this many steps in any case (a safety net: the contraction and
    /// residual tests above are what refresh it; the Newton stopping rule bounds the error
    /// whatever the matrix).
    pub max_steps_per_factorisation: usize,
    /// Solve with a reused factorisation in the co-rotated frame of the bones (see
    /// [`super::rigid`]): without it a turning jaw forces a refactorisation every few steps.
    pub corotate_reused_factor: bool,
    /// Correct a reused factorisation's condyle-path block to the current configuration
    /// (a rank-2 update, see [`CondyleCorrection`]): the path is fixed in space, so the
    /// co-rotation turns it wrongly, and it is the stiffest term of the matrix.
    pub correct_condyle_block: bool,
    /// The step matrix's tangent: [`Tangent::Tissue`] (default, cheaper factorisation) or
    /// [`Tangent::Full`] (the reference).
    pub tangent: Tangent,
    /// Evaluate one element of each mirror pair, straight into reduced coordinates
    /// ([`super::forces::System::evaluate_reduced`]); false: the full network, projected.
    pub mirror_halving: bool,
}

impl Default for SimulatorSettings {
    fn default() -> Self {
        SimulatorSettings {
            step_s: 0.002,
            max_newton_iterations: 8,
            newton_tolerance_cm: 2e-5,
            min_contraction: 0.5,
            max_steps_per_factorisation: 500,
            corotate_reused_factor: true,
            correct_condyle_block: true,
            tangent: Tangent::Tissue,
            mirror_halving: true,
        }
    }
}

/// Smallest time step (s): far below the 62.5 µs of the finest convergence reference, and
/// large enough that a run's step count stays countable.
pub const MIN_STEP_S: f64 = 1e-6;
/// Largest time step (s) the simulator accepts (the controller steps 2 ms, `simulate` at most
/// 20 ms).
pub const MAX_STEP_S: f64 = 0.02;

impl SimulatorSettings {
    /// The step within [[`MIN_STEP_S`], [`MAX_STEP_S`]] and at least one Newton iteration.
    pub fn validate(&self) -> Result<(), ModelError> {
        if !(self.step_s.is_finite() && self.step_s >= MIN_STEP_S && self.step_s <= MAX_STEP_S) {
            return Err(ModelError::Parameter(format!(
                "time step {} s must be in [{MIN_STEP_S:e}, {MAX_STEP_S}] s",
                crate::error::compact_number(self.step_s)
            )));
        }
        if self.max_newton_iterations == 0 {
            return Err(ModelError::Parameter(
                "at least one Newton iteration per step is needed".into(),
            ));
        }
        Ok(())
    }
}

/// What one step did.
#[derive(Debug, Clone, Copy, Default)]
pub struct StepReport {
    /// Newton iterations done.
    pub newton_iterations: usize,
    /// Largest Newton update of the last iteration (cm).
    pub last_update_cm: f64,
    /// Estimated distance of the accepted iterate to the exact step solution (cm).
    pub newton_error_cm: f64,
    /// Whether that estimate met the tolerance within the iteration budget.
    pub converged: bool,
    /// Tongue nodes in contact with the shell at the last iterate.
    pub contacts: usize,
    /// Largest penetration of a tongue node into the shell at the last iterate (cm).
    pub max_penetration_cm: f64,
    /// Numeric factorisations done in this step (0 when the last one was reused).
    pub factorisations: usize,
}

/// The Maxwell branches' history (forces and unit lengths at t, t - h, t - 2h).
fn maxwell_history<'a>(
    force: &'a [Vec<f64>; 3],
    length: &'a [Vec<f64>; 3],
    h: f64,
) -> MaxwellStep<'a> {
    MaxwellStep {
        force: [&force[0], &force[1], &force[2]],
        length: [&length[0], &length[1], &length[2]],
        h,
    }
}

/// A running simulation: the state of the network and the solver workspace.
pub struct Simulator {
    model: Model,
    /// The settings, validated at construction and read at every step: do not change `step_s`
    /// or `tangent` mid-run (the history assumes a constant step; the matrix is allocated on
    /// the tangent's pattern).
    pub settings: SimulatorSettings,
    time: f64,
    /// Reduced positions at t, t - h, t - 2h.
    q: [Vec<f64>; 3],
    /// Maxwell branch forces and unit lengths at t, t - h, t - 2h.
    maxwell: [Vec<f64>; 3],
    fibre_length: [Vec<f64>; 3],
    // Workspace.
    x: Vec<V3>,
    xh: [Vec<V3>; 3],
    vel: Vec<V3>,
    force: Vec<V3>,
    residual_full: Vec<V3>,
    rhs: Vec<f64>,
    q_new: Vec<f64>,
    q_before: Vec<f64>,
    maxwell_new: Vec<f64>,
    length_new: Vec<f64>,
    matrix: MatrixValues,
    solver: SpdSolver,
    factor_valid: bool,
    steps_since_factor: usize,
    rigid: [RigidGroup; 2],
    condyle: CondyleCorrection,
    /// Reduced positions at which the current factorisation was assembled.
    q_factor: Vec<f64>,
    /// Last observed eta = theta / (1 - theta) of the Newton iteration (see
    /// [`SimulatorSettings::newton_tolerance_cm`]).
    newton_rate: [f64; BLOCKS],
    /// Block (0 tongue, 1 jaw, 2 hyoid) of each reduced coordinate.
    dof_block: Vec<u8>,
    /// P^T M P: the mass of each reduced coordinate (a left node stands for two).
    reduced_mass: Vec<f64>,
}

/// A copy of the whole state, the current factorisation included: the copy continues
/// exactly as the original would (bitwise), e.g. to try several MAPs from one state.
impl Clone for Simulator {
    fn clone(&self) -> Self {
        Simulator {
            model: self.model.clone(),
            settings: self.settings,
            time: self.time,
            q: self.q.clone(),
            maxwell: self.maxwell.clone(),
            fibre_length: self.fibre_length.clone(),
            x: self.x.clone(),
            xh: self.xh.clone(),
            vel: self.vel.clone(),
            force: self.force.clone(),
            residual_full: self.residual_full.clone(),
            rhs: self.rhs.clone(),
            q_new: self.q_new.clone(),
            q_before: self.q_before.clone(),
            maxwell_new: self.maxwell_new.clone(),
            length_new: self.length_new.clone(),
            matrix: self.matrix.clone(),
            solver: self.solver.clone_factorized(),
            factor_valid: self.factor_valid,
            steps_since_factor: self.steps_since_factor,
            rigid: self.rigid.clone(),
            condyle: self.condyle.clone(),
            q_factor: self.q_factor.clone(),
            newton_rate: self.newton_rate,
            dof_block: self.dof_block.clone(),
            reduced_mass: self.reduced_mass.clone(),
        }
    }
}

impl Simulator {
    /// Start at the rest shape, at rest.
    pub fn new(model: &Model, settings: SimulatorSettings) -> Result<Simulator, ModelError> {
        settings.validate()?;
        Self::from_positions(model, settings, &model.body.rest)
    }

    /// Start at the given (symmetric) configuration, at rest (zero velocity, relaxed Maxwell
    /// branches).
    pub fn from_positions(
        model: &Model,
        settings: SimulatorSettings,
        x0: &[V3],
    ) -> Result<Simulator, ModelError> {
        settings.validate()?;
        if x0.len() != model.body.rest.len() {
            return Err(ModelError::Parameter(format!(
                "initial shape has {} nodes, the model {}",
                x0.len(),
                model.body.rest.len()
            )));
        }
        let sys = &model.system;
        let nr = 3 * sys.dofs.n_reduced();
        let mut q0 = vec![0.0; nr];
        sys.dofs.restrict(x0, &mut q0);
        let nn = model.body.rest.len();
        let nf = model.body.fibres.len();
        let mut reduced_mass = vec![0.0; nr];
        for (n, t) in sys.dofs.target.iter().enumerate() {
            let m = model.body.mass[n];
            reduced_mass[3 * t.reduced] += m;
            reduced_mass[3 * t.reduced + 1] += m;
            reduced_mass[3 * t.reduced + 2] += t.z_sign * t.z_sign * m;
        }
        let step_pattern = match settings.tangent {
            Tangent::Full => &sys.pattern,
            Tangent::Tissue => &sys.tissue_pattern,
        };
        let fibre_length: Vec<f64> = model.body.fibres.iter().map(|f| f.length(x0)).collect();
        // The symmetric configuration the reduced coordinates stand for.
        let mut x_sym = vec![V3::zeros(); nn];
        sys.dofs.expand(&q0, &mut x_sym);
        Ok(Simulator {
            model: model.clone(),
            settings,
            time: 0.0,
            q: [q0.clone(), q0.clone(), q0],
            maxwell: [vec![0.0; nf], vec![0.0; nf], vec![0.0; nf]],
            fibre_length: [fibre_length.clone(), fibre_length.clone(), fibre_length],
            x: x_sym.clone(),
            xh: [x_sym.clone(), x_sym.clone(), x_sym],
            vel: vec![V3::zeros(); nn],
            force: vec![V3::zeros(); nn],
            residual_full: vec![V3::zeros(); nn],
            rhs: vec![0.0; nr],
            q_new: vec![0.0; nr],
            q_before: vec![0.0; nr],
            maxwell_new: vec![0.0; nf],
            length_new: vec![0.0; nf],
            matrix: MatrixValues::zeros(step_pattern),
            solver: sys.solver(settings.tangent),
            factor_valid: false,
            steps_since_factor: 0,
            rigid: RigidGroup::of_body(&sys.dofs),
            condyle: CondyleCorrection::new(
                &model.body,
                &sys.dofs,
                model.body.condyles.len() as f64,
            ),
            q_factor: vec![0.0; nr],
            newton_rate: [1.0; BLOCKS],
            dof_block: (0..nr)
                .map(|i| {
                    let n = sys.dofs.representative[i / 3];
                    if n < JAW_BASE {
                        0
                    } else if n < HYOID_BASE {
                        1
                    } else {
                        2
                    }
                })
                .collect(),
            reduced_mass,
        })
    }

    /// Simulated time since the start (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Current node positions (full network).
    pub fn positions(&self) -> &[V3] {
        &self.x
    }

    /// Current velocities, from the Houbolt difference of the last steps (cm/s).
    pub fn velocities(&self) -> Vec<V3> {
        let h = self.settings.step_s;
        let [x0, x1, x2] = &self.xh;
        // Second-order backward difference of the last three positions.
        (0..x0.len())
            .map(|n| (x0[n] * 3.0 - x1[n] * 4.0 + x2[n]) / (2.0 * h))
            .collect()
    }

    /// Advance one step under the MAP `map` (held constant over the step).
    pub fn step(&mut self, map: &Map) -> Result<StepReport, ModelError> {
        self.model.check_map(map)?;
        let h = self.settings.step_s;
        let body = self.model.body.clone();
        let sys = self.model.system.clone();
        let nr = self.rhs.len();
        // Predictor.
        for i in 0..nr {
            self.q_new[i] = 3.0 * self.q[0][i] - 3.0 * self.q[1][i] + self.q[2][i];
        }
        // `xh` holds the full positions of `q` already: both are shifted together at commit.
        let coeffs = MatrixCoefficients {
            mass: 2.0 / (h * h),
            damping: 11.0 / (6.0 * h),
            stiffness: 1.0,
            exact_geometric: false,
        };
        let mut report = StepReport::default();
        let mut previous_update = f64::INFINITY;
        let mut previous_block_update = [f64::INFINITY; BLOCKS];
        let mut previous_residual = f64::INFINITY;
        let mut last_update_reused_factor = false;
        for iter in 0..self.settings.max_newton_iterations {
            sys.dofs.expand(&self.q_new, &mut self.x);
            let [x0, x1, x2] = &self.xh;
            for n in 0..self.x.len() {
                self.vel[n] =
                    (self.x[n] * 11.0 - x0[n] * 18.0 + x1[n] * 9.0 - x2[n] * 2.0) / (6.0 * h);
            }
            let maxwell = maxwell_history(&self.maxwell, &self.fibre_length, h);
            // Modified Newton: the matrix is dominated by the damping term 11hB/6, whose
            // direction cosines change slowly, so a factorisation is reused across
            // iterations and steps until the iteration stops contracting fast.
            let refactor = !self.factor_valid
                || self.steps_since_factor >= self.settings.max_steps_per_factorisation;
            let matrix = if refactor {
                Some((&mut self.matrix, coeffs))
            } else {
                None
            };
            let diag = if self.settings.mirror_halving {
                let diag = sys.evaluate_reduced(
                    &body,
                    &self.x,
                    Some(&self.vel),
                    map,
                    Some(maxwell),
                    &mut self.maxwell_new,
                    &mut self.length_new,
                    &mut self.rhs,
                    matrix,
                    self.settings.tangent,
                );
                let [q0, q1, q2] = &self.q;
                for i in 0..nr {
                    let acc = (self.q_new[i] * 2.0 - q0[i] * 5.0 + q1[i] * 4.0 - q2[i]) / (h * h);
                    // Newton: A dq = -(M a - F) = F - M a, in reduced coordinates.
                    self.rhs[i] -= acc * self.reduced_mass[i];
                }
                diag
            } else {
                let diag = sys.evaluate_with(
                    &body,
                    &self.x,
                    Some(&self.vel),
                    map,
                    Some(maxwell),
                    &mut self.maxwell_new,
                    &mut self.length_new,
                    &mut self.force,
                    matrix,
                    self.settings.tangent,
                );
                for n in 0..self.x.len() {
                    let acc = (self.x[n] * 2.0 - x0[n] * 5.0 + x1[n] * 4.0 - x2[n]) / (h * h);
                    self.residual_full[n] = self.force[n] - acc * body.mass[n];
                }
                sys.dofs.project_forces(&self.residual_full, &mut self.rhs);
                diag
            };
            let residual = self.rhs.iter().map(|v| v * v).sum::<f64>().sqrt();
            if last_update_reused_factor && !(residual <= previous_residual) {
                // The reused factorisation made the residual grow (e.g. a jaw muscle went
                // from slack to taut): undo that update and refactorise here.
                self.q_new.copy_from_slice(&self.q_before);
                self.factor_valid = false;
                last_update_reused_factor = false;
                report.newton_iterations = iter + 1;
                previous_update = f64::INFINITY;
                previous_block_update = [f64::INFINITY; BLOCKS];
                continue;
            }
            previous_residual = residual;
            if refactor {
                if self.solver.factorize(&self.matrix).is_err() {
                    let finite = self.matrix.values.iter().all(|v| v.is_finite());
                    return Err(ModelError::Diverged {
                        time_s: self.time,
                        reason: if finite {
                            "step matrix not positive definite".into()
                        } else {
                            "non-finite step matrix".into()
                        },
                    });
                }
                self.factor_valid = true;
                self.steps_since_factor = 0;
                report.factorisations += 1;
                self.q_factor.copy_from_slice(&self.q_new);
                if self.settings.correct_condyle_block {
                    let solver = &mut self.solver;
                    self.condyle
                        .refresh(&body, &self.q_new, |z| solver.solve_in_place(z));
                }
            }
            if !refactor && self.settings.corotate_reused_factor {
                // A ~ T A0 T^T with T the bones' rotations since A0 was assembled, so
                // A^-1 r ~ T A0^-1 T^T r.
                let mut theta = [0.0; 2];
                for (g, group) in self.rigid.iter().enumerate() {
                    theta[g] = group.rotation_from(&self.q_factor, &self.q_new);
                    group.rotate(&mut self.rhs, -theta[g]);
                }
                self.solver.solve_in_place(&mut self.rhs);
                for (g, group) in self.rigid.iter().enumerate() {
                    group.rotate(&mut self.rhs, theta[g]);
                }
                if self.settings.correct_condyle_block {
                    self.condyle
                        .correct(&body, &self.q_new, &self.rigid, &theta, &mut self.rhs);
                }
            } else {
                self.solver.solve_in_place(&mut self.rhs);
                if !refactor && self.settings.correct_condyle_block {
                    self.condyle
                        .correct(&body, &self.q_new, &self.rigid, &[0.0; 2], &mut self.rhs);
                }
            }
            self.q_before.copy_from_slice(&self.q_new);
            last_update_reused_factor = !refactor;
            let mut block_update = [0.0f64; BLOCKS];
            for i in 0..nr {
                self.q_new[i] += self.rhs[i];
                let b = self.dof_block[i] as usize;
                block_update[b] = block_update[b].max(self.rhs[i].abs());
            }
            let largest = block_update.iter().copied().fold(0.0, f64::max);

            report.newton_iterations = iter + 1;
            report.last_update_cm = largest;
            report.contacts = diag.contacts;
            report.max_penetration_cm = diag.max_penetration;
            if !largest.is_finite() {
                return Err(ModelError::Diverged {
                    time_s: self.time,
                    reason: "non-finite update".into(),
                });
            }
            let tol = self.settings.newton_tolerance_cm;
            // The error estimate per block (tongue, jaw, hyoid): a stale matrix can leave
            // a soft mode of a bone converging slowly behind updates dominated by the
            // tongue's fast-converging ones, which a single contraction would hide.
            let mut error: f64 = 0.0;
            for b in 0..BLOCKS {
                let update = block_update[b];
                let eta = if previous_block_update[b].is_finite() {
                    let theta = update / previous_block_update[b];
                    if theta < 1.0 {
                        self.newton_rate[b] = theta / (1.0 - theta);
                        self.newton_rate[b]
                    } else {
                        f64::INFINITY
                    }
                } else if update > 10.0 * tol {
                    // First update of the step (or after a refactorisation): never trusted
                    // when large...
                    f64::INFINITY
                } else {
                    // ... otherwise the rate seen before, raised towards 1 for caution.
                    self.newton_rate[b].max(1e-3).powf(0.8)
                };
                // Updates far below the tolerance are converged whatever their ratio.
                if update > NEGLIGIBLE_UPDATE * tol {
                    error = error.max(eta * update);
                }
            }
            previous_block_update = block_update;
            report.newton_error_cm = error;
            if report.newton_error_cm <= tol {
                report.converged = true;
                break;
            }
            if !refactor && largest > self.settings.min_contraction * previous_update {
                self.factor_valid = false;
            }
            previous_update = largest;
        }
        if !report.converged {
            // Not converged within the iteration budget: refresh the matrix next step.
            self.factor_valid = false;
        }
        self.steps_since_factor += 1;
        // Commit: the Maxwell branches are advanced with the final lengths.
        sys.dofs.expand(&self.q_new, &mut self.x);
        {
            let maxwell = maxwell_history(&self.maxwell, &self.fibre_length, h);
            for (fi, f) in body.fibres.iter().enumerate() {
                let length = f.length(&self.x);
                self.length_new[fi] = length;
                self.maxwell_new[fi] = if f.muscle == usize::MAX {
                    0.0
                } else {
                    maxwell
                        .force_at(fi, super::params::maxwell_scale(f.weight), length)
                        .0
                };
            }
        }
        self.maxwell.rotate_right(1);
        self.maxwell[0].copy_from_slice(&self.maxwell_new);
        self.fibre_length.rotate_right(1);
        self.fibre_length[0].copy_from_slice(&self.length_new);
        self.q.rotate_right(1);
        self.q[0].copy_from_slice(&self.q_new);
        self.xh.rotate_right(1);
        self.xh[0].copy_from_slice(&self.x);
        self.time += h;
        Ok(report)
    }
}
