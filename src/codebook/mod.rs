//! Codebooks of muscle-activation patterns (MAPs) with what they produce.
//!
//! A codebook is a table of entries, each one MAP run through the forward model, with the
//! static-equilibrium outputs the inverse solver needs. This module is independent of the
//! forward model: anything implementing [`ForwardModel`] can fill a codebook.
//!
//! ## Pieces
//! - [`sampling`]: which MAPs go into a codebook (scrambled Sobol sequence over per-muscle
//!   ranges, the antagonist rule, extra density around speech targets).
//! - [`build()`]: the parallel, shardable, resumable build driver.
//! - [`mod@format`]: the binary file format, [`read`], [`read_expecting`].
//! - [`merge()`] and [`info()`]: joining shards and describing a file.
//! - [`search`]: k-nearest-neighbour search in a normalised formant space.
//!
//! ## Units of an entry
//! | field | unit |
//! |---|---|
//! | MAP | activation, dimensionless, in [0, 1], one per muscle |
//! | areas | cm², `n_sections` equal-length sections from glottis to lips |
//! | length | cm (total vocal-tract length) |
//! | formants, bandwidths | Hz (F1-F4, B1-B4) |
//! | points | **mm**, incisor frame (origin at the upper incisor tip, +x anterior, +y up) |
//! | flags | bitset, see [`Flags`] |
//!
//! Points are millimetres (not cm) because codebooks are compared to XRMB data and shown to
//! people in mm; everything else follows the crate's CGS convention.

pub mod build;
pub mod format;
pub mod forward;
pub mod merge;
pub mod sampling;
pub mod search;
pub mod toy;

pub use build::{build, BuildOptions, BuildReport, Shard};
pub use format::{read, read_expecting, Codebook, CodebookHeader, EntryView};
pub use forward::{default_sampling, ModelForward, FORWARD_REVISION};
pub use merge::{info, merge, target_coverage, CodebookInfo, MergeReport, TargetCoverage};
pub use sampling::{apply_antagonist_rule, SamplingSpec, SpeechCentres};
pub use search::{brute_force_knn, FormantIndex, FormantSpace, KdTree};

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Errors of the codebook layer. Every file problem has its own variant so that callers (and
/// users reading the message) can tell a truncated download from a corrupted byte or a
/// codebook built for another model.
#[derive(Debug, thiserror::Error)]
pub enum CodebookError {
    /// A structural problem that fits no more specific variant.
    #[error("invalid codebook: {0}")]
    Format(String),
    /// The file does not start with the codebook magic bytes.
    #[error("{path}: not a vtinv codebook (wrong magic bytes)")]
    BadMagic {
        /// The file read.
        path: PathBuf,
    },
    /// The file was written by another (older or newer) version of the format.
    #[error(
        "{path}: codebook format version {found} is not supported (this vtinv reads version \
         {supported}); rebuild the codebook with this vtinv"
    )]
    UnsupportedVersion {
        /// The file read.
        path: PathBuf,
        /// Format version stored in the file.
        found: u32,
        /// The version this vtinv reads ([`format::FORMAT_VERSION`]).
        supported: u32,
    },
    /// The file ends before the size its header declares.
    #[error("{path}: truncated codebook: {actual} bytes, expected {expected} ({what})")]
    Truncated {
        /// The file read.
        path: PathBuf,
        /// Bytes the file needs at least to hold the part named by `what`.
        expected: u64,
        /// Bytes the file has.
        actual: u64,
        /// The part cut short: `"file header"`, `"header"` or `"entry records"`.
        what: &'static str,
    },
    /// The file is longer than its header declares.
    #[error("{path}: {extra} unexpected trailing bytes after the codebook")]
    TrailingBytes {
        /// The file read.
        path: PathBuf,
        /// Bytes beyond the declared size.
        extra: u64,
    },
    /// A checksum does not match: the file was corrupted after it was written.
    #[error(
        "{path}: corrupted codebook: {part} checksum mismatch (stored {stored:#010x}, \
         computed {computed:#010x})"
    )]
    Corrupt {
        /// The file read.
        path: PathBuf,
        /// Which checksum failed: `"header"` or `"file"`.
        part: &'static str,
        /// CRC32 stored in the file.
        stored: u32,
        /// CRC32 of the bytes read.
        computed: u32,
    },
    /// The codebook was built with another model or speaker.
    #[error(
        "{path}: codebook built for model/speaker fingerprint {found:#018x}, but the current \
         model/speaker is {expected:#018x}; rebuild it"
    )]
    FingerprintMismatch {
        /// The file read.
        path: PathBuf,
        /// Fingerprint stored in the codebook.
        found: u64,
        /// Fingerprint of the current model and speaker ([`ForwardModel::fingerprint`]).
        expected: u64,
    },
    /// A shard of a build where a whole codebook is needed (inversion).
    #[error(
        "{path}: this is shard {index}/{count} of a codebook build (entries {start}..{end} of \
         {total}); merge the shards first (vtinv codebook merge PARTS... --out FILE)"
    )]
    Shard {
        /// The file read.
        path: PathBuf,
        /// Shard index (0-based).
        index: u32,
        /// Number of shards of the build.
        count: u32,
        /// First entry stored (inclusive).
        start: u64,
        /// End of the entries stored (exclusive).
        end: u64,
        /// Entries N of the whole build.
        total: u64,
    },
    /// Parts given to [`merge()`] do not come from the same build.
    #[error("cannot merge {path}: {field} differs from {first}: {found} vs {expected}")]
    MergeMismatch {
        /// The part that differs.
        path: PathBuf,
        /// The first part given, which the others are compared to.
        first: PathBuf,
        /// What differs (e.g. `"seed"`, `"entry layout"`).
        field: &'static str,
        /// The value in `path`.
        found: String,
        /// The value in `first`.
        expected: String,
    },
    /// Shards missing from a merge.
    #[error("cannot merge: missing shard(s) {missing:?} of {count} (entries {gaps})")]
    MissingShards {
        /// Missing shard indices (0-based); empty when the parts have different shard counts.
        missing: Vec<u32>,
        /// Shard count of the first part.
        count: u32,
        /// The uncovered entry ranges, as text (`a..b, c..d`, end exclusive).
        gaps: String,
    },
    /// Shards given twice to a merge.
    #[error("cannot merge: duplicated shard(s) {duplicated:?} ({detail})")]
    DuplicateShards {
        /// Shard indices given more than once.
        duplicated: Vec<u32>,
        /// Which files hold them, as text.
        detail: String,
    },
    /// Shards of a merge whose entry ranges overlap (e.g. from different shard counts).
    #[error("cannot merge: overlapping shards: {detail}")]
    OverlappingShards {
        /// The overlapping files and their entry ranges, as text.
        detail: String,
    },
    /// A journal (`OUT.partial`) exists but belongs to another build.
    #[error(
        "{path}: cannot resume from this journal: {reason}; delete it or build without \
         --resume"
    )]
    JournalMismatch {
        /// The journal file.
        path: PathBuf,
        /// What differs from the current build.
        reason: String,
    },
    /// The sampling specification or build options are inconsistent.
    #[error("invalid codebook specification: {0}")]
    Spec(String),
    /// The forward model returned data that does not fit its own layout.
    #[error("forward model output for entry {entry} does not fit the layout: {reason}")]
    ModelOutput {
        /// Global entry index in the build.
        entry: u64,
        /// What does not fit.
        reason: String,
    },
    /// The build stopped early on request (test hook `stop_after_chunks`); the journal is kept.
    #[error("build interrupted after {chunks_done} chunk(s); resume to finish")]
    Interrupted {
        /// Chunks computed and journalled in this run.
        chunks_done: usize,
    },
    /// Building a rayon thread pool failed.
    #[error("thread pool: {0}")]
    ThreadPool(String),
    /// Reading or writing a file failed.
    #[error(transparent)]
    Io(#[from] crate::io::IoError),
}

/// What every entry of a codebook holds: names and sizes, fixed for one model and speaker.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EntryLayout {
    /// One name per muscle, in MAP order (e.g. `GGp`, `HG`).
    pub muscle_names: Vec<String>,
    /// One name per stored point, e.g. control points and `T1`..`T4`, `MNI`, `MNM`, `UL`, `LL`.
    pub point_names: Vec<String>,
    /// Number of equal-length area-function sections.
    pub n_sections: usize,
}

/// Number of formants (and bandwidths) stored per entry: F1-F4.
pub const N_FORMANTS: usize = 4;

impl EntryLayout {
    /// Number of f32 values of one stored entry record, the flags word included.
    pub fn record_words(&self) -> usize {
        self.muscle_names.len()
            + self.n_sections
            + 1
            + 2 * N_FORMANTS
            + 2 * self.point_names.len()
            + 1
    }

    /// Bytes of one stored entry record.
    pub fn record_bytes(&self) -> usize {
        4 * self.record_words()
    }

    /// Index of a muscle by name.
    pub fn muscle_index(&self, name: &str) -> Option<usize> {
        self.muscle_names.iter().position(|n| n == name)
    }

    /// Index of a point by name.
    pub fn point_index(&self, name: &str) -> Option<usize> {
        self.point_names.iter().position(|n| n == name)
    }
}

/// Validity flags of an entry (a bitset). [`Flags::is_valid`] decides what the search indexes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Flags(pub u32);

impl Flags {
    /// The tract is closed somewhere (minimum area at or below the closure threshold): formants
    /// are not defined. Invalid.
    pub const CLOSURE: u32 = 1;
    /// The tongue touches the palate or teeth (informational; the entry stays valid).
    pub const CONTACT: u32 = 2;
    /// The static equilibrium did not converge. Invalid.
    pub const NON_CONVERGENCE: u32 = 4;
    /// Set by the build driver when the model returned a non-finite formant or area. Invalid.
    pub const NON_FINITE: u32 = 8;
    /// Bits that make an entry invalid for search.
    pub const INVALID_MASK: u32 = Self::CLOSURE | Self::NON_CONVERGENCE | Self::NON_FINITE;

    /// True when any bit of `bit` (one of the constants above, or several or-ed) is set.
    pub fn contains(self, bit: u32) -> bool {
        self.0 & bit != 0
    }
    /// True when none of [`Flags::INVALID_MASK`] is set.
    pub fn is_valid(self) -> bool {
        self.0 & Self::INVALID_MASK == 0
    }
}

/// What the forward model produces for one MAP (everything except the MAP itself).
#[derive(Debug, Clone, PartialEq)]
pub struct EntryData {
    /// Area function, cm², `layout.n_sections` values from glottis to lips.
    pub areas: Vec<f64>,
    /// Total vocal-tract length, cm.
    pub length_cm: f64,
    /// F1-F4, Hz.
    pub formants: [f64; N_FORMANTS],
    /// B1-B4, Hz.
    pub bandwidths: [f64; N_FORMANTS],
    /// Points in mm, incisor frame, in `layout.point_names` order.
    pub points_mm: Vec<[f64; 2]>,
    /// What went wrong or was noticed; the build adds [`Flags::NON_FINITE`] itself.
    pub flags: Flags,
}

/// A forward model that can fill a codebook: maps a MAP to its static-equilibrium outputs.
///
/// `evaluate` is called from several threads at once and must be a pure function of the MAP
/// (same MAP, same output, bit for bit): determinism of codebook files depends on it.
pub trait ForwardModel: Sync {
    /// Names and sizes of what [`ForwardModel::evaluate`] returns.
    fn layout(&self) -> EntryLayout;
    /// A hash of everything that changes the outputs (model version, parameters, speaker).
    /// Stored in the codebook; a codebook is refused for a model with another fingerprint.
    fn fingerprint(&self) -> u64;
    /// Run the model for one MAP (`map.len() == layout().muscle_names.len()`, values in [0, 1]).
    /// Failures are reported through [`EntryData::flags`], not by panicking.
    fn evaluate(&self, map: &[f64]) -> EntryData;

    /// Entries evaluated together by [`ForwardModel::evaluate_group`]: the build cuts the entry
    /// index range into groups `g·G .. (g+1)·G` (the last one shorter) and never splits a
    /// group between shards or threads, so a model may share work inside a group (e.g. warm
    /// starts of its static solves) and files stay independent of sharding and threads.
    /// Must be at least 1; 1 (the default) means entries are independent.
    fn group_size(&self) -> usize {
        1
    }

    /// Evaluate one whole group of MAPs (in entry order), one result per MAP. The result must
    /// be a pure function of the group's MAPs. The default evaluates each MAP alone.
    fn evaluate_group(&self, maps: &[Vec<f64>]) -> Vec<EntryData> {
        maps.iter().map(|m| self.evaluate(m)).collect()
    }
}

/// FNV-1a 64-bit hash: a small, stable hash for fingerprints of specifications (stable across
/// platforms and Rust versions, unlike `std::hash`).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}
