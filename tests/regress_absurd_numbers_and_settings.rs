//! Regression (session 22's input audit): absurd numbers in inputs and options.
//! * `invert --path-effort 1e308` overflowed the path cost to infinity and acted as no prior
//!   at all (exit 0): weights are now bounded (`vtinv::inverse::MAX_WEIGHT`);
//! * `tube --max-freq 1e-300` was accepted and printed "no formants below 0.000...1 Hz" (300
//!   digits): the ceiling is now at least 100 Hz;
//! * a vowel table row with F1 = 1e300 was accepted by `codebook info --targets` and printed
//!   in 300 digits, and one of F1 = -500 was called malformed ("expected
//!   source,vowel,f1_hz,f2_hz"): both are now out of range, with the values;
//! * labels ending at 1e300 s were reported with a 309-digit time;
//! * a UTF-8 byte-order mark before a tube CSV's first row made that row "malformed".

mod common;

fn stderr_of(args: &[&str], code: i32) -> String {
    let o = common::vtinv(args);
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(code), "{args:?}: {stderr}");
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    assert!(stderr.len() < 600, "{args:?}: {stderr}");
    stderr
}

#[test]
fn absurd_numbers_are_refused_and_printed_short() {
    let dir = std::env::temp_dir().join(format!("vtinv-regress-absurd-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = |name: &str, text: &str| {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        path.to_str().unwrap().to_string()
    };
    let wav = concat!(env!("CARGO_MANIFEST_DIR"), "/corpora/arctic_a0007.wav");
    let cb = concat!(env!("CARGO_MANIFEST_DIR"), "/codebooks/default.vtcb");

    let e = stderr_of(&["invert", wav, "--path-effort", "1e308"], 2);
    assert!(
        e.contains("path effort weight 1e308 must be in [0, 1e6]"),
        "{e}"
    );

    let tube = p("tube.csv", "length_cm,area_cm2\n17,3\n");
    let e = stderr_of(&["tube", &tube, "--max-freq", "1e-300"], 2);
    assert!(
        e.contains("--max-freq must be in [100, 100000] Hz, got 1e-300"),
        "{e}"
    );

    for (row, shown) in [
        ("x,a,1e300,1000", "F1 1e300 Hz"),
        ("x,a,-500,1000", "F1 -500 Hz"),
    ] {
        let t = p("targets.csv", &format!("source,vowel,f1_hz,f2_hz\n{row}\n"));
        let e = stderr_of(&["codebook", "info", cb, "--targets", &t], 2);
        assert!(
            e.contains(shown) && e.contains("must each be in [50, 10000] Hz"),
            "{e}"
        );
    }

    let lab = p("huge.lab", "separator ;\nnfields 1\n#\n1e300 125 aa\n");
    let e = stderr_of(
        &["formants", wav, "--labels", &lab, "--segments", "/dev/null"],
        2,
    );
    assert!(e.contains("end at 1e300 s"), "{e}");

    // With a byte-order mark the CSV reads as without.
    let bom = p("bom.csv", "\u{feff}0.5,0.5\n16.5,3\n");
    let o = common::vtinv(&["tube", &bom]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(&dir).ok();
}
