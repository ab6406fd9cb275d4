//! Frequency-domain transmission-line model of the vocal tract: transfer function and
//! formants.
//!
//! ## Model
//! Each cylindrical section (length `l`, area `A`, perimeter `S = 2 sqrt(pi A)`, circular
//! cross-section assumed) is a transmission line with, per unit length (Sondhi & Schroeter
//! 1987; Flanagan 1972):
//! - series inertance `rho / A` and, with viscous losses, series resistance
//!   `R = S / A^2 * sqrt(omega rho mu / 2)`;
//! - shunt compliance `A / (rho c^2)` and, with heat-conduction losses, shunt conductance
//!   `G = S (eta - 1) / (rho c^2) * sqrt(lambda omega / (2 c_p rho))`;
//! - with yielding walls, a shunt admittance `S / z_w`, `z_w = r + j omega m + k / (j omega)`
//!   the mechanical impedance per unit area of the wall.
//!
//! The lossless part of a section is its exact chain matrix
//! `[[cos kl, j Zc sin kl], [j sin kl / Zc, cos kl]]` (`Zc = rho c / A`, `k = omega / c`); the
//! loss elements are lumped symmetrically, half at each end of the section
//! (series half, shunt half | lossless line | shunt half, series half). The losses are small
//! per section and sections are short (kl < 0.5 at 5 kHz for 0.5 cm), so the lumping error is
//! second order in `kl` times the (small) loss; what it buys is that no complex `cosh` or
//! `sqrt` is needed per section and frequency, only one `sin_cos` per distinct section
//! length, which is what makes the formant search fast.
//!
//! The lips are loaded by the radiation impedance of a piston in an infinite baffle,
//! approximated (Flanagan 1972, eq. 3.42) by `R_r || L_r`, `R_r = 128 rho c / (9 pi^2 A)`,
//! `L_r = 8 rho / (3 pi sqrt(pi A))`; without radiation the lips are an ideal open end
//! (`p = 0`). The glottis is an ideal volume-velocity source, either with nothing in
//! parallel ([`Glottis::Closed`], the usual "closed glottis" condition) or with a glottal
//! impedance `R_g + j omega L_g` in parallel, through which part of the source flow escapes.
//! Side branches are shunt admittances at their attachment point: the input admittance of the
//! branch tube, closed at its far end.
//!
//! ## Computation
//! Instead of multiplying matrices, the state `(P, U)` is propagated from the lips (`U = 1`,
//! `P = Z_rad`) to the glottis, so each element costs a few complex multiply-adds. Then
//! `1 / H = U_glottis (+ P_glottis / Z_g)`. A closed tract (any main-tract area exactly 0)
//! has `H = 0` at every frequency and no formants.
//!
//! ## Formants
//! `1/H` is evaluated on a coarse linear grid (default 80 points to 5 kHz, [`FormantSettings`]),
//! `LANES` frequencies at a time. Every interior local minimum of `|1/H|^2` (a peak of `|H|`)
//! is refined by three Muller steps on the complex `1/H`: the quadratic through three
//! (frequency, `1/H`) samples gives the nearby complex root `z = F + j B/2`, the real part is
//! sampled next, and so on; all candidates advance in lock-step, so each step is one batched
//! evaluation. `F = Re z` is the formant (pole) frequency and `B = 2 Im z` its -3 dB bandwidth
//! (a pole at `s = -pi B + j 2 pi F`). For narrow resonances this is exact to a fraction of a
//! hertz whatever the grid; for very wide ones (B > 200 Hz) sampling only real frequencies
//! leaves an error of about 1 %. Peaks below `min_freq_hz` (the sub-dB wall ripple near
//! 70 Hz) and resonances with `B >= F` are not formants. If the refinement fails, a parabola
//! through the grid triple of `|1/H|^2` (its vertex and `B = 2 sqrt(c / a)`) is the fallback.

// The lane loops index several same-length arrays in step; iterator chains would hide that.
#![allow(clippy::needless_range_loop)]

use rustfft::num_complex::Complex64;

use super::constants::{
    ADIABATIC_CONSTANT, AIR_DENSITY, AIR_VISCOSITY, RHO_C2, SOUND_SPEED, THERMAL_DIFFUSIVITY,
    WALL_MASS, WALL_RESISTANCE, WALL_STIFFNESS,
};
use super::{AcousticsError, AreaFunction};

/// At most this many formants are reported.
pub const MAX_FORMANTS: usize = 5;

/// dB value reported for `|H| = 0` (a closed tract), instead of minus infinity.
pub const DB_FLOOR: f64 = -300.0;

/// Which loss mechanisms the transmission line includes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Losses {
    /// Yielding walls (mass, resistance, stiffness per unit area, [`WallParameters`]).
    pub wall: bool,
    /// Viscous friction at the walls (series resistance).
    pub viscous: bool,
    /// Heat conduction at the walls (shunt conductance).
    pub thermal: bool,
    /// Radiation impedance at the lips; without it the lips are an ideal open end (`p = 0`).
    pub radiation: bool,
}

impl Losses {
    /// No losses at all: hard walls, ideal open end.
    pub const NONE: Losses = Losses {
        wall: false,
        viscous: false,
        thermal: false,
        radiation: false,
    };
    /// Every loss mechanism (the default).
    pub const ALL: Losses = Losses {
        wall: true,
        viscous: true,
        thermal: true,
        radiation: true,
    };

    fn any_line_loss(&self) -> bool {
        self.wall || self.viscous || self.thermal
    }
}

impl Default for Losses {
    fn default() -> Self {
        Losses::ALL
    }
}

/// Mechanical impedance of the yielding wall per unit area.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallParameters {
    /// g/cm^2.
    pub mass: f64,
    /// dyne s/cm^3.
    pub resistance: f64,
    /// dyne/cm^3.
    pub stiffness: f64,
}

impl Default for WallParameters {
    /// Sondhi & Schroeter (1987), see [`super::constants`].
    fn default() -> Self {
        WallParameters {
            mass: WALL_MASS,
            resistance: WALL_RESISTANCE,
            stiffness: WALL_STIFFNESS,
        }
    }
}

impl WallParameters {
    /// [`AcousticsError::InvalidSettings`] unless every value is finite, `mass` > 0 and
    /// `resistance`, `stiffness` >= 0.
    pub fn validate(&self) -> Result<(), AcousticsError> {
        let ok = self.mass.is_finite()
            && self.mass > 0.0
            && self.resistance.is_finite()
            && self.resistance >= 0.0
            && self.stiffness.is_finite()
            && self.stiffness >= 0.0;
        if ok {
            Ok(())
        } else {
            Err(AcousticsError::InvalidSettings(format!(
                "wall parameters must be finite, mass > 0, resistance and stiffness >= 0: {self:?}"
            )))
        }
    }
}

/// The glottal termination of the tract.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Glottis {
    /// Ideal flow source, infinite glottal impedance (the default).
    Closed,
    /// Flow source with a glottal impedance `resistance + j omega inertance` in parallel
    /// (acoustic ohms dyne s/cm^5 and acoustic mass g/cm^4), e.g. Flanagan's linearised
    /// glottis `R_g ~ 12 mu d l^2 / A_g^3 + 0.875 rho U / (2 A_g^2)`, `L_g = rho d / A_g`.
    Impedance {
        /// Glottal resistance `R_g` (acoustic ohms, dyne s/cm^5), finite and >= 0.
        resistance: f64,
        /// Glottal inertance `L_g` (acoustic mass, g/cm^4), finite and >= 0; `R_g` and `L_g`
        /// must not both be 0 ([`TransferSettings::validate`]).
        inertance: f64,
    },
}

/// Settings of the frequency-domain model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransferSettings {
    /// Loss mechanisms (default: all on).
    pub losses: Losses,
    /// Glottal termination (default: closed).
    pub glottis: Glottis,
    /// Wall impedance per unit area (default: Sondhi & Schroeter 1987).
    pub wall: WallParameters,
}

impl Default for TransferSettings {
    fn default() -> Self {
        TransferSettings {
            losses: Losses::ALL,
            glottis: Glottis::Closed,
            wall: WallParameters::default(),
        }
    }
}

impl TransferSettings {
    /// The ideal lossless tube: hard walls, no viscous or thermal loss, `p = 0` at the lips,
    /// closed glottis. Its resonances are those of [`super::reference::lossless_resonances`].
    pub fn lossless() -> TransferSettings {
        TransferSettings {
            losses: Losses::NONE,
            ..TransferSettings::default()
        }
    }

    /// Check that the parameters are finite and physically meaningful.
    pub fn validate(&self) -> Result<(), AcousticsError> {
        self.wall.validate()?;
        if let Glottis::Impedance {
            resistance,
            inertance,
        } = self.glottis
        {
            if !(resistance.is_finite()
                && resistance >= 0.0
                && inertance.is_finite()
                && inertance >= 0.0)
                || resistance + inertance <= 0.0
            {
                return Err(AcousticsError::InvalidSettings(format!(
                    "glottal impedance must be finite, >= 0 and not zero: R={resistance}, L={inertance}"
                )));
            }
        }
        Ok(())
    }
}

/// Settings of the formant search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FormantSettings {
    /// Report formants below this frequency (Hz). Default 5000.
    pub max_freq_hz: f64,
    /// Report at most this many formants (<= [`MAX_FORMANTS`]). Default 5.
    pub max_formants: usize,
    /// Number of coarse grid points in (0, max_freq_hz]. Default 80 (62.5 Hz spacing at 5 kHz,
    /// about the smallest formant spacing of adult vowels over 2, so neighbouring formants
    /// stay separate local minima).
    pub grid_points: usize,
    /// Ignore peaks below this frequency (Hz). Default 100: the yielding wall (mass-stiffness
    /// resonance near 70 Hz) makes a sub-dB ripple there that is no formant; the lowest F1 of
    /// the model (walls raise it) is well above.
    pub min_freq_hz: f64,
}

impl Default for FormantSettings {
    fn default() -> Self {
        FormantSettings {
            max_freq_hz: 5000.0,
            max_formants: MAX_FORMANTS,
            grid_points: 80,
            min_freq_hz: 100.0,
        }
    }
}

impl FormantSettings {
    /// [`AcousticsError::InvalidSettings`] unless `max_freq_hz` is in (0, 1e6] Hz,
    /// `grid_points` 8 to 1 000 000, `min_freq_hz` in [0, `max_freq_hz`) and `max_formants`
    /// 1 to [`MAX_FORMANTS`].
    pub fn validate(&self) -> Result<(), AcousticsError> {
        if !(self.max_freq_hz.is_finite() && self.max_freq_hz > 0.0 && self.max_freq_hz <= 1.0e6) {
            return Err(AcousticsError::InvalidSettings(format!(
                "max frequency must be in (0, 1e6] Hz, got {}",
                crate::error::compact_number(self.max_freq_hz)
            )));
        }
        if self.grid_points < 8 || self.grid_points > 1_000_000 {
            return Err(AcousticsError::InvalidSettings(format!(
                "formant grid needs 8..=1e6 points, got {}",
                self.grid_points
            )));
        }
        if !(self.min_freq_hz.is_finite()
            && self.min_freq_hz >= 0.0
            && self.min_freq_hz < self.max_freq_hz)
        {
            return Err(AcousticsError::InvalidSettings(format!(
                "min frequency must be in [0, max frequency), got {}",
                crate::error::compact_number(self.min_freq_hz)
            )));
        }
        if self.max_formants == 0 || self.max_formants > MAX_FORMANTS {
            return Err(AcousticsError::InvalidSettings(format!(
                "max_formants must be 1..={MAX_FORMANTS}, got {}",
                self.max_formants
            )));
        }
        Ok(())
    }
}

/// Formant frequencies and -3 dB bandwidths (Hz), lowest first. Fixed-size storage, so a
/// formant search allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Formants {
    count: usize,
    frequencies: [f64; MAX_FORMANTS],
    bandwidths: [f64; MAX_FORMANTS],
}

impl Formants {
    /// No formants (e.g. a closed tract).
    pub fn none() -> Formants {
        Formants::default()
    }
    /// Formant frequencies F1, F2, ... (Hz), lowest first; [`Formants::len`] of them.
    pub fn frequencies(&self) -> &[f64] {
        &self.frequencies[..self.count]
    }
    /// -3 dB bandwidths (Hz), one per entry of [`Formants::frequencies`], in the same order.
    pub fn bandwidths(&self) -> &[f64] {
        &self.bandwidths[..self.count]
    }
    /// Number of formants found, 0 to [`MAX_FORMANTS`].
    pub fn len(&self) -> usize {
        self.count
    }
    /// True if no formant was found (e.g. a closed tract).
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }
    fn push(&mut self, f: f64, b: f64) {
        if self.count < MAX_FORMANTS {
            self.frequencies[self.count] = f;
            self.bandwidths[self.count] = b;
            self.count += 1;
        }
    }
}

/// `H(f)` sampled at some frequencies.
#[derive(Debug, Clone, PartialEq)]
pub struct Spectrum {
    /// Frequencies (Hz), one per entry of `h`; from [`spectrum`], evenly spaced from 0 to
    /// its `max_freq_hz`.
    pub freqs_hz: Vec<f64>,
    /// `U_lips / U_glottis`.
    pub h: Vec<Complex64>,
}

impl Spectrum {
    /// `20 log10 |H|`, floored at [`DB_FLOOR`].
    pub fn magnitude_db(&self) -> Vec<f64> {
        self.h.iter().map(|h| to_db(h.norm())).collect()
    }
}

/// `20 log10 x` floored at [`DB_FLOOR`] (also for 0 and NaN).
pub fn to_db(x: f64) -> f64 {
    let db = 20.0 * x.log10();
    if db.is_nan() || db < DB_FLOOR {
        DB_FLOOR
    } else {
        db
    }
}

/// Far-field sound pressure at `distance_cm` on axis per unit glottal volume velocity,
/// `P(r) / U_g = j omega rho H e^{-j k r} / (2 pi r)` (piston in an infinite baffle, the
/// same assumption as the radiation impedance). Units dyne s/cm^5.
pub fn pressure_at_distance(h: Complex64, freq_hz: f64, distance_cm: f64) -> Complex64 {
    let omega = 2.0 * std::f64::consts::PI * freq_hz;
    let k = omega / SOUND_SPEED;
    Complex64::new(
        0.0,
        omega * AIR_DENSITY / (2.0 * std::f64::consts::PI * distance_cm),
    ) * h
        * Complex64::from_polar(1.0, -k * distance_cm)
}

/// Number of frequencies evaluated together. The propagation is a chain of dependent
/// multiply-adds (latency bound); running `LANES` independent frequencies through each section
/// at once fills the floating-point pipeline (and lets the compiler use SIMD).
const LANES: usize = 4;

/// Grid minima refined per search (a few more than [`MAX_FORMANTS`]).
const MAX_CANDIDATES: usize = MAX_FORMANTS + 3;

/// Per-section constants, precomputed once per area function (the hot loop multiplies them
/// by per-frequency factors).
#[derive(Debug, Clone, Copy)]
struct SectionConst {
    zc: f64,
    inv_zc: f64,
    /// Index into the distinct-length table (for `sin_cos(omega l / c)`).
    length_index: usize,
    /// Half-section losses: viscous series resistance / sqrt(omega), thermal shunt
    /// conductance / sqrt(omega), wall area `S l` (times `1 / z_w` = wall admittance).
    rv: f64,
    gt: f64,
    sw: f64,
    /// Losses lumped at the glottis-side end of this section: its own half plus the lip-side
    /// half of the next section towards the glottis (the two are adjacent, so one shunt and
    /// one series element serve both; reordering them costs only a second-order loss term).
    jrv: f64,
    jgt: f64,
    jsw: f64,
    closed: bool,
}

/// Per-frequency factors shared by all sections, for `LANES` frequencies.
#[derive(Debug, Clone, Copy, Default)]
struct FreqLanes {
    omega: [f64; LANES],
    sqrt_omega: [f64; LANES],
    /// `1 / z_w` (per unit wall area), real and imaginary parts.
    wr: [f64; LANES],
    wi: [f64; LANES],
}

impl FreqLanes {
    fn set(&mut self, lane: usize, freq_hz: f64, s: &TransferSettings) {
        let omega = 2.0 * std::f64::consts::PI * freq_hz.max(0.0);
        let (wr, wi) = if s.losses.wall && omega > 0.0 {
            let x = omega * s.wall.mass - s.wall.stiffness / omega;
            let r = s.wall.resistance;
            let d = r * r + x * x;
            if d > 0.0 && d.is_finite() {
                (r / d, -x / d)
            } else {
                (0.0, 0.0)
            }
        } else {
            (0.0, 0.0)
        };
        self.omega[lane] = omega;
        self.sqrt_omega[lane] = omega.sqrt();
        self.wr[lane] = wr;
        self.wi[lane] = wi;
    }
}

/// Propagation state `(P, U)` for `LANES` frequencies, as plain reals.
#[derive(Debug, Clone, Copy)]
struct State {
    pr: [f64; LANES],
    pi: [f64; LANES],
    ur: [f64; LANES],
    ui: [f64; LANES],
}

impl State {
    fn new(pr: f64, ur: f64) -> State {
        State {
            pr: [pr; LANES],
            pi: [0.0; LANES],
            ur: [ur; LANES],
            ui: [0.0; LANES],
        }
    }

    /// Series element `P += Z U`, `Z = rv sqrt(omega)` (real).
    #[inline(always)]
    fn series(&mut self, rv: f64, w: &FreqLanes) {
        for l in 0..LANES {
            let z = rv * w.sqrt_omega[l];
            self.pr[l] += z * self.ur[l];
            self.pi[l] += z * self.ui[l];
        }
    }

    /// Shunt element `U += Y P`, `Y = gt sqrt(omega) + sw / z_w`.
    #[inline(always)]
    fn shunt(&mut self, gt: f64, sw: f64, w: &FreqLanes) {
        for l in 0..LANES {
            let yr = gt * w.sqrt_omega[l] + sw * w.wr[l];
            let yi = sw * w.wi[l];
            let (pr, pi) = (self.pr[l], self.pi[l]);
            self.ur[l] += yr * pr - yi * pi;
            self.ui[l] += yr * pi + yi * pr;
        }
    }

    /// Complex shunt admittance per lane.
    #[inline(always)]
    fn shunt_complex(&mut self, yr: &[f64; LANES], yi: &[f64; LANES]) {
        for l in 0..LANES {
            let (pr, pi) = (self.pr[l], self.pi[l]);
            self.ur[l] += yr[l] * pr - yi[l] * pi;
            self.ui[l] += yr[l] * pi + yi[l] * pr;
        }
    }

    /// The lossless line: `P' = c P + j Zc s U`, `U' = j (s / Zc) P + c U`.
    #[inline(always)]
    fn line(&mut self, zc: f64, inv_zc: f64, ph: &[(f64, f64); LANES]) {
        for l in 0..LANES {
            let (c, sn) = ph[l];
            let a = zc * sn;
            let b = inv_zc * sn;
            let (pr, pi, ur, ui) = (self.pr[l], self.pi[l], self.ur[l], self.ui[l]);
            self.pr[l] = c * pr - a * ui;
            self.pi[l] = c * pi + a * ur;
            self.ur[l] = c * ur - b * pi;
            self.ui[l] = c * ui + b * pr;
        }
    }
}

/// Reusable formant and transfer-function evaluator. It owns all scratch memory, so after
/// the first area function of a given size [`FormantSolver::formants`] allocates nothing
/// (the RustFFT pattern: build once per thread, call many times).
#[derive(Debug, Clone)]
pub struct FormantSolver {
    settings: TransferSettings,
    formant_settings: FormantSettings,
    grid_freqs: Vec<f64>,
    grid: Vec<FreqLanes>,
    grid_d: Vec<Complex64>,
    /// Main tract, glottis first, split at branch attachment points.
    sections: Vec<SectionConst>,
    /// (main section index, branch index): the branch attaches at the glottis-side end of
    /// that section. Sorted by section index.
    junctions: Vec<(usize, usize)>,
    branch_sections: Vec<SectionConst>,
    branch_ranges: Vec<(usize, usize)>,
    /// Distinct section lengths divided by c (s), and per-length `(cos, sin)` for each lane.
    lengths_over_c: Vec<f64>,
    phases: Vec<[(f64, f64); LANES]>,
    steps: Vec<[(f64, f64); LANES]>,
    starts: Vec<f64>,
    closed: bool,
    /// Radiation `R_r`, `L_r` at the lips (0 when radiation is off).
    rad_r: f64,
    rad_l: f64,
    lossy: bool,
}

impl FormantSolver {
    /// A solver with its coarse frequency grid built for `formant_settings`. Errors
    /// ([`AcousticsError::InvalidSettings`]) if either settings fail their `validate`.
    pub fn new(
        settings: TransferSettings,
        formant_settings: FormantSettings,
    ) -> Result<FormantSolver, AcousticsError> {
        settings.validate()?;
        formant_settings.validate()?;
        let n = formant_settings.grid_points;
        let df = formant_settings.max_freq_hz / n as f64;
        // Two points beyond max_freq so a formant just below it is an interior minimum,
        // rounded up to whole lane groups.
        let total = (n + 2).div_ceil(LANES) * LANES;
        let grid_freqs: Vec<f64> = (1..=total).map(|k| k as f64 * df).collect();
        let mut grid = vec![FreqLanes::default(); total / LANES];
        for (k, &f) in grid_freqs.iter().enumerate() {
            grid[k / LANES].set(k % LANES, f, &settings);
        }
        Ok(FormantSolver {
            settings,
            formant_settings,
            grid_d: vec![Complex64::new(0.0, 0.0); total],
            grid_freqs,
            grid,
            sections: Vec::new(),
            junctions: Vec::new(),
            branch_sections: Vec::new(),
            branch_ranges: Vec::new(),
            lengths_over_c: Vec::new(),
            phases: Vec::new(),
            steps: Vec::new(),
            starts: Vec::new(),
            closed: false,
            rad_r: 0.0,
            rad_l: 0.0,
            lossy: settings.losses.any_line_loss(),
        })
    }

    /// The transfer-function settings it was built with.
    pub fn settings(&self) -> &TransferSettings {
        &self.settings
    }

    /// The formant-search settings it was built with.
    pub fn formant_settings(&self) -> &FormantSettings {
        &self.formant_settings
    }

    fn length_index(&mut self, l: f64) -> usize {
        let loc = l / SOUND_SPEED;
        // Equal up to rounding: resampled tracts have a single length, so this stays tiny.
        for (i, &x) in self.lengths_over_c.iter().enumerate() {
            if (x - loc).abs() <= 1e-12 * loc {
                return i;
            }
        }
        self.lengths_over_c.push(loc);
        self.lengths_over_c.len() - 1
    }

    fn section_const(&mut self, length: f64, area: f64) -> SectionConst {
        let l = self.settings.losses;
        let length_index = self.length_index(length);
        if area == 0.0 {
            return SectionConst {
                zc: 0.0,
                inv_zc: 0.0,
                length_index,
                rv: 0.0,
                gt: 0.0,
                sw: 0.0,
                jrv: 0.0,
                jgt: 0.0,
                jsw: 0.0,
                closed: true,
            };
        }
        let perimeter = 2.0 * (std::f64::consts::PI * area).sqrt();
        let zc = AIR_DENSITY * SOUND_SPEED / area;
        let rv = if l.viscous {
            0.5 * length * perimeter / (area * area) * (AIR_DENSITY * AIR_VISCOSITY / 2.0).sqrt()
        } else {
            0.0
        };
        let gt = if l.thermal {
            0.5 * length * perimeter * (ADIABATIC_CONSTANT - 1.0) / RHO_C2
                * (THERMAL_DIFFUSIVITY / 2.0).sqrt()
        } else {
            0.0
        };
        let sw = if l.wall {
            0.5 * length * perimeter
        } else {
            0.0
        };
        SectionConst {
            zc,
            inv_zc: 1.0 / zc,
            length_index,
            rv,
            gt,
            sw,
            jrv: rv,
            jgt: gt,
            jsw: sw,
            closed: false,
        }
    }

    /// Precompute the per-section constants of `af`, reusing this solver's buffers.
    pub fn load(&mut self, af: &AreaFunction) {
        self.sections.clear();
        self.junctions.clear();
        self.branch_sections.clear();
        self.branch_ranges.clear();
        self.lengths_over_c.clear();
        self.starts.clear();
        self.closed = af.is_closed();
        let branches = af.side_branches();
        // Split main sections at branch positions so every branch sits at a section start.
        const TOL: f64 = 1e-9;
        let mut pos = 0.0;
        for s in af.sections() {
            let end = pos + s.length_cm;
            let mut cut = pos;
            loop {
                let next = branches
                    .iter()
                    .map(|b| b.position_cm)
                    .filter(|&p| p > cut + TOL && p < end - TOL)
                    .fold(f64::INFINITY, f64::min);
                if !next.is_finite() {
                    break;
                }
                let c = self.section_const(next - cut, s.area_cm2);
                self.sections.push(c);
                self.starts.push(cut);
                cut = next;
            }
            let c = self.section_const(end - cut, s.area_cm2);
            self.sections.push(c);
            self.starts.push(cut);
            pos = end;
        }
        // Glottis-side lumped losses: own half + the next section's lip-side half.
        for i in (1..self.sections.len()).rev() {
            let below = self.sections[i - 1];
            let s = &mut self.sections[i];
            s.jrv = s.rv + below.rv;
            s.jgt = s.gt + below.gt;
            s.jsw = s.sw + below.sw;
        }
        for (bi, b) in branches.iter().enumerate() {
            // The section whose start is closest to the branch position (exact after the split).
            let mut target = 0;
            let mut best = f64::INFINITY;
            for (i, &st) in self.starts.iter().enumerate() {
                let d = (st - b.position_cm).abs();
                if d < best {
                    best = d;
                    target = i;
                }
            }
            let first = self.branch_sections.len();
            for s in &b.sections {
                let c = self.section_const(s.length_cm, s.area_cm2);
                self.branch_sections.push(c);
            }
            self.branch_ranges.push((first, self.branch_sections.len()));
            self.junctions.push((target, bi));
        }
        self.junctions.sort_unstable();
        self.phases.clear();
        self.phases
            .resize(self.lengths_over_c.len(), [(1.0, 0.0); LANES]);
        self.steps.clear();
        self.steps
            .resize(self.lengths_over_c.len(), [(1.0, 0.0); LANES]);
        let lip_area = af.lip_area_cm2();
        if self.settings.losses.radiation && lip_area > 0.0 {
            let pi = std::f64::consts::PI;
            self.rad_r = 128.0 * AIR_DENSITY * SOUND_SPEED / (9.0 * pi * pi * lip_area);
            self.rad_l = 8.0 * AIR_DENSITY / (3.0 * pi * (pi * lip_area).sqrt());
        } else {
            self.rad_r = 0.0;
            self.rad_l = 0.0;
        }
    }

    /// Input admittance of branch `bi` (closed at its far end), per lane.
    fn branch_admittance(&self, bi: usize, w: &FreqLanes) -> ([f64; LANES], [f64; LANES]) {
        let (first, last) = self.branch_ranges[bi];
        let mut st = State::new(1.0, 0.0);
        for s in self.branch_sections[first..last].iter().rev() {
            if s.closed {
                // A closure inside the branch: the part beyond it carries no flow.
                st = State::new(1.0, 0.0);
                continue;
            }
            if self.lossy {
                st.series(s.rv, w);
                st.shunt(s.gt, s.sw, w);
            }
            st.line(s.zc, s.inv_zc, &self.phases[s.length_index]);
            if self.lossy {
                st.shunt(s.gt, s.sw, w);
                st.series(s.rv, w);
            }
        }
        // Y = U / P.
        let mut yr = [0.0; LANES];
        let mut yi = [0.0; LANES];
        for l in 0..LANES {
            let d = st.pr[l] * st.pr[l] + st.pi[l] * st.pi[l];
            if d > 0.0 {
                yr[l] = (st.ur[l] * st.pr[l] + st.ui[l] * st.pi[l]) / d;
                yi[l] = (st.ui[l] * st.pr[l] - st.ur[l] * st.pi[l]) / d;
            }
        }
        (yr, yi)
    }

    /// `1 / H` for `LANES` frequencies, with `self.phases` holding `(cos, sin)` of
    /// `omega l / c` for each distinct length and lane. Not valid for a closed tract.
    fn inverse_h(&self, w: &FreqLanes) -> [Complex64; LANES] {
        // Lips: U = 1, P = Z_rad = j w L R / (R + j w L).
        let mut st = State::new(0.0, 1.0);
        if self.rad_r > 0.0 {
            for l in 0..LANES {
                let wl = w.omega[l] * self.rad_l;
                let r = self.rad_r;
                let d = r * r + wl * wl;
                st.pr[l] = wl * wl * r / d;
                st.pi[l] = wl * r * r / d;
            }
        }
        let n = self.sections.len();
        if self.lossy {
            // Lip-side half of the last section's losses.
            let s = &self.sections[n - 1];
            st.series(s.rv, w);
            st.shunt(s.gt, s.sw, w);
        }
        let mut jn = self.junctions.len();
        let single_length = self.phases.len() == 1;
        for (i, s) in self.sections.iter().enumerate().rev() {
            let ph = if single_length {
                &self.phases[0]
            } else {
                &self.phases[s.length_index]
            };
            st.line(s.zc, s.inv_zc, ph);
            if self.lossy {
                st.shunt(s.jgt, s.jsw, w);
                st.series(s.jrv, w);
            }
            while jn > 0 && self.junctions[jn - 1].0 == i {
                jn -= 1;
                let (yr, yi) = self.branch_admittance(self.junctions[jn].1, w);
                st.shunt_complex(&yr, &yi);
            }
        }
        let mut out = [Complex64::new(0.0, 0.0); LANES];
        for l in 0..LANES {
            out[l] = match self.settings.glottis {
                Glottis::Closed => Complex64::new(st.ur[l], st.ui[l]),
                Glottis::Impedance {
                    resistance,
                    inertance,
                } => {
                    // U_source = U + P / Z_g.
                    let zg = Complex64::new(resistance, w.omega[l] * inertance);
                    Complex64::new(st.ur[l], st.ui[l]) + Complex64::new(st.pr[l], st.pi[l]) / zg
                }
            };
        }
        out
    }

    fn set_phases_exact(&mut self, w: &FreqLanes) {
        for (p, &t) in self.phases.iter_mut().zip(&self.lengths_over_c) {
            for l in 0..LANES {
                let (s, c) = (w.omega[l] * t).sin_cos();
                p[l] = (c, s);
            }
        }
    }

    /// `1/H` at up to `LANES` arbitrary frequencies (exact `sin_cos`); unused lanes repeat
    /// the last frequency.
    fn d_at(&mut self, freqs: &[f64]) -> [Complex64; LANES] {
        let mut w = FreqLanes::default();
        for l in 0..LANES {
            let f = freqs[l.min(freqs.len() - 1)];
            w.set(l, f, &self.settings);
        }
        self.set_phases_exact(&w);
        self.inverse_h(&w)
    }

    /// `H(f)` of the loaded area function ([`FormantSolver::load`] first). 0 if closed.
    pub fn h_at(&mut self, freq_hz: f64) -> Complex64 {
        if self.closed || self.sections.is_empty() {
            return Complex64::new(0.0, 0.0);
        }
        let d = self.d_at(&[freq_hz])[0];
        let h = Complex64::new(1.0, 0.0) / d;
        if h.re.is_finite() && h.im.is_finite() {
            h
        } else {
            Complex64::new(0.0, 0.0)
        }
    }

    /// `H(f)` at many frequencies of the loaded area function.
    pub fn h_many(&mut self, freqs_hz: &[f64]) -> Vec<Complex64> {
        let mut out = Vec::with_capacity(freqs_hz.len());
        if self.closed || self.sections.is_empty() {
            out.resize(freqs_hz.len(), Complex64::new(0.0, 0.0));
            return out;
        }
        for chunk in freqs_hz.chunks(LANES) {
            let d = self.d_at(chunk);
            for dd in d.iter().take(chunk.len()) {
                let h = Complex64::new(1.0, 0.0) / dd;
                out.push(if h.re.is_finite() && h.im.is_finite() {
                    h
                } else {
                    Complex64::new(0.0, 0.0)
                });
            }
        }
        out
    }

    /// Formants of `af` (loads it, then searches). A closed tract has none.
    pub fn formants(&mut self, af: &AreaFunction) -> Formants {
        self.load(af);
        self.formants_of_loaded()
    }

    /// Formants of the area function last passed to [`FormantSolver::load`].
    pub fn formants_of_loaded(&mut self) -> Formants {
        let mut out = Formants::none();
        if self.closed || self.sections.is_empty() {
            return out;
        }
        // Coarse grid, LANES consecutive frequencies at a time. Phases advance from one
        // group to the next by rotation (4 multiplies instead of a sin_cos).
        let groups = self.grid.len();
        let df = self.grid_freqs[1] - self.grid_freqs[0];
        let first = self.grid[0];
        self.set_phases_exact(&first);
        let d_omega = 2.0 * std::f64::consts::PI * df * LANES as f64;
        for (st, &t) in self.steps.iter_mut().zip(&self.lengths_over_c) {
            let (s, c) = (d_omega * t).sin_cos();
            *st = [(c, s); LANES];
        }
        for g in 0..groups {
            if g > 0 {
                for (p, st) in self.phases.iter_mut().zip(&self.steps) {
                    for l in 0..LANES {
                        let (sc, ss) = st[l];
                        p[l] = (p[l].0 * sc - p[l].1 * ss, p[l].1 * sc + p[l].0 * ss);
                    }
                }
            }
            let w = self.grid[g];
            let d = self.inverse_h(&w);
            self.grid_d[g * LANES..(g + 1) * LANES].copy_from_slice(&d);
        }
        // Candidates: interior local minima of |1/H|^2 on the grid.
        let n = self.grid_freqs.len();
        let wanted = self.formant_settings.max_formants;
        let min_f = self.formant_settings.min_freq_hz;
        let max_f = self.formant_settings.max_freq_hz;
        let mut cand = [0usize; MAX_CANDIDATES];
        let mut nc = 0;
        for i in 1..n - 1 {
            // A few spare candidates, in case some are rejected after refinement.
            if nc >= MAX_CANDIDATES.min(wanted + 2) || self.grid_freqs[i - 1] > max_f {
                break;
            }
            if self.grid_freqs[i + 1] < min_f {
                continue;
            }
            let q = |k: usize| self.grid_d[k].norm_sqr();
            if q(i) < q(i - 1) && q(i) <= q(i + 1) {
                cand[nc] = i;
                nc += 1;
            }
        }
        // Muller iterations on the complex 1/H, all candidates in lock-step (one batched
        // evaluation per iteration and lane group).
        let mut xs = [[0.0f64; 3]; MAX_CANDIDATES];
        let mut ds = [[Complex64::new(0.0, 0.0); 3]; MAX_CANDIDATES];
        let mut roots = [Complex64::new(0.0, 0.0); MAX_CANDIDATES];
        let mut ok = [true; MAX_CANDIDATES];
        for c in 0..nc {
            let i = cand[c];
            xs[c] = [
                self.grid_freqs[i - 1],
                self.grid_freqs[i + 1],
                self.grid_freqs[i],
            ];
            ds[c] = [self.grid_d[i - 1], self.grid_d[i + 1], self.grid_d[i]];
        }
        const MULLER_STEPS: usize = 3;
        for step in 0..=MULLER_STEPS {
            let mut next = [0.0f64; MAX_CANDIDATES];
            for c in 0..nc {
                match muller(&xs[c], &ds[c]) {
                    Some(z) if ok[c] => {
                        roots[c] = z;
                        next[c] = z.re;
                    }
                    _ => {
                        ok[c] = false;
                        next[c] = xs[c][2];
                    }
                }
            }
            if step == MULLER_STEPS {
                break;
            }
            let mut c0 = 0;
            while c0 < nc {
                let c1 = (c0 + LANES).min(nc);
                let d = self.d_at(&next[c0..c1]);
                for c in c0..c1 {
                    let x = next[c];
                    // Converged (or stuck): keep the triple, the root is final.
                    if (x - xs[c][2]).abs() > 1e-6 {
                        xs[c] = [xs[c][1], xs[c][2], x];
                        ds[c] = [ds[c][1], ds[c][2], d[c - c0]];
                    }
                }
                c0 = c1;
            }
        }
        for c in 0..nc {
            if out.len() >= wanted {
                break;
            }
            let i = cand[c];
            let (lo, hi) = (self.grid_freqs[i - 1] - df, self.grid_freqs[i + 1] + df);
            let z = roots[c];
            let (f, b) = if ok[c] && z.re > lo && z.re < hi && z.im.is_finite() {
                (z.re, 2.0 * z.im.abs())
            } else {
                // Fallback: parabola through the grid triple of |1/H|^2.
                let q = |k: usize| self.grid_d[k].norm_sqr();
                match parabola_vertex(
                    self.grid_freqs[i - 1],
                    q(i - 1),
                    self.grid_freqs[i],
                    q(i),
                    self.grid_freqs[i + 1],
                    q(i + 1),
                ) {
                    Some((fv, a, cc)) => (fv, bandwidth(a, cc)),
                    None => (self.grid_freqs[i], 0.0),
                }
            };
            // A resonance wider than its frequency (Q < 1) is a ripple, not a formant.
            if f >= min_f && f < max_f && f.is_finite() && b.is_finite() && b < f {
                out.push(f, b);
            }
        }
        out
    }
}

/// Half-width (Hz) of the starting triple of [`FormantSolver::formants_near`].
const NEAR_START_HZ: f64 = 10.0;
/// Muller steps of [`FormantSolver::formants_near`]: a fixed number, so that its result is a
/// smooth function of the area function (finite differences of it are meaningful; the grid
/// search's is not quite: its starting triple jumps when a peak crosses a grid point).
const NEAR_STEPS: usize = 4;

impl FormantSolver {
    /// The formants of `af` by `NEAR_STEPS` (4) Muller steps started at `start_hz`, the formant
    /// frequencies of a nearby tract (`af` a small perturbation of it), without the coarse
    /// grid scan of [`FormantSolver::formants`]: a fraction of its cost. Each root is followed
    /// from its own start, so a formant is never swapped for a neighbour, and the result is a
    /// smooth function of `af` (what finite differences need). `None` (use the full search)
    /// when the tract is closed, a Muller step fails, or a root moves more than half-way
    /// towards a neighbouring start or out of the formant range: then the perturbation was
    /// not small. The two searches agree to their convergence, a small fraction of a hertz
    /// for narrow resonances (`tests/acoustics_transfer.rs`).
    pub fn formants_near(&mut self, af: &AreaFunction, start_hz: &[f64]) -> Option<Formants> {
        self.load(af);
        let n = start_hz.len().min(MAX_FORMANTS);
        if self.closed || self.sections.is_empty() || n == 0 {
            return None;
        }
        let min_f = self.formant_settings.min_freq_hz;
        let max_f = self.formant_settings.max_freq_hz;
        let start = &start_hz[..n];
        // How far each root may move: half-way to its neighbours' starts (or the range ends).
        let mut reach = [0.0f64; MAX_FORMANTS];
        for k in 0..n {
            let below = if k == 0 {
                start[0] - min_f
            } else {
                start[k] - start[k - 1]
            };
            let above = if k + 1 == n {
                max_f - start[k]
            } else {
                start[k + 1] - start[k]
            };
            reach[k] = 0.5 * below.min(above);
            if !(reach[k] > NEAR_START_HZ) {
                return None;
            }
        }
        // 1/H at one frequency per root, LANES at a time.
        let sample = |solver: &mut FormantSolver, f: &[f64], out: &mut [Complex64]| {
            for (fc, oc) in f.chunks(LANES).zip(out.chunks_mut(LANES)) {
                let d = solver.d_at(fc);
                oc.copy_from_slice(&d[..fc.len()]);
            }
        };
        let mut xs = [[0.0f64; 3]; MAX_FORMANTS];
        let mut ds = [[Complex64::new(0.0, 0.0); 3]; MAX_FORMANTS];
        let mut f = [0.0f64; MAX_FORMANTS];
        let mut d = [Complex64::new(0.0, 0.0); MAX_FORMANTS];
        for (j, offset) in [-NEAR_START_HZ, NEAR_START_HZ, 0.0].into_iter().enumerate() {
            for k in 0..n {
                f[k] = start[k] + offset;
                xs[k][j] = f[k];
            }
            sample(self, &f[..n], &mut d[..n]);
            for k in 0..n {
                ds[k][j] = d[k];
            }
        }
        let mut roots = [Complex64::new(0.0, 0.0); MAX_FORMANTS];
        for step in 0..NEAR_STEPS {
            for k in 0..n {
                let z = muller(&xs[k], &ds[k])?;
                if (z.re - start[k]).abs() > reach[k] {
                    return None;
                }
                roots[k] = z;
                f[k] = z.re;
            }
            if step + 1 == NEAR_STEPS {
                break;
            }
            sample(self, &f[..n], &mut d[..n]);
            for k in 0..n {
                // Converged: keep the triple (a repeated abscissa would be degenerate).
                if (f[k] - xs[k][2]).abs() > 1e-6 {
                    xs[k] = [xs[k][1], xs[k][2], f[k]];
                    ds[k] = [ds[k][1], ds[k][2], d[k]];
                }
            }
        }
        let mut out = Formants::none();
        for z in &roots[..n] {
            let (f, b) = (z.re, 2.0 * z.im.abs());
            // The same acceptance as the full search: in range, and a resonance, not a ripple.
            if !(f >= min_f && f < max_f && b.is_finite() && b < f) {
                return None;
            }
            out.push(f, b);
        }
        Some(out)
    }
}

/// One Muller step: the root nearest `x[2]` of the quadratic through three (real abscissa,
/// complex value) points.
fn muller(x: &[f64; 3], d: &[Complex64; 3]) -> Option<Complex64> {
    let h1 = x[1] - x[0];
    let h2 = x[2] - x[1];
    if h1 == 0.0 || h2 == 0.0 || h1 + h2 == 0.0 {
        return None;
    }
    let d1 = (d[1] - d[0]) / h1;
    let d2 = (d[2] - d[1]) / h2;
    let a = (d2 - d1) / (h2 + h1);
    let b = a * h2 + d2;
    let c = d[2];
    let disc = (b * b - a * c * 4.0).sqrt();
    let den = if (b + disc).norm_sqr() >= (b - disc).norm_sqr() {
        b + disc
    } else {
        b - disc
    };
    if den.norm_sqr() == 0.0 {
        return None;
    }
    let z = Complex64::new(x[2], 0.0) - c * 2.0 / den;
    if z.re.is_finite() && z.im.is_finite() {
        Some(z)
    } else {
        None
    }
}

/// -3 dB bandwidth of `q = a (f - F)^2 + c`: `|H|^2` halves where `q = 2c`.
fn bandwidth(a: f64, c: f64) -> f64 {
    if a > 0.0 && c > 0.0 {
        2.0 * (c / a).sqrt()
    } else {
        0.0
    }
}

/// Vertex `(x, a, y)` of the parabola `a (x - xv)^2 + yv` through three points, if it opens
/// upwards.
fn parabola_vertex(
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
    x2: f64,
    y2: f64,
) -> Option<(f64, f64, f64)> {
    let d01 = (y1 - y0) / (x1 - x0);
    let d12 = (y2 - y1) / (x2 - x1);
    let a = (d12 - d01) / (x2 - x0);
    if a.is_nan() || a <= 0.0 || !a.is_finite() {
        return None;
    }
    let b = d01 - a * (x0 + x1);
    let xv = -b / (2.0 * a);
    // Taylor expansion around x1 (slope 2 a x1 + b there).
    let yv = y1 + a * (xv - x1) * (xv - x1) + (2.0 * a * x1 + b) * (xv - x1);
    if xv.is_finite() && yv.is_finite() {
        Some((xv, a, yv))
    } else {
        None
    }
}

/// Formants and bandwidths of `af` (convenience wrapper; for many area functions keep one
/// [`FormantSolver`]).
pub fn formants(
    af: &AreaFunction,
    settings: &TransferSettings,
    formant_settings: &FormantSettings,
) -> Result<Formants, AcousticsError> {
    let mut solver = FormantSolver::new(*settings, *formant_settings)?;
    Ok(solver.formants(af))
}

/// `H(f)` at the given frequencies (Hz, >= 0).
pub fn transfer_function(
    af: &AreaFunction,
    settings: &TransferSettings,
    freqs_hz: &[f64],
) -> Result<Vec<Complex64>, AcousticsError> {
    if let Some(f) = freqs_hz.iter().find(|f| !(f.is_finite() && **f >= 0.0)) {
        return Err(AcousticsError::InvalidSettings(format!("frequency {f} Hz")));
    }
    let mut solver = FormantSolver::new(*settings, FormantSettings::default())?;
    solver.load(af);
    Ok(solver.h_many(freqs_hz))
}

/// Most points of a [`spectrum`] (a 0.005 Hz step at 5 kHz).
pub const MAX_SPECTRUM_POINTS: usize = 1_000_000;
/// Highest `max_freq_hz` of a [`spectrum`] (Hz), as for [`FormantSettings::max_freq_hz`].
pub const MAX_SPECTRUM_FREQ_HZ: f64 = 1.0e6;

/// `H(f)` on `n_points` frequencies evenly spaced from 0 to `max_freq_hz` inclusive:
/// `max_freq_hz` in (0, [`MAX_SPECTRUM_FREQ_HZ`]], `n_points` 2 to [`MAX_SPECTRUM_POINTS`].
pub fn spectrum(
    af: &AreaFunction,
    settings: &TransferSettings,
    max_freq_hz: f64,
    n_points: usize,
) -> Result<Spectrum, AcousticsError> {
    if !(max_freq_hz.is_finite() && max_freq_hz > 0.0 && max_freq_hz <= MAX_SPECTRUM_FREQ_HZ) {
        return Err(AcousticsError::InvalidSettings(format!(
            "spectrum max_freq_hz {} Hz: must be in (0, {}] Hz",
            crate::error::compact_number(max_freq_hz),
            crate::error::compact_number(MAX_SPECTRUM_FREQ_HZ)
        )));
    }
    // Before the allocation: an absurd count must not try to allocate it.
    if !(2..=MAX_SPECTRUM_POINTS).contains(&n_points) {
        return Err(AcousticsError::InvalidSettings(format!(
            "spectrum n_points: {n_points} points, must be 2 to at most {MAX_SPECTRUM_POINTS}"
        )));
    }
    let freqs_hz: Vec<f64> = (0..n_points)
        .map(|k| max_freq_hz * k as f64 / (n_points - 1) as f64)
        .collect();
    let h = transfer_function(af, settings, &freqs_hz)?;
    Ok(Spectrum { freqs_hz, h })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::acoustics::{Section, SideBranch};

    #[test]
    fn parabola_vertex_is_exact_for_a_parabola() {
        let p = |x: f64| 3.0 * (x - 1.7) * (x - 1.7) + 0.4;
        let (x, a, y) = parabola_vertex(0.0, p(0.0), 1.0, p(1.0), 3.0, p(3.0)).unwrap();
        assert!((x - 1.7).abs() < 1e-12 && (a - 3.0).abs() < 1e-12 && (y - 0.4).abs() < 1e-12);
    }

    #[test]
    fn uniform_tube_lossless_is_exact() {
        let af = AreaFunction::uniform_tube(17.5, 3.0, 35).unwrap();
        let f = formants(
            &af,
            &TransferSettings::lossless(),
            &FormantSettings::default(),
        )
        .unwrap();
        assert_eq!(f.len(), 5);
        for (n, &fr) in f.frequencies().iter().enumerate() {
            let expected = (2 * n + 1) as f64 * SOUND_SPEED / (4.0 * 17.5);
            assert!(
                (fr - expected).abs() < 1e-3 * expected,
                "F{}: {fr} vs {expected}",
                n + 1
            );
        }
    }

    #[test]
    fn lossless_h_matches_closed_form() {
        // Uniform lossless tube, p = 0 at the lips: H = 1 / cos(kL).
        let af = AreaFunction::uniform_tube(17.5, 3.0, 7).unwrap();
        let h =
            transfer_function(&af, &TransferSettings::lossless(), &[0.0, 321.0, 1234.0]).unwrap();
        for (hh, f) in h.iter().zip([0.0, 321.0, 1234.0]) {
            let k = 2.0 * std::f64::consts::PI * f / SOUND_SPEED;
            let expected = 1.0 / (k * 17.5).cos();
            assert!(
                (hh.re - expected).abs() < 1e-9 * expected.abs().max(1.0) && hh.im.abs() < 1e-9
            );
        }
    }

    #[test]
    fn side_branch_splits_and_adds_a_zero() {
        let af = AreaFunction::uniform_tube(17.5, 3.0, 35).unwrap();
        let with = af
            .clone()
            .with_side_branch(SideBranch {
                position_cm: 2.1,
                sections: vec![Section::new(1.75, 0.5)],
            })
            .unwrap();
        // Quarter-wave resonance of the closed branch: 35000 / (4 * 1.75) = 5000 Hz, a zero of H.
        let h = transfer_function(
            &with,
            &TransferSettings::lossless(),
            &[4990.0, 5000.0, 5010.0],
        )
        .unwrap();
        assert!(h[1].norm() < 1e-6 * h[0].norm().max(h[2].norm()), "{h:?}");
        // Two equal branches at one point act like one of double area.
        let two = af
            .clone()
            .with_side_branch(SideBranch::piriform_fossa())
            .unwrap()
            .with_side_branch(SideBranch::piriform_fossa())
            .unwrap();
        let mut double = SideBranch::piriform_fossa();
        double.sections.iter_mut().for_each(|s| s.area_cm2 *= 2.0);
        let one = af.with_side_branch(double).unwrap();
        let s = TransferSettings::lossless();
        let a = transfer_function(&two, &s, &[1000.0, 3000.0]).unwrap();
        let b = transfer_function(&one, &s, &[1000.0, 3000.0]).unwrap();
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).norm() < 1e-9 * x.norm());
        }
    }

    #[test]
    fn glottal_impedance_damps_and_tends_to_closed() {
        let af = AreaFunction::uniform_tube(17.5, 3.0, 35).unwrap();
        let fs = FormantSettings::default();
        let closed = formants(&af, &TransferSettings::default(), &fs).unwrap();
        let with = |resistance: f64| TransferSettings {
            glottis: Glottis::Impedance {
                resistance,
                inertance: 0.0,
            },
            ..TransferSettings::default()
        };
        // A large glottal resistance is nearly closed; a moderate one widens F1 most.
        let nearly = formants(&af, &with(1e9), &fs).unwrap();
        for (a, b) in closed.frequencies().iter().zip(nearly.frequencies()) {
            assert!((a - b).abs() < 1e-3 * a);
        }
        let open = formants(&af, &with(100.0), &fs).unwrap();
        assert!(
            open.bandwidths()[0] > closed.bandwidths()[0] + 10.0,
            "{:?}",
            open.bandwidths()
        );
        assert!(with(0.0).validate().is_err());
    }

    #[test]
    fn pressure_rises_6_db_per_octave_over_flow() {
        let h = Complex64::new(1.0, 0.0);
        let p1 = pressure_at_distance(h, 500.0, 30.0).norm();
        let p2 = pressure_at_distance(h, 1000.0, 30.0).norm();
        assert!((p2 / p1 - 2.0).abs() < 1e-12);
    }

    #[test]
    fn closed_tract_has_no_formants_and_zero_h() {
        let mut areas = vec![3.0; 35];
        areas[20] = 0.0;
        let af = AreaFunction::uniform_sections(0.5, &areas).unwrap();
        let f = formants(
            &af,
            &TransferSettings::default(),
            &FormantSettings::default(),
        )
        .unwrap();
        assert!(f.is_empty());
        let sp = spectrum(&af, &TransferSettings::default(), 5000.0, 11).unwrap();
        assert!(sp.magnitude_db().iter().all(|&d| d == DB_FLOOR));
    }
}
