//! Regression (session 22's input audit) of codebook files:
//! * a muscle name holding terminal control codes (`"\x1b[31mRED\x07"`, checksums intact)
//!   was printed raw by `codebook info`: such names are now refused when a header is read,
//!   and a layout with one is refused by the build;
//! * `codebook build --out /dev/full` failed at the end and left `/dev/full.partial` (its
//!   resume journal), and `/dev/null` or `-` put the journal into `/dev` or the working
//!   folder while running: a build's output must now be a file, checked before any work.

mod common;

use vtinv::codebook::format::decode_header;

#[test]
fn control_characters_in_names_are_refused() {
    let cb = common::shipped_codebook();
    let mut header = cb.header.clone();
    let clean = header.encode();
    let path = std::path::Path::new("patched.vtcb");
    assert!(decode_header(path, &clean, clean.len() as u64 + 1000).is_ok());
    header.layout.muscle_names[0] = "\u{1b}[31mRED\u{7}".into();
    let bytes = header.encode();
    let e = decode_header(path, &bytes, bytes.len() as u64 + 1000).unwrap_err();
    assert!(e.to_string().contains("control characters"), "{e}");
    let e = vtinv::codebook::format::validate_layout(&header.layout).unwrap_err();
    assert!(e.to_string().contains("control characters"), "{e}");
}

#[test]
fn a_build_to_a_device_or_stream_is_refused_before_any_work() {
    for out in ["/dev/null", "/dev/full", "-", "/dev/stdout"] {
        let o = common::vtinv(&["codebook", "build", "--entries", "2", "--out", out]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{out}: {stderr}");
        assert!(stderr.contains("not a device or stream"), "{out}: {stderr}");
    }
    assert!(!std::path::Path::new("/dev/full.partial").exists());
    assert!(!std::path::Path::new("/dev/null.partial").exists());
}
