//! Scoring estimated trajectories against measured XRMB pellets.
//!
//! ## Time alignment
//! Estimates (any time base, s) are resampled to the XRMB frame times by **linear
//! interpolation** between the two bracketing estimate samples; a frame outside the estimate's
//! time span is not scored (no extrapolation), nor is a frame where the measured pellet or one
//! of the two bracketing estimate samples is missing. An estimate time `t` corresponds to the
//! recording time `t + time_offset_s`.
//!
//! ## Figures (per pellet, mm)
//! With `d = estimate − measured` over the scored frames: per dimension (x, y) the RMSE
//! `sqrt(mean(d²))`, the bias `mean(d)` and Pearson's r between estimate and measurement
//! (`None` when either has zero variance); over both dimensions the RMS Euclidean error and the
//! mean Euclidean distance. [`outline_distances`] gives the distance of measured pellets to an
//! estimated outline (e.g. T1-T4 to the tongue surface, as in Panchapagesan & Alwan).

use super::xrmb::{Pellet, PelletTrack, Point, Txy};
use super::EvalError;
use serde::{Deserialize, Serialize};

/// Closest point of a polyline to `p`, and its distance (cm). For an empty polyline returns
/// `(p, +inf)`; a single point is a degenerate polyline.
pub fn closest_point_on_polyline(p: Point, poly: &[Point]) -> (Point, f64) {
    let mut best = (p, f64::INFINITY);
    let mut consider = |q: Point| {
        let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
        if d < best.1 {
            best = (q, d);
        }
    };
    if poly.len() == 1 {
        consider(poly[0]);
    }
    for w in poly.windows(2) {
        let (a, b) = (w[0], w[1]);
        let ab = [b[0] - a[0], b[1] - a[1]];
        let l2 = ab[0] * ab[0] + ab[1] * ab[1];
        let u = if l2 > 0.0 {
            (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        consider([a[0] + u * ab[0], a[1] + u * ab[1]]);
    }
    best
}

/// Distance from a point to a polyline (same unit as the inputs; +inf for an empty polyline).
pub fn point_to_polyline_distance(p: Point, poly: &[Point]) -> f64 {
    closest_point_on_polyline(p, poly).1
}

fn check_times(times: &[f64], what: &str) -> Result<(), EvalError> {
    if times.iter().any(|t| !t.is_finite()) || times.windows(2).any(|w| w[1] <= w[0]) {
        return Err(EvalError::Score(format!(
            "{what}: times must be finite and strictly increasing"
        )));
    }
    Ok(())
}

fn bracket(times: &[f64], t: f64) -> Option<(usize, usize, f64)> {
    let i = times.partition_point(|&x| x <= t);
    if i == 0 {
        return None;
    }
    let j = i - 1;
    if times[j] == t {
        return Some((j, j, 0.0));
    }
    if i == times.len() {
        return None;
    }
    Some((j, i, (t - times[j]) / (times[i] - times[j])))
}

/// Resample a track at `times` (s) by linear interpolation, without extrapolation; `None`
/// outside the track's span or next to a missing sample. The track's times must increase.
pub fn resample_track(track: &PelletTrack, times: &[f64]) -> Vec<Option<Point>> {
    times
        .iter()
        .map(|&t| {
            let (a, b, u) = bracket(&track.times_s, t)?;
            let pa = (*track.points.get(a)?)?;
            let pb = (*track.points.get(b)?)?;
            Some([pa[0] + u * (pb[0] - pa[0]), pa[1] + u * (pb[1] - pa[1])])
        })
        .collect()
}

/// Settings of [`score`] and [`outline_distances`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScoreSettings {
    /// Estimate time `t` is recording time `t + time_offset_s` (default 0).
    pub time_offset_s: f64,
    /// Pellets with fewer scored frames are listed as skipped (default 2).
    pub min_frames: usize,
    /// Only frames with recording time in `[start, end)` (s) are used (default: all). Use it
    /// to keep a calibration part (see [`super::align::fit_affine_correction`]) out of the
    /// scores.
    pub window_s: Option<[f64; 2]>,
}

impl Default for ScoreSettings {
    fn default() -> Self {
        ScoreSettings {
            time_offset_s: 0.0,
            min_frames: 2,
            window_s: None,
        }
    }
}

/// Pairs `(estimate, measured)` of one pellet at the XRMB frames where both exist, inside the
/// estimate's span and the settings' window. Validates the track.
pub fn paired_frames(
    track: &PelletTrack,
    measured: &Txy,
    settings: &ScoreSettings,
) -> Result<Vec<(Point, Point)>, EvalError> {
    let what = format!("estimate of {}", track.pellet.name());
    if track.times_s.len() != track.points.len() {
        return Err(EvalError::Score(format!(
            "{what}: {} times for {} points",
            track.times_s.len(),
            track.points.len()
        )));
    }
    check_times(&track.times_s, &what)?;
    let in_window = |t: f64| settings.window_s.is_none_or(|[a, b]| t >= a && t < b);
    let times: Vec<f64> = measured
        .times_s
        .iter()
        .map(|t| t - settings.time_offset_s)
        .collect();
    let est = resample_track(track, &times);
    Ok(est
        .iter()
        .zip(&measured.frames)
        .zip(&measured.times_s)
        .filter(|(_, &t)| in_window(t))
        .filter_map(|((e, f), _)| Some(((*e)?, f[track.pellet.index()]?)))
        .collect())
}

/// Figures of one dimension of one pellet.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DimScore {
    /// Root mean square error, mm.
    pub rmse_mm: f64,
    /// Mean of estimate − measured, mm.
    pub bias_mm: f64,
    /// Pearson correlation of estimate and measurement; `None` with zero variance.
    pub r: Option<f64>,
}

/// Figures of one pellet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PelletScore {
    /// Which pellet (its name in JSON, e.g. `"T1"`).
    pub pellet: Pellet,
    /// Frames scored (both present, inside the estimate's span).
    pub frames: usize,
    /// Figures of x (anterior), JSON `x`.
    pub x: DimScore,
    /// Figures of y (superior), JSON `y`.
    pub y: DimScore,
    /// RMS of the Euclidean error, mm.
    pub rmse_mm: f64,
    /// Mean Euclidean distance, mm.
    pub mean_distance_mm: f64,
}

/// The result of [`score`], serialisable to JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScoreReport {
    /// Frames of the measured file.
    pub frames_total: usize,
    /// The [`ScoreSettings::time_offset_s`] applied, s.
    pub time_offset_s: f64,
    /// First and last frame time of the measured file, s.
    pub measured_span_s: Option<[f64; 2]>,
    /// Earliest start and latest end of the estimates, in recording time (offset applied), s.
    /// When it differs from `measured_span_s` only the overlap is scored (callers may warn).
    pub estimate_span_s: Option<[f64; 2]>,
    /// One entry per scored pellet, in the order of the estimates (JSON `scores.pellets` of
    /// `eval --out`).
    pub pellets: Vec<PelletScore>,
    /// Pellets with an estimate but fewer than `min_frames` scored frames.
    pub skipped: Vec<Pellet>,
    /// Mean of the available per-dimension r over scored pellets.
    pub mean_r: Option<f64>,
    /// Mean of the per-dimension RMSE over scored pellets, mm.
    pub mean_rmse_mm: Option<f64>,
    /// The same two over T1-T4 only.
    pub tongue_mean_r: Option<f64>,
    /// Mean of the per-dimension RMSE over the scored T1-T4, mm.
    pub tongue_mean_rmse_mm: Option<f64>,
}

/// Relative spread (standard deviation over the largest magnitude) below which a series counts
/// as constant in [`pearson`].
pub const FLAT_RELATIVE_SPREAD: f64 = 1e-12;

/// Pearson correlation; `None` for fewer than 2 values or a series that does not move (see
/// [`FLAT_RELATIVE_SPREAD`]).
pub fn pearson(a: &[f64], b: &[f64]) -> Option<f64> {
    let n = a.len().min(b.len());
    if n < 2 {
        return None;
    }
    let ma = a[..n].iter().sum::<f64>() / n as f64;
    let mb = b[..n].iter().sum::<f64>() / n as f64;
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (x, y) = (a[i] - ma, b[i] - mb);
        sab += x * y;
        saa += x * x;
        sbb += y * y;
    }
    // A series that does not move has no correlation. After resampling, a constant series
    // keeps rounding-level wiggles (about 1e-16 of its size), which would give a random r;
    // anything below a 1e-12 relative spread counts as constant.
    let flat = |s: f64, m: f64, v: &[f64]| {
        let size = v.iter().fold(m.abs(), |acc, x| acc.max(x.abs()));
        !(s > n as f64 * (FLAT_RELATIVE_SPREAD * size).powi(2))
    };
    if flat(saa, ma, &a[..n]) || flat(sbb, mb, &b[..n]) {
        return None;
    }
    Some((sab / (saa * sbb).sqrt()).clamp(-1.0, 1.0))
}

fn dim_score(est: &[f64], meas: &[f64]) -> DimScore {
    let n = est.len() as f64;
    let d: Vec<f64> = est.iter().zip(meas).map(|(e, m)| (e - m) * 10.0).collect();
    DimScore {
        rmse_mm: (d.iter().map(|v| v * v).sum::<f64>() / n).sqrt(),
        bias_mm: d.iter().sum::<f64>() / n,
        r: pearson(est, meas),
    }
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

/// The figures of one pellet from its `(estimate, measured)` pairs (at least one).
fn pellet_score(pellet: Pellet, pairs: &[(Point, Point)]) -> PelletScore {
    let ex: Vec<f64> = pairs.iter().map(|p| p.0[0]).collect();
    let ey: Vec<f64> = pairs.iter().map(|p| p.0[1]).collect();
    let mx: Vec<f64> = pairs.iter().map(|p| p.1[0]).collect();
    let my: Vec<f64> = pairs.iter().map(|p| p.1[1]).collect();
    let n = ex.len();
    let dist: Vec<f64> = (0..n)
        .map(|i| ((ex[i] - mx[i]).powi(2) + (ey[i] - my[i]).powi(2)).sqrt() * 10.0)
        .collect();
    PelletScore {
        pellet,
        frames: n,
        x: dim_score(&ex, &mx),
        y: dim_score(&ey, &my),
        rmse_mm: (dist.iter().map(|d| d * d).sum::<f64>() / n as f64).sqrt(),
        mean_distance_mm: dist.iter().sum::<f64>() / n as f64,
    }
}

/// Mean of the available per-dimension r over `pellets` (T1-T4 only with `only_tongue`).
fn mean_r(pellets: &[PelletScore], only_tongue: bool) -> Option<f64> {
    mean(
        pellets
            .iter()
            .filter(|p| !only_tongue || Pellet::TONGUE.contains(&p.pellet))
            .flat_map(|p| [p.x.r, p.y.r])
            .flatten(),
    )
}

/// Mean of the per-dimension RMSE over `pellets` (T1-T4 only with `only_tongue`), mm.
fn mean_rmse_mm(pellets: &[PelletScore], only_tongue: bool) -> Option<f64> {
    mean(
        pellets
            .iter()
            .filter(|p| !only_tongue || Pellet::TONGUE.contains(&p.pellet))
            .flat_map(|p| [p.x.rmse_mm, p.y.rmse_mm]),
    )
}

/// Scores of several tasks of one speaker taken together: per pellet and dimension, the
/// scored frames of every task are pooled before RMSE and r are computed (r then measures
/// how well the estimate follows the pellet across all the speaker's tasks, as the
/// inversion literature reports it over a test set; [`ScoreReport::tongue_mean_r`] averaged
/// over tasks measures it within each task, where a pellet may move only a few mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PooledScore {
    /// Tasks pooled.
    pub tasks: usize,
    /// One entry per scored pellet, figures over the pooled frames, in [`Pellet::ALL`] order.
    pub pellets: Vec<PelletScore>,
    /// Mean of the available per-dimension pooled r over the scored pellets.
    pub mean_r: Option<f64>,
    /// Mean of the per-dimension pooled RMSE over the scored pellets, mm.
    pub mean_rmse_mm: Option<f64>,
    /// `mean_r` over the scored T1-T4 only.
    pub tongue_mean_r: Option<f64>,
    /// `mean_rmse_mm` over the scored T1-T4 only, mm.
    pub tongue_mean_rmse_mm: Option<f64>,
}

/// [`PooledScore`] of `tasks` (each: the estimated tracks, aligned to the recorded speaker,
/// and the measured `.txy`), with the frames each task's [`score`] would use. A pellet is
/// scored when it has at least `min_frames` frames over all tasks. Errors as [`score`] on a
/// malformed estimate, and when no frame of any task can be scored.
pub fn score_pooled(
    tasks: &[(&[PelletTrack], &Txy)],
    settings: &ScoreSettings,
) -> Result<PooledScore, EvalError> {
    let mut pairs: [Vec<(Point, Point)>; 8] = Default::default();
    let mut present = [false; 8];
    for (estimates, measured) in tasks {
        let mut seen = [false; 8];
        for tr in *estimates {
            let i = tr.pellet.index();
            if std::mem::replace(&mut seen[i], true) {
                return Err(EvalError::Score(format!(
                    "estimate of {} given twice",
                    tr.pellet.name()
                )));
            }
            present[i] = true;
            pairs[i].extend(paired_frames(tr, measured, settings)?);
        }
    }
    let pellets: Vec<PelletScore> = Pellet::ALL
        .into_iter()
        .filter(|p| present[p.index()] && pairs[p.index()].len() >= settings.min_frames.max(1))
        .map(|p| pellet_score(p, &pairs[p.index()]))
        .collect();
    if pellets.is_empty() {
        return Err(EvalError::Score(
            "no frame of any task could be scored (no estimate overlaps its measured data)".into(),
        ));
    }
    Ok(PooledScore {
        tasks: tasks.len(),
        mean_r: mean_r(&pellets, false),
        mean_rmse_mm: mean_rmse_mm(&pellets, false),
        tongue_mean_r: mean_r(&pellets, true),
        tongue_mean_rmse_mm: mean_rmse_mm(&pellets, true),
        pellets,
    })
}

/// The shape uncertainty of one pellet's estimate over time ([`crate::inverse::uncertainty`];
/// cm, in the frame of the estimate it belongs to), `None` where the estimate has none (frames
/// not inverted from their own formants).
#[derive(Debug, Clone, PartialEq)]
pub struct SpreadTrack {
    /// Which pellet.
    pub pellet: Pellet,
    /// Sample times, s (those of the estimate).
    pub times_s: Vec<f64>,
    /// One spread per time, cm.
    pub spread_cm: Vec<Option<f64>>,
}

/// An error is counted as covered by the uncertainty when it is at most this many times the
/// uncertainty (about two standard deviations).
pub const UNCERTAINTY_COVERAGE_FACTOR: f64 = 2.0;

/// How well an estimate's uncertainty foretells its error, over a set of frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UncertaintyScore {
    /// Frames with an estimate, an uncertainty and a measurement.
    pub frames: usize,
    /// Mean uncertainty over them, mm.
    pub mean_uncertainty_mm: f64,
    /// Mean Euclidean error over them, mm.
    pub mean_error_mm: f64,
    /// Fraction of them whose error is at most [`UNCERTAINTY_COVERAGE_FACTOR`] times the
    /// uncertainty.
    pub covered: f64,
    /// Pearson r of uncertainty and error over them (`None` when either does not move).
    pub r: Option<f64>,
}

/// [`UncertaintyScore`] of one pellet (JSON: the pellet's name beside the figures).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PelletUncertainty {
    /// Which pellet.
    pub pellet: Pellet,
    /// Its figures.
    #[serde(flatten)]
    pub score: UncertaintyScore,
}

/// (uncertainty, error) in mm of one pellet at the XRMB frames where the estimate, its
/// uncertainty (both resampled as in [`paired_frames`]) and the measurement exist.
pub fn uncertainty_pairs(
    track: &PelletTrack,
    spread: &SpreadTrack,
    measured: &Txy,
    settings: &ScoreSettings,
) -> Result<Vec<(f64, f64)>, EvalError> {
    let what = format!("uncertainty of {}", track.pellet.name());
    if spread.pellet != track.pellet {
        return Err(EvalError::Score(format!(
            "{what}: given the uncertainty of {} instead",
            spread.pellet.name()
        )));
    }
    if spread.times_s.len() != spread.spread_cm.len() {
        return Err(EvalError::Score(format!(
            "{what}: {} times for {} values",
            spread.times_s.len(),
            spread.spread_cm.len()
        )));
    }
    check_times(&spread.times_s, &what)?;
    if let Some(v) = spread
        .spread_cm
        .iter()
        .flatten()
        .find(|v| !(v.is_finite() && **v >= 0.0))
    {
        return Err(EvalError::Score(format!(
            "{what}: {v} is not a finite distance >= 0"
        )));
    }
    // The spread resampled exactly as the points are (a track whose x is the spread).
    let as_track = PelletTrack {
        pellet: spread.pellet,
        times_s: spread.times_s.clone(),
        points: spread
            .spread_cm
            .iter()
            .map(|v| v.map(|v| [v, 0.0]))
            .collect(),
    };
    let times: Vec<f64> = measured
        .times_s
        .iter()
        .map(|t| t - settings.time_offset_s)
        .collect();
    let (points, spreads) = (
        resample_track(track, &times),
        resample_track(&as_track, &times),
    );
    let in_window = |t: f64| settings.window_s.is_none_or(|[a, b]| t >= a && t < b);
    Ok(points
        .iter()
        .zip(&spreads)
        .zip(measured.frames.iter().zip(&measured.times_s))
        .filter(|(_, (_, &t))| in_window(t))
        .filter_map(|((e, u), (f, _))| {
            let (e, u, m) = ((*e)?, (*u)?, f[track.pellet.index()]?);
            let err = ((e[0] - m[0]).powi(2) + (e[1] - m[1]).powi(2)).sqrt();
            Some((10.0 * u[0], 10.0 * err))
        })
        .collect())
}

/// The [`UncertaintyScore`] of (uncertainty, error) pairs in mm; `None` without pairs.
pub fn uncertainty_score(pairs: &[(f64, f64)]) -> Option<UncertaintyScore> {
    if pairs.is_empty() {
        return None;
    }
    let n = pairs.len() as f64;
    let (u, e): (Vec<f64>, Vec<f64>) = pairs.iter().copied().unzip();
    Some(UncertaintyScore {
        frames: pairs.len(),
        mean_uncertainty_mm: u.iter().sum::<f64>() / n,
        mean_error_mm: e.iter().sum::<f64>() / n,
        covered: pairs
            .iter()
            .filter(|(u, e)| *e <= UNCERTAINTY_COVERAGE_FACTOR * u)
            .count() as f64
            / n,
        r: pearson(&u, &e),
    })
}

/// The [`PelletUncertainty`] of every pellet that has both an estimate and an uncertainty
/// (in the order of `spreads`), over the frames [`uncertainty_pairs`] gives.
pub fn score_uncertainty(
    estimates: &[PelletTrack],
    spreads: &[SpreadTrack],
    measured: &Txy,
    settings: &ScoreSettings,
) -> Result<Vec<PelletUncertainty>, EvalError> {
    let mut out = Vec::new();
    for s in spreads {
        if let Some(track) = estimates.iter().find(|t| t.pellet == s.pellet) {
            let pairs = uncertainty_pairs(track, s, measured, settings)?;
            out.extend(uncertainty_score(&pairs).map(|score| PelletUncertainty {
                pellet: s.pellet,
                score,
            }));
        }
    }
    Ok(out)
}

/// One [`UncertaintyScore`] over the frames of `pellets` of every task (each: the estimated
/// tracks and their uncertainty, in the recorded frame, and the measured `.txy`); `None`
/// when no frame has all three.
pub fn pooled_uncertainty(
    tasks: &[(&[PelletTrack], &[SpreadTrack], &Txy)],
    pellets: &[Pellet],
    settings: &ScoreSettings,
) -> Result<Option<UncertaintyScore>, EvalError> {
    let mut pairs = Vec::new();
    for (estimates, spreads, measured) in tasks {
        for s in spreads.iter().filter(|s| pellets.contains(&s.pellet)) {
            if let Some(track) = estimates.iter().find(|t| t.pellet == s.pellet) {
                pairs.extend(uncertainty_pairs(track, s, measured, settings)?);
            }
        }
    }
    Ok(uncertainty_score(&pairs))
}

/// Score estimated pellet tracks against a measured `.txy`. Pellets without an estimate are
/// not scored. Errors on malformed estimates (unsorted times, length mismatch, a pellet given
/// twice) and when no frame can be scored at all.
pub fn score(
    estimates: &[PelletTrack],
    measured: &Txy,
    settings: &ScoreSettings,
) -> Result<ScoreReport, EvalError> {
    let mut seen = [false; 8];
    let mut pellets = Vec::new();
    let mut skipped = Vec::new();
    for tr in estimates {
        let what = format!("estimate of {}", tr.pellet.name());
        if std::mem::replace(&mut seen[tr.pellet.index()], true) {
            return Err(EvalError::Score(format!("{what} given twice")));
        }
        let pairs = paired_frames(tr, measured, settings)?;
        if pairs.len() < settings.min_frames.max(1) {
            skipped.push(tr.pellet);
            continue;
        }
        pellets.push(pellet_score(tr.pellet, &pairs));
    }
    if pellets.is_empty() && !estimates.is_empty() && measured.len() < settings.min_frames {
        return Err(EvalError::Score(format!(
            "no frame could be scored: the measured data has {} frame(s), and a pellet is \
             scored over at least {}",
            measured.len(),
            settings.min_frames
        )));
    }
    if pellets.is_empty() && !estimates.is_empty() {
        return Err(EvalError::Score(
            "no frame could be scored: the estimates do not overlap the measured data in time \
             (or all overlapping frames are missing)"
                .into(),
        ));
    }
    let (rs, rmses) = (|t| mean_r(&pellets, t), |t| mean_rmse_mm(&pellets, t));
    let measured_span_s = match (measured.times_s.first(), measured.times_s.last()) {
        (Some(&a), Some(&b)) => Some([a, b]),
        _ => None,
    };
    let estimate_span_s = estimates
        .iter()
        .filter_map(|t| Some((*t.times_s.first()?, *t.times_s.last()?)))
        .fold(None, |acc: Option<[f64; 2]>, (a, b)| {
            let (a, b) = (a + settings.time_offset_s, b + settings.time_offset_s);
            Some(match acc {
                None => [a, b],
                Some([x, y]) => [x.min(a), y.max(b)],
            })
        });
    Ok(ScoreReport {
        frames_total: measured.len(),
        time_offset_s: settings.time_offset_s,
        measured_span_s,
        estimate_span_s,
        mean_r: rs(false),
        mean_rmse_mm: rmses(false),
        tongue_mean_r: rs(true),
        tongue_mean_rmse_mm: rmses(true),
        pellets,
        skipped,
    })
}

/// Distances of measured pellets to an estimated outline, per pellet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutlineScore {
    /// Which measured pellet.
    pub pellet: Pellet,
    /// Frames measured: pellet present, inside the outlines' span and the settings' window.
    pub frames: usize,
    /// Mean distance to the outline, mm.
    pub mean_mm: f64,
    /// RMS distance, mm.
    pub rms_mm: f64,
    /// Largest distance, mm.
    pub max_mm: f64,
}

/// Distance of measured `pellets` to an estimated outline (e.g. T1-T4 to the tongue surface).
///
/// `outlines[i]` is the outline (polyline, cm) at `outline_times_s[i]` (estimate time base).
/// At each XRMB frame inside the outlines' span, the outline is interpolated linearly between
/// the two bracketing outlines when they have the same number of vertices, else the nearer one
/// in time is used. Frames outside the span or with the pellet missing are skipped; pellets with
/// fewer than `min_frames` frames are left out of the result.
pub fn outline_distances(
    measured: &Txy,
    pellets: &[Pellet],
    outline_times_s: &[f64],
    outlines: &[Vec<Point>],
    settings: &ScoreSettings,
) -> Result<Vec<OutlineScore>, EvalError> {
    if outline_times_s.len() != outlines.len() {
        return Err(EvalError::Score(format!(
            "{} outline times for {} outlines",
            outline_times_s.len(),
            outlines.len()
        )));
    }
    check_times(outline_times_s, "outlines")?;
    let mut d: Vec<Vec<f64>> = vec![Vec::new(); pellets.len()];
    let mut buf: Vec<Point> = Vec::new();
    for (t, f) in measured.times_s.iter().zip(&measured.frames) {
        if settings.window_s.is_some_and(|[a, b]| *t < a || *t >= b) {
            continue;
        }
        let Some((a, b, u)) = bracket(outline_times_s, t - settings.time_offset_s) else {
            continue;
        };
        let outline: &[Point] = if a == b || outlines[a].len() != outlines[b].len() {
            if u <= 0.5 {
                &outlines[a]
            } else {
                &outlines[b]
            }
        } else {
            buf.clear();
            buf.extend(
                outlines[a]
                    .iter()
                    .zip(&outlines[b])
                    .map(|(p, q)| [p[0] + u * (q[0] - p[0]), p[1] + u * (q[1] - p[1])]),
            );
            &buf
        };
        if outline.is_empty() {
            continue;
        }
        for (k, p) in pellets.iter().enumerate() {
            if let Some(m) = f[p.index()] {
                d[k].push(point_to_polyline_distance(m, outline) * 10.0);
            }
        }
    }
    Ok(pellets
        .iter()
        .zip(d)
        .filter(|(_, v)| v.len() >= settings.min_frames.max(1))
        .map(|(&pellet, v)| {
            let n = v.len() as f64;
            OutlineScore {
                pellet,
                frames: v.len(),
                mean_mm: v.iter().sum::<f64>() / n,
                rms_mm: (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
                max_mm: v.iter().cloned().fold(0.0, f64::max),
            }
        })
        .collect())
}
