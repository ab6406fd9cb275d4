//! Robust WAV reading.
//!
//! The RIFF structure is parsed and checked here first (chunk sizes against the file length,
//! fmt fields for consistency, sample rate range) without trusting any declared size for an
//! allocation. The samples are then decoded here too, straight from the data bytes that
//! exist, in blocks: memory does not grow with the file. (Until session 7 hound decoded them
//! from a canonical header written here; its per-sample reads were a fifth of the analysis of
//! a 16-bit file. The decoding is the same integer arithmetic, bitwise the same samples, and
//! the tests compare it with hound on every supported format.)
//!
//! Normalisation: integer PCM is divided by `2^(bits-1)` (8-bit PCM is unsigned, offset 128),
//! giving `[-1, 1)`; 32-bit float is taken as is. Multi-channel audio is mixed to mono (mean of
//! the channels) unless one channel (0-based) is selected. A trailing partial sample frame in
//! the data chunk is ignored. A data chunk of the streaming size 0xFFFFFFFF (the length was
//! unknown when the header was written) holds everything to the end of the file.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use super::AnalysisError;

/// Lowest sample rate accepted (Hz).
pub const MIN_SAMPLE_RATE_HZ: u32 = 8_000;
/// Highest sample rate accepted (Hz).
pub const MAX_SAMPLE_RATE_HZ: u32 = 192_000;
/// The data-chunk size a streaming writer leaves when it cannot seek back to fill it in
/// (0xFFFFFFFF): the data runs to the end of the file.
pub const STREAMING_DATA_SIZE: u64 = 0xFFFF_FFFF;
/// At most this many channels (a sanity bound on the fmt chunk).
pub const MAX_CHANNELS: u16 = 256;

/// Integer PCM or IEEE float samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum SampleKind {
    /// Integer PCM: 8-bit unsigned, 16/24/32-bit signed.
    Int,
    /// 32-bit IEEE float.
    Float,
}

/// What a WAV file holds, from its validated header.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AudioInfo {
    /// Sample rate of the file (Hz), within [`MIN_SAMPLE_RATE_HZ`]..=[`MAX_SAMPLE_RATE_HZ`].
    pub sample_rate_hz: u32,
    /// Number of channels, 1 to [`MAX_CHANNELS`].
    pub channels: u16,
    /// Bits per sample: 8, 16, 24 or 32 (integer), 32 (float).
    pub bits_per_sample: u16,
    /// Integer PCM or float.
    pub sample_kind: SampleKind,
    /// Sample frames (samples per channel).
    pub frames: u64,
    /// Byte offset of the first sample in the file.
    pub data_offset: u64,
}

impl AudioInfo {
    /// Duration of the recording (s): sample frames over the sample rate.
    pub fn duration_s(&self) -> f64 {
        self.frames as f64 / self.sample_rate_hz as f64
    }
    fn block_align(&self) -> u64 {
        self.channels as u64 * (self.bits_per_sample as u64 / 8)
    }
}

/// Which channel to analyse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ChannelSelect {
    /// Mean of all channels (default).
    #[default]
    Mix,
    /// One channel, 0-based.
    Index(u16),
}

fn le16(b: &[u8]) -> u16 {
    u16::from_le_bytes([b[0], b[1]])
}
fn le32(b: &[u8]) -> u32 {
    u32::from_le_bytes([b[0], b[1], b[2], b[3]])
}

fn not_wav(path: &Path, reason: impl Into<String>) -> AnalysisError {
    AnalysisError::NotWav {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

fn open(path: &Path) -> Result<(File, u64), AnalysisError> {
    let meta = std::fs::metadata(path).map_err(|source| AnalysisError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    if meta.is_dir() {
        return Err(AnalysisError::IsDirectory(path.to_path_buf()));
    }
    if !meta.is_file() {
        // A pipe, a device or a socket: the reader seeks (the header's chunks, then blocks of
        // samples), which a stream cannot do, and its size is unknown.
        return Err(AnalysisError::NotWav {
            path: path.to_path_buf(),
            reason: "it is a pipe or a device, not a regular file; WAV input is read from \
                     files (save the stream to one first, e.g. `cat > in.wav`)"
                .into(),
        });
    }
    let file = File::open(path).map_err(|source| AnalysisError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    Ok((file, meta.len()))
}

fn read_exact_at(
    file: &mut File,
    path: &Path,
    offset: u64,
    buf: &mut [u8],
) -> Result<(), AnalysisError> {
    file.seek(SeekFrom::Start(offset))
        .and_then(|_| file.read_exact(buf))
        .map_err(|source| AnalysisError::Read {
            path: path.to_path_buf(),
            source,
        })
}

/// Validate the header of a WAV file and describe its audio. Never allocates from declared
/// sizes; every chunk is checked against the real file length.
pub fn probe_wav(path: &Path) -> Result<AudioInfo, AnalysisError> {
    let (mut file, len) = open(path)?;
    probe_open(&mut file, len, path)
}

fn probe_open(file: &mut File, len: u64, path: &Path) -> Result<AudioInfo, AnalysisError> {
    if len == 0 {
        return Err(AnalysisError::Empty(path.to_path_buf()));
    }
    let mut head = [0u8; 12];
    let n = (len.min(12)) as usize;
    read_exact_at(file, path, 0, &mut head[..n])?;
    if n < 12 || &head[0..4] != b"RIFF" || &head[8..12] != b"WAVE" {
        if head[..n.min(4)] == b"RF64"[..n.min(4)] && n >= 4 {
            return Err(AnalysisError::Unsupported {
                path: path.to_path_buf(),
                detail: "RF64 (64-bit RIFF) files are not supported".into(),
            });
        }
        let text = head[..n]
            .iter()
            .all(|b| b.is_ascii_graphic() || b.is_ascii_whitespace());
        let reason = if n < 12 && head[..n.min(4)] == b"RIFF"[..n.min(4)] {
            format!("file is only {len} bytes, shorter than a RIFF header")
        } else if text {
            "it looks like a text file (no RIFF/WAVE header)".to_string()
        } else {
            "no RIFF/WAVE header".to_string()
        };
        return Err(not_wav(path, reason));
    }
    let mut pos = 12u64;
    let mut fmt: Option<(u16, u16, u32, u16, u16)> = None; // tag, channels, rate, align, bits
    loop {
        if pos + 8 > len {
            return Err(if fmt.is_none() {
                not_wav(
                    path,
                    "RIFF/WAVE header without fmt and data chunks (header only)",
                )
            } else {
                not_wav(path, "no data chunk (header only)")
            });
        }
        let mut ch = [0u8; 8];
        read_exact_at(file, path, pos, &mut ch)?;
        let id = [ch[0], ch[1], ch[2], ch[3]];
        let size = le32(&ch[4..8]) as u64;
        let body = pos + 8;
        match &id {
            b"fmt " => {
                if size < 16 {
                    return Err(not_wav(
                        path,
                        format!("fmt chunk of {size} bytes (needs 16)"),
                    ));
                }
                if size > 4096 && body + size <= len {
                    return Err(AnalysisError::Unsupported {
                        path: path.to_path_buf(),
                        detail: format!(
                            "fmt chunk of {size} bytes is larger than the 4096 bytes supported"
                        ),
                    });
                }
                if body + size > len {
                    return Err(AnalysisError::Truncated {
                        path: path.to_path_buf(),
                        detail: format!(
                            "fmt chunk declares {size} bytes, file has {}",
                            len.saturating_sub(body)
                        ),
                    });
                }
                let mut buf = vec![0u8; size as usize];
                read_exact_at(file, path, body, &mut buf)?;
                let mut tag = le16(&buf[0..2]);
                let channels = le16(&buf[2..4]);
                let rate = le32(&buf[4..8]);
                let align = le16(&buf[12..14]);
                let bits = le16(&buf[14..16]);
                if tag == 0xFFFE {
                    // WAVE_FORMAT_EXTENSIBLE: the sub-format GUID starts with the real tag.
                    if size < 40 {
                        return Err(not_wav(
                            path,
                            "WAVE_FORMAT_EXTENSIBLE fmt chunk shorter than 40 bytes",
                        ));
                    }
                    tag = le16(&buf[24..26]);
                    // For PCM and float the valid bits must fit the container: 20 in 16-bit
                    // samples is a corrupt header. 0 means all of them (some writers, e.g.
                    // Pro Tools, put it there; hound and FFmpeg read such files too).
                    let valid_bits = le16(&buf[18..20]);
                    if (tag == 1 || tag == 3) && valid_bits > bits {
                        return Err(not_wav(
                            path,
                            format!(
                                "WAVE_FORMAT_EXTENSIBLE declares {valid_bits} valid bits in \
                                 {bits}-bit samples"
                            ),
                        ));
                    }
                }
                // A second fmt chunk that differs would silently decide the format: the file
                // is corrupt (an identical copy is harmless).
                let this = (tag, channels, rate, align, bits);
                if fmt.is_some_and(|f| f != this) {
                    return Err(not_wav(path, "two fmt chunks that differ"));
                }
                fmt = Some(this);
                pos = next_chunk(file, path, body, size, len)?;
            }
            b"data" => {
                let Some((tag, channels, rate, align, bits)) = fmt else {
                    return Err(not_wav(path, "data chunk before fmt chunk"));
                };
                let kind = match (tag, bits) {
                    (1, 8 | 16 | 24 | 32) => SampleKind::Int,
                    (3, 32) => SampleKind::Float,
                    (3, b) => {
                        return Err(AnalysisError::Unsupported {
                            path: path.to_path_buf(),
                            detail: format!(
                                "{b}-bit float samples (only 32-bit float is supported)"
                            ),
                        })
                    }
                    (1, b) => {
                        return Err(AnalysisError::Unsupported {
                            path: path.to_path_buf(),
                            detail: format!("{b}-bit integer samples (8, 16, 24 or 32 supported)"),
                        })
                    }
                    (t, _) => {
                        return Err(AnalysisError::Unsupported {
                            path: path.to_path_buf(),
                            detail: format!(
                                "compressed or unknown WAV format tag 0x{t:04x} (PCM or float only)"
                            ),
                        })
                    }
                };
                if channels == 0 || channels > MAX_CHANNELS {
                    return Err(not_wav(
                        path,
                        format!(
                            "fmt chunk declares {channels} channels (vtinv reads 1 to \
                             {MAX_CHANNELS})"
                        ),
                    ));
                }
                if !(MIN_SAMPLE_RATE_HZ..=MAX_SAMPLE_RATE_HZ).contains(&rate) {
                    return Err(AnalysisError::SampleRate {
                        path: path.to_path_buf(),
                        rate_hz: rate,
                    });
                }
                let info = AudioInfo {
                    sample_rate_hz: rate,
                    channels,
                    bits_per_sample: bits,
                    sample_kind: kind,
                    frames: 0,
                    data_offset: body,
                };
                if align as u64 != info.block_align() {
                    return Err(not_wav(
                        path,
                        format!("inconsistent fmt chunk: block align {align} for {channels} x {bits}-bit"),
                    ));
                }
                let available = len - body;
                // A writer that could not seek back (ffmpeg or sox writing to a pipe) leaves
                // the "unknown length" marker: the data then runs to the end of the file.
                let size = if size == STREAMING_DATA_SIZE {
                    available.min(STREAMING_DATA_SIZE)
                } else {
                    size
                };
                if size > available {
                    return Err(AnalysisError::Truncated {
                        path: path.to_path_buf(),
                        detail: format!(
                            "data chunk declares {size} bytes but only {available} follow"
                        ),
                    });
                }
                return Ok(AudioInfo {
                    frames: size / info.block_align(),
                    ..info
                });
            }
            _ => {
                // Unknown chunk (LIST, fact, ...): skip it and its pad byte.
                let next = body + size + (size & 1);
                if next > len + 1 {
                    return Err(AnalysisError::Truncated {
                        path: path.to_path_buf(),
                        detail: format!(
                            "chunk '{}' declares {size} bytes, past the end of the file",
                            String::from_utf8_lossy(&id)
                        ),
                    });
                }
                pos = next_chunk(file, path, body, size, len)?;
            }
        }
    }
}

/// Where the chunk after one of `size` bytes starting at `body` begins: after the pad byte
/// RIFF requires for an odd size, unless the writer left it out (some do): then the chunk
/// id is found one byte earlier, and reading it from the padded position would report a
/// shifted id ('ata' for 'data').
fn next_chunk(
    file: &mut File,
    path: &Path,
    body: u64,
    size: u64,
    len: u64,
) -> Result<u64, AnalysisError> {
    let unpadded = body + size;
    if size & 1 == 0 || unpadded + 4 > len {
        return Ok(unpadded + (size & 1));
    }
    let mut b = [0u8; 4];
    read_exact_at(file, path, unpadded, &mut b)?;
    let is_id = |id: &[u8]| id.iter().all(|c| c.is_ascii_graphic() || *c == b' ');
    // A pad byte is 0; a chunk id is four printable characters.
    Ok(if b[0] != 0 && is_id(&b[0..4]) {
        unpadded
    } else {
        unpadded + 1
    })
}

/// The data chunk's bytes: read in blocks through a buffer.
type Inner = BufReader<std::io::Take<File>>;

/// A validated WAV file being read block by block as mono samples.
pub struct WavSource {
    path: PathBuf,
    info: AudioInfo,
    channel: ChannelSelect,
    reader: Inner,
    remaining: u64,
    scale: f64,
    frame: Vec<f64>,
    /// Raw bytes of the block being decoded.
    bytes: Vec<u8>,
}

impl WavSource {
    /// Open and validate `path`; `channel` must exist in the file.
    pub fn open(path: &Path, channel: ChannelSelect) -> Result<Self, AnalysisError> {
        let (mut file, len) = open(path)?;
        let info = probe_open(&mut file, len, path)?;
        if let ChannelSelect::Index(c) = channel {
            if c >= info.channels {
                return Err(AnalysisError::Channel {
                    path: path.to_path_buf(),
                    channel: c,
                    channels: info.channels,
                });
            }
        }
        let data_len = info.frames * info.block_align();
        file.seek(SeekFrom::Start(info.data_offset))
            .map_err(|source| AnalysisError::Read {
                path: path.to_path_buf(),
                source,
            })?;
        let reader = BufReader::with_capacity(1 << 16, file.take(data_len));
        let scale = match info.sample_kind {
            SampleKind::Int => 1.0 / (1u64 << (info.bits_per_sample - 1)) as f64,
            SampleKind::Float => 1.0,
        };
        Ok(WavSource {
            path: path.to_path_buf(),
            frame: vec![0.0; info.channels as usize],
            remaining: info.frames,
            info,
            channel,
            reader,
            scale,
            bytes: Vec::new(),
        })
    }

    /// The validated header of the file.
    pub fn info(&self) -> &AudioInfo {
        &self.info
    }

    /// Append up to `max_frames` mono samples to `out`; returns how many (0 at the end).
    /// Non-finite float samples are an error (their position is reported).
    pub fn read_block(
        &mut self,
        out: &mut Vec<f64>,
        max_frames: usize,
    ) -> Result<usize, AnalysisError> {
        let frames = (max_frames as u64).min(self.remaining) as usize;
        let channels = self.info.channels as usize;
        let start_frame = self.info.frames - self.remaining;
        let width = (self.info.bits_per_sample / 8) as usize;
        self.bytes.resize(frames * channels * width, 0);
        if let Err(e) = self.reader.read_exact(&mut self.bytes) {
            // The sizes were checked against the file when it was opened: the file shrank.
            return Err(AnalysisError::Decode {
                path: self.path.clone(),
                detail: format!("unexpected end of data ({e})"),
            });
        }
        let scale = self.scale;
        for (k, block) in self.bytes.chunks_exact(channels * width).enumerate() {
            for (slot, b) in self.frame.iter_mut().zip(block.chunks_exact(width)) {
                *slot = match (self.info.sample_kind, width) {
                    // 8-bit PCM is unsigned, offset 128.
                    (SampleKind::Int, 1) => (b[0] as i32 - 128) as f64 * scale,
                    (SampleKind::Int, 2) => i16::from_le_bytes([b[0], b[1]]) as f64 * scale,
                    // Sign-extended from the top byte.
                    (SampleKind::Int, 3) => {
                        (i32::from_le_bytes([0, b[0], b[1], b[2]]) >> 8) as f64 * scale
                    }
                    (SampleKind::Int, _) => {
                        i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64 * scale
                    }
                    (SampleKind::Float, _) => {
                        let v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                        if !v.is_finite() {
                            let index = start_frame + k as u64;
                            return Err(AnalysisError::NonFinite {
                                path: self.path.clone(),
                                frame: index,
                                time_s: index as f64 / self.info.sample_rate_hz as f64,
                            });
                        }
                        v as f64
                    }
                };
            }
            out.push(mix(&self.frame, self.channel));
        }
        debug_assert!(channels == self.frame.len());
        self.remaining -= frames as u64;
        Ok(frames)
    }
}

fn mix(frame: &[f64], channel: ChannelSelect) -> f64 {
    match channel {
        ChannelSelect::Index(c) => frame.get(c as usize).copied().unwrap_or(0.0),
        ChannelSelect::Mix => frame.iter().sum::<f64>() / frame.len().max(1) as f64,
    }
}
