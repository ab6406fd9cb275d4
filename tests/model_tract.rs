//! Acceptance tests of the area function (issue 3, item 1): validity and length of the rest
//! and single-muscle shapes, directions of GGp and HG, a tongue pressed to the palate, the lip
//! tube, resampling, determinism, bad input and speed.

use vtinv::model::lips::{self, lip_points, lip_tube};
use vtinv::model::tract::{area_function, GridRegion, TractGrid, TractSettings, TractShape};
use vtinv::model::{static_equilibrium, Model, Simulator, SimulatorSettings, V3};

/// Acceptance range of the total length glottis to lips (cm), issue 3.
const MIN_LENGTH_CM: f64 = 15.0;
const MAX_LENGTH_CM: f64 = 19.0;
/// Duration of the single-muscle runs (s).
const RUN_S: f64 = 0.2;
/// A pressed tongue must bring the smallest area at least this close to 0 (cm²) if it does
/// not close the tract completely.
const NEAR_CLOSURE_CM2: f64 = 0.05;
/// A tongue pressed sideways to the palate leaves at most this channel (cm²).
const NARROW_CHANNEL_CM2: f64 = 0.3;
/// Smallest relative change counted as "narrower" / "wider" in the direction tests.
const DIRECTION_MARGIN: f64 = 0.01;
/// The codebook's number of sections.
const CODEBOOK_SECTIONS: usize = 40;
/// Resampling must keep the total length to this (cm).
const LENGTH_TOLERANCE_CM: f64 = 1e-9;

fn model() -> Model {
    Model::default_male()
}

fn map_of(model: &Model, pairs: &[(&str, f64)]) -> Vec<f64> {
    let pairs: Vec<(String, f64)> = pairs.iter().map(|(n, v)| (n.to_string(), *v)).collect();
    model.map_from_pairs(&pairs).unwrap()
}

fn simulate(model: &Model, pairs: &[(&str, f64)], seconds: f64) -> Vec<V3> {
    let map = map_of(model, pairs);
    let mut sim = Simulator::new(model, SimulatorSettings::default()).unwrap();
    let steps = (seconds / sim.settings.step_s).round() as usize;
    for _ in 0..steps {
        sim.step(&map).unwrap();
    }
    sim.positions().to_vec()
}

fn print_shape(name: &str, t: &TractShape) {
    println!(
        "{name}: {} sections, length {:.2} cm, min area {:.3} cm2 at section {}, closure {}, contact {}, lips {:.2} cm2 x {:.2} cm, fossae at {:.2} cm",
        t.sections.len(),
        t.total_length_cm(),
        t.min_area_cm2,
        t.min_area_index,
        t.closure,
        t.contact,
        t.lips.area_cm2,
        t.lips.length_cm,
        t.branches[0].position_cm
    );
    let mut x = 0.0;
    let mut line = String::from("  distance from glottis (cm): area (cm2)\n  ");
    for (i, s) in t.sections.iter().enumerate() {
        x += s.length_cm;
        line += &format!("{x:5.2}:{:5.2}  ", s.area_cm2);
        if i % 8 == 7 {
            line += "\n  ";
        }
    }
    println!("{line}");
    let (a40, l40) = t.resampled(CODEBOOK_SECTIONS);
    println!(
        "  resampled to {CODEBOOK_SECTIONS} x {:.3} cm: {}",
        l40 / CODEBOOK_SECTIONS as f64,
        a40.iter()
            .map(|a| format!("{a:.2}"))
            .collect::<Vec<_>>()
            .join(" ")
    );
}

fn check_valid(name: &str, t: &TractShape) {
    for (i, s) in t.sections.iter().enumerate() {
        assert!(
            s.area_cm2.is_finite() && s.area_cm2 >= 0.0,
            "{name}: section {i} area {}",
            s.area_cm2
        );
        assert!(
            s.length_cm.is_finite() && s.length_cm > 0.0,
            "{name}: section {i} length {}",
            s.length_cm
        );
    }
    for b in &t.branches {
        assert!(b.position_cm >= 0.0 && b.position_cm < t.total_length_cm());
        assert!(b
            .sections
            .iter()
            .all(|s| s.length_cm > 0.0 && s.area_cm2 > 0.0 && s.area_cm2.is_finite()));
    }
    assert!(t.centreline.iter().flatten().all(|v| v.is_finite()));
    assert_eq!(t.regions.len(), t.sections.len());
    let (a, l) = t.resampled(CODEBOOK_SECTIONS);
    assert_eq!(a.len(), CODEBOOK_SECTIONS);
    assert!(a.iter().all(|v| v.is_finite() && *v >= 0.0));
    assert!((l - t.total_length_cm()).abs() < LENGTH_TOLERANCE_CM);
}

fn check_open(name: &str, t: &TractShape) {
    check_valid(name, t);
    let len = t.total_length_cm();
    assert!(
        (MIN_LENGTH_CM..=MAX_LENGTH_CM).contains(&len),
        "{name}: total length {len:.2} cm outside [{MIN_LENGTH_CM}, {MAX_LENGTH_CM}]"
    );
    assert!(!t.closure, "{name}: unexpected closure");
    assert_eq!(t.fallbacks, 0, "{name}: grid lines missed the tongue");
}

/// Mean area of the palatal region (oral lines under the hard palate and the front lines)
/// and of the oropharynx (pharynx lines between the hyoid's rest height and the polar centre).
fn region_means(model: &Model, t: &TractShape) -> (f64, f64) {
    let hyoid_y = model.named_points(&model.body.rest)["hyoid"][1];
    let (mut oral, mut no, mut phar, mut np) = (0.0, 0, 0.0, 0);
    for (i, s) in t.sections.iter().enumerate().take(t.n_grid_sections) {
        let c = t.centreline[i];
        match t.regions[i] {
            GridRegion::Oral if c[0] > -5.5 => {
                oral += s.area_cm2;
                no += 1;
            }
            GridRegion::Front => {
                oral += s.area_cm2;
                no += 1;
            }
            GridRegion::Pharynx if c[1] > hyoid_y => {
                phar += s.area_cm2;
                np += 1;
            }
            _ => {}
        }
    }
    assert!(no > 3 && np > 3);
    (oral / no as f64, phar / np as f64)
}

#[test]
fn rest_and_single_muscle_shapes_give_valid_area_functions() {
    let m = model();
    let settings = TractSettings::default();
    let rest = area_function(&m, &m.body.rest, &m.rest_map(), &settings).unwrap();
    print_shape("rest", &rest);
    check_open("rest", &rest);
    assert_eq!(rest.branches.len(), 2, "two piriform fossae");
    for muscle in ["GGp", "HG", "SG", "GGa"] {
        let x = simulate(&m, &[(muscle, 1.0)], RUN_S);
        let t = area_function(&m, &x, &m.rest_map(), &settings).unwrap();
        print_shape(muscle, &t);
        check_open(muscle, &t);
    }
}

#[test]
fn ggp_narrows_the_palatal_region_and_widens_the_pharynx_hg_the_reverse() {
    let m = model();
    let grid = TractGrid::new(&m, &TractSettings::default()).unwrap();
    let rest = grid.area_function(&m, &m.body.rest, &m.rest_map()).unwrap();
    let (oral0, phar0) = region_means(&m, &rest);
    let ggp = grid
        .area_function(&m, &simulate(&m, &[("GGp", 1.0)], RUN_S), &m.rest_map())
        .unwrap();
    let hg = grid
        .area_function(&m, &simulate(&m, &[("HG", 1.0)], RUN_S), &m.rest_map())
        .unwrap();
    let (oral_p, phar_p) = region_means(&m, &ggp);
    let (oral_h, phar_h) = region_means(&m, &hg);
    println!(
        "mean areas (cm2) palatal / oropharynx: rest {oral0:.2} / {phar0:.2}, GGp {oral_p:.2} / {phar_p:.2}, HG {oral_h:.2} / {phar_h:.2}"
    );
    assert!(
        oral_p < oral0 * (1.0 - DIRECTION_MARGIN),
        "GGp must narrow the palatal region"
    );
    assert!(
        phar_p > phar0 * (1.0 + DIRECTION_MARGIN),
        "GGp must widen the pharynx"
    );
    assert!(
        oral_h > oral0 * (1.0 + DIRECTION_MARGIN),
        "HG must widen the palatal region"
    );
    assert!(
        phar_h < phar0 * (1.0 - DIRECTION_MARGIN),
        "HG must narrow the pharynx"
    );
}

#[test]
fn a_tongue_pressed_to_the_palate_closes_the_tract_without_nan() {
    let m = model();
    let grid = TractGrid::new(&m, &TractSettings::default()).unwrap();
    // The brief's MAP (GGp 1, SG 1, GGm 0.5) lifts the dorsum but leaves it about 0.8 cm below
    // the palate (no contact) in this model; the tongue reaches the palate only when the jaw
    // closers lift it. GGp + TEa presses the tongue sides to the palate (an /i/-like narrow
    // channel stays open in the midline); adding TEp closes the tract at the alveolar ridge.
    let brief = map_of(&m, &[("GGp", 1.0), ("SG", 1.0), ("GGm", 0.5)]);
    let s = static_equilibrium(&m, &brief, None, &Default::default()).unwrap();
    let t = grid.area_function(&m, &s.positions, &brief).unwrap();
    println!(
        "GGp+SG+GGm(0.5): {} shell contacts, min area {:.3} cm2, closure {}",
        s.contacts, t.min_area_cm2, t.closure
    );
    check_valid("GGp+SG+GGm", &t);
    let channel = map_of(&m, &[("GGp", 1.0), ("TEa", 1.0)]);
    let s = static_equilibrium(&m, &channel, None, &Default::default()).unwrap();
    let t = grid.area_function(&m, &s.positions, &channel).unwrap();
    println!(
        "GGp+TEa: {} shell contacts, min area {:.3} cm2 at section {}, closure {}",
        s.contacts, t.min_area_cm2, t.min_area_index, t.closure
    );
    check_valid("GGp+TEa", &t);
    assert!(s.contacts > 0 && t.contact && t.min_area_cm2 < NARROW_CHANNEL_CM2);

    let map = map_of(&m, &[("GGp", 1.0), ("TEa", 1.0), ("TEp", 1.0)]);
    let s = static_equilibrium(&m, &map, None, &Default::default()).unwrap();
    assert!(s.contacts > 0, "the tongue must touch the shell");
    let t = grid.area_function(&m, &s.positions, &map).unwrap();
    print_shape("GGp+TEa+TEp (pressed)", &t);
    check_valid("pressed", &t);
    assert!(t.contact);
    assert!(
        t.closure || t.min_area_cm2 < NEAR_CLOSURE_CM2,
        "pressed tongue: min area {}",
        t.min_area_cm2
    );
    if t.closure {
        assert_eq!(t.min_area_cm2, 0.0);
        assert_eq!(t.sections[t.min_area_index].area_cm2, 0.0);
        let (a, _) = t.resampled(CODEBOOK_SECTIONS);
        assert!(a.contains(&0.0), "resampling keeps the closure");
    }
}

#[test]
fn lip_rounding_and_jaw_opening_move_the_lip_tube() {
    let m = model();
    let grid = TractGrid::new(&m, &TractSettings::default()).unwrap();
    let oo = m.body.muscle_index("OO").expect("the MAP has OO");
    let mut round = m.rest_map();
    round[oo] = 1.0;
    let spread = grid.area_function(&m, &m.body.rest, &m.rest_map()).unwrap();
    let rounded = grid.area_function(&m, &m.body.rest, &round).unwrap();
    println!(
        "lips OO=0: {:?}\nlips OO=1: {:?}",
        spread.lips, rounded.lips
    );
    assert!(rounded.lips.area_cm2 < spread.lips.area_cm2);
    assert!(rounded.lips.length_cm > spread.lips.length_cm);
    assert!(rounded.lips.protrusion_cm > 0.0 && spread.lips.protrusion_cm == 0.0);
    // The lip tube is the last part of the area function.
    let last = *rounded.sections.last().unwrap();
    assert_eq!(last.area_cm2, rounded.lips.area_cm2);
    assert!(rounded.total_length_cm() > spread.total_length_cm());
    // /u/-like figures at rest jaw.
    assert!((0.2..=0.5).contains(&rounded.lips.area_cm2));
    assert!((1.5..=2.0).contains(&rounded.lips.length_cm));
    assert!((2.0..=3.0).contains(&spread.lips.area_cm2));

    let dig = map_of(&m, &[("DIG", 1.0)]);
    let s = static_equilibrium(&m, &dig, None, &Default::default()).unwrap();
    let open = lip_tube(&m, &s.positions, 0.0);
    println!("DIG=1 static: {open:?}");
    assert!(open.jaw_opening_cm > 0.0, "DIG opens the jaw");
    assert!(open.area_cm2 > spread.lips.area_cm2);
    let t = grid.area_function(&m, &s.positions, &dig).unwrap();
    print_shape("DIG static", &t);
    check_valid("DIG", &t);

    // XRMB-like lip points: mm, LL lower when the jaw opens, both forward when rounding.
    let p0 = lip_points(&spread.lips);
    let p_open = lip_points(&open);
    let p_round = lip_points(&rounded.lips);
    println!("UL/LL (mm): rest {p0:?}, open {p_open:?}, rounded {p_round:?}");
    assert!(p_open.ll_mm[1] < p0.ll_mm[1]);
    assert!(p_round.ul_mm[0] > p0.ul_mm[0] && p_round.ll_mm[0] > p0.ll_mm[0]);
    assert!(p0.ul_mm[1] > p0.ll_mm[1]);
    let _ = lips::LipSettings::default();
}

#[test]
fn same_input_same_output() {
    let m = model();
    let x = simulate(&m, &[("GGp", 0.7), ("HG", 0.2)], 0.05);
    let map = m.rest_map();
    let a = area_function(&m, &x, &map, &TractSettings::default()).unwrap();
    let b = area_function(&m, &x, &map, &TractSettings::default()).unwrap();
    assert_eq!(a, b);
    let bits = |t: &TractShape| -> Vec<u64> {
        t.sections
            .iter()
            .flat_map(|s| [s.length_cm.to_bits(), s.area_cm2.to_bits()])
            .collect()
    };
    assert_eq!(bits(&a), bits(&b));
}

#[test]
fn bad_input_is_refused() {
    let m = model();
    let s = TractSettings::default();
    assert!(area_function(&m, &m.body.rest[..10], &m.rest_map(), &s).is_err());
    let mut x = m.body.rest.clone();
    x[5].y = f64::NAN;
    assert!(area_function(&m, &x, &m.rest_map(), &s).is_err());
    assert!(area_function(&m, &m.body.rest, &[0.0; 3], &s).is_err());
    let bad = TractSettings {
        spacing_cm: 0.0,
        ..TractSettings::default()
    };
    assert!(area_function(&m, &m.body.rest, &m.rest_map(), &bad).is_err());
}

#[test]
fn the_teeth_stop_a_jaw_closed_through_them() {
    let m = model();
    let grid = TractGrid::new(&m, &TractSettings::default()).unwrap();
    // The mechanical model has no tooth contact: TEa alone lifts the lower incisor far above
    // the upper one. The area function stops it at occlusion instead of closing the tract.
    let map = map_of(&m, &[("TEa", 1.0)]);
    let s = static_equilibrium(&m, &map, None, &Default::default()).unwrap();
    let t = grid.area_function(&m, &s.positions, &map).unwrap();
    let raw = lips::jaw_opening_cm(&m, &s.positions);
    println!(
        "TEa: raw jaw opening {raw:.2} cm, used {:.2} cm, teeth clenched {}, {} contacts, min area {:.3} cm2 at {}",
        t.lips.jaw_opening_cm, t.teeth_clenched, s.contacts, t.min_area_cm2, t.min_area_index
    );
    check_valid("TEa", &t);
    assert!(t.teeth_clenched && t.lips.jaw_opening_cm > raw);
    // How far through the teeth it went (the inversion's `jaw_through_teeth_mm`): the known
    // defect is large, about a centimetre under TEa alone (this fails once the mechanics get
    // a tooth contact, which is then the fix to document); nothing at rest, where the lower
    // tip is 6 mm below the upper one.
    let through = grid.jaw_through_teeth_cm(&s.positions);
    assert!(
        through > 0.5,
        "TEa closes the jaw {through} cm through the teeth"
    );
    assert_eq!(grid.jaw_through_teeth_cm(&m.body.rest), 0.0);
    assert!(grid.jaw_clearance_cm(&m.body.rest) > 0.4);
    if s.contacts == 0 {
        assert!(!t.closure, "clenched teeth alone must not close the tract");
    }
    // The default glottis is the speaker file's.
    let sp = TractSettings::for_speaker(&vtinv::model::Speaker::default_male());
    let a = area_function(&m, &m.body.rest, &m.rest_map(), &sp).unwrap();
    let b = area_function(&m, &m.body.rest, &m.rest_map(), &TractSettings::default()).unwrap();
    assert_eq!(a.sections, b.sections);
}

/// Random MAPs (fixed seed): every static shape gives a valid area function.
#[test]
fn random_maps_give_valid_area_functions() {
    const COUNT: usize = 8;
    /// The lip tube adds up to 0.8 cm of protrusion to the 15-19 cm tract.
    const MAX_ROUNDED_LENGTH_CM: f64 = MAX_LENGTH_CM + 1.0;
    let m = model();
    let grid = TractGrid::new(&m, &TractSettings::default()).unwrap();
    let mut seed: u64 = 0x5eed;
    let mut rnd = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let n = m.muscle_names().len();
    for k in 0..COUNT {
        let map: Vec<f64> = (0..n)
            .map(|_| if rnd() < 0.6 { 0.0 } else { rnd() })
            .collect();
        let s = static_equilibrium(&m, &map, None, &Default::default()).unwrap();
        let t = grid.area_function(&m, &s.positions, &map).unwrap();
        let name = format!("random MAP {k}");
        check_valid(&name, &t);
        assert_eq!(t.fallbacks, 0, "{name}");
        let len = t.total_length_cm();
        assert!(
            (MIN_LENGTH_CM..=MAX_ROUNDED_LENGTH_CM).contains(&len),
            "{name}: length {len:.2}"
        );
        if t.closure {
            assert!(t.contact, "{name}: a closure needs a contact");
        }
    }
}
