//! A run's checkpoints: writing one at the end of a step and putting one back in place
//! (the file format and its parts are in scene/checkpoint.rs).

use std::time::Instant;

use super::{Runner, agreed};
use crate::scene::checkpoint::{Checkpoint, CheckpointRanks, Saved};
use crate::scene::error::{RunError, SetupError};
use crate::scene::loading::Program;
use crate::stress::{PointState, RunService};

impl Runner<'_> {
    /// Puts a checkpoint's state in place (after `new` built the mesh and model).
    pub(super) fn restore(&mut self, ck: &Checkpoint) -> Result<(), SetupError> {
        if !self.library.names(ck.library_crc) {
            return Err(SetupError::ForeignLibrary);
        }
        let owned = self.points.owned();
        let points = ck
            .ranks
            .as_ref()
            .map_or(ck.points.len(), |r| r.partition.points());
        let same_points = ck.points.len() == owned.len()
            && ck.points.iter().zip(owned).all(|(p, &g)| p.point == g);
        if points != self.points.cells.len()
            || !same_points
            || ck.state.kin.u.len() != self.model.nodes()
        {
            return Err(SetupError::CheckpointMismatch {
                points,
                nodes: ck.state.kin.u.len(),
                elements: self.points.cells.len(),
                mesh_nodes: self.model.nodes(),
            });
        }
        self.points.local = ck.points.clone();
        self.s = ck.state.clone();
        self.resumed_from = Some(self.s.step);
        self.last_checkpoint_step = Some(self.s.step);
        self.progress.set_position(self.s.step);
        if ck.factors_dropped {
            self.progress.warn(
                "note: the checkpoint holds no newton Hessian factors (over checkpoint.max_factor_mb): the resumed run refactorises and may differ from an uninterrupted one within the relaxation tolerance".into(),
            );
        }
        Ok(())
    }

    /// The points as a checkpoint keeps them: without their `newton` factors when these
    /// exceed `checkpoint.max_factor_mb` (warned once). Also says whether they were dropped.
    fn checkpoint_points(&mut self) -> (Vec<PointState>, bool) {
        let factor_bytes: usize = self
            .points
            .local
            .iter()
            .map(|s| s.slots.relax.factor_bytes())
            .sum();
        let drop_factors = factor_bytes as f64 > self.scene.checkpoint.max_factor_mb * 1e6;
        if drop_factors && !self.warned.factors {
            self.warned.factors = true;
            self.progress.warn(format!(
                "warning: the newton Hessian factors ({:.0} MB) exceed checkpoint.max_factor_mb and are left out of checkpoints: a resumed run would refactorise",
                factor_bytes as f64 / 1e6
            ));
        }
        let mut points = self.points.local.clone();
        if drop_factors {
            points.iter_mut().for_each(|p| p.slots.relax.factor = None);
        }
        (points, drop_factors)
    }

    /// Writes the checkpoint of the state at the end of the current step: `checkpoint.mstzckpt`,
    /// and under several ranks each other rank's part first (scene/checkpoint.rs).
    pub(super) fn write_checkpoint(
        &mut self,
        program: &Program,
        service: &dyn RunService,
    ) -> Result<(), RunError> {
        let start = Instant::now();
        let (points, factors_dropped) = self.checkpoint_points();
        let mut state = self.s.clone();
        state.wall_seconds += self.session_start.elapsed().as_secs_f64();
        let ranks = self.ranks;
        let ck = Checkpoint {
            written_by: env!("CARGO_PKG_VERSION").into(),
            scene: self.scene.clone(),
            scene_path: self.scene_path.clone(),
            library_crc: self.library.current(),
            state,
            files: self.files.as_ref().map(|f| f.state()).unwrap_or_default(),
            points,
            program: program.clone(),
            service: service.checkpoint(),
            recorder: self.diagnostics.as_ref().map(|(r, _)| r.clone()),
            factors_dropped,
            ranks: (ranks.size() > 1).then(|| CheckpointRanks {
                partition: self.points.partition.clone(),
            }),
        };
        let part = match ranks.is_root() {
            true => Ok(()),
            false => ck.save_part(&self.out, ranks.rank()),
        };
        agreed(ranks, part.map_err(RunError::Checkpoint))?;
        let first = match ranks.is_root() {
            true => ck.save(&self.out),
            false => Ok(Saved::Beside),
        };
        if agreed(ranks, first.map_err(RunError::Checkpoint))? == Saved::InPlace
            && !self.warned.in_place
        {
            self.warned.in_place = true;
            self.progress.warn(
                "warning: no room on the disk for a new checkpoint beside the last: checkpoints are now replaced in place (a kill while one is written would lose it)".into(),
            );
        }
        if !ranks.is_root()
            && let Some(before) = self.last_checkpoint_step.filter(|&b| b != self.s.step)
        {
            let _ = std::fs::remove_file(Checkpoint::part_path(&self.out, ranks.rank(), before));
        }
        self.last_checkpoint = Instant::now();
        self.last_checkpoint_step = Some(self.s.step);
        self.s.phases.output += start.elapsed().as_secs_f64();
        Ok(())
    }

    /// Deletes this rank's checkpoint file (a finished run needs none).
    pub(super) fn remove_checkpoint(&self) {
        if self.ranks.is_root() {
            let _ = std::fs::remove_file(Checkpoint::path_in(&self.out));
        } else if let Some(step) = self.last_checkpoint_step {
            let _ = std::fs::remove_file(Checkpoint::part_path(&self.out, self.ranks.rank(), step));
        }
    }
}
