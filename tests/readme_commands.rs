//! The command lines the READMEs show are ones the CLI accepts: every `--option` written
//! after `vtinv SUBCOMMAND` (in a code block or an inline code span) is listed by that
//! subcommand's `--help`. Usage lines drift as options are added or renamed; a user copying
//! one should not meet "unexpected argument".

mod common;
use common::vtinv;

use std::collections::{BTreeMap, BTreeSet};

const DOCUMENTS: [&str; 4] = [
    "README.md",
    "codebooks/README.md",
    "corpora/README.md",
    "benches/README.md",
];

/// Subcommands whose name is two words.
const GROUPS: [&str; 1] = ["codebook"];

/// Command texts of a Markdown document: lines of fenced blocks and inline code spans.
fn code_texts(markdown: &str) -> Vec<String> {
    let mut texts = Vec::new();
    let mut fenced = false;
    for line in markdown.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            texts.push(line.to_string());
        } else {
            // Inline spans: the text between pairs of backticks.
            texts.extend(line.split('`').skip(1).step_by(2).map(str::to_string));
        }
    }
    texts
}

/// `text` cut into shell commands: at `&&` and at a spaced pipe into a program
/// (` | jq`); a pipe before an option (`[--wav W | --estimate E]`) separates alternatives
/// of a usage line and is kept.
fn shell_commands(text: &str) -> Vec<String> {
    let mut commands: Vec<String> = Vec::new();
    for piece in text.split("&&") {
        let mut current = String::new();
        for (i, part) in piece.split(" | ").enumerate() {
            if i > 0 && !part.trim_start().starts_with('-') {
                commands.push(std::mem::take(&mut current));
            } else if i > 0 {
                current.push_str(" | ");
            }
            current.push_str(part);
        }
        commands.push(current);
    }
    commands
}

/// (subcommand, options) of each `vtinv ...` invocation in `text`; `cargo run --release --`
/// and `target/release/vtinv` count as `vtinv`.
fn invocations(text: &str) -> Vec<(String, Vec<String>)> {
    let text = text
        .replace("cargo run --release --", "vtinv")
        .replace("target/release/vtinv", "vtinv");
    let mut found = Vec::new();
    for part in shell_commands(&text) {
        let words: Vec<&str> = part.split_whitespace().collect();
        let Some(at) = words.iter().position(|w| *w == "vtinv") else {
            continue;
        };
        let mut rest = &words[at + 1..];
        let Some(first) = rest.first() else { continue };
        // `vtinv --help`, and placeholders such as `cargo run --release -- ARGS`.
        if first.starts_with('-') || !first.starts_with(|c: char| c.is_ascii_lowercase()) {
            continue;
        }
        let mut sub = first.to_string();
        rest = &rest[1..];
        if GROUPS.contains(&first.trim_end_matches(['`', ','])) {
            match rest.first() {
                Some(second) if !second.starts_with('-') => {
                    sub = format!("{first} {second}");
                    rest = &rest[1..];
                }
                _ => continue,
            }
        }
        // `build/merge/info/plot` and the like name several subcommands: no options follow.
        if sub.contains('/') {
            continue;
        }
        let options = rest
            .iter()
            .flat_map(|w| w.split(['[', ']', '(', ')', '|', '=']))
            .filter(|w| w.starts_with("--") && w.len() > 2)
            .map(|w| w.trim_end_matches([',', '.', '`', ':']).to_string())
            .collect();
        found.push((sub, options));
    }
    found
}

/// The long options `vtinv SUB --help` lists.
fn listed_options(sub: &str) -> BTreeSet<String> {
    let mut args: Vec<&str> = sub.split(' ').collect();
    args.push("--help");
    let out = vtinv(&args);
    assert!(
        out.status.success(),
        "`vtinv {sub} --help` failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Option lines: `  -h, --help ...`, `      --out <OUT> ...`; the first long name.
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| l.trim_start().starts_with('-'))
        .filter_map(|l| {
            l.split_whitespace()
                .find(|w| w.starts_with("--"))
                .map(|w| w.trim_end_matches(',').to_string())
        })
        .collect()
}

#[test]
fn every_documented_option_is_accepted_by_its_subcommand() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut used: BTreeMap<String, BTreeSet<(String, String)>> = BTreeMap::new();
    for doc in DOCUMENTS {
        let text = std::fs::read_to_string(root.join(doc)).expect("the document reads");
        for code in code_texts(&text) {
            for (sub, options) in invocations(&code) {
                let entry = used.entry(sub).or_default();
                for o in options {
                    entry.insert((o, doc.to_string()));
                }
            }
        }
    }
    // The documents do show these (a guard against a parser that finds nothing).
    for sub in ["invert", "formants", "simulate", "codebook build", "eval"] {
        assert!(
            used.get(sub).is_some_and(|o| !o.is_empty()),
            "no `vtinv {sub} --...` found in the documents"
        );
    }
    let mut unknown = Vec::new();
    for (sub, options) in &used {
        let out = vtinv(&[sub.split(' ').next().unwrap_or_default(), "--help"]);
        if !out.status.success() {
            unknown.push(format!("`vtinv {sub}`: no such subcommand"));
            continue;
        }
        let listed = listed_options(sub);
        for (option, doc) in options {
            if !listed.contains(option) {
                unknown.push(format!("{doc}: `vtinv {sub} {option}` is not an option"));
            }
        }
    }
    assert!(unknown.is_empty(), "{}", unknown.join("\n"));
}

#[test]
fn the_parser_finds_options_and_subcommands() {
    let found = invocations(
        "vtinv codebook build --entries N [--shard I/N] --out FILE && cargo run --release -- \
         invert x.wav --out - | jq .summary",
    );
    assert_eq!(
        found,
        vec![
            (
                "codebook build".to_string(),
                vec!["--entries".into(), "--shard".into(), "--out".into()]
            ),
            ("invert".to_string(), vec!["--out".into()]),
        ]
    );
    assert_eq!(
        invocations("vtinv eval --txy T.txy [--wav T.wav | --estimate R.json] | head -3")[0].1,
        vec!["--txy".to_string(), "--wav".into(), "--estimate".into()],
    );
}

/// The usage lines of README's Commands section (its first fenced block).
fn commands_block(readme: &str) -> String {
    let section = readme
        .split("\n## Commands\n")
        .nth(1)
        .expect("README has a Commands section");
    section
        .split("```")
        .nth(1)
        .expect("the Commands section starts with a code block")
        .to_string()
}

#[test]
fn the_usage_lines_show_every_option() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).expect("README reads");
    let mut shown: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for line in commands_block(&readme).lines() {
        for (sub, options) in invocations(line) {
            shown.entry(sub).or_default().extend(options);
        }
    }
    let subcommands = [
        "simulate",
        "articulate",
        "tube",
        "formants",
        "invert",
        "eval",
        "codebook build",
        "codebook merge",
        "codebook info",
        "codebook plot",
    ];
    let mut missing = Vec::new();
    for sub in subcommands {
        let options = shown.get(sub).cloned().unwrap_or_default();
        for listed in listed_options(sub) {
            if listed != "--help" && !options.contains(&listed) {
                missing.push(format!("`vtinv {sub} {listed}`"));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "options missing from README's Commands block: {}",
        missing.join(", ")
    );
}
