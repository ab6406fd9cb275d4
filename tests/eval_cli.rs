//! `vtinv eval` end to end on a synthetic speaker folder: the model's own articulation and
//! audio as ground truth, written in XRMB format for a speaker scaled, rotated and shifted
//! against vtinv's (so the palate alignment has something to recover), with missing data.

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::vtinv;
use vtinv::codebook::ModelForward;
use vtinv::control::TargetSequence;
use vtinv::eval::align::resample_polyline;
use vtinv::eval::{model_palate, write_fixture, FixtureOptions, Pellet, PelletTrack, Similarity};
use vtinv::inverse::groundtruth::{declining_f0, generate};
use vtinv::model::Speaker;

/// The recorded speaker relative to vtinv's: 6 % larger, rotated 4 degrees, shifted.
const SPEAKER: Similarity = Similarity {
    scale: 1.06,
    rotation_rad: 4.0 * std::f64::consts::PI / 180.0,
    translation: [0.15, -0.1],
};

/// Tasks: (name, phones at times, hold); 0.4 s each. Ten, as a speaker folder of the issue's
/// size for `eval --dir`.
const TASKS: [(&str, [(f64, &str); 2]); 10] = [
    ("tp001", [(0.0, "a"), (0.2, "i")]),
    ("tp002", [(0.0, "i"), (0.2, "o")]),
    ("tp003", [(0.0, "e"), (0.2, "a")]),
    ("tp004", [(0.0, "o"), (0.2, "e")]),
    ("tp005", [(0.0, "u"), (0.2, "a")]),
    ("tp006", [(0.0, "a"), (0.2, "u")]),
    ("tp007", [(0.0, "i"), (0.2, "e")]),
    ("tp008", [(0.0, "e"), (0.2, "u")]),
    ("tp009", [(0.0, "o"), (0.2, "i")]),
    ("tp010", [(0.0, "u"), (0.2, "o")]),
];

/// Generous regression bounds on the inversion's figures, mm: T1-T4 mean RMSE per dimension
/// and the worst single pellet dimension. Measured on these tasks (2026-12-13, session 2):
/// T1-T4 mean RMSE 2.2-3.9 mm on the tasks that start from a, e, i, u/a, 7.9-8.2 mm on the
/// two that start from o (o-e, o-i: the static inversion puts the back rounded vowel's tongue
/// too far forward); over the ten tasks mean r 0.39, RMSE 4.29 mm. Session 4 (shape anchor,
/// lost-F2 reading of outlier frames): per task 1.3-4.9 mm; over the tasks mean r 0.51, RMSE
/// 2.95 mm. Session 5 (tracker: order-11 LPC and the closed-phase refit): per task 1.0-3.7 mm;
/// over the tasks mean r 0.62, RMSE 2.10 mm. Session 6 (effort prior of the initial path): per
/// task 0.8-2.5 mm; over the tasks mean r 0.73, RMSE 1.85 mm. The issue's goal (r >= 0.9,
/// RMSE <= 1.5 mm) is not met; these bounds only catch regressions (the per-task bound
/// tightened from 10 to 7 mm in session 4, to 5 mm in session 5, to 3.5 mm in session 6).
const MAX_TONGUE_MEAN_RMSE_MM: f64 = 3.5;
/// Worst single pellet dimension of a task (session 7: 5.4 mm at most; was 12 mm, which
/// constrained nothing).
const MAX_PELLET_RMSE_MM: f64 = 7.0;
/// Over the ten tasks, T1-T4 (session 7: mean r 0.734, RMSE 1.84 mm; with codebooks built
/// from seeds 2-4 instead of the shipped seed 1, r 0.66-0.73 and 1.88-2.07 mm): bounds that
/// catch a regression of the headline figures, not the issue's goal.
const MIN_OVERALL_MEAN_R: f64 = 0.65;
const MAX_OVERALL_MEAN_RMSE_MM: f64 = 2.2;
/// The same with every task's frames pooled per pellet and dimension before r is taken
/// (session 17: 0.869 with the shipped codebook): a regression bound.
const MIN_POOLED_MEAN_R: f64 = 0.8;
/// Pooled over the ten tasks, the T1-T4 errors within 2 x the shape uncertainty at least this
/// fraction of the pellet frames, and Pearson r of uncertainty and error at least this:
/// regression bounds (session 21: 77 % and r 0.35; the round trip's sequences give 95-96 % and
/// 0.72-0.73, `tests/inverse_roundtrip.rs`). The uncertainty is an ambiguity figure of the
/// formants, and these tasks' errors are partly a bias it does not see.
const MIN_POOLED_UNCERTAINTY_COVERED: f64 = 0.65;
const MIN_POOLED_UNCERTAINTY_R: f64 = 0.2;
/// Over the ten tasks, T1-T4 mean RMSE after the tongue-region affine correction fitted on the
/// other tasks (session 11: 1.76 mm, against 1.88 mm raw; the fitted maps are mostly a shift,
/// about 1.2 mm forward and 1.8 mm down).
const MAX_CORRECTED_MEAN_RMSE_MM: f64 = 2.0;
/// Mean distance of a tongue pellet to the estimated tongue outline on tp001, mm (session 10:
/// 0.48-1.34 mm; over the ten tasks at most 2.0 mm): the largest plus about 0.7 mm, the
/// margin of the round trip's bounds (it was 5 mm, which a tripled distance would pass).
const MAX_OUTLINE_MEAN_MM: f64 = 2.0;
/// RMSE of the true trajectory scored against itself once aligned, per pellet dimension, mm:
/// what the µm rounding of the files, the linear interpolation of 5 ms samples and the fitted
/// transform leave (session 10: 0.081 mm at most).
const MAX_TRUTH_RMSE_MM: f64 = 0.12;

struct Fixture {
    dir: PathBuf,
    /// Audio of tp001 (for the duration-mismatch case).
    samples: Vec<f32>,
    rate: u32,
    /// True points of tp001 in the model frame (mm), every 5 ms, as an `invert --out` JSON.
    truth_json: String,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("vtinv-evalcli-{}", std::process::id()));
        let spk = dir.join("speaker");
        std::fs::create_dir_all(&spk).unwrap();
        let forward = ModelForward::default_male().unwrap();
        let speaker = Speaker::default_male();
        let (palate, pharynx) = model_palate(&forward.model);
        // A "tracing" of the palate (15 points) and two pharyngeal wall points, recorded frame.
        let pal = SPEAKER.apply_all(&resample_polyline(&palate, 15));
        let ph = resample_polyline(&pharynx, 4);
        let pha = [SPEAKER.apply(ph[1]), SPEAKER.apply(ph[2])];
        let mut first = None;
        for (k, (name, phones)) in TASKS.iter().enumerate() {
            let seq = TargetSequence::from_phones(phones, 0.2, &speaker).unwrap();
            let gt = generate(&forward, &seq, &declining_f0(120.0), 22050).unwrap();
            let end = gt.frames.last().unwrap().time_s;
            let times: Vec<f64> = (0..).map(|i| i as f64 * 0.002).take_while(|t| *t <= end).collect();
            let pts: Vec<_> = times.iter().map(|&t| gt.points_mm_at(&forward, t)).collect();
            let tracks: Vec<PelletTrack> = Pellet::ALL
                .iter()
                .filter(|p| pts[0].contains_key(p.name()))
                .map(|&p| PelletTrack {
                    pellet: p,
                    times_s: times.clone(),
                    points: pts
                        .iter()
                        .map(|m| {
                            let v = m[p.name()];
                            Some(SPEAKER.apply([v[0] / 10.0, v[1] / 10.0]))
                        })
                        .collect(),
                })
                .collect();
            let opts = FixtureOptions {
                name: name.to_string(),
                leading_missing: 2,
                trailing_missing: 1,
                dropout_probability: 0.04,
                seed: k as u64 + 7,
                ..Default::default()
            };
            write_fixture(&spk, &tracks, &pal, Some(&pha), &opts).unwrap();
            vtinv::acoustics::write_wav(&spk.join(format!("{name}.wav")), &gt.samples, 22050)
                .unwrap();
            if first.is_none() {
                let frames: Vec<serde_json::Value> = (0..)
                    .map(|i| i as f64 * 0.005)
                    .take_while(|t| *t <= end)
                    .map(|t| serde_json::json!({"time_s": t, "points_mm": gt.points_mm_at(&forward, t)}))
                    .collect();
                let truth = serde_json::json!({ "frames": frames }).to_string();
                first = Some((gt.samples.clone(), gt.sample_rate_hz, truth));
            }
        }
        let (samples, rate, truth_json) = first.unwrap();
        Fixture { dir, samples, rate, truth_json }
    })
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn work_dir(name: &str) -> PathBuf {
    let d = fixture().dir.join(name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn speaker_file(name: &str) -> PathBuf {
    fixture().dir.join("speaker").join(name)
}

fn run_ok(args: &[&str]) -> (String, String) {
    let o = vtinv(args);
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    );
    assert!(o.status.success(), "{args:?}: {err}");
    (out, err)
}

/// Per-pellet figures of a report: (pellet, rmse_x, rmse_y, r_x, r_y, frames).
type PelletRow = (String, f64, f64, Option<f64>, Option<f64>, u64);

fn pellets(report: &serde_json::Value) -> Vec<PelletRow> {
    report["scores"]["pellets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["pellet"].as_str().unwrap().to_string(),
                p["x"]["rmse_mm"].as_f64().unwrap(),
                p["y"]["rmse_mm"].as_f64().unwrap(),
                p["x"]["r"].as_f64(),
                p["y"]["r"].as_f64(),
                p["frames"].as_u64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn model_palate_is_the_front_of_the_shell() {
    let forward = ModelForward::default_male().unwrap();
    let (palate, pharynx) = model_palate(&forward.model);
    assert!(
        palate.len() >= 5 && pharynx.len() >= 3,
        "{palate:?} / {pharynx:?}"
    );
    assert_eq!(palate.last(), pharynx.first());
    // Palate: from the incisors back and up; pharynx: down.
    assert!(palate[0][0] > -0.5 && palate.last().unwrap()[0] < -5.0);
    assert!(palate.iter().all(|p| p[1] > -0.5));
    assert!(pharynx.last().unwrap()[1] < -5.0);
}

#[test]
fn one_task_with_wav_then_the_same_inversion_as_estimate() {
    let f = fixture();
    let w = work_dir("one");
    let (txy, wav, pal, pha) = (
        speaker_file("tp001.txy"),
        speaker_file("tp001.wav"),
        speaker_file("PAL.DAT"),
        speaker_file("PHA.DAT"),
    );
    let (out, svg) = (w.join("report.json"), w.join("fig.svg"));
    let t0 = std::time::Instant::now();
    let (stdout, _) = run_ok(&[
        "eval",
        "--txy",
        s(&txy),
        "--wav",
        s(&wav),
        "--pal",
        s(&pal),
        "--pha",
        s(&pha),
        "--out",
        s(&out),
        "--svg",
        s(&svg),
        "--quiet",
    ]);
    eprintln!("eval --wav: {:.1} s", t0.elapsed().as_secs_f64());
    println!("{stdout}");
    assert!(
        stdout.contains("T1-T4: mean r") && stdout.contains("alignment (palate)"),
        "{stdout}"
    );
    let r = json(&out);
    // The alignment recovers the speaker transform (it is fitted on the palate only).
    let a = &r["alignment"];
    assert!(
        (a["scale"].as_f64().unwrap() - SPEAKER.scale).abs() < 0.01,
        "{a}"
    );
    assert!(
        (a["rotation_deg"].as_f64().unwrap() - 4.0).abs() < 0.5,
        "{a}"
    );
    assert!(a["fit"]["rms_residual_mm"].as_f64().unwrap() < 0.3, "{a}");
    assert!(a["fitted_on"].as_str().unwrap().contains("PAL.DAT"));
    assert!(r["method"]
        .as_str()
        .unwrap()
        .contains("no pellet data used"));
    assert_eq!(
        r["warnings"].as_array().unwrap().len(),
        0,
        "{}",
        r["warnings"]
    );
    let ps = pellets(&r);
    let names: Vec<&str> = ps.iter().map(|p| p.0.as_str()).collect();
    assert_eq!(names, ["T1", "T2", "T3", "T4", "MNI", "MNM"]);
    // UL and LL are not in the fixture: estimated but not scorable.
    let skipped: Vec<&str> = r["scores"]["skipped"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(skipped, ["UL", "LL"]);
    let frames_total = r["scores"]["frames_total"].as_u64().unwrap();
    for (name, rx, ry, _, _, n) in &ps {
        assert!(rx.is_finite() && ry.is_finite(), "{name}");
        assert!(
            *rx < MAX_PELLET_RMSE_MM && *ry < MAX_PELLET_RMSE_MM,
            "{name}: {rx} {ry} mm"
        );
        // Missing frames (2 leading, 1 trailing, ~4 % dropouts) are not scored.
        assert!(
            *n + 3 <= frames_total && *n > frames_total / 2,
            "{name}: {n}/{frames_total}"
        );
    }
    let tongue_rmse = r["scores"]["tongue_mean_rmse_mm"].as_f64().unwrap();
    let tongue_r = r["scores"]["tongue_mean_r"].as_f64();
    eprintln!("tp001 aligned: T1-T4 mean RMSE {tongue_rmse:.2} mm, mean r {tongue_r:?}");
    assert!(tongue_rmse < MAX_TONGUE_MEAN_RMSE_MM, "{tongue_rmse} mm");
    // Outline distances come with an in-process inversion.
    let od = r["outline_distances"].as_array().unwrap();
    assert_eq!(od.len(), 4, "{od:?}");
    for o in od {
        let m = o["mean_mm"].as_f64().unwrap();
        eprintln!("tp001 outline distance {o}");
        assert!(m.is_finite() && m < MAX_OUTLINE_MEAN_MM, "{o}");
    }
    let pic = std::fs::read_to_string(&svg).unwrap();
    assert!(pic.starts_with("<svg") && pic.contains("T3 y") && pic.contains("<circle"));
    assert!(pic.matches("<polyline").count() >= 12);
    // The estimate's shape uncertainty as a shaded band around each trajectory.
    assert!(pic.contains("shape uncertainty") && pic.matches("<polygon").count() >= 8);

    // The same inversion through `invert --out`, scored with --estimate: identical figures.
    let est = w.join("est.json");
    run_ok(&["invert", s(&wav), "--out", s(&est), "--quiet"]);
    let out2 = w.join("report2.json");
    run_ok(&[
        "eval",
        "--txy",
        s(&txy),
        "--estimate",
        s(&est),
        "--pal",
        s(&pal),
        "--pha",
        s(&pha),
        "--out",
        s(&out2),
        "--quiet",
    ]);
    let r2 = json(&out2);
    let ps2 = pellets(&r2);
    assert_eq!(ps.len(), ps2.len());
    for (p, q) in ps.iter().zip(&ps2) {
        assert_eq!(p.0, q.0);
        assert_eq!(p.5, q.5);
        assert!(
            (p.1 - q.1).abs() < 1e-9 && (p.2 - q.2).abs() < 1e-9,
            "{p:?} vs {q:?}"
        );
    }
    // The shape uncertainty is read back from the JSON: the same calibration figures.
    let u1 = r["uncertainty"]
        .as_array()
        .expect("the report has the uncertainty scores");
    let names: Vec<&str> = u1.iter().map(|u| u["pellet"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        ["T1", "T2", "T3", "T4", "MNI", "MNM", "UL", "LL"][..u1.len()]
    );
    assert!(u1.len() >= 4, "{u1:?}");
    for u in u1 {
        let (c, m) = (
            u["covered"].as_f64().unwrap(),
            u["mean_uncertainty_mm"].as_f64().unwrap(),
        );
        assert!((0.0..=1.0).contains(&c) && m > 0.0 && m.is_finite(), "{u}");
    }
    let u2 = r2["uncertainty"].as_array().unwrap();
    assert_eq!(u1.len(), u2.len());
    for (a, b) in u1.iter().zip(u2) {
        assert_eq!(a["frames"], b["frames"], "{a} vs {b}");
        for k in ["covered", "mean_uncertainty_mm", "mean_error_mm"] {
            let (x, y) = (a[k].as_f64().unwrap(), b[k].as_f64().unwrap());
            assert!((x - y).abs() < 1e-9, "{k}: {a} vs {b}");
        }
    }
    assert!(
        stdout.contains("shape uncertainty, T1-T4: error within 2 x"),
        "{stdout}"
    );
    assert!(r2["outline_distances"].is_null());
    assert!(r2["outline_note"]
        .as_str()
        .unwrap()
        .contains("no pellet-to-outline"));
    let _ = f;
}

#[test]
fn the_true_trajectory_scores_near_zero_once_the_speakers_are_aligned() {
    let f = fixture();
    let w = work_dir("truth");
    let est = w.join("truth.json");
    std::fs::write(&est, &f.truth_json).unwrap();
    let txy = speaker_file("tp001.txy");
    let pal = speaker_file("PAL.DAT");
    let (aligned, unaligned) = (w.join("aligned.json"), w.join("unaligned.json"));
    run_ok(&[
        "eval",
        "--txy",
        s(&txy),
        "--estimate",
        s(&est),
        "--pal",
        s(&pal),
        "--pha",
        s(&speaker_file("PHA.DAT")),
        "--out",
        s(&aligned),
        "--quiet",
    ]);
    run_ok(&[
        "eval",
        "--txy",
        s(&txy),
        "--estimate",
        s(&est),
        "--out",
        s(&unaligned),
        "--quiet",
    ]);
    let (a, u) = (json(&aligned), json(&unaligned));
    let pa = pellets(&a);
    assert_eq!(pa.len(), 6);
    let worst = pa.iter().map(|p| p.1.max(p.2)).fold(0.0f64, f64::max);
    eprintln!("true trajectory: worst pellet dimension RMSE {worst:.3} mm");
    for (name, rx, ry, r_x, r_y, _) in &pa {
        assert!(
            *rx < MAX_TRUTH_RMSE_MM && *ry < MAX_TRUTH_RMSE_MM,
            "{name}: {rx} {ry} mm"
        );
        for r in [r_x, r_y].into_iter().flatten() {
            assert!(*r > 0.99, "{name}: r {r}");
        }
    }
    let ta = a["scores"]["tongue_mean_rmse_mm"].as_f64().unwrap();
    let tu = u["scores"]["tongue_mean_rmse_mm"].as_f64().unwrap();
    eprintln!("true trajectory: T1-T4 mean RMSE aligned {ta:.3} mm, unaligned {tu:.2} mm");
    // The recorded speaker is 6 % larger, rotated by 4 degrees and shifted.
    assert!(
        tu > 2.0 && tu > 10.0 * ta,
        "aligned {ta} mm, unaligned {tu} mm"
    );
}

#[test]
fn speaker_folder_gives_a_table_with_every_task() {
    let w = work_dir("dir");
    let (csv, out) = (w.join("table.csv"), w.join("all.json"));
    let dir = fixture().dir.join("speaker");
    let t0 = std::time::Instant::now();
    let (stdout, _) = run_ok(&[
        "eval",
        "--dir",
        s(&dir),
        "--out-csv",
        s(&csv),
        "--out",
        s(&out),
        "--quiet",
    ]);
    eprintln!("eval --dir: {:.1} s", t0.elapsed().as_secs_f64());
    println!("{stdout}");
    assert!(
        stdout.contains(&format!("{} tasks", TASKS.len()))
            && stdout.contains("over tasks, T1-T4: mean r"),
        "{stdout}"
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("task,pellet,dim,rmse_mm,r,n_frames"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    // Every task x 6 scored pellets (T1-T4, MNI, MNM) x 2 dimensions, in task order.
    assert_eq!(rows.len(), 12 * TASKS.len(), "{text}");
    for (i, (name, _)) in TASKS.iter().enumerate() {
        let task_rows = &rows[12 * i..12 * (i + 1)];
        assert!(
            task_rows.iter().all(|r| r[0] == *name && r.len() == 6),
            "{text}"
        );
        for r in task_rows {
            let rmse: f64 = r[3].parse().unwrap();
            assert!(rmse.is_finite() && rmse < MAX_PELLET_RMSE_MM, "{r:?}");
            let n: usize = r[5].parse().unwrap();
            assert!(n > 20, "{r:?}");
            if !r[4].is_empty() {
                let v: f64 = r[4].parse().unwrap();
                assert!((-1.0..=1.0).contains(&v));
            }
        }
    }
    let worst_pellet = rows
        .iter()
        .map(|r| r[3].parse::<f64>().unwrap())
        .fold(0.0f64, f64::max);
    eprintln!("worst pellet dimension RMSE {worst_pellet:.2} mm");
    let all = json(&out);
    let all = all.as_array().unwrap();
    assert_eq!(all.len(), TASKS.len());
    let (mut sum_r, mut n_r, mut sum_rmse) = (0.0, 0, 0.0);
    for (e, (name, _)) in all.iter().zip(TASKS.iter()) {
        assert_eq!(e["task"], *name);
        assert!(
            e["alignment"]["scale"].is_f64(),
            "PAL.DAT of the folder is used"
        );
        let t = e["scores"]["tongue_mean_rmse_mm"].as_f64().unwrap();
        eprintln!(
            "{name}: T1-T4 mean RMSE {t:.2} mm, mean r {:?}",
            e["scores"]["tongue_mean_r"].as_f64()
        );
        assert!(t < MAX_TONGUE_MEAN_RMSE_MM, "{name}: {t} mm");
        sum_rmse += t;
        if let Some(r) = e["scores"]["tongue_mean_r"].as_f64() {
            sum_r += r;
            n_r += 1;
        }
    }
    // The same over-task means that the summary line prints.
    let (mean_r, mean_rmse) = (sum_r / n_r as f64, sum_rmse / all.len() as f64);
    assert_eq!(n_r, TASKS.len(), "every task has an r");
    assert!(
        mean_r >= MIN_OVERALL_MEAN_R && mean_rmse <= MAX_OVERALL_MEAN_RMSE_MM,
        "over tasks: mean r {mean_r:.3}, RMSE {mean_rmse:.2} mm"
    );
    assert!(
        stdout.contains(&format!("mean r {mean_r:.3}")),
        "summary line and JSON agree: {stdout}"
    );
    // Pooled over the tasks: r across the speaker's vowels, higher than within a task.
    let pooled = stdout
        .lines()
        .find(|l| l.contains(&format!("pooled over the {} tasks", TASKS.len())))
        .unwrap_or_else(|| panic!("no pooled line: {stdout}"));
    let pooled_r: f64 = pooled
        .split("mean r ")
        .nth(1)
        .and_then(|t| t.split(',').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{pooled}"));
    assert!(
        (MIN_POOLED_MEAN_R..=1.0).contains(&pooled_r),
        "pooled r {pooled_r}"
    );
    // The shape uncertainty against the error, pooled over the tasks (README, Inversion →
    // Uncertainty).
    let line = stdout
        .lines()
        .find(|l| l.contains("shape uncertainty (pooled over the"))
        .unwrap_or_else(|| panic!("no uncertainty line: {stdout}"));
    let after = |key: &str| -> f64 {
        line.split(key)
            .nth(1)
            .and_then(|t| t.split([' ', ',', ')', '%']).find(|w| !w.is_empty()))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no {key:?} in {line}"))
    };
    let (covered, spread_r) = (after("uncertainty in ") / 100.0, after(", r "));
    eprintln!("pooled shape uncertainty: {covered:.2} covered, r {spread_r:.2}");
    assert!(covered >= MIN_POOLED_UNCERTAINTY_COVERED, "{line}");
    assert!(spread_r >= MIN_POOLED_UNCERTAINTY_R, "{line}");
    // The cross-validated tongue correction: each task fitted on the nine others, never on
    // itself (tests/eval_align.rs checks that), and reported next to the raw scores.
    let mut cv_rmse = 0.0;
    for e in all {
        let cv = &e["cross_validated"];
        assert_eq!(cv["calibration_tasks"], TASKS.len() - 1, "{cv}");
        assert!(cv["calibration_points"].as_u64().unwrap() > 100, "{cv}");
        cv_rmse += cv["scores"]["tongue_mean_rmse_mm"].as_f64().unwrap() / TASKS.len() as f64;
    }
    eprintln!("cross-validated correction: mean RMSE {cv_rmse:.2} mm (raw {mean_rmse:.2} mm)");
    assert!(
        cv_rmse <= MAX_CORRECTED_MEAN_RMSE_MM,
        "corrected mean RMSE {cv_rmse:.2} mm"
    );
    assert!(
        stdout.contains("leave one task out") && stdout.contains(&format!("{cv_rmse:.2} mm")),
        "{stdout}"
    );
    // The tasks run in parallel, each with its own inversion: one thread gives the same
    // table and report, byte for byte.
    let (csv1, out1) = (w.join("table1.csv"), w.join("all1.json"));
    run_ok(&[
        "eval",
        "--dir",
        s(&dir),
        "--out-csv",
        s(&csv1),
        "--out",
        s(&out1),
        "--threads",
        "1",
        "--quiet",
    ]);
    assert!(
        std::fs::read(&csv1).unwrap() == text.as_bytes(),
        "CSV differs with one thread"
    );
    assert!(
        std::fs::read(&out1).unwrap() == std::fs::read(&out).unwrap(),
        "JSON differs with one thread"
    );
}

fn assert_fails_cleanly(args: &[&str], outs: &[&Path], expect: &str) {
    for o in outs {
        let _ = std::fs::remove_file(o);
    }
    let o = vtinv(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(
        err.starts_with("error:") && err.contains(expect),
        "{args:?}: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    for o in outs {
        assert!(!o.exists(), "{args:?} left {o:?} behind");
    }
}

#[test]
fn bad_input_exits_2_without_output() {
    let w = work_dir("bad");
    let (out, svg, csv) = (w.join("r.json"), w.join("f.svg"), w.join("t.csv"));
    let outs = [out.as_path(), svg.as_path(), csv.as_path()];
    let (txy, wav, pal) = (
        speaker_file("tp001.txy"),
        speaker_file("tp001.wav"),
        speaker_file("PAL.DAT"),
    );
    let base = |extra: &[&'static str]| -> Vec<String> {
        let mut v: Vec<String> = ["eval", "--out", s(&out), "--svg", s(&svg)]
            .iter()
            .map(|x| x.to_string())
            .collect();
        v.extend(extra.iter().map(|x| x.to_string()));
        v
    };
    // The base arguments plus (flag, path) pairs.
    let with = |pairs: &[(&str, &Path)]| -> Vec<String> {
        let mut v = base(&[]);
        for (flag, path) in pairs {
            v.push(flag.to_string());
            v.push(s(path).to_string());
        }
        v
    };
    let run = |v: Vec<String>, expect: &str| {
        let a: Vec<&str> = v.iter().map(|x| x.as_str()).collect();
        assert_fails_cleanly(&a, &outs, expect);
    };
    // A .txy without its wav: alone, and in a speaker folder.
    let lonely_dir = w.join("lonely");
    std::fs::create_dir_all(&lonely_dir).unwrap();
    let lonely = lonely_dir.join("tp009.txy");
    std::fs::copy(&txy, &lonely).unwrap();
    run(with(&[("--txy", &lonely)]), "no matching wav");
    assert_fails_cleanly(
        &["eval", "--dir", s(&lonely_dir), "--out-csv", s(&csv)],
        &outs,
        "no matching wav (",
    );
    let empty_dir = w.join("empty");
    std::fs::create_dir_all(&empty_dir).unwrap();
    assert_fails_cleanly(
        &["eval", "--dir", s(&empty_dir), "--out-csv", s(&csv)],
        &outs,
        "no .txy",
    );
    // Missing files.
    let nope = w.join("nope.txy");
    run(with(&[("--txy", &nope), ("--wav", &wav)]), "nope.txy");
    let nowav = w.join("nope.wav");
    run(with(&[("--txy", &txy), ("--wav", &nowav)]), "nope.wav");
    let nopal = w.join("NOPE.DAT");
    run(
        with(&[("--txy", &txy), ("--wav", &wav), ("--pal", &nopal)]),
        "NOPE.DAT",
    );
    // A PAL.DAT with 2 points.
    let pal2 = w.join("PAL2.DAT");
    std::fs::write(&pal2, "-5000 10000\n-20000 15000\n").unwrap();
    run(
        with(&[("--txy", &txy), ("--wav", &wav), ("--pal", &pal2)]),
        "at least 3",
    );
    // A malformed .txy: 16 columns on line 3.
    let text = std::fs::read_to_string(&txy).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let cut = lines[2].rfind('\t').unwrap();
    lines[2].truncate(cut);
    let bad_txy = w.join("tp001.txy");
    std::fs::write(&bad_txy, lines.join("\n")).unwrap();
    run(
        with(&[("--txy", &bad_txy), ("--wav", &wav), ("--pal", &pal)]),
        ":3: expected 17 columns, found 16",
    );
    // Not an inversion result.
    let not_est = w.join("not.json");
    std::fs::write(&not_est, "{\"hello\": 1}").unwrap();
    run(
        with(&[("--txy", &txy), ("--estimate", &not_est)]),
        "not a `vtinv invert --out` result",
    );
    // Neither --txy nor --dir; --out-csv with one task.
    run(base(&[]), "give --txy FILE");
    run(
        with(&[("--txy", &txy), ("--wav", &wav), ("--out-csv", &csv)]),
        "--out-csv goes with --dir",
    );
}

#[test]
fn different_durations_warn_and_score_the_overlap() {
    let f = fixture();
    let w = work_dir("durations");
    // The first 0.3 s of tp001's audio against its whole (0.4 s) .txy.
    let short = w.join("short.wav");
    let n = (0.3 * f.rate as f64) as usize;
    vtinv::acoustics::write_wav(&short, &f.samples[..n], f.rate).unwrap();
    let out = w.join("r.json");
    let txy = speaker_file("tp001.txy");
    let (_, stderr) = run_ok(&[
        "eval",
        "--txy",
        s(&txy),
        "--wav",
        s(&short),
        "--pal",
        s(&speaker_file("PAL.DAT")),
        "--out",
        s(&out),
        "--quiet",
    ]);
    assert!(
        stderr.contains("warning:") && stderr.contains("durations differ"),
        "{stderr}"
    );
    let r = json(&out);
    assert_eq!(r["warnings"].as_array().unwrap().len(), 1);
    let total = r["scores"]["frames_total"].as_u64().unwrap();
    for (name, rx, ry, _, _, frames) in pellets(&r) {
        // Only the overlap (at most 0.3 s of 6866 us frames) is scored.
        assert!(
            frames <= (0.3f64 / 0.006866).ceil() as u64 && frames < total,
            "{name}: {frames}"
        );
        assert!(rx.is_finite() && ry.is_finite());
    }
}

/// A folder where one task is silent, one has no wav and one a broken .txy (review finding
/// of session 14: those two stopped the whole folder): the good task is scored, the others
/// are listed as skipped with their reasons (stderr, summary) and the exit code is 1; a
/// folder of silent tasks only is an error with one "invalid argument" prefix, not one per
/// task.
#[test]
fn a_silent_task_is_skipped_not_fatal() {
    let w = work_dir("silent");
    let (mixed, silent_only) = (w.join("mixed"), w.join("silent_only"));
    let src = fixture().dir.join("speaker");
    for d in [&mixed, &silent_only] {
        std::fs::create_dir_all(d).unwrap();
        std::fs::copy(src.join("PAL.DAT"), d.join("PAL.DAT")).unwrap();
        std::fs::copy(src.join("tp001.txy"), d.join("tp002.txy")).unwrap();
        vtinv::acoustics::write_wav(&d.join("tp002.wav"), &vec![0.0; 22050 * 2 / 5], 22050)
            .unwrap();
    }
    std::fs::copy(src.join("tp001.txy"), mixed.join("tp001.txy")).unwrap();
    std::fs::copy(src.join("tp001.wav"), mixed.join("tp001.wav")).unwrap();
    std::fs::copy(src.join("tp001.txy"), mixed.join("tp003.txy")).unwrap();
    std::fs::write(mixed.join("tp004.txy"), "garbage\n").unwrap();
    std::fs::copy(src.join("tp001.wav"), mixed.join("tp004.wav")).unwrap();
    let csv = w.join("table.csv");
    let o = vtinv(&["eval", "--dir", s(&mixed), "--out-csv", s(&csv), "--quiet"]);
    let (stdout, stderr) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    for (task, why) in [
        ("tp002", "skipped"),
        ("tp003", "no matching wav"),
        ("tp004", "not an integer"),
    ] {
        assert!(stderr.contains(&format!("{task} skipped")), "{stderr}");
        assert!(
            stdout.lines().any(|l| l.contains(task) && l.contains(why)),
            "{task}: {stdout}"
        );
    }
    assert!(stdout.contains("1 tasks") && stdout.contains("skipped (not scored): 3"));
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(
        text.lines().skip(1).all(|l| l.starts_with("tp001,")),
        "{text}"
    );
    assert!(text.lines().count() > 1, "{text}");
    let o = vtinv(&["eval", "--dir", s(&silent_only), "--quiet"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("could be scored"), "{err}");
    assert_eq!(err.matches("invalid argument").count(), 1, "{err}");
}

/// A failed write to stdout (here `/dev/full`) is an error with exit code 2, not a panic, and
/// the report staged for --out is not left behind.
#[test]
fn a_failing_stdout_is_an_error_and_leaves_no_report() {
    let f = fixture();
    let w = work_dir("stdout");
    let est = w.join("truth.json");
    std::fs::write(&est, &f.truth_json).unwrap();
    let out = w.join("report.json");
    let _ = std::fs::remove_file(&out);
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_vtinv"))
        .args([
            "eval",
            "--txy",
            s(&speaker_file("tp001.txy")),
            "--estimate",
            s(&est),
            "--out",
            s(&out),
        ])
        .stdout(std::process::Stdio::from(full))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("cannot write <stdout>") && !err.contains("panicked"),
        "{err}"
    );
    assert!(!out.exists());
}

/// A voice far from the model speaker (the first task's audio declared at 1.2 times its
/// sample rate: every frequency 20 % up) is inverted and scored with a warning saying so
/// (session 22); the task's own audio gets none.
#[test]
fn a_voice_far_from_the_model_speaker_is_warned_about() {
    let f = fixture();
    let w = work_dir("far_voice");
    let scaled = w.join("tp001_shorter_tract.wav");
    let rate = (f.rate as f64 * 1.2).round() as u32;
    vtinv::acoustics::write_wav(&scaled, &f.samples, rate).unwrap();
    let (txy, pal) = (speaker_file("tp001.txy"), speaker_file("PAL.DAT"));
    let warning = "speaker formant scale estimate";
    let (_, stderr) = run_ok(&[
        "eval",
        "--txy",
        s(&txy),
        "--wav",
        s(&scaled),
        "--pal",
        s(&pal),
    ]);
    assert!(stderr.contains(warning), "{stderr}");
    let own = speaker_file("tp001.wav");
    let (_, stderr) = run_ok(&["eval", "--txy", s(&txy), "--wav", s(&own), "--pal", s(&pal)]);
    assert!(!stderr.contains(warning), "{stderr}");
}
