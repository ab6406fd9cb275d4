//! Symmetric reduction, sparsity pattern and the sparse Cholesky solver.
//!
//! The model is symmetric about the midsagittal plane (the paper's assumption: left and right
//! sides are copies), so its motion is computed in *reduced* coordinates: the midsagittal
//! nodes (x, y; z pinned at 0) and the left-side nodes (x, y, z); a right-side node is the
//! mirror (x, y, -z) of its left partner. The reduced system is the full one, X = P q,
//! projected with P^T and restricted to symmetric states, exactly; by default its forces and
//! stiffness are evaluated on one element of each mirror pair straight into reduced
//! coordinates (half the work; tested equal to the full network projected). It has 162 nodes x 3 = 486 unknowns instead of
//! 741, which makes the factorisation about three times cheaper.
//!
//! Matrices are stored in full (both triangles) compressed sparse columns over reduced
//! degrees of freedom; the pattern (links, meshes, muscle segments, contacts) never changes,
//! so the symbolic Cholesky factorisation is computed once and only the numeric one is
//! repeated (faer, sequential, hence deterministic).

use std::collections::BTreeSet;
use std::sync::Arc;

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};
use nalgebra::Matrix3;

use super::mesh::{Body, NODES, RAYS, RINGS, TONGUE_NODES, V3};

/// How a full node maps to reduced coordinates: X_full = diag(1, 1, z_sign) q_reduced.
#[derive(Debug, Clone, Copy)]
pub struct DofTarget {
    /// Reduced node index r: its x, y, z are entries 3r, 3r + 1, 3r + 2 of reduced vectors.
    pub reduced: usize,
    /// +1 (left or own), -1 (mirrored right side), 0 (midsagittal: z pinned).
    pub z_sign: f64,
}

/// Reduced degrees of freedom of a body.
#[derive(Debug, Clone)]
pub struct DofMap {
    /// The reduced target of every full node.
    pub target: Vec<DofTarget>,
    /// For each reduced node, the full node it is (the left or midsagittal one).
    pub representative: Vec<usize>,
}

impl DofMap {
    /// Reduced nodes of `body`: the midsagittal tongue nodes and the left-side nodes, in node
    /// order; a right-side node maps to its mirror's.
    pub fn new(body: &Body) -> DofMap {
        let mut target = vec![
            DofTarget {
                reduced: usize::MAX,
                z_sign: 1.0
            };
            NODES
        ];
        let mut representative = Vec::new();
        let plane_size = RAYS * RINGS;
        for n in 0..NODES {
            let is_mid = n < TONGUE_NODES && n / plane_size == 1;
            let is_right = if n < TONGUE_NODES {
                n / plane_size == 0
            } else {
                body.rest[n].z < 0.0
            };
            if is_mid {
                target[n] = DofTarget {
                    reduced: representative.len(),
                    z_sign: 0.0,
                };
                representative.push(n);
            } else if !is_right {
                target[n] = DofTarget {
                    reduced: representative.len(),
                    z_sign: 1.0,
                };
                representative.push(n);
            }
        }
        for n in 0..NODES {
            if target[n].reduced == usize::MAX {
                let m = body.mirror[n];
                target[n] = DofTarget {
                    reduced: target[m].reduced,
                    z_sign: -1.0,
                };
            }
        }
        DofMap {
            target,
            representative,
        }
    }

    /// Number of reduced nodes (reduced vectors have 3 entries per node).
    pub fn n_reduced(&self) -> usize {
        self.representative.len()
    }

    /// Full positions from reduced ones.
    pub fn expand(&self, q: &[f64], x: &mut [V3]) {
        for (n, t) in self.target.iter().enumerate() {
            let r = 3 * t.reduced;
            x[n] = V3::new(
                q[r],
                q[r + 1],
                if t.z_sign == 0.0 {
                    0.0
                } else {
                    t.z_sign * q[r + 2]
                },
            );
        }
    }

    /// Reduced coordinates of a (symmetric) full configuration.
    pub fn restrict(&self, x: &[V3], q: &mut [f64]) {
        for (r, &n) in self.representative.iter().enumerate() {
            q[3 * r] = x[n].x;
            q[3 * r + 1] = x[n].y;
            q[3 * r + 2] = x[n].z;
        }
    }

    /// Accumulate P^T f: a full force field projected on reduced coordinates.
    pub fn project_forces(&self, f: &[V3], out: &mut [f64]) {
        out.iter_mut().for_each(|v| *v = 0.0);
        for (n, t) in self.target.iter().enumerate() {
            let r = 3 * t.reduced;
            out[r] += f[n].x;
            out[r + 1] += f[n].y;
            out[r + 2] += t.z_sign * f[n].z;
        }
    }
}

/// Position of a 3x3 block in the CSC values: entry (u, v) is at `base + v * stride + u`.
#[derive(Debug, Clone, Copy)]
pub struct BlockSlot {
    /// Index in the values of block entry (0, 0).
    pub base: u32,
    /// Distance in the values between consecutive columns of the block.
    pub stride: u32,
}

/// The fixed block sparsity pattern over reduced nodes, in full CSC form.
#[derive(Debug, Clone)]
pub struct Pattern {
    /// Matrix dimension (3 x reduced nodes).
    pub n: usize,
    /// Start of each column in `row_idx` and the values (n + 1 entries).
    pub col_ptr: Vec<usize>,
    /// Row of each stored value, ascending within a column.
    pub row_idx: Vec<usize>,
    /// Sorted block rows of each block column.
    block_rows: Vec<Vec<usize>>,
}

impl Pattern {
    /// Build from the set of coupled full-node pairs.
    pub fn new(dofs: &DofMap, full_pairs: &BTreeSet<(usize, usize)>) -> Pattern {
        let nb = dofs.n_reduced();
        let mut rows: Vec<BTreeSet<usize>> = vec![BTreeSet::new(); nb];
        for r in 0..nb {
            rows[r].insert(r);
        }
        for &(a, b) in full_pairs {
            let (ra, rb) = (dofs.target[a].reduced, dofs.target[b].reduced);
            rows[ra].insert(rb);
            rows[rb].insert(ra);
        }
        let block_rows: Vec<Vec<usize>> =
            rows.into_iter().map(|s| s.into_iter().collect()).collect();
        let n = 3 * nb;
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0);
        for c in 0..nb {
            for _v in 0..3 {
                for &r in &block_rows[c] {
                    for u in 0..3 {
                        row_idx.push(3 * r + u);
                    }
                }
                col_ptr.push(row_idx.len());
            }
        }
        Pattern {
            n,
            col_ptr,
            row_idx,
            block_rows,
        }
    }

    /// Slot of block (row node r, column node c); None if not in the pattern.
    pub fn slot(&self, r: usize, c: usize) -> Option<BlockSlot> {
        let rows = &self.block_rows[c];
        let pos = rows.binary_search(&r).ok()?;
        Some(BlockSlot {
            base: (self.col_ptr[3 * c] + 3 * pos) as u32,
            stride: (3 * rows.len()) as u32,
        })
    }

    /// Number of stored values (both triangles).
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }
}

/// Matrix values on a pattern, with block accumulation through the reduction.
#[derive(Debug, Clone)]
pub struct MatrixValues {
    /// Stored values, in the pattern's CSC order.
    pub values: Vec<f64>,
}

impl MatrixValues {
    /// A zero matrix on pattern `p`.
    pub fn zeros(p: &Pattern) -> MatrixValues {
        MatrixValues {
            values: vec![0.0; p.nnz()],
        }
    }

    /// Set every value to zero (the pattern stays).
    pub fn clear(&mut self) {
        self.values.iter_mut().for_each(|v| *v = 0.0);
    }

    /// Add S_a m S_b at a known slot.
    #[inline]
    pub fn add_at(&mut self, slot: BlockSlot, m: &Matrix3<f64>, sa: f64, sb: f64) {
        let sign_a = [1.0, 1.0, sa];
        let sign_b = [1.0, 1.0, sb];
        let base = slot.base as usize;
        let stride = slot.stride as usize;
        for v in 0..3 {
            // One bounds check per column instead of one per entry (the hottest loop of an
            // assembly); same operations in the same order.
            let col = &mut self.values[base + v * stride..][..3];
            for u in 0..3 {
                col[u] += sign_a[u] * m[(u, v)] * sign_b[v];
            }
        }
    }

    /// y = A x (full storage).
    pub fn mul_vec(&self, p: &Pattern, x: &[f64], y: &mut [f64]) {
        y.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..p.n {
            let xc = x[c];
            for k in p.col_ptr[c]..p.col_ptr[c + 1] {
                y[p.row_idx[k]] += self.values[k] * xc;
            }
        }
    }

    /// Dense copy (for tests against a dense reference).
    pub fn to_dense(&self, p: &Pattern) -> nalgebra::DMatrix<f64> {
        let mut d = nalgebra::DMatrix::zeros(p.n, p.n);
        for c in 0..p.n {
            for k in p.col_ptr[c]..p.col_ptr[c + 1] {
                d[(p.row_idx[k], c)] += self.values[k];
            }
        }
        d
    }
}

/// Sparse Cholesky of a symmetric positive definite matrix on a fixed pattern: the symbolic
/// analysis (AMD ordering, supernodes) is done once; [`SpdSolver::factorize`] redoes only the
/// numeric part, and solves reuse caller-independent scratch owned by the solver.
///
/// The ordering is applied here, once: the factorisation is set up on the AMD-permuted
/// pattern with the identity ordering, and each [`SpdSolver::factorize`] gathers the lower
/// triangle of the permuted matrix through a precomputed index map. faer would otherwise
/// permute the whole matrix (a counting sort of both triangles) at every factorisation, about
/// a fifth of its cost here. Same pivots, same operations: the factor is bitwise the one faer
/// computes with the AMD ordering itself.
pub struct SpdSolver {
    // Shared between clones: the symbolic analysis depends on the pattern only.
    shared: Arc<SpdSymbolic>,
    l_values: Vec<f64>,
    /// Lower triangle of the permuted matrix, in `shared.lower` order.
    lower_values: Vec<f64>,
    /// Right-hand side in the permuted order.
    permuted_rhs: Vec<f64>,
    scratch: MemBuffer,
    factorized: bool,
}

/// The pattern-only part of an [`SpdSolver`].
struct SpdSymbolic {
    /// Lower triangle of P A P^T (P: the fill-reducing ordering), sorted rows.
    lower: SymbolicSparseColMat<usize>,
    /// For each value of `lower`, its index in the caller's full-storage values.
    source: Vec<usize>,
    /// `perm[i]`: the original unknown at permuted position i.
    perm: Vec<usize>,
    symbolic: SymbolicCholesky<usize>,
}

/// A clone shares the symbolic analysis (no new ordering or elimination tree) and owns fresh
/// numeric storage and scratch, unfactorised.
impl Clone for SpdSolver {
    fn clone(&self) -> Self {
        SpdSolver::from_symbolic(self.shared.clone())
    }
}

impl std::fmt::Debug for SpdSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpdSolver")
            .field("n", &self.shared.perm.len())
            .field("factor_nnz", &self.l_values.len())
            .finish()
    }
}

/// The matrix was not positive definite (a modelling or parameter error, not bad input).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NotPositiveDefinite;

impl SpdSolver {
    /// Symbolic analysis (AMD ordering, supernodes) of pattern `p`; unfactorised until
    /// [`SpdSolver::factorize`].
    pub fn new(p: &Pattern) -> SpdSolver {
        let full =
            SymbolicSparseColMat::new_checked(p.n, p.n, p.col_ptr.clone(), None, p.row_idx.clone());
        let params = CholeskySymbolicParams {
            // Measured on this model: supernodal 0.57 ms vs simplicial 1.2 ms per factorisation.
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
            ..Default::default()
        };
        let amd =
            factorize_symbolic_cholesky(full.as_ref(), Side::Lower, SymmetricOrdering::Amd, params)
                .expect("symbolic Cholesky of a valid pattern");
        let (perm, inverse): (Vec<usize>, Vec<usize>) = match amd.perm() {
            Some(perm) => {
                let (fwd, inv) = perm.arrays();
                (fwd.to_vec(), inv.to_vec())
            }
            None => ((0..p.n).collect(), (0..p.n).collect()),
        };
        // The permuted matrix: full pattern (for the symbolic analysis) and its lower
        // triangle with the source index of each value (for the numeric one).
        let mut full_cols: Vec<Vec<usize>> = vec![Vec::new(); p.n];
        let mut lower_cols: Vec<Vec<(usize, usize)>> = vec![Vec::new(); p.n];
        for c in 0..p.n {
            for k in p.col_ptr[c]..p.col_ptr[c + 1] {
                let (i, j) = (inverse[p.row_idx[k]], inverse[c]);
                full_cols[j].push(i);
                if i >= j {
                    lower_cols[j].push((i, k));
                }
            }
        }
        let csc = |cols: Vec<Vec<usize>>| {
            let mut col_ptr = vec![0];
            let mut row_idx = Vec::new();
            for mut col in cols {
                col.sort_unstable();
                row_idx.extend(col);
                col_ptr.push(row_idx.len());
            }
            SymbolicSparseColMat::new_checked(p.n, p.n, col_ptr, None, row_idx)
        };
        let mut source = Vec::new();
        let lower_rows: Vec<Vec<usize>> = lower_cols
            .into_iter()
            .map(|mut col| {
                col.sort_unstable();
                source.extend(col.iter().map(|&(_, k)| k));
                col.into_iter().map(|(i, _)| i).collect()
            })
            .collect();
        let permuted_full = csc(full_cols);
        let symbolic = factorize_symbolic_cholesky(
            permuted_full.as_ref(),
            Side::Lower,
            SymmetricOrdering::Identity,
            params,
        )
        .expect("symbolic Cholesky of a valid pattern");
        Self::from_symbolic(Arc::new(SpdSymbolic {
            lower: csc(lower_rows),
            source,
            perm,
            symbolic,
        }))
    }

    fn from_symbolic(shared: Arc<SpdSymbolic>) -> SpdSolver {
        let symbolic = &shared.symbolic;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]);
        SpdSolver {
            l_values: vec![0.0; symbolic.len_val()],
            lower_values: vec![0.0; shared.source.len()],
            permuted_rhs: vec![0.0; shared.perm.len()],
            scratch: MemBuffer::new(req),
            factorized: false,
            shared,
        }
    }

    /// A copy that keeps the current factorisation (a plain clone starts unfactorised).
    pub fn clone_factorized(&self) -> SpdSolver {
        let mut copy = self.clone();
        copy.l_values.copy_from_slice(&self.l_values);
        copy.factorized = self.factorized;
        copy
    }

    /// Numeric factorisation of the matrix with the given values (lower triangle is read).
    pub fn factorize(&mut self, a: &MatrixValues) -> Result<(), NotPositiveDefinite> {
        let shared = &*self.shared;
        for (v, &k) in self.lower_values.iter_mut().zip(&shared.source) {
            *v = a.values[k];
        }
        let mat = SparseColMatRef::new(shared.lower.as_ref(), &self.lower_values);
        let stack = MemStack::new(&mut self.scratch);
        let r = shared.symbolic.factorize_numeric_llt(
            &mut self.l_values,
            mat,
            Side::Lower,
            LltRegularization::default(),
            Par::Seq,
            stack,
            Default::default(),
        );
        self.factorized = r.is_ok();
        r.map(|_| ()).map_err(|_| NotPositiveDefinite)
    }

    /// Solve A x = b in place with the last factorisation.
    pub fn solve_in_place(&mut self, b: &mut [f64]) {
        debug_assert!(self.factorized);
        let shared = &*self.shared;
        let n = b.len();
        for (y, &i) in self.permuted_rhs.iter_mut().zip(&shared.perm) {
            *y = b[i];
        }
        let llt = LltRef::new(&shared.symbolic, &self.l_values);
        let stack = MemStack::new(&mut self.scratch);
        llt.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(&mut self.permuted_rhs, n, 1),
            Par::Seq,
            stack,
        );
        for (y, &i) in self.permuted_rhs.iter().zip(&shared.perm) {
            b[i] = *y;
        }
    }

    /// Number of stored values of the Cholesky factor (fill-in diagnostics).
    pub fn factor_nnz(&self) -> usize {
        self.l_values.len()
    }
}
