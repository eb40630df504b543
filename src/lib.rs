//! # mstz — FE² multiscale simulation of plastic flow in glasses
//!
//! mstz implements the coarse-grained Parrinello–Rahman (CG-PR) multiscale method of
//! Urata & Li (2018). Data flows one way:
//!
//! 1. a [`scene`] (TOML) is launched (scene/launch.rs): its library of glass cells
//!    ([`rs_cell`]) is loaded or built, its stress service ([`stress`]: exact relaxation,
//!    with the history-aware cache in front) built with its cache file and any checkpoint
//!    put back, and its mesh ([`fe`]) built with one quadrature-point state per element;
//! 2. the run loop (scene/run/mod.rs) has a macro solver take the steps of the loading
//!    program — explicit dynamics (each step: F per element, P from the service, the nodes
//!    moved by the internal forces) or quasi-static Newton (each load step: trials of F until
//!    the nodal forces balance, the cells as its material) — and hands each step to the
//!    outputs ([`output`]: CSV, VTU/PVD, maps, summary), the checkpoints and the progress bar;
//! 3. the service maps each point's cell by its F, relaxes it with the [`atomistic`] core
//!    (or serves a cached answer) and returns P;
//! 4. under MPI ([`parallel`]) each rank relaxes its own points and the ranks exchange every
//!    point's answer (scene/exchange.rs), so every rank steps the whole mesh identically and a
//!    run is bitwise the same on any number of ranks;
//! 5. what was written is read back by [`analysis`] (curves, legs, bands, comparisons,
//!    ablations) for `mstz analyse`, `mstz ablate`, [`reproduce`] and the Python module;
//!    [`diagnostics`] label STZ clusters; [`stability`] stress-tests the numerics.
//!
//! The modules stand in layers (tests/shape.rs keeps them): the base ([`files`], [`stop`],
//! [`version`], [`parallel`], [`error`], [`units`]), the physics ([`atomistic`], [`fe`], [`io`],
//! [`rs_cell`], [`stress`]), then [`output`], [`diagnostics`], [`scene`], [`analysis`] and
//! [`stability`], [`reproduce`]; each imports only from below. docs/architecture.md maps the
//! modules and says where to add a minimiser, a predictor, a serve policy or a service. All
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
pub mod version;
