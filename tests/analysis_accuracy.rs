//! Accuracy of the formant and F0 tracks: synthetic vowels with known formants, and the real
//! CMU ARCTIC recording corpora/arctic_a0007.wav.

mod common;
use common::{median, relative_errors};

use std::path::Path;

use vtinv::analysis::testsignal::{steady_vowel, vowel_glide, MALE_VOWELS};
use vtinv::analysis::{analyse_samples, analyse_wav, AnalysisSettings, ChannelSelect};

/// The issue's targets for the median absolute relative error (F1, F2, F3), pooled over all
/// vowels and F0s; the regression bounds below are far tighter.
const ISSUE_TARGET_ERROR: [f64; 3] = [0.03, 0.02, 0.02];
/// Regression bounds on that pooled median. Measured (session 10): F1 0.0011 %, F2 0.0022 %,
/// F3 0.0020 %: the closed-phase refit (default) sees the free response of the all-pole
/// filter between the pulses, so it is exact on these vowels. Without it, at LPC order 11:
/// F1 2.23 %, F2 0.71 %, F3 0.69 %, worst F1 19.2 % (/i/ at 190 Hz); at Praat's order 10:
/// F1 1.96 %, F2 0.85 %, F3 0.38 %, worst F1 12.9 %; with Burg LPC on all frames, as Praat:
/// 3.81 %, 1.20 %, 0.56 %. The worst conditions there are harmonic attraction at high F0.
/// Until session 10 the bounds were the issue's targets, which no longer discriminated.
const MAX_POOLED_ERROR: [f64; 3] = [5e-5, 1e-4, 1e-4];
/// Worst single vowel/F0 condition (median over its frames): no condition may be wildly off.
/// F1 was bounded by 20 % until session 7, which let a regression through: the closed-phase
/// refit's guard (a 15 % limit on its F1 shift) threw the refit away exactly where it matters,
/// /i/ and /u/ at F0 190 Hz (worst F1 19.2 %). The guard now also allows half of F0
/// (`vtinv::analysis::engine::HARMONIC_PULL`). Measured (session 10): F1 0.171 % (/u/ at
/// 250 Hz), F2 0.0078 %, F3 0.0143 %; the bounds were 2 % each until then.
const MAX_CONDITION_ERROR: [f64; 3] = [0.005, 5e-4, 5e-4];
/// Voiced frames of a steady synthetic vowel (edges excluded) should almost all be voiced.
const MIN_SYNTH_VOICED: f64 = 0.9;
/// F0 of synthetic vowels: median relative error.
const MAX_F0_ERROR: f64 = 0.01;

const SYNTH_F0S: [f64; 4] = [100.0, 140.0, 190.0, 250.0];
const SYNTH_RATE: u32 = 16_000;
const SYNTH_DURATION_S: f64 = 0.6;

#[test]
fn synthetic_vowels_formants_within_tolerance() {
    let settings = AnalysisSettings::default();
    let mut pooled: [Vec<f64>; 3] = Default::default();
    let mut f0_errors = Vec::new();
    println!("vowel  F0   voiced  F1err%  F2err%  F3err%  F4err%");
    let mut worst = [0.0f64; 3];
    for (name, spec) in MALE_VOWELS.iter() {
        for &f0 in SYNTH_F0S.iter() {
            let x = steady_vowel(spec, f0, SYNTH_DURATION_S, SYNTH_RATE);
            let track = analyse_samples(&x, SYNTH_RATE, &settings).unwrap();
            let voiced = track.voiced().count() as f64 / track.frames.len() as f64;
            assert!(
                voiced >= MIN_SYNTH_VOICED,
                "/{name}/ at {f0} Hz: voiced fraction {voiced}"
            );
            let mut row = Vec::new();
            for k in 0..4 {
                let e = relative_errors(&track, &spec.formants_hz, k);
                let m = median(e.clone());
                row.push(m);
                if k < 3 {
                    worst[k] = worst[k].max(m);
                    pooled[k].extend(e);
                }
            }
            f0_errors.extend(
                track
                    .voiced()
                    .filter_map(|f| f.f0_hz)
                    .map(|v| (v - f0).abs() / f0),
            );
            println!(
                "/{name}/  {f0:>4}  {voiced:.2}   {:>5.2}   {:>5.2}   {:>5.2}   {:>5.2}",
                100.0 * row[0],
                100.0 * row[1],
                100.0 * row[2],
                100.0 * row[3]
            );
        }
    }
    let m: Vec<f64> = pooled.iter().map(|e| median(e.clone())).collect();
    let f0m = median(f0_errors);
    println!(
        "pooled median abs relative error: F1 {:.4} %, F2 {:.4} %, F3 {:.4} %; worst condition F1 {:.4} %, F2 {:.4} %, F3 {:.4} %; F0 {:.4} %",
        100.0 * m[0],
        100.0 * m[1],
        100.0 * m[2],
        100.0 * worst[0],
        100.0 * worst[1],
        100.0 * worst[2],
        100.0 * f0m
    );
    for k in 0..3 {
        assert!(
            m[k] <= MAX_POOLED_ERROR[k],
            "F{} median error {:.4} % above the regression bound {} % (issue target {} %)",
            k + 1,
            100.0 * m[k],
            100.0 * MAX_POOLED_ERROR[k],
            100.0 * ISSUE_TARGET_ERROR[k]
        );
    }
    for k in 0..3 {
        assert!(
            worst[k] <= MAX_CONDITION_ERROR[k],
            "worst F{} condition {}",
            k + 1,
            worst[k]
        );
    }
    assert!(f0m <= MAX_F0_ERROR, "F0 median error {f0m}");
}

#[test]
fn gliding_vowel_is_tracked_continuously() {
    // /a/ -> /i/ in 400 ms at 120 Hz: F2 rises 1090 -> 2290 Hz; the tracker must follow.
    let (a, i) = (MALE_VOWELS[2].1, MALE_VOWELS[0].1);
    let duration = 0.5;
    let x = vowel_glide(&a, &i, 120.0, duration, SYNTH_RATE);
    let track = analyse_samples(&x, SYNTH_RATE, &AnalysisSettings::default()).unwrap();
    let mut errors = Vec::new();
    for f in track.voiced() {
        let u = (f.time_s / duration).clamp(0.0, 1.0);
        let truth = a.formants_hz[1] + u * (i.formants_hz[1] - a.formants_hz[1]);
        errors.push(f.formants_hz[1].map_or(1.0, |v| (v - truth).abs() / truth));
    }
    let m = median(errors);
    println!(
        "glide /a/->/i/: F2 median relative error {:.2} %",
        100.0 * m
    );
    assert!(m < 0.05, "glide F2 error {m}");
}

/// Fraction of voiced frames expected in a read sentence.
const ARCTIC_VOICED_RANGE: (f64, f64) = (0.30, 0.80);
const ARCTIC_F1_RANGE: (f64, f64) = (200.0, 1000.0);
const ARCTIC_F2_RANGE: (f64, f64) = (700.0, 2600.0);
const ARCTIC_MIN_IN_RANGE: f64 = 0.90;
const ARCTIC_F2_JUMP_HZ: f64 = 400.0;
const ARCTIC_MAX_JUMP_FRACTION: f64 = 0.03;

#[test]
fn arctic_recording_tracks_are_plausible() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("corpora/arctic_a0007.wav");
    let (track, summary) =
        analyse_wav(&path, ChannelSelect::Mix, &AnalysisSettings::default()).unwrap();
    let n = track.frames.len();
    let voiced: Vec<_> = track.voiced().collect();
    let voiced_fraction = voiced.len() as f64 / n as f64;
    let in_range = |k: usize, r: (f64, f64)| {
        voiced
            .iter()
            .filter(|f| f.formants_hz[k].is_some_and(|v| v >= r.0 && v <= r.1))
            .count() as f64
            / voiced.len() as f64
    };
    let f1_ok = in_range(0, ARCTIC_F1_RANGE);
    let f2_ok = in_range(1, ARCTIC_F2_RANGE);
    // Jumps between consecutive voiced frames (adjacent in time).
    let mut pairs = 0usize;
    let mut jumps = 0usize;
    for w in track.frames.windows(2) {
        if w[0].voiced && w[1].voiced {
            if let (Some(a), Some(b)) = (w[0].formants_hz[1], w[1].formants_hz[1]) {
                pairs += 1;
                jumps += ((b - a).abs() > ARCTIC_F2_JUMP_HZ) as usize;
            }
        }
    }
    let jump_fraction = jumps as f64 / voiced.len() as f64;
    let f0s: Vec<f64> = voiced.iter().filter_map(|f| f.f0_hz).collect();
    let f0_median = median(f0s);
    println!(
        "arctic_a0007: {n} frames ({:.2} s), voiced {:.1} %, F1 in range {:.1} %, F2 in range {:.1} %, \
         F2 jumps > {ARCTIC_F2_JUMP_HZ} Hz {jumps}/{pairs} pairs = {:.2} % of voiced frames, median F0 {:.1} Hz, \
         clipped {:.4} %",
        summary.audio.duration_s(),
        100.0 * voiced_fraction,
        100.0 * f1_ok,
        100.0 * f2_ok,
        100.0 * jump_fraction,
        f0_median,
        100.0 * summary.clipped_fraction
    );
    assert!(
        voiced_fraction >= ARCTIC_VOICED_RANGE.0 && voiced_fraction <= ARCTIC_VOICED_RANGE.1,
        "voiced fraction {voiced_fraction}"
    );
    assert!(f1_ok >= ARCTIC_MIN_IN_RANGE, "F1 in range {f1_ok}");
    assert!(f2_ok >= ARCTIC_MIN_IN_RANGE, "F2 in range {f2_ok}");
    assert!(
        jump_fraction <= ARCTIC_MAX_JUMP_FRACTION,
        "F2 jumps {jump_fraction}"
    );
    // A male speaker.
    assert!((70.0..=200.0).contains(&f0_median), "median F0 {f0_median}");
}
