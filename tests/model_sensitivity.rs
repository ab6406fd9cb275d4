//! The equilibrium's sensitivity to an activation by implicit differentiation
//! (`model::sensitivity`) against central differences of the whole static solve (the slow
//! reference), at a few postures and muscles.

use vtinv::model::sensitivity::{EquilibriumSensitivity, SensitivityWorkspace};
use vtinv::model::{static_equilibrium, Model, Speaker, StaticSettings, V3};

/// Activation step of the reference differences.
const STEP: f64 = 1e-2;
/// Agreement, relative to the largest node displacement per activation unit, plus an
/// absolute floor (cm per activation unit). The reference's own error is its solves'
/// tolerance (residual 1e-4 cm) over 2 * STEP, 5e-3 cm per unit, plus the O(STEP^2)
/// curvature; the implicit one differs by the static solver's inertial regularisation.
/// Measured (session 10): at most 1.2 % of the scale (DIG, the loose jaw); the clipped
/// tangent instead of the exact one gives 24 % (GGp) and fails.
const REL_TOL: f64 = 0.02;
const ABS_TOL_CM: f64 = 1e-2;

#[test]
fn implicit_sensitivity_matches_differences_of_the_static_solve() {
    let speaker = Speaker::default_male();
    let model = Model::new(&speaker).unwrap();
    let settings = StaticSettings::default();
    let mut ws = SensitivityWorkspace::new(&model);
    // Every muscle differentiated is active, so that the reference is a central difference.
    let postures: [&[(&str, f64)]; 2] = [
        &[("GGp", 0.4), ("SG", 0.2), ("SL", 0.1), ("DIG", 0.1)],
        &[
            ("HG", 0.3),
            ("TEa", 0.2),
            ("GGp", 0.1),
            ("SL", 0.1),
            ("DIG", 0.1),
        ],
    ];
    for pairs in postures {
        let pairs: Vec<(String, f64)> = pairs.iter().map(|(m, a)| (m.to_string(), *a)).collect();
        let map = model.map_from_pairs(&pairs).unwrap();
        let eq = static_equilibrium(&model, &map, None, &settings).unwrap();
        for muscle in ["GGp", "SL", "DIG"] {
            let j = model
                .muscle_names()
                .iter()
                .position(|m| m == muscle)
                .unwrap();
            let mut dx = vec![V3::zeros(); eq.positions.len()];
            EquilibriumSensitivity::factorise(&model, &mut ws, &eq.positions, &map, 1.0)
                .unwrap()
                .of_muscle(&model, &eq.positions, j, &mut dx);
            let solve_at = |a: f64| {
                let mut m = map.clone();
                m[j] = a;
                static_equilibrium(&model, &m, Some(&eq.positions), &settings)
                    .unwrap()
                    .positions
            };
            assert!(map[j] >= STEP);
            let (lo, hi) = (map[j] - STEP, map[j] + STEP);
            let (xp, xm) = (solve_at(hi), solve_at(lo));
            let scale = dx.iter().map(|v| v.norm()).fold(0.0, f64::max);
            let mut worst: f64 = 0.0;
            for n in 0..dx.len() {
                let fd = (xp[n] - xm[n]) / (hi - lo);
                worst = worst.max((fd - dx[n]).norm());
            }
            println!(
                "{pairs:?} d/d{muscle}: largest {scale:.3} cm/unit, worst difference {worst:.2e}"
            );
            assert!(scale > 0.01, "{muscle} moves nothing: {scale}");
            assert!(
                worst <= REL_TOL * scale + ABS_TOL_CM,
                "{muscle}: {worst:e} vs scale {scale}"
            );
        }
    }
}
