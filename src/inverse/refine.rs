//! Gauss-Newton refinement of the activations along the initial path, with the real model.

use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use super::candidates::formant_cost;
use super::linearise::{Linearisation, LinearisationWorkspace};
use super::qp::{
    objective_with_offset, solve_step, Anchor, JawLimit, QpStatus, StepProblem, ANCHOR_DIM,
};
use super::{InverseError, InversionSettings, Problem, Progress};
use crate::analysis::Track;
use crate::codebook::{EntryData, N_FORMANTS};
use crate::model::V3;

/// How far (cm) a refinement step's static solve may leave the lower incisor tip through the
/// teeth when the frame started clear of them: the limit is linearised in the QP, so the
/// re-solved jaw can overshoot it a little.
pub const JAW_SLACK_CM: f64 = 0.005;

/// Trials (static solves) of one Gauss-Newton step at most, before the frame gives up on a
/// fresh linearisation. Two until session 18; four with the jaw held after a refusal at the
/// teeth took the mean F1 misfit of arctic_a0007's vowel frames over four codebook seeds from
/// 5.4 to 4.1 % (four without holding the jaw: 4.5 %; README, Inversion → Results).
pub const STEP_TRIALS: usize = 4;

/// One refined frame: the MAP, its static equilibrium and what it produces.
#[derive(Debug, Clone)]
pub struct RefinedFrame {
    /// Index of the frame in the track (0-based).
    pub frame: usize,
    /// The refined activations of every muscle (MAP order, [`Problem::muscle_names`]).
    pub map: Vec<f64>,
    /// Node positions of its static equilibrium (cm, model frame).
    pub positions: Vec<V3>,
    /// Area function, formants and points of that equilibrium, as the codebook evaluates an
    /// entry (model formants, not yet multiplied by the formant scale).
    pub data: EntryData,
    /// Formant part of the objective at the end (weighted squared relative misfit).
    pub formant_cost: f64,
    /// Codebook entry of the initial path at this frame.
    pub entry: usize,
    /// Accepted Gauss-Newton steps.
    pub steps: usize,
    /// Worst QP status met (Solved unless something went wrong).
    pub qp_status: QpStatus,
}

/// Blocks of consecutive frames of the path (the usable ones), at most `block_frames` long.
/// (The track may be the path's reading of the measured one, where a relabelled frame has a
/// formant fewer: the path decides what is refined.)
pub fn blocks(track: &Track, path: &[Option<usize>], block_frames: usize) -> Vec<Vec<usize>> {
    let mut out: Vec<Vec<usize>> = Vec::new();
    let mut cur: Vec<usize> = Vec::new();
    for (t, p) in path.iter().enumerate().take(track.frames.len()) {
        if p.is_some() {
            cur.push(t);
            if cur.len() == block_frames {
                out.push(std::mem::take(&mut cur));
            }
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// Refine every frame of the path. Returns one entry per frame (`None` where nothing was
/// refined: unusable frames, or a frame whose start could not be solved).
pub fn refine_path(
    problem: &Problem<'_>,
    track: &Track,
    path: &[Option<usize>],
    settings: &InversionSettings,
    progress: Progress<'_>,
) -> Result<Vec<Option<RefinedFrame>>, InverseError> {
    let blocks = blocks(track, path, settings.block_frames);
    let total: usize = blocks.iter().map(|b| b.len()).sum();
    let done = AtomicUsize::new(0);
    // Longest blocks first, so that the last block a worker picks up is a short one (the
    // results are placed by frame; the order of work does not change them).
    let mut order: Vec<&Vec<usize>> = blocks.iter().collect();
    order.sort_by_key(|b| std::cmp::Reverse(b.len()));
    let results: Vec<Vec<RefinedFrame>> = order
        .par_iter()
        .map(|b| {
            let r = refine_block(problem, track, path, b, settings);
            let d = done.fetch_add(b.len(), Ordering::Relaxed) + b.len();
            progress("refine", d, total);
            r
        })
        .collect::<Result<_, _>>()?;
    let mut out = vec![None; track.frames.len()];
    for r in results.into_iter().flatten() {
        let t = r.frame;
        out[t] = Some(r);
    }
    Ok(out)
}

fn worse(a: QpStatus, b: QpStatus) -> QpStatus {
    let rank = |s: QpStatus| match s {
        QpStatus::Solved => 0,
        QpStatus::AlmostSolved => 1,
        QpStatus::MaxIterations => 2,
        QpStatus::NumericalError => 3,
    };
    if rank(b) > rank(a) {
        b
    } else {
        a
    }
}

fn refine_block(
    problem: &Problem<'_>,
    track: &Track,
    path: &[Option<usize>],
    frames: &[usize],
    settings: &InversionSettings,
) -> Result<Vec<RefinedFrame>, InverseError> {
    let forward = problem.forward;
    let mut ws = LinearisationWorkspace::new(forward);
    let mut out: Vec<RefinedFrame> = Vec::with_capacity(frames.len());
    let mut carried: Option<Linearisation> = None;
    let free = &problem.free;
    let pick = |map: &[f64]| -> Vec<f64> { free.iter().map(|&i| map[i]).collect() };
    let anchored = AnchoredPoints::new(problem);
    let grid = forward.grid();
    let incisors = forward.model.body.incisor_nodes();
    let jaw_cols = jaw_columns(problem);
    for &t in frames {
        let measured = track.frames[t].formants_hz;
        let entry = path[t].expect("blocks hold path frames");
        let cb_map = problem.codebook.entry(entry).map_f64();
        let prev = out.last();
        let seed = {
            let mut cbf = [0.0; N_FORMANTS];
            let e = problem.codebook.entry(entry);
            for (o, v) in cbf.iter_mut().zip(e.formants) {
                *o = *v as f64;
            }
            formant_cost(&cbf, &measured, &settings.formant_weights)
        };
        // Start: the previous refined frame (continuity, exact warm start) or, at a block
        // start, the path's codebook entry solved from rest (the codebook's build warm-starts
        // within groups, so this equilibrium can differ from the stored entry's).
        let mut state = match prev {
            Some(p) => Some((p.map.clone(), p.positions.clone(), p.data.clone())),
            None => {
                let (d, x) = forward.evaluate_from(&cb_map, None);
                x.filter(|_| d.flags.is_valid())
                    .map(|x| (cb_map.clone(), x, d))
            }
        };
        // Re-seed from the path's entry when it fits the frame much better than carrying on.
        if let (Some(p), Some((_, x, d))) = (prev, state.as_ref()) {
            let carry = formant_cost(&d.formants, &measured, &settings.formant_weights);
            if seed < 0.25 * carry && carry > settings.objective_tolerance {
                let (d2, x2) = forward.evaluate_from(&cb_map, Some(x));
                // A warm-started solve can land in another equilibrium than the entry's:
                // not one deeper through the teeth than the state carried on.
                let limit = grid.jaw_through_teeth_cm(x).max(JAW_SLACK_CM);
                let x2 = x2.filter(|x2| {
                    !settings.keep_jaw_out_of_teeth || grid.jaw_through_teeth_cm(x2) <= limit
                });
                if let Some(x2) = x2.filter(|_| d2.flags.is_valid()) {
                    let c2 = formant_cost(&d2.formants, &measured, &settings.formant_weights);
                    if c2 < carry {
                        state = Some((cb_map.clone(), x2, d2));
                    }
                }
            }
            let _ = p;
        }
        let Some((mut map, mut x, mut data)) = state else {
            continue;
        };
        let prev_free = prev.map(|p| pick(&p.map));
        let anchor_mm = anchored.of_entry(problem, entry);
        let offset_of = |d: &EntryData| anchored.offset(d, &anchor_mm);
        // How far the jaw may be through the teeth after a step: where the frame started (a
        // path entry can be), or the slack of the linearised limit.
        let allowed_through = grid.jaw_through_teeth_cm(&x).max(JAW_SLACK_CM);
        let mut radius = settings.trust_radius;
        let mut steps = 0;
        let mut qp_worst = QpStatus::Solved;
        let mut lower: Vec<f64> = free.iter().map(|&i| problem.lower[i]).collect();
        let mut upper: Vec<f64> = free.iter().map(|&i| problem.upper[i]).collect();
        // The previous frame's linearisation serves the first step of this one (consecutive
        // frames are close); a rejected step with it is retried with a fresh one.
        let mut lin: Option<Linearisation> = carried.take();
        let mut fresh = false;
        let mut step_no = 0;
        while step_no < settings.gauss_newton_steps {
            let cur = pick(&map);
            if formant_cost(&data.formants, &measured, &settings.formant_weights)
                < settings.objective_tolerance
            {
                break;
            }
            if lin.is_none() || (!fresh && step_no > 0) {
                lin = match Linearisation::compute(forward, &mut ws, &x, &map, free) {
                    Ok(l) => Some(l),
                    Err(InverseError::Linearisation(_)) => break,
                    Err(e) => return Err(e),
                };
                fresh = true;
            }
            let l = lin.as_ref().expect("set above");
            lock_antagonists(
                problem,
                &map,
                l,
                &data.formants,
                &measured,
                settings,
                &mut lower,
                &mut upper,
            );
            let anchor_jac = anchored.jacobian(l);
            // The teeth: the lower incisor tip may rise only as far as the occlusion limit,
            // which itself rises or falls as the tip moves forward (the clearance is
            // limit(x) - y; its linearised loss per activation unit is dy - limit' dx).
            let clearance = grid.jaw_clearance_cm(&x);
            let slope = grid.occlusion_limit_slope(grid.lower_incisor_tip(&x).x);
            let rise: Vec<f64> = l
                .d_positions
                .iter()
                .map(|dx| {
                    let tip = (dx[incisors[0]] + dx[incisors[1]]) * 0.5;
                    tip.y - slope * tip.x
                })
                .collect();
            let base = StepProblem {
                current: &cur,
                previous: prev_free.as_deref(),
                lower: &lower,
                upper: &upper,
                model_hz: data.formants,
                measured_hz: measured,
                jacobian: &l.d_formants,
                weights: settings.formant_weights,
                lambda_previous: settings.lambda_previous,
                lambda_effort: settings.lambda_effort,
                radius,
                anchor: (settings.lambda_anchor_per_mm2 > 0.0).then(|| Anchor {
                    offset_mm: offset_of(&data),
                    jacobian: &anchor_jac,
                    weight: settings.lambda_anchor_per_mm2,
                }),
                jaw_limit: settings.keep_jaw_out_of_teeth.then(|| JawLimit {
                    headroom_cm: clearance,
                    rise_cm: &rise,
                }),
            };
            let obj = objective_with_offset(&base, &data.formants, &cur, Some(&offset_of(&data)));
            let mut accepted = None;
            // Up to `STEP_TRIALS` trials; the trust radius shrinks by 0.4 after each refused
            // one, except that the first step refused because it took the jaw through the
            // teeth is tried again at the same radius with the jaw muscles held (see
            // `jaw_columns`), and they stay held for the remaining trials.
            let mut hold_jaw = false;
            let (mut lower_held, mut upper_held) = (lower.clone(), upper.clone());
            for &k in &jaw_cols {
                let a = cur[k].clamp(lower[k], upper[k].max(lower[k]));
                lower_held[k] = a;
                upper_held[k] = a;
            }
            for _trial in 0..STEP_TRIALS {
                let p = if hold_jaw {
                    StepProblem {
                        radius,
                        lower: &lower_held,
                        upper: &upper_held,
                        ..base.clone()
                    }
                } else {
                    StepProblem {
                        radius,
                        ..base.clone()
                    }
                };
                let step = solve_step(&p)?;
                qp_worst = worse(qp_worst, step.status);
                if step.delta.iter().all(|d| d.abs() < 1e-4) {
                    break;
                }
                if settings.skip_unpromising_steps && step.predicted > settings.stall_ratio * obj {
                    break;
                }
                let mut trial = map.clone();
                for (k, &i) in free.iter().enumerate() {
                    trial[i] = (map[i] + step.delta[k]).clamp(problem.lower[i], problem.upper[i]);
                }
                let guess = l.predict_positions(&x, &step.delta);
                let (d2, x2) = forward.evaluate_from(&trial, Some(&guess));
                // A step that takes the jaw (further) through the teeth is not taken.
                let through_teeth = x2.as_ref().is_some_and(|x2| {
                    settings.keep_jaw_out_of_teeth
                        && grid.jaw_through_teeth_cm(x2) > allowed_through
                });
                let x2 = x2.filter(|_| !through_teeth);
                if let Some(x2) = x2.filter(|_| d2.flags.is_valid()) {
                    let obj2 = objective_with_offset(
                        &p,
                        &d2.formants,
                        &pick(&trial),
                        Some(&offset_of(&d2)),
                    );
                    if obj2 < obj {
                        accepted = Some((trial, x2, d2, obj2));
                        break;
                    }
                }
                if through_teeth && !hold_jaw && !jaw_cols.is_empty() {
                    hold_jaw = true;
                    continue;
                }
                radius *= 0.4;
            }
            match accepted {
                Some((trial, x2, d2, obj2)) => {
                    map = trial;
                    x = x2;
                    data = d2;
                    steps += 1;
                    step_no += 1;
                    fresh = false;
                    // Little progress: the model is at its limit here (or a local minimum).
                    if obj2 > settings.stall_ratio * obj {
                        break;
                    }
                }
                None if !fresh => {
                    // Retry this step with a Jacobian of the current iterate.
                    lin = None;
                    radius = settings.trust_radius;
                }
                None => break,
            }
        }
        carried = lin;
        let fc = formant_cost(&data.formants, &measured, &settings.formant_weights);
        out.push(RefinedFrame {
            frame: t,
            map,
            positions: x,
            data,
            formant_cost: fc,
            entry,
            steps,
            qp_status: qp_worst,
        });
    }
    Ok(out)
}

/// Columns (indices into [`Problem::free`]) of the jaw openers and closers (speaker muscle
/// groups `jaw_opener`, `jaw_closer`).
///
/// Why: near occlusion the linearised teeth limit of the QP underestimates how far a step of
/// the jaw muscles raises the jaw, so the step's equilibrium ends through the teeth and is
/// refused; shrinking the step then mostly shrinks the tongue's part of it too. On the /iy/
/// frames of arctic_a0007 that left frames at the path's entry (F1 30 % high with codebook
/// seed 4). Holding the jaw muscles lets the tongue take the step (README, Inversion →
/// Results, session 18).
fn jaw_columns(problem: &Problem<'_>) -> Vec<usize> {
    let muscles = &problem.forward.model.body.muscles;
    problem
        .free
        .iter()
        .enumerate()
        .filter(|(_, &i)| {
            let name = problem.muscle_names.get(i);
            muscles.iter().any(|m| {
                Some(&m.name) == name && (m.group == "jaw_opener" || m.group == "jaw_closer")
            })
        })
        .map(|(k, _)| k)
        .collect()
}

/// The antagonist rule inside a QP: of each pair, a muscle already active keeps its partner
/// at 0; when both are at 0, only the one whose increase lowers the misfit faster may move.
#[allow(clippy::too_many_arguments)]
fn lock_antagonists(
    problem: &Problem<'_>,
    map: &[f64],
    lin: &Linearisation,
    model_hz: &[f64; N_FORMANTS],
    measured: &[Option<f64>; N_FORMANTS],
    settings: &InversionSettings,
    lower: &mut [f64],
    upper: &mut [f64],
) {
    let col = |m: usize| problem.free.iter().position(|&f| f == m);
    // Gradient of the formant misfit with respect to each free muscle.
    let grad = |k: usize| -> f64 {
        let mut g = 0.0;
        for f in 0..N_FORMANTS {
            if let Some(m) = measured[f] {
                let r = (model_hz[f] - m) / m;
                g += 2.0 * settings.formant_weights[f] * r * lin.d_formants[k][f] / m;
            }
        }
        g
    };
    for &(i, j) in &problem.antagonists {
        let (Some(ci), Some(cj)) = (col(i), col(j)) else {
            continue;
        };
        if map[i] > 0.0 && map[i] >= map[j] {
            upper[cj] = 0.0;
            lower[cj] = 0.0;
        } else if map[j] > 0.0 {
            upper[ci] = 0.0;
            lower[ci] = 0.0;
        } else if grad(ci) <= grad(cj) {
            upper[cj] = 0.0;
        } else {
            upper[ci] = 0.0;
        }
    }
}

/// The tongue points of the shape anchor: T1-T4 as codebook points and as model nodes.
struct AnchoredPoints {
    /// Codebook point indices of T1-T4.
    points: [usize; 4],
    /// Model node of each (the named tongue nodes).
    nodes: [usize; 4],
}

impl AnchoredPoints {
    fn new(problem: &Problem<'_>) -> Self {
        let layout = problem.codebook.layout();
        let named = &problem.forward.model.body.named_nodes;
        let pairs = &super::output::MODEL_POINT_NAMES[..4];
        AnchoredPoints {
            points: [0, 1, 2, 3]
                .map(|k| layout.point_index(pairs[k].0).expect("codebook has T1-T4")),
            nodes: [0, 1, 2, 3].map(|k| named[pairs[k].1]),
        }
    }

    /// T1-T4 of a codebook entry (mm, x and y interleaved).
    fn of_entry(&self, problem: &Problem<'_>, entry: usize) -> [f64; ANCHOR_DIM] {
        let e = problem.codebook.entry(entry);
        let mut out = [0.0; ANCHOR_DIM];
        for (k, &p) in self.points.iter().enumerate() {
            let q = e.point(p);
            out[2 * k] = q[0] as f64;
            out[2 * k + 1] = q[1] as f64;
        }
        out
    }

    /// Points of an evaluated shape minus the anchor (mm).
    fn offset(&self, d: &EntryData, anchor: &[f64; ANCHOR_DIM]) -> [f64; ANCHOR_DIM] {
        let mut out = [0.0; ANCHOR_DIM];
        for (k, &p) in self.points.iter().enumerate() {
            out[2 * k] = d.points_mm[p][0] - anchor[2 * k];
            out[2 * k + 1] = d.points_mm[p][1] - anchor[2 * k + 1];
        }
        out
    }

    /// dP/da of the points (mm per activation unit) from the shape sensitivity.
    fn jacobian(&self, lin: &Linearisation) -> Vec<[f64; ANCHOR_DIM]> {
        lin.d_positions
            .iter()
            .map(|dx| {
                let mut row = [0.0; ANCHOR_DIM];
                for (k, &n) in self.nodes.iter().enumerate() {
                    row[2 * k] = 10.0 * dx[n].x;
                    row[2 * k + 1] = 10.0 * dx[n].y;
                }
                row
            })
            .collect()
    }
}
