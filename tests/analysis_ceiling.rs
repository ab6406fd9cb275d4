//! The analysis ceiling chosen per recording (`vtinv::analysis::ceiling`): on speech from
//! vtinv's own (17-19 cm) tract it must come out below Praat's 5000 Hz and remove the F2/F3
//! bias that 5000 Hz leaves; without voiced frames it keeps the reference; bad settings are
//! refused.

use vtinv::analysis::{
    analyse_samples, analyse_with_chosen_ceiling, AnalysisSettings, CeilingSearch, Track,
};
use vtinv::codebook::ModelForward;
use vtinv::control::TargetSequence;
use vtinv::inverse::groundtruth::{declining_f0, generate, GroundTruth};
use vtinv::model::Speaker;

/// Mean signed relative error of F2 and F3 over voiced frames against the true formants.
/// Least share of the voiced frames whose F2 and F3 a bias is averaged over: a track that
/// lost its formants has no bias to speak of, and must not pass for one without any.
const MIN_MEASURED_SHARE: f64 = 0.8;

/// Mean relative F2 and F3 error of the voiced frames against the true formants (each over
/// at least [`MIN_MEASURED_SHARE`] of the voiced frames, asserted).
fn f23_bias(forward: &ModelForward, gt: &GroundTruth, track: &Track) -> [f64; 2] {
    let (mut sum, mut n) = ([0.0; 2], [0usize; 2]);
    let voiced = track.frames.iter().filter(|f| f.voiced).count();
    assert!(voiced > 0, "premise: voiced frames");
    for f in track.frames.iter().filter(|f| f.voiced) {
        let truth = gt.formants_at(forward, f.time_s).unwrap();
        for q in 0..2 {
            if let Some(m) = f.formants_hz[q + 1] {
                sum[q] += (m - truth[q + 1]) / truth[q + 1];
                n[q] += 1;
            }
        }
    }
    for (q, &measured) in n.iter().enumerate() {
        assert!(
            measured as f64 >= MIN_MEASURED_SHARE * voiced as f64,
            "F{} measured in {measured} of {voiced} voiced frames",
            q + 2
        );
    }
    [sum[0] / n[0] as f64, sum[1] / n[1] as f64]
}

/// A rounded back-to-front sequence (not one of the inversion round trip's).
const SEQUENCE: &str = "hold_ms = 250
[[target]]
time_ms = 0
tongue_dorsum_mm = [-50, 10]
jaw_mm = [-3, -6]
[[target]]
time_ms = 300
tongue_dorsum_mm = [-62, 6]
jaw_mm = [-4, -8]
lip_rounding = 0.8
[[target]]
time_ms = 650
tongue_dorsum_mm = [-48, 5]
jaw_mm = [-3.5, -10]
";

/// [`SEQUENCE`] articulated and synthesised by the default speaker (16 kHz).
fn model_speech() -> (ModelForward, GroundTruth, Vec<f64>) {
    let speaker = Speaker::default_male();
    let forward = ModelForward::new(&speaker).unwrap();
    let seq = TargetSequence::from_toml(SEQUENCE, &speaker).unwrap();
    let gt = generate(&forward, &seq, &declining_f0(120.0), 16000).unwrap();
    let samples: Vec<f64> = gt.samples.iter().map(|&v| v as f64).collect();
    (forward, gt, samples)
}

#[test]
fn model_speech_gets_a_lower_ceiling_and_loses_its_f2_f3_bias() {
    let (forward, gt, samples) = model_speech();
    // Praat's order (10 at 5000 Hz): the bias the ceiling search is meant to remove. The
    // default order 11 removes most of it already (see the next test).
    let mut base = AnalysisSettings::default();
    base.formant.extra_lpc_order = 0;
    let fixed = analyse_samples(&samples, 16000, &base).unwrap();
    let (chosen, choice) = analyse_with_chosen_ceiling(&base, &CeilingSearch::default(), |s| {
        analyse_samples(&samples, 16000, s)
    })
    .unwrap();
    let (b_fixed, b_chosen) = (
        f23_bias(&forward, &gt, &fixed),
        f23_bias(&forward, &gt, &chosen),
    );
    println!(
        "ceiling {:.0} Hz; F2/F3 bias at 5000 Hz {:+.1} / {:+.1} %, at the chosen one {:+.1} / {:+.1} %",
        choice.max_formant_hz,
        100.0 * b_fixed[0],
        100.0 * b_fixed[1],
        100.0 * b_chosen[0],
        100.0 * b_chosen[1]
    );
    assert!(choice.max_formant_hz < 4900.0, "{choice:?}");
    assert_eq!(
        choice.roughness.len(),
        CeilingSearch::default().grid().unwrap().len()
    );
    // The default ceiling's bias is real (premise) and the chosen ceiling removes most of it.
    assert!(
        b_fixed[1] > 0.05,
        "premise: F3 bias at 5000 Hz {}",
        b_fixed[1]
    );
    for q in 0..2 {
        assert!(
            b_chosen[q].abs() < 0.3 * b_fixed[q].abs().max(0.01),
            "F{} bias {} at the chosen ceiling vs {} at 5000 Hz",
            q + 2,
            b_chosen[q],
            b_fixed[q]
        );
    }
}

/// At the default LPC order (11: five formants and a real pole for the spectral tilt) the
/// 5000 Hz ceiling leaves little F2/F3 bias on the same speech. Measured +0.8 / +0.7 %.
#[test]
fn default_order_leaves_little_f2_f3_bias_on_model_speech() {
    let (forward, gt, samples) = model_speech();
    let track = analyse_samples(&samples, 16000, &AnalysisSettings::default()).unwrap();
    let b = f23_bias(&forward, &gt, &track);
    println!(
        "F2/F3 bias at 5000 Hz, default order: {:+.1} / {:+.1} %",
        100.0 * b[0],
        100.0 * b[1]
    );
    for (q, bias) in b.iter().enumerate() {
        assert!(bias.abs() < 0.02, "F{} bias {bias}", q + 2);
    }
}

#[test]
fn silence_keeps_the_reference_ceiling_and_bad_searches_are_refused() {
    let silence = vec![0.0; 16000];
    let base = AnalysisSettings::default();
    let (_, choice) = analyse_with_chosen_ceiling(&base, &CeilingSearch::default(), |s| {
        analyse_samples(&silence, 16000, s)
    })
    .unwrap();
    assert_eq!(choice.max_formant_hz, 5000.0);
    assert!(choice.roughness.iter().all(|r| r.1.is_none()));
    for bad in [
        CeilingSearch {
            step_hz: 0.0,
            ..Default::default()
        },
        CeilingSearch {
            lowest_hz: 6000.0,
            ..Default::default()
        },
        CeilingSearch {
            tolerance: f64::NAN,
            ..Default::default()
        },
    ] {
        let e = analyse_with_chosen_ceiling(&base, &bad, |s| analyse_samples(&silence, 16000, s))
            .unwrap_err();
        assert!(e.to_string().contains("ceiling search"), "{e}");
    }
}
