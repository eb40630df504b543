//! The words of a data file's lines: comments stripped, numbers parsed, errors at a line.

use std::path::Path;

use crate::error::base::AtomisticError;

/// A data-file error at `line` (from 1) of `path`.
pub(super) fn err(path: &Path, line: usize, message: impl Into<String>) -> AtomisticError {
    AtomisticError::DataFile {
        path: path.display().to_string(),
        line,
        message: message.into(),
    }
}

/// A finite number, or an error naming `what` at `line`.
pub(super) fn parse_f64(
    s: Option<&str>,
    path: &Path,
    line: usize,
    what: &str,
) -> Result<f64, AtomisticError> {
    let s = s.ok_or_else(|| err(path, line, format!("missing {what}")))?;
    let v: f64 = s
        .parse()
        .map_err(|_| err(path, line, format!("{what}: '{s}' is not a number")))?;
    if !v.is_finite() {
        return Err(err(path, line, format!("{what} is not finite ({s})")));
    }
    Ok(v)
}

/// An integer, as wide as a file may write one (an atom count of 2⁶⁴ − 1 is a count too
/// large, not a word that is no integer; callers check the range).
pub(super) fn parse_int(
    s: Option<&str>,
    path: &Path,
    line: usize,
    what: &str,
) -> Result<i128, AtomisticError> {
    let s = s.ok_or_else(|| err(path, line, format!("missing {what}")))?;
    s.parse()
        .map_err(|_| err(path, line, format!("{what}: '{s}' is not an integer")))
}

/// A data file's comment-free, trimmed line.
pub(super) fn strip(l: &str) -> String {
    l.split('#').next().unwrap_or("").trim().to_string()
}
