//! Acoustic analysis of recordings: WAV reading, formant (LPC) and F0 tracks.
//!
//! # Pipeline
//! 1. [`WavSource`] reads a validated WAV file in blocks (mono mix or one channel, samples
//!    normalised to [-1, 1]; see [`wav`] for the checks).
//! 2. A first streaming pass finds the peak amplitude (for the silence threshold), counts
//!    clipped samples and rejects NaN/Inf before any output is produced.
//! 3. A second pass resamples (rubato, delay-compensated) to the analysis rate
//!    `round(2 * max_formant_hz)` and feeds the frame engine, which emits [`Frame`]s in order
//!    with memory bounded by one window plus the tracker lag (1 s by default).
//!
//! Phone labels of a recording (which phone is spoken when: Festival `.lab`, or a Praat
//! TextGrid read by [`textgrid`]) are read by [`labels`]; the inversion uses them to report
//! its misfit over the vowel frames.
//!
//! # Conventions
//! - Units: Hz and seconds. A frame's time is the **centre** of its windows. Frames follow
//!   Praat: `n = floor((D - 2 L) / step) + 1` frames (D duration, L window length), centred as
//!   a group; a recording shorter than `2 L` (50 ms by default) has no frames.
//! - Formants: pre-emphasis from 50 Hz, Gaussian window of physical length `2 L` (Praat's
//!   "window length" `L` = 25 ms is the effective length), LPC of order
//!   `2 * num_formants + extra_lpc_order` (11 by default: five formants and one real pole for
//!   the spectral tilt; on voiced frames short-time-energy weighted LP, which leans on the
//!   closed glottal phases, [`lpc::weighted_lpc`], refitted on the closed phases alone
//!   (glottal closures from its residual, [`lpc::masked_lpc`]); Burg as Praat on the
//!   others), roots of the predictor
//!   polynomial (Laguerre + polishing), candidates in `(50, max_formant - 50)` Hz; a voiced
//!   frame whose candidates look like F1 and F2 merged into one pole pair is analysed again
//!   at an order 2 higher; then the F1-F4 Viterbi tracker of [`formant`].
//! - Bandwidth: the -3 dB bandwidth of the pole pair, `-ln|z| * fs / π`.
//! - F0: normalised autocorrelation with an FFT over a Hann window of `3 / f0_min` s, plus a
//!   Viterbi path over candidates and "unvoiced" ([`pitch`]). Voicing is stricter than
//!   Praat's defaults (threshold 0.55, silence 0.06, and a low-band energy test), so that
//!   voiced frames are the ones whose formants the inverse solver can use. Unvoiced frames have
//!   `f0_hz = None`; they still carry formants when the LPC finds any (digital silence gives
//!   none).

pub mod ceiling;
pub mod engine;
pub mod formant;
pub mod labels;
pub mod lpc;
pub mod pitch;
pub mod plot;
pub mod resample;
pub mod testsignal;
pub mod textgrid;
pub mod viterbi;
pub mod wav;

use crate::error::compact_number;
use std::io::Write;
use std::path::{Path, PathBuf};

pub use ceiling::{analyse_with_chosen_ceiling, CeilingChoice, CeilingSearch, MAX_CEILINGS};
pub use formant::{FormantSettings, TrackerSettings, TRACKS};
pub use labels::{is_vowel, PhoneLabels};
pub use pitch::PitchSettings;
pub use wav::{probe_wav, AudioInfo, ChannelSelect, SampleKind, WavSource};

/// Errors of the analysis layer.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    /// Samples given in memory cannot be analysed (none were given, [`analyse_samples`]).
    #[error("cannot use audio: {0}")]
    Audio(String),
    /// The WAV file cannot be opened (missing, no permission): its metadata or its opening
    /// failed.
    #[error("cannot open {path}: {source}")]
    Open {
        /// The file.
        path: PathBuf,
        /// What the operating system reported.
        source: std::io::Error,
    },
    /// Reading or seeking in the opened WAV file failed (header chunks, start of the data).
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the operating system reported.
        source: std::io::Error,
    },
    /// The path given as a WAV file is a directory.
    #[error("{0} is a directory, not a WAV file")]
    IsDirectory(PathBuf),
    /// The WAV file has 0 bytes.
    #[error("{0} is empty (0 bytes), not a WAV file")]
    Empty(PathBuf),
    #[error("{path} is not a usable WAV file: {reason}")]
    /// Not a (well-formed) WAV file: no RIFF/WAVE header, missing or misordered fmt/data
    /// chunks, an inconsistent fmt chunk, 0 or more than [`wav::MAX_CHANNELS`] channels, or
    /// not a regular file (a pipe or a device).
    NotWav {
        /// The file.
        path: PathBuf,
        /// What is wrong, for the message.
        reason: String,
    },
    #[error("{path} is truncated: {detail}")]
    /// A chunk (fmt, data or another) declares more bytes than the file holds.
    Truncated {
        /// The file.
        path: PathBuf,
        /// Which chunk, declared and available sizes.
        detail: String,
    },
    #[error("{path}: unsupported WAV: {detail}")]
    /// A valid WAV the reader does not handle: RF64, a compressed or unknown format tag,
    /// float other than 32-bit, integer other than 8/16/24/32-bit, a fmt chunk over 4096 bytes.
    Unsupported {
        /// The file.
        path: PathBuf,
        /// What is unsupported.
        detail: String,
    },
    #[error("{path}: sample rate {rate_hz} Hz is outside the supported 8000-192000 Hz")]
    /// The sample rate is outside [`wav::MIN_SAMPLE_RATE_HZ`]..=[`wav::MAX_SAMPLE_RATE_HZ`]
    /// (from a WAV header, or given to [`analyse_samples`]).
    SampleRate {
        /// The file (`<samples>` for samples in memory).
        path: PathBuf,
        /// The rejected rate (Hz).
        rate_hz: u32,
    },
    #[error(
        "{path}: channel {channel} does not exist (the file has {channels}; channels are numbered from 0)"
    )]
    /// [`ChannelSelect::Index`] names a channel the file does not have.
    Channel {
        /// The file.
        path: PathBuf,
        /// The channel asked for (0-based).
        channel: u16,
        /// How many channels the file has.
        channels: u16,
    },
    #[error("{path}: sample frame {frame} (t = {time_s:.6} s) is NaN or infinite")]
    /// A sample is NaN or infinite (a float WAV, or samples in memory); reported before any
    /// frame is produced.
    NonFinite {
        /// The file (`<samples>` for samples in memory).
        path: PathBuf,
        /// Index of the offending sample frame (0-based, per channel).
        frame: u64,
        /// Its time (s from the start).
        time_s: f64,
    },
    #[error("{path}: cannot decode samples: {detail}")]
    /// The sample data ended early while being decoded (the file shrank after it was opened).
    Decode {
        /// The file.
        path: PathBuf,
        /// The underlying read error.
        detail: String,
    },
    /// The WAV's data chunk holds no whole sample frame.
    #[error("{0} has no samples (its data chunk is empty): nothing to analyse")]
    NoSamples(PathBuf),
    #[error(
        "{path}: sample {index} is {}, beyond +-{} (samples are normalised to [-1, 1]; \
         sums of such values overflow)",
        compact_number(*value),
        compact_number(MAX_SAMPLE_MAGNITUDE)
    )]
    /// A sample given to [`analyse_samples`] exceeds [`MAX_SAMPLE_MAGNITUDE`] in magnitude.
    SampleTooLarge {
        /// `<samples>`.
        path: PathBuf,
        /// Index of the first such sample (0-based).
        index: u64,
        /// Its value.
        value: f64,
    },
    #[error(
        "{path} is {duration_ms:.1} ms long, shorter than one analysis frame: needs at least \
         {needed_ms:.0} ms (twice the {window_ms:.0} ms formant window)"
    )]
    /// The recording is shorter than one analysis frame
    /// ([`AnalysisSettings::check_duration`]).
    TooShort {
        /// The file.
        path: PathBuf,
        /// Its duration (ms).
        duration_ms: f64,
        /// The shortest usable duration (ms), [`AnalysisSettings::min_duration_s`].
        needed_ms: f64,
        /// The formant window length `L` (ms); the frame needs `2 L`.
        window_ms: f64,
    },
    /// Settings out of range ([`AnalysisSettings::validate`],
    /// [`CeilingSearch::validate`]), or a max formant above the recording's Nyquist frequency.
    #[error("invalid analysis settings: {0}")]
    InvalidSettings(String),
    /// A phone-label file could not be read ([`labels::LabelError`]).
    #[error(transparent)]
    Labels(#[from] labels::LabelError),
    /// The resampler to the analysis rate could not be built or failed (rubato's message).
    #[error("resampling failed: {0}")]
    Resample(String),
}

/// One analysis frame: what the inverse solver consumes.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Frame {
    /// Centre of the frame's windows (s from the start of the recording).
    pub time_s: f64,
    /// F0 (Hz) on voiced frames.
    pub f0_hz: Option<f64>,
    /// Voiced per the pitch path (`f0_hz.is_some()`).
    pub voiced: bool,
    /// F1..F4 (Hz); `None` where the tracker left a track empty.
    pub formants_hz: [Option<f64>; TRACKS],
    /// Bandwidths of F1..F4 (Hz, -3 dB).
    pub bandwidths_hz: [Option<f64>; TRACKS],
}

/// Formant and F0 tracks of a recording, one [`Frame`] per time step.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Track {
    /// The frames in time order (index 0-based), one per `formant.time_step_s`.
    pub frames: Vec<Frame>,
}

impl Track {
    /// Frames that are voiced.
    pub fn voiced(&self) -> impl Iterator<Item = &Frame> {
        self.frames.iter().filter(|f| f.voiced)
    }
}

/// All settings of the analysis.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AnalysisSettings {
    /// LPC formant analysis and tracker.
    pub formant: FormantSettings,
    /// F0 and voicing analysis.
    pub pitch: PitchSettings,
}

impl AnalysisSettings {
    /// Check the settings on their own (the sample rate is checked in [`Self::analysis_rate_hz`]).
    pub fn validate(&self) -> Result<(), AnalysisError> {
        let f = &self.formant;
        let p = &self.pitch;
        let bad = |m: String| Err(AnalysisError::InvalidSettings(m));
        if !(f.max_formant_hz.is_finite() && f.max_formant_hz >= 1000.0) {
            return bad(format!(
                "max formant {} Hz: must be at least 1000 Hz",
                compact_number(f.max_formant_hz)
            ));
        }
        if !(f.time_step_s.is_finite() && f.time_step_s >= 1e-4 && f.time_step_s <= 1.0) {
            return bad(format!(
                "time step {} ms: must be in [0.1, 1000] ms",
                compact_number(f.time_step_s * 1000.0)
            ));
        }
        if !(f.window_length_s.is_finite()
            && f.window_length_s >= 0.002
            && f.window_length_s <= 0.5)
        {
            return bad(format!(
                "window length {} s: must be in [0.002, 0.5] s",
                compact_number(f.window_length_s)
            ));
        }
        if !(1..=10).contains(&f.num_formants) {
            return bad(format!(
                "number of formants {}: must be 1-10",
                f.num_formants
            ));
        }
        if !(f.pre_emphasis_from_hz.is_finite() && f.pre_emphasis_from_hz >= 0.0) {
            return bad("pre-emphasis frequency must be >= 0 Hz".into());
        }
        if !(f.margin_hz.is_finite() && f.margin_hz >= 0.0 && 2.0 * f.margin_hz < f.max_formant_hz)
        {
            return bad("candidate margin must be >= 0 and below half the max formant".into());
        }
        if !(p.f0_min_hz.is_finite()
            && p.f0_min_hz >= 20.0
            && p.f0_max_hz.is_finite()
            && p.f0_max_hz > p.f0_min_hz)
        {
            return bad(format!(
                "F0 range {}-{} Hz: need 20 <= min < max",
                compact_number(p.f0_min_hz),
                compact_number(p.f0_max_hz)
            ));
        }
        if !(p.lowpass_hz.is_finite() && p.lowpass_hz > p.f0_max_hz) {
            return bad(format!(
                "F0 max {} Hz must be below the pitch analysis's low-pass filter at {} Hz \
                 (`--f0-max` below {})",
                compact_number(p.f0_max_hz),
                compact_number(p.lowpass_hz),
                compact_number(p.lowpass_hz)
            ));
        }
        if p.f0_max_hz > f.max_formant_hz / 2.0 {
            return bad(format!(
                "F0 max {} Hz is too high for the analysis rate (max formant {} Hz)",
                compact_number(p.f0_max_hz),
                compact_number(f.max_formant_hz)
            ));
        }
        let t = &f.tracker;
        let costs = [
            t.frequency_cost,
            t.bandwidth_cost,
            t.transition_cost,
            t.missing_cost,
            t.missing_transition_cost,
            t.skipped_cost,
            p.voicing_threshold,
            p.silence_threshold,
            p.octave_cost,
            p.octave_jump_cost,
            p.voiced_unvoiced_cost,
        ];
        if costs.iter().any(|c| !c.is_finite() || *c < 0.0) {
            return bad("costs and thresholds must be finite and >= 0".into());
        }
        if !(t.skipped_bandwidth_hz.is_finite() && t.skipped_bandwidth_hz > 0.0) {
            return bad("skipped-candidate bandwidth must be positive".into());
        }
        if !(f.energy_weighting_ms.is_finite()
            && f.energy_weighting_ms >= 0.0
            && f.energy_weighting_ms <= 20.0)
        {
            return bad(format!(
                "energy weighting {} ms: must be in [0, 20] ms",
                f.energy_weighting_ms
            ));
        }
        if !(f.closed_phase_fraction.is_finite() && (0.0..=0.9).contains(&f.closed_phase_fraction))
        {
            return bad(format!(
                "closed-phase fraction {}: must be in [0, 0.9]",
                compact_number(f.closed_phase_fraction)
            ));
        }
        if !(f.closed_phase_delay_ms.is_finite() && (0.0..=5.0).contains(&f.closed_phase_delay_ms))
        {
            return bad(format!(
                "closed-phase delay {} ms: must be in [0, 5] ms",
                f.closed_phase_delay_ms
            ));
        }
        if !(f.closed_phase_max_shift.is_finite()
            && (0.0..=1.0).contains(&f.closed_phase_max_shift))
        {
            return bad(format!(
                "closed-phase largest shift {}: must be in [0, 1] (0: no guard)",
                f.closed_phase_max_shift
            ));
        }
        if f.extra_lpc_order > 2 {
            return bad(format!(
                "extra LPC order {}: must be at most 2",
                f.extra_lpc_order
            ));
        }
        if f.fallback_order_increase > 10 {
            return bad(format!(
                "LPC fallback order increase {}: must be at most 10",
                f.fallback_order_increase
            ));
        }
        if let Some(r) = t.reference_hz {
            if r.iter().any(|v| !v.is_finite() || *v <= 0.0) {
                return bad("reference formants must be positive".into());
            }
        }
        Ok(())
    }

    /// The shortest recording (s) that gives an analysis frame: the physical formant window,
    /// twice the window length (see the frame layout of the engine).
    pub fn min_duration_s(&self) -> f64 {
        2.0 * self.formant.window_length_s
    }

    /// Check that the recording of `info` (read from `path`) gives at least one analysis
    /// frame: an empty or shorter recording is an error, not a result with no frames.
    pub fn check_duration(&self, path: &Path, info: &AudioInfo) -> Result<(), AnalysisError> {
        if info.frames == 0 {
            return Err(AnalysisError::NoSamples(path.to_path_buf()));
        }
        // The same rounding guard as the frame layout: an exact fit has its frame.
        if info.duration_s() + 1e-9 < self.min_duration_s() {
            return Err(AnalysisError::TooShort {
                path: path.to_path_buf(),
                duration_ms: 1000.0 * info.duration_s(),
                needed_ms: 1000.0 * self.min_duration_s(),
                window_ms: 1000.0 * self.formant.window_length_s,
            });
        }
        Ok(())
    }

    /// The analysis rate for a recording at `input_rate_hz`: `round(2 * max_formant)`, which
    /// must not exceed the input rate (no formant above the recording's Nyquist frequency).
    pub fn analysis_rate_hz(&self, input_rate_hz: u32) -> Result<u32, AnalysisError> {
        self.validate()?;
        let nyquist = input_rate_hz as f64 / 2.0;
        if self.formant.max_formant_hz > nyquist {
            return Err(AnalysisError::InvalidSettings(format!(
                "max formant {} Hz is above the Nyquist frequency {} Hz of this \
                 {input_rate_hz} Hz recording: at most {}, better 0.9 x Nyquist \
                 (`--max-formant {:.0}`)",
                compact_number(self.formant.max_formant_hz),
                compact_number(nyquist),
                compact_number(nyquist),
                0.9 * nyquist
            )));
        }
        Ok(((2.0 * self.formant.max_formant_hz).round() as u32).min(input_rate_hz))
    }
}

/// Facts about an analysed recording besides the frames.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AnalysisSummary {
    /// The WAV header: input rate, channels, sample format, length.
    pub audio: AudioInfo,
    /// The rate the input was resampled to and analysed at (Hz), `round(2 * max_formant_hz)`.
    pub analysis_rate_hz: u32,
    /// Peak absolute sample value of the analysed (mono) signal.
    pub peak: f64,
    /// Fraction of samples at or beyond 0.999 full scale: a clipping indicator. Clipped
    /// audio is analysed anyway; formants of clipped stretches are less reliable.
    pub clipped_fraction: f64,
    /// Number of analysis frames produced.
    pub frames: usize,
    /// Number of those that are voiced.
    pub voiced_frames: usize,
}

/// |x| at or above this counts as clipped.
pub const CLIP_LEVEL: f64 = 0.999;

/// Largest |sample| [`analyse_samples`] accepts: far beyond any gain mistake, and small
/// enough that sums of squares over a recording stay finite.
pub const MAX_SAMPLE_MAGNITUDE: f64 = 1e100;

const BLOCK: usize = 8192;

struct Scan {
    peak: f64,
    clipped: u64,
}

fn scan(path: &Path, channel: ChannelSelect) -> Result<Scan, AnalysisError> {
    let mut src = WavSource::open(path, channel)?;
    let mut block = Vec::with_capacity(BLOCK);
    let mut s = Scan {
        peak: 0.0,
        clipped: 0,
    };
    loop {
        block.clear();
        if src.read_block(&mut block, BLOCK)? == 0 {
            return Ok(s);
        }
        for &x in &block {
            let a = x.abs();
            s.peak = s.peak.max(a);
            s.clipped += (a >= CLIP_LEVEL) as u64;
        }
    }
}

/// Analyse a WAV file, streaming: `sink` gets every frame in time order as soon as it is
/// decided, so a long recording is never held in memory. Errors in the file (including
/// NaN/Inf samples, and an empty data chunk) are reported before the first frame. A
/// recording shorter than one analysis frame gives no frames (see
/// [`AnalysisSettings::check_duration`]).
pub fn analyse_wav_streaming<E, F>(
    path: &Path,
    channel: ChannelSelect,
    settings: &AnalysisSettings,
    mut sink: F,
) -> Result<AnalysisSummary, E>
where
    E: From<AnalysisError>,
    F: FnMut(&Frame) -> Result<(), E>,
{
    let info = probe_wav(path)?;
    // No samples is no recording: an empty track would only fail later, less clearly.
    if info.frames == 0 {
        return Err(AnalysisError::NoSamples(path.to_path_buf()).into());
    }
    let rate = settings.analysis_rate_hz(info.sample_rate_hz)?;
    let scanned = scan(path, channel)?;
    let mut src = WavSource::open(path, channel)?;
    let mut resampler = resample::StreamResampler::new(info.sample_rate_hz, rate, info.frames)?;
    let mut engine = engine::Engine::new(
        rate as f64,
        info.duration_s(),
        scanned.peak,
        &settings.formant,
        &settings.pitch,
    );
    let mut block = Vec::with_capacity(BLOCK);
    let mut resampled = Vec::new();
    let mut voiced_frames = 0;
    let mut emit = |engine: &mut engine::Engine| -> Result<(), E> {
        for frame in engine.drain() {
            voiced_frames += frame.voiced as usize;
            sink(&frame)?;
        }
        Ok(())
    };
    loop {
        block.clear();
        if src.read_block(&mut block, BLOCK)? == 0 {
            break;
        }
        resampled.clear();
        resampler.push(&block, &mut resampled)?;
        engine.push(&resampled);
        emit(&mut engine)?;
    }
    resampled.clear();
    resampler.finish(&mut resampled)?;
    engine.push(&resampled);
    engine.finish();
    emit(&mut engine)?;
    let frames = engine.frame_count();
    Ok(AnalysisSummary {
        analysis_rate_hz: rate,
        peak: scanned.peak,
        clipped_fraction: if info.frames > 0 {
            scanned.clipped as f64 / info.frames as f64
        } else {
            0.0
        },
        frames,
        voiced_frames,
        audio: info,
    })
}

/// Analyse a WAV file into a [`Track`] held in memory.
pub fn analyse_wav(
    path: &Path,
    channel: ChannelSelect,
    settings: &AnalysisSettings,
) -> Result<(Track, AnalysisSummary), AnalysisError> {
    let mut track = Track::default();
    let summary = analyse_wav_streaming(path, channel, settings, |f: &Frame| {
        track.frames.push(f.clone());
        Ok::<(), AnalysisError>(())
    })?;
    Ok((track, summary))
}

/// Analyse mono samples in memory (normalised to [-1, 1]) at `sample_rate_hz`. An error for
/// no samples, a NaN or infinite sample, or one beyond [`MAX_SAMPLE_MAGNITUDE`].
pub fn analyse_samples(
    samples: &[f64],
    sample_rate_hz: u32,
    settings: &AnalysisSettings,
) -> Result<Track, AnalysisError> {
    if !(wav::MIN_SAMPLE_RATE_HZ..=wav::MAX_SAMPLE_RATE_HZ).contains(&sample_rate_hz) {
        return Err(AnalysisError::SampleRate {
            path: PathBuf::from("<samples>"),
            rate_hz: sample_rate_hz,
        });
    }
    if samples.is_empty() {
        return Err(AnalysisError::Audio(
            "no samples: nothing to analyse".into(),
        ));
    }
    if let Some(k) = samples.iter().position(|x| !x.is_finite()) {
        return Err(AnalysisError::NonFinite {
            path: PathBuf::from("<samples>"),
            frame: k as u64,
            time_s: k as f64 / sample_rate_hz as f64,
        });
    }
    // Finite but huge values overflow the energy sums to inf (then NaN formants).
    if let Some(k) = samples.iter().position(|x| x.abs() > MAX_SAMPLE_MAGNITUDE) {
        return Err(AnalysisError::SampleTooLarge {
            path: PathBuf::from("<samples>"),
            index: k as u64,
            value: samples[k],
        });
    }
    let rate = settings.analysis_rate_hz(sample_rate_hz)?;
    let peak = samples.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let mut resampler = resample::StreamResampler::new(sample_rate_hz, rate, samples.len() as u64)?;
    let duration = samples.len() as f64 / sample_rate_hz as f64;
    let mut engine = engine::Engine::new(
        rate as f64,
        duration,
        peak,
        &settings.formant,
        &settings.pitch,
    );
    let mut track = Track::default();
    let mut resampled = Vec::new();
    for chunk in samples.chunks(BLOCK) {
        resampled.clear();
        resampler.push(chunk, &mut resampled)?;
        engine.push(&resampled);
        track.frames.extend(engine.drain());
    }
    resampled.clear();
    resampler.finish(&mut resampled)?;
    engine.push(&resampled);
    engine.finish();
    track.frames.extend(engine.drain());
    Ok(track)
}

/// The CSV header line (without newline).
pub const CSV_HEADER: &str = "time_s,f0_hz,voiced,f1_hz,f2_hz,f3_hz,f4_hz,b1_hz,b2_hz,b3_hz,b4_hz";

/// Write [`CSV_HEADER`] and a newline.
pub fn write_csv_header<W: Write + ?Sized>(w: &mut W) -> std::io::Result<()> {
    writeln!(w, "{CSV_HEADER}")
}

/// Write one frame as a CSV row: time with 4 decimals, frequencies with 2, empty fields where
/// undefined, voiced as 0/1.
pub fn write_csv_row<W: Write + ?Sized>(w: &mut W, f: &Frame) -> std::io::Result<()> {
    fn opt<W: Write + ?Sized>(w: &mut W, v: Option<f64>) -> std::io::Result<()> {
        match v {
            Some(x) => write!(w, ",{x:.2}"),
            None => write!(w, ","),
        }
    }
    write!(w, "{:.4}", f.time_s)?;
    opt(w, f.f0_hz)?;
    write!(w, ",{}", f.voiced as u8)?;
    for v in f.formants_hz.iter().chain(f.bandwidths_hz.iter()) {
        opt(w, *v)?;
    }
    writeln!(w)
}
