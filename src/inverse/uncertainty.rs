//! How far the formants leave each frame's shape open: the spread of the codebook shapes that
//! explain the measured formants about as well as the best one.
//!
//! The formants do not decide the vocal-tract shape: different tongue, jaw and lip postures
//! have the same F1-F4 (README, Inversion → Results). The inversion picks one of them (the
//! path's continuity and effort prior, then the refinement); this says how different the
//! others are. For each frame inverted from its own formants, the *plausible set* is every
//! codebook candidate of the frame ([`super::candidates::frame_candidates`]) whose formant
//! cost is within `tolerance` of the frame's cheapest candidate, where
//!
//! `tolerance = δ² Σ_k w_k`
//!
//! is the cost of every formant off by the relative accuracy δ
//! ([`InversionSettings::uncertainty_formant_accuracy`], 2 % by default: issue 7's formant
//! goal for the round trip) under the settings' formant weights `w_k`. When fewer than
//! [`MIN_PLAUSIBLE_CANDIDATES`] candidates are that close, the nearest ones are taken. The
//! spread of a point is the RMS distance of the plausible candidates' point from their mean
//! (mm, the codebook's incisor frame).
//!
//! It is an ambiguity figure, not a posterior: it does not know the path's continuity or
//! effort prior, nor what the codebook's sampling leaves out. Where the model cannot reach
//! the measured formants, the few shapes that come nearest are alike and the spread is small:
//! it is then to be read with the frame's formant misfit. Measured on the model's own
//! speech (README, Inversion → Results, "Shape uncertainty"): the static inversion's
//! tongue-point error is within twice the spread for 95-96 % of the points of the round trip
//! and 77 % over the ten synthetic evaluation tasks, and correlates with it over frames (r
//! 0.72-0.73 within the round-trip sequences, 0.35 pooled over the evaluation tasks, whose
//! errors are partly a bias of the jaw that the formants' ambiguity does not show).

use std::collections::BTreeMap;

use serde::Serialize;

use super::candidates::FrameCandidates;
use super::output::{Inversion, Source, OUTPUT_POINTS};
use super::{InversionSettings, Problem};

/// Fewest candidates a spread is taken over (the nearest ones when fewer are within the
/// tolerance): a spread of one or two shapes says little. Chosen before any measurement.
pub const MIN_PLAUSIBLE_CANDIDATES: usize = 5;

/// The spread of the shapes that fit a frame's formants (JSON `uncertainty`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShapeUncertainty {
    /// Codebook candidates in the plausible set.
    pub candidates: usize,
    /// RMS distance (mm) of each of [`OUTPUT_POINTS`] over the plausible set from its mean
    /// (points the codebook does not store are left out).
    pub points_mm: BTreeMap<String, f64>,
}

impl ShapeUncertainty {
    /// Mean spread (mm) of the tongue points T1-T4, `None` when the codebook has none of them.
    pub fn tongue_mm(&self) -> Option<f64> {
        let v: Vec<f64> = ["T1", "T2", "T3", "T4"]
            .iter()
            .filter_map(|p| self.points_mm.get(*p).copied())
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }
}

/// The formant-cost tolerance of the plausible set: every formant off by the relative
/// accuracy `delta` under `weights`.
pub fn cost_tolerance(delta: f64, weights: &[f64; 4]) -> f64 {
    delta * delta * weights.iter().sum::<f64>()
}

/// The shape spread of one frame's candidates; `None` for a frame without candidates (or
/// whose candidates all have an infinite cost).
pub fn shape_uncertainty(
    problem: &Problem<'_>,
    cands: &FrameCandidates,
    settings: &InversionSettings,
) -> Option<ShapeUncertainty> {
    let plausible = plausible_candidates(cands, settings);
    if plausible.is_empty() {
        return None;
    }
    let layout = problem.codebook.layout();
    let mut points_mm = BTreeMap::new();
    for name in OUTPUT_POINTS {
        let Some(j) = layout.point_index(name) else {
            continue;
        };
        let pts: Vec<[f64; 2]> = plausible
            .iter()
            .map(|&i| {
                let p = problem.codebook.entry(cands.entries[i]).point(j);
                [p[0] as f64, p[1] as f64]
            })
            .collect();
        points_mm.insert(name.to_string(), rms_radius(&pts));
    }
    Some(ShapeUncertainty {
        candidates: plausible.len(),
        points_mm,
    })
}

/// Indices (into `cands`) of the plausible set, cheapest first: the candidates within the
/// cost tolerance of the cheapest, at least [`MIN_PLAUSIBLE_CANDIDATES`] (fewer only when the
/// frame has fewer finite-cost candidates; empty when it has none).
pub fn plausible_candidates(cands: &FrameCandidates, settings: &InversionSettings) -> Vec<usize> {
    let mut order: Vec<usize> = (0..cands.entries.len())
        .filter(|&i| cands.costs[i].is_finite())
        .collect();
    if order.is_empty() {
        return order;
    }
    // Cheapest first; equal costs in candidate order (the sort is stable).
    order.sort_by(|&a, &b| cands.costs[a].total_cmp(&cands.costs[b]));
    let best = cands.costs[order[0]];
    let tolerance = cost_tolerance(
        settings.uncertainty_formant_accuracy,
        &settings.formant_weights,
    );
    let within = order
        .iter()
        .take_while(|&&i| cands.costs[i] <= best + tolerance)
        .count();
    order.truncate(within.max(MIN_PLAUSIBLE_CANDIDATES));
    order
}

/// Set each static frame's [`ShapeUncertainty`] (`cands` in frame order, as
/// [`super::candidates::frame_candidates`] gives them) and the summary's mean tongue spread.
pub fn attach(
    problem: &Problem<'_>,
    cands: &[FrameCandidates],
    inversion: &mut Inversion,
    settings: &InversionSettings,
) {
    let mut tongue = Vec::new();
    for (frame, c) in inversion.frames.iter_mut().zip(cands) {
        if frame.source == Source::Static {
            frame.uncertainty = shape_uncertainty(problem, c, settings);
            if std::env::var("VT_FROM_EST").is_ok() {
                let est = frame.points_mm.clone().unwrap();
                let u = frame.uncertainty.as_mut().unwrap();
                let layout = problem.codebook.layout();
                let mut order: Vec<usize> = (0..c.entries.len())
                    .filter(|&i| c.costs[i].is_finite())
                    .collect();
                order.sort_by(|&a, &b| c.costs[a].total_cmp(&c.costs[b]));
                let sel = &order[..u.candidates];
                for (name, v) in u.points_mm.iter_mut() {
                    let j = layout.point_index(name).unwrap();
                    let e = est[name];
                    *v = (sel
                        .iter()
                        .map(|&i| {
                            let p = problem.codebook.entry(c.entries[i]).point(j);
                            (p[0] as f64 - e[0]).powi(2) + (p[1] as f64 - e[1]).powi(2)
                        })
                        .sum::<f64>()
                        / sel.len() as f64)
                        .sqrt();
                }
            }
            tongue.extend(frame.uncertainty.as_ref().and_then(|u| u.tongue_mm()));
        }
    }
    inversion.summary.mean_tongue_uncertainty_mm =
        (!tongue.is_empty()).then(|| tongue.iter().sum::<f64>() / tongue.len() as f64);
}

/// RMS distance of the points from their mean (0 for fewer than two points).
pub fn rms_radius(points: &[[f64; 2]]) -> f64 {
    if points.len() < 2 {
        return 0.0;
    }
    let n = points.len() as f64;
    let mx = points.iter().map(|p| p[0]).sum::<f64>() / n;
    let my = points.iter().map(|p| p[1]).sum::<f64>() / n;
    (points
        .iter()
        .map(|p| (p[0] - mx).powi(2) + (p[1] - my).powi(2))
        .sum::<f64>()
        / n)
        .sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rms_radius_of_a_square_is_half_its_diagonal() {
        let sq = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
        assert!((rms_radius(&sq) - 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(rms_radius(&[[3.0, 4.0]]), 0.0);
        assert_eq!(rms_radius(&[[1.0, 1.0], [1.0, 1.0]]), 0.0);
    }

    #[test]
    fn the_tolerance_is_every_formant_off_by_the_accuracy() {
        let w = [1.0, 1.0, 0.5, 0.25];
        let tol = cost_tolerance(0.02, &w);
        let model = [510.0, 1530.0, 2550.0, 3570.0];
        let measured = [500.0, 1500.0, 2500.0, 3500.0].map(Some);
        let cost = super::super::candidates::formant_cost(&model, &measured, &w);
        assert!((cost - tol).abs() < 1e-6 * tol, "{cost} vs {tol}");
    }
}
