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
    /// No sections: an area function or side branch with none, or CSV text without a section
    /// row. The string names what is empty.
    #[error("empty {0}")]
    Empty(String),
    /// [`AcousticsError::Empty`] for a file: [`AreaFunction::read_csv`] found no section row.
    #[error("{path}: empty {what}")]
    EmptyFile {
        /// The file read.
        path: PathBuf,
        /// What is empty (e.g. `area function (no sections in the CSV)`).
        what: String,
    },
    /// A section length outside (0, [`MAX_SECTION_LENGTH_CM`]] cm, or not finite.
    #[error(
        "invalid {what}: section {section} has length {} cm (must be in (0, {max}] cm)",
        crate::error::compact_number(*value),
        max = area::MAX_SECTION_LENGTH_CM
    )]
    InvalidLength {
        /// `area function` or `side branch <index>`.
        what: String,
        /// 0-based index of the section (glottis first; for a branch, its opening first).
        section: usize,
        /// The length given (cm): not finite, <= 0 or above the bound.
        value: f64,
    },
    /// A section area outside [0, [`MAX_SECTION_AREA_CM2`]] cm², or not finite.
    #[error(
        "invalid {what}: section {section} has area {} cm^2 (must be in [0, {max}] cm^2)",
        crate::error::compact_number(*value),
        max = area::MAX_SECTION_AREA_CM2
    )]
    InvalidArea {
        /// `area function` or `side branch <index>`.
        what: String,
        /// 0-based index of the section (glottis first; for a branch, its opening first).
        section: usize,
        /// The area given (cm²): not finite, negative or above the bound.
        value: f64,
    },
    /// More than [`MAX_SECTIONS`] sections (checked before anything is allocated).
    #[error("invalid {what}: {count} sections (at most {max})", max = area::MAX_SECTIONS)]
    TooManySections {
        /// `area function` or `side branch <index>`.
        what: String,
        /// The number of sections asked for.
        count: usize,
    },
    /// A total length of the sections above [`MAX_TRACT_LENGTH_CM`].
    #[error(
        "invalid {what}: total length {} cm (at most {max} cm)",
        crate::error::compact_number(*length_cm),
        max = area::MAX_TRACT_LENGTH_CM
    )]
    TooLong {
        /// `area function` or `side branch <index>`.
        what: String,
        /// The total length of the sections given (cm).
        length_cm: f64,
    },
    /// A side branch whose position is not finite or outside `[0, total length)` of the main
    /// tract ([`AreaFunction::with_side_branch`]; bad branch sections give the section
    /// variants above, with `what` = `side branch <index>`).
    #[error("invalid side branch {index}: {message}")]
    SideBranch {
        /// 0-based index the branch would have among the area function's side branches.
        index: usize,
        /// What is wrong with it.
        message: String,
    },
    /// A malformed or out-of-range row in the text given to [`AreaFunction::from_csv_str`] or
    /// [`AreaFunction::parse_vowel_table`].
    #[error("line {line}: {message}")]
    Csv {
        /// 1-based line number in the text.
        line: usize,
        /// What is wrong with the row.
        message: String,
    },
    /// [`AcousticsError::Csv`] for a file, from [`AreaFunction::read_csv`].
    #[error("{path}: line {line}: {message}")]
    CsvFile {
        /// The file read.
        path: PathBuf,
        /// 1-based line number in the file.
        line: usize,
        /// What is wrong with the row.
        message: String,
    },
    /// Settings or arguments out of range: a failed `validate` of [`TransferSettings`],
    /// [`FormantSettings`] or [`SynthesisSettings`], a bad resample count, spectrum range or
    /// frequency, or a side branch given to [`lossless_resonances`]. The string names the value.
    #[error("invalid acoustics settings: {0}")]
    InvalidSettings(String),
    /// Unusable input of [`synthesize`] or [`F0Contour::new`]: no area-function frames, times
    /// not finite or not strictly increasing, a duration outside 0 to 3600 s, an empty contour.
    #[error("invalid synthesis input: {0}")]
    Synthesis(String),
    /// [`encode_wav`] or [`write_wav`] could not encode: sample rate 0 Hz or an encoder error.
    #[error("cannot encode WAV {path}: {message}")]
    Wav {
        /// The WAV file the bytes are for.
        path: PathBuf,
        /// Why encoding failed.
        message: String,
    },
}
