//! Scoring and synthetic fixtures.

use std::path::PathBuf;
use vtinv::eval::{
    outline_distances, read_pal, read_pha, read_txy, resample_track, score, score_pooled,
    synth_txy, write_fixture, FixtureOptions, Pellet, PelletTrack, ScoreSettings,
};

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vtinv-score-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Smooth synthetic trajectories (cm) sampled every 5 ms for 1 s.
fn tracks(offset: [f64; 2]) -> Vec<PelletTrack> {
    let times: Vec<f64> = (0..=200).map(|i| i as f64 * 0.005).collect();
    Pellet::ALL
        .iter()
        .enumerate()
        .map(|(k, &p)| PelletTrack {
            pellet: p,
            times_s: times.clone(),
            points: times
                .iter()
                .map(|t| {
                    let w = 2.0 + k as f64;
                    Some([
                        -1.0 - 0.8 * k as f64 + 0.3 * (w * t).sin() + offset[0],
                        0.5 * (1.3 * w * t + k as f64).cos() + offset[1],
                    ])
                })
                .collect(),
        })
        .collect()
}

fn opts() -> FixtureOptions {
    FixtureOptions {
        leading_missing: 5,
        trailing_missing: 3,
        dropout_probability: 0.04,
        seed: 11,
        ..FixtureOptions::default()
    }
}

#[test]
fn identical_trajectories_score_zero_rmse_and_r_one() {
    let t = tracks([0.0, 0.0]);
    let measured = synth_txy(&t, &opts()).unwrap();
    let r = score(&t, &measured, &ScoreSettings::default()).unwrap();
    assert_eq!(r.pellets.len(), 8);
    for p in &r.pellets {
        assert!(
            p.x.rmse_mm < 1e-9 && p.y.rmse_mm < 1e-9 && p.mean_distance_mm < 1e-9,
            "{p:?}"
        );
        assert!((p.x.r.unwrap() - 1.0).abs() < 1e-9 && (p.y.r.unwrap() - 1.0).abs() < 1e-9);
        assert!(
            p.frames < measured.len() - 8,
            "missing frames must be skipped"
        );
    }
    assert!((r.mean_r.unwrap() - 1.0).abs() < 1e-9);
    assert!(r.tongue_mean_rmse_mm.unwrap() < 1e-9);
    let json = serde_json::to_string(&r).unwrap();
    assert!(json.contains("\"pellet\":\"T1\""));
}

#[test]
fn known_offset_gives_rmse_equal_to_offset() {
    let measured = synth_txy(&tracks([0.0, 0.0]), &opts()).unwrap();
    // 1.5 mm in x, -2 mm in y.
    let est = tracks([0.15, -0.2]);
    let r = score(&est, &measured, &ScoreSettings::default()).unwrap();
    for p in &r.pellets {
        assert!((p.x.rmse_mm - 1.5).abs() < 1e-6, "{p:?}");
        assert!((p.y.rmse_mm - 2.0).abs() < 1e-6, "{p:?}");
        assert!((p.x.bias_mm - 1.5).abs() < 1e-6 && (p.y.bias_mm + 2.0).abs() < 1e-6);
        assert!((p.mean_distance_mm - 2.5).abs() < 1e-6 && (p.rmse_mm - 2.5).abs() < 1e-6);
        assert!((p.x.r.unwrap() - 1.0).abs() < 1e-9);
    }
}

#[test]
fn no_extrapolation_and_time_offset() {
    let full = tracks([0.0, 0.0]);
    let measured = synth_txy(&full, &FixtureOptions::default()).unwrap();
    // An estimate covering only 0.2-0.4 s.
    let part: Vec<PelletTrack> = full
        .iter()
        .map(|t| {
            let keep: Vec<usize> = (0..t.times_s.len())
                .filter(|&i| (40..=80).contains(&i))
                .collect();
            PelletTrack {
                pellet: t.pellet,
                times_s: keep.iter().map(|&i| t.times_s[i]).collect(),
                points: keep.iter().map(|&i| t.points[i]).collect(),
            }
        })
        .collect();
    let r = score(&part[..1], &measured, &ScoreSettings::default()).unwrap();
    let inside = measured
        .times_s
        .iter()
        .filter(|&&t| (0.2..=0.4).contains(&t))
        .count();
    assert_eq!(r.pellets[0].frames, inside);
    let rs = resample_track(&part[0], &[0.1, 0.2, 0.3, 0.45]);
    assert!(rs[0].is_none() && rs[1].is_some() && rs[2].is_some() && rs[3].is_none());
    // An estimate entirely outside the recording cannot be scored.
    let s = ScoreSettings {
        time_offset_s: 5.0,
        ..ScoreSettings::default()
    };
    assert!(score(&part[..1], &measured, &s).is_err());
}

#[test]
fn fixture_files_round_trip_with_gaps() {
    let dir = tmp_dir("fixture");
    let t = tracks([0.0, 0.0]);
    let palate = vec![[-0.3, 0.4], [-1.5, 1.2], [-3.0, 1.4], [-4.5, 0.9]];
    let pha = [[-8.0, -1.0], [-8.2, -4.0]];
    let paths = write_fixture(&dir, &t, &palate, Some(&pha), &opts()).unwrap();
    let txy = read_txy(&paths.txy).unwrap();
    // Equal to the synthesised frames up to the micrometre rounding of the file.
    let synth = synth_txy(&t, &opts()).unwrap();
    assert_eq!(txy.len(), synth.len());
    for (a, b) in txy.frames.iter().zip(&synth.frames) {
        for (p, q) in a.iter().zip(b) {
            match (p, q) {
                (Some(p), Some(q)) => {
                    assert!((p[0] - q[0]).abs() <= 0.5e-4 && (p[1] - q[1]).abs() <= 0.5e-4)
                }
                (None, None) => {}
                _ => panic!("missing pattern differs"),
            }
        }
    }
    for (a, b) in txy.times_s.iter().zip(&synth.times_s) {
        assert!((a - b).abs() < 1e-12);
    }
    assert_eq!(txy.len(), 146); // 0 .. 1 s every 6866 us
    assert!(txy
        .times_s
        .windows(2)
        .all(|w| ((w[1] - w[0]) - 0.006866).abs() < 1e-9));
    for k in (0..5).chain(txy.len() - 3..txy.len()) {
        assert!(txy.frames[k].iter().all(|p| p.is_none()));
    }
    let missing_inner = txy.frames[5..txy.len() - 3]
        .iter()
        .flatten()
        .filter(|p| p.is_none())
        .count();
    let total_inner = (txy.len() - 8) * 8;
    let frac = missing_inner as f64 / total_inner as f64;
    assert!(frac > 0.01 && frac < 0.08, "dropout fraction {frac}");
    assert_eq!(read_pal(&paths.pal).unwrap(), palate);
    assert_eq!(read_pha(paths.pha.as_ref().unwrap()).unwrap(), pha);
    // Another seed, other dropouts.
    let other = synth_txy(&t, &FixtureOptions { seed: 12, ..opts() }).unwrap();
    assert!(other.frames != synth.frames);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn pellet_to_outline_distance() {
    let t = tracks([0.0, 0.0]);
    let measured = synth_txy(&t, &FixtureOptions::default()).unwrap();
    // An outline 1 mm above every tongue pellet (a horizontal segment per frame over T1-T4).
    let times: Vec<f64> = t[0].times_s.clone();
    let outlines: Vec<Vec<[f64; 2]>> = (0..times.len())
        .map(|i| {
            let mut o = Vec::new();
            for p in Pellet::TONGUE {
                let q = t[p.index()].points[i].unwrap();
                o.push([q[0] - 0.01, q[1] + 0.1]);
                o.push([q[0] + 0.01, q[1] + 0.1]);
            }
            o
        })
        .collect();
    let only_t1: Vec<Vec<[f64; 2]>> = outlines.iter().map(|o| o[..2].to_vec()).collect();
    let d = outline_distances(
        &measured,
        &[Pellet::T1],
        &times,
        &only_t1,
        &ScoreSettings::default(),
    )
    .unwrap();
    assert_eq!(d.len(), 1);
    // Interpolated outlines are within interpolation error of 1 mm.
    assert!((d[0].mean_mm - 1.0).abs() < 0.05, "{:?}", d[0]);
    assert!(d[0].max_mm < 1.2);
}

#[test]
fn end_to_end_fixture_align_and_score() {
    use vtinv::eval::{align_palate, AlignSettings, Similarity};
    let dir = tmp_dir("e2e");
    // "Model" speaker: palate arch and pellet trajectories in the model frame.
    let model_palate: Vec<[f64; 2]> = (0..40)
        .map(|i| {
            let t = i as f64 / 39.0;
            [
                -0.3 - 4.7 * t,
                0.4 + 1.1 * (std::f64::consts::PI * t.powf(0.8)).sin() - 0.2 * t,
            ]
        })
        .collect();
    let model_tracks = tracks([0.0, 0.0]);
    // The "recorded" speaker is the model scaled, rotated and moved.
    let truth = Similarity {
        scale: 0.92,
        rotation_rad: (-6f64).to_radians(),
        translation: [0.25, 0.1],
    };
    let recorded_tracks: Vec<PelletTrack> = model_tracks
        .iter()
        .map(|t| PelletTrack {
            points: truth.apply_track(&t.points),
            ..t.clone()
        })
        .collect();
    let tracing: Vec<[f64; 2]> = model_palate
        .iter()
        .step_by(3)
        .map(|&p| truth.apply(p))
        .collect();
    let wall = [[-7.6, -0.5], [-7.65, -3.5]];
    let pha = [truth.apply(wall[0]), truth.apply(wall[1])];
    let paths = write_fixture(&dir, &recorded_tracks, &tracing, Some(&pha), &opts()).unwrap();

    let measured = read_txy(&paths.txy).unwrap();
    let pal = read_pal(&paths.pal).unwrap();
    let pha_read = read_pha(paths.pha.as_ref().unwrap()).unwrap();
    let a = align_palate(
        &model_palate,
        &pal,
        Some((&wall, &pha_read)),
        &AlignSettings::default(),
    )
    .unwrap();
    for &p in &model_palate {
        let (q, r) = (a.transform.apply(p), truth.apply(p));
        assert!(((q[0] - r[0]).powi(2) + (q[1] - r[1]).powi(2)).sqrt() * 10.0 < 0.5);
    }
    let aligned: Vec<PelletTrack> = model_tracks
        .iter()
        .map(|t| PelletTrack {
            points: a.transform.apply_track(&t.points),
            ..t.clone()
        })
        .collect();
    let r = score(&aligned, &measured, &ScoreSettings::default()).unwrap();
    assert!(r.tongue_mean_rmse_mm.unwrap() < 0.3, "{r:?}");
    assert!(r.tongue_mean_r.unwrap() > 0.99, "{r:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A pellet that does not move has no correlation, also when resampling leaves rounding-level
/// wiggles on it (session-7 audit: r came out "-0.000" for some still pellets and "-" for
/// others, and the noise entered the mean r).
#[test]
fn still_series_have_no_correlation() {
    use vtinv::eval::score::pearson;
    let moving: Vec<f64> = (0..50).map(|i| (i as f64 * 0.3).sin()).collect();
    let still = vec![-4.2; 50];
    let wiggly: Vec<f64> = (0..50)
        .map(|i| -4.2 * (1.0 + if i % 2 == 0 { 1e-16 } else { -1e-16 }))
        .collect();
    assert_eq!(pearson(&moving, &still), None);
    assert_eq!(pearson(&wiggly, &moving), None);
    // A small real movement (1 um on a 4 cm coordinate) still counts.
    let small: Vec<f64> = moving.iter().map(|v| -4.2 + 1e-4 * v).collect();
    let r = pearson(&small, &moving).unwrap();
    assert!((r - 1.0).abs() < 1e-9, "{r}");
}

/// One task pooled is that task's own score, pellet by pellet.
#[test]
fn pooling_one_task_gives_its_own_scores() {
    let measured = synth_txy(&tracks([0.0, 0.0]), &opts()).unwrap();
    let est = tracks([0.15, -0.2]);
    let settings = ScoreSettings::default();
    let one = score(&est, &measured, &settings).unwrap();
    let pooled = score_pooled(&[(&est, &measured)], &settings).unwrap();
    assert_eq!(pooled.tasks, 1);
    assert_eq!(pooled.pellets, one.pellets);
    assert_eq!(pooled.tongue_mean_r, one.tongue_mean_r);
    assert_eq!(pooled.tongue_mean_rmse_mm, one.tongue_mean_rmse_mm);
}

/// An estimate that stays at each task's mean position has no r within a task, but follows
/// the pellet from task to task. Two tasks, the same motion shifted by ±0.5 cm in x: pooled,
/// r_x = sqrt(B / (B + W)) with the between-task variance B = 0.25 cm² and the within-task
/// variance W; the RMSE is the within-task spread sqrt(W).
#[test]
fn pooled_r_counts_the_differences_between_tasks() {
    let base = tracks([0.0, 0.0]);
    let t1: Vec<PelletTrack> = base
        .iter()
        .filter(|t| t.pellet == Pellet::T1)
        .cloned()
        .collect();
    let shifted = |dx: f64| -> Vec<PelletTrack> {
        t1.iter()
            .map(|t| PelletTrack {
                points: t
                    .points
                    .iter()
                    .map(|p| p.map(|p| [p[0] + dx, p[1]]))
                    .collect(),
                ..t.clone()
            })
            .collect()
    };
    let exact = FixtureOptions::default();
    let (a, b) = (shifted(-0.5), shifted(0.5));
    let (ma, mb) = (
        synth_txy(&a, &exact).unwrap(),
        synth_txy(&b, &exact).unwrap(),
    );
    let xs = |m: &vtinv::eval::Txy| -> Vec<f64> {
        m.frames
            .iter()
            .filter_map(|f| f[Pellet::T1.index()])
            .map(|p| p[0])
            .collect()
    };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (xa, xb) = (xs(&ma), xs(&mb));
    assert_eq!(xa.len(), xb.len());
    // The estimate: constant at the task's mean, over the measured span.
    let constant = |m: &vtinv::eval::Txy, x: f64| -> Vec<PelletTrack> {
        vec![PelletTrack {
            pellet: Pellet::T1,
            times_s: m.times_s.clone(),
            points: vec![Some([x, 0.0]); m.len()],
        }]
    };
    let (ea, eb) = (constant(&ma, mean(&xa)), constant(&mb, mean(&xb)));
    let settings = ScoreSettings::default();
    // Within a task the constant estimate has no correlation.
    assert_eq!(score(&ea, &ma, &settings).unwrap().pellets[0].x.r, None);
    let pooled = score_pooled(&[(&ea, &ma), (&eb, &mb)], &settings).unwrap();
    let within = |v: &[f64]| {
        let m = mean(v);
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64
    };
    let w = 0.5 * (within(&xa) + within(&xb));
    let between = 0.25 * (mean(&xb) - mean(&xa)).powi(2);
    assert!((between - 0.25).abs() < 1e-6, "{between}");
    let p = &pooled.pellets[0];
    assert_eq!(p.frames, 2 * xa.len());
    let expected_r = (between / (between + w)).sqrt();
    assert!(
        (p.x.r.unwrap() - expected_r).abs() < 1e-9,
        "{:?} vs {expected_r}",
        p.x.r
    );
    assert!(
        (p.x.rmse_mm - 10.0 * w.sqrt()).abs() < 1e-9,
        "{}",
        p.x.rmse_mm
    );
    // A pellet given twice in a task is refused; so is a set of tasks with nothing to score.
    let twice: Vec<PelletTrack> = ea.iter().chain(&ea).cloned().collect();
    assert!(score_pooled(&[(&twice, &ma)], &settings).is_err());
    let late: Vec<PelletTrack> = ea
        .iter()
        .map(|t| PelletTrack {
            times_s: t.times_s.iter().map(|s| s + 100.0).collect(),
            ..t.clone()
        })
        .collect();
    assert!(score_pooled(&[(&late, &ma)], &settings).is_err());
}

/// The shape uncertainty is scored against the error at the XRMB frames: a constant 0.5 mm
/// error is covered (within 2 x) where the uncertainty is 0.3 mm and not where it is 0.2 mm.
#[test]
fn uncertainty_coverage_counts_errors_within_twice_the_uncertainty() {
    use vtinv::eval::{score_uncertainty, uncertainty_pairs, SpreadTrack};
    let truth = tracks([0.0, 0.0]);
    let measured = synth_txy(&truth, &opts()).unwrap();
    let est = tracks([0.03, 0.04]); // 0.5 mm off everywhere
    let t1 = &est[Pellet::T1.index()];
    let spread = SpreadTrack {
        pellet: Pellet::T1,
        times_s: t1.times_s.clone(),
        // 0.3 mm before 0.5 s, 0.2 mm after, none in the last 0.1 s.
        spread_cm: t1
            .times_s
            .iter()
            .map(|&t| (t < 0.9).then_some(if t < 0.5 { 0.03 } else { 0.02 }))
            .collect(),
    };
    let settings = ScoreSettings::default();
    let pairs = uncertainty_pairs(t1, &spread, &measured, &settings).unwrap();
    assert!(!pairs.is_empty());
    for (u, e) in &pairs {
        assert!((e - 0.5).abs() < 1e-9, "{e}");
        assert!((0.2 - 1e-12..=0.3 + 1e-12).contains(u), "{u}");
    }
    let expected = pairs.iter().filter(|(u, e)| *e <= 2.0 * u).count() as f64 / pairs.len() as f64;
    let scores =
        score_uncertainty(&est, std::slice::from_ref(&spread), &measured, &settings).unwrap();
    assert_eq!(scores.len(), 1);
    let s = &scores[0].score;
    assert_eq!(scores[0].pellet, Pellet::T1);
    assert_eq!(s.frames, pairs.len());
    assert!((s.covered - expected).abs() < 1e-12);
    // About 0.5 of the 0-0.9 s span has the larger uncertainty.
    assert!((s.covered - 0.5 / 0.9).abs() < 0.05, "{s:?}");
    assert!((s.mean_error_mm - 0.5).abs() < 1e-9);
    // The frames after 0.9 s have no uncertainty and are not counted.
    let scored = score(&est, &measured, &settings).unwrap();
    let t1_frames = scored
        .pellets
        .iter()
        .find(|p| p.pellet == Pellet::T1)
        .unwrap()
        .frames;
    assert!(s.frames < t1_frames, "{} vs {t1_frames}", s.frames);
    // A constant error has no correlation with the uncertainty.
    assert_eq!(s.r, None);

    // Bad uncertainty tracks are refused, naming the pellet.
    for bad in [f64::NAN, -0.01, f64::INFINITY] {
        let mut b = spread.clone();
        b.spread_cm[3] = Some(bad);
        let e = uncertainty_pairs(t1, &b, &measured, &settings)
            .unwrap_err()
            .to_string();
        assert!(e.contains("uncertainty of T1"), "{e}");
    }
    let mut short = spread.clone();
    short.spread_cm.pop();
    let e = uncertainty_pairs(t1, &short, &measured, &settings)
        .unwrap_err()
        .to_string();
    assert!(e.contains("times for"), "{e}");
    let other = SpreadTrack {
        pellet: Pellet::T2,
        ..spread.clone()
    };
    let e = uncertainty_pairs(t1, &other, &measured, &settings)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("uncertainty of T1") && e.contains("T2 instead"),
        "{e}"
    );
}

/// `invert --out` results carry the uncertainty per frame; it is read in cm, and a value that
/// is not a distance is refused with the frame and point.
#[test]
fn estimate_json_reads_the_uncertainty() {
    use std::path::Path;
    use vtinv::eval::Estimate;
    let json = |u: &str| {
        format!(
            r#"{{"frames":[{{"time_s":0.0,"points_mm":{{"T1":[1,2]}},"uncertainty":{{"candidates":5,"points_mm":{{"T1":{u}}}}}}},{{"time_s":0.1,"points_mm":{{"T1":[1,2]}}}}]}}"#
        )
    };
    let p = Path::new("r.json");
    let est = Estimate::parse_json(&json("1.5"), p).unwrap();
    assert_eq!(est.spreads.len(), 1);
    assert_eq!(est.spreads[0].pellet, Pellet::T1);
    assert_eq!(est.spreads[0].spread_cm, vec![Some(0.15), None]);
    for bad in ["-1", "1e9"] {
        let e = Estimate::parse_json(&json(bad), p).unwrap_err().to_string();
        assert!(
            e.contains("frame 0") && e.contains("uncertainty of T1"),
            "{e}"
        );
    }
    // Without uncertainties (results of earlier versions) there are no spreads.
    let old = r#"{"frames":[{"time_s":0.0,"points_mm":{"T1":[1,2]}}]}"#;
    assert!(Estimate::parse_json(old, p).unwrap().spreads.is_empty());
}
