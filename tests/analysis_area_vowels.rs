//! Issue 4 acceptance on vowels synthesised from measured area functions: the analysis layer's
//! F1-F3 tracks against the formants the lossy transfer function gives for the same tract
//! (Fant 1960 and Story 2008 tables), and the shipped test vowels `corpora/vowels/*.wav`.
//!
//! Regenerate the shipped vowels (after a change to the synthesiser) with
//! `cargo test --release --test analysis_area_vowels -- --ignored regenerate_shipped_vowels`.

mod common;
use common::{median, relative_errors};

use std::path::{Path, PathBuf};

use vtinv::acoustics::{
    normalize_peak, synthesize, write_wav, AreaFunction, FormantSettings, FormantSolver,
    SynthesisSettings, TransferSettings,
};
use vtinv::analysis::{analyse_samples, analyse_wav, AnalysisSettings, ChannelSelect, Track};

/// Issue 4 targets: median absolute relative error over voiced frames, pooled over vowels.
const TARGET_F1_ERROR: f64 = 0.03;
const TARGET_F2_ERROR: f64 = 0.02;
const TARGET_F3_ERROR: f64 = 0.02;
/// Bounds asserted (the current guarantee). Where one is looser than its target, the test
/// prints a NOTE. Measured (16 vowels, 896 voiced frames): F1 0.49 %, F2 0.56 %, F3 0.52 %
/// with the defaults (LPC order 11 and the closed-phase refit; order 11 without the refit:
/// 2.13 %, 1.39 %, 0.75 %; order 10: 2.55 %, 1.42 %, 0.82 %; before energy-weighted LP and
/// the /u/ tracker fixes: 6.80 %, 1.88 %, 1.21 %). All three
/// meet the issue 4 targets. Harmonic attraction of F1 (session 4: Story /I/ 437 Hz tracked at
/// 397 Hz, F0 190 Hz) is gone with the closed-phase refit; the largest per-vowel F1 error left
/// is Story /u/ at F0 250 Hz (2.93 %).
const MAX_F1_ERROR: f64 = 0.03;
const MAX_F2_ERROR: f64 = 0.02;
const MAX_F3_ERROR: f64 = 0.02;
/// The shipped set is only /a i u/ at F0 120 Hz, so its pooled F1 median is the /i/ value:
/// 0.65 % measured with the defaults (order 11 without the closed-phase refit: 5.92 %; order
/// 10: 6.80 %; before: 10.04 %; F1 278 Hz tracked at 256 Hz, next to the 2nd harmonic at
/// 240 Hz). Bound: the 3 % target since session 5 (8 % before). F2 and F3 use the same
/// bounds as above.
const MAX_SHIPPED_F1_ERROR: f64 = 0.03;
/// Vowels on which the analysis layer is known to fail: their frames stay in the pooled
/// medians above, but they are exempt from the per-vowel check. None since session 5: the
/// shipped u_fant (F0 120 Hz) used to miss its F2 bound (6.09 % against 6 %; F1 pulled to the
/// 2nd harmonic, 12.3 %); with LPC order 11 and the closed-phase refit it is at 0.50 / 0.80 /
/// 0.10 % F1-F3 and is checked like every other vowel.
const KNOWN_TRACKER_FAILURES: [&str; 0] = [];
/// Per-vowel median errors F1-F3 of every vowel (measured worst, session 5: 2.93 % (Story /u/
/// at F0 250 Hz), 1.34 %, 1.09 %; session 4: 9.25 %, 4.27 %, 1.35 %, with bounds 15, 6 and
/// 3 %, tightened here to keep about twice the measured margin).
const MAX_VOWEL_ERROR: [f64; 3] = [0.06, 0.03, 0.02];
/// Steady synthetic vowels should be voiced on almost all frames.
const MIN_VOICED_FRACTION: f64 = 0.8;

const RATE: u32 = 16_000;
const DURATION_S: f64 = 0.6;
/// Base F0s cycled over the vowels (the 100-250 Hz range).
const BASE_F0S: [f64; 4] = [100.0, 140.0, 190.0, 250.0];
/// Slow F0 variation: relative depth and rate of a sinusoidal vibrato plus a linear drift.
const F0_VIBRATO_DEPTH: f64 = 0.02;
const F0_VIBRATO_HZ: f64 = 4.0;
const F0_DRIFT: f64 = -0.04;

/// Shipped vowels: Fant (1960) /a i u/, 0.5 s, 16 kHz, 16-bit, peak-normalised.
const SHIPPED: [&str; 3] = ["a", "i", "u"];
const SHIPPED_DURATION_S: f64 = 0.5;
const SHIPPED_F0_HZ: f64 = 120.0;
const SHIPPED_PEAK: f32 = 0.9;
const SHIPPED_MAX_BYTES: u64 = 20_000;

fn data(name: &str) -> String {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn vowels_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("corpora/vowels")
}

fn fant() -> Vec<(String, AreaFunction)> {
    AreaFunction::parse_vowel_table(&data("fant1960_area_functions.csv")).unwrap()
}

fn all_tracts() -> Vec<(String, AreaFunction)> {
    let mut out: Vec<(String, AreaFunction)> = fant()
        .into_iter()
        .map(|(v, af)| (format!("Fant {v}"), af))
        .collect();
    for (v, af) in AreaFunction::parse_vowel_table(&data("story2008_area_functions.csv")).unwrap() {
        out.push((format!("Story {v}"), af));
    }
    assert_eq!(out.len(), 16, "5 Fant + 11 Story vowels");
    out
}

/// F1-F3 of the lossy transfer function (default settings: all losses, closed glottis).
fn tf_formants(solver: &mut FormantSolver, af: &AreaFunction) -> [f64; 3] {
    let f = solver.formants(af);
    let fr = f.frequencies();
    assert!(fr.len() >= 3, "transfer function has {} formants", fr.len());
    [fr[0], fr[1], fr[2]]
}

fn solver() -> FormantSolver {
    FormantSolver::new(TransferSettings::default(), FormantSettings::default()).unwrap()
}

fn f0_contour(base: f64, duration: f64) -> impl Fn(f64) -> f64 {
    move |t: f64| {
        base * (1.0
            + F0_VIBRATO_DEPTH * (2.0 * std::f64::consts::PI * F0_VIBRATO_HZ * t).sin()
            + F0_DRIFT * (t / duration - 0.5))
    }
}

fn synth(af: &AreaFunction, f0_base: f64, duration: f64) -> Vec<f32> {
    let f0 = f0_contour(f0_base, duration);
    synthesize(
        &[(0.0, af.clone())],
        &f0,
        duration,
        &SynthesisSettings::default(),
    )
    .unwrap()
}

/// Adds one vowel's errors to `pooled`, prints its row, checks its own medians against
/// [`MAX_VOWEL_ERROR`] (unless a known failure), returns its voiced fraction.
fn score(name: &str, f0: f64, track: &Track, truth: &[f64; 3], pooled: &mut [Vec<f64>; 3]) -> f64 {
    let voiced = track.voiced().count() as f64 / track.frames.len().max(1) as f64;
    let mut row = format!(
        "{name:<10} {f0:>5.0} {voiced:>6.2}  TF {:>5.0} {:>5.0} {:>5.0} ",
        truth[0], truth[1], truth[2]
    );
    let mut medians = [0.0f64; 3];
    for (k, p) in pooled.iter_mut().enumerate() {
        let e = relative_errors(track, truth, k);
        let tracked = median(
            track
                .voiced()
                .filter_map(|f| f.formants_hz[k])
                .collect::<Vec<_>>(),
        );
        let m = median(e.clone());
        row += &format!(" F{} {:>5.0} ({:>5.2} %)", k + 1, tracked, 100.0 * m);
        p.extend(e);
        medians[k] = m;
    }
    println!("{row}");
    if KNOWN_TRACKER_FAILURES.contains(&name) {
        println!(
            "NOTE: {name}: known failure (see KNOWN_TRACKER_FAILURES), exempt from the per-vowel check"
        );
    } else {
        for k in 0..3 {
            assert!(
                medians[k] <= MAX_VOWEL_ERROR[k],
                "{name}: F{} median error {:.2} % > {:.0} %",
                k + 1,
                100.0 * medians[k],
                100.0 * MAX_VOWEL_ERROR[k]
            );
        }
    }
    voiced
}

fn check_pooled(what: &str, pooled: &[Vec<f64>; 3], bounds: [f64; 3]) {
    let targets = [TARGET_F1_ERROR, TARGET_F2_ERROR, TARGET_F3_ERROR];
    let medians: Vec<f64> = pooled.iter().map(|p| median(p.clone())).collect();
    for k in 0..3 {
        println!(
            "{what}: F{} median abs rel error {:.2} % over {} voiced frames (target {:.0} %, bound {:.0} %)",
            k + 1,
            100.0 * medians[k],
            pooled[k].len(),
            100.0 * targets[k],
            100.0 * bounds[k]
        );
        if medians[k] > targets[k] {
            println!(
                "NOTE: {what}: F{} misses the issue 4 target ({:.2} % > {:.0} %)",
                k + 1,
                100.0 * medians[k],
                100.0 * targets[k]
            );
        }
        if bounds[k] > targets[k] {
            println!(
                "NOTE: F{} bound {:.0} % is looser than the issue 4 target {:.0} %",
                k + 1,
                100.0 * bounds[k],
                100.0 * targets[k]
            );
        }
    }
    for k in 0..3 {
        assert!(
            medians[k] <= bounds[k],
            "{what}: F{} median error {:.2} % > {:.0} %",
            k + 1,
            100.0 * medians[k],
            100.0 * bounds[k]
        );
    }
}

#[test]
fn area_function_vowels_tracked_formants_match_transfer_function() {
    let settings = AnalysisSettings::default();
    let mut solver = solver();
    let mut pooled: [Vec<f64>; 3] = Default::default();
    let mut pooled_working: [Vec<f64>; 3] = Default::default();
    println!("vowel         F0 voiced  transfer-function F1-F3  tracked median (median error)");
    for (i, (name, af)) in all_tracts().iter().enumerate() {
        let f0 = BASE_F0S[i % BASE_F0S.len()];
        let truth = tf_formants(&mut solver, af);
        let x: Vec<f64> = synth(af, f0, DURATION_S)
            .iter()
            .map(|&s| s as f64)
            .collect();
        assert!(x.iter().all(|s| s.is_finite()));
        let track = analyse_samples(&x, RATE, &settings).unwrap();
        let voiced = score(name, f0, &track, &truth, &mut pooled);
        if !KNOWN_TRACKER_FAILURES.contains(&name.as_str()) {
            for (k, p) in pooled_working.iter_mut().enumerate() {
                p.extend(relative_errors(&track, &truth, k));
            }
        }
        assert!(
            voiced >= MIN_VOICED_FRACTION,
            "{name}: voiced fraction {voiced:.2}"
        );
    }
    for (k, p) in pooled_working.iter().enumerate() {
        println!(
            "(for information) without the known failures: F{} median {:.2} % over {} frames",
            k + 1,
            100.0 * median(p.clone()),
            p.len()
        );
    }
    check_pooled(
        "area-function vowels",
        &pooled,
        [MAX_F1_ERROR, MAX_F2_ERROR, MAX_F3_ERROR],
    );
}

fn shipped_samples(af: &AreaFunction) -> Vec<f32> {
    let mut x = synth(af, SHIPPED_F0_HZ, SHIPPED_DURATION_S);
    normalize_peak(&mut x, SHIPPED_PEAK);
    x
}

#[test]
fn shipped_vowels_decode_and_match_transfer_function() {
    let settings = AnalysisSettings::default();
    let mut solver = solver();
    let tracts = fant();
    let mut pooled: [Vec<f64>; 3] = Default::default();
    for v in SHIPPED {
        let path = vowels_dir().join(format!("{v}_fant.wav"));
        let bytes = std::fs::metadata(&path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
            .len();
        assert!(
            bytes < SHIPPED_MAX_BYTES,
            "{}: {bytes} bytes",
            path.display()
        );
        let reader = hound::WavReader::open(&path).unwrap();
        let spec = reader.spec();
        assert_eq!(
            (spec.channels, spec.sample_rate, spec.bits_per_sample),
            (1, RATE, 16)
        );
        assert_eq!(spec.sample_format, hound::SampleFormat::Int);
        let n = reader.duration() as usize;
        assert_eq!(n, (SHIPPED_DURATION_S * RATE as f64).round() as usize);
        let peak = reader
            .into_samples::<i16>()
            .map(|s| (s.unwrap() as i32).abs())
            .max()
            .unwrap();
        let expect = (SHIPPED_PEAK * 32767.0).round() as i32;
        assert!(
            (peak - expect).abs() <= 1,
            "{v}: peak {peak}, expected {expect}"
        );

        let af = &tracts.iter().find(|(l, _)| l == v).unwrap().1;
        let truth = tf_formants(&mut solver, af);
        let (track, summary) = analyse_wav(&path, ChannelSelect::Mix, &settings).unwrap();
        assert_eq!(summary.audio.sample_rate_hz, RATE);
        let voiced = score(
            &format!("{v}_fant"),
            SHIPPED_F0_HZ,
            &track,
            &truth,
            &mut pooled,
        );
        assert!(
            voiced >= MIN_VOICED_FRACTION,
            "{v}: voiced fraction {voiced:.2}"
        );
    }
    check_pooled(
        "shipped vowels",
        &pooled,
        [MAX_SHIPPED_F1_ERROR, MAX_F2_ERROR, MAX_F3_ERROR],
    );
}

/// Writes `corpora/vowels/{a,i,u}_fant.wav` and prints their transfer-function formants
/// (for corpora/vowels/README.md).
#[test]
#[ignore = "regenerates the shipped test data"]
fn regenerate_shipped_vowels() {
    let mut solver = solver();
    let tracts = fant();
    std::fs::create_dir_all(vowels_dir()).unwrap();
    for v in SHIPPED {
        let af = &tracts.iter().find(|(l, _)| l == v).unwrap().1;
        let f = solver.formants(af);
        let path = vowels_dir().join(format!("{v}_fant.wav"));
        write_wav(&path, &shipped_samples(af), RATE).unwrap();
        println!(
            "{}: F1-F4 {:?} Hz, B1-B4 {:?} Hz",
            path.display(),
            f.frequencies()
                .iter()
                .take(4)
                .map(|x| x.round())
                .collect::<Vec<_>>(),
            f.bandwidths()
                .iter()
                .take(4)
                .map(|x| x.round())
                .collect::<Vec<_>>()
        );
    }
}
