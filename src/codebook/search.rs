//! Nearest-neighbour search of codebook entries in a normalised formant space.
//!
//! ## Formant space
//! An entry (or a measured frame) with formants F1-F3 (Hz) maps to the point
//! `(w1·z(F1), w2·z(F2), w3·z(F3))` where `z` is the **Bark** scale of Traunmüller (1990),
//! `z(f) = 26.81·f / (1960 + f) − 0.53`, or the natural logarithm `ln(f / 1 Hz)` with
//! [`FormantScale::Log`]. Default weights are `(1, 1, 0.5)`: F3 counts half, as it is measured
//! less reliably and varies less with articulation. Distances are Euclidean in this space
//! (Bark with the default scale).
//!
//! ## k-d tree
//! [`KdTree`] is a static tree over points in `D` dimensions: each node splits its points at the
//! median of the dimension of largest spread (ties ordered by point index, so the tree is
//! deterministic), leaves hold up to [`LEAF_SIZE`] points. [`KdTree::knn`] returns the `k`
//! nearest points ordered by `(distance, index)`: equal distances are broken by the smaller
//! index, exactly as [`brute_force_knn`], the test reference.

use super::{Codebook, CodebookError};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Maximum points per leaf.
pub const LEAF_SIZE: usize = 12;

/// Frequency scale of the formant space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FormantScale {
    /// Traunmüller's Bark.
    Bark,
    /// Natural log of the frequency in Hz.
    Log,
}

/// The normalised formant space used for search.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FormantSpace {
    /// Frequency scale of each axis (Bark by default).
    pub scale: FormantScale,
    /// Weights of F1, F2, F3.
    pub weights: [f64; 3],
}

impl Default for FormantSpace {
    fn default() -> Self {
        FormantSpace {
            scale: FormantScale::Bark,
            weights: [1.0, 1.0, 0.5],
        }
    }
}

/// Traunmüller's Bark of a frequency in Hz.
pub fn bark(f_hz: f64) -> f64 {
    26.81 * f_hz / (1960.0 + f_hz) - 0.53
}

impl FormantSpace {
    /// The point of F1-F3 (Hz); `None` unless all three are finite and positive.
    pub fn point(&self, f_hz: [f64; 3]) -> Option<[f64; 3]> {
        let mut p = [0.0; 3];
        for i in 0..3 {
            let f = f_hz[i];
            if !(f.is_finite() && f > 0.0) {
                return None;
            }
            let z = match self.scale {
                FormantScale::Bark => bark(f),
                FormantScale::Log => f.ln(),
            };
            p[i] = self.weights[i] * z;
        }
        Some(p)
    }
}

#[inline]
fn dist2<const D: usize>(a: &[f64; D], b: &[f64; D]) -> f64 {
    let mut s = 0.0;
    for i in 0..D {
        let d = a[i] - b[i];
        s += d * d;
    }
    s
}

/// Reference k-NN by exhaustive search: the `k` points nearest to `query`, as
/// `(index, distance)` ordered by distance then index. Non-finite points are skipped.
pub fn brute_force_knn<const D: usize>(
    points: &[[f64; D]],
    query: &[f64; D],
    k: usize,
) -> Vec<(usize, f64)> {
    let mut all: Vec<(f64, usize)> = points
        .iter()
        .enumerate()
        .filter(|(_, p)| p.iter().all(|v| v.is_finite()))
        .map(|(i, p)| (dist2(query, p), i))
        .collect();
    let cmp = |a: &(f64, usize), b: &(f64, usize)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
    if k < all.len() {
        all.select_nth_unstable_by(k, cmp);
        all.truncate(k);
    }
    all.sort_by(cmp);
    all.into_iter().map(|(d2, i)| (i, d2.sqrt())).collect()
}

#[derive(Debug, Clone, Copy)]
struct Item<const D: usize> {
    p: [f64; D],
    id: u32,
}

#[derive(Debug, Clone, Copy)]
struct Node {
    start: u32,
    end: u32,
    /// Child node indices; `u32::MAX` for a leaf.
    left: u32,
    right: u32,
    dim: u32,
    split: f64,
}

/// A static k-d tree over `D`-dimensional points. See the module documentation.
#[derive(Debug, Clone)]
pub struct KdTree<const D: usize> {
    items: Vec<Item<D>>,
    nodes: Vec<Node>,
}

/// The k best candidates so far, sorted by (d2, id).
struct Best {
    k: usize,
    v: Vec<(f64, u32)>,
}

impl Best {
    #[inline]
    fn worst(&self) -> f64 {
        if self.v.len() < self.k {
            f64::INFINITY
        } else {
            self.v[self.k - 1].0
        }
    }
    #[inline]
    fn offer(&mut self, d2: f64, id: u32) {
        if self.v.len() == self.k {
            let last = self.v[self.k - 1];
            if d2 > last.0 || (d2 == last.0 && id > last.1) {
                return;
            }
            self.v.pop();
        }
        let pos = self
            .v
            .partition_point(|&(d, i)| d < d2 || (d == d2 && i < id));
        self.v.insert(pos, (d2, id));
    }
}

impl<const D: usize> KdTree<D> {
    /// Build over `points`; point `i` gets index `i`. Non-finite points are left out.
    /// At most `u32::MAX` points.
    pub fn new(points: &[[f64; D]]) -> Result<Self, CodebookError> {
        if D == 0 {
            return Err(CodebookError::Spec(
                "a k-d tree needs at least one dimension".into(),
            ));
        }
        if points.len() >= u32::MAX as usize {
            return Err(CodebookError::Spec(
                "too many points for the k-d tree".into(),
            ));
        }
        let items: Vec<Item<D>> = points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.iter().all(|v| v.is_finite()))
            .map(|(i, p)| Item {
                p: *p,
                id: i as u32,
            })
            .collect();
        let mut t = KdTree {
            items,
            nodes: Vec::new(),
        };
        if !t.items.is_empty() {
            let n = t.items.len();
            t.build(0, n);
        }
        Ok(t)
    }

    /// Points indexed.
    pub fn len(&self) -> usize {
        self.items.len()
    }
    /// True when the tree holds no points.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    fn build(&mut self, start: usize, end: usize) -> u32 {
        let me = self.nodes.len() as u32;
        self.nodes.push(Node {
            start: start as u32,
            end: end as u32,
            left: u32::MAX,
            right: u32::MAX,
            dim: 0,
            split: 0.0,
        });
        if end - start <= LEAF_SIZE {
            return me;
        }
        let slice = &mut self.items[start..end];
        let mut lo = [f64::INFINITY; D];
        let mut hi = [f64::NEG_INFINITY; D];
        for it in slice.iter() {
            for d in 0..D {
                lo[d] = lo[d].min(it.p[d]);
                hi[d] = hi[d].max(it.p[d]);
            }
        }
        let mut dim = 0;
        for d in 1..D {
            if hi[d] - lo[d] > hi[dim] - lo[dim] {
                dim = d;
            }
        }
        let mid = slice.len() / 2;
        slice.select_nth_unstable_by(mid, |a, b| {
            a.p[dim].total_cmp(&b.p[dim]).then(a.id.cmp(&b.id))
        });
        let split = slice[mid].p[dim];
        let left = self.build(start, start + mid);
        let right = self.build(start + mid, end);
        let n = &mut self.nodes[me as usize];
        n.left = left;
        n.right = right;
        n.dim = dim as u32;
        n.split = split;
        me
    }

    fn search(&self, node: u32, q: &[f64; D], best: &mut Best) {
        let n = self.nodes[node as usize];
        if n.left == u32::MAX {
            for it in &self.items[n.start as usize..n.end as usize] {
                best.offer(dist2(q, &it.p), it.id);
            }
            return;
        }
        let diff = q[n.dim as usize] - n.split;
        let (first, second) = if diff < 0.0 {
            (n.left, n.right)
        } else {
            (n.right, n.left)
        };
        self.search(first, q, best);
        if diff * diff <= best.worst() {
            self.search(second, q, best);
        }
    }

    /// The `k` nearest points to `query` as `(index, distance)`, ordered by distance then
    /// index (identical to [`brute_force_knn`]). Empty for a non-finite query or `k == 0`.
    pub fn knn(&self, query: &[f64; D], k: usize) -> Vec<(usize, f64)> {
        if k == 0 || self.items.is_empty() || !query.iter().all(|v| v.is_finite()) {
            return Vec::new();
        }
        // More neighbours than points is all of them (and `k` sizes a buffer).
        let k = k.min(self.items.len());
        let mut best = Best {
            k,
            v: Vec::with_capacity(k + 1),
        };
        self.search(0, query, &mut best);
        best.v
            .into_iter()
            .map(|(d2, id)| (id as usize, d2.sqrt()))
            .collect()
    }
}

/// k-NN over the valid entries of a codebook in a [`FormantSpace`].
#[derive(Debug, Clone)]
pub struct FormantIndex {
    /// The space the entries were mapped into; queries are mapped the same way.
    pub space: FormantSpace,
    tree: KdTree<3>,
    /// Tree point index -> codebook entry (local index).
    entries: Vec<usize>,
}

impl FormantIndex {
    /// Index the valid entries ([`super::Flags::is_valid`]) with finite positive F1-F3.
    pub fn new(codebook: &Codebook, space: FormantSpace) -> Result<Self, CodebookError> {
        let it = codebook.iter().enumerate().filter_map(|(i, e)| {
            if !e.flags.is_valid() {
                return None;
            }
            let f = [
                e.formants[0] as f64,
                e.formants[1] as f64,
                e.formants[2] as f64,
            ];
            Some((i, f))
        });
        Self::from_formants(space, it)
    }

    /// Index arbitrary `(entry index, [F1, F2, F3] Hz)` pairs (entries with formants that do
    /// not map to the space are skipped). Entry indices should be increasing so that ties break
    /// by entry index.
    pub fn from_formants(
        space: FormantSpace,
        formants: impl IntoIterator<Item = (usize, [f64; 3])>,
    ) -> Result<Self, CodebookError> {
        let mut points = Vec::new();
        let mut entries = Vec::new();
        for (i, f) in formants {
            if let Some(p) = space.point(f) {
                points.push(p);
                entries.push(i);
            }
        }
        let tree = KdTree::new(&points)?;
        Ok(FormantIndex {
            space,
            tree,
            entries,
        })
    }

    /// Entries indexed.
    pub fn len(&self) -> usize {
        self.tree.len()
    }

    /// The codebook entries indexed (local indices), in tree point order.
    pub fn entry_indices(&self) -> &[usize] {
        &self.entries
    }
    /// True when no entry is indexed.
    pub fn is_empty(&self) -> bool {
        self.tree.is_empty()
    }

    /// The `k` entries nearest to formants `f_hz` (F1-F3, Hz), as `(entry index, distance)`
    /// with the distance in the space's unit (Bark by default). Empty if the query does not
    /// map into the space.
    pub fn knn(&self, f_hz: [f64; 3], k: usize) -> Vec<(usize, f64)> {
        match self.space.point(f_hz) {
            Some(q) => self
                .tree
                .knn(&q, k)
                .into_iter()
                .map(|(i, d)| (self.entries[i], d))
                .collect(),
            None => Vec::new(),
        }
    }

    /// [`FormantIndex::knn`] for many queries, in parallel (rayon), results in query order.
    pub fn knn_many(&self, queries: &[[f64; 3]], k: usize) -> Vec<Vec<(usize, f64)>> {
        queries.par_iter().map(|q| self.knn(*q, k)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codebook::sampling::SplitMix64;

    #[test]
    fn kd_equals_brute_force_with_ties() {
        let mut rng = SplitMix64::new(7);
        // Coarse grid values force many equal distances.
        let pts: Vec<[f64; 3]> = (0..3000)
            .map(|_| {
                [
                    (rng.next_f64() * 10.0).floor(),
                    (rng.next_f64() * 10.0).floor(),
                    (rng.next_f64() * 10.0).floor(),
                ]
            })
            .collect();
        let tree = KdTree::new(&pts).unwrap();
        for _ in 0..200 {
            let q = [
                rng.next_f64() * 10.0,
                (rng.next_f64() * 10.0).floor(),
                rng.next_f64() * 10.0,
            ];
            for k in [1, 5, 20] {
                assert_eq!(tree.knn(&q, k), brute_force_knn(&pts, &q, k));
            }
        }
    }
}
