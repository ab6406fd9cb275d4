//! Acceptance tests of the time-domain synthesiser: agreement with the frequency-domain
//! transfer function, closures, determinism, WAV output.

use rustfft::{num_complex::Complex64, FftPlanner};
use vtinv::acoustics::{
    formants, normalize_peak, synthesize, transfer_function, write_wav, AreaFunction, F0Contour,
    FormantSettings, Losses, SynthesisSettings, TransferSettings, TubeSimulator,
};

/// Impulse-response peaks vs transfer-function formants, F1-F3 (acceptance: 2 %).
const SYNTH_VS_TF_REL_TOL: f64 = 0.02;
/// Impulse-response peaks vs the transfer function of the very tube the simulator runs (its
/// cell areas and rounded length): only the time-domain method differs.
const SYNTH_VS_OWN_TUBE_REL_TOL: f64 = 0.01;
/// Largest relative tract-length error from cell quantisation.
const LENGTH_REL_TOL: f64 = 0.01;

fn data(name: &str) -> String {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn test_tracts() -> Vec<(String, AreaFunction)> {
    let mut out = vec![(
        "uniform".to_string(),
        AreaFunction::uniform_tube(17.5, 3.0, 35).unwrap(),
    )];
    for file in [
        "fant1960_area_functions.csv",
        "story2008_area_functions.csv",
    ] {
        for (v, af) in AreaFunction::parse_vowel_table(&data(file)).unwrap() {
            if ["a", "i", "u", "/i/", "/A/", "/u/"].contains(&v.as_str()) {
                out.push((format!("{file} {v}"), af));
            }
        }
    }
    assert_eq!(out.len(), 7);
    out
}

/// Peaks (Hz) of a magnitude spectrum in dB sampled every `df` Hz from 0, with parabolic
/// interpolation in dB (the same analysis for the simulator and the transfer function).
fn spectral_peaks(db: &[f64], df: f64, max_hz: f64) -> Vec<f64> {
    let mut peaks = Vec::new();
    for k in 2..((max_hz / df) as usize).min(db.len() - 1) {
        if db[k] > db[k - 1] && db[k] >= db[k + 1] {
            let (a, b, c) = (db[k - 1], db[k], db[k + 1]);
            peaks.push((k as f64 + 0.5 * (a - c) / (a - 2.0 * b + c)) * df);
        }
    }
    peaks
}

/// Peaks of |FFT| of the simulator's lip-flow impulse response, and the FFT bin spacing.
fn impulse_response_peaks(sim: &mut TubeSimulator, n: usize, max_hz: f64) -> (Vec<f64>, f64) {
    sim.reset();
    let mut buf: Vec<Complex64> = (0..n)
        .map(|k| Complex64::new(sim.step(if k == 0 { 1.0 } else { 0.0 }), 0.0))
        .collect();
    assert!(buf.iter().all(|x| x.re.is_finite()));
    FftPlanner::new().plan_fft_forward(n).process(&mut buf);
    let df = sim.internal_rate_hz() / n as f64;
    let db: Vec<f64> = buf
        .iter()
        .map(|c| 20.0 * c.norm().max(1e-300).log10())
        .collect();
    (spectral_peaks(&db, df, max_hz), df)
}

/// Peaks of |H(f)| of the frequency-domain model on the same frequency grid.
fn transfer_function_peaks(
    af: &AreaFunction,
    s: &TransferSettings,
    df: f64,
    max_hz: f64,
) -> Vec<f64> {
    let n = (max_hz / df) as usize + 2;
    let freqs: Vec<f64> = (0..n).map(|k| k as f64 * df).collect();
    let h = transfer_function(af, s, &freqs).unwrap();
    let db: Vec<f64> = h
        .iter()
        .map(|c| 20.0 * c.norm().max(1e-300).log10())
        .collect();
    spectral_peaks(&db, df, max_hz)
}

fn nearest(peaks: &[f64], f: f64) -> f64 {
    peaks
        .iter()
        .copied()
        .min_by(|a, b| (a - f).abs().total_cmp(&(b - f).abs()))
        .unwrap_or(f64::NAN)
}

/// The frequency-domain settings with the same physics as the default time-domain line: all
/// losses (yielding walls, viscous, thermal, radiation), closed glottis.
fn matched_settings() -> TransferSettings {
    TransferSettings::default()
}

/// Rigid-wall variants of both models (`wall_vibration: false` / `losses.wall = false`).
fn rigid_wall_settings() -> (SynthesisSettings, TransferSettings) {
    (
        SynthesisSettings {
            wall_vibration: false,
            ..SynthesisSettings::default()
        },
        TransferSettings {
            losses: Losses {
                wall: false,
                ..Losses::ALL
            },
            ..TransferSettings::default()
        },
    )
}

#[test]
fn static_tract_impulse_response_matches_transfer_function() {
    let settings = SynthesisSettings::default();
    for (name, af) in test_tracts() {
        let mut sim = TubeSimulator::new(&af, &settings).unwrap();
        assert!(
            (sim.length_cm() - af.total_length_cm()).abs() <= LENGTH_REL_TOL * af.total_length_cm(),
            "{name}: simulated length {} vs {}",
            sim.length_cm(),
            af.total_length_cm()
        );
        let (peaks, df) = impulse_response_peaks(&mut sim, 1 << 15, 5000.0);
        // (a) Against the formants (poles) of the transfer function of the area function.
        let tf = formants(&af, &matched_settings(), &FormantSettings::default()).unwrap();
        for n in 0..3 {
            let f = tf.frequencies()[n];
            let p = nearest(&peaks, f);
            assert!(
                (p - f).abs() <= SYNTH_VS_TF_REL_TOL * f,
                "{name} F{}: impulse-response peak {p:.1} vs transfer function {f:.1} (peaks {peaks:?})",
                n + 1
            );
        }
        // (b) Against |H| peaks of the very tube the simulator runs (its cells as an area
        // function), analysed the same way: only the time-domain method differs.
        let own = af.resample(sim.cells()).unwrap();
        let own = AreaFunction::uniform_sections(
            sim.cell_length_cm(),
            &own.sections()
                .iter()
                .map(|s| s.area_cm2)
                .collect::<Vec<_>>(),
        )
        .unwrap();
        let tf_own = transfer_function_peaks(&own, &matched_settings(), df, 5000.0);
        // (Peaks below 100 Hz are the sub-dB yielding-wall ripple in both models, no formant.)
        let own_peaks: Vec<f64> = tf_own.iter().copied().filter(|&f| f >= 100.0).collect();
        assert!(
            own_peaks.len() >= 3,
            "{name}: only {} |H| peaks of the simulated tube above 100 Hz: {tf_own:?}",
            own_peaks.len()
        );
        for &fo in &own_peaks[..3] {
            let po = nearest(&peaks, fo);
            assert!(
                (po - fo).abs() <= SYNTH_VS_OWN_TUBE_REL_TOL * fo,
                "{name}: peak {po:.1} vs |H| peak of the simulated tube {fo:.1}"
            );
        }
    }
}

#[test]
fn rigid_wall_variants_agree_too() {
    let (synth, tf_settings) = rigid_wall_settings();
    for (name, af) in test_tracts() {
        let mut sim = TubeSimulator::new(&af, &synth).unwrap();
        let (peaks, _) = impulse_response_peaks(&mut sim, 1 << 15, 5000.0);
        let tf = formants(&af, &tf_settings, &FormantSettings::default()).unwrap();
        for n in 0..3 {
            let f = tf.frequencies()[n];
            let p = nearest(&peaks, f);
            assert!(
                (p - f).abs() <= SYNTH_VS_TF_REL_TOL * f,
                "{name} rigid walls F{}: peak {p:.1} vs transfer function {f:.1}",
                n + 1
            );
        }
        // The walls raise F1 in both models: rigid F1 is lower than the default one.
        let full = formants(
            &af,
            &TransferSettings::default(),
            &FormantSettings::default(),
        )
        .unwrap();
        assert!(tf.frequencies()[0] < full.frequencies()[0]);
    }
}

#[test]
fn length_quantisation_error_is_below_one_percent() {
    let settings = SynthesisSettings::default();
    for tenth_mm in 0..=60 {
        let length = 14.0 + 0.1 * tenth_mm as f64;
        let af = AreaFunction::uniform_tube(length, 2.0, 20).unwrap();
        let sim = TubeSimulator::new(&af, &settings).unwrap();
        assert!(
            (sim.length_cm() - length).abs() <= LENGTH_REL_TOL * length,
            "{length}"
        );
    }
}

fn vowel(label: &str) -> AreaFunction {
    AreaFunction::parse_vowel_table(&data("story2008_area_functions.csv"))
        .unwrap()
        .into_iter()
        .find(|(v, _)| v == label)
        .unwrap()
        .1
}

fn rms(x: &[f32]) -> f64 {
    (x.iter().map(|v| (*v as f64).powi(2)).sum::<f64>() / x.len().max(1) as f64).sqrt()
}

#[test]
fn closed_tract_is_silent_and_finite() {
    let settings = SynthesisSettings::default();
    let open = vowel("/A/");
    let mut areas: Vec<f64> = open.sections().iter().map(|s| s.area_cm2).collect();
    let l = open.sections()[0].length_cm;
    areas[30] = 0.0;
    let closed = AreaFunction::uniform_sections(l, &areas).unwrap();
    let y_open = synthesize(&[(0.0, open.clone())], &|_| 110.0, 0.3, &settings).unwrap();
    let y_closed = synthesize(&[(0.0, closed.clone())], &|_| 110.0, 0.3, &settings).unwrap();
    assert_eq!(y_closed.len(), 4800);
    assert!(y_closed.iter().all(|x| x.is_finite()));
    assert!(
        rms(&y_open) > 1e-3,
        "open tract too quiet: {}",
        rms(&y_open)
    );
    assert!(
        rms(&y_closed) < 1e-6 * rms(&y_open),
        "closed tract radiates {}",
        rms(&y_closed)
    );
    // Closed at the lips and at the glottis too.
    for i in [0, areas.len() - 1] {
        let mut a = open
            .sections()
            .iter()
            .map(|s| s.area_cm2)
            .collect::<Vec<_>>();
        a[i] = 0.0;
        let af = AreaFunction::uniform_sections(l, &a).unwrap();
        let y = synthesize(&[(0.0, af)], &|_| 110.0, 0.2, &settings).unwrap();
        assert!(
            y.iter().all(|x| x.is_finite()) && rms(&y) < 1e-6 * rms(&y_open),
            "closure at {i}"
        );
    }
    // A stop: open -> closed -> open. Finite throughout, silent-ish during the closure.
    let frames = vec![
        (0.0, open.clone()),
        (0.10, open.clone()),
        (0.12, closed.clone()),
        (0.22, closed),
        (0.24, open.clone()),
        (0.40, open),
    ];
    let y = synthesize(&frames, &|_| 110.0, 0.4, &settings).unwrap();
    assert!(y.iter().all(|x| x.is_finite()));
    let during = &y[(0.15 * 16000.0) as usize..(0.21 * 16000.0) as usize];
    let after = &y[(0.30 * 16000.0) as usize..(0.40 * 16000.0) as usize];
    // -40 dB: what is left is the decaying ring of the cavity in front of the closure.
    assert!(
        rms(during) < 1e-2 * rms(after),
        "closure {} vs open {}",
        rms(during),
        rms(after)
    );
    assert!(rms(after) > 0.3 * rms(&y_open));
}

#[test]
fn synthesis_is_deterministic() {
    let settings = SynthesisSettings::default();
    let frames = vec![
        (0.0, vowel("/A/")),
        (0.2, vowel("/i/")),
        (0.4, vowel("/u/")),
    ];
    let contour = F0Contour::new(vec![(0.0, 100.0), (0.4, 140.0)]).unwrap();
    let f0 = |t: f64| contour.at(t);
    let a = synthesize(&frames, &f0, 0.4, &settings).unwrap();
    let b = synthesize(&frames, &f0, 0.4, &settings).unwrap();
    assert_eq!(a.len(), 6400);
    assert!(
        a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
        "not bitwise identical"
    );
    assert!(a.iter().all(|x| x.is_finite()) && rms(&a) > 1e-3);
    let mut other = settings;
    other.source.seed += 1;
    let c = synthesize(&frames, &f0, 0.4, &other).unwrap();
    assert!(
        a.iter().zip(&c).any(|(x, y)| x != y),
        "the seed should change the aspiration noise"
    );
    // Unvoiced (f0 = 0) static tract: only the steady flow, which does not radiate once
    // its onset transient has died away.
    let u = synthesize(&frames[..1], &|_| 0.0, 0.4, &settings).unwrap();
    assert!(rms(&u[1600..]) < 1e-6 * rms(&a), "{}", rms(&u[1600..]));
}

#[test]
fn other_sample_rates_and_bad_input() {
    let af = vowel("/A/");
    for sr in [8000, 22050, 44100] {
        let s = SynthesisSettings {
            sample_rate_hz: sr,
            ..SynthesisSettings::default()
        };
        let y = synthesize(&[(0.0, af.clone())], &|_| 120.0, 0.1, &s).unwrap();
        assert_eq!(y.len(), (0.1 * sr as f64).round() as usize);
        assert!(y.iter().all(|x| x.is_finite()) && rms(&y) > 1e-4);
    }
    let s = SynthesisSettings::default();
    assert!(synthesize(&[], &|_| 120.0, 0.1, &s).is_err());
    assert!(synthesize(&[(0.1, af.clone()), (0.1, af.clone())], &|_| 120.0, 0.1, &s).is_err());
    assert!(synthesize(&[(0.0, af.clone())], &|_| 120.0, f64::NAN, &s).is_err());
    let bad = SynthesisSettings {
        sample_rate_hz: 0,
        ..SynthesisSettings::default()
    };
    assert!(synthesize(&[(0.0, af.clone())], &|_| 120.0, 0.1, &bad).is_err());
    // NaN F0 is treated as unvoiced, not propagated.
    let y = synthesize(&[(0.0, af)], &|_| f64::NAN, 0.1, &s).unwrap();
    assert!(y.iter().all(|x| x.is_finite()));
}

#[test]
fn wav_is_written_atomically_and_reads_back() {
    let dir = std::env::temp_dir().join(format!("vtinv-acoustics-wav-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("a.wav");
    let mut y = synthesize(
        &[(0.0, vowel("/A/"))],
        &|_| 120.0,
        0.25,
        &SynthesisSettings::default(),
    )
    .unwrap();
    normalize_peak(&mut y, 0.9);
    write_wav(&path, &y, 16000).unwrap();
    let mut reader = hound::WavReader::open(&path).unwrap();
    let spec = reader.spec();
    assert_eq!(
        (spec.channels, spec.sample_rate, spec.bits_per_sample),
        (1, 16000, 16)
    );
    let samples: Vec<i16> = reader.samples::<i16>().map(|s| s.unwrap()).collect();
    assert_eq!(samples.len(), y.len());
    let peak = samples.iter().map(|s| s.unsigned_abs()).max().unwrap();
    assert!((peak as f64 - 0.9 * 32767.0).abs() < 2.0, "{peak}");
    // Only the WAV is left (no temporary file).
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
    // Writing into a missing directory fails cleanly.
    assert!(write_wav(&dir.join("missing/x.wav"), &y, 16000).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn side_branches_in_the_time_domain_match_the_transfer_function() {
    use vtinv::acoustics::SideBranch;
    let settings = SynthesisSettings::default();
    for label in ["/A/", "/i/", "/u/"] {
        let af = vowel(label)
            .with_side_branch(SideBranch::piriform_fossa())
            .unwrap()
            .with_side_branch(SideBranch::piriform_fossa())
            .unwrap();
        let mut sim = TubeSimulator::new(&af, &settings).unwrap();
        let (peaks, _) = impulse_response_peaks(&mut sim, 1 << 15, 5000.0);
        let tf = formants(&af, &matched_settings(), &FormantSettings::default()).unwrap();
        let without = formants(
            &vowel(label),
            &matched_settings(),
            &FormantSettings::default(),
        )
        .unwrap();
        for n in 0..3 {
            let f = tf.frequencies()[n];
            let p = nearest(&peaks, f);
            assert!(
                (p - f).abs() <= SYNTH_VS_TF_REL_TOL * f,
                "{label} with fossae F{}: peak {p:.1} vs transfer function {f:.1}",
                n + 1
            );
        }
        // The branches matter (F1 moves by more than the tolerance for /A/), so the agreement
        // above is not just that of the tract without them.
        if label == "/A/" {
            let (a, b) = (without.frequencies()[0], tf.frequencies()[0]);
            assert!((a - b).abs() > SYNTH_VS_TF_REL_TOL * a, "{a} vs {b}");
        }
    }
}
