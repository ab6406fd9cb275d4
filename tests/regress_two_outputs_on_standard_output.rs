//! Regression (session 22's input audit): two outputs that both mean standard output, spelt
//! differently (`-` and `/dev/stdout`), or an `--svg -` beside `formants`' CSV, which goes to
//! standard output without `--out`, were both written there (exit 0, the two mixed). Now
//! refused before any work, as `--out - --svg -` always was.

mod common;

fn refused(args: &[&str]) {
    let o = common::vtinv(args);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
    assert!(
        stderr.contains("both write to standard output") && !stderr.contains("panicked"),
        "{args:?}: {stderr}"
    );
    assert!(o.stdout.is_empty(), "{args:?} wrote to stdout");
}

#[test]
fn two_outputs_to_standard_output_are_refused() {
    let wav = concat!(env!("CARGO_MANIFEST_DIR"), "/corpora/arctic_a0007.wav");
    refused(&[
        "simulate",
        "--duration",
        "0.02",
        "--out",
        "/dev/stdout",
        "--svg",
        "-",
    ]);
    refused(&[
        "simulate",
        "--duration",
        "0.02",
        "--out",
        "-",
        "--svg",
        "/proc/self/fd/1",
    ]);
    let o = common::vtinv(&["formants", wav, "--svg", "-"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--svg - would write to standard output, where the CSV goes without --out"),
        "{stderr}"
    );
    refused(&["formants", wav, "--out", "/dev/fd/1", "--svg", "-"]);
    // One output on standard output is fine.
    let o = common::vtinv(&["formants", wav, "--svg", "/dev/null"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("time_s,"));
}
