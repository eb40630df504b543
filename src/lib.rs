//! # mstz — FE² multiscale simulation of plastic flow in glasses
//!
//! mstz implements the coarse-grained Parrinello–Rahman (CG-PR) multiscale method of
//! Urata & Li (2018). Data flows one way: the [`atomistic`] core evaluates Lennard-Jones
//! binary glass cells and relaxes them; the [`rs_cell`] library quenches and stores the
//! 250-atom glasses each quadrature point samples; the [`stress`] service maps a point's
//! cell by F, relaxes it and returns P; [`io`] reads and writes LAMMPS data files.
//! All atomistic quantities are in reduced LJ units (sigma_AA, eps_AA, unit mass).

// `!(x > 0.0)` is deliberate throughout: it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod atomistic;
pub mod diagnostics;
pub mod error;
pub mod fe;
pub mod io;
pub mod output;
pub mod rs_cell;
pub mod scene;
pub mod stability;
pub mod stress;
pub mod units;

pub use error::{Error, Result};
