//! The inverse solver: from formant tracks of a recording to muscle activations, vocal-tract
//! shapes and articulatory targets that reproduce them.
//!
//! # Pipeline
//! 1. **Candidates** ([`candidates`]): every usable voiced frame (F1-F3 measured) queries the
//!    codebook for its `k` nearest entries in the Bark formant space. A frame none of whose
//!    candidates explains it (an outlier, most often a tracker error) also gets entries that
//!    explain it under a lost-F2 reading ([`candidates::Reading`]) and its neighbours'
//!    candidates.
//! 2. **Initial path** ([`candidates::best_path`]): dynamic programming over frames and
//!    candidates; cost = relative formant misfit (F1-F4 weighted, under the candidate's
//!    reading) + an effort prior (sum of squared activations: among shapes the formants do
//!    not tell apart, the least effort) + a price on the jump of the articulatory points
//!    (T1-T4, MNI, mm) between consecutive frames. The refinement fits each frame as its path entry reads it
//!    ([`candidates::read_track`]).
//! 3. **Refinement** ([`refine`]): along the path, each frame's activations are refined by
//!    Gauss-Newton steps with the real model. The formant Jacobian comes from implicit
//!    differentiation of the static equilibrium ([`linearise`]); each step is a bounded QP
//!    (clarabel, [`qp`]) with continuity towards the previous frame, a small effort term and a
//!    shape anchor (the tongue points stay near the path's entry where the formants do not
//!    decide the shape);
//!    the step is accepted only if the re-solved equilibrium lowers the objective. By default
//!    the jaw is kept out of the upper teeth (no candidates with it through them, one more
//!    QP row on the lower incisor's rise, no step deeper through them). Voiced
//!    runs are cut into blocks of fixed length that are refined in parallel (rayon); block
//!    boundaries depend only on the frames, so the result does not depend on the thread
//!    count.
//! 4. **Unvoiced frames and pauses** take activations, points and areas interpolated
//!    linearly between the nearest refined frames, and are marked `interpolated`.
//! 5. **Targets and dynamics** ([`dynamic`]): control-point targets are read off the static
//!    trajectory at its articulatory steady states, the dynamic model is driven through
//!    them by the target controller, and the targets are corrected from the re-simulated
//!    trajectory (analysis by synthesis). Every number of the output says whether it comes
//!    from the static per-frame inversion or the dynamic re-simulation.
//! 6. **Shape uncertainty** ([`uncertainty`]): each static frame also gets the spread of the
//!    codebook shapes that explain its formants about as well as the best one, per point
//!    (how far the formants leave the shape open); it does not change the estimate.
//!
//! # Units
//! Hz and seconds for acoustics; activations dimensionless in [0, 1]; points in **mm** in the
//! XRMB-like incisor frame (origin at the upper incisor tip, x anterior, y up) as in the
//! codebook; areas cm², lengths cm.

pub mod candidates;
pub mod dynamic;
pub mod groundtruth;
pub mod linearise;
pub mod output;
pub mod qp;
pub mod refine;
pub mod uncertainty;

use std::collections::BTreeMap;

use serde::Serialize;

use crate::analysis::Track;
use crate::codebook::{default_sampling, Codebook, FormantIndex, FormantSpace, ModelForward};
use crate::model::Speaker;

pub use output::{Inversion, InversionFrame, InversionSummary, Source, TargetOut};

/// Errors of the inverse layer (bad settings or a codebook that does not fit the model).
#[derive(Debug, thiserror::Error)]
pub enum InverseError {
    /// A field of [`InversionSettings`] or of [`Problem`] out of range, or a step QP or
    /// difference step that cannot be set up; the message names what.
    #[error("invalid inversion settings: {0}")]
    Settings(String),
    /// Frame times of the track that are not finite, negative or not strictly increasing.
    #[error("invalid formant track: {0}")]
    Track(String),
    /// The codebook was built for another speaker or model revision (fingerprint), has
    /// other muscles, points or sections than the model, or has no valid entries.
    #[error("the codebook does not fit the model: {0}")]
    CodebookMismatch(String),
    /// No formant Jacobian at this equilibrium (closed tract, fewer than four formants, a
    /// tangent that is not definite). Inside [`invert`] it only ends that frame's refinement.
    #[error("linearisation failed: {0}")]
    Linearisation(String),
    /// From the articulatory model (tract shapes of an equilibrium, muscle workspaces).
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    /// From the acoustics (area functions, synthesis of ground truth).
    #[error(transparent)]
    Acoustics(#[from] crate::acoustics::AcousticsError),
    /// From the codebook layer (the sampling spec, the formant index).
    #[error(transparent)]
    Codebook(#[from] crate::codebook::CodebookError),
    /// From the target controller (the dynamic re-simulation, ground truth).
    #[error(transparent)]
    Control(#[from] crate::control::ControlError),
}

/// Settings of the inversion, with the defaults used by `vtinv invert`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InversionSettings {
    /// Codebook candidates per frame.
    pub candidates: usize,
    /// Weights of the relative F1-F4 misfits.
    pub formant_weights: [f64; 4],
    /// Price of the articulatory jump between consecutive frames in the initial path, per
    /// mm² of mean squared displacement of T1-T4 and MNI.
    pub jump_weight_per_mm2: f64,
    /// Effort prior of the initial path: added to each candidate's cost, times the sum of
    /// its squared activations. The formants do not decide the shape; among candidates
    /// that explain a frame about equally well, this prefers the least muscular effort
    /// (minimum effort as in models of speech motor control). Measured in session 6 (see
    /// README "Results"), 0 -> 2e-2: static T1-T4 error on the tuning sequences 3.13 ->
    /// 2.44 mm (1e-2 to 5e-2 all within 0.1 mm of that; 0.1 worse), on the held-out round
    /// trip 2.26 / 2.83 -> 2.23 / 1.17 mm; the evaluation's mean r 0.62 -> 0.73, RMSE 2.10 ->
    /// 1.85 mm; arctic_a0007 static F1/F2 misfit 6.7 / 8.5 -> 7.1 / 8.9 % (slightly worse).
    pub path_effort_weight: f64,
    /// Formant cost (weighted squared relative misfit) above which a candidate counts as
    /// not explaining the frame; a frame none of whose candidates explains it is an
    /// outlier (see [`candidates::frame_candidates`]).
    pub outlier_cost: f64,
    /// Cost added to a candidate costed under another reading of the measured formants
    /// than as measured ([`candidates::Reading`]; outlier frames only).
    pub relabel_penalty: f64,
    /// Gauss-Newton steps per frame at most.
    pub gauss_newton_steps: usize,
    /// Trust region of one step (activation units per muscle).
    pub trust_radius: f64,
    /// Continuity weight towards the previous frame's activations.
    pub lambda_previous: f64,
    /// Effort weight (pulls activations to 0).
    pub lambda_effort: f64,
    /// Shape anchor of the refinement, per mm² of the mean squared displacement of T1-T4
    /// from the initial path's codebook entry (0: none). The formants do not decide the
    /// shape uniquely; this keeps the refined shape near the smooth path.
    pub lambda_anchor_per_mm2: f64,
    /// Stop refining a frame when the formant objective is below this (dimensionless; 1e-4
    /// is a 1 % misfit on F1).
    pub objective_tolerance: f64,
    /// A step that leaves more than this fraction of the objective ends the frame's
    /// refinement (the model is at its limit there).
    pub stall_ratio: f64,
    /// Do not try a step whose QP prediction leaves more than `stall_ratio` of the objective:
    /// the frame ends without that step's static solve. Off by default: on arctic_a0007 it
    /// saved 39 % of the refinement's static solves (463 -> 283) but raised the static F1
    /// misfit 3.95 -> 4.09 % and moved the dynamic F1 misfit 21.4 -> 25.5 % (session 5, with
    /// that session's tracker and defaults; the absolute figures are different today).
    /// Session 20: the main job's static solves 830 -> 624, the vowel frames' static F2 / F3
    /// misfit 7.0 / 9.3 -> 7.7 / 10.7 %.
    pub skip_unpromising_steps: bool,
    /// Frames per refinement block (the unit of parallel work).
    pub block_frames: usize,
    /// Analysis-by-synthesis iterations of the dynamic re-simulation (0: static only).
    pub dynamic_iterations: usize,
    /// Static solves that refine each hold (feed-forward activation) of the dynamic
    /// re-simulation at most ([`crate::control::HoldSettings::refinements`]; default: the
    /// controller's, 6). The holds are most of the stage's cost and on arctic_a0007 every
    /// hold uses all 6. Measured with 3: the stage's CPU time 1.92 -> 1.33 s; dynamic F1-F4
    /// misfit on arctic_a0007 21.4/21.8/15.3/6.8 -> 22.5/21.9/15.0/6.7 %; round trip
    /// dynamic T1-T4 error a-i-a 3.70 -> 3.62 mm, e-o 4.27 -> 4.21 mm, dynamic F1 misfit
    /// 7.5 -> 8.6 % and 5.8 -> 6.2 % (session 5, with that session's tracker and defaults).
    /// Session 7, today's defaults: the arctic_a0007 inversion 2.00 -> 1.88 s, dynamic F1-F2
    /// misfit 29.3 / 21.1 -> 29.1 / 22.3 %. Not the default (F2 worse).
    pub dynamic_hold_refinements: usize,
    /// The dynamic re-simulation takes the static MAP at each target instant as that
    /// target's feed-forward activation ([`crate::control::TimedTarget::feedforward`])
    /// instead of solving a hold for the control points (the static MAP's equilibrium is on
    /// the targets by construction). Off by default. Measured in session 6: it saves the
    /// holds' static solves (CPU time of `invert` on arctic_a0007 3.99 -> 2.96 s) with the
    /// same re-simulated misfit there (28.2 / 20.9 / 13.6 % vs 28.5 / 21.0 / 13.6 %), but the
    /// round trip's dynamic T1-T4 error is worse (held out 2.75 / 2.37 vs 2.32 / 2.30 mm,
    /// tuning 2.90 vs 2.75 mm): at the controller's gain the tongue points' feedback through
    /// a pattern with opposing muscles (GGp and IL) swings the tongue by up to 2.6 mm around
    /// the target (`tests/control_feedforward.rs`).
    pub dynamic_feedforward: bool,
    /// Speaker normalisation: the measured formants are divided by this factor before they
    /// are matched (a uniform vocal-tract length factor: the speaker's tract is the model's
    /// divided by it). `None`: estimated per recording in [[`SCALE_RANGE`]] (see
    /// [`estimate_formant_scale`]); `Some(1.0)` (default): no normalisation. The estimate is
    /// made either way and reported ([`InversionSummary::formant_scale_estimate`], with a
    /// note from the CLI when it is far from the scale used). Not the default: on the
    /// model's own speech (the round trip, true scale 1) the estimate's 1-1.5 % error costs
    /// the static shapes (a-i-a 2.22 -> 2.43 mm, e-o 1.19 -> 1.44 mm, measured again in
    /// session 22), although on arctic_a0007 (estimate 1.045) the vowel frames' static
    /// F1-F3 misfit is 3.0 / 7.0 / 9.3 % without and 2.9 / 5.4 / 7.8 % with it (README,
    /// Results).
    pub formant_scale: Option<f64>,
    /// The refinement keeps the lower incisor tip below the occlusion limit of the upper
    /// teeth (a linear inequality in each QP, and no step that takes the jaw further
    /// through the teeth): the mechanical model has no tooth contact (README, "Known
    /// defect"). A frame that starts through the teeth (its path entry is) may not go
    /// further.
    pub keep_jaw_out_of_teeth: bool,
    /// With `keep_jaw_out_of_teeth`, the dynamic re-simulation's jaw is stopped under the
    /// upper teeth too (a mechanical stop of the lower incisors at the occlusion limit,
    /// [`crate::model::ToothStop`]); the static frames are unaffected.
    pub dynamic_tooth_stop: bool,
    /// Relative formant accuracy (fraction) that decides which codebook shapes count as
    /// explaining a frame as well as the best one, for the frame's shape uncertainty
    /// ([`uncertainty`]): every formant off by it is the cost tolerance. 0.02 (issue 7's
    /// formant goal); it does not change the estimate.
    pub uncertainty_formant_accuracy: f64,
}

/// Largest weight, price or tolerance of [`InversionSettings`] accepted: far beyond any use
/// (the defaults are 1e-5 to 1), and small enough that no cost it multiplies overflows to
/// infinity (a path effort of 1e308 used to overflow and act as none).
pub const MAX_WEIGHT: f64 = 1e6;

/// Range and step of the estimated formant scale: from a tract 15 % longer than the model's
/// to one 29 % shorter (adult female voices against the male model are about 1.2; session
/// 22 widened the upper end from 1.20).
pub const SCALE_RANGE: (f64, f64, f64) = (0.85, 1.40, 0.005);
/// Per-frame cap of the scale-fit cost (a 10 % misfit): frames the tracker got wrong do not
/// decide the factor.
pub const SCALE_COST_CAP: f64 = 0.01;

impl Default for InversionSettings {
    fn default() -> Self {
        InversionSettings {
            candidates: 200,
            formant_weights: [1.0, 1.0, 0.5, 0.25],
            jump_weight_per_mm2: 1e-2,
            path_effort_weight: 2e-2,
            outlier_cost: 2e-2,
            relabel_penalty: 5e-3,
            gauss_newton_steps: 4,
            trust_radius: 0.15,
            lambda_previous: 2e-3,
            lambda_effort: 1e-5,
            lambda_anchor_per_mm2: 3e-4,
            objective_tolerance: 2.5e-5,
            stall_ratio: 0.9,
            skip_unpromising_steps: false,
            block_frames: 20,
            dynamic_iterations: 1,
            dynamic_hold_refinements: crate::control::HoldSettings::default().refinements,
            dynamic_feedforward: false,
            formant_scale: Some(1.0),
            keep_jaw_out_of_teeth: true,
            dynamic_tooth_stop: true,
            uncertainty_formant_accuracy: 0.02,
        }
    }
}

impl InversionSettings {
    /// Check every setting's range (done by [`invert`] first); [`InverseError::Settings`]
    /// names the first one out of range.
    pub fn validate(&self) -> Result<(), InverseError> {
        let bad = |m: &str| Err(InverseError::Settings(m.to_string()));
        if !(1..=1000).contains(&self.candidates) {
            return bad("candidates must be 1-1000");
        }
        if self
            .formant_weights
            .iter()
            .any(|w| !(w.is_finite() && (0.0..=MAX_WEIGHT).contains(w)))
            || self.formant_weights[..3].iter().all(|w| *w == 0.0)
        {
            return bad("formant weights must be in [0, 1e6], and F1-F3 not all 0");
        }
        for (v, name) in [
            (self.jump_weight_per_mm2, "jump weight"),
            (self.path_effort_weight, "path effort weight"),
            (self.lambda_previous, "continuity weight"),
            (self.lambda_effort, "effort weight"),
            (self.lambda_anchor_per_mm2, "anchor weight"),
            (self.outlier_cost, "outlier cost"),
            (self.relabel_penalty, "relabel penalty"),
            (self.objective_tolerance, "objective tolerance"),
        ] {
            if !(v.is_finite() && (0.0..=MAX_WEIGHT).contains(&v)) {
                return Err(InverseError::Settings(format!(
                    "{name} {} must be in [0, {MAX_WEIGHT:e}]",
                    crate::error::compact_number(v)
                )));
            }
        }
        if !(self.uncertainty_formant_accuracy.is_finite()
            && (0.0..=1.0).contains(&self.uncertainty_formant_accuracy))
        {
            return bad("uncertainty formant accuracy must be in [0, 1]");
        }
        if !(self.trust_radius.is_finite() && self.trust_radius > 0.0 && self.trust_radius <= 1.0) {
            return bad("trust radius must be in (0, 1]");
        }
        if self.gauss_newton_steps > 50 {
            return bad("at most 50 Gauss-Newton steps");
        }
        if !(self.stall_ratio.is_finite() && self.stall_ratio > 0.0 && self.stall_ratio <= 1.0) {
            return bad("stall ratio must be in (0, 1]");
        }
        if self.block_frames == 0 {
            return bad("block frames must be >= 1");
        }
        if let Some(f) = self.formant_scale {
            if !(f.is_finite() && (0.5..=2.0).contains(&f)) {
                return bad("formant scale must be in [0.5, 2]");
            }
        }
        if self.dynamic_hold_refinements > 50 {
            return bad("at most 50 hold refinements");
        }
        if self.dynamic_iterations > 20 {
            return bad("at most 20 dynamic iterations");
        }
        Ok(())
    }
}

/// The model, the codebook and what the refinement may move.
pub struct Problem<'a> {
    /// The model the refinement and the re-simulation solve.
    pub forward: &'a ModelForward,
    /// The codebook the candidates come from (built for `forward`).
    pub codebook: &'a Codebook,
    /// k-NN over the codebook's valid entries in the Bark F1-F3 space, without the entries
    /// with the jaw through the teeth when [`Problem::excludes_jaw_through_teeth`].
    pub index: FormantIndex,
    /// Muscles the refinement moves (range wider than a point).
    pub free: Vec<usize>,
    /// Bounds of every muscle (MAP order).
    pub lower: Vec<f64>,
    /// Upper bounds of every muscle (MAP order), in [0, 1].
    pub upper: Vec<f64>,
    /// Antagonist pairs (MAP indices): never both active.
    pub antagonists: Vec<(usize, usize)>,
    /// Muscle names in MAP order (the codebook's); keys of the output's `activations`.
    pub muscle_names: Vec<String>,
    /// Codebook point indices of T1-T4 and MNI (for the jump price).
    pub jump_points: Vec<usize>,
    /// Entries with the jaw through the upper teeth are left out of the search
    /// ([`Problem::new_with`]); must agree with [`InversionSettings::keep_jaw_out_of_teeth`].
    pub excludes_jaw_through_teeth: bool,
}

impl<'a> Problem<'a> {
    /// Check that the codebook fits the model and set up bounds from the default sampling.
    /// Entries whose jaw is through the upper teeth are not candidates (see
    /// [`Problem::new_with`]).
    pub fn new(
        forward: &'a ModelForward,
        speaker: &Speaker,
        codebook: &'a Codebook,
    ) -> Result<Self, InverseError> {
        Self::new_with(forward, speaker, codebook, true)
    }

    /// [`Problem::new`]; with `exclude_jaw_through_teeth`, codebook entries whose MNI is above
    /// the occlusion limit of the upper teeth (the mechanical jaw closed through them; README,
    /// "Known defect") are left out of the candidate search.
    pub fn new_with(
        forward: &'a ModelForward,
        speaker: &Speaker,
        codebook: &'a Codebook,
        exclude_jaw_through_teeth: bool,
    ) -> Result<Self, InverseError> {
        use crate::codebook::ForwardModel;
        let layout = forward.layout();
        if codebook.header.fingerprint != forward.fingerprint() {
            return Err(InverseError::CodebookMismatch(format!(
                "codebook fingerprint {:016x}, model {:016x}: it was built for another speaker \
                 or model revision; rebuild it (`vtinv codebook build`)",
                codebook.header.fingerprint,
                forward.fingerprint()
            )));
        }
        if codebook.layout() != &layout {
            return Err(InverseError::CodebookMismatch(
                "muscles, points or sections differ from the model's".into(),
            ));
        }
        let spec = default_sampling(&layout, speaker)?;
        let lower: Vec<f64> = spec.ranges.iter().map(|r| r[0]).collect();
        let upper: Vec<f64> = spec.ranges.iter().map(|r| r[1]).collect();
        let free = (0..lower.len()).filter(|&i| upper[i] > lower[i]).collect();
        let jump_points = ["T1", "T2", "T3", "T4", "MNI"]
            .iter()
            .filter_map(|n| layout.point_index(n))
            .collect();
        let mni = layout.point_index("MNI");
        let grid = forward.grid();
        let through_teeth = |e: &crate::codebook::EntryView<'_>| -> bool {
            mni.is_some_and(|k| {
                let p = e.point(k);
                let (x_cm, y_cm) = (p[0] as f64 / 10.0, p[1] as f64 / 10.0);
                y_cm > grid.occlusion_limit_y_cm(x_cm)
            })
        };
        let index = FormantIndex::from_formants(
            FormantSpace::default(),
            codebook.iter().enumerate().filter_map(|(i, e)| {
                if !e.flags.is_valid() || (exclude_jaw_through_teeth && through_teeth(&e)) {
                    return None;
                }
                Some((i, [0, 1, 2].map(|k| e.formants[k] as f64)))
            }),
        )?;
        if index.is_empty() {
            let valid = codebook.iter().filter(|e| e.flags.is_valid()).count();
            return Err(InverseError::CodebookMismatch(if valid == 0 {
                "the codebook has no valid entries".into()
            } else {
                format!(
                    "none of its {valid} valid entries is a candidate: each has the jaw \
                     through the upper teeth (README, \"Known defect\"); \
                     --allow-jaw-through-teeth uses such entries"
                )
            }));
        }
        Ok(Problem {
            forward,
            codebook,
            index,
            free,
            lower,
            upper,
            antagonists: spec.antagonists.clone(),
            muscle_names: layout.muscle_names.clone(),
            jump_points,
            excludes_jaw_through_teeth: exclude_jaw_through_teeth,
        })
    }

    /// Check the fields (they are public, and [`invert`] trusts them): one name and one bound
    /// pair per muscle of the codebook, bounds within [0, 1], free muscles, antagonist pairs
    /// and jump points that exist, an index over entries of this codebook.
    pub fn validate(&self) -> Result<(), InverseError> {
        let bad = |m: String| Err(InverseError::Settings(format!("problem: {m}")));
        let layout = self.codebook.layout();
        let n = layout.muscle_names.len();
        if self.muscle_names != layout.muscle_names {
            return bad("muscle_names differ from the codebook's".into());
        }
        if self.lower.len() != n || self.upper.len() != n {
            return bad(format!(
                "{} lower and {} upper bounds for {n} muscles",
                self.lower.len(),
                self.upper.len()
            ));
        }
        for (i, (lo, hi)) in self.lower.iter().zip(&self.upper).enumerate() {
            if !(0.0 <= *lo && lo <= hi && *hi <= 1.0) {
                return bad(format!(
                    "bounds of {} are [{lo}, {hi}]: need 0 <= lower <= upper <= 1",
                    self.muscle_names[i]
                ));
            }
        }
        if self.free.windows(2).any(|w| !(w[0] < w[1])) || self.free.iter().any(|&i| i >= n) {
            return bad(format!("free muscles must be increasing indices below {n}"));
        }
        if let Some((a, b)) = self
            .antagonists
            .iter()
            .find(|(a, b)| *a >= n || *b >= n || a == b)
        {
            return bad(format!("antagonist pair ({a}, {b}) with {n} muscles"));
        }
        let points = layout.point_names.len();
        if let Some(j) = self.jump_points.iter().find(|&&j| j >= points) {
            return bad(format!("jump point {j} with {points} codebook points"));
        }
        if let Some(i) = self
            .index
            .entry_indices()
            .iter()
            .find(|&&i| i >= self.codebook.len())
        {
            return bad(format!(
                "the index holds entry {i}, the codebook has {}",
                self.codebook.len()
            ));
        }
        Ok(())
    }

    /// Named activations of a MAP.
    pub fn named(&self, map: &[f64]) -> BTreeMap<String, f64> {
        self.muscle_names
            .iter()
            .cloned()
            .zip(map.iter().copied())
            .collect()
    }
}

/// Progress callback: called with (stage, done, total).
pub type Progress<'a> = &'a (dyn Fn(&str, usize, usize) + Sync);

/// Run the whole inversion on formant tracks.
pub fn invert(
    problem: &Problem<'_>,
    track: &Track,
    settings: &InversionSettings,
    progress: Progress<'_>,
) -> Result<Inversion, InverseError> {
    settings.validate()?;
    check_frame_times(track)?;
    problem.validate()?;
    if settings.keep_jaw_out_of_teeth != problem.excludes_jaw_through_teeth {
        return Err(InverseError::Settings(format!(
            "keep_jaw_out_of_teeth is {} but the problem was set up with \
             exclude_jaw_through_teeth = {} (use Problem::new_with with the same choice)",
            settings.keep_jaw_out_of_teeth, problem.excludes_jaw_through_teeth
        )));
    }
    let estimate = estimate_formant_scale(problem, track, settings);
    let scale = settings
        .formant_scale
        .unwrap_or(estimate.map_or(1.0, |e| e.scale));
    let scaled = scaled_track(track, scale);
    let cands = candidates::frame_candidates(problem, &scaled, settings);
    let path = candidates::best_path(problem, &scaled, &cands, settings);
    let read = candidates::read_track(&scaled, &cands, &path);
    let refined = refine::refine_path(problem, &read, &path, settings, progress)?;
    let mut inversion = output::assemble(problem, &scaled, &refined, settings);
    uncertainty::attach(problem, &cands, &mut inversion, settings);
    if settings.dynamic_iterations > 0 && inversion.summary.refined_frames > 0 {
        dynamic::resimulate(
            problem,
            &scaled,
            &refined,
            &mut inversion,
            settings,
            progress,
        )?;
    }
    output::unscale(&mut inversion, track, scale);
    inversion.summary.formant_scale_estimate = estimate.map(|e| e.scale);
    inversion.summary.formant_scale_evidence = estimate.map(|e| {
        let used = formant_scale_cost(problem, track, settings, scale).unwrap_or(e.cost);
        // (A perfect fit at the estimate has cost 0: the ratio is capped, not infinite.)
        (used / e.cost.max(1e-12)).clamp(1.0, 1e6)
    });
    Ok(inversion)
}

/// Frame times `invert` accepts: finite, at or after 0 s (the dynamic re-simulation starts
/// the model at 0 s), strictly increasing. A track from [`crate::analysis`] always has them;
/// one built by hand may not.
fn check_frame_times(track: &Track) -> Result<(), InverseError> {
    let mut previous = None;
    for (i, f) in track.frames.iter().enumerate() {
        let t = f.time_s;
        if !(t.is_finite() && t >= 0.0) {
            return Err(InverseError::Track(format!(
                "frame {i} is at {} s: frame times must be finite and >= 0",
                crate::error::compact_number(t)
            )));
        }
        if previous.is_some_and(|p| !(t > p)) {
            return Err(InverseError::Track(format!(
                "frame {i} at {} s does not follow frame {} at {} s: times must increase",
                crate::error::compact_number(t),
                i - 1,
                crate::error::compact_number(previous.unwrap_or(t))
            )));
        }
        previous = Some(t);
    }
    Ok(())
}

/// The track with every formant divided by `scale` (bandwidths too).
fn scaled_track(track: &Track, scale: f64) -> Track {
    let mut t = track.clone();
    for f in &mut t.frames {
        for v in f.formants_hz.iter_mut().chain(f.bandwidths_hz.iter_mut()) {
            *v = v.map(|x| x / scale);
        }
    }
    t
}

/// A speaker formant scale estimate ([`estimate_formant_scale`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScaleEstimate {
    /// The factor of [`SCALE_RANGE`] whose divided formants the codebook explains best.
    pub scale: f64,
    /// Its scale-fit cost ([`formant_scale_cost`]).
    pub cost: f64,
}

/// The usable frames of a track (those the candidate search takes).
fn usable_frames(track: &Track) -> Vec<&crate::analysis::Frame> {
    track
        .frames
        .iter()
        .filter(|f| candidates::usable(f))
        .collect()
}

fn scale_fit_cost(
    problem: &Problem<'_>,
    frames: &[&crate::analysis::Frame],
    settings: &InversionSettings,
    scale: f64,
) -> f64 {
    frames
        .iter()
        .map(|f| {
            let m = f.formants_hz.map(|v| v.map(|x| x / scale));
            let q = [
                m[0].unwrap_or(0.0),
                m[1].unwrap_or(0.0),
                m[2].unwrap_or(0.0),
            ];
            problem
                .index
                .knn(q, 4)
                .iter()
                .map(|&(e, _)| {
                    let ef = problem.codebook.entry(e).formants;
                    let model = [ef[0] as f64, ef[1] as f64, ef[2] as f64, ef[3] as f64];
                    candidates::formant_cost(&model, &m, &settings.formant_weights)
                })
                .fold(SCALE_COST_CAP, f64::min)
        })
        .sum::<f64>()
}

/// How well the codebook explains the track's formants divided by `scale`: the sum over
/// usable frames of the nearest candidate's formant cost, each capped at
/// [`SCALE_COST_CAP`]; `None` when no frame is usable.
pub fn formant_scale_cost(
    problem: &Problem<'_>,
    track: &Track,
    settings: &InversionSettings,
    scale: f64,
) -> Option<f64> {
    let frames = usable_frames(track);
    (!frames.is_empty()).then(|| scale_fit_cost(problem, &frames, settings, scale))
}

/// The speaker's formant scale: the factor of [`SCALE_RANGE`] with the lowest
/// [`formant_scale_cost`]. Deterministic; `None` when no frame is usable, or when the cost
/// is the same at every factor (every frame beyond the cap throughout: a steady vowel the
/// model cannot reach says nothing about the tract length; session 22 found Fant's /i/ and
/// /u/ estimated at the range's lower end that way). Measured on arctic_a0007 played at
/// other sample rates (every frequency times a known factor,
/// `tests/inverse_speaker_scale.rs`): the estimate follows factors of 0.9-1.3 to within 3 %
/// (arctic_a0007 itself: 1.045).
pub fn estimate_formant_scale(
    problem: &Problem<'_>,
    track: &Track,
    settings: &InversionSettings,
) -> Option<ScaleEstimate> {
    use rayon::prelude::*;
    let frames = usable_frames(track);
    if frames.is_empty() {
        return None;
    }
    let (lo, hi, step) = SCALE_RANGE;
    let n = ((hi - lo) / step).round() as usize + 1;
    let costs: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|i| scale_fit_cost(problem, &frames, settings, lo + step * i as f64))
        .collect();
    let best = (0..n).fold(0, |b, i| if costs[i] < costs[b] { i } else { b });
    if costs.iter().all(|&c| c == costs[best]) {
        return None;
    }
    Some(ScaleEstimate {
        scale: lo + step * best as f64,
        cost: costs[best],
    })
}
