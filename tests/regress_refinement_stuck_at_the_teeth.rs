//! Regression (session 18): frames left at their path entry because every refinement step
//! took the jaw through the teeth.
//!
//! Near occlusion the QP's linearised teeth limit underestimates how far a step of the jaw
//! closers raises the jaw, so the step's equilibrium ended through the teeth and was refused;
//! the smaller retry still leaned on the jaw and was refused too, and the frame kept the
//! path's codebook entry. On arctic_a0007 that left 40 of the 188 static frames without a
//! step, among them three /ih/ frames of "degree" (3.045-3.075 s) with F1 6.5-14 % off, and
//! with codebook seed 4 all the /iy/ frames of "see" with F1 30 % too high. A refused step is
//! now retried with the jaw muscles held, so the tongue takes it, within up to
//! `STEP_TRIALS` trials (12 frames are left without a step).

mod common;

use vtinv::analysis::{analyse_wav, AnalysisSettings, ChannelSelect};
use vtinv::codebook::ModelForward;
use vtinv::inverse::{invert, InversionSettings, Problem};
use vtinv::model::Speaker;

/// Mean F1 misfit (%) of the three /ih/ frames at most. Measured: 9.5 % before the fix
/// (7.8, 6.5, 14.1 %; no step taken), 1.1 % after (0.5, 0.6, 2.2 %).
const MAX_IH_F1_MISFIT_PCT: f64 = 4.0;

#[test]
fn a_step_refused_at_the_teeth_is_retried_with_the_jaw_held() {
    let speaker = Speaker::default_male();
    let fw = ModelForward::new(&speaker).unwrap();
    let cb = common::shipped_codebook();
    let problem = Problem::new(&fw, &speaker, &cb).unwrap();
    let wav = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("corpora/arctic_a0007.wav");
    let (track, _) = analyse_wav(&wav, ChannelSelect::Mix, &AnalysisSettings::default()).unwrap();
    let settings = InversionSettings {
        dynamic_iterations: 0,
        ..Default::default()
    };
    let inv = invert(&problem, &track, &settings, &|_, _, _| {}).unwrap();
    let ih: Vec<_> = inv
        .frames
        .iter()
        .filter(|f| {
            [3.045, 3.065, 3.075]
                .iter()
                .any(|t| (f.time_s - t).abs() < 1e-6)
        })
        .collect();
    assert_eq!(ih.len(), 3, "the three /ih/ frames");
    let mut misfit = 0.0;
    for f in &ih {
        let measured = f.formants_measured_hz[0].expect("measured F1");
        let model = f.formants_model_hz.expect("inverted")[0];
        misfit += 100.0 * (model - measured).abs() / measured / 3.0;
        assert!(
            f.refinement_steps.unwrap_or(0) > 0,
            "{:.3} s: no refinement step",
            f.time_s
        );
    }
    assert!(
        misfit <= MAX_IH_F1_MISFIT_PCT,
        "/ih/ F1 misfit {misfit:.1} %, above {MAX_IH_F1_MISFIT_PCT} %"
    );
}
