//! Finite elements: tetrahedral meshes, their generators, and explicit total-Lagrangian
//! dynamics (paper section 5.2).

pub mod dynamics;
pub mod generate;
pub mod mesh;

pub use generate::{NotchedBar, box_mesh, notch_half_width};
pub use mesh::{Mesh, MeshError, TetGeometry};
