//! Structured mutation fuzzing of every file reader (stable Rust, proptest).
//!
//! Each property starts from a valid input (built here: a WAV, a toy codebook, `.txy`,
//! `PAL.DAT`/`PHA.DAT`, an `invert --out` JSON, a target sequence, an area CSV), mutates it
//! (truncation, byte flips, inserted tokens such as NaN, inf, huge numbers, CRLF, BOM) and
//! checks that the reader returns `Ok` or `Err` without panicking, and that what it accepts is
//! consistent (sizes, finiteness, ordering). Codebook mutations are also re-checksummed, so
//! that they reach the structural checks behind the CRCs.
//!
//! Runs are reproducible: a fixed RNG seed, no failure persistence. For a longer exploratory
//! run: `FUZZ_CASES=5000 FUZZ_SEED=7 cargo test --release --test parsers_fuzz`.
//! Inputs found by fuzzing that once crashed a reader are kept as named `regress_*` tests.

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use proptest::prelude::*;
use proptest::test_runner::{Config as ProptestConfig, RngAlgorithm, RngSeed};

use vtinv::acoustics::{self, AreaFunction, FormantSettings, TransferSettings};
use vtinv::analysis::{probe_wav, ChannelSelect, WavSource};
use vtinv::codebook::format::{decode_header, verify_file, PREFIX_BYTES};
use vtinv::codebook::toy::ToyModel;
use vtinv::codebook::{
    build, info, target_coverage, BuildOptions, Codebook, FormantIndex, FormantSpace, SamplingSpec,
};
use vtinv::control::TargetSequence;
use vtinv::eval::{
    evaluate, parse_pal, parse_pha, parse_txy, Estimate, EvalSettings, PalateInputs, TaskFiles,
};
use vtinv::model::Speaker;

// ---------------------------------------------------------------------------------------------
// Configuration and helpers

fn config(cases: u32) -> ProptestConfig {
    let env = |k: &str| std::env::var(k).ok().and_then(|s| s.parse::<u64>().ok());
    ProptestConfig {
        cases: env("FUZZ_CASES").map_or(cases, |c| c as u32),
        rng_algorithm: RngAlgorithm::ChaCha,
        rng_seed: RngSeed::Fixed(env("FUZZ_SEED").unwrap_or(0x7654_3210)),
        failure_persistence: None,
        max_shrink_iters: 2000,
        ..ProptestConfig::default()
    }
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vtinv-pfuzz-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Bytes of one mutation step; indices are taken modulo the current length.
#[derive(Debug, Clone)]
enum Mutation {
    Truncate(usize),
    Xor(usize, u8),
    Set(usize, u8),
    /// A little-endian `u32` at an index (a chunk size, a count, a length field).
    SetU32(usize, u32),
    Insert(usize, Vec<u8>),
    Remove(usize, usize),
}

fn special_u32() -> impl Strategy<Value = u32> {
    prop_oneof![
        Just(0u32),
        Just(1),
        Just(2),
        Just(0x7FFF_FFFF),
        Just(0x8000_0000),
        Just(u32::MAX),
        Just(u32::MAX - 1),
        0u32..4096,
        any::<u32>(),
    ]
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        any::<usize>().prop_map(Mutation::Truncate),
        (any::<usize>(), 1u8..=255).prop_map(|(i, x)| Mutation::Xor(i, x)),
        (any::<usize>(), any::<u8>()).prop_map(|(i, v)| Mutation::Set(i, v)),
        (any::<usize>(), special_u32()).prop_map(|(i, v)| Mutation::SetU32(i, v)),
        (
            any::<usize>(),
            proptest::collection::vec(any::<u8>(), 1..12)
        )
            .prop_map(|(i, v)| Mutation::Insert(i, v)),
        (any::<usize>(), 1usize..16).prop_map(|(i, n)| Mutation::Remove(i, n)),
    ]
}

fn mutate_bytes(mut b: Vec<u8>, muts: &[Mutation]) -> Vec<u8> {
    for m in muts {
        let len = b.len();
        match m {
            Mutation::Truncate(n) => b.truncate(n % (len + 1)),
            Mutation::Xor(i, x) if len > 0 => b[i % len] ^= x,
            Mutation::Set(i, v) if len > 0 => b[i % len] = *v,
            Mutation::SetU32(i, v) if len >= 4 => {
                let at = i % (len - 3);
                b[at..at + 4].copy_from_slice(&v.to_le_bytes());
            }
            Mutation::Insert(i, v) => {
                let at = i % (len + 1);
                b.splice(at..at, v.iter().copied());
            }
            Mutation::Remove(i, n) if len > 0 => {
                let at = i % len;
                b.drain(at..(at + n).min(len));
            }
            _ => {}
        }
    }
    b
}

/// Text tokens that parsers of numbers and lines trip over.
const NASTY_TOKENS: &[&str] = &[
    " ",
    "\t",
    "\r",
    "\n",
    "\r\n",
    "\n\n",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "infinity",
    "-",
    "+",
    "--1",
    "0x10",
    "1e3",
    "1.5",
    "1e308",
    "-1e308",
    "1e-320",
    "99999999999999999999",
    "-9223372036854775808",
    "9223372036854775807",
    "1000000",
    "-0",
    "0",
    "\u{feff}",
    "é",
    "\u{0}",
    "#",
    ",",
    ";",
    "\"",
    "[",
    "]",
    "{",
    "}",
    "=",
    "null",
];

#[derive(Debug, Clone)]
enum TextMutation {
    /// Cut at a char boundary.
    Truncate(usize),
    Insert(usize, &'static str),
    /// Replace the n-th whitespace-separated token.
    ReplaceToken(usize, &'static str),
    DeleteToken(usize),
    /// Duplicate or delete a line.
    DupLine(usize),
    DeleteLine(usize),
    Crlf,
}

fn text_mutation() -> impl Strategy<Value = TextMutation> {
    let tok = proptest::sample::select(NASTY_TOKENS);
    prop_oneof![
        any::<usize>().prop_map(TextMutation::Truncate),
        (any::<usize>(), tok.clone()).prop_map(|(i, t)| TextMutation::Insert(i, t)),
        (any::<usize>(), tok).prop_map(|(i, t)| TextMutation::ReplaceToken(i, t)),
        any::<usize>().prop_map(TextMutation::DeleteToken),
        any::<usize>().prop_map(TextMutation::DupLine),
        any::<usize>().prop_map(TextMutation::DeleteLine),
        Just(TextMutation::Crlf),
    ]
}

fn char_boundary(s: &str, i: usize) -> usize {
    let mut i = i % (s.len() + 1);
    while !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// Byte spans of the whitespace-separated tokens.
fn token_spans(s: &str) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut start = None;
    for (i, c) in s.char_indices() {
        match (c.is_whitespace(), start) {
            (false, None) => start = Some(i),
            (true, Some(a)) => {
                spans.push((a, i));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(a) = start {
        spans.push((a, s.len()));
    }
    spans
}

fn mutate_text(mut s: String, muts: &[TextMutation]) -> String {
    for m in muts {
        match m {
            TextMutation::Truncate(i) => {
                let at = char_boundary(&s, *i);
                s.truncate(at);
            }
            TextMutation::Insert(i, t) => {
                let at = char_boundary(&s, *i);
                s.insert_str(at, t);
            }
            TextMutation::ReplaceToken(i, _) | TextMutation::DeleteToken(i) => {
                let spans = token_spans(&s);
                if spans.is_empty() {
                    continue;
                }
                let (a, b) = spans[i % spans.len()];
                let with = if let TextMutation::ReplaceToken(_, t) = m {
                    t
                } else {
                    ""
                };
                s.replace_range(a..b, with);
            }
            TextMutation::DupLine(i) | TextMutation::DeleteLine(i) => {
                let mut lines: Vec<String> = s.split('\n').map(str::to_string).collect();
                let k = i % lines.len();
                if matches!(m, TextMutation::DupLine(_)) {
                    let l = lines[k].clone();
                    lines.insert(k, l);
                } else {
                    lines.remove(k);
                }
                s = lines.join("\n");
            }
            TextMutation::Crlf => s = s.replace('\n', "\r\n"),
        }
    }
    s
}

fn text_mutations() -> impl Strategy<Value = Vec<TextMutation>> {
    proptest::collection::vec(text_mutation(), 1..5)
}

fn byte_mutations() -> impl Strategy<Value = Vec<Mutation>> {
    proptest::collection::vec(mutation(), 1..5)
}

// ---------------------------------------------------------------------------------------------
// WAV

/// A WAV file with the given format, `frames` frames of a ramp, optional extra chunk before the
/// data and optional WAVE_FORMAT_EXTENSIBLE.
fn wav_file(
    tag: u16,
    channels: u16,
    rate: u32,
    bits: u16,
    frames: usize,
    extensible: bool,
    extra_chunk: bool,
) -> Vec<u8> {
    let bytes_per = (bits / 8) as usize;
    let mut data = Vec::new();
    for k in 0..frames * channels as usize {
        let x = ((k as f64) * 0.37).sin() * 0.5;
        match (tag, bits) {
            (3, 32) => data.extend_from_slice(&(x as f32).to_le_bytes()),
            (_, 8) => data.push((x * 127.0 + 128.0) as u8),
            _ => {
                let v = (x * ((1i64 << (bits - 1)) - 1) as f64) as i64;
                data.extend_from_slice(&v.to_le_bytes()[..bytes_per]);
            }
        }
    }
    let fmt = common::wav_fmt_chunk(tag, channels, rate, bits, extensible);
    let mut body = Vec::new();
    body.extend_from_slice(b"WAVEfmt ");
    body.extend_from_slice(&(fmt.len() as u32).to_le_bytes());
    body.extend_from_slice(&fmt);
    if extra_chunk {
        // An odd-sized chunk with its pad byte.
        body.extend_from_slice(b"LIST");
        body.extend_from_slice(&5u32.to_le_bytes());
        body.extend_from_slice(b"INFOx\0");
    }
    body.extend_from_slice(b"data");
    body.extend_from_slice(&(data.len() as u32).to_le_bytes());
    body.extend_from_slice(&data);
    let mut b = b"RIFF".to_vec();
    b.extend_from_slice(&(body.len() as u32).to_le_bytes());
    b.extend_from_slice(&body);
    b
}

fn wav_format() -> impl Strategy<Value = (u16, u16)> {
    prop_oneof![
        Just((1u16, 8u16)),
        Just((1, 16)),
        Just((1, 24)),
        Just((1, 32)),
        Just((3, 32)),
    ]
}

/// Probe and read a whole WAV; checks that an accepted header is consistent with the file and
/// that exactly the declared frames are read (or a decoding error is returned).
fn read_whole_wav(path: &Path) -> Result<(), String> {
    let file_len = std::fs::metadata(path).unwrap().len();
    let info = match probe_wav(path) {
        Ok(i) => i,
        Err(e) => {
            assert!(!e.to_string().is_empty());
            return Ok(());
        }
    };
    let align = info.channels as u64 * (info.bits_per_sample as u64 / 8);
    if align == 0 || info.data_offset + info.frames * align > file_len {
        return Err(format!(
            "accepted an inconsistent header: {info:?}, file {file_len} bytes"
        ));
    }
    for channel in [ChannelSelect::Mix, ChannelSelect::Index(info.channels - 1)] {
        let mut src = match WavSource::open(path, channel) {
            Ok(s) => s,
            Err(e) => return Err(format!("probe accepted but open failed: {e}")),
        };
        let mut out = Vec::new();
        let mut total = 0u64;
        loop {
            match src.read_block(&mut out, 257) {
                Ok(0) => break,
                Ok(n) => total += n as u64,
                Err(_) => return Ok(()), // e.g. NaN samples: an error, not a panic
            }
        }
        if total != info.frames || out.len() as u64 != total {
            return Err(format!("read {total} frames of {}", info.frames));
        }
        // Integer PCM is normalised to [-1, 1); float is taken as is but must be finite.
        let int = info.sample_kind == vtinv::analysis::SampleKind::Int;
        if let Some(x) = out
            .iter()
            .find(|x| !x.is_finite() || (int && x.abs() > 1.0))
        {
            return Err(format!("sample {x} not finite or out of [-1, 1]"));
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(config(300))]

    /// Mutated WAVs of every supported layout: probe, open and read all blocks.
    #[test]
    fn wav_mutations_never_panic(
        format in wav_format(),
        channels in 1u16..4,
        rate in prop_oneof![Just(8000u32), Just(16000), Just(44100), Just(192000)],
        frames in 0usize..64,
        extensible in any::<bool>(),
        extra in any::<bool>(),
        muts in byte_mutations(),
    ) {
        let (tag, bits) = format;
        let b = wav_file(tag, channels, rate, bits, frames, extensible, extra);
        let b = mutate_bytes(b, &muts);
        let p = tmp_dir("wav").join("m.wav");
        std::fs::write(&p, &b).unwrap();
        if let Err(m) = read_whole_wav(&p) {
            prop_assert!(false, "{}", m);
        }
    }

    /// Float samples replaced by NaN, inf, subnormal or huge values: an error naming the
    /// position, or samples in range, never a panic.
    #[test]
    fn wav_special_float_samples(
        frames in 1usize..40,
        channels in 1u16..3,
        at in any::<usize>(),
        v in prop_oneof![
            Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY),
            Just(f32::MAX), Just(f32::MIN_POSITIVE / 2.0), Just(-0.0f32), Just(2.0f32)
        ],
    ) {
        let mut b = wav_file(3, channels, 16000, 32, frames, false, false);
        let n = frames * channels as usize;
        let k = 44 + 4 * (at % n);
        b[k..k + 4].copy_from_slice(&v.to_le_bytes());
        let p = tmp_dir("wavf").join("f.wav");
        std::fs::write(&p, &b).unwrap();
        let mut src = WavSource::open(&p, ChannelSelect::Mix).unwrap();
        let mut out = Vec::new();
        let r = src.read_block(&mut out, usize::MAX);
        prop_assert_eq!(r.is_err(), !v.is_finite());
        prop_assert!(out.iter().all(|x| x.is_finite()));
    }
}

// ---------------------------------------------------------------------------------------------
// Codebook

/// A small toy codebook (3 muscles, 4 sections, 40 entries), built once.
fn toy_codebook() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| {
        let p = tmp_dir("cb-src").join("toy.vtcb");
        let mut o = BuildOptions::new(3, 40);
        o.chunk_size = 8;
        build(&ToyModel::new(3, 4), &SamplingSpec::uniform(3), &o, &p).unwrap();
        std::fs::read(&p).unwrap()
    })
}

/// Recompute the header CRC (where the possibly mutated body length puts it) and the file
/// CRC, so that a mutation reaches the checks behind the checksums.
fn fix_checksums(b: &mut [u8]) {
    if b.len() >= PREFIX_BYTES {
        let body = u32::from_le_bytes([b[12], b[13], b[14], b[15]]) as usize;
        let n = PREFIX_BYTES + body;
        if n + 4 <= b.len() {
            let crc = crc32fast::hash(&b[..n]);
            b[n..n + 4].copy_from_slice(&crc.to_le_bytes());
        }
    }
    if b.len() >= 4 {
        let n = b.len() - 4;
        let crc = crc32fast::hash(&b[..n]);
        b[n..].copy_from_slice(&crc.to_le_bytes());
    }
}

/// Decode in memory and from a file; both must agree, and an accepted codebook must be
/// consistent and usable by everything that reads entries.
fn check_codebook_bytes(b: &[u8], name: &str) -> Result<bool, String> {
    let p = tmp_dir("cb").join(name);
    std::fs::write(&p, b).unwrap();
    // The header decoder must also cope with any prefix of the file.
    for cut in [0, 1, 8, 15, 16, 17, 40, b.len() / 2] {
        let cut = cut.min(b.len());
        let _ = decode_header(&p, &b[..cut], b.len() as u64);
    }
    let mem = Codebook::decode(&p, b);
    let file = verify_file(&p);
    let from_disk = vtinv::codebook::read(&p);
    if mem.is_ok() != file.is_ok() || mem.is_ok() != from_disk.is_ok() {
        return Err(format!(
            "decode {:?} but verify_file {:?} / read {:?}",
            mem.as_ref().err().map(|e| e.to_string()),
            file.as_ref().err().map(|e| e.to_string()),
            from_disk.as_ref().err().map(|e| e.to_string())
        ));
    }
    let cb = match mem {
        Ok(cb) => cb,
        Err(e) => {
            assert!(!e.to_string().is_empty());
            return Ok(false);
        }
    };
    let h = &cb.header;
    if cb.len() as u64 != h.n_entries() {
        return Err(format!(
            "{} entries for a header of {}",
            cb.len(),
            h.n_entries()
        ));
    }
    let l = cb.layout();
    for e in cb.iter() {
        if e.map.len() != l.muscle_names.len()
            || e.areas.len() != l.n_sections
            || e.points_mm.len() != 2 * l.point_names.len()
            || e.formants.len() != 4
            || e.bandwidths.len() != 4
        {
            return Err(format!("entry {} does not fit the layout", e.index));
        }
        let _ = e.to_entry_data();
    }
    let _ = info(&p).map_err(|e| format!("decoded but info failed: {e}"))?;
    if let Ok(index) = FormantIndex::new(&cb, FormantSpace::default()) {
        for q in [
            [500.0, 1500.0, 2500.0],
            [f64::NAN, 1.0, 1.0],
            [1e9, 1e9, 1e9],
        ] {
            let _ = index.knn(q, 3);
        }
    }
    let _ = target_coverage(&cb, &[("a", 700.0, 1200.0), ("zero", 0.0, 0.0)]);
    Ok(true)
}

fn f32_special() -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(f32::NEG_INFINITY),
        Just(f32::MAX),
        Just(-f32::MAX),
        Just(0.0f32),
        Just(-1.0f32),
        Just(f32::MIN_POSITIVE / 4.0),
    ]
}

proptest! {
    #![proptest_config(config(300))]

    /// Any change to the bytes of a codebook is refused (the checksums see it), with no panic.
    #[test]
    fn codebook_raw_mutations_are_refused(muts in byte_mutations()) {
        let orig = toy_codebook();
        let b = mutate_bytes(orig.to_vec(), &muts);
        let accepted = check_codebook_bytes(&b, "raw.vtcb").map_err(TestCaseError::fail)?;
        prop_assert_eq!(accepted, b == orig, "a changed codebook was accepted");
    }

    /// Mutations with the checksums recomputed reach the structural checks: header fields,
    /// counts, name lengths and entry ranges out of range are refused; what is accepted is
    /// consistent.
    #[test]
    fn codebook_rechecksummed_mutations(
        muts in proptest::collection::vec(mutation(), 1..4),
        header_only in any::<bool>(),
    ) {
        let orig = toy_codebook();
        let mut b = orig.to_vec();
        if header_only {
            // Confine the mutations to the header so that most of them are structural.
            let (_, hl) = decode_header(Path::new("x"), &b, b.len() as u64).unwrap();
            let tail = b.split_off(hl);
            b = mutate_bytes(b, &muts);
            b.extend_from_slice(&tail);
        } else {
            b = mutate_bytes(b, &muts);
        }
        fix_checksums(&mut b);
        check_codebook_bytes(&b, "crc.vtcb").map_err(TestCaseError::fail)?;
    }

    /// NaN, inf and extreme values in entry records (checksums valid): refused as values no
    /// build writes (session 14; before, accepted and only required not to panic), or, where
    /// they are harmless (the formants of an invalid entry), read, described, indexed and
    /// searched without a panic. Every reader agrees on which.
    #[test]
    fn codebook_special_values_in_records(
        edits in proptest::collection::vec((any::<usize>(), f32_special()), 1..40),
    ) {
        let orig = toy_codebook();
        let (h, hl) = decode_header(Path::new("x"), orig, orig.len() as u64).unwrap();
        let rec = h.layout.record_bytes();
        let words = rec / 4 - 1; // not the flags word
        let mut b = orig.to_vec();
        for (i, v) in edits {
            let e = i % h.n_entries() as usize;
            let w = (i / 7) % words;
            let at = hl + e * rec + 4 * w;
            b[at..at + 4].copy_from_slice(&v.to_le_bytes());
        }
        fix_checksums(&mut b);
        let accepted = check_codebook_bytes(&b, "nan.vtcb").map_err(TestCaseError::fail)?;
        if !accepted {
            let e = vtinv::codebook::Codebook::decode(Path::new("nan.vtcb"), &b).unwrap_err();
            prop_assert!(
                e.to_string().contains("not a codebook this vtinv built"),
                "refused for another reason than its values: {e}"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// XRMB .txy, PAL.DAT, PHA.DAT

fn txy_value() -> impl Strategy<Value = i64> {
    prop_oneof![
        8 => -150_000i64..150_000,
        1 => Just(vtinv::eval::xrmb::MISSING),
    ]
}

/// Valid `.txy` text: 1 to 8 frames, increasing times, tabs or spaces.
fn txy_text() -> impl Strategy<Value = String> {
    (
        proptest::collection::vec(
            (1i64..20_000, proptest::collection::vec(txy_value(), 16)),
            1..8,
        ),
        any::<bool>(),
    )
        .prop_map(|(frames, tabs)| {
            let sep = if tabs { "\t" } else { "  " };
            let mut t = 0i64;
            let mut s = String::new();
            for (dt, vals) in frames {
                t += dt;
                s.push_str(&t.to_string());
                for v in vals {
                    s.push_str(sep);
                    s.push_str(&v.to_string());
                }
                s.push('\n');
            }
            s
        })
}

fn points_text(n: std::ops::Range<usize>) -> impl Strategy<Value = String> {
    proptest::collection::vec((-90_000i64..90_000, -90_000i64..90_000), n).prop_map(|pts| {
        pts.iter()
            .map(|(x, y)| format!("{x} {y}\n"))
            .collect::<String>()
    })
}

fn check_txy(text: &str) -> Result<(), TestCaseError> {
    let p = Path::new("fuzz.txy");
    match parse_txy(text, p) {
        Ok(t) => {
            prop_assert!(!t.is_empty());
            prop_assert_eq!(t.times_s.len(), t.frames.len());
            prop_assert!(t.times_s.iter().all(|x| x.is_finite()));
            prop_assert!(t.times_s.windows(2).all(|w| w[1] > w[0]));
            // Coordinates of 1 m or more are refused (regress_txy_coordinate_out_of_range).
            prop_assert!(t
                .frames
                .iter()
                .flatten()
                .flatten()
                .all(|q| q[0].abs() < 100.0 && q[1].abs() < 100.0));
            let lines = text.trim_end().split('\n').count();
            prop_assert_eq!(t.len(), lines);
        }
        Err(e) => prop_assert!(e.to_string().contains("fuzz.txy"), "{}", e),
    }
    Ok(())
}

proptest! {
    #![proptest_config(config(500))]

    #[test]
    fn txy_valid_text_is_read(text in txy_text()) {
        let t = parse_txy(&text, Path::new("v.txy")).unwrap();
        prop_assert_eq!(t.len(), text.lines().count());
    }

    #[test]
    fn txy_mutations_never_panic(text in txy_text(), muts in text_mutations()) {
        check_txy(&mutate_text(text, &muts))?;
    }

    #[test]
    fn txy_random_bytes_never_panic(b in proptest::collection::vec(any::<u8>(), 0..300)) {
        check_txy(&String::from_utf8_lossy(&b))?;
    }

    #[test]
    fn pal_pha_mutations_never_panic(
        pal in points_text(0..12),
        muts in text_mutations(),
    ) {
        let text = mutate_text(pal, &muts);
        if let Ok(pts) = parse_pal(&text, Path::new("PAL.DAT")) {
            prop_assert!(pts.len() >= 3);
            prop_assert!(pts.iter().all(|q| q[0].abs() < 100.0 && q[1].abs() < 100.0));
        }
        if let Ok(pts) = parse_pha(&text, Path::new("PHA.DAT")) {
            prop_assert!(pts.iter().all(|q| q[0].abs() < 100.0 && q[1].abs() < 100.0));
        }
    }
}

// ---------------------------------------------------------------------------------------------
// invert --out JSON (eval --estimate) and the evaluation run on what it accepts

fn estimate_json() -> impl Strategy<Value = String> {
    let pt = (-900.0f64..100.0, -300.0f64..300.0);
    proptest::collection::vec(
        (
            0.001f64..0.05,
            proptest::option::weighted(0.8, proptest::collection::vec(pt, 4)),
        ),
        1..8,
    )
    .prop_map(|frames| {
        let mut t = 0.0;
        let mut out = Vec::new();
        for (dt, pts) in frames {
            t += dt;
            let mut f = serde_json::json!({ "time_s": t, "voiced": true });
            if let Some(pts) = pts {
                let names = ["T1", "T2", "MNI", "UL"];
                let m: serde_json::Map<String, serde_json::Value> = names
                    .iter()
                    .zip(pts)
                    .map(|(n, (x, y))| (n.to_string(), serde_json::json!([x, y])))
                    .collect();
                f["points_mm"] = serde_json::Value::Object(m);
                // Static frames carry their shape uncertainty (some frames of a result do).
                if !((t * 1000.0) as usize).is_multiple_of(3) {
                    let u: serde_json::Map<String, serde_json::Value> = names
                        .iter()
                        .enumerate()
                        .map(|(k, n)| (n.to_string(), serde_json::json!(0.5 + k as f64 + t)))
                        .collect();
                    f["uncertainty"] = serde_json::json!({ "candidates": 5, "points_mm": u });
                }
            }
            out.push(f);
        }
        serde_json::to_string_pretty(&serde_json::json!({ "version": "x", "frames": out })).unwrap()
    })
}

/// A measured task overlapping the estimates above (0-0.4 s).
fn measured_txy() -> vtinv::eval::Txy {
    let mut s = String::new();
    for k in 0..40 {
        s.push_str(&format!("{}", k * 6866));
        for p in 0..8 {
            s.push_str(&format!(
                "\t{}\t{}",
                -10_000 * p - 3_000 * (k % 3),
                5_000 - 700 * p
            ));
        }
        s.push('\n');
    }
    parse_txy(&s, Path::new("m.txy")).unwrap()
}

/// The model's palate and posterior pharyngeal wall (cm).
type Outlines = (Vec<[f64; 2]>, Vec<[f64; 2]>);

fn model_palate() -> &'static Outlines {
    static P: OnceLock<Outlines> = OnceLock::new();
    P.get_or_init(|| {
        let fwd = vtinv::codebook::ModelForward::new(&Speaker::default_male()).unwrap();
        vtinv::eval::model_palate(&fwd.model)
    })
}

/// Evaluate an estimate against a measured task, with and without a palate alignment; the
/// report must serialise. Returns an error message instead of panicking when it does not.
fn check_evaluate(est: &Estimate, pal: Option<&[[f64; 2]]>, pha: Option<&[[f64; 2]; 2]>) {
    let measured = measured_txy();
    let files = TaskFiles {
        task: "fuzz".into(),
        txy: "m.txy".into(),
        ..Default::default()
    };
    let (mp, mph) = model_palate();
    let inputs = pal.map(|p| PalateInputs {
        model_palate: mp,
        model_pharynx: mph,
        recorded_palate: p,
        recorded_pharynx: pha,
    });
    if let Ok(ev) = evaluate(&files, est, &measured, inputs, &EvalSettings::default()) {
        serde_json::to_string(&ev).unwrap();
        // What the readers accept is bounded, so every score is a number.
        for p in &ev.scores.pellets {
            assert!(
                p.x.rmse_mm.is_finite() && p.y.rmse_mm.is_finite(),
                "non-finite score {p:?}"
            );
        }
        for u in ev.uncertainty.iter().flatten() {
            let s = &u.score;
            assert!(
                s.mean_uncertainty_mm.is_finite()
                    && s.mean_error_mm.is_finite()
                    && (0.0..=1.0).contains(&s.covered),
                "bad uncertainty score {u:?}"
            );
        }
    }
}

proptest! {
    #![proptest_config(config(300))]

    #[test]
    fn estimate_json_mutations_never_panic(json in estimate_json(), muts in text_mutations()) {
        let text = mutate_text(json, &muts);
        if let Ok(est) = Estimate::parse_json(&text, Path::new("r.json")) {
            prop_assert!(!est.tracks.is_empty());
            for t in &est.tracks {
                prop_assert!(t.times_s.windows(2).all(|w| w[1] > w[0]));
                prop_assert_eq!(t.times_s.len(), t.points.len());
            }
            for s in &est.spreads {
                prop_assert_eq!(s.times_s.len(), s.spread_cm.len());
                prop_assert!(s.spread_cm.iter().flatten().all(|v| v.is_finite() && *v >= 0.0));
            }
            check_evaluate(&est, None, None);
        }
    }

    /// Recorded palates of any shape (collinear, repeated, huge, few points) and pharynx points
    /// against a valid estimate: an alignment error or a report, never a panic.
    #[test]
    fn palate_alignment_never_panics(
        json in estimate_json(),
        pal in points_text(0..10),
        pha in points_text(0..3),
        muts in text_mutations(),
        with_pha in any::<bool>(),
    ) {
        let est = Estimate::parse_json(&json, Path::new("r.json")).ok();
        let pal = parse_pal(&mutate_text(pal, &muts), Path::new("PAL.DAT"));
        let pha = parse_pha(&pha, Path::new("PHA.DAT")).ok().filter(|_| with_pha);
        if let (Some(est), Ok(pal)) = (est, pal) {
            check_evaluate(&est, Some(&pal), pha.as_ref());
        }
    }
}

// ---------------------------------------------------------------------------------------------
// articulate target sequences (TOML), tube area functions (CSV)

fn sequence_toml() -> impl Strategy<Value = String> {
    let phone = proptest::sample::select(&["a", "i", "u", "e", "o", "b", "d", "g"][..]);
    (
        proptest::option::of(0.0f64..500.0),
        proptest::collection::vec(
            (
                1.0f64..300.0,
                proptest::option::of(phone),
                proptest::option::of((-60.0f64..10.0, -20.0f64..20.0)),
                proptest::option::of(0.0f64..1.0),
            ),
            1..5,
        ),
    )
        .prop_map(|(hold, targets)| {
            let mut s = String::new();
            if let Some(h) = hold {
                s.push_str(&format!("hold_ms = {h:.1}\n"));
            }
            let mut t = 0.0;
            for (dt, ph, xy, r) in targets {
                s.push_str(&format!("[[target]]\ntime_ms = {t:.1}\n"));
                t += dt;
                if let Some(p) = ph {
                    s.push_str(&format!("phone = \"{p}\"\n"));
                }
                if let Some((x, y)) = xy {
                    s.push_str(&format!("tongue_dorsum_mm = [{x:.2}, {y:.2}]\n"));
                }
                if let Some(r) = r {
                    s.push_str(&format!("lip_rounding = {r:.2}\n"));
                }
            }
            s
        })
}

fn area_csv() -> impl Strategy<Value = String> {
    proptest::collection::vec((0.1f64..2.0, 0.0f64..8.0), 1..20).prop_map(|rows| {
        let mut s = String::from("length_cm,area_cm2\n");
        for (l, a) in rows {
            s.push_str(&format!("{l:.3},{a:.3}\n"));
        }
        s
    })
}

proptest! {
    #![proptest_config(config(300))]

    #[test]
    fn target_sequence_mutations_never_panic(toml in sequence_toml(), muts in text_mutations()) {
        let speaker = Speaker::default_male();
        let text = mutate_text(toml, &muts);
        if let Ok(seq) = TargetSequence::from_toml(&text, &speaker) {
            prop_assert!(!seq.targets.is_empty());
            prop_assert!(seq.hold_s.is_finite() && seq.hold_s >= 0.0);
            prop_assert!(seq.targets.windows(2).all(|w| w[1].time_s > w[0].time_s));
            prop_assert!(seq.end_s().is_finite());
        }
    }

    #[test]
    fn area_csv_mutations_never_panic(csv in area_csv(), muts in text_mutations()) {
        let text = mutate_text(csv, &muts);
        if let Ok(af) = AreaFunction::from_csv_str(&text) {
            let _ = acoustics::formants(
                &af,
                &TransferSettings::default(),
                &FormantSettings::default(),
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Regressions: inputs that once crashed a reader or made a command misbehave.

/// `.txy` coordinates of 1 m or more (a corrupted value, not a pellet) were read as numbers and
/// reached the scores as 10^15 mm; the missing code itself is still read as missing.
#[test]
fn regress_txy_coordinate_out_of_range() {
    let line = |v: &str| {
        let mut l = vec!["0".to_string()];
        l.extend((0..16).map(|_| "-12000".to_string()));
        l[5] = v.to_string();
        l.join("\t")
    };
    let p = Path::new("t.txy");
    for bad in [
        "9223372036854775807",
        "-9223372036854775808",
        "1000001",
        "-1000000",
    ] {
        let e = parse_txy(&line(bad), p).unwrap_err().to_string();
        assert!(
            e.contains("t.txy:1: column 6") && e.contains("XRMB range"),
            "{e}"
        );
    }
    // Column 6 is T1's x.
    let t = parse_txy(&format!("{}\n", line("999999")), p).unwrap();
    assert_eq!(t.frames[0][2], Some([99.9999, -1.2]));
    // The missing code makes the pellet missing, not an error.
    let t = parse_txy(&line("1000000"), p).unwrap();
    assert_eq!(t.frames[0][2], None);
}

/// An area-function CSV with a 1e300 cm section (or a huge area) was accepted by `vtinv tube`;
/// now it is refused with the bound and a short number in the message.
#[test]
fn regress_area_csv_absurd_section() {
    for (csv, expect) in [
        ("length_cm,area_cm2\n1e300,2\n", "got 1e300"),
        ("length_cm,area_cm2\n0.5,1e9\n", "got 1e9"),
        ("length_cm,area_cm2\n150,2\n", "(0, 100] cm"),
    ] {
        let e = AreaFunction::from_csv_str(csv).unwrap_err().to_string();
        assert!(e.contains(expect) && e.contains("line 2"), "{e}");
    }
    assert!(AreaFunction::from_csv_str("length_cm,area_cm2\n100,1000\n").is_ok());
}

/// Settings errors print huge numbers short (`--max-formant 1e300` printed 301 digits).
#[test]
fn regress_settings_message_numbers_are_short() {
    let mut s = vtinv::analysis::AnalysisSettings::default();
    s.formant.max_formant_hz = 1e300;
    let e = s.analysis_rate_hz(16000).unwrap_err().to_string();
    assert!(e.contains("1e300 Hz") && e.len() < 200, "{e}");
}

/// The same for `PAL.DAT` / `PHA.DAT`, where even the missing code is no outline point.
#[test]
fn regress_pal_coordinate_out_of_range() {
    let p = Path::new("PAL.DAT");
    let e = parse_pal("0 0\n10000 0\n1000000 5\n", p)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("PAL.DAT:3: column 1") && e.contains("XRMB range"),
        "{e}"
    );
    assert!(parse_pal("0 0\n10000 0\n-9223372036854775808 5\n", p).is_err());
    assert!(parse_pha("0 0\n1 99999999999\n", p).is_err());
    assert_eq!(parse_pal("0 0\n10000 0\n999999 5\n", p).unwrap().len(), 3);
}

/// An `invert --out` result with absurd (finite) times or points was accepted and scored as
/// inf / NaN with exit code 0 (and a 300-digit duration warning).
#[test]
fn regress_estimate_json_absurd_values() {
    let p = Path::new("r.json");
    let json = |t1: &str, x: &str| {
        format!(
            r#"{{"frames":[{{"time_s":0.0,"points_mm":{{"T1":[1,2]}}}},{{"time_s":{t1},"points_mm":{{"T1":[{x},2]}}}}]}}"#
        )
    };
    for (t1, x) in [("1e308", "1"), ("0.1", "1e308"), ("0.1", "-1000")] {
        let e = Estimate::parse_json(&json(t1, x), p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("r.json"), "{e}");
    }
    let est = Estimate::parse_json(&json("0.1", "-999.5"), p).unwrap();
    assert_eq!(est.tracks[0].points[1], Some([-99.95, 0.2]));
}

#[cfg(unix)]
#[test]
fn regress_output_to_a_device_is_written_in_place() {
    // `--out /dev/stdout` (a symlink to a device): the atomic write renamed its temporary file
    // over the link (or, for /dev/full given directly as root, over the device node itself).
    let d = tmp_dir("dev");
    let link = d.join("to_null");
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink("/dev/null", &link).unwrap();
    vtinv::io::write_bytes_atomic(&link, b"discarded").unwrap();
    let m = std::fs::symlink_metadata(&link).unwrap();
    assert!(
        m.file_type().is_symlink(),
        "the link was replaced by a file"
    );
    assert!(
        std::fs::read_dir(&d).unwrap().count() == 1,
        "temporary file left"
    );
    // A link to a regular file: the file it points to is replaced, the link stays.
    let target = d.join("real.txt");
    let link2 = d.join("link.txt");
    let _ = std::fs::remove_file(&link2);
    std::os::unix::fs::symlink("real.txt", &link2).unwrap();
    vtinv::io::write_bytes_atomic(&link2, b"content").unwrap();
    assert!(std::fs::symlink_metadata(&link2)
        .unwrap()
        .file_type()
        .is_symlink());
    assert_eq!(std::fs::read(&target).unwrap(), b"content");
    // A directory is refused before anything is created.
    let e = vtinv::io::write_bytes_atomic(&d, b"x")
        .unwrap_err()
        .to_string();
    assert!(e.contains("is a directory"), "{e}");
}

#[test]
fn regress_output_path_check() {
    let d = tmp_dir("outpath");
    let file = d.join("f.txt");
    std::fs::write(&file, b"x").unwrap();
    assert!(vtinv::io::check_output_path(&d.join("new.json")).is_ok());
    assert!(vtinv::io::check_output_path(&file).is_ok());
    for (p, what) in [
        (d.clone(), "is a directory"),
        (d.join("no/x.json"), "does not exist"),
        (file.join("x.json"), "is not a directory"),
    ] {
        let e = vtinv::io::check_output_path(&p).unwrap_err().to_string();
        assert!(e.contains(what), "{e}");
    }
}

fn vtinv(args: &[&std::ffi::OsStr]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_vtinv"))
        .args(args)
        .output()
        .unwrap()
}

fn assert_failed_cleanly(out: &std::process::Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains(needle), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// `invert --svg MISSING_DIR/x.svg`: the bad path was found only after the whole inversion,
/// and the `--out` file written before it was left behind by the failed command.
#[test]
fn regress_bad_output_path_is_found_before_work() {
    let d = tmp_dir("cli-outpath");
    let wav = d.join("a.wav");
    std::fs::write(&wav, wav_file(1, 1, 16000, 16, 8000, false, false)).unwrap();
    let out = d.join("r.json");
    let _ = std::fs::remove_file(&out);
    // The codebook is not a codebook: had the work (which loads it first) started before the
    // output paths were checked, its error would come instead. (A time limit checked this
    // until session 7, but the inversion of 0.5 s takes well under it.)
    let bad_codebook = d.join("not-a-codebook.vtcb");
    std::fs::write(&bad_codebook, "hello").unwrap();
    let o = vtinv(&[
        "invert".as_ref(),
        wav.as_os_str(),
        "--quiet".as_ref(),
        "--codebook".as_ref(),
        bad_codebook.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--svg".as_ref(),
        d.join("missing/x.svg").as_os_str(),
    ]);
    assert_failed_cleanly(&o, "does not exist");
    assert!(!out.exists(), "--out left behind");
    // Two outputs on one path: one would overwrite the other.
    let o = vtinv(&[
        "formants".as_ref(),
        wav.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--svg".as_ref(),
        out.as_os_str(),
    ]);
    assert_failed_cleanly(&o, "given for two outputs");
    assert!(!out.exists());
}

/// `invert --out r.json --txy r.txy` on audio without analysis frames: --txy failed after
/// --out was written, leaving r.json from a command that exited with code 2.
#[test]
fn regress_failed_command_leaves_no_earlier_output() {
    let d = tmp_dir("cli-partial");
    let wav = d.join("empty.wav");
    std::fs::write(&wav, wav_file(1, 1, 16000, 16, 0, false, false)).unwrap();
    let out = d.join("r.json");
    let _ = std::fs::remove_file(&out);
    for (flag, name, needle) in [
        // Refused before any work since a recording without samples is an error.
        ("--txy", "r.txy", "no samples"),
        ("--wav", "r.wav", "no samples"),
    ] {
        let o = vtinv(&[
            "invert".as_ref(),
            wav.as_os_str(),
            "--quiet".as_ref(),
            "--out".as_ref(),
            out.as_os_str(),
            "--svg".as_ref(),
            d.join("r.svg").as_os_str(),
            flag.as_ref(),
            d.join(name).as_os_str(),
        ]);
        assert_failed_cleanly(&o, needle);
        let left: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .filter(|n| n != "empty.wav")
            .collect();
        assert!(left.is_empty(), "left behind: {left:?}");
    }
}

// ---------------------------------------------------------------------------------------------
// --speaker JSON

/// Replace the `k`-th number of a JSON value (depth first) by `v`; returns the numbers seen.
fn replace_number(v: &mut serde_json::Value, k: &mut usize, with: &serde_json::Value) {
    match v {
        serde_json::Value::Number(_) => {
            if *k == 0 {
                *v = with.clone();
            }
            *k = k.wrapping_sub(1);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(|x| replace_number(x, k, with)),
        serde_json::Value::Object(o) => o.values_mut().for_each(|x| replace_number(x, k, with)),
        _ => {}
    }
}

proptest! {
    #![proptest_config(config(60))]

    /// A speaker file with numbers replaced by zeros, negatives, huge or tiny values: refused
    /// with a message or built into a model, never a panic.
    #[test]
    fn speaker_json_mutations_never_panic(
        edits in proptest::collection::vec(
            (0usize..465, proptest::sample::select(&[0.0, -1.0, 1e300, -1e300, 1e-300, 1e6, 0.5][..])),
            1..4,
        ),
    ) {
        let mut v: serde_json::Value =
            serde_json::from_str(vtinv::model::speaker::DEFAULT_SPEAKER_JSON).unwrap();
        for (k, x) in edits {
            let mut k = k;
            replace_number(&mut v, &mut k, &serde_json::json!(x));
        }
        if let Ok(sp) = Speaker::from_json(&v.to_string()) {
            let _ = vtinv::model::Model::new(&sp);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Phone labels (Festival .lab)

fn lab_text() -> impl Strategy<Value = String> {
    let phone = proptest::sample::select(&["pau", "aa", "IY1", "n", "ssil", "ax0"][..]);
    (
        any::<bool>(),
        proptest::collection::vec((0.001f64..0.3, phone), 1..10),
    )
        .prop_map(|(header, segs)| {
            let mut t = if header {
                "separator ;\nnfields 1\n#\n".to_string()
            } else {
                String::new()
            };
            let mut end = 0.0;
            for (d, p) in segs {
                end += d;
                t.push_str(&format!("{end:.4} 125 {p}\n"));
            }
            t
        })
}

/// What a label parse accepted is contiguous, in time order, finite, from 0 s.
fn check_labels(text: &str) -> Result<(), TestCaseError> {
    use vtinv::analysis::PhoneLabels;
    if let Ok(l) = PhoneLabels::parse(text, Path::new("f.lab")) {
        prop_assert!(!l.segments.is_empty());
        prop_assert_eq!(l.segments[0].start_s, 0.0);
        for w in l.segments.windows(2) {
            prop_assert_eq!(w[0].end_s, w[1].start_s);
        }
        for s in &l.segments {
            prop_assert!(s.end_s.is_finite() && s.start_s <= s.end_s && !s.phone.is_empty());
        }
        // A time inside the labels finds a segment that holds it.
        if l.end_s() > 0.0 {
            let t = 0.5 * l.end_s();
            let s = l.segment_at(t);
            prop_assert!(s.is_some_and(|s| s.start_s <= t && t < s.end_s));
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(config(500))]

    #[test]
    fn labels_valid_text_is_read(text in lab_text()) {
        use vtinv::analysis::PhoneLabels;
        let l = PhoneLabels::parse(&text, Path::new("v.lab")).unwrap();
        let segments = text.lines().filter(|l| l.split_whitespace().count() == 3).count();
        prop_assert_eq!(l.segments.len(), segments);
        check_labels(&text)?;
    }

    #[test]
    fn labels_mutations_never_panic(text in lab_text(), muts in text_mutations()) {
        check_labels(&mutate_text(text, &muts))?;
    }

    #[test]
    fn labels_random_bytes_never_panic(b in proptest::collection::vec(any::<u8>(), 0..300)) {
        check_labels(&String::from_utf8_lossy(&b))?;
    }
}

// ---------------------------------------------------------------------------------------------
// Praat TextGrids (phone labels)

/// A TextGrid of one interval tier (long or short text format) and the labelled intervals it
/// holds, `(start, end, text)` (empty texts are unlabelled).
fn textgrid_text() -> impl Strategy<Value = (String, Vec<(f64, f64, String)>)> {
    let text = proptest::sample::select(
        &[
            "",
            "aa",
            "IY1",
            "n",
            "say \"a\"",
            "ɑː",
            " ",
            "a!b [1] = c",
            "two\nlines",
        ][..],
    );
    (
        any::<bool>(),
        proptest::collection::vec((0.001f64..0.3, text), 1..10),
        (any::<bool>(), any::<bool>(), any::<bool>()),
    )
        .prop_map(|(long, items, (crlf, exponents, point_tier))| {
            let mut intervals = Vec::new();
            let mut start = 0.0f64;
            for (d, t) in items {
                let end = start + d;
                intervals.push((start, end, t.to_string()));
                start = end;
            }
            let q = |s: &str| s.replace('"', "\"\"");
            let mut out =
                String::from("File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n\n");
            if long {
                out += &format!(
                    "xmin = 0\nxmax = {start}\ntiers? <exists>\nsize = 1\nitem []:\n    item [1]:\n\
                     class = \"IntervalTier\"\nname = \"phones\"\nxmin = 0\nxmax = {start}\n\
                     intervals: size = {}\n",
                    intervals.len()
                );
                for (j, (a, b, t)) in intervals.iter().enumerate() {
                    out += &format!(
                        "intervals [{}]:\nxmin = {a}\nxmax = {b}\ntext = \"{}\"\n",
                        j + 1,
                        q(t)
                    );
                }
            } else {
                out += &format!(
                    "0\n{start}\n<exists>\n1\n\"IntervalTier\"\n\"phones\"\n0\n{start}\n{}\n",
                    intervals.len()
                );
                for (a, b, t) in &intervals {
                    out += &format!("{a}\n{b}\n\"{}\"\n", q(t));
                }
            }
            if point_tier {
                // A point tier after the phones (the tier count raised to 2), with a comment.
                out = out.replacen("size = 1\n", "size = 2\n", 1).replacen("<exists>\n1\n", "<exists>\n2\n", 1);
                out += &format!("\"TextTier\"\n\"events\" ! a comment \"x\" 0.5\n0\n{start}\n1\n0.05\n\"burst\"\n");
            }
            if exponents {
                // Times as Praat may write them: 1.5e-2 rather than 0.015.
                let mut e = String::new();
                for tok in out.split_inclusive(['\n', ' ']) {
                    let body = tok.trim_end_matches(['\n', ' ']);
                    match body.parse::<f64>() {
                        Ok(v) if body.contains('.') => {
                            e += &format!("{v:e}");
                            e += &tok[body.len()..];
                        }
                        _ => e += tok,
                    }
                }
                out = e;
            }
            if crlf {
                out = out.replace('\n', "\r\n");
            }
            let labelled = intervals
                .into_iter()
                .filter(|(_, _, t)| !t.trim().is_empty())
                .map(|(a, b, t)| (a, b, t.trim().to_string()))
                .collect();
            (out, labelled)
        })
}

/// What a TextGrid label read accepted: segments in time order, not overlapping, finite,
/// non-negative, labelled; a time inside a segment finds it.
fn check_textgrid(bytes: &[u8]) -> Result<(), TestCaseError> {
    use vtinv::analysis::labels::LabelError;
    use vtinv::analysis::textgrid::TextGrid;
    use vtinv::analysis::PhoneLabels;
    let path = Path::new("f.TextGrid");
    // The label reader's dispatch (Festival or TextGrid by content) never panics either.
    let _ = PhoneLabels::from_bytes(bytes.to_vec(), None, path);
    match TextGrid::parse_bytes(bytes, path) {
        Ok(grid) => match PhoneLabels::from_textgrid(&grid, None, path) {
            Ok(l) => {
                prop_assert!(!l.segments.is_empty());
                for w in l.segments.windows(2) {
                    prop_assert!(w[1].start_s >= w[0].end_s - 1e-9 * w[0].end_s.abs().max(1.0));
                }
                for s in &l.segments {
                    prop_assert!(s.start_s >= 0.0 && s.end_s.is_finite() && s.start_s <= s.end_s);
                    prop_assert!(!s.phone.trim().is_empty());
                    if s.end_s > s.start_s {
                        let t = 0.5 * (s.start_s + s.end_s);
                        prop_assert!(l
                            .segment_at(t)
                            .is_some_and(|f| f.start_s <= t && t < f.end_s));
                    }
                }
            }
            Err(LabelError::Tier { .. }) => {}
            Err(e) => prop_assert!(false, "a tier choice gave {e}"),
        },
        Err(LabelError::Line { line, .. }) => {
            let lines = String::from_utf8_lossy(bytes).lines().count().max(1);
            // UTF-16 text has about half as many bytes per line; the line is never past the end.
            prop_assert!(line >= 1 && line <= lines + 1, "line {line} of {lines}");
        }
        Err(e) => prop_assert!(false, "unexpected error kind {e}"),
    }
    Ok(())
}

proptest! {
    #![proptest_config(config(500))]

    #[test]
    fn textgrid_valid_text_is_read((text, labelled) in textgrid_text()) {
        use vtinv::analysis::textgrid::TextGrid;
        use vtinv::analysis::PhoneLabels;
        let path = Path::new("v.TextGrid");
        let grid = TextGrid::parse(&text, path).unwrap();
        match PhoneLabels::from_textgrid(&grid, None, path) {
            Ok(l) => {
                let got: Vec<(f64, f64, String)> =
                    l.segments.iter().map(|s| (s.start_s, s.end_s, s.phone.clone())).collect();
                prop_assert_eq!(got, labelled);
            }
            Err(_) => prop_assert!(labelled.is_empty()),
        }
        check_textgrid(text.as_bytes())?;
    }

    #[test]
    fn textgrid_mutations_never_panic((text, _l) in textgrid_text(), muts in text_mutations()) {
        check_textgrid(mutate_text(text, &muts).as_bytes())?;
    }

    #[test]
    fn textgrid_random_bytes_never_panic(b in proptest::collection::vec(any::<u8>(), 0..300)) {
        check_textgrid(&b)?;
        let mut framed = b"File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n".to_vec();
        framed.extend_from_slice(&b);
        check_textgrid(&framed)?;
    }
}
