//! The tracks picture: F1-F4 (and F0 on a second panel) over a grey-scale spectrogram.
//!
//! The spectrogram is computed in its own streaming pass at the analysis rate: at most
//! [`MAX_COLUMNS`] columns (one FFT of a 25.6 ms Hann window per column, at frame times
//! evenly subsampled) and [`ROWS`] frequency rows, so the picture stays small for long
//! recordings. Formant tracks are drawn on voiced frames only.

use std::path::Path;
use std::sync::Arc;

use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};

use super::{
    resample::StreamResampler, AnalysisError, AnalysisSettings, ChannelSelect, Track, WavSource,
};
use crate::svg::{Panel, Svg};

/// Most spectrogram columns drawn.
pub const MAX_COLUMNS: usize = 400;
/// Frequency rows of the spectrogram.
pub const ROWS: usize = 80;
/// Dynamic range shown (dB below the loudest cell).
pub const RANGE_DB: f64 = 60.0;

/// A coarse spectrogram: `power[column][row]` in dB, rows from 0 Hz to `max_hz`.
#[derive(Debug, Clone)]
pub struct Spectrogram {
    /// Centre time of each column (s).
    pub times_s: Vec<f64>,
    /// Top of the frequency axis (Hz): the analysis rate's Nyquist frequency.
    pub max_hz: f64,
    /// Power per column and row (dB, `10 log10` of the summed FFT bin power, not normalised);
    /// [`ROWS`] equal-width rows from 0 Hz up.
    pub power_db: Vec<Vec<f64>>,
}

struct Stft {
    fs: f64,
    window: Vec<f64>,
    fft: Arc<dyn Fft<f64>>,
    buf: Vec<Complex<f64>>,
    samples: Vec<f64>,
    start: usize,
    times: Vec<f64>,
    next: usize,
    out: Vec<Vec<f64>>,
}

impl Stft {
    fn column(&mut self, t: f64) {
        let n = self.window.len();
        let first = (t * self.fs - n as f64 / 2.0).round() as isize;
        for (j, slot) in self.buf.iter_mut().enumerate() {
            let v = if j < n {
                let k = first + j as isize;
                let x = if k >= self.start as isize {
                    self.samples
                        .get(k as usize - self.start)
                        .copied()
                        .unwrap_or(0.0)
                } else {
                    0.0
                };
                x * self.window[j]
            } else {
                0.0
            };
            *slot = Complex::new(v, 0.0);
        }
        self.fft.process(&mut self.buf);
        let half = self.buf.len() / 2;
        let mut rows = vec![0.0; ROWS];
        for (b, c) in self.buf[..half].iter().enumerate() {
            let r = (b * ROWS / half).min(ROWS - 1);
            rows[r] += c.norm_sqr();
        }
        self.out.push(
            rows.into_iter()
                .map(|p| 10.0 * (p + 1e-20).log10())
                .collect(),
        );
    }

    fn push(&mut self, x: &[f64], end: bool) {
        self.samples.extend_from_slice(x);
        let n = self.window.len();
        while self.next < self.times.len() {
            let t = self.times[self.next];
            let last = (t * self.fs + n as f64 / 2.0).ceil() as usize + 1;
            if !end && last > self.start + self.samples.len() {
                break;
            }
            self.column(t);
            self.next += 1;
        }
        // Drop samples no later column needs.
        if let Some(&t) = self.times.get(self.next) {
            let keep =
                ((t * self.fs - n as f64).floor().max(0.0) as usize).saturating_sub(self.start);
            if keep > 8192 {
                self.samples.drain(..keep.min(self.samples.len()));
                self.start += keep.min(self.samples.len() + keep);
            }
        }
    }
}

/// Compute the spectrogram of a WAV file at the settings' analysis rate, one column per
/// time in `times_s` (at most [`MAX_COLUMNS`] are used, evenly subsampled).
pub fn spectrogram_wav(
    path: &Path,
    channel: ChannelSelect,
    settings: &AnalysisSettings,
    times_s: &[f64],
) -> Result<Spectrogram, AnalysisError> {
    let mut src = WavSource::open(path, channel)?;
    let info = src.info().clone();
    let rate = settings.analysis_rate_hz(info.sample_rate_hz)?;
    let step = (times_s.len().div_ceil(MAX_COLUMNS)).max(1);
    let times: Vec<f64> = times_s.iter().step_by(step).copied().collect();
    let fs = rate as f64;
    let n = ((0.0256 * fs).round() as usize).max(8);
    let fft_len = n.next_power_of_two();
    let window = (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * (i as f64 + 0.5) / n as f64).cos())
        .collect();
    let mut stft = Stft {
        fs,
        window,
        fft: FftPlanner::new().plan_fft_forward(fft_len),
        buf: vec![Complex::new(0.0, 0.0); fft_len],
        samples: Vec::new(),
        start: 0,
        times: times.clone(),
        next: 0,
        out: Vec::new(),
    };
    let mut resampler = StreamResampler::new(info.sample_rate_hz, rate, info.frames)?;
    let mut block = Vec::new();
    let mut resampled = Vec::new();
    loop {
        block.clear();
        if src.read_block(&mut block, 8192)? == 0 {
            break;
        }
        resampled.clear();
        resampler.push(&block, &mut resampled)?;
        stft.push(&resampled, false);
    }
    resampled.clear();
    resampler.finish(&mut resampled)?;
    stft.push(&resampled, true);
    Ok(Spectrogram {
        times_s: times,
        max_hz: fs / 2.0,
        power_db: stft.out,
    })
}

const COLOURS: [&str; 4] = ["#d62728", "#1f77b4", "#2ca02c", "#ff7f0e"];

/// Render the tracks over the spectrogram (top panel) and F0 (bottom panel) as SVG. Any
/// input gives a valid picture (the fields are public): spectrogram columns without a time,
/// non-finite cells and times are not drawn, an unusable frequency range draws no
/// spectrogram, and a note on the top panel says what is missing.
pub fn render_tracks_svg(spec: &Spectrogram, track: &Track, title: &str) -> String {
    let mut notes = Vec::new();
    let t_end = track
        .frames
        .last()
        .map(|f| f.time_s)
        .into_iter()
        .chain(spec.times_s.last().copied())
        .filter(|t| t.is_finite())
        .fold(0.0f64, f64::max)
        + 0.01;
    let spectrum_ok = spec.max_hz.is_finite() && spec.max_hz > 0.0;
    if !spectrum_ok {
        notes.push(format!(
            "spectrogram range {} Hz: not drawn",
            crate::error::compact_number(spec.max_hz)
        ));
    } else if spec.power_db.iter().all(|c| c.is_empty()) {
        notes.push("no spectrogram".to_string());
    } else if spec.power_db.len() != spec.times_s.len() {
        notes.push(format!(
            "spectrogram of {} columns for {} times: unmatched columns not drawn",
            spec.power_db.len(),
            spec.times_s.len()
        ));
    }
    if track.frames.is_empty() {
        notes.push("no frames".to_string());
    }
    let mut svg = Svg::new(900.0, 640.0);
    let top = Panel {
        left: 70.0,
        top: 50.0,
        width: 780.0,
        height: 360.0,
        x_min: 0.0,
        x_max: t_end,
        y_min: 0.0,
        y_max: if spectrum_ok { spec.max_hz } else { 5000.0 },
    };
    let max_db = spec
        .power_db
        .iter()
        .flatten()
        .copied()
        .filter(|db| db.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    let half = match spec.times_s.as_slice() {
        [a, b, ..] if (b - a).is_finite() && b > a => (b - a) / 2.0,
        _ => 0.005,
    };
    // Zip: a column without a time (or a time without a column) is not drawn.
    let columns = spec.times_s.iter().zip(&spec.power_db);
    for (&t, column) in columns.filter(|_| spectrum_ok) {
        if !t.is_finite() {
            continue;
        }
        // Rows span 0..max_hz whatever their number (ROWS from `spectrogram_wav`).
        let row_hz = spec.max_hz / column.len() as f64;
        for (r, &db) in column.iter().enumerate() {
            if !db.is_finite() {
                continue;
            }
            let level = ((db - max_db + RANGE_DB) / RANGE_DB).clamp(0.0, 1.0);
            if level <= 0.0 {
                continue;
            }
            let g = (255.0 * (1.0 - level)).round() as u8;
            svg.data_rect(
                &top,
                (t - half).max(0.0),
                r as f64 * row_hz,
                (t + half).min(t_end),
                (r + 1) as f64 * row_hz,
                &format!("rgb({g},{g},{g})"),
            );
        }
    }
    if !notes.is_empty() {
        svg.text(top.left + 10.0, top.top + 20.0, 12.0, &notes.join("; "));
    }
    for k in 0..4 {
        let points: Vec<(f64, f64)> = track
            .frames
            .iter()
            .map(|f| {
                (
                    f.time_s,
                    f.formants_hz[k].filter(|_| f.voiced).unwrap_or(f64::NAN),
                )
            })
            .collect();
        svg.polyline(&top, &points, COLOURS[k], 1.5);
        svg.legend(
            top.left + 10.0 + 60.0 * k as f64,
            top.top + top.height + 45.0,
            COLOURS[k],
            &format!("F{}", k + 1),
        );
    }
    svg.axes(&top, "time (s)", "Hz", title);
    let bottom = Panel {
        left: 70.0,
        top: 500.0,
        width: 780.0,
        height: 100.0,
        x_min: 0.0,
        x_max: t_end,
        y_min: 0.0,
        y_max: 400.0,
    };
    let f0: Vec<(f64, f64)> = track
        .frames
        .iter()
        .map(|f| (f.time_s, f.f0_hz.unwrap_or(f64::NAN)))
        .collect();
    svg.polyline(&bottom, &f0, "black", 1.5);
    svg.axes(&bottom, "time (s)", "F0 (Hz)", "");
    svg.finish()
}
