//! Linear prediction (Burg; energy-weighted and masked covariance fits) and polynomial
//! roots: one analysis frame to formant candidates.
//!
//! Conventions: the predictor polynomial is `A(z) = 1 + a1 z^-1 + ... + ap z^-p`; a pole
//! `z = r e^{iθ}` at analysis rate `fs` gives frequency `θ fs / 2π` and -3 dB bandwidth
//! `-ln(r) fs / π` (the bandwidth of a second-order resonator with that pole pair).

use nalgebra::DMatrix;
use rustfft::num_complex::Complex64;

/// Highest polynomial degree the Laguerre root finder handles (LPC order); [`lpc_roots`]
/// solves higher orders, up to [`MAX_LPC_ORDER`], by the companion matrix.
pub const MAX_ROOT_ORDER: usize = 32;

/// Highest LPC order [`burg`] fits and [`lpc_roots`] solves (far above any formant analysis:
/// the settings allow 32). Above it `burg` returns `false` and `lpc_roots` gives no
/// candidates, without allocating for the order.
pub const MAX_LPC_ORDER: usize = 63;

/// One formant candidate of a frame: a complex pole pair of the LPC filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Pole frequency (Hz), `θ fs / 2π`.
    pub frequency_hz: f64,
    /// -3 dB bandwidth (Hz), `-ln(r) fs / π`.
    pub bandwidth_hz: f64,
}

/// Reusable scratch space for [`burg`] and [`lpc_roots`], so the frame loop does not allocate
/// once it has warmed up.
#[derive(Debug, Clone)]
pub struct LpcWorkspace {
    forward: Vec<f64>,
    backward: Vec<f64>,
    coefficients: Vec<f64>,
    previous: Vec<f64>,
    weights: Vec<f64>,
    weighted: Vec<f64>,
    covariance: Vec<f64>,
    /// Runs of non-zero weight of [`masked_lpc`].
    segments: Vec<(usize, usize)>,
    companion: DMatrix<f64>,
    /// Roots of the last polynomial solved, in the order the deflation found them (the
    /// starting points of the next frame's Laguerre iterations), and its degree.
    last_roots: [Complex64; MAX_ROOT_ORDER],
    last_order: usize,
}

impl LpcWorkspace {
    /// Scratch space sized for `order` (capped at [`MAX_LPC_ORDER`]: the buffers grow on
    /// demand, so an absurd order allocates nothing).
    pub fn new(order: usize) -> Self {
        let order = order.min(MAX_LPC_ORDER);
        LpcWorkspace {
            forward: Vec::new(),
            backward: Vec::new(),
            coefficients: vec![0.0; order + 1],
            previous: vec![0.0; order + 1],
            weights: Vec::new(),
            weighted: Vec::new(),
            covariance: Vec::new(),
            segments: Vec::new(),
            companion: DMatrix::zeros(order.max(1), order.max(1)),
            last_roots: [Complex64::new(0.0, 0.0); MAX_ROOT_ORDER],
            last_order: 0,
        }
    }

    /// The coefficients `[1, a1, ..., ap]` of the last successful [`burg`] call.
    pub fn coefficients(&self) -> &[f64] {
        &self.coefficients
    }

    /// Replace the coefficients (e.g. restore a predictor after a failed refit).
    pub fn set_coefficients(&mut self, a: &[f64]) {
        self.coefficients.clear();
        self.coefficients.extend_from_slice(a);
    }
}

/// Burg's method: fit an all-pole model of `order` to `x` (already windowed). Returns `false`
/// (and leaves no usable coefficients) when the frame carries no energy, e.g. digital silence,
/// so silent frames give no candidates instead of NaNs. Also `false` for an order of 0, of
/// at least `x.len()`, or above [`MAX_LPC_ORDER`].
pub fn burg(x: &[f64], order: usize, ws: &mut LpcWorkspace) -> bool {
    let n = x.len();
    ws.coefficients.clear();
    // Checked before the resize: an absurd order must not allocate.
    if order > MAX_LPC_ORDER {
        ws.coefficients.push(1.0);
        return false;
    }
    ws.coefficients.resize(order + 1, 0.0);
    ws.coefficients[0] = 1.0;
    if n <= order || order == 0 {
        return false;
    }
    // Relative to 1.0 full scale: below ~-300 dB there is nothing to model, and the
    // normalisations below would divide by (almost) zero.
    if !has_energy(x) {
        return false;
    }
    // At stage m, forward[j] is the forward prediction error at sample j+m+1 and backward[j]
    // the backward error at sample j: both arrays are walked upwards with unit stride, so
    // the loops vectorise.
    ws.forward.clear();
    ws.forward.extend_from_slice(&x[1..]);
    ws.backward.clear();
    ws.backward.extend_from_slice(&x[..n - 1]);
    // `previous` holds the prediction coefficients d (x[t] ≈ Σ d_i x[t-1-i]).
    ws.previous.clear();
    ws.previous.resize(order + 1, 0.0);
    let mut d = [0.0f64; MAX_LPC_ORDER + 1];
    let mut d_old = [0.0f64; MAX_LPC_ORDER + 1];
    for m in 0..order {
        let len = n - 1 - m;
        let (f, b) = (&ws.forward[..len], &ws.backward[..len]);
        // Four partial sums each: one running sum waits on every addition (the frame's
        // Burg stages were latency-bound); the order of the additions is fixed, so the
        // result is deterministic.
        let mut nums = [0.0f64; 4];
        let mut dens = [0.0f64; 4];
        let fc = f.chunks_exact(4);
        let bc = b.chunks_exact(4);
        let (fr, br) = (fc.remainder(), bc.remainder());
        for (f4, b4) in fc.zip(bc) {
            for l in 0..4 {
                nums[l] += f4[l] * b4[l];
                dens[l] += f4[l] * f4[l] + b4[l] * b4[l];
            }
        }
        for (fk, bk) in fr.iter().zip(br) {
            nums[0] += fk * bk;
            dens[0] += fk * fk + bk * bk;
        }
        let num = (nums[0] + nums[1]) + (nums[2] + nums[3]);
        let den = (dens[0] + dens[1]) + (dens[2] + dens[3]);
        if !(den > 0.0) {
            break;
        }
        let k = 2.0 * num / den;
        d[m] = k;
        for i in 0..m {
            d[i] = d_old[i] - k * d_old[m - 1 - i];
        }
        d_old[..=m].copy_from_slice(&d[..=m]);
        if m + 1 == order {
            break;
        }
        // Next stage: backward[j] -= k forward[j]; forward[j] = forward[j+1] - k backward[j+1]
        // (backward[j+1] not yet updated), for j < len - 1: the forward errors shift down.
        let fw = &mut ws.forward[..len];
        let bw = &mut ws.backward[..len];
        for j in 0..len - 1 {
            let b_next = bw[j + 1];
            bw[j] -= k * fw[j];
            fw[j] = fw[j + 1] - k * b_next;
        }
    }
    for i in 0..order {
        ws.coefficients[i + 1] = -d[i];
    }
    ws.coefficients.iter().all(|c| c.is_finite())
}

/// Whether `Σ x²`, summed in order, is above 1e-30 and finite, mostly without that sum (one
/// chain of dependent additions): the ordered sum of non-negative terms is at least the
/// largest term, and at most `n` times it (to rounding), so a largest square above 1e-30
/// and far below overflow decides it exactly; the sum decides the rest.
fn has_energy(x: &[f64]) -> bool {
    let (mut peak, mut total) = ([0.0f64; 4], [0.0f64; 4]);
    let chunks = x.chunks_exact(4);
    for &v in chunks.remainder() {
        peak[0] = peak[0].max(v * v);
        total[0] += v * v;
    }
    for c in chunks {
        for l in 0..4 {
            peak[l] = peak[l].max(c[l] * c[l]);
            total[l] += c[l] * c[l];
        }
    }
    // `total` finite: no square is NaN or infinite (`max` would skip a NaN).
    let peak = peak.iter().copied().fold(0.0f64, f64::max);
    let finite = ((total[0] + total[1]) + (total[2] + total[3])).is_finite();
    if finite && peak > 1e-30 && peak * (x.len() as f64) < 1e300 {
        return true;
    }
    let energy: f64 = x.iter().map(|v| v * v).sum();
    energy > 1e-30 && energy.is_finite()
}

/// Highest order [`weighted_lpc`] handles.
pub const WLP_MAX_ORDER: usize = 31;

/// Weighted linear prediction (Ma, Kamp & Willems 1993; Magi et al. 2009): the covariance
/// method with each squared prediction error weighted by the short-time energy of the `m`
/// samples before it, `w[t] = Σ_{k=1..m} x[t-k]²` (plus a tiny floor). On voiced speech the
/// weight peaks just after each glottal closure, where the signal is the free response of
/// the tract, so the fit leans on the closed phases: far less pull of F1 towards a
/// harmonic and less bias from the source spectrum than Burg or the autocorrelation method.
/// The predictor is not guaranteed minimum phase; [`lpc_roots`] reflects any root outside
/// the unit circle. Returns `false` (no usable coefficients) on an empty frame or a singular
/// system, like [`burg`].
pub fn weighted_lpc(x: &[f64], order: usize, m: usize, ws: &mut LpcWorkspace) -> bool {
    let n = x.len();
    let p = order;
    ws.coefficients.clear();
    // Clamped: an absurd order (refused below) must not allocate.
    ws.coefficients.resize(p.min(MAX_LPC_ORDER) + 1, 0.0);
    ws.coefficients[0] = 1.0;
    let start = p.max(m);
    if p == 0 || m == 0 || p > WLP_MAX_ORDER || n <= start + p {
        return false;
    }
    let energy: f64 = x.iter().map(|v| v * v).sum();
    if !(energy > 1e-30) || !energy.is_finite() {
        return false;
    }
    // Weights for t in start..n (running sum of the m previous squares).
    let floor = 1e-6 * m as f64 * energy / n as f64;
    ws.weights.clear();
    let mut w: f64 = x[start - m..start].iter().map(|v| v * v).sum();
    for t in start..n {
        ws.weights.push(w.max(0.0) + floor);
        w += x[t] * x[t] - x[t - m] * x[t - m];
    }
    // Weighted covariances r[i][j] = Σ_t w[t] x[t-i] x[t-j], 0 <= i <= j <= p.
    let len = n - start;
    // Row-major (p+1)² and p² scratch in the workspace: zeroing fixed 32x32 arrays per
    // frame cost more than the solve.
    let q = p + 1;
    let mut r = std::mem::take(&mut ws.covariance);
    r.clear();
    r.resize(q * q, 0.0);
    let ok = weighted_solve(x, p, start, &[(0, len)], &mut r, ws);
    ws.covariance = r;
    ok
}

/// Covariance-method linear prediction with given per-sample weights: minimises
/// `Σ_t weights[t] e[t]²` over `t` in `order..x.len()` (`weights[t]` for `t < order` is
/// ignored). With weights that select the closed glottal phases this is closed-phase
/// covariance analysis (Wong, Markel & Gray 1979): there the signal is the free response of
/// the tract, so the predictor's poles are the tract's resonances without the pull towards
/// the harmonics. Returns `false` on a singular system, like [`weighted_lpc`].
pub fn masked_lpc(x: &[f64], order: usize, weights: &[f64], ws: &mut LpcWorkspace) -> bool {
    let n = x.len();
    let p = order;
    ws.coefficients.clear();
    // Clamped: an absurd order (refused below) must not allocate.
    ws.coefficients.resize(p.min(MAX_LPC_ORDER) + 1, 0.0);
    ws.coefficients[0] = 1.0;
    if p == 0 || p > WLP_MAX_ORDER || n <= 2 * p || weights.len() != n {
        return false;
    }
    ws.weights.clear();
    ws.weights.extend_from_slice(&weights[p..]);
    // The sums run over the selected samples only (the closed phases are a third of the
    // frame at most): runs of non-zero weight.
    let mut segments = std::mem::take(&mut ws.segments);
    segments.clear();
    let mut run_start = None;
    for (t, &w) in ws.weights.iter().enumerate() {
        match (w != 0.0, run_start) {
            (true, None) => run_start = Some(t),
            (false, Some(a)) => {
                segments.push((a, t));
                run_start = None;
            }
            _ => {}
        }
    }
    if let Some(a) = run_start {
        segments.push((a, ws.weights.len()));
    }
    let q = p + 1;
    let mut r = std::mem::take(&mut ws.covariance);
    r.clear();
    r.resize(q * q, 0.0);
    let ok = weighted_solve(x, p, p, &segments, &mut r, ws);
    ws.covariance = r;
    ws.segments = segments;
    ok
}

/// Weighted covariances `r[i][j] = Σ_t w[t] x[t-i] x[t-j]` (0 <= i <= j <= p) over the
/// sample ranges `segments` (offsets from `start` into `ws.weights`; the weight is zero
/// elsewhere), then the normal equations solved by Cholesky into `ws.coefficients`.
fn weighted_solve(
    x: &[f64],
    p: usize,
    start: usize,
    segments: &[(usize, usize)],
    r: &mut [f64],
    ws: &mut LpcWorkspace,
) -> bool {
    let q = p + 1;
    for i in 0..=p {
        ws.weighted.clear();
        for &(a, b) in segments {
            ws.weighted.extend(
                ws.weights[a..b]
                    .iter()
                    .zip(&x[start - i + a..start - i + b])
                    .map(|(w, v)| w * v),
            );
        }
        // Four columns j at a time: each weighted sample is loaded once for four dot
        // products, and their independent sums overlap (one dot product alone waits on its
        // additions). Each sum is still [`dot4`]'s, in the same order: bitwise the same.
        let mut j = i;
        while j <= p {
            let k = (p + 1 - j).min(4);
            let mut sums = [0.0f64; 4];
            let mut offset = 0;
            for &(a, b) in segments {
                let len = b - a;
                let wx = &ws.weighted[offset..offset + len];
                let col = |jj: usize| &x[start - jj + a..start - jj + b];
                let d: [f64; 4] = match k {
                    4 => dot4_many(wx, [col(j), col(j + 1), col(j + 2), col(j + 3)]),
                    3 => {
                        let [d0, d1] = dot4_many(wx, [col(j), col(j + 1)]);
                        [d0, d1, dot4(wx, col(j + 2)), 0.0]
                    }
                    2 => {
                        let [d0, d1] = dot4_many(wx, [col(j), col(j + 1)]);
                        [d0, d1, 0.0, 0.0]
                    }
                    _ => [dot4(wx, col(j)), 0.0, 0.0, 0.0],
                };
                for (s, v) in sums.iter_mut().zip(d).take(k) {
                    *s += v;
                }
                offset += len;
            }
            r[i * q + j..i * q + j + k].copy_from_slice(&sums[..k]);
            j += k;
        }
    }
    // Solve r[1..=p][1..=p] a = -r[0][1..=p] by Cholesky (the matrix is positive
    // definite unless the frame is degenerate). Cholesky factor L (lower, row-major p x p) of r[1..=p][1..=p], in place of the
    // unused lower triangle of r shifted by one: l(i, j) = r[(i + 1) * q + j] for j <= i.
    let r00 = r[0];
    for i in 0..p {
        for j in 0..=i {
            let mut s = r[(j + 1) * q + i + 1];
            for k in 0..j {
                s -= r[(i + 1) * q + k] * r[(j + 1) * q + k];
            }
            if i == j {
                if !(s > 1e-12 * r00) {
                    return false;
                }
                r[(i + 1) * q + i] = s.sqrt();
            } else {
                r[(i + 1) * q + j] = s / r[(j + 1) * q + j];
            }
        }
    }
    let l = |i: usize, j: usize| r[(i + 1) * q + j];
    let mut y = [0.0f64; WLP_MAX_ORDER];
    for i in 0..p {
        let mut s = -r[i + 1];
        for k in 0..i {
            s -= l(i, k) * y[k];
        }
        y[i] = s / l(i, i);
    }
    for i in (0..p).rev() {
        let mut s = y[i];
        for k in i + 1..p {
            s -= l(k, i) * ws.coefficients[k + 1];
        }
        ws.coefficients[i + 1] = s / l(i, i);
    }
    ws.coefficients.iter().all(|c| c.is_finite())
}

/// [`dot4`] of `a` with each of `b` (each as long as `a`), computed together: the same
/// partial sums in the same order, so each result is bitwise [`dot4`]'s.
#[inline]
fn dot4_many<const K: usize>(a: &[f64], b: [&[f64]; K]) -> [f64; K] {
    // Lanes (0, 1) and (2, 3) of dot4's partial sums as pairs, each pair one multiply-add
    // of two adjacent samples: a grouping across the K sums shuffled more than it computed.
    #[inline(always)]
    fn madd(acc: &mut [f64; 2], x: &[f64], y: &[f64]) {
        let (x, y) = (&x[..2], &y[..2]);
        *acc = [acc[0] + x[0] * y[0], acc[1] + x[1] * y[1]];
    }
    let n = a.len();
    let b = b.map(|v| &v[..n]);
    let chunks = n / 4;
    let mut lo = [[0.0f64; 2]; K];
    let mut hi = [[0.0f64; 2]; K];
    for c in 0..chunks {
        let x = &a[4 * c..4 * c + 4];
        for k in 0..K {
            let y = &b[k][4 * c..4 * c + 4];
            madd(&mut lo[k], &x[..2], &y[..2]);
            madd(&mut hi[k], &x[2..], &y[2..]);
        }
    }
    let mut out = [0.0f64; K];
    for k in 0..K {
        let mut tail = 0.0;
        for (x, y) in a[4 * chunks..].iter().zip(&b[k][4 * chunks..]) {
            tail += x * y;
        }
        out[k] = (lo[k][0] + lo[k][1]) + (hi[k][0] + hi[k][1]) + tail;
    }
    out
}

/// Dot product with four partial sums (vectorises; the order of summation is fixed, so the
/// result is deterministic).
fn dot4(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Roots of the predictor polynomial of the last [`burg`] call, as formant candidates with
/// frequency in `(min_hz, max_hz)`, sorted by frequency. Roots come from Laguerre's method
/// with deflation, each polished on the full polynomial (Praat polishes too); if that fails
/// to converge, from the eigenvalues of the companion matrix (real Schur form, nalgebra).
/// Roots outside the unit circle are reflected inside (`z -> 1/z*`), as Praat does, since
/// only stable poles describe resonances. A predictor of order above [`MAX_LPC_ORDER`] (only
/// possible through [`LpcWorkspace::set_coefficients`]) gives no candidates.
pub fn lpc_roots(
    ws: &mut LpcWorkspace,
    sample_rate_hz: f64,
    min_hz: f64,
    max_hz: f64,
    out: &mut Vec<Candidate>,
) {
    out.clear();
    let a = &ws.coefficients;
    let p = a.len().saturating_sub(1);
    // Trailing zero coefficients are roots at z = 0 (no resonance); drop them.
    let mut order = p;
    while order > 0 && a[order] == 0.0 {
        order -= 1;
    }
    // Above the cap the companion matrix alone would take order² memory.
    if !(2..=MAX_LPC_ORDER).contains(&order) {
        return;
    }
    // Laguerre with deflation and polishing (fast, no allocation); the companion-matrix
    // eigenvalues (nalgebra) are the fallback if it does not converge.
    // Room for the companion matrix's roots above MAX_ROOT_ORDER too.
    let mut roots = [Complex64::new(0.0, 0.0); MAX_LPC_ORDER];
    // Consecutive frames have close polynomials: the previous frame's roots (same degree)
    // are good starting points and save most Laguerre iterations. The result is the same
    // set of roots (each is polished on the full polynomial), and deterministic: the
    // previous frame does not depend on how the input was chunked.
    // Lazy: `last_roots` holds MAX_ROOT_ORDER roots, and `order` may exceed that.
    let warm = (ws.last_order == order).then(|| &ws.last_roots[..order]);
    let found = order <= MAX_ROOT_ORDER && laguerre_roots(&a[..=order], warm, &mut roots[..order]);
    if found {
        ws.last_roots[..order].copy_from_slice(&roots[..order]);
        ws.last_order = order;
    } else {
        ws.last_order = 0;
        if ws.companion.nrows() != order {
            ws.companion = DMatrix::zeros(order, order);
        } else {
            ws.companion.fill(0.0);
        }
        // Companion matrix of z^p + a1 z^(p-1) + ... + ap.
        for j in 0..order {
            ws.companion[(0, j)] = -a[j + 1];
        }
        for i in 1..order {
            ws.companion[(i, i - 1)] = 1.0;
        }
        let Some(eigen) = ws.companion.clone().try_schur(1e-12, 500) else {
            return;
        };
        for (slot, z) in roots.iter_mut().zip(eigen.complex_eigenvalues().iter()) {
            *slot = Complex64::new(z.re, z.im);
        }
    }
    let eigenvalues = &roots[..order];
    let nyquist_scale = sample_rate_hz / (2.0 * std::f64::consts::PI);
    for z in eigenvalues.iter() {
        if z.im <= 0.0 || !z.re.is_finite() || !z.im.is_finite() {
            continue;
        }
        let mut r = z.norm();
        if r > 1.0 {
            r = 1.0 / r;
        }
        if !(r > 0.0) {
            continue;
        }
        let frequency_hz = z.im.atan2(z.re) * nyquist_scale;
        let bandwidth_hz = -r.ln() * sample_rate_hz / std::f64::consts::PI;
        if frequency_hz > min_hz && frequency_hz < max_hz && bandwidth_hz.is_finite() {
            out.push(Candidate {
                frequency_hz,
                bandwidth_hz,
            });
        }
    }
    out.sort_by(|x, y| x.frequency_hz.total_cmp(&y.frequency_hz));
}

/// |re| + |im|: within a factor √2 of the modulus, and without `hypot` (hot loop).
fn l1(z: Complex64) -> f64 {
    z.re.abs() + z.im.abs()
}

/// Principal complex square root, algebraically (`Complex64::sqrt` goes through polar form:
/// `hypot`, `atan2` and `sincos`, which dominated the root finder's profile).
#[inline]
fn csqrt(z: Complex64) -> Complex64 {
    let (a, b) = (z.re, z.im);
    let modulus = (a * a + b * b).sqrt();
    if !modulus.is_finite() || !(modulus > 0.0) {
        return z.sqrt();
    }
    let t = (0.5 * (a.abs() + modulus)).sqrt();
    if a >= 0.0 {
        Complex64::new(t, b / (2.0 * t))
    } else {
        Complex64::new(b.abs() / (2.0 * t), t.copysign(b))
    }
}

/// Horner evaluation of P, P' and P''/2 at `x` and a rounding-error bound of P; `c` real, in
/// ascending powers (an LPC polynomial and its real deflations).
fn eval_poly(c: &[f64], x: Complex64) -> (Complex64, Complex64, Complex64, f64) {
    let deg = c.len() - 1;
    let mut b = Complex64::new(c[deg], 0.0);
    let mut d = Complex64::new(0.0, 0.0);
    let mut f = Complex64::new(0.0, 0.0);
    let abx = l1(x);
    let mut err = c[deg].abs();
    for j in (0..deg).rev() {
        f = x * f + d;
        d = x * d + b;
        b = x * b + c[j];
        err = l1(b) + abx * err;
    }
    (b, d, f, err * f64::EPSILON)
}

/// One root of the real polynomial `c` (ascending powers) by Laguerre's method from `x`.
fn laguerre(c: &[f64], mut x: Complex64) -> Option<Complex64> {
    let m = (c.len() - 1) as f64;
    // Fractional steps every 10 iterations break rare limit cycles.
    const FRACTIONS: [f64; 8] = [0.5, 0.25, 0.75, 0.13, 0.38, 0.62, 0.88, 1.0];
    for iter in 1..=80usize {
        let (b, d, f, err) = eval_poly(c, x);
        if l1(b) <= err {
            return Some(x);
        }
        let g = d / b;
        let g2 = g * g;
        let h = g2 - 2.0 * f / b;
        let sq = csqrt((m - 1.0) * (m * h - g2));
        let (gp, gm) = (g + sq, g - sq);
        let denom = if gp.norm_sqr() >= gm.norm_sqr() {
            gp
        } else {
            gm
        };
        let dx = if denom.norm_sqr() > 0.0 {
            Complex64::new(m, 0.0) / denom
        } else {
            Complex64::from_polar(1.0 + l1(x), iter as f64)
        };
        let x1 = x - dx;
        if x1 == x {
            return Some(x);
        }
        if iter % 10 == 0 {
            x -= dx * FRACTIONS[(iter / 10) % FRACTIONS.len()];
        } else {
            x = x1;
        }
        if !x.re.is_finite() || !x.im.is_finite() {
            return None;
        }
    }
    // Not converged to rounding level; accept only if the residual is still small.
    let (b, _, _, err) = eval_poly(c, x);
    (l1(b) <= 1e3 * err.max(1e-300)).then_some(x)
}

/// Whether a root found by [`laguerre`] is real (its imaginary part is rounding noise).
fn is_real_root(x: Complex64) -> bool {
    x.im.abs() <= 2.0 * f64::EPSILON * x.re.abs()
}

/// All roots of `z^p + a1 z^(p-1) + ... + ap` (`a = [1, a1, ..., ap]`) into `out` (length p):
/// Laguerre on the successively deflated polynomial, each root then polished on the full
/// polynomial. The coefficients are real, so a complex root's conjugate is a root too: it is
/// stored beside it, and the polynomial is deflated by their real quadratic factor, which
/// keeps the deflated polynomial real and halves the searches and the polishing. The
/// deflation step of degree `j` starts from `start[j - 1]` if given (the previous frame's
/// roots, stored in this same layout), else from 0. Returns `false` if any root fails to
/// converge.
fn laguerre_roots(a: &[f64], start: Option<&[Complex64]>, out: &mut [Complex64]) -> bool {
    let p = a.len() - 1;
    if p == 0 || p > MAX_ROOT_ORDER || out.len() != p {
        return false;
    }
    // Ascending powers: c[i] is the coefficient of z^i, i.e. a[p - i].
    let mut full = [0.0f64; MAX_ROOT_ORDER + 1];
    for i in 0..=p {
        full[i] = a[p - i];
    }
    let mut work = full;
    // Slots holding the second member of a conjugate pair (not searched, not polished).
    let mut conjugate = [false; MAX_ROOT_ORDER];
    let mut j = p;
    while j > 0 {
        let guess = start.map_or(Complex64::new(0.0, 0.0), |g| g[j - 1]);
        let Some(mut x) = laguerre(&work[..=j], guess) else {
            return false;
        };
        if j == 1 || is_real_root(x) {
            x.im = 0.0;
            out[j - 1] = x;
            // Synthetic division by (z - x).
            let mut b = work[j];
            for jj in (0..j).rev() {
                let c = work[jj];
                work[jj] = b;
                b = x.re * b + c;
            }
            j -= 1;
        } else {
            out[j - 1] = x;
            out[j - 2] = x.conj();
            conjugate[j - 2] = true;
            // Division by z² - s z - t, s = 2 Re x, t = -|x|²: quotient of degree j - 2 into
            // work[0..=j-2] (the remainder, zero up to rounding, is dropped).
            let s = 2.0 * x.re;
            let t = -x.norm_sqr();
            let mut q = [0.0f64; MAX_ROOT_ORDER + 1];
            q[j - 2] = work[j];
            if j >= 3 {
                q[j - 3] = work[j - 1] + s * q[j - 2];
                for k in (0..j - 3).rev() {
                    q[k] = work[k + 2] + s * q[k + 1] + t * q[k + 2];
                }
            }
            work[..=j - 2].copy_from_slice(&q[..=j - 2]);
            j -= 2;
        }
    }
    for k in 0..p {
        if conjugate[k] {
            continue;
        }
        let Some(mut x) = laguerre(&full[..=p], out[k]) else {
            return false;
        };
        if k >= 1 && conjugate[k - 1] {
            if is_real_root(x) {
                x.im = 0.0;
            }
            out[k - 1] = x.conj();
        }
        out[k] = x;
    }
    true
}

/// Discrete all-pole refinement (El-Jaroudi & Makhoul 1991): refit the predictor of the last
/// [`burg`] call to the spectrum sampled only at the harmonics of F0, minimising the discrete
/// Itakura-Saito distance. LPC on a voiced frame fits the harmonic line spectrum, so a formant
/// between two harmonics is pulled towards the stronger one (errors of 5-15 % in F1 at
/// F0 >= 150 Hz); matching the model to the harmonic peaks removes most of that bias.
///
/// `harmonics`: `(ω, power)` with `ω` in radians per sample. Needs more harmonics than
/// coefficients; otherwise (or if a step fails) the Burg coefficients are kept.
pub fn dap_refine(ws: &mut LpcWorkspace, harmonics: &[(f64, f64)], iterations: usize) {
    let p = ws.coefficients.len().saturating_sub(1);
    let n = harmonics.len();
    if p == 0 || n < p + 3 || p > DAP_MAX_ORDER {
        return;
    }
    let inv_n = 1.0 / n as f64;
    // Autocorrelation of the discrete (harmonic) spectrum.
    let mut r = [0.0f64; DAP_MAX_ORDER + 1];
    for &(w, pw) in harmonics {
        for (i, ri) in r.iter_mut().enumerate().take(p + 1) {
            *ri += pw * (w * i as f64).cos();
        }
    }
    r.iter_mut().for_each(|v| *v *= inv_n);
    if !(r[0] > 0.0) {
        return;
    }
    // Slight diagonal loading keeps the Toeplitz system well conditioned.
    let r0 = r[0] * (1.0 + 1e-9);
    let mut a = [0.0f64; DAP_MAX_ORDER + 1];
    a[..=p].copy_from_slice(&ws.coefficients[..=p]);
    for _ in 0..iterations {
        // h(-i) = (1/N) Σ_m Re(e^{-jω_m i} / A(ω_m)).
        let mut h = [0.0f64; DAP_MAX_ORDER + 1];
        for &(w, _) in harmonics {
            let (mut re, mut im) = (0.0, 0.0);
            for (k, ak) in a.iter().enumerate().take(p + 1) {
                let (s, c) = (w * k as f64).sin_cos();
                re += ak * c;
                im -= ak * s;
            }
            let norm = re * re + im * im;
            if !(norm > 0.0) {
                return;
            }
            // 1 / A = conj(A) / |A|².
            let (ire, iim) = (re / norm, -im / norm);
            for (i, hi) in h.iter_mut().enumerate().take(p + 1) {
                let (s, c) = (w * i as f64).sin_cos();
                // Re((c - j s)(ire + j iim)) = c ire + s iim.
                *hi += c * ire + s * iim;
            }
        }
        // Solve R a' = h (symmetric Toeplitz, (p+1)²) by Gaussian elimination with pivoting.
        let m = p + 1;
        let mut mat = [[0.0f64; DAP_MAX_ORDER + 2]; DAP_MAX_ORDER + 1];
        for i in 0..m {
            for j in 0..m {
                mat[i][j] = if i == j { r0 } else { r[i.abs_diff(j)] };
            }
            mat[i][m] = h[i] * inv_n;
        }
        if !solve_in_place(&mut mat, m) {
            return;
        }
        let lead = mat[0][m];
        if !(lead.abs() > 0.0) || !lead.is_finite() {
            return;
        }
        for i in 0..m {
            a[i] = mat[i][m] / lead;
        }
    }
    if a[..=p].iter().all(|v| v.is_finite()) {
        ws.coefficients[..=p].copy_from_slice(&a[..=p]);
    }
}

/// Highest LPC order [`dap_refine`] handles.
pub const DAP_MAX_ORDER: usize = 20;

fn solve_in_place(mat: &mut [[f64; DAP_MAX_ORDER + 2]; DAP_MAX_ORDER + 1], m: usize) -> bool {
    for col in 0..m {
        let mut piv = col;
        for row in col + 1..m {
            if mat[row][col].abs() > mat[piv][col].abs() {
                piv = row;
            }
        }
        if !(mat[piv][col].abs() > 1e-300) {
            return false;
        }
        mat.swap(col, piv);
        for row in col + 1..m {
            let f = mat[row][col] / mat[col][col];
            if f != 0.0 {
                for k in col..=m {
                    mat[row][k] -= f * mat[col][k];
                }
            }
        }
    }
    for col in (0..m).rev() {
        let mut v = mat[col][m];
        for k in col + 1..m {
            v -= mat[col][k] * mat[k][m];
        }
        mat[col][m] = v / mat[col][col];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn burg_recovers_a_known_resonance() {
        // A single resonator at 1000 Hz, 100 Hz bandwidth, 10 kHz, driven by an impulse train.
        let fs = 10_000.0;
        let (f, bw) = (1000.0f64, 100.0f64);
        let r = (-std::f64::consts::PI * bw / fs).exp();
        let c1 = 2.0 * r * (2.0 * std::f64::consts::PI * f / fs).cos();
        let c2 = -r * r;
        let mut y = vec![0.0; 2000];
        for n in 0..y.len() {
            let e = if n % 100 == 0 { 1.0 } else { 0.0 };
            let y1 = if n >= 1 { y[n - 1] } else { 0.0 };
            let y2 = if n >= 2 { y[n - 2] } else { 0.0 };
            y[n] = e + c1 * y1 + c2 * y2;
        }
        let mut ws = LpcWorkspace::new(2);
        assert!(burg(&y[500..1500], 2, &mut ws));
        let mut out = Vec::new();
        lpc_roots(&mut ws, fs, 50.0, 4950.0, &mut out);
        assert_eq!(out.len(), 1, "{out:?}");
        assert!((out[0].frequency_hz - f).abs() < 5.0, "{out:?}");
        assert!((out[0].bandwidth_hz - bw).abs() < 30.0, "{out:?}");
    }

    /// Two resonators (500 and 1500 Hz) driven by an impulse train at 10 kHz, Gaussian-ish
    /// tapered: weighted LP finds both, and warm-started roots equal cold-started ones.
    #[test]
    fn weighted_lp_recovers_two_resonances_and_warm_roots_match() {
        let fs = 10_000.0;
        let mut y = vec![0.0; 3000];
        let mut x: Vec<f64> = (0..y.len())
            .map(|n| if n % 80 == 0 { 1.0 } else { 0.0 })
            .collect();
        for (f, bw) in [(500.0f64, 60.0f64), (1500.0, 90.0)] {
            let r = (-std::f64::consts::PI * bw / fs).exp();
            let c1 = 2.0 * r * (2.0 * std::f64::consts::PI * f / fs).cos();
            let c2 = -r * r;
            for n in 0..y.len() {
                let y1 = if n >= 1 { y[n - 1] } else { 0.0 };
                let y2 = if n >= 2 { y[n - 2] } else { 0.0 };
                y[n] = x[n] + c1 * y1 + c2 * y2;
            }
            x.copy_from_slice(&y);
        }
        let frame: Vec<f64> = x[1000..1500]
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let u = (i as f64 - 249.5) / 501.0;
                v * (-48.0 * u * u).exp()
            })
            .collect();
        let mut ws = LpcWorkspace::new(4);
        assert!(weighted_lpc(&frame, 4, 25, &mut ws));
        let mut cold = Vec::new();
        lpc_roots(&mut ws, fs, 50.0, 4950.0, &mut cold);
        assert_eq!(cold.len(), 2, "{cold:?}");
        assert!((cold[0].frequency_hz - 500.0).abs() < 10.0, "{cold:?}");
        assert!((cold[1].frequency_hz - 1500.0).abs() < 15.0, "{cold:?}");
        // Same polynomial again: now started from the previous roots.
        let mut warm = Vec::new();
        lpc_roots(&mut ws, fs, 50.0, 4950.0, &mut warm);
        assert_eq!(warm.len(), cold.len());
        for (a, b) in warm.iter().zip(&cold) {
            assert!(
                (a.frequency_hz - b.frequency_hz).abs() < 1e-6,
                "{warm:?} {cold:?}"
            );
            assert!(
                (a.bandwidth_hz - b.bandwidth_hz).abs() < 1e-6,
                "{warm:?} {cold:?}"
            );
        }
        // Degenerate input is refused, not turned into NaNs.
        assert!(!weighted_lpc(&[0.0; 500], 4, 25, &mut ws));
        assert!(!weighted_lpc(&frame[..20], 4, 25, &mut ws));
    }

    /// The conjugate-pair root search against the roots a polynomial was built from, and
    /// against the companion-matrix eigenvalues (the slow reference): pole pairs like
    /// formants, real roots, a double real root and a close pair; cold and warm starts.
    #[test]
    fn laguerre_roots_match_known_roots_and_the_companion_matrix() {
        /// Largest distance of a found root from the nearest reference root.
        const ROOT_TOLERANCE: f64 = 1e-7;
        let pair = |f: f64, r: f64| {
            let z = Complex64::from_polar(r, f);
            [z, z.conj()]
        };
        let cases: Vec<Vec<Complex64>> = vec![
            [
                pair(0.3, 0.97),
                pair(0.9, 0.95),
                pair(1.6, 0.9),
                pair(2.4, 0.85),
            ]
            .concat(),
            [
                &pair(0.2, 0.99)[..],
                &pair(1.1, 0.93),
                &[Complex64::new(0.6, 0.0), Complex64::new(-0.4, 0.0)][..],
                &pair(2.9, 0.7),
            ]
            .concat(),
            // A double real root and two nearly coincident pairs.
            [
                &[Complex64::new(0.5, 0.0), Complex64::new(0.5, 0.0)][..],
                &pair(1.0, 0.9),
                &pair(1.0001, 0.9),
                &[Complex64::new(-0.8, 0.0)][..],
            ]
            .concat(),
        ];
        for roots in cases {
            // Expand prod (z - r) into [1, a1, ..., ap] (descending powers).
            let mut poly = vec![Complex64::new(1.0, 0.0)];
            for r in &roots {
                let mut next = vec![Complex64::new(0.0, 0.0); poly.len() + 1];
                for (i, c) in poly.iter().enumerate() {
                    next[i] += c;
                    next[i + 1] -= c * r;
                }
                poly = next;
            }
            let a: Vec<f64> = poly.iter().map(|c| c.re).collect();
            let p = a.len() - 1;
            let mut cold = vec![Complex64::new(0.0, 0.0); p];
            assert!(laguerre_roots(&a, None, &mut cold));
            let mut warm = vec![Complex64::new(0.0, 0.0); p];
            assert!(laguerre_roots(&a, Some(&cold), &mut warm));
            let mut companion = DMatrix::<f64>::zeros(p, p);
            for j in 0..p {
                companion[(0, j)] = -a[j + 1];
            }
            for i in 1..p {
                companion[(i, i - 1)] = 1.0;
            }
            let eig: Vec<Complex64> = companion
                .try_schur(1e-14, 1000)
                .expect("Schur form")
                .complex_eigenvalues()
                .iter()
                .map(|z| Complex64::new(z.re, z.im))
                .collect();
            // A double root is only determined to about the square root of the rounding
            // error; compare multiset-wise with a tolerance that allows for it.
            let tol = |r: &Complex64| {
                let double = roots.iter().filter(|q| (*q - r).norm() < 1e-3).count() > 1;
                if double {
                    1e-6
                } else {
                    ROOT_TOLERANCE
                }
            };
            for found in [&cold, &warm, &eig] {
                let mut used = vec![false; p];
                for r in &roots {
                    let (k, d) = found
                        .iter()
                        .enumerate()
                        .filter(|(k, _)| !used[*k])
                        .map(|(k, z)| (k, (z - r).norm()))
                        .fold((0, f64::INFINITY), |b, c| if c.1 < b.1 { c } else { b });
                    assert!(d < tol(r), "root {r} found as {:?} ({d})", found[k]);
                    used[k] = true;
                }
            }
            // Conjugate pairs are stored as pairs: every complex root has its conjugate.
            for z in cold.iter().filter(|z| z.im != 0.0) {
                assert!(cold.iter().any(|w| *w == z.conj()), "{cold:?}");
            }
        }
    }

    #[test]
    fn masked_lp_on_free_decays_is_exact() {
        // Two resonances excited every 80 samples by a pulse smeared over 20 samples: the
        // fit on the samples between the end of each pulse and the next one (the free
        // decays) recovers the poles; a fit over all samples is pulled off by the pulses.
        let fs = 10_000.0;
        let n = 1200;
        let mut x: Vec<f64> = (0..n)
            .map(|i| {
                let k = i % 80;
                if k < 20 {
                    (std::f64::consts::PI * k as f64 / 20.0).sin()
                } else {
                    0.0
                }
            })
            .collect();
        let mut y = vec![0.0; n];
        for (f, bw) in [(500.0f64, 60.0f64), (1500.0, 90.0)] {
            let r = (-std::f64::consts::PI * bw / fs).exp();
            let c1 = 2.0 * r * (2.0 * std::f64::consts::PI * f / fs).cos();
            let c2 = -r * r;
            for i in 0..n {
                let y1 = if i >= 1 { y[i - 1] } else { 0.0 };
                let y2 = if i >= 2 { y[i - 2] } else { 0.0 };
                y[i] = x[i] + c1 * y1 + c2 * y2;
            }
            x.copy_from_slice(&y);
        }
        let weights: Vec<f64> = (0..n)
            .map(|i| if i >= 400 && i % 80 >= 21 { 1.0 } else { 0.0 })
            .collect();
        let mut ws = LpcWorkspace::new(4);
        assert!(masked_lpc(&x, 4, &weights, &mut ws));
        let mut c = Vec::new();
        lpc_roots(&mut ws, fs, 50.0, 4950.0, &mut c);
        assert_eq!(c.len(), 2, "{c:?}");
        assert!((c[0].frequency_hz - 500.0).abs() < 0.5, "{c:?}");
        assert!((c[1].frequency_hz - 1500.0).abs() < 0.5, "{c:?}");
        assert!((c[0].bandwidth_hz - 60.0).abs() < 1.0, "{c:?}");
        // No weight: a singular system, refused.
        assert!(!masked_lpc(&x, 4, &vec![0.0; n], &mut ws));
    }

    #[test]
    fn silence_gives_no_candidates() {
        let mut ws = LpcWorkspace::new(10);
        assert!(!burg(&[0.0; 500], 10, &mut ws));
        assert!(!burg(&[1.0; 5], 10, &mut ws));
    }
}
