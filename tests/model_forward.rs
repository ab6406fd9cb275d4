//! Acceptance tests of the forward model (issue 2): Fig. 8 muscle actions, constraints,
//! stability, numerics against slow references, determinism, CLI errors.

mod common;
use common::vtinv;

use vtinv::model::assembly::{MatrixValues, SpdSolver};
use vtinv::model::forces::MatrixCoefficients;
use vtinv::model::mesh::{tongue_node, RAYS, RINGS};
use vtinv::model::{Model, Simulator, SimulatorSettings, V3};

/// Minimum displacement asserted for a 200 ms single-muscle activation (cm).
const MIN_DISPLACEMENT_CM: f64 = 0.2;
const VOLUME_TOLERANCE: f64 = 0.02;
const CONDYLE_TOLERANCE_CM: f64 = 0.01;
const PENETRATION_TOLERANCE_CM: f64 = 0.05;
/// Fraction of the peak displacement (of the energy) left 3 s after a push is released.
const RELEASE_DISPLACEMENT_LEFT: f64 = 0.15;
const RELEASE_ENERGY_LEFT: f64 = 0.02;
/// The static solve of the zero MAP from the released shape lands this close to the rest
/// shape (cm): the solver's update tolerance is 1e-5 cm (measured 1.2e-10 cm, session 10).
const SETTLE_OFF_REST_CM: f64 = 3e-5;

/// Tongue mass against density x summed rest volumes: the same 120 terms summed in another
/// order, round-off only (120 eps = 2.7e-14; measured 1.5e-16, session 10).
const TONGUE_MASS_REL_TOL: f64 = 1e-13;
/// The layer mass README states (g), to its printed rounding.
const README_TONGUE_MASS_G: f64 = 47.7;
const README_TONGUE_MASS_ROUNDING_G: f64 = 0.05;

fn model() -> Model {
    Model::default_male()
}

struct Run {
    final_x: Vec<V3>,
    max_volume_error: f64,
    max_condyle_error: f64,
    max_penetration: f64,
}

fn run(model: &Model, pairs: &[(&str, f64)], seconds: f64) -> Run {
    let pairs: Vec<(String, f64)> = pairs.iter().map(|(n, v)| (n.to_string(), *v)).collect();
    let map = model.map_from_pairs(&pairs).unwrap();
    let mut sim = Simulator::new(model, SimulatorSettings::default()).unwrap();
    let steps = (seconds / sim.settings.step_s).round() as usize;
    let (mut vol, mut cond, mut pen) = (0.0f64, 0.0f64, 0.0f64);
    for _ in 0..steps {
        sim.step(&map).unwrap();
        let x = sim.positions();
        vol = vol.max(
            model
                .volume_errors(x)
                .iter()
                .fold(0.0f64, |m, v| m.max(v.abs())),
        );
        let c = model.condyle_path_errors(x);
        cond = cond.max(c[0].max(c[1]));
        pen = pen.max(model.max_penetration(x));
    }
    Run {
        final_x: sim.positions().to_vec(),
        max_volume_error: vol,
        max_condyle_error: cond,
        max_penetration: pen,
    }
}

fn displacement(model: &Model, x: &[V3], point: &str) -> (f64, f64) {
    let a = model.named_points(&model.body.rest)[point];
    let b = model.named_points(x)[point];
    (b[0] - a[0], b[1] - a[1])
}

fn check_constraints(name: &str, r: &Run) {
    assert!(
        r.max_volume_error <= VOLUME_TOLERANCE,
        "{name}: a mesh volume changed by {:.2} %",
        100.0 * r.max_volume_error
    );
    assert!(
        r.max_condyle_error <= CONDYLE_TOLERANCE_CM,
        "{name}: condyle {:.4} cm off its path",
        r.max_condyle_error
    );
    assert!(
        r.max_penetration <= PENETRATION_TOLERANCE_CM,
        "{name}: tongue {:.3} cm into the shell",
        r.max_penetration
    );
}

#[test]
fn fig8_extrinsic_muscles_move_the_tongue_as_the_paper_shows() {
    let m = model();
    // GGp: dorsum up and forward.
    let r = run(&m, &[("GGp", 1.0)], 0.2);
    let (dx, dy) = displacement(&m, &r.final_x, "tongue_dorsum");
    println!("GGp dorsum ({dx:.3}, {dy:.3}) cm");
    assert!(
        dx > 0.0 && dy > 0.0 && dx.hypot(dy) >= MIN_DISPLACEMENT_CM,
        "GGp dorsum ({dx}, {dy})"
    );
    check_constraints("GGp", &r);
    // HG: dorsum down and back.
    let r = run(&m, &[("HG", 1.0)], 0.2);
    let (dx, dy) = displacement(&m, &r.final_x, "tongue_dorsum");
    println!("HG dorsum ({dx:.3}, {dy:.3}) cm");
    assert!(
        dx < 0.0 && dy < 0.0 && dx.hypot(dy) >= MIN_DISPLACEMENT_CM,
        "HG dorsum ({dx}, {dy})"
    );
    check_constraints("HG", &r);
    // SG: back and up.
    let r = run(&m, &[("SG", 1.0)], 0.2);
    let (dx, dy) = displacement(&m, &r.final_x, "tongue_dorsum");
    println!("SG dorsum ({dx:.3}, {dy:.3}) cm");
    assert!(
        dx < 0.0 && dy > 0.0 && dx.hypot(dy) >= MIN_DISPLACEMENT_CM,
        "SG dorsum ({dx}, {dy})"
    );
    check_constraints("SG", &r);
    // GGa: the front lowers and a midline groove forms (midsagittal sinks below parasagittal).
    let r = run(&m, &[("GGa", 1.0)], 0.2);
    let (tx, ty) = displacement(&m, &r.final_x, "tongue_tip");
    println!("GGa tip ({tx:.3}, {ty:.3}) cm");
    assert!(
        ty < 0.0 && tx.hypot(ty) >= MIN_DISPLACEMENT_CM,
        "GGa tip ({tx}, {ty})"
    );
    let groove = |x: &[V3]| -> f64 {
        (1..=2)
            .map(|ray| x[tongue_node(2, ray, RINGS - 1)].y - x[tongue_node(1, ray, RINGS - 1)].y)
            .sum::<f64>()
            / 2.0
    };
    let (g0, g1) = (groove(&m.body.rest), groove(&r.final_x));
    println!("GGa groove depth {g0:.3} -> {g1:.3} cm");
    assert!(
        g1 > g0 + 0.05 && g1 > 0.0,
        "GGa must form a midline groove (midsagittal below parasagittal): {g0} -> {g1}"
    );
    check_constraints("GGa", &r);
}

#[test]
fn tongue_does_not_pass_through_the_palate_when_pushed_up_hard() {
    let m = model();
    let r = run(&m, &[("GGp", 1.0), ("SG", 1.0), ("GGm", 0.5)], 0.6);
    println!(
        "max penetration {:.4} cm, volume error {:.3}",
        r.max_penetration, r.max_volume_error
    );
    check_constraints("GGp+SG", &r);
}

#[test]
fn released_model_returns_to_rest_and_energy_decays() {
    let m = model();
    let push = m
        .map_from_pairs(&[("GGp".into(), 1.0), ("HG".into(), 0.0)])
        .unwrap();
    let rest = m.rest_map();
    let mut sim = Simulator::new(&m, SimulatorSettings::default()).unwrap();
    for _ in 0..100 {
        sim.step(&push).unwrap();
    }
    let dist = |x: &[V3]| {
        (0..x.len())
            .map(|n| (x[n] - m.body.rest[n]).norm())
            .fold(0.0f64, f64::max)
    };
    let peak = dist(sim.positions());
    let mut energy = m.elastic_energy(sim.positions());
    let e_peak = energy;
    for k in 0..1500 {
        sim.step(&rest).unwrap();
        if k % 50 == 49 {
            let e = m.elastic_energy(sim.positions()) + m.kinetic_energy(&sim.velocities());
            assert!(
                e <= energy * 1.001,
                "energy rose after release: {energy} -> {e}"
            );
            energy = e;
        }
    }
    let left = dist(sim.positions());
    println!("peak displacement {peak:.3} cm, after 3 s {left:.4} cm; energy {e_peak:.3e} -> {energy:.3e}");
    // The tissue relaxes with its viscosity/stiffness time (about 1.1 s, Table 1): a single
    // mode would leave exp(-3 / 1.1) = 6.5 % of the displacement after 3 s; measured 8.3 %
    // (session 10), energy 0.4 % of the peak.
    assert!(
        left < RELEASE_DISPLACEMENT_LEFT * peak,
        "did not return towards rest: {left} of {peak}"
    );
    assert!(
        energy < RELEASE_ENERGY_LEFT * e_peak,
        "energy {energy} of {e_peak} left"
    );
    // The rest shape is the equilibrium it returns to: the static solve from here lands on it.
    let settled =
        vtinv::model::static_equilibrium(&m, &rest, Some(sim.positions()), &Default::default())
            .unwrap();
    let off = dist(&settled.positions);
    println!(
        "static settle from the released shape: {:?} in {} iterations, {off:.2e} cm from rest",
        settled.status, settled.iterations
    );
    assert!(
        off < SETTLE_OFF_REST_CM,
        "static equilibrium of the zero MAP is {off} cm from the rest shape"
    );
}

#[test]
fn no_nan_anywhere_in_the_activation_cube() {
    let m = model();
    let n = m.rest_map().len();
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut maps = vec![vec![1.0; n]];
    for _ in 0..2 {
        maps.push(
            (0..n)
                .map(|_| {
                    seed ^= seed << 13;
                    seed ^= seed >> 7;
                    seed ^= seed << 17;
                    (seed >> 11) as f64 / (1u64 << 53) as f64
                })
                .collect(),
        );
    }
    for map in maps {
        let mut sim = Simulator::new(&m, SimulatorSettings::default()).unwrap();
        for _ in 0..500 {
            sim.step(&map).unwrap();
        }
        assert!(sim
            .positions()
            .iter()
            .all(|p| p.iter().all(|v| v.is_finite())));
        let vol = m
            .volume_errors(sim.positions())
            .iter()
            .fold(0.0f64, |a, v| a.max(v.abs()));
        assert!(
            vol <= VOLUME_TOLERANCE,
            "volume error {vol} under MAP {map:?}"
        );
    }
}

fn deformed_state(m: &Model) -> Vec<V3> {
    let map = m
        .map_from_pairs(&[("GGp".into(), 0.7), ("SL".into(), 0.5), ("T".into(), 0.5)])
        .unwrap();
    let mut sim = Simulator::new(m, SimulatorSettings::default()).unwrap();
    for _ in 0..60 {
        sim.step(&map).unwrap();
    }
    sim.positions().to_vec()
}

/// The full-tangent step matrix (2M/h^2 + 11B/6h + K, h = 2 ms) at configuration `x`, at rest
/// and with no activation.
fn step_matrix_at(m: &Model, x: &[V3]) -> MatrixValues {
    let sys = &m.system;
    let n = x.len();
    let mut f = vec![V3::zeros(); n];
    let (mut mw, mut ln) = (
        vec![0.0; m.body.fibres.len()],
        vec![0.0; m.body.fibres.len()],
    );
    let mut a = MatrixValues::zeros(&sys.pattern);
    let h = 0.002;
    sys.evaluate(
        &m.body,
        x,
        Some(&vec![V3::zeros(); n]),
        &m.rest_map(),
        None,
        &mut mw,
        &mut ln,
        &mut f,
        Some((
            &mut a,
            MatrixCoefficients {
                mass: 2.0 / (h * h),
                damping: 11.0 / (6.0 * h),
                stiffness: 1.0,
                exact_geometric: false,
            },
        )),
    );
    a
}

#[test]
fn sparse_cholesky_matches_a_dense_solve() {
    const REL_TOL: f64 = 1e-8;
    let m = model();
    let x = deformed_state(&m);
    let sys = &m.system;
    let a = step_matrix_at(&m, &x);
    let nr = sys.pattern.n;
    let b: Vec<f64> = (0..nr).map(|i| ((i * 7919) % 101) as f64 - 50.0).collect();
    let mut xs = b.clone();
    let mut solver = SpdSolver::new(&sys.pattern);
    solver.factorize(&a).unwrap();
    solver.solve_in_place(&mut xs);
    let dense = a.to_dense(&sys.pattern);
    let xd = dense
        .clone()
        .cholesky()
        .expect("dense SPD")
        .solve(&nalgebra::DVector::from_vec(b));
    let err = (nalgebra::DVector::from_vec(xs) - &xd).norm() / xd.norm();
    assert!(err < REL_TOL, "sparse vs dense relative difference {err:e}");
}

#[test]
fn forces_are_minus_the_energy_gradient_and_the_tangent_is_their_derivative() {
    /// Energy slope by the five-point difference (step `H`) against -f.d, relative ...
    const FORCE_REL_TOL: f64 = 5e-11;
    /// ... plus the round-off of the energy differences, 1.5 E eps / h = 1.6e-6 at E = 4.9e5
    /// erg, and the fourth-order truncation (measured absolute error 5.5e-7 and 8.4e-7 at
    /// two shapes 1e-13 cm apart, session 20; the three-point difference at h = 1e-6 had
    /// 4e-6 and 5e-4 there).
    const FORCE_ABS_TOL: f64 = 1e-5;
    /// Difference step (cm along `d`).
    const H: f64 = 1e-4;
    /// The exact tangent (negative geometric terms kept) against differences of the forces:
    /// relative norm over all unpinned coordinates (a ratio of norms, so no absolute floor),
    /// measured 3.1e-7 (session 10, and at H, session 20).
    const TANGENT_REL_TOL: f64 = 1e-6;
    let m = model();
    let x0 = deformed_state(&m);
    let sys = &m.system;
    let map = m
        .map_from_pairs(&[("GGp".into(), 0.6), ("HG".into(), 0.3), ("DIG".into(), 0.4)])
        .unwrap();
    let nr = sys.pattern.n;
    let mut q0 = vec![0.0; nr];
    sys.dofs.restrict(&x0, &mut q0);
    let pinned = |i: usize| common::is_pinned(&m, i);
    let d = common::fd_direction(&m);
    // The shape and one moved by 1e-13 cm (round-off of the solves that made it): the check
    // must not depend on which.
    let q_moved: Vec<f64> = q0
        .iter()
        .enumerate()
        .map(|(i, v)| {
            if pinned(i) {
                *v
            } else {
                v + 1e-13 * ((i % 7) as f64 - 3.0)
            }
        })
        .collect();
    for q in [&q0, &q_moved] {
        let (de, fd, rel) = common::static_fd_check(&m, &map, q, &d, H);
        println!(
            "energy slope vs -f.d: difference {:.2e}; tangent relative error {rel:.2e}",
            de - fd
        );
        common::assert_fd_check((de, fd, rel), FORCE_REL_TOL, FORCE_ABS_TOL, TANGENT_REL_TOL);
    }
}

/// Largest node distance (cm) after 64 ms between the default 2 ms step and a 62.5 us
/// reference: measured 8.0e-4 cm (session 10).
const DEFAULT_STEP_ERROR_CM: f64 = 2e-3;

#[test]
fn halving_the_step_shows_second_order_convergence() {
    let m = model();
    // A smooth onset (raised cosine over 32 ms): a step in activation would make the velocity
    // jump at t = 0 and reduce any multistep scheme to first order there.
    let full = m
        .map_from_pairs(&[("GGp".into(), 1.0), ("HG".into(), 0.2)])
        .unwrap();
    let ramp = 0.032;
    let end = 0.064;
    let final_x = |h: f64| -> Vec<V3> {
        let settings = SimulatorSettings {
            step_s: h,
            max_newton_iterations: 40,
            newton_tolerance_cm: 1e-10,
            ..Default::default()
        };
        let mut sim = Simulator::new(&m, settings).unwrap();
        for k in 0..(end / h).round() as usize {
            let t = (k + 1) as f64 * h;
            let g = if t < ramp {
                0.5 * (1.0 - (std::f64::consts::PI * t / ramp).cos())
            } else {
                1.0
            };
            let map: Vec<f64> = full.iter().map(|a| a * g).collect();
            sim.step(&map).unwrap();
        }
        sim.positions().to_vec()
    };
    let reference = final_x(0.0000625);
    let err = |x: &[V3]| {
        x.iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0f64, f64::max)
    };
    let e = [
        err(&final_x(0.002)),
        err(&final_x(0.001)),
        err(&final_x(0.0005)),
    ];
    let orders = [(e[0] / e[1]).log2(), (e[1] / e[2]).log2()];
    println!("errors {e:?} cm, observed orders {orders:?}");
    assert!(
        e[0] < DEFAULT_STEP_ERROR_CM,
        "the default 2 ms step is {} cm off the reference",
        e[0]
    );
    assert!(
        (1.6..2.6).contains(&orders[0]) && (1.8..2.4).contains(&orders[1]),
        "observed orders {orders:?}"
    );
}

/// Run-to-run determinism only: the simulator is sequential (no rayon in `src/model`, faer
/// with `Par::Seq`), so a rayon pool's thread count cannot reach it; thread-count tests
/// belong to the parallel callers (codebook build, inversion).
#[test]
fn simulation_is_bitwise_identical_from_run_to_run() {
    let m = model();
    let map = m
        .map_from_pairs(&[("GGp".into(), 0.8), ("SG".into(), 0.4)])
        .unwrap();
    let go = || -> Vec<u64> {
        let mut sim = Simulator::new(&m, SimulatorSettings::default()).unwrap();
        for _ in 0..50 {
            sim.step(&map).unwrap();
        }
        sim.positions()
            .iter()
            .flat_map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
            .collect()
    };
    let a = go();
    assert_eq!(a, go());
    assert_eq!(a, go());
}

/// A cloned simulator continues exactly as the original would, its reused factorisation
/// included: clones are how one state is tried under several MAPs.
#[test]
fn a_cloned_simulator_continues_bitwise_as_the_original() {
    let m = model();
    let map = m
        .map_from_pairs(&[("GGp".into(), 0.8), ("SG".into(), 0.4)])
        .unwrap();
    let other = m.map_from_pairs(&[("HG".into(), 0.6)]).unwrap();
    let bits = |sim: &Simulator| -> Vec<u64> {
        sim.positions()
            .iter()
            .flat_map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
            .collect()
    };
    let mut sim = Simulator::new(&m, SimulatorSettings::default()).unwrap();
    for _ in 0..20 {
        sim.step(&map).unwrap();
    }
    let mut copy = sim.clone();
    // The copy tries another MAP; the original is not disturbed by it.
    let mut trial = sim.clone();
    let mut reused = 0;
    for _ in 0..10 {
        trial.step(&other).unwrap();
        let (a, b) = (sim.step(&map).unwrap(), copy.step(&map).unwrap());
        assert_eq!(a.factorisations, b.factorisations);
        reused += usize::from(b.factorisations == 0);
        assert_eq!(bits(&sim), bits(&copy));
    }
    assert!(reused > 0, "the copy never reused the factorisation");
    assert_ne!(bits(&trial), bits(&sim));
    assert_eq!(sim.time().to_bits(), copy.time().to_bits());
}

#[test]
fn mesh_is_the_papers_and_planes_are_mirror_images() {
    let m = model();
    assert_eq!(m.body.hexes.len(), 120);
    let x = deformed_state(&m);
    for ray in 0..RAYS {
        for ring in 0..RINGS {
            let (l, r) = (x[tongue_node(2, ray, ring)], x[tongue_node(0, ray, ring)]);
            assert_eq!((l.x, l.y, l.z), (r.x, r.y, -r.z));
            assert_eq!(x[tongue_node(1, ray, ring)].z, 0.0);
        }
    }
    // The lumped masses are the density times each hexahedron's volume, shared among its
    // 8 nodes: their sum is the density times the layer's volume, recomputed here from the
    // rest shape (not from the stored `rest_volumes`).
    let volume: f64 = (0..m.body.hexes.len())
        .map(|j| m.body.mesh_volume(j, &m.body.rest))
        .sum();
    let expected = vtinv::model::params::TISSUE_DENSITY * volume;
    let mass = m.body.tongue_mass();
    println!(
        "tongue layer mass {mass:.3} g, density x rest volume {expected:.3} g (relative {:.1e})",
        (mass - expected).abs() / expected
    );
    assert!(
        (mass - expected).abs() <= TONGUE_MASS_REL_TOL * expected,
        "tongue mass {mass} g vs density x volume {expected} g"
    );
    assert!(
        (mass - README_TONGUE_MASS_G).abs() <= README_TONGUE_MASS_ROUNDING_G,
        "tongue mass {mass:.2} g, README says {README_TONGUE_MASS_G} g"
    );
}

#[test]
fn simulate_cli_writes_frames_and_refuses_bad_input() {
    let dir = std::env::temp_dir().join(format!("vtinv-sim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("run.json");
    let svg = dir.join("shape.svg");
    let o = vtinv(&[
        "simulate",
        "--activation",
        "GGp=0.8,HG=0.1",
        "--duration",
        "0.05",
        "--out",
        out.to_str().unwrap(),
        "--svg",
        svg.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let run: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let frames = run["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 6);
    assert_eq!(frames[0]["nodes"].as_array().unwrap().len(), 247);
    for p in [
        "tongue_tip",
        "tongue_blade",
        "tongue_dorsum",
        "tongue_back",
        "jaw_incisor",
        "jaw_molar",
        "hyoid",
    ] {
        assert!(frames[5]["points"][p].is_array(), "missing point {p}");
    }
    assert_eq!(frames[5]["volume_errors"].as_array().unwrap().len(), 120);
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    let bad_speaker = dir.join("speaker.json");
    std::fs::write(&bad_speaker, "{\"name\": 3}").unwrap();
    let refused = dir.join("refused.json");
    for (args, needle) in [
        (
            vec!["simulate", "--activation", "XYZ=0.5"],
            "unknown muscle",
        ),
        (
            vec!["simulate", "--activation", "GGp=1.5"],
            "outside [0, 1]",
        ),
        (vec!["simulate", "--activation", "GGp=abc"], "not a number"),
        (
            vec!["simulate", "--activation", "GGp=1,GGp=0.5"],
            "given twice",
        ),
        (vec!["simulate", "--duration", "0"], "--duration"),
        (vec!["simulate", "--duration=-1"], "--duration"),
        (vec!["simulate", "--step-ms", "0"], "time step"),
        (
            vec!["simulate", "--speaker", bad_speaker.to_str().unwrap()],
            "speaker",
        ),
        (
            vec!["simulate", "--speaker", dir.to_str().unwrap()],
            "directory",
        ),
    ] {
        let mut a = args.clone();
        a.extend(["--out", refused.to_str().unwrap()]);
        let o = vtinv(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!refused.exists(), "{args:?} left an output file");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn static_equilibrium_agrees_with_long_integration() {
    /// Issue 2: the static solver agrees with integrating until still within 0.2 mm.
    const AGREEMENT_CM: f64 = 0.02;
    let m = model();
    let map = m
        .map_from_pairs(&[("GGm".into(), 0.5), ("HG".into(), 0.3), ("TEa".into(), 0.2)])
        .unwrap();
    let st = vtinv::model::static_equilibrium(&m, &map, None, &Default::default()).unwrap();
    assert_eq!(
        st.status,
        vtinv::model::StaticStatus::Converged,
        "{} iterations, residual {}",
        st.iterations,
        st.residual
    );
    let settings = SimulatorSettings {
        step_s: 0.005,
        ..Default::default()
    };
    let mut sim = Simulator::new(&m, settings).unwrap();
    for _ in 0..3000 {
        sim.step(&map).unwrap();
    }
    let diff = sim
        .positions()
        .iter()
        .zip(&st.positions)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0f64, f64::max);
    let moved = st
        .positions
        .iter()
        .zip(&m.body.rest)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0f64, f64::max);
    println!("static solve: {} iterations; largest move {moved:.3} cm; static vs 15 s of dynamics: {diff:.4} cm", st.iterations);
    assert!(
        moved > 0.2,
        "the test MAP should move the tongue noticeably"
    );
    assert!(
        diff < AGREEMENT_CM,
        "static and long integration differ by {diff} cm"
    );
}

/// Reduced evaluation vs the full network projected: same sums in another order.
const REDUCED_EVALUATION_REL_TOL: f64 = 1e-11;
/// Fast step solver (co-rotated reused factorisation, tissue tangent, mirror halving,
/// default Newton tolerance) vs the reference one (full tangent assembled and factorised at
/// every iteration, converged to 1e-10 cm), on the same 2 ms steps (cm).
const FAST_STEP_SOLVER_TOL_CM: f64 = 0.01;

#[test]
fn reduced_evaluation_matches_the_full_network_projected() {
    use vtinv::model::forces::Tangent;
    let m = model();
    let sys = &m.system;
    let body = &m.body;
    let (half, all) = sys.element_counts();
    println!(
        "elements evaluated (links, meshes, units, contact nodes, condyles): {half:?} of {all:?}"
    );
    assert!(
        half[0] * 10 < all[0] * 6 && half[1] * 2 == all[1],
        "mirror halving is not active"
    );
    // A deformed, moving symmetric state.
    let map = m
        .map_from_pairs(&[("GGp".into(), 1.0), ("SG".into(), 0.8), ("MH".into(), 0.5)])
        .unwrap();
    let mut sim = Simulator::new(&m, SimulatorSettings::default()).unwrap();
    for _ in 0..250 {
        sim.step(&map).unwrap();
    }
    let x = sim.positions().to_vec();
    let v = sim.velocities();
    let nf = body.fibres.len();
    let nr = 3 * sys.dofs.n_reduced();
    let (mut mo, mut lo) = (vec![0.0; nf], vec![0.0; nf]);
    let h = 0.002;
    let coeffs = MatrixCoefficients {
        mass: 2.0 / (h * h),
        damping: 11.0 / (6.0 * h),
        stiffness: 1.0,
        exact_geometric: false,
    };
    for (tangent, pattern) in [
        (Tangent::Full, &sys.pattern),
        (Tangent::Tissue, &sys.tissue_pattern),
    ] {
        let mut full = vec![V3::zeros(); x.len()];
        let mut projected = vec![0.0; nr];
        let mut reduced = vec![0.0; nr];
        let mut a_full = MatrixValues::zeros(pattern);
        let mut a_half = MatrixValues::zeros(pattern);
        let d_full = sys.evaluate_with(
            body,
            &x,
            Some(&v),
            &map,
            None,
            &mut mo,
            &mut lo,
            &mut full,
            Some((&mut a_full, coeffs)),
            tangent,
        );
        let d_half = sys.evaluate_reduced(
            body,
            &x,
            Some(&v),
            &map,
            None,
            &mut mo,
            &mut lo,
            &mut reduced,
            Some((&mut a_half, coeffs)),
            tangent,
        );
        sys.dofs.project_forces(&full, &mut projected);
        let max_diff = |a: &[f64], b: &[f64]| {
            let scale = a.iter().map(|v| v.abs()).fold(0.0f64, f64::max);
            let diff = a
                .iter()
                .zip(b)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0f64, f64::max);
            diff / scale
        };
        let df = max_diff(&projected, &reduced);
        let dm = max_diff(&a_full.values, &a_half.values);
        println!(
            "{tangent:?}: force rel diff {df:.2e}, matrix rel diff {dm:.2e}, contacts {} / {}",
            d_full.contacts, d_half.contacts
        );
        assert!(df < REDUCED_EVALUATION_REL_TOL && dm < REDUCED_EVALUATION_REL_TOL);
        assert_eq!(d_full.contacts, d_half.contacts);
        // Force-only evaluations take their own loop over gathered link records.
        let mut reduced_only = vec![0.0; nr];
        sys.evaluate_reduced(
            body,
            &x,
            Some(&v),
            &map,
            None,
            &mut mo,
            &mut lo,
            &mut reduced_only,
            None,
            tangent,
        );
        let mut full_only = vec![V3::zeros(); x.len()];
        sys.evaluate_with(
            body,
            &x,
            Some(&v),
            &map,
            None,
            &mut mo,
            &mut lo,
            &mut full_only,
            None,
            tangent,
        );
        assert_eq!(
            reduced_only, reduced,
            "force-only vs with-matrix reduced forces"
        );
        assert_eq!(full_only, full, "force-only vs with-matrix full forces");
    }
    // The force of a unit activation alone vs the difference of two evaluations.
    for muscle in [0, 5, 9] {
        let mut plus = map.clone();
        plus[muscle] += 1.0;
        let mut f0 = vec![0.0; nr];
        let mut f1 = vec![0.0; nr];
        let mut unit = vec![0.0; nr];
        for (a, out) in [(&map, &mut f0), (&plus, &mut f1)] {
            sys.evaluate_reduced(
                body,
                &x,
                None,
                a,
                None,
                &mut mo,
                &mut lo,
                out,
                None,
                Tangent::Full,
            );
        }
        sys.unit_active_force_reduced(body, &x, muscle, &mut unit);
        let scale = unit.iter().map(|v| v.abs()).fold(0.0f64, f64::max);
        let diff = (0..nr)
            .map(|i| (f1[i] - f0[i] - unit[i]).abs())
            .fold(0.0f64, f64::max);
        println!("unit activation force of muscle {muscle}: max {scale:.3e}, diff {diff:.2e}");
        assert!(scale > 0.0 && diff <= 1e-6 * scale + 1e-6);
    }
    let (e_full, e_half) = (
        sys.energy(body, &x, &map),
        sys.energy_symmetric(body, &x, &map),
    );
    println!("energy {e_full:.6e} vs {e_half:.6e}");
    assert!((e_full - e_half).abs() <= REDUCED_EVALUATION_REL_TOL * e_full.abs());
}

#[test]
fn fast_step_solver_agrees_with_the_reference_solver() {
    use vtinv::model::forces::Tangent;
    let m = model();
    let full = m
        .map_from_pairs(&[("GGp".into(), 0.8), ("SG".into(), 0.5), ("HG".into(), 0.1)])
        .unwrap();
    let run = |settings: SimulatorSettings| -> (Vec<Vec<V3>>, usize) {
        let mut sim = Simulator::new(&m, settings).unwrap();
        let mut frames = Vec::new();
        let mut factorisations = 0;
        for k in 0..150 {
            // A 40 ms raised-cosine onset, then held: a jaw and tongue movement with
            // rotation of the bones.
            let t = (k + 1) as f64 * settings.step_s;
            let g = if t < 0.04 {
                0.5 * (1.0 - (std::f64::consts::PI * t / 0.04).cos())
            } else {
                1.0
            };
            let map: Vec<f64> = full.iter().map(|a| a * g).collect();
            factorisations += sim.step(&map).unwrap().factorisations;
            frames.push(sim.positions().to_vec());
        }
        (frames, factorisations)
    };
    let reference = SimulatorSettings {
        tangent: Tangent::Full,
        corotate_reused_factor: false,
        mirror_halving: false,
        max_steps_per_factorisation: 0,
        newton_tolerance_cm: 1e-10,
        max_newton_iterations: 40,
        ..Default::default()
    };
    let (slow, slow_f) = run(reference);
    let err = |fast: &[Vec<V3>]| {
        slow.iter()
            .zip(fast)
            .map(|(a, b)| {
                a.iter()
                    .zip(b)
                    .map(|(p, q)| (p - q).norm())
                    .fold(0.0f64, f64::max)
            })
            .fold(0.0f64, f64::max)
    };
    let (fast, fast_f) = run(SimulatorSettings::default());
    let tighter = SimulatorSettings {
        newton_tolerance_cm: SimulatorSettings::default().newton_tolerance_cm / 10.0,
        ..Default::default()
    };
    let (fast_tight, _) = run(tighter);
    // Converged to round-off with the fast solver's reused, corrected factorisations.
    let (fast_exact, _) = run(SimulatorSettings {
        newton_tolerance_cm: 1e-9,
        max_newton_iterations: 40,
        ..Default::default()
    });
    let (e, e_tight, e_exact) = (err(&fast), err(&fast_tight), err(&fast_exact));
    println!(
        "fast vs reference step solver: {e:.2e} cm (tolerance / 10: {e_tight:.2e} cm, \
         1e-9 cm: {e_exact:.2e} cm), factorisations {fast_f} vs {slow_f}"
    );
    assert!(e_exact < 1e-3 * FAST_STEP_SOLVER_TOL_CM, "{e_exact} cm");
    assert!(e < FAST_STEP_SOLVER_TOL_CM, "{e} cm");
    // The difference is the Newton tolerance's doing, not a different discretisation.
    assert!(
        e_tight < e / 3.0,
        "tolerance / 10 gives {e_tight} cm vs {e} cm"
    );
    assert!(
        fast_f * 4 < slow_f,
        "the fast solver should reuse its factorisations"
    );
}

#[test]
fn condyle_corrected_reused_factor_solves_the_corrected_matrix() {
    use vtinv::model::params::CONDYLE_STIFFNESS;
    use vtinv::model::rigid::{CondyleCorrection, RigidGroup};
    const REL_TOL: f64 = 1e-8;
    let m = model();
    let sys = &m.system;
    let body = &m.body;
    let nr = sys.pattern.n;
    // A0 assembled at rest; the solve is wanted at a deformed state where the jaw has turned
    // and the condyle slid along its curved path.
    let x0 = body.rest.clone();
    let x1 = deformed_state(&m);
    let (mut q0, mut q1) = (vec![0.0; nr], vec![0.0; nr]);
    sys.dofs.restrict(&x0, &mut q0);
    sys.dofs.restrict(&x1, &mut q1);
    let a = step_matrix_at(&m, &x0);
    let mut solver = SpdSolver::new(&sys.pattern);
    solver.factorize(&a).unwrap();
    let mut correction = CondyleCorrection::new(body, &sys.dofs, 2.0);
    correction.refresh(body, &q0, |z| solver.solve_in_place(z));
    let groups = RigidGroup::of_body(&sys.dofs);
    let theta: Vec<f64> = groups.iter().map(|g| g.rotation_from(&q0, &q1)).collect();
    assert!(
        theta[0].abs() > 1e-3,
        "the jaw should have turned: {}",
        theta[0]
    );

    // Fast: co-rotated reused factor, then the rank-2 correction.
    let b: Vec<f64> = (0..nr).map(|i| ((i * 7919) % 101) as f64 - 50.0).collect();
    let mut y = b.clone();
    for (g, t) in groups.iter().zip(&theta) {
        g.rotate(&mut y, -t);
    }
    solver.solve_in_place(&mut y);
    for (g, t) in groups.iter().zip(&theta) {
        g.rotate(&mut y, *t);
    }
    let uncorrected = y.clone();
    correction.correct(body, &q1, &groups, &theta, &mut y);

    // Slow: the dense matrix T A0 T^T with the condyle block of A0 replaced by the one of
    // the new configuration, k (g1 g1^T - R g0 g0^T R^T) added at the condyle's (x, y).
    let mut t = nalgebra::DMatrix::<f64>::identity(nr, nr);
    for (g, th) in groups.iter().zip(&theta) {
        let (c, s) = (th.cos(), th.sin());
        for &r in &g.members {
            t[(3 * r, 3 * r)] = c;
            t[(3 * r, 3 * r + 1)] = -s;
            t[(3 * r + 1, 3 * r)] = s;
            t[(3 * r + 1, 3 * r + 1)] = c;
        }
    }
    let mut dense = &t * a.to_dense(&sys.pattern) * t.transpose();
    let r = sys.dofs.target[body.condyles[0]].reduced;
    let side = usize::from(sys.dofs.representative[r] == body.condyles[1]);
    let normal = |q: &[f64]| {
        let slope = body.condyle_path_y(side, q[3 * r]).1;
        nalgebra::Vector2::new(-slope, 1.0)
    };
    let rot = nalgebra::Rotation2::new(theta[0]);
    let (g1, g0) = (normal(&q1), rot * normal(&q0));
    let d = (g1 * g1.transpose() - g0 * g0.transpose()) * (2.0 * CONDYLE_STIFFNESS);
    for i in 0..2 {
        for j in 0..2 {
            dense[(3 * r + i, 3 * r + j)] += d[(i, j)];
        }
    }
    assert!(
        d.norm() > 1e3,
        "the condyle block should have changed: {}",
        d.norm()
    );
    let xd = dense
        .lu()
        .solve(&nalgebra::DVector::from_vec(b))
        .expect("regular");
    let err = (nalgebra::DVector::from_vec(y) - &xd).norm() / xd.norm();
    let err_uncorrected = (nalgebra::DVector::from_vec(uncorrected) - &xd).norm() / xd.norm();
    println!(
        "condyle-corrected solve vs dense: {err:.2e}, uncorrected {err_uncorrected:.2e} \
         (jaw turned {:.2e} rad)",
        theta[0]
    );
    assert!(err < REL_TOL, "relative difference {err:e}");
    // The correction matters (the test would not notice a no-op otherwise).
    assert!(err_uncorrected > 1e3 * REL_TOL, "{err_uncorrected:e}");
}
