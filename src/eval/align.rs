//! Speaker alignment: a similarity transform from vtinv's speaker frame to the recorded one.
//!
//! ## What is fitted on what
//! The transform `p ↦ s·R(θ)·p + t` (scale `s`, rotation `θ`, translation `t`, no reflection)
//! is fitted to the **palate outline** only: the model's hard palate (polyline, cm) against the
//! recorded `PAL.DAT` outline (cm). Optionally the recorded `PHA.DAT` points are added as
//! correspondences to the model's posterior pharyngeal wall (polyline), with a weight per point.
//! No pellet data is used, so the transform can be applied to any part of a recording without
//! fitting on the scored data.
//!
//! The optional **affine correction** of the tongue region ([`fit_affine_correction`]) is
//! fitted on estimated vs measured T1-T4 positions inside a calibration time window only; the
//! scores must then be computed outside that window ([`ScoreSettings::window_s`]).
//!
//! ## Method
//! The two outlines are not point-to-point correspondences (a dental-cast tracing with 9-52
//! points against the model's mesh nodes), so:
//! 1. Both outlines are resampled at `resample_points` positions equally spaced in arc length,
//!    and an initial transform is fitted with equal arc-length fractions as correspondences
//!    (closed-form weighted Umeyama/Procrustes, [`fit_similarity`]).
//! 2. Symmetric ICP refinement: each resampled model point is paired with the nearest point of
//!    the recorded polyline (after the current transform), and each resampled recorded point with
//!    the nearest point of the model polyline (before it, via the inverse transform); the
//!    similarity is refitted on all pairs. Iterates until the transformed model points move less
//!    than `tolerance_cm` or `max_iterations` is reached. The symmetric pairing keeps the scale
//!    from shrinking, which one-sided ICP with scale tends to do.
//!
//! The residuals reported are distances from the transformed (resampled) model outline to the
//! recorded polyline, mm.

use super::score::{
    closest_point_on_polyline, paired_frames, point_to_polyline_distance, ScoreSettings,
};
use super::xrmb::{Pellet, PelletTrack, Point, Txy};
use super::EvalError;
use crate::error::compact_number;
use serde::{Deserialize, Serialize};

/// A 2-D similarity transform `p ↦ scale·R(rotation)·p + translation` (cm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Similarity {
    /// Scale factor (> 0 when fitted; for a palate alignment: recorded speaker's size / model's).
    pub scale: f64,
    /// Counter-clockwise rotation, radians.
    pub rotation_rad: f64,
    /// cm.
    pub translation: Point,
}

impl Default for Similarity {
    fn default() -> Self {
        Self::identity()
    }
}

impl Similarity {
    /// Scale 1, no rotation, no translation (also the [`Default`]).
    pub fn identity() -> Self {
        Similarity {
            scale: 1.0,
            rotation_rad: 0.0,
            translation: [0.0, 0.0],
        }
    }
    /// `rotation_rad` in degrees (counter-clockwise, not wrapped).
    pub fn rotation_deg(&self) -> f64 {
        self.rotation_rad.to_degrees()
    }
    /// Apply to one point.
    pub fn apply(&self, p: Point) -> Point {
        let (s, c) = self.rotation_rad.sin_cos();
        [
            self.scale * (c * p[0] - s * p[1]) + self.translation[0],
            self.scale * (s * p[0] + c * p[1]) + self.translation[1],
        ]
    }
    /// Apply to many points.
    pub fn apply_all(&self, pts: &[Point]) -> Vec<Point> {
        pts.iter().map(|&p| self.apply(p)).collect()
    }
    /// Apply to a trajectory (missing points stay missing).
    pub fn apply_track(&self, pts: &[Option<Point>]) -> Vec<Option<Point>> {
        pts.iter().map(|p| p.map(|q| self.apply(q))).collect()
    }
    /// The inverse transform (scale must be non-zero).
    pub fn inverse(&self) -> Similarity {
        let inv_s = 1.0 / self.scale;
        let r = Similarity {
            scale: inv_s,
            rotation_rad: -self.rotation_rad,
            translation: [0.0, 0.0],
        };
        let t = r.apply(self.translation);
        Similarity {
            translation: [-t[0], -t[1]],
            ..r
        }
    }
    /// `self` after `first`: `p ↦ self(first(p))`.
    pub fn compose(&self, first: &Similarity) -> Similarity {
        let t = self.apply(first.translation);
        Similarity {
            scale: self.scale * first.scale,
            rotation_rad: self.rotation_rad + first.rotation_rad,
            translation: t,
        }
    }
}

/// Weighted least-squares similarity mapping `src[i]` onto `dst[i]` (closed form, 2-D
/// Umeyama). `weights` default to 1. Needs at least 2 distinct source points.
pub fn fit_similarity(
    src: &[Point],
    dst: &[Point],
    weights: Option<&[f64]>,
) -> Result<Similarity, EvalError> {
    if src.len() != dst.len() || src.len() < 2 {
        return Err(EvalError::Alignment(format!(
            "need at least 2 point pairs ({} source, {} target points)",
            src.len(),
            dst.len()
        )));
    }
    if weights.is_some_and(|w| w.len() != src.len()) {
        return Err(EvalError::Alignment(
            "one weight per point pair needed".into(),
        ));
    }
    let w = |i: usize| weights.map_or(1.0, |w| w[i]);
    let mut sw = 0.0;
    let (mut mx, mut my) = ([0.0; 2], [0.0; 2]);
    for i in 0..src.len() {
        let wi = w(i);
        if !(wi.is_finite() && wi >= 0.0) {
            return Err(EvalError::Alignment(format!("weight {wi} of pair {i}")));
        }
        sw += wi;
        for d in 0..2 {
            mx[d] += wi * src[i][d];
            my[d] += wi * dst[i][d];
        }
    }
    if sw <= 0.0 {
        return Err(EvalError::Alignment("all weights are zero".into()));
    }
    for d in 0..2 {
        mx[d] /= sw;
        my[d] /= sw;
    }
    let (mut a, mut b, mut var) = (0.0, 0.0, 0.0);
    for i in 0..src.len() {
        let wi = w(i);
        let x = [src[i][0] - mx[0], src[i][1] - mx[1]];
        let y = [dst[i][0] - my[0], dst[i][1] - my[1]];
        a += wi * (x[0] * y[0] + x[1] * y[1]);
        b += wi * (x[0] * y[1] - x[1] * y[0]);
        var += wi * (x[0] * x[0] + x[1] * x[1]);
    }
    if var.is_nan() || var <= 1e-18 || !a.is_finite() || !b.is_finite() {
        return Err(EvalError::Alignment(
            "source points are all at one place (or not finite)".into(),
        ));
    }
    let rotation_rad = b.atan2(a);
    let scale = (a * a + b * b).sqrt() / var;
    if scale.is_nan() || scale <= 0.0 {
        return Err(EvalError::Alignment("degenerate fit (zero scale)".into()));
    }
    let r = Similarity {
        scale,
        rotation_rad,
        translation: [0.0, 0.0],
    };
    let m = r.apply(mx);
    Ok(Similarity {
        translation: [my[0] - m[0], my[1] - m[1]],
        ..r
    })
}

/// Length of a polyline (cm).
pub fn polyline_length(poly: &[Point]) -> f64 {
    poly.windows(2)
        .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
        .sum()
}

/// `n >= 2` points equally spaced in arc length along a polyline, ends included.
pub fn resample_polyline(poly: &[Point], n: usize) -> Vec<Point> {
    if poly.is_empty() || n == 0 {
        return Vec::new();
    }
    let total = polyline_length(poly);
    if poly.len() == 1 || total <= 0.0 || n == 1 {
        return vec![poly[0]; n];
    }
    let mut out = Vec::with_capacity(n);
    let mut seg = 0;
    let mut seg_start = 0.0;
    for i in 0..n {
        let target = total * i as f64 / (n - 1) as f64;
        loop {
            let a = poly[seg];
            let b = poly[seg + 1];
            let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
            if target <= seg_start + len || seg + 2 == poly.len() {
                let u = if len > 0.0 {
                    ((target - seg_start) / len).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                out.push([a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])]);
                break;
            }
            seg_start += len;
            seg += 1;
        }
    }
    out
}

/// Settings of [`align_palate`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AlignSettings {
    /// Arc-length samples per outline (default 64; fewer than 3 count as 3; at most
    /// [`MAX_RESAMPLE_POINTS`]).
    pub resample_points: usize,
    /// ICP iterations at most (default 100; 0 = arc-length fit only; at most
    /// [`MAX_ICP_ITERATIONS`]).
    pub max_iterations: usize,
    /// Convergence: largest move of a transformed model point between iterations, cm
    /// (default 1e-5, i.e. 0.1 µm).
    pub tolerance_cm: f64,
    /// Weight of each PHA.DAT correspondence relative to one outline sample (default 4).
    pub pharynx_weight: f64,
}

impl Default for AlignSettings {
    fn default() -> Self {
        AlignSettings {
            resample_points: 64,
            max_iterations: 100,
            tolerance_cm: 1e-5,
            pharynx_weight: 4.0,
        }
    }
}

/// The result of [`align_palate`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Alignment {
    /// Model frame → recorded frame.
    pub transform: Similarity,
    /// RMS distance of the transformed model palate to the recorded outline, mm.
    pub rms_residual_mm: f64,
    /// Largest such distance, mm.
    pub max_residual_mm: f64,
    /// ICP iterations run (0 with `max_iterations` 0: arc-length fit only).
    pub iterations: usize,
    /// The ICP moved less than `tolerance_cm` before the iteration limit (always `true` with
    /// `max_iterations` 0); `false` means the limit stopped it.
    pub converged: bool,
    /// `PHA.DAT` points took part in the fit.
    pub used_pharynx: bool,
}

fn check_outline(name: &str, p: &[Point]) -> Result<(), EvalError> {
    if p.len() < 3 {
        return Err(EvalError::Alignment(format!(
            "{name} has {} points, at least 3 needed",
            p.len()
        )));
    }
    if p.iter().any(|q| !q[0].is_finite() || !q[1].is_finite()) {
        return Err(EvalError::Alignment(format!(
            "{name} has non-finite points"
        )));
    }
    // A palate trace runs several cm from the incisors backwards; three copies of one point
    // (or a few tenths of a mm of outline) would "fit" with a scale of about 0 and collapse
    // every estimate onto one spot.
    let length = polyline_length(p);
    if !(length >= MIN_OUTLINE_LENGTH_CM) {
        return Err(EvalError::Alignment(format!(
            "{name} is only {:.2} mm long (its points are nearly all at one place); a palate \
             outline spans several cm",
            10.0 * length
        )));
    }
    Ok(())
}

/// Shortest palate outline accepted (cm).
pub const MIN_OUTLINE_LENGTH_CM: f64 = 1.0;
/// Range of the fitted scale (recorded speaker / model) accepted: adult palates differ by
/// tens of percent, not by factors; a scale outside this is almost always a unit error
/// (a PAL.DAT in other units than the XRMB micrometres) or a file of another kind.
pub const SCALE_RANGE: [f64; 2] = [0.5, 2.0];
/// Largest fitted rotation accepted (degrees): speakers' heads sit within a few degrees of
/// the occlusal-plane frame; a palate turned further is another kind of file or a mirror.
pub const MAX_ROTATION_DEG: f64 = 30.0;

/// Most arc-length samples per outline in [`AlignSettings::resample_points`] (a palate trace
/// has at most about 50 points; more samples only cost time and memory).
pub const MAX_RESAMPLE_POINTS: usize = 10_000;
/// Most ICP iterations in [`AlignSettings::max_iterations`] (the fit converges in tens; with
/// a tolerance it never meets, the limit is what stops it).
pub const MAX_ICP_ITERATIONS: usize = 10_000;

/// Fit the similarity from the model palate (polyline, cm, model frame) to the recorded palate
/// outline (`PAL.DAT`, cm), optionally with the model's posterior pharyngeal wall (polyline)
/// and the recorded `PHA.DAT` points. See the module documentation for the method.
pub fn align_palate(
    model_palate: &[Point],
    recorded_palate: &[Point],
    pharynx: Option<(&[Point], &[Point])>,
    settings: &AlignSettings,
) -> Result<Alignment, EvalError> {
    for (field, value, max) in [
        (
            "resample_points",
            settings.resample_points,
            MAX_RESAMPLE_POINTS,
        ),
        (
            "max_iterations",
            settings.max_iterations,
            MAX_ICP_ITERATIONS,
        ),
    ] {
        if value > max {
            return Err(EvalError::Alignment(format!(
                "settings: {field} is {}, allowed 0 to {max}",
                compact_number(value as f64)
            )));
        }
    }
    check_outline("model palate", model_palate)?;
    check_outline("recorded palate", recorded_palate)?;
    if let Some((wall, pha)) = pharynx {
        if wall.len() < 2 || pha.is_empty() {
            return Err(EvalError::Alignment(
                "pharynx needs a model wall polyline (>= 2 points) and recorded points".into(),
            ));
        }
    }
    let n = settings.resample_points.max(3);
    let ms = resample_polyline(model_palate, n);
    // The XRMB format does not fix the order of PAL.DAT's points: pair the outlines front with
    // front (both frames have x anterior), whichever way the file lists them.
    let run = |p: &[Point]| p[p.len() - 1][0] - p[0][0];
    let mut rs = resample_polyline(recorded_palate, n);
    if run(model_palate) * run(recorded_palate) < 0.0 {
        rs.reverse();
    }
    let mut t = fit_similarity(&ms, &rs, None)?;
    let palate_only = t;
    let mut iterations = 0;
    let mut converged = settings.max_iterations == 0;
    for _ in 0..settings.max_iterations {
        iterations += 1;
        let mut src = Vec::with_capacity(2 * n + 2);
        let mut dst = Vec::with_capacity(2 * n + 2);
        let mut w = Vec::with_capacity(2 * n + 2);
        for &m in &ms {
            let (c, _) = closest_point_on_polyline(t.apply(m), recorded_palate);
            src.push(m);
            dst.push(c);
            w.push(1.0);
        }
        let inv = t.inverse();
        for &r in &rs {
            let (c, _) = closest_point_on_polyline(inv.apply(r), model_palate);
            src.push(c);
            dst.push(r);
            w.push(1.0);
        }
        if let Some((wall, pha)) = pharynx {
            for &r in pha {
                let (c, _) = closest_point_on_polyline(inv.apply(r), wall);
                src.push(c);
                dst.push(r);
                w.push(settings.pharynx_weight);
            }
        }
        let next = fit_similarity(&src, &dst, Some(&w))?;
        let moved = ms
            .iter()
            .map(|&m| {
                let a = t.apply(m);
                let b = next.apply(m);
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
            })
            .fold(0.0, f64::max);
        t = next;
        if moved < settings.tolerance_cm {
            converged = true;
            break;
        }
    }
    let res: Vec<f64> = ms
        .iter()
        .map(|&m| point_to_polyline_distance(t.apply(m), recorded_palate) * 10.0)
        .collect();
    let rms = (res.iter().map(|d| d * d).sum::<f64>() / res.len() as f64).sqrt();
    let max = res.iter().cloned().fold(0.0, f64::max);
    // A fit is refused for a scale no adult palate has or a rotation no head has. When the
    // palate alone fitted and the pharynx points pulled the fit off, they are the suspects.
    let turned_deg =
        |t: &Similarity| (t.rotation_rad.to_degrees() + 180.0).rem_euclid(360.0) - 180.0;
    let plausible = |t: &Similarity| {
        (SCALE_RANGE[0]..=SCALE_RANGE[1]).contains(&t.scale)
            && turned_deg(t).abs() <= MAX_ROTATION_DEG
    };
    if !plausible(&t) {
        let suspect = if pharynx.is_some() && plausible(&palate_only) {
            format!(
                "suspect PHA.DAT (the palate alone fits at scale {:.3}, turned {:.1} degrees): \
                 check that it holds the posterior pharyngeal wall in XRMB micrometres",
                palate_only.scale,
                turned_deg(&palate_only)
            )
        } else {
            "suspect PAL.DAT: check that it is a palate outline in XRMB micrometres, in the \
             XRMB frame (x anterior, y up), not mirrored"
                .to_string()
        };
        return Err(EvalError::Alignment(format!(
            "the recorded palate comes out {:.3} times the size of the model's (accepted: \
             {}-{}) and turned by {:.1} degrees (accepted: within {MAX_ROTATION_DEG}); {suspect}",
            t.scale,
            SCALE_RANGE[0],
            SCALE_RANGE[1],
            turned_deg(&t)
        )));
    }
    Ok(Alignment {
        transform: t,
        rms_residual_mm: rms,
        max_residual_mm: max,
        iterations,
        converged,
        used_pharynx: pharynx.is_some(),
    })
}

/// A 2-D affine map `p ↦ A·p + b` (cm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Affine {
    /// Row-major 2×2 matrix.
    pub a: [[f64; 2]; 2],
    /// cm.
    pub b: Point,
}

impl Affine {
    /// The identity map (unit matrix, zero offset).
    pub fn identity() -> Self {
        Affine {
            a: [[1.0, 0.0], [0.0, 1.0]],
            b: [0.0, 0.0],
        }
    }
    /// Apply to one point (cm).
    pub fn apply(&self, p: Point) -> Point {
        [
            self.a[0][0] * p[0] + self.a[0][1] * p[1] + self.b[0],
            self.a[1][0] * p[0] + self.a[1][1] * p[1] + self.b[1],
        ]
    }
    /// Apply to a trajectory (missing points stay missing).
    pub fn apply_track(&self, pts: &[Option<Point>]) -> Vec<Option<Point>> {
        pts.iter().map(|p| p.map(|q| self.apply(q))).collect()
    }
}

/// Least-squares affine map of `src[i]` onto `dst[i]`; needs at least 3 non-collinear points.
pub fn fit_affine(src: &[Point], dst: &[Point]) -> Result<Affine, EvalError> {
    if src.len() != dst.len() || src.len() < 3 {
        return Err(EvalError::Alignment(format!(
            "affine fit needs at least 3 point pairs ({} source, {} target)",
            src.len(),
            dst.len()
        )));
    }
    // Normal equations in centred coordinates: A = Syx · Sxx⁻¹, b = my − A·mx.
    let n = src.len() as f64;
    let mut mx = [0.0; 2];
    let mut my = [0.0; 2];
    for (x, y) in src.iter().zip(dst) {
        for d in 0..2 {
            mx[d] += x[d] / n;
            my[d] += y[d] / n;
        }
    }
    let mut sxx = [[0.0; 2]; 2];
    let mut syx = [[0.0; 2]; 2];
    for (x, y) in src.iter().zip(dst) {
        let xc = [x[0] - mx[0], x[1] - mx[1]];
        let yc = [y[0] - my[0], y[1] - my[1]];
        for i in 0..2 {
            for j in 0..2 {
                sxx[i][j] += xc[i] * xc[j];
                syx[i][j] += yc[i] * xc[j];
            }
        }
    }
    let det = sxx[0][0] * sxx[1][1] - sxx[0][1] * sxx[1][0];
    let scale = (sxx[0][0] + sxx[1][1]).powi(2);
    if !det.is_finite() || det <= 1e-12 * scale || scale == 0.0 {
        return Err(EvalError::Alignment(
            "affine fit: source points are collinear or all at one place".into(),
        ));
    }
    let inv = [
        [sxx[1][1] / det, -sxx[0][1] / det],
        [-sxx[1][0] / det, sxx[0][0] / det],
    ];
    let mut a = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            a[i][j] = syx[i][0] * inv[0][j] + syx[i][1] * inv[1][j];
        }
    }
    let b = [
        my[0] - (a[0][0] * mx[0] + a[0][1] * mx[1]),
        my[1] - (a[1][0] * mx[0] + a[1][1] * mx[1]),
    ];
    Ok(Affine { a, b })
}

/// The optional per-speaker affine correction of the tongue region: an affine map fitted from
/// the estimated to the measured T1-T4 positions over the **calibration** window
/// `calibration_s = [start, end)` (recording time, s) only. Score the rest of the recording
/// with [`ScoreSettings::window_s`] set outside this window, never the calibration part.
/// Estimates should already be in the recorded frame (palate similarity applied).
pub fn fit_affine_correction(
    estimates: &[PelletTrack],
    measured: &Txy,
    calibration_s: [f64; 2],
    settings: &ScoreSettings,
) -> Result<Affine, EvalError> {
    let cal = ScoreSettings {
        window_s: Some(calibration_s),
        ..*settings
    };
    let (src, dst) = tongue_point_pairs(estimates, measured, &cal)?;
    fit_affine(&src, &dst)
}

/// Estimated and measured T1-T4 positions paired frame by frame (cm), all tongue pellets
/// together, at the frames `settings` scores: what the tongue-region correction is fitted on.
pub(crate) fn tongue_point_pairs(
    estimates: &[PelletTrack],
    measured: &Txy,
    settings: &ScoreSettings,
) -> Result<(Vec<Point>, Vec<Point>), EvalError> {
    let mut src = Vec::new();
    let mut dst = Vec::new();
    for tr in estimates
        .iter()
        .filter(|t| Pellet::TONGUE.contains(&t.pellet))
    {
        for (e, m) in paired_frames(tr, measured, settings)? {
            src.push(e);
            dst.push(m);
        }
    }
    Ok((src, dst))
}
