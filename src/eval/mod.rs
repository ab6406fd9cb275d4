//! Evaluation against X-ray microbeam (XRMB) ground truth.
//!
//! ## Units and frame
//! XRMB files hold **micrometres** and **microseconds**; they are converted at the edge, in the
//! readers and writers of [`xrmb`]. Inside this module (and the crate) positions are **cm** and
//! times **s**. Reported figures (RMSE, distances, residuals) are **mm**, the unit of the
//! field. The coordinate frame is the XRMB one, which is also vtinv's: origin at the tip of the
//! upper central incisors, +x anterior along the maxillary occlusal plane, +y superior.
//!
//! ## Pieces
//! - [`xrmb`]: `.txy`, `PAL.DAT` and `PHA.DAT` readers and writers.
//! - [`align`]: similarity transform (scale, rotation, translation) from vtinv's speaker to the
//!   recorded one, fitted to the palate outline (optionally the pharyngeal wall); optional
//!   affine correction of the tongue region fitted on a calibration window only.
//! - [`calibrate`]: that correction cross-validated over a speaker folder (fitted on the other
//!   tasks, leave one task out).
//! - [`mod@score`]: resampling estimates to the XRMB frame times, RMSE / Pearson r / Euclidean
//!   distance per pellet, pellet-to-outline distances.
//! - [`run`]: one inversion against one task (speaker alignment, scores, report, CSV table),
//!   the library side of `vtinv eval`.
//! - [`fixture`]: synthetic XRMB-format fixtures (no real XRMB data may be committed).

pub mod align;
pub mod calibrate;
pub mod fixture;
pub mod run;
pub mod score;
pub mod xrmb;

pub use align::{
    align_palate, fit_affine, fit_affine_correction, fit_similarity, Affine, AlignSettings,
    Alignment, Similarity,
};
pub use calibrate::{leave_one_task_out, CrossValidatedScore, FolderTaskData};
pub use fixture::{synth_txy, write_fixture, FixtureOptions, FixturePaths};
pub use run::{
    evaluate, folder_listing, folder_tasks, format_csv, matching_wav, model_palate,
    split_midsagittal_wall, AlignmentReport, Estimate, EvalSettings, Evaluation, FolderListing,
    FolderTask, PalateInputs, TaskFiles,
};
pub use score::{
    outline_distances, paired_frames, point_to_polyline_distance, pooled_uncertainty,
    resample_track, score, score_pooled, score_uncertainty, uncertainty_pairs, uncertainty_score,
    DimScore, OutlineScore, PelletScore, PelletUncertainty, PooledScore, ScoreReport,
    ScoreSettings, SpreadTrack, UncertaintyScore, UNCERTAINTY_COVERAGE_FACTOR,
};
pub use xrmb::{
    parse_pal, parse_pha, parse_txy, read_pal, read_pha, read_txy, write_pal, write_pha, write_txy,
    Pellet, PelletTrack, Point, Txy,
};

use std::path::PathBuf;

/// Errors of the evaluation layer.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A problem that fits no more specific variant.
    #[error("invalid XRMB data: {0}")]
    Xrmb(String),
    /// The file has no data lines.
    #[error("{path}: empty file, no {what}")]
    Empty {
        /// The file (as named to the reader).
        path: PathBuf,
        /// What it should have held: "frames", "palate points" or "pharyngeal wall points".
        what: &'static str,
    },
    /// A line with the wrong number of columns.
    #[error("{path}:{line}: expected {expected} columns, found {found}")]
    ColumnCount {
        /// The file (as named to the reader).
        path: PathBuf,
        /// Line number, 1-based.
        line: usize,
        /// Columns a `.txy` line has (17).
        expected: usize,
        /// Whitespace-separated values on the line.
        found: usize,
    },
    /// A value that is not an integer.
    #[error("{path}:{line}: column {column}: {value:?} is not an integer")]
    NotANumber {
        /// The file (as named to the reader).
        path: PathBuf,
        /// Line number, 1-based.
        line: usize,
        /// Column on the line, 1-based (in a `.txy`, column 1 is the time).
        column: usize,
        /// The value as written.
        value: String,
    },
    /// An integer beyond the 64-bit range.
    #[error("{path}:{line}: column {column}: {value} is out of range (beyond 64-bit integers)")]
    IntegerOutOfRange {
        /// The file (as named to the reader).
        path: PathBuf,
        /// Line number, 1-based.
        line: usize,
        /// Column on the line, 1-based (in a `.txy`, column 1 is the time).
        column: usize,
        /// The value as written.
        value: String,
    },
    /// A coordinate no pellet can have (1 m or more from the incisor), other than the missing
    /// code.
    #[error(
        "{path}:{line}: column {column}: {value} um is outside the XRMB range (|value| < 1000000 \
         um; 1000000 marks missing data in a .txy)"
    )]
    CoordinateRange {
        /// The file (as named to the reader).
        path: PathBuf,
        /// Line number, 1-based.
        line: usize,
        /// Column on the line, 1-based (in a `.txy`, column 1 is the time).
        column: usize,
        /// The coordinate, µm.
        value: i64,
    },
    /// Frame times that do not increase.
    #[error(
        "{path}:{line}: frame time {time_us} us does not increase (previous {previous_us} us)"
    )]
    TimeNotIncreasing {
        /// The file (as named to the reader).
        path: PathBuf,
        /// Line number, 1-based.
        line: usize,
        /// Frame time of this line, µs.
        time_us: i64,
        /// Frame time of the line before, µs.
        previous_us: i64,
    },
    /// A blank line before the end of the file.
    #[error("{path}:{line}: blank line inside the data")]
    BlankLine {
        /// The file (as named to the reader).
        path: PathBuf,
        /// Line number, 1-based.
        line: usize,
    },
    /// A palate outline with too few points, or a PHA.DAT with other than 2 points.
    #[error("{path}: {found} points, {expected}")]
    PointCount {
        /// The file read or written.
        path: PathBuf,
        /// Points it holds (or was given).
        found: usize,
        /// The requirement, in words.
        expected: &'static str,
    },
    /// An odd number of values in a point file.
    #[error("{path}:{line}: odd number of values (x without y)")]
    OddValues {
        /// The file (as named to the reader).
        path: PathBuf,
        /// Line of the last value, 1-based.
        line: usize,
    },
    /// A coordinate that cannot be written (reserved missing code or beyond the format).
    #[error("cannot write {what}: {value_cm} cm is outside the XRMB range (|value| < 100 cm)")]
    OutOfRange {
        /// Which value, e.g. `frame 3 pellet T1` (0-based frame) or `palate point 2`.
        what: String,
        /// The value, cm (non-finite, or 100 cm or more in magnitude).
        value_cm: f64,
    },
    /// Alignment input or result problems.
    #[error("alignment: {0}")]
    Alignment(String),
    /// Scoring input problems (e.g. no overlap in time).
    #[error("scoring: {0}")]
    Score(String),
    /// A file could not be read or written (the path is in the inner error).
    #[error(transparent)]
    Io(#[from] crate::io::IoError),
}
