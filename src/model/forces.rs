//! Forces on the network and their tangent (stiffness and damping) matrices.
//!
//! Sign convention: `force` is the total force acting on each node (muscles, contact and
//! constraint forces minus the internal spring, dashpot and volume forces), so equilibrium is
//! force = 0 and the Newton matrix is `mass M + damping D + stiffness K` with K = -d force/dX.
//! Tangents are kept positive semi-definite (geometric terms clipped at zero, Gauss-Newton
//! for the volume and condyle penalties) so the sparse Cholesky always applies.

use std::collections::BTreeSet;

use nalgebra::Matrix3;

use super::assembly::{BlockSlot, DofMap, MatrixValues, Pattern, SpdSolver};
use super::contact::WallIndex;
use super::mesh::{jaw_node, Body, Fibre, RAYS, RINGS, TONGUE_NODES, V2, V3};
use super::params;
use super::volume::{hex_volume_gradient, hex_volume_hessian};

/// Rings from which tongue nodes are checked for contact (0 = fan origin, 6 = surface).
pub const CONTACT_FIRST_RING: usize = 4;

/// Coefficients of the matrix assembled with the forces: mass M + damping D + stiffness K.
#[derive(Debug, Clone, Copy)]
pub struct MatrixCoefficients {
    /// Factor of the mass matrix M (1/s²): 2/h² in a Houbolt step, 1/tau² in statics.
    pub mass: f64,
    /// Factor of the damping matrix D (1/s): 11/(6h) in a Houbolt step, 0 in statics.
    pub damping: f64,
    /// Factor of the stiffness matrix K (1 in both).
    pub stiffness: f64,
    /// Keep the negative geometric stiffness of compressed links (the exact tangent, which
    /// Newton needs for fast convergence in soft rigid-body modes); when false it is clipped
    /// at zero so the matrix is positive semi-definite whatever the state.
    pub exact_geometric: bool,
}

/// The Maxwell branch of every muscle unit over one time step, discretised with the same
/// third-order backward differences as the Houbolt scheme (so the whole step stays
/// second-order): dF/dt = k2 dL/dt - (k2 / b2) F.
#[derive(Debug, Clone, Copy)]
pub struct MaxwellStep<'a> {
    /// Branch forces at t, t - h, t - 2h.
    pub force: [&'a [f64]; 3],
    /// Unit lengths at t, t - h, t - 2h.
    pub length: [&'a [f64]; 3],
    /// Time step (s).
    pub h: f64,
}

impl MaxwellStep<'_> {
    /// The branch force at t + h for unit `i` of weight `weight` and new length `length`,
    /// with its derivative with respect to the length.
    pub fn force_at(&self, i: usize, weight: f64, length: f64) -> (f64, f64) {
        let k2 = params::MUSCLE_K2 * weight;
        let b2 = params::MUSCLE_B2 * weight;
        let [f0, f1, f2] = self.force;
        let [l0, l1, l2] = self.length;
        let c = 11.0 / (6.0 * self.h);
        let history_f = (18.0 * f0[i] - 9.0 * f1[i] + 2.0 * f2[i]) / (6.0 * self.h);
        let dl = c * length - (18.0 * l0[i] - 9.0 * l1[i] + 2.0 * l2[i]) / (6.0 * self.h);
        let denom = c + k2 / b2;
        ((history_f + k2 * dl) / denom, k2 * c / denom)
    }
}

/// Diagnostics of one evaluation.
#[derive(Debug, Clone, Copy, Default)]
pub struct EvalDiagnostics {
    /// Tongue nodes in contact with the shell (whole network, mirror images included).
    pub contacts: usize,
    /// Largest penetration of a tongue node into the shell (cm).
    pub max_penetration: f64,
}

/// Topology of one straight segment of a muscle path: the nodes whose weighted sum is the
/// segment vector, and the matrix slots of every pair of them.
#[derive(Debug, Clone)]
struct Segment {
    fibre: usize,
    index: usize,
    coeffs: Vec<(usize, f64)>,
    slots: Vec<BlockSlot>,
}

/// All nodes a muscle unit's length depends on, with the slots of every pair: the length
/// stiffness dT/dL grad(L) grad(L)^T couples the whole chain (a rank-one term), not just
/// the ends of each segment.
#[derive(Debug, Clone)]
struct FibreNodes {
    nodes: Vec<usize>,
    slots: Vec<BlockSlot>,
}

/// Slots of the tissue terms (links, meshes, node diagonals) in one pattern.
#[derive(Debug, Clone)]
struct TissueSlots {
    link: Vec<[BlockSlot; 4]>,
    hex: Vec<Vec<BlockSlot>>,
    diag: Vec<BlockSlot>,
}

impl TissueSlots {
    fn new(body: &Body, dofs: &DofMap, pattern: &Pattern) -> TissueSlots {
        let slot = |a: usize, b: usize| {
            pattern
                .slot(dofs.target[a].reduced, dofs.target[b].reduced)
                .expect("pair registered in the pattern")
        };
        TissueSlots {
            link: body
                .links
                .iter()
                .map(|l| {
                    [
                        slot(l.a, l.a),
                        slot(l.b, l.b),
                        slot(l.a, l.b),
                        slot(l.b, l.a),
                    ]
                })
                .collect(),
            hex: body
                .hexes
                .iter()
                .map(|h| h.iter().flat_map(|&a| h.iter().map(move |&b| (a, b))))
                .map(|pairs| pairs.map(|(a, b)| slot(a, b)).collect())
                .collect(),
            diag: (0..body.rest.len()).map(|n| slot(n, n)).collect(),
        }
    }
}

/// Which tangent a matrix evaluation assembles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tangent {
    /// Every term, on [`System::pattern`] (statics, Jacobians: Newton needs it exactly).
    Full,
    /// Without the muscle units' stiffness, on the sparser [`System::tissue_pattern`]. In a
    /// time step the matrix is dominated by the tissue's damping 11hB/6 (a muscle's
    /// dT/dL is a few percent of it), while the muscle chains couple whole fibres of nodes
    /// and make the Cholesky factor about half again as dense; a modified Newton step does
    /// better with the cheaper matrix.
    Tissue,
}

/// Where an evaluation accumulates node forces.
trait ForceSink {
    fn add(&mut self, node: usize, f: V3);
    /// `add` with the node's reduced coordinates looked up beforehand.
    fn add_at(&mut self, node: usize, reduced: &ReducedTarget, f: V3);
}

/// Where a node's force lands in reduced coordinates: index of its x entry and z sign.
#[derive(Debug, Clone, Copy)]
struct ReducedTarget {
    index: usize,
    z_sign: f64,
}

/// A link as the force-only loop reads it: its data and both ends' reduced targets.
#[derive(Debug, Clone, Copy)]
struct LinkRecord {
    a: usize,
    b: usize,
    ta: ReducedTarget,
    tb: ReducedTarget,
    rest_length: f64,
    stiffness: f64,
    viscosity: f64,
    weight: f64,
}

/// Forces on every node of the full network.
struct FullForces<'a>(&'a mut [V3]);

impl ForceSink for FullForces<'_> {
    #[inline]
    fn add(&mut self, node: usize, f: V3) {
        self.0[node] += f;
    }
    #[inline]
    fn add_at(&mut self, node: usize, _: &ReducedTarget, f: V3) {
        self.0[node] += f;
    }
}

/// Forces projected on reduced coordinates as they are accumulated (P^T f).
struct ReducedForces<'a> {
    dofs: &'a DofMap,
    out: &'a mut [f64],
}

impl ForceSink for ReducedForces<'_> {
    #[inline]
    fn add(&mut self, node: usize, f: V3) {
        let t = self.dofs.target[node];
        // One bounds check for the three entries.
        let o = &mut self.out[3 * t.reduced..][..3];
        o[0] += f.x;
        o[1] += f.y;
        o[2] += t.z_sign * f.z;
    }
    #[inline]
    fn add_at(&mut self, _: usize, t: &ReducedTarget, f: V3) {
        let o = &mut self.out[t.index..][..3];
        o[0] += f.x;
        o[1] += f.y;
        o[2] += t.z_sign * f.z;
    }
}

/// The configuration an evaluation reads.
#[derive(Clone, Copy)]
struct EvalInputs<'a> {
    body: &'a Body,
    x: &'a [V3],
    v: Option<&'a [V3]>,
    activations: &'a [f64],
    maxwell: Option<MaxwellStep<'a>>,
}

/// The elements an evaluation visits, each with a weight: all of them with weight 1, or
/// one of each mirror pair with weight 2 and the self-mirror ones with weight 1 (on a
/// symmetric configuration a mirror pair contributes twice the same to reduced forces).
#[derive(Debug, Clone)]
struct ElementSet {
    links: Vec<(usize, f64)>,
    /// `links` with their data gathered (filled by [`ElementSet::with_records`]).
    link_records: Vec<LinkRecord>,
    hexes: Vec<(usize, f64)>,
    fibres: Vec<(usize, f64)>,
    contact_nodes: Vec<(usize, f64)>,
    condyles: Vec<(usize, f64)>,
}

impl ElementSet {
    fn with_records(mut self, body: &Body, dofs: &DofMap) -> ElementSet {
        let target = |n: usize| ReducedTarget {
            index: 3 * dofs.target[n].reduced,
            z_sign: dofs.target[n].z_sign,
        };
        self.link_records = self
            .links
            .iter()
            .map(|&(li, w)| {
                let l = &body.links[li];
                LinkRecord {
                    a: l.a,
                    b: l.b,
                    ta: target(l.a),
                    tb: target(l.b),
                    rest_length: l.rest_length,
                    stiffness: l.stiffness,
                    viscosity: l.viscosity,
                    weight: w,
                }
            })
            .collect();
        self
    }

    fn all(body: &Body, contact_nodes: &[usize]) -> ElementSet {
        let ones = |n: usize| (0..n).map(|i| (i, 1.0)).collect();
        ElementSet {
            links: ones(body.links.len()),
            link_records: Vec::new(),
            hexes: ones(body.hexes.len()),
            fibres: ones(body.fibres.len()),
            contact_nodes: contact_nodes.iter().map(|&n| (n, 1.0)).collect(),
            condyles: ones(2),
        }
    }

    /// Pair every element with its mirror image; None if some element has none (a body
    /// that is not exactly symmetric).
    fn half(body: &Body, contact_nodes: &[usize]) -> Option<ElementSet> {
        let mirror = &body.mirror;
        // Keep element i if it is its own mirror (weight 1) or the first of its pair (2).
        let pick = |keys: Vec<Vec<usize>>, mirrored: &dyn Fn(&[usize]) -> Vec<usize>| {
            let index: std::collections::HashMap<&Vec<usize>, usize> =
                keys.iter().enumerate().map(|(i, k)| (k, i)).collect();
            let mut out = Vec::new();
            for (i, k) in keys.iter().enumerate() {
                let m = index.get(&mirrored(k))?;
                if *m == i {
                    out.push((i, 1.0));
                } else if i < *m {
                    out.push((i, 2.0));
                }
            }
            Some(out)
        };
        let sorted = |mut v: Vec<usize>| {
            v.sort_unstable();
            v
        };
        let link_keys = body.links.iter().map(|l| sorted(vec![l.a, l.b])).collect();
        let links = pick(link_keys, &|k: &[usize]| {
            sorted(k.iter().map(|&n| mirror[n]).collect())
        })?;
        let hex_keys = body.hexes.iter().map(|h| sorted(h.to_vec())).collect();
        let hexes = pick(hex_keys, &|k: &[usize]| {
            sorted(k.iter().map(|&n| mirror[n]).collect())
        })?;
        // A muscle unit is mirrored by mirroring its anchors (nodes, weights and offsets),
        // possibly in reverse order (a transversus unit crosses the midline).
        let anchor_key = |a: &super::mesh::Anchor, mirrored: bool| -> Vec<u64> {
            // A midline anchor averages left and right nodes: compare as a set.
            let mut pairs: Vec<(usize, u64)> = a
                .nodes
                .iter()
                .map(|&(n, w)| (if mirrored { mirror[n] } else { n }, w.to_bits()))
                .collect();
            pairs.sort_unstable();
            let mut k: Vec<u64> = pairs.iter().flat_map(|&(n, w)| [n as u64, w]).collect();
            let z = if mirrored { -a.offset.z } else { a.offset.z };
            k.extend([
                a.offset.x.to_bits(),
                a.offset.y.to_bits(),
                (z + 0.0).to_bits(),
            ]);
            k
        };
        let fibre_key = |f: &Fibre, mirrored: bool, reversed: bool| -> Vec<u64> {
            let mut k = vec![f.muscle as u64, f.weight.to_bits()];
            let anchors: Vec<&super::mesh::Anchor> = if reversed {
                f.anchors.iter().rev().collect()
            } else {
                f.anchors.iter().collect()
            };
            for a in anchors {
                k.extend(anchor_key(a, mirrored));
                k.push(u64::MAX);
            }
            k
        };
        let fibre_index: std::collections::HashMap<Vec<u64>, usize> = body
            .fibres
            .iter()
            .enumerate()
            .map(|(i, f)| (fibre_key(f, false, false), i))
            .collect();
        let mut fibres = Vec::new();
        for (i, f) in body.fibres.iter().enumerate() {
            let m = fibre_index
                .get(&fibre_key(f, true, false))
                .or_else(|| fibre_index.get(&fibre_key(f, true, true)))?;
            if *m == i {
                fibres.push((i, 1.0));
            } else if i < *m {
                fibres.push((i, 2.0));
            }
        }
        let plane_size = RAYS * RINGS;
        let contact_nodes = contact_nodes
            .iter()
            .filter_map(|&n| match n / plane_size {
                0 => None,
                1 => Some((n, 1.0)),
                _ => Some((n, 2.0)),
            })
            .collect();
        if body.mirror[body.condyles[0]] != body.condyles[1] {
            return None;
        }
        Some(ElementSet {
            links,
            link_records: Vec::new(),
            hexes,
            fibres,
            contact_nodes,
            condyles: vec![(1, 2.0)],
        })
    }
}

/// The assembled-system view of a body: reduction, pattern and precomputed slots.
#[derive(Debug, Clone)]
pub struct System {
    /// The body's reduced coordinates.
    pub dofs: DofMap,
    /// Pattern of the full tangent: tissue plus the muscle chains.
    pub pattern: Pattern,
    /// Pattern of the tissue tangent (links, meshes, contact, condyle): see [`Tangent`].
    pub tissue_pattern: Pattern,
    /// Solvers with the symbolic analysis of each pattern done once; clone them.
    full_solver: SpdSolver,
    tissue_solver: SpdSolver,
    full_slots: TissueSlots,
    tissue_slots: TissueSlots,
    segments: Vec<Segment>,
    fibre_nodes: Vec<FibreNodes>,
    /// Reduced nodes whose z is pinned (midsagittal).
    pinned: Vec<usize>,
    /// Index of each muscle unit's first segment in `segments`.
    first_segment: Vec<usize>,
    all_elements: ElementSet,
    /// None when the body is not exactly mirror-symmetric.
    half_elements: Option<ElementSet>,
    /// `body.walls` prepared for the contact distance queries.
    walls: [WallIndex; 3],
}

impl System {
    /// Prepare the assembled system of `body` (reduction, patterns, symbolic factorisations);
    /// evaluate it with the same body.
    pub fn new(body: &Body) -> System {
        let dofs = DofMap::new(body);
        let mut pairs = BTreeSet::new();
        let mut add = |a: usize, b: usize| {
            pairs.insert((a.min(b), a.max(b)));
        };
        for l in &body.links {
            add(l.a, l.b);
        }
        for h in &body.hexes {
            for &a in h {
                for &b in h {
                    add(a, b);
                }
            }
        }
        let mut seg_coeffs = Vec::new();
        let mut fibre_node_sets = Vec::new();
        for f in &body.fibres {
            let mut nodes: Vec<usize> = f
                .anchors
                .iter()
                .flat_map(|a| a.nodes.iter().map(|&(n, _)| n))
                .collect();
            nodes.sort_unstable();
            nodes.dedup();
            for &a in &nodes {
                for &b in &nodes {
                    add(a, b);
                }
            }
            fibre_node_sets.push(nodes);
        }
        for (fi, f) in body.fibres.iter().enumerate() {
            for k in 0..f.anchors.len() - 1 {
                let mut coeffs: Vec<(usize, f64)> = Vec::new();
                for &(n, w) in &f.anchors[k].nodes {
                    coeffs.push((n, -w));
                }
                for &(n, w) in &f.anchors[k + 1].nodes {
                    match coeffs.iter_mut().find(|c| c.0 == n) {
                        Some(c) => c.1 += w,
                        None => coeffs.push((n, w)),
                    }
                }
                coeffs.retain(|c| c.1 != 0.0);
                for &(a, _) in &coeffs {
                    for &(b, _) in &coeffs {
                        add(a, b);
                    }
                }
                seg_coeffs.push((fi, k, coeffs));
            }
        }
        let tissue_pairs: BTreeSet<(usize, usize)> = body
            .links
            .iter()
            .map(|l| (l.a.min(l.b), l.a.max(l.b)))
            .chain(
                body.hexes
                    .iter()
                    .flat_map(|h| h.iter().flat_map(move |&a| h.iter().map(move |&b| (a, b))))
                    .map(|(a, b)| (a.min(b), a.max(b))),
            )
            .collect();
        let pattern = Pattern::new(&dofs, &pairs);
        let tissue_pattern = Pattern::new(&dofs, &tissue_pairs);
        let full_solver = SpdSolver::new(&pattern);
        let tissue_solver = SpdSolver::new(&tissue_pattern);
        let full_slots = TissueSlots::new(body, &dofs, &pattern);
        let tissue_slots = TissueSlots::new(body, &dofs, &tissue_pattern);
        let slot = |a: usize, b: usize| {
            pattern
                .slot(dofs.target[a].reduced, dofs.target[b].reduced)
                .expect("pair registered in the pattern")
        };
        let segments = seg_coeffs
            .into_iter()
            .map(|(fibre, index, coeffs)| {
                let mut slots = Vec::new();
                for &(a, _) in &coeffs {
                    for &(b, _) in &coeffs {
                        slots.push(slot(a, b));
                    }
                }
                Segment {
                    fibre,
                    index,
                    coeffs,
                    slots,
                }
            })
            .collect();
        let fibre_nodes = fibre_node_sets
            .into_iter()
            .map(|nodes| {
                let mut slots = Vec::with_capacity(nodes.len() * nodes.len());
                for &a in &nodes {
                    for &b in &nodes {
                        slots.push(slot(a, b));
                    }
                }
                FibreNodes { nodes, slots }
            })
            .collect();
        let pinned = dofs
            .representative
            .iter()
            .enumerate()
            .filter(|(_, &n)| dofs.target[n].z_sign == 0.0)
            .map(|(r, _)| r)
            .collect();
        let contact_nodes = (0..TONGUE_NODES)
            .filter(|n| n % RINGS >= CONTACT_FIRST_RING)
            .collect::<Vec<usize>>();
        let mut first_segment = Vec::with_capacity(body.fibres.len());
        let mut next = 0;
        for f in &body.fibres {
            first_segment.push(next);
            next += f.anchors.len() - 1;
        }
        let all_elements = ElementSet::all(body, &contact_nodes).with_records(body, &dofs);
        let half_elements =
            ElementSet::half(body, &contact_nodes).map(|e| e.with_records(body, &dofs));
        System {
            dofs,
            pattern,
            tissue_pattern,
            full_solver,
            tissue_solver,
            full_slots,
            tissue_slots,
            segments,
            fibre_nodes,
            pinned,
            first_segment,
            all_elements,
            half_elements,
            walls: body.walls.each_ref().map(WallIndex::new),
        }
    }

    /// Evaluate forces (and optionally the matrix) at configuration `x` with velocities `v`.
    ///
    /// * `activations`: one value per muscle (MAP).
    /// * `maxwell`: `Some` in dynamics (Maxwell branches active, their new forces written to
    ///   `maxwell_out`); `None` for static equilibrium (relaxed Maxwell branches carry no force).
    #[allow(clippy::too_many_arguments)]
    pub fn evaluate(
        &self,
        body: &Body,
        x: &[V3],
        v: Option<&[V3]>,
        activations: &[f64],
        maxwell: Option<MaxwellStep<'_>>,
        maxwell_out: &mut [f64],
        fibre_length_out: &mut [f64],
        force: &mut [V3],
        matrix: Option<(&mut MatrixValues, MatrixCoefficients)>,
    ) -> EvalDiagnostics {
        self.evaluate_with(
            body,
            x,
            v,
            activations,
            maxwell,
            maxwell_out,
            fibre_length_out,
            force,
            matrix,
            Tangent::Full,
        )
    }

    /// A sparse Cholesky solver for the pattern of `tangent` (the symbolic analysis is shared).
    pub fn solver(&self, tangent: Tangent) -> SpdSolver {
        match tangent {
            Tangent::Full => self.full_solver.clone(),
            Tangent::Tissue => self.tissue_solver.clone(),
        }
    }

    /// Elements visited by [`System::evaluate_reduced`] and by a full evaluation (links,
    /// meshes, muscle units, contact nodes, condyles).
    pub fn element_counts(&self) -> ([usize; 5], [usize; 5]) {
        let count = |e: &ElementSet| {
            [
                e.links.len(),
                e.hexes.len(),
                e.fibres.len(),
                e.contact_nodes.len(),
                e.condyles.len(),
            ]
        };
        let all = count(&self.all_elements);
        (self.half_elements.as_ref().map_or(all, count), all)
    }

    /// [`System::evaluate`] with the choice of tangent; with [`Tangent::Tissue`] the matrix
    /// must be on [`System::tissue_pattern`].
    #[allow(clippy::too_many_arguments)]
    pub fn evaluate_with(
        &self,
        body: &Body,
        x: &[V3],
        v: Option<&[V3]>,
        activations: &[f64],
        maxwell: Option<MaxwellStep<'_>>,
        maxwell_out: &mut [f64],
        fibre_length_out: &mut [f64],
        force: &mut [V3],
        matrix: Option<(&mut MatrixValues, MatrixCoefficients)>,
        tangent: Tangent,
    ) -> EvalDiagnostics {
        force.iter_mut().for_each(|f| *f = V3::zeros());
        let inputs = EvalInputs {
            body,
            x,
            v,
            activations,
            maxwell,
        };
        self.evaluate_core(
            &inputs,
            &self.all_elements,
            &mut FullForces(force),
            maxwell_out,
            fibre_length_out,
            matrix,
            tangent,
        )
    }

    /// The same evaluation for a symmetric configuration, written directly in reduced
    /// coordinates: `force_reduced` = P^T force (length 3 x reduced nodes), the matrix as
    /// [`System::evaluate_with`]. Only one element of each mirror pair is evaluated (with
    /// weight 2; self-mirror elements with weight 1), which halves the work; the Maxwell and
    /// length outputs are written for the evaluated muscle units only. The full
    /// evaluation projected with [`DofMap::project_forces`] is its reference (tested).
    #[allow(clippy::too_many_arguments)]
    pub fn evaluate_reduced(
        &self,
        body: &Body,
        x: &[V3],
        v: Option<&[V3]>,
        activations: &[f64],
        maxwell: Option<MaxwellStep<'_>>,
        maxwell_out: &mut [f64],
        fibre_length_out: &mut [f64],
        force_reduced: &mut [f64],
        matrix: Option<(&mut MatrixValues, MatrixCoefficients)>,
        tangent: Tangent,
    ) -> EvalDiagnostics {
        force_reduced.iter_mut().for_each(|f| *f = 0.0);
        let inputs = EvalInputs {
            body,
            x,
            v,
            activations,
            maxwell,
        };
        let elements = self.half_elements.as_ref().unwrap_or(&self.all_elements);
        let mut sink = ReducedForces {
            dofs: &self.dofs,
            out: force_reduced,
        };
        // Without exact mirror symmetry every element is evaluated and projected.
        self.evaluate_core(
            &inputs,
            elements,
            &mut sink,
            maxwell_out,
            fibre_length_out,
            matrix,
            tangent,
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn evaluate_core<S: ForceSink>(
        &self,
        inputs: &EvalInputs<'_>,
        elements: &ElementSet,
        force: &mut S,
        maxwell_out: &mut [f64],
        fibre_length_out: &mut [f64],
        mut matrix: Option<(&mut MatrixValues, MatrixCoefficients)>,
        tangent: Tangent,
    ) -> EvalDiagnostics {
        let EvalInputs {
            body,
            x,
            v,
            activations,
            maxwell,
        } = *inputs;
        let slots = match tangent {
            Tangent::Full => &self.full_slots,
            Tangent::Tissue => &self.tissue_slots,
        };
        let muscle_tangent = tangent == Tangent::Full;
        let mut diag = EvalDiagnostics::default();
        let tz = |n: usize| self.dofs.target[n].z_sign;
        if let Some((m, c)) = matrix.as_mut() {
            m.clear();
            if c.mass != 0.0 {
                for (n, &mass) in body.mass.iter().enumerate() {
                    m.add_at(
                        slots.diag[n],
                        &(Matrix3::identity() * (c.mass * mass)),
                        tz(n),
                        tz(n),
                    );
                }
            }
        }
        // Voigt links.
        if matrix.is_none() {
            // Forces only (most Newton iterations): the same sums from the gathered records.
            for l in &elements.link_records {
                let d = x[l.b] - x[l.a];
                let len = d.norm();
                if len < 1e-12 {
                    continue;
                }
                let u = d * (1.0 / len);
                let mut axial = l.stiffness * (len - l.rest_length);
                if let Some(v) = v {
                    axial += l.viscosity * u.dot(&(v[l.b] - v[l.a]));
                }
                force.add_at(l.a, &l.ta, u * (axial * l.weight));
                force.add_at(l.b, &l.tb, -(u * (axial * l.weight)));
            }
        }
        let with_matrix = matrix.is_some();
        for &(li, w) in elements.links.iter().filter(|_| with_matrix) {
            let l = &body.links[li];
            let d = x[l.b] - x[l.a];
            let len = d.norm();
            if len < 1e-12 {
                continue;
            }
            let u = d * (1.0 / len);
            let mut axial = l.stiffness * (len - l.rest_length);
            if let Some(v) = v {
                axial += l.viscosity * u.dot(&(v[l.b] - v[l.a]));
            }
            force.add(l.a, u * (axial * w));
            force.add(l.b, -(u * (axial * w)));
            if let Some((m, c)) = matrix.as_mut() {
                let uu = u * u.transpose();
                let geometric = l.stiffness * (1.0 - l.rest_length / len);
                let geometric = if c.exact_geometric {
                    geometric
                } else {
                    geometric.max(0.0)
                };
                let block = (uu * (c.stiffness * l.stiffness + c.damping * l.viscosity)
                    + (Matrix3::identity() - uu) * (c.stiffness * geometric))
                    * w;
                let s = &slots.link[li];
                let (sa, sb) = (tz(l.a), tz(l.b));
                m.add_at(s[0], &block, sa, sa);
                m.add_at(s[1], &block, sb, sb);
                m.add_at(s[2], &(-block), sa, sb);
                m.add_at(s[3], &(-block), sb, sa);
            }
        }
        // Volume penalty (Eq. 11, second term).
        let mut grad = [V3::zeros(); 8];
        let mut hess = [Matrix3::zeros(); 64];
        let exact = matrix.as_ref().is_some_and(|(_, c)| c.exact_geometric);
        for &(j, w) in &elements.hexes {
            let h = &body.hexes[j];
            let xs = h.map(|n| x[n]);
            let sign = body.hex_orientation[j];
            let vol = sign * hex_volume_gradient(&xs, &mut grad);
            let v0 = body.rest_volumes[j];
            let gamma = params::VOLUME_BULK_MODULUS / v0;
            let pressure = gamma * (vol - v0);
            for k in 0..8 {
                grad[k] *= sign;
                force.add(h[k], -(grad[k] * (pressure * w)));
            }
            if let Some((m, c)) = matrix.as_mut() {
                let s = &slots.hex[j];
                if exact {
                    // Second-order part of the penalty, p d2V/dX2 (indefinite in general).
                    hex_volume_hessian(&xs, &mut hess);
                }
                for a in 0..8 {
                    for b in 0..8 {
                        let mut block = grad[a] * grad[b].transpose() * (c.stiffness * gamma * w);
                        if exact {
                            block += hess[a * 8 + b] * (c.stiffness * sign * pressure * w);
                        }
                        m.add_at(s[a * 8 + b], &block, tz(h[a]), tz(h[b]));
                    }
                }
            }
        }
        // Muscle units (Fig. 6) and strap springs.
        for &(fi, w) in &elements.fibres {
            let f = &body.fibres[fi];
            let mut seg_iter = self.first_segment[fi];
            let n_anchor = f.anchors.len();
            let mut pts = [V3::zeros(); 16];
            let pts: &mut [V3] = if n_anchor <= 16 {
                &mut pts[..n_anchor]
            } else {
                return diag;
            };
            for (k, a) in f.anchors.iter().enumerate() {
                pts[k] = a.position(x);
            }
            let mut length = 0.0;
            for k in 0..n_anchor - 1 {
                length += params::fibre_segment_length(&(pts[k + 1] - pts[k])).0;
            }
            fibre_length_out[fi] = length;
            let stretch = length - f.rest_length;
            let (tension, dtension) = if f.muscle == usize::MAX {
                // Strap spring: linear, both ways.
                let k = params::LINK_STIFFNESS * f.weight;
                (k * stretch, k)
            } else {
                let k1 = params::MUSCLE_K1 * f.weight;
                let (passive, dpassive, _) = params::passive_spring(stretch);
                let mut t = k1 * passive;
                let mut dt = k1 * dpassive;
                let a = activations[f.muscle];
                if a > 0.0 {
                    let (sigma, dsigma) = params::force_length(stretch / f.rest_length);
                    t += a * params::ACTIVE_GAIN * f.weight * sigma;
                    dt += (a * params::ACTIVE_GAIN * f.weight * dsigma / f.rest_length).max(0.0);
                }
                if let Some(mx) = maxwell {
                    let (f2, df2) = mx.force_at(fi, params::maxwell_scale(f.weight), length);
                    maxwell_out[fi] = f2;
                    t += f2;
                    dt += df2;
                } else {
                    maxwell_out[fi] = 0.0;
                }
                (t, dt)
            };
            // Forces along the chain: segment k pulls its start forward along u_k and its end
            // back; grad(L) at node n is sum_k c_kn u_k.
            let fnodes = &self.fibre_nodes[fi];
            let mut grad = [V3::zeros(); 24];
            let grad: &mut [V3] = &mut grad[..fnodes.nodes.len().min(24)];
            let track_grad = muscle_tangent && matrix.is_some() && fnodes.nodes.len() <= 24;
            for k in 0..n_anchor - 1 {
                // u = grad of the smoothed segment length (|u| < 1); the geometric block
                // below, (I - u u^T) T / len, is then exactly T times its Hessian (for
                // T >= 0; a compressed strap's negative part is clipped).
                let (len, u) = params::fibre_segment_length(&(pts[k + 1] - pts[k]));
                let seg = &self.segments[seg_iter];
                debug_assert!(seg.fibre == fi && seg.index == k);
                seg_iter += 1;
                for &(n, c) in &seg.coeffs {
                    force.add(n, -(u * (tension * c * w)));
                    if track_grad {
                        if let Ok(pos) = fnodes.nodes.binary_search(&n) {
                            grad[pos] += u * c;
                        }
                    }
                }
                if let (Some((m, cf)), true) = (matrix.as_mut(), muscle_tangent) {
                    // Geometric part T (I - u u^T) / l of this segment.
                    let uu = u * u.transpose();
                    let block =
                        (Matrix3::identity() - uu) * (tension.max(0.0) / len * cf.stiffness * w);
                    let nc = seg.coeffs.len();
                    for i in 0..nc {
                        for j in 0..nc {
                            let (ni, ci) = seg.coeffs[i];
                            let (nj, cj) = seg.coeffs[j];
                            m.add_at(seg.slots[i * nc + j], &(block * (ci * cj)), tz(ni), tz(nj));
                        }
                    }
                }
            }
            if let (Some((m, cf)), true) = (matrix.as_mut(), track_grad) {
                let k = dtension.max(0.0) * cf.stiffness * w;
                let nn = fnodes.nodes.len();
                for i in 0..nn {
                    for j in 0..nn {
                        let block = grad[i] * grad[j].transpose() * k;
                        m.add_at(
                            fnodes.slots[i * nn + j],
                            &block,
                            tz(fnodes.nodes[i]),
                            tz(fnodes.nodes[j]),
                        );
                    }
                }
            }
        }
        // Contact of tongue nodes with the hard shell (outer rings only: the deeper ones
        // cannot reach the shell before the surface does).
        let plane_size = RAYS * RINGS;
        for &(n, w) in &elements.contact_nodes {
            let p = V2::new(x[n].x, x[n].y);
            let (dist, normal) = self.walls[n / plane_size].signed_distance(p);
            let depth = params::CONTACT_MARGIN - dist;
            if depth > 0.0 {
                diag.contacts += w as usize;
                diag.max_penetration = diag.max_penetration.max(-dist);
                let nn = V3::new(normal.x, normal.y, 0.0);
                force.add(n, nn * (params::CONTACT_STIFFNESS * depth * w));
                if let Some((m, c)) = matrix.as_mut() {
                    m.add_at(
                        slots.diag[n],
                        &(nn * nn.transpose() * (c.stiffness * params::CONTACT_STIFFNESS * w)),
                        tz(n),
                        tz(n),
                    );
                }
            }
        }
        // Condyle path (Eq. 10 and 11): the normal reaction of the articular groove.
        for &(side, w) in &elements.condyles {
            let n = body.condyles[side];
            let (yp, slope) = body.condyle_path_y(side, x[n].x);
            let gap = x[n].y - yp;
            let g = V3::new(-slope, 1.0, 0.0);
            force.add(n, -(g * (params::CONDYLE_STIFFNESS * gap * w)));
            if let Some((m, c)) = matrix.as_mut() {
                let mut block = g * g.transpose();
                if c.exact_geometric {
                    // gap * d2(gap)/dx2: the path's curvature under the normal reaction.
                    block[(0, 0)] -= gap * body.condyle_path_curvature(side, x[n].x);
                }
                m.add_at(
                    slots.diag[n],
                    &(block * (c.stiffness * params::CONDYLE_STIFFNESS * w)),
                    tz(n),
                    tz(n),
                );
            }
        }
        // The tooth stop of the lower incisors (one per condyle side, same weights).
        if let Some(stop) = body.tooth_stop.as_ref() {
            for &(side, w) in &elements.condyles {
                let n = jaw_node(side, 0);
                let (limit, slope) = stop.limit(x[n].x);
                let gap = x[n].y - limit;
                if gap > 0.0 {
                    let g = V3::new(-slope, 1.0, 0.0);
                    force.add(n, -(g * (stop.stiffness * gap * w)));
                    if let Some((m, c)) = matrix.as_mut() {
                        m.add_at(
                            slots.diag[n],
                            &(g * g.transpose() * (c.stiffness * stop.stiffness * w)),
                            tz(n),
                            tz(n),
                        );
                    }
                }
            }
        }
        if let Some((m, _)) = matrix.as_mut() {
            // Pinned midsagittal z: a unit-scaled diagonal keeps the matrix definite.
            for &r in &self.pinned {
                let n = self.dofs.representative[r];
                let s = slots.diag[n];
                let xx = m.values[s.base as usize];
                m.values[s.base as usize + 2 * s.stride as usize + 2] = xx.max(1.0);
            }
        }
        diag
    }

    /// The reduced force of a unit activation of `muscle` alone at the symmetric
    /// configuration `x`: the active branch is linear in the activation, so this is exactly
    /// the change of [`System::evaluate_reduced`]'s force when that activation grows by 1
    /// (tested), at the cost of the muscle's own units.
    pub fn unit_active_force_reduced(&self, body: &Body, x: &[V3], muscle: usize, out: &mut [f64]) {
        out.iter_mut().for_each(|v| *v = 0.0);
        let elements = self.half_elements.as_ref().unwrap_or(&self.all_elements);
        let mut force = ReducedForces {
            dofs: &self.dofs,
            out,
        };
        for &(fi, w) in &elements.fibres {
            let f = &body.fibres[fi];
            if f.muscle != muscle {
                continue;
            }
            // Anchor positions on the stack (no allocation per unit) unless the unit is long.
            let mut buf = [V3::zeros(); 16];
            let heap: Vec<V3>;
            let pts: &[V3] = if f.anchors.len() <= buf.len() {
                for (p, a) in buf.iter_mut().zip(&f.anchors) {
                    *p = a.position(x);
                }
                &buf[..f.anchors.len()]
            } else {
                heap = f.anchors.iter().map(|a| a.position(x)).collect();
                &heap
            };
            let length = super::mesh::chain_length(pts.iter().copied());
            let (sigma, _) = params::force_length((length - f.rest_length) / f.rest_length);
            let tension = params::ACTIVE_GAIN * f.weight * sigma;
            for k in 0..pts.len() - 1 {
                let (_, u) = params::fibre_segment_length(&(pts[k + 1] - pts[k]));
                for &(n, c) in &self.segments[self.first_segment[fi] + k].coeffs {
                    force.add(n, -(u * (tension * c * w)));
                }
            }
        }
    }

    /// Potential energy of the static problem (erg): links, volume, passive and active
    /// muscle branches (the active force-length curve integrated), strap springs, contact
    /// and condyle penalties. `force` of [`System::evaluate`] without velocities and Maxwell
    /// branches is minus its gradient (tested by finite differences).
    pub fn energy(&self, body: &Body, x: &[V3], activations: &[f64]) -> f64 {
        self.energy_of(&self.all_elements, body, x, activations)
    }

    /// [`System::energy`] of a symmetric configuration, from one element of each mirror
    /// pair (half the work; equal up to rounding, tested).
    pub fn energy_symmetric(&self, body: &Body, x: &[V3], activations: &[f64]) -> f64 {
        let elements = self.half_elements.as_ref().unwrap_or(&self.all_elements);
        self.energy_of(elements, body, x, activations)
    }

    fn energy_of(&self, elements: &ElementSet, body: &Body, x: &[V3], activations: &[f64]) -> f64 {
        let mut e = 0.0;
        for &(li, w) in &elements.links {
            let l = &body.links[li];
            let s = (x[l.b] - x[l.a]).norm() - l.rest_length;
            e += w * 0.5 * l.stiffness * s * s;
        }
        for &(j, w) in &elements.hexes {
            let h = &body.hexes[j];
            let vol = body.hex_orientation[j] * super::volume::hex_volume(&h.map(|n| x[n]));
            let v0 = body.rest_volumes[j];
            e += w * 0.5 * params::VOLUME_BULK_MODULUS / v0 * (vol - v0) * (vol - v0);
        }
        let mut pts = [V3::zeros(); 16];
        for &(fi, w) in &elements.fibres {
            let f = &body.fibres[fi];
            // Each anchor's position once (not once per adjacent segment); same sum.
            let length: f64 = if f.anchors.len() <= pts.len() {
                let pts = &mut pts[..f.anchors.len()];
                for (p, a) in pts.iter_mut().zip(&f.anchors) {
                    *p = a.position(x);
                }
                super::mesh::chain_length(pts.iter().copied())
            } else {
                f.length(x)
            };
            let stretch = length - f.rest_length;
            if f.muscle == usize::MAX {
                e += w * 0.5 * params::LINK_STIFFNESS * f.weight * stretch * stretch;
            } else {
                e += w * params::MUSCLE_K1 * f.weight * params::passive_spring(stretch).2;
                let a = activations[f.muscle];
                if a > 0.0 {
                    e += w
                        * a
                        * params::ACTIVE_GAIN
                        * f.weight
                        * f.rest_length
                        * params::force_length_integral(stretch / f.rest_length);
                }
            }
        }
        let plane_size = RAYS * RINGS;
        for &(n, w) in &elements.contact_nodes {
            let (dist, _) = self.walls[n / plane_size].signed_distance(V2::new(x[n].x, x[n].y));
            let depth = params::CONTACT_MARGIN - dist;
            if depth > 0.0 {
                e += w * 0.5 * params::CONTACT_STIFFNESS * depth * depth;
            }
        }
        for &(side, w) in &elements.condyles {
            let c = x[body.condyles[side]];
            let (yp, _) = body.condyle_path_y(side, c.x);
            e += w * 0.5 * params::CONDYLE_STIFFNESS * (c.y - yp) * (c.y - yp);
        }
        if let Some(stop) = body.tooth_stop.as_ref() {
            for &(side, w) in &elements.condyles {
                let p = x[jaw_node(side, 0)];
                let gap = p.y - stop.limit(p.x).0;
                if gap > 0.0 {
                    e += w * 0.5 * stop.stiffness * gap * gap;
                }
            }
        }
        e
    }
}
