//! The end of a run: the final outputs, the diagnostics' report and the summary.

use std::time::{Duration, Instant};

use serde::Serialize;
use serde::de::DeserializeOwned;

use super::observers::Observers;
use super::runner::Runner;
use crate::diagnostics::report::write_report;
use crate::output::error::OutputError;
use crate::output::folder::SOLVER_LOG;
use crate::output::memory::MemoryRecord;
use crate::output::summary::{
    EventCounts, FactorCounts, RanksSummary, SolverSummary, Status, Summary, peak_rss_mb,
};
use crate::parallel::Ranks;
use crate::scene::error::RunError;
use crate::scene::state::{LoadStepLog, QuasiRecord};
use crate::stress::cache::{CacheReport, CacheSamples, CacheStats};
use crate::stress::exact::FactorPool;
use crate::stress::{ExactCosts, PointState, RunService, ServiceReport};

impl Runner<'_> {
    /// Evaluations of every point over the run: one per step in an explicit run, one per
    /// trial in a quasi-static one.
    fn point_evaluations(&self) -> u64 {
        match &self.s.quasi {
            Some(q) => q.point_evaluations,
            None => (self.s.step * self.model.elements()) as u64,
        }
    }
}

/// The points' counters, summed over the ranks.
struct PointTotals {
    substeps: u64,
    factorisations: u64,
    failed_factorisations: u64,
    plastic_events: u64,
    events_by: EventCounts,
    atoms: u64,
    factors: FactorCounts,
}

impl PointTotals {
    /// The totals of every rank's `local` points and factor pool (`report`).
    fn summed(local: &[PointState], report: &ServiceReport, ranks: &dyn Ranks) -> Self {
        let count = |f: fn(&PointState) -> u64| local.iter().map(f).sum::<u64>();
        let t = ranks.sum(&[
            count(|p| p.counters.substeps),
            count(|p| p.counters.factorisations),
            count(|p| p.counters.failed_factorisations),
            count(|p| p.counters.plastic_events),
            count(|p| p.types.len() as u64),
            FactorPool::factors_kept(local),
            report.factors.dropped,
            report.factors.rebuilt,
            report.factors.not_kept,
            count(|p| p.counters.displacement_events),
            count(|p| p.counters.dissipation_events),
            count(|p| p.counters.stress_drop_events),
        ]);
        Self {
            substeps: t[0],
            factorisations: t[1],
            failed_factorisations: t[2],
            plastic_events: t[3],
            atoms: t[4],
            factors: FactorCounts {
                kept: t[5],
                dropped: t[6],
                rebuilt: t[7],
                not_kept: t[8],
            },
            events_by: EventCounts {
                displacement: t[9],
                dissipation: t[10],
                stress_drop: t[11],
            },
        }
    }
}

/// The ranks' part of the summary: points owned, busy times, memory (`rss`, MB, per
/// rank), balance and exchange.
fn ranks_summary(run: &Runner<'_>, rss: Vec<f64>) -> RanksSummary {
    let record = &run.s.ranks;
    RanksSummary {
        ranks: run.ranks.size(),
        points_owned: run.points.partition.owned.iter().map(Vec::len).collect(),
        busy_seconds: record.busy_seconds.clone(),
        peak_rss_mb: rss,
        migrations: record.migrations,
        imbalance_mean: record.mean_imbalance(),
        imbalance_max: record.imbalance_max,
        imbalance_weighted: record.weighted_imbalance(),
        bytes_exchanged_per_step: record.bytes_exchanged as f64 / record.steps.max(1) as f64,
    }
}

/// The quasi-static solver's part of the summary, from its load steps' record.
fn solver_summary(q: &QuasiRecord) -> SolverSummary {
    SolverSummary {
        load_steps: q.log.len(),
        increments: q.log.iter().map(|l| l.increments).sum(),
        cuts: q.log.iter().map(|l| l.cuts).sum(),
        newton_iterations: q.log.iter().map(|l| l.iterations).sum(),
        stabilized_increments: q.log.iter().map(|l| l.stabilized).sum(),
        pseudo_steps: q.log.iter().map(|l| l.pseudo_steps).sum(),
        evaluations: q.log.iter().map(|l| l.evaluations).sum(),
        max_residual: q.log.iter().map(|l| l.residual).fold(0.0, f64::max),
        rigid_motions_held: q.rigid_motions_held,
    }
}

/// Every rank's cache counters merged (on rank 0; the others get an empty report).
fn gathered_cache(mine: &(CacheStats, CacheSamples), ranks: &dyn Ranks) -> CacheReport {
    CacheReport::merged(&gathered_parts(mine, ranks))
}

/// Every rank's cost table merged (on rank 0; the others get an empty one).
fn gathered_costs(mine: &ExactCosts, ranks: &dyn Ranks) -> ExactCosts {
    let mut all = ExactCosts::default();
    for part in gathered_parts(mine, ranks) {
        all.merge(&part);
    }
    all
}

/// Every rank's `mine`, in rank order, on rank 0 (the others get none).
fn gathered_parts<T: Serialize + DeserializeOwned>(mine: &T, ranks: &dyn Ranks) -> Vec<T> {
    let bytes = rmp_serde::to_vec(mine).expect("a rank's part serialises");
    ranks
        .gather_bytes(&bytes)
        .unwrap_or_default()
        .iter()
        .filter_map(|b| rmp_serde::from_slice(b).ok())
        .collect()
}

impl Observers {
    /// Chooses the followed cells, saves their snapshots and writes the cluster report.
    pub(super) fn write_diagnostics(&mut self, run: &mut Runner<'_>) -> Result<(), RunError> {
        // (diagnostics run on one rank only, which holds every point and the files)
        let (Some((recorder, exact)), Some(files)) = (self.diagnostics.take(), &mut self.files)
        else {
            return Ok(());
        };
        let start = Instant::now();
        let scene = run.scene;
        let step = run.s.step;
        let snapshots = recorder
            .finish(
                &run.points.local,
                &exact,
                &scene.title,
                scene.units.sigma_angstrom,
                scene.loading.axis != scene.loading.component,
            )
            .map_err(|source| RunError::Diagnostics { step, source })?;
        let dir = files.dir().to_path_buf();
        let path = dir.join("clusters").join("snapshots.mstzsnap");
        snapshots.save(&path).map_err(|e| RunError::Diagnostics {
            step,
            source: e.into(),
        })?;
        files.listed("clusters/snapshots.mstzsnap".into());
        run.progress.say(format!(
            "diagnostics: analysing {} cells, {} recorded states",
            snapshots.cells.len(),
            snapshots
                .cells
                .iter()
                .map(|c| c.frames.len())
                .sum::<usize>()
        ));
        let report = write_report(&snapshots, &dir)
            .map_err(|source| RunError::Diagnostics { step, source })?;
        files.listed("clusters.csv".into());
        files.listed("clusters/index.html".into());
        files.listed(format!(
            "clusters/img/ and clusters/dumps/ ({} files)",
            report.files.len().saturating_sub(2)
        ));
        run.s.phases.diagnostics += start.elapsed().as_secs_f64();
        Ok(())
    }

    /// The final outputs of a run that ended (not one interrupted: the session that resumes
    /// it writes them): the last fields, the final stresses, the diagnostics. Returns the
    /// first error, having tried them all.
    pub(super) fn write_final_outputs(&mut self, run: &mut Runner<'_>) -> Option<RunError> {
        let mut first_error = None;
        if run.scene.output.final_fields
            && run.s.step > 0
            && let Err(e) = self.write_fields(run)
        {
            first_error.get_or_insert(e);
        }
        if let Some(files) = &mut self.files
            && let Err(e) = files.write_final_stress(&run.s.sigma)
        {
            first_error.get_or_insert(e.into());
        }
        if let Err(e) = self.write_diagnostics(run) {
            first_error.get_or_insert(e);
        }
        first_error
    }

    pub(super) fn finish(
        &mut self,
        run: &mut Runner<'_>,
        status: Status,
        message: Option<String>,
        wall: Duration,
        service: &dyn RunService,
    ) -> Result<Summary, RunError> {
        let out_start = Instant::now();
        run.progress.finish();
        let mut first_error = None;
        if status != Status::Interrupted {
            first_error = self.write_final_outputs(run);
        }
        let scene = run.scene;
        let shear = scene.loading.axis != scene.loading.component;
        if let Some(files) = &mut self.files
            && let Err(e) = files.write_plot(&scene.title, shear, &run.s.curve)
        {
            first_error.get_or_insert(e.into());
        }
        if let Err(e) = self.write_solver_log(run) {
            first_error.get_or_insert(e);
        }
        run.s.phases.output += out_start.elapsed().as_secs_f64();
        let summary = self.summary(run, status, message, wall + out_start.elapsed(), service);
        if let Some(files) = &self.files {
            summary.write(files.dir())?;
        }
        match first_error {
            Some(e) => Err(e),
            None => Ok(summary),
        }
    }

    /// The run's summary, its counts summed over the ranks (every rank takes part; rank 0
    /// writes it).
    pub(super) fn summary(
        &self,
        run: &Runner<'_>,
        status: Status,
        message: Option<String>,
        wall: Duration,
        service: &dyn RunService,
    ) -> Summary {
        let s = &run.s;
        let ranks = run.ranks;
        let report = service.report();
        let totals = PointTotals::summed(&run.points.local, &report, ranks);
        let cache = report.cache.map(|mine| gathered_cache(&mine, ranks));
        let exact_costs = gathered_costs(&s.costs, ranks);
        let rss = ranks.all_gather(&[peak_rss_mb()]);
        let rss: Vec<f64> = rss.iter().map(|r| r[0]).collect();
        let memory: Vec<MemoryRecord> = ranks
            .all_gather(&run.memory.to_numbers())
            .iter()
            .filter_map(|r| MemoryRecord::from_numbers(r))
            .collect();
        let mut outputs = self
            .files
            .as_ref()
            .map(|f| f.outputs().to_vec())
            .unwrap_or_default();
        outputs.push("summary.json".into());
        Summary {
            title: run.scene.title.clone(),
            written_by: crate::version::VERSION.into(),
            started_utc: self
                .files
                .as_ref()
                .map(|f| f.identity().started_utc.clone())
                .unwrap_or_default(),
            status,
            message,
            stage: None,
            elements: run.model.elements(),
            nodes: run.model.nodes(),
            quadrature_points: run.points.cells.len(),
            atoms_total: totals.atoms as usize,
            steps: s.step,
            dt_seconds: run.dt,
            dt_stable_seconds: run.dt_stable,
            simulated_seconds: s.time,
            wall_seconds: s.wall_seconds + wall.as_secs_f64(),
            exact_relaxations: s.exact,
            substeps: totals.substeps,
            cached_answers: run.point_evaluations() - s.exact,
            force_evaluations: s.force_evals,
            factorisations: totals.factorisations,
            failed_factorisations: totals.failed_factorisations,
            plastic_events: totals.plastic_events,
            plastic_events_by: totals.events_by,
            final_nominal_strain: s.strain,
            peak_nominal_stress_mpa: s.peak,
            min_nominal_stress_mpa: s.trough,
            nominal_strain_rate_per_second: run.rate,
            grip_speed_m_per_s: run.speed,
            gauge_length_m: run.grips.gauge,
            loaded_area_m2: run.grips.area,
            library_cells_used: run.cells_used,
            threads: rayon::current_num_threads(),
            phases_seconds: s.phases,
            relaxation_times: s.relaxation_times,
            outputs,
            cache,
            exact_costs,
            resumed_from_step: self.checkpoints.resumed_from,
            last_checkpoint_step: self.checkpoints.last_step,
            peak_rss_mb: rss.iter().copied().fold(0.0, f64::max),
            factors: totals.factors,
            memory: MemoryRecord::largest_of(&memory),
            ranks: ranks_summary(run, rss),
            solver: s.quasi.as_ref().map(solver_summary),
        }
    }

    /// `solver.csv`: the quasi-static solver's record, one line per load step.
    pub(super) fn write_solver_log(&mut self, run: &Runner<'_>) -> Result<(), RunError> {
        let (Some(q), Some(files)) = (&run.s.quasi, &mut self.files) else {
            return Ok(());
        };
        let mut text = String::from(LoadStepLog::HEADER);
        text.push('\n');
        for line in &q.log {
            text.push_str(&line.csv_line());
            text.push('\n');
        }
        let path = files.dir().join(SOLVER_LOG);
        crate::io::write_atomically(&path, text.as_bytes()).map_err(|source| OutputError::Io {
            path: path.display().to_string(),
            source,
        })?;
        if !files.outputs().iter().any(|o| o == SOLVER_LOG) {
            files.listed(SOLVER_LOG.into());
        }
        Ok(())
    }
}
