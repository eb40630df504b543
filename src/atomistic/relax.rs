//! Relaxation of the atoms of a system at fixed cell: the [`Objective`] that connects the
//! energy kernel to the minimisers.

use super::minimise::{
    MinimiseReport, MinimiseSettings, Minimiser, Objective, StopReason, minimise,
};
use super::potential::PairPotential;
use super::system::{Request, System, Workspace};
use crate::atomistic::cell::Cell;

/// Atoms of one system as the variables of a minimisation; the cell and types are fixed.
pub struct FixedCellProblem<'a, P: PairPotential> {
    pub potential: &'a P,
    pub cell: &'a Cell,
    pub types: &'a [u8],
    pub workspace: &'a mut Workspace,
    forces: Vec<[f64; 3]>,
}

impl<'a, P: PairPotential> FixedCellProblem<'a, P> {
    pub fn new(
        potential: &'a P,
        cell: &'a Cell,
        types: &'a [u8],
        workspace: &'a mut Workspace,
    ) -> Self {
        Self {
            potential,
            cell,
            types,
            workspace,
            forces: vec![[0.0; 3]; types.len()],
        }
    }
}

impl<P: PairPotential> Objective for FixedCellProblem<'_, P> {
    fn dim(&self) -> usize {
        3 * self.types.len()
    }

    fn evaluate(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
        let (positions, _) = x.as_chunks::<3>();
        let ev = self.workspace.evaluate(
            self.potential,
            self.cell,
            self.types,
            positions,
            &mut self.forces,
            Request::ENERGY_FORCES,
        );
        for (g, f) in grad.chunks_exact_mut(3).zip(&self.forces) {
            g[0] = -f[0];
            g[1] = -f[1];
            g[2] = -f[2];
        }
        ev.energy
    }

    fn hessian(&mut self, x: &[f64]) -> Option<nalgebra::DMatrix<f64>> {
        let (positions, _) = x.as_chunks::<3>();
        Some(
            self.workspace
                .lifted_hessian(self.potential, self.cell, self.types, positions),
        )
    }

    fn hessian_lower_f32(&mut self, x: &[f64]) -> Option<faer::Mat<f32>> {
        let (positions, _) = x.as_chunks::<3>();
        Some(self.workspace.lifted_hessian_lower_f32(
            self.potential,
            self.cell,
            self.types,
            positions,
        ))
    }
}

/// Relax the atoms of `system` at fixed cell; positions are updated in place (not wrapped).
pub fn relax_fixed_cell<P: PairPotential>(
    potential: &P,
    system: &mut System,
    workspace: &mut Workspace,
    minimiser: &mut dyn Minimiser,
    settings: &MinimiseSettings,
) -> MinimiseReport {
    let x0: Vec<f64> = system.positions.as_flattened().to_vec();
    let mut problem = FixedCellProblem::new(potential, &system.cell, &system.types, workspace);
    let (state, mut report) = minimise(minimiser, &mut problem, x0, settings);
    let (chunks, _) = state.x.as_chunks::<3>();
    let h = system.cell.matrix();
    let longest = (0..3).map(|k| h.column(k).norm()).fold(0.0, f64::max);
    if report.stop != StopReason::NonFinite && largest_travel(&system.positions, chunks) > longest {
        report.stop = StopReason::Runaway;
    }
    system.positions.copy_from_slice(chunks);
    report
}

/// The largest distance an atom moved between `before` and `after` (NaN: infinite).
fn largest_travel(before: &[[f64; 3]], after: &[[f64; 3]]) -> f64 {
    before
        .iter()
        .zip(after)
        .map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt())
        .map(|d| if d.is_nan() { f64::INFINITY } else { d })
        .fold(0.0, f64::max)
}
