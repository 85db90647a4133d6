//! The one error type of the crate.
//!
//! Every rejected input names the field it comes from, in the path syntax of
//! the scenario file (`objects[1].covariance`, `sensors[0].camera.c1`), so a
//! user can find the offending value without reading the code.

use std::path::PathBuf;

/// Everything that can go wrong in `activesense`.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A value of the scenario (or of a library call) is outside its domain.
    #[error("{field}: {message}")]
    Invalid {
        /// Path of the offending field, e.g. `objects[1].covariance`.
        field: String,
        /// What is wrong with it.
        message: String,
    },
    /// The scenario text is not valid JSON for the version-1 format
    /// (syntax error, unknown field, wrong type or array length).
    #[error("{field}: {message}")]
    Parse {
        /// Path of the offending field (`.` for the document itself).
        field: String,
        /// The parser's message, with line and column.
        message: String,
    },
    /// A file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// An output file could not be written.
    #[error("cannot write {}: {message}", path.display())]
    Output {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// A placement passed to a scoring call does not fit the problem.
    #[error("placements[{index}]: {message}")]
    Placement {
        /// Index of the placement in the batch.
        index: usize,
        /// What is wrong with it.
        message: String,
    },
    /// A search space (or a requested result size) that cannot be handled.
    #[error("search space: {0}")]
    SearchSpace(String),
    /// A backend that was asked for by name is not usable here.
    #[error("backend {backend}: {message}")]
    Backend {
        /// The backend's name.
        backend: String,
        /// Why it cannot be used.
        message: String,
    },
    /// A numerical failure (an information matrix that does not factor, a
    /// filter that diverged). For placement scoring and contact selection
    /// inside the representable range (README) seeing it is a bug; a tactile
    /// trial whose own nonlinear filter diverges at a wild estimate reports
    /// it as the reason that trial was skipped, and the run goes on.
    #[error("numerical failure: {0}")]
    Numerical(String),
}

/// `Result` with the crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// An [`Error::Invalid`] for `field` (a message that echoes a huge input
    /// is [`shortened`]).
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Invalid { field: shortened(field.into()), message: shortened(message.into()) }
    }
}

/// The most characters of an error's field or message; a longer one (it
/// echoes a bad input of that size) keeps its beginning and end.
pub const MAX_MESSAGE_CHARS: usize = 400;

/// `text`, or for one longer than [`MAX_MESSAGE_CHARS`] its first and last
/// characters around a note of how many were left out.
pub fn shortened(text: String) -> String {
    let n = text.chars().count();
    if n <= MAX_MESSAGE_CHARS {
        return text;
    }
    let keep = MAX_MESSAGE_CHARS / 2 - 20;
    let head: String = text.chars().take(keep).collect();
    let tail: String = text.chars().skip(n - keep).collect();
    format!("{head} … ({} characters left out) … {tail}", n - 2 * keep)
}
