//! `vtinv invert` end to end: outputs and their format, determinism across thread counts,
//! and bad input (clear message, exit code 2, no output file left behind).

mod common;

use std::path::{Path, PathBuf};

use common::vtinv;
use vtinv::codebook::{self, toy::ToyModel, BuildOptions, SamplingSpec};

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vtinv-invcli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn vowel() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("corpora/vowels/a_fant.wav")
}

fn default_codebook() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("codebooks/default.vtcb")
}

/// Largest relative mesh volume error of an inverted shape (the model's per-mesh constraint
/// keeps it small; measured on arctic_a0007 in session 10: 0.80 % at most, 0.40 % mean).
const MAX_VOLUME_ERROR: f64 = 0.02;

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn outputs_follow_the_documented_format() {
    let dir = temp_dir("format");
    let (out, txy, svg, wav) = (
        dir.join("r.json"),
        dir.join("r.txy"),
        dir.join("r.svg"),
        dir.join("r.wav"),
    );
    let o = vtinv(&[
        "invert",
        s(&vowel()),
        "--out",
        s(&out),
        "--txy",
        s(&txy),
        "--svg",
        s(&svg),
        "--wav",
        s(&wav),
        "--quiet",
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        stdout.contains("voiced") && stdout.contains("mean formant misfit"),
        "{stdout}"
    );
    let r = json(&out);
    assert!(r["version"].is_string() && r["codebook"].is_string());
    let frames = r["frames"].as_array().unwrap();
    assert!(frames.len() > 30);
    let statics: Vec<&serde_json::Value> =
        frames.iter().filter(|f| f["source"] == "static").collect();
    assert!(statics.len() > 20, "{} static frames", statics.len());
    for f in &statics {
        assert!(f["time_s"].is_f64() && f["voiced"] == true);
        assert_eq!(f["formants_measured_hz"].as_array().unwrap().len(), 4);
        assert_eq!(f["formants_model_hz"].as_array().unwrap().len(), 4);
        let acts = f["activations"].as_object().unwrap();
        assert!(acts.contains_key("GGp") && acts.contains_key("OO"));
        for v in acts.values() {
            let a = v.as_f64().unwrap();
            assert!((0.0..=1.0).contains(&a));
        }
        let af = &f["area_function"];
        let n = af["length_cm"].as_array().unwrap().len();
        assert!(n > 10 && af["area_cm2"].as_array().unwrap().len() == n);
        let pts = f["points_mm"].as_object().unwrap();
        for p in ["T1", "T2", "T3", "T4", "MNI", "MNM", "UL", "LL"] {
            let xy = pts[p].as_array().unwrap();
            assert!(xy[0].as_f64().unwrap().is_finite() && xy[1].as_f64().unwrap().is_finite());
        }
        // The shape uncertainty of every output point, over at least the minimum of
        // candidates (README, Inversion → Uncertainty).
        let u = &f["uncertainty"];
        assert!(
            u["candidates"].as_u64().unwrap() as usize
                >= vtinv::inverse::uncertainty::MIN_PLAUSIBLE_CANDIDATES,
            "{u}"
        );
        for p in ["T1", "T2", "T3", "T4", "MNI", "MNM", "UL", "LL"] {
            let v = u["points_mm"][p].as_f64().unwrap();
            assert!(v.is_finite() && v >= 0.0, "{p}: {u}");
        }
        // Shapes stay physiological: volumes within the model's constraint.
        assert!(f["max_volume_error"].as_f64().unwrap() < MAX_VOLUME_ERROR);
        assert!(f["dynamic"]["formants_model_hz"].is_array());
        // The jaw-through-teeth defect is reported, never hidden (0 when the jaw is clear).
        assert!(f["jaw_through_teeth_mm"].as_f64().unwrap() >= 0.0);
    }
    // Frames not inverted from their own formants have no uncertainty; the summary's mean is
    // that of the static frames.
    assert!(frames
        .iter()
        .filter(|f| f["source"] != "static")
        .all(|f| f["uncertainty"].is_null()));
    let mean_u = statics
        .iter()
        .map(|f| {
            ["T1", "T2", "T3", "T4"]
                .iter()
                .map(|p| f["uncertainty"]["points_mm"][p].as_f64().unwrap())
                .sum::<f64>()
                / 4.0
        })
        .sum::<f64>()
        / statics.len() as f64;
    let summary_u = r["summary"]["mean_tongue_uncertainty_mm"].as_f64().unwrap();
    assert!((mean_u - summary_u).abs() < 1e-9, "{mean_u} vs {summary_u}");
    assert!(stdout.contains("shape uncertainty (T1-T4"), "{stdout}");
    // The summary counts those frames.
    let through = statics
        .iter()
        .filter(|f| {
            f["jaw_through_teeth_mm"].as_f64().unwrap()
                > vtinv::inverse::output::JAW_THROUGH_TEETH_REPORT_MM
        })
        .count();
    assert_eq!(
        r["summary"]["jaw_through_teeth_frames"].as_u64().unwrap() as usize,
        through
    );
    // By default the inversion keeps the jaw out of the teeth (README, "Known defect").
    assert_eq!(
        through, 0,
        "{through} static frames with the jaw through the teeth"
    );
    // The re-simulation's jaw is reported, frame by frame and in the summary ...
    let limit = vtinv::inverse::output::JAW_THROUGH_TEETH_REPORT_MM;
    let dynamic_through = frames
        .iter()
        .filter(|f| f["dynamic"]["jaw_through_teeth_mm"].as_f64().unwrap() > limit)
        .count();
    assert_eq!(
        r["summary"]["dynamic_jaw_through_teeth_frames"]
            .as_u64()
            .unwrap() as usize,
        dynamic_through
    );
    // ... and stopped under the teeth (0 of 396 frames; 64 before session 20's stop).
    assert_eq!(
        dynamic_through, 0,
        "{dynamic_through} re-simulated frames with the jaw through the teeth"
    );
    let targets = r["targets"].as_array().unwrap();
    assert!(!targets.is_empty());
    for t in targets {
        assert!(t["time_s"].is_f64() && t["x_mm"].is_f64() && t["y_mm"].is_f64());
        assert!(
            ["tongue_tip", "tongue_dorsum", "jaw"].contains(&t["control_point"].as_str().unwrap())
        );
    }
    // The .txy file is XRMB-readable, at the XRMB frame rate, in the same frame (mm -> cm).
    let t = vtinv::eval::read_txy(&txy).unwrap();
    assert!(t.len() > 50);
    let dt = t.times_s[1] - t.times_s[0];
    assert!((dt - 0.006866).abs() < 1e-9);
    let mid = t.frames[t.len() / 2][vtinv::eval::Pellet::T3.index()].unwrap();
    assert!(mid[0] < -2.0 && mid[0] > -9.0, "T3 x {} cm", mid[0]);
    let picture = std::fs::read_to_string(&svg).unwrap();
    assert!(picture.starts_with("<svg"));
    // The shapes carry their T1-T4 uncertainty as dashed circles (up to four shapes).
    let rings = picture.matches("stroke-dasharray").count();
    assert!(
        (4..=16).contains(&rings) && rings.is_multiple_of(4),
        "{rings} rings"
    );
    let info = vtinv::analysis::probe_wav(&wav).unwrap();
    assert!((info.duration_s() - 0.5).abs() < 0.02);
}

/// `vtinv invert ARGS --out OUT --quiet`, which must succeed; its result JSON with the wall
/// time removed (the one field allowed to differ between runs).
fn invert_result(args: &[&str], out: &Path) -> serde_json::Value {
    let mut full = vec!["invert"];
    full.extend_from_slice(args);
    full.extend_from_slice(&["--out", s(out), "--quiet"]);
    let o = vtinv(&full);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut v = json(out);
    v["summary"]["elapsed_s"] = serde_json::Value::Null;
    v
}

#[test]
fn result_does_not_depend_on_the_thread_count() {
    let dir = temp_dir("threads");
    let mut outs = Vec::new();
    for n in ["1", "2"] {
        let out = dir.join(format!("r{n}.json"));
        let v = invert_result(&[s(&vowel()), "--threads", n], &out);
        outs.push(serde_json::to_string(&v).unwrap());
    }
    assert!(outs[0] == outs[1], "results differ between 1 and 2 threads");
}

/// 1.5 s of the shipped real recording (0.5-2.0 s, voiced speech), written as a WAV.
fn arctic_excerpt(dir: &Path) -> PathBuf {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("corpora/arctic_a0007.wav");
    let mut r = hound::WavReader::open(&src).unwrap();
    let spec = r.spec();
    let rate = spec.sample_rate as usize;
    let samples: Vec<i16> = r.samples::<i16>().map(|v| v.unwrap()).collect();
    let out = dir.join("excerpt.wav");
    let mut w = hound::WavWriter::create(&out, spec).unwrap();
    for &v in &samples[rate / 2..2 * rate] {
        w.write_sample(v).unwrap();
    }
    w.finalize().unwrap();
    out
}

/// On real speech with many refinement blocks and targets: every output byte is the same
/// with 1, 2 and 3 threads (JSON except the wall time, and the .txy), and the estimated
/// activations obey the sampling's physiology (passive muscles off, jaw closers at most
/// `JAW_CLOSER_MAX`, never both muscles of an antagonist pair), with volumes within the
/// constraint.
#[test]
fn real_speech_is_thread_independent_and_physiological() {
    let dir = temp_dir("excerpt");
    let wav = arctic_excerpt(&dir);
    let mut outs = Vec::new();
    for n in ["1", "2", "3"] {
        let (out, txy) = (
            dir.join(format!("r{n}.json")),
            dir.join(format!("r{n}.txy")),
        );
        let v = invert_result(&[s(&wav), "--txy", s(&txy), "--threads", n], &out);
        outs.push((
            serde_json::to_string(&v).unwrap(),
            std::fs::read(&txy).unwrap(),
            v,
        ));
    }
    for k in 1..outs.len() {
        assert!(
            outs[k].0 == outs[0].0,
            "JSON differs: 1 vs {} threads",
            k + 1
        );
        assert!(
            outs[k].1 == outs[0].1,
            ".txy differs: 1 vs {} threads",
            k + 1
        );
    }
    let r = &outs[0].2;
    let cb = codebook::read(&default_codebook()).unwrap();
    let spec =
        codebook::default_sampling(cb.layout(), &vtinv::model::Speaker::default_male()).unwrap();
    let names = &cb.layout().muscle_names;
    let statics: Vec<&serde_json::Value> = r["frames"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["source"] == "static")
        .collect();
    assert!(statics.len() > 50, "{} static frames", statics.len());
    assert!(r["targets"].as_array().unwrap().len() >= 6);
    for f in &statics {
        let acts = f["activations"].as_object().unwrap();
        let a = |i: usize| acts[&names[i]].as_f64().unwrap();
        for (i, [lo, hi]) in spec.ranges.iter().enumerate() {
            assert!(
                (*lo..=*hi).contains(&a(i)),
                "t {}: {} = {} outside [{lo}, {hi}]",
                f["time_s"],
                names[i],
                a(i)
            );
        }
        for &(i, j) in &spec.antagonists {
            assert!(
                a(i) == 0.0 || a(j) == 0.0,
                "t {}: antagonists {} {} and {} {} both active",
                f["time_s"],
                names[i],
                a(i),
                names[j],
                a(j)
            );
        }
        assert!(f["max_volume_error"].as_f64().unwrap() < MAX_VOLUME_ERROR);
    }
    assert!(!spec.antagonists.is_empty() && spec.ranges.iter().any(|r| r[1] < 1.0));
    // The summary's tongue-speed figures are those of the frames it reports: recomputed here
    // from the JSON points (mean T1-T4 displacement between consecutive static frames).
    let frames = r["frames"].as_array().unwrap();
    let point = |f: &serde_json::Value, n: &str| -> [f64; 2] {
        let p = f["points_mm"][n].as_array().unwrap();
        [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()]
    };
    let speeds: Vec<f64> = frames
        .windows(2)
        .filter(|w| w[0]["source"] == "static" && w[1]["source"] == "static")
        .map(|w| {
            let mm = ["T1", "T2", "T3", "T4"]
                .iter()
                .map(|n| {
                    let (a, b) = (point(&w[0], n), point(&w[1], n));
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
                })
                .sum::<f64>()
                / 4.0;
            0.1 * mm / (w[1]["time_s"].as_f64().unwrap() - w[0]["time_s"].as_f64().unwrap())
        })
        .collect();
    assert!(speeds.len() > 50);
    let limit = vtinv::inverse::output::IMPLAUSIBLE_TONGUE_SPEED_CM_S;
    assert_eq!(
        r["summary"]["fast_tongue_transitions"].as_u64().unwrap() as usize,
        speeds.iter().filter(|&&v| v > limit).count()
    );
    let max = speeds.iter().copied().fold(0.0, f64::max);
    let reported = r["summary"]["max_tongue_speed_cm_s"].as_f64().unwrap();
    assert!((reported - max).abs() <= 1e-9 * max, "{reported} vs {max}");
    // Most of the static trajectory moves at speeds a tongue can (session 11, the whole
    // recording: 10 of 187 transitions above 50 cm/s, at most 100 cm/s).
    assert!(
        speeds.iter().filter(|&&v| v > limit).count() * 10 < speeds.len(),
        "{speeds:?}"
    );
}

/// Session-7 audit: a voiced but extremely faint recording (about 1e-41 of full scale)
/// passes the pitch analysis but no frame has formants; the result says so instead of just
/// "0 inverted".
#[test]
fn a_faint_voiced_recording_says_why_nothing_was_inverted() {
    let dir = temp_dir("faint");
    let wav = dir.join("faint.wav");
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: 16000,
        bits_per_sample: 32,
        sample_format: hound::SampleFormat::Float,
    };
    let mut w = hound::WavWriter::create(&wav, spec).unwrap();
    for n in 0..16000 {
        let t = n as f64 / 16000.0;
        // A 120 Hz vowel-like wave, scaled far below anything audible.
        let v = (2.0 * std::f64::consts::PI * 120.0 * t).sin()
            + 0.5 * (2.0 * std::f64::consts::PI * 600.0 * t).sin();
        w.write_sample((v * 1e-41) as f32).unwrap();
    }
    w.finalize().unwrap();
    let o = vtinv(&["invert", s(&wav), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("0 inverted"), "{stdout}");
    assert!(
        stdout.contains("note:") && stdout.contains("nothing to invert"),
        "{stdout}"
    );
}

/// 0.5 s of deterministic white noise at 16 kHz: no voicing anywhere.
fn write_noise_wav(path: &Path) {
    let mut state = 12345u64;
    let noise: Vec<f64> = (0..8000)
        .map(|_| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.5
        })
        .collect();
    vtinv::analysis::testsignal::write_wav_16bit(path, &noise, 16000).unwrap();
}

#[test]
fn an_unvoiced_recording_gives_an_empty_result_with_a_note() {
    let dir = temp_dir("unvoiced");
    let wav = dir.join("noise.wav");
    write_noise_wav(&wav);
    let out = dir.join("r.json");
    let o = vtinv(&["invert", s(&wav), "--out", s(&out), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("no voiced frames"), "{stdout}");
    let r = json(&out);
    assert_eq!(r["summary"]["voiced_frames"], 0);
    assert!(r["frames"]
        .as_array()
        .unwrap()
        .iter()
        .all(|f| f["source"] == "none"));
    assert!(r["targets"].as_array().unwrap().is_empty());
}

fn assert_fails_cleanly(args: &[&str], out: &Path, expect: &str) {
    let _ = std::fs::remove_file(out);
    let o = vtinv(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(
        err.starts_with("error:") && err.contains(expect),
        "{args:?}: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists(), "{args:?} left {out:?} behind");
}

#[test]
fn bad_input_exits_2_without_output() {
    let dir = temp_dir("bad");
    let out = dir.join("r.json");
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/analysis");
    let missing = dir.join("nope.wav");
    assert_fails_cleanly(&["invert", s(&missing), "--out", s(&out)], &out, "nope.wav");
    for (f, expect) in [
        ("empty.wav", "empty"),
        ("text_file.wav", "not a usable WAV"),
    ] {
        let p = data.join(f);
        assert_fails_cleanly(&["invert", s(&p), "--out", s(&out)], &out, expect);
    }
    let v = vowel();
    // Codebooks: missing, truncated, corrupt, built for another model.
    let cb_missing = dir.join("none.vtcb");
    assert_fails_cleanly(
        &[
            "invert",
            s(&v),
            "--codebook",
            s(&cb_missing),
            "--out",
            s(&out),
        ],
        &out,
        "none.vtcb",
    );
    let bytes = std::fs::read(default_codebook()).unwrap();
    // (Named so that the path itself cannot satisfy the expected message.)
    let truncated = dir.join("half.vtcb");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    assert_fails_cleanly(
        &[
            "invert",
            s(&v),
            "--codebook",
            s(&truncated),
            "--out",
            s(&out),
        ],
        &out,
        "truncated codebook",
    );
    let text = dir.join("text.vtcb");
    std::fs::write(&text, "hello").unwrap();
    assert_fails_cleanly(
        &["invert", s(&v), "--codebook", s(&text), "--out", s(&out)],
        &out,
        "codebook",
    );
    let toy = ToyModel::new(22, 40);
    let other = dir.join("other.vtcb");
    codebook::build(
        &toy,
        &SamplingSpec::uniform(22),
        &BuildOptions::new(1, 20),
        &other,
    )
    .unwrap();
    assert_fails_cleanly(
        &["invert", s(&v), "--codebook", s(&other), "--out", s(&out)],
        &out,
        "codebook",
    );
    // Absurd parameters.
    // Each message names what was wrong.
    for (args, expect) in [
        (vec!["--threads", "0"], "--threads"),
        (vec!["--candidates", "0"], "candidates"),
        (vec!["--step-ms", "-5"], "--step-ms"),
        (vec!["--max-formant", "NaN"], "--max-formant"),
        (vec!["--dynamic-iterations", "1000"], "dynamic iterations"),
        (vec!["--closed-phase", "1.5"], "closed-phase"),
        (vec!["--path-effort", "NaN"], "path effort"),
        (vec!["--path-effort", "-1"], "path effort"),
    ] {
        let mut a = vec!["invert", s(&v), "--out", s(&out)];
        a.extend(args.iter());
        assert_fails_cleanly(&a, &out, expect);
    }
}

/// `vtinv invert WAV --dynamic-iterations 0 --out OUT --quiet EXTRA...`.
fn invert_static(wav: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "invert",
        s(wav),
        "--dynamic-iterations",
        "0",
        "--out",
        s(out),
        "--quiet",
    ];
    args.extend_from_slice(extra);
    vtinv(&args)
}

/// `vtinv invert corpora/arctic_a0007.wav --dynamic-iterations 0 --out OUT EXTRA...`, which
/// must succeed: its result and its stdout.
fn invert_arctic_static(out: &Path, extra: &[&str]) -> (serde_json::Value, String) {
    let speech = Path::new(env!("CARGO_MANIFEST_DIR")).join("corpora/arctic_a0007.wav");
    let o = invert_static(&speech, out, extra);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (json(out), String::from_utf8_lossy(&o.stdout).into_owned())
}

#[test]
fn the_jaw_stays_out_of_the_teeth_unless_allowed() {
    // arctic_a0007: with the jaw allowed through the teeth (as the mechanical model lets it),
    // the inversion puts it there in about half of the frames (README, "Known defect").
    let dir = temp_dir("teeth");
    let run = |extra: &[&str], name: &str| invert_arctic_static(&dir.join(name), extra);
    let deepest = |r: &serde_json::Value| -> f64 {
        r["frames"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|f| f["jaw_through_teeth_mm"].as_f64())
            .fold(0.0, f64::max)
    };
    let (kept, kept_out) = run(&[], "kept.json");
    let (allowed, allowed_out) = run(&["--allow-jaw-through-teeth"], "allowed.json");
    // Premise: this recording does drive the unconstrained jaw through the teeth.
    let n_allowed = allowed["summary"]["jaw_through_teeth_frames"]
        .as_u64()
        .unwrap();
    assert!(
        n_allowed > 20,
        "only {n_allowed} frames through the teeth when allowed"
    );
    assert!(deepest(&allowed) > 2.0 && allowed_out.contains("jaw through the upper teeth"));
    // The default keeps it out (within the refinement's slack) and does not warn.
    assert_eq!(kept["summary"]["jaw_through_teeth_frames"], 0);
    assert!(deepest(&kept) <= vtinv::inverse::output::JAW_THROUGH_TEETH_REPORT_MM);
    assert!(
        !kept_out.contains("jaw through the upper teeth"),
        "{kept_out}"
    );
}

/// `--max-formant auto` and `--formant-scale auto` choose within their documented ranges and
/// say what they chose; values that are not numbers, or out of range, are refused.
#[test]
fn automatic_ceiling_and_scale_stay_in_their_ranges() {
    let dir = temp_dir("auto");
    let out = dir.join("r.json");
    let o = vtinv(&[
        "invert",
        s(&vowel()),
        "--max-formant",
        "auto",
        "--formant-scale",
        "auto",
        "--dynamic-iterations",
        "0",
        "--out",
        s(&out),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = json(&out);
    let ceiling = r["analysis_max_formant_hz"].as_f64().unwrap();
    assert!((4300.0..=5500.0).contains(&ceiling), "ceiling {ceiling} Hz");
    let scale = r["summary"]["formant_scale"].as_f64().unwrap();
    let (lo, hi, _) = vtinv::inverse::SCALE_RANGE;
    assert!((lo..=hi).contains(&scale), "scale {scale}");
    for (flag, value, expect) in [
        ("--max-formant", "abc", "--max-formant"),
        ("--max-formant", "-5", "--max-formant"),
        ("--formant-scale", "abc", "--formant-scale"),
        ("--formant-scale", "5", "formant scale"),
    ] {
        assert_fails_cleanly(
            &["invert", s(&vowel()), flag, value, "--out", s(&out)],
            &out,
            expect,
        );
    }
}

/// Regression bounds on the static F1-F3 misfit over arctic_a0007's labelled vowel frames
/// (%): measured 2.9 / 8.5 / 12.3 % in session 12. The goal is 5 %; F2 and F3 are out
/// of the model's reach for this speaker's /iy/, /uw/ and back vowels (README, Inversion →
/// Results), so these bounds only catch a regression.
const MAX_VOWEL_MISFIT_PCT: [f64; 3] = [4.0, 10.0, 14.0];

/// ARPAbet vowels, written out here independently of `vtinv::analysis::labels`.
const VOWELS: [&str; 19] = [
    "aa", "ae", "ah", "ao", "aw", "ax", "axr", "ay", "eh", "er", "ey", "ih", "ix", "iy", "ow",
    "oy", "uh", "uw", "ux",
];

/// The shipped labels beside arctic_a0007.wav are found without being named. Their vowel
/// figures are the mean misfit over the static frames inside vowel segments, recomputed here
/// from the frames of the result.
#[test]
fn labels_beside_the_recording_give_the_vowel_misfit() {
    let dir = temp_dir("labels");
    let segments = dir.join("seg.csv");
    let (r, stdout) = invert_arctic_static(&dir.join("r.json"), &["--segments", s(&segments)]);
    assert!(
        stdout.contains("vowel frames (") && stdout.contains("arctic_a0007.lab"),
        "{stdout}"
    );
    let labelled = &r["summary"]["labelled"];
    assert!(labelled["labels"]
        .as_str()
        .unwrap()
        .ends_with("arctic_a0007.lab"));
    let mut sum = [0.0; 4];
    let mut n = 0;
    for f in r["frames"].as_array().unwrap() {
        let phone = f["phone"].as_str().map(|p| p.to_lowercase());
        if f["source"] != "static" || !phone.is_some_and(|p| VOWELS.contains(&p.as_str())) {
            continue;
        }
        n += 1;
        for (k, acc) in sum.iter_mut().enumerate() {
            let model = f["formants_model_hz"][k].as_f64().unwrap();
            let measured = f["formants_measured_hz"][k].as_f64().unwrap();
            *acc += 100.0 * (model - measured).abs() / measured;
        }
    }
    // Premise: the labels mark most of the sentence's voiced frames as vowels.
    assert!(n > 100, "{n} vowel frames");
    assert_eq!(labelled["vowel_frames"].as_u64().unwrap(), n as u64);
    for (k, acc) in sum.iter().enumerate() {
        let reported = labelled["vowel_mean_formant_error_pct"][k]
            .as_f64()
            .unwrap();
        assert!((reported - acc / n as f64).abs() < 1e-9, "F{}", k + 1);
    }
    assert!(labelled["vowel_dynamic_mean_formant_error_pct"].is_null());
    for (k, bound) in MAX_VOWEL_MISFIT_PCT.iter().enumerate() {
        let misfit = sum[k] / n as f64;
        assert!(misfit <= *bound, "vowel F{} misfit {misfit:.1} %", k + 1);
    }
    // The per-phone list adds up to the static frames that have a phone.
    let per_phone: u64 = labelled["phones"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["frames"].as_u64().unwrap())
        .sum();
    assert_eq!(per_phone, r["summary"]["refined_frames"].as_u64().unwrap());
    // A frame's phone is the label of its time: "see" (1.61-1.75 s), before speech a pause.
    let phone_near = |t: f64| -> String {
        r["frames"]
            .as_array()
            .unwrap()
            .iter()
            .min_by(|a, b| {
                let d = |f: &serde_json::Value| (f["time_s"].as_f64().unwrap() - t).abs();
                d(a).total_cmp(&d(b))
            })
            .unwrap()["phone"]
            .as_str()
            .unwrap()
            .to_string()
    };
    assert_eq!(phone_near(1.70), "iy");
    assert_eq!(phone_near(0.20), "pau");
    // --segments: "see" (iy, 1.61-1.75 s) is measured at the static frame nearest its midpoint
    // within its central half, 1.645-1.715 s (two frames are nearly equally near the midpoint:
    // it is computed as the documented rule does, to the bit).
    let (start, end) = (1.61f64, 1.75f64);
    let mid = 0.5 * (start + end);
    let quarter = 0.25 * (end - start);
    let text = std::fs::read_to_string(&segments).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let row: Vec<&str> = text
        .lines()
        .map(|l| l.split(',').collect::<Vec<_>>())
        .find(|c| c[0] == "iy" && c[2] == "1.6100")
        .expect("a row for the iy of see");
    let col = |name: &str| row[header.iter().position(|h| *h == name).unwrap()];
    let frames = r["frames"].as_array().unwrap();
    let expected = frames
        .iter()
        .filter(|f| f["source"] == "static")
        .filter(|f| (start + quarter..=end - quarter).contains(&f["time_s"].as_f64().unwrap()))
        .min_by(|a, b| {
            let d = |f: &serde_json::Value| (f["time_s"].as_f64().unwrap() - mid).abs();
            d(a).total_cmp(&d(b))
        })
        .unwrap();
    let close = |text: &str, v: &serde_json::Value, tol: f64| {
        (text.parse::<f64>().unwrap() - v.as_f64().unwrap()).abs() <= tol
    };
    assert!(close(col("time_s"), &expected["time_s"], 1e-4));
    assert!(close(
        col("f2_model_hz"),
        &expected["formants_model_hz"][1],
        0.01
    ));
    assert!(close(
        col("f1_measured_hz"),
        &expected["formants_measured_hz"][0],
        0.01
    ));
    assert!(close(col("T3_y_mm"), &expected["points_mm"]["T3"][1], 1e-3));
    assert!(close(col("LL_x_mm"), &expected["points_mm"]["LL"][0], 1e-3));
    assert!(close(
        col("T2_uncertainty_mm"),
        &expected["uncertainty"]["points_mm"]["T2"],
        1e-3
    ));
    let in_segment = frames
        .iter()
        .filter(|f| f["source"] == "static")
        .filter(|f| (1.61..1.75).contains(&f["time_s"].as_f64().unwrap()))
        .count();
    assert_eq!(col("static_frames"), in_segment.to_string());
}

/// The shipped labels as an MFA-style Praat TextGrid (a words tier, then a phones tier in
/// upper case with stress digits on the vowels, pauses as empty intervals), long text format.
fn arctic_textgrid() -> String {
    let lab = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("corpora/arctic_a0007.lab"),
    )
    .unwrap();
    let mut phones = Vec::new();
    let mut start = 0.0f64;
    for line in lab.lines().skip_while(|l| l.trim() != "#").skip(1) {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() != 3 {
            continue;
        }
        let end: f64 = f[0].parse().unwrap();
        let text = match f[2] {
            "pau" => String::new(),
            p if VOWELS.contains(&p) => format!("{}1", p.to_uppercase()),
            p => p.to_uppercase(),
        };
        phones.push((start, end, text));
        start = end;
    }
    let mut out = format!(
        "File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n\nxmin = 0 \nxmax = {start} \n\
         tiers? <exists> \nsize = 2 \nitem []: \n    item [1]:\n        class = \"IntervalTier\" \n\
         \x20       name = \"words\" \n        xmin = 0 \n        xmax = {start} \n        \
         intervals: size = 1 \n        intervals [1]:\n            xmin = 0 \n            \
         xmax = {start} \n            text = \"and you always want to see it\" \n    item [2]:\n\
         \x20       class = \"IntervalTier\" \n        name = \"phones\" \n        xmin = 0 \n\
         \x20       xmax = {start} \n        intervals: size = {} \n",
        phones.len()
    );
    for (j, (a, b, t)) in phones.iter().enumerate() {
        out += &format!(
            "        intervals [{}]:\n            xmin = {a} \n            xmax = {b} \n            \
             text = \"{t}\" \n",
            j + 1
        );
    }
    out
}

/// A Praat TextGrid beside the WAV is found and read like the Festival labels: the same vowel
/// frames and vowel misfit (its pauses are unlabelled intervals, so those frames have no
/// phone); `--tier` picks another tier, and a tier that does not exist is refused before any
/// output.
#[test]
fn a_textgrid_beside_the_recording_gives_the_vowel_misfit_of_the_lab() {
    let dir = temp_dir("textgrid");
    let wav = dir.join("a.wav");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("corpora/arctic_a0007.wav"),
        &wav,
    )
    .unwrap();
    std::fs::write(dir.join("a.TextGrid"), arctic_textgrid()).unwrap();
    let (from_lab, _) = invert_arctic_static(&dir.join("lab.json"), &[]);
    let out = dir.join("grid.json");
    let run = |extra: &[&str]| invert_static(&wav, &out, extra);
    let o = run(&[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    // Its last interval is an empty pause up to the recording's end: no duration warning.
    assert!(!stderr.contains("are they this recording's"), "{stderr}");
    let from_grid = json(&out);
    let (a, b) = (
        &from_lab["summary"]["labelled"],
        &from_grid["summary"]["labelled"],
    );
    assert!(b["labels"].as_str().unwrap().ends_with("a.TextGrid"));
    assert!(a["vowel_frames"].as_u64().unwrap() > 100);
    assert_eq!(a["vowel_frames"], b["vowel_frames"]);
    assert_eq!(
        a["vowel_mean_formant_error_pct"],
        b["vowel_mean_formant_error_pct"]
    );
    // Per phone: the same, less the pauses (gaps in the TextGrid).
    let without_pau: Vec<&serde_json::Value> = a["phones"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["phone"] != "pau")
        .collect();
    let grid_phones: Vec<&serde_json::Value> = b["phones"].as_array().unwrap().iter().collect();
    assert_eq!(without_pau, grid_phones);
    let phone_at = |r: &serde_json::Value, t: f64| -> Option<String> {
        r["frames"]
            .as_array()
            .unwrap()
            .iter()
            .min_by(|x, y| {
                let d = |f: &serde_json::Value| (f["time_s"].as_f64().unwrap() - t).abs();
                d(x).total_cmp(&d(y))
            })
            .and_then(|f| f["phone"].as_str().map(str::to_string))
    };
    assert_eq!(phone_at(&from_grid, 1.70).as_deref(), Some("IY1"));
    assert_eq!(phone_at(&from_grid, 0.20), None);
    // The words tier when asked for: no vowel among its labels.
    let o = run(&["--tier", "words"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(stderr.contains("name no vowel"), "{stderr}");
    assert_eq!(json(&out)["summary"]["labelled"]["vowel_frames"], 0);
    // A tier that is not there: refused, nothing written.
    std::fs::remove_file(&out).unwrap();
    let o = run(&["--tier", "syllables"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("no tier named \"syllables\"") && stderr.contains("\"phones\""),
        "{stderr}"
    );
    assert!(!out.exists());
    // A broken TextGrid only found beside the WAV: a warning, the run goes on without labels.
    std::fs::write(
        dir.join("a.TextGrid"),
        "File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n0\n",
    )
    .unwrap();
    let o = run(&[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("warning: not using") && stderr.contains("a.TextGrid"),
        "{stderr}"
    );
    assert!(json(&out)["summary"].get("labelled").is_none());
    // --tier with no labels at all, and with --no-labels: refused.
    std::fs::remove_file(dir.join("a.TextGrid")).unwrap();
    std::fs::remove_file(&out).unwrap();
    let o = run(&["--tier", "phones"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no labels"));
    let o = run(&["--tier", "phones", "--no-labels"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!out.exists());
}

/// A broken label file named with `--labels` stops the run before any output (the message
/// names it and its line). One only found beside the WAV (it may be a transcript) is left
/// out with a warning; `--no-labels` ignores it. Labels ending far after the recording are
/// refused; a zero-length segment gets no frame in `--segments`.
#[test]
fn broken_labels_are_refused_and_can_be_ignored() {
    let dir = temp_dir("badlabels");
    let wav = dir.join("v.wav");
    std::fs::copy(vowel(), &wav).unwrap();
    let beside = dir.join("v.lab");
    std::fs::write(&beside, "#\n0.1 125 pau\nxyz 125 aa\n").unwrap();
    let out = dir.join("r.json");
    assert_fails_cleanly(
        &["invert", s(&wav), "--labels", s(&beside), "--out", s(&out)],
        &out,
        "v.lab, line 3",
    );
    // The same file only found beside the WAV, or a transcript there: a warning.
    for text in ["#\n0.1 125 pau\nxyz 125 aa\n", "hello world\n"] {
        std::fs::write(&beside, text).unwrap();
        let o = invert_static(&wav, &out, &[]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{stderr}");
        assert!(
            stderr.contains("warning: not using") && stderr.contains("v.lab"),
            "{stderr}"
        );
        assert!(json(&out)["summary"].get("labelled").is_none());
    }
    // Labels of a 4 s recording against this 0.5 s one, or HTK times in 100 ns units.
    let other = dir.join("other.lab");
    std::fs::write(&other, "0.4 125 pau\n4.0 125 aa\n").unwrap();
    assert_fails_cleanly(
        &["invert", s(&wav), "--labels", s(&other), "--out", s(&out)],
        &out,
        "not this recording's",
    );
    std::fs::write(&other, "0 2000000 sil\n2000000 5000000 aa\n").unwrap();
    assert_fails_cleanly(
        &["invert", s(&wav), "--labels", s(&other), "--out", s(&out)],
        &out,
        "START END LABEL",
    );
    assert_fails_cleanly(
        &[
            "invert",
            s(&wav),
            "--labels",
            s(&dir.join("none.lab")),
            "--out",
            s(&out),
        ],
        &out,
        "none.lab",
    );
    assert_fails_cleanly(
        &[
            "invert",
            s(&wav),
            "--labels",
            s(&wav),
            "--no-labels",
            "--out",
            s(&out),
        ],
        &out,
        "--no-labels",
    );
    assert_fails_cleanly(
        &["invert", s(&wav), "--no-labels", "--segments", s(&out)],
        &out,
        "--segments needs phone labels",
    );
    let ignored = invert_result(&[s(&wav), "--no-labels", "--dynamic-iterations", "0"], &out);
    assert!(ignored["summary"].get("labelled").is_none());
    assert!(ignored["frames"][0].get("phone").is_none());
    let good = dir.join("good.lab");
    // A zero-length `ih` at 0.225 s, where a frame could be: it has none.
    std::fs::write(&good, "0.225 125 aa\n0.225 125 ih\n0.5 125 aa\n").unwrap();
    let (svg, segments) = (dir.join("r.svg"), dir.join("seg.csv"));
    let named = invert_result(
        &[
            s(&wav),
            "--labels",
            s(&good),
            "--dynamic-iterations",
            "0",
            "--svg",
            s(&svg),
            "--segments",
            s(&segments),
        ],
        &out,
    );
    let rows: Vec<Vec<String>> = std::fs::read_to_string(&segments)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    assert_eq!(rows.len(), 3);
    assert_eq!((rows[1][0].as_str(), rows[1][4].as_str()), ("ih", "0"));
    assert!(rows[1][5..].iter().all(|v| v.is_empty()), "{:?}", rows[1]);
    assert!(!rows[0][5].is_empty() && !rows[2][5].is_empty());
    // The picture shades the vowel and names it.
    let picture = std::fs::read_to_string(&svg).unwrap();
    assert!(picture.contains("vowels shaded") && picture.contains(">aa</text>"));
    let l = &named["summary"]["labelled"];
    assert_eq!(l["labels"], s(&good));
    assert_eq!(l["vowel_frames"], named["summary"]["refined_frames"]);
    assert_eq!(l["phones"][0]["phone"], "aa");
}

/// The result JSON without its wall time (the only field that differs from run to run).
fn without_wall_time(path: &Path) -> serde_json::Value {
    let mut r = json(path);
    r["summary"]
        .as_object_mut()
        .unwrap()
        .remove("elapsed_s")
        .expect("elapsed_s in the summary");
    r
}

/// `invert --dir`: each WAV of a folder gives the result `invert FILE` gives (labels found
/// beside it, a .lab or a TextGrid), whatever the thread count; a file that is no WAV is
/// skipped with its reason (exit 1, the others written), an unvoiced one is a result with a
/// note; `summary.csv` has a row per file and `segments.csv` the labelled segments of all.
#[test]
fn a_folder_is_inverted_file_by_file() {
    let dir = temp_dir("folder");
    let corpus = dir.join("corpus");
    std::fs::create_dir_all(&corpus).unwrap();
    std::fs::copy(vowel(), corpus.join("a.wav")).unwrap();
    std::fs::write(
        corpus.join("a.lab"),
        "#\n0.1 125 pau\n0.4 125 aa\n0.5 125 pau\n",
    )
    .unwrap();
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("corpora/vowels/i_fant.wav"),
        corpus.join("i.wav"),
    )
    .unwrap();
    std::fs::write(
        corpus.join("i.TextGrid"),
        "File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n\n0\n0.5\n<exists>\n1\n\
         \"IntervalTier\"\n\"phones\"\n0\n0.5\n3\n0\n0.1\n\"\"\n0.1\n0.4\n\"IY1\"\n0.4\n0.5\n\"\"\n",
    )
    .unwrap();
    write_noise_wav(&corpus.join("noise.wav"));
    std::fs::write(corpus.join("broken.wav"), "not a wav\n").unwrap();
    std::fs::write(corpus.join("notes.txt"), "not a recording\n").unwrap();
    // `invert --dir CORPUS --out-dir OUT --dynamic-iterations 0 --quiet EXTRA...`
    let run_with = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "invert",
            "--dir",
            s(&corpus),
            "--out-dir",
            s(out),
            "--dynamic-iterations",
            "0",
            "--quiet",
        ];
        args.extend_from_slice(extra);
        vtinv(&args)
    };
    let run = |out: &Path, threads: &str| run_with(out, &["--threads", threads]);
    let (one, two) = (dir.join("out1"), dir.join("out2"));
    for (out, threads) in [(&one, "1"), (&two, "2")] {
        let o = run(out, threads);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{stderr}");
        assert!(
            stderr.contains("broken.wav skipped") && stderr.contains("not a usable WAV"),
            "{stderr}"
        );
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(
            stdout.contains("3 of 4 files inverted") && stdout.contains("skipped: broken"),
            "{stdout}"
        );
    }
    let mut names: Vec<String> = std::fs::read_dir(&one)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "a.json",
            "i.json",
            "noise.json",
            "segments.csv",
            "summary.csv"
        ]
    );
    for name in ["summary.csv", "segments.csv"] {
        assert_eq!(
            std::fs::read(one.join(name)).unwrap(),
            std::fs::read(two.join(name)).unwrap(),
            "{name} with 1 and 2 threads"
        );
    }
    for stem in ["a", "i", "noise"] {
        let file = format!("{stem}.json");
        assert_eq!(
            without_wall_time(&one.join(&file)),
            without_wall_time(&two.join(&file))
        );
        // The same as inverting the file alone.
        let alone = dir.join(format!("{stem}.alone.json"));
        let wav = corpus.join(format!("{stem}.wav"));
        let o = invert_static(&wav, &alone, &[]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(
            without_wall_time(&one.join(&file)),
            without_wall_time(&alone),
            "{stem}"
        );
    }
    assert_eq!(
        json(&one.join("i.json"))["summary"]["labelled"]["vowel_frames"]
            .as_u64()
            .map(|n| n > 10),
        Some(true)
    );
    // summary.csv: one row per WAV in name order, the vowel figures of the labelled files.
    let summary = std::fs::read_to_string(one.join("summary.csv")).unwrap();
    let rows: Vec<Vec<&str>> = summary.lines().map(|l| l.split(',').collect()).collect();
    let header = &rows[0];
    let col =
        |row: &[&str], name: &str| row[header.iter().position(|h| *h == name).unwrap()].to_string();
    let files: Vec<String> = rows[1..].iter().map(|r| col(r, "file")).collect();
    assert_eq!(files, ["a", "broken", "i", "noise"]);
    let status: Vec<String> = rows[1..].iter().map(|r| col(r, "status")).collect();
    assert_eq!(status, ["ok", "skipped", "ok", "ok"]);
    assert!(col(&rows[2], "message").contains("not a usable WAV"));
    let a = json(&one.join("a.json"));
    assert_eq!(
        col(&rows[1], "vowel_frames"),
        a["summary"]["labelled"]["vowel_frames"].to_string()
    );
    let f2: f64 = col(&rows[1], "f2_error_pct").parse().unwrap();
    assert!((f2 - a["summary"]["mean_formant_error_pct"][1].as_f64().unwrap()).abs() < 0.006);
    let u: f64 = col(&rows[1], "tongue_uncertainty_mm").parse().unwrap();
    assert!((u - a["summary"]["mean_tongue_uncertainty_mm"].as_f64().unwrap()).abs() < 0.006);
    assert_eq!(col(&rows[2], "tongue_uncertainty_mm"), "");
    assert_eq!(col(&rows[1], "formant_scale"), "1.000");
    let estimate: f64 = col(&rows[1], "formant_scale_estimate").parse().unwrap();
    assert!((estimate - a["summary"]["formant_scale_estimate"].as_f64().unwrap()).abs() < 6e-4);
    // The noise file has no usable frame: no estimate, in the CSV and in its JSON.
    assert_eq!(col(&rows[4], "formant_scale_estimate"), "");
    assert!(json(&one.join("noise.json"))["summary"]["formant_scale_estimate"].is_null());
    assert!(rows.iter().all(|r| r.len() == header.len()), "{summary}");
    assert_eq!(col(&rows[4], "voiced_frames"), "0");
    assert!(
        col(&rows[4], "message").contains("no voiced"),
        "{}",
        col(&rows[4], "message")
    );
    // segments.csv: the rows `invert --segments` writes for each labelled file, after its name.
    let segments = std::fs::read_to_string(one.join("segments.csv")).unwrap();
    let alone = dir.join("a.segments.csv");
    let o = invert_static(
        &corpus.join("a.wav"),
        &dir.join("a.seg.json"),
        &["--segments", s(&alone)],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let alone = std::fs::read_to_string(&alone).unwrap();
    let mut expected: Vec<String> = alone.lines().skip(1).map(|l| format!("a,{l}")).collect();
    expected.insert(0, format!("file,{}", alone.lines().next().unwrap()));
    let got: Vec<&str> = segments.lines().take(expected.len()).collect();
    assert_eq!(got, expected);
    // The TextGrid's pauses are gaps: one segment for i.
    assert_eq!(segments.lines().filter(|l| l.starts_with("i,")).count(), 1);
    // Without the broken file: exit 0.
    std::fs::remove_file(corpus.join("broken.wav")).unwrap();
    let o = run(&dir.join("out3"), "2");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // --pictures: the picture `invert --svg` draws.
    let out5 = dir.join("out5");
    let o = run_with(&out5, &["--pictures"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let svg = dir.join("a.svg");
    let o = invert_static(
        &corpus.join("a.wav"),
        &dir.join("a5.json"),
        &["--svg", s(&svg)],
    );
    assert!(o.status.success());
    assert_eq!(
        std::fs::read(out5.join("a.svg")).unwrap(),
        std::fs::read(&svg).unwrap()
    );
    // Without labels anywhere, segments.csv is still written (a header only): no table of an
    // earlier run is left contradicting the new summary.
    let o = run_with(&out5, &["--no-labels"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(out5.join("segments.csv"))
            .unwrap()
            .lines()
            .count(),
        1
    );
    // An output that is an input (a speaker file called a.json in the output folder): refused.
    let speaker = out5.join("a.json");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("src/model/default_speaker.json"),
        &speaker,
    )
    .unwrap();
    let before = std::fs::read(&speaker).unwrap();
    let o = vtinv(&[
        "invert",
        "--dir",
        s(&corpus),
        "--out-dir",
        s(&out5),
        "--speaker",
        s(&speaker),
        "--quiet",
    ]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("overwrite an input"));
    assert_eq!(std::fs::read(&speaker).unwrap(), before);
    // --tier is for the TextGrids: i's lacks "words" and is skipped; a's .lab is read as it
    // is; noise has no labels.
    let out4 = dir.join("out4");
    let o = run_with(&out4, &["--tier", "words"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("i.wav skipped") && stderr.contains("no tier named \"words\""),
        "{stderr}"
    );
    let summary = std::fs::read_to_string(out4.join("summary.csv")).unwrap();
    let status: Vec<&str> = summary
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap())
        .collect();
    assert_eq!(status, ["ok", "skipped", "ok"]);
    assert_eq!(
        without_wall_time(&out4.join("a.json")),
        without_wall_time(&one.join("a.json"))
    );
}

/// `invert --dir` refuses what cannot work before any output: a folder without WAVs, an output
/// folder that is a file, two WAVs with one stem, single-file options; nothing is written.
#[test]
fn a_folder_run_refuses_bad_input_before_any_output() {
    let dir = temp_dir("folderbad");
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let out = dir.join("out");
    let refused = |args: &[&str], expect: &str| {
        let o = vtinv(args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(expect), "{args:?}: {stderr}");
        assert!(!out.exists(), "{args:?} left {}", out.display());
    };
    refused(
        &["invert", "--dir", s(&empty), "--out-dir", s(&out)],
        "no .wav file",
    );
    refused(
        &[
            "invert",
            "--dir",
            s(&dir.join("missing")),
            "--out-dir",
            s(&out),
        ],
        "cannot read the folder",
    );
    let corpus = dir.join("corpus");
    std::fs::create_dir_all(&corpus).unwrap();
    std::fs::copy(vowel(), corpus.join("a.wav")).unwrap();
    let file = dir.join("file.txt");
    std::fs::write(&file, "x").unwrap();
    let o = vtinv(&["invert", "--dir", s(&corpus), "--out-dir", s(&file)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("is not a folder"));
    // `invert --dir CORPUS --out-dir OUT EXTRA...`
    let folder_run = |extra: &[&str], expect: &str| {
        let mut args = vec!["invert", "--dir", s(&corpus), "--out-dir", s(&out)];
        args.extend_from_slice(extra);
        refused(&args, expect);
    };
    folder_run(&["--out", "r.json"], "cannot be used with '--out");
    folder_run(&[s(&vowel())], "cannot be used");
    refused(&["invert", "--dir", s(&corpus)], "--out-dir");
    // Every file fails: an error, and the output folder made for the run is removed again,
    // with the parents it made.
    std::fs::write(corpus.join("a.wav"), "broken").unwrap();
    folder_run(&["--quiet"], "no file of");
    let deep = dir.join("new/deep/o");
    let o = vtinv(&[
        "invert",
        "--dir",
        s(&corpus),
        "--out-dir",
        s(&deep),
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!dir.join("new").exists());
    std::fs::copy(vowel(), corpus.join("a.wav")).unwrap();
    if std::fs::write(corpus.join("a.WAV"), "x").is_ok()
        && corpus.join("a.WAV") != corpus.join("a.wav")
    {
        let names = std::fs::read_dir(&corpus).unwrap().count();
        if names == 2 {
            folder_run(&[], "would both be written");
        }
    }
}

/// `invert --dir` names a file's outputs by the bytes of its name, UTF-8 or not.
#[cfg(unix)]
#[test]
fn a_folder_keeps_file_names_that_are_not_utf8() {
    use std::os::unix::ffi::OsStrExt;
    let dir = temp_dir("folderbytes");
    let corpus = dir.join("corpus");
    std::fs::create_dir_all(&corpus).unwrap();
    let name = std::ffi::OsStr::from_bytes(b"v\xff.wav");
    if std::fs::copy(vowel(), corpus.join(name)).is_err() {
        return; // A file system that refuses such names has nothing to test.
    }
    let out = dir.join("out");
    let o = vtinv(&[
        "invert",
        "--dir",
        s(&corpus),
        "--out-dir",
        s(&out),
        "--dynamic-iterations",
        "0",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out
        .join(std::ffi::OsStr::from_bytes(b"v\xff.json"))
        .is_file());
}
