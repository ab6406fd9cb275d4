//! The vocal-tract area function of a model configuration: sections from the glottis to the
//! lips, each (length, area), the two piriform fossae as side branches, the centreline and
//! closure flags. Plain types only ([`TractShape`]); the acoustics layer converts them.
//!
//! ## Method: a semi-polar grid (Maeda 1982; Heinz & Stevens 1964)
//! Fixed grid lines are laid in the midsagittal (x, y) frame, once per speaker
//! ([`TractGrid::new`]):
//! * **pharynx**: horizontal lines from the glottis height up to the height of the polar
//!   centre `C` ([`TractSettings::centre`], default (-4.3, -1.5) cm, inside the tongue body);
//! * **oral**: radial lines from `C`, from 180° (backwards, the last pharynx line) clockwise to
//!   [`TractSettings::front_angle_deg`] (60°, towards the alveolar ridge);
//! * **front**: lines parallel to the last radial line, shifted forwards, the last passing
//!   (0.02 cm behind) the upper incisor tip, the first point of the wall polyline.
//!
//! Spacing [`TractSettings::spacing_cm`] (0.4 cm) between pharynx lines, between front lines
//! and (at a reference radius: the wall distance minus 0.6 cm) between radial lines.
//!
//! Each line is intersected, **in each tongue plane** (z = -d, 0, +d with d the speaker's
//! `tongue.para_offset`, 1 cm by default), with
//! * the **wall** polyline of that plane (`body.walls[p]`, fixed, so these intersections are
//!   precomputed): the nearest crossing in the line's direction;
//! * the **lower contour** of that plane, rebuilt per call: glottis, laryngeal front wall,
//!   tongue surface (ring-6 nodes of that plane from the root, ray 10, to the tip, ray 0, with one
//!   uniform Catmull-Rom midpoint between neighbours so that a tongue pressed to the curved
//!   palate meets it between nodes too), then the lower incisor tip (mean of the two jaw
//!   incisor nodes), the labial face of its crown (0.15 cm forward, 0.8 cm down, rigid with the
//!   tip) and a forward extension. The crossing used is the last one (largest line parameter)
//!   within [wall - 4 cm, wall + 1 cm] (a crossing beyond the wall is a penetration: gap 0); a
//!   line with none keeps the previous line's gap (counted in [`TractShape::fallbacks`]).
//!
//! The mechanical model has no tooth contact and lets the jaw close until the lower incisor
//! tip is far above the upper one; here the teeth stop it: its tip may rise to an overbite of
//! [`TractSettings::max_overbite_cm`] (0.3 cm, a normal occlusion) above the upper tip when at
//! least 0.45 cm behind it, but must stay 0.1 cm below it within 0.25 cm (edge-to-edge bite),
//! linear in between. The lower incisor point used for the contour and the jaw opening used by
//! the lip tube are clamped there, and [`TractShape::teeth_clenched`] reports it. (Without the
//! stop a third of random MAPs closed the tract between the teeth.)
//!
//! The laryngeal front wall (not in the mechanical model) is a polyline from the glottis `G`
//! up to a point behind the hyoid: rest points `G`, `G + (-0.1, 1.0)`, `G + (-0.2, 2.5)`,
//! `G + (-0.2, 4.0)` cm; the upper three follow the hyoid body's displacement with weights 0.2,
//! 0.5 and 1 (the larynx hangs from the hyoid; the glottis is fixed). `G` is
//! [`TractSettings::glottis`] (default: the speaker's `walls.glottis` via
//! [`TractSettings::for_speaker`], or 0.5 cm in front of and 0.2 cm above the last wall point).
//!
//! ### Cross-sectional area (across z)
//! The gap `g_p` (cm, along the line) of each plane is integrated over z, piecewise linear
//! between the planes (trapezoids on [-1, 0] and [0, 1]); beyond |z| = 1 the outer strip to the
//! shell's half-width `W` (1.5 cm: the shell is 3 cm wide) continues the slope from the midline
//! to the side plane, clamped to [0, g_side] (a tract whose gap shrinks sideways rounds off; it
//! never widens beyond the side plane's gap). In the larynx the tract is narrower than the
//! shell (the piriform fossae lie beside the laryngeal tube and are side branches, not main
//! tract): `W` grows linearly from 0.6 cm at the glottis to 0.8 cm at the top of the
//! epilarynx (2.5 cm above the glottis) and to 1.5 cm another 1.5 cm higher. For `W < 1` the
//! integral stops at |z| = W.
//!
//! Gaps below [`TractSettings::contact_gap_cm`] (0.02 cm) count as contact: the gap is ramped
//! continuously to exactly 0 (`g' = max(0, min(g, 2 (g - g0)))`), so a tongue touching the shell
//! in all three planes closes the section with area exactly 0 (the acoustics layer treats 0 as
//! a closure). The area of a line is then multiplied by the cosine between the line's normal
//! and the local centreline direction (clamped to >= 0.7), since the fixed lines are not exactly
//! perpendicular to the flow.
//!
//! ### Epiglottis and valleculae (paper, Sec. I.A.2: their volume is counted in the area
//! function)
//! The epiglottis stands behind the tongue root above the hyoid; with the valleculae (the
//! pockets between it and the tongue root) it takes a cross-section `A_e` =
//! [`TractSettings::epiglottis_area_cm2`] (0.7 cm²: a leaf about 2 cm wide and 0.2 cm thick,
//! plus the closed vallecular pockets) out of the pharynx lines whose midpoint lies between
//! 0.3 cm below and 1.5 cm above the hyoid body (raised-cosine edges of 0.4 cm; about 0.9 cm³ in
//! all). It moves up and down with the hyoid (hyo-epiglottic ligament). The subtraction is
//! smooth and never negative: `A' = A² / (A + A_e w)` (≈ `A - A_e w` when `A >> A_e`; 0 at
//! `A = 0`), `w` the band window.
//!
//! ### Sections, centreline, length
//! Midpoint of line i = midpoint of the midsagittal gap (lower and upper crossings);
//! centreline = the midpoints smoothed once with weights (1, 2, 1) / 4 (ends fixed: removes the
//! zigzag of the discrete grid, about 0.1 cm of spurious length), glottis to incisors, then the
//! lip end. Each line owns a section of its area and of length half the distances to its
//! neighbours' centreline points (the first and last own half an interval), so the oral length
//! is the centreline path length and an area of 0 on a line survives as a section of area 0. The lip tube ([`super::lips`]) follows as
//! [`TractSettings::lip_sections`] equal sections.
//!
//! ### Piriform fossae
//! Two bilateral side branches (Dang & Honda 1997, JASA 101, 456-465: MRI volume 2.1-2.9 cm³,
//! depth 1.6-2.0 cm). We read the volume as that of the fossa pair and give each side 1.25 cm³
//! over 1.8 cm (1.8 cm closed tube: quarter-wave zero near 4.8 kHz, in the 4-5 kHz range they
//! measured); [`TractSettings::piriform_volume_cm3`] changes it. They open into the main tract at
//! the top of the epilarynx (2.5 cm above the glottis), as a distance from the glottis along the
//! centreline.
//!
//! ### Speed
//! The grid and its wall crossings are computed once ([`TractGrid::new`]); a call then builds
//! three lower contours on the stack and does about 4000 line-segment tests. Reuse a
//! [`TractGrid`] when calling many times ([`area_function`] builds one per call).

use super::lips::{self, LipTube};
use super::mesh::{hyoid_node, jaw_node, tongue_node, ToothStop, Wall, NODES, RAYS, RINGS, V2};
use super::speaker::Speaker;
use super::{Model, ModelError, V3};

/// Settings of the area-function computation.
#[derive(Debug, Clone, PartialEq)]
pub struct TractSettings {
    /// Grid spacing (cm).
    pub spacing_cm: f64,
    /// Polar centre of the oral grid (x, y cm).
    pub centre: [f64; 2],
    /// Direction of the last radial line and of the front lines (degrees from +x).
    pub front_angle_deg: f64,
    /// The glottis (x, y cm); `None`: 0.5 cm in front of and 0.2 cm above the wall's last point.
    pub glottis: Option<[f64; 2]>,
    /// Half-width of the wall shell (cm).
    pub half_width_cm: f64,
    /// Half-width of the tract at the glottis (cm).
    pub glottis_half_width_cm: f64,
    /// Half-width at the top of the epilarynx (cm).
    pub epilarynx_half_width_cm: f64,
    /// Height of the epilarynx (laryngeal tube) above the glottis (cm).
    pub epilarynx_height_cm: f64,
    /// Rise over which the half-width grows from the epilarynx to the shell (cm).
    pub hypopharynx_transition_cm: f64,
    /// Cross-section taken by the epiglottis and valleculae (cm²).
    pub epiglottis_area_cm2: f64,
    /// Gap below which tongue and shell are in contact (cm).
    pub contact_gap_cm: f64,
    /// Largest overbite (lower incisor tip above the upper one, cm): the teeth stop the jaw
    /// there in the area function and the lip tube (the mechanical model has no tooth contact).
    pub max_overbite_cm: f64,
    /// Length of each piriform fossa (cm).
    pub piriform_length_cm: f64,
    /// Volume of each piriform fossa (cm³).
    pub piriform_volume_cm3: f64,
    /// Sections per piriform fossa.
    pub piriform_sections: usize,
    /// Equal sections of the lip tube.
    pub lip_sections: usize,
    /// Lip tube parameters.
    pub lips: lips::LipSettings,
}

impl Default for TractSettings {
    fn default() -> Self {
        TractSettings {
            spacing_cm: 0.4,
            centre: [-4.3, -1.5],
            front_angle_deg: 60.0,
            glottis: None,
            half_width_cm: 1.5,
            glottis_half_width_cm: 0.6,
            epilarynx_half_width_cm: 0.8,
            epilarynx_height_cm: 2.5,
            hypopharynx_transition_cm: 1.5,
            epiglottis_area_cm2: 0.7,
            contact_gap_cm: 0.02,
            max_overbite_cm: 0.3,
            piriform_length_cm: 1.8,
            piriform_volume_cm3: 1.25,
            piriform_sections: 3,
            lip_sections: 2,
            lips: lips::LipSettings::default(),
        }
    }
}

impl TractSettings {
    /// Defaults with the glottis of a speaker file.
    pub fn for_speaker(speaker: &Speaker) -> TractSettings {
        TractSettings {
            glottis: Some(speaker.walls.glottis),
            ..TractSettings::default()
        }
    }
}

/// One cylindrical section: length along the centreline (cm, > 0), area (cm², >= 0; 0 = closed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TractSection {
    /// Length along the centreline (cm, > 0).
    pub length_cm: f64,
    /// Area (cm², >= 0; 0 = closed).
    pub area_cm2: f64,
}

/// A closed side branch (a piriform fossa): sections from its opening to its closed end.
#[derive(Debug, Clone, PartialEq)]
pub struct TractBranch {
    /// Where it opens, as a distance from the glottis along the main tract (cm).
    pub position_cm: f64,
    /// Sections from the opening (first) to the closed end (last).
    pub sections: Vec<TractSection>,
}

/// Where a grid line lies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GridRegion {
    /// Horizontal lines, glottis to the polar centre's height.
    Pharynx,
    /// Radial lines from the polar centre.
    Oral,
    /// Parallel lines from the last radial line to the incisors.
    Front,
    /// The lip tube (not a grid line).
    Lips,
}

/// The area function of one configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct TractShape {
    /// Sections from the glottis (first) to the lip opening (last); the last
    /// `lip_sections` are the lip tube.
    pub sections: Vec<TractSection>,
    /// The two piriform fossae (right, left).
    pub branches: Vec<TractBranch>,
    /// Centreline points (x, y cm, midsagittal), one per grid line, then the lip opening.
    pub centreline: Vec<[f64; 2]>,
    /// Lower and upper midsagittal crossing of each grid line (for drawing).
    pub grid_segments: Vec<[[f64; 2]; 2]>,
    /// Number of grid (oral/pharyngeal) sections; the rest are the lip tube.
    pub n_grid_sections: usize,
    /// Region of each section (same length as `sections`).
    pub regions: Vec<GridRegion>,
    /// The lip tube, with the jaw stopped at occlusion (see [`TractShape::teeth_clenched`]).
    pub lips: LipTube,
    /// Some section has area exactly 0.
    pub closure: bool,
    /// Some grid line has a zero gap in some plane: the lower contour (mostly the tongue; also
    /// the laryngeal wall or the lower incisor) meets the shell.
    pub contact: bool,
    /// The configuration's lower incisor is above the occlusion limit (upper incisor tip +
    /// `max_overbite_cm`): the mechanical model closed the jaw through the teeth; the area
    /// function and the lips use the jaw stopped at occlusion.
    pub teeth_clenched: bool,
    /// Smallest section area (cm²) and its index.
    pub min_area_cm2: f64,
    /// Index of that section in `sections` (0-based, glottis first; the first one if tied).
    pub min_area_index: usize,
    /// (Line, plane) pairs that met no lower contour within 4 cm of the wall (they keep the
    /// previous line's gap); 0 for sensible shapes.
    pub fallbacks: usize,
}

impl TractShape {
    /// Total length glottis to lips (cm).
    pub fn total_length_cm(&self) -> f64 {
        self.sections.iter().map(|s| s.length_cm).sum()
    }

    /// Areas of the sections (cm²), glottis first.
    pub fn areas(&self) -> Vec<f64> {
        self.sections.iter().map(|s| s.area_cm2).collect()
    }

    /// `n` equal-length sections with the same total length: each new area is the mean area
    /// over its span (volume preserving), except that a span touching a closed section (area 0)
    /// is closed. Returns (areas, total length).
    pub fn resampled(&self, n_sections: usize) -> (Vec<f64>, f64) {
        let total = self.total_length_cm();
        let n = n_sections.max(1);
        let step = total / n as f64;
        let mut out = Vec::with_capacity(n);
        let mut i = 0usize; // current section
        let mut start = 0.0; // start of section i
        for k in 0..n {
            let (a, b) = (
                k as f64 * step,
                if k + 1 == n {
                    total
                } else {
                    (k + 1) as f64 * step
                },
            );
            let mut vol = 0.0;
            let mut closed = false;
            // Advance to the first section ending after a.
            while i + 1 < self.sections.len() && start + self.sections[i].length_cm <= a {
                start += self.sections[i].length_cm;
                i += 1;
            }
            let (mut j, mut s0) = (i, start);
            while j < self.sections.len() {
                let s = self.sections[j];
                let s1 = s0 + s.length_cm;
                let overlap = s1.min(b) - s0.max(a);
                if overlap > 1e-12 {
                    vol += overlap * s.area_cm2;
                    if s.area_cm2 <= 0.0 {
                        closed = true;
                    }
                }
                if s1 >= b {
                    break;
                }
                s0 = s1;
                j += 1;
            }
            out.push(if closed || b <= a { 0.0 } else { vol / (b - a) });
        }
        (out, total)
    }
}

#[derive(Debug, Clone, Copy)]
struct GridLine {
    origin: V2,
    dir: V2,
    region: GridRegion,
    /// Wall crossing parameter per plane.
    t_wall: [f64; 3],
}

/// The fixed grid of a speaker's shell, with its wall crossings.
#[derive(Debug, Clone)]
pub struct TractGrid {
    settings: TractSettings,
    lines: Vec<GridLine>,
    glottis: V2,
    /// The upper incisor tip and the lower incisor's rest height.
    upper_incisor: V2,
    incisor_rest_y: f64,
    /// Rest midpoint of the hyoid body.
    hyoid_rest: V2,
    /// Rest laryngeal front wall points above the glottis (each with its hyoid weight).
    larynx: [(V2, f64); 3],
    /// Index of the lips muscle in the MAP, if any.
    lip_muscle: Option<usize>,
}

/// Maximum points of one lower contour (glottis, larynx, tongue with midpoints, incisor).
const MAX_CONTOUR: usize = 48;
/// How far beyond the wall crossing a tongue crossing still counts (penetration), cm.
const PENETRATION_MARGIN_CM: f64 = 1.0;
/// Largest plausible gap along a grid line (cm); a crossing farther from the wall is ignored.
const MAX_GAP_CM: f64 = 4.0;
/// Smallest cosine used in the obliqueness correction.
const MIN_COS: f64 = 0.7;
/// Tooth stop: within this distance behind the upper incisor tip the lower tip must stay
/// `EDGE_CLEARANCE_CM` below it (edge-to-edge bite); from `EDGE_ZONE_CM + OVERLAP_RAMP_CM`
/// behind, it may rise to the full overbite; linear in between (cm).
const EDGE_ZONE_CM: f64 = 0.25;
const OVERLAP_RAMP_CM: f64 = 0.2;
const EDGE_CLEARANCE_CM: f64 = 0.1;
/// Smallest section length (cm).
const MIN_SECTION_CM: f64 = 1e-3;

fn cross(a: V2, b: V2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Parameters t (along the line) of every crossing of the line with the polyline.
#[inline]
fn for_each_crossing(origin: V2, dir: V2, pts: &[V2], mut f: impl FnMut(f64)) {
    for w in pts.windows(2) {
        let e = w[1] - w[0];
        let denom = cross(dir, e);
        if denom.abs() < 1e-14 {
            continue;
        }
        let r = w[0] - origin;
        let s = cross(r, dir) / denom;
        if (-1e-9..=1.0 + 1e-9).contains(&s) {
            f(cross(r, e) / denom);
        }
    }
}

fn wall_crossing(line_origin: V2, dir: V2, wall: &Wall) -> Option<f64> {
    let mut best: Option<f64> = None;
    for_each_crossing(line_origin, dir, &wall.points, |t| {
        if t > 1e-9 && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    });
    best
}

fn hyoid_mid(x: &[V3]) -> V2 {
    let mut s = V2::zeros();
    for side in 0..2 {
        for k in 0..2 {
            let p = x[hyoid_node(side, k)];
            s += V2::new(p.x, p.y);
        }
    }
    s * 0.25
}

fn smoothstep_window(y: f64, lo: f64, hi: f64, edge: f64) -> f64 {
    if y <= lo - edge || y >= hi + edge {
        0.0
    } else if y < lo {
        0.5 - 0.5 * (std::f64::consts::PI * (y - (lo - edge)) / edge).cos()
    } else if y > hi {
        0.5 + 0.5 * (std::f64::consts::PI * (y - hi) / edge).cos()
    } else {
        1.0
    }
}

/// Integral over z in [0, w] of the gap profile from the midline gap `g1` to the side plane's
/// `gs` (at z = 1), continued beyond z = 1 with the same slope clamped to [0, gs].
fn half_integral(g1: f64, gs: f64, w: f64) -> f64 {
    if w <= 1.0 {
        return w * g1 + (gs - g1) * w * w / 2.0;
    }
    let inner = 0.5 * (g1 + gs);
    let len = w - 1.0;
    let slope = gs - g1;
    let outer = if slope >= 0.0 {
        gs * len
    } else {
        let z0 = gs / -slope;
        if z0 >= len {
            gs * len + slope * len * len / 2.0
        } else {
            gs * z0 / 2.0
        }
    };
    inner + outer
}

impl TractGrid {
    /// Lay the grid for a model's shell.
    pub fn new(model: &Model, settings: &TractSettings) -> Result<TractGrid, ModelError> {
        let bad = |m: String| ModelError::Parameter(format!("tract grid: {m}"));
        let s = settings;
        if !(s.spacing_cm.is_finite() && s.spacing_cm >= 0.05 && s.spacing_cm <= 2.0) {
            return Err(bad(format!(
                "spacing {} cm outside [0.05, 2]",
                s.spacing_cm
            )));
        }
        if !(s.front_angle_deg > 10.0 && s.front_angle_deg < 170.0) {
            return Err(bad("front_angle_deg must be in (10, 170)".into()));
        }
        for (name, v) in [
            ("half_width_cm", s.half_width_cm),
            ("glottis_half_width_cm", s.glottis_half_width_cm),
            ("epilarynx_half_width_cm", s.epilarynx_half_width_cm),
            ("epilarynx_height_cm", s.epilarynx_height_cm),
            ("hypopharynx_transition_cm", s.hypopharynx_transition_cm),
            ("piriform_length_cm", s.piriform_length_cm),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(format!("{name} must be positive")));
            }
        }
        for (name, v) in [
            ("epiglottis_area_cm2", s.epiglottis_area_cm2),
            ("contact_gap_cm", s.contact_gap_cm),
            ("max_overbite_cm", s.max_overbite_cm),
            ("piriform_volume_cm3", s.piriform_volume_cm3),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(format!("{name} must be >= 0")));
            }
        }
        if s.lip_sections == 0 || s.piriform_sections == 0 {
            return Err(bad("lip_sections and piriform_sections must be >= 1".into()));
        }
        let body = &model.body;
        let mid = &body.walls[1];
        let last = *mid.points.last().ok_or_else(|| bad("empty wall".into()))?;
        let glottis = match s.glottis {
            Some(g) => V2::new(g[0], g[1]),
            None => last + V2::new(0.5, 0.2),
        };
        let c = V2::new(s.centre[0], s.centre[1]);
        let incisor = mid.points[0];
        if !c.iter().chain(glottis.iter()).all(|v| v.is_finite()) || c.y <= glottis.y + 1.0 {
            return Err(bad("the polar centre must lie above the glottis".into()));
        }
        let mut lines = Vec::new();
        let mut push = |origin: V2, dir: V2, region: GridRegion| -> Result<(), ModelError> {
            let mut t_wall = [0.0; 3];
            for (p, t) in t_wall.iter_mut().enumerate() {
                *t = wall_crossing(origin, dir, &body.walls[p]).ok_or_else(|| {
                    bad(format!(
                        "a {region:?} grid line from ({:.2}, {:.2}) towards ({:.2}, {:.2}) misses the wall of plane {p}",
                        origin.x, origin.y, dir.x, dir.y
                    ))
                })?;
            }
            lines.push(GridLine {
                origin,
                dir,
                region,
                t_wall,
            });
            Ok(())
        };
        // Pharynx: horizontal lines, glottis to just below the centre.
        let n_ph = ((c.y - glottis.y) / s.spacing_cm).ceil().max(1.0) as usize;
        for k in 0..n_ph {
            let y = glottis.y + (c.y - glottis.y) * k as f64 / n_ph as f64;
            push(V2::new(c.x, y), V2::new(-1.0, 0.0), GridRegion::Pharynx)?;
        }
        // Oral: radial lines from the centre, 180 deg clockwise to the front angle.
        let a0 = std::f64::consts::PI;
        let a1 = s.front_angle_deg.to_radians();
        let amid = 0.5 * (a0 + a1);
        let r_ref = wall_crossing(c, V2::new(amid.cos(), amid.sin()), mid)
            .ok_or_else(|| bad("the centre does not lie below the palate".into()))?;
        let r_ref = (r_ref - 0.6).max(1.0);
        let n_r = ((a0 - a1) * r_ref / s.spacing_cm).ceil().max(1.0) as usize;
        for j in 0..=n_r {
            let a = a0 + (a1 - a0) * j as f64 / n_r as f64;
            push(c, V2::new(a.cos(), a.sin()), GridRegion::Oral)?;
        }
        // Front: parallel lines shifted forwards, the last just behind the incisor tip.
        let d = V2::new(a1.cos(), a1.sin());
        let nrm = V2::new(a1.sin(), -a1.cos());
        let reach = nrm.dot(&(incisor - c)) - 0.02;
        if reach > 0.0 {
            let n_f = (reach / s.spacing_cm).ceil().max(1.0) as usize;
            for k in 1..=n_f {
                push(
                    c + nrm * (reach * k as f64 / n_f as f64),
                    d,
                    GridRegion::Front,
                )?;
            }
        }
        let hyoid_rest = hyoid_mid(&body.rest);
        let larynx = [
            (glottis + V2::new(-0.1, 1.0), 0.2),
            (glottis + V2::new(-0.2, 2.5), 0.5),
            (glottis + V2::new(-0.2, 4.0), 1.0),
        ];
        let lip_muscle = body.muscles.iter().position(|m| m.group == "lips");
        let incisor_rest_y = 0.5 * (body.rest[jaw_node(0, 0)].y + body.rest[jaw_node(1, 0)].y);
        Ok(TractGrid {
            settings: settings.clone(),
            lines,
            glottis,
            upper_incisor: incisor,
            incisor_rest_y,
            hyoid_rest,
            larynx,
            lip_muscle,
        })
    }

    /// The settings the grid was laid with.
    pub fn settings(&self) -> &TractSettings {
        &self.settings
    }

    /// Number of grid lines (= grid sections).
    pub fn n_lines(&self) -> usize {
        self.lines.len()
    }

    /// The grid lines as (origin, direction, region), for drawing.
    pub fn lines(&self) -> Vec<([f64; 2], [f64; 2], GridRegion)> {
        self.lines
            .iter()
            .map(|l| ([l.origin.x, l.origin.y], [l.dir.x, l.dir.y], l.region))
            .collect()
    }

    /// Lateral half-width of the tract at height y (cm).
    fn half_width(&self, y: f64) -> f64 {
        let s = &self.settings;
        let u = y - self.glottis.y;
        if u <= 0.0 {
            s.glottis_half_width_cm
        } else if u < s.epilarynx_height_cm {
            s.glottis_half_width_cm
                + (s.epilarynx_half_width_cm - s.glottis_half_width_cm) * u / s.epilarynx_height_cm
        } else if u < s.epilarynx_height_cm + s.hypopharynx_transition_cm {
            s.epilarynx_half_width_cm
                + (s.half_width_cm - s.epilarynx_half_width_cm) * (u - s.epilarynx_height_cm)
                    / s.hypopharynx_transition_cm
        } else {
            s.half_width_cm
        }
    }

    /// Highest lower-incisor tip allowed by the upper teeth at horizontal position `x` (the
    /// [`ToothStop`] limit, one definition for the area function and the mechanical stop).
    fn incisor_limit_y(&self, x: f64) -> f64 {
        self.tooth_stop(0.0).limit(x).0
    }

    /// How far (cm) the mechanical model's lower incisor tip (midsagittal) is above the
    /// highest place the upper teeth allow (0 when it is not): the closure through the teeth
    /// that the area function undoes (see the module docs).
    pub fn jaw_through_teeth_cm(&self, x: &[V3]) -> f64 {
        (-self.jaw_clearance_cm(x)).max(0.0)
    }

    /// Highest lower-incisor tip (y, cm) the upper teeth allow at horizontal position `x` (cm).
    pub fn occlusion_limit_y_cm(&self, x: f64) -> f64 {
        self.incisor_limit_y(x)
    }

    /// The occlusion limit as a mechanical stop of the lower incisors ([`ToothStop`], the same
    /// piecewise-linear function of x), with penalty `stiffness` (dyne/cm per node).
    pub fn tooth_stop(&self, stiffness: f64) -> ToothStop {
        let u = self.upper_incisor;
        ToothStop {
            upper_tip_x: u.x,
            high_y: u.y + self.settings.max_overbite_cm,
            low_y: u.y - EDGE_CLEARANCE_CM,
            edge_zone_cm: EDGE_ZONE_CM,
            ramp_cm: OVERLAP_RAMP_CM,
            stiffness,
        }
    }

    /// d(occlusion limit)/dx at `x` (the limit is piecewise linear; the slope of the piece
    /// the lower tip moves into when it comes forward, i.e. the right-hand derivative).
    pub fn occlusion_limit_slope(&self, x: f64) -> f64 {
        let h = 1e-6;
        (self.incisor_limit_y(x + h) - self.incisor_limit_y(x)) / h
    }

    /// The lower incisor tip (midsagittal mean of the two incisor nodes, cm).
    pub fn lower_incisor_tip(&self, x: &[V3]) -> V2 {
        let inc = (x[jaw_node(0, 0)] + x[jaw_node(1, 0)]) * 0.5;
        V2::new(inc.x, inc.y)
    }

    /// Signed distance (cm) of the lower incisor tip below the highest place the upper teeth
    /// allow (negative: through the teeth).
    pub fn jaw_clearance_cm(&self, x: &[V3]) -> f64 {
        let inc = self.lower_incisor_tip(x);
        self.incisor_limit_y(inc.x) - inc.y
    }

    /// The lower incisor tip (midsagittal) stopped by the upper teeth, and whether it had to be.
    fn lower_incisor(&self, x: &[V3]) -> (V2, bool) {
        let inc = self.lower_incisor_tip(x);
        let lim = self.incisor_limit_y(inc.x);
        (V2::new(inc.x, inc.y.min(lim)), inc.y > lim)
    }

    /// Build the lower contour of `plane` into `buf`; returns its length.
    fn lower_contour(&self, x: &[V3], plane: usize, dh: V2, buf: &mut [V2; MAX_CONTOUR]) -> usize {
        let mut n = 0;
        let mut put = |p: V2, n: &mut usize| {
            buf[*n] = p;
            *n += 1;
        };
        put(self.glottis + V2::new(0.0, -1.0), &mut n);
        put(self.glottis, &mut n);
        for &(p, w) in &self.larynx {
            put(p + dh * w, &mut n);
        }
        let node = |ray: usize| {
            let p = x[tongue_node(plane, ray, RINGS - 1)];
            V2::new(p.x, p.y)
        };
        // Tongue from the root (ray RAYS-1) to the tip (ray 0), Catmull-Rom midpoints.
        let q = |i: isize| -> V2 {
            // i indexes root-to-tip order; reflect beyond the ends.
            let last = RAYS as isize - 1;
            if i < 0 {
                node(RAYS - 1) * 2.0 - node(RAYS - 2)
            } else if i > last {
                node(0) * 2.0 - node(1)
            } else {
                node((last - i) as usize)
            }
        };
        for i in 0..RAYS as isize {
            put(q(i), &mut n);
            if i + 1 < RAYS as isize {
                let m = (q(i) * 9.0 + q(i + 1) * 9.0 - q(i - 1) - q(i + 2)) / 16.0;
                put(m, &mut n);
            }
        }
        let inc = self.lower_incisor(x).0;
        put(inc, &mut n);
        // Labial face of the lower incisor crown, then forwards: with the teeth in occlusion
        // (lower tip above the upper one) the last lines still see the inter-incisor passage.
        let face = inc + V2::new(0.15, -0.8);
        put(face, &mut n);
        put(face + V2::new(1.5, 0.0), &mut n);
        n
    }

    /// The area function of configuration `x` with lip-muscle activation `oo` (0..1).
    pub fn shape(&self, model: &Model, x: &[V3], oo: f64) -> Result<TractShape, ModelError> {
        if x.len() != NODES {
            return Err(ModelError::Parameter(format!(
                "a configuration has {NODES} nodes, got {}",
                x.len()
            )));
        }
        if x.iter()
            .any(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
        {
            return Err(ModelError::Parameter(
                "the configuration has a non-finite node position".into(),
            ));
        }
        let s = &self.settings;
        let dh = hyoid_mid(x) - self.hyoid_rest;
        let mut contours = [[V2::zeros(); MAX_CONTOUR]; 3];
        let mut lens = [0usize; 3];
        for p in 0..3 {
            lens[p] = self.lower_contour(x, p, dh, &mut contours[p]);
        }
        let g0 = s.contact_gap_cm;
        let ramp = |g: f64| -> f64 {
            if g0 <= 0.0 {
                g.max(0.0)
            } else {
                g.min(2.0 * (g - g0)).max(0.0)
            }
        };
        let hy = hyoid_mid(x).y;
        let nl = self.lines.len();
        let mut areas = Vec::with_capacity(nl);
        let mut mids: Vec<V2> = Vec::with_capacity(nl);
        let mut segs = Vec::with_capacity(nl);
        let mut contact = false;
        let mut fallbacks = 0;
        let mut prev_gaps = [0.0f64; 3];
        for line in &self.lines {
            let mut gaps = [0.0; 3];
            let mut mid_pts = (V2::zeros(), V2::zeros());
            for p in 0..3 {
                let tw = line.t_wall[p];
                let mut tl: Option<f64> = None;
                for_each_crossing(line.origin, line.dir, &contours[p][..lens[p]], |t| {
                    if t <= tw + PENETRATION_MARGIN_CM
                        && t >= tw - MAX_GAP_CM
                        && tl.is_none_or(|b| t > b)
                    {
                        tl = Some(t);
                    }
                });
                // No crossing in the plausible range: keep the previous line's gap.
                let tl = match tl {
                    Some(t) => t,
                    None => {
                        fallbacks += 1;
                        tw - prev_gaps[p]
                    }
                };
                let g = ramp(tw - tl);
                prev_gaps[p] = g;
                if g <= 0.0 {
                    contact = true;
                }
                gaps[p] = g;
                if p == 1 {
                    let up = line.origin + line.dir * tw;
                    let low = line.origin + line.dir * tl.min(tw);
                    mid_pts = (low, up);
                }
            }
            let m = (mid_pts.0 + mid_pts.1) * 0.5;
            let w = if line.region == GridRegion::Pharynx {
                self.half_width(m.y)
            } else {
                s.half_width_cm
            };
            let mut a = half_integral(gaps[1], gaps[0], w) + half_integral(gaps[1], gaps[2], w);
            if line.region == GridRegion::Pharynx && s.epiglottis_area_cm2 > 0.0 {
                let win = smoothstep_window(m.y, hy - 0.3, hy + 1.5, 0.4);
                let ae = s.epiglottis_area_cm2 * win;
                if ae > 0.0 && a > 0.0 {
                    a = a * a / (a + ae);
                }
            }
            areas.push(a.max(0.0));
            mids.push(m);
            segs.push([[mid_pts.0.x, mid_pts.0.y], [mid_pts.1.x, mid_pts.1.y]]);
        }
        // Centreline: the midpoints smoothed once with (1, 2, 1) / 4 (ends kept), which removes
        // the zigzag of a discrete grid (a few mm of spurious length) without moving smooth
        // curves.
        let raw = mids;
        let mids: Vec<V2> = (0..nl)
            .map(|i| {
                if i == 0 || i + 1 == nl {
                    raw[i]
                } else {
                    (raw[i - 1] + raw[i] * 2.0 + raw[i + 1]) * 0.25
                }
            })
            .collect();
        // Obliqueness correction.
        for (i, area) in areas.iter_mut().enumerate() {
            let (a, b) = (mids[i.saturating_sub(1)], mids[(i + 1).min(nl - 1)]);
            let t = b - a;
            let len = t.norm();
            if len > 1e-9 && *area > 0.0 {
                let c = cross(self.lines[i].dir, t / len).abs().max(MIN_COS);
                *area *= c.min(1.0);
            }
        }
        // Sections owned by the lines.
        let oo = if oo.is_finite() {
            oo.clamp(0.0, 1.0)
        } else {
            0.0
        };
        // Jaw opening, limited by tooth occlusion.
        let (inc, teeth_clenched) = self.lower_incisor(x);
        let jaw = lips::jaw_opening_cm(model, x).max(self.incisor_rest_y - inc.y);
        let lip = lips::lip_tube_with(&s.lips, jaw, oo);
        let mut sections = Vec::with_capacity(nl + s.lip_sections);
        let dist = |i: usize| (mids[i + 1] - mids[i]).norm();
        for (i, &area) in areas.iter().enumerate() {
            let mut l = 0.0;
            if i > 0 {
                l += 0.5 * dist(i - 1);
            }
            if i + 1 < nl {
                l += 0.5 * dist(i);
            }
            sections.push(TractSection {
                length_cm: l.max(MIN_SECTION_CM),
                area_cm2: area,
            });
        }
        for _ in 0..s.lip_sections {
            sections.push(TractSection {
                length_cm: lip.length_cm / s.lip_sections as f64,
                area_cm2: lip.area_cm2,
            });
        }
        let mut centreline: Vec<[f64; 2]> = mids.iter().map(|m| [m.x, m.y]).collect();
        if let Some(last) = mids.last() {
            centreline.push([last.x + lip.length_cm, last.y]);
        }
        // Piriform fossae: open at the top of the epilarynx.
        let y_open = self.glottis.y + s.epilarynx_height_cm;
        let mut pos = 0.0;
        let mut acc = 0.0;
        for i in 0..nl.saturating_sub(1) {
            let (a, b) = (mids[i], mids[i + 1]);
            let d = dist(i);
            if a.y <= y_open && b.y > y_open {
                pos = acc + d * (y_open - a.y) / (b.y - a.y);
                break;
            }
            acc += d;
            pos = acc;
        }
        let np = s.piriform_sections;
        let fossa = TractBranch {
            position_cm: pos,
            sections: vec![
                TractSection {
                    length_cm: s.piriform_length_cm / np as f64,
                    area_cm2: s.piriform_volume_cm3 / s.piriform_length_cm,
                };
                np
            ],
        };
        let (mut min_area, mut min_index) = (f64::INFINITY, 0);
        for (i, sec) in sections.iter().enumerate() {
            if sec.area_cm2 < min_area {
                min_area = sec.area_cm2;
                min_index = i;
            }
        }
        Ok(TractShape {
            closure: min_area <= 0.0,
            contact,
            teeth_clenched,
            min_area_cm2: min_area,
            min_area_index: min_index,
            sections,
            branches: vec![fossa.clone(), fossa],
            centreline,
            grid_segments: segs,
            n_grid_sections: nl,
            regions: self
                .lines
                .iter()
                .map(|l| l.region)
                .chain(std::iter::repeat_n(GridRegion::Lips, s.lip_sections))
                .collect(),
            lips: lip,
            fallbacks,
        })
    }

    /// The area function of `x` under `map` (the lip muscle's activation drives the lips).
    pub fn area_function(
        &self,
        model: &Model,
        x: &[V3],
        map: &[f64],
    ) -> Result<TractShape, ModelError> {
        model.check_map(map)?;
        let oo = self.lip_muscle.map_or(0.0, |i| map[i]);
        self.shape(model, x, oo)
    }
}

/// The area function of configuration `x` (nodes of `model`) under `map`: builds the grid
/// (see the module docs) and evaluates it. For many calls build a [`TractGrid`] once.
pub fn area_function(
    model: &Model,
    x: &[V3],
    map: &[f64],
    settings: &TractSettings,
) -> Result<TractShape, ModelError> {
    TractGrid::new(model, settings)?.area_function(model, x, map)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_integral_cases() {
        // Flat gap 1 over half-width 1.5: 1.5.
        assert!((half_integral(1.0, 1.0, 1.5) - 1.5).abs() < 1e-12);
        // Narrowing to 0 at z = 1: triangle 0.5, nothing beyond.
        assert!((half_integral(1.0, 0.0, 1.5) - 0.5).abs() < 1e-12);
        // Inside the first cm.
        assert!((half_integral(1.0, 0.0, 0.5) - (0.5 - 0.125)).abs() < 1e-12);
        // Widening sideways: the outer strip keeps the side gap.
        assert!((half_integral(0.0, 1.0, 1.5) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn resampling_keeps_length_volume_and_closures() {
        let sh = |secs: Vec<(f64, f64)>| TractShape {
            sections: secs
                .iter()
                .map(|&(l, a)| TractSection {
                    length_cm: l,
                    area_cm2: a,
                })
                .collect(),
            branches: vec![],
            centreline: vec![],
            grid_segments: vec![],
            n_grid_sections: secs.len(),
            regions: vec![GridRegion::Pharynx; secs.len()],
            lips: lips::lip_tube_with(&lips::LipSettings::default(), 0.0, 0.0),
            closure: false,
            contact: false,
            teeth_clenched: false,
            min_area_cm2: 0.0,
            min_area_index: 0,
            fallbacks: 0,
        };
        let t = sh(vec![
            (0.3, 1.0),
            (0.7, 2.0),
            (1.0, 4.0),
            (0.5, 0.0),
            (1.5, 3.0),
        ]);
        let (a, l) = t.resampled(8);
        assert!((l - 4.0).abs() < 1e-12 && a.len() == 8);
        let vol: f64 = t.sections.iter().map(|s| s.length_cm * s.area_cm2).sum();
        let vol2: f64 = a.iter().map(|v| v * 0.5).sum();
        // Here the closed section is exactly one bin: every bit of volume is kept.
        const VOLUME_TOL_CM3: f64 = 1e-9;
        assert!((vol2 - vol).abs() < VOLUME_TOL_CM3, "{vol2} vs {vol}");
        assert!(a.contains(&0.0));
        // A closure inside a bin closes the whole bin: it loses the volume of its open part
        // (0.25 cm of 2 cm^2 = 0.5 cm^3) and nothing else.
        let c = sh(vec![(1.0, 2.0), (0.25, 0.0), (0.75, 2.0)]);
        let (ca, cl) = c.resampled(4);
        assert!((cl - 2.0).abs() < 1e-12);
        assert_eq!(ca[2], 0.0, "{ca:?}");
        let cvol: f64 = ca.iter().map(|v| v * 0.5).sum();
        assert!((cvol - (3.5 - 0.5)).abs() < VOLUME_TOL_CM3, "{ca:?}");
        let (b, _) = sh(vec![(1.0, 2.0), (1.0, 4.0)]).resampled(4);
        assert_eq!(b, vec![2.0, 2.0, 4.0, 4.0]);
    }
}
