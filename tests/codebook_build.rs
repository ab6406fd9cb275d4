//! Codebook build driver: determinism across shards and thread counts, resume.

mod common;

use common::in_pool;
use std::path::{Path, PathBuf};
use vtinv::codebook::toy::ToyModel;
use vtinv::codebook::{
    build, info, merge, read, BuildOptions, CodebookError, SamplingSpec, Shard, SpeechCentres,
};

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vtinv-cbtest-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn spec(model: &ToyModel) -> SamplingSpec {
    use vtinv::codebook::ForwardModel;
    let layout = model.layout();
    let mut s = SamplingSpec::uniform(layout.muscle_names.len())
        .with_antagonists_by_name(&layout, &[("GGp", "HG"), ("SG", "GGa")])
        .unwrap();
    s.ranges[4] = [0.0, 0.6];
    s.centres = SpeechCentres {
        maps: vec![vec![0.3; 8], vec![0.1, 0.6, 0.2, 0.0, 0.4, 0.2, 0.1, 0.5]],
        fraction: 0.2,
        radius: 0.15,
    };
    s
}

const N: u64 = 1000;

fn opts(seed: u64) -> BuildOptions {
    let mut o = BuildOptions::new(seed, N);
    o.chunk_size = 37; // not a divisor of the shard sizes
    o
}

fn build_sharded(dir: &Path, tag: &str, threads: usize) -> Vec<u8> {
    let model = ToyModel::new(8, 24);
    let sp = spec(&model);
    let mut parts = Vec::new();
    // Build the shards in a scrambled order.
    for i in [2u32, 0, 3, 1] {
        let mut o = opts(42);
        o.shard = Some(Shard::new(i, 4).unwrap());
        let p = dir.join(format!("{tag}-part{i}.vcb"));
        let r = in_pool(threads, || build(&model, &sp, &o, &p)).unwrap();
        assert_eq!(r.entry_start, Shard::new(i, 4).unwrap().range(N).start);
        parts.push(p);
    }
    let out = dir.join(format!("{tag}-merged.vcb"));
    merge(&parts, &out).unwrap();
    std::fs::read(out).unwrap()
}

#[test]
fn sharded_merge_is_byte_identical_to_unsharded_with_1_and_2_threads() {
    let dir = tmp_dir("shards");
    let model = ToyModel::new(8, 24);
    let sp = spec(&model);
    let mut reference = None;
    for threads in [1, 2] {
        let p = dir.join(format!("whole-{threads}.vcb"));
        let r = in_pool(threads, || build(&model, &sp, &opts(42), &p)).unwrap();
        assert_eq!(r.entry_end, N);
        assert_eq!(r.chunks_reused, 0);
        let bytes = std::fs::read(&p).unwrap();
        assert!(!dir.join(format!("whole-{threads}.vcb.partial")).exists());
        match &reference {
            None => reference = Some(bytes),
            Some(b) => assert!(
                b == &bytes,
                "unsharded builds differ between 1 and 2 threads"
            ),
        }
    }
    let reference = reference.unwrap();
    for threads in [1, 2] {
        let merged = build_sharded(&dir, &format!("t{threads}"), threads);
        assert!(
            merged == reference,
            "4 merged shards differ from unsharded ({threads} threads)"
        );
    }
    // Another seed gives another codebook.
    let p = dir.join("other-seed.vcb");
    build(&model, &sp, &opts(43), &p).unwrap();
    assert!(std::fs::read(&p).unwrap() != reference);

    let cb = read(&dir.join("whole-1.vcb")).unwrap();
    assert_eq!(cb.len(), N as usize);
    for e in cb.iter() {
        // Antagonist rule: GGp (2) vs HG (3), SG (4) vs GGa (0) never co-active.
        assert!(e.map[2] == 0.0 || e.map[3] == 0.0);
        assert!(e.map[4] == 0.0 || e.map[0] == 0.0);
        assert!(e.map[4] <= 0.6);
        assert!(e.map.iter().all(|&a| (0.0..=1.0).contains(&a)));
    }
    let inf = info(&dir.join("whole-1.vcb")).unwrap();
    assert_eq!(inf.entries, N);
    assert!(inf.valid_fraction > 0.5 && inf.valid_fraction <= 1.0);
    let f1 = inf.f1_range_hz.unwrap();
    assert!(f1[0] >= 200.0 && f1[1] <= 900.0 && f1[0] < f1[1]);
    let json = serde_json::to_string(&inf).unwrap();
    assert!(json.contains("\"fingerprint\":\"0x"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn resume_keeps_finished_chunks_and_gives_identical_bytes() {
    let dir = tmp_dir("resume");
    let sp = spec(&ToyModel::new(8, 24));
    let reference_path = dir.join("ref.vcb");
    build(&ToyModel::new(8, 24), &sp, &opts(7), &reference_path).unwrap();
    let reference = std::fs::read(&reference_path).unwrap();

    let out = dir.join("cb.vcb");
    let journal = dir.join("cb.vcb.partial");
    let model = ToyModel::new(8, 24);
    let mut o = opts(7);
    o.stop_after_chunks = Some(10);
    let err = in_pool(2, || build(&model, &sp, &o, &out)).unwrap_err();
    assert!(
        matches!(err, CodebookError::Interrupted { chunks_done: 10 }),
        "{err}"
    );
    assert!(
        !out.exists(),
        "an interrupted build must not leave an output file"
    );
    assert!(journal.exists());
    assert_eq!(model.calls(), 10 * 37);

    // Simulate a kill in the middle of a write: cut the journal inside the last chunk.
    let len = std::fs::metadata(&journal).unwrap().len();
    let f = std::fs::OpenOptions::new()
        .write(true)
        .open(&journal)
        .unwrap();
    f.set_len(len - 100).unwrap();
    drop(f);

    let model2 = ToyModel::new(8, 24);
    let mut o = opts(7);
    o.resume = true;
    let r = in_pool(2, || build(&model2, &sp, &o, &out)).unwrap();
    let n_chunks = N.div_ceil(37) as usize;
    assert_eq!(r.chunks_reused, 9);
    assert_eq!(r.journal_records_discarded, 1, "the record cut short");
    assert_eq!(r.chunks_computed, n_chunks - 9);
    assert_eq!(
        model2.calls(),
        N - 9 * 37,
        "finished chunks were recomputed"
    );
    assert!(std::fs::read(&out).unwrap() == reference);
    assert!(!journal.exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn resume_skips_a_corrupted_chunk_and_refuses_foreign_journal() {
    let dir = tmp_dir("resume2");
    let sp = spec(&ToyModel::new(8, 24));
    let reference_path = dir.join("ref.vcb");
    build(&ToyModel::new(8, 24), &sp, &opts(9), &reference_path).unwrap();
    let reference = std::fs::read(&reference_path).unwrap();

    let out = dir.join("cb.vcb");
    let journal = dir.join("cb.vcb.partial");
    let mut o = opts(9);
    o.stop_after_chunks = Some(5);
    build(&ToyModel::new(8, 24), &sp, &o, &out).unwrap_err();
    // Flip one byte near the end (inside the last chunk's payload).
    let mut j = std::fs::read(&journal).unwrap();
    let n = j.len();
    j[n - 50] ^= 0x40;
    std::fs::write(&journal, &j).unwrap();

    let model = ToyModel::new(8, 24);
    let mut o = opts(9);
    o.resume = true;
    let r = build(&model, &sp, &o, &out).unwrap();
    assert_eq!(r.chunks_reused, 4);
    // ... and says so (session 16 review: the damaged record went unmentioned).
    assert_eq!(r.journal_records_discarded, 1);
    assert_eq!(model.calls(), N - 4 * 37);
    assert!(std::fs::read(&out).unwrap() == reference);

    // A journal of another build (other seed) is refused on resume.
    let mut o = opts(9);
    o.stop_after_chunks = Some(2);
    build(&ToyModel::new(8, 24), &sp, &o, &out).unwrap_err();
    let mut o = opts(10);
    o.resume = true;
    let err = build(&ToyModel::new(8, 24), &sp, &o, &out).unwrap_err();
    assert!(
        matches!(err, CodebookError::JournalMismatch { .. }),
        "{err}"
    );
    assert!(err.to_string().contains("different build"));
    // A damaged header of this build's own journal is called damaged (session 16 review:
    // it was reported as another build's).
    let journal = vtinv::codebook::build::journal_path(&out);
    let mut bytes = std::fs::read(&journal).unwrap();
    bytes[30] ^= 0x01; // inside the codebook header it carries
    std::fs::write(&journal, &bytes).unwrap();
    let err = build(&ToyModel::new(8, 24), &sp, &o, &out).unwrap_err();
    assert!(err.to_string().contains("header is damaged"), "{err}");
    // Without --resume the stale journal is simply replaced.
    let r = build(&ToyModel::new(8, 24), &sp, &opts(10), &out).unwrap();
    assert_eq!(r.chunks_reused, 0);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A toy model whose entries depend on their whole group (like warm-started static solves):
/// each result is shifted by the distance from its MAP to the group's first MAP, so a driver
/// that split a group between shards, threads or chunks would change the bytes.
struct GroupedToy {
    toy: ToyModel,
    group: usize,
}

impl vtinv::codebook::ForwardModel for GroupedToy {
    fn layout(&self) -> vtinv::codebook::EntryLayout {
        self.toy.layout()
    }
    fn fingerprint(&self) -> u64 {
        self.toy.fingerprint() ^ self.group as u64
    }
    fn evaluate(&self, map: &[f64]) -> vtinv::codebook::EntryData {
        self.toy.evaluate(map)
    }
    fn group_size(&self) -> usize {
        self.group
    }
    fn evaluate_group(&self, maps: &[Vec<f64>]) -> Vec<vtinv::codebook::EntryData> {
        let first = &maps[0];
        maps.iter()
            .map(|m| {
                let mut d = self.toy.evaluate(m);
                let dist: f64 = m.iter().zip(first).map(|(a, b)| (a - b).abs()).sum();
                d.formants[0] += 10.0 * dist + maps.len() as f64;
                d
            })
            .collect()
    }
}

#[test]
fn grouped_model_shards_own_whole_groups_and_merge_byte_identically() {
    use vtinv::codebook::ForwardModel;
    let dir = tmp_dir("groups");
    let model = GroupedToy {
        toy: ToyModel::new(8, 24),
        group: 7,
    };
    let sp = spec(&model.toy);
    let n = 100u64; // 15 groups, the last one of 2 entries
    let whole = |threads: usize, chunk: usize, name: &str| {
        let mut o = BuildOptions::new(5, n);
        o.chunk_size = chunk; // rounded up to whole groups
        let p = dir.join(name);
        in_pool(threads, || build(&model, &sp, &o, &p)).unwrap();
        std::fs::read(p).unwrap()
    };
    let reference = whole(1, 1, "g-1t.vcb");
    assert!(
        reference == whole(2, 37, "g-2t.vcb"),
        "threads / chunk size"
    );
    assert!(
        reference == whole(2, 7, "g-2t-c7.vcb"),
        "chunk of one group"
    );
    // The groups really matter: the ungrouped model gives other bytes.
    let mut o = BuildOptions::new(5, n);
    o.chunk_size = 37;
    let p = dir.join("ungrouped.vcb");
    build(&model.toy, &sp, &o, &p).unwrap();
    let cb_grouped = read(&dir.join("g-1t.vcb")).unwrap();
    let cb_plain = read(&p).unwrap();
    assert_ne!(
        cb_grouped.entry(1).formants[0],
        cb_plain.entry(1).formants[0]
    );
    // 4 and 20 shards (more shards than groups: some own nothing), built in scrambled order.
    for count in [4u32, 20] {
        let mut parts = Vec::new();
        let mut owned = 0;
        for i in (0..count).rev() {
            let shard = Shard::new(i, count).unwrap();
            let r = shard.range_grouped(n, 7);
            assert!(
                r.start.is_multiple_of(7) && (r.end.is_multiple_of(7) || r.end == n),
                "{r:?}"
            );
            let mut o = BuildOptions::new(5, n);
            o.chunk_size = 10;
            o.shard = Some(shard);
            let p = dir.join(format!("g-{count}-part{i}.vcb"));
            let rep = in_pool(1 + i as usize % 2, || build(&model, &sp, &o, &p)).unwrap();
            assert_eq!((rep.entry_start, rep.entry_end), (r.start, r.end));
            owned += r.end - r.start;
            parts.push(p);
        }
        assert_eq!(owned, n);
        let out = dir.join(format!("g-{count}-merged.vcb"));
        merge(&parts, &out).unwrap();
        assert!(
            std::fs::read(&out).unwrap() == reference,
            "{count} merged shards differ from the unsharded grouped build"
        );
    }
    assert_eq!(model.group_size(), 7);
    std::fs::remove_dir_all(&dir).unwrap();
}
