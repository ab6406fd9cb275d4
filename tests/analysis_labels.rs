//! Phone labels (Festival .lab): what is read, what is refused and with which line number.

use std::path::Path;

use vtinv::analysis::labels::{is_vowel, normalise_phone, LabelError, PhoneLabels};

fn parse(text: &str) -> Result<PhoneLabels, LabelError> {
    PhoneLabels::parse(text, Path::new("t.lab"))
}

/// The line number of a refusal (panics on any other outcome).
fn refused_at(text: &str) -> (usize, String) {
    match parse(text) {
        Err(LabelError::Line { line, message, .. }) => (line, message),
        other => panic!("{text:?} gave {other:?}, expected a refused line"),
    }
}

#[test]
fn arctic_style_file_with_header() {
    let l = parse("separator ;\nnfields 1\n#\n0.110 125 pau\n0.230 125 ax\n0.300 125 n\n").unwrap();
    let phones: Vec<&str> = l.segments.iter().map(|s| s.phone.as_str()).collect();
    assert_eq!(phones, ["pau", "ax", "n"]);
    // Contiguous from 0 s.
    assert_eq!(l.segments[0].start_s, 0.0);
    assert_eq!(l.segments[1].start_s, 0.110);
    assert_eq!(l.segments[2].start_s, 0.230);
    assert_eq!(l.end_s(), 0.300);
    assert_eq!(l.segment_at(0.05).unwrap().phone, "pau");
    assert_eq!(l.segment_at(0.110).unwrap().phone, "ax");
    assert_eq!(l.segment_at(0.2999).unwrap().phone, "n");
    assert!(l.segment_at(0.300).is_none());
    assert!(l.segment_at(-0.01).is_none());
}

#[test]
fn crlf_blank_lines_two_fields_and_comments_after_semicolons() {
    let l = parse("\u{feff}0.1 125 pau \r\n\r\n0.25 iy ; score 3\r\n0.4\t125\tuw1\r\n").unwrap();
    let phones: Vec<&str> = l.segments.iter().map(|s| s.phone.as_str()).collect();
    assert_eq!(phones, ["pau", "iy", "uw1"]);
    assert_eq!(l.end_s(), 0.4);
}

#[test]
fn no_header_and_no_hash_line() {
    let l = parse("0.5 125 aa\n1.0 125 pau\n").unwrap();
    assert_eq!(l.segments.len(), 2);
}

#[test]
fn malformed_lines_are_refused_with_their_numbers() {
    let (line, m) = refused_at("#\n0.1 125 pau\nabc 125 aa\n");
    assert_eq!(line, 3);
    assert!(m.contains("not a number"), "{m}");
    let (line, m) = refused_at("0.1 125 pau\n0.3 125 aa\n0.2 125 iy\n");
    assert_eq!(line, 3);
    assert!(m.contains("time order"), "{m}");
    let (line, m) = refused_at("0.1 125 pau\n0.2 125 a b\n");
    assert_eq!(line, 2);
    assert!(m.contains("4 fields"), "{m}");
    let (line, _) = refused_at("0.1\n");
    assert_eq!(line, 1);
    let (line, m) = refused_at("0.1 red pau\n");
    assert_eq!(line, 1);
    assert!(m.contains("colour"), "{m}");
    for bad in ["NaN 125 aa\n", "inf 125 aa\n", "-0.5 125 aa\n"] {
        let (line, m) = refused_at(bad);
        assert_eq!(line, 1, "{bad:?}");
        assert!(m.contains("not a time"), "{bad:?}: {m}");
    }
}

/// HTK (100 ns units) and Audacity (seconds) write `START END LABEL`: three fields too, but
/// read as Festival's they would shift every phone by one segment. Refused.
#[test]
fn start_end_label_files_are_refused() {
    for text in [
        "0 1100000 pau\n1100000 2300000 ax\n2300000 3000000 n\n",
        "0.0\t0.11\tpau\n0.11\t0.23\tax\n",
        "0 0.5 aa\n",
    ] {
        assert!(
            matches!(parse(text), Err(LabelError::StartEndLayout(_))),
            "{text:?}: {:?}",
            parse(text)
        );
    }
    // Festival's colour is constant; a file of one segment ending after 0 s is Festival's.
    assert!(parse("0.11 125 pau\n0.23 125 ax\n").is_ok());
    assert!(parse("0.5 125 aa\n").is_ok());
    assert!(parse("0.5 aa\n").is_ok());
}

#[test]
fn an_empty_file_or_a_header_alone_has_no_segments() {
    for text in ["", "\n\n", "separator ;\nnfields 1\n#\n"] {
        assert!(
            matches!(parse(text), Err(LabelError::NoSegments(_))),
            "{text:?}"
        );
    }
}

#[test]
fn files_that_are_not_text_are_refused() {
    let dir = std::env::temp_dir().join(format!("vtinv-labels-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("binary.lab");
    std::fs::write(&p, b"0.1 125 pau\n\xff\xfe\x00\x01").unwrap();
    match PhoneLabels::read(&p) {
        Err(LabelError::Line { line, message, .. }) => {
            assert_eq!(line, 2);
            assert!(message.contains("UTF-8"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        PhoneLabels::read(&dir.join("missing.lab")),
        Err(LabelError::Read { .. })
    ));
}

#[test]
fn vowels_are_the_arpabet_ones_in_any_case_and_stress() {
    for v in ["aa", "AE", "iy1", "UW0", "er", "ax", "ey2"] {
        assert!(is_vowel(v), "{v}");
    }
    for c in ["n", "l", "w", "y", "pau", "ssil", "T", "zh", "hh", "r", ""] {
        assert!(!is_vowel(c), "{c}");
    }
    assert_eq!(normalise_phone("IY1"), "iy");
}

/// The labels shipped with the real recording are a valid file that covers it.
#[test]
fn the_shipped_labels_cover_the_shipped_recording() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let l = PhoneLabels::read(&root.join("corpora/arctic_a0007.lab")).unwrap();
    let info = vtinv::analysis::probe_wav(&root.join("corpora/arctic_a0007.wav")).unwrap();
    assert!((l.end_s() - info.duration_s()).abs() < 0.01);
    let vowel_s: f64 = l
        .segments
        .iter()
        .filter(|s| is_vowel(&s.phone))
        .map(|s| s.end_s - s.start_s)
        .sum();
    // "And you always want to see it in the superlative degree": about 1.3 s of vowels.
    assert!((1.0..2.0).contains(&vowel_s), "{vowel_s} s of vowels");
}
