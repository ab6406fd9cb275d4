//! The streaming frame engine: samples at the analysis rate in, [`Frame`]s out.
//!
//! Samples arrive in arbitrary chunks; the engine keeps only the samples the next frames'
//! windows need (about one window), computes each frame as soon as its windows are complete,
//! and hands frames out once the trackers (fixed-lag Viterbi) have decided them. Memory is
//! bounded by the window length and the tracker lag, not by the recording's length.

use std::collections::VecDeque;

use super::formant::{FormantSettings, State, StateTable, TRACKS};
use super::lpc::{burg, dap_refine, lpc_roots, masked_lpc, weighted_lpc, Candidate, LpcWorkspace};
use super::pitch::{PitchAnalyzer, PitchCandidate, PitchSettings};
use super::viterbi::FixedLagViterbi;
use super::Frame;
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// A shift of the lowest resonance by up to this fraction of F0 always passes the closed-phase
/// guard: the bias the refit removes is the pull of a formant towards its nearest harmonic,
/// which is at most half the harmonic spacing away. At high F0 that exceeds
/// [`FormantSettings::closed_phase_max_shift`] of a low F1 (F1 270 Hz at F0 190 Hz: the
/// energy-weighted fit is 19 % off there and the refit, if kept, exact).
pub const HARMONIC_PULL: f64 = 0.5;

/// Bandwidth (Hz) below which a resonance counts as sharp for the closed-phase refit's guard.
const CLOSED_PHASE_SHARP_HZ: f64 = 500.0;

/// Frame layout (Praat's convention): frames whose physical formant window (twice the
/// window length) fits inside the signal, centred as a group: `n = floor((D - W) / step) + 1`
/// frames with centres `t0 + i * step`, `t0 = (D - (n - 1) * step) / 2`; none if `D < W`.
pub(crate) fn frame_layout(duration_s: f64, settings: &FormantSettings) -> (usize, f64) {
    let physical = 2.0 * settings.window_length_s;
    let step = settings.time_step_s;
    if !(duration_s >= physical) {
        return (0, 0.0);
    }
    // The small epsilon keeps an exact fit (e.g. D = W + k step) from losing its last frame
    // to rounding.
    let n = ((duration_s - physical) / step + 1e-9).floor() as usize + 1;
    let t0 = (duration_s - (n - 1) as f64 * step) / 2.0;
    (n, t0)
}

/// The samples of the formant window where it is at least [`WEIGHTED_WINDOW_FLOOR`] of its
/// peak. Weighted LP weights each squared error by the energy before it, so a sample enters
/// its sums with about the fourth power of the window: below 3 % of the peak (1e-6 in the
/// sums) the tails change nothing but cost time (they are about half of the window).
fn weighted_range(window: &[f64]) -> (usize, usize) {
    let peak = window.iter().copied().fold(0.0, f64::max);
    let keep = |w: &f64| *w >= WEIGHTED_WINDOW_FLOOR * peak;
    let lo = window.iter().position(keep).unwrap_or(0);
    let hi = window
        .iter()
        .rposition(keep)
        .map_or(window.len(), |i| i + 1);
    (lo, hi.max(lo))
}

const WEIGHTED_WINDOW_FLOOR: f64 = 0.03;

/// At most this many formant candidates per frame are kept (lowest first): the tracker's
/// state count grows combinatorially with it.
const MAX_CANDIDATES: usize = 8;

struct Pending {
    time_s: f64,
    candidates: Vec<Candidate>,
    states_n: usize,
    pitch: Vec<PitchCandidate>,
}

pub(crate) struct Engine {
    fs: f64,
    n_frames: usize,
    t0: f64,
    step: f64,
    global_peak: f64,
    formant_window: Vec<f64>,
    pitch: PitchAnalyzer,
    lpc: LpcWorkspace,
    order: usize,
    min_hz: f64,
    max_hz: f64,
    references: [f64; TRACKS],
    fs_settings: FormantSettings,
    ps: PitchSettings,
    // Sample buffers: `raw` (for F0) and `emphasised` (for LPC), absolute index of element 0.
    raw: Vec<f64>,
    emphasised: Vec<f64>,
    buf_start: usize,
    received: usize,
    alpha: f64,
    last_raw: f64,
    next_frame: usize,
    // Per-frame scratch.
    frame_f: Vec<f64>,
    /// The formant frame before windowing, the closed-phase weights and residual scratch.
    frame_u: Vec<f64>,
    cp_weights: Vec<f64>,
    cp_residual: Vec<f64>,
    cp_saved: Vec<f64>,
    /// Whether the last [`Engine::fit_lpc`] replaced the energy-weighted predictor (kept in
    /// `cp_saved`) by the closed-phase refit.
    cp_applied: bool,
    /// Roots of the energy-weighted predictor (the refit's guard); its own workspace, so that
    /// its warm start follows the energy-weighted fits of consecutive frames.
    cp_check: LpcWorkspace,
    cp_roots: Vec<Candidate>,
    /// Glottal closures of the refit and the samples within 0.7 period of one (scratch).
    cp_gcis: Vec<usize>,
    cp_blocked: Vec<bool>,
    frame_p: Vec<f64>,
    pitch_scratch: Vec<PitchCandidate>,
    states: StateTable,
    formant_viterbi: FixedLagViterbi,
    pitch_viterbi: FixedLagViterbi,
    pending: VecDeque<Pending>,
    pool: Vec<Pending>,
    local_costs: Vec<f64>,
    pitch_costs: Vec<f64>,
    trans_table: Vec<f64>,
    prev_n: usize,
    prev_pitch_n: usize,
    formant_decided: VecDeque<usize>,
    pitch_decided: VecDeque<usize>,
    out: Vec<Frame>,
    spectrum_fft: Arc<dyn Fft<f64>>,
    spectrum: Vec<Complex<f64>>,
    spectrum_scratch: Vec<Complex<f64>>,
    harmonics: Vec<(f64, f64)>,
    fallback: Vec<Candidate>,
    weighting_samples: usize,
    /// ln of the current and previous frame's candidate frequencies (transition costs).
    log_frequencies: Vec<f64>,
    prev_log_frequencies: Vec<f64>,
    /// Part of the formant window that weighted LP uses (see [`weighted_range`]).
    weighted_range: (usize, usize),
    skip_penalty: Vec<f64>,
    /// F0 of the current frame for the fallback's closed-phase fit.
    cp_f0: f64,
    /// F0 (Hz) of the frame whose predictor the closed-phase refit replaced.
    cp_refit_f0: f64,
}

impl Engine {
    /// `fs`: analysis rate; `duration_s`: duration of the original recording; `global_peak`:
    /// its peak absolute amplitude (for the silence threshold).
    pub(crate) fn new(
        fs: f64,
        duration_s: f64,
        global_peak: f64,
        formant: &FormantSettings,
        pitch: &PitchSettings,
    ) -> Self {
        let (n_frames, t0) = frame_layout(duration_s, formant);
        let n = (2.0 * formant.window_length_s * fs).round().max(2.0) as usize;
        let edge = (-12.0f64).exp();
        let formant_window: Vec<f64> = (0..n)
            .map(|i| {
                let x = (i as f64 - (n as f64 - 1.0) / 2.0) / (n as f64 + 1.0);
                ((-48.0 * x * x).exp() - edge) / (1.0 - edge)
            })
            .collect();
        let order = formant.lpc_order();
        let pa = PitchAnalyzer::new(fs, pitch);
        let np = pa.window_len();
        // The harmonic spectrum is only needed for the DAP refinement; plan a 1-point FFT
        // otherwise (planning costs more than a short recording's analysis).
        let spectrum_len = if formant.dap_iterations > 0 {
            (2 * n).next_power_of_two()
        } else {
            1
        };
        let spectrum_fft = FftPlanner::new().plan_fft_forward(spectrum_len);
        let scratch_len = spectrum_fft.get_inplace_scratch_len();
        Engine {
            spectrum_fft,
            spectrum: vec![Complex::new(0.0, 0.0); spectrum_len],
            spectrum_scratch: vec![Complex::new(0.0, 0.0); scratch_len],
            harmonics: Vec::new(),
            fallback: Vec::new(),
            weighted_range: weighted_range(&formant_window),
            log_frequencies: Vec::new(),
            prev_log_frequencies: Vec::new(),
            weighting_samples: (formant.energy_weighting_ms * 1e-3 * fs).round() as usize,
            skip_penalty: Vec::new(),
            cp_f0: 0.0,
            cp_refit_f0: 0.0,
            fs,
            n_frames,
            t0,
            step: formant.time_step_s,
            global_peak,
            formant_window: formant_window.clone(),
            pitch: pa,
            lpc: LpcWorkspace::new(order),
            order,
            min_hz: formant.margin_hz,
            max_hz: formant.max_formant_hz - formant.margin_hz,
            references: formant.references_hz(),
            fs_settings: formant.clone(),
            ps: pitch.clone(),
            raw: Vec::new(),
            emphasised: Vec::new(),
            buf_start: 0,
            received: 0,
            alpha: (-2.0 * std::f64::consts::PI * formant.pre_emphasis_from_hz / fs).exp(),
            last_raw: 0.0,
            next_frame: 0,
            frame_f: vec![0.0; n],
            frame_u: vec![0.0; n],
            cp_weights: Vec::new(),
            cp_residual: Vec::new(),
            cp_saved: Vec::new(),
            cp_check: LpcWorkspace::new(order + formant.fallback_order_increase),
            cp_applied: false,
            cp_roots: Vec::new(),
            cp_gcis: Vec::new(),
            cp_blocked: Vec::new(),
            frame_p: vec![0.0; np],
            pitch_scratch: Vec::new(),
            states: StateTable::with_max(MAX_CANDIDATES),
            formant_viterbi: FixedLagViterbi::new(formant.tracker.lag_frames),
            pitch_viterbi: FixedLagViterbi::new(formant.tracker.lag_frames),
            pending: VecDeque::new(),
            pool: Vec::new(),
            local_costs: Vec::new(),
            pitch_costs: Vec::new(),
            trans_table: Vec::new(),
            prev_n: 0,
            prev_pitch_n: 0,
            formant_decided: VecDeque::new(),
            pitch_decided: VecDeque::new(),
            out: Vec::new(),
        }
    }

    /// Number of frames this recording gives.
    pub(crate) fn frame_count(&self) -> usize {
        self.n_frames
    }

    /// Window start (absolute sample index, may be negative) for a window of `len` samples
    /// centred on frame `i`. Sample `k` is at time `k / fs`.
    fn window_start(&self, i: usize, len: usize) -> isize {
        let centre = (self.t0 + i as f64 * self.step) * self.fs;
        (centre - (len as f64 - 1.0) / 2.0).round() as isize
    }

    fn frame_end(&self, i: usize) -> isize {
        let a =
            self.window_start(i, self.formant_window.len()) + self.formant_window.len() as isize;
        let b = self.window_start(i, self.frame_p.len()) + self.frame_p.len() as isize;
        a.max(b)
    }

    fn frame_begin(&self, i: usize) -> isize {
        self.window_start(i, self.formant_window.len())
            .min(self.window_start(i, self.frame_p.len()))
    }

    /// Feed samples at the analysis rate.
    pub(crate) fn push(&mut self, samples: &[f64]) {
        for &x in samples {
            self.raw.push(x);
            self.emphasised.push(x - self.alpha * self.last_raw);
            self.last_raw = x;
        }
        self.received += samples.len();
        while self.next_frame < self.n_frames
            && self.frame_end(self.next_frame) <= self.received as isize
        {
            self.compute_frame(self.next_frame);
            self.next_frame += 1;
        }
        self.compact();
    }

    /// End of input: compute the remaining frames (zero-padded) and decide all pending ones.
    pub(crate) fn finish(&mut self) {
        while self.next_frame < self.n_frames {
            self.compute_frame(self.next_frame);
            self.next_frame += 1;
        }
        let f = self.formant_viterbi.flush();
        let p = self.pitch_viterbi.flush();
        self.formant_decided.extend(f);
        self.pitch_decided.extend(p);
        self.emit_decided();
    }

    /// Frames decided so far (drain after each push).
    pub(crate) fn drain(&mut self) -> std::vec::Drain<'_, Frame> {
        self.out.drain(..)
    }

    fn compact(&mut self) {
        let keep_from = if self.next_frame < self.n_frames {
            self.frame_begin(self.next_frame).max(0) as usize
        } else {
            self.received
        };
        let drop = keep_from.saturating_sub(self.buf_start).min(self.raw.len());
        // Drain in big pieces only: amortised O(1) per sample.
        if drop > 8192 || (drop > 0 && drop == self.raw.len()) {
            self.raw.drain(..drop);
            self.emphasised.drain(..drop);
            self.buf_start += drop;
        }
    }

    /// `out[j]` = sample `start + j` (absolute index) of `src` (which starts at `buf_start`),
    /// 0 outside it: zeros, one copy of the samples present, zeros.
    fn copy_window(src: &[f64], buf_start: usize, start: isize, out: &mut [f64]) {
        let len = out.len() as isize;
        let begin = buf_start as isize - start;
        let end = begin + src.len() as isize;
        let (lo, hi) = (begin.clamp(0, len) as usize, end.clamp(0, len) as usize);
        if lo >= hi {
            out.fill(0.0);
            return;
        }
        let from = (start + lo as isize) as usize - buf_start;
        out[..lo].fill(0.0);
        out[lo..hi].copy_from_slice(&src[from..from + (hi - lo)]);
        out[hi..].fill(0.0);
    }

    fn compute_frame(&mut self, i: usize) {
        let time_s = self.t0 + i as f64 * self.step;
        let mut p = self.pool.pop().unwrap_or(Pending {
            time_s,
            candidates: Vec::new(),
            states_n: 0,
            pitch: Vec::new(),
        });
        p.time_s = time_s;

        // Pitch candidates (first: a clear F0 enables the harmonic refinement of the LPC).
        let start = self.window_start(i, self.frame_p.len());
        Self::copy_window(&self.raw, self.buf_start, start, &mut self.frame_p);
        let unvoiced = self
            .pitch
            .analyse(&self.frame_p, self.global_peak, &mut self.pitch_scratch);
        p.pitch.clear();
        p.pitch.extend_from_slice(&self.pitch_scratch);
        let clear_f0 = p
            .pitch
            .first()
            .filter(|c| c.strength > unvoiced && c.strength > self.ps.voicing_threshold)
            .map(|c| c.f0_hz);

        // Formant candidates.
        let start = self.window_start(i, self.formant_window.len());
        Self::copy_window(&self.emphasised, self.buf_start, start, &mut self.frame_f);
        if self.fs_settings.closed_phase_fraction > 0.0 {
            self.frame_u.copy_from_slice(&self.frame_f);
        }
        for (x, w) in self.frame_f.iter_mut().zip(self.formant_window.iter()) {
            *x *= w;
        }
        let ok = self.fit_lpc(self.order, clear_f0);
        if ok {
            if let (Some(f0), true) = (clear_f0, self.fs_settings.dap_iterations > 0) {
                self.harmonic_peaks(f0);
                dap_refine(
                    &mut self.lpc,
                    &self.harmonics,
                    self.fs_settings.dap_iterations,
                );
            }
            self.candidates_of_fit(&mut p.candidates);
        } else {
            p.candidates.clear();
        }
        // F1 and F2 merged into one pole pair (close back vowels): try a higher order.
        if let (Some(f0), true) = (clear_f0, self.merged_pair_suspected(&p.candidates)) {
            self.cp_f0 = f0;
            self.split_merged_pair(&mut p.candidates);
        }
        // Keep candidate counts bounded (state count grows combinatorially).
        p.candidates.truncate(MAX_CANDIDATES);
        self.push_formant_states(&mut p);
        self.push_pitch_states(&p, unvoiced);
        self.pending.push_back(p);
        self.emit_decided();
    }

    /// Fit the predictor of `order` to the current formant frame: energy-weighted LP on
    /// voiced frames (`f0` given; if enabled), then closed-phase LP if enabled; Burg otherwise.
    fn fit_lpc(&mut self, order: usize, f0: Option<f64>) -> bool {
        self.cp_applied = false;
        let Some(f0) = f0.filter(|_| self.weighting_samples > 0) else {
            return burg(&self.frame_f, order, &mut self.lpc);
        };
        let (lo, hi) = self.weighted_range;
        let ok = weighted_lpc(
            &self.frame_f[lo..hi],
            order,
            self.weighting_samples,
            &mut self.lpc,
        );
        if ok && self.fs_settings.closed_phase_fraction > 0.0 {
            self.cp_applied = self.closed_phase_refit(order, f0);
            self.cp_refit_f0 = f0;
        }
        ok
    }

    /// Formant candidates of the current predictor, with the closed-phase refit's guard: the
    /// refit corrects a small bias of the energy-weighted fit (F1 pulled towards a harmonic);
    /// where it moves the lowest sharp resonance by more than
    /// [`FormantSettings::closed_phase_max_shift`] of its frequency and more than
    /// [`HARMONIC_PULL`] F0, the closures were misread (noise, a glottis that never closes)
    /// and the energy-weighted predictor and its roots are kept.
    fn candidates_of_fit(&mut self, out: &mut Vec<Candidate>) {
        lpc_roots(&mut self.lpc, self.fs, self.min_hz, self.max_hz, out);
        let limit = self.fs_settings.closed_phase_max_shift;
        if !self.cp_applied || !(limit > 0.0) {
            return;
        }
        self.cp_check.set_coefficients(&self.cp_saved);
        lpc_roots(
            &mut self.cp_check,
            self.fs,
            self.min_hz,
            self.max_hz,
            &mut self.cp_roots,
        );
        let lowest_sharp = |c: &[Candidate]| {
            c.iter()
                .filter(|c| c.bandwidth_hz < CLOSED_PHASE_SHARP_HZ)
                .map(|c| c.frequency_hz)
                .fold(f64::INFINITY, f64::min)
        };
        let (ew, refit) = (lowest_sharp(&self.cp_roots), lowest_sharp(out));
        let kept = if ew.is_finite() && refit.is_finite() {
            (refit - ew).abs() <= (limit * ew).max(HARMONIC_PULL * self.cp_refit_f0)
        } else {
            ew.is_finite() == refit.is_finite()
        };
        if !kept {
            self.lpc.set_coefficients(&self.cp_saved);
            std::mem::swap(out, &mut self.cp_roots);
            self.cp_applied = false;
        }
    }

    /// Closed-phase refit (see [`FormantSettings::closed_phase_fraction`]): glottal closures
    /// from the residual of the current predictor, then [`masked_lpc`] on the unwindowed
    /// frame with the window as weight inside the closed phases. Keeps the current predictor
    /// when too few samples are selected or the system is singular.
    fn closed_phase_refit(&mut self, order: usize, f0: f64) -> bool {
        let (lo, hi) = self.weighted_range;
        self.cp_saved.clear();
        self.cp_saved.extend_from_slice(self.lpc.coefficients());
        let a = &self.cp_saved;
        let x = &self.frame_f[lo..hi];
        let w = &self.formant_window[lo..hi];
        let n = x.len();
        if n <= 2 * order {
            return false;
        }
        // Residual normalised by the window, so closures at the edges compete fairly.
        self.cp_residual.clear();
        self.cp_residual.resize(n, 0.0);
        for t in order..n {
            // e = x[t] + a1 x[t-1] + ... + ap x[t-p], in that order (no index checks).
            let mut e = x[t];
            for (ak, xk) in a[1..].iter().zip(x[t - order..t].iter().rev()) {
                e += ak * xk;
            }
            self.cp_residual[t] = (e / w[t].max(1e-3)).abs();
        }
        let period = self.fs / f0;
        // Closures: residual peaks at least 0.7 period apart, strongest first, each at
        // least a fifth of the strongest (greedy: the strongest sample not within 0.7
        // period of one already taken, until it falls below a fifth; ties to the earlier).
        // `cp_blocked[i]`: sample i is within 0.7 period of a closure taken (the same test
        // as against each closure in turn, marked once per closure instead).
        let residual = &self.cp_residual;
        let gcis = &mut self.cp_gcis;
        gcis.clear();
        let blocked = &mut self.cp_blocked;
        blocked.clear();
        blocked.resize(n, false);
        let mut top = None;
        loop {
            let mut best: Option<usize> = None;
            for i in order..n {
                if !blocked[i] && best.is_none_or(|b| residual[i] > residual[b]) {
                    best = Some(i);
                }
            }
            let Some(g) = best else { break };
            let top = *top.get_or_insert(residual[g]);
            if residual[g] < 0.2 * top {
                break;
            }
            gcis.push(g);
            for (i, b) in blocked.iter_mut().enumerate().skip(order) {
                *b |= !((g as f64 - i as f64).abs() > 0.7 * period);
            }
        }
        let delay = (self.fs_settings.closed_phase_delay_ms * 1e-3 * self.fs).round() as usize;
        let length = (self.fs_settings.closed_phase_fraction * period).round() as usize;
        self.cp_weights.clear();
        self.cp_weights.resize(n, 0.0);
        let mut count = 0;
        for &g in self.cp_gcis.iter() {
            for t in (g + delay)..(g + delay + length).min(n) {
                if t >= order {
                    self.cp_weights[t] = w[t];
                    count += 1;
                }
            }
        }
        if count < 4 * order {
            return false;
        }
        let refitted = masked_lpc(
            &self.frame_u[lo..hi],
            order,
            &self.cp_weights,
            &mut self.lpc,
        );
        if !refitted {
            // Restore the energy-weighted predictor.
            let saved = std::mem::take(&mut self.cp_saved);
            self.lpc.set_coefficients(&saved);
            self.cp_saved = saved;
        }
        refitted
    }

    /// Whether the candidates of a voiced frame look like F1 and F2 merged into one pole
    /// pair (close back vowels: F1 300, F2 650 Hz of /u/ seen as one pole near 430 Hz, or as
    /// a sharp pole next to a broad one): fewer than `num_formants` sharp candidates
    /// (bandwidth below [`Self::merge_sharp_hz`]), the lowest sharp one below the F2
    /// reference and the next sharp one above it, and a sign of the missing resonance: fewer
    /// than `num_formants` candidates in all, or a broad candidate within an octave of the
    /// lowest sharp one (below the F2 reference).
    fn merged_pair_suspected(&self, candidates: &[Candidate]) -> bool {
        let fs = &self.fs_settings;
        if fs.fallback_order_increase == 0 {
            return false;
        }
        let limit = self.merge_sharp_hz();
        let is_sharp = |c: &&Candidate| c.bandwidth_hz < limit;
        let count = candidates.iter().filter(is_sharp).count();
        let mut sharp = candidates.iter().filter(is_sharp);
        let Some(lowest) = sharp.next() else {
            return false;
        };
        let upper = sharp.next().map_or(self.max_hz, |c| c.frequency_hz);
        let f2_reference = self.references[1];
        if count >= fs.num_formants || lowest.frequency_hz >= f2_reference || upper <= f2_reference
        {
            return false;
        }
        let f1 = lowest.frequency_hz;
        candidates.len() < fs.num_formants
            || candidates.iter().any(|c| {
                c.bandwidth_hz >= limit
                    && c.frequency_hz < f2_reference
                    && c.frequency_hz > 0.5 * f1
                    && c.frequency_hz < 2.0 * f1
            })
    }

    /// Bandwidth below which a candidate counts as sharp for [`Self::merged_pair_suspected`].
    fn merge_sharp_hz(&self) -> f64 {
        0.5 * self.fs_settings.tracker.skipped_bandwidth_hz
    }

    /// Re-analyse the current frame at the LPC order raised by `fallback_order_increase`;
    /// keep that order's candidates if they hold two sharp resonances below the F2 reference
    /// (the merged pair split), else the original ones.
    fn split_merged_pair(&mut self, candidates: &mut Vec<Candidate>) {
        let order = self.order + self.fs_settings.fallback_order_increase;
        if !self.fit_lpc(order, Some(self.cp_f0)) {
            return;
        }
        if self.fs_settings.dap_iterations > 0 {
            dap_refine(
                &mut self.lpc,
                &self.harmonics,
                self.fs_settings.dap_iterations,
            );
        }
        let mut fallback = std::mem::take(&mut self.fallback);
        self.candidates_of_fit(&mut fallback);
        self.fallback = fallback;
        let limit = self.merge_sharp_hz();
        let split = self
            .fallback
            .iter()
            .filter(|c| c.frequency_hz < self.references[1] && c.bandwidth_hz < limit)
            .count()
            >= 2;
        if split {
            std::mem::swap(&mut self.fallback, candidates);
        }
    }

    /// Harmonic peaks of the current (windowed, pre-emphasised) formant frame: for each
    /// multiple of `f0` below Nyquist, the strongest spectrum bin within ±30 % of F0 of it,
    /// with its frequency refined by a parabola through the log powers.
    fn harmonic_peaks(&mut self, f0: f64) {
        self.harmonics.clear();
        for (slot, x) in self
            .spectrum
            .iter_mut()
            .zip(self.frame_f.iter().chain(std::iter::repeat(&0.0)))
        {
            *slot = Complex::new(*x, 0.0);
        }
        self.spectrum_fft
            .process_with_scratch(&mut self.spectrum, &mut self.spectrum_scratch);
        let m = self.spectrum.len();
        let bin_hz = self.fs / m as f64;
        let nyquist = self.fs / 2.0;
        let mut h = 1.0;
        while h * f0 < nyquist - 0.5 * f0 {
            let centre = h * f0;
            let lo = (((centre - 0.3 * f0) / bin_hz).ceil().max(1.0)) as usize;
            let hi = (((centre + 0.3 * f0) / bin_hz).floor() as usize).min(m / 2 - 1);
            let mut best = lo;
            for k in lo..=hi {
                if self.spectrum[k].norm_sqr() > self.spectrum[best].norm_sqr() {
                    best = k;
                }
            }
            if hi >= lo {
                let y = |k: usize| (self.spectrum[k].norm_sqr() + 1e-300).ln();
                let (a, b, c) = (y(best - 1), y(best), y(best + 1));
                let denom = a - 2.0 * b + c;
                let delta = if denom < 0.0 {
                    (0.5 * (a - c) / denom).clamp(-0.5, 0.5)
                } else {
                    0.0
                };
                let freq = (best as f64 + delta) * bin_hz;
                let power = (b - 0.25 * (a - c) * delta).exp();
                self.harmonics
                    .push((2.0 * std::f64::consts::PI * freq / self.fs, power));
            }
            h += 1.0;
        }
    }

    fn push_formant_states(&mut self, p: &mut Pending) {
        let ts = &self.fs_settings.tracker;
        let time_scale = 0.01 / self.step;
        let n = p.candidates.len();
        p.states_n = n;
        let states: &[State] = self.states.get(n);
        self.local_costs.clear();
        self.skip_penalty.clear();
        self.skip_penalty.extend(
            p.candidates.iter().map(|c| {
                ts.skipped_cost * (1.0 - c.bandwidth_hz / ts.skipped_bandwidth_hz).max(0.0)
            }),
        );
        for s in states {
            let mut c = 0.0;
            // Candidates skipped below the highest assigned one.
            let mut assigned = 0u32;
            let mut highest = -1i8;
            for &idx in s.iter() {
                if idx >= 0 {
                    assigned |= 1 << idx;
                    highest = highest.max(idx);
                }
            }
            for j in 0..highest.max(0) as usize {
                if assigned & (1 << j) == 0 {
                    c += self.skip_penalty[j];
                }
            }
            for (k, &idx) in s.iter().enumerate() {
                if idx < 0 {
                    c += ts.missing_cost;
                } else {
                    let cand = p.candidates[idx as usize];
                    let r = self.references[k];
                    c += ts.frequency_cost * (cand.frequency_hz - r).abs() / r
                        + ts.bandwidth_cost * cand.bandwidth_hz / cand.frequency_hz.max(r);
                }
            }
            self.local_costs.push(c);
        }
        // Transition table between previous candidates (+ empty, last index) and current
        // ones (+ empty), the same for every track: state transitions then cost four lookups.
        std::mem::swap(&mut self.log_frequencies, &mut self.prev_log_frequencies);
        self.log_frequencies.clear();
        self.log_frequencies
            .extend(p.candidates.iter().map(|c| c.frequency_hz.ln()));
        let (np, nc) = (self.prev_n + 1, n + 1);
        let table = &mut self.trans_table;
        table.clear();
        table.resize(np * nc, 0.0);
        for a in 0..np {
            for b in 0..nc {
                table[a * nc + b] = match (a < self.prev_n, b < n) {
                    (true, true) => {
                        ts.transition_cost
                            * time_scale
                            * (self.log_frequencies[b] - self.prev_log_frequencies[a]).abs()
                    }
                    (false, false) => 0.0,
                    _ => ts.missing_transition_cost * time_scale,
                };
            }
        }
        let prev_states: &[State] = self.states.get(self.prev_n);
        let prev_n = self.prev_n;
        let table = &self.trans_table;
        let slot = |idx: i8, count: usize| if idx < 0 { count } else { idx as usize };
        let decided = self.formant_viterbi.push(&self.local_costs, |i, j| {
            let (a, b) = (&prev_states[i], &states[j]);
            let mut c = 0.0;
            for k in 0..TRACKS {
                c += table[slot(a[k], prev_n) * nc + slot(b[k], n)];
            }
            c
        });
        self.prev_n = n;
        if let Some(d) = decided {
            self.formant_decided.push_back(d);
        }
    }

    fn push_pitch_states(&mut self, p: &Pending, unvoiced: f64) {
        // State 0: unvoiced; state k: candidate k-1.
        let time_scale = 0.01 / self.step;
        self.pitch_costs.clear();
        self.pitch_costs.push(-unvoiced);
        self.pitch_costs.extend(p.pitch.iter().map(|c| -c.strength));
        let prev: Vec<f64> = match self.pending.back() {
            Some(prev) => prev.pitch.iter().map(|c| c.f0_hz).collect(),
            None => Vec::new(),
        };
        let current: Vec<f64> = p.pitch.iter().map(|c| c.f0_hz).collect();
        let (vuv, jump) = (self.ps.voiced_unvoiced_cost, self.ps.octave_jump_cost);
        let prev_count = self.prev_pitch_n;
        let decided = self.pitch_viterbi.push(&self.pitch_costs, |i, j| {
            if i > prev_count {
                return 0.0;
            }
            match (i, j) {
                (0, 0) => 0.0,
                (0, _) | (_, 0) => vuv * time_scale,
                _ => jump * time_scale * (prev[i - 1] / current[j - 1]).log2().abs(),
            }
        });
        self.prev_pitch_n = p.pitch.len();
        if let Some(d) = decided {
            self.pitch_decided.push_back(d);
        }
    }

    fn emit_decided(&mut self) {
        while let (Some(&fs), Some(&ps)) =
            (self.formant_decided.front(), self.pitch_decided.front())
        {
            self.formant_decided.pop_front();
            self.pitch_decided.pop_front();
            let Some(p) = self.pending.pop_front() else {
                break;
            };
            let mut frame = Frame {
                time_s: p.time_s,
                f0_hz: None,
                voiced: false,
                formants_hz: [None; TRACKS],
                bandwidths_hz: [None; TRACKS],
            };
            if let Some(state) = self.states.get(p.states_n).get(fs) {
                for (k, &idx) in state.iter().enumerate() {
                    if let Some(c) = usize::try_from(idx).ok().and_then(|i| p.candidates.get(i)) {
                        frame.formants_hz[k] = Some(c.frequency_hz);
                        frame.bandwidths_hz[k] = Some(c.bandwidth_hz);
                    }
                }
            }
            if ps > 0 {
                if let Some(c) = p.pitch.get(ps - 1) {
                    frame.f0_hz = Some(c.f0_hz);
                    frame.voiced = true;
                }
            }
            self.out.push(frame);
            self.pool.push(p);
        }
    }
}
