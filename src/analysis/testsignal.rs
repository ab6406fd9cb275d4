//! Synthetic vowels with known formants, for tests and benchmarks.
//!
//! Source-filter synthesis: a Rosenberg glottal pulse train at F0 (open phase 40 %, closing
//! phase 16 % of the period; F0 may vary, the phase is integrated so the pulse train stays
//! continuous), through a cascade of second-order resonators (Klatt's digital resonator,
//! unity gain at 0 Hz, coefficients updated every sample so formants may vary in time),
//! then lip radiation as a first difference. The result is scaled to a peak of 0.5.
//!
//! Resonator bandwidths are -3 dB bandwidths, the convention of the analysis layer.

use std::f64::consts::PI;

/// Formants and bandwidths of a vowel (Hz).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VowelSpec {
    /// F1-F4 (Hz).
    pub formants_hz: [f64; 4],
    /// -3 dB bandwidths of F1-F4 (Hz).
    pub bandwidths_hz: [f64; 4],
}

/// Typical adult male vowels: F1-F3 of Peterson & Barney (1952), F4 and bandwidths in the
/// ranges of Fant (1972) / Hawks & Miller (1995).
pub const MALE_VOWELS: [(&str, VowelSpec); 5] = [
    (
        "i",
        VowelSpec {
            formants_hz: [270.0, 2290.0, 3010.0, 3700.0],
            bandwidths_hz: [60.0, 100.0, 150.0, 200.0],
        },
    ),
    (
        "e",
        VowelSpec {
            formants_hz: [530.0, 1840.0, 2480.0, 3500.0],
            bandwidths_hz: [70.0, 90.0, 140.0, 200.0],
        },
    ),
    (
        "a",
        VowelSpec {
            formants_hz: [730.0, 1090.0, 2440.0, 3400.0],
            bandwidths_hz: [90.0, 90.0, 140.0, 200.0],
        },
    ),
    (
        "o",
        VowelSpec {
            formants_hz: [570.0, 840.0, 2410.0, 3400.0],
            bandwidths_hz: [80.0, 80.0, 130.0, 200.0],
        },
    ),
    (
        "u",
        VowelSpec {
            formants_hz: [300.0, 870.0, 2240.0, 3400.0],
            bandwidths_hz: [60.0, 80.0, 120.0, 200.0],
        },
    ),
];

/// Rosenberg (1971) glottal flow pulse at `phase` in [0, 1) of the period: rising
/// `0.5 (1 - cos(π t / Tp))` over the open phase `Tp = 0.4`, falling `cos(π (t - Tp) / 2 Tn)`
/// over `Tn = 0.16`, zero while closed.
pub fn rosenberg_pulse(phase: f64) -> f64 {
    const OPEN: f64 = 0.40;
    const CLOSING: f64 = 0.16;
    let t = phase.rem_euclid(1.0);
    if t < OPEN {
        0.5 * (1.0 - (PI * t / OPEN).cos())
    } else if t < OPEN + CLOSING {
        (PI * (t - OPEN) / (2.0 * CLOSING)).cos()
    } else {
        0.0
    }
}

/// Synthesise `duration_s` at `sample_rate_hz`; `f0_hz(t)` and `vowel(t)` give F0 and the
/// formants at time `t` (s). Formants at or above the Nyquist frequency are skipped.
pub fn synthesize(
    sample_rate_hz: u32,
    duration_s: f64,
    f0_hz: impl Fn(f64) -> f64,
    vowel: impl Fn(f64) -> VowelSpec,
) -> Vec<f64> {
    let fs = sample_rate_hz as f64;
    let n = (duration_s.max(0.0) * fs).round() as usize;
    let dt = 1.0 / fs;
    let mut out = Vec::with_capacity(n);
    let mut phase = 0.0f64;
    let mut state = [[0.0f64; 2]; 4];
    let mut previous = 0.0;
    for k in 0..n {
        let t = k as f64 * dt;
        let mut x = rosenberg_pulse(phase);
        phase = (phase + f0_hz(t).max(0.0) * dt).rem_euclid(1.0);
        let v = vowel(t);
        for (s, (&f, &bw)) in state
            .iter_mut()
            .zip(v.formants_hz.iter().zip(v.bandwidths_hz.iter()))
        {
            if !(f > 0.0 && f < fs / 2.0 && bw > 0.0) {
                continue;
            }
            let c = -(-2.0 * PI * bw * dt).exp();
            let b = 2.0 * (-PI * bw * dt).exp() * (2.0 * PI * f * dt).cos();
            let a = 1.0 - b - c;
            let y = a * x + b * s[0] + c * s[1];
            s[1] = s[0];
            s[0] = y;
            x = y;
        }
        out.push(x - previous);
        previous = x;
    }
    let peak = out.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if peak > 0.0 {
        out.iter_mut().for_each(|v| *v *= 0.5 / peak);
    }
    out
}

/// A steady vowel at constant F0.
pub fn steady_vowel(
    spec: &VowelSpec,
    f0_hz: f64,
    duration_s: f64,
    sample_rate_hz: u32,
) -> Vec<f64> {
    synthesize(sample_rate_hz, duration_s, |_| f0_hz, |_| *spec)
}

/// A vowel gliding linearly from `from` to `to` over the duration (formants, bandwidths).
pub fn vowel_glide(
    from: &VowelSpec,
    to: &VowelSpec,
    f0_hz: f64,
    duration_s: f64,
    sample_rate_hz: u32,
) -> Vec<f64> {
    let d = duration_s.max(1e-9);
    synthesize(
        sample_rate_hz,
        duration_s,
        |_| f0_hz,
        |t| {
            let u = (t / d).clamp(0.0, 1.0);
            let mut v = *from;
            for k in 0..4 {
                v.formants_hz[k] += u * (to.formants_hz[k] - from.formants_hz[k]);
                v.bandwidths_hz[k] += u * (to.bandwidths_hz[k] - from.bandwidths_hz[k]);
            }
            v
        },
    )
}

/// Write mono samples as a 16-bit PCM WAV file (atomically), e.g. to feed the CLI in tests.
pub fn write_wav_16bit(
    path: &std::path::Path,
    samples: &[f64],
    sample_rate_hz: u32,
) -> Result<(), crate::io::IoError> {
    let mut bytes = Vec::with_capacity(44 + 2 * samples.len());
    let data_len = (2 * samples.len()) as u32;
    bytes.extend_from_slice(b"RIFF");
    bytes.extend_from_slice(&(36 + data_len).to_le_bytes());
    bytes.extend_from_slice(b"WAVEfmt ");
    bytes.extend_from_slice(&16u32.to_le_bytes());
    bytes.extend_from_slice(&1u16.to_le_bytes());
    bytes.extend_from_slice(&1u16.to_le_bytes());
    bytes.extend_from_slice(&sample_rate_hz.to_le_bytes());
    bytes.extend_from_slice(&(2 * sample_rate_hz).to_le_bytes());
    bytes.extend_from_slice(&2u16.to_le_bytes());
    bytes.extend_from_slice(&16u16.to_le_bytes());
    bytes.extend_from_slice(b"data");
    bytes.extend_from_slice(&data_len.to_le_bytes());
    for &x in samples {
        let v = (x.clamp(-1.0, 1.0) * 32767.0).round() as i16;
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    crate::io::write_bytes_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pulse_is_continuous_and_bounded() {
        let mut last = rosenberg_pulse(0.0);
        for k in 1..=1000 {
            let v = rosenberg_pulse(k as f64 / 1000.0);
            assert!((0.0..=1.0).contains(&v));
            assert!((v - last).abs() < 0.05, "jump at {k}");
            last = v;
        }
    }

    #[test]
    fn steady_vowel_has_peak_half() {
        let x = steady_vowel(&MALE_VOWELS[2].1, 120.0, 0.2, 16_000);
        assert_eq!(x.len(), 3200);
        let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!((peak - 0.5).abs() < 1e-12);
    }
}
