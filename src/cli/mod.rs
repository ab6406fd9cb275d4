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
