//! Forward-model speed: `cargo bench --bench simulate`.
//!
//! * `dynamics/ggp_sg_1s`: 1 s of GGp + SG activity (a step onset at t = 0, the hardest
//!   case for the step solver) at the default 2 ms step; x real time is 1 s divided by the
//!   reported time.
//! * `dynamics/ggp_sg_1s_reference_solver`: the same with the reference step solver (full
//!   tangent refactorised every iteration, no co-rotation or mirror halving), for the ratio.
//! * `static/ggp_half`: one static equilibrium (GGp = 0.5) from the rest shape.
//! * `tract/area_function_ggp_half`: the area function of that equilibrium on a prebuilt
//!   grid, resampled to the codebook's 40 sections (one codebook entry's geometry);
//!   `tract/grid`: building the grid itself (once per speaker).
//! * `articulate/aiu_1s_with_synthesis`: a 1 s /a/-/i/-/u/ target sequence driven by the
//!   controller, area functions every 10 ms and the synthesis of the sound; x real time is
//!   1 s divided by the reported time.

use criterion::{criterion_group, criterion_main, Criterion};
use vtinv::acoustics::{area_function_of, synthesize, SynthesisSettings};
use vtinv::control::{articulate, ControllerSettings, MuscleWorkspace, TargetSequence};
use vtinv::model::tract::{TractGrid, TractSettings};
use vtinv::model::{
    static_equilibrium, Model, Simulator, SimulatorSettings, Speaker, StaticSettings,
};

fn bench(c: &mut Criterion) {
    let model = Model::default_male();
    let map = model
        .map_from_pairs(&[("GGp".into(), 0.8), ("SG".into(), 0.5)])
        .unwrap();
    let mut group = c.benchmark_group("dynamics");
    group.sample_size(10);
    let one_second = |settings: SimulatorSettings| {
        let mut sim = Simulator::new(&model, settings).unwrap();
        for _ in 0..(1.0 / settings.step_s).round() as usize {
            sim.step(&map).unwrap();
        }
        sim.positions()[0]
    };
    group.bench_function("ggp_sg_1s", |b| {
        b.iter(|| one_second(SimulatorSettings::default()))
    });
    group.bench_function("ggp_sg_1s_reference_solver", |b| {
        b.iter(|| {
            one_second(SimulatorSettings {
                tangent: vtinv::model::forces::Tangent::Full,
                corotate_reused_factor: false,
                mirror_halving: false,
                max_steps_per_factorisation: 0,
                ..Default::default()
            })
        })
    });
    group.finish();
    let half = model.map_from_pairs(&[("GGp".into(), 0.5)]).unwrap();
    let mut group = c.benchmark_group("static");
    group.sample_size(10);
    group.bench_function("ggp_half", |b| {
        b.iter(|| {
            static_equilibrium(&model, &half, None, &StaticSettings::default())
                .unwrap()
                .iterations
        })
    });
    group.finish();
    let shape = static_equilibrium(&model, &half, None, &StaticSettings::default())
        .unwrap()
        .positions;
    let tract_settings = TractSettings::default();
    let grid = TractGrid::new(&model, &tract_settings).unwrap();
    let mut group = c.benchmark_group("tract");
    group.bench_function("area_function_ggp_half", |b| {
        b.iter(|| {
            grid.area_function(&model, &shape, &half)
                .unwrap()
                .resampled(40)
                .1
        })
    });
    group.bench_function("grid", |b| {
        b.iter(|| TractGrid::new(&model, &tract_settings).unwrap().n_lines())
    });
    group.finish();

    let speaker = Speaker::default_male();
    let workspace = MuscleWorkspace::for_model(&model).unwrap();
    let grid = TractGrid::new(&model, &TractSettings::for_speaker(&speaker)).unwrap();
    let sequence =
        TargetSequence::from_phones(&[(0.0, "a"), (0.35, "i"), (0.7, "u")], 0.3, &speaker).unwrap();
    let mut group = c.benchmark_group("articulate");
    group.sample_size(10);
    group.bench_function("aiu_1s_with_synthesis", |b| {
        b.iter(|| {
            let frames = articulate(
                &model,
                &workspace,
                &sequence,
                ControllerSettings::default(),
                5,
            )
            .unwrap();
            let tracts: Vec<_> = frames
                .iter()
                .map(|f| {
                    let shape = grid
                        .area_function(&model, &f.positions, &f.activations)
                        .unwrap();
                    (f.time_s, area_function_of(&shape).unwrap())
                })
                .collect();
            synthesize(
                &tracts,
                &|_| 120.0,
                sequence.end_s(),
                &SynthesisSettings::default(),
            )
            .unwrap()
            .len()
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
