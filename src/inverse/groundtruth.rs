//! Ground truth the model itself produces, for round-trip tests of the inversion: a target
//! sequence is articulated by the dynamic model, synthesised to audio, and the true
//! articulatory points are kept for scoring.

use std::collections::BTreeMap;

use crate::acoustics::{
    area_function_of, normalize_peak, synthesize, AreaFunction, SynthesisSettings,
};
use crate::codebook::ModelForward;
use crate::control::{
    articulate, ArticulationFrame, ControllerSettings, MuscleWorkspace, TargetSequence,
};

use super::InverseError;

/// The held-out sequences of the round trip (`tests/inverse_roundtrip.rs`, README "Results"):
/// (label, target sequence TOML). Their targets are shifted from the speaker's phone table and
/// their rates are unlike the examples; no inversion setting was tuned on them.
pub const ROUND_TRIP_SEQUENCES: [(&str, &str); 2] = [
    (
        "a-i-a, 200 ms transitions",
        "hold_ms = 250
[[target]]
time_ms = 0
tongue_tip_mm = [-13, -11]
tongue_dorsum_mm = [-61, -4]
jaw_mm = [-5, -17]
[[target]]
time_ms = 350
tongue_dorsum_mm = [-46.5, 14]
jaw_mm = [-3, -4.5]
[[target]]
time_ms = 550
tongue_tip_mm = [-13, -11]
tongue_dorsum_mm = [-61, -4]
jaw_mm = [-5, -17]
",
    ),
    (
        "e-o, rounded",
        "hold_ms = 300
[[target]]
time_ms = 0
tongue_dorsum_mm = [-47, 9]
jaw_mm = [-3, -7]
[[target]]
time_ms = 400
tongue_dorsum_mm = [-65, 2]
jaw_mm = [-4.5, -14]
lip_rounding = 0.7
",
    ),
];

/// A synthetic utterance with its articulatory truth.
#[derive(Debug, Clone)]
pub struct GroundTruth {
    /// Samples (peak 0.9) at `sample_rate_hz`.
    pub samples: Vec<f32>,
    /// Sample rate of `samples` (Hz), as asked of [`generate`].
    pub sample_rate_hz: u32,
    /// Articulation frames of the dynamic model (every simulation step).
    pub frames: Vec<ArticulationFrame>,
}

/// Glottal F0 of the synthetic utterances: a gentle declination from `f0_start_hz`.
pub fn declining_f0(f0_start_hz: f64) -> impl Fn(f64) -> f64 {
    move |t: f64| f0_start_hz * (1.0 - 0.08 * t).max(0.7)
}

/// Articulate `sequence` and synthesise it (voiced throughout, F0 from `f0`).
pub fn generate(
    forward: &ModelForward,
    sequence: &TargetSequence,
    f0: &dyn Fn(f64) -> f64,
    sample_rate_hz: u32,
) -> Result<GroundTruth, InverseError> {
    let model = &forward.model;
    let workspace = MuscleWorkspace::for_model(model)?;
    let frames = articulate(
        model,
        &workspace,
        sequence,
        ControllerSettings::default(),
        1,
    )?;
    let mut tracts: Vec<(f64, AreaFunction)> = Vec::new();
    // Area functions every 5 ms (the synthesiser interpolates between them).
    let every = (0.005 / ControllerSettings::default().step_s)
        .round()
        .max(1.0) as usize;
    for (k, f) in frames.iter().enumerate() {
        if k % every != 0 && k + 1 != frames.len() {
            continue;
        }
        let shape = forward
            .grid()
            .area_function(model, &f.positions, &f.activations)?;
        tracts.push((f.time_s, area_function_of(&shape)?));
    }
    let settings = SynthesisSettings {
        sample_rate_hz,
        ..Default::default()
    };
    let duration = frames.last().map_or(0.0, |f| f.time_s);
    let mut samples = synthesize(&tracts, f0, duration, &settings)?;
    normalize_peak(&mut samples, 0.9);
    Ok(GroundTruth {
        samples,
        sample_rate_hz,
        frames,
    })
}

impl GroundTruth {
    /// The model's named points (mm, incisor frame, codebook names T1-T4, MNI, MNM) at time
    /// `t` (nearest simulation frame).
    pub fn points_mm_at(&self, forward: &ModelForward, t: f64) -> BTreeMap<String, [f64; 2]> {
        let k = self
            .frames
            .partition_point(|f| f.time_s < t)
            .min(self.frames.len() - 1);
        super::output::model_points_mm(&forward.model, &self.frames[k].positions)
    }

    /// The true F1-F4 (Hz) of the model's tract at time `t` (nearest simulation frame), with
    /// the codebook pipeline's acoustics; `None` when the tract is closed there.
    pub fn formants_at(&self, forward: &ModelForward, t: f64) -> Option<[f64; 4]> {
        let k = self
            .frames
            .partition_point(|f| f.time_s < t)
            .min(self.frames.len().checked_sub(1)?);
        let g = &self.frames[k];
        let shape = forward
            .grid()
            .area_function(&forward.model, &g.positions, &g.activations)
            .ok()?;
        forward
            .formants_of(&area_function_of(&shape).ok()?)
            .map(|f| f.0)
    }
}
