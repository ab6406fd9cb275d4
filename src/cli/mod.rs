//! One file per subcommand: argument struct + `run`.

pub mod articulate;
pub mod codebook;
pub mod eval;
pub mod formants;
pub mod invert;
pub mod simulate;
pub mod tube;

use std::io::Write;
use std::path::{Path, PathBuf};

use vtinv::io::{write_atomic, IoError};
use vtinv::model::Speaker;

/// The speaker of `--speaker FILE`, or the embedded default.
pub fn load_speaker(path: Option<&PathBuf>) -> Result<Speaker, vtinv::Error> {
    Ok(match path {
        Some(p) => Speaker::from_file(p)?,
        None => Speaker::default_male(),
    })
}

/// Check every output path of a command before any work, so that a bad path is reported at
/// once, not after a long run: each must be a file in an existing directory, and no path may be
/// given twice (one output would replace the other).
pub fn check_outputs(paths: &[Option<&Path>]) -> Result<(), vtinv::Error> {
    let given: Vec<&Path> = paths.iter().flatten().copied().collect();
    for (i, p) in given.iter().enumerate() {
        vtinv::io::check_output_path(p)?;
        if given[..i].contains(p) {
            return Err(vtinv::Error::InvalidArgument(format!(
                "{} is given for two outputs",
                p.display()
            )));
        }
    }
    Ok(())
}

/// The output files a command has written so far. Each is written atomically on its own; if
/// the command fails before [`Outputs::commit`] (a later output cannot be made or written),
/// dropping this removes the ones already written, so a failed command leaves none of its
/// outputs behind.
#[derive(Default)]
pub struct Outputs {
    written: Vec<PathBuf>,
    committed: bool,
}

impl Outputs {
    pub fn wrote(&mut self, path: &Path) {
        self.written.push(path.to_path_buf());
    }
    pub fn commit(mut self) {
        self.committed = true;
    }
}

impl Drop for Outputs {
    fn drop(&mut self) {
        if self.committed {
            return;
        }
        for p in &self.written {
            // Regular files only: never remove a device or FIFO written in place.
            if std::fs::symlink_metadata(p).is_ok_and(|m| m.is_file()) {
                let _ = std::fs::remove_file(p);
            }
        }
    }
}

/// Write a value as one JSON document, atomically.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), vtinv::Error> {
    write_atomic(path, |w| -> Result<(), vtinv::Error> {
        serde_json::to_writer(&mut *w, value)
            .map_err(|e| IoError::write(path, std::io::Error::other(e)))?;
        w.write_all(b"\n").map_err(|e| IoError::write(path, e))?;
        Ok(())
    })
}

/// Check a WAV input against the analysis settings and the channel choice before any work or
/// output: readable, supported rate, existing channel.
pub fn probe_input(
    path: &Path,
    settings: &vtinv::analysis::AnalysisSettings,
    channel: vtinv::analysis::ChannelSelect,
) -> Result<vtinv::analysis::AudioInfo, vtinv::Error> {
    use vtinv::analysis::{probe_wav, AnalysisError, ChannelSelect};
    let info = probe_wav(path)?;
    settings.analysis_rate_hz(info.sample_rate_hz)?;
    if let ChannelSelect::Index(c) = channel {
        if c >= info.channels {
            return Err(AnalysisError::Channel {
                path: path.to_path_buf(),
                channel: c,
                channels: info.channels,
            }
            .into());
        }
    }
    Ok(info)
}

/// `--max-formant`: `auto` (chosen per recording, see [`vtinv::analysis::ceiling`]) or a
/// frequency in Hz.
pub fn parse_max_formant(text: &str) -> Result<Option<f64>, vtinv::Error> {
    if text == "auto" {
        return Ok(None);
    }
    match text.parse::<f64>() {
        Ok(hz) if hz.is_finite() && hz > 0.0 => Ok(Some(hz)),
        _ => Err(vtinv::Error::InvalidArgument(format!(
            "--max-formant {text:?}: `auto` or a positive frequency in Hz"
        ))),
    }
}

/// Analyse a WAV for the inversion: with the given ceiling, or the one chosen for the
/// recording (`None`). Returns the track and the ceiling used (Hz).
pub fn analyse_for_inversion(
    path: &Path,
    channel: vtinv::analysis::ChannelSelect,
    settings: &vtinv::analysis::AnalysisSettings,
    max_formant_hz: Option<f64>,
) -> Result<(vtinv::analysis::Track, f64), vtinv::Error> {
    use vtinv::analysis;
    match max_formant_hz {
        Some(hz) => {
            let mut s = settings.clone();
            s.formant.max_formant_hz = hz;
            Ok((analysis::analyse_wav(path, channel, &s)?.0, hz))
        }
        None => {
            let (track, choice) = analysis::analyse_with_chosen_ceiling(
                settings,
                &analysis::CeilingSearch::default(),
                |s| analysis::analyse_wav(path, channel, s).map(|r| r.0),
            )?;
            Ok((track, choice.max_formant_hz))
        }
    }
}
