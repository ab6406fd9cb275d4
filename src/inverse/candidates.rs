//! Per-frame codebook candidates and the dynamic-programming path through them.

use rayon::prelude::*;

use super::{InversionSettings, Problem};
use crate::analysis::Track;
use crate::codebook::N_FORMANTS;

/// The candidates of one frame: codebook entry indices, nearest first, with their acoustic
/// cost. Empty for frames that are unvoiced or lack F1-F3.
#[derive(Debug, Clone, Default)]
pub struct FrameCandidates {
    pub entries: Vec<usize>,
    pub costs: Vec<f64>,
}

/// A frame is inverted when it is voiced and F1-F3 are measured.
pub fn usable(frame: &crate::analysis::Frame) -> bool {
    frame.voiced
        && frame.formants_hz[..3]
            .iter()
            .all(|f| f.is_some_and(|v| v > 0.0))
}

/// Weighted squared relative misfit of model formants against measured ones.
pub fn formant_cost(
    model_hz: &[f64; N_FORMANTS],
    measured_hz: &[Option<f64>; N_FORMANTS],
    weights: &[f64; N_FORMANTS],
) -> f64 {
    let mut c = 0.0;
    for k in 0..N_FORMANTS {
        if let Some(m) = measured_hz[k] {
            let r = (model_hz[k] - m) / m;
            c += weights[k] * r * r;
        }
    }
    c
}

/// k nearest codebook entries of every usable frame (parallel over frames; results in frame
/// order).
pub fn frame_candidates(
    problem: &Problem<'_>,
    track: &Track,
    settings: &InversionSettings,
) -> Vec<FrameCandidates> {
    track
        .frames
        .par_iter()
        .map(|f| {
            if !usable(f) {
                return FrameCandidates::default();
            }
            let q = [
                f.formants_hz[0].unwrap_or(0.0),
                f.formants_hz[1].unwrap_or(0.0),
                f.formants_hz[2].unwrap_or(0.0),
            ];
            let found = problem.index.knn(q, settings.candidates);
            let mut out = FrameCandidates::default();
            for (e, _) in found {
                let entry = problem.codebook.entry(e);
                let mut model = [0.0; N_FORMANTS];
                for (m, v) in model.iter_mut().zip(entry.formants) {
                    *m = *v as f64;
                }
                out.entries.push(e);
                out.costs.push(formant_cost(
                    &model,
                    &f.formants_hz,
                    &settings.formant_weights,
                ));
            }
            out
        })
        .collect()
}

fn jump_cost(problem: &Problem<'_>, a: usize, b: usize, scale: f64) -> f64 {
    let ea = problem.codebook.entry(a);
    let eb = problem.codebook.entry(b);
    let mut s = 0.0;
    for &p in &problem.jump_points {
        let pa = ea.point(p);
        let pb = eb.point(p);
        s += ((pa[0] - pb[0]) as f64).powi(2) + ((pa[1] - pb[1]) as f64).powi(2);
    }
    scale * s / problem.jump_points.len().max(1) as f64
}

/// The minimum-cost path (Viterbi) over the candidates of the usable frames: one codebook
/// entry per frame (`None` where the frame has no candidates). Across an unvoiced gap of `g`
/// frames the jump price is divided by `g + 1`: the articulators had that long to move.
pub fn best_path(
    problem: &Problem<'_>,
    track: &Track,
    cands: &[FrameCandidates],
    settings: &InversionSettings,
) -> Vec<Option<usize>> {
    let n = track.frames.len();
    let mut path = vec![None; n];
    let frames: Vec<usize> = (0..n).filter(|&i| !cands[i].entries.is_empty()).collect();
    if frames.is_empty() {
        return path;
    }
    // cost[j], back[t][j] over the usable frames only.
    let mut cost: Vec<f64> = cands[frames[0]].costs.clone();
    let mut back: Vec<Vec<usize>> = vec![Vec::new()];
    for w in frames.windows(2) {
        let (prev, cur) = (w[0], w[1]);
        let gap = (cur - prev) as f64;
        let scale = settings.jump_weight_per_mm2 / gap;
        let pc = &cands[prev];
        let cc = &cands[cur];
        let (new_cost, arg): (Vec<f64>, Vec<usize>) = cc
            .entries
            .par_iter()
            .zip(&cc.costs)
            .map(|(&e, &c)| {
                let mut best = f64::INFINITY;
                let mut arg = 0;
                for (i, &pe) in pc.entries.iter().enumerate() {
                    let v = cost[i] + jump_cost(problem, pe, e, scale);
                    // Strict '<': ties go to the earlier (nearer) candidate.
                    if v < best {
                        best = v;
                        arg = i;
                    }
                }
                (best + c, arg)
            })
            .unzip();
        cost = new_cost;
        back.push(arg);
    }
    let mut j = cost
        .iter()
        .enumerate()
        .fold(
            (0, f64::INFINITY),
            |(bj, bv), (i, &v)| if v < bv { (i, v) } else { (bj, bv) },
        )
        .0;
    for t in (0..frames.len()).rev() {
        path[frames[t]] = Some(cands[frames[t]].entries[j]);
        if t > 0 {
            j = back[t][j];
        }
    }
    path
}
