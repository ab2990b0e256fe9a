//! Typed errors. Every error carries enough context (file, line, what was expected) for a
//! person to fix the input without a debugger.

use std::path::PathBuf;

/// Result alias used throughout footfall.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in footfall.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A BVH file (or text) could not be parsed.
    #[error(transparent)]
    Bvh(#[from] BvhError),

    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file involved.
        path: PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },

    /// The legs of a skeleton could not be found, or a rig file is wrong.
    #[error("{0}")]
    Rig(String),

    /// Data that footfall cannot represent (for example a joint with two rotation channels
    /// for the BVH writer).
    #[error("unsupported: {0}")]
    Unsupported(String),

    /// A database file is not valid (wrong magic or version, truncated, damaged).
    #[error("invalid database: {0}")]
    Database(String),

    /// An argument out of its documented range.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
}

impl Error {
    /// Wraps an I/O error with the path it happened on.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}

/// A BVH parse error: where it happened and what was expected there.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}:{column}: expected {expected}, found {found}")]
pub struct BvhError {
    /// File name (or `<memory>` for text parsed from a string).
    pub file: String,
    /// 1-based line.
    pub line: usize,
    /// 1-based column (in characters; BVH is ASCII).
    pub column: usize,
    /// What the parser expected at this place.
    pub expected: String,
    /// What it found instead (`end of file` when the text ended).
    pub found: String,
}
