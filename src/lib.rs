//! # vtinv — physiological articulatory inversion
//!
//! vtinv estimates how a speaker's vocal tract moved (tongue, jaw, hyoid, lips, muscle
//! activations, area function) from a speech recording, using the physiological articulatory
//! model of Dang & Honda: a mass-spring network of the tongue, jaw and hyoid driven by
//! Hill-type muscles.
//!
//! ## Pipeline (one module per stage)
//! - [`model`]: the forward physiological model (anatomy, tongue mesh, muscles, Houbolt
//!   integration, volume and condyle constraints, contact, static equilibrium).
//! - [`control`]: target-based control (muscle workspaces, stepwise controller, target
//!   sequences).
//! - [`acoustics`]: area function, transmission-line transfer function, formants, synthesis.
//! - [`analysis`]: reading WAV recordings, formant tracks (energy-weighted LPC with a
//!   closed-phase covariance refit on voiced frames, Burg elsewhere) and F0.
//! - [`codebook`]: muscle-activation patterns (MAPs) with their formants, stored and searched.
//! - [`inverse`]: from formant tracks to muscle activations, shapes and target sequences
//!   (codebook candidates, a smooth path, Gauss-Newton refinement by QPs, dynamic
//!   re-simulation).
//! - [`eval`]: X-ray microbeam (XRMB) readers, speaker alignment and scoring.
//!
//! ## Units (one convention inside)
//! Everything inside the library is CGS, as in the paper: lengths in **cm**, masses in **g**,
//! time in **s**, forces in **dyne**, frequencies in **Hz**. Conversions happen only at the
//! edges: XRMB files are micrometres ([`eval`]), codebook and JSON "points_mm" are millimetres,
//! WAV sample rates are Hz and samples are normalised to [-1, 1].
//!
//! ## Coordinate frame
//! Origin at the upper incisor tip, +x anterior (towards the lips), +y superior, +z to the
//! speaker's left; the XRMB frame, so evaluation needs no guessed transform.
//!
//! ## Errors
//! Each layer has its own `thiserror` enum, composed into [`Error`] with `#[from]`. Solver
//! outcomes that are not input errors (e.g. a static solve that stopped at its iteration limit)
//! are reported as status enums, not as `Err`.

// Every public item is documented; CI's `RUSTDOCFLAGS="-D warnings" cargo doc` turns a
// missing doc into a failure.
#![warn(missing_docs)]
// Numerical code: `!(a > b)` is the NaN-rejecting comparison, on purpose, and index loops over
// parallel arrays read closer to the formulas than iterator chains.
#![allow(
    clippy::neg_cmp_op_on_partial_ord,
    clippy::nonminimal_bool,
    clippy::needless_range_loop
)]

pub mod acoustics;
pub mod analysis;
pub mod codebook;
pub mod control;
pub mod error;
pub mod eval;
pub mod inverse;
pub mod io;
pub mod model;
pub mod svg;

pub use error::Error;

/// Version string written into every output file.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
