//! The atomistic core: Lennard-Jones binary mixtures in general periodic cells.
//!
//! - [`potential`]: pair potentials and the three cutoff treatments;
//! - [`cell`]: the periodic cell with a general 3×3 matrix;
//! - [`neighbour`]: Verlet lists that include every periodic image in range;
//! - [`system`]: atoms, and the one-pass energy / force / virial kernel;
//! - [`minimise`]: CG, FIRE 2.0 and L-BFGS behind one trait, with a driver;
//! - [`relax`]: fixed-cell relaxation of a system;
//! - [`hessian`]: the translation-lifted atomic Hessian;
//! - [`elastic`]: Born and relaxed elastic tangents;
//! - [`voigt`]: symmetric tensors as six-vectors (Voigt and Mandel);
//! - [`md`]: velocity Verlet, Langevin thermostat, zero-stress barostat.

pub mod cell;
pub mod elastic;
pub mod hessian;
pub mod md;
pub mod minimise;
pub mod neighbour;
pub mod potential;
pub mod relax;
pub mod system;
pub mod voigt;

pub use cell::Cell;
pub use potential::{CutoffKind, LennardJones, Mixture, PairPotential};
pub use system::{Evaluation, Request, System, Workspace};
