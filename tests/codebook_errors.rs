//! Damaged or mismatched codebook files are refused with distinct, clear errors.

use std::path::{Path, PathBuf};
use vtinv::codebook::toy::ToyModel;
use vtinv::codebook::{
    build, merge, read, read_expecting, BuildOptions, CodebookError, ForwardModel, SamplingSpec,
    Shard,
};

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vtinv-cberr-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn small(dir: &Path, name: &str, shard: Option<(u32, u32)>, model: &ToyModel) -> PathBuf {
    let p = dir.join(name);
    let mut o = BuildOptions::new(5, 200);
    o.chunk_size = 16;
    o.shard = shard.map(|(i, n)| Shard::new(i, n).unwrap());
    build(model, &SamplingSpec::uniform(6), &o, &p).unwrap();
    p
}

#[test]
fn corrupted_byte_is_refused() {
    let dir = tmp_dir("corrupt");
    let p = small(&dir, "a.vcb", None, &ToyModel::new(6, 10));
    let mut b = std::fs::read(&p).unwrap();
    let n = b.len();
    b[n / 2] ^= 1; // in the records
    std::fs::write(&p, &b).unwrap();
    let e = read(&p).unwrap_err();
    assert!(
        matches!(e, CodebookError::Corrupt { part: "file", .. }),
        "{e}"
    );
    assert!(e.to_string().contains("corrupted codebook"), "{e}");
    // Corruption in the header is reported as header corruption, not as a wrong size.
    let mut b = std::fs::read(small(&dir, "b.vcb", None, &ToyModel::new(6, 10))).unwrap();
    b[40] ^= 0x80;
    std::fs::write(dir.join("b.vcb"), &b).unwrap();
    let e = read(&dir.join("b.vcb")).unwrap_err();
    assert!(
        matches!(e, CodebookError::Corrupt { part: "header", .. }),
        "{e}"
    );
}

#[test]
fn truncated_file_is_refused() {
    let dir = tmp_dir("trunc");
    let p = small(&dir, "a.vcb", None, &ToyModel::new(6, 10));
    let b = std::fs::read(&p).unwrap();
    for cut in [b.len() - 1, b.len() / 2, 30, 10, 3] {
        std::fs::write(&p, &b[..cut]).unwrap();
        let e = read(&p).unwrap_err();
        assert!(
            matches!(e, CodebookError::Truncated { .. }),
            "cut {cut}: {e}"
        );
        assert!(e.to_string().contains("truncated"), "{e}");
    }
    std::fs::write(&p, []).unwrap();
    assert!(matches!(
        read(&p).unwrap_err(),
        CodebookError::Truncated { .. }
    ));
    let mut longer = b.clone();
    longer.extend_from_slice(b"xx");
    std::fs::write(&p, &longer).unwrap();
    assert!(matches!(
        read(&p).unwrap_err(),
        CodebookError::TrailingBytes { extra: 2, .. }
    ));
}

#[test]
fn wrong_magic_is_refused() {
    let dir = tmp_dir("magic");
    let p = dir.join("x.vcb");
    std::fs::write(&p, b"RIFF\x24\0\0\0WAVEfmt this is not a codebook at all").unwrap();
    let e = read(&p).unwrap_err();
    assert!(matches!(e, CodebookError::BadMagic { .. }), "{e}");
    assert!(e.to_string().contains("not a vtinv codebook"));
}

#[test]
fn other_format_version_is_refused() {
    let dir = tmp_dir("version");
    let p = small(&dir, "a.vcb", None, &ToyModel::new(6, 10));
    let mut b = std::fs::read(&p).unwrap();
    b[8..12].copy_from_slice(&2u32.to_le_bytes());
    std::fs::write(&p, &b).unwrap();
    let e = read(&p).unwrap_err();
    assert!(
        matches!(
            e,
            CodebookError::UnsupportedVersion {
                found: 2,
                supported: 1,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("format version 2"));
}

#[test]
fn mismatched_fingerprint_is_refused() {
    let dir = tmp_dir("fingerprint");
    let model = ToyModel::new(6, 10);
    let p = small(&dir, "a.vcb", None, &model);
    assert!(read_expecting(&p, model.fingerprint()).is_ok());
    let mut other = ToyModel::new(6, 10);
    other.variant = 99;
    let e = read_expecting(&p, other.fingerprint()).unwrap_err();
    assert!(
        matches!(e, CodebookError::FingerprintMismatch { .. }),
        "{e}"
    );
    assert!(e.to_string().contains("rebuild"));
    // Merging parts from different models is refused too.
    let a = small(&dir, "p0.vcb", Some((0, 2)), &model);
    let b = small(&dir, "p1.vcb", Some((1, 2)), &other);
    let e = merge(&[a, b], &dir.join("m.vcb")).unwrap_err();
    assert!(
        matches!(
            e,
            CodebookError::MergeMismatch {
                field: "model/speaker fingerprint",
                ..
            }
        ),
        "{e}"
    );
    assert!(!dir.join("m.vcb").exists());
}

#[test]
fn missing_shard_is_refused() {
    let dir = tmp_dir("missing");
    let m = ToyModel::new(6, 10);
    let parts: Vec<_> = [0, 1, 3]
        .iter()
        .map(|&i| small(&dir, &format!("p{i}.vcb"), Some((i, 4)), &m))
        .collect();
    let e = merge(&parts, &dir.join("m.vcb")).unwrap_err();
    match &e {
        CodebookError::MissingShards { missing, count, .. } => {
            assert_eq!(missing, &vec![2]);
            assert_eq!(*count, 4);
        }
        _ => panic!("{e}"),
    }
    assert!(e.to_string().contains("missing shard(s) [2] of 4"), "{e}");
    assert!(e.to_string().contains("100..150"), "{e}");
    assert!(!dir.join("m.vcb").exists());
}

#[test]
fn duplicated_shard_is_refused() {
    let dir = tmp_dir("dup");
    let m = ToyModel::new(6, 10);
    let mut parts: Vec<_> = (0..3)
        .map(|i| small(&dir, &format!("p{i}.vcb"), Some((i, 3)), &m))
        .collect();
    let copy = dir.join("p1-copy.vcb");
    std::fs::copy(&parts[1], &copy).unwrap();
    parts.push(copy);
    let e = merge(&parts, &dir.join("m.vcb")).unwrap_err();
    match &e {
        CodebookError::DuplicateShards { duplicated, .. } => assert_eq!(duplicated, &vec![1]),
        _ => panic!("{e}"),
    }
    assert!(e.to_string().contains("duplicated shard(s) [1]"), "{e}");
    // Overlapping ranges from different shard counts are refused as well.
    let a = small(&dir, "h0.vcb", Some((0, 2)), &m);
    let b = small(&dir, "t1.vcb", Some((1, 4)), &m);
    let c = small(&dir, "h1.vcb", Some((1, 2)), &m);
    let e = merge(&[a, b, c], &dir.join("m.vcb")).unwrap_err();
    assert!(matches!(e, CodebookError::OverlappingShards { .. }), "{e}");
    // The message names the overlapping shard (not an empty list of duplicates).
    assert!(
        e.to_string().contains("overlapping shards") && e.to_string().contains("t1.vcb"),
        "{e}"
    );
    assert!(!e.to_string().contains("[]"), "{e}");
}

/// Review finding (session 14): a file whose checksum holds but whose values no build writes
/// (an activation of NaN, 1e30 or -5; a formant of NaN, infinity or 3e38 in a valid entry) was
/// accepted and used. Each is refused, naming the entry. So are (session 17) a closed section,
/// formants out of order and a bandwidth of zero in an entry flagged valid.
#[test]
fn impossible_values_under_a_valid_checksum_are_refused() {
    let dir = tmp_dir("values");
    let p = small(&dir, "a.vcb", None, &ToyModel::new(6, 10));
    let cb = read(&p).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    let words = cb.layout().record_words();
    let header_len = bytes.len() - 4 - cb.len() * 4 * words;
    let valid = (0..cb.len()).find(|&i| cb.flags(i).is_valid()).unwrap();
    let record = header_len + valid * 4 * words;
    let formant0 = record + 4 * (cb.layout().muscle_names.len() + cb.layout().n_sections + 1);
    let area0 = record + 4 * cb.layout().muscle_names.len();
    let bandwidth0 = formant0 + 4 * vtinv::codebook::N_FORMANTS;
    let f2 = cb.entry(valid).formants[1] as f32;
    let patched = |offset: usize, value: f32| -> PathBuf {
        let mut b = bytes.clone();
        b[offset..offset + 4].copy_from_slice(&value.to_le_bytes());
        let n = b.len() - 4;
        let crc = crc32fast::hash(&b[..n]);
        b[n..].copy_from_slice(&crc.to_le_bytes());
        let q = dir.join(format!("patched_{offset}_{}.vcb", value.to_bits()));
        std::fs::write(&q, &b).unwrap();
        q
    };
    for (offset, value, expect) in [
        (record, f32::NAN, "activation"),
        (record, 1e30, "activation"),
        (record, -5.0, "activation"),
        (formant0, f32::NAN, "formant"),
        (formant0, f32::INFINITY, "formant"),
        (formant0, 3e38, "formant"),
        // Session 17 (review of session 16): an area of zero in an entry flagged open, and
        // formants out of order, were accepted.
        (area0, 0.0, "area 0"),
        (area0, -0.0, "area -0"),
        (formant0, f2, "not ascending"),
        (bandwidth0, 0.0, "bandwidth 0"),
    ] {
        let e = read(&patched(offset, value)).unwrap_err();
        let text = e.to_string();
        assert!(matches!(e, CodebookError::Format(_)), "{value}: {text}");
        assert!(
            text.contains(expect) && text.contains(&format!("entry {valid}")),
            "{value}: {text}"
        );
    }
    // The unpatched bytes, re-summed, still read.
    read(&patched(record, cb.entry(valid).map[0])).unwrap();
}

/// Review finding (session 16): `invert --codebook` took one shard of a build as a whole
/// codebook without a word.
#[test]
fn a_shard_is_not_a_codebook_to_invert_with() {
    let dir = tmp_dir("shard-invert");
    let model = ToyModel::new(6, 10);
    let p = small(&dir, "part0.vcb", Some((0, 2)), &model);
    let e = read_expecting(&p, model.fingerprint()).unwrap_err();
    assert!(
        matches!(
            e,
            CodebookError::Shard {
                index: 0,
                count: 2,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("merge the shards first"), "{e}");
    assert!(read_expecting(&small(&dir, "all.vcb", None, &model), model.fingerprint()).is_ok());
    let _ = std::fs::remove_dir_all(&dir);
}
