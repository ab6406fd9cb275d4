//! One Gauss-Newton step of the activation refinement as a bounded quadratic programme,
//! solved by clarabel.
//!
//! Variables: the activation change `d` of the free muscles. Objective (dimensionless):
//!
//! ```text
//!   sum_k w_k ((F_k + J_k d - M_k) / M_k)^2            formant misfit, relative, linearised
//! + lambda_prev * |a + d - a_prev|^2                     continuity with the previous frame
//! + lambda_effort * |a + d|^2                            small effort
//! + lambda_anchor * |P + G d - P_anchor|^2 / 4           shape anchor (optional)
//! ```
//!
//! The shape anchor keeps the tongue points `P` (T1-T4, mm; `G` their sensitivity to the
//! activations) near an anchor shape: of the many activation changes that fit the formants
//! equally well, the one that moves the tongue least is preferred.
//!
//! subject to `lo <= a + d <= hi` (the muscles' ranges; an antagonist locked out has
//! `hi = 0`) and the trust region `|d_j| <= radius`. Both are boxes, written for clarabel as
//! the linear inequalities `d <= u`, `-d <= -l` on the non-negative cone. Optionally one more
//! row keeps the jaw out of the upper teeth: `rise . d <= headroom` ([`JawLimit`]).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};

use super::InverseError;
use crate::codebook::N_FORMANTS;

/// A linearised misfit at one iterate.
#[derive(Debug, Clone)]
pub struct StepProblem<'a> {
    /// Current activations of the free muscles.
    pub current: &'a [f64],
    /// Previous frame's activations of the free muscles (`None` at a segment start).
    pub previous: Option<&'a [f64]>,
    /// Lower/upper bounds of the free muscles.
    pub lower: &'a [f64],
    /// Upper bounds of the free muscles (0 for an antagonist locked out).
    pub upper: &'a [f64],
    /// Model formants at the iterate and measured ones (Hz); measured `None` is skipped.
    pub model_hz: [f64; N_FORMANTS],
    /// Measured F1-F4 (Hz) the step fits, as the path reads the frame.
    pub measured_hz: [Option<f64>; N_FORMANTS],
    /// dF_k/da_j, one row per free muscle.
    pub jacobian: &'a [[f64; N_FORMANTS]],
    /// Weights of the relative F1-F4 misfits ([`super::InversionSettings::formant_weights`]).
    pub weights: [f64; N_FORMANTS],
    /// Weight of the continuity term (unused when `previous` is `None`).
    pub lambda_previous: f64,
    /// Weight of the effort term (pulls activations to 0).
    pub lambda_effort: f64,
    /// Trust region: largest change of one activation in the step (activation units).
    pub radius: f64,
    /// Shape anchor term (`None`: no anchor).
    pub anchor: Option<Anchor<'a>>,
    /// The teeth: the linearised rise of the lower incisor tip stays within this headroom
    /// (`None`: no limit).
    pub jaw_limit: Option<JawLimit<'a>>,
}

/// The linearised tooth limit of a step: `rise . d <= headroom_cm`.
#[derive(Debug, Clone)]
pub struct JawLimit<'a> {
    /// How far (cm) the lower incisor tip may still rise (0 when it is at or through the
    /// teeth: it may not rise further).
    pub headroom_cm: f64,
    /// d(incisor tip height)/da_j (cm per activation unit), one per free muscle.
    pub rise_cm: &'a [f64],
}

/// Coordinates of the anchored points: x and y of T1-T4 (mm).
pub const ANCHOR_DIM: usize = 8;

/// The shape anchor of a step: weight per mm² of the mean squared displacement of the four
/// points from the anchor.
#[derive(Debug, Clone)]
pub struct Anchor<'a> {
    /// Current points minus anchor points (mm).
    pub offset_mm: [f64; ANCHOR_DIM],
    /// dP/da_j (mm per activation unit), one row per free muscle.
    pub jacobian: &'a [[f64; ANCHOR_DIM]],
    /// Weight per mm² of the mean squared displacement of the four points.
    pub weight: f64,
}

impl Anchor<'_> {
    /// Anchor term for a point offset (mm).
    pub fn value(&self, offset_mm: &[f64; ANCHOR_DIM]) -> f64 {
        self.weight * offset_mm.iter().map(|v| v * v).sum::<f64>() / 4.0
    }

    /// Offset predicted linearly after the activation change `delta`.
    pub fn predicted_offset(&self, delta: &[f64]) -> [f64; ANCHOR_DIM] {
        let mut o = self.offset_mm;
        for (row, &d) in self.jacobian.iter().zip(delta) {
            for (v, g) in o.iter_mut().zip(row) {
                *v += g * d;
            }
        }
        o
    }
}

/// How the QP ended (clarabel's status, folded).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatus {
    /// Solved to clarabel's accuracy.
    Solved,
    /// Solved to clarabel's reduced accuracy.
    AlmostSolved,
    /// Stopped at the iteration limit (100) or the time limit.
    MaxIterations,
    /// Any other clarabel status (numerical error, insufficient progress, infeasibility).
    NumericalError,
}

/// The step and the objective's predicted value.
#[derive(Debug, Clone)]
pub struct QpStep {
    /// How clarabel ended.
    pub status: QpStatus,
    /// Activation change of each free muscle (order of [`StepProblem::current`]), clamped
    /// into the bounds and the trust region; 0 where the solver gave no finite value.
    pub delta: Vec<f64>,
    /// Linearised objective at `d` (same units as [`objective`]).
    pub predicted: f64,
}

/// Value of the objective for given model formants and activations, the anchor term (if
/// any) linearised from the activation change `a - current`.
pub fn objective(p: &StepProblem<'_>, model_hz: &[f64; N_FORMANTS], a: &[f64]) -> f64 {
    let offset = p.anchor.as_ref().map(|an| {
        let delta: Vec<f64> = a.iter().zip(p.current).map(|(x, c)| x - c).collect();
        an.predicted_offset(&delta)
    });
    objective_with_offset(p, model_hz, a, offset.as_ref())
}

/// Value of the (nonlinear) objective for given model formants, activations and anchor
/// offset of the points (mm; ignored without an anchor).
pub fn objective_with_offset(
    p: &StepProblem<'_>,
    model_hz: &[f64; N_FORMANTS],
    a: &[f64],
    anchor_offset_mm: Option<&[f64; ANCHOR_DIM]>,
) -> f64 {
    let mut v = 0.0;
    for k in 0..N_FORMANTS {
        if let Some(m) = p.measured_hz[k] {
            let r = (model_hz[k] - m) / m;
            v += p.weights[k] * r * r;
        }
    }
    if let Some(prev) = p.previous {
        v += p.lambda_previous
            * a.iter()
                .zip(prev)
                .map(|(x, y)| (x - y).powi(2))
                .sum::<f64>();
    }
    if let (Some(an), Some(o)) = (&p.anchor, anchor_offset_mm) {
        v += an.value(o);
    }
    v + p.lambda_effort * a.iter().map(|x| x * x).sum::<f64>()
}

/// Solve the step QP.
pub fn solve_step(p: &StepProblem<'_>) -> Result<QpStep, InverseError> {
    let n = p.current.len();
    if p.jacobian.len() != n
        || p.lower.len() != n
        || p.upper.len() != n
        || p.anchor.as_ref().is_some_and(|a| a.jacobian.len() != n)
        || p.jaw_limit.as_ref().is_some_and(|j| j.rise_cm.len() != n)
    {
        return Err(InverseError::Settings("QP dimensions disagree".into()));
    }
    // Dense normal equations: P = 2 (J~' W J~ + (lp + le) I), q = 2 (J~' W r + ...).
    let mut pm = vec![vec![0.0; n]; n];
    let mut q = vec![0.0; n];
    for k in 0..N_FORMANTS {
        let Some(m) = p.measured_hz[k] else { continue };
        let w = p.weights[k];
        let r = (p.model_hz[k] - m) / m;
        for i in 0..n {
            let ji = p.jacobian[i][k] / m;
            q[i] += 2.0 * w * ji * r;
            for j in i..n {
                pm[i][j] += 2.0 * w * ji * p.jacobian[j][k] / m;
            }
        }
    }
    let lp = if p.previous.is_some() {
        p.lambda_previous
    } else {
        0.0
    };
    for i in 0..n {
        pm[i][i] += 2.0 * (lp + p.lambda_effort);
        if let Some(prev) = p.previous {
            q[i] += 2.0 * lp * (p.current[i] - prev[i]);
        }
        q[i] += 2.0 * p.lambda_effort * p.current[i];
    }
    if let Some(an) = &p.anchor {
        let w = an.weight / 4.0;
        let dot = |a: &[f64; ANCHOR_DIM], b: &[f64; ANCHOR_DIM]| -> f64 {
            a.iter().zip(b).map(|(x, y)| x * y).sum()
        };
        for (i, (gi, row)) in an.jacobian.iter().zip(pm.iter_mut()).enumerate() {
            q[i] += 2.0 * w * dot(gi, &an.offset_mm);
            for (gj, v) in an.jacobian.iter().zip(row.iter_mut()).skip(i) {
                *v += 2.0 * w * dot(gi, gj);
            }
        }
    }
    // Upper triangle in CSC.
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..n {
        for (i, row) in pm.iter().enumerate().take(j + 1) {
            if row[j] != 0.0 {
                rowval.push(i);
                nzval.push(row[j]);
            }
        }
        colptr.push(rowval.len());
    }
    let pcsc = CscMatrix::new(n, n, colptr, rowval, nzval);
    // Box as 2n inequalities: d_j <= u_j and -d_j <= -l_j.
    let mut b = Vec::with_capacity(2 * n);
    let mut l = vec![0.0; n];
    let mut u = vec![0.0; n];
    for j in 0..n {
        l[j] = (p.lower[j] - p.current[j]).max(-p.radius).min(0.0);
        u[j] = (p.upper[j] - p.current[j]).min(p.radius).max(0.0);
    }
    b.extend_from_slice(&u);
    b.extend(l.iter().map(|v| -v));
    // The tooth limit as one more row: rise . d <= headroom.
    let jaw = p.jaw_limit.as_ref();
    if let Some(j) = jaw {
        b.push(j.headroom_cm.max(0.0));
    }
    let rows = b.len();
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..n {
        rowval.push(j);
        nzval.push(1.0);
        rowval.push(n + j);
        nzval.push(-1.0);
        if let Some(r) = jaw.map(|jl| jl.rise_cm[j]).filter(|r| *r != 0.0) {
            rowval.push(2 * n);
            nzval.push(r);
        }
        colptr.push(rowval.len());
    }
    let acsc = CscMatrix::new(rows, n, colptr, rowval, nzval);
    let cones = [NonnegativeConeT(rows)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(100)
        .build()
        .map_err(|e| InverseError::Settings(format!("clarabel settings: {e:?}")))?;
    let mut solver = DefaultSolver::new(&pcsc, &q, &acsc, &b, &cones, settings)
        .map_err(|e| InverseError::Settings(format!("clarabel problem: {e:?}")))?;
    solver.solve();
    let status = match solver.solution.status {
        SolverStatus::Solved => QpStatus::Solved,
        SolverStatus::AlmostSolved => QpStatus::AlmostSolved,
        SolverStatus::MaxIterations | SolverStatus::MaxTime => QpStatus::MaxIterations,
        _ => QpStatus::NumericalError,
    };
    // Clamp into the box: an interior-point solution sits a hair inside or outside it.
    let delta: Vec<f64> = solver
        .solution
        .x
        .iter()
        .enumerate()
        .map(|(j, &d)| {
            if d.is_finite() {
                d.clamp(l[j], u[j])
            } else {
                0.0
            }
        })
        .collect();
    let mut lin = p.model_hz;
    for (row, &d) in p.jacobian.iter().zip(&delta) {
        for k in 0..N_FORMANTS {
            lin[k] += row[k] * d;
        }
    }
    let a: Vec<f64> = p.current.iter().zip(&delta).map(|(x, d)| x + d).collect();
    let predicted = objective(p, &lin, &a);
    Ok(QpStep {
        status,
        delta,
        predicted,
    })
}

/// Reference solver for tests: projected gradient descent on the same box QP (slow, simple).
pub fn solve_step_reference(p: &StepProblem<'_>, iterations: usize) -> Vec<f64> {
    let n = p.current.len();
    let mut l = vec![0.0; n];
    let mut u = vec![0.0; n];
    for j in 0..n {
        l[j] = (p.lower[j] - p.current[j]).max(-p.radius).min(0.0);
        u[j] = (p.upper[j] - p.current[j]).min(p.radius).max(0.0);
    }
    let f = |d: &[f64]| {
        let mut lin = p.model_hz;
        for (row, &x) in p.jacobian.iter().zip(d) {
            for k in 0..N_FORMANTS {
                lin[k] += row[k] * x;
            }
        }
        let a: Vec<f64> = p.current.iter().zip(d).map(|(x, y)| x + y).collect();
        objective(p, &lin, &a)
    };
    let mut d = vec![0.0; n];
    let mut step = 1e-3;
    let mut fd = f(&d);
    for _ in 0..iterations {
        // Numerical gradient (quadratic: central differences are exact up to round-off).
        let mut g = vec![0.0; n];
        for j in 0..n {
            let mut dp = d.clone();
            let mut dm = d.clone();
            dp[j] += 1e-6;
            dm[j] -= 1e-6;
            g[j] = (f(&dp) - f(&dm)) / 2e-6;
        }
        loop {
            let trial: Vec<f64> = (0..n)
                .map(|j| (d[j] - step * g[j]).clamp(l[j], u[j]))
                .collect();
            let ft = f(&trial);
            if ft <= fd {
                d = trial;
                fd = ft;
                step *= 1.5;
                break;
            }
            step *= 0.5;
            if step < 1e-14 {
                return d;
            }
        }
    }
    d
}
