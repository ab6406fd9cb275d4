//! Which MAPs go into a codebook.
//!
//! ## Sequence
//! The uniform part is a **Sobol sequence** (Gray-code order, 32-bit) with the direction
//! numbers of Joe & Kuo (2008, file `new-joe-kuo-6.21201`, dimensions 1-32), randomised by a
//! seeded **linear matrix scramble** (Matoušek: a random lower-triangular binary matrix with unit
//! diagonal per dimension) followed by a seeded **digital shift** (XOR). Both preserve the
//! (t, m, s)-net structure of the sequence; the seed only changes which randomisation is used.
//! At most [`MAX_DIMENSIONS`] muscles are supported.
//!
//! Point `u` of the sequence is computed directly from `u` (XOR of the direction numbers
//! selected by the bits of `gray(u)`), without running through the previous points, so entry
//! `k`'s MAP depends only on `(seed, k, N, spec)`, never on sharding or thread count.
//!
//! ## Speech centres
//! A fraction `f` of the `N` entries (`round(f·N)`) is drawn in balls around given "speech"
//! centre MAPs. These entries are spread evenly through the index range: entry `k` is a ball
//! entry when `floor((k+1)·B/N) > floor(k·B/N)` (`B` = ball entries), so every shard gets its
//! share. Ball entry number `b` uses centre `b mod n_centres` and a point uniform in the ball of
//! radius `radius` (activation units) around it, from a counter-based generator keyed by
//! `(seed, k)`; coordinates are clamped to the muscle's range. The other entries take Sobol
//! points `0, 1, 2, ...` in index order.
//!
//! ## Antagonist rule
//! Applied last to every entry, see [`apply_antagonist_rule`].

use super::{fnv1a64, CodebookError, EntryLayout};
use serde::{Deserialize, Serialize};

/// Largest number of muscles (Sobol dimensions) supported.
pub const MAX_DIMENSIONS: usize = 32;

/// Joe-Kuo direction numbers, dimensions 2..=32: (degree s, coefficients a, initial m_1..m_s).
/// Dimension 1 is the van der Corput sequence (all m_k = 1).
const JOE_KUO: [(u32, u32, &[u32]); 31] = [
    (1, 0, &[1]),
    (2, 1, &[1, 3]),
    (3, 1, &[1, 3, 1]),
    (3, 2, &[1, 1, 1]),
    (4, 1, &[1, 1, 3, 3]),
    (4, 4, &[1, 3, 5, 13]),
    (5, 2, &[1, 1, 5, 5, 17]),
    (5, 4, &[1, 1, 5, 5, 5]),
    (5, 7, &[1, 1, 7, 11, 19]),
    (5, 11, &[1, 1, 5, 1, 1]),
    (5, 13, &[1, 1, 1, 3, 11]),
    (5, 14, &[1, 3, 5, 5, 31]),
    (6, 1, &[1, 3, 3, 9, 7, 49]),
    (6, 13, &[1, 1, 1, 15, 21, 21]),
    (6, 16, &[1, 3, 1, 13, 27, 49]),
    (6, 19, &[1, 1, 1, 15, 7, 5]),
    (6, 22, &[1, 3, 1, 15, 13, 25]),
    (6, 25, &[1, 1, 5, 5, 19, 61]),
    (7, 1, &[1, 3, 7, 11, 23, 15, 103]),
    (7, 4, &[1, 3, 7, 13, 13, 15, 69]),
    (7, 7, &[1, 1, 3, 13, 7, 35, 63]),
    (7, 8, &[1, 3, 5, 9, 1, 25, 53]),
    (7, 14, &[1, 3, 1, 13, 9, 35, 107]),
    (7, 19, &[1, 3, 1, 5, 27, 61, 31]),
    (7, 21, &[1, 1, 5, 11, 19, 41, 61]),
    (7, 28, &[1, 3, 5, 3, 3, 13, 69]),
    (7, 31, &[1, 1, 7, 13, 1, 19, 1]),
    (7, 32, &[1, 3, 7, 5, 13, 19, 59]),
    (7, 37, &[1, 1, 3, 9, 25, 29, 41]),
    (7, 41, &[1, 3, 5, 13, 23, 1, 55]),
    (7, 42, &[1, 3, 7, 3, 13, 59, 17]),
];

/// The 32 direction numbers (as 32-bit binary fractions) of Sobol dimension `dim` (0-based).
pub fn sobol_directions(dim: usize) -> Option<[u32; 32]> {
    let mut v = [0u32; 32];
    if dim == 0 {
        for (i, vi) in v.iter_mut().enumerate() {
            *vi = 1u32 << (31 - i);
        }
        return Some(v);
    }
    let (s, a, m) = *JOE_KUO.get(dim - 1)?;
    let s = s as usize;
    for i in 0..s.min(32) {
        v[i] = m[i] << (31 - i);
    }
    for i in s..32 {
        let mut x = v[i - s] ^ (v[i - s] >> s);
        for k in 1..s {
            if (a >> (s - 1 - k)) & 1 == 1 {
                x ^= v[i - k];
            }
        }
        v[i] = x;
    }
    Some(v)
}

/// Unscrambled Sobol point `index` (Gray-code order) in dimension `dim`, as a 32-bit fraction.
pub fn sobol_bits(directions: &[u32; 32], index: u32) -> u32 {
    let mut g = index ^ (index >> 1);
    let mut x = 0u32;
    let mut b = 0;
    while g != 0 {
        if g & 1 == 1 {
            x ^= directions[b];
        }
        g >>= 1;
        b += 1;
    }
    x
}

/// SplitMix64 finaliser: a good 64-bit mixing function.
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A small counter-based pseudo-random generator (SplitMix64). Deterministic and portable.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator whose sequence is fixed by `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64 { state: seed }
    }
    /// A generator keyed by several words (e.g. seed, stream, index).
    pub fn keyed(seed: u64, stream: u64, index: u64) -> Self {
        SplitMix64::new(mix64(seed ^ mix64(stream ^ mix64(index))))
    }
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1) with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    /// Standard normal (Box-Muller).
    pub fn next_gaussian(&mut self) -> f64 {
        let u1 = 1.0 - self.next_f64(); // (0, 1]
        let u2 = self.next_f64();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// The antagonist rule of the control strategy: for each pair `(i, j)` the smaller of the two
/// activations is set to 0 (no co-contraction of antagonists). On a tie the second muscle `j`
/// is set to 0. Pairs are applied in the order given (a muscle in several pairs is compared
/// with its current value). Indices out of range are ignored (check them with
/// [`SamplingSpec::validate`]).
pub fn apply_antagonist_rule(map: &mut [f64], pairs: &[(usize, usize)]) {
    for &(i, j) in pairs {
        if i >= map.len() || j >= map.len() || i == j {
            continue;
        }
        if map[i] < map[j] {
            map[i] = 0.0;
        } else {
            map[j] = 0.0;
        }
    }
}

/// Extra sampling around "speech" MAPs (e.g. vowel targets).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SpeechCentres {
    /// Centre MAPs, each with one activation per muscle.
    pub maps: Vec<Vec<f64>>,
    /// Fraction of all entries drawn around the centres, in [0, 1]. 0 disables.
    pub fraction: f64,
    /// Ball radius in activation units (Euclidean in MAP space).
    pub radius: f64,
}

/// Everything that decides the MAPs of a codebook (with the seed and N).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SamplingSpec {
    /// Per-muscle activation range `[lo, hi]`, `0 <= lo <= hi <= 1`, in layout order.
    pub ranges: Vec<[f64; 2]>,
    /// Antagonist pairs of muscle indices, see [`apply_antagonist_rule`].
    pub antagonists: Vec<(usize, usize)>,
    /// Denser sampling near speech targets.
    pub centres: SpeechCentres,
}

impl SamplingSpec {
    /// Full range [0, 1] for every muscle, no antagonists, no centres.
    pub fn uniform(n_muscles: usize) -> Self {
        SamplingSpec {
            ranges: vec![[0.0, 1.0]; n_muscles],
            antagonists: Vec::new(),
            centres: SpeechCentres::default(),
        }
    }

    /// Antagonist pairs given by muscle names, resolved against a layout.
    pub fn with_antagonists_by_name(
        mut self,
        layout: &EntryLayout,
        pairs: &[(&str, &str)],
    ) -> Result<Self, CodebookError> {
        for &(a, b) in pairs {
            let find = |n: &str| {
                layout.muscle_index(n).ok_or_else(|| {
                    CodebookError::Spec(format!("unknown muscle {n:?} in antagonist pair"))
                })
            };
            self.antagonists.push((find(a)?, find(b)?));
        }
        Ok(self)
    }

    /// Check the specification against a number of muscles.
    pub fn validate(&self, n_muscles: usize) -> Result<(), CodebookError> {
        let err = |m: String| Err(CodebookError::Spec(m));
        if self.ranges.len() != n_muscles {
            return err(format!(
                "{} activation ranges for {} muscles",
                self.ranges.len(),
                n_muscles
            ));
        }
        if n_muscles == 0 || n_muscles > MAX_DIMENSIONS {
            return err(format!(
                "{n_muscles} muscles: between 1 and {MAX_DIMENSIONS} are supported"
            ));
        }
        for (i, r) in self.ranges.iter().enumerate() {
            if !(r[0].is_finite() && r[1].is_finite() && 0.0 <= r[0] && r[0] <= r[1] && r[1] <= 1.0)
            {
                return err(format!(
                    "range of muscle {i} is {r:?}, need 0 <= lo <= hi <= 1"
                ));
            }
        }
        for &(i, j) in &self.antagonists {
            if i >= n_muscles || j >= n_muscles || i == j {
                return err(format!(
                    "antagonist pair ({i}, {j}) is not two distinct muscles"
                ));
            }
        }
        let c = &self.centres;
        if !(c.fraction.is_finite() && (0.0..=1.0).contains(&c.fraction)) {
            return err(format!("centre fraction {} not in [0, 1]", c.fraction));
        }
        if c.fraction > 0.0 {
            if c.maps.is_empty() {
                return err("centre fraction > 0 but no centre MAPs".into());
            }
            if !(c.radius.is_finite() && c.radius >= 0.0) {
                return err(format!("centre radius {} must be >= 0", c.radius));
            }
        }
        for (k, m) in c.maps.iter().enumerate() {
            if m.len() != n_muscles || m.iter().any(|v| !v.is_finite()) {
                return err(format!(
                    "centre MAP {k} needs {n_muscles} finite activations"
                ));
            }
        }
        Ok(())
    }

    /// A stable 64-bit hash of the specification (stored in codebook files).
    pub fn hash(&self) -> u64 {
        let mut b = Vec::new();
        b.extend_from_slice(b"vtinv-sampling-spec-1");
        b.extend_from_slice(&(self.ranges.len() as u64).to_le_bytes());
        for r in &self.ranges {
            b.extend_from_slice(&r[0].to_bits().to_le_bytes());
            b.extend_from_slice(&r[1].to_bits().to_le_bytes());
        }
        b.extend_from_slice(&(self.antagonists.len() as u64).to_le_bytes());
        for &(i, j) in &self.antagonists {
            b.extend_from_slice(&(i as u64).to_le_bytes());
            b.extend_from_slice(&(j as u64).to_le_bytes());
        }
        let c = &self.centres;
        b.extend_from_slice(&c.fraction.to_bits().to_le_bytes());
        b.extend_from_slice(&c.radius.to_bits().to_le_bytes());
        b.extend_from_slice(&(c.maps.len() as u64).to_le_bytes());
        for m in &c.maps {
            for v in m {
                b.extend_from_slice(&v.to_bits().to_le_bytes());
            }
        }
        fnv1a64(&b)
    }
}

/// Stream identifiers of the seeded generators.
const STREAM_SCRAMBLE: u64 = 0x5343_5241_4d42_4c45;
const STREAM_BALL: u64 = 0x4241_4c4c;

/// MAP generator for one `(spec, seed, N)`: precomputes the scrambled direction numbers.
#[derive(Debug, Clone)]
pub struct Sampler {
    spec: SamplingSpec,
    seed: u64,
    n_total: u64,
    n_ball: u64,
    dirs: Vec<[u32; 32]>,
    shift: Vec<u32>,
}

impl Sampler {
    /// Validates the specification; `n_total` is at most 2^32 entries.
    pub fn new(spec: &SamplingSpec, seed: u64, n_total: u64) -> Result<Self, CodebookError> {
        let d = spec.ranges.len();
        spec.validate(d)?;
        if n_total == 0 || n_total > u32::MAX as u64 {
            return Err(CodebookError::Spec(format!(
                "{n_total} entries: between 1 and {} are supported",
                u32::MAX
            )));
        }
        let mut dirs = Vec::with_capacity(d);
        let mut shift = Vec::with_capacity(d);
        for j in 0..d {
            let raw = sobol_directions(j).ok_or_else(|| {
                CodebookError::Spec(format!("no Sobol direction numbers for dimension {j}"))
            })?;
            let mut rng = SplitMix64::keyed(seed, STREAM_SCRAMBLE, j as u64);
            // Row r (output bit of weight 2^-(r+1), i.e. bit position 31-r) of the lower
            // triangular matrix: the diagonal bit plus random bits of higher positions.
            let mut rows = [0u32; 32];
            for (r, row) in rows.iter_mut().enumerate() {
                let p = 31 - r as u32;
                let above: u32 = (!((1u64 << (p + 1)) - 1)) as u32;
                *row = (1u32 << p) | (rng.next_u64() as u32 & above);
            }
            let mut scrambled = [0u32; 32];
            for (b, v) in raw.iter().enumerate() {
                let mut y = 0u32;
                for (r, row) in rows.iter().enumerate() {
                    if (row & v).count_ones() & 1 == 1 {
                        y |= 1u32 << (31 - r);
                    }
                }
                scrambled[b] = y;
            }
            dirs.push(scrambled);
            shift.push(rng.next_u64() as u32);
        }
        let c = &spec.centres;
        let n_ball = if c.fraction > 0.0 && !c.maps.is_empty() {
            ((c.fraction * n_total as f64).round() as u64).min(n_total)
        } else {
            0
        };
        Ok(Sampler {
            spec: spec.clone(),
            seed,
            n_total,
            n_ball,
            dirs,
            shift,
        })
    }

    /// Number of muscles.
    pub fn dimensions(&self) -> usize {
        self.dirs.len()
    }

    /// Number of entries drawn around speech centres.
    pub fn ball_entries(&self) -> u64 {
        self.n_ball
    }

    /// Scrambled Sobol point `index` in [0, 1)^d (cell midpoints of the 32-bit grid).
    pub fn sobol_point(&self, index: u32, out: &mut [f64]) {
        for (j, o) in out.iter_mut().enumerate().take(self.dirs.len()) {
            let x = sobol_bits(&self.dirs[j], index) ^ self.shift[j];
            *o = (x as f64 + 0.5) * (1.0 / 4_294_967_296.0);
        }
    }

    /// Whether entry `k` is drawn around a speech centre, and its number in its group.
    fn classify(&self, k: u64) -> (bool, u64) {
        let n = self.n_total as u128;
        let b = self.n_ball as u128;
        let before = (k as u128 * b / n) as u64;
        let after = ((k as u128 + 1) * b / n) as u64;
        if after > before {
            (true, before)
        } else {
            (false, k - before)
        }
    }

    /// The MAP of entry `k` (`k < N`), after clamping and the antagonist rule.
    pub fn map(&self, k: u64) -> Vec<f64> {
        let d = self.dirs.len();
        let mut m = vec![0.0; d];
        let (ball, idx) = self.classify(k);
        let ranges = &self.spec.ranges;
        if ball {
            let c = &self.spec.centres;
            let centre = &c.maps[(idx % c.maps.len() as u64) as usize];
            let mut rng = SplitMix64::keyed(self.seed, STREAM_BALL, k);
            let mut norm2 = 0.0;
            for v in m.iter_mut() {
                *v = rng.next_gaussian();
                norm2 += *v * *v;
            }
            let norm = norm2.sqrt();
            let radius = c.radius * rng.next_f64().powf(1.0 / d as f64);
            for (j, v) in m.iter_mut().enumerate() {
                let dir = if norm > 0.0 { *v / norm } else { 0.0 };
                *v = (centre[j] + radius * dir).clamp(ranges[j][0], ranges[j][1]);
            }
        } else {
            self.sobol_point(idx as u32, &mut m);
            for (j, v) in m.iter_mut().enumerate() {
                *v = ranges[j][0] + *v * (ranges[j][1] - ranges[j][0]);
            }
        }
        apply_antagonist_rule(&mut m, &self.spec.antagonists);
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unscrambled_sobol_matches_reference_points() {
        // First points of the 3-dimensional Joe-Kuo Sobol sequence.
        let expected = [
            [0.0, 0.0, 0.0],
            [0.5, 0.5, 0.5],
            [0.75, 0.25, 0.25],
            [0.25, 0.75, 0.75],
            [0.375, 0.375, 0.625],
            [0.875, 0.875, 0.125],
            [0.625, 0.125, 0.875],
            [0.125, 0.625, 0.375],
            [0.1875, 0.3125, 0.9375],
            [0.6875, 0.8125, 0.4375],
        ];
        let dirs: Vec<_> = (0..3).map(|d| sobol_directions(d).unwrap()).collect();
        for (i, e) in expected.iter().enumerate() {
            for d in 0..3 {
                let x = sobol_bits(&dirs[d], i as u32) as f64 / 4_294_967_296.0;
                assert_eq!(x, e[d], "point {i} dim {d}");
            }
        }
    }

    #[test]
    fn direction_numbers_are_valid() {
        for d in 0..MAX_DIMENSIONS {
            let v = sobol_directions(d).unwrap();
            for (i, vi) in v.iter().enumerate() {
                // m_i odd: the lowest set bit of v_i has weight 2^-(i+1).
                assert_eq!(vi.trailing_zeros(), 31 - i as u32, "dim {d} direction {i}");
            }
        }
        assert!(sobol_directions(MAX_DIMENSIONS).is_none());
    }

    #[test]
    fn scrambled_points_are_stratified() {
        // Every 1-D projection of the first 2^m points hits each of the 2^m intervals once, and
        // the 2-D projection of dimensions (0, 1) is a (0, m, 2)-net.
        let spec = SamplingSpec::uniform(MAX_DIMENSIONS);
        let s = Sampler::new(&spec, 12345, 1 << 10).unwrap();
        let m = 8;
        let n = 1usize << m;
        let mut hits = vec![vec![0u32; n]; MAX_DIMENSIONS];
        let mut cells = vec![0u32; n];
        let mut p = vec![0.0; MAX_DIMENSIONS];
        for i in 0..n {
            s.sobol_point(i as u32, &mut p);
            for d in 0..MAX_DIMENSIONS {
                hits[d][(p[d] * n as f64) as usize] += 1;
            }
            let cx = (p[0] * 16.0) as usize;
            let cy = (p[1] * 16.0) as usize;
            cells[cx * 16 + cy] += 1;
        }
        for (d, h) in hits.iter().enumerate() {
            assert!(h.iter().all(|&c| c == 1), "dimension {d}");
        }
        assert!(cells.iter().all(|&h| h == 1));
    }

    #[test]
    fn antagonist_rule_zeroes_smaller() {
        let mut m = vec![0.2, 0.7, 0.5, 0.5];
        apply_antagonist_rule(&mut m, &[(0, 1), (2, 3)]);
        assert_eq!(m, vec![0.0, 0.7, 0.5, 0.0]);
    }

    #[test]
    fn ball_entries_spread_and_counted() {
        let mut spec = SamplingSpec::uniform(3);
        spec.centres = SpeechCentres {
            maps: vec![vec![0.5, 0.5, 0.5]],
            fraction: 0.25,
            radius: 0.1,
        };
        let s = Sampler::new(&spec, 1, 1000).unwrap();
        let mut ball = 0;
        for k in 0..1000 {
            let (b, _) = s.classify(k);
            if b {
                ball += 1;
                let m = s.map(k);
                let r: f64 = m.iter().map(|v| (v - 0.5) * (v - 0.5)).sum::<f64>().sqrt();
                assert!(r <= 0.1 + 1e-12);
            }
        }
        assert_eq!(ball, 250);
        assert_eq!(s.ball_entries(), 250);
    }
}
