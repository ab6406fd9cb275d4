//! Regression (session 22's input audit): a codebook whose valid entries all have the jaw
//! through the upper teeth (here the one entry of a 1-entry build) was refused by `invert`
//! with "the codebook has no valid entries", although `codebook info` lists them as valid.
//! Now the message says why they are no candidates and how to use them.

mod common;

#[test]
fn the_message_says_why_valid_entries_are_no_candidates() {
    let dir = std::env::temp_dir().join(format!("vtinv-regress-teeth-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cb = dir.join("one.vtcb");
    let s = |p: &std::path::Path| p.to_str().unwrap().to_string();
    let o = common::vtinv(&[
        "codebook",
        "build",
        "--entries",
        "1",
        "--seed",
        "1",
        "--out",
        &s(&cb),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let wav = concat!(env!("CARGO_MANIFEST_DIR"), "/corpora/arctic_a0007.wav");
    let o = common::vtinv(&["invert", wav, "--codebook", &s(&cb), "--no-labels"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("none of its 1 valid entries is a candidate")
            && stderr.contains("--allow-jaw-through-teeth"),
        "{stderr}"
    );
    // With the option the entry is used.
    let o = common::vtinv(&[
        "invert",
        wav,
        "--codebook",
        &s(&cb),
        "--no-labels",
        "--allow-jaw-through-teeth",
        "--dynamic-iterations",
        "0",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(&dir).ok();
}
