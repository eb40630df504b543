//! The RS-cell library: melt-and-quench glasses ([`quench`]), glasses imported from LAMMPS
//! data files ([`import`]) and their storage ([`library`]).

pub mod import;
pub mod library;
pub mod quench;

pub use import::{ImportOptions, import_library};
pub use library::{Fingerprints, GlassCell, Library, LibrarySpec, default_library_path};
pub use quench::QuenchProtocol;
