//! File formats: LAMMPS data files and dumps, Gmsh meshes, ParaView VTU/PVD, and mstz's framed
//! binary files. The bounded read and the atomic write every format uses are
//! [`crate::files`]'s, re-exported here.

pub mod framed;
pub mod gmsh;
pub mod lammps_data;
pub mod lammps_dump;
pub mod vtu;
pub mod vtu_read;

pub use crate::files::{Input, read_input, remove_stale_temporaries, utf8_text, write_atomically};
