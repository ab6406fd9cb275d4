//! The inversion through the library instead of the CLI: analyse a recording, load the
//! default codebook, invert (static frames only here), and read the estimated tongue dorsum
//! (T3, with its shape uncertainty) and jaw (MNI) with the measured and reproduced formants.
//!
//! ```text
//! cargo run --release --example invert_library -- corpora/vowels/a_fant.wav
//! ```
//!
//! Units as in the JSON output: points in mm in the XRMB frame (origin at the upper incisor
//! tip, x anterior, y up), formants in Hz. `cargo test` builds this file, so it keeps
//! compiling against the library.

use std::path::Path;

use vtinv::analysis::{analyse_wav, AnalysisSettings, ChannelSelect};
use vtinv::codebook::{read, ModelForward};
use vtinv::inverse::{invert, InversionSettings, Problem, Source};
use vtinv::model::Speaker;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let wav = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "corpora/vowels/a_fant.wav".into());
    let (track, _) = analyse_wav(
        Path::new(&wav),
        ChannelSelect::Mix,
        &AnalysisSettings::default(),
    )?;
    // The model of the default speaker and the codebook built for it (the inversion refuses
    // a codebook whose fingerprint is another model's).
    let speaker = Speaker::default_male();
    let forward = ModelForward::new(&speaker)?;
    let codebook = read(Path::new("codebooks/default.vtcb"))?;
    let problem = Problem::new(&forward, &speaker, &codebook)?;
    let settings = InversionSettings {
        dynamic_iterations: 0,
        ..InversionSettings::default()
    };
    let inversion = invert(&problem, &track, &settings, &|_, _, _| {})?;
    println!("time_s  F1 F2 F3 measured -> model (Hz)   T3 (mm) +- uncertainty   MNI (mm)");
    for f in inversion
        .frames
        .iter()
        .filter(|f| f.source == Source::Static)
    {
        let (Some(model), Some(points)) = (&f.formants_model_hz, &f.points_mm) else {
            continue;
        };
        let measured = f
            .formants_measured_hz
            .map(|v| v.map_or(f64::NAN, |x| x.round()));
        // How far the formants leave T3 open (the spread of the codebook shapes that fit as
        // well; `vtinv::inverse::uncertainty`).
        let t3_uncertainty = f
            .uncertainty
            .as_ref()
            .and_then(|u| u.points_mm.get("T3"))
            .copied()
            .unwrap_or(f64::NAN);
        println!(
            "{:.3}  {:?} -> {:?}   {:?} +- {:.1}   {:?}",
            f.time_s,
            &measured[..3],
            model[..3].iter().map(|v| v.round()).collect::<Vec<_>>(),
            points["T3"].map(|v| (v * 10.0).round() / 10.0),
            t3_uncertainty,
            points["MNI"].map(|v| (v * 10.0).round() / 10.0),
        );
    }
    let misfit: Vec<String> = inversion
        .summary
        .mean_formant_error_pct
        .iter()
        .map(|v| v.map_or("-".into(), |x| format!("{x:.1}")))
        .collect();
    println!("mean misfit F1-F4: {} %", misfit.join(" / "));
    Ok(())
}
