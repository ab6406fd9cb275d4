//! Palate alignment recovers a known similarity transform.

use vtinv::eval::align::resample_polyline;
use vtinv::eval::{
    align_palate, fit_similarity, point_to_polyline_distance, AlignSettings, Point, Similarity,
};

/// A smooth palate-like arch (cm): from the alveolar ridge back to the soft palate.
fn palate(t: f64) -> Point {
    let x = -0.3 - 4.7 * t;
    let y = 0.4 + 1.1 * (std::f64::consts::PI * t.powf(0.8)).sin() - 0.2 * t;
    [x, y]
}

fn outline(n: usize, warp: impl Fn(f64) -> f64) -> Vec<Point> {
    (0..n)
        .map(|i| palate(warp(i as f64 / (n - 1) as f64)))
        .collect()
}

#[test]
fn fit_similarity_is_exact_on_correspondences() {
    let t = Similarity {
        scale: 0.9,
        rotation_rad: -0.3,
        translation: [0.4, -1.2],
    };
    let src = outline(20, |u| u);
    let dst = t.apply_all(&src);
    let f = fit_similarity(&src, &dst, None).unwrap();
    assert!((f.scale - 0.9).abs() < 1e-12 && (f.rotation_rad + 0.3).abs() < 1e-12);
    assert!((f.translation[0] - 0.4).abs() < 1e-12 && (f.translation[1] + 1.2).abs() < 1e-12);
    let back = f.inverse().apply_all(&dst);
    for (a, b) in back.iter().zip(&src) {
        assert!((a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
    }
    assert!(fit_similarity(&src[..1], &dst[..1], None).is_err());
    assert!(fit_similarity(&[[1.0, 1.0]; 4], &dst[..4], None).is_err());
}

#[test]
fn alignment_recovers_known_transform_within_half_a_millimetre() {
    let truth = Similarity {
        scale: 1.1,
        rotation_rad: 8f64.to_radians(),
        translation: [0.35, -0.22],
    };
    // Model palate: 40 mesh-like nodes; recorded: 23 points of the same arch, sampled
    // differently (denser at the front, as a tracing would be), then transformed.
    let model = outline(40, |u| u);
    let recorded = truth.apply_all(&outline(23, |u| u * u * 0.5 + u * 0.5));
    let a = align_palate(&model, &recorded, None, &AlignSettings::default()).unwrap();
    eprintln!("{a:?}");
    assert!((a.transform.scale - 1.1).abs() < 0.01, "{a:?}");
    assert!((a.transform.rotation_deg() - 8.0).abs() < 0.5, "{a:?}");
    // Every model palate point lands within 0.5 mm of where the true transform puts it.
    for m in resample_polyline(&model, 100) {
        let p = a.transform.apply(m);
        let q = truth.apply(m);
        let err_mm = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt() * 10.0;
        assert!(err_mm < 0.5, "{err_mm} mm");
    }
    assert!(a.rms_residual_mm < 0.2 && a.max_residual_mm < 0.5, "{a:?}");

    // With the pharyngeal wall as extra correspondences.
    let wall: Vec<Point> = vec![[-7.5, 0.5], [-7.7, -2.0], [-7.6, -4.5]];
    let pha_rec = [truth.apply([-7.6, -0.5]), truth.apply([-7.65, -3.5])];
    let b = align_palate(
        &model,
        &recorded,
        Some((&wall, &pha_rec)),
        &AlignSettings::default(),
    )
    .unwrap();
    assert!(b.used_pharynx);
    for m in resample_polyline(&model, 50) {
        let p = b.transform.apply(m);
        let q = truth.apply(m);
        assert!(((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt() * 10.0 < 0.5);
    }
    assert!(
        point_to_polyline_distance(b.transform.apply([-7.6, -0.5]), &[pha_rec[0]]) * 10.0 < 1.0
    );
    // Too few points.
    assert!(align_palate(&model[..2], &recorded, None, &AlignSettings::default()).is_err());
    // Three copies of one point (found by the session-7 audit: accepted with scale 0, every
    // estimate collapsed onto one spot) and an outline a few tenths of a mm long.
    let err = |r: &[Point]| {
        align_palate(&model, r, None, &AlignSettings::default())
            .unwrap_err()
            .to_string()
    };
    assert!(
        err(&[[0.1, 0.2]; 3]).contains("long"),
        "{}",
        err(&[[0.1, 0.2]; 3])
    );
    let tiny: Vec<Point> = recorded
        .iter()
        .map(|p| [p[0] * 0.005, p[1] * 0.005])
        .collect();
    assert!(err(&tiny).contains("long"), "{}", err(&tiny));
    // A palate in the wrong units (mm read as cm: ten times too large) or a quarter of the
    // size: a clear message instead of scores of nothing.
    for f in [10.0, 0.25] {
        let scaled: Vec<Point> = recorded.iter().map(|p| [p[0] * f, p[1] * f]).collect();
        assert!(
            err(&scaled).contains("times the size"),
            "{f}: {}",
            err(&scaled)
        );
    }
    // The accepted range still takes a speaker 40 % larger than the model.
    let larger: Vec<Point> = recorded.iter().map(|p| [p[0] * 1.4, p[1] * 1.4]).collect();
    assert!(align_palate(&model, &larger, None, &AlignSettings::default()).is_ok());
}

#[test]
fn affine_correction_is_fitted_on_the_calibration_window_only() {
    use vtinv::eval::{
        fit_affine, fit_affine_correction, score, Affine, Pellet, PelletTrack, ScoreSettings, Txy,
    };
    let truth = Affine {
        a: [[1.05, 0.1], [-0.05, 0.95]],
        b: [0.2, -0.1],
    };
    let src: Vec<Point> = (0..30)
        .map(|i| [-(i as f64) * 0.2, (i as f64 * 0.7).sin()])
        .collect();
    let dst: Vec<Point> = src.iter().map(|&p| truth.apply(p)).collect();
    let f = fit_affine(&src, &dst).unwrap();
    for i in 0..2 {
        for j in 0..2 {
            assert!((f.a[i][j] - truth.a[i][j]).abs() < 1e-10);
        }
        assert!((f.b[i] - truth.b[i]).abs() < 1e-10);
    }
    assert!(fit_affine(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]], &dst[..3]).is_err());

    // Estimates = truth⁻¹ of the measurement; the measurement is distorted after 1 s, so a fit
    // that used frames beyond the calibration window would not be the identity-like truth.
    let times: Vec<f64> = (0..300).map(|i| i as f64 * 0.006866).collect();
    let mut measured = Txy {
        times_s: times.clone(),
        frames: vec![[None; 8]; times.len()],
    };
    let mut est = Vec::new();
    for p in Pellet::TONGUE {
        let k = p.index() as f64;
        let e: Vec<Option<Point>> = times
            .iter()
            .map(|t| {
                Some([
                    -2.0 - k + 0.4 * (3.0 * t + k).sin(),
                    0.3 * (5.0 * t * (1.0 + 0.1 * k)).cos(),
                ])
            })
            .collect();
        for (i, q) in e.iter().enumerate() {
            let mut m = truth.apply(q.unwrap());
            if times[i] >= 1.0 {
                m[1] += 0.05; // 0.5 mm shift outside the calibration window
            }
            measured.frames[i][p.index()] = Some(m);
        }
        est.push(PelletTrack {
            pellet: p,
            times_s: times.clone(),
            points: e,
        });
    }
    let c = fit_affine_correction(&est, &measured, [0.0, 1.0], &ScoreSettings::default()).unwrap();
    assert!(
        (c.a[0][1] - 0.1).abs() < 1e-9 && (c.b[1] + 0.1).abs() < 1e-9,
        "{c:?}"
    );
    let corrected: Vec<PelletTrack> = est
        .iter()
        .map(|t| PelletTrack {
            points: c.apply_track(&t.points),
            ..t.clone()
        })
        .collect();
    let s = ScoreSettings {
        window_s: Some([1.0, f64::INFINITY]),
        ..ScoreSettings::default()
    };
    let r = score(&corrected, &measured, &s).unwrap();
    for p in &r.pellets {
        assert!(
            p.x.rmse_mm < 1e-6 && (p.y.rmse_mm - 0.5).abs() < 1e-6,
            "{p:?}"
        );
        assert_eq!(p.frames, times.iter().filter(|&&t| t >= 1.0).count());
    }
}

/// Three tasks whose estimates are the measurement under one affine map, except task 2, whose
/// estimate is off by a further 1 mm in y. Leave one task out: tasks 0 and 1 are corrected with
/// a map fitted on a mixture, task 2 with the exact map of the others, so its corrected error is
/// exactly its own extra 1 mm. A fit that also used the scored task would pull that below 1 mm.
#[test]
fn leave_one_task_out_never_fits_on_the_scored_task() {
    use vtinv::eval::{
        leave_one_task_out, Affine, FolderTaskData, Pellet, PelletTrack, ScoreSettings, Txy,
    };
    let truth = Affine {
        a: [[1.02, 0.05], [-0.03, 0.97]],
        b: [0.12, -0.18],
    };
    let times: Vec<f64> = (0..120).map(|i| i as f64 * 0.006866).collect();
    let mut measured = Vec::new();
    let mut estimates = Vec::new();
    for task in 0..3 {
        let mut m = Txy {
            times_s: times.clone(),
            frames: vec![[None; 8]; times.len()],
        };
        let mut est = Vec::new();
        for p in Pellet::TONGUE.iter().copied().chain([Pellet::MNI]) {
            let k = p.index() as f64 + task as f64;
            let e: Vec<Option<Point>> = times
                .iter()
                .map(|t| {
                    Some([
                        -2.0 - 0.8 * k + 0.4 * (3.0 * t + k).sin(),
                        0.3 * (5.0 * t * (1.0 + 0.1 * k)).cos(),
                    ])
                })
                .collect();
            for (i, q) in e.iter().enumerate() {
                let mut q = truth.apply(q.unwrap());
                if task == 2 && p != Pellet::MNI {
                    q[1] -= 0.1;
                }
                m.frames[i][p.index()] = Some(q);
            }
            est.push(PelletTrack {
                pellet: p,
                times_s: times.clone(),
                points: e,
            });
        }
        measured.push(m);
        estimates.push(est);
    }
    let names = ["a", "b", "c"];
    let data: Vec<FolderTaskData<'_>> = (0..3)
        .map(|i| FolderTaskData {
            task: names[i],
            aligned: &estimates[i],
            measured: &measured[i],
        })
        .collect();
    let cv = leave_one_task_out(&data, &ScoreSettings::default()).unwrap();
    assert_eq!(cv.len(), 3);
    let c = &cv[2];
    assert_eq!(c.calibration_tasks, 2);
    assert_eq!(c.calibration_points, 2 * 4 * times.len());
    for (row, want) in c.a.iter().zip(truth.a) {
        assert!(
            (row[0] - want[0]).abs() < 1e-9 && (row[1] - want[1]).abs() < 1e-9,
            "{c:?}"
        );
    }
    let raw = vtinv::eval::score(&estimates[2], &measured[2], &ScoreSettings::default()).unwrap();
    for p in &c.scores.pellets {
        if p.pellet == Pellet::MNI {
            // Not a tongue pellet: scored as it is (uncorrected).
            let q = raw
                .pellets
                .iter()
                .find(|q| q.pellet == Pellet::MNI)
                .unwrap();
            assert!(p == q && p.rmse_mm > 0.5, "{p:?}");
        } else {
            assert!(
                p.x.rmse_mm < 1e-6 && (p.y.rmse_mm - 1.0).abs() < 1e-6,
                "{p:?}"
            );
        }
    }
    // Tasks 0 and 1 are fitted on a mixture that includes task 2: not exact.
    assert!(cv[0].scores.tongue_mean_rmse_mm.unwrap() > 1e-3);
    assert!(leave_one_task_out(&data[..1], &ScoreSettings::default()).is_err());
}

/// Review findings (session 14): a PAL.DAT listed back to front was accepted turned by 180
/// degrees (7 mm residual, no warning), and a bad PHA.DAT was reported as a bad PAL.DAT.
#[test]
fn either_point_order_aligns_and_the_suspect_file_is_named() {
    let truth = Similarity {
        scale: 1.05,
        rotation_rad: 4f64.to_radians(),
        translation: [0.15, -0.1],
    };
    let model = outline(40, |u| u);
    let recorded = truth.apply_all(&outline(23, |u| u));
    let forward = align_palate(&model, &recorded, None, &AlignSettings::default()).unwrap();
    let reversed: Vec<Point> = recorded.iter().rev().cloned().collect();
    let backward = align_palate(&model, &reversed, None, &AlignSettings::default()).unwrap();
    for a in [&forward, &backward] {
        assert!((a.transform.rotation_deg() - 4.0).abs() < 0.5, "{a:?}");
        assert!(a.rms_residual_mm < 0.2, "{a:?}");
    }
    // A palate turned by 60 degrees is in another frame than XRMB's.
    let turned = Similarity {
        rotation_rad: 60f64.to_radians(),
        ..truth
    }
    .apply_all(&outline(23, |u| u));
    let e = align_palate(&model, &turned, None, &AlignSettings::default()).unwrap_err();
    assert!(e.to_string().contains("turned by 60"), "{e}");
    // Two identical pharynx points far away pull the fit off: PHA.DAT is named.
    let wall: Vec<Point> = vec![[-7.5, 0.5], [-7.7, -2.0], [-7.6, -4.5]];
    let pha = [[0.0, 0.0], [0.0, 0.0]];
    let settings = AlignSettings {
        pharynx_weight: 50.0,
        ..AlignSettings::default()
    };
    let text = align_palate(&model, &recorded, Some((&wall, &pha)), &settings)
        .unwrap_err()
        .to_string();
    assert!(
        text.contains("times the size") && text.contains("suspect PHA.DAT"),
        "{text}"
    );
}
