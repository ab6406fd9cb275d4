//! XRMB readers and writers: missing codes, malformed lines, CRLF, empty files, round trips.

use std::path::{Path, PathBuf};
use vtinv::eval::{
    parse_pal, parse_pha, parse_txy, read_pal, read_pha, read_txy, write_pal, write_pha, write_txy,
    EvalError, Pellet, Txy,
};

const LINE1: &str = "68660\t12000\t11000\t10000\t-5000\t-12000\t8000\t-28000\t16000\t-42000\t15000\t-53000\t5000\t-2000\t-1000\t-30000\t-3000";
const LINE2: &str = "75526\t1000000\t1000000\t10010\t-5010\t-12010\t8010\t-28010\t16010\t-42010\t15010\t-53010\t5010\t-2010\t-1010\t-30010\t-3010";
const ALL_MISSING: &str = "61794\t1000000\t1000000\t1000000\t1000000\t1000000\t1000000\t1000000\t1000000\t1000000\t1000000\t1000000\t1000000\t1000000\t1000000\t1000000\t1000000";

fn p() -> &'static Path {
    Path::new("tp001.txy")
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vtinv-xrmb-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn reads_values_in_cm_and_s_and_missing_as_none() {
    let t = parse_txy(&format!("{LINE1}\n{LINE2}\n"), p()).unwrap();
    assert_eq!(t.len(), 2);
    assert!((t.times_s[0] - 0.068660).abs() < 1e-12);
    assert_eq!(t.frames[0][Pellet::UL.index()], Some([1.2, 1.1]));
    assert_eq!(t.frames[0][Pellet::T4.index()], Some([-5.3, 0.5]));
    assert_eq!(t.frames[0][Pellet::MNM.index()], Some([-3.0, -0.3]));
    assert_eq!(
        t.frames[1][Pellet::UL.index()],
        None,
        "missing must be None, never 0"
    );
    assert_eq!(t.frames[1][Pellet::LL.index()], Some([1.001, -0.501]));
    assert!((t.missing_fraction() - 1.0 / 16.0).abs() < 1e-12);
    let tr = t.track(Pellet::UL);
    assert_eq!(tr.points, vec![Some([1.2, 1.1]), None]);
}

#[test]
fn leading_and_trailing_missing_frames() {
    let text = format!(
        "{ALL_MISSING}\n{LINE1}\n{LINE2}\n{}\n",
        ALL_MISSING.replace("61794", "82392")
    );
    let t = parse_txy(&text, p()).unwrap();
    assert_eq!(t.len(), 4);
    assert!(t.frames[0].iter().all(|x| x.is_none()));
    assert!(t.frames[3].iter().all(|x| x.is_none()));
    assert!(t.frames[1].iter().all(|x| x.is_some()));
}

#[test]
fn crlf_trailing_whitespace_and_trailing_blank_lines() {
    let text = format!("{LINE1} \t\r\n{LINE2}\r\n\r\n\n  \n");
    let t = parse_txy(&text, p()).unwrap();
    assert_eq!(t, parse_txy(&format!("{LINE1}\n{LINE2}"), p()).unwrap());
}

#[test]
fn wrong_column_count_is_rejected_with_line_number() {
    let short = LINE2.rsplit_once('\t').unwrap().0;
    let e = parse_txy(&format!("{LINE1}\n{short}\n"), p()).unwrap_err();
    assert!(
        matches!(
            e,
            EvalError::ColumnCount {
                line: 2,
                found: 16,
                expected: 17,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("tp001.txy:2"), "{e}");
    let long = format!("{LINE1}\t5");
    let e = parse_txy(&long, p()).unwrap_err();
    assert!(
        matches!(
            e,
            EvalError::ColumnCount {
                line: 1,
                found: 18,
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn non_numbers_are_rejected_with_line_and_column() {
    for bad in ["12.5", "abc", "1e5", "--3", "NaN", ""] {
        let line = LINE2.replacen("10010", bad, 1);
        let text = format!("{LINE1}\n{line}\n");
        let e = parse_txy(&text, p()).unwrap_err();
        if bad.is_empty() {
            // An empty field between two tabs just loses a column.
            assert!(matches!(e, EvalError::ColumnCount { line: 2, .. }), "{e}");
        } else {
            assert!(
                matches!(
                    e,
                    EvalError::NotANumber {
                        line: 2,
                        column: 4,
                        ..
                    }
                ),
                "{bad}: {e}"
            );
            assert!(e.to_string().contains(":2: column 4"), "{e}");
        }
    }
}

#[test]
fn empty_file_blank_inner_line_and_time_order() {
    for text in ["", "\n", " \r\n\r\n"] {
        let e = parse_txy(text, p()).unwrap_err();
        assert!(matches!(e, EvalError::Empty { .. }), "{e}");
        assert!(e.to_string().contains("empty file"));
    }
    let e = parse_txy(&format!("{LINE1}\n\n{LINE2}\n"), p()).unwrap_err();
    assert!(matches!(e, EvalError::BlankLine { line: 2, .. }), "{e}");
    let e = parse_txy(&format!("{LINE2}\n{LINE1}\n"), p()).unwrap_err();
    assert!(
        matches!(e, EvalError::TimeNotIncreasing { line: 2, .. }),
        "{e}"
    );
}

#[test]
fn pal_and_pha_readers() {
    let pal = parse_pal(
        "-5000 10000\r\n-10000  14000\n\t-20000 15000 \n\n",
        Path::new("PAL.DAT"),
    )
    .unwrap();
    assert_eq!(pal, vec![[-0.5, 1.0], [-1.0, 1.4], [-2.0, 1.5]]);
    let e = parse_pal("-5000 10000\n-10000 14000\n", Path::new("PAL.DAT")).unwrap_err();
    assert!(matches!(e, EvalError::PointCount { found: 2, .. }), "{e}");
    assert!(e.to_string().contains("at least 3"), "{e}");
    let e = parse_pal("-5000 10000\n-10000\n", Path::new("PAL.DAT")).unwrap_err();
    assert!(matches!(e, EvalError::OddValues { line: 2, .. }), "{e}");
    let e = parse_pal("-5000 10x00\n", Path::new("PAL.DAT")).unwrap_err();
    assert!(
        matches!(
            e,
            EvalError::NotANumber {
                line: 1,
                column: 2,
                ..
            }
        ),
        "{e}"
    );
    assert!(matches!(
        parse_pal("", Path::new("PAL.DAT")).unwrap_err(),
        EvalError::Empty { .. }
    ));
    let pha = parse_pha("-80000 -10000\n-82000 -40000\n", Path::new("PHA.DAT")).unwrap();
    assert_eq!(pha, [[-8.0, -1.0], [-8.2, -4.0]]);
    let e = parse_pha("-80000 -10000\n", Path::new("PHA.DAT")).unwrap_err();
    assert!(matches!(e, EvalError::PointCount { found: 1, .. }), "{e}");
}

#[test]
fn round_trip_write_read() {
    let dir = tmp_dir("roundtrip");
    let t = parse_txy(&format!("{ALL_MISSING}\n{LINE1}\n{LINE2}\n"), p()).unwrap();
    let path = dir.join("tp002.txy");
    write_txy(&path, &t).unwrap();
    assert_eq!(read_txy(&path).unwrap(), t);
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(text.lines().nth(1).unwrap(), LINE1);
    assert_eq!(text.lines().nth(2).unwrap(), LINE2);

    let pal = vec![[-0.5, 1.0], [-1.0, 1.4], [-2.0, 1.5], [-3.0, 1.2]];
    write_pal(&dir.join("PAL.DAT"), &pal).unwrap();
    assert_eq!(read_pal(&dir.join("PAL.DAT")).unwrap(), pal);
    let pha = [[-8.0, -1.0], [-8.2, -4.0]];
    write_pha(&dir.join("PHA.DAT"), &pha).unwrap();
    assert_eq!(read_pha(&dir.join("PHA.DAT")).unwrap(), pha);
    // The reserved missing code cannot be written as a coordinate.
    let mut bad = Txy::default();
    bad.times_s.push(0.0);
    let mut f = [None; 8];
    f[0] = Some([100.0, 0.0]);
    bad.frames.push(f);
    assert!(matches!(
        write_txy(&dir.join("bad.txy"), &bad).unwrap_err(),
        EvalError::OutOfRange { .. }
    ));
    assert!(!dir.join("bad.txy").exists());
    assert!(matches!(
        read_txy(&dir.join("none.txy")).unwrap_err(),
        EvalError::Io(_)
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Review finding (session 16): a value of 23 digits was reported as "not an integer".
#[test]
fn an_integer_beyond_64_bits_is_out_of_range_not_a_non_number() {
    let line = LINE1.replacen("12000", "99999999999999999999999", 1);
    let e = parse_txy(&format!("{line}\n"), p()).unwrap_err();
    assert!(
        matches!(
            e,
            EvalError::IntegerOutOfRange {
                line: 1,
                column: 2,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("out of range"), "{e}");
}
