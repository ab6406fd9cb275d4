//! Round trip on ground truth the model itself produces: target sequences articulated by the
//! dynamic model (targets shifted from the speaker's phone table, rates unlike the tuning
//! examples), synthesised to audio, analysed, and inverted from the audio alone.
//!
//! Prints, per sequence: the tongue-point error (T1-T4, mean Euclidean distance over the
//! static frames) of the static inversion and of the dynamic re-simulation, the formant
//! misfit against the measured tracks and against the true formants of the synthesised tract,
//! and the tracker's own error against the true formants (context: the inversion can only
//! follow what the tracker measured; on frames it reads as a lost F2 it fits the true
//! formants rather than the measured ones).
//!
//! The inversion's settings were tuned on other sequences (i-u-e, o-a and e-a-i with other
//! targets and rates, not committed); these two are held out.
//!
//! Acceptance (issue 7) asks 1.6 mm and 2 %; the assertions below are regression bounds at
//! the level this version reaches (see README "Results"), not the acceptance.

mod common;

use vtinv::analysis::{analyse_samples, AnalysisSettings};
use vtinv::codebook::ModelForward;
use vtinv::control::TargetSequence;
use vtinv::eval::score::pearson;
use vtinv::inverse::groundtruth::{declining_f0, generate, ROUND_TRIP_SEQUENCES};
use vtinv::inverse::uncertainty::MIN_PLAUSIBLE_CANDIDATES;
use vtinv::inverse::{invert, InversionSettings, Problem, Source};
use vtinv::model::Speaker;

/// Mean tongue-point error (mm) of the static inversion at most (regression bound). Session 5
/// measured 2.26 mm (a-i-a) and 2.83 mm (e-o) after the tracker's order-11 LPC and
/// closed-phase refit (session 4: 3.66 and 4.77 mm, bound 5.0 mm); the bound keeps about
/// 0.7 mm for the millimetre-scale moves that small changes of the measured tracks cause
/// where the formants do not decide the shape (issue 7's 1.6 mm is not met). Session 6 (effort
/// prior of the initial path): 2.23 mm (a-i-a) and 1.17 mm (e-o); bound 3.5 -> 3.0 mm.
/// Since session 10 also one bound per sequence: measured 2.22 mm (a-i-a) and 1.20 mm (e-o),
/// sessions 9 and 10, plus the same 0.7 mm; the common bound let e-o lose 1.8 mm unnoticed.
const MAX_STATIC_POINT_ERROR_MM: f64 = 3.0;
/// The per-sequence static bounds: measured plus this margin (see above).
const STATIC_NOISE_MARGIN_MM: f64 = 0.7;
const AIA_STATIC_POINT_ERROR_MM: f64 = 2.22 + STATIC_NOISE_MARGIN_MM;
const EO_STATIC_POINT_ERROR_MM: f64 = 1.20 + STATIC_NOISE_MARGIN_MM;
// The per-sequence bounds are the tighter ones (the common bound alone could not fail).
const _: () = assert!(
    AIA_STATIC_POINT_ERROR_MM <= MAX_STATIC_POINT_ERROR_MM
        && EO_STATIC_POINT_ERROR_MM <= MAX_STATIC_POINT_ERROR_MM
);
/// Mean relative F1-F4 misfit of the static inversion against the measured tracks, each
/// formant, at most: issue 7's acceptance (2 %). Measured (sessions 9 and 10): a-i-a 1.0 /
/// 1.1 / 0.5 / 1.0 %, e-o 0.2 / 0.5 / 1.6 / 0.6 %.
const MAX_MEAN_STATIC_MISFIT_PCT: f64 = 2.0;
/// Mean tongue-point error (mm) of the dynamic re-simulation at most (regression bound).
/// Session 6 measured 2.32 mm (a-i-a) and 2.30 mm (e-o) with targets commanded 0.1 s ahead
/// (`inverse::dynamic::TARGET_LEAD_S`); with 0.04 s they were 2.86 and 3.08 mm.
const MAX_DYNAMIC_POINT_ERROR_MM: f64 = 2.8;
/// Median relative F1 and F2 misfit against the measured tracks at most.
const MAX_MEDIAN_F12_MISFIT: f64 = 0.03;

/// The shape uncertainty ([`vtinv::inverse::uncertainty`]) is checked against the true
/// error: a tongue point's error is within this many times its uncertainty ...
const CALIBRATION_FACTOR: f64 = 2.0;
/// ... for at least this fraction of the points (a spread that understates the ambiguity
/// fails it; measured in session 21: a-i-a 95 %, e-o 96 %) ...
const MIN_POINTS_WITHIN_CALIBRATION: f64 = 0.85;
/// ... and frames with a larger uncertainty have larger errors: Pearson r over the static
/// frames of their T1-T4 means at least this (measured: a-i-a 0.73, e-o 0.72).
const MIN_SPREAD_ERROR_CORRELATION: f64 = 0.5;

/// Static T1-T4 bound (mm) of each of [`ROUND_TRIP_SEQUENCES`], in its order.
const STATIC_BOUNDS_MM: [f64; 2] = [AIA_STATIC_POINT_ERROR_MM, EO_STATIC_POINT_ERROR_MM];

/// How far the speaker formant scale estimate of the model's own speech may be from 1
/// (measured in session 22: a-i-a 1.015, e-o 0.990).
const MAX_OWN_SCALE_ERROR: f64 = 0.05;

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

#[test]
fn inversion_of_model_generated_speech() {
    let speaker = Speaker::default_male();
    let fw = ModelForward::new(&speaker).unwrap();
    let cb = common::shipped_codebook();
    let problem = Problem::new(&fw, &speaker, &cb).unwrap();
    let settings = InversionSettings::default();
    println!(
        "| sequence | static frames | T1-T4 error static (mm) | T1-T4 error dynamic (mm) | \
         F1-F4 misfit static (%) | F1-F4 misfit dynamic (%) | F1-F4 misfit static vs true (%) \
         | tracker error F1-F4 (%) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for ((label, text), max_static_mm) in ROUND_TRIP_SEQUENCES.into_iter().zip(STATIC_BOUNDS_MM) {
        let seq = TargetSequence::from_toml(text, &speaker).unwrap();
        let gt = generate(&fw, &seq, &declining_f0(120.0), 16000).unwrap();
        let samples: Vec<f64> = gt.samples.iter().map(|&v| v as f64).collect();
        let track = analyse_samples(&samples, 16000, &AnalysisSettings::default()).unwrap();
        let inv = invert(&problem, &track, &settings, &|_, _, _| {}).unwrap();
        // The model's own speaker: its formant scale is 1.
        let scale = inv.summary.formant_scale_estimate.unwrap();
        println!("{label}: speaker formant scale estimate {scale:.3}");
        assert!(
            (scale - 1.0).abs() <= MAX_OWN_SCALE_ERROR,
            "{label}: the model's own speech estimated at formant scale {scale:.3}"
        );
        let (mut e_static, mut e_dyn, mut n) = (0.0, 0.0, 0usize);
        let mut tracker = [0.0; 4];
        let mut vs_true = [0.0; 4];
        let mut f12 = Vec::new();
        let mut frames = 0;
        // Shape uncertainty against the actual error: per frame (T1-T4 means) and per point.
        let (mut frame_spread, mut frame_error) = (Vec::new(), Vec::new());
        let (mut points_within, mut points) = (0usize, 0usize);
        let mut at_minimum = 0usize;
        for f in inv.frames.iter().filter(|f| f.source == Source::Static) {
            frames += 1;
            let truth = gt.points_mm_at(&fw, f.time_s);
            let est = f.points_mm.as_ref().unwrap();
            let dynamic = &f.dynamic.as_ref().unwrap().points_mm;
            let u = f
                .uncertainty
                .as_ref()
                .unwrap_or_else(|| panic!("{label}: a static frame without its uncertainty"));
            at_minimum += usize::from(u.candidates == MIN_PLAUSIBLE_CANDIDATES);
            let mut frame_e = 0.0;
            for p in ["T1", "T2", "T3", "T4"] {
                let e = dist(truth[p], est[p]);
                frame_e += e / 4.0;
                points += 1;
                points_within += usize::from(e <= CALIBRATION_FACTOR * u.points_mm[p]);
            }
            frame_spread.push(u.tongue_mm().unwrap());
            frame_error.push(frame_e);
            for p in ["T1", "T2", "T3", "T4"] {
                e_static += dist(truth[p], est[p]);
                e_dyn += dist(truth[p], dynamic[p]);
                n += 1;
            }
            let true_f = gt.formants_at(&fw, f.time_s).unwrap();
            let model = f.formants_model_hz.unwrap();
            for q in 0..4 {
                vs_true[q] += 100.0 * (model[q] - true_f[q]).abs() / true_f[q];
                if let Some(m) = f.formants_measured_hz[q] {
                    tracker[q] += 100.0 * (m - true_f[q]).abs() / true_f[q];
                    if q < 2 {
                        f12.push((model[q] - m).abs() / m);
                    }
                }
            }
        }
        assert!(frames > 40, "{label}: only {frames} static frames");
        let fmt = |e: &[Option<f64>; 4]| {
            e.iter()
                .map(|v| v.map_or("-".into(), |v| format!("{v:.1}")))
                .collect::<Vec<String>>()
                .join(" / ")
        };
        let dyn_err = inv.summary.dynamic_mean_formant_error_pct.unwrap();
        println!(
            "| {label} | {frames} | {:.2} | {:.2} | {} | {} | {} | {} |",
            e_static / n as f64,
            e_dyn / n as f64,
            fmt(&inv.summary.mean_formant_error_pct),
            fmt(&dyn_err),
            vs_true
                .map(|v| format!("{:.1}", v / frames as f64))
                .join(" / "),
            tracker
                .map(|v| format!("{:.1}", v / frames as f64))
                .join(" / ")
        );
        let spread_r = pearson(&frame_spread, &frame_error).unwrap();
        let within = points_within as f64 / points as f64;
        println!(
            "{label}: shape uncertainty T1-T4 {:.2} mm mean (error {:.2} mm), r(spread, error) \
             over frames {spread_r:.2}, points within {CALIBRATION_FACTOR} x spread {:.0} %, \
             frames at the minimum of {MIN_PLAUSIBLE_CANDIDATES} candidates {at_minimum} of {frames}",
            frame_spread.iter().sum::<f64>() / frames as f64,
            frame_error.iter().sum::<f64>() / frames as f64,
            100.0 * within
        );
        assert!(
            spread_r >= MIN_SPREAD_ERROR_CORRELATION,
            "{label}: the shape uncertainty does not follow the error (r = {spread_r:.2})"
        );
        assert!(
            within >= MIN_POINTS_WITHIN_CALIBRATION,
            "{label}: only {:.0} % of the tongue points within {CALIBRATION_FACTOR} x their \
             uncertainty",
            100.0 * within
        );
        let med = common::median(f12);
        assert!(
            e_static / (n as f64) <= max_static_mm,
            "{label}: static T1-T4 error {:.2} mm above this sequence's {max_static_mm:.2} mm",
            e_static / n as f64
        );
        for (q, m) in inv.summary.mean_formant_error_pct.iter().enumerate() {
            let m = m.unwrap_or_else(|| panic!("{label}: no static F{} misfit", q + 1));
            assert!(
                m <= MAX_MEAN_STATIC_MISFIT_PCT,
                "{label}: mean static F{} misfit {m:.2} %",
                q + 1
            );
        }
        assert!(
            e_dyn / (n as f64) <= MAX_DYNAMIC_POINT_ERROR_MM,
            "{label}: dynamic T1-T4 error {:.2} mm",
            e_dyn / n as f64
        );
        assert!(
            med <= MAX_MEDIAN_F12_MISFIT,
            "{label}: median F1/F2 misfit {med:.3}"
        );
    }
}
