//! Kinematic lip tube: the last section(s) of the area function, from the incisors to the lip
//! opening. The Dang & Honda model has no lips; vtinv adds this small kinematic model so that
//! rounded vowels (/u/, /o/) are reachable.
//!
//! ## Model
//! The lip opening is an ellipse of width `w` and height `h`; the tube from the incisors to
//! the opening is uniform with that area, `A = pi / 4 * w * h`, and length `L`.
//!
//! * **Jaw opening** `d` is the downward displacement of the lower incisor point (mean of the
//!   two `jaw_node(side, 0)` nodes) from rest, in cm (positive = open). The lower lip rides on
//!   the jaw: `h = h0 + g d` for `d >= 0` with `g =` [`LipSettings::jaw_gain`]; for `d < 0`
//!   (jaw closed beyond rest) the lips are squeezed smoothly, `h = h0 exp(g d / h0)` (same value
//!   and slope at 0; the lips never close completely: there is no lip closure muscle).
//! * **Rounding** by orbicularis oris (`OO`, activation `a` in [0, 1]): width and height shrink
//!   and the lips protrude: `w = w0 (1 - rw a)`, `h *= 1 - rh a`, protrusion `p = p1 a`,
//!   `L = L0 + p`.
//!
//! ## Figures and their sources
//! * Rest (a spread-neutral \[e\], the model's rest vowel): `w0 = 4.0` cm, `h0 = 0.8` cm, so
//!   `A = 2.5` cm²; `L0 = 0.8` cm. Fant (1960) and Story (2008) have lip sections of about
//!   0.8-1.2 cm for unrounded vowels (the short end is taken because the model's glottis-to-incisor
//!   distance is already about 18 cm); a 4-5 cm mouth width and an 0.5-1 cm aperture height are typical
//!   front-view values for spread vowels (Fromkin 1964, JASA 36; Abry & Boë 1986). Story (2008)
//!   MRI lip areas for /e/ are about 1.0-1.5 cm² (MRI closes the lips somewhat; our 2.5 cm² is
//!   between Story and Fant's /e/ lip area).
//! * /u/-like rounding (`a = 1`, jaw at rest): `w = 1.2` cm (`rw = 0.7`), `h = 0.4` cm
//!   (`rh = 0.5`), `A = 0.38` cm², protrusion `p1 = 0.8` cm, `L = 1.6` cm. Story (2008) /u/: lip
//!   areas 0.16-0.65 cm² over the last 1.3 cm; Fant (1960) /u/: lip section about 0.2-0.6 cm²
//!   and 1.5-2 cm long; lip protrusion in rounding 0.5-1 cm (Fromkin 1964).
//! * Jaw gain `g = 0.9`: the inter-lip distance grows nearly as much as the incisor opening
//!   (the lower lip is carried by the mandible; the upper lip hardly moves).
//!
//! ## XRMB-like lip points
//! [`lip_points`] places UL and LL pellets (**millimetres**, incisor frame, like the codebook's
//! `points_mm`) on the outer lip surfaces 6 mm from the lip edges: UL at
//! `(10 + 10 p, 10 (y_u + 0.6))`, LL at `(9 + 10 p, 10 (y_l - 0.6))` where the upper lip edge is
//! `y_u = 0.1 + 0.15 (h - h0)` cm and the lower edge `y_l = y_u - h`. These are rough (no
//! speaker's lips were measured) but move in the right directions: LL down with the jaw, both
//! forward with rounding.

use super::mesh::jaw_node;
use super::{Model, V3};

/// Parameters of the kinematic lip tube (see the module docs for their sources).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LipSettings {
    /// Rest mouth width (cm).
    pub rest_width_cm: f64,
    /// Rest aperture height (cm).
    pub rest_height_cm: f64,
    /// Rest tube length, incisors to lip opening (cm).
    pub rest_length_cm: f64,
    /// Aperture height gained per cm of jaw opening.
    pub jaw_gain: f64,
    /// Relative width reduction at full OO activation.
    pub width_rounding: f64,
    /// Relative height reduction at full OO activation.
    pub height_rounding: f64,
    /// Protrusion at full OO activation (cm).
    pub max_protrusion_cm: f64,
}

impl Default for LipSettings {
    fn default() -> Self {
        LipSettings {
            rest_width_cm: 4.0,
            rest_height_cm: 0.8,
            rest_length_cm: 0.8,
            jaw_gain: 0.9,
            width_rounding: 0.7,
            height_rounding: 0.5,
            max_protrusion_cm: 0.8,
        }
    }
}

/// State of the lip tube.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LipTube {
    /// Tube length from the incisors to the lip opening (cm).
    pub length_cm: f64,
    /// Cross-sectional area of the tube (cm²), > 0.
    pub area_cm2: f64,
    /// Forward protrusion of the lips from their rest position (cm).
    pub protrusion_cm: f64,
    /// Aperture width (cm).
    pub width_cm: f64,
    /// Aperture height (cm).
    pub height_cm: f64,
    /// Jaw opening used (downward lower-incisor displacement from rest, cm).
    pub jaw_opening_cm: f64,
}

/// XRMB-like upper and lower lip pellet positions, **millimetres**, incisor frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LipPoints {
    /// Upper lip pellet (x, y mm).
    pub ul_mm: [f64; 2],
    /// Lower lip pellet (x, y mm).
    pub ll_mm: [f64; 2],
}

/// Downward displacement of the lower incisor point from rest (cm, positive = jaw open).
pub fn jaw_opening_cm(model: &Model, x: &[V3]) -> f64 {
    let y = |p: &[V3]| 0.5 * (p[jaw_node(0, 0)].y + p[jaw_node(1, 0)].y);
    y(&model.body.rest) - y(x)
}

/// The lip tube of configuration `x` with orbicularis oris activation `oo_activation`
/// (clamped to [0, 1]; NaN counts as 0), default [`LipSettings`]. This uses the raw jaw
/// opening; [`super::tract`] first stops a jaw closed through the teeth at occlusion (see
/// `TractShape::teeth_clenched`), so its `lips` can differ for such shapes.
pub fn lip_tube(model: &Model, x: &[V3], oo_activation: f64) -> LipTube {
    lip_tube_with(
        &LipSettings::default(),
        jaw_opening_cm(model, x),
        oo_activation,
    )
}

/// The lip tube for a given jaw opening (cm) and OO activation.
pub fn lip_tube_with(s: &LipSettings, jaw_opening_cm: f64, oo_activation: f64) -> LipTube {
    let a = if oo_activation.is_finite() {
        oo_activation.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let d = if jaw_opening_cm.is_finite() {
        jaw_opening_cm
    } else {
        0.0
    };
    let h0 = s.rest_height_cm;
    let h_jaw = if d >= 0.0 {
        h0 + s.jaw_gain * d
    } else {
        h0 * (s.jaw_gain * d / h0).exp()
    };
    let height = h_jaw * (1.0 - s.height_rounding * a);
    let width = s.rest_width_cm * (1.0 - s.width_rounding * a);
    let protrusion = s.max_protrusion_cm * a;
    LipTube {
        length_cm: s.rest_length_cm + protrusion,
        area_cm2: std::f64::consts::FRAC_PI_4 * width * height,
        protrusion_cm: protrusion,
        width_cm: width,
        height_cm: height,
        jaw_opening_cm: d,
    }
}

/// XRMB-like UL/LL pellet positions (mm) of a lip state (see the module docs).
pub fn lip_points(lips: &LipTube) -> LipPoints {
    let h0 = LipSettings::default().rest_height_cm;
    let y_u = 0.1 + 0.15 * (lips.height_cm - h0);
    let y_l = y_u - lips.height_cm;
    let p = lips.protrusion_cm;
    LipPoints {
        ul_mm: [10.0 + 10.0 * p, 10.0 * (y_u + 0.6)],
        ll_mm: [9.0 + 10.0 * p, 10.0 * (y_l - 0.6)],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rest_and_rounded_figures() {
        let s = LipSettings::default();
        let rest = lip_tube_with(&s, 0.0, 0.0);
        assert!((rest.area_cm2 - 2.513).abs() < 0.01 && rest.length_cm == 0.8);
        let u = lip_tube_with(&s, 0.0, 1.0);
        assert!(u.area_cm2 > 0.2 && u.area_cm2 < 0.5, "{u:?}");
        assert!(u.length_cm >= 1.5 && u.length_cm <= 2.0);
        let open = lip_tube_with(&s, 1.0, 0.0);
        assert!(open.area_cm2 > rest.area_cm2);
        let shut = lip_tube_with(&s, -2.0, 1.0);
        assert!(shut.area_cm2 > 0.0 && shut.area_cm2 < u.area_cm2);
        // Continuous at d = 0.
        let a = lip_tube_with(&s, 1e-9, 0.3).area_cm2;
        let b = lip_tube_with(&s, -1e-9, 0.3).area_cm2;
        assert!((a - b).abs() < 1e-8);
        let pts = lip_points(&open);
        assert!(pts.ll_mm[1] < lip_points(&rest).ll_mm[1]);
    }
}
