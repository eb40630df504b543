//! The errors several modules share: configuration values and names, the atomistic core's,
//! and the RS-cell library's (error/base.rs), with the reading of a TOML file whose errors
//! name its line and key.
//!
//! Every other error lives beside its code, one enum per module, and a layer's error wraps
//! the errors of the layers below it (a run's `RunError` holds the stress service's and the
//! mesh's). Messages are lowercase, name the file and the line, key, step, element or point
//! where there is one, and say what was expected and what was found.

pub mod base;

pub use base::{AtomisticError, ConfigError, LibraryError};
