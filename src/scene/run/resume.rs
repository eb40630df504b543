//! A run's checkpoints: writing one at the end of a step and putting one back in place
//! (the file format and its parts are in scene/checkpoint.rs).

use std::time::Instant;

use super::observers::{Checkpoints, Observers};
use super::runner::{Runner, agreed};
use crate::scene::checkpoint::{Checkpoint, CheckpointRanks, Saved};
use crate::scene::error::{RunError, SetupError};
use crate::scene::loading::Program;
use crate::stop::stop_requested;
use crate::stress::exact::FactorPool;
use crate::stress::{PointState, RunService};

impl Runner<'_> {
    /// Puts a checkpoint's state in place (after `new` built the mesh and model), and says
    /// to `checkpoints` where the run resumed.
    pub(super) fn restore(
        &mut self,
        ck: &Checkpoint,
        checkpoints: &mut Checkpoints,
    ) -> Result<(), SetupError> {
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
        checkpoints.resumed_from = Some(self.s.step);
        checkpoints.last_step = Some(self.s.step);
        self.progress.set_position(self.s.step);
        if ck.factors_dropped {
            self.progress.warn(
                "note: the checkpoint holds no newton Hessian factors (over checkpoint.max_factor_mb): the resumed run refactorises and may differ from an uninterrupted one within the relaxation tolerance".into(),
            );
        }
        Ok(())
    }
}

impl Observers {
    /// The points as a checkpoint keeps them: without their `newton` factors when these
    /// exceed `checkpoint.max_factor_mb` (warned once). Also says whether they were dropped.
    pub(super) fn checkpoint_points(&mut self, run: &mut Runner<'_>) -> (Vec<PointState>, bool) {
        let factor_bytes = FactorPool::factor_bytes(&run.points.local);
        let drop_factors = factor_bytes as f64 > run.scene.checkpoint.max_factor_mb * 1e6;
        if drop_factors && !self.checkpoints.warned.factors {
            self.checkpoints.warned.factors = true;
            run.progress.warn(format!(
                "warning: the newton Hessian factors ({:.0} MB) exceed checkpoint.max_factor_mb and are left out of checkpoints: a resumed run would refactorise",
                factor_bytes as f64 / 1e6
            ));
        }
        let points = (run.points.local.iter())
            .map(|p| p.for_checkpoint(!drop_factors))
            .collect();
        (points, drop_factors)
    }

    /// Writes the checkpoint of the state at the end of the current step: `checkpoint.mstzckpt`,
    /// and under several ranks each other rank's part first (scene/checkpoint.rs).
    pub(super) fn write_checkpoint(
        &mut self,
        run: &mut Runner<'_>,
        program: &Program,
        service: &dyn RunService,
    ) -> Result<(), RunError> {
        let start = Instant::now();
        let (points, factors_dropped) = self.checkpoint_points(run);
        let mut state = run.s.clone();
        state.wall_seconds += self.checkpoints.process_start.elapsed().as_secs_f64();
        let ranks = run.ranks;
        let ck = Checkpoint {
            written_by: env!("CARGO_PKG_VERSION").into(),
            scene: run.scene.clone(),
            scene_path: run.scene_path.clone(),
            library_crc: run.library.current(),
            state,
            files: self.files.as_ref().map(|f| f.state()).unwrap_or_default(),
            points,
            program: program.clone(),
            service: service.checkpoint(),
            recorder: self.diagnostics.as_ref().map(|(r, _)| r.clone()),
            factors_dropped,
            ranks: (ranks.size() > 1).then(|| CheckpointRanks {
                partition: run.points.partition.clone(),
            }),
        };
        let part = match ranks.is_root() {
            true => Ok(()),
            false => ck.save_part(&run.out, ranks.rank()),
        };
        agreed(ranks, part.map_err(RunError::Checkpoint))?;
        let first = match ranks.is_root() {
            true => ck.save(&run.out),
            false => Ok(Saved::Beside),
        };
        if agreed(ranks, first.map_err(RunError::Checkpoint))? == Saved::InPlace
            && !self.checkpoints.warned.in_place
        {
            self.checkpoints.warned.in_place = true;
            run.progress.warn(
                "warning: no room on the disk for a new checkpoint beside the last: checkpoints are now replaced in place (a kill while one is written would lose it)".into(),
            );
        }
        if !ranks.is_root()
            && let Some(before) = self.checkpoints.last_step.filter(|&b| b != run.s.step)
        {
            let _ = std::fs::remove_file(Checkpoint::part_path(&run.out, ranks.rank(), before));
        }
        self.checkpoints.last = Instant::now();
        self.checkpoints.last_step = Some(run.s.step);
        run.s.phases.output += start.elapsed().as_secs_f64();
        Ok(())
    }

    /// Deletes this rank's checkpoint file (a finished run needs none).
    pub(super) fn remove_checkpoint(&self, run: &Runner<'_>) {
        if run.ranks.is_root() {
            let _ = std::fs::remove_file(Checkpoint::path_in(&run.out));
        } else if let Some(step) = self.checkpoints.last_step {
            let _ = std::fs::remove_file(Checkpoint::part_path(&run.out, run.ranks.rank(), step));
        }
    }
    /// After a step's outputs: a checkpoint when one is due or a stop was asked for (then
    /// the interruption), and the progress bar.
    pub(super) fn between_steps(
        &mut self,
        run: &mut Runner<'_>,
        program: &Program,
        service: &dyn RunService,
    ) -> Result<(), RunError> {
        // rank 0's clock decides when a checkpoint is due; a signal to any rank stops all
        let due = !program.finished() && run.ranks.is_root() && self.checkpoints.due(run);
        let stop = stop_requested();
        let decided = run.ranks.sum(&[u64::from(due), u64::from(stop)]);
        if decided[0] > 0 || decided[1] > 0 {
            self.write_checkpoint(run, program, service)?;
            self.write_solver_log(run)?;
        }
        if decided[1] > 0 {
            return Err(RunError::Interrupted {
                step: run.s.step,
                dir: run.out.display().to_string(),
            });
        }
        let s = &run.s;
        run.progress.tick(s.step, &s.phases, s.strain, s.stress_mpa);
        Ok(())
    }
}
