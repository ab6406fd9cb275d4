//! Per-frame codebook candidates and the dynamic-programming path through them.

use rayon::prelude::*;

use super::{InversionSettings, Problem};
use crate::analysis::Track;
use crate::codebook::N_FORMANTS;

/// The candidates of one frame: codebook entry indices, nearest first, with their acoustic
/// cost and the reading of the measured formants that cost is under. Empty for frames that
/// are unvoiced or lack F1-F3.
#[derive(Debug, Clone, Default)]
pub struct FrameCandidates {
    /// Codebook entry indices, nearest in the Bark F1-F3 space first; an outlier frame's
    /// extra entries (other readings, neighbours' candidates) follow.
    pub entries: Vec<usize>,
    /// Formant cost of each entry ([`formant_cost`] under its reading, plus
    /// [`InversionSettings::relabel_penalty`] when that is not [`Reading::AsMeasured`]).
    pub costs: Vec<f64>,
    /// The reading each cost is under, one per entry.
    pub readings: Vec<Reading>,
}

/// How the measured formants of a frame are read. The tracker's typical gross error on
/// rounded back vowels is a lost F2 (F2 close to F1): the F2 and F3 it measures are the
/// tract's F3 and F4. (A spurious-F1 reading, F1 ignored, was tried as well: on
/// arctic_a0007 it was chosen on many frames and the F1 misfit rose from 4 to 17 %.)
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Reading {
    /// F1-F4 are the tract's F1-F4, as tracked.
    #[default]
    AsMeasured,
    /// The tracker lost F2: its F2 and F3 are the tract's F3 and F4, its F4 is ignored and
    /// the tract's F2 counts as not measured.
    LostF2,
}

/// A lost F2 is the tract's F2 merged with its F1 into one peak of the measured spectrum, so
/// the reading is admissible only for entries whose F2 lies at most this far above their F1.
/// Without a limit, on arctic_a0007 16 of the 34 /iy/ frames were read as a lost F2 of
/// 1530-1650 Hz, well clear of F1 (260-290 Hz) and of the measured F2 (2000-2300 Hz), and
/// inverted as rounded vowels (OO at 1): the front vowel's F2 is beyond the model's reach, and
/// the misreading fitted better. A limit of 900 Hz still let a rounded entry 898 Hz above F1
/// take ten of them; 600 Hz keeps the reading for the mid and open back rounded vowels (/o/,
/// /ɔ/: F2 - F1 of 300-450 Hz), not for the model's /u/ (about 730 Hz: F2 1030 Hz at F1
/// 300 Hz, codebooks/README.md). Chosen on arctic_a0007 (session 14); the round trip and the
/// evaluation did not move (README, Inversion → Results).
pub const LOST_F2_MAX_SEPARATION_HZ: f64 = 600.0;

impl Reading {
    /// Every reading, [`Reading::AsMeasured`] first (cost ties go to it).
    pub const ALL: [Reading; 2] = [Reading::AsMeasured, Reading::LostF2];

    /// Whether this reading can explain a frame by model formants `model_hz` (Hz): a lost F2
    /// only by an F2 within [`LOST_F2_MAX_SEPARATION_HZ`] above F1.
    pub fn admits(self, model_hz: &[f64; N_FORMANTS]) -> bool {
        match self {
            Reading::AsMeasured => true,
            Reading::LostF2 => model_hz[1] - model_hz[0] <= LOST_F2_MAX_SEPARATION_HZ,
        }
    }

    /// The measured formants under this reading (`None`: not measured).
    pub fn apply(self, m: &[Option<f64>; N_FORMANTS]) -> [Option<f64>; N_FORMANTS] {
        match self {
            Reading::AsMeasured => *m,
            Reading::LostF2 => [m[0], None, m[1], m[2]],
        }
    }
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
/// order). A frame none of whose candidates explains it (cost above
/// `InversionSettings::outlier_cost`) is an outlier: it also gets the nearest entries under
/// the other [`Reading`]s (each at `relabel_penalty`), and the candidates of the nearest
/// non-outlier frames before and after it, so that continuity can decide there; each
/// candidate of an outlier frame is costed under its best reading.
pub fn frame_candidates(
    problem: &Problem<'_>,
    track: &Track,
    settings: &InversionSettings,
) -> Vec<FrameCandidates> {
    let mut cands = track
        .frames
        .par_iter()
        .map(|f| {
            if !usable(f) {
                return FrameCandidates::default();
            }
            let m = |k: usize| f.formants_hz[k].unwrap_or(0.0);
            let mut out = FrameCandidates::default();
            for (e, _) in problem.index.knn([m(0), m(1), m(2)], settings.candidates) {
                out.entries.push(e);
                out.costs
                    .push(entry_cost(problem, e, f, Reading::AsMeasured, settings));
                out.readings.push(Reading::AsMeasured);
            }
            if is_outlier(&out, settings) {
                // Queries under the lost-F2 reading, the unknown F2 on a small grid.
                let k = settings.candidates.div_ceil(4);
                let mut queries = Vec::new();
                let (lo, hi) = (
                    1.5 * m(0),
                    (0.9 * m(1)).min(m(0) + LOST_F2_MAX_SEPARATION_HZ),
                );
                if hi > lo {
                    for i in 0..4 {
                        queries.push([m(0), lo + (hi - lo) * i as f64 / 3.0, m(1)]);
                    }
                }
                for q in queries {
                    for (e, _) in problem.index.knn(q, k) {
                        if !out.entries.contains(&e) {
                            out.entries.push(e);
                            out.costs.push(f64::INFINITY);
                            out.readings.push(Reading::AsMeasured);
                        }
                    }
                }
                for i in 0..out.entries.len() {
                    let (c, r) = best_reading(problem, out.entries[i], f, settings);
                    out.costs[i] = c;
                    out.readings[i] = r;
                }
            }
            out
        })
        .collect::<Vec<_>>();
    borrow_for_outliers(problem, track, &mut cands, settings);
    cands
}

/// Whether none of a frame's candidates explains it as measured.
fn is_outlier(c: &FrameCandidates, settings: &InversionSettings) -> bool {
    !c.entries.is_empty()
        && c.costs
            .iter()
            .zip(&c.readings)
            .all(|(&v, &r)| r != Reading::AsMeasured || v > settings.outlier_cost)
}

/// Outlier frames also take the candidates of the nearest non-outlier frames before and
/// after them (under their best reading).
fn borrow_for_outliers(
    problem: &Problem<'_>,
    track: &Track,
    cands: &mut [FrameCandidates],
    settings: &InversionSettings,
) {
    let good: Vec<bool> = cands
        .iter()
        .map(|c| !c.entries.is_empty() && !is_outlier(c, settings))
        .collect();
    let mut extra: Vec<(usize, FrameCandidates)> = Vec::new();
    for t in (0..cands.len()).filter(|&t| is_outlier(&cands[t], settings)) {
        let before = (0..t).rev().find(|&i| good[i]);
        let after = (t + 1..cands.len()).find(|&i| good[i]);
        let mut add = FrameCandidates::default();
        for src in [before, after].into_iter().flatten() {
            for &e in &cands[src].entries {
                if cands[t].entries.contains(&e) || add.entries.contains(&e) {
                    continue;
                }
                let (c, r) = best_reading(problem, e, &track.frames[t], settings);
                add.entries.push(e);
                add.costs.push(c);
                add.readings.push(r);
            }
        }
        extra.push((t, add));
    }
    for (t, add) in extra {
        cands[t].entries.extend(add.entries);
        cands[t].costs.extend(add.costs);
        cands[t].readings.extend(add.readings);
    }
}

fn entry_cost(
    problem: &Problem<'_>,
    e: usize,
    frame: &crate::analysis::Frame,
    reading: Reading,
    settings: &InversionSettings,
) -> f64 {
    let entry = problem.codebook.entry(e);
    let mut model = [0.0; N_FORMANTS];
    for (m, v) in model.iter_mut().zip(entry.formants) {
        *m = *v as f64;
    }
    if !reading.admits(&model) {
        return f64::INFINITY;
    }
    let penalty = if reading == Reading::AsMeasured {
        0.0
    } else {
        settings.relabel_penalty
    };
    formant_cost(
        &model,
        &reading.apply(&frame.formants_hz),
        &settings.formant_weights,
    ) + penalty
}

/// The cheapest reading of a frame's formants for an entry (ties: as measured).
fn best_reading(
    problem: &Problem<'_>,
    e: usize,
    frame: &crate::analysis::Frame,
    settings: &InversionSettings,
) -> (f64, Reading) {
    Reading::ALL
        .iter()
        .map(|&r| (entry_cost(problem, e, frame, r, settings), r))
        .fold((f64::INFINITY, Reading::AsMeasured), |a, b| {
            if b.0 < a.0 {
                b
            } else {
                a
            }
        })
}

/// The track as the path reads it: each frame's formants under the reading of its path
/// entry (what the refinement fits).
pub fn read_track(track: &Track, cands: &[FrameCandidates], path: &[Option<usize>]) -> Track {
    let mut out = track.clone();
    for (t, f) in out.frames.iter_mut().enumerate() {
        let Some(e) = path[t] else { continue };
        if let Some(i) = cands[t].entries.iter().position(|&x| x == e) {
            f.formants_hz = cands[t].readings[i].apply(&f.formants_hz);
        }
    }
    out
}

/// The jump points of one codebook entry (as stored, f32 mm), at most [`MAX_JUMP_POINTS`].
type JumpPoints = ([[f32; 2]; MAX_JUMP_POINTS], usize);
const MAX_JUMP_POINTS: usize = 8;

fn jump_points(problem: &Problem<'_>, e: usize) -> JumpPoints {
    // Problem::new sets five (T1-T4, MNI); more would be silently left out of the price.
    debug_assert!(problem.jump_points.len() <= MAX_JUMP_POINTS);
    let entry = problem.codebook.entry(e);
    let mut out = [[0.0f32; 2]; MAX_JUMP_POINTS];
    let n = problem.jump_points.len().min(MAX_JUMP_POINTS);
    for (o, &p) in out.iter_mut().zip(&problem.jump_points) {
        *o = entry.point(p);
    }
    (out, n)
}

/// The jump points of a frame's candidates, point-major (`x[k * n + i]`: point k of candidate
/// i), so that [`CandidatePoints::squared_jumps`] is one pass per point over contiguous arrays
/// (on arctic_a0007 the path search did a third fewer instructions than with one candidate's
/// points at a time).
struct CandidatePoints {
    x: Vec<f32>,
    y: Vec<f32>,
    n: usize,
    points: usize,
}

impl CandidatePoints {
    fn new(problem: &Problem<'_>, entries: &[usize]) -> Self {
        let n = entries.len();
        let points = problem.jump_points.len().min(MAX_JUMP_POINTS);
        let (mut x, mut y) = (vec![0.0; points * n], vec![0.0; points * n]);
        for (i, &e) in entries.iter().enumerate() {
            let (p, _) = jump_points(problem, e);
            for k in 0..points {
                x[k * n + i] = p[k][0];
                y[k * n + i] = p[k][1];
            }
        }
        CandidatePoints { x, y, n, points }
    }

    /// `out[i]` = the summed squared displacement (mm²) of the jump points from candidate i
    /// to `b`. Per candidate the sum runs over the points in order, as a scalar loop would:
    /// the same value to the bit, whatever the vector width.
    fn squared_jumps(&self, b: &JumpPoints, out: &mut [f64]) {
        let n = self.n;
        let out = &mut out[..n];
        for k in 0..self.points {
            let (bx, by) = (b.0[k][0], b.0[k][1]);
            let xs = &self.x[k * n..(k + 1) * n];
            let ys = &self.y[k * n..(k + 1) * n];
            // The first point sets the sum (0 + d is d: the same value as accumulating).
            if k == 0 {
                for i in 0..n {
                    let (dx, dy) = ((xs[i] - bx) as f64, (ys[i] - by) as f64);
                    out[i] = dx * dx + dy * dy;
                }
            } else {
                for i in 0..n {
                    let (dx, dy) = ((xs[i] - bx) as f64, (ys[i] - by) as f64);
                    out[i] += dx * dx + dy * dy;
                }
            }
        }
        if self.points == 0 {
            out.iter_mut().for_each(|s| *s = 0.0);
        }
    }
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
    // The cost of a candidate in the path: its formant cost plus the effort prior.
    let w_effort = settings.path_effort_weight;
    let path_costs = |c: &FrameCandidates| -> Vec<f64> {
        c.entries
            .iter()
            .zip(&c.costs)
            .map(|(&e, &cost)| {
                let effort: f64 = problem
                    .codebook
                    .entry(e)
                    .map
                    .iter()
                    .map(|&a| (a as f64) * (a as f64))
                    .sum();
                cost + w_effort * effort
            })
            .collect()
    };
    // cost[j], back[t][j] over the usable frames only.
    let mut cost: Vec<f64> = path_costs(&cands[frames[0]]);
    let mut back: Vec<Vec<usize>> = vec![Vec::new()];
    for w in frames.windows(2) {
        let (prev, cur) = (w[0], w[1]);
        let gap = (cur - prev) as f64;
        let scale = settings.jump_weight_per_mm2 / gap;
        let pc = &cands[prev];
        let cc = &cands[cur];
        let cc_costs = path_costs(cc);
        // The jump points of the previous frame's candidates, gathered once (the inner loop
        // runs over every pair).
        let prev_points = CandidatePoints::new(problem, &pc.entries);
        let n_points = problem.jump_points.len().max(1) as f64;
        let (new_cost, arg): (Vec<f64>, Vec<usize>) = cc
            .entries
            .par_iter()
            .zip(&cc_costs)
            .map_init(
                || vec![0.0; pc.entries.len()],
                |jumps, (&e, &c)| {
                    prev_points.squared_jumps(&jump_points(problem, e), jumps);
                    let mut best = f64::INFINITY;
                    let mut arg = 0;
                    for (i, &s) in jumps.iter().enumerate() {
                        // The price: `scale` x the mean squared displacement of the jump points.
                        let v = cost[i] + scale * s / n_points;
                        // Strict '<': ties go to the earlier (nearer) candidate.
                        if v < best {
                            best = v;
                            arg = i;
                        }
                    }
                    (best + c, arg)
                },
            )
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
