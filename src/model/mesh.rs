//! The mechanical network built from a [`Speaker`]: tongue mesh (3 planes x 11 rays x 7
//! rings = 231 nodes, 2 x 10 x 6 = 120 hexahedral meshes), jaw (4 mass points per side) and
//! hyoid (2 points per segment per side), links, muscle fibres and contact walls.
//!
//! Node numbering: tongue node (plane, ray, ring) is `plane * 77 + ray * 7 + ring`, plane 0
//! right (z = -offset), 1 midsagittal, 2 left; ray 0 at the tip, ring 0 at the fan origin,
//! ring 6 on the surface. Then the jaw (right then left side: incisor, symphysis, gonion,
//! condyle) and the hyoid (right then left: body_front, body_back, horn_front, horn_tip).

use std::collections::BTreeMap;

use nalgebra::{Vector2, Vector3};

use super::params;
use super::speaker::{AnchorSpec, FibreSpec, Speaker};
use super::volume;
use super::ModelError;

/// A 3D vector in the model frame (x anterior, y up, z to the speaker's left; cm for
/// positions).
pub type V3 = Vector3<f64>;
/// A 2D vector in a sagittal plane (x anterior, y up; cm for positions).
pub type V2 = Vector2<f64>;

/// Tongue node planes: 0 right, 1 midsagittal, 2 left.
pub const PLANES: usize = 3;
/// Rays of the tongue fan in each plane, 0 at the tip to 10 at the root.
pub const RAYS: usize = 11;
/// Nodes along each ray, ring 0 at the fan origin to ring 6 on the surface.
pub const RINGS: usize = 7;
/// Number of tongue nodes (231); they come first in the node numbering.
pub const TONGUE_NODES: usize = PLANES * RAYS * RINGS;
/// Number of hexahedral tongue meshes (120).
pub const MESHES: usize = (PLANES - 1) * (RAYS - 1) * (RINGS - 1);
/// Names of one side's jaw mass points in node order (`k` of [`jaw_node`]); the keys of
/// the speaker's `jaw.points`.
pub const JAW_POINTS: [&str; 4] = ["incisor", "symphysis", "gonion", "condyle"];
/// Names of one side's hyoid mass points in node order (`k` of [`hyoid_node`]); the keys
/// of the speaker's `hyoid.points`.
pub const HYOID_POINTS: [&str; 4] = ["body_front", "body_back", "horn_front", "horn_tip"];
/// Index of the first jaw node (right incisor): the 8 jaw nodes follow the tongue's.
pub const JAW_BASE: usize = TONGUE_NODES;
/// Index of the first hyoid node (right body_front): the 8 hyoid nodes follow the jaw's.
pub const HYOID_BASE: usize = TONGUE_NODES + 8;
/// Number of nodes of the network: tongue, jaw and hyoid (247).
pub const NODES: usize = TONGUE_NODES + 16;

/// Index of tongue node (plane, ray, ring).
pub const fn tongue_node(plane: usize, ray: usize, ring: usize) -> usize {
    plane * RAYS * RINGS + ray * RINGS + ring
}
/// Jaw point `k` (index in [`JAW_POINTS`]) on side 0 (right) or 1 (left).
pub const fn jaw_node(side: usize, k: usize) -> usize {
    JAW_BASE + side * 4 + k
}
/// Hyoid point `k` (index in [`HYOID_POINTS`]) on side 0 (right) or 1 (left).
pub const fn hyoid_node(side: usize, k: usize) -> usize {
    HYOID_BASE + side * 4 + k
}

/// What kind of body a link belongs to (rigid links are stiff; used for reporting).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkKind {
    /// A node pair of a tongue mesh (Table 1's values).
    Tissue,
    /// A bony beam (jaw, hyoid, tongue inner ring to the symphysis):
    /// [`params::RIGID_FACTOR`] tissue links.
    Rigid,
    /// One of the speaker's tissue links (e.g. hyoid to tongue root):
    /// [`params::CONNECTIVE_FACTOR`] tissue links.
    Connective,
}

/// A Voigt element (spring parallel to a dashpot) between two nodes.
#[derive(Debug, Clone)]
pub struct Link {
    /// First end (node index).
    pub a: usize,
    /// Second end (node index).
    pub b: usize,
    /// Distance of the ends in the rest shape (cm).
    pub rest_length: f64,
    /// Spring constant (dyne/cm).
    pub stiffness: f64,
    /// Dashpot constant (dyne s/cm).
    pub viscosity: f64,
    /// The body it belongs to.
    pub kind: LinkKind,
}

/// A point of a muscle path: a weighted sum of node positions plus a fixed offset. A tongue
/// node is one weight 1; a point on the jaw is an affine (barycentric) combination of jaw
/// nodes; a skull point has no nodes.
#[derive(Debug, Clone)]
pub struct Anchor {
    /// (node index, weight) pairs; empty for a fixed skull point.
    pub nodes: Vec<(usize, f64)>,
    /// Constant part of the position (cm): the point itself for a skull point, zero otherwise.
    pub offset: V3,
}

impl Anchor {
    /// Position at configuration `x` (cm).
    pub fn position(&self, x: &[V3]) -> V3 {
        let mut p = self.offset;
        for &(n, w) in &self.nodes {
            p += x[n] * w;
        }
        p
    }
}

/// One muscle unit along a chain of anchors (Fig. 6 three-branch model).
#[derive(Debug, Clone)]
pub struct Fibre {
    /// Index of its muscle in [`Body::muscles`] (MAP order); `usize::MAX` for a strap spring.
    pub muscle: usize,
    /// Number of paper-sized force units: scales the passive spring k1 and the active force
    /// (not the Maxwell branch, see [`params::maxwell_scale`]); for a strap spring, its stiffness
    /// in tissue links.
    pub weight: f64,
    /// The path's points, in order; its length is the sum of the smoothed segment lengths.
    pub anchors: Vec<Anchor>,
    /// Length L0 in the rest shape (cm, smoothed as in [`Fibre::length`]).
    pub rest_length: f64,
}

impl Fibre {
    /// Length of the anchor chain at positions `x` (cm), each segment smoothed by
    /// [`params::fibre_segment_length`].
    pub fn length(&self, x: &[V3]) -> f64 {
        chain_length(self.anchors.iter().map(|a| a.position(x)))
    }
}

/// Sum of the smoothed segment lengths of a chain of points (cm).
pub fn chain_length(points: impl IntoIterator<Item = V3>) -> f64 {
    let mut it = points.into_iter();
    let Some(mut prev) = it.next() else {
        return 0.0;
    };
    let mut total = 0.0;
    for p in it {
        total += params::fibre_segment_length(&(p - prev)).0;
        prev = p;
    }
    total
}

/// Muscle metadata.
#[derive(Debug, Clone)]
pub struct Muscle {
    /// Name, the key of its MAP entry (e.g. "GGp").
    pub name: String,
    /// Functional group, as in [`crate::model::speaker::MuscleSpec::group`].
    pub group: String,
}

/// A contact wall for one tongue plane: a 2D polyline in that plane; the tract is on the
/// left of the direction of travel.
#[derive(Debug, Clone)]
pub struct Wall {
    /// Vertices (x, y cm), from the upper incisor tip back and down towards the glottis.
    pub points: Vec<V2>,
}

/// The built network. Immutable during simulation.
#[derive(Debug, Clone)]
pub struct Body {
    /// Rest position of every node (cm), numbered as in the module docs.
    pub rest: Vec<V3>,
    /// Lumped mass of every node (g): an eighth of each adjoining mesh for a tongue node, an
    /// eighth of the bone for a jaw or hyoid point.
    pub mass: Vec<f64>,
    /// All Voigt links: tissue, bony and connective.
    pub links: Vec<Link>,
    /// The tongue meshes as 8 nodes: (plane, ray, ring), (ray + 1), (ray + 1, ring + 1),
    /// (ring + 1), then the same four in plane + 1.
    pub hexes: Vec<[usize; 8]>,
    /// Rest volume of each mesh (cm³, positive).
    pub rest_volumes: Vec<f64>,
    /// +1 or -1 so that `orientation * hex_volume` is positive at rest.
    pub hex_orientation: Vec<f64>,
    /// The muscles in MAP order.
    pub muscles: Vec<Muscle>,
    /// Muscle units of all muscles, then the strap springs (see [`Fibre::muscle`]).
    pub fibres: Vec<Fibre>,
    /// Condyle nodes (right, left) and Eq. 10 coefficients.
    pub condyles: [usize; 2],
    /// Eq. 10 cubic coefficient (1/cm²): the path is y = y0 + cubic dx³ + quadratic dx²,
    /// dx = x - x0 from the rest condyle (x0, y0).
    pub condyle_cubic: f64,
    /// Eq. 10 quadratic coefficient (1/cm).
    pub condyle_quadratic: f64,
    /// Contact walls for tongue planes 0, 1, 2.
    pub walls: [Wall; 3],
    /// Mirror image of each node (itself for midsagittal nodes).
    pub mirror: Vec<usize>,
    /// Named midsagittal points.
    pub named_nodes: BTreeMap<String, usize>,
    /// The lower molar point (MNM) as a jaw anchor (left side).
    pub molar: Anchor,
    /// [`Speaker::fingerprint`] of the speaker it was built from (ties caches to the anatomy).
    pub speaker_fingerprint: u64,
    /// Agonist-antagonist muscle pairs (indices), never driven together by the controller.
    pub antagonists: Vec<[usize; 2]>,
    /// A stop of the lower incisors under the upper teeth (`None`: none, as in the paper's
    /// model; see [`ToothStop`]).
    pub tooth_stop: Option<ToothStop>,
}

/// A one-sided penalty that keeps the lower incisor nodes (`jaw_node(side, 0)`) below the
/// occlusion limit of the upper teeth: the paper's model has no tooth contact, and its jaw
/// closers and tongue muscles close it through the teeth. [`ToothStop::limit`] is the limit
/// the tract itself uses (`TractGrid::occlusion_limit_y_cm` calls it): `high_y` (overbite)
/// while the lower tip is at least `edge_zone_cm + ramp_cm` behind the upper tip, `low_y`
/// (edge to edge) within `edge_zone_cm` of it, linear in between. Energy `stiffness` g² / 2
/// per node for g = y - limit(x) > 0 (stiffness 0: the limit alone, no force).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToothStop {
    /// x of the upper incisor tip (cm).
    pub upper_tip_x: f64,
    /// Highest lower-incisor y well behind the upper tip (cm).
    pub high_y: f64,
    /// Highest lower-incisor y near or in front of it (cm).
    pub low_y: f64,
    /// Distance behind the upper tip within which the limit is `low_y` (cm).
    pub edge_zone_cm: f64,
    /// Length of the ramp from `low_y` up to `high_y` behind the edge zone (cm, > 0).
    pub ramp_cm: f64,
    /// Penalty stiffness per incisor node (dyne/cm).
    pub stiffness: f64,
}

impl ToothStop {
    /// The limit at `x` and its slope d(limit)/dx (0 on the flat parts, also at the kinks).
    pub fn limit(&self, x: f64) -> (f64, f64) {
        let behind = self.upper_tip_x - x; // how far the lower tip is behind the upper tip
        if behind >= self.edge_zone_cm + self.ramp_cm {
            (self.high_y, 0.0)
        } else if behind <= self.edge_zone_cm {
            (self.low_y, 0.0)
        } else {
            let rise = self.high_y - self.low_y;
            (
                self.low_y + rise * (behind - self.edge_zone_cm) / self.ramp_cm,
                -rise / self.ramp_cm,
            )
        }
    }
}

/// Intersection of the ray origin + t dir (t > t_min) with a polyline: the smallest t.
fn ray_polyline(origin: V2, dir: V2, line: &[[f64; 2]], t_min: f64) -> Option<f64> {
    let mut best: Option<f64> = None;
    for w in line.windows(2) {
        let p = V2::new(w[0][0], w[0][1]);
        let q = V2::new(w[1][0], w[1][1]);
        let e = q - p;
        let denom = dir.x * (-e.y) - dir.y * (-e.x);
        if denom.abs() < 1e-14 {
            continue;
        }
        let r = p - origin;
        // origin + t dir = p + s e  =>  t dir - s e = r
        let t = (r.x * (-e.y) - r.y * (-e.x)) / denom;
        let s = (dir.x * r.y - dir.y * r.x) / denom;
        if t > t_min && (-1e-12..=1.0 + 1e-12).contains(&s) && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    }
    best
}

/// Barycentric weights of 2D point p in triangle (a, b, c); may be negative outside.
fn barycentric(p: V2, a: V2, b: V2, c: V2) -> [f64; 3] {
    let m = nalgebra::Matrix2::new(b.x - a.x, c.x - a.x, b.y - a.y, c.y - a.y);
    let inv = m.try_inverse().unwrap_or_else(nalgebra::Matrix2::zeros);
    let l = inv * (p - a);
    [1.0 - l.x - l.y, l.x, l.y]
}

impl Body {
    /// Build the network of a speaker.
    pub fn build(speaker: &Speaker) -> Result<Body, ModelError> {
        // `Speaker`'s fields are public: one edited in code has not been through `from_json`.
        speaker.validate()?;
        let bad = |m: String| ModelError::Speaker(m);
        let t = &speaker.tongue;
        let origin = V2::new(t.fan_origin[0], t.fan_origin[1]);
        let mut rest = vec![V3::zeros(); NODES];
        for plane in 0..PLANES {
            let (outline, z) = match plane {
                0 => (&t.surface_para, -t.para_offset),
                1 => (&t.surface_mid, 0.0),
                _ => (&t.surface_para, t.para_offset),
            };
            for ray in 0..RAYS {
                let ang = t.ray_angles_deg[ray].to_radians();
                let dir = V2::new(ang.cos(), ang.sin());
                let r_surf = ray_polyline(origin, dir, outline, t.inner_radius).ok_or_else(|| {
                    bad(format!("tongue ray {ray} ({} deg) does not meet the {} outline beyond the inner radius", t.ray_angles_deg[ray], if plane == 1 { "midsagittal" } else { "parasagittal" }))
                })?;
                if r_surf < t.inner_radius + 0.5 {
                    return Err(bad(format!(
                        "tongue ray {ray} is shorter than 0.5 cm beyond the inner ring"
                    )));
                }
                for ring in 0..RINGS {
                    let r = t.inner_radius + (r_surf - t.inner_radius) * t.ring_fractions[ring];
                    let p = origin + dir * r;
                    rest[tongue_node(plane, ray, ring)] = V3::new(p.x, p.y, z);
                }
            }
        }
        for side in 0..2 {
            let s = if side == 0 { -1.0 } else { 1.0 };
            for (k, name) in JAW_POINTS.iter().enumerate() {
                let p = speaker.jaw.points[*name];
                rest[jaw_node(side, k)] = V3::new(p[0], p[1], s * p[2]);
            }
            for (k, name) in HYOID_POINTS.iter().enumerate() {
                let p = speaker.hyoid.points[*name];
                rest[hyoid_node(side, k)] = V3::new(p[0], p[1], s * p[2]);
            }
        }
        let mirror: Vec<usize> = (0..NODES)
            .map(|n| {
                if n < TONGUE_NODES {
                    let plane = n / (RAYS * RINGS);
                    n + (2 - plane) * RAYS * RINGS - plane * RAYS * RINGS
                } else if n < HYOID_BASE {
                    let k = (n - JAW_BASE) % 4;
                    let side = (n - JAW_BASE) / 4;
                    jaw_node(1 - side, k)
                } else {
                    let k = (n - HYOID_BASE) % 4;
                    let side = (n - HYOID_BASE) / 4;
                    hyoid_node(1 - side, k)
                }
            })
            .collect();

        // Hexahedral meshes, lumped masses and tissue links.
        let mut hexes = Vec::with_capacity(MESHES);
        let mut mass = vec![0.0; NODES];
        let mut pair_share: BTreeMap<(usize, usize), f64> = BTreeMap::new();
        for plane in 0..PLANES - 1 {
            for ray in 0..RAYS - 1 {
                for ring in 0..RINGS - 1 {
                    let h = [
                        tongue_node(plane, ray, ring),
                        tongue_node(plane, ray + 1, ring),
                        tongue_node(plane, ray + 1, ring + 1),
                        tongue_node(plane, ray, ring + 1),
                        tongue_node(plane + 1, ray, ring),
                        tongue_node(plane + 1, ray + 1, ring),
                        tongue_node(plane + 1, ray + 1, ring + 1),
                        tongue_node(plane + 1, ray, ring + 1),
                    ];
                    hexes.push(h);
                    for i in 0..8 {
                        for j in i + 1..8 {
                            let key = (h[i].min(h[j]), h[i].max(h[j]));
                            // Every node pair of a mesh is one Voigt link with Table 1's values, once, however
                            // many meshes share it ("the parameter values for a viscoelastic spring").
                            pair_share.insert(key, 1.0);
                        }
                    }
                }
            }
        }
        let mut rest_volumes = Vec::with_capacity(MESHES);
        let mut hex_orientation = Vec::with_capacity(MESHES);
        for h in &hexes {
            let x = h.map(|n| rest[n]);
            let v = volume::hex_volume(&x);
            if v.abs() < 1e-4 {
                return Err(bad(
                    "a tongue mesh has (almost) zero volume: check the outlines and ray angles"
                        .into(),
                ));
            }
            let sign = v.signum();
            rest_volumes.push(v.abs());
            hex_orientation.push(sign);
            for &n in h {
                mass[n] += params::TISSUE_DENSITY * v.abs() / 8.0;
            }
        }
        for side in 0..2 {
            for k in 0..4 {
                mass[jaw_node(side, k)] = speaker.jaw.mass_g / 8.0;
                mass[hyoid_node(side, k)] = speaker.hyoid.mass_g / 8.0;
            }
        }
        let mut links = Vec::new();
        let push_link = |links: &mut Vec<Link>, a: usize, b: usize, factor: f64, kind: LinkKind| {
            let len = (rest[a] - rest[b]).norm();
            links.push(Link {
                a,
                b,
                rest_length: len,
                stiffness: params::LINK_STIFFNESS * factor,
                viscosity: params::LINK_VISCOSITY * factor,
                kind,
            });
        };
        for (&(a, b), &share) in &pair_share {
            push_link(&mut links, a, b, share, LinkKind::Tissue);
        }
        // Jaw: per side a quadrilateral incisor-symphysis-gonion-condyle with the shearing
        // beam incisor-gonion (two triangles); the two sides are one bone, tied by
        // transverse and diagonal beams.
        for side in 0..2 {
            for (i, j) in [(0, 1), (1, 2), (2, 3), (3, 0), (0, 2)] {
                push_link(
                    &mut links,
                    jaw_node(side, i),
                    jaw_node(side, j),
                    params::RIGID_FACTOR,
                    LinkKind::Rigid,
                );
            }
        }
        for (i, j) in [
            (0, 0),
            (1, 1),
            (2, 2),
            (3, 3),
            (0, 1),
            (1, 0),
            (0, 2),
            (2, 0),
        ] {
            push_link(
                &mut links,
                jaw_node(0, i),
                jaw_node(1, j),
                params::RIGID_FACTOR,
                LinkKind::Rigid,
            );
        }
        // Hyoid: a rigid bone (body and both greater horns): every pair of its points.
        for a in 0..8 {
            for b in a + 1..8 {
                push_link(
                    &mut links,
                    HYOID_BASE + a,
                    HYOID_BASE + b,
                    params::RIGID_FACTOR,
                    LinkKind::Rigid,
                );
            }
        }
        // The tongue's inner ring is joined to the mandibular symphysis.
        for plane in 0..PLANES {
            for ray in 0..RAYS {
                let n = tongue_node(plane, ray, 0);
                for side in 0..2 {
                    for k in [0, 1] {
                        push_link(
                            &mut links,
                            n,
                            jaw_node(side, k),
                            params::RIGID_FACTOR,
                            LinkKind::Rigid,
                        );
                    }
                }
            }
        }

        // Anchors.
        let jaw_tri = |side: usize, p: V2| -> Vec<(usize, f64)> {
            let q = |k: usize| V2::new(rest[jaw_node(side, k)].x, rest[jaw_node(side, k)].y);
            let tris = [[0, 1, 2], [0, 2, 3]];
            let mut best: Option<(f64, [usize; 3], [f64; 3])> = None;
            for tri in tris {
                let w = barycentric(p, q(tri[0]), q(tri[1]), q(tri[2]));
                let score = w.iter().cloned().fold(f64::INFINITY, f64::min);
                if best.is_none_or(|b| score > b.0) {
                    best = Some((score, tri, w));
                }
            }
            let (_, tri, w) = best.unwrap_or((0.0, [0, 1, 2], [1.0, 0.0, 0.0]));
            (0..3).map(|i| (jaw_node(side, tri[i]), w[i])).collect()
        };
        let resolve = |spec: &AnchorSpec, plane: usize| -> Result<Anchor, ModelError> {
            // plane: 0 right, 1 mid, 2 left.
            let sides: Vec<usize> = match plane {
                0 => vec![0],
                2 => vec![1],
                _ => vec![0, 1],
            };
            let share = 1.0 / sides.len() as f64;
            Ok(match spec {
                AnchorSpec::Node([ray, ring]) => {
                    if *ray >= RAYS || *ring >= RINGS {
                        return Err(bad(format!(
                            "muscle or link node [{ray}, {ring}] is outside the mesh"
                        )));
                    }
                    Anchor {
                        nodes: vec![(tongue_node(plane, *ray, *ring), 1.0)],
                        offset: V3::zeros(),
                    }
                }
                AnchorSpec::Jaw(name) => {
                    let k = JAW_POINTS
                        .iter()
                        .position(|n| n == name)
                        .ok_or_else(|| bad(format!("unknown jaw point '{name}'")))?;
                    Anchor {
                        nodes: sides.iter().map(|&s| (jaw_node(s, k), share)).collect(),
                        offset: V3::zeros(),
                    }
                }
                AnchorSpec::Hyoid(name) => {
                    let k = HYOID_POINTS
                        .iter()
                        .position(|n| n == name)
                        .ok_or_else(|| bad(format!("unknown hyoid point '{name}'")))?;
                    Anchor {
                        nodes: sides.iter().map(|&s| (hyoid_node(s, k), share)).collect(),
                        offset: V3::zeros(),
                    }
                }
                AnchorSpec::JawAt([x, y]) => {
                    let mut nodes = Vec::new();
                    for &s in &sides {
                        for (n, w) in jaw_tri(s, V2::new(*x, *y)) {
                            nodes.push((n, w * share));
                        }
                    }
                    Anchor {
                        nodes,
                        offset: V3::zeros(),
                    }
                }
                AnchorSpec::Fixed(name) => {
                    let p = speaker
                        .fixed_points
                        .get(name)
                        .ok_or_else(|| bad(format!("unknown fixed point '{name}'")))?;
                    let z = match plane {
                        0 => -p[2],
                        2 => p[2],
                        _ => 0.0,
                    };
                    Anchor {
                        nodes: Vec::new(),
                        offset: V3::new(p[0], p[1], z),
                    }
                }
            })
        };
        let planes_of = |planes: &str| -> Vec<usize> {
            match planes {
                "mid" => vec![1],
                "para" => vec![0, 2],
                _ => vec![1, 0, 2],
            }
        };
        // Connective tissue and strap springs: links between anchors that are single nodes.
        let single = |a: &Anchor| -> Option<usize> {
            if a.nodes.len() == 1 && a.offset == V3::zeros() {
                Some(a.nodes[0].0)
            } else {
                None
            }
        };
        for spec in &speaker.tissue_links {
            for plane in planes_of(&spec.planes) {
                for [p, q] in &spec.pairs {
                    // Midsagittal pairs with paired structures attach to each side.
                    let sides = if plane == 1 { vec![0, 2] } else { vec![plane] };
                    for s in sides {
                        let pa = resolve(
                            p,
                            if matches!(p, AnchorSpec::Node(_)) {
                                plane
                            } else {
                                s
                            },
                        )?;
                        let qa = resolve(
                            q,
                            if matches!(q, AnchorSpec::Node(_)) {
                                plane
                            } else {
                                s
                            },
                        )?;
                        match (single(&pa), single(&qa)) {
                            (Some(a), Some(b)) if a != b => push_link(
                                &mut links,
                                a,
                                b,
                                params::CONNECTIVE_FACTOR,
                                LinkKind::Connective,
                            ),
                            _ => return Err(bad(
                                "tissue links must join two mass points (node, jaw or hyoid point)"
                                    .into(),
                            )),
                        }
                    }
                }
            }
        }
        let mut fixed_springs = Vec::new();
        for spring in &speaker.strap_springs {
            for plane in [0, 2] {
                let a = resolve(&spring.from, plane)?;
                let b = resolve(&spring.to, plane)?;
                fixed_springs.push((a, b));
            }
        }

        // Muscles.
        let mut muscles = Vec::new();
        let mut fibres = Vec::new();
        for (mi, m) in speaker.muscles.iter().enumerate() {
            muscles.push(Muscle {
                name: m.name.clone(),
                group: m.group.clone(),
            });
            for f in &m.fibres {
                for chain in expand_fibre(f, &m.name)? {
                    let anchors = chain
                        .iter()
                        .map(|(spec, plane)| resolve(spec, *plane))
                        .collect::<Result<Vec<_>, _>>()?;
                    let rest_length = chain_length(anchors.iter().map(|a| a.position(&rest)));
                    // The plain length: each smoothed segment counts at least 0.2 mm.
                    let plain: f64 = anchors
                        .windows(2)
                        .map(|w| (w[1].position(&rest) - w[0].position(&rest)).norm())
                        .sum();
                    if plain < 0.05 {
                        return Err(bad(format!(
                            "muscle '{}' has a fibre shorter than 0.5 mm",
                            m.name
                        )));
                    }
                    fibres.push(Fibre {
                        muscle: mi,
                        weight: f.weight,
                        anchors,
                        rest_length,
                    });
                }
            }
        }
        // Strap springs are modelled as passive units of a hidden muscle-free kind: a link
        // to a fixed point. Represent each as a fibre of no muscle (usize::MAX) with k0 weight.
        for (a, b) in fixed_springs {
            let rest_length = chain_length([a.position(&rest), b.position(&rest)]);
            fibres.push(Fibre {
                muscle: usize::MAX,
                weight: params::CONNECTIVE_FACTOR,
                anchors: vec![a, b],
                rest_length,
            });
        }

        let wall = |pts: &[[f64; 2]]| Wall {
            points: pts.iter().map(|p| V2::new(p[0], p[1])).collect(),
        };
        let para_wall = {
            let w = &speaker.walls;
            if w.z07.len() != w.z14.len() {
                return Err(bad(
                    "walls.z07 and walls.z14 need the same number of points".into(),
                ));
            }
            // Linear interpolation between the 0.7 and 1.4 cm contours at the parasagittal offset.
            let f = ((t.para_offset - 0.7) / 0.7).clamp(0.0, 1.0);
            let pts: Vec<[f64; 2]> = w
                .z07
                .iter()
                .zip(&w.z14)
                .map(|(a, b)| [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])])
                .collect();
            wall(&pts)
        };
        let walls = [para_wall.clone(), wall(&speaker.walls.mid), para_wall];
        let mut named_nodes = BTreeMap::new();
        for (name, [ray, ring]) in &t.named_points {
            named_nodes.insert(name.clone(), tongue_node(1, *ray, *ring));
        }
        let molar = Anchor {
            nodes: jaw_tri(1, V2::new(speaker.jaw.molar[0], speaker.jaw.molar[1])),
            offset: V3::zeros(),
        };
        Ok(Body {
            rest,
            mass,
            links,
            hexes,
            rest_volumes,
            hex_orientation,
            muscles,
            fibres,
            condyles: [jaw_node(0, 3), jaw_node(1, 3)],
            condyle_cubic: speaker.jaw.condyle_path.cubic,
            tooth_stop: None,
            condyle_quadratic: speaker.jaw.condyle_path.quadratic,
            walls,
            mirror,
            named_nodes,
            molar,
            speaker_fingerprint: speaker.fingerprint(),
            antagonists: speaker
                .antagonists
                .iter()
                .filter_map(|[a, b]| {
                    let ia = speaker.muscles.iter().position(|m| &m.name == a)?;
                    let ib = speaker.muscles.iter().position(|m| &m.name == b)?;
                    Some([ia, ib])
                })
                .collect(),
        })
    }

    /// Index of a muscle by name.
    pub fn muscle_index(&self, name: &str) -> Option<usize> {
        self.muscles.iter().position(|m| m.name == name)
    }

    /// Names of all muscles, in MAP order.
    pub fn muscle_names(&self) -> Vec<String> {
        self.muscles.iter().map(|m| m.name.clone()).collect()
    }

    /// Total tongue mass (g).
    pub fn tongue_mass(&self) -> f64 {
        self.mass[..TONGUE_NODES].iter().sum()
    }

    /// Signed volume of mesh `j` in configuration `x`, positive at rest.
    pub fn mesh_volume(&self, j: usize, x: &[V3]) -> f64 {
        let h = &self.hexes[j];
        self.hex_orientation[j] * volume::hex_volume(&h.map(|n| x[n]))
    }

    /// Second derivative of the condyle path (Eq. 10) at `x`.
    pub fn condyle_path_curvature(&self, side: usize, x: f64) -> f64 {
        let dx = x - self.rest[self.condyles[side]].x;
        6.0 * self.condyle_cubic * dx + 2.0 * self.condyle_quadratic
    }

    /// The lower incisor nodes (right, left): their mean is the lower incisor tip.
    pub fn incisor_nodes(&self) -> [usize; 2] {
        [jaw_node(0, 0), jaw_node(1, 0)]
    }

    /// Condyle path height y (Eq. 10, cm) at horizontal position `x` (cm) for condyle `side`
    /// (0 right, 1 left), and its slope dy/dx.
    pub fn condyle_path_y(&self, side: usize, x: f64) -> (f64, f64) {
        let r = self.rest[self.condyles[side]];
        let dx = x - r.x;
        let y = r.y + self.condyle_cubic * dx * dx * dx + self.condyle_quadratic * dx * dx;
        let dy = 3.0 * self.condyle_cubic * dx * dx + 2.0 * self.condyle_quadratic * dx;
        (y, dy)
    }
}

/// Expand one fibre spec into chains of (anchor spec, plane).
fn expand_fibre(f: &FibreSpec, muscle: &str) -> Result<Vec<Vec<(AnchorSpec, usize)>>, ModelError> {
    let bad = |m: String| ModelError::Speaker(format!("muscle '{muscle}': {m}"));
    let planes: Vec<usize> = match f.planes.as_str() {
        "mid" => vec![1],
        "para" => vec![0, 2],
        "all" => vec![1, 0, 2],
        _ => vec![],
    };
    // Indices are checked before any range is expanded: `rings: [0, 2^40]` would otherwise
    // allocate terabytes before the node check below.
    if let Some(ray) = f.rays.iter().find(|&&r| r >= RAYS) {
        return Err(bad(format!(
            "ray {ray} is outside the mesh (0-{})",
            RAYS - 1
        )));
    }
    if let Some(ring) = f.rings.iter().find(|&&r| r >= RINGS) {
        return Err(bad(format!(
            "ring {ring} is outside the mesh (0-{})",
            RINGS - 1
        )));
    }
    let mut chains: Vec<Vec<(AnchorSpec, usize)>> = Vec::new();
    match f.path.as_deref() {
        None => {
            if f.points.len() < 2 {
                return Err(bad("a fibre needs at least 2 points".into()));
            }
            if f.planes == "cross" {
                return Err(bad("planes 'cross' needs path 'across'".into()));
            }
            for &p in &planes {
                chains.push(f.points.iter().map(|a| (a.clone(), p)).collect());
            }
        }
        Some("ray") => {
            for &ray in &f.rays {
                for &p in &planes {
                    chains.push(
                        (0..RINGS)
                            .map(|ring| (AnchorSpec::Node([ray, ring]), p))
                            .collect(),
                    );
                }
            }
        }
        Some("ray_segment") => {
            if f.rings.len() != 2 {
                return Err(bad("path 'ray_segment' needs rings [from, to]".into()));
            }
            let (a, b) = (f.rings[0], f.rings[1]);
            let rings: Vec<usize> = if a <= b {
                (a..=b).collect()
            } else {
                (b..=a).rev().collect()
            };
            for &ray in &f.rays {
                for &p in &planes {
                    chains.push(
                        rings
                            .iter()
                            .map(|&ring| (AnchorSpec::Node([ray, ring]), p))
                            .collect(),
                    );
                }
            }
        }
        Some("across") => {
            for &ray in &f.rays {
                for &ring in &f.rings {
                    chains.push(
                        (0..PLANES)
                            .map(|p| (AnchorSpec::Node([ray, ring]), p))
                            .collect(),
                    );
                }
            }
        }
        Some(other) => return Err(bad(format!("unknown path '{other}'"))),
    }
    if chains.is_empty() {
        return Err(bad("the fibre spec produces no fibre".into()));
    }
    for c in &chains {
        for (a, _) in c.iter() {
            if let AnchorSpec::Node([ray, ring]) = a {
                if *ray >= RAYS || *ring >= RINGS {
                    return Err(bad(format!("node [{ray}, {ring}] is outside the mesh")));
                }
            }
        }
    }
    Ok(chains)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_body_has_the_papers_counts() {
        let body = Body::build(&Speaker::default_male()).unwrap();
        assert_eq!(body.hexes.len(), 120);
        assert_eq!(TONGUE_NODES, 231);
        let m = body.tongue_mass();
        assert!(m > 30.0 && m < 80.0, "tongue layer mass {m} g");
        for (n, &mi) in body.mass.iter().enumerate() {
            assert!(mi > 0.0, "node {n} has no mass");
        }
        // Mirror is an involution that flips z.
        for n in 0..NODES {
            assert_eq!(body.mirror[body.mirror[n]], n);
            let (p, q) = (body.rest[n], body.rest[body.mirror[n]]);
            assert!(
                (p.x - q.x).abs() < 1e-12 && (p.y - q.y).abs() < 1e-12 && (p.z + q.z).abs() < 1e-12
            );
        }
        // No node links to more than 26 tongue neighbours within the tongue.
        let mut degree = vec![0usize; NODES];
        for l in body.links.iter().filter(|l| l.kind == LinkKind::Tissue) {
            degree[l.a] += 1;
            degree[l.b] += 1;
        }
        assert!(degree[..TONGUE_NODES].iter().all(|&d| d <= 26));
        assert!(degree[..TONGUE_NODES].contains(&26));
    }
}
