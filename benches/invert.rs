//! Inversion benchmark: `invert` on the shipped recording (corpora/arctic_a0007.wav, 4.0 s)
//! with the default codebook, static stage only and with one dynamic re-simulation; also a
//! 0.5 s vowel. Reported per recording; x real time = audio duration / time per iteration.
//! Goal (issue 7): at least 4x real time on the 2-core machine.

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use vtinv::analysis::{analyse_wav, AnalysisSettings, ChannelSelect};
use vtinv::codebook::{read, ModelForward};
use vtinv::inverse::{invert, InversionSettings, Problem};
use vtinv::model::Speaker;

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let speaker = Speaker::default_male();
    let forward = ModelForward::new(&speaker).unwrap();
    let codebook = read(&root.join("codebooks/default.vtcb")).unwrap();
    let problem = Problem::new(&forward, &speaker, &codebook).unwrap();
    let mut g = c.benchmark_group("invert");
    g.sample_size(10);
    for (name, file) in [
        ("vowel_a_0.5s", "corpora/vowels/a_fant.wav"),
        ("arctic_a0007_4.0s", "corpora/arctic_a0007.wav"),
    ] {
        let path = root.join(file);
        for dynamic in [0, 1] {
            let settings = InversionSettings {
                dynamic_iterations: dynamic,
                ..Default::default()
            };
            // The whole command's work: analysis of the WAV + inversion.
            g.bench_function(format!("{name}_dynamic{dynamic}"), |b| {
                b.iter(|| {
                    let (track, _) =
                        analyse_wav(&path, ChannelSelect::Mix, &AnalysisSettings::default())
                            .unwrap();
                    invert(&problem, &track, &settings, &|_, _, _| {}).unwrap()
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
