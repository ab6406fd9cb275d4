//! Codebook benchmarks: k-NN query rate over 1M entries (goal >= 10 000 queries/s, k = 20),
//! build throughput with the toy model (driver overhead: sampling, encoding, journal, final
//! file) and with the real model (a 2048-entry build with the default sampling: two
//! warm-start groups of 1024, one per thread of the default rayon pool on two cores).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::hint::black_box;
use vtinv::codebook::sampling::SplitMix64;
use vtinv::codebook::toy::ToyModel;
use vtinv::codebook::{
    build, default_sampling, BuildOptions, FormantIndex, FormantSpace, ForwardModel, ModelForward,
    SamplingSpec,
};
use vtinv::model::Speaker;

fn random_formants(rng: &mut SplitMix64) -> [f64; 3] {
    [
        200.0 + 700.0 * rng.next_f64(),
        700.0 + 1800.0 * rng.next_f64(),
        2200.0 + 1000.0 * rng.next_f64(),
    ]
}

fn knn(c: &mut Criterion) {
    let mut rng = SplitMix64::new(1);
    let n = 1_000_000;
    let entries: Vec<(usize, [f64; 3])> = (0..n).map(|i| (i, random_formants(&mut rng))).collect();
    let t = std::time::Instant::now();
    let index = FormantIndex::from_formants(FormantSpace::default(), entries).unwrap();
    eprintln!(
        "k-d tree over {n} entries built in {:.2} s",
        t.elapsed().as_secs_f64()
    );
    let queries: Vec<[f64; 3]> = (0..1000).map(|_| random_formants(&mut rng)).collect();
    let mut g = c.benchmark_group("knn_1M_k20");
    g.throughput(Throughput::Elements(queries.len() as u64));
    g.sample_size(20);
    g.bench_function("single_thread", |b| {
        b.iter(|| {
            for q in &queries {
                black_box(index.knn(*q, 20));
            }
        })
    });
    g.bench_function("knn_many_rayon", |b| {
        b.iter(|| black_box(index.knn_many(&queries, 20)))
    });
    g.finish();
}

fn build_throughput(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("vtinv-cbbench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let model = ToyModel::new(12, 44);
    let spec = SamplingSpec::uniform(12);
    let n = 20_000u64;
    let out = dir.join("bench.vcb");
    let mut g = c.benchmark_group("build_toy_model");
    g.throughput(Throughput::Elements(n));
    g.sample_size(10);
    g.bench_function("20k_entries", |b| {
        b.iter(|| black_box(build(&model, &spec, &BuildOptions::new(1, n), &out).unwrap()))
    });
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

fn build_real_model(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("vtinv-cbbench-real-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let model = ModelForward::default_male().unwrap();
    let spec = default_sampling(&model.layout(), &Speaker::default_male()).unwrap();
    let n = 2 * vtinv::codebook::forward::WARM_GROUP as u64;
    let out = dir.join("real.vtcb");
    let mut g = c.benchmark_group("build_real_model");
    g.throughput(Throughput::Elements(n));
    g.sample_size(10);
    g.bench_function("2048_entries", |b| {
        b.iter(|| black_box(build(&model, &spec, &BuildOptions::new(1, n), &out).unwrap()))
    });
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, knn, build_throughput, build_real_model);
criterion_main!(benches);
