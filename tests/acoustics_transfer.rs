//! Acceptance tests of the frequency-domain acoustics: uniform tube, loss directions, Fant
//! (1960) and Story (2008) vowels against the independent lossless reference and the known
//! vowel regions, closures, side branches.

// Formants are indexed F1..F3 in several parallel lists; an index reads best.
#![allow(clippy::needless_range_loop)]

use vtinv::acoustics::constants::SOUND_SPEED;
use vtinv::acoustics::{
    formants, lossless_resonances, spectrum, transfer_function, AreaFunction, FormantSettings,
    FormantSolver, Formants, Losses, Section, SideBranch, TransferSettings, DB_FLOOR,
};

/// Uniform tube, lossless: relative tolerance of the quarter-wave resonances (acceptance: 1 %).
const UNIFORM_REL_TOL: f64 = 0.01;
/// Fast path vs independent lossless reference, F1-F3 (acceptance: 1 %).
const REFERENCE_REL_TOL: f64 = 0.01;
/// ... plus an absolute slack for rounding (Hz).
const REFERENCE_ABS_TOL_HZ: f64 = 1.0;
/// Resonances narrower than this are refined whatever the grid (the tolerances below).
const NARROW_BANDWIDTH_HZ: f64 = 200.0;
/// Default formant grid against a 2000-point one, relative, narrow resonances: F (measured
/// at most 8.8e-5, session 10) and B (3.8e-4); the bounds were 0.2 % and 5 % until then.
const FINE_GRID_NARROW_FREQ_REL_TOL: f64 = 3e-4;
const FINE_GRID_NARROW_BW_REL_TOL: f64 = 2e-3;
/// ... wide ones, where the real-axis sampling is approximate: F (measured 1.16 %, an /i/
/// F3) and B (16.9 %).
const FINE_GRID_WIDE_FREQ_REL_TOL: f64 = 0.015;
const FINE_GRID_WIDE_BW_REL_TOL: f64 = 0.2;
/// ... plus an absolute floor on bandwidths (Hz; narrow ones measured within 0.0097 Hz; was
/// 1 Hz).
const FINE_GRID_BW_ABS_TOL_HZ: f64 = 0.05;

fn data(name: &str) -> String {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn vowels(name: &str) -> Vec<(String, AreaFunction)> {
    AreaFunction::parse_vowel_table(&data(name)).expect("reference table parses")
}

fn all_vowels() -> Vec<(String, String, AreaFunction)> {
    let mut out = Vec::new();
    for file in [
        "fant1960_area_functions.csv",
        "story2008_area_functions.csv",
    ] {
        for (v, af) in vowels(file) {
            out.push((file.to_string(), v, af));
        }
    }
    out
}

/// Normalise a label of either file to i / a / u / other: Fant uses `a`, `i`, `u`; Story uses
/// `/i/`, `/A/` (= IPA ɑ), `/u/`.
fn vowel_class(label: &str) -> Option<char> {
    match label.trim_matches('/') {
        "i" => Some('i'),
        "a" | "A" => Some('a'),
        "u" => Some('u'),
        _ => None,
    }
}

fn quarter_wave(n: usize, length: f64) -> f64 {
    (2 * n + 1) as f64 * SOUND_SPEED / (4.0 * length)
}

/// A lossless tract's bandwidths are zero up to the peak search's resolution (Hz).
const LOSSLESS_BANDWIDTH_MAX_HZ: f64 = 1.0;
/// Viscous and thermal losses alone barely move a resonance (relative).
const VISCOUS_SHIFT_REL_TOL: f64 = 0.005;
/// F1-F3 of a measured area function resampled to the codebook's 40 sections (relative).
const RESAMPLED_FORMANT_REL_TOL: f64 = 0.03;

#[test]
fn reference_tables_have_the_expected_vowels() {
    let fant = vowels("fant1960_area_functions.csv");
    let story = vowels("story2008_area_functions.csv");
    assert_eq!(fant.len(), 5);
    assert_eq!(story.len(), 11);
    for (v, af) in fant.iter().chain(&story) {
        let l = af.total_length_cm();
        assert!((15.0..=21.0).contains(&l), "{v}: length {l}");
        assert!(af.min_area_cm2() > 0.0);
    }
    let classes: Vec<char> = fant
        .iter()
        .chain(&story)
        .filter_map(|(v, _)| vowel_class(v))
        .collect();
    for c in ['i', 'a', 'u'] {
        assert_eq!(
            classes.iter().filter(|&&x| x == c).count(),
            2,
            "{c} in each table"
        );
    }
}

#[test]
fn uniform_tube_lossless_quarter_wave_resonances() {
    for (length, n_sections) in [(17.5, 35), (17.5, 40), (15.0, 7)] {
        let af = AreaFunction::uniform_tube(length, 3.0, n_sections).unwrap();
        let f = formants(
            &af,
            &TransferSettings::lossless(),
            &FormantSettings::default(),
        )
        .unwrap();
        let expected: Vec<f64> = (0..5)
            .map(|n| quarter_wave(n, length))
            .filter(|&e| e < 5000.0)
            .collect();
        assert_eq!(
            f.len(),
            expected.len(),
            "{length} cm: {:?}",
            f.frequencies()
        );
        for (got, want) in f.frequencies().iter().zip(&expected) {
            assert!(
                (got - want).abs() <= UNIFORM_REL_TOL * want,
                "{length} cm: {got} vs {want}"
            );
        }
        // Lossless: zero bandwidth.
        assert!(
            f.bandwidths()
                .iter()
                .all(|&b| b < LOSSLESS_BANDWIDTH_MAX_HZ),
            "{:?}",
            f.bandwidths()
        );
        let r = lossless_resonances(&af, 5000.0, 5).unwrap();
        assert_eq!(r.len(), expected.len(), "{length} cm: reference {r:?}");
        for (got, want) in r.iter().zip(&expected) {
            assert!(
                (got - want).abs() <= UNIFORM_REL_TOL * want,
                "reference {got} vs {want}"
            );
        }
    }
}

#[test]
fn losses_move_uniform_tube_resonances_as_theory_says() {
    let af = AreaFunction::uniform_tube(17.5, 3.0, 35).unwrap();
    let fs = FormantSettings::default();
    let lossless = formants(&af, &TransferSettings::lossless(), &fs).unwrap();
    let only = |losses: Losses| TransferSettings {
        losses,
        ..TransferSettings::default()
    };
    let wall = formants(
        &af,
        &only(Losses {
            wall: true,
            ..Losses::NONE
        }),
        &fs,
    )
    .unwrap();
    let all = formants(&af, &TransferSettings::default(), &fs).unwrap();
    let radiation = formants(
        &af,
        &only(Losses {
            radiation: true,
            ..Losses::NONE
        }),
        &fs,
    )
    .unwrap();
    let viscous = formants(
        &af,
        &only(Losses {
            viscous: true,
            thermal: true,
            ..Losses::NONE
        }),
        &fs,
    )
    .unwrap();
    assert_eq!(wall.len(), 5);
    assert_eq!(all.len(), 5);
    for n in 0..5 {
        let f0 = lossless.frequencies()[n];
        // Yielding walls raise every resonance (most at F1: the wall mass is in parallel with
        // the air compliance), by a few percent at most.
        let fw = wall.frequencies()[n];
        assert!(fw > f0, "F{}: wall {fw} <= lossless {f0}", n + 1);
        assert!(
            fw < 1.1 * f0,
            "F{}: wall shift too large {fw} vs {f0}",
            n + 1
        );
        if n > 0 {
            let shift = fw / f0 - 1.0;
            let prev = wall.frequencies()[n - 1] / lossless.frequencies()[n - 1] - 1.0;
            assert!(shift < prev, "wall shift should decrease with frequency");
        }
        // Radiation lowers them (end correction); viscous and thermal losses barely move them.
        assert!(radiation.frequencies()[n] < f0);
        assert!((viscous.frequencies()[n] - f0).abs() < VISCOUS_SHIFT_REL_TOL * f0);
        // Every loss widens the bandwidth from 0.
        for set in [&wall, &all, &radiation, &viscous] {
            assert!(set.bandwidths()[n] > lossless.bandwidths()[n] + 0.1);
        }
        assert!(all.bandwidths()[n] > wall.bandwidths()[n]);
    }
    // F1 of the full model is shifted up by the walls despite the radiation.
    assert!(all.frequencies()[0] > lossless.frequencies()[0]);
    // Plausible bandwidths for a uniform adult tract (tens of Hz to ~200 Hz).
    assert!(
        all.bandwidths().iter().all(|&b| (10.0..300.0).contains(&b)),
        "{:?}",
        all.bandwidths()
    );
}

#[test]
fn vowels_fast_path_matches_independent_lossless_reference() {
    let fs = FormantSettings::default();
    for (file, v, af) in all_vowels() {
        let reference = lossless_resonances(&af, 5000.0, 5).unwrap();
        let fast = formants(&af, &TransferSettings::lossless(), &fs).unwrap();
        assert!(reference.len() >= 3 && fast.len() >= 3, "{file} {v}");
        for n in 0..3 {
            let (r, f) = (reference[n], fast.frequencies()[n]);
            assert!(
                (r - f).abs() <= REFERENCE_REL_TOL * r + REFERENCE_ABS_TOL_HZ,
                "{file} {v} F{}: fast {f:.1} vs reference {r:.1}",
                n + 1
            );
        }
    }
}

#[test]
fn lossy_vowels_fall_in_their_known_regions() {
    let fs = FormantSettings::default();
    let mut checked = 0;
    for (file, v, af) in all_vowels() {
        let Some(class) = vowel_class(&v) else {
            continue;
        };
        let f = formants(&af, &TransferSettings::default(), &fs).unwrap();
        let (f1, f2) = (f.frequencies()[0], f.frequencies()[1]);
        let ok = match class {
            'i' => f1 < 350.0 && f2 > 2000.0,
            'a' => f1 > 600.0 && f2 < 1300.0,
            'u' => f1 < 350.0 && f2 < 900.0,
            _ => unreachable!(),
        };
        assert!(ok, "{file} {v} (/{class}/): F1 {f1:.0} F2 {f2:.0}");
        assert!(
            f.bandwidths().iter().all(|b| b.is_finite() && *b > 0.0),
            "{file} {v}"
        );
        checked += 1;
    }
    assert_eq!(checked, 6);
}

#[test]
fn resampled_vowels_keep_their_formants() {
    // The codebook stores fixed-size area functions: 40 sections must not move F1-F3 much.
    let fs = FormantSettings::default();
    for (file, v, af) in all_vowels() {
        let a = formants(&af, &TransferSettings::default(), &fs).unwrap();
        let r = af.resample(40).unwrap();
        assert!((r.total_length_cm() - af.total_length_cm()).abs() < 1e-9);
        let b = formants(&r, &TransferSettings::default(), &fs).unwrap();
        for n in 0..3 {
            let (x, y) = (a.frequencies()[n], b.frequencies()[n]);
            assert!(
                (x - y).abs() < RESAMPLED_FORMANT_REL_TOL * x,
                "{file} {v} F{}: {x} vs {y}",
                n + 1
            );
        }
    }
}

#[test]
fn closed_tract_has_no_formants_and_no_nan() {
    for position in [0, 10, 34] {
        let mut areas = vec![2.5; 35];
        areas[position] = 0.0;
        let af = AreaFunction::uniform_sections(0.5, &areas).unwrap();
        for s in [TransferSettings::default(), TransferSettings::lossless()] {
            let f = formants(&af, &s, &FormantSettings::default()).unwrap();
            assert!(f.is_empty(), "closure at {position}: {:?}", f.frequencies());
            let sp = spectrum(&af, &s, 5000.0, 101).unwrap();
            assert!(sp.h.iter().all(|h| h.re == 0.0 && h.im == 0.0));
            assert!(sp.magnitude_db().iter().all(|d| *d == DB_FLOOR));
        }
        assert!(lossless_resonances(&af, 5000.0, 5).unwrap().is_empty());
    }
    // A nearly closed tract is still finite.
    let mut areas = vec![2.5; 35];
    areas[12] = 1e-6;
    let af = AreaFunction::uniform_sections(0.5, &areas).unwrap();
    let f = formants(
        &af,
        &TransferSettings::default(),
        &FormantSettings::default(),
    )
    .unwrap();
    assert!(f
        .frequencies()
        .iter()
        .chain(f.bandwidths())
        .all(|x| x.is_finite()));
    let h = transfer_function(&af, &TransferSettings::default(), &[0.0, 100.0, 2000.0]).unwrap();
    assert!(h.iter().all(|h| h.re.is_finite() && h.im.is_finite()));
}

#[test]
fn piriform_fossae_add_a_zero_and_keep_low_formants() {
    let text = data("story2008_area_functions.csv");
    let (_, a) = AreaFunction::parse_vowel_table(&text)
        .unwrap()
        .into_iter()
        .find(|(v, _)| v == "/A/")
        .unwrap();
    let with = a
        .clone()
        .with_side_branch(SideBranch::piriform_fossa())
        .unwrap()
        .with_side_branch(SideBranch::piriform_fossa())
        .unwrap();
    let s = TransferSettings::default();
    let fs = FormantSettings::default();
    let f0 = formants(&a, &s, &fs).unwrap();
    let f1 = formants(&with, &s, &fs).unwrap();
    // The fossae lower the formants (added compliance near the glottis; Dang & Honda 1997
    // report drops of tens to about a hundred Hz), F1-F3 by less than 15 %.
    for n in 0..3 {
        let (x, y) = (f0.frequencies()[n], f1.frequencies()[n]);
        assert!(
            y < x && y > 0.85 * x,
            "F{}: {x} without vs {y} with fossae",
            n + 1
        );
    }
    // A spectral dip near the branch's quarter-wave frequency (about 4.9 kHz).
    let sp = spectrum(&with, &TransferSettings::lossless(), 6000.0, 1201).unwrap();
    let db = sp.magnitude_db();
    let (imin, _) = db
        .iter()
        .enumerate()
        .filter(|(i, _)| sp.freqs_hz[*i] > 4000.0)
        .min_by(|a, b| a.1.total_cmp(b.1))
        .unwrap();
    let fz = sp.freqs_hz[imin];
    assert!((4300.0..5600.0).contains(&fz), "zero at {fz}");
}

#[test]
fn solver_is_reusable_and_consistent() {
    let mut solver =
        FormantSolver::new(TransferSettings::default(), FormantSettings::default()).unwrap();
    let all = all_vowels();
    let first: Vec<_> = all.iter().map(|(_, _, af)| solver.formants(af)).collect();
    let again: Vec<_> = all
        .iter()
        .rev()
        .map(|(_, _, af)| solver.formants(af))
        .collect();
    for (a, b) in first.iter().zip(again.iter().rev()) {
        assert_eq!(a, b);
    }
    // Agrees with a much finer grid (refinement is not limited by the grid). The poles are
    // estimated from real-frequency samples, which is exact for narrow resonances and
    // approximate (about 1 %) for very wide ones (B > 200 Hz, e.g. Fant's /e/ F3).
    let fine = FormantSettings {
        grid_points: 2000,
        ..FormantSettings::default()
    };
    for (i, (_, v, af)) in all.iter().enumerate() {
        let f = formants(af, &TransferSettings::default(), &fine).unwrap();
        for n in 0..3 {
            let (x, y) = (first[i].frequencies()[n], f.frequencies()[n]);
            let (bx, by) = (first[i].bandwidths()[n], f.bandwidths()[n]);
            let (f_tol, b_tol) = if by < NARROW_BANDWIDTH_HZ {
                (FINE_GRID_NARROW_FREQ_REL_TOL, FINE_GRID_NARROW_BW_REL_TOL)
            } else {
                (FINE_GRID_WIDE_FREQ_REL_TOL, FINE_GRID_WIDE_BW_REL_TOL)
            };
            assert!(
                (x - y).abs() < f_tol * y,
                "{v} F{}: {x} vs fine {y} (B {by})",
                n + 1
            );
            assert!(
                (bx - by).abs() < b_tol * by + FINE_GRID_BW_ABS_TOL_HZ,
                "{v} B{}: {bx} vs fine {by}",
                n + 1
            );
        }
    }
}

#[test]
fn invalid_input_is_an_error_not_a_panic() {
    assert!(AreaFunction::new(vec![]).is_err());
    assert!(AreaFunction::new(vec![Section::new(0.5, f64::NAN)]).is_err());
    assert!(AreaFunction::new(vec![Section::new(0.0, 1.0)]).is_err());
    assert!(AreaFunction::new(vec![Section::new(0.5, -1.0)]).is_err());
    let af = AreaFunction::uniform_tube(17.5, 3.0, 10).unwrap();
    assert!(af.resample(0).is_err());
    let bad = FormantSettings {
        max_freq_hz: f64::NAN,
        ..FormantSettings::default()
    };
    assert!(formants(&af, &TransferSettings::default(), &bad).is_err());
    assert!(transfer_function(&af, &TransferSettings::default(), &[-1.0]).is_err());
    assert!(spectrum(&af, &TransferSettings::default(), 0.0, 10).is_err());
}

/// Deterministic xorshift64 in [0, 1) (tests need no RNG crate).
struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[test]
fn random_smooth_tracts_match_the_reference_and_stay_finite() {
    // 300 smooth random 40-section tracts, 14-20 cm, areas 0.05-12 cm^2.
    let mut rng = XorShift(0x00c0_ffee);
    let mut solver =
        FormantSolver::new(TransferSettings::lossless(), FormantSettings::default()).unwrap();
    let mut lossy =
        FormantSolver::new(TransferSettings::default(), FormantSettings::default()).unwrap();
    for case in 0..300 {
        let length = 14.0 + 6.0 * rng.next();
        let c: Vec<f64> = (0..4).map(|_| 2.0 * rng.next() - 1.0).collect();
        let ph: Vec<f64> = (0..4).map(|_| std::f64::consts::TAU * rng.next()).collect();
        let areas: Vec<f64> = (0..40)
            .map(|i| {
                let x = i as f64 / 40.0;
                let v: f64 = 0.5
                    + (0..4)
                        .map(|j| {
                            0.8 * c[j] * ((j + 1) as f64 * std::f64::consts::PI * x + ph[j]).cos()
                        })
                        .sum::<f64>();
                (1.5 * v.exp()).clamp(0.05, 12.0)
            })
            .collect();
        let af = AreaFunction::uniform_sections(length / 40.0, &areas).unwrap();
        let reference = lossless_resonances(&af, 5000.0, 5).unwrap();
        let fast = solver.formants(&af);
        for n in 0..3 {
            let (r, f) = (reference[n], fast.frequencies()[n]);
            assert!(
                (r - f).abs() <= REFERENCE_REL_TOL * r,
                "case {case} F{}: {f} vs {r}",
                n + 1
            );
        }
        let l = lossy.formants(&af);
        assert!(l.len() >= 3, "case {case}: {:?}", l.frequencies());
        assert!(l
            .frequencies()
            .iter()
            .chain(l.bandwidths())
            .all(|x| x.is_finite() && *x > 0.0));
    }
}

/// `formants_near` against the full search on small perturbations of a tract: frequencies
/// within this (Hz) of each other ...
const NEAR_FREQ_TOL_HZ: f64 = 0.05;
/// ... for resonances narrower than this (Hz); wider ones (real-axis sampling, see
/// `solver_is_reusable_and_consistent`) within a relative tolerance.
const NEAR_NARROW_HZ: f64 = 150.0;
const NEAR_WIDE_REL_TOL: f64 = 0.005;

/// How far the followed formant may be from the reference one (Hz): absolute for narrow
/// resonances, relative for wide ones (bandwidth `bw`).
fn near_tolerance_hz(reference_hz: f64, bw: f64) -> f64 {
    if bw < NEAR_NARROW_HZ {
        NEAR_FREQ_TOL_HZ
    } else {
        NEAR_WIDE_REL_TOL * reference_hz
    }
}

/// Every frequency of `found` within [`near_tolerance_hz`] of `reference`'s (same count).
fn assert_near(found: &Formants, reference: &Formants, context: &str) {
    for k in 0..reference.len() {
        let (a, b, bw) = (
            found.frequencies()[k],
            reference.frequencies()[k],
            reference.bandwidths()[k],
        );
        assert!(
            (a - b).abs() <= near_tolerance_hz(b, bw),
            "{context}: F{} found {a}, reference {b} (B {bw})",
            k + 1
        );
    }
}

/// Each section's area scaled by a factor in 1 ± `amplitude` (smoothly varying along the
/// tract, as the inversion's shape perturbations are).
fn perturbed(af: &AreaFunction, rng: &mut XorShift, amplitude: f64) -> AreaFunction {
    let n = af.sections().len();
    let (c1, c2) = (2.0 * rng.next() - 1.0, 2.0 * rng.next() - 1.0);
    let sections = af
        .sections()
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let x = i as f64 / n as f64;
            let w = c1 * (std::f64::consts::PI * x).sin() + c2 * (std::f64::consts::TAU * x).cos();
            Section::new(s.length_cm, s.area_cm2 * (1.0 + amplitude * 0.5 * w))
        })
        .collect();
    AreaFunction::new(sections).unwrap()
}

#[test]
fn formants_near_a_known_tract_match_the_full_search() {
    let mut solver =
        FormantSolver::new(TransferSettings::default(), FormantSettings::default()).unwrap();
    let mut rng = XorShift(0x5eed_f00d);
    let mut checked = 0;
    for (file, v, af) in all_vowels() {
        let base = solver.formants(&af);
        // The tract itself: the search started at its own formants stays on them.
        let same = solver
            .formants_near(&af, base.frequencies())
            .expect("started at its own formants");
        assert_eq!(same.len(), base.len(), "{file} {v}");
        // The tolerances of the perturbed tracts below (measured at most 0.026 Hz narrow).
        assert_near(
            &same,
            &base,
            &format!("{file} {v}, started at its own formants"),
        );
        for amplitude in [0.01, 0.03, 0.06] {
            let p = perturbed(&af, &mut rng, amplitude);
            let full = solver.formants(&p);
            let Some(near) = solver.formants_near(&p, base.frequencies()) else {
                continue;
            };
            assert_eq!(near.len(), base.len(), "{file} {v}");
            if full.len() != base.len() {
                continue; // the full search met another resonance: not the same question
            }
            assert_near(
                &near,
                &full,
                &format!("{file} {v} ±{amplitude}, near vs full"),
            );
            checked += 1;
        }
    }
    assert!(checked >= 30, "only {checked} perturbed tracts compared");
}

#[test]
fn formants_near_a_distant_start_give_up_instead_of_a_wrong_formant() {
    let mut solver =
        FormantSolver::new(TransferSettings::default(), FormantSettings::default()).unwrap();
    let vs = vowels("story2008_area_functions.csv");
    let (_, i) = vs.iter().find(|(v, _)| v == "/i/").unwrap();
    let (_, a) = vs
        .iter()
        .find(|(v, _)| vowel_class(v) == Some('a'))
        .unwrap();
    // Started at /a/'s formants, /i/'s F1 and F2 are hundreds of hertz away: more than half
    // the way to a neighbouring start, so the search declines (the caller then runs the full
    // one) instead of following a root to the wrong formant.
    let start = solver.formants(a);
    assert!(solver.formants_near(i, start.frequencies()).is_none());
    // A closed tract has no formants to follow.
    let mut closed: Vec<Section> = i.sections().to_vec();
    closed[5] = Section::new(closed[5].length_cm, 0.0);
    let closed = AreaFunction::new(closed).unwrap();
    assert!(solver.formants_near(&closed, start.frequencies()).is_none());
}
