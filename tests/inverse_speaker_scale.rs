//! The speaker formant scale estimate (`vtinv::inverse::estimate_formant_scale`) and the
//! note `invert` prints when a recording's formants are far from the model speaker's.
//!
//! A recording of a known factor: arctic_a0007's samples declared at another sample rate
//! play every frequency (formants, F0) times the factor, as a speaker with a tract that much
//! shorter would (to a first approximation: a uniformly scaled tract).

mod common;

use vtinv::analysis::{analyse_samples, AnalysisSettings};
use vtinv::codebook::ModelForward;
use vtinv::inverse::{estimate_formant_scale, InversionSettings, Problem};
use vtinv::model::Speaker;

const RECORDING: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/corpora/arctic_a0007.wav");

/// Relative error allowed of the estimate's ratio to a known factor (measured in session
/// 22: 0.05 % at 0.9, 0.5 % at 1.1, 0.1 % at 1.2, 2.1 % at 1.3).
const FACTOR_TOLERANCE: f64 = 0.03;

fn samples() -> (Vec<f64>, u32) {
    let mut r = hound::WavReader::open(RECORDING).unwrap();
    let rate = r.spec().sample_rate;
    let s = r
        .samples::<i16>()
        .map(|v| v.unwrap() as f64 / 32768.0)
        .collect();
    (s, rate)
}

/// The estimate of a track with the shipped codebook and the default settings.
fn scale_of(track: &vtinv::analysis::Track) -> Option<f64> {
    let speaker = Speaker::default_male();
    let fw = ModelForward::new(&speaker).unwrap();
    let cb = common::shipped_codebook();
    let problem = Problem::new(&fw, &speaker, &cb).unwrap();
    estimate_formant_scale(&problem, track, &InversionSettings::default()).map(|e| e.scale)
}

#[test]
fn the_estimate_follows_a_known_factor() {
    let (samples, rate) = samples();
    let estimate = |factor: f64| {
        let declared = (rate as f64 * factor).round() as u32;
        let track = analyse_samples(&samples, declared, &AnalysisSettings::default()).unwrap();
        scale_of(&track).expect("usable frames")
    };
    let base = estimate(1.0);
    println!("arctic_a0007 as recorded: {base:.3}");
    for factor in [0.9, 1.1, 1.2, 1.3] {
        let e = estimate(factor);
        let ratio = e / base;
        println!("factor {factor}: estimate {e:.3}, ratio {ratio:.4}");
        assert!(
            (ratio / factor - 1.0).abs() <= FACTOR_TOLERANCE,
            "factor {factor}: estimate {e:.3} / {base:.3} = {ratio:.3}"
        );
    }
}

/// A steady vowel the model cannot reach (Fant's /i/ and /u/: every frame beyond the
/// estimator's per-frame cap at every factor) says nothing about the tract length: no
/// estimate, so no note (session 22: both were estimated at the range's lower end, 0.85, and
/// noted as an 18 % longer tract). Fant's /a/, within reach, is estimated near 1.
#[test]
fn a_steady_vowel_out_of_reach_gives_no_estimate() {
    let estimate = |vowel: &str| {
        let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join(format!("corpora/vowels/{vowel}_fant.wav"));
        let (track, _) = vtinv::analysis::analyse_wav(
            &path,
            vtinv::analysis::ChannelSelect::Mix,
            &AnalysisSettings::default(),
        )
        .unwrap();
        scale_of(&track)
    };
    assert_eq!(estimate("i"), None);
    assert_eq!(estimate("u"), None);
    let a = estimate("a").unwrap();
    assert!((a - 1.0).abs() < 0.05, "/a/ estimated at {a}");
}

fn write_wav(path: &std::path::Path, rate: u32) {
    let mut r = hound::WavReader::open(RECORDING).unwrap();
    let spec = hound::WavSpec {
        sample_rate: rate,
        ..r.spec()
    };
    let mut w = hound::WavWriter::create(path, spec).unwrap();
    for s in r.samples::<i16>() {
        w.write_sample(s.unwrap()).unwrap();
    }
    w.finalize().unwrap();
}

#[test]
fn invert_notes_a_voice_far_from_the_model_speaker() {
    let dir = std::env::temp_dir().join(format!("vtinv-speaker-scale-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let shorter = dir.join("shorter_tract.wav");
    write_wav(&shorter, 19200);
    let json = dir.join("shorter.json");
    let run = |wav: &std::path::Path, extra: &[&str]| {
        let mut args = vec![
            "invert",
            wav.to_str().unwrap(),
            "--no-labels",
            "--dynamic-iterations",
            "0",
            "--out",
            json.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let out = common::vtinv(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        (
            String::from_utf8_lossy(&out.stdout).to_string(),
            summary["summary"].clone(),
        )
    };
    // Every frequency x 1.2: the note, with the estimate in the result.
    let (text, summary) = run(&shorter, &[]);
    let estimate = summary["formant_scale_estimate"].as_f64().unwrap();
    assert_eq!(summary["formant_scale"].as_f64(), Some(1.0));
    assert!(estimate > 1.2, "estimate {estimate}");
    assert!(
        text.contains("note: these formants look like those of a vocal tract about")
            && text.contains("shorter than the one assumed")
            && text.contains("--formant-scale auto"),
        "{text}"
    );
    // Normalised: no note, the estimate used.
    let (text, summary) = run(&shorter, &["--formant-scale", "auto"]);
    assert_eq!(summary["formant_scale"].as_f64(), Some(estimate));
    assert!(!text.contains("note: these formants"), "{text}");
    // The shipped recording of a male voice: no note.
    let (text, summary) = run(std::path::Path::new(RECORDING), &[]);
    let male = summary["formant_scale_estimate"].as_f64().unwrap();
    assert!((0.95..1.1).contains(&male), "male estimate {male}");
    assert!(!text.contains("note: these formants"), "{text}");
    // A folder: the note is the file's message in summary.csv, and the file is named at the end.
    let folder = dir.join("corpus");
    std::fs::create_dir_all(&folder).unwrap();
    std::fs::copy(&shorter, folder.join("shorter.wav")).unwrap();
    let out_dir = dir.join("out");
    let o = common::vtinv(&[
        "invert",
        "--dir",
        folder.to_str().unwrap(),
        "--out-dir",
        out_dir.to_str().unwrap(),
        "--dynamic-iterations",
        "0",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("note: the voice of shorter looks far from the model speaker's"),
        "{stdout}"
    );
    let csv = std::fs::read_to_string(out_dir.join("summary.csv")).unwrap();
    assert!(
        csv.contains("these formants look like those of a vocal tract about"),
        "{csv}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
