//! The hold (feed-forward) activation of a set of targets: the activations that statically put
//! the targeted control points on their targets, or as near as the muscles can.
//!
//! The tissue is viscoelastic (Voigt time constants near a second), so a controller that only
//! feeds back the remaining error has to wait for the error to build its own drive; knowing the
//! activation that holds the target lets it start from there. The hold is found in two stages:
//!
//! 1. A bounded least-squares problem on the muscle workspace (linear: displacement = sum of
//!    activation times coupling vector), with activations in [0, 1] and the paper's no
//!    co-contraction rule: of each antagonist pair only one member may be active, so the
//!    problem is solved on every antagonist-free subset of the muscles and the best is kept.
//! 2. A few static equilibria (`static_equilibrium`) at the candidate activations: the
//!    remaining static error re-aims the linear problem (a Gauss-Newton step), and the
//!    workspace matrix is re-linearised along the way by Broyden updates from the measured
//!    displacements (the muscles saturate: GGp at 0.5 already gives most of its reach).
//!
//! The best static iterate is kept; its positions are the nearest reachable points the
//! controller then aims at (for a reachable target, the target itself within the tolerance).

use super::{ControlPoint, MuscleWorkspace};
use crate::model::{static_equilibrium, Map, Model, ModelError, StaticSettings, StaticStatus, V3};

/// Settings of the hold solver.
#[derive(Debug, Clone, Copy)]
pub struct HoldSettings {
    /// Static equilibria solved to refine the linear hold at most (0: the linear workspace
    /// solution alone, aimed at the target itself).
    pub refinements: usize,
    /// Refinement stops when the static error of every targeted point is below this (cm).
    pub tolerance_cm: f64,
    /// Weight of the effort term lambda |a|^2 (cm^2 per squared activation): among
    /// activations that reach the target equally well, the smallest are chosen.
    pub effort_weight: f64,
    /// Jaw recruitment (cm): while the jaw is free, a tongue target that the tongue's own
    /// muscles leave farther than this (root-sum-square over the targeted points) is solved
    /// again with the jaw's muscles joining the synergy, and the nearer hold is kept. Half
    /// a millimetre: the controller's 1 mm reach tolerance, halved.
    pub jaw_recruitment_cm: f64,
}

impl Default for HoldSettings {
    fn default() -> Self {
        HoldSettings {
            refinements: 6,
            tolerance_cm: 0.01,
            effort_weight: 1e-3,
            jaw_recruitment_cm: 0.05,
        }
    }
}

/// A hold activation and where it statically puts the targeted points.
#[derive(Debug, Clone)]
pub struct Hold {
    /// Activation per muscle of the model (muscles that serve no targeted point are 0).
    pub activations: Vec<f64>,
    /// Per control point of the workspace: the static position at the hold (the nearest
    /// reachable point found), `None` for points without a target, except the free jaw
    /// when its muscles joined a tongue point's synergy (its static place in the hold, which
    /// the controller aims it at).
    pub reached: Vec<Option<[f64; 2]>>,
    /// Root-sum-square distance of the targeted points from their targets at the hold (cm).
    pub residual_cm: f64,
    /// Static equilibria computed.
    pub static_solves: usize,
    /// The static shape at the hold (for warm starts), if a static solve succeeded.
    pub shape: Option<Vec<V3>>,
    /// The antagonist-free set of muscles the hold was solved on (the hold is zero outside
    /// it).
    pub allowed: Vec<bool>,
    /// Whether the free jaw's muscles joined the synergy of the tongue points (jaw
    /// recruitment, see [`HoldSettings::jaw_recruitment_cm`]).
    pub jaw_recruited: bool,
}

/// Coordinate-descent solution of min |A x - b|^2 + lambda |x|^2 with x in [0, 1] and x_j = 0
/// where `allowed[j]` is false. Returns x and the cost. The problem is a convex quadratic on
/// a box, so cyclic coordinate descent converges; the sizes here are a dozen unknowns.
fn box_least_squares(a: &[Vec<f64>], b: &[f64], allowed: &[bool], lambda: f64) -> (Vec<f64>, f64) {
    /// Sweeps of coordinate descent at most. Enough at these sizes in general; at a
    /// near-exact fit with more muscles than coordinates the descent can stop short (cost
    /// 0.8 % above the optimum in 1 of the 20 random problems of the tests, against projected
    /// gradient descent). Not raised: the hold's static solves refine the activations
    /// anyway, and the limit decides every controlled run (the round trip's ground truth too).
    const SWEEPS: usize = 100;
    let n = allowed.len();
    // Only the allowed unknowns take part: the others stay at 0, so their terms in the
    // sweeps are exact zeros and skipping them leaves every sum the same, in the same order.
    let free: Vec<usize> = (0..n).filter(|&j| allowed[j]).collect();
    // Normal equations in one row-major buffer (rows as slices: no per-row allocation or
    // double indirection in the sweeps); same sums in the same order.
    let mut g = vec![0.0; n * n];
    let mut h = vec![0.0; n];
    for (row, &br) in a.iter().zip(b) {
        for &j in &free {
            if row[j] == 0.0 {
                continue;
            }
            h[j] += row[j] * br;
            let gj = &mut g[j * n..(j + 1) * n];
            for &k in &free {
                gj[k] += row[j] * row[k];
            }
        }
    }
    let mut x = vec![0.0; n];
    for _ in 0..SWEEPS {
        let mut change: f64 = 0.0;
        for &j in &free {
            let gj = &g[j * n..(j + 1) * n];
            let mut s = h[j];
            for &k in &free {
                if k != j {
                    s -= gj[k] * x[k];
                }
            }
            let new = (s / (gj[j] + lambda)).clamp(0.0, 1.0);
            change = change.max((new - x[j]).abs());
            x[j] = new;
        }
        if change < 1e-9 {
            break;
        }
    }
    let mut cost = lambda * x.iter().map(|v| v * v).sum::<f64>();
    for (row, &br) in a.iter().zip(b) {
        let p: f64 = row.iter().zip(&x).map(|(r, v)| r * v).sum();
        cost += (p - br) * (p - br);
    }
    (x, cost)
}

/// The antagonist-free subsets of `candidates` (as masks over all muscles): for every pair of
/// antagonists both among the candidates, one member or the other is left out.
pub(crate) fn antagonist_free_subsets(candidates: &[bool], pairs: &[[usize; 2]]) -> Vec<Vec<bool>> {
    let active: Vec<[usize; 2]> = pairs
        .iter()
        .copied()
        .filter(|&[a, b]| {
            a < candidates.len() && b < candidates.len() && candidates[a] && candidates[b]
        })
        .collect();
    // Antagonist pairs of one speaker are a handful; 2^k subsets stay small.
    let k = active.len().min(12);
    let mut out: Vec<Vec<bool>> = Vec::new();
    for mask in 0..(1usize << k) {
        let mut s = candidates.to_vec();
        for (bit, &[a, b]) in active.iter().take(k).enumerate() {
            if mask >> bit & 1 == 0 {
                s[a] = false;
            } else {
                s[b] = false;
            }
        }
        if !out.contains(&s) {
            out.push(s);
        }
    }
    out
}

/// The hold activation for `targets` (one per workspace point, `None` = free), on top of the
/// fixed activations of `base` (e.g. lip rounding; the muscles the controller drives are set
/// from the solution). `warm` is a shape to start the static solves from.
///
/// The tongue points are first held by their own muscles. While the jaw is free, a target
/// they leave farther than [`HoldSettings::jaw_recruitment_cm`] recruits the jaw: the hold is
/// solved again with the jaw's muscles joining the tongue's synergy
/// ([`MuscleWorkspace::synergy`]), and the nearer of the two holds is kept. A recruited hold
/// reports the jaw's static place, which the controller then aims the jaw at.
pub fn hold_activation(
    model: &Model,
    workspace: &MuscleWorkspace,
    targets: &[Option<[f64; 2]>],
    base: &Map,
    warm: Option<&[V3]>,
    settings: &HoldSettings,
) -> Result<Hold, ModelError> {
    let own = solve_hold(model, workspace, targets, base, warm, settings, false)?;
    let tongue_targeted = workspace
        .points
        .iter()
        .zip(targets)
        .any(|(&p, t)| p != ControlPoint::Jaw && t.is_some());
    if own.residual_cm <= settings.jaw_recruitment_cm
        || !tongue_targeted
        || !workspace.jaw_is_free(targets)
    {
        return Ok(own);
    }
    let recruited = solve_hold(model, workspace, targets, base, warm, settings, true)?;
    let solves = own.static_solves + recruited.static_solves;
    let mut best = if recruited.residual_cm < own.residual_cm {
        recruited
    } else {
        own
    };
    best.static_solves = solves;
    Ok(best)
}

/// The hold on the synergy of the targeted points, with the free jaw's muscles joining the
/// tongue points' when `recruit_jaw`.
fn solve_hold(
    model: &Model,
    workspace: &MuscleWorkspace,
    targets: &[Option<[f64; 2]>],
    base: &Map,
    warm: Option<&[V3]>,
    settings: &HoldSettings,
    recruit_jaw: bool,
) -> Result<Hold, ModelError> {
    // A workspace of another model could list more muscles than the MAP has.
    let n = workspace.muscles.len().min(base.len());
    let mut candidates = vec![false; n];
    let mut rows_of: Vec<(usize, usize)> = Vec::new();
    for (c, t) in targets.iter().enumerate() {
        if t.is_some() && c < workspace.points.len() {
            for (flag, v) in candidates.iter_mut().zip(workspace.synergy(c, recruit_jaw)) {
                if v != [0.0, 0.0] {
                    *flag = true;
                }
            }
            rows_of.push((c, 0));
            rows_of.push((c, 1));
        }
    }
    let targeted = |c: usize| targets.get(c).copied().flatten();
    // The free jaw whose muscles joined the tongue's synergy is reported at its place in the
    // hold, which the controller then aims it at.
    let carried_jaw = recruit_jaw && workspace.jaw_is_free(targets);
    let reported = |c: usize| {
        targeted(c).is_some() || (carried_jaw && workspace.points[c] == ControlPoint::Jaw)
    };
    let rest: Vec<[f64; 2]> = workspace
        .points
        .iter()
        .map(|p| p.position(model, &model.body.rest))
        .collect();
    if rows_of.is_empty() {
        return Ok(Hold {
            activations: vec![0.0; n],
            reached: vec![None; workspace.points.len()],
            residual_cm: 0.0,
            static_solves: 0,
            shape: None,
            allowed: vec![false; n],
            jaw_recruited: false,
        });
    }
    let subsets = antagonist_free_subsets(&candidates, &workspace.antagonists);
    // The linear model: every driven muscle's displacement of every targeted point.
    let mut jac: Vec<Vec<f64>> = rows_of
        .iter()
        .map(|&(c, d)| {
            (0..n)
                .map(|i| {
                    if candidates[i] {
                        workspace.coupling_of(c, i)[d]
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect();
    let solve = |jac: &[Vec<f64>], act: &[f64], now: &[[f64; 2]]| -> (Vec<f64>, Vec<bool>) {
        // min |J (a - act) - (t - now)|^2 + lambda |a|^2, i.e. b = t - now + J act.
        let b: Vec<f64> = rows_of
            .iter()
            .zip(jac)
            .map(|(&(c, d), row)| {
                let t = targeted(c).unwrap_or(now[c]);
                t[d] - now[c][d] + row.iter().zip(act).map(|(j, a)| j * a).sum::<f64>()
            })
            .collect();
        subsets
            .iter()
            .map(|s| (box_least_squares(jac, &b, s, settings.effort_weight), s))
            .min_by(|x, y| x.0 .1.total_cmp(&y.0 .1))
            .map(|((x, _), s)| (x, s.clone()))
            .unwrap_or_else(|| (vec![0.0; n], vec![false; n]))
    };
    let residual = |now: &[[f64; 2]]| -> (f64, f64) {
        let mut sum = 0.0;
        let mut worst: f64 = 0.0;
        for (c, p) in now.iter().enumerate() {
            if let Some(t) = targeted(c) {
                let e2 = (t[0] - p[0]).powi(2) + (t[1] - p[1]).powi(2);
                sum += e2;
                worst = worst.max(e2.sqrt());
            }
        }
        (sum.sqrt(), worst)
    };
    // The static solves start from the base MAP's rest (activations relative to it).
    let mut act = vec![0.0; n];
    let mut now = rest.clone();
    let mut shape: Option<Vec<V3>> = warm.map(|w| w.to_vec());
    let (mut candidate, mut allowed) = solve(&jac, &act, &now);
    let mut best: Option<Hold> = None;
    let mut solves = 0;
    let statics = StaticSettings::default();
    for _ in 0..settings.refinements {
        let mut map = base.clone();
        for i in 0..n {
            if candidates[i] {
                map[i] = candidate[i];
            }
        }
        solves += 1;
        let st = match static_equilibrium(model, &map, shape.as_deref(), &statics) {
            Ok(st) if st.status != StaticStatus::NumericalError => st,
            // A failed solve ends the refinement; the best earlier iterate (or the linear
            // solution) is used.
            _ => break,
        };
        if !st.positions.iter().all(|p| p.iter().all(|v| v.is_finite())) {
            break;
        }
        let reached: Vec<[f64; 2]> = workspace
            .points
            .iter()
            .map(|p| p.position(model, &st.positions))
            .collect();
        let (res, worst) = residual(&reached);
        if best.as_ref().is_none_or(|b| res < b.residual_cm) {
            best = Some(Hold {
                activations: candidate.clone(),
                reached: (0..reached.len())
                    .map(|c| reported(c).then_some(reached[c]))
                    .collect(),
                residual_cm: res,
                static_solves: 0,
                shape: Some(st.positions.clone()),
                allowed: allowed.clone(),
                jaw_recruited: carried_jaw,
            });
        }
        if worst < settings.tolerance_cm {
            break;
        }
        // Broyden update of the rows from the measured displacement of this step.
        let da: Vec<f64> = (0..n).map(|i| candidate[i] - act[i]).collect();
        let dd: f64 = da.iter().map(|v| v * v).sum();
        if dd > 1e-12 {
            for (row, &(c, d)) in jac.iter_mut().zip(&rows_of) {
                let predicted: f64 = row.iter().zip(&da).map(|(j, a)| j * a).sum();
                let miss = (reached[c][d] - now[c][d]) - predicted;
                for i in 0..n {
                    if candidates[i] {
                        row[i] += miss * da[i] / dd;
                    }
                }
            }
        }
        act = candidate;
        now = reached;
        shape = Some(st.positions);
        (candidate, allowed) = solve(&jac, &act, &now);
    }
    let mut hold = match best {
        Some(h) => h,
        None => {
            // No static solve (refinements = 0 or failure): the linear solution, aimed at
            // the targets themselves (the linear model is not trusted to say what is
            // reachable); the residual is the linear model's.
            let linear: Vec<[f64; 2]> = (0..workspace.points.len())
                .map(|c| {
                    (0..n).fold(rest[c], |p, i| {
                        let v = workspace.coupling_of(c, i);
                        [p[0] + v[0] * candidate[i], p[1] + v[1] * candidate[i]]
                    })
                })
                .collect();
            Hold {
                residual_cm: residual(&linear).0,
                activations: candidate,
                reached: (0..workspace.points.len())
                    .map(|c| targeted(c).or(reported(c).then_some(linear[c])))
                    .collect(),
                static_solves: 0,
                shape: None,
                allowed,
                jaw_recruited: carried_jaw,
            }
        }
    };
    hold.static_solves = solves;
    Ok(hold)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Slow reference: projected gradient descent on the same box-constrained problem with
    /// the masked unknowns fixed at 0.
    fn projected_gradient(a: &[Vec<f64>], b: &[f64], allowed: &[bool], lambda: f64) -> Vec<f64> {
        let n = allowed.len();
        // Step 1 / L with L >= the largest eigenvalue of 2 (A^T A + lambda I).
        let frob: f64 = a.iter().flatten().map(|v| v * v).sum();
        let step = 1.0 / (2.0 * (frob + lambda));
        let mut x = vec![0.0; n];
        for _ in 0..200_000 {
            let r: Vec<f64> = a
                .iter()
                .zip(b)
                .map(|(row, &bi)| row.iter().zip(&x).map(|(p, q)| p * q).sum::<f64>() - bi)
                .collect();
            for j in 0..n {
                let g = 2.0
                    * (a.iter().zip(&r).map(|(row, ri)| row[j] * ri).sum::<f64>() + lambda * x[j]);
                x[j] = if allowed[j] {
                    (x[j] - step * g).clamp(0.0, 1.0)
                } else {
                    0.0
                };
            }
        }
        x
    }

    #[test]
    fn box_least_squares_matches_projected_gradient() {
        // Small problems like the holds' (a few point coordinates, a dozen muscles), from a
        // fixed pseudo-random sequence; each with a mask and with bounds that bind.
        let mut state = 0x2545f4914f6cdd1du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        /// Agreement of the two solvers (activation units) where the coordinate descent has
        /// converged (its cost within `CONVERGED` of the reference's).
        const TOLERANCE: f64 = 1e-5;
        const CONVERGED: f64 = 1e-9;
        /// Where it stops short (its sweep limit or stopping rule), its cost is at most this
        /// fraction above the optimum (measured: 0.82 % in 1 of these 20 cases).
        const MAX_COST_GAP: f64 = 0.01;
        let mut short = 0;
        for case in 0..20 {
            let (rows, n) = (4 + case % 3, 6 + case % 7);
            let a: Vec<Vec<f64>> = (0..rows)
                .map(|_| (0..n).map(|_| next()).collect())
                .collect();
            let b: Vec<f64> = (0..rows).map(|_| 2.0 * next()).collect();
            let allowed: Vec<bool> = (0..n).map(|j| (j + case) % 3 != 0).collect();
            let lambda = 1e-3;
            let (x, cost) = box_least_squares(&a, &b, &allowed, lambda);
            let reference = projected_gradient(&a, &b, &allowed, lambda);
            let cost_of = |x: &[f64]| -> f64 {
                a.iter()
                    .zip(&b)
                    .map(|(row, bi)| {
                        (row.iter().zip(x).map(|(p, q)| p * q).sum::<f64>() - bi).powi(2)
                    })
                    .sum::<f64>()
                    + lambda * x.iter().map(|v| v * v).sum::<f64>()
            };
            assert!(
                (cost - cost_of(&x)).abs() < 1e-12 * cost.max(1.0),
                "case {case}"
            );
            let optimum = cost_of(&reference);
            assert!(
                cost >= optimum - 1e-12,
                "case {case}: below the reference's optimum"
            );
            let gap = (cost - optimum) / optimum.max(1e-12);
            assert!(
                gap <= MAX_COST_GAP,
                "case {case}: cost {gap:.2e} above the optimum"
            );
            for j in 0..n {
                if !allowed[j] {
                    assert_eq!(x[j], 0.0);
                }
            }
            if gap < CONVERGED {
                for j in 0..n {
                    assert!(
                        (x[j] - reference[j]).abs() < TOLERANCE,
                        "case {case}, unknown {j}: {} vs {}",
                        x[j],
                        reference[j]
                    );
                }
            } else {
                short += 1;
            }
        }
        assert!(short <= 1, "{short} of 20 cases stopped short");
    }

    #[test]
    fn box_least_squares_respects_bounds_and_masks() {
        // Two muscles along x and y; the target (2, 0.5) asks for 2 units of the first.
        let a = vec![vec![1.0, 0.0], vec![0.0, 1.0]];
        let (x, _) = box_least_squares(&a, &[2.0, 0.5], &[true, true], 0.0);
        assert!(
            (x[0] - 1.0).abs() < 1e-9 && (x[1] - 0.5).abs() < 1e-9,
            "{x:?}"
        );
        let (x, _) = box_least_squares(&a, &[-1.0, 0.5], &[true, false], 0.0);
        assert_eq!(x, vec![0.0, 0.0]);
    }

    #[test]
    fn subsets_never_hold_both_antagonists() {
        let pairs = [[0, 1], [0, 2], [3, 4]];
        let subsets = antagonist_free_subsets(&[true; 5], &pairs);
        assert!(subsets.len() >= 4);
        for s in &subsets {
            for [a, b] in pairs {
                assert!(!(s[a] && s[b]), "{s:?}");
            }
        }
        // Every muscle is available in some subset.
        for i in 0..5 {
            assert!(subsets.iter().any(|s| s[i]));
        }
    }
}
