//! A run's `summary.json`: how the run ended, what it did and where the time went. Written
//! at the end of every run (also a failed or interrupted one) and read back by `mstz ablate`,
//! `mstz analyse` and the scripts.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::memory::MemoryRecord;
use thiserror::Error;

use crate::stress::cache::CacheReport;
use crate::stress::{ExactCosts, StressResult};

/// Time spent per phase (s).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Phases {
    pub setup: f64,
    pub relaxation: f64,
    pub finite_elements: f64,
    pub output: f64,
    /// Recording and analysing the `[diagnostics]` cells (0 without the table).
    pub diagnostics: f64,
    /// The quasi-static solver's relaxed tangents of the points (left out of an explicit
    /// run's summary, which computes none).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub tangents: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// Where the relaxation phase's time went, from each exact relaxation's own wall time on its
/// thread: how much of it is work, how much plastic events, and how short the phase could be
/// on this many threads with the same relaxations scheduled perfectly (each relaxation on
/// one thread, a step's relaxations all finished before the next step's start). The ratio
/// of a reference run's wall time to a variant's `schedule_bound_seconds` is the most that
/// variant could gain by scheduling alone (`mstz ablate` reports it as the ceiling).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RelaxationTimes {
    /// All relaxations' wall times added up (core-seconds).
    pub core_seconds: f64,
    /// The part of `core_seconds` spent in relaxations that found a plastic event.
    pub plastic_event_seconds: f64,
    /// The longest relaxation of each step, added up over the steps.
    pub longest_per_step_seconds: f64,
    /// Over the steps, the larger of the step's longest relaxation and its relaxations'
    /// total divided by the thread count: no schedule finishes the relaxations sooner.
    pub schedule_bound_seconds: f64,
}

impl RelaxationTimes {
    /// Adds one step's results, relaxed on `threads` threads.
    pub fn add_step<E>(&mut self, results: &[Result<StressResult, E>], threads: usize) {
        let times: Vec<(f64, bool)> = results
            .iter()
            .flatten()
            .map(|r| (r.seconds, r.plastic_event))
            .collect();
        self.add_times(&times, threads);
    }

    /// [`RelaxationTimes::add_step`] of the (seconds, plastic event) of each relaxation.
    pub fn add_times(&mut self, times: &[(f64, bool)], threads: usize) {
        let (mut total, mut longest) = (0.0f64, 0.0f64);
        for &(seconds, plastic) in times {
            total += seconds;
            longest = longest.max(seconds);
            if plastic {
                self.plastic_event_seconds += seconds;
            }
        }
        self.core_seconds += total;
        self.longest_per_step_seconds += longest;
        self.schedule_bound_seconds += longest.max(total / threads.max(1) as f64);
    }
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Status {
    /// The loading program ran to its end.
    Completed,
    /// `time.max_steps` stopped it before the program ended.
    StoppedAtMaxSteps,
    /// Ctrl-C or SIGTERM: a checkpoint was written, `mstz run --resume` continues it.
    Interrupted,
    /// An error stopped it; `message` says which.
    Failed,
}

impl Status {
    /// The name `summary.json` writes.
    pub fn name(self) -> &'static str {
        match self {
            Self::Completed => "completed",
            Self::StoppedAtMaxSteps => "stopped-at-max-steps",
            Self::Interrupted => "interrupted",
            Self::Failed => "failed",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What `summary.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub title: String,
    /// The build that wrote it: version and git commit, as `mstz --version` prints them.
    #[serde(default)]
    pub written_by: String,
    /// When the run started (UTC, RFC 3339; a resumed run keeps its first start; empty for
    /// a run that failed before its folder was made).
    #[serde(default)]
    pub started_utc: String,
    pub status: Status,
    /// What stopped a run that did not complete (the error, the step limit, the
    /// interruption and how to resume).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
    /// The part of the set-up that failed, for a run that could not start (`mesh`, `grips`,
    /// `cells`, …; [`crate::scene::error::RunError::stage`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stage: Option<String>,
    pub elements: usize,
    pub nodes: usize,
    pub quadrature_points: usize,
    pub atoms_total: usize,
    pub steps: usize,
    pub dt_seconds: f64,
    /// Stable step 2/ω_max of the mesh with the cells' moduli (s).
    pub dt_stable_seconds: f64,
    pub simulated_seconds: f64,
    pub wall_seconds: f64,
    pub exact_relaxations: u64,
    /// Extra relaxations from splitting large F increments (`relaxation.max_increment`).
    pub substeps: u64,
    /// Stress answers served by the cache instead of a relaxation.
    pub cached_answers: u64,
    pub force_evaluations: u64,
    /// Hessian factorisations of the `newton` minimiser (tried; failed: indefinite).
    #[serde(default)]
    pub factorisations: u64,
    #[serde(default)]
    pub failed_factorisations: u64,
    pub plastic_events: u64,
    /// The plastic events by the criterion that marked them (an event may count under
    /// several; docs/model.md).
    #[serde(default)]
    pub plastic_events_by: EventCounts,
    pub final_nominal_strain: f64,
    pub peak_nominal_stress_mpa: f64,
    pub min_nominal_stress_mpa: f64,
    pub nominal_strain_rate_per_second: f64,
    pub grip_speed_m_per_s: f64,
    pub gauge_length_m: f64,
    pub loaded_area_m2: f64,
    pub library_cells_used: usize,
    pub threads: usize,
    pub phases_seconds: Phases,
    /// The relaxation phase's time, relaxation by relaxation ([`RelaxationTimes`]).
    pub relaxation_times: RelaxationTimes,
    pub outputs: Vec<String>,
    /// The cache's counters (hits and fallbacks by reason), when the run has a cache.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cache: Option<CacheReport>,
    /// What the exact relaxations cost, by why each was made (`exact` without a cache, else
    /// the cache's fallback) and whether it found a plastic event: rows keyed
    /// `"<reason>/event"` and `"<reason>/no_event"` (rank 0's summary holds every rank's).
    #[serde(default)]
    pub exact_costs: ExactCosts,
    /// The step of the checkpoint this invocation resumed from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resumed_from_step: Option<usize>,
    /// The step of the last checkpoint written (None: none written).
    pub last_checkpoint_step: Option<usize>,
    /// The process's peak resident memory (MB, getrusage), over this invocation of the process.
    #[serde(default)]
    pub peak_rss_mb: f64,
    /// The `newton` factors kept at the end, and dropped and rebuilt by the budget.
    #[serde(default)]
    pub factors: FactorCounts,
    /// Resident memory by kind, sampled after every step of this invocation (under MPI, the
    /// rank whose largest sample was largest).
    #[serde(default)]
    pub memory: MemoryRecord,
    /// The ranks the points were spread over (one for a run of one process).
    #[serde(default)]
    pub ranks: RanksSummary,
    /// The quasi-static solver's totals (none: explicit dynamics).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver: Option<SolverSummary>,
}

/// What the quasi-static solver did over a run (load step by load step in `solver.csv`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverSummary {
    pub load_steps: usize,
    /// Converged increments (a cut load step takes several).
    pub increments: usize,
    /// Increments that failed and were halved.
    pub cuts: usize,
    pub newton_iterations: usize,
    /// Increments taken by pseudo-transient continuation (where Newton found no equilibrium
    /// near the last one), and their pseudo-time steps (each an evaluation of the mesh).
    #[serde(default)]
    pub stabilized_increments: usize,
    #[serde(default)]
    pub pseudo_steps: usize,
    /// Evaluations of the mesh (Newton iterations, line-search trials, pseudo-time steps and
    /// the tries that failed).
    pub evaluations: usize,
    /// The largest final residual over the reactions of any increment.
    pub max_residual: f64,
    /// Rigid motions the grips left free, held at single degrees of freedom.
    pub rigid_motions_held: usize,
}

/// What a run's ranks did: each rank's points, relaxation busy time and peak resident
/// memory; points moved between ranks; the relaxation phase's imbalance (the slowest rank's
/// time over the ranks' mean) over the steps; the bytes each rank received per step.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RanksSummary {
    pub ranks: usize,
    pub points_owned: Vec<usize>,
    pub busy_seconds: Vec<f64>,
    pub peak_rss_mb: Vec<f64>,
    pub migrations: u64,
    pub imbalance_mean: f64,
    pub imbalance_max: f64,
    /// The steps' slowest-rank time over their mean-rank time: what waiting costs.
    #[serde(default)]
    pub imbalance_weighted: f64,
    pub bytes_exchanged_per_step: f64,
}

/// Plastic events by criterion: an atom moved past `relaxation.plastic_displacement`, the
/// step dissipated more than `relaxation.plastic_dissipation` per atom, the stress fell
/// along the step by more than `relaxation.plastic_stress_drop`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct EventCounts {
    pub displacement: u64,
    pub dissipation: u64,
    pub stress_drop: u64,
}

/// The `newton` Hessian factors under `relaxation.factor_memory_mb`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct FactorCounts {
    /// Points holding a factor at the end.
    pub kept: u64,
    /// Factors dropped to keep the budget.
    pub dropped: u64,
    /// Relaxations of points the budget had no room for, whose new factor was not kept.
    #[serde(default)]
    pub not_kept: u64,
    /// Dropped factors made again by a later relaxation.
    pub rebuilt: u64,
}

/// This process's peak resident memory (MB) so far; 0 where unknown.
pub fn peak_rss_mb() -> f64 {
    // SAFETY: getrusage writes into the struct it is given and has no other precondition.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } != 0 {
        return 0.0;
    }
    // ru_maxrss is in kilobytes on Linux
    usage.ru_maxrss as f64 / 1024.0
}

/// The file name of a run's summary.
pub const SUMMARY_FILE: &str = "summary.json";

/// Errors reading or writing a summary; each names the file.
#[derive(Debug, Error)]
pub enum SummaryError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not an mstz run summary: {source}")]
    Parse {
        path: String,
        #[source]
        source: serde_json::Error,
    },
}

impl Summary {
    /// Reads the summary of run folder `dir`.
    pub fn read(dir: &Path) -> Result<Self, SummaryError> {
        let path = dir.join(SUMMARY_FILE);
        let p = || path.display().to_string();
        let bytes =
            std::fs::read(&path).map_err(|source| SummaryError::Io { path: p(), source })?;
        serde_json::from_slice(&bytes).map_err(|source| SummaryError::Parse { path: p(), source })
    }

    /// Writes the summary into run folder `dir` atomically.
    pub fn write(&self, dir: &Path) -> Result<(), SummaryError> {
        let path = dir.join(SUMMARY_FILE);
        let json = serde_json::to_vec_pretty(self).expect("a summary serialises");
        crate::io::write_atomically(&path, &json).map_err(|source| SummaryError::Io {
            path: path.display().to_string(),
            source,
        })
    }

    /// The summary of a run that failed before its first step: its status, message and
    /// stage, and zeros where nothing was counted.
    pub fn setup_failed(
        title: &str,
        stage: &str,
        message: String,
        wall: std::time::Duration,
    ) -> Self {
        Self {
            title: title.to_string(),
            written_by: crate::version::VERSION.into(),
            started_utc: String::new(),
            status: Status::Failed,
            message: Some(message),
            stage: Some(stage.to_string()),
            elements: 0,
            nodes: 0,
            quadrature_points: 0,
            atoms_total: 0,
            steps: 0,
            dt_seconds: 0.0,
            dt_stable_seconds: 0.0,
            simulated_seconds: 0.0,
            wall_seconds: wall.as_secs_f64(),
            exact_relaxations: 0,
            substeps: 0,
            cached_answers: 0,
            force_evaluations: 0,
            factorisations: 0,
            failed_factorisations: 0,
            plastic_events: 0,
            plastic_events_by: EventCounts::default(),
            final_nominal_strain: 0.0,
            peak_nominal_stress_mpa: 0.0,
            min_nominal_stress_mpa: 0.0,
            nominal_strain_rate_per_second: 0.0,
            grip_speed_m_per_s: 0.0,
            gauge_length_m: 0.0,
            loaded_area_m2: 0.0,
            library_cells_used: 0,
            threads: rayon::current_num_threads(),
            phases_seconds: Phases::default(),
            relaxation_times: RelaxationTimes::default(),
            outputs: vec![SUMMARY_FILE.to_string()],
            cache: None,
            exact_costs: ExactCosts::default(),
            resumed_from_step: None,
            last_checkpoint_step: None,
            peak_rss_mb: peak_rss_mb(),
            factors: FactorCounts::default(),
            memory: MemoryRecord::default(),
            ranks: RanksSummary::default(),
            solver: None,
        }
    }

    /// Whether the run ended as its program asked.
    pub fn completed(&self) -> bool {
        self.status == Status::Completed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atomistic::minimise::MinimiseReport;
    use crate::stress::{Provenance, StressError};
    use nalgebra::Matrix3;

    fn relaxed(seconds: f64, plastic_event: bool) -> Result<StressResult, StressError> {
        Ok(StressResult {
            p: Matrix3::zeros(),
            sigma: Matrix3::zeros(),
            energy_per_atom: 0.0,
            provenance: Provenance::EXACT,
            relax: MinimiseReport::not_run(),
            plastic_event,
            events: Default::default(),
            dissipation_per_atom: 0.0,
            max_nonaffine_displacement: 0.0,
            relaxation_energy_per_atom: 0.0,
            lowest_eigenvalue: None,
            seconds,
            work: Default::default(),
        })
    }

    #[test]
    fn the_schedule_bound_is_the_longest_relaxation_or_the_share_of_a_thread() {
        let mut t = RelaxationTimes::default();
        // one long plastic event among short relaxations: the step waits for the event
        t.add_step(
            &[relaxed(4.0, true), relaxed(1.0, false), relaxed(1.0, false)],
            2,
        );
        assert_eq!(t.schedule_bound_seconds, 4.0);
        // even work: the step takes its total over the threads
        let failed: Result<StressResult, StressError> = Err(StressError::NonFinite { point: 3 });
        t.add_step(
            &[
                relaxed(1.0, false),
                relaxed(1.0, false),
                relaxed(1.0, false),
                failed,
            ],
            2,
        );
        assert_eq!(t.schedule_bound_seconds, 4.0 + 1.5);
        assert_eq!(t.core_seconds, 9.0);
        assert_eq!(t.plastic_event_seconds, 4.0);
        assert_eq!(t.longest_per_step_seconds, 5.0);
        // on one thread the bound is the work itself
        let mut one = RelaxationTimes::default();
        one.add_step(&[relaxed(4.0, true), relaxed(1.0, false)], 1);
        assert_eq!(one.schedule_bound_seconds, one.core_seconds);
    }
}
