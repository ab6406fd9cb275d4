//! Speaker anatomy as data: the default adult male is embedded in the binary
//! (`default_speaker.json`); others are loaded from a JSON file with `--speaker`.
//!
//! All coordinates are centimetres in the incisor frame (origin at the upper incisor tip,
//! x anterior, y superior, z to the speaker's left). Points of paired structures (jaw, hyoid,
//! fixed skull points) are given for the left side (z >= 0); the right side is their mirror.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::ModelError;

/// The embedded default speaker file.
pub const DEFAULT_SPEAKER_JSON: &str = include_str!("default_speaker.json");

/// A whole speaker description.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Speaker {
    /// Display name, copied into [`super::Model::speaker_name`].
    pub name: String,
    /// Free-text notes (sources, conventions); not read by the model.
    #[serde(default)]
    pub notes: Vec<String>,
    /// Tongue outlines and mesh layout.
    pub tongue: TongueSpec,
    /// The hard shell the tongue contacts, and the glottis.
    pub walls: WallSpec,
    /// The mandible.
    pub jaw: JawSpec,
    /// The hyoid bone.
    pub hyoid: HyoidSpec,
    /// Named skull points (x, y, z cm, left side) that muscles and springs attach to.
    pub fixed_points: BTreeMap<String, [f64; 3]>,
    /// Connective-tissue links between mass points.
    #[serde(default)]
    pub tissue_links: Vec<TissueLinkSpec>,
    /// Passive springs to fixed points (e.g. hyoid to thyroid).
    #[serde(default)]
    pub strap_springs: Vec<StrapSpringSpec>,
    /// The muscles, in MAP order.
    pub muscles: Vec<MuscleSpec>,
    /// Agonist-antagonist pairs that are never strongly co-activated (control strategy).
    #[serde(default)]
    pub antagonists: Vec<[String; 2]>,
    /// Articulatory targets of phones (cm, incisor frame), for target sequences.
    #[serde(default)]
    pub phones: BTreeMap<String, crate::control::PhoneTarget>,
}

/// Tongue outlines and the fan-shaped mesh layout of the paper (Sec. I.A.2).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TongueSpec {
    /// The genioglossus attachment on the jaw, from which the mesh rays fan out (x, y).
    pub fan_origin: [f64; 2],
    /// Radius of the innermost ring of nodes around the fan origin (cm).
    pub inner_radius: f64,
    /// Directions of the 11 rays (degrees from +x, counter-clockwise), tip first.
    pub ray_angles_deg: Vec<f64>,
    /// Radial position of the 7 rings, as fractions from the inner ring (0) to the surface (1).
    pub ring_fractions: Vec<f64>,
    /// Distance of the parasagittal planes from the midsagittal plane (cm).
    pub para_offset: f64,
    /// Midsagittal surface outline, from under the tip round the dorsum to the root.
    pub surface_mid: Vec<[f64; 2]>,
    /// Parasagittal surface outline (same orientation).
    pub surface_para: Vec<[f64; 2]>,
    /// Named surface points as [ray, ring] of the midsagittal plane.
    pub named_points: BTreeMap<String, [usize; 2]>,
}

/// The hard shell of the vocal tract wall (palate, velum, pharynx) in three planes.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallSpec {
    /// Free text; not read by the model.
    #[serde(default)]
    pub comment: String,
    /// Midsagittal wall contour (z = 0).
    pub mid: Vec<[f64; 2]>,
    /// Contour at z = 0.7 cm.
    pub z07: Vec<[f64; 2]>,
    /// Contour at z = 1.4 cm (the shell is 3 cm wide).
    pub z14: Vec<[f64; 2]>,
    /// The glottis (lower end of the tract), midsagittal.
    pub glottis: [f64; 2],
}

/// The mandible: mass, mass points, molar point and condyle path.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JawSpec {
    /// Total mass (g), shared equally by its eight mass points.
    pub mass_g: f64,
    /// The four mass points per side: incisor, symphysis, gonion, condyle (x, y, z of the left one).
    pub points: BTreeMap<String, [f64; 3]>,
    /// The lower molar point (MNM), midsagittal projection.
    pub molar: [f64; 2],
    /// Eq. 10 coefficients: y = y0 + cubic (x - x0)^3 + quadratic (x - x0)^2.
    pub condyle_path: CondylePathSpec,
}

/// Coefficients of the condyle path (Eq. 10) through the rest condyle (x0, y0), see
/// [`JawSpec::condyle_path`].
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CondylePathSpec {
    /// Coefficient of (x - x0)³ (1/cm²).
    pub cubic: f64,
    /// Coefficient of (x - x0)² (1/cm).
    pub quadratic: f64,
}

/// The hyoid bone: mass and mass points.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HyoidSpec {
    /// Total mass (g), shared equally by its eight mass points.
    pub mass_g: f64,
    /// Two points per segment per side: body_front, body_back (body), horn_front, horn_tip.
    pub points: BTreeMap<String, [f64; 3]>,
}

/// Where a link or muscle path attaches.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum AnchorSpec {
    /// A tongue node [ray, ring] in the plane(s) of the fibre.
    Node([usize; 2]),
    /// A jaw mass point by name.
    Jaw(String),
    /// A hyoid mass point by name.
    Hyoid(String),
    /// A point rigidly attached to the jaw, given by its (x, y) in the rest frame.
    JawAt([f64; 2]),
    /// A fixed skull point by name.
    Fixed(String),
}

/// A group of connective-tissue links, each [`super::params::CONNECTIVE_FACTOR`] tissue
/// links stiff.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TissueLinkSpec {
    /// Free text; not read by the model.
    #[serde(default)]
    pub comment: String,
    /// "mid", "para" (both sides) or "all" (any other value also means all three planes).
    pub planes: String,
    /// Pairs of mass points (tongue node, jaw or hyoid point) to link; in the midsagittal
    /// plane a node is linked to the jaw or hyoid point of both sides.
    pub pairs: Vec<[AnchorSpec; 2]>,
}

/// A linear passive spring (it pulls and pushes) between two anchors, on both sides,
/// [`super::params::CONNECTIVE_FACTOR`] tissue links stiff.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StrapSpringSpec {
    /// Label; not read by the model.
    pub name: String,
    /// One end.
    pub from: AnchorSpec,
    /// The other end.
    pub to: AnchorSpec,
}

/// One muscle: a name (the key of the MAP), a functional group and its fibres.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MuscleSpec {
    /// Name, the key of its MAP entry (e.g. "GGp"); unique.
    pub name: String,
    /// "tongue", "jaw_opener", "jaw_closer", "passive" (elastic recoil only by default) or
    /// "lips" (no fibres: drives the kinematic lip tube of `model::lips`).
    pub group: String,
    /// Its fibre families: empty for group "lips", at least one otherwise.
    pub fibres: Vec<FibreSpec>,
}

/// A family of muscle units (fibres). Either explicit `points`, or a generated `path`:
/// "ray" (ring 0 to 6 along each listed ray), "ray_segment" (along each listed ray between
/// the two listed rings), "across" (right, mid, left node at each listed ray x ring).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FibreSpec {
    /// "mid", "para" (both sides), "all" (mid and both sides) or "cross" (with path "across").
    pub planes: String,
    /// Relative size of the unit: scales its maximum active force and passive stiffness.
    pub weight: f64,
    /// Explicit path (at least 2 anchors), used when `path` is None.
    #[serde(default)]
    pub points: Vec<AnchorSpec>,
    /// Generated path: "ray", "ray_segment" or "across" (see the type docs); None: `points`.
    #[serde(default)]
    pub path: Option<String>,
    /// Rays (0 tip to 10 root) of a generated path.
    #[serde(default)]
    pub rays: Vec<usize>,
    /// "ray_segment": [from, to] rings; "across": the rings at which the units cross.
    #[serde(default)]
    pub rings: Vec<usize>,
}

impl Speaker {
    /// The embedded default adult male speaker.
    pub fn default_male() -> Speaker {
        // The embedded file is validated by a unit test; parsing it cannot fail at run time.
        Speaker::from_json(DEFAULT_SPEAKER_JSON).expect("embedded default speaker is valid")
    }

    /// Parse and validate a speaker description.
    pub fn from_json(text: &str) -> Result<Speaker, ModelError> {
        let speaker: Speaker =
            serde_json::from_str(text).map_err(|e| ModelError::Speaker(format!("{e}")))?;
        speaker.validate()?;
        Ok(speaker)
    }

    /// Load a speaker file.
    pub fn from_file(path: &Path) -> Result<Speaker, ModelError> {
        let text = crate::io::read_text(path).map_err(|e| ModelError::Speaker(format!("{e}")))?;
        Speaker::from_json(&text).map_err(|e| match e {
            ModelError::Speaker(msg) => ModelError::Speaker(format!("{}: {msg}", path.display())),
            other => other,
        })
    }

    /// A stable 64-bit fingerprint of the anatomy (FNV-1a over the canonical JSON), used to
    /// tie codebooks and caches to the speaker they were computed for.
    pub fn fingerprint(&self) -> u64 {
        let canonical = serde_json::to_string(self).unwrap_or_default();
        fnv1a(canonical.as_bytes())
    }

    /// Check the description: counts the mesh needs, required points and muscles, finite
    /// coordinates of sensible size. [`Speaker::from_json`] and [`super::Body::build`] (so [`super::Model::new`]) call it,
    /// so a speaker edited in code is checked too.
    pub fn validate(&self) -> Result<(), ModelError> {
        // No anatomy coordinate is half a metre from the origin: such a value is a unit or
        // typing error.
        const MAX_COORDINATE_CM: f64 = 50.0;
        let absurd_coordinate = |v: &f64| !v.is_finite() || v.abs() > MAX_COORDINATE_CM;
        let err = |m: String| Err(ModelError::Speaker(m));
        let t = &self.tongue;
        if t.ray_angles_deg.len() != super::mesh::RAYS {
            return err(format!(
                "tongue.ray_angles_deg needs {} rays, found {}",
                super::mesh::RAYS,
                t.ray_angles_deg.len()
            ));
        }
        if t.ring_fractions.len() != super::mesh::RINGS {
            return err(format!(
                "tongue.ring_fractions needs {} rings, found {}",
                super::mesh::RINGS,
                t.ring_fractions.len()
            ));
        }
        if t.ring_fractions.windows(2).any(|w| !(w[1] > w[0]))
            || t.ring_fractions[0] != 0.0
            || t.ring_fractions[super::mesh::RINGS - 1] != 1.0
        {
            return err("tongue.ring_fractions must rise strictly from 0 to 1".into());
        }
        if t.ray_angles_deg.windows(2).any(|w| !(w[1] > w[0])) {
            return err("tongue.ray_angles_deg must increase strictly (tip first)".into());
        }
        if !(t.inner_radius > 0.0 && t.inner_radius < 3.0)
            || !(t.para_offset > 0.2 && t.para_offset < 3.0)
        {
            return err(
                "tongue.inner_radius must be in (0, 3) cm and para_offset in (0.2, 3) cm".into(),
            );
        }
        for (name, line) in [
            ("tongue.surface_mid", &t.surface_mid),
            ("tongue.surface_para", &t.surface_para),
            ("walls.mid", &self.walls.mid),
            ("walls.z07", &self.walls.z07),
            ("walls.z14", &self.walls.z14),
        ] {
            if line.len() < 3 {
                return err(format!("{name} needs at least 3 points"));
            }
            if line.iter().flatten().any(absurd_coordinate) {
                return err(format!(
                    "{name} has a non-finite or absurd coordinate (> {MAX_COORDINATE_CM} cm)"
                ));
            }
        }
        for name in ["incisor", "symphysis", "gonion", "condyle"] {
            if !self.jaw.points.contains_key(name) {
                return err(format!("jaw.points lacks '{name}'"));
            }
        }
        for name in ["body_front", "body_back", "horn_front", "horn_tip"] {
            if !self.hyoid.points.contains_key(name) {
                return err(format!("hyoid.points lacks '{name}'"));
            }
        }
        let paired = self
            .jaw
            .points
            .values()
            .chain(self.hyoid.points.values())
            .chain(self.fixed_points.values());
        for p in paired {
            if p.iter().any(absurd_coordinate) || p[2] < 0.0 {
                return err(
                    "jaw, hyoid and fixed points need finite coordinates with z >= 0 (left side)"
                        .into(),
                );
            }
        }
        if !(self.jaw.mass_g > 0.0 && self.jaw.mass_g.is_finite())
            || !(self.hyoid.mass_g > 0.0 && self.hyoid.mass_g.is_finite())
        {
            return err("jaw and hyoid masses must be positive".into());
        }
        let mut names = std::collections::BTreeSet::new();
        for m in &self.muscles {
            if !names.insert(m.name.as_str()) {
                return err(format!("muscle '{}' is listed twice", m.name));
            }
            if !["tongue", "jaw_opener", "jaw_closer", "passive", "lips"]
                .contains(&m.group.as_str())
            {
                return err(format!("muscle '{}': unknown group '{}'", m.name, m.group));
            }
            if m.group == "lips" {
                // Lip muscles drive the kinematic lip tube (model::lips), not the network.
                if !m.fibres.is_empty() {
                    return err(format!("lip muscle '{}' takes no fibres", m.name));
                }
                continue;
            }
            if m.fibres.is_empty() {
                return err(format!("muscle '{}' has no fibres", m.name));
            }
            for f in &m.fibres {
                if !(f.weight > 0.0 && f.weight.is_finite()) {
                    return err(format!(
                        "muscle '{}': fibre weight must be positive",
                        m.name
                    ));
                }
                if !["mid", "para", "all", "cross"].contains(&f.planes.as_str()) {
                    return err(format!(
                        "muscle '{}': unknown planes '{}'",
                        m.name, f.planes
                    ));
                }
            }
        }
        for [a, b] in &self.antagonists {
            for n in [a, b] {
                if !names.contains(n.as_str()) {
                    return err(format!("antagonist pair names unknown muscle '{n}'"));
                }
            }
            if a == b {
                return err(format!(
                    "antagonist pair ['{a}', '{b}'] names one muscle twice (a pair is two \
                     muscles that are not strongly co-activated)"
                ));
            }
        }
        for (name, [ray, ring]) in &t.named_points {
            if *ray >= super::mesh::RAYS || *ring >= super::mesh::RINGS {
                return err(format!("named point '{name}' is outside the mesh"));
            }
        }
        // The control points, the codebook's T1-T4 and the evaluation read these; a speaker
        // without one would build codebooks whose every entry is invalid.
        for name in REQUIRED_TONGUE_POINTS {
            if !t.named_points.contains_key(name) {
                return err(format!(
                    "tongue.named_points lacks '{name}' (needed: {})",
                    REQUIRED_TONGUE_POINTS.join(", ")
                ));
            }
        }
        for (name, p) in [
            ("jaw.molar", &self.jaw.molar[..]),
            ("walls.glottis", &self.walls.glottis[..]),
        ] {
            if p.iter().any(absurd_coordinate) {
                return err(format!(
                    "{name} has a non-finite or absurd coordinate (> {MAX_COORDINATE_CM} cm)"
                ));
            }
        }
        for (phone, target) in &self.phones {
            if *target == crate::control::PhoneTarget::default() {
                return err(format!(
                    "phones.{} has no target (give at least one of tongue_tip, \
                     tongue_dorsum, jaw, lip_rounding)",
                    crate::error::quoted_input(phone)
                ));
            }
            // The same bounds as the coordinates of a target sequence (30 cm = 300 mm).
            for (what, p) in [
                ("tongue_tip", target.tongue_tip),
                ("tongue_dorsum", target.tongue_dorsum),
                ("jaw", target.jaw),
            ] {
                if let Some(p) = p {
                    if p.iter().any(|v| !v.is_finite() || v.abs() >= 30.0) {
                        return err(format!(
                            "phones.{phone}.{what}: coordinates must be finite cm within 30 cm \
                             of the incisor"
                        ));
                    }
                }
            }
            if let Some(r) = target.lip_rounding {
                if !(r.is_finite() && (0.0..=1.0).contains(&r)) {
                    return err(format!(
                        "phones.{phone}.lip_rounding {} must be in [0, 1]",
                        crate::error::compact_number(r)
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Tongue surface points every speaker must name (`tongue.named_points`).
pub const REQUIRED_TONGUE_POINTS: [&str; 4] =
    ["tongue_tip", "tongue_blade", "tongue_dorsum", "tongue_back"];

/// FNV-1a 64-bit hash (stable across platforms and releases).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        hash ^= u64::from(*b);
        hash = hash.wrapping_mul(0x0100_0000_01b3);
    }
    hash
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_speaker_parses_and_validates() {
        let s = Speaker::from_json(DEFAULT_SPEAKER_JSON).unwrap();
        assert_eq!(s.tongue.ray_angles_deg.len(), 11);
        assert_eq!(s.fingerprint(), Speaker::default_male().fingerprint());
    }

    #[test]
    fn malformed_speakers_are_refused_with_a_reason() {
        assert!(matches!(
            Speaker::from_json("{"),
            Err(ModelError::Speaker(_))
        ));
        let mut v: serde_json::Value = serde_json::from_str(DEFAULT_SPEAKER_JSON).unwrap();
        v["tongue"]["ray_angles_deg"] = serde_json::json!([1.0, 2.0]);
        let e = Speaker::from_json(&v.to_string()).unwrap_err().to_string();
        assert!(e.contains("11 rays"), "{e}");
        let mut v: serde_json::Value = serde_json::from_str(DEFAULT_SPEAKER_JSON).unwrap();
        v["muscles"][0]["fibres"][0]["weight"] = serde_json::json!(-1.0);
        assert!(Speaker::from_json(&v.to_string())
            .unwrap_err()
            .to_string()
            .contains("weight"));
    }

    #[test]
    fn absurd_phones_anatomy_and_missing_points_are_refused() {
        let cases: [(&[&str], serde_json::Value, &str); 5] = [
            (
                &["phones", "u", "lip_rounding"],
                serde_json::json!(1e300),
                "lip_rounding",
            ),
            (
                &["phones", "a", "tongue_tip"],
                serde_json::json!([1e308, 0.0]),
                "phones.a",
            ),
            (
                &["jaw", "molar"],
                serde_json::json!([1e308, 1e308]),
                "jaw.molar",
            ),
            (
                &["walls", "glottis"],
                serde_json::json!([0.0, -1e9]),
                "walls.glottis",
            ),
            (
                &["tongue", "named_points"],
                serde_json::json!({"tongue_blade": [3, 6]}),
                "tongue_tip",
            ),
        ];
        for (path, value, needle) in cases {
            let mut v: serde_json::Value = serde_json::from_str(DEFAULT_SPEAKER_JSON).unwrap();
            let mut at = &mut v;
            for key in &path[..path.len() - 1] {
                at = &mut at[*key];
            }
            at[path[path.len() - 1]] = value;
            let e = Speaker::from_json(&v.to_string()).unwrap_err().to_string();
            assert!(e.contains(needle), "{path:?}: {e}");
        }
    }
}
