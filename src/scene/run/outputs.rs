//! What each step of a run writes: the row of `stress_strain.csv`, the field files and maps
//! due, and the diagnostics' records (output/run_files.rs writes them).

use std::time::Instant;

use super::observers::Observers;
use super::runner::{Runner, snapshot};
use crate::output::run_files::Row;
use crate::scene::error::RunError;
use crate::scene::loading::Program;

impl Observers {
    /// After a step: the loading program, the outputs due, the diagnostics' records.
    pub(super) fn after_step(
        &mut self,
        run: &mut Runner<'_>,
        program: &mut Program,
        previous: f64,
    ) -> Result<(), RunError> {
        let out_start = Instant::now();
        if program.advance(run.s.strain, run.s.stress_mpa, run.dt) {
            run.s.leg = program.position();
            if let Some(next) = program.current() {
                run.progress.say(format!(
                    "step {}: strain {:.5}, stress {:.1} MPa; next leg: {}",
                    run.s.step,
                    run.s.strain,
                    run.s.stress_mpa,
                    next.describe()
                ));
            }
        }
        let output = &run.scene.output;
        if run.s.step.is_multiple_of(output.every) || program.finished() {
            self.write_row(run)?;
        }
        let now = run.s.strain;
        let crossed = |v: &f64| (previous - v) * (now - v) <= 0.0 && previous != *v;
        let regular = output.fields_every > 0 && run.s.step.is_multiple_of(output.fields_every);
        if regular || output.fields_at.iter().any(crossed) {
            self.write_fields(run)?;
        }
        let maps: Vec<f64> = output
            .maps_at
            .iter()
            .copied()
            .filter(|v| crossed(v))
            .collect();
        if !maps.is_empty() {
            let (plastic, cells) = run.point_fields();
            let snapshot = snapshot(&run.s, &run.model, &plastic, &cells);
            if let Some(files) = &mut self.files {
                for at in maps {
                    files.write_map(&run.scene.title, at, run.s.strain, &snapshot)?;
                }
            }
        }
        run.s.phases.output += out_start.elapsed().as_secs_f64();
        if let Some((recorder, _)) = &mut self.diagnostics
            && recorder.crosses(previous, now)
        {
            let start = Instant::now();
            recorder.record(run.s.step, run.s.strain, &run.points.local, Some(&run.s.f));
            run.s.phases.diagnostics += start.elapsed().as_secs_f64();
        }
        Ok(())
    }

    pub(super) fn write_row(&mut self, run: &Runner<'_>) -> Result<(), RunError> {
        let Some(files) = &mut self.files else {
            return Ok(());
        };
        let s = &run.s;
        let row = Row {
            step: s.step,
            time: s.time,
            strain: s.strain,
            stress_mpa: s.stress_mpa,
            minus_stress_mpa: run.grips.minus_reaction(&s.f_int) / run.grips.area / 1e6,
            kinetic_energy: run.model.kinetic_energy(&s.kin.v),
            plastic_events: run.points.plastic_events.iter().sum(),
            force_evaluations: s.force_evals,
            leg: s.leg,
        };
        Ok(files.write_row(&row)?)
    }

    pub(super) fn write_fields(&mut self, run: &Runner<'_>) -> Result<(), RunError> {
        if self.files.is_none() {
            return Ok(());
        }
        let (plastic, cells) = run.point_fields();
        let snapshot = snapshot(&run.s, &run.model, &plastic, &cells);
        let files = self.files.as_mut().expect("rank 0 holds the files");
        Ok(files.write_fields(&snapshot, run.scene.output.vtu_encoding)?)
    }
}
