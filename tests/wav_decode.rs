//! The WAV sample decoder of `vtinv::analysis::WavSource` against hound's reader (the slow
//! reference it replaced in session 7): every supported format, mono and stereo, each
//! channel and the mix, several block sizes. The samples must be bitwise the same.

use std::path::{Path, PathBuf};
use vtinv::analysis::{ChannelSelect, WavSource};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vtinv-wavdecode-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// Deterministic values in [-1, 1) covering the full range, including the extremes.
fn values(n: usize) -> Vec<f64> {
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    (0..n)
        .map(|i| match i {
            0 => -1.0,
            1 => 1.0 - 1e-9,
            2 => 0.0,
            _ => {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
            }
        })
        .collect()
}

/// Write `channels` x `frames` samples in the given format; returns hound's decoding of the
/// file as f64 per channel, normalised the way `WavSource` documents it.
fn write(path: &Path, bits: u16, float: bool, channels: u16, frames: usize) -> Vec<Vec<f64>> {
    let spec = hound::WavSpec {
        channels,
        sample_rate: 16000,
        bits_per_sample: bits,
        sample_format: if float {
            hound::SampleFormat::Float
        } else {
            hound::SampleFormat::Int
        },
    };
    let v = values(frames * channels as usize);
    let mut w = hound::WavWriter::create(path, spec).unwrap();
    let full = (1i64 << (bits - 1)) as f64;
    for x in &v {
        if float {
            w.write_sample(*x as f32).unwrap();
        } else {
            let q = (x * full).floor().clamp(-full, full - 1.0) as i32;
            match bits {
                8 => w.write_sample(q as i8).unwrap(),
                16 => w.write_sample(q as i16).unwrap(),
                _ => w.write_sample(q).unwrap(),
            }
        }
    }
    w.finalize().unwrap();
    let mut r = hound::WavReader::open(path).unwrap();
    let decoded: Vec<f64> = if float {
        r.samples::<f32>().map(|s| s.unwrap() as f64).collect()
    } else {
        r.samples::<i32>()
            .map(|s| s.unwrap() as f64 * (1.0 / full))
            .collect()
    };
    (0..channels as usize)
        .map(|c| {
            decoded
                .iter()
                .skip(c)
                .step_by(channels as usize)
                .copied()
                .collect()
        })
        .collect()
}

fn read_all(path: &Path, channel: ChannelSelect, block: usize) -> Vec<f64> {
    let mut src = WavSource::open(path, channel).unwrap();
    let mut out = Vec::new();
    while src.read_block(&mut out, block).unwrap() > 0 {}
    out
}

#[test]
fn decoded_samples_are_hounds_bitwise() {
    let frames = 3001;
    for (bits, float) in [
        (8, false),
        (16, false),
        (24, false),
        (32, false),
        (32, true),
    ] {
        for channels in [1u16, 2] {
            let path = tmp(&format!("b{bits}f{float}c{channels}.wav"));
            let reference = write(&path, bits, float, channels, frames);
            for block in [1, 7, 1000, 1 << 16] {
                for c in 0..channels {
                    let got = read_all(&path, ChannelSelect::Index(c), block);
                    assert_eq!(got.len(), frames);
                    for (i, (a, b)) in got.iter().zip(&reference[c as usize]).enumerate() {
                        assert_eq!(
                            a.to_bits(),
                            b.to_bits(),
                            "{bits}-bit float={float} ch {c}/{channels} sample {i}: {a} vs {b}"
                        );
                    }
                }
                let mix = read_all(&path, ChannelSelect::Mix, block);
                assert_eq!(mix.len(), reference[0].len(), "mix frames");
                for (i, m) in mix.iter().enumerate() {
                    let expect = reference.iter().map(|ch| ch[i]).sum::<f64>() / channels as f64;
                    assert_eq!(m.to_bits(), expect.to_bits(), "mix sample {i}");
                }
            }
        }
    }
}
