//! Helpers shared by the integration tests (each test binary uses some of them).
#![allow(dead_code)]

use vtinv::analysis::Track;

/// The shipped default codebook (`codebooks/default.vtcb`).
pub fn shipped_codebook() -> vtinv::codebook::Codebook {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("codebooks/default.vtcb");
    vtinv::codebook::read(&path).expect("the shipped codebook reads")
}

/// Run the `vtinv` binary built for this test run.
pub fn vtinv(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_vtinv"))
        .args(args)
        .output()
        .expect("run vtinv")
}

/// Run `f` on a rayon pool of `threads` workers (determinism tests).
pub fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

/// Median (NaN for no values).
pub fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Relative errors of formant track k against `truth[k]` over voiced frames (a missing
/// formant counts as 100 %).
pub fn relative_errors(track: &Track, truth: &[f64], k: usize) -> Vec<f64> {
    track
        .voiced()
        .map(|f| match f.formants_hz[k] {
            Some(v) => (v - truth[k]).abs() / truth[k],
            None => 1.0,
        })
        .collect()
}

/// The body of a WAV `fmt ` chunk: PCM/float `tag`, or WAVE_FORMAT_EXTENSIBLE carrying
/// `tag` as its sub-format GUID (shared by the WAV robustness and fuzz tests).
pub fn wav_fmt_chunk(tag: u16, channels: u16, rate: u32, bits: u16, extensible: bool) -> Vec<u8> {
    let align = channels * bits / 8;
    let mut fmt = Vec::new();
    fmt.extend_from_slice(&(if extensible { 0xFFFEu16 } else { tag }).to_le_bytes());
    fmt.extend_from_slice(&channels.to_le_bytes());
    fmt.extend_from_slice(&rate.to_le_bytes());
    fmt.extend_from_slice(&(rate * align as u32).to_le_bytes());
    fmt.extend_from_slice(&align.to_le_bytes());
    fmt.extend_from_slice(&bits.to_le_bytes());
    if extensible {
        fmt.extend_from_slice(&22u16.to_le_bytes());
        fmt.extend_from_slice(&bits.to_le_bytes());
        fmt.extend_from_slice(&0u32.to_le_bytes());
        fmt.extend_from_slice(&tag.to_le_bytes());
        fmt.extend_from_slice(&[
            0x00, 0x00, 0x00, 0x00, 0x10, 0x00, 0x80, 0x00, 0x00, 0xAA, 0x00, 0x38, 0x9B, 0x71,
        ]);
    }
    fmt
}

/// The reduced static force (projected onto the reduced coordinates `q`, no velocities, no
/// Maxwell branches) and the potential energy of `model` under `map`; with `matrix`, the
/// exact static tangent (stiffness only) is assembled into it too. For finite-difference
/// checks of forces against the energy and of the tangent against the forces.
pub fn static_force_and_energy(
    model: &vtinv::model::Model,
    map: &[f64],
    q: &[f64],
    matrix: Option<&mut vtinv::model::assembly::MatrixValues>,
) -> (Vec<f64>, f64) {
    use vtinv::model::forces::MatrixCoefficients;
    use vtinv::model::V3;
    let sys = &model.system;
    let n = model.body.rest.len();
    let mut x = vec![V3::zeros(); n];
    sys.dofs.expand(q, &mut x);
    let mut f = vec![V3::zeros(); n];
    let nf = model.body.fibres.len();
    let (mut mw, mut ln) = (vec![0.0; nf], vec![0.0; nf]);
    sys.evaluate(
        &model.body,
        &x,
        None,
        map,
        None,
        &mut mw,
        &mut ln,
        &mut f,
        matrix.map(|a| {
            (
                a,
                MatrixCoefficients {
                    mass: 0.0,
                    damping: 0.0,
                    stiffness: 1.0,
                    exact_geometric: true,
                },
            )
        }),
    );
    let mut r = vec![0.0; sys.pattern.n];
    sys.dofs.project_forces(&f, &mut r);
    (r, sys.energy(&model.body, &x, map))
}

/// The reduced coordinate `i` is a midsagittal node's pinned z (carries no force).
pub fn is_pinned(model: &vtinv::model::Model, i: usize) -> bool {
    let sys = &model.system;
    i % 3 == 2 && sys.dofs.target[sys.dofs.representative[i / 3]].z_sign == 0.0
}

/// A fixed pseudo-random direction over the reduced coordinates (entries in [-1, 1), zero on
/// the pinned ones), for the finite-difference checks.
pub fn fd_direction(model: &vtinv::model::Model) -> Vec<f64> {
    (0..model.system.pattern.n)
        .map(|i| {
            if is_pinned(model, i) {
                0.0
            } else {
                (((i * 2654435761) % 1000) as f64 / 500.0) - 1.0
            }
        })
        .collect()
}

/// Tolerances of a [`static_fd_check`]: the energy slope within `force_rel` x |f . d| +
/// `force_abs` of -f . d, the tangent's relative error below `tangent_rel`.
pub fn assert_fd_check(
    (de, fd, rel): (f64, f64, f64),
    force_rel: f64,
    force_abs: f64,
    tangent_rel: f64,
) {
    assert!(
        (de - fd).abs() <= force_rel * fd.abs() + force_abs,
        "energy slope {de} vs -f.d {fd}"
    );
    assert!(rel < tangent_rel, "tangent vs finite differences: {rel}");
}

/// Central-difference checks at reduced coordinates `q0` along direction `d`, step `h`:
/// returns (dE/ds by differences, -f . d from the assembled force, relative error of the
/// assembled tangent times `d` against the difference of the forces over the unpinned
/// coordinates). The energy slope is the five-point (fourth-order) difference: the
/// three-point one's truncation error, about 5e8 h^2 erg along the tests' directions (5e-4
/// at h = 1e-6), is as large as the tolerances, so the check passed or failed with the
/// round-off of the shape it was evaluated at (session 20: a triangular solve summed in
/// another order moved the test's shape by 1e-13 cm and the error from 4e-6 to 5e-4). The
/// five-point difference at h = 1e-4 is within 1e-5 of -f . d there.
pub fn static_fd_check(
    model: &vtinv::model::Model,
    map: &[f64],
    q0: &[f64],
    d: &[f64],
    h: f64,
) -> (f64, f64, f64) {
    use vtinv::model::assembly::MatrixValues;
    let sys = &model.system;
    let nr = sys.pattern.n;
    let mut k = MatrixValues::zeros(&sys.pattern);
    let (f0, _) = static_force_and_energy(model, map, q0, Some(&mut k));
    let step = |s: f64| -> Vec<f64> { q0.iter().zip(d).map(|(a, b)| a + s * b).collect() };
    let (fp, ep) = static_force_and_energy(model, map, &step(h), None);
    let (fm, em) = static_force_and_energy(model, map, &step(-h), None);
    let (_, ep2) = static_force_and_energy(model, map, &step(2.0 * h), None);
    let (_, em2) = static_force_and_energy(model, map, &step(-2.0 * h), None);
    // Energy: dE/ds = -f . d.
    let de = (8.0 * (ep - em) - (ep2 - em2)) / (12.0 * h);
    let fd: f64 = -f0.iter().zip(d).map(|(a, b)| a * b).sum::<f64>();
    // Tangent: K d = -(f(q + h d) - f(q - h d)) / 2h.
    let mut kd = vec![0.0; nr];
    k.mul_vec(&sys.pattern, d, &mut kd);
    let (mut num, mut den) = (0.0, 0.0);
    for i in (0..nr).filter(|&i| !is_pinned(model, i)) {
        let fdi = -(fp[i] - fm[i]) / (2.0 * h);
        num += (fdi - kd[i]).powi(2);
        den += fdi * fdi;
    }
    (de, fd, (num / den).sqrt())
}
