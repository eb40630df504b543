//! The recorded states of followed cells, kept during a run and saved with the report.
//!
//! [`Recorder`] is what the run loop talks to: it records the candidate points at the
//! reference state and each time the nominal strain crosses a requested value, then picks
//! the followed cells (listed ones and the most plastic), re-relaxes exactly any recorded
//! state the cache had answered without a relaxation, and returns a [`Snapshots`], saved as
//! `clusters/snapshots.mstzsnap` (framed MessagePack: versioned, checksummed).

use std::path::Path;

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use super::{DiagnosticsError, DiagnosticsSpec};
use crate::io::framed::{self, FileError};
use crate::stress::{PointState, StressService};

const MAGIC: &[u8; 8] = b"MSTZSNAP";
const VERSION: u32 = 1;

/// One recorded, relaxed state of a cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    pub step: usize,
    pub nominal_strain: f64,
    /// The element's deformation gradient.
    pub f: Matrix3<f64>,
    /// Scaled positions relaxed at `f` (wrapped).
    pub scaled: Vec<[f64; 3]>,
}

/// A followed cell: its reference (frame 0, F = I) and recorded states.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellHistory {
    pub element: usize,
    pub cell_id: usize,
    pub plastic_events: u64,
    /// Reference cell matrix `Q·h_library`.
    pub h0: Matrix3<f64>,
    pub types: Vec<u8>,
    pub frames: Vec<Frame>,
}

/// Everything the report is made from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshots {
    pub title: String,
    pub spec: DiagnosticsSpec,
    /// σ in Å (the window radius is given in Å).
    pub sigma_angstrom: f64,
    /// Whether the run's nominal strain is a shear (axis ≠ component).
    pub shear: bool,
    pub cells: Vec<CellHistory>,
}

/// Errors reading or writing a snapshot file; each names it.
pub type SnapshotError = FileError;

impl Snapshots {
    pub fn save(&self, path: &Path) -> Result<(), SnapshotError> {
        framed::save(path, MAGIC, VERSION, self)
    }

    pub fn load(path: &Path) -> Result<Self, SnapshotError> {
        let s: Snapshots = framed::load(path, MAGIC, VERSION, "mstz snapshot")?;
        if let Some(c) = s
            .cells
            .iter()
            .find(|c| c.frames.iter().any(|f| f.scaled.len() != c.types.len()))
        {
            return Err(SnapshotError::Decode {
                path: path.display().to_string(),
                message: format!("element {}: frames and types disagree in length", c.element),
            });
        }
        Ok(s)
    }
}

/// A recorded state before the followed cells are chosen: the point's last relaxed
/// configuration and the F it was relaxed at (which differs from `f` when the cache answered).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Pending {
    step: usize,
    nominal_strain: f64,
    f: Matrix3<f64>,
    relaxed_f: Matrix3<f64>,
    scaled: Vec<[f64; 3]>,
}

/// Records candidate points during a run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Recorder {
    spec: DiagnosticsSpec,
    /// Candidate elements (all of them when `most_plastic > 0`).
    candidates: Vec<usize>,
    pending: Vec<Vec<Pending>>,
}

impl Recorder {
    /// Starts recording: the reference state of every candidate.
    pub fn new(spec: &DiagnosticsSpec, states: &[PointState]) -> Self {
        let candidates: Vec<usize> = if spec.most_plastic > 0 {
            (0..states.len()).collect()
        } else {
            let mut e = spec.elements.clone();
            e.sort_unstable();
            e.dedup();
            e
        };
        let mut r = Self {
            spec: spec.clone(),
            candidates,
            pending: Vec::new(),
        };
        r.pending = vec![Vec::new(); r.candidates.len()];
        r.record(0, 0.0, states, None);
        r
    }

    /// Bytes the recorded states take, for a memory warning.
    pub fn bytes_per_record(&self, states: &[PointState]) -> usize {
        self.candidates
            .iter()
            .map(|&e| states[e].scaled.len() * 24 + 160)
            .sum()
    }

    /// Whether the strain moving from `before` to `now` crosses a requested value.
    pub fn crosses(&self, before: f64, now: f64) -> bool {
        self.spec
            .at
            .iter()
            .any(|v| (before - v) * (now - v) <= 0.0 && before != *v)
    }

    /// Records every candidate at this step; `f` are the elements' current F (None: F = I).
    pub fn record(
        &mut self,
        step: usize,
        strain: f64,
        states: &[PointState],
        f: Option<&[Matrix3<f64>]>,
    ) {
        for (k, &e) in self.candidates.iter().enumerate() {
            let s = &states[e];
            self.pending[k].push(Pending {
                step,
                nominal_strain: strain,
                f: f.map_or_else(Matrix3::identity, |f| f[e]),
                relaxed_f: s.last_f,
                scaled: s.scaled.clone(),
            });
        }
    }

    /// The followed cells: listed elements, then the `most_plastic` candidates with the most
    /// plastic events (ties to the lower id). Recorded states the cache answered are relaxed
    /// exactly at their F by `exact`, from the configuration recorded with them.
    pub fn finish(
        self,
        states: &[PointState],
        exact: &dyn StressService,
        title: &str,
        sigma_angstrom: f64,
        shear: bool,
    ) -> Result<Snapshots, DiagnosticsError> {
        let mut chosen: Vec<usize> = self.spec.elements.clone();
        if self.spec.most_plastic > 0 {
            let mut by_events: Vec<usize> = self.candidates.clone();
            by_events.sort_by_key(|&e| (std::cmp::Reverse(states[e].counters.plastic_events), e));
            chosen.extend(
                by_events
                    .into_iter()
                    .filter(|e| !self.spec.elements.contains(e))
                    .take(self.spec.most_plastic),
            );
        }
        let mut seen = std::collections::HashSet::new();
        chosen.retain(|e| seen.insert(*e));
        let mut cells = Vec::with_capacity(chosen.len());
        for e in chosen {
            let k = self
                .candidates
                .binary_search(&e)
                .map_err(|_| DiagnosticsError::NotRecorded { element: e })?;
            let s = &states[e];
            let mut frames = Vec::new();
            for p in &self.pending[k] {
                let scaled = if p.relaxed_f == p.f {
                    p.scaled.clone()
                } else {
                    let mut point = s.detached();
                    point.scaled = p.scaled.clone();
                    point.last_f = p.relaxed_f;
                    exact
                        .evaluate(&mut point, &p.f)
                        .map_err(|source| DiagnosticsError::Relax {
                            element: e,
                            step: p.step,
                            source,
                        })?;
                    point.scaled
                };
                frames.push(Frame {
                    step: p.step,
                    nominal_strain: p.nominal_strain,
                    f: p.f,
                    scaled: wrapped(scaled),
                });
            }
            cells.push(CellHistory {
                element: e,
                cell_id: s.cell_id,
                plastic_events: s.counters.plastic_events,
                h0: s.h0,
                types: (*s.types).clone(),
                frames,
            });
        }
        Ok(Snapshots {
            title: title.to_string(),
            spec: self.spec,
            sigma_angstrom,
            shear,
            cells,
        })
    }
}

/// Scaled positions wrapped to [0, 1) (a point's state keeps them continuous).
fn wrapped(mut scaled: Vec<[f64; 3]>) -> Vec<[f64; 3]> {
    for s in &mut scaled {
        for x in s.iter_mut() {
            *x -= x.floor();
        }
    }
    scaled
}
