//! Bad command lines and failing outputs, every command: an output that is an input is
//! refused before any work, a failed command leaves every file as it was, a failed write to
//! stdout is an error (not a panic), and absurd thread counts are refused. Tiny inputs only.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use common::vtinv;
use vtinv::analysis::testsignal::{steady_vowel, write_wav_16bit, MALE_VOWELS};

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vtinv-robust-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `vtinv args` with stdout on `/dev/full` (every write fails with "no space left").
fn vtinv_stdout_full(args: &[&str]) -> Output {
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full");
    Command::new(env!("CARGO_BIN_EXE_vtinv"))
        .args(args)
        .stdout(Stdio::from(full))
        .output()
        .expect("run vtinv")
}

/// Exit code 2 (not clap's, not a panic's 101) with `needle` in the error message.
fn assert_clean_error(o: &Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(stderr.contains(needle), "expected {needle:?} in: {stderr}");
}

fn vowel_wav(dir: &Path) -> PathBuf {
    let p = dir.join("a.wav");
    write_wav_16bit(
        &p,
        &steady_vowel(&MALE_VOWELS[2].1, 120.0, 0.2, 16_000),
        16_000,
    )
    .unwrap();
    p
}

fn silent_wav(dir: &Path, seconds: f64) -> PathBuf {
    let p = dir.join(format!("zeros_{seconds}.wav"));
    write_wav_16bit(&p, &vec![0.0; (seconds * 16_000.0) as usize], 16_000).unwrap();
    p
}

fn areas_csv(dir: &Path) -> PathBuf {
    let p = dir.join("a.csv");
    std::fs::write(&p, "length_cm,area_cm2\n8.5,1.0\n8.5,3.0\n").unwrap();
    p
}

/// Every command refuses an output that is one of its inputs, and the input is unchanged.
#[test]
fn an_output_that_is_an_input_is_refused() {
    let d = temp_dir("same-file");
    let wav = vowel_wav(&d);
    let areas = areas_csv(&d);
    let cb = d.join("x.vtcb");
    std::fs::write(&cb, b"not really a codebook").unwrap();
    let (txy, est, speaker, seq) = (
        d.join("ok.txy"),
        d.join("e.json"),
        d.join("s.json"),
        d.join("q.toml"),
    );
    for p in [&txy, &est, &speaker, &seq] {
        std::fs::write(p, b"input that must survive").unwrap();
    }
    // The same file spelt differently is still the same file.
    let wav_dotted = d.join(".").join("a.wav");
    let cases: Vec<(Vec<&str>, &Path)> = vec![
        (vec!["formants", s(&wav), "--out", s(&wav)], &wav),
        (vec!["formants", s(&wav), "--svg", s(&wav_dotted)], &wav),
        (vec!["codebook", "plot", s(&cb), "--svg", s(&cb)], &cb),
        (
            vec![
                "eval",
                "--txy",
                s(&txy),
                "--estimate",
                s(&est),
                "--out",
                s(&txy),
            ],
            &txy,
        ),
        (
            vec!["simulate", "--speaker", s(&speaker), "--out", s(&speaker)],
            &speaker,
        ),
        (vec!["articulate", s(&seq), "--svg", s(&seq)], &seq),
        (vec!["tube", s(&areas), "--spectrum", s(&areas)], &areas),
        (vec!["invert", s(&wav), "--out", s(&wav), "--quiet"], &wav),
        (
            vec!["invert", s(&wav), "--codebook", s(&cb), "--wav", s(&cb)],
            &cb,
        ),
        (vec!["codebook", "merge", s(&cb), "--out", s(&cb)], &cb),
        (
            vec![
                "codebook",
                "build",
                "--entries",
                "4",
                "--speaker",
                s(&speaker),
                "--out",
                s(&speaker),
            ],
            &speaker,
        ),
    ];
    for (args, input) in cases {
        let before = std::fs::read(input).unwrap();
        let o = vtinv(&args);
        assert_clean_error(&o, "same file as the input");
        assert_eq!(
            std::fs::read(input).unwrap(),
            before,
            "{args:?} changed its input"
        );
    }
    // Two outputs on one file, spelt differently.
    let o = vtinv(&[
        "formants",
        s(&wav),
        "--out",
        s(&d.join("t.csv")),
        "--svg",
        s(&d.join(".").join("t.csv")),
    ]);
    assert_clean_error(&o, "given for two outputs");
    assert!(!d.join("t.csv").exists());
}

/// A command that fails after staging its outputs leaves the files that existed before
/// untouched (they were removed, or replaced, before the outputs were staged).
#[test]
fn a_failed_command_leaves_existing_files_untouched() {
    let d = temp_dir("untouched");
    let areas = areas_csv(&d);
    let old = d.join("old.csv");
    std::fs::write(&old, "{}\n").unwrap();
    // stdout fails after --spectrum is ready.
    let o = vtinv_stdout_full(&["tube", s(&areas), "--spectrum", s(&old)]);
    assert_clean_error(&o, "<stdout>");
    assert_eq!(std::fs::read_to_string(&old).unwrap(), "{}\n");
    let fresh = d.join("fresh.csv");
    let o = vtinv_stdout_full(&["tube", s(&areas), "--spectrum", s(&fresh)]);
    assert_clean_error(&o, "<stdout>");
    assert!(!fresh.exists(), "output of a failed command left behind");
    let left: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(left.is_empty(), "temporary files left: {left:?}");
}

/// A failed write to stdout is reported (exit 2), not a panic (exit 101), for every command
/// that prints.
#[test]
fn a_failing_stdout_is_an_error_not_a_panic() {
    let d = temp_dir("stdout");
    let areas = areas_csv(&d);
    let seq = d.join("q.toml");
    std::fs::write(
        &seq,
        "[[target]]\ntime_ms = 0\nphone = \"a\"\n[[target]]\ntime_ms = 20\nphone = \"i\"\n",
    )
    .unwrap();
    let zeros = silent_wav(&d, 0.2);
    let cases: Vec<Vec<&str>> = vec![
        vec!["tube", s(&areas)],
        vec!["tube", s(&areas), "--json"],
        vec!["simulate", "--duration", "0.004"],
        vec!["articulate", s(&seq), "--frame-ms", "50"],
        vec!["invert", s(&zeros), "--quiet", "--dynamic-iterations", "0"],
        vec!["formants", s(&zeros)],
    ];
    for args in cases {
        let o = vtinv_stdout_full(&args);
        assert_clean_error(&o, "cannot write <stdout>");
    }
}

/// `vtinv args` with stdout on a pipe whose reader has already gone (`vtinv ... | head`
/// after `head` quit): every write to it fails with "broken pipe".
fn vtinv_stdout_closed(args: &[&str]) -> Output {
    let (reader, writer) = std::io::pipe().expect("pipe");
    drop(reader);
    Command::new(env!("CARGO_BIN_EXE_vtinv"))
        .args(args)
        .stdout(Stdio::from(writer))
        .stderr(Stdio::piped())
        .output()
        .expect("run vtinv")
}

/// Review finding (session 17): `vtinv codebook info F | head -2` printed "error: cannot
/// write <stdout>: Broken pipe", and a command whose summary met a closed pipe threw its
/// finished output files away. The reader's leaving is not an error: the command ends
/// quietly with 141 (128 + SIGPIPE, as the Unix tools do) and still writes its files.
#[test]
fn a_reader_closing_stdout_ends_quietly_and_files_are_kept() {
    let d = temp_dir("closed");
    let areas = areas_csv(&d);
    let wav = vowel_wav(&d);
    let codebook = Path::new(env!("CARGO_MANIFEST_DIR")).join("codebooks/default.vtcb");
    let spectrum = d.join("spectrum.csv");
    let svg = d.join("tracks.svg");
    let cases: Vec<(Vec<&str>, Option<&Path>)> = vec![
        (vec!["codebook", "info", s(&codebook)], None),
        (vec!["codebook", "info", s(&codebook), "--json"], None),
        (
            vec!["tube", s(&areas), "--spectrum", s(&spectrum)],
            Some(&spectrum),
        ),
        (vec!["formants", s(&wav), "--svg", s(&svg)], Some(&svg)),
    ];
    for (args, file) in cases {
        let o = vtinv_stdout_closed(&args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(141), "{args:?}: {stderr}");
        assert!(stderr.is_empty(), "{args:?}: {stderr}");
        if let Some(f) = file {
            // Complete: the same bytes as with stdout open.
            let kept = std::fs::read(f).expect("output kept");
            std::fs::remove_file(f).unwrap();
            let o = common::vtinv(&args);
            assert_eq!(o.status.code(), Some(0), "{args:?}");
            assert_eq!(std::fs::read(f).unwrap(), kept, "{args:?}");
        }
    }
}

/// `--threads` beyond the documented bound (or 0) is refused at once, for every command that
/// takes it.
#[test]
fn absurd_thread_counts_are_refused() {
    let d = temp_dir("threads");
    let wav = vowel_wav(&d);
    for n in ["0", "5000", "18446744073709551615"] {
        for args in [
            vec!["invert", s(&wav), "--quiet", "--threads", n],
            vec!["eval", "--txy", s(&d.join("x.txy")), "--threads", n],
            vec![
                "codebook",
                "build",
                "--entries",
                "4",
                "--out",
                s(&d.join("c.vtcb")),
                "--threads",
                n,
            ],
        ] {
            let o = vtinv(&args);
            assert_clean_error(&o, "--threads");
        }
    }
    assert!(!d.join("c.vtcb").exists());
    // The documented bound itself is accepted.
    let o = vtinv(&["invert", s(&wav), "--quiet", "--threads", "256"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// An all-zero recording long enough to analyse: the result is written with its note, the
/// resynthesis and the point track are not (with a note on stderr), and the command succeeds;
/// an existing file at --wav is left as it was.
#[test]
fn an_all_unvoiced_recording_writes_the_result_and_explains_the_rest() {
    let d = temp_dir("unvoiced");
    let zeros = silent_wav(&d, 0.2);
    let (out, wav, txy) = (d.join("a.json"), d.join("r.wav"), d.join("r.txy"));
    std::fs::write(&wav, b"older file").unwrap();
    let o = vtinv(&[
        "invert",
        s(&zeros),
        "--out",
        s(&out),
        "--wav",
        s(&wav),
        "--txy",
        s(&txy),
        "--quiet",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("no voiced frames"));
    assert!(
        stderr.contains("--txy") && stderr.contains("--wav") && stderr.contains("not written"),
        "{stderr}"
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(r["summary"]["voiced_frames"], 0);
    assert_eq!(std::fs::read(&wav).unwrap(), b"older file");
    assert!(!txy.exists());
}

/// Audio without a single analysis frame is an error naming what is missing, for formants,
/// invert and eval; no output is written.
#[test]
fn audio_shorter_than_one_frame_is_an_error() {
    let d = temp_dir("short");
    let out = d.join("o.csv");
    let empty = silent_wav(&d, 0.0);
    let one = d.join("one.wav");
    write_wav_16bit(&one, &[0.1], 16_000).unwrap();
    let cases = [
        (empty.clone(), "no samples"),
        (one, "shorter than one analysis frame"),
        (silent_wav(&d, 0.01), "needs at least 50 ms"),
        (silent_wav(&d, 0.03), "needs at least 50 ms"),
    ];
    for (wav, needle) in &cases {
        let o = vtinv(&["formants", s(wav), "--out", s(&out)]);
        assert_clean_error(&o, needle);
        assert!(!out.exists());
        let o = vtinv(&["invert", s(wav), "--out", s(&out), "--quiet"]);
        assert_clean_error(&o, needle);
        assert!(!out.exists());
    }
    let txy = d.join("t.txy");
    let measured = vtinv::eval::Txy {
        times_s: (0..20).map(|i| i as f64 * 0.006866).collect(),
        frames: vec![[Some([-1.0, 0.5]); 8]; 20],
    };
    vtinv::eval::xrmb::write_txy(&txy, &measured).unwrap();
    let o = vtinv(&["eval", "--txy", s(&txy), "--wav", s(&empty)]);
    assert_clean_error(&o, "no samples");
}

/// `simulate` refuses steps that would never end, with the bound in the message (and a
/// negative step reaches the range check instead of clap).
#[test]
fn simulate_refuses_an_endless_step_count() {
    for (args, needle) in [
        (
            vec!["--step-ms", "1e-9", "--duration", "0.05"],
            "--step-ms 1e-9",
        ),
        (vec!["--step-ms", "-1"], "--step-ms -1"),
        (
            vec!["--step-ms", "0.1", "--duration", "60"],
            "more than 100000",
        ),
    ] {
        let mut a = vec!["simulate"];
        a.extend(args);
        let o = vtinv(&a);
        assert_clean_error(&o, needle);
    }
}

/// Smaller holes: a target point with three numbers, a vowel table without rows, and an
/// 8 kHz recording with the default ceiling (the message says what to pass).
#[test]
fn misleading_or_silent_inputs_are_explained() {
    let speaker = vtinv::model::Speaker::default_male();
    for bad in ["[1.0, 2.0, 3.0]", "[1.0]"] {
        let text = format!("[[target]]\ntime_ms = 0\ntongue_tip_mm = {bad}\n");
        let e = vtinv::control::TargetSequence::from_toml(&text, &speaker).unwrap_err();
        assert!(e.to_string().contains("2 numbers"), "{bad}: {e}");
    }
    let d = temp_dir("misc");
    let header_only = d.join("t.csv");
    std::fs::write(&header_only, "source,vowel_ipa,f1_hz,f2_hz\n").unwrap();
    let cb = Path::new(env!("CARGO_MANIFEST_DIR")).join("codebooks/default.vtcb");
    let o = vtinv(&[
        "codebook",
        "info",
        s(&cb),
        "--json",
        "--targets",
        s(&header_only),
    ]);
    assert_clean_error(&o, "no vowel rows");
    let narrow = d.join("8k.wav");
    write_wav_16bit(
        &narrow,
        &steady_vowel(&MALE_VOWELS[2].1, 120.0, 0.2, 8_000),
        8_000,
    )
    .unwrap();
    let o = vtinv(&["invert", s(&narrow), "--quiet"]);
    assert_clean_error(&o, "--max-formant 3600");
}

/// A speaker without a tongue point the codebook needs is refused at load, before a build
/// that would otherwise finish with no valid entry (and by `invert`, which builds the same
/// forward model).
#[test]
fn a_speaker_without_a_required_point_is_refused() {
    let d = temp_dir("speaker");
    let mut v: serde_json::Value =
        serde_json::from_str(vtinv::model::speaker::DEFAULT_SPEAKER_JSON).unwrap();
    v["tongue"]["named_points"]
        .as_object_mut()
        .unwrap()
        .remove("tongue_tip");
    let spk = d.join("s.json");
    std::fs::write(&spk, v.to_string()).unwrap();
    let out = d.join("c.vtcb");
    let o = vtinv(&[
        "codebook",
        "build",
        "--entries",
        "4",
        "--speaker",
        s(&spk),
        "--out",
        s(&out),
    ]);
    assert_clean_error(&o, "lacks 'tongue_tip'");
    assert!(!out.exists());
    let result = d.join("r.json");
    let o = vtinv(&[
        "invert",
        s(&vowel_wav(&d)),
        "--speaker",
        s(&spk),
        "--out",
        s(&result),
    ]);
    assert_clean_error(&o, "lacks 'tongue_tip'");
    assert!(!result.exists());
}

/// A WAV from its chunks: `RIFF` header, then each `(id, body, pad)`; `pad` adds the pad
/// byte RIFF requires after an odd-sized body.
fn riff(chunks: &[(&[u8; 4], Vec<u8>, bool)]) -> Vec<u8> {
    let mut body = b"WAVE".to_vec();
    for (id, data, pad) in chunks {
        body.extend_from_slice(*id);
        body.extend_from_slice(&(data.len() as u32).to_le_bytes());
        body.extend_from_slice(data);
        if *pad && data.len() % 2 == 1 {
            body.push(0);
        }
    }
    let mut out = b"RIFF".to_vec();
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend(body);
    out
}

/// A PCM 16-bit mono 16 kHz `fmt ` body, `extra` bytes longer than the 16 needed.
fn fmt_body(extra: usize) -> Vec<u8> {
    let mut f = Vec::new();
    f.extend_from_slice(&1u16.to_le_bytes());
    f.extend_from_slice(&1u16.to_le_bytes());
    f.extend_from_slice(&16000u32.to_le_bytes());
    f.extend_from_slice(&32000u32.to_le_bytes());
    f.extend_from_slice(&2u16.to_le_bytes());
    f.extend_from_slice(&16u16.to_le_bytes());
    f.resize(16 + extra, 0);
    f
}

/// An oversized fmt chunk is called unsupported (not truncated), and an odd-sized chunk
/// whose pad byte the writer left out is read, not reported as a chunk 'ata'.
#[test]
fn wav_chunk_layouts_get_accurate_messages() {
    let d = temp_dir("wav-chunks");
    let samples = vec![0u8; 2 * 1600];
    let big = d.join("big_fmt.wav");
    std::fs::write(
        &big,
        riff(&[
            (b"fmt ", fmt_body(5000), true),
            (b"data", samples.clone(), true),
        ]),
    )
    .unwrap();
    let e = vtinv::analysis::probe_wav(&big).unwrap_err().to_string();
    assert!(
        e.contains("larger than the 4096 bytes supported") && !e.contains("truncated"),
        "{e}"
    );
    let unpadded = d.join("unpadded.wav");
    std::fs::write(
        &unpadded,
        riff(&[
            (b"fmt ", fmt_body(0), true),
            (b"LIST", b"abc".to_vec(), false),
            (b"data", samples.clone(), true),
        ]),
    )
    .unwrap();
    let info = vtinv::analysis::probe_wav(&unpadded).unwrap();
    assert_eq!(info.frames, 1600);
    // The same with its pad byte is read as before.
    let padded = d.join("padded.wav");
    std::fs::write(
        &padded,
        riff(&[
            (b"fmt ", fmt_body(0), true),
            (b"LIST", b"abc".to_vec(), true),
            (b"data", samples, true),
        ]),
    )
    .unwrap();
    assert_eq!(vtinv::analysis::probe_wav(&padded).unwrap().frames, 1600);
}

/// `vtinv args` with stdout redirected to the file `out` (as `> out` in a shell).
fn vtinv_stdout_to(args: &[&str], out: &Path) -> Output {
    let file = std::fs::File::create(out).unwrap();
    Command::new(env!("CARGO_BIN_EXE_vtinv"))
        .args(args)
        .stdout(Stdio::from(file))
        .output()
        .expect("run vtinv")
}

/// Review finding (session 14): in a chain of symlinks only the first link was followed, so
/// the middle link was replaced by a regular file and the real file kept its old contents.
#[test]
fn a_chain_of_symlinks_is_written_through_to_its_end() {
    let dir = temp_dir("symlink-chain");
    let real = dir.join("real.json");
    std::fs::write(&real, b"old").unwrap();
    std::os::unix::fs::symlink("real.json", dir.join("l1.json")).unwrap();
    std::os::unix::fs::symlink("l1.json", dir.join("l2.json")).unwrap();
    let l2 = dir.join("l2.json");
    let o = vtinv(&["simulate", "--duration", "0.02", "--out", s(&l2)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for link in ["l1.json", "l2.json"] {
        let m = std::fs::symlink_metadata(dir.join(link)).unwrap();
        assert!(m.file_type().is_symlink(), "{link} was replaced");
    }
    let text = std::fs::read_to_string(&real).unwrap();
    assert!(
        text.starts_with('{'),
        "the real file was not written: {text:?}"
    );
    // A loop of links is refused with a clear message, nothing created.
    std::os::unix::fs::symlink("loop_b", dir.join("loop_a")).unwrap();
    std::os::unix::fs::symlink("loop_a", dir.join("loop_b")).unwrap();
    let looped = dir.join("loop_a");
    let o = vtinv(&["simulate", "--duration", "0.02", "--out", s(&looped)]);
    assert_clean_error(&o, "symbolic links");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Review finding (session 14): `--out /dev/stdout` failed whenever stdout was a file
/// (`> out.json`), and the summary was mixed into the output on a pipe. `-` and /dev/stdout
/// now write through standard output and the summary goes to stderr.
#[test]
fn an_output_on_stdout_is_clean_and_the_summary_goes_to_stderr() {
    let dir = temp_dir("stdout-output");
    let wav = vowel_wav(&dir);
    for target in ["-", "/dev/stdout"] {
        let out = dir.join("redirected.json");
        let o = vtinv_stdout_to(&["simulate", "--duration", "0.02", "--out", target], &out);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{target}: {stderr}");
        let text = std::fs::read_to_string(&out).unwrap();
        let json: serde_json::Value = serde_json::from_str(&text)
            .unwrap_or_else(|e| panic!("{target}: stdout is not the JSON alone ({e})"));
        assert!(json.get("frames").is_some(), "{target}");
        assert!(
            stderr.contains("simulated 0.020 s"),
            "{target}: summary not on stderr"
        );
        let out = dir.join("formants.csv");
        let o = vtinv_stdout_to(&["formants", s(&wav), "--out", target], &out);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let csv = std::fs::read_to_string(&out).unwrap();
        assert!(csv.starts_with("time_s,"), "{target}: {csv:.80}");
    }
    assert!(!dir.join("-").exists(), "a file named - was written");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Review finding (session 14): `invert --txy` on a recording of one or two analysis frames
/// failed after the whole inversion ("trajectories end before the first frame": its frames
/// span no tick of the XRMB clock); such a `.txy` is now skipped with a note, as for a
/// recording with nothing inverted, and the note says which of the two it is.
#[test]
fn a_txy_with_no_xrmb_frame_is_skipped_with_a_note() {
    let dir = temp_dir("short-txy");
    let wav = dir.join("short.wav");
    // 900 samples at 16 kHz: a single analysis frame (at 28.1 ms), whose span of one instant
    // holds no tick of the XRMB clock (27.5, 34.3 ms, ...).
    write_wav_16bit(
        &wav,
        &steady_vowel(&MALE_VOWELS[2].1, 120.0, 900.0 / 16_000.0, 16_000),
        16_000,
    )
    .unwrap();
    let txy = dir.join("short.txy");
    let json = dir.join("short.json");
    let o = vtinv(&[
        "invert",
        s(&wav),
        "--quiet",
        "--txy",
        s(&txy),
        "--out",
        s(&json),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(!txy.exists(), "a .txy without frames was written");
    assert!(json.exists(), "the result was not written");
    assert!(stderr.contains("span no XRMB frame"), "{stderr}");
    // A recording whose voiced frames could not be inverted is not called unvoiced.
    let dc = dir.join("dc.wav");
    write_wav_16bit(&dc, &vec![0.6; 16_000], 16_000).unwrap();
    let o = vtinv(&["invert", s(&dc), "--quiet", "--txy", s(&txy)]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        !stderr.contains("was voiced") && stderr.contains("could be inverted"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Review finding (session 14): `--max-formant auto` failed on 8-10 kHz recordings, blaming a
/// maximum formant the user never gave: its search tried ceilings above the Nyquist frequency.
/// It now searches up to Nyquist, and below 8.6 kHz says that the automatic ceiling cannot work.
#[test]
fn the_automatic_ceiling_fits_low_sample_rates() {
    let dir = temp_dir("auto-ceiling");
    for (rate, works) in [(10_000u32, true), (8_000, false)] {
        let wav = dir.join(format!("r{rate}.wav"));
        write_wav_16bit(
            &wav,
            &steady_vowel(&MALE_VOWELS[2].1, 120.0, 0.3, rate),
            rate,
        )
        .unwrap();
        let o = vtinv(&["invert", s(&wav), "--quiet", "--max-formant", "auto"]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        if works {
            assert!(o.status.success(), "{rate} Hz: {stderr}");
            let stdout = String::from_utf8_lossy(&o.stdout);
            let ceiling: f64 = stdout
                .lines()
                .find_map(|l| l.split("(max formant): ").nth(1))
                .and_then(|v| v.trim_end_matches(" Hz").parse().ok())
                .unwrap_or_else(|| panic!("no ceiling in {stdout}"));
            assert!(ceiling <= rate as f64 / 2.0, "{ceiling} Hz");
        } else {
            assert_clean_error(&o, "automatic ceiling");
            assert!(stderr.contains("--max-formant 3600"), "{stderr}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Review finding (session 14): `articulate` had no limit on the simulated time (a valid
/// 4-line sequence ran 660 s of speech into a 955 MB JSON); it now stops at `simulate`'s 60 s.
#[test]
fn articulate_refuses_a_sequence_longer_than_a_minute() {
    let dir = temp_dir("long-sequence");
    let toml = dir.join("long.toml");
    std::fs::write(
        &toml,
        "hold_ms = 60000\n[[target]]\ntime_ms = 0\nphone = \"a\"\n[[target]]\ntime_ms = 600000\nphone = \"i\"\n",
    )
    .unwrap();
    let out = dir.join("long.json");
    let o = vtinv(&["articulate", s(&toml), "--out", s(&out)]);
    assert_clean_error(&o, "at most 60 s");
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Inverts `wav` into `dir/a.txy` and `dir/a.json`, the inputs of an `eval` run.
fn invert_to_txy_and_estimate(dir: &Path, wav: &Path) -> (PathBuf, PathBuf) {
    let (txy, est) = (dir.join("a.txy"), dir.join("a.json"));
    let o = vtinv(&[
        "invert",
        s(wav),
        "--quiet",
        "--txy",
        s(&txy),
        "--out",
        s(&est),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (txy, est)
}

/// Review findings (session 14): options that do nothing in the combination given were
/// silently ignored (`invert FILE --out-dir`, `eval --estimate` with `--codebook` or
/// `--allow-jaw-through-teeth`), and `simulate` ran a whole step for a shorter --duration.
#[test]
fn options_that_would_be_ignored_are_refused() {
    let dir = temp_dir("ignored-options");
    let wav = vowel_wav(&dir);
    let out_dir = dir.join("out");
    let o = vtinv(&["invert", s(&wav), "--out-dir", s(&out_dir), "--quiet"]);
    assert_clean_error(&o, "--out-dir goes with --dir");
    assert!(!out_dir.exists());
    let (txy, est) = invert_to_txy_and_estimate(&dir, &wav);
    let scored = vtinv(&["eval", "--txy", s(&txy), "--estimate", s(&est)]);
    assert!(
        scored.status.success(),
        "{}",
        String::from_utf8_lossy(&scored.stderr)
    );
    for extra in [
        &["--codebook", "codebooks/default.vtcb"][..],
        &["--allow-jaw-through-teeth"][..],
        &["--max-formant", "5500"][..],
        &["--closed-phase", "0"][..],
        &["--threads", "1"][..],
    ] {
        let mut args = vec!["eval", "--txy", s(&txy), "--estimate", s(&est)];
        args.extend_from_slice(extra);
        assert_clean_error(&vtinv(&args), "--estimate scores");
    }
    let o = vtinv(&["simulate", "--step-ms", "20", "--duration", "0.001"]);
    assert_clean_error(&o, "shorter than one step");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `vtinv args` with `input` written to its stdin through a pipe.
fn vtinv_piped(args: &[&str], input: &[u8]) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_vtinv"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run vtinv");
    use std::io::Write;
    // The reader may refuse before reading: a closed pipe is not an error here.
    let _ = child.stdin.take().expect("stdin").write_all(input);
    child.wait_with_output().expect("wait for vtinv")
}

/// Review findings (session 14): a WAV from a pipe was called "empty (0 bytes)", and inputs
/// that never end (/dev/zero as a codebook, a sequence, a tube) were read until memory ran
/// out. A WAV pipe is refused with the advice to save it; other streams are read up to
/// 256 MiB, and a pipe of text still works.
#[test]
fn pipes_and_endless_inputs_get_clear_messages() {
    let dir = temp_dir("streams");
    let wav = vowel_wav(&dir);
    let piped = vtinv_piped(&["formants", "/dev/stdin"], &std::fs::read(&wav).unwrap());
    assert_clean_error(&piped, "pipe or a device");
    // The same WAV redirected from its file is a file, and is read.
    let redirected = Command::new(env!("CARGO_BIN_EXE_vtinv"))
        .args(["formants", "/dev/stdin"])
        .stdin(Stdio::from(std::fs::File::open(&wav).unwrap()))
        .output()
        .unwrap();
    assert!(
        redirected.status.success(),
        "{}",
        String::from_utf8_lossy(&redirected.stderr)
    );
    for args in [
        &["codebook", "info", "/dev/zero"][..],
        &["articulate", "/dev/zero"][..],
        &["tube", "/dev/zero"][..],
        &[
            "codebook",
            "info",
            "codebooks/default.vtcb",
            "--targets",
            "/dev/zero",
        ][..],
    ] {
        assert_clean_error(&vtinv(args), "longer than 256 MiB");
    }
    let tube = vtinv_piped(&["tube", "/dev/stdin", "--json"], b"17,2\n");
    assert!(tube.status.success());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Review findings (session 14): messages that named an internal setting or the wrong cause:
/// `--f0-max 1000` was told about the "pitch low-pass", a one-frame `.txy` that its estimates
/// "do not overlap" it.
#[test]
fn messages_name_the_option_and_the_cause() {
    let dir = temp_dir("messages");
    let wav = vowel_wav(&dir);
    let o = vtinv(&["formants", s(&wav), "--f0-max", "1000"]);
    assert_clean_error(&o, "`--f0-max` below");
    let (txy, est) = invert_to_txy_and_estimate(&dir, &wav);
    let first_line: String = std::fs::read_to_string(&txy)
        .unwrap()
        .lines()
        .next()
        .unwrap()
        .to_string();
    let one = dir.join("one.txy");
    std::fs::write(&one, first_line + "\n").unwrap();
    let o = vtinv(&["eval", "--txy", s(&one), "--estimate", s(&est)]);
    assert_clean_error(&o, "has 1 frame(s)");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Review finding (session 14): `tube` dropped a lossless tube's F1 below 100 Hz (every
/// formant number shifted by one) and cut the list at five without saying so.
#[test]
fn tube_reports_a_low_f1_and_says_when_the_list_is_cut() {
    let dir = temp_dir("tube");
    let long = dir.join("l100.csv");
    std::fs::write(&long, "100,2\n").unwrap();
    let o = vtinv(&["tube", s(&long), "--lossless"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Quarter-wave resonances of 1 m: c / 4L = 87.5 Hz at c = 35 000 cm/s, then odd multiples.
    let f1: f64 = out
        .lines()
        .find_map(|l| l.strip_prefix("F1"))
        .and_then(|l| l.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{out}"));
    assert!((f1 - 87.5).abs() < 1.0, "F1 {f1} Hz");
    assert!(out.contains("there may be more"), "{out}");
    let short = dir.join("t17.csv");
    std::fs::write(&short, "17,2\n").unwrap();
    let o = vtinv(&["tube", s(&short)]);
    assert!(!String::from_utf8_lossy(&o.stdout).contains("there may be more"));
    let o = vtinv(&["tube", s(&short), "--max-freq", "8000"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("there may be more"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Review finding (session 14): a binary file given as a sequence had its NUL and control
/// bytes echoed raw to the terminal inside the TOML error's excerpt; they are escaped.
#[test]
fn control_bytes_of_an_input_are_escaped_in_errors() {
    let dir = temp_dir("control-bytes");
    let toml = dir.join("b.toml");
    std::fs::write(&toml, b"\x00\x01\x02").unwrap();
    let o = vtinv(&["articulate", s(&toml)]);
    assert_clean_error(&o, "TOML");
    assert!(
        !o.stderr
            .iter()
            .any(|&b| b < 0x20 && b != b'\n' && b != b'\t'),
        "{:?}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("\\u{1}"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Review findings (session 16): a file name the file system refuses (over 255 bytes) failed
/// only at the final rename, after the command's other outputs were in place (`formants
/// --out o.csv --svg LONG`), and `invert --dir` stopped half way at a stem too long for its
/// `.json`; a `codebook build --out` name of 248-255 bytes was legal but its journal
/// `OUT.partial` was not.
#[test]
fn file_names_too_long_are_refused_before_anything_is_written() {
    let dir = temp_dir("long-names");
    let wav = vowel_wav(&dir);
    let csv = dir.join("o.csv");
    let long = dir.join(format!("{}.svg", "n".repeat(252)));
    let o = vtinv(&["formants", s(&wav), "--out", s(&csv), "--svg", s(&long)]);
    assert_clean_error(&o, "file name of 256 bytes (at most 255)");
    assert!(!csv.exists());
    let folder = dir.join("folder");
    std::fs::create_dir_all(&folder).unwrap();
    std::fs::copy(&wav, folder.join("ok.wav")).unwrap();
    std::fs::copy(&wav, folder.join(format!("{}.wav", "w".repeat(251)))).unwrap();
    let out_dir = dir.join("out");
    let o = vtinv(&[
        "invert",
        "--dir",
        s(&folder),
        "--out-dir",
        s(&out_dir),
        "--quiet",
    ]);
    assert_clean_error(&o, "at most 255");
    assert!(!out_dir.exists(), "nothing may be written");
    // The longest legal codebook name builds, and its journal is found again by --resume.
    let cb = dir.join(format!("{}.vtcb", "z".repeat(250)));
    let build = |extra: &[&str]| {
        let mut args = vec!["codebook", "build", "--entries", "8", "--out", s(&cb)];
        args.extend_from_slice(extra);
        vtinv(&args)
    };
    let o = build(&[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let first = std::fs::read(&cb).unwrap();
    std::fs::remove_file(&cb).unwrap();
    let o = build(&["--resume"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(&cb).unwrap(), first);
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("partial"))
        .collect();
    assert!(left.is_empty(), "journal left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Review findings (session 16): a malformed first row of a `tube` CSV (`1.0,2.O`) was taken
/// for a header and dropped; `codebook info` read its default vowel table from the current
/// folder, so a broken `tests/data/male_vowel_formants.csv` there failed it.
#[test]
fn a_broken_first_row_is_not_a_header_and_the_vowel_table_is_built_in() {
    let dir = temp_dir("first-row");
    let csv = dir.join("t.csv");
    std::fs::write(&csv, "1.0,2.O\n1.0,2.0\n1.0,2.0\n").unwrap();
    assert_clean_error(&vtinv(&["tube", s(&csv)]), "line 1: expected");
    std::fs::write(&csv, "length_cm,area_cm2\n17,2\n").unwrap();
    assert!(vtinv(&["tube", s(&csv)]).status.success());
    std::fs::create_dir_all(dir.join("tests/data")).unwrap();
    std::fs::write(dir.join("tests/data/male_vowel_formants.csv"), "garbage\n").unwrap();
    let cb = Path::new(env!("CARGO_MANIFEST_DIR")).join("codebooks/default.vtcb");
    let o = Command::new(env!("CARGO_BIN_EXE_vtinv"))
        .args(["codebook", "info", s(&cb)])
        .current_dir(&dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("peterson_barney_1952/u"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Review findings (session 16): 1e308 was printed as a 309-digit number in the messages of
/// numeric options, and the analysis time step of `formants --step-ms` in seconds.
#[test]
fn absurd_numbers_are_printed_short_and_in_the_options_unit() {
    let dir = temp_dir("short-numbers");
    let wav = vowel_wav(&dir);
    for (args, needle) in [
        (vec!["simulate", "--duration", "1e308"], "--duration 1e308"),
        (vec!["simulate", "--f0", "1e308"], "--f0 1e308"),
        (
            vec!["simulate", "--activation", "GGp=1e308"],
            "activation of GGp is 1e308",
        ),
        (
            vec!["formants", s(&wav), "--closed-phase", "1e308"],
            "fraction 1e308",
        ),
        (
            vec!["invert", s(&wav), "--step-ms", "1e308"],
            "--step-ms 1e308",
        ),
        (
            vec!["formants", s(&wav), "--step-ms", "0.01"],
            "time step 0.01 ms: must be in [0.1, 1000] ms",
        ),
    ] {
        let o = vtinv(&args);
        assert_clean_error(&o, needle);
        assert!(String::from_utf8_lossy(&o.stderr).len() < 300);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
