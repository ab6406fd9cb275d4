//! Regression (session-17 API audit, analysis and acoustics): public functions trusted their
//! inputs. `lpc_roots` sliced its 32-root warm-start buffer eagerly, so any LPC order above
//! 32 panicked; `burg` and `LpcWorkspace::new` allocated for an absurd order before checking
//! it; an area function of a huge section count or length, a resample or spectrum of a huge
//! count, or a ceiling search with a zero step tried to allocate terabytes; samples of
//! |x| ~ 1e200 overflowed the energy sums to inf; a WAV with an empty data chunk gave an empty
//! track to code that needs frames; a spectrogram with more columns than times panicked in
//! `render_tracks_svg`. Each now gives an `Err` that names the field and its range, or, for
//! the bool/String APIs, a refusal or a valid result.

use vtinv::acoustics::{
    self, AreaFunction, Section, TransferSettings, MAX_SECTIONS, MAX_SPECTRUM_POINTS,
    MAX_TRACT_LENGTH_CM,
};
use vtinv::analysis::lpc::{self, LpcWorkspace, MAX_LPC_ORDER};
use vtinv::analysis::plot::{render_tracks_svg, Spectrogram};
use vtinv::analysis::testsignal::write_wav_16bit;
use vtinv::analysis::{
    analyse_samples, analyse_wav, analyse_wav_streaming, AnalysisSettings, CeilingSearch,
    ChannelSelect, Frame, Track, TRACKS,
};

fn message<T, E: std::fmt::Display>(r: Result<T, E>) -> String {
    match r {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

/// A decaying two-resonance signal: something for the LPC to fit.
fn resonances(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| {
            let t = i as f64 / 16000.0;
            (-40.0 * t).exp()
                * ((2.0 * std::f64::consts::PI * 700.0 * t).sin()
                    + 0.5 * (2.0 * std::f64::consts::PI * 1900.0 * t).sin())
                + 1e-3 * ((i * 7919 % 101) as f64 / 101.0 - 0.5)
        })
        .collect()
}

#[test]
fn lpc_roots_of_an_order_above_the_warm_start_buffer_do_not_panic() {
    let x = resonances(800);
    let mut ws = LpcWorkspace::new(40);
    assert!(lpc::burg(&x, 40, &mut ws));
    let mut out = Vec::new();
    // Twice: the second call sees `last_order` of the first (the fallback path).
    for _ in 0..2 {
        lpc::lpc_roots(&mut ws, 16000.0, 50.0, 7950.0, &mut out);
        assert!(!out.is_empty());
        assert!(
            out.iter().any(|c| (c.frequency_hz - 700.0).abs() < 60.0),
            "{out:?}"
        );
    }
    // Up to the documented cap the order works; above it Burg refuses without allocating.
    assert!(lpc::burg(&resonances(400), MAX_LPC_ORDER, &mut ws));
    lpc::lpc_roots(&mut ws, 16000.0, 50.0, 7950.0, &mut out);
    assert!(!out.is_empty());
    assert!(!lpc::burg(&x, MAX_LPC_ORDER + 1, &mut ws));
    assert!(!lpc::burg(&x, 1 << 40, &mut ws));
    assert!(!lpc::weighted_lpc(&x, 1 << 40, 8, &mut ws));
    assert!(!lpc::masked_lpc(&x, 1 << 40, &vec![1.0; x.len()], &mut ws));
    let mut huge = LpcWorkspace::new(1 << 40);
    assert!(lpc::burg(&x, 10, &mut huge));
    // A hand-set predictor above the cap gives no candidates (no order² companion matrix).
    let mut long = vec![0.0; 5000];
    long[0] = 1.0;
    long[4999] = 0.5;
    ws.set_coefficients(&long);
    lpc::lpc_roots(&mut ws, 16000.0, 50.0, 7950.0, &mut out);
    assert!(out.is_empty());
}

#[test]
fn the_analysis_refuses_an_lpc_order_above_the_root_finder() {
    let mut s = AnalysisSettings::default();
    s.formant.num_formants = 20;
    let e = message(s.validate());
    assert!(e.contains("number of formants 20"), "{e}");
    // The largest order the settings allow is within the root finder's cap.
    let mut s = AnalysisSettings::default();
    s.formant.num_formants = 10;
    s.formant.extra_lpc_order = 2;
    s.formant.fallback_order_increase = 10;
    assert!(s.validate().is_ok());
    assert!(s.formant.lpc_order() + s.formant.fallback_order_increase <= MAX_LPC_ORDER);
}

#[test]
fn area_functions_of_absurd_counts_and_lengths_are_refused() {
    let e = message(AreaFunction::uniform_tube(17.5, 3.0, 0));
    assert!(e.contains("empty"), "{e}");
    let e = message(AreaFunction::uniform_tube(17.5, 3.0, 1 << 40));
    assert!(
        e.contains("1099511627776 sections") && e.contains("at most 10000"),
        "{e}"
    );
    let e = message(AreaFunction::uniform_sections(
        0.1,
        &vec![1.0; MAX_SECTIONS + 1],
    ));
    assert!(e.contains("10001 sections"), "{e}");
    assert!(AreaFunction::uniform_sections(0.001, &vec![1.0; MAX_SECTIONS]).is_ok());
    let e = message(AreaFunction::new(vec![Section::new(1e300, 1.0)]));
    assert!(e.contains("length 1e300 cm"), "{e}");
    let e = message(AreaFunction::new(vec![Section::new(1.0, 1e300)]));
    assert!(e.contains("area 1e300 cm^2"), "{e}");
    let e = message(AreaFunction::uniform_sections(90.0, &[1.0; 20]));
    assert!(
        e.contains("total length 1800 cm") && e.contains("at most 1000"),
        "{e}"
    );
    assert!(AreaFunction::uniform_sections(MAX_TRACT_LENGTH_CM / 20.0, &[1.0; 20]).is_ok());
    // Not already refused: non-finite and negative values.
    assert!(AreaFunction::new(vec![Section::new(f64::NAN, 1.0)]).is_err());
    assert!(AreaFunction::new(vec![Section::new(1.0, f64::INFINITY)]).is_err());
    // A side branch is held to the same bounds.
    let af = AreaFunction::uniform_tube(17.5, 3.0, 10).unwrap();
    let branch = acoustics::SideBranch {
        position_cm: 2.0,
        sections: vec![Section::new(1e9, 0.5)],
    };
    let e = message(af.with_side_branch(branch));
    assert!(
        e.contains("side branch 0") && e.contains("length 1e9 cm"),
        "{e}"
    );
}

#[test]
fn resample_and_spectrum_refuse_counts_above_their_caps() {
    let af = AreaFunction::uniform_tube(17.5, 3.0, 10).unwrap();
    let e = message(af.resample(0));
    assert!(e.contains("0 sections"), "{e}");
    let e = message(af.resample(1 << 40));
    assert!(
        e.contains("1099511627776 sections") && e.contains("at most 10000"),
        "{e}"
    );
    assert_eq!(af.resample(MAX_SECTIONS).unwrap().len(), MAX_SECTIONS);
    let s = TransferSettings::default();
    let e = message(acoustics::spectrum(&af, &s, 5000.0, 1 << 40));
    assert!(
        e.contains("1099511627776 points") && e.contains("at most"),
        "{e}"
    );
    let e = message(acoustics::spectrum(
        &af,
        &s,
        5000.0,
        MAX_SPECTRUM_POINTS + 1,
    ));
    assert!(e.contains("points"), "{e}");
    let e = message(acoustics::spectrum(&af, &s, 1e300, 100));
    assert!(e.contains("1e300 Hz"), "{e}");
    assert_eq!(
        acoustics::spectrum(&af, &s, 5000.0, 11)
            .unwrap()
            .freqs_hz
            .len(),
        11
    );
}

#[test]
fn a_ceiling_search_is_validated_by_every_function_that_uses_it() {
    let ok = CeilingSearch::default();
    assert!(ok.validate().is_ok());
    assert_eq!(ok.grid().unwrap().len(), 13);
    let cases = [
        (
            CeilingSearch {
                step_hz: 0.0,
                ..ok.clone()
            },
            "step_hz 0",
        ),
        (
            CeilingSearch {
                step_hz: 1e-300,
                ..ok.clone()
            },
            "at most 1001 ceilings",
        ),
        (
            CeilingSearch {
                lowest_hz: f64::NAN,
                ..ok.clone()
            },
            "lowest_hz NaN",
        ),
        (
            CeilingSearch {
                highest_hz: 4000.0,
                ..ok.clone()
            },
            "highest_hz 4000",
        ),
        (
            CeilingSearch {
                highest_hz: f64::INFINITY,
                ..ok.clone()
            },
            "highest_hz inf",
        ),
        (
            CeilingSearch {
                reference_hz: -1.0,
                ..ok.clone()
            },
            "reference_hz -1",
        ),
        (
            CeilingSearch {
                tolerance: 0.5,
                ..ok.clone()
            },
            "tolerance 0.5",
        ),
        (
            CeilingSearch {
                tolerance: f64::NAN,
                ..ok.clone()
            },
            "tolerance NaN",
        ),
    ];
    for (search, needle) in &cases {
        let e = message(search.validate());
        assert!(e.contains(needle), "{needle}: {e}");
        let e = message(search.grid());
        assert!(e.contains(needle), "{needle}: {e}");
        let e = message(search.within_nyquist(8000.0));
        assert!(e.contains(needle), "{needle}: {e}");
        let e = message(vtinv::analysis::analyse_with_chosen_ceiling(
            &AnalysisSettings::default(),
            search,
            |_| -> Result<Track, _> { panic!("analysed with an invalid search") },
        ));
        assert!(e.contains(needle), "{needle}: {e}");
    }
    // A single ceiling is a valid grid (what `within_nyquist` makes when Nyquist = lowest).
    let single = ok.within_nyquist(4300.0).unwrap();
    assert_eq!(single.grid().unwrap(), vec![4300.0]);
}

#[test]
fn samples_too_large_to_sum_are_refused() {
    let s = AnalysisSettings::default();
    let mut x = resonances(8000);
    x[1234] = 1e200;
    let e = message(analyse_samples(&x, 16000, &s));
    assert!(
        e.contains("sample 1234") && e.contains("1e200") && e.contains("1e100"),
        "{e}"
    );
    x[1234] = -1e101;
    assert!(analyse_samples(&x, 16000, &s).is_err());
    x[1234] = f64::NAN;
    let e = message(analyse_samples(&x, 16000, &s));
    assert!(e.contains("NaN or infinite"), "{e}");
    // Loud but summable audio (a gain mistake, not garbage) is analysed.
    x[1234] = 0.0;
    let loud: Vec<f64> = x.iter().map(|v| v * 1e6).collect();
    assert!(analyse_samples(&loud, 16000, &s).is_ok());
    let e = message(analyse_samples(&[], 16000, &s));
    assert!(e.contains("no samples"), "{e}");
}

#[test]
fn a_wav_with_an_empty_data_chunk_is_an_error_not_an_empty_track() {
    let dir = std::env::temp_dir().join(format!("vtinv-regress-inputs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("empty.wav");
    write_wav_16bit(&path, &[], 16000).unwrap();
    let s = AnalysisSettings::default();
    let e = message(analyse_wav(&path, ChannelSelect::Mix, &s));
    assert!(e.contains("no samples"), "{e}");
    let mut sunk = 0;
    let e = message(analyse_wav_streaming(&path, ChannelSelect::Mix, &s, |_| {
        sunk += 1;
        Ok::<(), vtinv::analysis::AnalysisError>(())
    }));
    assert!(e.contains("no samples") && e.contains("empty.wav"), "{e}");
    assert_eq!(sunk, 0);
    std::fs::remove_dir_all(&dir).ok();
}

fn frame(time_s: f64) -> Frame {
    Frame {
        time_s,
        f0_hz: Some(120.0),
        voiced: true,
        formants_hz: [Some(500.0), Some(1500.0), Some(2500.0), Some(3500.0)],
        bandwidths_hz: [Some(80.0); TRACKS],
    }
}

#[test]
fn degenerate_spectrograms_and_tracks_still_render() {
    let track = Track {
        frames: vec![frame(0.01), frame(0.02)],
    };
    let empty_track = Track::default();
    let spectrograms = [
        // No columns.
        Spectrogram {
            times_s: vec![],
            max_hz: 8000.0,
            power_db: vec![],
        },
        // Columns of no rows.
        Spectrogram {
            times_s: vec![0.01, 0.02],
            max_hz: 8000.0,
            power_db: vec![vec![], vec![]],
        },
        // More columns than times (the panic).
        Spectrogram {
            times_s: vec![0.01],
            max_hz: 8000.0,
            power_db: vec![vec![-10.0; 80]; 3],
        },
        // Times but no columns, and a zero or NaN frequency range.
        Spectrogram {
            times_s: vec![0.01, 0.02],
            max_hz: 0.0,
            power_db: vec![],
        },
        Spectrogram {
            times_s: vec![0.01],
            max_hz: f64::NAN,
            power_db: vec![vec![f64::NAN; 80]],
        },
    ];
    for (k, spec) in spectrograms.iter().enumerate() {
        for t in [&track, &empty_track] {
            let svg = render_tracks_svg(spec, t, "t");
            assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
            // No NaN or infinite coordinates (a note's text may name the bad value).
            let shapes = svg.lines().filter(|l| !l.starts_with("<text"));
            assert!(
                shapes
                    .clone()
                    .all(|l| !l.contains("NaN") && !l.contains("inf")),
                "spectrogram {k}: {svg}"
            );
        }
    }
    let svg = render_tracks_svg(&spectrograms[2], &track, "t");
    assert!(svg.contains("3 columns for 1 times"), "{svg}");
    assert!(
        svg.contains("fill=\"rgb("),
        "the matched column is drawn: {svg}"
    );
    let svg = render_tracks_svg(&spectrograms[4], &track, "t");
    assert!(svg.contains("range NaN Hz: not drawn"), "{svg}");
    let svg = render_tracks_svg(&spectrograms[1], &empty_track, "t");
    assert!(svg.contains("no frames"), "{svg}");
}

#[test]
fn synthesis_settings_check_their_wall_parameters() {
    use vtinv::acoustics::{SynthesisSettings, WallParameters};
    assert!(SynthesisSettings::default().validate().is_ok());
    for wall in [
        WallParameters {
            mass: f64::NAN,
            ..Default::default()
        },
        WallParameters {
            stiffness: -1.0,
            ..Default::default()
        },
    ] {
        let settings = SynthesisSettings {
            wall,
            ..Default::default()
        };
        let e = settings.validate().unwrap_err().to_string();
        assert!(e.contains("wall parameters"), "{e}");
    }
}
