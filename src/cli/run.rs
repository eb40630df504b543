//! `mstz run SCENE`: a multiscale simulation from a scene file.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use mstz::output::summary::Summary;
use mstz::rs_cell::Library;
use mstz::scene::Scene;
use mstz::scene::checkpoint::Checkpoint;
use mstz::scene::error::NoRecord;
pub use mstz::scene::launch::Start;
use mstz::scene::launch::{Launch, default_run_folder, launch};
use mstz::scene::run::RunError;

#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Scene file (TOML; see docs/scenes.md and configs/).
    #[arg(required_unless_present = "resume")]
    pub scene: Option<PathBuf>,
    /// Continue the run in this folder from its checkpoint (same scene, library and cache
    /// settings as it started with; the result is bitwise that of an uninterrupted run, or
    /// close to it when the checkpoint left out the `newton` factors, see
    /// `checkpoint.max_factor_mb`).
    #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["scene", "out", "overrides"])]
    pub resume: Option<PathBuf>,
    /// Run folder (default: runs/<the scene file's name without .toml>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override a scene value, e.g. --set loading.rate=1e8 --set 'mesh.divisions=[2,2,2]'
    /// (quote values with brackets or spaces for the shell).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Worker threads for the quadrature points (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Hide the progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Delete an earlier run's outputs in the run folder first (without it, such a folder is
    /// refused: nothing of an earlier run is lost or mixed into this one).
    #[arg(long, conflicts_with = "resume")]
    pub overwrite: bool,
    /// Run even when the memory estimate exceeds 90 % of the memory available (the machine's,
    /// or MSTZ_MEMORY_GB).
    #[arg(long)]
    pub allow_memory: bool,
}

pub fn run(args: RunArgs) -> Result<()> {
    let ranks = mstz::parallel::world();
    if let Some(dir) = &args.resume {
        let ck = Checkpoint::load_for_rank(dir, ranks.rank(), ranks.size())
            .context("cannot resume (the run folder needs a valid checkpoint.mstzckpt)")?;
        if ranks.is_root() {
            eprintln!(
                "resuming '{}' from its checkpoint at step {}",
                ck.scene.title, ck.state.step
            );
        }
        let scene = ck.scene.clone();
        let scene_path = ck.scene_path.clone();
        return finish(run_loaded(
            &scene,
            &scene_path,
            dir,
            args.threads,
            !args.quiet,
            Start::Resume(Box::new(ck)),
            args.allow_memory,
        ));
    }
    let scene_file = args
        .scene
        .clone()
        .expect("clap requires SCENE without --resume");
    let scene = Scene::load(&scene_file, &args.overrides)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| default_run_folder(&scene_file));
    finish(run_loaded(
        &scene,
        &scene_file,
        &out,
        args.threads,
        !args.quiet,
        Start::New {
            overwrite: args.overwrite,
        },
        args.allow_memory,
    ))
}

/// The result of a run, as the command's (an interrupted run's error makes `main` exit with
/// 130, as after SIGINT, once its checkpoint is written).
fn finish(result: Result<Summary>) -> Result<()> {
    result.map(|_| ())
}

/// A failed run's error, saying whether and where it is written down.
fn failed(e: RunError, out: &Path) -> anyhow::Error {
    let dir = out.display();
    let said = match e.missing_record() {
        None if matches!(e.cause(), RunError::Summary(_)) => {
            format!("the run's summary.json could not be written; its other outputs are in {dir}")
        }
        None => format!(
            "the run failed; what it produced so far is in {dir} (summary.json says where it stopped)"
        ),
        Some(NoRecord::FolderNotTaken) => {
            format!("the run did not start; this attempt wrote nothing in {dir}")
        }
        Some(NoRecord::EarlierKept) => format!(
            "the resume did not start; the run's checkpoint and summary.json in {dir} are as they were"
        ),
        Some(NoRecord::WriteFailed(why)) => format!(
            "the run failed, and its summary.json could not be written ({why}); what it produced so far is in {dir}"
        ),
    };
    anyhow::Error::new(e).context(said)
}

/// Whether `e` is a run's interruption (its checkpoint written).
pub fn interrupted(e: &anyhow::Error) -> bool {
    e.downcast_ref::<RunError>()
        .is_some_and(RunError::is_interruption)
}

/// Ctrl-C asks the run to checkpoint and stop at the end of its step, or to give the step up
/// after src/stop.rs's grace; a second Ctrl-C quits at once.
fn install_interrupt_handler() {
    static INSTALLED: std::sync::Once = std::sync::Once::new();
    INSTALLED.call_once(|| {
        let result = ctrlc::set_handler(|| {
            if mstz::scene::run::stop_requested() {
                eprintln!("\nsecond interrupt: quitting without a checkpoint");
                std::process::exit(130);
            }
            // (under mpirun every rank is signalled; rank 0 says so, and any rank's stop stops all)
            if mstz::parallel::world().is_root() {
                eprintln!(
                    "\ninterrupt (SIGINT, SIGTERM or SIGHUP): writing a checkpoint at the end of this step; a step not ended in {} s is abandoned for the last checkpoint (a second interrupt quits now)",
                    mstz::stop::grace().as_secs_f64()
                );
            }
            mstz::scene::run::request_stop();
        });
        if let Err(e) = result {
            eprintln!("warning: cannot install the interrupt handler: {e}");
        }
    });
}

/// The scene's library, as a run loads it (the default one built where it is missing).
pub fn scene_library(scene: &Scene) -> Result<Library> {
    Ok(mstz::scene::launch::scene_library(
        scene,
        mstz::parallel::world(),
    )?)
}

/// Runs a parsed scene into `out` on `threads` threads and prints where the outputs are.
pub fn run_loaded(
    scene: &Scene,
    scene_path: &Path,
    out: &Path,
    threads: Option<usize>,
    progress: bool,
    start: Start,
    allow_memory: bool,
) -> Result<Summary> {
    let ranks = mstz::parallel::world();
    let root = ranks.is_root();
    let pool = super::thread_pool(threads)?;
    install_interrupt_handler();
    if root {
        let on_ranks = match ranks.size() {
            1 => String::new(),
            n => format!("{n} ranks of "),
        };
        eprintln!(
            "running '{}' on {on_ranks}{} threads into {}",
            if scene.title.is_empty() {
                "scene"
            } else {
                &scene.title
            },
            pool.current_num_threads(),
            out.display()
        );
    }
    let result = pool.install(|| {
        launch(Launch {
            scene,
            scene_path,
            out,
            start,
            progress,
            allow_memory,
        })
    });
    if let Err(e) = result {
        if e.is_interruption() {
            return Err(anyhow::Error::new(e));
        }
        return Err(failed(e, out));
    }
    let summary = result.expect("errors returned above");
    if root {
        print_done(&summary, out);
    }
    Ok(summary)
}

/// What a finished run says on stdout: its size, steps, answers, the curve's peak, the
/// cache's counters and where its outputs are.
fn print_done(summary: &Summary, out: &Path) {
    let steps = match &summary.solver {
        Some(q) => format!(
            "{} load steps ({} Newton iterations, {} cuts, {} increments continued in {} pseudo-time steps)",
            q.load_steps, q.newton_iterations, q.cuts, q.stabilized_increments, q.pseudo_steps
        ),
        None => format!(
            "{} steps of {:.3e} s (stable {:.3e} s)",
            summary.steps, summary.dt_seconds, summary.dt_stable_seconds
        ),
    };
    println!(
        "done: {} elements, {} atoms, {steps}, {} exact relaxations, {:.1} s wall",
        summary.elements, summary.atoms_total, summary.exact_relaxations, summary.wall_seconds
    );
    println!(
        "peak nominal stress {:.1} MPa, final nominal strain {:.4}, {} plastic events ({} by displacement, {} by dissipation, {} by stress drop)",
        summary.peak_nominal_stress_mpa,
        summary.final_nominal_strain,
        summary.plastic_events,
        summary.plastic_events_by.displacement,
        summary.plastic_events_by.dissipation,
        summary.plastic_events_by.stress_drop,
    );
    if let Some(report) = &summary.cache {
        let st = &report.stats;
        println!(
            "cache: hit rate {:.1} % ({} hits, {} exact: {} no entry, {} outside radius, {} error estimate, {} near instability, {} look-ahead, {} re-checks, {} asked for by the solver), {} entries, {} branches",
            100.0 * st.hit_rate(),
            st.hits,
            st.queries - st.hits,
            st.exact_no_entry,
            st.exact_outside_radius,
            st.exact_error_estimate,
            st.exact_near_instability,
            st.exact_lookahead,
            st.exact_recheck,
            st.exact_requested,
            st.entries,
            st.branches
        );
    }
    println!("outputs in {}:", out.display());
    for o in &summary.outputs {
        println!("  {o}");
    }
}

/// The scene the default job runs, embedded so a fresh clone needs no files.
pub const DEFAULT_SCENE: &str = include_str!("../../configs/default.toml");

/// The default job: build the default library if it is missing, then run the embedded
/// quick scene (configs/default.toml) into runs/default.
pub fn default_job() -> Result<()> {
    let name = Path::new("configs/default.toml (embedded)");
    let scene = Scene::parse(DEFAULT_SCENE, name, &[])?;
    let out = Path::new("runs").join("default");
    // (the default job is a demonstration: each one replaces the last in runs/default)
    run_loaded(
        &scene,
        name,
        &out,
        None,
        true,
        Start::New { overwrite: true },
        false,
    )?;
    println!(
        "open {}/stress_strain.png for the loop, {}/fields.pvd in ParaView for the fields",
        out.display(),
        out.display()
    );
    Ok(())
}
