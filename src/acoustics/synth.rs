//! Time-domain synthesis: a glottal source through a time-varying Kelly-Lochbaum reflection
//! line, radiated and written as WAV.
//!
//! ## The tube
//! The tract is cut into `N` cells of equal length `dx = c / fs_int`, so a wave crosses one
//! cell per internal sample (rate `fs_int = M fs`, `M` the oversampling factor). `M` is chosen
//! so that `dx <= 2 * max_length_error * L_min`; rounding `N = L / dx` to an integer then
//! changes the length by at most `max_length_error` (1 % by default; 112 kHz and
//! `dx = 0.31 cm` at 16 kHz output for a 17.5 cm tract). Each cell's area is the mean of the
//! area function over the cell (volume preserving; a cell touching a closure is closed).
//!
//! Waves are pressure waves. At the junction of cells `i`, `i+1` with reflection coefficient
//! `r = (A_i - A_{i+1}) / (A_i + A_{i+1})`, one multiply scatters them:
//! `w = r (f_i - b_{i+1})`, `f_{i+1} <- f_i + w`, `b_i <- b_{i+1} + w`. Closed cells (area 0)
//! hold no waves (their propagation factor is 0), so `r = +-1` at their ends makes both
//! neighbours see a rigid wall: no flow passes and nothing grows without bound.
//!
//! ## Boundaries and losses, matched to [`super::transfer`]
//! - Glottis: ideal volume-velocity source `U_g` (closed glottis): the wave entering cell 0 is
//!   `b_0 + Zc_0 U_g`; optionally a glottal resistance in parallel.
//! - Lips: the reflection filter of the same radiation load `R_r || L_r` as the frequency
//!   model, `R(s) = (Z_r - Zc) / (Z_r + Zc)`, discretised by the bilinear transform at
//!   `fs_int`; without radiation an ideal open end (`R = -1`).
//! - Yielding walls (default on, `wall_vibration`): every junction carries the wall of the
//!   half cells beside it as a shunt with the same impedance per unit area as the frequency
//!   model, `m v' + r v + k x = P`. The junction pressure is `P = Q - alpha v` (`Q` the
//!   rigid-wall junction pressure, `alpha = rho c S / (A_i + A_{i+1})`, `S` the wall area),
//!   solved implicitly together with the wall's velocity update, which is stable for any
//!   parameters. So the walls raise F1 and widen the low bandwidths as in the frequency model.
//! - Viscous and thermal losses: a frequency-independent attenuation `exp(-alpha dx)` per cell
//!   and pass, `alpha = K / sqrt(A)` the small-loss attenuation constant of the frequency-domain
//!   line at `loss_reference_hz` (with `wall_vibration = false` the resistive part of the wall
//!   admittance is folded into `K` too). This reproduces bandwidths roughly, not their growth
//!   with frequency.
//! - Side branches: reflection lines of their own (`round(length / dx)` cells, rigid far end)
//!   joined to the main line by an N-port junction at the nearest cell boundary; in a moving
//!   tract they follow the nearest frame. Their length is quantised to `dx` like the tract.
//!
//! ## Output
//! Lip volume velocity `U_L` is differentiated (first difference at `fs_int`) into the far-field
//! pressure `p = rho / (2 pi r) dU_L/dt` at `listener_distance_cm` (piston in a baffle, as in
//! [`super::transfer::pressure_at_distance`]), converted to pascal, multiplied by `gain`,
//! low-pass filtered (windowed sinc, cut-off 0.45 fs) and decimated to `fs`. The scale is
//! physical, not normalised (use [`normalize_peak`] for that), so a closed tract stays silent.
//! All noise comes from a seeded xorshift generator: the same inputs give bitwise identical
//! samples.

use std::path::Path;

use super::constants::{
    ADIABATIC_CONSTANT, AIR_DENSITY, AIR_VISCOSITY, SOUND_SPEED, THERMAL_DIFFUSIVITY,
};
use super::transfer::WallParameters;
use super::{AcousticsError, AreaFunction};

/// Glottal flow source: Rosenberg (1971) pulses, type C, plus flow-modulated aspiration noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GlottalSource {
    /// Peak of the pulsatile (AC) flow (cm^3/s). Default 300.
    pub amplitude_cm3_s: f64,
    /// Constant (DC) flow under the pulses (cm^3/s). Default 50 (it does not radiate, but
    /// it loads the tract as in speech).
    pub dc_flow_cm3_s: f64,
    /// Open phase as a fraction of the period. Default 0.6.
    pub open_quotient: f64,
    /// Opening over closing duration. Default 2.
    pub speed_quotient: f64,
    /// RMS of the aspiration noise relative to the AC amplitude, modulated by the pulse.
    /// Default 0.02.
    pub aspiration: f64,
    /// Seed of the noise generator.
    pub seed: u64,
}

impl Default for GlottalSource {
    fn default() -> Self {
        GlottalSource {
            amplitude_cm3_s: 300.0,
            dc_flow_cm3_s: 50.0,
            open_quotient: 0.6,
            speed_quotient: 2.0,
            aspiration: 0.02,
            seed: 0x005e_ed0f_7ac7,
        }
    }
}

impl GlottalSource {
    /// Pulse shape in [0, 1] at phase `phi` in [0, 1).
    pub fn pulse(&self, phi: f64) -> f64 {
        let tp = self.open_quotient * self.speed_quotient / (1.0 + self.speed_quotient);
        let tn = self.open_quotient / (1.0 + self.speed_quotient);
        if phi < tp {
            (0.5 * (1.0 - fast_cos(std::f64::consts::PI * phi / tp))).max(0.0)
        } else if phi < tp + tn {
            fast_cos(0.5 * std::f64::consts::PI * (phi - tp) / tn).max(0.0)
        } else {
            0.0
        }
    }
}

/// `cos x` for `x` in `[0, pi]` (the pulse's range) by an odd Taylor polynomial of
/// `sin(pi/2 - x)` to degree 15: error below 1e-11, a fraction of the cost of `cos`, and the
/// same on every platform (deterministic output).
#[inline]
fn fast_cos(x: f64) -> f64 {
    let y = std::f64::consts::FRAC_PI_2 - x.clamp(0.0, std::f64::consts::PI);
    let y2 = y * y;
    // Coefficients of y^15, y^13, ..., y^1: (-1)^k / (2k + 1)!.
    let mut p = -1.0 / 1_307_674_368_000.0;
    for d in [
        1.0 / 6_227_020_800.0,
        -1.0 / 39_916_800.0,
        1.0 / 362_880.0,
        -1.0 / 5040.0,
        1.0 / 120.0,
        -1.0 / 6.0,
        1.0,
    ] {
        p = p * y2 + d;
    }
    p * y
}

/// Settings of the time-domain synthesiser.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SynthesisSettings {
    /// Output sample rate (Hz). Default 16 000.
    pub sample_rate_hz: u32,
    /// Largest relative tract-length error from cell quantisation. Default 0.01.
    pub max_length_error: f64,
    /// Per-cell attenuation (see module docs). Default true.
    pub losses: bool,
    /// Yielding walls as a mass-resistance-stiffness shunt at every junction (the same wall
    /// impedance as the frequency-domain model, so the wall raises F1 as there). Default true.
    pub wall_vibration: bool,
    /// Radiation load at the lips; false = ideal open end. Default true.
    pub radiation: bool,
    /// Frequency at which the frequency-domain losses are matched (Hz). Default 500.
    pub loss_reference_hz: f64,
    /// Wall parameters for the loss match. Default Sondhi & Schroeter (1987).
    pub wall: WallParameters,
    /// Glottal resistance in parallel with the source (acoustic ohm); None = closed glottis.
    pub glottal_resistance: Option<f64>,
    /// Glottal source.
    pub source: GlottalSource,
    /// Listener distance for the radiated pressure (cm). Default 30.
    pub listener_distance_cm: f64,
    /// Output sample = gain * pressure in Pa. Default 1.
    pub gain: f64,
    /// Geometry (reflection coefficients) update interval (s). Default 0.001.
    pub geometry_interval_s: f64,
}

impl Default for SynthesisSettings {
    fn default() -> Self {
        SynthesisSettings {
            sample_rate_hz: 16_000,
            max_length_error: 0.01,
            losses: true,
            wall_vibration: true,
            radiation: true,
            loss_reference_hz: 500.0,
            wall: WallParameters::default(),
            glottal_resistance: None,
            source: GlottalSource::default(),
            listener_distance_cm: 30.0,
            gain: 1.0,
            geometry_interval_s: 0.001,
        }
    }
}

impl SynthesisSettings {
    /// [`AcousticsError::InvalidSettings`] unless `sample_rate_hz` is 1000 to 384 000 Hz, `gain`
    /// finite, `max_length_error` in (1e-4, 0.5], other reals finite > 0, source flows finite,
    /// `open_quotient` in (0, 1], `speed_quotient` > 0, `aspiration` >= 0, and `wall` as
    /// [`super::WallParameters::validate`] (read only with `wall_vibration`, checked always).
    pub fn validate(&self) -> Result<(), AcousticsError> {
        self.wall.validate()?;
        let bad = |m: String| Err(AcousticsError::InvalidSettings(m));
        if !(1000..=384_000).contains(&self.sample_rate_hz) {
            return bad(format!(
                "sample rate {} Hz (1000..=384000)",
                self.sample_rate_hz
            ));
        }
        if !(self.max_length_error > 1e-4 && self.max_length_error <= 0.5) {
            return bad(format!(
                "max length error {} (1e-4..=0.5)",
                self.max_length_error
            ));
        }
        if !(self.loss_reference_hz.is_finite() && self.loss_reference_hz > 0.0) {
            return bad(format!("loss reference {} Hz", self.loss_reference_hz));
        }
        if !(self.listener_distance_cm.is_finite() && self.listener_distance_cm > 0.0) {
            return bad(format!(
                "listener distance {} cm",
                self.listener_distance_cm
            ));
        }
        if !self.gain.is_finite() {
            return bad(format!("gain {}", self.gain));
        }
        if !(self.geometry_interval_s.is_finite() && self.geometry_interval_s > 0.0) {
            return bad(format!("geometry interval {} s", self.geometry_interval_s));
        }
        if let Some(r) = self.glottal_resistance {
            if !(r.is_finite() && r > 0.0) {
                return bad(format!("glottal resistance {r}"));
            }
        }
        let s = &self.source;
        if !(s.amplitude_cm3_s.is_finite()
            && s.dc_flow_cm3_s.is_finite()
            && s.open_quotient > 0.0
            && s.open_quotient <= 1.0
            && s.speed_quotient > 0.0
            && s.speed_quotient.is_finite()
            && s.aspiration >= 0.0
            && s.aspiration.is_finite())
        {
            return bad(format!("glottal source {s:?}"));
        }
        Ok(())
    }

    /// Oversampling factor for a shortest tract length `min_length_cm`.
    pub fn oversampling(&self, min_length_cm: f64) -> usize {
        let fs = self.sample_rate_hz as f64;
        let needed = SOUND_SPEED / (2.0 * self.max_length_error * min_length_cm.max(1e-3) * fs);
        (needed.ceil() as usize).clamp(1, 4096)
    }
}

/// Attenuation-constant factor `K` (so that `alpha = K / sqrt(A)`, 1/cm with A in cm^2) of the
/// frequency-domain line at `freq_hz`, small-loss approximation
/// `alpha = R / (2 Zc) + (G + Re Y_wall) Zc / 2` with `S = 2 sqrt(pi A)`. `wall = None` leaves
/// out the wall term (when the walls are simulated as their own elements).
pub fn loss_constant(freq_hz: f64, wall: Option<&WallParameters>) -> f64 {
    let omega = 2.0 * std::f64::consts::PI * freq_hz;
    let rc = AIR_DENSITY * SOUND_SPEED;
    let viscous = (omega * AIR_DENSITY * AIR_VISCOSITY / 2.0).sqrt() / rc;
    let thermal =
        (ADIABATIC_CONSTANT - 1.0) * (THERMAL_DIFFUSIVITY * omega / 2.0).sqrt() / SOUND_SPEED;
    let walls = match wall {
        Some(w) => {
            let x = omega * w.mass - w.stiffness / omega;
            w.resistance * rc / (w.resistance * w.resistance + x * x)
        }
        None => 0.0,
    };
    std::f64::consts::PI.sqrt() * (viscous + thermal + walls)
}

/// Deterministic xorshift64* generator (seeded; no global state).
#[derive(Debug, Clone)]
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Rng {
        // splitmix64 scramble so that small seeds give good states (and 0 is allowed).
        let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        Rng((z ^ (z >> 31)) | 1)
    }
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Approximately standard normal (Irwin-Hall with 4 terms, unit variance).
    fn normal(&mut self) -> f64 {
        let s = self.uniform() + self.uniform() + self.uniform() + self.uniform();
        (s - 2.0) * 3.0f64.sqrt()
    }
}

/// A closed side branch as its own reflection line. Cell 0 opens into the main tract at a
/// main-tract junction; the last cell ends at a rigid wall.
#[derive(Debug, Clone, Default)]
struct BranchLine {
    /// Main-tract junction index `j`: between main cells `j - 1` and `j`.
    junction: usize,
    areas: Vec<f64>,
    refl: Vec<f64>,
    atten: Vec<f64>,
    /// Waves travelling away from the junction (arrived at each cell's far end) and towards it
    /// (arrived at each cell's near end), plus next-step buffers.
    f: Vec<f64>,
    b: Vec<f64>,
    nf: Vec<f64>,
    nb: Vec<f64>,
    /// Yielding walls of the branch: per internal junction `alpha`, `beta`, displacement,
    /// velocity (as in the main line), and the wall area the entrance contributes to the
    /// main-tract junction.
    wall_alpha: Vec<f64>,
    wall_beta: Vec<f64>,
    wall_x: Vec<f64>,
    wall_v: Vec<f64>,
    entry_wall_area: f64,
}

/// One yielding-wall shunt every this many junctions (carrying the wall of as many cells):
/// the wall matters below about 1 kHz, where 4 cells (1.25 cm at 112 kHz) are a small
/// fraction of a wavelength, and lumping it cuts the cost of the walls by 4.
const WALL_STRIDE: usize = 4;

const NO_WALL: usize = usize::MAX;

/// At most this many side branches are simulated (more are ignored).
const MAX_BRANCHES: usize = 8;

/// Perimeter of a circular cross-section of area `a` (cm).
fn perimeter(a: f64) -> f64 {
    2.0 * (std::f64::consts::PI * a).sqrt()
}

/// One junction with a yielding-wall shunt: the rigid-wall junction pressure `q`, wall
/// coefficients `alpha`, `beta` and state `(x, v)`; returns the junction pressure. Implicit in
/// the coupling, so stable for any parameters (see [`TubeSimulator::step`]).
/// `step = (T, T / m, T k / m)` with `T` the internal sample period.
#[inline(always)]
fn wall_junction(
    q: f64,
    (alpha, beta): (f64, f64),
    x: &mut f64,
    v: &mut f64,
    step: (f64, f64, f64),
) -> f64 {
    let (t, tm, tkm) = step;
    let vn = beta * (*v + tm * q - tkm * *x);
    *v = vn;
    *x += t * vn;
    q - alpha * vn
}

/// A Kelly-Lochbaum tube at the internal rate. `step` advances one internal sample.
#[derive(Debug, Clone)]
pub struct TubeSimulator {
    fs_int: f64,
    dx: f64,
    losses: bool,
    radiation: bool,
    loss_k: f64,
    /// Yielding walls: parameters, and per wall shunt (one every [`WALL_STRIDE`] junctions)
    /// its junction index, `alpha = rho c S / (A_i + A_{i+1})`,
    /// `beta = 1 / (1 + T (alpha + r) / m)`, wall displacement and velocity; `wall_of` maps a
    /// junction to its shunt (or `NO_WALL`).
    wall: Option<WallParameters>,
    wall_idx: Vec<usize>,
    wall_of: Vec<usize>,
    wall_alpha: Vec<f64>,
    wall_beta: Vec<f64>,
    wall_x: Vec<f64>,
    wall_v: Vec<f64>,
    glottal_resistance: Option<f64>,
    areas: Vec<f64>,
    refl: Vec<f64>,
    atten: Vec<f64>,
    f: Vec<f64>,
    b: Vec<f64>,
    nf: Vec<f64>,
    nb: Vec<f64>,
    // Lip reflection filter b_out = (n0 f + n1 f_prev - d1 b_prev) / d0.
    lip: [f64; 4],
    lip_f_prev: f64,
    lip_b_prev: f64,
    branches: Vec<BranchLine>,
}

impl TubeSimulator {
    /// A simulator for `af` at internal rate `fs_int = oversampling * sample_rate_hz`, where
    /// the oversampling follows from `af`'s length and `settings.max_length_error`.
    pub fn new(
        af: &AreaFunction,
        settings: &SynthesisSettings,
    ) -> Result<TubeSimulator, AcousticsError> {
        settings.validate()?;
        let m = settings.oversampling(af.total_length_cm());
        let mut sim = TubeSimulator::with_rate(settings, m as f64 * settings.sample_rate_hz as f64);
        sim.set_area_function(af);
        Ok(sim)
    }

    fn with_rate(settings: &SynthesisSettings, fs_int: f64) -> TubeSimulator {
        TubeSimulator {
            fs_int,
            dx: SOUND_SPEED / fs_int,
            losses: settings.losses,
            radiation: settings.radiation,
            loss_k: loss_constant(
                settings.loss_reference_hz,
                if settings.wall_vibration {
                    None
                } else {
                    Some(&settings.wall)
                },
            ),
            wall: if settings.wall_vibration {
                Some(settings.wall)
            } else {
                None
            },
            wall_idx: Vec::new(),
            wall_of: Vec::new(),
            wall_alpha: Vec::new(),
            wall_beta: Vec::new(),
            wall_x: Vec::new(),
            wall_v: Vec::new(),
            glottal_resistance: settings.glottal_resistance,
            areas: Vec::new(),
            refl: Vec::new(),
            atten: Vec::new(),
            f: Vec::new(),
            b: Vec::new(),
            nf: Vec::new(),
            nb: Vec::new(),
            lip: [0.0; 4],
            lip_f_prev: 0.0,
            lip_b_prev: 0.0,
            branches: Vec::new(),
        }
    }

    /// Internal sample rate (Hz).
    pub fn internal_rate_hz(&self) -> f64 {
        self.fs_int
    }

    /// Cell length (cm).
    pub fn cell_length_cm(&self) -> f64 {
        self.dx
    }

    /// Number of cells.
    pub fn cells(&self) -> usize {
        self.areas.len()
    }

    /// Simulated tract length (cm): cells times cell length.
    pub fn length_cm(&self) -> f64 {
        self.areas.len() as f64 * self.dx
    }

    /// Cells for `af`: `N = round(L / dx)` (at least 2), areas as cell means.
    pub fn set_area_function(&mut self, af: &AreaFunction) {
        let n = ((af.total_length_cm() / self.dx).round() as usize).max(2);
        // Uncapped: the cell count follows from the bounded length and the cell size.
        let cells: Vec<f64> = af
            .resample_unchecked(n)
            .sections()
            .iter()
            .map(|s| s.area_cm2)
            .collect();
        self.set_cell_areas(&cells);
        self.set_side_branches(af.side_branches());
    }

    fn attenuation(&self, a: f64) -> f64 {
        if a == 0.0 {
            0.0
        } else if self.losses {
            (-self.loss_k / a.sqrt() * self.dx).exp()
        } else {
            1.0
        }
    }

    /// Closed side branches (e.g. piriform fossae), each a reflection line of
    /// `round(length / dx)` cells (at least 1) attached at the main-tract junction nearest to
    /// its position. Call after [`TubeSimulator::set_cell_areas`] (the junction index depends
    /// on the number of main cells). Waves are kept where the cell count is unchanged.
    pub fn set_side_branches(&mut self, branches: &[super::SideBranch]) {
        let n = self.areas.len();
        let branches = &branches[..branches.len().min(MAX_BRANCHES)];
        self.branches.truncate(branches.len());
        while self.branches.len() < branches.len() {
            self.branches.push(BranchLine::default());
        }
        for (k, sb) in branches.iter().enumerate() {
            let cells: Vec<f64> = match AreaFunction::new(sb.sections.clone()) {
                Ok(a) => {
                    let m = ((a.total_length_cm() / self.dx).round() as usize).max(1);
                    a.resample_unchecked(m)
                        .sections()
                        .iter()
                        .map(|s| s.area_cm2)
                        .collect()
                }
                // An invalid branch (its fields are public) is a closed stub: no flow enters
                // it, and its length sizes nothing.
                Err(_) => vec![0.0],
            };
            let m = cells.len();
            let atten: Vec<f64> = cells.iter().map(|&a| self.attenuation(a)).collect();
            let line = &mut self.branches[k];
            line.junction = ((sb.position_cm / self.dx).round() as usize).clamp(1, n - 1);
            line.areas = cells;
            line.refl.clear();
            for i in 0..m.saturating_sub(1) {
                let (a1, a2) = (line.areas[i], line.areas[i + 1]);
                let sum = a1 + a2;
                line.refl
                    .push(if sum > 0.0 { (a1 - a2) / sum } else { 0.0 });
            }
            line.atten = atten;
            for v in [&mut line.f, &mut line.b, &mut line.nf, &mut line.nb] {
                v.resize(m, 0.0);
            }
            line.wall_alpha.clear();
            line.wall_beta.clear();
            line.wall_x.resize(m - 1, 0.0);
            line.wall_v.resize(m - 1, 0.0);
            line.entry_wall_area = 0.0;
            if let Some(w) = self.wall {
                let t = 1.0 / self.fs_int;
                let dx = self.dx;
                line.entry_wall_area = 0.5 * dx * perimeter(line.areas[0]);
                if m == 1 {
                    line.entry_wall_area *= 2.0;
                }
                for i in 0..m - 1 {
                    let (a1, a2) = (line.areas[i], line.areas[i + 1]);
                    let mut area = 0.5 * dx * (perimeter(a1) + perimeter(a2));
                    if i == m - 2 {
                        area += 0.5 * dx * perimeter(a2); // the closed end's half cell
                    }
                    let alpha = if a1 + a2 > 0.0 {
                        AIR_DENSITY * SOUND_SPEED * area / (a1 + a2)
                    } else {
                        0.0
                    };
                    line.wall_alpha.push(alpha);
                    line.wall_beta
                        .push(1.0 / (1.0 + t * (alpha + w.resistance) / w.mass));
                }
            }
            for i in 0..m {
                if line.atten[i] == 0.0 {
                    line.f[i] = 0.0;
                    line.b[i] = 0.0;
                }
            }
        }
    }

    /// Set the cell areas directly (glottis first). The number of cells may change: waves of
    /// cells that remain are kept, new cells start at rest.
    pub fn set_cell_areas(&mut self, areas: &[f64]) {
        let n = areas.len().max(2);
        self.areas.clear();
        self.areas.extend(
            areas
                .iter()
                .map(|&a| if a.is_finite() && a > 0.0 { a } else { 0.0 }),
        );
        self.areas.resize(n, 0.0);
        for v in [&mut self.f, &mut self.b, &mut self.nf, &mut self.nb] {
            v.resize(n, 0.0);
        }
        self.refl.clear();
        for i in 0..n - 1 {
            let (a1, a2) = (self.areas[i], self.areas[i + 1]);
            let sum = a1 + a2;
            self.refl
                .push(if sum > 0.0 { (a1 - a2) / sum } else { 0.0 });
        }
        self.atten.clear();
        for i in 0..n {
            let g = self.attenuation(self.areas[i]);
            self.atten.push(g);
        }
        // Wall shunts, one every WALL_STRIDE junctions, each carrying the wall of the
        // WALL_STRIDE cells around it (all cells' wall area is assigned exactly once).
        self.wall_idx.clear();
        self.wall_alpha.clear();
        self.wall_beta.clear();
        self.wall_of.clear();
        self.wall_of.resize(n - 1, NO_WALL);
        if let Some(w) = self.wall {
            let t = 1.0 / self.fs_int;
            let mut areas_acc: Vec<(usize, f64)> = Vec::with_capacity(n / WALL_STRIDE + 1);
            for c in 0..n {
                let j = ((c / WALL_STRIDE) * WALL_STRIDE + WALL_STRIDE / 2 - 1).min(n - 2);
                let wall_area = self.dx * perimeter(self.areas[c]);
                match areas_acc.last_mut() {
                    Some(last) if last.0 == j => last.1 += wall_area,
                    _ => areas_acc.push((j, wall_area)),
                }
            }
            for (j, wall_area) in areas_acc {
                let (a1, a2) = (self.areas[j], self.areas[j + 1]);
                let alpha = if a1 + a2 > 0.0 {
                    AIR_DENSITY * SOUND_SPEED * wall_area / (a1 + a2)
                } else {
                    0.0
                };
                self.wall_of[j] = self.wall_idx.len();
                self.wall_idx.push(j);
                self.wall_alpha.push(alpha);
                self.wall_beta
                    .push(1.0 / (1.0 + t * (alpha + w.resistance) / w.mass));
            }
        }
        self.wall_x.resize(self.wall_idx.len(), 0.0);
        self.wall_v.resize(self.wall_idx.len(), 0.0);
        // Branch junctions must stay inside the (possibly shorter) tract.
        for line in &mut self.branches {
            line.junction = line.junction.clamp(1, n - 1);
        }
        for i in 0..n {
            if self.atten[i] == 0.0 {
                self.f[i] = 0.0;
                self.b[i] = 0.0;
            }
        }
        // Lip reflection filter from Z_r = R || sL against Zc (all divided by rho c / A).
        let a = self.areas[n - 1];
        self.lip = if a == 0.0 {
            [1.0, 0.0, 1.0, 0.0] // closed lips: rigid, R = 1
        } else if !self.radiation {
            [-1.0, 0.0, 1.0, 0.0] // ideal open end, R = -1
        } else {
            let pi = std::f64::consts::PI;
            let r = 128.0 / (9.0 * pi * pi);
            let l = 8.0 * a.sqrt() / (3.0 * pi * pi.sqrt() * SOUND_SPEED); // L_r A / (rho c)
            let k = 2.0 * self.fs_int;
            // R(s) = (s l (r - 1) - r) / (s l (r + 1) + r), s = k (1 - z^-1) / (1 + z^-1).
            let (na, nb) = (l * (r - 1.0), -r);
            let (da, db) = (l * (r + 1.0), r);
            [k * na + nb, -k * na + nb, k * da + db, -k * da + db]
        };
    }

    /// Branch junctions: redo the scattering at each junction carrying branches as an N-port
    /// (pressure `P = 2 sum(A_k p_in,k) / sum(A_k)`, outgoing `P - p_in,k`), and advance the
    /// branch lines (rigid far end).
    // `k` indexes the branches, their saved wall states and the slice of earlier branches.
    #[allow(clippy::needless_range_loop)]
    fn scatter_branches(&mut self, saved: &[(f64, f64)]) {
        let nbr = self.branches.len();
        let rc = AIR_DENSITY * SOUND_SPEED;
        let t = 1.0 / self.fs_int;
        let (tm, tkm) = match self.wall {
            Some(w) => (t / w.mass, t * w.stiffness / w.mass),
            None => (0.0, 0.0),
        };
        for k in 0..nbr {
            let j = self.branches[k].junction;
            // The first branch at this junction handles all branches there.
            if self.branches[..k].iter().any(|l| l.junction == j) {
                continue;
            }
            let (a1, a2) = (self.areas[j - 1], self.areas[j]);
            let (f1, b2) = (self.f[j - 1], self.b[j]);
            let mut num = a1 * f1 + a2 * b2;
            let mut den = a1 + a2;
            let mut extra_wall = 0.0;
            for l in self.branches[k..].iter().filter(|l| l.junction == j) {
                num += l.areas[0] * l.b[0];
                den += l.areas[0];
                extra_wall += l.entry_wall_area;
            }
            let q = if den > 0.0 { 2.0 * num / den } else { 0.0 };
            let wi = self.wall_of.get(j - 1).copied().unwrap_or(NO_WALL);
            let p = match self.wall {
                Some(w) if den > 0.0 && wi != NO_WALL => {
                    // The main loop already advanced this junction's wall as a 2-port: undo,
                    // then solve the N-port with the main and branch-entrance walls together.
                    let main_area = self.wall_alpha[wi] * (a1 + a2) / rc;
                    let alpha = rc * (main_area + extra_wall) / den;
                    let beta = 1.0 / (1.0 + t * (alpha + w.resistance) / w.mass);
                    let (mut x, mut v) = saved[k];
                    let p = wall_junction(q, (alpha, beta), &mut x, &mut v, (t, tm, tkm));
                    self.wall_x[wi] = x;
                    self.wall_v[wi] = v;
                    p
                }
                _ => q,
            };
            self.nf[j] = self.atten[j] * (p - b2);
            self.nb[j - 1] = self.atten[j - 1] * (p - f1);
            for l in self.branches[k..].iter_mut().filter(|l| l.junction == j) {
                l.nf[0] = l.atten[0] * (p - l.b[0]);
            }
        }
        let walls = self.wall.is_some();
        for l in &mut self.branches {
            let m = l.areas.len();
            for i in 0..m - 1 {
                let (fi, bi1) = (l.f[i], l.b[i + 1]);
                let q = fi + bi1 + l.refl[i] * (fi - bi1);
                let p = if walls {
                    let (wa, wb) = (l.wall_alpha[i], l.wall_beta[i]);
                    wall_junction(
                        q,
                        (wa, wb),
                        &mut l.wall_x[i],
                        &mut l.wall_v[i],
                        (t, tm, tkm),
                    )
                } else {
                    q
                };
                l.nf[i + 1] = l.atten[i + 1] * (p - bi1);
                l.nb[i] = l.atten[i] * (p - fi);
            }
            // Rigid closed end: pressure reflection +1.
            l.nb[m - 1] = l.atten[m - 1] * l.f[m - 1];
            std::mem::swap(&mut l.f, &mut l.nf);
            std::mem::swap(&mut l.b, &mut l.nb);
        }
    }

    /// Reset all waves to rest.
    pub fn reset(&mut self) {
        for v in [&mut self.f, &mut self.b, &mut self.nf, &mut self.nb] {
            v.iter_mut().for_each(|x| *x = 0.0);
        }
        self.lip_f_prev = 0.0;
        self.lip_b_prev = 0.0;
        self.wall_x.iter_mut().for_each(|x| *x = 0.0);
        self.wall_v.iter_mut().for_each(|x| *x = 0.0);
        for line in &mut self.branches {
            for v in [
                &mut line.f,
                &mut line.b,
                &mut line.nf,
                &mut line.nb,
                &mut line.wall_x,
                &mut line.wall_v,
            ] {
                v.iter_mut().for_each(|x| *x = 0.0);
            }
        }
    }

    /// Advance one internal sample with glottal source flow `u_glottis` (cm^3/s); returns the
    /// volume velocity leaving the lips (cm^3/s).
    #[inline]
    pub fn step(&mut self, u_glottis: f64) -> f64 {
        let n = self.areas.len();
        let rc = AIR_DENSITY * SOUND_SPEED;
        // Glottis: the wave entering cell 0.
        let a0 = self.areas[0];
        let b0 = self.b[0];
        let f_in = if a0 == 0.0 {
            0.0
        } else {
            let zc = rc / a0;
            match self.glottal_resistance {
                None => b0 + zc * u_glottis,
                Some(rg) => (u_glottis + b0 * (1.0 / zc - 1.0 / rg)) / (1.0 / zc + 1.0 / rg),
            }
        };
        // Lips: reflected wave and outflow.
        let fl = self.f[n - 1];
        let [n0, n1, d0, d1] = self.lip;
        let b_out = (n0 * fl + n1 * self.lip_f_prev - d1 * self.lip_b_prev) / d0;
        self.lip_f_prev = fl;
        self.lip_b_prev = b_out;
        let u_lips = self.areas[n - 1] / rc * (fl - b_out);
        // Wall state of the branch junctions before the 2-port update (redone as N-ports).
        let mut saved = [(0.0, 0.0); MAX_BRANCHES];
        for (k, l) in self.branches.iter().enumerate().take(MAX_BRANCHES) {
            if let Some(&w) = self.wall_of.get(l.junction - 1) {
                if w != NO_WALL {
                    saved[k] = (self.wall_x[w], self.wall_v[w]);
                }
            }
        }
        // Junctions (one multiply each), then propagation with attenuation.
        {
            let (f, b, nf, nb) = (&self.f, &self.b, &mut self.nf, &mut self.nb);
            let (g, r) = (&self.atten, &self.refl);
            let it = f[..n - 1]
                .iter()
                .zip(&b[1..])
                .zip(r)
                .zip(nf[1..].iter_mut().zip(&g[1..]))
                .zip(nb[..n - 1].iter_mut().zip(&g[..n - 1]));
            for ((((&fi, &bi1), &ri), (nfi, &gf)), (nbi, &gb)) in it {
                let w = ri * (fi - bi1);
                *nfi = gf * (fi + w);
                *nbi = gb * (bi1 + w);
            }
            nf[0] = g[0] * f_in;
            nb[n - 1] = g[n - 1] * b_out;
        }
        if let Some(wp) = self.wall {
            // Wall junctions, redone: junction pressure P = Q - alpha v with Q the rigid-wall
            // pressure and v the wall velocity, solved implicitly with the wall's
            // m v' + r v + k x = P (stable for any wall parameters); the outgoing waves are P
            // minus the incoming ones.
            let t = 1.0 / self.fs_int;
            let step = (t, t / wp.mass, t * wp.stiffness / wp.mass);
            // Local slices: distinct &mut slices cannot alias, so nothing is reloaded per
            // iteration (with `self.` fields every store could alias every Vec buffer).
            let (f, b, nf, nb) = (&self.f[..], &self.b[..], &mut self.nf[..], &mut self.nb[..]);
            let (g, r) = (&self.atten[..], &self.refl[..]);
            let (wa, wb) = (&self.wall_alpha[..], &self.wall_beta[..]);
            let (wx, wv) = (&mut self.wall_x[..], &mut self.wall_v[..]);
            for (k, &i) in self.wall_idx.iter().enumerate() {
                let (fi, bi1) = (f[i], b[i + 1]);
                let q = fi + bi1 + r[i] * (fi - bi1);
                let p = wall_junction(q, (wa[k], wb[k]), &mut wx[k], &mut wv[k], step);
                nf[i + 1] = g[i + 1] * (p - bi1);
                nb[i] = g[i] * (p - fi);
            }
        }
        if !self.branches.is_empty() {
            self.scatter_branches(&saved[..self.branches.len()]);
        }
        std::mem::swap(&mut self.f, &mut self.nf);
        std::mem::swap(&mut self.b, &mut self.nb);
        if u_lips.is_finite() {
            u_lips
        } else {
            0.0
        }
    }
}

/// An F0 contour: piecewise linear through `(time_s, f0_hz)` points, constant outside.
/// `f0 <= 0` means unvoiced.
#[derive(Debug, Clone, PartialEq)]
pub struct F0Contour {
    points: Vec<(f64, f64)>,
}

impl F0Contour {
    /// `f0_hz` (Hz) at all times (`<= 0`: unvoiced throughout). Unchecked, unlike
    /// [`F0Contour::new`].
    pub fn constant(f0_hz: f64) -> F0Contour {
        F0Contour {
            points: vec![(0.0, f0_hz)],
        }
    }

    /// Points must have finite values and strictly increasing times.
    pub fn new(points: Vec<(f64, f64)>) -> Result<F0Contour, AcousticsError> {
        if points.is_empty() {
            return Err(AcousticsError::Synthesis("empty F0 contour".into()));
        }
        if points.iter().any(|p| !p.0.is_finite() || !p.1.is_finite())
            || points.windows(2).any(|w| w[1].0 <= w[0].0)
        {
            return Err(AcousticsError::Synthesis(
                "F0 contour needs finite values and strictly increasing times".into(),
            ));
        }
        Ok(F0Contour { points })
    }

    /// F0 (Hz) at time `t` (s): linear between the points, the first (last) point's value
    /// before (after) them.
    pub fn at(&self, t: f64) -> f64 {
        let p = &self.points;
        if t <= p[0].0 {
            return p[0].1;
        }
        match p.iter().position(|q| q.0 > t) {
            None => p[p.len() - 1].1,
            Some(i) => {
                let (t0, f0) = p[i - 1];
                let (t1, f1) = p[i];
                f0 + (f1 - f0) * (t - t0) / (t1 - t0)
            }
        }
    }
}

/// A frame's area profile on a fine normalised grid, with prefix sums for cell means.
struct Profile {
    length: f64,
    prefix: Vec<f64>,
    zero_prefix: Vec<f64>,
}

const PROFILE_BINS: usize = 512;

impl Profile {
    fn new(af: &AreaFunction) -> Profile {
        let bins = af
            .resample(PROFILE_BINS)
            .map(|r| r.sections().iter().map(|s| s.area_cm2).collect::<Vec<_>>())
            .unwrap_or_else(|_| vec![0.0; PROFILE_BINS]);
        let mut prefix = vec![0.0; PROFILE_BINS + 1];
        let mut zero_prefix = vec![0.0; PROFILE_BINS + 1];
        for (i, &a) in bins.iter().enumerate() {
            prefix[i + 1] = prefix[i] + a;
            zero_prefix[i + 1] = zero_prefix[i] + if a == 0.0 { 1.0 } else { 0.0 };
        }
        Profile {
            length: af.total_length_cm(),
            prefix,
            zero_prefix,
        }
    }

    fn interp(v: &[f64], x: f64) -> f64 {
        let x = x.clamp(0.0, PROFILE_BINS as f64);
        let i = (x.floor() as usize).min(PROFILE_BINS - 1);
        let t = x - i as f64;
        v[i] + (v[i + 1] - v[i]) * t
    }

    /// Mean area over normalised positions [u0, u1]; 0 if it overlaps a closure.
    fn mean(&self, u0: f64, u1: f64) -> f64 {
        let (x0, x1) = (u0 * PROFILE_BINS as f64, u1 * PROFILE_BINS as f64);
        if Self::interp(&self.zero_prefix, x1) - Self::interp(&self.zero_prefix, x0) > 1e-9 {
            return 0.0;
        }
        (Self::interp(&self.prefix, x1) - Self::interp(&self.prefix, x0)) / (x1 - x0).max(1e-12)
    }
}

/// Synthesise `duration_s` seconds of speech from area-function frames `(time_s, area
/// function)` (strictly increasing times; the tract is interpolated linearly between frames
/// and held before the first and after the last) and an F0 contour `f0(t)` in Hz (`<= 0` =
/// unvoiced). Returns samples at `settings.sample_rate_hz`, scaled as pressure in Pa times
/// `gain` (see module docs). Deterministic.
pub fn synthesize(
    frames: &[(f64, AreaFunction)],
    f0: &dyn Fn(f64) -> f64,
    duration_s: f64,
    settings: &SynthesisSettings,
) -> Result<Vec<f32>, AcousticsError> {
    settings.validate()?;
    if frames.is_empty() {
        return Err(AcousticsError::Synthesis("no area-function frames".into()));
    }
    if frames.iter().any(|f| !f.0.is_finite()) || frames.windows(2).any(|w| w[1].0 <= w[0].0) {
        return Err(AcousticsError::Synthesis(
            "frame times must be finite and strictly increasing".into(),
        ));
    }
    if !(0.0..=3600.0).contains(&duration_s) {
        return Err(AcousticsError::Synthesis(format!(
            "duration {duration_s} s (0..=3600)"
        )));
    }
    let fs = settings.sample_rate_hz as f64;
    let n_out = (duration_s * fs).round() as usize;
    let min_len = frames
        .iter()
        .map(|f| f.1.total_length_cm())
        .fold(f64::INFINITY, f64::min);
    let m = settings.oversampling(min_len);
    let fs_int = m as f64 * fs;
    let mut sim = TubeSimulator::with_rate(settings, fs_int);
    let profiles: Vec<Profile> = frames.iter().map(|f| Profile::new(&f.1)).collect();

    // Decimation filter: Blackman-windowed sinc, cut-off 0.45 fs, 8 output periods each side.
    let half = 8 * m;
    let taps = 2 * half + 1;
    let fc = 0.45 / m as f64; // cycles per internal sample
    let mut h: Vec<f64> = (0..taps)
        .map(|i| {
            let x = i as f64 - half as f64;
            let sinc = if x == 0.0 {
                2.0 * fc
            } else {
                (2.0 * std::f64::consts::PI * fc * x).sin() / (std::f64::consts::PI * x)
            };
            let t = i as f64 / (taps - 1) as f64;
            let w = 0.42 - 0.5 * (2.0 * std::f64::consts::PI * t).cos()
                + 0.08 * (4.0 * std::f64::consts::PI * t).cos();
            sinc * w
        })
        .collect();
    let sum: f64 = h.iter().sum();
    h.iter_mut().for_each(|x| *x /= sum);
    // Delay line stored twice so the last `taps` samples are always one contiguous slice.
    let mut line = vec![0.0f64; 2 * taps];
    let mut pos = 0usize;
    let delay_out = half / m; // = 8 output samples of filter delay, dropped
    let total_out = n_out + delay_out;

    let src = settings.source;
    let mut rng = Rng::new(src.seed);
    let pressure_scale = AIR_DENSITY / (2.0 * std::f64::consts::PI * settings.listener_distance_cm)
        * 0.1
        * settings.gain;
    let geometry_every = ((settings.geometry_interval_s * fs).round() as usize).max(1);
    let mut out = Vec::with_capacity(n_out);
    let mut phase = 0.0f64;
    let mut u_prev = 0.0f64;
    let mut cells: Vec<f64> = Vec::new();
    let mut last_key: Option<(usize, usize, u64)> = None;
    for k in 0..total_out {
        let t = k as f64 / fs;
        // Interpolated geometry at time t (skipped while the tract is held at one frame).
        let key = frame_weights(frames, t);
        if k % geometry_every == 0 && last_key != Some((key.0, key.1, key.2.to_bits())) {
            last_key = Some((key.0, key.1, key.2.to_bits()));
            let (ia, ib, w) = key;
            let (pa, pb) = (&profiles[ia], &profiles[ib]);
            let length = pa.length + (pb.length - pa.length) * w;
            let n = ((length / sim.dx).round() as usize).max(2);
            cells.clear();
            for j in 0..n {
                let (u0, u1) = (j as f64 / n as f64, (j + 1) as f64 / n as f64);
                let a = pa.mean(u0, u1);
                let b = pb.mean(u0, u1);
                cells.push(a + (b - a) * w);
            }
            sim.set_cell_areas(&cells);
            let nearest = if w < 0.5 { ia } else { ib };
            sim.set_side_branches(frames[nearest].1.side_branches());
        }
        let f0v = f0(t);
        let f0_now = if f0v.is_finite() && f0v > 0.0 {
            f0v.min(fs_int / 4.0)
        } else {
            0.0
        };
        for _ in 0..m {
            let ug = if f0_now > 0.0 {
                phase += f0_now / fs_int;
                if phase >= 1.0 {
                    phase -= 1.0; // f0 / fs_int < 1, so one wrap suffices
                }
                let p = src.pulse(phase);
                let noise = if src.aspiration > 0.0 {
                    src.aspiration * src.amplitude_cm3_s * (p + 0.05) * rng.normal()
                } else {
                    0.0
                };
                src.dc_flow_cm3_s + src.amplitude_cm3_s * p + noise
            } else {
                src.dc_flow_cm3_s
            };
            let ul = sim.step(ug);
            let p = (ul - u_prev) * fs_int * pressure_scale;
            u_prev = ul;
            line[pos] = p;
            line[pos + taps] = p;
            pos = (pos + 1) % taps;
        }
        // line[pos..pos + taps] holds the last `taps` samples, oldest first.
        let y: f64 = line[pos..pos + taps]
            .iter()
            .zip(h.iter().rev())
            .map(|(x, c)| x * c)
            .sum();
        if k >= delay_out {
            out.push(if y.is_finite() { y as f32 } else { 0.0 });
        }
    }
    Ok(out)
}

/// Frames bracketing time t and the interpolation weight of the second.
fn frame_weights(frames: &[(f64, AreaFunction)], t: f64) -> (usize, usize, f64) {
    let last = frames.len() - 1;
    if t <= frames[0].0 {
        return (0, 0, 0.0);
    }
    if t >= frames[last].0 {
        return (last, last, 0.0);
    }
    let i = frames.partition_point(|f| f.0 <= t).max(1) - 1;
    let (t0, t1) = (frames[i].0, frames[i + 1].0);
    (i, i + 1, ((t - t0) / (t1 - t0)).clamp(0.0, 1.0))
}

/// Scale samples so the largest magnitude is `peak` (no change if all are zero).
pub fn normalize_peak(samples: &mut [f32], peak: f32) {
    let max = samples.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    if max > 0.0 && max.is_finite() {
        let g = peak / max;
        samples.iter_mut().for_each(|x| *x *= g);
    }
}

/// Write mono 16-bit PCM WAV atomically (samples clamped to [-1, 1]).
pub fn write_wav(path: &Path, samples: &[f32], sample_rate_hz: u32) -> Result<(), crate::Error> {
    let bytes = encode_wav(path, samples, sample_rate_hz)?;
    crate::io::write_bytes_atomic(path, &bytes)?;
    Ok(())
}

/// The bytes of the mono 16-bit PCM WAV [`write_wav`] writes (`path` names the file in error
/// messages only).
pub fn encode_wav(
    path: &Path,
    samples: &[f32],
    sample_rate_hz: u32,
) -> Result<Vec<u8>, crate::Error> {
    if sample_rate_hz == 0 {
        return Err(AcousticsError::Wav {
            path: path.to_path_buf(),
            message: "sample rate 0 Hz".into(),
        }
        .into());
    }
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: sample_rate_hz,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let wav_err = |e: hound::Error| AcousticsError::Wav {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let mut cursor = std::io::Cursor::new(Vec::with_capacity(44 + 2 * samples.len()));
    {
        let mut writer = hound::WavWriter::new(&mut cursor, spec).map_err(wav_err)?;
        for &s in samples {
            let v = if s.is_finite() {
                s.clamp(-1.0, 1.0)
            } else {
                0.0
            };
            writer
                .write_sample((v * 32767.0).round() as i16)
                .map_err(wav_err)?;
        }
        writer.finalize().map_err(wav_err)?;
    }
    Ok(cursor.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rng_is_deterministic_and_roughly_normal() {
        let mut a = Rng::new(7);
        let mut b = Rng::new(7);
        let xs: Vec<f64> = (0..20000).map(|_| a.normal()).collect();
        let ys: Vec<f64> = (0..20000).map(|_| b.normal()).collect();
        assert_eq!(xs, ys);
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(
            mean.abs() < 0.05 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
    }

    #[test]
    fn fast_cos_is_accurate_on_the_pulse_range() {
        for i in 0..=1000 {
            let x = std::f64::consts::PI * i as f64 / 1000.0;
            assert!((fast_cos(x) - x.cos()).abs() < 1e-11, "{x}");
        }
    }

    #[test]
    fn rosenberg_pulse_shape() {
        let s = GlottalSource::default();
        assert!(s.pulse(0.0).abs() < 1e-11);
        assert!((s.pulse(0.4) - 1.0).abs() < 1e-11);
        assert_eq!(s.pulse(0.8), 0.0);
    }

    /// Relative change of the lip-flow peak of the lossless tube's impulse response between
    /// its first and its last 1000 samples.
    const LOSSLESS_PEAK_TOL: f64 = 1e-3;

    #[test]
    fn lossless_uniform_tube_conserves_energy_shape() {
        // A lossless tube closed at the glottis, open (p = 0) at the lips: lip flow impulse
        // response is bounded and the simulated length is within 1 %.
        let af = AreaFunction::uniform_tube(17.5, 3.0, 20).unwrap();
        let s = SynthesisSettings {
            losses: false,
            radiation: false,
            wall_vibration: false,
            ..Default::default()
        };
        let mut sim = TubeSimulator::new(&af, &s).unwrap();
        assert!((sim.length_cm() - 17.5).abs() <= 0.01 * 17.5);
        let mut peak: f64 = 0.0;
        let (mut first, mut last) = (0.0f64, 0.0f64);
        for k in 0..10000 {
            let u = sim.step(if k == 0 { 1.0 } else { 0.0 });
            peak = peak.max(u.abs());
            if k < 1000 {
                first = first.max(u.abs());
            } else if k >= 9000 {
                last = last.max(u.abs());
            }
        }
        assert!(peak <= 2.0 + 1e-9 && peak > 0.5, "{peak}");
        // Lossless: the pulse still circulates undamped after 9000 samples (hundreds of round
        // trips; measured: the same peak to the last bit); a spurious damping of 1e-5 per
        // round trip would show here.
        assert!(
            (last - first).abs() <= LOSSLESS_PEAK_TOL * first,
            "{first} -> {last}"
        );
    }

    #[test]
    fn frame_weights_bracket() {
        let af = AreaFunction::uniform_tube(17.5, 3.0, 5).unwrap();
        let frames = vec![(0.0, af.clone()), (0.1, af.clone()), (0.3, af)];
        assert_eq!(frame_weights(&frames, -1.0), (0, 0, 0.0));
        let (a, b, w) = frame_weights(&frames, 0.2);
        assert_eq!((a, b), (1, 2));
        assert!((w - 0.5).abs() < 1e-12);
        assert_eq!(frame_weights(&frames, 1.0).0, 2);
    }
}
