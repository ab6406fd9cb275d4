//! The initial path's effort prior (`InversionSettings::path_effort_weight`): among
//! candidates that explain a frame equally well, the path takes the one with the least
//! muscular effort; without the prior, ties go to the earlier candidate.

mod common;

use vtinv::analysis::{Frame, Track};
use vtinv::codebook::ModelForward;
use vtinv::inverse::candidates::{best_path, FrameCandidates, Reading};
use vtinv::inverse::{InversionSettings, Problem};
use vtinv::model::Speaker;

fn effort(cb: &vtinv::codebook::Codebook, e: usize) -> f64 {
    cb.entry(e).map.iter().map(|&a| (a as f64).powi(2)).sum()
}

#[test]
fn equal_formant_costs_go_to_the_least_effort() {
    let speaker = Speaker::default_male();
    let fw = ModelForward::new(&speaker).unwrap();
    let cb = common::shipped_codebook();
    let problem = Problem::new(&fw, &speaker, &cb).unwrap();
    // The valid entries of largest and smallest effort.
    let valid: Vec<usize> = (0..cb.len()).filter(|&e| cb.flags(e).is_valid()).collect();
    let most = *valid
        .iter()
        .max_by(|&&a, &&b| effort(&cb, a).total_cmp(&effort(&cb, b)))
        .unwrap();
    let least = *valid
        .iter()
        .min_by(|&&a, &&b| effort(&cb, a).total_cmp(&effort(&cb, b)))
        .unwrap();
    assert!(effort(&cb, most) > effort(&cb, least) + 1.0);
    let frame = Frame {
        time_s: 0.0,
        f0_hz: Some(120.0),
        voiced: true,
        formants_hz: [Some(500.0), Some(1500.0), Some(2500.0), Some(3500.0)],
        bandwidths_hz: [None; 4],
    };
    let track = Track {
        frames: vec![frame],
    };
    let cands = vec![FrameCandidates {
        entries: vec![most, least],
        costs: vec![1e-3, 1e-3],
        readings: vec![Reading::default(); 2],
    }];
    let with = InversionSettings::default();
    assert!(with.path_effort_weight > 0.0);
    assert_eq!(
        best_path(&problem, &track, &cands, &with),
        vec![Some(least)]
    );
    let without = InversionSettings {
        path_effort_weight: 0.0,
        ..InversionSettings::default()
    };
    assert_eq!(
        best_path(&problem, &track, &cands, &without),
        vec![Some(most)]
    );
}
