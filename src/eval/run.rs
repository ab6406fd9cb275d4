//! Evaluating one inversion against one XRMB task (the library side of `vtinv eval`).
//!
//! ## What is fitted on what
//! - **Speaker alignment** (when a `PAL.DAT` is given): the similarity (scale, rotation,
//!   translation) from vtinv's speaker frame to the recorded one is fitted by
//!   [`align_palate`] on the **palate only**: the model palate is the front part of the
//!   speaker's midsagittal hard shell (`model.body.walls[1]`, cm, incisor frame), from the
//!   incisors back to where the shell turns down into the pharynx ([`split_midsagittal_wall`]),
//!   against the recorded `PAL.DAT` outline. With a `PHA.DAT` its two points are added as
//!   correspondences to the model's posterior pharyngeal wall (the rest of the shell). **No
//!   pellet data is used**, so the transform is not fitted on what is scored. The estimate
//!   (model frame) is then mapped into the recorded frame with this transform before scoring.
//!   Without `PAL.DAT` the estimate is scored in the model frame as is (vtinv's frame is the
//!   XRMB one: origin at the upper incisor tip, x anterior along the occlusal plane, y up).
//! - **Nothing else is fitted** for a task on its own: no affine correction of the tongue
//!   region, no time offset. Over a speaker folder (`eval --dir`) each task is *also* scored
//!   after a tongue-region affine correction fitted on the other tasks only
//!   ([`super::calibrate`], leave one task out), reported next to the uncorrected scores.
//!   Estimates are resampled linearly to the XRMB frame times ([`mod@super::score`]) and
//!   only the frames where both exist are scored (so different durations score the overlap).
//!
//! ## Figures
//! Per pellet and dimension RMSE (mm), bias (mm) and Pearson r; per pellet the RMS Euclidean
//! error and mean Euclidean distance ([`ScoreReport`]). When the estimate carries tongue
//! outlines (an inversion run in-process: the midsagittal tongue surface of each static frame)
//! the distance of the measured T1-T4 to the estimated outline is reported too
//! ([`outline_distances`]); an `invert --out` JSON has no outlines, so that figure is then left
//! out with a note.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::align::{align_palate, AlignSettings, Alignment};
use super::score::{
    outline_distances, score, score_uncertainty, OutlineScore, PelletUncertainty, ScoreReport,
    ScoreSettings, SpreadTrack,
};
use super::xrmb::{Pellet, PelletTrack, Point, Txy};
use super::EvalError;
use crate::inverse::Inversion;
use crate::model::mesh::{tongue_node, RAYS, RINGS};
use crate::model::Model;

/// Ends of the audio (or estimate) and of the `.txy` may differ by this much without a
/// warning, s.
pub const DURATION_TOLERANCE_S: f64 = 0.05;

/// Largest |time| of an `invert --out` frame that is read (s).
const MAX_ESTIMATE_TIME_S: f64 = 1e6;
/// Largest |coordinate| of an `invert --out` point that is read (mm): 1 m, as in XRMB files.
const MAX_ESTIMATE_COORD_MM: f64 = 1000.0;

/// An estimate to score, in the **model frame** (cm, s).
#[derive(Debug, Clone, Default)]
pub struct Estimate {
    /// One track per pellet the estimate has (T1-T4, MNI, MNM, UL, LL when present).
    pub tracks: Vec<PelletTrack>,
    /// Tongue outlines (midsagittal upper surface, cm) at increasing times, when known.
    pub outlines: Option<(Vec<f64>, Vec<Vec<Point>>)>,
    /// The shape uncertainty of each pellet that has one (`invert`'s per-frame
    /// `uncertainty`), cm; empty when the estimate has none.
    pub spreads: Vec<SpreadTrack>,
}

/// Per pellet present in any frame's map, its values over the frames (`convert`ed from mm to
/// cm), `None` in frames without it.
fn per_pellet<V, W>(
    maps: &[Option<&BTreeMap<String, V>>],
    convert: impl Fn(&V) -> W,
) -> Vec<(Pellet, Vec<Option<W>>)> {
    Pellet::ALL
        .iter()
        .filter(|p| {
            maps.iter()
                .any(|m| m.is_some_and(|m| m.contains_key(p.name())))
        })
        .map(|&p| {
            let values = maps
                .iter()
                .map(|m| m.and_then(|m| m.get(p.name())).map(&convert))
                .collect();
            (p, values)
        })
        .collect()
}

fn spreads_from_frames(
    times: &[f64],
    spreads: &[Option<&BTreeMap<String, f64>>],
) -> Vec<SpreadTrack> {
    per_pellet(spreads, |v| v / 10.0)
        .into_iter()
        .map(|(pellet, spread_cm)| SpreadTrack {
            pellet,
            times_s: times.to_vec(),
            spread_cm,
        })
        .collect()
}

fn tracks_from_points(
    times: &[f64],
    points: &[Option<&BTreeMap<String, [f64; 2]>>],
) -> Vec<PelletTrack> {
    per_pellet(points, |v| [v[0] / 10.0, v[1] / 10.0])
        .into_iter()
        .map(|(pellet, points)| PelletTrack {
            pellet,
            times_s: times.to_vec(),
            points,
        })
        .collect()
}

/// The midsagittal upper tongue surface (cm) of a configuration: the outer ring of the
/// midsagittal plane, one node per ray. Empty when `x` is too short to hold those nodes (not
/// the positions of a whole model).
pub fn tongue_outline(x: &[crate::model::V3]) -> Vec<Point> {
    (0..RAYS)
        .map(|ray| x.get(tongue_node(1, ray, RINGS - 1)).map(|p| [p.x, p.y]))
        .collect::<Option<Vec<Point>>>()
        .unwrap_or_default()
}

impl Estimate {
    /// The points of an inversion run in-process (`frames[i].points_mm`, mm → cm), with the
    /// tongue outlines of its static frames (a static frame whose positions do not hold the
    /// tongue's nodes has no outline, like a frame without positions).
    pub fn from_inversion(inv: &Inversion) -> Estimate {
        let times: Vec<f64> = inv.frames.iter().map(|f| f.time_s).collect();
        let pts: Vec<Option<&BTreeMap<String, [f64; 2]>>> =
            inv.frames.iter().map(|f| f.points_mm.as_ref()).collect();
        let mut ot = Vec::new();
        let mut ol = Vec::new();
        for (f, x) in inv.frames.iter().zip(&inv.static_positions) {
            if let Some(x) = x {
                let outline = tongue_outline(x);
                if !outline.is_empty() && ot.last().is_none_or(|&t| f.time_s > t) {
                    ot.push(f.time_s);
                    ol.push(outline);
                }
            }
        }
        let spreads: Vec<Option<&BTreeMap<String, f64>>> = inv
            .frames
            .iter()
            .map(|f| f.uncertainty.as_ref().map(|u| &u.points_mm))
            .collect();
        Estimate {
            tracks: tracks_from_points(&times, &pts),
            outlines: (!ot.is_empty()).then_some((ot, ol)),
            spreads: spreads_from_frames(&times, &spreads),
        }
    }

    /// Parse an `invert --out` JSON (only `frames[].time_s`, `frames[].points_mm` and, when
    /// there, `frames[].uncertainty.points_mm` are read); `path` is used in messages.
    pub fn parse_json(text: &str, path: &Path) -> Result<Estimate, EvalError> {
        #[derive(Deserialize)]
        struct File {
            frames: Vec<Frame>,
        }
        #[derive(Deserialize)]
        struct Frame {
            time_s: f64,
            // Read as lists and checked below: serde's `[f64; 2]` reports a third number as
            // "trailing characters" at a column, which names neither frame nor point.
            #[serde(default)]
            points_mm: Option<BTreeMap<String, Vec<f64>>>,
            #[serde(default)]
            uncertainty: Option<Uncertainty>,
        }
        #[derive(Deserialize)]
        struct Uncertainty {
            points_mm: BTreeMap<String, f64>,
        }
        let f: File = serde_json::from_str(text).map_err(|e| {
            EvalError::Score(format!(
                "{}: not a `vtinv invert --out` result: {e}",
                path.display()
            ))
        })?;
        if f.frames.is_empty() {
            return Err(EvalError::Score(format!(
                "{}: the inversion has no frames",
                path.display()
            )));
        }
        let times: Vec<f64> = f.frames.iter().map(|f| f.time_s).collect();
        // Bounds: beyond them a value is corruption, and would reach the scores as inf or NaN.
        if times.iter().any(|t| !(t.abs() <= MAX_ESTIMATE_TIME_S))
            || times.windows(2).any(|w| w[1] <= w[0])
        {
            return Err(EvalError::Score(format!(
                "{}: frame times must be increasing, within {MAX_ESTIMATE_TIME_S} s",
                path.display()
            )));
        }
        let num = crate::error::compact_number;
        let mut points: Vec<Option<BTreeMap<String, [f64; 2]>>> = Vec::new();
        for (i, fr) in f.frames.iter().enumerate() {
            let Some(map) = &fr.points_mm else {
                points.push(None);
                continue;
            };
            let mut out = BTreeMap::new();
            for (key, p) in map {
                let name = crate::error::quoted_input(key);
                let &[x, y] = &p[..] else {
                    return Err(EvalError::Score(format!(
                        "{}: frame {i}: point {name} has {} number(s); a point is [x, y] (mm)",
                        path.display(),
                        p.len()
                    )));
                };
                if !(x.abs() < MAX_ESTIMATE_COORD_MM && y.abs() < MAX_ESTIMATE_COORD_MM) {
                    return Err(EvalError::Score(format!(
                        "{}: frame {i}: point {name} ({}, {}) mm is more than \
                         {MAX_ESTIMATE_COORD_MM} mm from the incisor",
                        path.display(),
                        num(x),
                        num(y)
                    )));
                }
                out.insert(key.clone(), [x, y]);
            }
            points.push(Some(out));
        }
        for (i, fr) in f.frames.iter().enumerate() {
            for (name, v) in fr.uncertainty.iter().flat_map(|u| &u.points_mm) {
                if !(v.is_finite() && (0.0..MAX_ESTIMATE_COORD_MM).contains(v)) {
                    return Err(EvalError::Score(format!(
                        "{}: frame {i}: the uncertainty of {} ({} mm) is not a distance \
                         in [0, {MAX_ESTIMATE_COORD_MM}) mm",
                        path.display(),
                        crate::error::quoted_input(name),
                        num(*v)
                    )));
                }
            }
        }
        let pts: Vec<Option<&BTreeMap<String, [f64; 2]>>> =
            points.iter().map(|p| p.as_ref()).collect();
        let tracks = tracks_from_points(&times, &pts);
        let spreads: Vec<Option<&BTreeMap<String, f64>>> = f
            .frames
            .iter()
            .map(|f| f.uncertainty.as_ref().map(|u| &u.points_mm))
            .collect();
        if tracks.is_empty() {
            return Err(EvalError::Score(format!(
                "{}: no frame has articulatory points (nothing was inverted)",
                path.display()
            )));
        }
        Ok(Estimate {
            tracks,
            outlines: None,
            spreads: spreads_from_frames(&times, &spreads),
        })
    }

    /// Read an `invert --out` JSON.
    pub fn read_json(path: &Path) -> Result<Estimate, EvalError> {
        Estimate::parse_json(&crate::io::read_text(path)?, path)
    }

    /// Earliest and latest time of the tracks, s.
    pub fn span_s(&self) -> Option<[f64; 2]> {
        let a = self
            .tracks
            .iter()
            .filter_map(|t| t.times_s.first())
            .cloned()
            .fold(f64::INFINITY, f64::min);
        let b = self
            .tracks
            .iter()
            .filter_map(|t| t.times_s.last())
            .cloned()
            .fold(f64::NEG_INFINITY, f64::max);
        (a <= b).then_some([a, b])
    }
}

/// Split a midsagittal shell polyline (front to back, then down to the glottis, as
/// `walls.mid` of a speaker) into the palate (from the front to the last point before the
/// shell turns down: the first segment going more down than back starts the pharynx) and the
/// posterior pharyngeal wall (from that point on). Both share the turning point.
pub fn split_midsagittal_wall(wall: &[Point]) -> (Vec<Point>, Vec<Point>) {
    let turn = wall.windows(2).position(|w| {
        let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
        dy < 0.0 && dy.abs() > dx.abs()
    });
    match turn {
        Some(k) => (wall[..=k].to_vec(), wall[k..].to_vec()),
        None => (wall.to_vec(), Vec::new()),
    }
}

/// The model's palate and posterior pharyngeal wall (cm, incisor frame), from the
/// midsagittal shell `model.body.walls[1]`.
pub fn model_palate(model: &Model) -> (Vec<Point>, Vec<Point>) {
    let wall: Vec<Point> = model.body.walls[1]
        .points
        .iter()
        .map(|p| [p.x, p.y])
        .collect();
    split_midsagittal_wall(&wall)
}

/// The recorded speaker's anatomy and the model's, for the alignment.
#[derive(Debug, Clone, Copy)]
pub struct PalateInputs<'a> {
    /// Model palate (cm, model frame), see [`model_palate`].
    pub model_palate: &'a [Point],
    /// Model posterior pharyngeal wall (cm, model frame).
    pub model_pharynx: &'a [Point],
    /// `PAL.DAT` (cm, recorded frame).
    pub recorded_palate: &'a [Point],
    /// `PHA.DAT` (cm, recorded frame), optional.
    pub recorded_pharynx: Option<&'a [Point; 2]>,
}

/// Settings of [`evaluate`].
#[derive(Debug, Clone, Copy, Default)]
pub struct EvalSettings {
    /// Settings of the palate alignment ([`align_palate`]), used when a `PAL.DAT` is given.
    pub align: AlignSettings,
    /// Settings of the scoring (time offset, minimum frames, time window).
    pub score: ScoreSettings,
}

/// The alignment used, with what it was fitted on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlignmentReport {
    /// In words: what was fitted on what.
    pub fitted_on: String,
    /// Scale of the transform, recorded speaker / model (JSON `alignment.scale`).
    pub scale: f64,
    /// Rotation of the transform, degrees counter-clockwise (JSON `alignment.rotation_deg`).
    pub rotation_deg: f64,
    /// mm.
    pub translation_mm: [f64; 2],
    /// The fit itself (transform in cm and radians, palate residuals, ICP iterations): JSON
    /// `alignment.fit`.
    pub fit: Alignment,
}

/// The result of one task, serialised as the `eval --out` report.
#[derive(Debug, Clone, Serialize)]
pub struct Evaluation {
    /// [`TaskFiles::task`] (the `.txy` file stem in `vtinv eval`): JSON `task`.
    pub task: String,
    /// Path of the measured `.txy`: JSON `txy`.
    pub txy: String,
    /// Path of the audio the inversion was run on, if any: JSON `wav`.
    pub wav: Option<String>,
    /// Path of the `invert --out` JSON scored, if any: JSON `estimate`.
    pub estimate: Option<String>,
    /// `None`: no `PAL.DAT`, scored in the model frame.
    pub alignment: Option<AlignmentReport>,
    /// What was fitted on what (also when nothing was).
    pub method: String,
    /// Scores of the estimate in the recorded frame (model frame without `PAL.DAT`), with no
    /// tongue correction: JSON `scores`.
    pub scores: ScoreReport,
    /// Distance of the measured T1-T4 to the estimated tongue outline (when known).
    pub outline_distances: Option<Vec<OutlineScore>>,
    /// What `outline_distances` measures, or why it is absent: JSON `outline_note`.
    pub outline_note: Option<String>,
    /// How well the estimate's shape uncertainty foretold its error, per pellet (in the
    /// recorded frame: the uncertainty scaled by the alignment); `None` when the estimate has
    /// no uncertainty: JSON `uncertainty`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<Vec<PelletUncertainty>>,
    /// Problems that did not stop the scoring (e.g. different durations).
    pub warnings: Vec<String>,
    /// Scores after the tongue-region affine correction fitted on the *other* tasks of a
    /// speaker folder ([`super::calibrate`]); `None` for a single task.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cross_validated: Option<super::calibrate::CrossValidatedScore>,
    /// The measured file (frame times, s; pellets, cm); not serialised.
    #[serde(skip)]
    pub measured: Txy,
    /// The estimate in the recorded frame (after the alignment), cm.
    #[serde(skip)]
    pub aligned: Vec<PelletTrack>,
    /// Its uncertainty in the recorded frame (scaled by the alignment), cm.
    #[serde(skip)]
    pub aligned_spreads: Vec<SpreadTrack>,
}

/// Source files of a task (for the report only).
#[derive(Debug, Clone, Default)]
pub struct TaskFiles {
    /// Task name, named in the report and in warnings.
    pub task: String,
    /// The measured `.txy`.
    pub txy: PathBuf,
    /// The audio the estimate was inverted from, if any.
    pub wav: Option<PathBuf>,
    /// The `invert --out` JSON scored, if any.
    pub estimate: Option<PathBuf>,
    /// Duration of the audio, s, when known (checked against the `.txy`).
    pub audio_duration_s: Option<f64>,
}

const METHOD: &str = "estimates resampled linearly to the XRMB frame times; frames scored where \
    both the measured pellet and the estimate exist (missing data and non-overlapping times \
    skipped); no time offset, no affine correction";

/// Score an estimate (model frame) against a measured `.txy`, aligning the speakers first when
/// `palate` is given. See the module documentation for what is fitted on what.
pub fn evaluate(
    files: &TaskFiles,
    estimate: &Estimate,
    measured: &Txy,
    palate: Option<PalateInputs<'_>>,
    settings: &EvalSettings,
) -> Result<Evaluation, EvalError> {
    let mut warnings = Vec::new();
    let (alignment, method) = match palate {
        Some(p) => {
            let pharynx = match p.recorded_pharynx {
                Some(pha) if p.model_pharynx.len() >= 2 => Some((p.model_pharynx, &pha[..])),
                Some(_) => {
                    warnings.push(
                        "PHA.DAT ignored: the model shell has no pharyngeal part".to_string(),
                    );
                    None
                }
                None => None,
            };
            let a = align_palate(p.model_palate, p.recorded_palate, pharynx, &settings.align)?;
            let fitted_on = format!(
                "similarity (scale, rotation, translation) model -> recorded frame, fitted on \
                 the model palate ({} points of the midsagittal shell) against PAL.DAT ({} \
                 points){}; no pellet data used",
                p.model_palate.len(),
                p.recorded_palate.len(),
                if a.used_pharynx {
                    " and the PHA.DAT points against the model's posterior pharyngeal wall"
                } else {
                    ""
                }
            );
            let method = format!("{fitted_on}; {METHOD}");
            let t = a.transform;
            (
                Some(AlignmentReport {
                    fitted_on,
                    scale: t.scale,
                    rotation_deg: t.rotation_deg(),
                    translation_mm: [10.0 * t.translation[0], 10.0 * t.translation[1]],
                    fit: a,
                }),
                method,
            )
        }
        None => (
            None,
            format!("no PAL.DAT: no speaker alignment, scored in the model frame; {METHOD}"),
        ),
    };
    let aligned: Vec<PelletTrack> = estimate
        .tracks
        .iter()
        .map(|t| PelletTrack {
            pellet: t.pellet,
            times_s: t.times_s.clone(),
            points: match &alignment {
                Some(a) => a.fit.transform.apply_track(&t.points),
                None => t.points.clone(),
            },
        })
        .collect();
    // Durations: the audio (or the estimate) against the measured frames.
    let m_span = match (measured.times_s.first(), measured.times_s.last()) {
        (Some(&a), Some(&b)) => [a, b],
        _ => {
            return Err(EvalError::Score(format!(
                "{}: no frames",
                files.txy.display()
            )))
        }
    };
    let (other, what) = match (files.audio_duration_s, estimate.span_s()) {
        (Some(d), _) => ([0.0, d], "the audio"),
        (None, Some(s)) => (s, "the estimate"),
        (None, None) => ([m_span[0], m_span[1]], "the estimate"),
    };
    let end_differs = (other[1] - m_span[1]).abs() > DURATION_TOLERANCE_S;
    let start_late = other[0] > m_span[0] + DURATION_TOLERANCE_S;
    if end_differs || start_late {
        let a = other[0].max(m_span[0]);
        let b = other[1].min(m_span[1]);
        warnings.push(format!(
            "{}: durations differ: {what} spans {:.3}-{:.3} s, {} spans {:.3}-{:.3} s; scoring \
             the overlap {:.3}-{:.3} s",
            files.task,
            other[0],
            other[1],
            files.txy.display(),
            m_span[0],
            m_span[1],
            a,
            b.max(a)
        ));
    }
    let aligned_spreads: Vec<SpreadTrack> = estimate
        .spreads
        .iter()
        .map(|s| {
            let scale = alignment.as_ref().map_or(1.0, |a| a.fit.transform.scale);
            SpreadTrack {
                pellet: s.pellet,
                times_s: s.times_s.clone(),
                spread_cm: s.spread_cm.iter().map(|v| v.map(|v| v * scale)).collect(),
            }
        })
        .collect();
    let scores = score(&aligned, measured, &settings.score)?;
    let uncertainty = if aligned_spreads.is_empty() {
        None
    } else {
        Some(score_uncertainty(
            &aligned,
            &aligned_spreads,
            measured,
            &settings.score,
        )?)
    };
    let (outline_distances_mm, outline_note) = match &estimate.outlines {
        Some((times, outlines)) => {
            let outlines: Vec<Vec<Point>> = match &alignment {
                Some(a) => outlines
                    .iter()
                    .map(|o| a.fit.transform.apply_all(o))
                    .collect(),
                None => outlines.clone(),
            };
            let d =
                outline_distances(measured, &Pellet::TONGUE, times, &outlines, &settings.score)?;
            (
                Some(d),
                Some(
                    "T1-T4 to the estimated midsagittal tongue surface of the static frames \
                     (interpolated between them), mm"
                        .to_string(),
                ),
            )
        }
        None => (
            None,
            Some(
                "no pellet-to-outline distance: the estimate has no tongue outline (an \
                 `invert --out` JSON holds points only)"
                    .to_string(),
            ),
        ),
    };
    Ok(Evaluation {
        task: files.task.clone(),
        txy: files.txy.display().to_string(),
        wav: files.wav.as_ref().map(|p| p.display().to_string()),
        estimate: files.estimate.as_ref().map(|p| p.display().to_string()),
        alignment,
        method,
        scores,
        outline_distances: outline_distances_mm,
        outline_note,
        uncertainty,
        warnings,
        cross_validated: None,
        measured: measured.clone(),
        aligned,
        aligned_spreads,
    })
}

/// A task of a speaker folder: `NAME.txy` with its `NAME.wav`.
#[derive(Debug, Clone, PartialEq)]
pub struct FolderTask {
    /// Task name: the `.txy` file stem (e.g. `tp001`).
    pub name: String,
    /// Path of `NAME.txy`.
    pub txy: PathBuf,
    /// Path of `NAME.wav` (or `NAME.WAV`).
    pub wav: PathBuf,
}

/// The tasks of a speaker folder: every `*.txy` (sorted by name) with the `.wav` of the same
/// name (`.wav` or `.WAV`). A `.txy` without its `.wav` is an error naming every such file;
/// so is a folder without `.txy` files. ([`folder_listing`] returns those files instead.)
pub fn folder_tasks(dir: &Path) -> Result<Vec<FolderTask>, EvalError> {
    let listing = folder_listing(dir)?;
    if !listing.without_wav.is_empty() {
        let names: Vec<String> = listing
            .without_wav
            .iter()
            .map(|p| p.display().to_string())
            .collect();
        return Err(EvalError::Score(format!(
            "no matching wav for {} (expected the same name with .wav)",
            names.join(", ")
        )));
    }
    Ok(listing.tasks)
}

/// What a speaker folder holds: its tasks, and the `.txy` files without a `.wav`.
#[derive(Debug, Clone)]
pub struct FolderListing {
    /// The `.txy` files that have their `.wav`, sorted by name.
    pub tasks: Vec<FolderTask>,
    /// The `.txy` files without a `.wav` of the same name, sorted.
    pub without_wav: Vec<PathBuf>,
}

/// Every `*.txy` of a speaker folder (sorted by name), with the `.wav` of the same name where
/// there is one. A folder without `.txy` files is an error.
pub fn folder_listing(dir: &Path) -> Result<FolderListing, EvalError> {
    let io = |e: std::io::Error| EvalError::Io(crate::io::IoError::read(dir, e));
    let mut txys: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().is_some_and(|e| e.eq_ignore_ascii_case("txy")))
        .collect();
    txys.sort();
    if txys.is_empty() {
        return Err(EvalError::Score(format!(
            "{}: no .txy files in the folder",
            dir.display()
        )));
    }
    let mut tasks = Vec::new();
    let mut without_wav = Vec::new();
    for txy in txys {
        let name = txy
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        match matching_wav(&txy) {
            Some(wav) => tasks.push(FolderTask { name, txy, wav }),
            None => without_wav.push(txy),
        }
    }
    Ok(FolderListing { tasks, without_wav })
}

/// The `.wav` (or `.WAV`) next to a `.txy`, if it exists.
pub fn matching_wav(txy: &Path) -> Option<PathBuf> {
    ["wav", "WAV"]
        .iter()
        .map(|e| txy.with_extension(e))
        .find(|p| p.is_file())
}

/// The CSV table of `eval --dir`: `task,pellet,dim,rmse_mm,r,n_frames`, one row per task,
/// scored pellet and dimension (x, y) in the order given; r empty when undefined.
pub fn format_csv(reports: &[(&str, &ScoreReport)]) -> String {
    use std::fmt::Write as _;
    let mut s = String::from("task,pellet,dim,rmse_mm,r,n_frames\n");
    for (task, rep) in reports {
        for p in &rep.pellets {
            for (dim, d) in [("x", &p.x), ("y", &p.y)] {
                let _ = writeln!(
                    s,
                    "{},{},{},{:.4},{},{}",
                    task,
                    p.pellet.name(),
                    dim,
                    d.rmse_mm,
                    d.r.map_or(String::new(), |r| format!("{r:.4}")),
                    p.frames
                );
            }
        }
    }
    s
}
