//! The tooth stop of the lower incisors (`vtinv::model::ToothStop`), which the inversion's
//! dynamic re-simulation uses: its limit is the tract's occlusion limit, it holds a jaw the
//! closers would drive through the teeth, and its force and tangent derive from its energy.

mod common;

use std::path::PathBuf;
use vtinv::model::params::TOOTH_STOP_STIFFNESS;
use vtinv::model::tract::{TractGrid, TractSettings};
use vtinv::model::{
    static_equilibrium, Model, Simulator, SimulatorSettings, Speaker, StaticSettings, StaticStatus,
};

/// Continuity of the limit at its kinks: the change over 2e-9 cm of x, at most the ramp's
/// slope (2) times that plus round-off (cm); a step would be the 0.4 cm between the levels.
const KINK_JUMP_TOL_CM: f64 = 1e-8;
/// The slope against a central difference of the limit over 2e-6 cm (exact for a linear
/// piece up to round-off).
const SLOPE_ABS_TOL: f64 = 1e-6;
/// The closed jaw without the stop (premise: the model's known defect, about 1 cm) ...
const UNSTOPPED_THROUGH_MIN_MM: f64 = 5.0;
/// ... and with it: the closers' force over the stop's stiffness, a few hundredths of a mm
/// (measured 0.010 mm against 12.6 mm without, session 20).
const STOPPED_THROUGH_MAX_MM: f64 = 0.05;
/// The same while the jaw moves: the closing jaw arrives at the stop with some speed
/// (measured 0.143 mm at the deepest 2 ms step of 0.5 s, 0.014 mm over `simulate`'s 10 ms
/// frames of 0.3 s, session 20).
const STOPPED_THROUGH_MAX_DYNAMIC_MM: f64 = 0.25;

fn speaker_model_grid() -> (Speaker, Model, TractGrid) {
    let speaker = Speaker::default_male();
    let model = Model::new(&speaker).unwrap();
    let grid = TractGrid::new(&model, &TractSettings::for_speaker(&speaker)).unwrap();
    (speaker, model, grid)
}

/// Jaw closers that close the paper's jaw through the upper teeth.
fn clench(model: &Model) -> Vec<f64> {
    model
        .map_from_pairs(&[("TEa".into(), 1.0), ("MP".into(), 0.8)])
        .unwrap()
}

#[test]
fn stop_limit_is_the_occlusion_limit_continuous_with_its_slope() {
    let (speaker, _, grid) = speaker_model_grid();
    let stop = grid.tooth_stop(TOOTH_STOP_STIFFNESS);
    // The levels: the overbite above the upper tip well behind it, the edge clearance below
    // it at the edge (TractSettings' 0.3 cm overbite).
    let overbite = TractSettings::for_speaker(&speaker).max_overbite_cm;
    assert!((stop.high_y - stop.low_y) > overbite);
    let ramp_back = stop.upper_tip_x - stop.edge_zone_cm - stop.ramp_cm;
    let ramp_front = stop.upper_tip_x - stop.edge_zone_cm;
    assert_eq!(stop.limit(ramp_back - 0.5), (stop.high_y, 0.0));
    assert_eq!(stop.limit(stop.upper_tip_x + 0.2), (stop.low_y, 0.0));
    // Continuous at both kinks.
    for kink in [ramp_back, ramp_front] {
        let jump = stop.limit(kink + 1e-9).0 - stop.limit(kink - 1e-9).0;
        assert!(jump.abs() <= KINK_JUMP_TOL_CM, "jump {jump} at x = {kink}");
    }
    // The slope is the limit's derivative, and the tract uses this very limit.
    let mut x = ramp_back - 1.0 + 0.0123;
    let mut on_ramp = 0;
    while x < stop.upper_tip_x + 0.5 {
        let (y, slope) = stop.limit(x);
        let h = 1e-6;
        if (x - ramp_back).abs() > h && (x - ramp_front).abs() > h {
            let fd = (stop.limit(x + h).0 - stop.limit(x - h).0) / (2.0 * h);
            assert!(
                (slope - fd).abs() <= SLOPE_ABS_TOL,
                "x {x}: slope {slope} vs {fd}"
            );
            on_ramp += usize::from(slope != 0.0);
        }
        assert_eq!(grid.occlusion_limit_y_cm(x), y, "x {x}");
        x += 0.01;
    }
    assert!(on_ramp >= 15, "{on_ramp} points on the ramp");
}

#[test]
fn the_stop_holds_a_clenched_jaw_at_the_teeth() {
    let (_, model, grid) = speaker_model_grid();
    let map = clench(&model);
    let settings = StaticSettings::default();
    let free = static_equilibrium(&model, &map, None, &settings).unwrap();
    let free_mm = 10.0 * grid.jaw_through_teeth_cm(&free.positions);
    assert!(
        free_mm > UNSTOPPED_THROUGH_MIN_MM,
        "premise: without the stop the jaw closes {free_mm} mm through the teeth"
    );
    let stopped_model = model.with_tooth_stop(Some(grid.tooth_stop(TOOTH_STOP_STIFFNESS)));
    let stopped = static_equilibrium(&stopped_model, &map, None, &settings).unwrap();
    assert_eq!(stopped.status, StaticStatus::Converged);
    let stopped_mm = 10.0 * grid.jaw_through_teeth_cm(&stopped.positions);
    println!("jaw through the teeth: {free_mm:.2} mm free, {stopped_mm:.3} mm stopped");
    assert!(
        stopped_mm <= STOPPED_THROUGH_MAX_MM,
        "with the stop the jaw is {stopped_mm} mm through the teeth"
    );
    // Without the stop nothing changes (the default model has none).
    let again = static_equilibrium(&model.with_tooth_stop(None), &map, None, &settings).unwrap();
    assert_eq!(again.positions, free.positions);
}

#[test]
fn stop_force_is_minus_its_energy_gradient_and_the_tangent_its_derivative() {
    /// Energy slope (five-point difference) against -f.d, relative ...
    const FORCE_REL_TOL: f64 = 1e-11;
    /// ... plus the round-off of the energy differences, 1.5 E eps / h = 2.6e-4 with the
    /// stop's 8e7 erg at 1.26 cm through (measured difference 1.5e-4 of -f.d = 7.9e7,
    /// session 20).
    const FORCE_ABS_TOL: f64 = 1e-3;
    /// The exact tangent against differences of the forces (relative norm; measured 4.0e-7).
    const TANGENT_REL_TOL: f64 = 1e-6;
    const H: f64 = 1e-4;
    let (_, model, grid) = speaker_model_grid();
    // Where the stop pushes hard: the unstopped clenched equilibrium, incisors deep through.
    let free = static_equilibrium(&model, &clench(&model), None, &StaticSettings::default())
        .unwrap()
        .positions;
    assert!(grid.jaw_through_teeth_cm(&free) > 0.5 * UNSTOPPED_THROUGH_MIN_MM / 10.0);
    let stopped = model.with_tooth_stop(Some(grid.tooth_stop(TOOTH_STOP_STIFFNESS)));
    let sys = &stopped.system;
    let nr = sys.pattern.n;
    let mut q0 = vec![0.0; nr];
    sys.dofs.restrict(&free, &mut q0);
    let d = common::fd_direction(&stopped);
    let map = clench(&stopped);
    let (de, fd, rel) = common::static_fd_check(&stopped, &map, &q0, &d, H);
    let (_, fd_free, _) = common::static_fd_check(&model, &map, &q0, &d, H);
    println!(
        "energy slope {de:.6e} vs -f.d {fd:.6e} (difference {:.1e}; the stop's share \
         {:.3e}); tangent relative error {rel:.1e}",
        de - fd,
        fd - fd_free
    );
    // The stop does act here (premise).
    assert!((fd - fd_free).abs() > 1e3 * FORCE_ABS_TOL);
    common::assert_fd_check((de, fd, rel), FORCE_REL_TOL, FORCE_ABS_TOL, TANGENT_REL_TOL);
}

#[test]
fn the_stop_holds_a_clenching_jaw_in_motion() {
    let (_, model, grid) = speaker_model_grid();
    let stopped = model.with_tooth_stop(Some(grid.tooth_stop(TOOTH_STOP_STIFFNESS)));
    let deepest = |m: &Model| -> f64 {
        let map = clench(m);
        let mut sim = Simulator::new(m, SimulatorSettings::default()).unwrap();
        let mut worst: f64 = 0.0;
        for _ in 0..250 {
            sim.step(&map).unwrap();
            worst = worst.max(10.0 * grid.jaw_through_teeth_cm(sim.positions()));
        }
        worst
    };
    let (free_mm, stopped_mm) = (deepest(&model), deepest(&stopped));
    println!("0.5 s of clenching: jaw through the teeth {free_mm:.2} mm free, {stopped_mm:.3} mm stopped");
    assert!(free_mm > UNSTOPPED_THROUGH_MIN_MM, "premise: {free_mm} mm");
    assert!(
        stopped_mm <= STOPPED_THROUGH_MAX_DYNAMIC_MM,
        "with the stop the moving jaw went {stopped_mm} mm through the teeth"
    );
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vtinv-teeth-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Deepest lower incisor (`jaw_incisor`) through the occlusion limit over a run file's frames
/// (mm).
fn deepest_in_run(path: &std::path::Path, grid: &TractGrid) -> f64 {
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let frames = run
        .get("frames")
        .and_then(|f| f.as_array())
        .or_else(|| run.as_array())
        .expect("frames");
    assert!(!frames.is_empty());
    frames
        .iter()
        .map(|f| {
            let p = &f["points"]["jaw_incisor"];
            let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
            10.0 * (y - grid.occlusion_limit_y_cm(x)).max(0.0)
        })
        .fold(0.0, f64::max)
}

#[test]
fn simulate_and_articulate_take_the_stop() {
    let (_, _, grid) = speaker_model_grid();
    let dir = temp_dir("cli");
    let run = |extra: &[&str], name: &str| -> f64 {
        let out = dir.join(name);
        let mut args = vec![
            "simulate",
            "--activation",
            "TEa=1,MP=0.8",
            "--duration",
            "0.3",
        ];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", out.to_str().unwrap()]);
        let o = common::vtinv(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        deepest_in_run(&out, &grid)
    };
    let (free_mm, stopped_mm) = (
        run(&[], "free.json"),
        run(&["--tooth-stop"], "stopped.json"),
    );
    println!("simulate: {free_mm:.2} mm free, {stopped_mm:.3} mm stopped");
    assert!(free_mm > UNSTOPPED_THROUGH_MIN_MM, "premise: {free_mm} mm");
    assert!(
        stopped_mm <= STOPPED_THROUGH_MAX_DYNAMIC_MM,
        "{stopped_mm} mm"
    );
    // `articulate` takes it too (a shipped sequence; its jaw stays out of the teeth).
    let sequence =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("corpora/sequences/aia.toml");
    let out = dir.join("aia.json");
    let o = common::vtinv(&[
        "articulate",
        sequence.to_str().unwrap(),
        "--tooth-stop",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let aia_mm = deepest_in_run(&out, &grid);
    println!("articulate aia.toml with the stop: {aia_mm:.3} mm");
    assert!(aia_mm <= STOPPED_THROUGH_MAX_DYNAMIC_MM, "{aia_mm} mm");
    let _ = std::fs::remove_dir_all(&dir);
}
