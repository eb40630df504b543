//! The errors shared by several modules: configuration values and names, the atomistic
//! core's, and the RS-cell library's.

use std::path::Path;

use thiserror::Error;

/// Errors in configuration values and names.
#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("unknown {what} '{found}' (expected one of: {expected})")]
    UnknownName {
        what: &'static str,
        found: String,
        expected: &'static str,
    },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
    #[error("{field}: {message}")]
    Value { field: String, message: String },
}

/// Reads and parses the TOML file at `path` (its errors name the file, and the parser's
/// the line and key).
pub fn read_toml<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let name = || path.display().to_string();
    let text = read_text(path)?;
    toml::from_str(&text).map_err(|e: toml::de::Error| ConfigError::Parse {
        path: name(),
        message: toml_message(&text, &e),
    })
}

/// The error of a config value: `field` (a dotted key) and what is wrong with it.
pub fn value_error(field: &str, message: &str) -> ConfigError {
    ConfigError::value(field, message)
}

/// The text of the TOML (or other small text) file at `path`: at most 64 MB, UTF-8, no NUL.
pub fn read_text(path: &Path) -> Result<String, ConfigError> {
    let name = || path.display().to_string();
    let input = crate::files::Input {
        limit: 64 << 20,
        magic: b"",
        text: true,
        kind: "a text file",
    };
    let bytes = crate::files::read_input(path, input).map_err(|source| ConfigError::Io {
        path: name(),
        source,
    })?;
    crate::files::utf8_text(bytes).map_err(|(line, column)| ConfigError::Parse {
        path: name(),
        message: format!("line {line}, column {column}: not UTF-8 text"),
    })
}

/// A TOML error's message, with the line of an unknown key added: the parser reports a key
/// inside a tagged table (a mesh `kind`, a block `kind`) at the table's start.
pub fn toml_message(text: &str, e: &toml::de::Error) -> String {
    let message = e.to_string();
    let Some(key) = message
        .split("unknown field `")
        .nth(1)
        .and_then(|rest| rest.split('`').next())
    else {
        return message;
    };
    let lines: Vec<usize> = text
        .lines()
        .enumerate()
        .filter(|(_, l)| {
            l.trim_start()
                .strip_prefix(key)
                .is_some_and(|rest| rest.trim_start().starts_with('='))
        })
        .map(|(i, _)| i + 1)
        .collect();
    match lines.as_slice() {
        [] => message,
        [one] => format!("{message}(the key `{key}` is on line {one})"),
        more => format!("{message}(the key `{key}` is on lines {more:?})"),
    }
}

impl ConfigError {
    /// A value error of a field, `field: message`.
    pub fn value(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self::Value {
            field: field.into(),
            message: message.into(),
        }
    }

    /// The error with its field named inside table `prefix` (`prefix.field`).
    pub fn within(self, prefix: &str) -> Self {
        match self {
            Self::Value { field, message } => Self::Value {
                field: format!("{prefix}.{field}"),
                message,
            },
            other => other,
        }
    }
}

/// Errors of the atomistic core: cells, neighbour search, data files.
#[derive(Debug, Error)]
pub enum AtomisticError {
    #[error("cell matrix is singular or inverted (det h = {det:e}); volume must be > 0")]
    BadCell { det: f64 },
    #[error("deformation gradient has det F = {det:e} <= 0{context}")]
    InvertedDeformation { det: f64, context: String },
    #[error("non-finite value in {what}")]
    NonFinite { what: String },
    #[error(
        "a cutoff of {range} at this cell's density ({density:.4} atoms per unit volume) gives about {per_atom:.1e} neighbours per atom; at most {limit} are accepted (is the cutoff in the cell's length unit?)"
    )]
    TooManyNeighbours {
        range: f64,
        density: f64,
        per_atom: f64,
        limit: f64,
    },
    #[error("{path}:{line}: {message}")]
    DataFile {
        path: String,
        line: usize,
        message: String,
    },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// Errors reading or writing the RS-cell library.
#[derive(Debug, Error)]
pub enum LibraryError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not an mstz library file (bad magic bytes)")]
    BadMagic { path: String },
    #[error(
        "{path}: library format version {found}, this mstz reads version {expected}; rebuild it with `mstz library build`"
    )]
    Version {
        path: String,
        found: u32,
        expected: u32,
    },
    #[error(
        "{path}: checksum mismatch (stored {stored:08x}, computed {computed:08x}): file is corrupt or truncated"
    )]
    Checksum {
        path: String,
        stored: u32,
        computed: u32,
    },
    #[error("{path}: {reason}")]
    Length { path: String, reason: String },
    #[error("{path}: cannot decode library: {message}")]
    Decode { path: String, message: String },
    #[error("{path}: library is inconsistent: {message}")]
    Inconsistent { path: String, message: String },
    #[error("library has {len} cells, no cell {id}")]
    NoSuchCell { id: usize, len: usize },
    #[error("cannot encode library: {0}")]
    Encode(String),
    /// A data file given to `library import` that is not a usable glass.
    #[error("{path}: {message}")]
    Import { path: String, message: String },
    /// A data file given to `library import` that does not parse.
    #[error(transparent)]
    Read(AtomisticError),
    /// The library's settings are invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A glass could not be made.
    #[error(transparent)]
    Quench(AtomisticError),
}
