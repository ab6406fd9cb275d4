//! Vocal tract acoustics: area functions, transfer functions, formants and synthesis.
//!
//! ## Conventions
//! - **Units**: CGS throughout (cm, g, s, dyne, Hz); areas in cm^2, acoustic impedances in
//!   dyne s/cm^5 (acoustic ohms), volume velocity in cm^3/s. Physical constants live in
//!   [`constants`], with their sources.
//! - **Geometry**: an [`AreaFunction`] lists sections from the **glottis (index 0) to the
//!   lips (last)**. Side branches (e.g. piriform fossae) are closed tubes attached at a distance
//!   from the glottis.
//! - **Transfer function**: `H(f) = U_lips(f) / U_glottis(f)`, the ratio of the volume velocity
//!   leaving the lips to the volume velocity injected by an ideal flow source at the glottis.
//!   It is dimensionless and `H(0) = 1` for a lossless tract, so **0 dB means unit volume
//!   velocity gain**; magnitudes in dB are `20 log10 |H|`, floored at [`DB_FLOOR`] (used for a
//!   closed tract, where `H = 0`). Time convention `exp(+j 2 pi f t)`.
//! - **Formants** are the poles of `H`: each peak of `|H(f)|` found on a coarse grid is refined
//!   to the nearby complex root `F + j B/2` of `1/H` (Muller iterations); `F` is the formant
//!   frequency and `B` its -3 dB bandwidth (Hz). See [`transfer`].
//! - **Lossless reference**: [`mod@reference`] computes the resonances of the lossless tract
//!   (closed glottis, `p = 0` at the lips) by a different method, Sturm-sequence bisection of
//!   a finite-volume discretisation of Webster's horn equation, to check the fast path.
//! - **Synthesis**: [`synth`] runs a Kelly-Lochbaum reflection line at an oversampled internal
//!   rate, with the same radiation load and yielding-wall impedance as the frequency-domain
//!   model; its impulse response has the formants of the transfer function.
//!
//! ## Solvers and their settings
//! - [`TransferSettings`] (losses, glottis termination, wall parameters) for [`transfer`];
//!   defaults: all losses on, glottis closed. [`TransferSettings::lossless`] is the ideal tube.
//! - [`FormantSettings`] (frequency range, grid) for the formant search; defaults: up to 5
//!   formants below 5 kHz from an 80-point grid.
//! - [`SynthesisSettings`] for [`synth`]; defaults: 16 kHz output, length error < 1 %.

pub mod area;
pub mod constants;
pub mod from_model;
pub mod plot;
pub mod reference;
pub mod synth;
pub mod transfer;

use std::path::PathBuf;

pub use area::{
    AreaFunction, Section, SideBranch, MAX_SECTIONS, MAX_SECTION_AREA_CM2, MAX_SECTION_LENGTH_CM,
    MAX_TRACT_LENGTH_CM,
};
pub use from_model::area_function_of;
pub use plot::{
    area_function_panel, draw_area_function, draw_transfer_function, transfer_function_panel,
};
pub use reference::lossless_resonances;
pub use synth::{
    encode_wav, normalize_peak, synthesize, write_wav, F0Contour, GlottalSource, SynthesisSettings,
    TubeSimulator,
};
pub use transfer::{
    formants, spectrum, transfer_function, FormantSettings, FormantSolver, Formants, Glottis,
    Losses, Spectrum, TransferSettings, WallParameters, DB_FLOOR, MAX_FORMANTS,
    MAX_SPECTRUM_FREQ_HZ, MAX_SPECTRUM_POINTS,
};

/// Errors of the acoustics layer.
#[derive(Debug, thiserror::Error)]
pub enum AcousticsError {
    #[error("invalid area function: {0}")]
    AreaFunction(String),
    #[error("empty {0}")]
    Empty(String),
    #[error("{path}: empty {what}")]
    EmptyFile { path: PathBuf, what: String },
    #[error(
        "invalid {what}: section {section} has length {} cm (must be in (0, {max}] cm)",
        crate::error::compact_number(*value),
        max = area::MAX_SECTION_LENGTH_CM
    )]
    InvalidLength {
        what: String,
        section: usize,
        value: f64,
    },
    #[error(
        "invalid {what}: section {section} has area {} cm^2 (must be in [0, {max}] cm^2)",
        crate::error::compact_number(*value),
        max = area::MAX_SECTION_AREA_CM2
    )]
    InvalidArea {
        what: String,
        section: usize,
        value: f64,
    },
    #[error("invalid {what}: {count} sections (at most {max})", max = area::MAX_SECTIONS)]
    TooManySections { what: String, count: usize },
    #[error(
        "invalid {what}: total length {} cm (at most {max} cm)",
        crate::error::compact_number(*length_cm),
        max = area::MAX_TRACT_LENGTH_CM
    )]
    TooLong { what: String, length_cm: f64 },
    #[error("invalid side branch {index}: {message}")]
    SideBranch { index: usize, message: String },
    #[error("line {line}: {message}")]
    Csv { line: usize, message: String },
    #[error("{path}: line {line}: {message}")]
    CsvFile {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("invalid acoustics settings: {0}")]
    InvalidSettings(String),
    #[error("invalid synthesis input: {0}")]
    Synthesis(String),
    #[error("cannot encode WAV {path}: {message}")]
    Wav { path: PathBuf, message: String },
}
