//! k-d tree search equals brute force; formant index on a built codebook.

use proptest::prelude::*;
use vtinv::codebook::search::{bark, FormantScale};
use vtinv::codebook::toy::ToyModel;
use vtinv::codebook::{
    brute_force_knn, build, read, BuildOptions, FormantIndex, FormantSpace, KdTree, SamplingSpec,
};

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn kd_tree_equals_brute_force(
        pts in prop::collection::vec(prop::array::uniform3(-50i32..50), 1..600),
        queries in prop::collection::vec(prop::array::uniform3(-60.0f64..60.0), 1..10),
        k in 1usize..40,
    ) {
        // Integer coordinates (scaled) make exact ties common.
        let pts: Vec<[f64; 3]> = pts.iter().map(|p| [p[0] as f64 * 0.5, p[1] as f64, p[2] as f64 * 0.25]).collect();
        let tree = KdTree::new(&pts).unwrap();
        for q in &queries {
            prop_assert_eq!(tree.knn(q, k), brute_force_knn(&pts, q, k));
        }
    }
}

#[test]
fn kd_tree_handles_non_finite_and_edge_cases() {
    let pts = vec![[0.0, 0.0], [f64::NAN, 1.0], [1.0, 1.0], [1.0, 1.0]];
    let t = KdTree::new(&pts).unwrap();
    assert_eq!(t.len(), 3);
    let r = t.knn(&[1.0, 1.0], 10);
    assert_eq!(r.iter().map(|x| x.0).collect::<Vec<_>>(), vec![2, 3, 0]);
    assert_eq!(r, brute_force_knn(&pts, &[1.0, 1.0], 10));
    assert!(t.knn(&[f64::NAN, 0.0], 3).is_empty());
    assert!(t.knn(&[0.0, 0.0], 0).is_empty());
    let empty: KdTree<2> = KdTree::new(&[]).unwrap();
    assert!(empty.knn(&[0.0, 0.0], 3).is_empty());
}

#[test]
fn formant_index_on_codebook_matches_brute_force_and_skips_invalid() {
    let dir = std::env::temp_dir().join(format!("vtinv-cbsearch-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("cb.vcb");
    build(
        &ToyModel::new(6, 12),
        &SamplingSpec::uniform(6),
        &BuildOptions::new(3, 3000),
        &p,
    )
    .unwrap();
    let cb = read(&p).unwrap();
    let space = FormantSpace::default();
    let idx = FormantIndex::new(&cb, space).unwrap();
    let n_valid = cb.iter().filter(|e| e.flags.is_valid()).count();
    assert!(
        n_valid < cb.len(),
        "toy model should produce some invalid entries"
    );
    assert_eq!(idx.len(), n_valid);
    // Brute force in the same space over the valid entries.
    let (ids, pts): (Vec<usize>, Vec<[f64; 3]>) = cb
        .iter()
        .enumerate()
        .filter(|(_, e)| e.flags.is_valid())
        .map(|(i, e)| {
            let f = [
                e.formants[0] as f64,
                e.formants[1] as f64,
                e.formants[2] as f64,
            ];
            (i, space.point(f).unwrap())
        })
        .unzip();
    let queries = [
        [300.0, 2200.0, 2900.0],
        [700.0, 1200.0, 2500.0],
        [500.0, 1500.0, 2600.0],
    ];
    let many = idx.knn_many(&queries, 20);
    for (q, m) in queries.iter().zip(&many) {
        let got = idx.knn(*q, 20);
        assert_eq!(&got, m);
        let want: Vec<(usize, f64)> = brute_force_knn(&pts, &space.point(*q).unwrap(), 20)
            .into_iter()
            .map(|(i, d)| (ids[i], d))
            .collect();
        assert_eq!(got, want);
        assert!(got.iter().all(|(i, _)| cb.entry(*i).flags.is_valid()));
    }
    assert!(idx.knn([0.0, 1000.0, 2000.0], 5).is_empty());
    // Coverage of formant targets.
    let targets = [("i", 270.0, 2290.0), ("a", 730.0, 1090.0)];
    let cov = vtinv::codebook::target_coverage(&cb, &targets);
    assert_eq!(cov.len(), targets.len(), "one coverage row per target");
    for (c, t) in cov.iter().zip(&targets) {
        assert_eq!((c.name.as_str(), c.f1_hz, c.f2_hz), *t);
        let best = c
            .best_entry
            .unwrap_or_else(|| panic!("{}: no best entry in a codebook with valid ones", c.name));
        let e = cb.entry(best);
        assert!(e.flags.is_valid());
        let brute = cb
            .iter()
            .filter(|e| e.flags.is_valid())
            .map(|e| {
                let (g1, g2) = (e.formants[0] as f64, e.formants[1] as f64);
                ((g1 - c.f1_hz) / c.f1_hz)
                    .abs()
                    .max(((g2 - c.f2_hz) / c.f2_hz).abs())
            })
            .fold(f64::INFINITY, f64::min);
        assert!((c.worst_error_pct() - 100.0 * brute).abs() < 1e-9);
    }
    // Bark of 1 kHz is about 8.5.
    assert!((bark(1000.0) - 8.527).abs() < 0.01);
    let log = FormantSpace {
        scale: FormantScale::Log,
        weights: [1.0, 1.0, 1.0],
    };
    assert!((log.point([1000.0, 1000.0, 1000.0]).unwrap()[0] - 1000f64.ln()).abs() < 1e-12);
    std::fs::remove_dir_all(&dir).unwrap();
}
