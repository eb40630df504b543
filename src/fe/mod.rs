//! Finite elements: tetrahedral meshes, their generators, grip boundary conditions and
//! explicit total-Lagrangian dynamics (paper section 5.2).

pub mod dynamics;
pub mod explicit;
pub mod generate;
pub mod grips;
pub mod implicit;
pub mod mesh;
pub mod supports;

pub use generate::{NotchedBar, box_mesh, notch_half_width};
pub use mesh::{Mesh, MeshError, TetGeometry};
