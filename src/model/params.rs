//! Physical parameters and their conversion to solver coefficients, in one place.
//!
//! Values from Dang & Honda (Table 1, Sec. I.A-C, II.B) unless marked *vtinv*. CGS units.
//!
//! | quantity | paper | here |
//! |---|---|---|
//! | tissue density | 1.0 g/cm^3 | [`TISSUE_DENSITY`] |
//! | tissue stiffness | 1.98e5 dyne/cm^2, 1/9 per link of a mesh (Table 1: 22000) | [`LINK_STIFFNESS`] |
//! | tissue viscosity | 2.25e5 dyne s/cm^2, 1/9 per link (Table 1: 25000) | [`LINK_VISCOSITY`] |
//! | bony links | "about ten thousand times" the tissue values | [`RIGID_FACTOR`] |
//! | jaw, hyoid mass | 150 g, 5 g | speaker file |
//! | muscle passive spring | k1 = 0.05 k0, stretch only | [`MUSCLE_K1`] |
//! | muscle Maxwell branch | k2 = 2 k0, b2 = 0.1 b0 | [`MUSCLE_K2`], [`MUSCLE_B2`] |
//! | active gain | alpha = 6000 | [`ACTIVE_GAIN`] |
//! | force-length | Eq. 9, zero outside -0.185 < eps < 0.49 | [`force_length`] |
//!
//! The paper gives the tissue moduli per unit area and says "since there are nine
//! connections in a mesh of the tongue tissue, the parameter values for a viscoelastic spring
//! are one-ninth of these values", which Table 1 lists (22000, 25000). Each node pair of a
//! mesh (its edges, face and body diagonals: the up-to-26 neighbours of a node) is one Voigt
//! link with exactly those values, read in dyne/cm and dyne s/cm (modulus x 1 cm), once,
//! however many meshes share the pair.

/// Tongue tissue density (g/cm^3).
pub const TISSUE_DENSITY: f64 = 1.0;
/// Tissue stiffness modulus k0 (dyne/cm^2 x 1 cm).
pub const TISSUE_STIFFNESS: f64 = 1.98e5;
/// Tissue viscosity modulus b0 (dyne s/cm^2 x 1 cm).
pub const TISSUE_VISCOSITY: f64 = 2.25e5;
/// Share of the moduli given to each link of a mesh ("nine connections in a mesh").
pub const LINK_SHARE: f64 = 1.0 / 9.0;
/// Stiffness contributed by one mesh to one of its links (dyne/cm): Table 1's 22000.
pub const LINK_STIFFNESS: f64 = TISSUE_STIFFNESS * LINK_SHARE;
/// Viscosity contributed by one mesh to one of its links (dyne s/cm): Table 1's 25000.
pub const LINK_VISCOSITY: f64 = TISSUE_VISCOSITY * LINK_SHARE;
/// Bony links (jaw beams, hyoid, tongue-to-symphysis) relative to one tissue link.
pub const RIGID_FACTOR: f64 = 1.0e4;
/// Connective-tissue links (hyoid to tongue root) and strap springs, in tissue links.
pub const CONNECTIVE_FACTOR: f64 = 2.0;

/// Muscle passive nonlinear spring k1 = 0.05 k0 per unit weight (dyne/cm), stretch only.
pub const MUSCLE_K1: f64 = 0.05 * LINK_STIFFNESS;
/// *vtinv*: fraction of k1 kept when a unit is slack, so the tangent of a relaxed jaw is
/// never singular (the paper's spring has none; 1 % changes rest forces by nothing).
pub const MUSCLE_SLACK_FRACTION: f64 = 0.01;
/// *vtinv*: smoothing length of the stretch-only spring (cm). The paper's branch is a kink
/// at the rest length; a kink makes Newton's method cycle when a relaxed muscle sits at its
/// rest length, so the spring is smoothed over 0.2 mm (force within 0.05 k1 mm of the
/// kinked one everywhere).
pub const MUSCLE_K1_SMOOTHING: f64 = 0.02;

/// *vtinv*: smoothing length of a fibre segment's length (cm): a segment between two anchors
/// counts as `sqrt(|d|^2 + delta^2)` long ([`fibre_segment_length`]), rest lengths included.
/// The plain `|d|` has a cone at zero length: when an active muscle pulls two of its anchors
/// together (IL's last segment, tongue-tip node [1, 3] to [0, 5], under strong IL), the pull
/// flips direction as they pass each other and Newton cycles around the apex until the solve
/// is given up (on arctic_a0007, 77 of 458 warm static solves of the inversion stalled so, all
/// at this segment). Smoothed, the pull fades to zero as the segment collapses. For a
/// segment of ordinary length `l` the change is `delta^2 / 2l` (4 um at 0.5 cm), nearly the
/// same at rest and in the deformed shape, so stretches move by far less.
pub const FIBRE_SEGMENT_SMOOTHING: f64 = 0.02;

/// Length of a fibre segment `d` (cm) and its gradient with respect to `d`: `sqrt(|d|^2 +
/// delta^2)` and `d / length` (shorter than a unit vector; 0 at collapse).
pub fn fibre_segment_length(d: &nalgebra::Vector3<f64>) -> (f64, nalgebra::Vector3<f64>) {
    let delta = FIBRE_SEGMENT_SMOOTHING;
    let len = (d.norm_squared() + delta * delta).sqrt();
    (len, d * (1.0 / len))
}

/// The passive branch per unit k1 as a function of the stretch s = L - L0 (cm): force,
/// its derivative and its energy. A smooth one-sided spring (s + sqrt(s^2 + d^2)) / 2 - d / 2
/// plus the slack fraction, with d = [`MUSCLE_K1_SMOOTHING`].
pub fn passive_spring(s: f64) -> (f64, f64, f64) {
    let d = MUSCLE_K1_SMOOTHING;
    let r = (s * s + d * d).sqrt();
    // s + r without cancellation for s < 0.
    let s_plus_r = if s >= 0.0 { s + r } else { d * d / (r - s) };
    let force = 0.5 * s_plus_r - 0.5 * d + MUSCLE_SLACK_FRACTION * s;
    let dforce = 0.5 * (1.0 + s / r) + MUSCLE_SLACK_FRACTION;
    let energy = 0.25 * s * s + 0.25 * (s * r + d * d * (s_plus_r / d).ln()) - 0.5 * d * s
        + 0.5 * MUSCLE_SLACK_FRACTION * s * s;
    (force, dforce, energy)
}

/// How the Maxwell branch (k2, b2) of a fibre scales with its weight (its number of
/// paper-sized force units). *vtinv*: one Maxwell branch per fibre line of Fig. 6, not per
/// force unit. Were it multiplied by the weight like the active force, no muscle could
/// shorten faster than alpha sigma(0) / b2 = 2 cm/s (the dashpot's steady force b2 v
/// would cancel the active force), far below the 5-15 cm/s of tongue movements in speech.
/// The stretch-only spring k1 does scale with the weight (it sets the passive posture).
/// Static equilibria do not depend on this choice (relaxed Maxwell branches carry no force).
pub fn maxwell_scale(weight: f64) -> f64 {
    let _ = weight;
    1.0
}

/// Maxwell branch spring k2 = 2 k0 per unit weight (dyne/cm).
pub const MUSCLE_K2: f64 = 2.0 * LINK_STIFFNESS;
/// Maxwell branch dashpot b2 = 0.1 b0 per unit weight (dyne s/cm).
pub const MUSCLE_B2: f64 = 0.1 * LINK_VISCOSITY;
/// Active gain alpha (dyne per unit weight at sigma_3 = 1).
pub const ACTIVE_GAIN: f64 = 6000.0;
/// Validity range of Eq. 9 (stretch ratio).
pub const FORCE_LENGTH_RANGE: (f64, f64) = (-0.185, 0.49);

/// *vtinv*: volume penalty as a bulk modulus (dyne/cm^2): energy (K/2) (V - V0)^2 / V0 per
/// mesh, i.e. gamma_j = K / V0_j in Eq. 11. 100x the tissue modulus keeps every mesh within
/// 2 % of its rest volume under full activations (tested).
pub const VOLUME_BULK_MODULUS: f64 = 2.0e7;
/// *vtinv*: contact penalty stiffness per tongue node against the hard shell (dyne/cm).
pub const CONTACT_STIFFNESS: f64 = 2.0e6;
/// *vtinv*: contact activation margin (cm): a node closer than this to the shell feels it.
pub const CONTACT_MARGIN: f64 = 0.0;
/// *vtinv*: condyle path penalty (dyne/cm), Eq. 11's third term.
pub const CONDYLE_STIFFNESS: f64 = 1.0e9;
/// *vtinv*: stiffness of the optional tooth stop per lower incisor node (dyne/cm;
/// [`super::ToothStop`], used by the inversion's re-simulation and by `simulate` /
/// `articulate --tooth-stop`): against the jaw closers' and tongue muscles' forces the
/// incisors stay within a few hundredths of a millimetre of the occlusion limit (0.010 mm
/// statically under TEa 1 + MP 0.8, which close the unstopped jaw 12.6 mm through the teeth,
/// `tests/model_tooth_stop.rs`; at most 0.03 mm in arctic_a0007's re-simulation, session 20).
pub const TOOTH_STOP_STIFFNESS: f64 = 1.0e8;
/// *vtinv*: symmetry pin of midsagittal z (dyne/cm); carries no force in symmetric states.
pub const SYMMETRY_STIFFNESS: f64 = 1.0e6;

/// Eq. 9: active stress of branch 3 as a function of the stretch ratio eps = (L - L0) / L0,
/// zero outside [`FORCE_LENGTH_RANGE`]. Returns (sigma, d sigma / d eps).
pub fn force_length(eps: f64) -> (f64, f64) {
    if eps <= FORCE_LENGTH_RANGE.0 || eps >= FORCE_LENGTH_RANGE.1 {
        return (0.0, 0.0);
    }
    let s = (((22.5 * eps + 3.498) * eps - 14.718) * eps + 1.98) * eps + 0.858;
    let ds = ((90.0 * eps + 10.494) * eps - 29.436) * eps + 1.98;
    (s.max(0.0), if s > 0.0 { ds } else { 0.0 })
}

/// Integral of Eq. 9 from the lower end of its range to `eps` (the active branch's
/// potential per unit rest length); constant beyond the range, where the force is zero.
pub fn force_length_integral(eps: f64) -> f64 {
    let antiderivative = |e: f64| ((((4.5 * e + 0.8745) * e - 4.906) * e + 0.99) * e + 0.858) * e;
    let (lo, hi) = FORCE_LENGTH_RANGE;
    let e = eps.clamp(lo, hi);
    antiderivative(e) - antiderivative(lo)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table1_link_values() {
        assert!((LINK_STIFFNESS - 22000.0).abs() < 1.0);
        assert!((LINK_VISCOSITY - 25000.0).abs() < 1.0);
    }

    #[test]
    fn passive_spring_is_smooth_one_sided_and_consistent() {
        for &s in &[-0.3, -0.05, -0.01, 0.0, 0.01, 0.05, 0.3] {
            let h = 1e-7;
            let (f, df, _) = passive_spring(s);
            let fd_e = (passive_spring(s + h).2 - passive_spring(s - h).2) / (2.0 * h);
            let fd_f = (passive_spring(s + h).0 - passive_spring(s - h).0) / (2.0 * h);
            assert!((fd_e - f).abs() < 1e-7, "energy' at {s}: {fd_e} vs {f}");
            assert!((fd_f - df).abs() < 1e-6, "force' at {s}");
        }
        assert_eq!(passive_spring(0.0).0, 0.0);
        // Far in stretch it is k1 s (plus the slack part); far in compression only slack.
        let (f, _, _) = passive_spring(0.5);
        assert!((f - (0.5 - 0.01 + 0.5 * MUSCLE_SLACK_FRACTION)).abs() < 1e-3);
        // ... and in compression only the slack part and at most d/2 of the smoothing.
        let slack_part = 0.5 * MUSCLE_SLACK_FRACTION + 0.5 * MUSCLE_K1_SMOOTHING;
        assert!(passive_spring(-0.5).0.abs() < slack_part + 1e-3);
    }

    #[test]
    fn force_length_integral_differentiates_back() {
        for &e in &[-0.15, 0.0, 0.2, 0.4] {
            let h = 1e-6;
            let fd = (force_length_integral(e + h) - force_length_integral(e - h)) / (2.0 * h);
            assert!((fd - force_length(e).0).abs() < 1e-6, "eps {e}");
        }
    }

    #[test]
    fn force_length_matches_eq9_and_its_derivative() {
        assert!((force_length(0.0).0 - 0.858).abs() < 1e-12);
        assert_eq!(force_length(-0.2).0, 0.0);
        assert_eq!(force_length(0.5).0, 0.0);
        for &e in &[-0.15, -0.05, 0.1, 0.3, 0.45] {
            let h = 1e-6;
            let fd = (force_length(e + h).0 - force_length(e - h).0) / (2.0 * h);
            assert!((fd - force_length(e).1).abs() < 1e-5, "eps {e}");
        }
    }
}
