//! F0 and voicing per frame: normalised autocorrelation (Boersma 1993, Praat's "To Pitch (ac)")
//! computed with an FFT, followed by a Viterbi path through the per-frame candidates.
//!
//! Per frame: a Hann window of `3 / f0_min` seconds centred on the frame time, local mean
//! removed; `r(τ)` is the autocorrelation of the windowed frame divided by that of the window,
//! normalised to `r(0) = 1`. Peaks of `r` for lags in `[1/f0_max, 1/f0_min]` are the voiced
//! candidates; strength = `r(peak) - octave_cost * log2(f0_min * τ)` (a small bias towards the
//! shorter lag, so that the period, not a multiple of it, wins). The unvoiced candidate's
//! strength is Praat's `voicing_threshold + max(0, 2 - (local_peak / global_peak) /
//! (silence_threshold / (1 + voicing_threshold)))`: quiet frames are unvoiced whatever their
//! periodicity. The path costs are Praat's: `voiced_unvoiced_cost` for a voicing change and
//! `octave_jump_cost * |log2(f_prev / f)|` for an F0 change, both scaled by `0.01 s / time step`.

use std::sync::Arc;

use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::num_complex::Complex;

/// Settings of the F0 / voicing analysis. Defaults are Praat's "To Pitch (ac)" defaults except
/// the F0 floor (60 Hz), the stricter voicing and silence thresholds and the low-band test.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PitchSettings {
    /// Lowest F0 searched (Hz); also sets the window length, `3 / f0_min_hz` s. Default 60.
    pub f0_min_hz: f64,
    /// Highest F0 searched (Hz). Default 400.
    pub f0_max_hz: f64,
    /// Minimum normalised autocorrelation for a frame to be voiced. Default 0.55 (Praat: 0.45;
    /// stricter here because the inverse solver wants frames whose formants can be trusted).
    pub voicing_threshold: f64,
    /// Frames whose peak amplitude is below this fraction of the recording's peak are
    /// unvoiced. Default 0.06 (Praat: 0.03; see `voicing_threshold`).
    pub silence_threshold: f64,
    /// Bias per octave towards higher F0 among candidates. Default 0.01.
    pub octave_cost: f64,
    /// Path cost per octave of F0 change between frames. Default 0.35.
    pub octave_jump_cost: f64,
    /// Path cost of a voiced/unvoiced change between frames. Default 0.14.
    pub voiced_unvoiced_cost: f64,
    /// Voiced candidates kept per frame. Default 4.
    pub max_candidates: usize,
    /// Upper edge of the "low band" (Hz; raised-cosine taper up to 1.5 times it).
    /// Default 1000.
    pub lowpass_hz: f64,
    /// A frame is voiced only if at least this fraction of its (mean-removed, windowed)
    /// energy lies in the low band: fricatives, whose noise can look periodic at short lags,
    /// have most of their energy higher up. Default 0.3.
    pub min_low_band_fraction: f64,
}

impl Default for PitchSettings {
    fn default() -> Self {
        PitchSettings {
            f0_min_hz: 60.0,
            f0_max_hz: 400.0,
            voicing_threshold: 0.55,
            silence_threshold: 0.06,
            octave_cost: 0.01,
            octave_jump_cost: 0.35,
            voiced_unvoiced_cost: 0.14,
            max_candidates: 4,
            lowpass_hz: 1000.0,
            min_low_band_fraction: 0.3,
        }
    }
}

/// One voiced candidate: F0 and strength (octave cost included).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PitchCandidate {
    /// F0 of the autocorrelation peak (Hz; lag parabolically interpolated).
    pub f0_hz: f64,
    /// Normalised autocorrelation at the peak plus `octave_cost * log2(f0_hz / f0_min_hz)`.
    pub strength: f64,
}

/// The smallest even length >= `min` with no prime factor above 5.
fn smooth_even_len(min: usize) -> usize {
    let is_smooth = |mut v: usize| {
        for f in [2, 3, 5] {
            while v.is_multiple_of(f) {
                v /= f;
            }
        }
        v == 1
    };
    let mut len = min.max(2);
    while !len.is_multiple_of(2) || !is_smooth(len) {
        len += 1;
    }
    len
}

/// Per-frame autocorrelation pitch analysis with a precomputed window and FFT plans.
pub(crate) struct PitchAnalyzer {
    sample_rate_hz: f64,
    window: Vec<f64>,
    window_ac: Vec<f64>,
    fft_len: usize,
    // Real-input transforms: the frame and the power spectrum are real, so half-length
    // complex FFTs do the work of the full-length ones.
    forward: Arc<dyn RealToComplex<f64>>,
    inverse: Arc<dyn ComplexToReal<f64>>,
    /// Time-domain buffer (the windowed frame, then the autocorrelation).
    buffer: Vec<f64>,
    /// Spectrum bins 0..=fft_len/2.
    spectrum: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
    normalised: Vec<f64>,
    lowpass: Vec<f64>,
    lag_min: usize,
    lag_max: usize,
    settings: PitchSettings,
}

impl PitchAnalyzer {
    pub(crate) fn new(sample_rate_hz: f64, settings: &PitchSettings) -> Self {
        let n = ((3.0 / settings.f0_min_hz) * sample_rate_hz)
            .round()
            .max(4.0) as usize;
        let window: Vec<f64> = (0..n)
            .map(|i| {
                let x = (i as f64 + 0.5) / n as f64;
                0.5 - 0.5 * (2.0 * std::f64::consts::PI * x).cos()
            })
            .collect();
        // Longest lag: one period of f0_min, but at most a third of the window, where the
        // window's own autocorrelation is still large enough to divide by.
        let lag_max = ((sample_rate_hz / settings.f0_min_hz).ceil() as usize + 1)
            .min(n / 3 + 1)
            .min(n - 2);
        let lag_min = ((sample_rate_hz / settings.f0_max_hz).floor() as usize).max(2);
        // Any length from n + lag_max + 2 up gives the exact (non-circular) autocorrelation
        // up to lag_max + 1; an even 5-smooth one (the FFT's fast radices) is much shorter than
        // the next power of two (e.g. 720 instead of 1024 for 669).
        let fft_len = smooth_even_len(n + lag_max + 2);
        let mut planner = RealFftPlanner::<f64>::new();
        let forward = planner.plan_fft_forward(fft_len);
        let inverse = planner.plan_fft_inverse(fft_len);
        let scratch_len = forward.get_scratch_len().max(inverse.get_scratch_len());
        // Weights of the half spectrum 0..=fft_len/2 (the other half mirrors it).
        let lowpass = (0..=fft_len / 2)
            .map(|k| {
                let f = k.min(fft_len - k) as f64 * sample_rate_hz / fft_len as f64;
                let (lo, hi) = (settings.lowpass_hz, 1.5 * settings.lowpass_hz);
                if f <= lo {
                    1.0
                } else if f >= hi {
                    0.0
                } else {
                    0.5 + 0.5 * (std::f64::consts::PI * (f - lo) / (hi - lo)).cos()
                }
            })
            .collect();
        let mut analyzer = PitchAnalyzer {
            lowpass,
            sample_rate_hz,
            window_ac: Vec::new(),
            fft_len,
            forward,
            inverse,
            buffer: vec![0.0; fft_len],
            spectrum: vec![Complex::new(0.0, 0.0); fft_len / 2 + 1],
            scratch: vec![Complex::new(0.0, 0.0); scratch_len],
            normalised: vec![0.0; lag_max + 2],
            lag_min,
            lag_max,
            settings: settings.clone(),
            window,
        };
        let w = analyzer.window.clone();
        analyzer.window_ac = analyzer.autocorrelation(&w);
        analyzer
    }

    /// Number of samples of the analysis window.
    pub(crate) fn window_len(&self) -> usize {
        self.window.len()
    }

    /// Autocorrelation of `x` (zero-padded), lags `0..=lag_max+1`, normalised to lag 0.
    fn autocorrelation(&mut self, x: &[f64]) -> Vec<f64> {
        for (slot, v) in self
            .buffer
            .iter_mut()
            .zip(x.iter().chain(std::iter::repeat(&0.0)))
        {
            *slot = *v;
        }
        if !self.power_spectrum_autocorrelation() {
            return vec![0.0; self.lag_max + 2];
        }
        let r0 = self.buffer[0];
        (0..self.lag_max + 2)
            .map(|k| if r0 > 0.0 { self.buffer[k] / r0 } else { 0.0 })
            .collect()
    }

    /// `buffer` (real, zero-padded) -> its spectrum -> power -> `buffer` = the (unnormalised)
    /// autocorrelation. `false` only if a transform refuses its buffers (never with the
    /// planned sizes).
    fn power_spectrum_autocorrelation(&mut self) -> bool {
        if self
            .forward
            .process_with_scratch(&mut self.buffer, &mut self.spectrum, &mut self.scratch)
            .is_err()
        {
            return false;
        }
        for c in self.spectrum.iter_mut() {
            *c = Complex::new(c.norm_sqr(), 0.0);
        }
        self.inverse
            .process_with_scratch(&mut self.spectrum, &mut self.buffer, &mut self.scratch)
            .is_ok()
    }

    /// Candidates of one frame (`frame.len() == window_len()`), strongest first, into `out`;
    /// returns the unvoiced candidate's strength.
    pub(crate) fn analyse(
        &mut self,
        frame: &[f64],
        global_peak: f64,
        out: &mut Vec<PitchCandidate>,
    ) -> f64 {
        out.clear();
        let s = &self.settings;
        let n = frame.len().min(self.window.len());
        let mean = frame[..n].iter().sum::<f64>() / n.max(1) as f64;
        for (slot, (x, w)) in self
            .buffer
            .iter_mut()
            .zip(frame[..n].iter().zip(self.window.iter()))
        {
            *slot = (x - mean) * w;
        }
        // The peak in four independent running maxima (one chain of `max` waits on each
        // comparison); the maximum does not depend on the order, so it is exactly the same.
        let mut peaks = [0.0f64; 4];
        let chunks = frame[..n].chunks_exact(4);
        for &x in chunks.remainder() {
            peaks[0] = peaks[0].max((x - mean).abs());
        }
        for c in chunks {
            for l in 0..4 {
                peaks[l] = peaks[l].max((c[l] - mean).abs());
            }
        }
        let local_peak = peaks.iter().copied().fold(0.0f64, f64::max);
        for slot in self.buffer[n..self.fft_len].iter_mut() {
            *slot = 0.0;
        }
        let relative = if global_peak > 0.0 {
            local_peak / global_peak
        } else {
            0.0
        };
        let unvoiced = s.voicing_threshold
            + (2.0 - relative / (s.silence_threshold / (1.0 + s.voicing_threshold))).max(0.0);
        if !(local_peak > 0.0) {
            return unvoiced;
        }
        if self
            .forward
            .process_with_scratch(&mut self.buffer, &mut self.spectrum, &mut self.scratch)
            .is_err()
        {
            return unvoiced;
        }
        // Band energies over the full spectrum: the bins strictly between DC and Nyquist
        // stand for themselves and their mirror images.
        let half = self.fft_len / 2;
        let (mut low, mut total) = (0.0, 0.0);
        for (k, (c, w)) in self
            .spectrum
            .iter_mut()
            .zip(self.lowpass.iter())
            .enumerate()
        {
            let p = c.norm_sqr();
            let m = if k == 0 || k == half { 1.0 } else { 2.0 };
            total += m * p;
            low += m * p * w;
            *c = Complex::new(p, 0.0);
        }
        if !(low >= s.min_low_band_fraction * total) {
            return unvoiced;
        }
        if self
            .inverse
            .process_with_scratch(&mut self.spectrum, &mut self.buffer, &mut self.scratch)
            .is_err()
        {
            return unvoiced;
        }
        let r0 = self.buffer[0];
        if !(r0 > 0.0) {
            return unvoiced;
        }
        for k in 0..self.normalised.len() {
            let w = self.window_ac[k];
            self.normalised[k] = if w > 1e-6 {
                self.buffer[k] / (r0 * w)
            } else {
                0.0
            };
        }
        let r = &self.normalised;
        // Candidates: local maxima above half the voicing threshold, parabolically interpolated.
        for k in self.lag_min.max(1)..=self.lag_max.min(r.len() - 2) {
            let (a, b, c) = (r[k - 1], r[k], r[k + 1]);
            if !(b > a && b >= c && b > 0.5 * s.voicing_threshold) {
                continue;
            }
            let denom = a - 2.0 * b + c;
            let delta = if denom < 0.0 {
                (0.5 * (a - c) / denom).clamp(-0.5, 0.5)
            } else {
                0.0
            };
            let peak = (b - 0.25 * (a - c) * delta).min(1.0);
            let lag = k as f64 + delta;
            let f0_hz = self.sample_rate_hz / lag;
            if f0_hz < s.f0_min_hz || f0_hz > s.f0_max_hz {
                continue;
            }
            let strength = peak + s.octave_cost * (f0_hz / s.f0_min_hz).log2();
            out.push(PitchCandidate { f0_hz, strength });
        }
        out.sort_by(|x, y| y.strength.total_cmp(&x.strength));
        out.truncate(s.max_candidates.max(1));
        unvoiced
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fft_lengths_are_even_and_5_smooth() {
        assert_eq!(smooth_even_len(669), 720);
        assert_eq!(smooth_even_len(1), 2);
        assert_eq!(smooth_even_len(1024), 1024);
        assert_eq!(smooth_even_len(1025), 1080);
        for min in 1..3000 {
            let len = smooth_even_len(min);
            assert!(len >= min && len.is_multiple_of(2) && len <= 2 * min.max(2));
        }
    }

    #[test]
    fn pulse_train_gives_its_f0() {
        let fs = 10_000.0;
        let settings = PitchSettings::default();
        let mut pa = PitchAnalyzer::new(fs, &settings);
        let n = pa.window_len();
        for f0 in [80.0, 123.0, 210.0, 350.0] {
            let frame: Vec<f64> = (0..n)
                .map(|i| {
                    let t = i as f64 / fs;
                    (2.0 * std::f64::consts::PI * f0 * t).sin()
                        + 0.5 * (4.0 * std::f64::consts::PI * f0 * t).sin()
                })
                .collect();
            let mut out = Vec::new();
            let unvoiced = pa.analyse(&frame, 1.5, &mut out);
            assert!(!out.is_empty());
            assert!(out[0].strength > unvoiced);
            assert!((out[0].f0_hz - f0).abs() / f0 < 0.01, "{f0}: {out:?}");
        }
        let mut out = Vec::new();
        let unvoiced = pa.analyse(&vec![0.0; n], 1.0, &mut out);
        assert!(out.is_empty() && unvoiced > 0.45);
    }
}
