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

    /// An output would hold a number that is not finite (NaN or infinite): JSON has no
    /// such numbers, and writing `null` would silently lose it.
    #[error("{0} is not a finite number (NaN or infinite): nothing written")]
    NonFinite(String),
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

/// `Err(Error::NonFinite)` naming the first of `values` (name, value) that is NaN or
/// infinite.
pub fn check_finite<'a>(values: impl IntoIterator<Item = (&'a str, f64)>) -> Result<()> {
    match values.into_iter().find(|(_, v)| !v.is_finite()) {
        Some((name, _)) => Err(Error::NonFinite(format!("`{name}`"))),
        None => Ok(()),
    }
}

#[cfg(feature = "offline")]
/// Pretty JSON of `value`, or `Err(Error::NonFinite)` naming the field (as a path like
/// `characters[2].speed`) of the first number that is NaN or infinite, where `serde_json`
/// would write `null`.
pub fn to_json_pretty<T: serde::Serialize + ?Sized>(value: &T) -> Result<String> {
    let tree = serde_value::to_value(value)
        .map_err(|e| Error::Unsupported(format!("cannot write as JSON: {e}")))?;
    if let Some(path) = non_finite(&tree, String::new()) {
        let path = if path.is_empty() {
            "the value".to_string()
        } else {
            format!("`{path}`")
        };
        return Err(Error::NonFinite(path));
    }
    serde_json::to_string_pretty(value)
        .map_err(|e| Error::Unsupported(format!("cannot write as JSON: {e}")))
}

/// The path of the first non-finite number in `v`.
#[cfg(feature = "offline")]
fn non_finite(v: &serde_value::Value, at: String) -> Option<String> {
    use serde_value::Value;
    match v {
        Value::F32(x) if !x.is_finite() => Some(at),
        Value::F64(x) if !x.is_finite() => Some(at),
        Value::Option(Some(inner)) | Value::Newtype(inner) => non_finite(inner, at),
        Value::Seq(items) => items
            .iter()
            .enumerate()
            .find_map(|(i, item)| non_finite(item, format!("{at}[{i}]"))),
        Value::Map(entries) => entries.iter().find_map(|(k, item)| {
            let key = match k {
                Value::String(s) => s.clone(),
                other => format!("{other:?}"),
            };
            let path = if at.is_empty() {
                key
            } else {
                format!("{at}.{key}")
            };
            non_finite(item, path)
        }),
        _ => None,
    }
}

#[cfg(all(test, feature = "offline"))]
mod tests {
    use super::*;

    #[derive(serde::Serialize)]
    struct Inner {
        speed: f32,
    }

    #[derive(serde::Serialize)]
    struct Outer {
        name: String,
        characters: Vec<Inner>,
        mean: Option<f64>,
    }

    #[test]
    fn non_finite_numbers_are_errors_that_name_their_field() {
        let ok = Outer {
            name: "x".into(),
            characters: vec![Inner { speed: 1.0 }],
            mean: None,
        };
        assert!(to_json_pretty(&ok).unwrap().contains("\"speed\": 1.0"));
        let bad = Outer {
            characters: vec![Inner { speed: 1.0 }, Inner { speed: f32::NAN }],
            ..ok
        };
        let e = to_json_pretty(&bad).unwrap_err().to_string();
        assert!(e.contains("`characters[1].speed`"), "{e}");
        let bad = Outer {
            name: "y".into(),
            characters: vec![],
            mean: Some(f64::INFINITY),
        };
        assert!(
            to_json_pretty(&bad)
                .unwrap_err()
                .to_string()
                .contains("`mean`")
        );
        assert!(
            check_finite([("a", 1.0), ("b", f64::NAN)])
                .unwrap_err()
                .to_string()
                .contains("`b`")
        );
        assert!(check_finite([("a", 1.0)]).is_ok());
    }
}
