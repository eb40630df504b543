//! STZ diagnostics of chosen RS-cells: k-means atom clusters followed through the run,
//! Falk–Langer D²_min and the per-atom deformation gradient (paper section 5.3).
//!
//! A scene's `[diagnostics]` table names the cells and strains. During the run the chosen
//! points' relaxed configurations are kept at those strains ([`snapshots`]); at the end they
//! are saved to `clusters/snapshots.mstzsnap` and analysed into the report ([`report`]),
//! which `mstz report clusters RUN_DIR` can rebuild from the saved file alone. Without a
//! `[diagnostics]` table none of this runs and nothing is kept.

pub mod clusters;
pub mod local;
pub mod report;
pub mod snapshots;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::error::base::ConfigError;
use crate::io::framed::FileError;
use crate::output::plots::PlotError;
use crate::stress::StressError;

use clusters::{ClusterMeasures, cluster_measures, periodic_kmeans};
use local::{LocalFit, Pair, d2min, reference_neighbours, window_cutoff, windowed_f};
use snapshots::CellHistory;

/// Why the diagnostics could not be made; each names the element or file.
#[derive(Debug, Error)]
pub enum DiagnosticsError {
    #[error("element {element}: no recorded states")]
    NoStates { element: usize },
    #[error("element {element} was not recorded")]
    NotRecorded { element: usize },
    #[error("k = {k} must lie in 1..={atoms} (the number of atoms)")]
    ClusterCount { k: usize, atoms: usize },
    #[error("k-means failed: {0}")]
    KMeans(String),
    #[error("element {element}: {source}")]
    Cell {
        element: usize,
        #[source]
        source: Box<DiagnosticsError>,
    },
    #[error("element {element}: re-relaxing the state at step {step} for diagnostics: {source}")]
    Relax {
        element: usize,
        step: usize,
        #[source]
        source: StressError,
    },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Plot(#[from] PlotError),
    #[error(transparent)]
    File(#[from] FileError),
}

impl DiagnosticsError {
    pub(crate) fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| Self::Io {
            path: path.display().to_string(),
            source,
        }
    }
}

/// The `[diagnostics]` table of a scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DiagnosticsSpec {
    /// Element ids whose cells are followed.
    pub elements: Vec<usize>,
    /// Also follow the N cells with the most plastic events by the end of the run.
    pub most_plastic: usize,
    /// Nominal strains at which the cells are recorded (each time the strain crosses one);
    /// the reference state is always recorded.
    pub at: Vec<f64>,
    /// Number of k-means clusters per cell (the paper uses 8).
    pub k: usize,
    /// Seed of the k-means initialisation.
    pub seed: u64,
    /// Radius h of the Gaussian window of the per-atom F (Å; paper: 5 Å).
    pub window_angstrom: f64,
    /// Reference-neighbour cutoff of D²_min (reduced length; the potential's 2.5 σ).
    pub d2min_cutoff: f64,
    /// Two atoms closer than this are bonded, for neighbour changes (reduced length; the
    /// first minimum of the Kob–Andersen g(r), about 1.45 σ).
    pub bond_cutoff: f64,
    /// Bins of the per-atom F13 histograms.
    pub histogram_bins: usize,
}

impl Default for DiagnosticsSpec {
    fn default() -> Self {
        Self {
            elements: Vec::new(),
            most_plastic: 0,
            at: Vec::new(),
            k: 8,
            seed: 1,
            window_angstrom: 5.0,
            d2min_cutoff: 2.5,
            bond_cutoff: 1.45,
            histogram_bins: 40,
        }
    }
}

impl DiagnosticsSpec {
    /// Checks the table against the mesh size; messages name the field.
    pub fn validate(&self, elements: Option<usize>) -> Result<(), ConfigError> {
        let bad = |field: &str, message: String| {
            ConfigError::value(format!("diagnostics.{field}"), message)
        };
        if self.elements.is_empty() && self.most_plastic == 0 {
            return Err(bad(
                "elements",
                "choose cells with `elements = [...]` or `most_plastic = N`".into(),
            ));
        }
        if self.at.is_empty() {
            return Err(bad("at", "give at least one nominal strain".into()));
        }
        if let Some(v) = self.at.iter().find(|v| !v.is_finite()) {
            return Err(bad("at", format!("must be finite, found {v}")));
        }
        if self.k == 0 {
            return Err(bad("k", "must be >= 1".into()));
        }
        for (field, v) in [
            ("window_angstrom", self.window_angstrom),
            ("d2min_cutoff", self.d2min_cutoff),
            ("bond_cutoff", self.bond_cutoff),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(bad(field, format!("must be finite and > 0, found {v}")));
            }
        }
        if self.histogram_bins == 0 {
            return Err(bad("histogram_bins", "must be >= 1".into()));
        }
        if let Some(n) = elements
            && let Some(e) = self.elements.iter().find(|&&e| e >= n)
        {
            return Err(bad(
                "elements",
                format!(
                    "element {e} does not exist (the mesh has {n} elements, ids 0..{})",
                    n.saturating_sub(1)
                ),
            ));
        }
        Ok(())
    }
}

/// Per-atom results at one recorded state.
#[derive(Debug, Clone, PartialEq)]
pub struct AtomResult {
    /// Falk–Langer fit (D²_min is its residual); None when invalid.
    pub d2min: Option<LocalFit>,
    /// The paper's windowed per-atom F; None when invalid.
    pub window: Option<LocalFit>,
    /// Unwrapped current position (reduced length, run frame).
    pub position: Vector3<f64>,
}

/// One recorded state of one cell, analysed.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameResult {
    pub step: usize,
    pub nominal_strain: f64,
    /// The cell's deformation gradient (the element's F).
    pub f: Matrix3<f64>,
    pub h: Matrix3<f64>,
    pub atoms: Vec<AtomResult>,
    pub clusters: Vec<ClusterMeasures>,
}

/// One followed cell, analysed.
#[derive(Debug, Clone, PartialEq)]
pub struct CellResult {
    pub element: usize,
    pub cell_id: usize,
    pub plastic_events: u64,
    pub types: Vec<u8>,
    /// Cluster of each atom, fixed in the reference state.
    pub labels: Vec<usize>,
    pub frames: Vec<FrameResult>,
}

/// Analyses one cell's history: labels in the reference frame, then every frame's per-atom
/// and per-cluster measures. `sigma_angstrom` converts the window radius to reduced units.
pub fn analyse_cell(
    history: &CellHistory,
    spec: &DiagnosticsSpec,
    sigma_angstrom: f64,
) -> Result<CellResult, DiagnosticsError> {
    let element = history.element;
    let reference = history
        .frames
        .first()
        .ok_or(DiagnosticsError::NoStates { element })?;
    let h0 = history.h0;
    let labels = periodic_kmeans(&h0, &reference.scaled, spec.k, spec.seed).map_err(|e| {
        DiagnosticsError::Cell {
            element,
            source: Box::new(e),
        }
    })?;
    let h_window = spec.window_angstrom / sigma_angstrom;
    let window_list = reference_neighbours(&h0, &reference.scaled, window_cutoff(h_window));
    let d2_list = reference_neighbours(&h0, &reference.scaled, spec.d2min_cutoff);
    let frames = history
        .frames
        .iter()
        .map(|frame| {
            let h = frame.f * h0;
            let pair = Pair::new(h0, h, &reference.scaled, &frame.scaled);
            let d2 = d2min(&pair, &d2_list);
            let window = windowed_f(&pair, &window_list, h_window);
            let clusters =
                cluster_measures(&pair, &labels, spec.k, &d2_list, spec.bond_cutoff, &d2);
            let atoms = (0..pair.s0.len())
                .map(|i| AtomResult {
                    d2min: d2[i],
                    window: window[i],
                    position: pair.current_position(i),
                })
                .collect();
            FrameResult {
                step: frame.step,
                nominal_strain: frame.nominal_strain,
                f: frame.f,
                h,
                atoms,
                clusters,
            }
        })
        .collect();
    Ok(CellResult {
        element: history.element,
        cell_id: history.cell_id,
        plastic_events: history.plastic_events,
        types: history.types.clone(),
        labels,
        frames,
    })
}
