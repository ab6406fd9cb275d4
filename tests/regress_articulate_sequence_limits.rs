//! Regression (session 22's input audit) of target sequences (`vtinv articulate`):
//! * 30 000 targets, one every 2 ms, ran 13 minutes in silence (every target's hold is
//!   solved): now more than `MAX_TARGETS` are refused at once;
//! * `hold_ms = 1e300` was printed as a 301-digit number in its error;
//! * a 1 MB unknown phone name, and a 2 MB line of a TOML syntax error, were echoed whole.

mod common;

use vtinv::control::MAX_TARGETS;

fn refused(name: &str, text: &str, needle: &str) -> String {
    let dir = std::env::temp_dir().join(format!("vtinv-regress-seq-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    let start = std::time::Instant::now();
    let o = common::vtinv(&["articulate", path.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(2), "{name}: {stderr}");
    assert!(
        stderr.contains(needle) && !stderr.contains("panicked"),
        "{name}: {stderr}"
    );
    // Refused while reading, not after any simulation (generous: a loaded CI machine).
    assert!(start.elapsed().as_secs_f64() < 30.0, "{name}");
    std::fs::remove_file(&path).ok();
    stderr
}

#[test]
fn absurd_sequences_are_refused_at_once_with_short_messages() {
    let many: String = (0..=MAX_TARGETS)
        .map(|i| {
            format!(
                "[[target]]\ntime_ms = {}\ntongue_dorsum_mm = [-50, 5]\n",
                2 * i
            )
        })
        .collect();
    refused(
        "many.toml",
        &many,
        &format!("at most {MAX_TARGETS} in one sequence"),
    );

    let hold = "hold_ms = 1e300\n[[target]]\ntime_ms = 0\nphone = \"a\"\n";
    let e = refused("hold.toml", hold, "hold_ms 1e300 must be in [0, 60000]");
    assert!(e.len() < 300, "{e}");

    let phone = format!(
        "[[target]]\ntime_ms = 0\nphone = \"{}\"\n",
        "q".repeat(1_000_000)
    );
    let e = refused("phone.toml", &phone, "unknown phone");
    assert!(e.len() < 1000, "{} bytes", e.len());

    let syntax = format!("x = \"{}\n[[target]]\n", "b".repeat(2_000_000));
    let e = refused("syntax.toml", &syntax, "more characters");
    assert!(e.len() < 2000, "{} bytes", e.len());
}
