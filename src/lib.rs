//! # mstz — FE² multiscale simulation of plastic flow in glasses
//!
//! mstz implements the coarse-grained Parrinello–Rahman (CG-PR) multiscale method of
//! Urata & Li (2018). Data flows one way: a [`scene`] (TOML) is built into a mesh
//! ([`fe`]), one quadrature-point state per element sampling a glass of the [`rs_cell`]
//! library, and a stress service ([`stress`]: exact relaxation, with the history-aware
//! cache in front); each explicit FE step ([`fe::explicit`]) hands every element's F to the
//! service, which maps the point's cell by F, relaxes it with the [`atomistic`] core and
//! returns P; the internal forces move the nodes, and the run's [`output`] (CSV, VTU/PVD,
//! maps, summary) and [`diagnostics`] (STZ clusters) are written as the run goes. [`io`]
//! reads and writes the file formats (LAMMPS data and dumps, Gmsh, VTU, framed binary
//! files); [`reproduce`] runs a manifest's matrix of scenes and writes the page that reports
//! them; [`error`] gathers every module's error. docs/architecture.md maps the modules
//! and says where to add a minimiser, a predictor, a serve policy or a service. All
//! atomistic quantities are in reduced LJ units (sigma_AA, eps_AA, unit mass); the finite
//! elements work in SI.

// `!(x > 0.0)` is deliberate throughout: it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod analysis;
pub mod atomistic;
pub mod diagnostics;
pub mod error;
pub mod fe;
pub mod files;
pub mod io;
pub mod output;
pub mod parallel;
pub mod reproduce;
pub mod rs_cell;
pub mod scene;
pub mod stability;
pub mod stop;
pub mod stress;
pub mod units;
