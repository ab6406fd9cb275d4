//! The tooth stop of the lower incisors (`vtinv::model::ToothStop`), which the inversion's
//! dynamic re-simulation uses: its limit is the tract's occlusion limit, it holds a jaw the
//! closers would drive through the teeth, and its force and tangent derive from its energy.

mod common;

use vtinv::inverse::dynamic::TOOTH_STOP_STIFFNESS;
use vtinv::model::tract::{TractGrid, TractSettings};
use vtinv::model::{static_equilibrium, Model, Speaker, StaticSettings, StaticStatus};

/// The stop's limit against the tract's (the same piecewise-linear function, written twice):
/// round-off only (cm).
const LIMIT_ABS_TOL_CM: f64 = 1e-12;
/// The tract's slope is a one-sided difference over 1e-6 cm (cm per cm).
const SLOPE_ABS_TOL: f64 = 1e-6;
/// The closed jaw without the stop (premise: the model's known defect, about 1 cm) ...
const UNSTOPPED_THROUGH_MIN_MM: f64 = 5.0;
/// ... and with it: the closers' force over the stop's stiffness, a few hundredths of a mm
/// (measured 0.010 mm against 12.6 mm without, session 20).
const STOPPED_THROUGH_MAX_MM: f64 = 0.05;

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
fn stop_limit_is_the_tracts_occlusion_limit() {
    let (_, _, grid) = speaker_model_grid();
    let stop = grid.tooth_stop(TOOTH_STOP_STIFFNESS);
    assert!(stop.ramp_start_x < stop.ramp_end_x && stop.low_y < stop.high_y);
    // From 1.5 cm behind the ramp to 0.5 cm in front of it, off the kinks.
    let mut x = stop.ramp_start_x - 1.5 + 0.0123;
    let mut checked = 0;
    while x < stop.ramp_end_x + 0.5 {
        let (y, slope) = stop.limit(x);
        let y_tract = grid.occlusion_limit_y_cm(x);
        assert!(
            (y - y_tract).abs() <= LIMIT_ABS_TOL_CM,
            "x {x}: stop {y}, tract {y_tract}"
        );
        let slope_tract = grid.occlusion_limit_slope(x);
        assert!(
            (slope - slope_tract).abs() <= SLOPE_ABS_TOL,
            "x {x}: slope {slope} vs {slope_tract}"
        );
        x += 0.01;
        checked += 1;
    }
    assert!(checked > 200);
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
