//! Robustness of WAV reading: every bad input gives a clear `AnalysisError` (never a panic),
//! every supported format decodes to the same analysis.

mod common;

use std::path::{Path, PathBuf};

use proptest::prelude::*;
use vtinv::analysis::testsignal::{steady_vowel, MALE_VOWELS};
use vtinv::analysis::{
    analyse_samples, analyse_wav, probe_wav, AnalysisError, AnalysisSettings, ChannelSelect,
    SampleKind, WavSource,
};

/// F1 of a decoded synthetic /a/ must match the in-memory analysis this closely (relative).
const DECODE_TOLERANCE: f64 = 0.02;
/// A float32 sample against the f64 it was rounded from (|x| <= 1: half an f32 ulp at 1 is
/// 6e-8).
const F32_DECODE_TOLERANCE: f64 = 1e-7;
/// Median F1 of each channel of a stereo file against its synthetic vowel's F1 (Hz):
/// measured 0.002 Hz (/a/) and 0.021 Hz (/u/), session 10 (the fit is exact on these
/// vowels, see analysis_accuracy); the bounds were 40 and 30 Hz. Swapped channels would be
/// 430 Hz off.
const CHANNEL_F1_TOL_HZ: f64 = 0.1;

fn temp_dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("vtinv-analysis-robust-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(name: &str, bytes: &[u8]) -> PathBuf {
    let p = temp_dir().join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// A WAV file: fmt (optionally WAVE_FORMAT_EXTENSIBLE) + data, with `data_size` declared.
fn wav_bytes(
    tag: u16,
    channels: u16,
    rate: u32,
    bits: u16,
    data: &[u8],
    declared: Option<u32>,
    extensible: bool,
) -> Vec<u8> {
    let fmt = common::wav_fmt_chunk(tag, channels, rate, bits, extensible);
    let mut b = Vec::new();
    b.extend_from_slice(b"RIFF");
    b.extend_from_slice(&((4 + 8 + fmt.len() + 8 + data.len()) as u32).to_le_bytes());
    b.extend_from_slice(b"WAVEfmt ");
    b.extend_from_slice(&(fmt.len() as u32).to_le_bytes());
    b.extend_from_slice(&fmt);
    b.extend_from_slice(b"data");
    b.extend_from_slice(&declared.unwrap_or(data.len() as u32).to_le_bytes());
    b.extend_from_slice(data);
    b
}

fn encode_int(samples: &[f64], bits: u16) -> Vec<u8> {
    let mut out = Vec::new();
    for &x in samples {
        let full = (1i64 << (bits - 1)) as f64;
        let v = ((x * full).round() as i64).clamp(-(1i64 << (bits - 1)), (1i64 << (bits - 1)) - 1);
        match bits {
            8 => out.push((v + 128) as u8),
            16 => out.extend_from_slice(&(v as i16).to_le_bytes()),
            24 => out.extend_from_slice(&(v as i32).to_le_bytes()[..3]),
            32 => out.extend_from_slice(&(v as i32).to_le_bytes()),
            _ => unreachable!(),
        }
    }
    out
}

fn encode_f32(samples: &[f64]) -> Vec<u8> {
    samples
        .iter()
        .flat_map(|&x| (x as f32).to_le_bytes())
        .collect()
}

fn pcm16(samples: &[f64], rate: u32) -> Vec<u8> {
    wav_bytes(1, 1, rate, 16, &encode_int(samples, 16), None, false)
}

fn vowel_a(rate: u32) -> Vec<f64> {
    steady_vowel(&MALE_VOWELS[2].1, 120.0, 0.4, rate)
}

fn median_f1(track: &vtinv::analysis::Track) -> f64 {
    let mut v: Vec<f64> = track.voiced().filter_map(|f| f.formants_hz[0]).collect();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn analyse(
    path: &Path,
) -> Result<(vtinv::analysis::Track, vtinv::analysis::AnalysisSummary), AnalysisError> {
    analyse_wav(path, ChannelSelect::Mix, &AnalysisSettings::default())
}

#[test]
fn empty_file() {
    let p = write("empty.wav", b"");
    let e = analyse(&p).unwrap_err();
    assert!(matches!(e, AnalysisError::Empty(_)), "{e}");
    assert!(e.to_string().contains("empty"), "{e}");
}

#[test]
fn riff_header_only() {
    let p = write("riff_only.wav", b"RIFF\x04\x00\x00\x00WAVE");
    let e = analyse(&p).unwrap_err();
    assert!(matches!(e, AnalysisError::NotWav { .. }), "{e}");
    assert!(e.to_string().contains("header only"), "{e}");
    let p = write("riff_short.wav", b"RIFF\x04\x00");
    assert!(matches!(
        analyse(&p).unwrap_err(),
        AnalysisError::NotWav { .. }
    ));
}

#[test]
fn header_without_data_bytes_is_truncated() {
    let mut b = pcm16(&[], 16_000);
    b[40..44].copy_from_slice(&1000u32.to_le_bytes());
    let p = write("header_only.wav", &b);
    let e = analyse(&p).unwrap_err();
    assert!(matches!(e, AnalysisError::Truncated { .. }), "{e}");
}

#[test]
fn truncated_data_chunk() {
    let mut b = pcm16(&vowel_a(16_000), 16_000);
    b.truncate(b.len() / 2);
    let p = write("truncated.wav", &b);
    let e = analyse(&p).unwrap_err();
    assert!(matches!(e, AnalysisError::Truncated { .. }), "{e}");
    assert!(e.to_string().contains("data chunk declares"), "{e}");
}

#[test]
fn non_wav_bytes_and_text() {
    let bin: Vec<u8> = (0..1000u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    let p = write("noise.bin", &bin);
    assert!(matches!(
        analyse(&p).unwrap_err(),
        AnalysisError::NotWav { .. }
    ));
    let p = write("notes.txt", b"time_s,f1_hz\n0.1,500\n");
    let e = analyse(&p).unwrap_err();
    assert!(e.to_string().contains("text file"), "{e}");
}

#[test]
fn directory_and_missing_file() {
    let e = analyse(&temp_dir()).unwrap_err();
    assert!(matches!(e, AnalysisError::IsDirectory(_)), "{e}");
    let e = analyse(&temp_dir().join("does-not-exist.wav")).unwrap_err();
    assert!(matches!(e, AnalysisError::Open { .. }), "{e}");
}

#[test]
fn zero_length_audio_is_an_error_and_short_audio_gives_empty_track() {
    // No samples is an error (an empty track only failed later, less clearly).
    let p = write("zero_len.wav", &pcm16(&[], 16_000));
    let e = analyse(&p).unwrap_err();
    assert!(matches!(e, AnalysisError::NoSamples(_)), "{e}");
    // Shorter than one window (50 ms): no frames.
    let p = write("short.wav", &pcm16(&vowel_a(16_000)[..400], 16_000));
    assert!(analyse(&p).unwrap().0.frames.is_empty());
}

#[test]
fn all_zero_audio_is_unvoiced_without_formants() {
    let p = write("zeros.wav", &pcm16(&vec![0.0; 16_000], 16_000));
    let (track, _) = analyse(&p).unwrap();
    assert_eq!(track.frames.len(), 96);
    for f in &track.frames {
        assert!(!f.voiced && f.f0_hz.is_none());
        assert!(f.formants_hz.iter().all(Option::is_none));
        assert!(f.bandwidths_hz.iter().all(Option::is_none));
    }
}

#[test]
fn clipped_audio_is_analysed_and_reported() {
    let x: Vec<f64> = vowel_a(16_000)
        .iter()
        .map(|v| (v * 4.0).clamp(-1.0, 1.0))
        .collect();
    let p = write("clipped.wav", &pcm16(&x, 16_000));
    let (track, summary) = analyse(&p).unwrap();
    assert!(
        summary.clipped_fraction > 0.01,
        "{}",
        summary.clipped_fraction
    );
    assert!(track.voiced().count() > track.frames.len() / 2);
}

#[test]
fn nan_and_inf_in_float_wav_are_errors() {
    for (name, bad) in [
        ("nan", f64::NAN),
        ("inf", f64::INFINITY),
        ("neginf", f64::NEG_INFINITY),
    ] {
        let mut x = vowel_a(16_000);
        x[1234] = bad;
        let p = write(
            &format!("{name}.wav"),
            &wav_bytes(3, 1, 16_000, 32, &encode_f32(&x), None, false),
        );
        let e = analyse(&p).unwrap_err();
        assert!(
            matches!(e, AnalysisError::NonFinite { frame: 1234, .. }),
            "{e}"
        );
        assert!(e.to_string().contains("NaN or infinite"), "{e}");
    }
    let mut x = vowel_a(16_000);
    x[10] = f64::NAN;
    assert!(matches!(
        analyse_samples(&x, 16_000, &AnalysisSettings::default()),
        Err(AnalysisError::NonFinite { .. })
    ));
}

/// A WAV written to a pipe (ffmpeg, sox) carries the "unknown length" marker 0xFFFFFFFF as
/// its RIFF and data sizes: the data runs to the end of the file, and it decodes exactly as
/// the same audio with the sizes filled in. (Refused as truncated before session 6.)
#[test]
fn streamed_wav_with_unknown_length_reads_to_the_end() {
    let samples = vowel_a(16_000);
    let normal = pcm16(&samples, 16_000);
    let mut streamed = normal.clone();
    streamed[4..8].copy_from_slice(&0xFFFF_FFFFu32.to_le_bytes());
    streamed[40..44].copy_from_slice(&0xFFFF_FFFFu32.to_le_bytes());
    // A trailing odd byte (a partial sample frame) is ignored, as in any data chunk.
    streamed.push(0x7f);
    let pn = write("normal_for_streamed.wav", &normal);
    let ps = write("streamed.wav", &streamed);
    let (info_n, info_s) = (probe_wav(&pn).unwrap(), probe_wav(&ps).unwrap());
    assert_eq!(info_s.frames, samples.len() as u64);
    assert_eq!(info_s.frames, info_n.frames);
    let (track_n, _) = analyse(&pn).unwrap();
    let (track_s, _) = analyse(&ps).unwrap();
    assert_eq!(track_n, track_s);
    // A size just below the marker is a real size: still truncated.
    let mut b = normal.clone();
    b[40..44].copy_from_slice(&0xFFFF_FFFEu32.to_le_bytes());
    assert!(matches!(
        analyse(&write("almost_streamed.wav", &b)).unwrap_err(),
        AnalysisError::Truncated { .. }
    ));
}

#[test]
fn huge_declared_sizes_do_not_allocate() {
    let base = pcm16(&vowel_a(16_000)[..1000], 16_000);
    // Data chunk declaring ~4 GB.
    let mut b = base.clone();
    b[40..44].copy_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
    assert!(matches!(
        analyse(&write("huge_data.wav", &b)).unwrap_err(),
        AnalysisError::Truncated { .. }
    ));
    // fmt chunk declaring ~4 GB.
    let mut b = base.clone();
    b[16..20].copy_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
    assert!(matches!(
        analyse(&write("huge_fmt.wav", &b)).unwrap_err(),
        AnalysisError::Truncated { .. }
    ));
    // An unknown chunk declaring ~4 GB before the data.
    let mut b = b"RIFF\x00\x00\x00\x00WAVEJUNK\xf0\xff\xff\xff".to_vec();
    b.extend_from_slice(&base[12..]);
    assert!(matches!(
        analyse(&write("huge_junk.wav", &b)).unwrap_err(),
        AnalysisError::Truncated { .. }
    ));
    // RIFF size lies (too big): ignored, the chunks are what counts.
    let (honest, _) = analyse(&write("riff_size_honest.wav", &base)).unwrap();
    assert!(!honest.frames.is_empty());
    let mut b = base.clone();
    b[4..8].copy_from_slice(&0xFFFF_FFFFu32.to_le_bytes());
    let (lying, _) = analyse(&write("riff_size.wav", &b)).unwrap();
    assert_eq!(lying, honest, "a lying RIFF size changed the analysis");
}

#[test]
fn bad_fmt_fields() {
    let x = encode_int(&vowel_a(16_000)[..2000], 16);
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("rate_low", wav_bytes(1, 1, 4_000, 16, &x, None, false)),
        ("rate_high", wav_bytes(1, 1, 384_000, 16, &x, None, false)),
        ("bits12", wav_bytes(1, 1, 16_000, 12, &x, None, false)),
        ("float64", wav_bytes(3, 1, 16_000, 64, &x, None, false)),
        ("adpcm", wav_bytes(2, 1, 16_000, 16, &x, None, false)),
        (
            "zero_channels",
            wav_bytes(1, 0, 16_000, 16, &x, None, false),
        ),
    ];
    for (name, b) in cases {
        let e = analyse(&write(&format!("{name}.wav"), &b)).unwrap_err();
        let msg = e.to_string();
        assert!(!msg.is_empty(), "{name}");
        match name {
            "rate_low" | "rate_high" => {
                assert!(
                    matches!(e, AnalysisError::SampleRate { .. }),
                    "{name}: {msg}"
                )
            }
            "bits12" | "float64" | "adpcm" => {
                assert!(
                    matches!(e, AnalysisError::Unsupported { .. }),
                    "{name}: {msg}"
                )
            }
            _ => assert!(matches!(e, AnalysisError::NotWav { .. }), "{name}: {msg}"),
        }
    }
    // Block align inconsistent with channels x bits.
    let mut b = wav_bytes(1, 1, 16_000, 16, &x, None, false);
    b[32..34].copy_from_slice(&4u16.to_le_bytes());
    assert!(matches!(
        analyse(&write("align.wav", &b)).unwrap_err(),
        AnalysisError::NotWav { .. }
    ));
    // data before fmt.
    let p = write(
        "data_first.wav",
        b"RIFF\x00\x00\x00\x00WAVEdata\x00\x00\x00\x00",
    );
    assert!(matches!(
        analyse(&p).unwrap_err(),
        AnalysisError::NotWav { .. }
    ));
}

#[test]
fn max_formant_above_nyquist_is_an_error() {
    let x = steady_vowel(&MALE_VOWELS[2].1, 120.0, 0.3, 8_000);
    let p = write("rate8k.wav", &pcm16(&x, 8_000));
    let e = analyse(&p).unwrap_err();
    assert!(
        matches!(e, AnalysisError::InvalidSettings(_)) && e.to_string().contains("Nyquist"),
        "{e}"
    );
    let mut s = AnalysisSettings::default();
    s.formant.max_formant_hz = 4000.0;
    let (track, _) = analyse_wav(&p, ChannelSelect::Mix, &s).unwrap();
    let f1 = median_f1(&track);
    // At 8 kHz with a 4000 Hz ceiling the LPC sees only four formants' worth of spectrum;
    // 5 % (other_sample_rates_are_resampled allows 6 % between rates).
    const LOW_RATE_F1_REL_TOL: f64 = 0.05;
    assert!(
        (f1 - 730.0).abs() / 730.0 < LOW_RATE_F1_REL_TOL,
        "8 kHz F1 {f1}"
    );
}

#[test]
fn absurd_closed_phase_settings_are_refused_with_the_field_named() {
    let x = steady_vowel(&MALE_VOWELS[2].1, 120.0, 0.3, 16_000);
    type Setter = fn(&mut AnalysisSettings);
    let cases: [(&str, Setter); 4] = [
        ("closed-phase fraction", |s| {
            s.formant.closed_phase_fraction = 1.5
        }),
        ("closed-phase delay", |s| {
            s.formant.closed_phase_delay_ms = f64::NAN
        }),
        ("closed-phase largest shift", |s| {
            s.formant.closed_phase_max_shift = -0.1
        }),
        ("closed-phase largest shift", |s| {
            s.formant.closed_phase_max_shift = f64::INFINITY
        }),
    ];
    for (field, set) in cases {
        let mut s = AnalysisSettings::default();
        set(&mut s);
        let e = analyse_samples(&x, 16_000, &s).unwrap_err();
        assert!(
            matches!(e, AnalysisError::InvalidSettings(_)) && e.to_string().contains(field),
            "{field}: {e}"
        );
    }
}

#[test]
fn every_sample_format_decodes_alike() {
    let settings = AnalysisSettings::default();
    let x = vowel_a(16_000);
    let reference = median_f1(&analyse_samples(&x, 16_000, &settings).unwrap());
    let mut cases: Vec<(String, Vec<u8>, SampleKind, u16)> = Vec::new();
    for bits in [8u16, 16, 24, 32] {
        cases.push((
            format!("int{bits}"),
            wav_bytes(1, 1, 16_000, bits, &encode_int(&x, bits), None, false),
            SampleKind::Int,
            bits,
        ));
    }
    cases.push((
        "float32".into(),
        wav_bytes(3, 1, 16_000, 32, &encode_f32(&x), None, false),
        SampleKind::Float,
        32,
    ));
    cases.push((
        "ext16".into(),
        wav_bytes(1, 1, 16_000, 16, &encode_int(&x, 16), None, true),
        SampleKind::Int,
        16,
    ));
    cases.push((
        "extfloat".into(),
        wav_bytes(3, 1, 16_000, 32, &encode_f32(&x), None, true),
        SampleKind::Float,
        32,
    ));
    for (name, bytes, kind, bits) in cases {
        let p = write(&format!("fmt_{name}.wav"), &bytes);
        let info = probe_wav(&p).unwrap();
        assert_eq!(
            (info.sample_kind, info.bits_per_sample, info.frames),
            (kind, bits, x.len() as u64),
            "{name}"
        );
        // Sample by sample: within the format's quantisation step of the signal written
        // (a wrong scale, offset or byte order would be far off; F1 alone would not see a
        // gain or a sign).
        let mut src = WavSource::open(&p, ChannelSelect::Mix).unwrap();
        let mut decoded = Vec::new();
        while src.read_block(&mut decoded, 4096).unwrap() > 0 {}
        assert_eq!(decoded.len(), x.len(), "{name}");
        let step = match kind {
            SampleKind::Float => F32_DECODE_TOLERANCE,
            SampleKind::Int => 1.0 / (1u64 << (bits - 1)) as f64,
        };
        let worst = decoded
            .iter()
            .zip(&x)
            .map(|(d, e)| (d - e).abs())
            .fold(0.0f64, f64::max);
        assert!(
            worst <= step,
            "{name}: samples off by {worst:e} (step {step:e})"
        );
        let (track, _) = analyse(&p).unwrap();
        let f1 = median_f1(&track);
        println!("{name}: F1 {f1:.1} Hz (in memory {reference:.1} Hz)");
        let tolerance = if bits == 8 {
            2.0 * DECODE_TOLERANCE
        } else {
            DECODE_TOLERANCE
        };
        assert!(
            (f1 - reference).abs() / reference < tolerance,
            "{name}: F1 {f1} vs {reference}"
        );
    }
}

#[test]
fn stereo_mix_and_channel_selection() {
    let a = vowel_a(16_000);
    let u = steady_vowel(&MALE_VOWELS[4].1, 120.0, 0.4, 16_000);
    let interleaved: Vec<f64> = a.iter().zip(u.iter()).flat_map(|(l, r)| [*l, *r]).collect();
    let p = write(
        "stereo.wav",
        &wav_bytes(1, 2, 16_000, 16, &encode_int(&interleaved, 16), None, false),
    );
    let s = AnalysisSettings::default();
    let (left, _) = analyse_wav(&p, ChannelSelect::Index(0), &s).unwrap();
    let (right, _) = analyse_wav(&p, ChannelSelect::Index(1), &s).unwrap();
    println!(
        "channel 0 (/a/) F1 {:.3} Hz, channel 1 (/u/) F1 {:.3} Hz",
        median_f1(&left),
        median_f1(&right)
    );
    let (a_f1, u_f1) = (
        MALE_VOWELS[2].1.formants_hz[0],
        MALE_VOWELS[4].1.formants_hz[0],
    );
    assert!(
        (median_f1(&left) - a_f1).abs() < CHANNEL_F1_TOL_HZ,
        "{}",
        median_f1(&left)
    );
    assert!(
        (median_f1(&right) - u_f1).abs() < CHANNEL_F1_TOL_HZ,
        "{}",
        median_f1(&right)
    );
    let (mix, _) = analyse_wav(&p, ChannelSelect::Mix, &s).unwrap();
    assert!(!mix.frames.is_empty());
    let e = analyse_wav(&p, ChannelSelect::Index(2), &s).unwrap_err();
    assert!(
        matches!(
            e,
            AnalysisError::Channel {
                channel: 2,
                channels: 2,
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn other_sample_rates_are_resampled() {
    // Burg LPC's bias on this vowel depends a little on the spectrum above 5 kHz (which the
    // resampler removes), so the rates agree to RATE_TOLERANCE, not exactly.
    const RATE_TOLERANCE: f64 = 0.06;
    for rate in [11_025u32, 22_050, 44_100, 48_000, 96_000] {
        let x = vowel_a(rate);
        let p = write(&format!("rate{rate}.wav"), &pcm16(&x, rate));
        let (track, _) = analyse(&p).unwrap();
        let f1 = median_f1(&track);
        println!("{rate} Hz: F1 {f1:.1}");
        assert!(
            (f1 - 730.0).abs() / 730.0 < RATE_TOLERANCE,
            "{rate}: F1 {f1}"
        );
        // Same frame times whatever the rate.
        assert!(
            (track.frames[0].time_s - 0.025).abs() < 1e-9,
            "{rate}: {}",
            track.frames[0].time_s
        );
    }
}

#[test]
fn odd_sized_chunk_before_data_is_skipped() {
    let base = pcm16(&vowel_a(16_000), 16_000);
    let mut b = base[..36].to_vec();
    b.extend_from_slice(b"LIST\x03\x00\x00\x00abc\x00");
    b.extend_from_slice(&base[36..]);
    let (track, _) = analyse(&write("odd_chunk.wav", &b)).unwrap();
    // The chunk skipped right, the samples are the vowel's: the same exact fit as a clean
    // file (CHANNEL_F1_TOL_HZ; a data offset of one byte would garble every sample).
    let truth = MALE_VOWELS[2].1.formants_hz[0];
    let f1 = median_f1(&track);
    assert!((f1 - truth).abs() < CHANNEL_F1_TOL_HZ, "F1 {f1} vs {truth}");
}

/// Regression fixtures committed in tests/data/analysis/ (inputs found while fuzzing or
/// hand-made); each must give an error or a result, never a panic.
#[test]
fn committed_fixtures_do_not_panic() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/analysis");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "wav") {
            let r = analyse(&p);
            println!(
                "{}: {}",
                p.display(),
                r.as_ref()
                    .map(|_| "ok".to_string())
                    .unwrap_or_else(|e| e.to_string())
            );
            n += 1;
        }
    }
    assert!(n > 0);
}

fn check_no_panic(bytes: &[u8], name: &str) {
    let p = temp_dir().join(name);
    std::fs::write(&p, bytes).unwrap();
    // The result may be Ok or Err; what matters is that it returns.
    let _ = analyse(&p);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, .. ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
        check_no_panic(&bytes, "fuzz_random.wav");
    }

    #[test]
    fn mutated_headers_never_panic(
        mutations in proptest::collection::vec((0usize..80, any::<u8>()), 1..6),
        cut in 0usize..2000,
    ) {
        let x: Vec<f64> = (0..800).map(|k| (k as f64 * 0.3).sin() * 0.5).collect();
        let mut b = if cut % 2 == 0 {
            pcm16(&x, 16_000)
        } else {
            wav_bytes(3, 2, 16_000, 32, &encode_f32(&x), None, true)
        };
        for (i, v) in mutations {
            if i < b.len() {
                b[i] = v;
            }
        }
        b.truncate(cut.max(1).min(b.len()));
        check_no_panic(&b, "fuzz_mutated.wav");
    }
}
