//! Targets with an explicit feed-forward activation (`TimedTarget::feedforward`, what the
//! inversion's dynamic re-simulation gives the controller): the controller holds the given
//! pattern and aims at the targets; a run through a target whose feed-forward is a static
//! MAP, with the targets at that MAP's equilibrium, settles on that equilibrium (at a low
//! proportional gain, see `FEEDFORWARD_GAIN`).
//!
//! Targets with a warm start (`TimedTarget::warm_start`, the inversion's static shape at the
//! target instant): the hold's static solves start there, which changes their path, not the
//! run.

use std::sync::Arc;
use vtinv::control::{
    articulate, ControlPoint, ControllerSettings, MuscleWorkspace, PhoneTarget, TargetSequence,
    TimedTarget,
};
use vtinv::model::{static_equilibrium, Model, Speaker, StaticSettings, V3};

/// Largest difference (cm) between runs whose holds started from different shapes: the
/// static solver's update tolerance is 1e-5 cm, so the holds agree far below the 1 mm the
/// controller aims at (measured in session 10 on arctic_a0007's re-simulation: 0.24 um).
const WARM_START_AGREEMENT_CM: f64 = 1e-4;

/// Distance (cm) the run may be from the feed-forward pattern's static control points once
/// settled: 1 mm, the controller's accuracy goal (issue 5).
const SETTLE_TOLERANCE_CM: f64 = 0.1;
/// Proportional gain of this test. At the controller's default gain (4) the run is within
/// 0.7 mm at 0.2 s and then swings by up to 2.6 mm (GGp and IL take turns; measured in
/// session 6), which is why the inversion does not use feed-forward targets by default; at
/// 1 it settles (within 0.6 mm from 0.4 s on, measured).
const FEEDFORWARD_GAIN: f64 = 1.0;

fn sequence(target: PhoneTarget, feedforward: Option<Vec<f64>>) -> TargetSequence {
    TargetSequence {
        targets: vec![TimedTarget {
            time_s: 0.0,
            label: "posture".into(),
            target,
            feedforward,
            warm_start: None,
        }],
        hold_s: 1.0,
    }
}

/// The model, its workspace and a dorsum target (for the refusal tests).
fn dorsum_target() -> (Model, Arc<MuscleWorkspace>, PhoneTarget) {
    let model = Model::new(&Speaker::default_male()).unwrap();
    let ws = MuscleWorkspace::for_model(&model).unwrap();
    let target = PhoneTarget {
        tongue_dorsum: Some([-5.0, 0.5]),
        ..PhoneTarget::default()
    };
    (model, ws, target)
}

#[test]
fn a_feedforward_target_settles_on_its_static_equilibrium() {
    let speaker = Speaker::default_male();
    let model = Model::new(&speaker).unwrap();
    let ws = MuscleWorkspace::for_model(&model).unwrap();
    // An /i/-like posture: the static equilibrium of a MAP the hold solver would not pick
    // (intrinsic muscles on).
    let map = model
        .map_from_pairs(&[
            ("GGp".to_string(), 0.6),
            ("GGm".to_string(), 0.2),
            ("IL".to_string(), 0.3),
            ("TEa".to_string(), 0.3),
        ])
        .unwrap();
    let eq = static_equilibrium(&model, &map, None, &StaticSettings::default()).unwrap();
    let at = |c: ControlPoint| c.position(&model, &eq.positions);
    let target = PhoneTarget {
        tongue_tip: Some(at(ControlPoint::TongueTip)),
        tongue_dorsum: Some(at(ControlPoint::TongueDorsum)),
        jaw: Some(at(ControlPoint::Jaw)),
        lip_rounding: Some(0.0),
    };
    let frames = articulate(
        &model,
        &ws,
        &sequence(target.clone(), Some(map.clone())),
        ControllerSettings {
            proportional_gain: FEEDFORWARD_GAIN,
            ..ControllerSettings::default()
        },
        10,
    )
    .unwrap();
    // Settled: every frame of the last half second within the tolerance.
    for f in frames.iter().filter(|f| f.time_s >= 0.5) {
        for c in ControlPoint::ALL {
            let (p, q) = (c.position(&model, &f.positions), at(c));
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
            assert!(
                d <= SETTLE_TOLERANCE_CM,
                "t {:.2} {}: {d:.3} cm",
                f.time_s,
                c.name()
            );
        }
    }
    let last = frames.last().unwrap();
    for c in ControlPoint::ALL {
        let (p, q) = (c.position(&model, &last.positions), at(c));
        let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
        println!(
            "{}: {:.3} mm from the static equilibrium",
            c.name(),
            10.0 * d
        );
        assert!(d <= SETTLE_TOLERANCE_CM, "{}: {d:.3} cm", c.name());
    }
    // (The feedback may relax muscles below the given pattern: here IL ends near 0, so the
    // settled MAP is another one with the same control points.)
}

#[test]
fn a_feedforward_of_the_wrong_size_or_range_is_refused() {
    let (model, ws, target) = dorsum_target();
    let n = model.muscle_names().len();
    for bad in [vec![0.0; n - 1], vec![1.5; n], vec![f64::NAN; n]] {
        let err = articulate(
            &model,
            &ws,
            &sequence(target.clone(), Some(bad)),
            ControllerSettings::default(),
            10,
        )
        .unwrap_err();
        assert!(err.to_string().contains("feed-forward"), "{err}");
    }
}

#[test]
fn a_warm_started_hold_gives_the_same_run() {
    let speaker = Speaker::default_male();
    let model = Model::new(&speaker).unwrap();
    let ws = MuscleWorkspace::for_model(&model).unwrap();
    // A nearby posture to start from: the static equilibrium of a dorsum-raising MAP.
    let map = model
        .map_from_pairs(&[("GGp".to_string(), 0.5), ("SG".to_string(), 0.2)])
        .unwrap();
    let near = static_equilibrium(&model, &map, None, &StaticSettings::default()).unwrap();
    let target = PhoneTarget {
        tongue_dorsum: Some([-5.0, 0.6]),
        jaw: Some(ControlPoint::Jaw.position(&model, &model.body.rest)),
        ..PhoneTarget::default()
    };
    let run = |warm: Option<Vec<V3>>| {
        let mut seq = sequence(target.clone(), None);
        seq.targets[0].warm_start = warm.map(Arc::new);
        articulate(&model, &ws, &seq, ControllerSettings::default(), 25).unwrap()
    };
    let cold = run(None);
    let warm = run(Some(near.positions.clone()));
    assert_eq!(cold.len(), warm.len());
    let mut largest: f64 = 0.0;
    for (a, b) in cold.iter().zip(&warm) {
        for c in ControlPoint::ALL {
            let (p, q) = (
                c.position(&model, &a.positions),
                c.position(&model, &b.positions),
            );
            largest = largest.max(((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt());
        }
    }
    println!(
        "cold vs warm-started hold: runs differ by {:.2e} cm at most",
        largest
    );
    assert!(largest <= WARM_START_AGREEMENT_CM, "{largest:e} cm");
    // The warm start was used: the static solves began elsewhere, so the runs are not the
    // same bits (a start that was silently ignored would give `largest == 0`).
    assert!(
        largest > 0.0,
        "the warm start changed nothing: was it used?"
    );
}

#[test]
fn a_warm_start_of_the_wrong_size_or_not_finite_is_refused() {
    let (model, ws, target) = dorsum_target();
    let n = model.body.rest.len();
    let mut nan = model.body.rest.clone();
    nan[3].y = f64::NAN;
    for bad in [vec![V3::zeros(); n - 1], nan] {
        let mut seq = sequence(target.clone(), None);
        seq.targets[0].warm_start = Some(Arc::new(bad));
        let err = articulate(&model, &ws, &seq, ControllerSettings::default(), 10).unwrap_err();
        assert!(err.to_string().contains("warm-start"), "{err}");
    }
}
