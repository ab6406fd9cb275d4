//! Cross-validated affine correction of the tongue region over a speaker folder.
//!
//! The palate similarity ([`super::align`]) maps vtinv's speaker onto the recorded one without
//! touching pellet data. What it cannot remove is a systematic offset of the *estimates* of
//! one speaker (e.g. a tongue tip placed too high in every task). The field removes it with a
//! per-speaker linear map fitted on calibration data; here that map is one 2-D affine map of the
//! tongue region (T1-T4 together), fitted by least squares from the estimated to the measured
//! positions of the **other** tasks of the folder and applied to the task being scored
//! (leave one task out). No task is ever scored with a map fitted on its own frames.
//!
//! Jaw and lip pellets are scored as they are (the correction is of the tongue region only).

use serde::Serialize;

use super::align::{fit_affine, tongue_point_pairs, Affine};
use super::score::{score, ScoreReport, ScoreSettings};
use super::xrmb::{Pellet, PelletTrack, Point, Txy};
use super::EvalError;

/// A task scored after the affine correction fitted on the other tasks.
#[derive(Debug, Clone, Serialize)]
pub struct CrossValidatedScore {
    /// Tasks the correction was fitted on (all but this one).
    pub calibration_tasks: usize,
    /// Tongue-pellet frames (T1-T4 positions) the correction was fitted on.
    pub calibration_points: usize,
    /// The map `p ↦ A·p + b` (A row-major, b in mm), estimate (recorded frame) → measured.
    pub a: [[f64; 2]; 2],
    /// The offset `b` (x, y), mm.
    pub b_mm: [f64; 2],
    /// Scores of this task with its tongue pellets corrected.
    pub scores: ScoreReport,
}

/// One task of a folder: its name, the estimate in the recorded frame (after the palate
/// alignment, cm) and the measured pellets.
#[derive(Debug, Clone, Copy)]
pub struct FolderTaskData<'a> {
    /// Task name (e.g. `tp001`), named in errors.
    pub task: &'a str,
    /// Estimated tracks in the recorded frame, cm (as [`Evaluation::aligned`]).
    ///
    /// [`Evaluation::aligned`]: super::run::Evaluation::aligned
    pub aligned: &'a [PelletTrack],
    /// The task's measured `.txy` (cm, s).
    pub measured: &'a Txy,
}

/// The tracks with the tongue pellets mapped by `map` (jaw and lips as they are).
fn corrected(tracks: &[PelletTrack], map: &Affine) -> Vec<PelletTrack> {
    tracks
        .iter()
        .map(|t| {
            if Pellet::TONGUE.contains(&t.pellet) {
                PelletTrack {
                    pellet: t.pellet,
                    times_s: t.times_s.clone(),
                    points: map.apply_track(&t.points),
                }
            } else {
                t.clone()
            }
        })
        .collect()
}

/// Score every task of `tasks` with the tongue-region affine correction fitted on all the
/// other tasks. Needs at least two tasks; a task whose complement has too few points for the
/// fit (fewer than 3, or collinear) is an error naming it.
pub fn leave_one_task_out(
    tasks: &[FolderTaskData<'_>],
    settings: &ScoreSettings,
) -> Result<Vec<CrossValidatedScore>, EvalError> {
    if tasks.len() < 2 {
        return Err(EvalError::Score(format!(
            "a cross-validated correction needs at least 2 tasks ({} given)",
            tasks.len()
        )));
    }
    let pairs: Vec<(Vec<Point>, Vec<Point>)> = tasks
        .iter()
        .map(|t| tongue_point_pairs(t.aligned, t.measured, settings))
        .collect::<Result<_, _>>()?;
    let mut out = Vec::with_capacity(tasks.len());
    for (i, task) in tasks.iter().enumerate() {
        let mut src = Vec::new();
        let mut dst = Vec::new();
        for (j, (s, d)) in pairs.iter().enumerate() {
            if j != i {
                src.extend_from_slice(s);
                dst.extend_from_slice(d);
            }
        }
        let map = fit_affine(&src, &dst).map_err(|e| {
            EvalError::Score(format!(
                "{}: correction from the other tasks: {e}",
                task.task
            ))
        })?;
        let scores = score(&corrected(task.aligned, &map), task.measured, settings)?;
        out.push(CrossValidatedScore {
            calibration_tasks: tasks.len() - 1,
            calibration_points: src.len(),
            a: map.a,
            b_mm: [10.0 * map.b[0], 10.0 * map.b[1]],
            scores,
        });
    }
    Ok(out)
}
