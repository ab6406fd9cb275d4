//! Top-level error: one variant per pipeline layer.

/// Any error vtinv reports to a user. The CLI prints it and exits with code 2.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    #[error(transparent)]
    Control(#[from] crate::control::ControlError),
    #[error(transparent)]
    Acoustics(#[from] crate::acoustics::AcousticsError),
    #[error(transparent)]
    Analysis(#[from] crate::analysis::AnalysisError),
    #[error(transparent)]
    Codebook(#[from] crate::codebook::CodebookError),
    #[error(transparent)]
    Eval(#[from] crate::eval::EvalError),
    #[error(transparent)]
    Inverse(#[from] crate::inverse::InverseError),
    #[error(transparent)]
    Io(#[from] crate::io::IoError),
    /// A command-line argument that parses but makes no sense (e.g. a negative duration).
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
}
