//! Synthetic XRMB-format fixtures (real XRMB data is licensed and may not be committed).
//!
//! [`synth_txy`] samples given pellet trajectories (cm, s) at XRMB frame times (6866 µs apart,
//! on the integer-microsecond grid `start_us + k·interval`), with the missing data real files
//! have: whole leading and trailing frames missing, and random single-value dropouts from a
//! seeded generator (each present pellet of each frame independently, so the same seed always
//! gives the same file). Pellets without a trajectory, and frames outside a trajectory's span,
//! are missing too. [`write_fixture`] writes `NAME.txy`, `PAL.DAT` and (optionally) `PHA.DAT`.

use super::score::resample_track;
use super::xrmb::{
    write_pal, write_pha, write_txy, Pellet, PelletTrack, Point, Txy, FRAME_INTERVAL_US,
};
use super::EvalError;
use crate::codebook::sampling::SplitMix64;
use crate::error::compact_number;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Settings of a synthetic fixture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FixtureOptions {
    /// Task name: the trajectory file is `NAME.txy` (default `tp001`).
    pub name: String,
    /// Frame interval, µs (default 6866).
    pub frame_interval_us: i64,
    /// Time of frame 0, µs; `None`: the first multiple of the interval at or after the earliest
    /// trajectory time.
    pub start_us: Option<i64>,
    /// Frames at the start with every pellet missing (default 0).
    pub leading_missing: usize,
    /// Frames at the end with every pellet missing (default 0).
    pub trailing_missing: usize,
    /// Probability that a present pellet value is dropped (default 0).
    pub dropout_probability: f64,
    /// Seed of the dropouts.
    pub seed: u64,
}

impl Default for FixtureOptions {
    fn default() -> Self {
        FixtureOptions {
            name: "tp001".into(),
            frame_interval_us: FRAME_INTERVAL_US,
            start_us: None,
            leading_missing: 0,
            trailing_missing: 0,
            dropout_probability: 0.0,
            seed: 0,
        }
    }
}

/// Files written by [`write_fixture`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FixturePaths {
    /// `DIR/NAME.txy`.
    pub txy: PathBuf,
    /// `DIR/PAL.DAT`.
    pub pal: PathBuf,
    /// `DIR/PHA.DAT`; `None` when no pharynx points were given (no file written).
    pub pha: Option<PathBuf>,
}

/// The ticks of the XRMB frame clock (every `interval_us`, from `start_us` or else from the
/// first multiple of the interval at or after `t0_s`) up to `t1_s`: (first tick in us, count);
/// `None` when the span holds no tick, and when there is no clock: `interval_us` not positive,
/// or a first tick beyond the 64-bit microsecond range. A count beyond `usize` saturates.
pub fn xrmb_clock(
    t0_s: f64,
    t1_s: f64,
    interval_us: i64,
    start_us: Option<i64>,
) -> Option<(i64, usize)> {
    if interval_us <= 0 {
        return None;
    }
    let iv = interval_us as i128;
    let start = match start_us {
        Some(s) => s,
        None => {
            i64::try_from(((t0_s * 1e6 / interval_us as f64).ceil() as i64) as i128 * iv).ok()?
        }
    };
    let end_us = (t1_s * 1e6).floor() as i64;
    (end_us >= start).then(|| {
        let n = (end_us as i128 - start as i128) / iv + 1;
        (start, usize::try_from(n).unwrap_or(usize::MAX))
    })
}

/// Most frames [`synth_txy`] writes: 10 million, 19 hours at the XRMB frame interval (a
/// released task lasts seconds). More means times in other units than seconds, or a
/// `start_us` far from the trajectories, and would allocate gigabytes.
pub const MAX_FIXTURE_FRAMES: usize = 10_000_000;

/// Sample trajectories at XRMB frame times, with missing data as configured. Refuses more
/// than [`MAX_FIXTURE_FRAMES`] frames.
pub fn synth_txy(tracks: &[PelletTrack], opts: &FixtureOptions) -> Result<Txy, EvalError> {
    let bad = |m: String| Err(EvalError::Xrmb(m));
    if opts.frame_interval_us <= 0 {
        return bad(format!("frame interval {} us", opts.frame_interval_us));
    }
    if !(0.0..=1.0).contains(&opts.dropout_probability) {
        return bad(format!("dropout probability {}", opts.dropout_probability));
    }
    let spans: Vec<(f64, f64)> = tracks
        .iter()
        .filter_map(|t| Some((*t.times_s.first()?, *t.times_s.last()?)))
        .collect();
    if spans.is_empty() {
        return bad("no trajectory samples to write".into());
    }
    if tracks.iter().any(|t| {
        t.times_s.len() != t.points.len()
            || t.times_s.iter().any(|x| !x.is_finite())
            || t.times_s.windows(2).any(|w| w[1] <= w[0])
    }) {
        return bad("trajectory times must be finite, increasing and one per point".into());
    }
    let t0 = spans.iter().map(|s| s.0).fold(f64::INFINITY, f64::min);
    let t1 = spans.iter().map(|s| s.1).fold(f64::NEG_INFINITY, f64::max);
    let iv = opts.frame_interval_us;
    let Some((start, n)) = xrmb_clock(t0, t1, iv, opts.start_us) else {
        return bad("trajectories end before the first frame".into());
    };
    if n > MAX_FIXTURE_FRAMES {
        return bad(format!(
            "{} frames of {iv} us from {} us to {} s (trajectories from {} s): at most \
             {MAX_FIXTURE_FRAMES} are written (are the times in seconds, and start_us near \
             them?)",
            compact_number(n as f64),
            compact_number(start as f64),
            compact_number(t1),
            compact_number(t0)
        ));
    }
    let times_us: Vec<i64> = (0..n as i64).map(|k| start + k * iv).collect();
    let times_s: Vec<f64> = times_us.iter().map(|&t| t as f64 * 1e-6).collect();
    let mut frames = vec![[None; 8]; n];
    for tr in tracks {
        let pts = resample_track(tr, &times_s);
        for (k, p) in pts.into_iter().enumerate() {
            frames[k][tr.pellet.index()] = p;
        }
    }
    for (k, f) in frames.iter_mut().enumerate() {
        if k < opts.leading_missing || k >= n.saturating_sub(opts.trailing_missing) {
            *f = [None; 8];
            continue;
        }
        if opts.dropout_probability > 0.0 {
            for p in Pellet::ALL {
                let mut rng = SplitMix64::keyed(opts.seed, p.index() as u64, k as u64);
                if f[p.index()].is_some() && rng.next_f64() < opts.dropout_probability {
                    f[p.index()] = None;
                }
            }
        }
    }
    Ok(Txy { times_s, frames })
}

/// Write a synthetic fixture into `dir`: `NAME.txy`, `PAL.DAT` and, if given, `PHA.DAT`.
pub fn write_fixture(
    dir: &Path,
    tracks: &[PelletTrack],
    palate: &[Point],
    pharynx: Option<&[Point; 2]>,
    opts: &FixtureOptions,
) -> Result<FixturePaths, EvalError> {
    let txy = synth_txy(tracks, opts)?;
    let paths = FixturePaths {
        txy: dir.join(format!("{}.txy", opts.name)),
        pal: dir.join("PAL.DAT"),
        pha: pharynx.map(|_| dir.join("PHA.DAT")),
    };
    write_txy(&paths.txy, &txy)?;
    write_pal(&paths.pal, palate)?;
    if let (Some(p), Some(path)) = (pharynx, &paths.pha) {
        write_pha(path, p)?;
    }
    Ok(paths)
}
