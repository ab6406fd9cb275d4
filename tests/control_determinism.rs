//! Determinism of the controlled model across thread counts: the muscle workspace (one static
//! solve per muscle, in parallel) and an articulation (holds solved concurrently while the
//! model is integrated) are the same to the bit with 1, 2 and 3 worker threads.

mod common;

use common::in_pool;
use vtinv::control::{
    articulate, ControlPoint, ControllerSettings, MuscleWorkspace, TargetSequence,
};
use vtinv::model::{Model, Speaker};

#[test]
fn workspace_and_articulation_do_not_depend_on_the_thread_count() {
    let speaker = Speaker::default_male();
    let model = Model::new(&speaker).unwrap();
    // Several targets, so that several holds are solved concurrently with the integration.
    let seq = TargetSequence::from_phones(
        &[
            (0.0, "a"),
            (0.12, "i"),
            (0.24, "u"),
            (0.36, "e"),
            (0.48, "o"),
        ],
        0.1,
        &speaker,
    )
    .unwrap();
    let run = |threads: usize| {
        in_pool(threads, || {
            let ws = MuscleWorkspace::compute(&model, &ControlPoint::ALL).unwrap();
            let frames = articulate(&model, &ws, &seq, ControllerSettings::default(), 5).unwrap();
            let bits: Vec<u64> = frames
                .iter()
                .flat_map(|f| {
                    f.positions
                        .iter()
                        .flat_map(|p| [p.x, p.y, p.z])
                        .chain(f.activations.iter().copied())
                        .collect::<Vec<f64>>()
                })
                .map(f64::to_bits)
                .collect();
            (serde_json::to_string(&ws).unwrap(), bits)
        })
    };
    let one = run(1);
    assert!(!one.1.is_empty());
    for threads in [2, 3] {
        let other = run(threads);
        assert!(other.0 == one.0, "workspace differs with {threads} threads");
        assert!(
            other.1 == one.1,
            "articulation differs with {threads} threads"
        );
    }
}
