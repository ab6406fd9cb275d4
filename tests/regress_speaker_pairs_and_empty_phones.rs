//! Regression (session 22's input audit): a speaker file with an antagonist pair of one
//! muscle twice (`["GGp", "GGp"]`) was accepted by `simulate` and `articulate` (only
//! `codebook build` refused it, naming indices), and one with an empty phone (`"a": {}`)
//! passed, after which `articulate` said that a target naming phone "a" "needs a phone".
//! Both are now refused when the speaker is read, naming the pair or the phone.

mod common;

fn with_change(name: &str, change: impl FnOnce(&mut serde_json::Value)) -> std::path::PathBuf {
    let text = include_str!("../src/model/default_speaker.json");
    let mut v: serde_json::Value = serde_json::from_str(text).unwrap();
    change(&mut v);
    let dir = std::env::temp_dir().join(format!("vtinv-regress-speaker-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
    path
}

fn refused(speaker: &std::path::Path, needle: &str) {
    let sp = speaker.to_str().unwrap();
    let seq = concat!(env!("CARGO_MANIFEST_DIR"), "/corpora/sequences/aia.toml");
    for args in [
        vec!["simulate", "--speaker", sp, "--duration", "0.01"],
        vec!["articulate", seq, "--speaker", sp],
    ] {
        let o = common::vtinv(&args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(
            stderr.contains(needle) && !stderr.contains("panicked"),
            "{args:?}: {stderr}"
        );
    }
}

#[test]
fn a_pair_of_one_muscle_and_an_empty_phone_are_refused() {
    let pair = with_change("pair.json", |v| {
        v["antagonists"][0] = serde_json::json!(["GGp", "GGp"]);
    });
    refused(
        &pair,
        "antagonist pair ['GGp', 'GGp'] names one muscle twice",
    );
    let phone = with_change("phone.json", |v| {
        v["phones"]["a"] = serde_json::json!({});
    });
    refused(&phone, "phones.a has no target");
    std::fs::remove_dir_all(pair.parent().unwrap()).ok();
}
