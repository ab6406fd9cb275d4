//! Regression (session-17 API audit): library structs with public fields were trusted by the
//! functions that take them. A speaker edited in code, a short initial shape, a hand-built
//! track with bad times, a target run of absurd length, a k-NN query for more neighbours than
//! points, or an inverse problem with out-of-range indices panicked (index out of bounds,
//! capacity overflow) or tried to allocate terabytes. Each now gives an `Err` that names the
//! field.

mod common;

use vtinv::analysis::{Frame, Track};
use vtinv::codebook::{KdTree, ModelForward};
use vtinv::control::{articulate_at, ControllerSettings, MuscleWorkspace, TargetSequence};
use vtinv::inverse::{invert, InversionSettings, Problem};
use vtinv::model::{Model, Simulator, SimulatorSettings, Speaker};

fn message<T, E: std::fmt::Display>(r: Result<T, E>) -> String {
    match r {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn a_speaker_edited_in_code_is_checked_by_the_model() {
    let mut speaker = Speaker::default_male();
    speaker.tongue.ring_fractions.pop();
    let e = message(Model::new(&speaker));
    assert!(e.contains("ring_fractions"), "{e}");

    let mut speaker = Speaker::default_male();
    speaker.tongue.surface_mid[1][0] = f64::NAN;
    let e = message(Model::new(&speaker));
    assert!(e.contains("surface_mid"), "{e}");

    // A fibre over a ring far outside the mesh: refused before its range is expanded.
    let mut speaker = Speaker::default_male();
    let fibre = speaker
        .muscles
        .iter_mut()
        .flat_map(|m| m.fibres.iter_mut())
        .find(|f| !f.rings.is_empty())
        .expect("a fibre given by rings");
    fibre.rings.push(1 << 40);
    let e = message(Model::new(&speaker));
    assert!(e.contains("ring 1099511627776 is outside the mesh"), "{e}");
}

#[test]
fn a_simulator_refuses_a_shape_of_another_size_and_absurd_steps() {
    let model = Model::new(&Speaker::default_male()).unwrap();
    let rest = model.body.rest.clone();
    let e = message(Simulator::from_positions(
        &model,
        SimulatorSettings::default(),
        &rest[..rest.len() - 1],
    ));
    assert!(e.contains("initial shape has"), "{e}");
    assert!(Simulator::from_positions(&model, SimulatorSettings::default(), &rest).is_ok());
    for step_s in [0.0, 1e-9, 0.5, f64::NAN] {
        let settings = SimulatorSettings {
            step_s,
            ..Default::default()
        };
        let e = message(Simulator::new(&model, settings));
        assert!(e.contains("time step"), "{step_s}: {e}");
    }
}

#[test]
fn a_target_run_of_absurd_length_is_refused_before_it_starts() {
    let speaker = Speaker::default_male();
    let model = Model::new(&speaker).unwrap();
    let ws = MuscleWorkspace::for_model(&model).unwrap();
    let ok =
        TargetSequence::from_toml("[[target]]\ntime_ms = 0\nphone = \"a\"\n", &speaker).unwrap();
    let mut endless = ok.clone();
    endless.hold_s = 1e300;
    let e = message(articulate_at(
        &model,
        &ws,
        &endless,
        ControllerSettings::default(),
        &[0.0],
    ));
    assert!(e.contains("steps"), "{e}");
    let mut never = ok.clone();
    never.hold_s = f64::INFINITY;
    assert!(articulate_at(&model, &ws, &never, ControllerSettings::default(), &[0.0]).is_err());
    let zero_step = ControllerSettings {
        step_s: 0.0,
        ..Default::default()
    };
    let e = message(articulate_at(&model, &ws, &ok, zero_step, &[0.0]));
    assert!(e.contains("time step"), "{e}");
}

#[test]
fn knn_for_more_neighbours_than_points_returns_them_all() {
    let points = [[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]];
    let tree = KdTree::new(&points).unwrap();
    let all = tree.knn(&[0.1, 0.1], usize::MAX);
    assert_eq!(all.len(), 3);
    assert_eq!(all[0].0, 0);
    assert!(KdTree::<0>::new(&[[]]).is_err());
}

fn voiced(time_s: f64) -> Frame {
    Frame {
        time_s,
        f0_hz: Some(120.0),
        voiced: true,
        formants_hz: [Some(600.0), Some(1200.0), Some(2500.0), Some(3500.0)],
        bandwidths_hz: [None; 4],
    }
}

#[test]
fn invert_refuses_bad_frame_times_and_an_inconsistent_problem() {
    let speaker = Speaker::default_male();
    let fw = ModelForward::new(&speaker).unwrap();
    let cb = common::shipped_codebook();
    let problem = Problem::new(&fw, &speaker, &cb).unwrap();
    let settings = InversionSettings::default();
    let quiet = &|_: &str, _: usize, _: usize| {};
    for (times, needle) in [
        (vec![0.0, f64::INFINITY], "finite"),
        (vec![-0.01, 0.0], ">= 0"),
        (vec![0.02, 0.01], "increase"),
        (vec![0.01, 0.01], "increase"),
    ] {
        let track = Track {
            frames: times.into_iter().map(voiced).collect(),
        };
        let e = message(invert(&problem, &track, &settings, quiet));
        assert!(e.contains(needle), "{needle}: {e}");
    }

    let good = Track {
        frames: vec![voiced(0.0)],
    };
    let n = problem.muscle_names.len();
    type Edit = Box<dyn Fn(&mut Problem)>;
    let mut edits: Vec<(Edit, &str)> = vec![
        (
            Box::new(move |p: &mut Problem| p.free.push(n)),
            "free muscles",
        ),
        (
            Box::new(move |p: &mut Problem| p.lower.pop().map(drop).unwrap_or(())),
            "lower and",
        ),
        (
            Box::new(move |p: &mut Problem| p.upper[0] = 2.0),
            "bounds of",
        ),
        (
            Box::new(move |p: &mut Problem| p.antagonists.push((0, n))),
            "antagonist pair",
        ),
        (
            Box::new(move |p: &mut Problem| p.jump_points.push(1000)),
            "jump point",
        ),
        (
            Box::new(move |p: &mut Problem| p.muscle_names.reverse()),
            "muscle_names",
        ),
    ];
    for (edit, needle) in edits.drain(..) {
        let mut bad = Problem::new(&fw, &speaker, &cb).unwrap();
        edit(&mut bad);
        let e = message(invert(&bad, &good, &settings, quiet));
        assert!(e.contains(needle), "{needle}: {e}");
    }
}
