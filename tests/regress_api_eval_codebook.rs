//! Regression (session-17 API audit of `src/eval/` and `src/codebook/`): public library
//! functions called from Rust with values a caller can pass panicked, hung or tried to
//! allocate gigabytes:
//! - `eval::fixture::xrmb_clock` divided by a zero frame interval (panic) and wrapped its
//!   tick arithmetic for a `start_us` far from the span (a count of 1.8e19);
//! - `eval::synth_txy` allocated one frame per tick however many (trajectory times in µs
//!   instead of s: 5.8e8 frames, an aborted allocation), and wrapped `k + trailing_missing`
//!   (`trailing_missing: usize::MAX` blanked one frame instead of all);
//! - `eval::align_palate` took `AlignSettings::resample_points: usize::MAX` (capacity overflow
//!   panic) and ran any `max_iterations` (with a tolerance of 0: `usize::MAX` iterations);
//! - `codebook::Shard::range` of a shard with `count: 0` (public fields) divided by zero;
//! - `codebook::build` with `chunk_size: usize::MAX` on a shard after the first wrapped the
//!   chunk end below its start (capacity overflow panic);
//! - `eval::run::tongue_outline` indexed a position slice shorter than the model's nodes
//!   (index out of bounds; `Estimate::from_inversion` calls it on `static_positions`).
//!
//! Each now returns the module's error naming the field and the allowed range, or is
//! well-defined (documented).

use vtinv::codebook::toy::ToyModel;
use vtinv::codebook::{build, BuildOptions, SamplingSpec, Shard};
use vtinv::eval::fixture::xrmb_clock;
use vtinv::eval::run::tongue_outline;
use vtinv::eval::{
    align_palate, synth_txy, AlignSettings, FixtureOptions, Pellet, PelletTrack, Point,
};

fn message<T, E: std::fmt::Display>(r: Result<T, E>) -> String {
    match r {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

fn track(times_s: Vec<f64>) -> PelletTrack {
    PelletTrack {
        pellet: Pellet::T1,
        points: vec![Some([0.0, 0.0]); times_s.len()],
        times_s,
    }
}

fn palate() -> Vec<Point> {
    (0..20)
        .map(|i| {
            let x = -0.3 * i as f64;
            [x, 1.0 - 0.02 * x * x]
        })
        .collect()
}

#[test]
fn xrmb_clock_without_a_positive_interval_is_no_clock() {
    assert_eq!(xrmb_clock(0.0, 1.0, 0, None), None);
    assert_eq!(xrmb_clock(0.0, 1.0, -6866, None), None);
    // A first tick far before the span: the count is exact, not wrapped.
    let (start, n) = xrmb_clock(0.0, 1.0, 6866, Some(i64::MIN)).unwrap();
    assert_eq!(start, i64::MIN);
    assert_eq!(n as i128, (1_000_000i128 - i64::MIN as i128) / 6866 + 1);
    // Valid clocks are unchanged.
    assert_eq!(xrmb_clock(0.0, 1.0, 6866, None), Some((0, 146)));
}

#[test]
fn a_fixture_of_absurdly_many_frames_is_refused() {
    // 1e5 "s" (a duration in ms taken for s): 14.6 million frames, 3 GB.
    let e = message(synth_txy(
        &[track(vec![0.0, 1e5])],
        &FixtureOptions::default(),
    ));
    assert!(e.contains("frames") && e.contains("10000000"), "{e}");
    // A start_us far before the trajectories, likewise.
    let opts = FixtureOptions {
        start_us: Some(-100_000_000_000),
        ..Default::default()
    };
    let e = message(synth_txy(&[track(vec![0.0, 1.0])], &opts));
    assert!(e.contains("start_us"), "{e}");
}

#[test]
fn trailing_missing_beyond_the_frame_count_blanks_every_frame() {
    let opts = FixtureOptions {
        trailing_missing: usize::MAX,
        ..Default::default()
    };
    let txy = synth_txy(&[track(vec![0.0, 1.0])], &opts).unwrap();
    assert_eq!(txy.len(), 146);
    assert_eq!(txy.missing_fraction(), 1.0);
}

#[test]
fn align_settings_with_absurd_resample_points_are_refused() {
    let p = palate();
    let s = AlignSettings {
        resample_points: usize::MAX,
        ..Default::default()
    };
    let e = message(align_palate(&p, &p, None, &s));
    assert!(e.contains("resample_points") && e.contains("10000"), "{e}");
}

#[test]
fn align_settings_with_absurd_iterations_are_refused() {
    let p = palate();
    // A tolerance never met: before, every one of the iterations ran (usize::MAX: a hang).
    let s = AlignSettings {
        max_iterations: 1_000_000,
        tolerance_cm: 0.0,
        ..Default::default()
    };
    let e = message(align_palate(&p, &p, None, &s));
    assert!(e.contains("max_iterations") && e.contains("10000"), "{e}");
}

#[test]
fn a_shard_with_no_count_owns_no_entries() {
    assert_eq!(Shard { index: 0, count: 0 }.range(10), 10..10);
    assert_eq!(
        Shard {
            index: u32::MAX,
            count: 3
        }
        .range_grouped(10, 4),
        10..10
    );
    assert_eq!(Shard { index: 1, count: 2 }.range(10), 5..10);
}

#[test]
fn a_build_with_a_huge_chunk_size_is_refused() {
    let dir = std::env::temp_dir().join(format!("vtinv-regress-chunk-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let model = ToyModel::new(4, 8);
    let spec = SamplingSpec::uniform(4);
    let mut opts = BuildOptions::new(1, 10);
    opts.shard = Some(Shard::new(1, 2).unwrap());
    opts.chunk_size = usize::MAX;
    let e = message(build(&model, &spec, &opts, &dir.join("part.vtcb")));
    assert!(e.contains("chunk_size") && e.contains("4294967295"), "{e}");
    // The largest allowed chunk builds the shard as one chunk.
    opts.chunk_size = u32::MAX as usize;
    let r = build(&model, &spec, &opts, &dir.join("part.vtcb")).unwrap();
    assert_eq!((r.entry_start, r.entry_end, r.chunks_total), (5, 10, 1));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn tongue_outline_of_a_short_configuration_is_empty() {
    let model = vtinv::model::Model::default_male();
    let x = &model.body.rest;
    assert!(tongue_outline(&x[..10]).is_empty());
    assert!(!tongue_outline(x).is_empty());
}
