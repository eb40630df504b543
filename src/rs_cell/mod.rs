//! The RS-cell library: melt-and-quench glasses ([`quench`]) and their storage
//! ([`library`]).

pub mod library;
pub mod quench;

pub use library::{GlassCell, Library, LibrarySpec, default_library_path};
pub use quench::QuenchProtocol;
