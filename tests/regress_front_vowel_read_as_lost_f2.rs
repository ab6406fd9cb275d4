//! Regression (session 14): on arctic_a0007, 16 of the 34 /iy/ frames were inverted as rounded
//! vowels (OO at 1). Their measured F2 (2000-2300 Hz) is beyond the model's reach, so no
//! candidate explained them as measured, and the lost-F2 reading of outlier frames (the
//! tracker's F2 and F3 read as the tract's F3 and F4) took entries whose F2 of 1530-1650 Hz
//! lay far from F1, where no tracker loses a formant. The reading now admits only an F2 within
//! `LOST_F2_MAX_SEPARATION_HZ` above F1; a back rounded vowel's lost F2 is still read.

mod common;

use vtinv::analysis::{Frame, Track};
use vtinv::codebook::ModelForward;
use vtinv::inverse::candidates::{frame_candidates, Reading, LOST_F2_MAX_SEPARATION_HZ};

/// Two resonances this close can merge into one measured peak (Hz). Written out here rather
/// than taken from the library, so that a laxer library limit fails this test.
const MERGED_PEAKS_HZ: f64 = 600.0;
use vtinv::inverse::{InversionSettings, Problem};
use vtinv::model::Speaker;

fn frame(formants: [f64; 4]) -> Frame {
    Frame {
        time_s: 0.0,
        f0_hz: Some(120.0),
        voiced: true,
        formants_hz: formants.map(Some),
        bandwidths_hz: [None; 4],
    }
}

#[test]
fn a_front_vowel_is_not_read_as_a_lost_f2_far_from_f1() {
    let speaker = Speaker::default_male();
    let fw = ModelForward::new(&speaker).unwrap();
    let cb = common::shipped_codebook();
    let problem = Problem::new(&fw, &speaker, &cb).unwrap();
    let settings = InversionSettings::default();
    let model_of =
        |e: usize| -> [f64; 4] { std::array::from_fn(|k| cb.entry(e).formants[k] as f64) };
    // An /iy/ frame of arctic_a0007 (t = 1.645 s) and a lost-F2 /o/: F1 450 Hz, the tract's
    // F2 of 850 Hz missed, its F3 and F4 measured as F2 and F3.
    let track = Track {
        frames: vec![
            frame([262.0, 2252.0, 3017.0, 3661.0]),
            frame([450.0, 2400.0, 3300.0, 3900.0]),
        ],
    };
    let cands = frame_candidates(&problem, &track, &settings);
    let lost: Vec<usize> = (0..cands[0].entries.len())
        .filter(|&i| cands[0].readings[i] == Reading::LostF2 && cands[0].costs[i].is_finite())
        .collect();
    for &i in &lost {
        let f = model_of(cands[0].entries[i]);
        assert!(
            f[1] - f[0] <= MERGED_PEAKS_HZ,
            "/iy/ read as a lost F2 of {:.0} Hz above F1 {:.0} Hz",
            f[1],
            f[0]
        );
    }
    // The reading itself is still there for the back vowel it is meant for.
    let back = &cands[1];
    let (best, _) = back
        .costs
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .unwrap();
    assert_eq!(back.readings[best], Reading::LostF2);
    let f = model_of(back.entries[best]);
    assert!(f[1] - f[0] <= MERGED_PEAKS_HZ);
    const { assert!(LOST_F2_MAX_SEPARATION_HZ <= MERGED_PEAKS_HZ) };
    assert!(Reading::LostF2.admits(&[450.0, 850.0, 2400.0, 3300.0]));
    assert!(!Reading::LostF2.admits(&[270.0, 1650.0, 2250.0, 3000.0]));
}
