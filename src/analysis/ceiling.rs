//! Automatic choice of the analysis ceiling (the maximum formant) for a recording.
//!
//! The LPC analysis has room for [`super::FormantSettings::num_formants`] resonances below
//! the ceiling. Praat's rule of thumb (5000 Hz for a man, 5500 Hz for a woman) assumes a
//! 17 cm tract; a longer tract puts one more resonance below 5000 Hz, and the analysis then
//! merges two of them and mislabels the rest, which shows as tracks that jump between
//! frames. So, as in the per-speaker ceiling optimisation of Escudero et al. (2009, JASA
//! 126, 1379-1393), each ceiling of a grid is tried and the one whose F1-F3 tracks are the
//! smoothest is kept: the *roughness* of a track is the mean squared log-ratio of F1-F3
//! between consecutive voiced frames, a missing formant on one of them counting as a jump of
//! [`MISSING_JUMP`]. Ceilings whose roughness is within [`CeilingSearch::tolerance`] of the
//! smallest are equally good; of those the one nearest [`CeilingSearch::reference_hz`] is
//! chosen, so a recording that does not discriminate keeps the conventional ceiling.
//!
//! Opt-in (`--max-formant auto` of `invert` and `eval`). Measured (`tests/analysis_ceiling.rs`)
//! with Praat's LPC order (`extra_lpc_order = 0`): on speech synthesised by vtinv's own
//! 17-19 cm tract the tracks are smooth up to about 4700 Hz and rough from 4900 Hz on, and the
//! chosen ceiling (4500 Hz) removes the +5 / +8 % F2/F3 bias left at 5000 Hz (+9 / +17 %, and
//! 4600 Hz chosen, before the closed-phase refit). The default order 11
//! ([`super::FormantSettings::extra_lpc_order`]) removes most of that bias at 5000 Hz already. It is not the default because the inversion's shape error does
//! not follow: on the round trip's held-out sequences it lowered one (a-i-a 3.7 -> 3.1 mm) and
//! raised the other (e-o 4.8 -> 5.0 mm) while the formant fit improved on both (session 4's
//! inversion; not re-measured since).

use super::{AnalysisError, AnalysisSettings, Track};

/// A missing F1-F3 on one of two consecutive voiced frames counts as a jump of this factor.
pub const MISSING_JUMP: f64 = 1.2;

/// The grid of ceilings tried and the choice rule, with their defaults.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CeilingSearch {
    /// Lowest ceiling tried (Hz). Default 4300.
    pub lowest_hz: f64,
    /// Highest ceiling tried (Hz). Default 5500.
    pub highest_hz: f64,
    /// Grid step (Hz). Default 100.
    pub step_hz: f64,
    /// Of the ceilings within the tolerance, the one nearest this is chosen (Hz). Default
    /// 5000 (Praat's male value).
    pub reference_hz: f64,
    /// Ceilings whose roughness is at most this factor times the smallest count as equally
    /// smooth. Default 1.2.
    pub tolerance: f64,
}

impl Default for CeilingSearch {
    fn default() -> Self {
        CeilingSearch {
            lowest_hz: 4300.0,
            highest_hz: 5500.0,
            step_hz: 100.0,
            reference_hz: 5000.0,
            tolerance: 1.2,
        }
    }
}

/// Most ceilings a [`CeilingSearch`] may try (each is a full analysis of the recording).
pub const MAX_CEILINGS: usize = 1001;

impl CeilingSearch {
    /// Check the fields: finite, `0 < lowest_hz <= highest_hz` (equal: one ceiling),
    /// `step_hz > 0` with at most [`MAX_CEILINGS`] ceilings, `reference_hz > 0`,
    /// `tolerance >= 1`. Called by every function that uses the search.
    pub fn validate(&self) -> Result<(), AnalysisError> {
        use crate::error::compact_number as n;
        let bad = |m: String| {
            Err(AnalysisError::InvalidSettings(format!(
                "ceiling search: {m}"
            )))
        };
        let (lo, hi) = (self.lowest_hz, self.highest_hz);
        if !(lo.is_finite() && lo > 0.0) {
            return bad(format!("lowest_hz {} Hz must be finite and > 0", n(lo)));
        }
        if !(hi.is_finite() && hi >= lo) {
            return bad(format!(
                "highest_hz {} Hz must be finite and >= lowest_hz {} Hz",
                n(hi),
                n(lo)
            ));
        }
        if !(self.step_hz.is_finite() && self.step_hz > 0.0) {
            return bad(format!(
                "step_hz {} Hz must be finite and > 0",
                n(self.step_hz)
            ));
        }
        // As a float: the count itself may not fit a usize.
        let steps = ((hi - lo) / self.step_hz + 1e-9).floor();
        if steps + 1.0 > MAX_CEILINGS as f64 {
            return bad(format!(
                "{}-{} Hz in steps of {} Hz gives {} ceilings, at most {MAX_CEILINGS} ceilings \
                 are tried",
                n(lo),
                n(hi),
                n(self.step_hz),
                n(steps + 1.0)
            ));
        }
        if !(self.reference_hz.is_finite() && self.reference_hz > 0.0) {
            return bad(format!(
                "reference_hz {} Hz must be finite and > 0",
                n(self.reference_hz)
            ));
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 1.0) {
            return bad(format!(
                "tolerance {} must be finite and >= 1",
                n(self.tolerance)
            ));
        }
        Ok(())
    }

    /// This search limited to a recording whose Nyquist frequency is `nyquist_hz`: no ceiling
    /// above it is tried (nor taken as the reference). An error when the search is invalid
    /// ([`Self::validate`]) or even the lowest ceiling is above the Nyquist frequency.
    pub fn within_nyquist(&self, nyquist_hz: f64) -> Result<CeilingSearch, AnalysisError> {
        self.validate()?;
        // `!(<=)`: a NaN Nyquist frequency is refused too.
        if !(self.lowest_hz <= nyquist_hz) {
            return Err(AnalysisError::InvalidSettings(format!(
                "the automatic ceiling tries {}-{} Hz, above this recording's Nyquist frequency \
                 {} Hz (sample rate {} Hz): give the maximum formant instead, at most {} Hz \
                 (`--max-formant {:.0}`, 0.9 x Nyquist)",
                crate::error::compact_number(self.lowest_hz),
                crate::error::compact_number(self.highest_hz),
                crate::error::compact_number(nyquist_hz),
                crate::error::compact_number(2.0 * nyquist_hz),
                crate::error::compact_number(nyquist_hz),
                0.9 * nyquist_hz
            )));
        }
        Ok(CeilingSearch {
            highest_hz: self.highest_hz.min(nyquist_hz),
            reference_hz: self.reference_hz.min(nyquist_hz),
            ..self.clone()
        })
    }

    /// The ceilings tried, lowest first (an error when the search is invalid, see
    /// [`Self::validate`]).
    pub fn grid(&self) -> Result<Vec<f64>, AnalysisError> {
        self.validate()?;
        let n = ((self.highest_hz - self.lowest_hz) / self.step_hz + 1e-9).floor() as usize;
        Ok((0..=n)
            .map(|k| self.lowest_hz + k as f64 * self.step_hz)
            .collect())
    }
}

/// The ceiling chosen for a recording, with the roughness of every ceiling tried.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CeilingChoice {
    /// The chosen ceiling (Hz), the `max_formant_hz` of the returned track.
    pub max_formant_hz: f64,
    /// (ceiling Hz, roughness), lowest ceiling first; roughness `None` when the track has no
    /// two consecutive voiced frames.
    pub roughness: Vec<(f64, Option<f64>)>,
}

/// Mean squared log-ratio of F1-F3 between consecutive voiced frames (see the module docs);
/// `None` without two consecutive voiced frames.
pub fn track_roughness(track: &Track) -> Option<f64> {
    let missing = MISSING_JUMP.ln().powi(2);
    let (mut sum, mut n) = (0.0, 0usize);
    for w in track.frames.windows(2) {
        if !(w[0].voiced && w[1].voiced) {
            continue;
        }
        for q in 0..3 {
            sum += match (w[0].formants_hz[q], w[1].formants_hz[q]) {
                (Some(a), Some(b)) if a > 0.0 && b > 0.0 => (b / a).ln().powi(2),
                _ => missing,
            };
            n += 1;
        }
    }
    (n > 0).then(|| sum / n as f64)
}

/// Analyse with every ceiling of `search` (the other settings from `base`) and return the
/// track of the chosen one. `analyse` runs one analysis (of samples in memory or of a file).
/// A recording without two consecutive voiced frames keeps `search.reference_hz`.
pub fn analyse_with_chosen_ceiling(
    base: &AnalysisSettings,
    search: &CeilingSearch,
    analyse: impl Fn(&AnalysisSettings) -> Result<Track, AnalysisError>,
) -> Result<(Track, CeilingChoice), AnalysisError> {
    let grid = search.grid()?;
    let with = |hz: f64| {
        let mut s = base.clone();
        s.formant.max_formant_hz = hz;
        s
    };
    let mut tried = Vec::new();
    for hz in grid {
        let track = analyse(&with(hz))?;
        tried.push((hz, track_roughness(&track), track));
    }
    let best = tried
        .iter()
        .filter_map(|t| t.1)
        .fold(f64::INFINITY, f64::min);
    let roughness: Vec<(f64, Option<f64>)> = tried.iter().map(|t| (t.0, t.1)).collect();
    if !best.is_finite() {
        let track = analyse(&with(search.reference_hz))?;
        return Ok((
            track,
            CeilingChoice {
                max_formant_hz: search.reference_hz,
                roughness,
            },
        ));
    }
    // Nearest the reference among the equally smooth; ties go to the lower ceiling.
    let mut chosen = None;
    for (k, (hz, r, _)) in tried.iter().enumerate() {
        if r.is_some_and(|r| r <= search.tolerance * best) {
            let d = (hz - search.reference_hz).abs();
            if chosen.is_none_or(|(_, dc): (usize, f64)| d < dc) {
                chosen = Some((k, d));
            }
        }
    }
    let k = chosen.map_or(0, |c| c.0);
    let (hz, _, track) = tried.swap_remove(k);
    Ok((
        track,
        CeilingChoice {
            max_formant_hz: hz,
            roughness,
        },
    ))
}
