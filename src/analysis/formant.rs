//! Formant settings and the F1-F4 tracker.
//!
//! The tracker follows Praat's "Track...": every frame offers its LPC candidates (sorted by
//! frequency); a *state* assigns candidates to the tracks F1..F4 in increasing order of
//! frequency, possibly leaving a track empty. The best sequence of states minimises
//! (fixed-lag Viterbi, see [`super::viterbi`])
//!
//! - per assigned track `k` with candidate `(f, b)`:
//!   `frequency_cost * |f - ref_k| / ref_k + bandwidth_cost * b / max(f, ref_k)`
//!   (Praat divides by `f`: that makes a broad low F1, e.g. 300 Hz wide at 300 Hz, cost as
//!   much as a formant twice as far from its reference, and the track then drops the true
//!   F1 and shifts every formant down by one);
//! - per empty track: `missing_cost`;
//! - per candidate left unassigned *below* the highest assigned one (a resonance the state
//!   claims is not a formant although a higher formant is tracked):
//!   `skipped_cost * max(0, 1 - b / skipped_bandwidth_hz)`, so sharp resonances cannot be
//!   skipped for free while broad LPC poles (spectral tilt, source ripple) still can. Without
//!   it, a back vowel whose F1 and F2 are both far below the reference values (/u/: F1 300,
//!   F2 700 Hz) is cheaper as "F1 = true F2, F2 = true F3, ..." with the true F1 dropped;
//!   candidates above the highest assigned one are free to skip;
//! - between frames, per track present in both: `transition_cost * |ln(f / f_prev)|`
//!   (scaled by `0.01 s / time step` so the cost per second is independent of the step);
//!   per track present in only one of them: `missing_transition_cost`.
//!
//! States: with `n >= 4` candidates, every choice of 4 of them; with `n <= 4` candidates,
//! additionally every state leaving one more track empty (so one spurious candidate among
//! few can be skipped). That keeps the states per frame small (at most a few dozen).

/// Number of formant tracks reported (F1..F4).
pub const TRACKS: usize = 4;

/// Settings of the formant analysis ("To Formant (burg)" + "Track"). Defaults are Praat's
/// except where a field says otherwise.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FormantSettings {
    /// Maximum formant (Hz): the signal is resampled to `2 * max_formant_hz` (rounded to an
    /// integer) before LPC. Default 5000 (an adult male; Praat suggests 5500 for a woman).
    pub max_formant_hz: f64,
    /// Number of formants the LPC model has room for; the LPC order is twice this. Default 5.
    pub num_formants: usize,
    /// Praat's "window length" (s): the *effective* duration. The physical window is twice
    /// as long, a Gaussian `(exp(-48 x²) - e⁻¹²) / (1 - e⁻¹²)` with `x` in `[-1/2, 1/2]` over
    /// it (i.e. -12 at the edges). Default 0.025 (50 ms physical window).
    pub window_length_s: f64,
    /// Time between frame centres (s). Default 0.010.
    pub time_step_s: f64,
    /// Pre-emphasis `y[n] = x[n] - α x[n-1]`, `α = exp(-2π F / fs)`, with this `F` (Hz).
    /// Default 50.
    pub pre_emphasis_from_hz: f64,
    /// Candidates below this frequency or above `max_formant_hz - this` are dropped (Hz).
    /// Default 50.
    pub margin_hz: f64,
    /// On frames with a clear F0, refine the LPC predictor with this many iterations of
    /// discrete all-pole modelling on the harmonic peaks ([`super::lpc::dap_refine`]); 0 gives
    /// the plain predictor. Default 0: experimental; on the synthetic vowels of
    /// tests/analysis_accuracy.rs it lowered F2 errors but raised F1 errors.
    pub dap_iterations: usize,
    /// On voiced frames (clear F0), the LPC is not Burg but energy-weighted linear prediction
    /// ([`super::lpc::weighted_lpc`]) whose weight is the energy of the preceding this many
    /// ms: it leans on the closed glottal phases, which removes most of the pull of F1
    /// towards a harmonic (pooled F1 errors on the synthetic vowels of the tests: 3.8 % with
    /// Burg, 2.0 % with it). 0 gives Burg on all frames (as Praat). Default 2.5.
    #[serde(default = "default_energy_weighting_ms")]
    pub energy_weighting_ms: f64,
    /// When the candidates of a voiced frame look like two close formants merged into one
    /// pole pair (F1 and F2 of /u/: one sharp pole below the F2 reference, the next sharp one
    /// above it, too few sharp poles in all and a pole missing or broad next to the first),
    /// the frame is analysed again with the LPC order raised by this much; those candidates
    /// are used if they hold two sharp resonances below the F2 reference. 0 disables.
    /// Default 2.
    #[serde(default = "default_fallback_order_increase")]
    pub fallback_order_increase: usize,
    /// LPC order beyond `2 * num_formants`: 1 leaves the predictor one real pole for the
    /// spectral tilt (glottal source and lip radiation), like Praat's "5.5 formants", so that
    /// no formant pole pair is spent on it. Default 1: on speech from vtinv's own 17-19 cm
    /// tract (five resonances below 5000 Hz) order 10 merged F2 and F3 or lost F3 on rounded
    /// vowels and read F2/F3/F4 +3/+6/+2 % high on average; order 11 leaves them within
    /// ±0.5 % (scratch measurement on four generated sequences). 0 gives Praat's order
    /// `2 * num_formants`; at most 2.
    #[serde(default = "default_extra_lpc_order")]
    pub extra_lpc_order: usize,
    /// Closed-phase analysis on voiced frames (clear F0, energy weighting enabled): the
    /// glottal closures are located as the peaks of the energy-weighted predictor's residual
    /// (one per F0 period), and the predictor is fitted again by the covariance method on the
    /// samples from `closed_phase_delay_ms` after each closure to this fraction of the period
    /// later ([`super::lpc::masked_lpc`]), where the signal is the free response of the tract.
    /// Default 0.3: on speech from vtinv's own tract (four generated sequences, not the round
    /// trip's) F1 mean |error| 4.3 -> 1.6 % and bias -3.9 -> -0.4 % (the energy-weighted fit
    /// still snaps F1 to a harmonic), F2-F4 0.7-1.2 -> 0.5-0.9 %; the synthetic and
    /// area-function vowels of the tests improve as much. On real speech (arctic_a0007) the
    /// F1 track is 2-5 % lower in steady vowels (the closed-glottis F1, which is what the
    /// codebook's transfer function models) and less smooth at transitions (90th percentile
    /// of the frame-to-frame F1 change 17 -> 27 %). 0 disables (energy-weighted LP only).
    #[serde(default = "default_closed_phase_fraction")]
    pub closed_phase_fraction: f64,
    /// Start of each closed-phase interval after the closure (ms): skips the excitation
    /// itself, smeared over a few samples by the resampling filters. Default 0.4.
    #[serde(default = "default_closed_phase_delay_ms")]
    pub closed_phase_delay_ms: f64,
    /// Largest relative shift of the lowest sharp resonance (bandwidth under 500 Hz) that the
    /// closed-phase refit may make; a larger one means the closures were misread and the
    /// energy-weighted fit is kept (0: no guard). On vtinv's own speech the refit moves F1 by
    /// at most 10 %; on arctic_a0007 9 of 187 voiced frames moved by 15-89 %.
    #[serde(default = "default_closed_phase_max_shift")]
    pub closed_phase_max_shift: f64,
    /// Tracker costs and reference values.
    pub tracker: TrackerSettings,
}

fn default_closed_phase_fraction() -> f64 {
    0.3
}

fn default_closed_phase_max_shift() -> f64 {
    0.15
}

fn default_closed_phase_delay_ms() -> f64 {
    0.4
}

fn default_energy_weighting_ms() -> f64 {
    2.5
}

fn default_fallback_order_increase() -> usize {
    2
}

fn default_extra_lpc_order() -> usize {
    1
}

impl Default for FormantSettings {
    fn default() -> Self {
        FormantSettings {
            max_formant_hz: 5000.0,
            num_formants: 5,
            window_length_s: 0.025,
            time_step_s: 0.010,
            pre_emphasis_from_hz: 50.0,
            margin_hz: 50.0,
            dap_iterations: 0,
            energy_weighting_ms: default_energy_weighting_ms(),
            fallback_order_increase: default_fallback_order_increase(),
            extra_lpc_order: default_extra_lpc_order(),
            closed_phase_fraction: default_closed_phase_fraction(),
            closed_phase_max_shift: default_closed_phase_max_shift(),
            closed_phase_delay_ms: default_closed_phase_delay_ms(),
            tracker: TrackerSettings::default(),
        }
    }
}

impl FormantSettings {
    /// LPC order (`2 * num_formants + extra_lpc_order`).
    pub fn lpc_order(&self) -> usize {
        2 * self.num_formants + self.extra_lpc_order
    }

    /// Reference frequencies actually used: [`TrackerSettings::reference_hz`] if given,
    /// else Praat's male values 550, 1650, 2750, 3850 Hz scaled by `max_formant_hz / 5000`.
    pub fn references_hz(&self) -> [f64; TRACKS] {
        self.tracker.reference_hz.unwrap_or_else(|| {
            let scale = self.max_formant_hz / 5000.0;
            [
                550.0 * scale,
                1650.0 * scale,
                2750.0 * scale,
                3850.0 * scale,
            ]
        })
    }
}

/// Costs of the F1-F4 tracker (see the module documentation for the cost function).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrackerSettings {
    /// Reference F1..F4 (Hz); `None`: Praat's 550/1650/2750/3850 scaled with max formant.
    pub reference_hz: Option<[f64; TRACKS]>,
    /// Default 1.
    pub frequency_cost: f64,
    /// Default 1.
    pub bandwidth_cost: f64,
    /// Default 1.
    pub transition_cost: f64,
    /// Cost of an empty track in a frame. Default 1.5.
    pub missing_cost: f64,
    /// Cost of a track appearing or disappearing between frames. Default 0.5.
    pub missing_transition_cost: f64,
    /// Cost of leaving a sharp candidate unassigned below the highest assigned one (see the
    /// module documentation). Default 2; 0 disables it.
    #[serde(default = "default_skipped_cost")]
    pub skipped_cost: f64,
    /// Candidates at least this broad (Hz) may be skipped for free. Default 500.
    #[serde(default = "default_skipped_bandwidth_hz")]
    pub skipped_bandwidth_hz: f64,
    /// Frames the Viterbi decision lags behind the newest frame. Default 100 (1 s at 10 ms).
    pub lag_frames: usize,
}

impl Default for TrackerSettings {
    fn default() -> Self {
        TrackerSettings {
            reference_hz: None,
            frequency_cost: 1.0,
            bandwidth_cost: 1.0,
            transition_cost: 1.0,
            missing_cost: 1.5,
            missing_transition_cost: 0.5,
            skipped_cost: default_skipped_cost(),
            skipped_bandwidth_hz: default_skipped_bandwidth_hz(),
            lag_frames: 100,
        }
    }
}

fn default_skipped_cost() -> f64 {
    2.0
}

fn default_skipped_bandwidth_hz() -> f64 {
    500.0
}

/// A state: for each track, the index of its candidate, or -1 when empty.
pub(crate) type State = [i8; TRACKS];

/// The tracker states for `n` candidates (cached per `n`).
#[derive(Debug, Default)]
pub(crate) struct StateTable {
    by_count: Vec<Vec<State>>,
}

impl StateTable {
    /// A table with the states for up to `max_n` candidates precomputed, so that
    /// [`StateTable::get`] needs no mutation in the frame loop.
    pub(crate) fn with_max(max_n: usize) -> Self {
        let mut t = StateTable::default();
        t.states(max_n);
        t
    }

    /// Precomputed states for `n` candidates (empty if `n` exceeds the precomputed range).
    pub(crate) fn get(&self, n: usize) -> &[State] {
        self.by_count.get(n).map_or(&[], |v| v.as_slice())
    }

    pub(crate) fn states(&mut self, n: usize) -> &[State] {
        while self.by_count.len() <= n {
            let count = self.by_count.len();
            self.by_count.push(enumerate_states(count));
        }
        &self.by_count[n]
    }
}

fn enumerate_states(n: usize) -> Vec<State> {
    let full = n.min(TRACKS);
    let mut assigned_counts = vec![full];
    if n <= TRACKS && full >= 1 {
        assigned_counts.push(full - 1);
    }
    let mut states = Vec::new();
    for &k in &assigned_counts {
        // Which tracks are filled (increasing), and which candidates (increasing).
        for tracks in combinations(TRACKS, k) {
            for cands in combinations(n, k) {
                let mut s = [-1i8; TRACKS];
                for (t, c) in tracks.iter().zip(cands.iter()) {
                    s[*t] = *c as i8;
                }
                states.push(s);
            }
        }
    }
    if states.is_empty() {
        states.push([-1; TRACKS]);
    }
    states
}

/// All increasing k-subsets of 0..n, in lexicographic order.
fn combinations(n: usize, k: usize) -> Vec<Vec<usize>> {
    let mut out = Vec::new();
    if k > n {
        return out;
    }
    let mut idx: Vec<usize> = (0..k).collect();
    loop {
        out.push(idx.clone());
        // Find the rightmost index that can still move right.
        let mut i = k;
        loop {
            if i == 0 {
                return out;
            }
            i -= 1;
            if idx[i] < n - k + i {
                break;
            }
            if i == 0 {
                return out;
            }
        }
        idx[i] += 1;
        for j in i + 1..k {
            idx[j] = idx[j - 1] + 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_counts() {
        let mut t = StateTable::default();
        assert_eq!(t.states(0).len(), 1);
        assert_eq!(t.states(5).len(), 5);
        assert_eq!(t.states(6).len(), 15);
        assert_eq!(t.states(4).len(), 1 + 16);
        assert_eq!(t.states(3).len(), 4 + 18);
        assert_eq!(t.states(1).len(), 4 + 1);
        for s in t.states(5) {
            let assigned: Vec<i8> = s.iter().copied().filter(|c| *c >= 0).collect();
            assert!(assigned.windows(2).all(|w| w[0] < w[1]));
        }
    }
}
