//! Codebooks on the real model: the shipped default codebook, determinism of sharded and
//! multi-threaded builds, entry sanity, and the `vtinv codebook` command line.

mod common;
use common::vtinv;

use std::path::{Path, PathBuf};

use vtinv::codebook::{
    self, default_sampling, BuildOptions, Flags, ForwardModel, ModelForward, Shard,
};
use vtinv::model::Speaker;

const REBUILD: &str = "cargo run --release -- codebook build --entries 10000 --seed 1 \
                       --out codebooks/default.vtcb";

fn forward() -> ModelForward {
    ModelForward::default_male().expect("default speaker builds")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vtinv-cbmodel-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

#[test]
fn default_codebook_matches_current_model() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("codebooks/default.vtcb");
    let fwd = forward();
    let cb = codebook::read(&path).unwrap_or_else(|e| {
        panic!("cannot read the default codebook ({e}); rebuild it with `{REBUILD}`")
    });
    assert_eq!(
        cb.header.fingerprint,
        fwd.fingerprint(),
        "codebooks/default.vtcb was built for another model/speaker/forward pipeline \
         (fingerprint {:#018x}, current {:#018x}); rebuild it with `{REBUILD}`",
        cb.header.fingerprint,
        fwd.fingerprint()
    );
    let spec = default_sampling(&fwd.layout(), &Speaker::default_male()).unwrap();
    assert_eq!(
        cb.header.spec_hash,
        spec.hash(),
        "codebooks/default.vtcb was built with another sampling specification; rebuild it \
         with `{REBUILD}`"
    );
    assert_eq!(cb.header.layout, fwd.layout());
    assert!(std::fs::metadata(&path).unwrap().len() < 25 * 1024 * 1024);
    assert!(cb.len() >= 1000);
}

/// Quality of the shipped codebook (regression bounds; codebooks/README.md). Measured
/// (session 10): 9706 of 10 000 entries valid (97.1 %), 17 non-converged (595 before session
/// 8's fibre-segment fix).
const MIN_DEFAULT_VALID_FRACTION: f64 = 0.95;
const MAX_DEFAULT_NON_CONVERGED: u64 = 50;
/// Vowel means of tests/data/male_vowel_formants.csv with a valid entry within 5 % in F1
/// and F2 (`target_coverage`, as `vtinv codebook info` prints it): measured 12 of 27. The
/// acceptance (all within 5 %) is not met: model limits, see codebooks/README.md.
const COVERAGE_WITHIN_PCT: f64 = 5.0;
const MIN_DEFAULT_VOWELS_COVERED: usize = 12;
const VOWEL_MEANS: usize = 27;

/// `(source/vowel, F1, F2)` rows of a vowel table, read as `vtinv codebook info --targets`
/// reads it (`#` comments, a `source,...` header, then source,vowel,f1_hz,f2_hz[,...]).
fn vowel_means(text: &str) -> Vec<(String, f64, f64)> {
    text.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#') && !l.starts_with("source"))
        .map(|l| {
            let c: Vec<&str> = l.split(',').map(str::trim).collect();
            let hz = |i: usize| -> f64 { c[i].parse().unwrap_or_else(|_| panic!("{l}")) };
            (format!("{}/{}", c[0], c[1]), hz(2), hz(3))
        })
        .collect()
}

#[test]
fn default_codebook_quality_and_vowel_coverage() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("codebooks/default.vtcb");
    let info = codebook::info(&path).unwrap();
    let non_converged = info.flag_counts.non_convergence;
    let text = std::fs::read_to_string(root.join("tests/data/male_vowel_formants.csv")).unwrap();
    let means = vowel_means(&text);
    assert_eq!(means.len(), VOWEL_MEANS, "vowel table rows");
    let targets: Vec<(&str, f64, f64)> =
        means.iter().map(|(n, a, b)| (n.as_str(), *a, *b)).collect();
    let cov = codebook::target_coverage(&codebook::read(&path).unwrap(), &targets);
    assert_eq!(cov.len(), targets.len());
    let covered = cov
        .iter()
        .filter(|c| c.worst_error_pct() <= COVERAGE_WITHIN_PCT)
        .count();
    println!(
        "default codebook: {} of {} valid ({:.1} %), {non_converged} non-converged, \
         {covered} of {} vowel means within {COVERAGE_WITHIN_PCT} %",
        info.valid_entries,
        info.entries,
        100.0 * info.valid_fraction,
        cov.len()
    );
    assert!(
        info.valid_fraction >= MIN_DEFAULT_VALID_FRACTION,
        "valid fraction {:.3}",
        info.valid_fraction
    );
    assert!(
        non_converged <= MAX_DEFAULT_NON_CONVERGED,
        "{non_converged} non-converged entries"
    );
    assert!(
        covered >= MIN_DEFAULT_VOWELS_COVERED,
        "only {covered} of {} vowel means within {COVERAGE_WITHIN_PCT} %",
        cov.len()
    );
}

fn build_bytes(
    fwd: &ModelForward,
    n: u64,
    shard: Option<Shard>,
    threads: usize,
    name: &str,
) -> PathBuf {
    let spec = default_sampling(&fwd.layout(), &Speaker::default_male()).unwrap();
    let mut opts = BuildOptions::new(7, n);
    opts.shard = shard;
    opts.chunk_size = 4; // rounded up to whole groups
    let out = tmp(name);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| codebook::build(fwd, &spec, &opts, &out))
        .unwrap();
    out
}

#[test]
fn real_model_builds_are_deterministic_and_sane() {
    // Groups of 6 warm-started entries: one whole group per shard, several per chunk.
    let fwd = forward().with_group_size(6).unwrap();
    assert_ne!(fwd.fingerprint(), forward().fingerprint());
    let n = 24;
    let one = build_bytes(&fwd, n, None, 1, "det-1t.vtcb");
    let two = build_bytes(&fwd, n, None, 2, "det-2t.vtcb");
    let a = std::fs::read(&one).unwrap();
    assert_eq!(a, std::fs::read(&two).unwrap(), "1 vs 2 threads differ");
    let parts: Vec<PathBuf> = (0..4)
        .map(|i| {
            build_bytes(
                &fwd,
                n,
                Some(Shard::new(i, 4).unwrap()),
                1 + (i as usize % 2),
                &format!("det-s{i}.vtcb"),
            )
        })
        .collect();
    let merged = tmp("det-merged.vtcb");
    codebook::merge(
        &[
            parts[2].clone(),
            parts[0].clone(),
            parts[3].clone(),
            parts[1].clone(),
        ],
        &merged,
    )
    .unwrap();
    assert_eq!(a, std::fs::read(&merged).unwrap(), "sharded+merged differs");

    let cb = codebook::read(&one).unwrap();
    let mut valid = 0;
    for e in cb.iter() {
        if e.flags.contains(Flags::CLOSURE) {
            continue;
        }
        let d = e.to_entry_data();
        assert!(
            d.formants.iter().all(|f| f.is_finite() && *f > 0.0),
            "entry without closure flag has bad formants {:?}",
            d.formants
        );
        assert!(
            d.formants.windows(2).all(|w| w[0] < w[1]),
            "{:?}",
            d.formants
        );
        assert!(d.areas.iter().all(|a| a.is_finite() && *a >= 0.0));
        assert!(d.length_cm > 10.0 && d.length_cm < 25.0, "{}", d.length_cm);
        assert!(d
            .points_mm
            .iter()
            .all(|p| p[0].is_finite() && p[1].is_finite()));
        valid += e.flags.is_valid() as usize;
    }
    assert!(valid >= n as usize / 2, "only {valid} valid entries of {n}");
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn cli_build_info_merge_plot_and_errors() {
    let full = tmp("cli-full.vtcb");
    let p0 = tmp("cli-p0.vtcb");
    let p1 = tmp("cli-p1.vtcb");
    let merged = tmp("cli-merged.vtcb");
    for (shard, out) in [(None, &full), (Some("0/2"), &p0), (Some("1/2"), &p1)] {
        let mut args = vec![
            "codebook",
            "build",
            "--entries",
            "8",
            "--seed",
            "3",
            "--out",
            s(out),
        ];
        if let Some(sh) = shard {
            args.extend(["--shard", sh]);
        }
        let o = vtinv(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let o = vtinv(&["codebook", "merge", s(&p1), s(&p0), "--out", s(&merged)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read(&full).unwrap(),
        std::fs::read(&merged).unwrap()
    );

    let o = vtinv(&["codebook", "info", s(&merged)]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("fingerprint") && text.contains("entries       8"),
        "{text}"
    );
    let o = vtinv(&["codebook", "info", s(&merged), "--json"]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["info"]["entries"], 8);

    let svg = tmp("cli.svg");
    let o = vtinv(&["codebook", "plot", s(&merged), "--svg", s(&svg)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let doc = std::fs::read_to_string(&svg).unwrap();
    assert!(doc.starts_with("<svg") && doc.contains("F2 (Hz)"));

    // Bad inputs: exit 2, no output file.
    let none = tmp("cli-none.vtcb");
    for bad in ["2/2", "x", "1/0", "0-2"] {
        let o = vtinv(&[
            "codebook",
            "build",
            "--entries",
            "8",
            "--shard",
            bad,
            "--out",
            s(&none),
        ]);
        assert_eq!(o.status.code(), Some(2), "shard {bad}");
        assert!(String::from_utf8_lossy(&o.stderr).contains("shard"));
    }
    let o = vtinv(&["codebook", "build", "--entries", "0", "--out", s(&none)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!none.exists());
    let missing = tmp("does-not-exist.vtcb");
    for args in [
        vec!["codebook", "info", s(&missing)],
        vec!["codebook", "merge", s(&missing), "--out", s(&none)],
        vec!["codebook", "plot", s(&missing), "--svg", s(&none)],
    ] {
        let o = vtinv(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
    }
    assert!(!none.exists());
    let corrupt = tmp("cli-corrupt.vtcb");
    let mut bytes = std::fs::read(&full).unwrap();
    let k = bytes.len() - 40;
    bytes[k] ^= 0x55;
    std::fs::write(&corrupt, &bytes).unwrap();
    let o = vtinv(&["codebook", "info", s(&corrupt)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("corrupt"));
    let o = vtinv(&["codebook", "merge", s(&corrupt), "--out", s(&none)]);
    assert_eq!(o.status.code(), Some(2));
    let truncated = tmp("cli-trunc.vtcb");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let o = vtinv(&["codebook", "plot", s(&truncated), "--svg", s(&none)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("truncated"));
    // Merging parts of different builds (seed) is refused.
    let other = tmp("cli-other.vtcb");
    let o = vtinv(&[
        "codebook",
        "build",
        "--entries",
        "8",
        "--seed",
        "4",
        "--shard",
        "1/2",
        "--out",
        s(&other),
    ]);
    assert!(o.status.success());
    let o = vtinv(&["codebook", "merge", s(&p0), s(&other), "--out", s(&none)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!none.exists());
}

/// Largest residual force of a reduced coordinate, divided by that coordinate's stiffness at
/// rest (the static Newton matrix diagonal), at the shape `x`: computed here from the force
/// assembly, not taken from the solver.
fn scaled_residual_cm(model: &vtinv::model::Model, map: &[f64], x: &[vtinv::model::V3]) -> f64 {
    use vtinv::model::assembly::MatrixValues;
    use vtinv::model::forces::MatrixCoefficients;
    use vtinv::model::V3;
    let (body, sys) = (&model.body, &model.system);
    let nr = 3 * sys.dofs.n_reduced();
    let mut force = vec![V3::zeros(); body.rest.len()];
    let mut maxwell = vec![0.0; body.fibres.len()];
    let mut lengths = vec![0.0; body.fibres.len()];
    let mut matrix = MatrixValues::zeros(&sys.pattern);
    let coeffs = MatrixCoefficients {
        mass: 1.0,
        damping: 0.0,
        stiffness: 1.0,
        exact_geometric: true,
    };
    sys.evaluate(
        body,
        &body.rest,
        None,
        &model.rest_map(),
        None,
        &mut maxwell,
        &mut lengths,
        &mut force,
        Some((&mut matrix, coeffs)),
    );
    let stiffness: Vec<f64> = (0..nr)
        .map(|i| {
            let s = sys.pattern.slot(i / 3, i / 3).unwrap();
            matrix.values[s.base as usize + (i % 3) * (s.stride as usize + 1)]
        })
        .collect();
    sys.evaluate(
        body,
        x,
        None,
        map,
        None,
        &mut maxwell,
        &mut lengths,
        &mut force,
        None,
    );
    let mut r = vec![0.0; nr];
    sys.dofs.project_forces(&force, &mut r);
    r.iter().zip(&stiffness).fold(0.0f64, |m, (r, k)| {
        m.max(r.abs() / k.max(f64::MIN_POSITIVE))
    })
}

/// MAPs on which the static solver used to report `Converged` with a residual force of
/// 1e5 dyne (a line search cut the step to nothing, and the tiny step passed the update
/// criterion), plus ordinary ones. Inputs only: the test checks the solver's contract, not
/// a particular outcome.
const TRAP_MAPS: [[f64; 22]; 3] = [
    [
        0.41192748898174614,
        0.455408270820044,
        0.0,
        0.6536443518707529,
        0.4803754297317937,
        0.0,
        0.894351776340045,
        0.9128917671041563,
        0.18418184912297875,
        0.288252713275142,
        0.8905906049767509,
        0.48953615070786327,
        0.7198600607225671,
        0.3438766549341381,
        0.22870327280834318,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.23283413506578654,
    ],
    [
        0.37851804855745286,
        0.9309543265262619,
        0.0,
        0.6945078274002299,
        0.7062816262478009,
        0.0,
        0.8473404847318307,
        0.34725089429412037,
        0.5624595478875563,
        0.13862520118709654,
        0.5673177641583607,
        0.8321994299767539,
        0.9127743652788922,
        0.14566628457978367,
        0.032256995979696515,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.9217228185152635,
    ],
    [
        0.0,
        0.0,
        0.6373994181993891,
        0.0,
        0.0,
        0.06864803399805465,
        0.0,
        0.0,
        0.0,
        0.18876496404492749,
        0.12585564086336795,
        0.0,
        0.0,
        0.0,
        0.029448074271650516,
        0.20318482927124287,
        0.134372501218901,
        0.0,
        0.0,
        0.0,
        0.0,
        0.09955610566919754,
    ],
];

/// Relative agreement of the solver's reported scaled residual with the one recomputed here.
const SCALED_RESIDUAL_AGREEMENT: f64 = 1e-6;

#[test]
fn static_solves_report_converged_only_with_a_small_residual() {
    use vtinv::model::{static_equilibrium, StaticSettings, StaticStatus};
    let fwd = forward();
    let model = &fwd.model;
    let settings = StaticSettings::default();
    assert_eq!(TRAP_MAPS[0].len(), model.muscle_names().len());
    let mut converged = 0;
    for (k, map) in TRAP_MAPS.iter().enumerate() {
        let sol = static_equilibrium(model, &map.to_vec(), None, &settings).unwrap();
        let scaled = scaled_residual_cm(model, map, &sol.positions);
        assert!(
            (sol.scaled_residual_cm - scaled).abs()
                <= SCALED_RESIDUAL_AGREEMENT * scaled.max(1e-12),
            "MAP {k}: reported scaled residual {} cm, recomputed {scaled} cm",
            sol.scaled_residual_cm
        );
        if sol.status == StaticStatus::Converged {
            converged += 1;
            assert!(
                scaled <= settings.residual_tolerance_cm,
                "MAP {k}: Converged in {} iterations with a residual of {scaled:.2e} cm \
                 (force norm {:.3e} dyne), above {:.0e} cm",
                sol.iterations,
                sol.residual,
                settings.residual_tolerance_cm
            );
        }
        // The codebook pipeline flags the same thing.
        let data = fwd.evaluate(map.as_ref());
        assert_eq!(
            data.flags.contains(Flags::NON_CONVERGENCE),
            sol.status != StaticStatus::Converged,
            "MAP {k}"
        );
    }
    assert!(converged >= 1, "the ordinary MAP must converge");
}

/// How close the static model gets to each male vowel mean: a pattern search over MAPs (the
/// default sampling's ranges and antagonist rule), started from the default codebook entry
/// nearest to the target, minimising `max(|ΔF1|/F1, |ΔF2|/F2)`. Each step tries every muscle
/// at ± the step size (static solve warm-started from the current best shape) and keeps the
/// best improvement; the step halves when nothing improves. This is how the searched
/// `VOWEL_CENTRES` were found. A study, not a check (slow):
/// `cargo test --release --test codebook_model vowel_reach -- --ignored --nocapture`
/// (optionally `VTINV_REACH=u` to search only targets whose name contains `u`).
#[test]
#[ignore]
fn vowel_reach() {
    use vtinv::codebook::apply_antagonist_rule;
    const EVALUATIONS: usize = 400;
    const FIRST_STEP: f64 = 0.2;
    const LAST_STEP: f64 = 0.01;
    let fwd = forward();
    let spec = default_sampling(&fwd.layout(), &Speaker::default_male()).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cb = codebook::read(&root.join("codebooks/default.vtcb")).unwrap();
    let csv = std::fs::read_to_string(root.join("tests/data/male_vowel_formants.csv")).unwrap();
    let only = std::env::var("VTINV_REACH").ok();
    let names = fwd.layout().muscle_names;
    let err =
        |f1: f64, f2: f64, t1: f64, t2: f64| ((f1 - t1) / t1).abs().max(((f2 - t2) / t2).abs());
    for line in csv
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("source"))
    {
        let f: Vec<&str> = line.split(',').collect();
        let name = format!("{}/{}", f[0], f[1]);
        if only.as_ref().is_some_and(|o| !name.contains(o.as_str())) {
            continue;
        }
        let (t1, t2): (f64, f64) = (f[2].parse().unwrap(), f[3].parse().unwrap());
        let start = cb
            .iter()
            .filter(|e| e.flags.is_valid())
            .min_by(|a, b| {
                let ea = err(a.formants[0] as f64, a.formants[1] as f64, t1, t2);
                let eb = err(b.formants[0] as f64, b.formants[1] as f64, t1, t2);
                ea.total_cmp(&eb)
            })
            .unwrap();
        let mut map: Vec<f64> = start.map.iter().map(|&v| v as f64).collect();
        let (d, mut shape) = fwd.evaluate_from(&map, None);
        let mut best = if d.flags.is_valid() {
            err(d.formants[0], d.formants[1], t1, t2)
        } else {
            f64::INFINITY
        };
        let mut best_f = d.formants;
        let (mut step, mut evals) = (FIRST_STEP, 1);
        while evals < EVALUATIONS && step > LAST_STEP {
            let mut improved = false;
            for j in (0..map.len()).filter(|&j| spec.ranges[j][1] > 0.0) {
                for s in [step, -step] {
                    let mut m = map.clone();
                    m[j] = (m[j] + s).clamp(spec.ranges[j][0], spec.ranges[j][1]);
                    if m[j] == map[j] {
                        continue;
                    }
                    // The muscle moved wins over its antagonists.
                    for &(a, b) in &spec.antagonists {
                        if a == j {
                            m[b] = 0.0;
                        }
                        if b == j {
                            m[a] = 0.0;
                        }
                    }
                    apply_antagonist_rule(&mut m, &spec.antagonists);
                    let (d, sh) = fwd.evaluate_from(&m, shape.as_deref());
                    evals += 1;
                    let e = err(d.formants[0], d.formants[1], t1, t2);
                    if d.flags.is_valid() && e < best {
                        (best, best_f, map, shape, improved) = (e, d.formants, m, sh, true);
                    }
                }
            }
            if !improved {
                step *= 0.5;
            }
        }
        let active: Vec<String> = map
            .iter()
            .zip(&names)
            .filter(|(v, _)| **v > 0.01)
            .map(|(v, n)| format!("{n}={v:.2}"))
            .collect();
        println!(
            "{name:28} ({t1:.0}, {t2:.0}) Hz: reached {:.1} % at ({:.0}, {:.0}) Hz after {evals} \
             solves: {}",
            100.0 * best,
            best_f[0],
            best_f[1],
            active.join(" ")
        );
    }
}
