//! Command-line definitions and their handlers.

mod ablate;
mod analyse;
mod aqs;
mod inspect;
mod library;
mod point;
mod report;
mod reproduce;
pub mod run;
mod stress_test;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

use mstz::atomistic::minimise::MinimiserKind;
use mstz::atomistic::{CutoffKind, LennardJones, Mixture, System};
use mstz::io::lammps_data::read_data_file;
use mstz::rs_cell::{Library, default_library_path};

/// mstz: FE² multiscale simulation of plastic flow in Lennard-Jones glasses.
///
/// With no command, runs the default job: builds the default RS-cell library under cache/
/// if it is missing, then runs a quick multiscale load–unload loop into runs/default.
#[derive(Debug, Parser)]
#[command(
    name = "mstz",
    version = mstz::version::VERSION,
    about,
    long_about = None,
    after_help = "With no command, mstz runs the default job: it builds the default RS-cell \
                  library under cache/ if it is missing (16 glasses, about a minute on 2 cores), then runs \
                  the embedded scene configs/default.toml (a 48-element cube loaded to 8 %, \
                  unloaded, compressed to -4 % and unloaded) into runs/default, and prints \
                  where its plot and ParaView series are."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Build, import, list and export the RS-cell glass library.
    Library {
        #[command(subcommand)]
        action: library::LibraryCommand,
    },
    /// Energy, stress and max force of one cell, optionally deformed and relaxed.
    Point(point::PointArgs),
    /// Athermal quasi-static homogeneous deformation of one cell, relaxing at every step.
    Aqs(aqs::AqsArgs),
    /// Run a multiscale FE² simulation from a scene file.
    Run(run::RunArgs),
    /// Run one scene in several variants and compare time against error.
    Ablate(ablate::AblateArgs),
    /// Run a reproduction's matrix of scenes (a manifest) and write its page.
    Reproduce(reproduce::ReproduceArgs),
    /// Inspect a Gmsh mesh file.
    Mesh {
        #[command(subcommand)]
        action: inspect::MeshCommand,
    },
    /// Inspect a saved stress-cache file.
    Cache {
        #[command(subcommand)]
        action: inspect::CacheCommand,
    },
    /// Numerical-stability stress tests: each case must end in a defined outcome.
    StressTest(stress_test::StressTestArgs),
    /// Measure runs: yield stresses and residual strains per leg (curve), shear bands (bands),
    /// run against run (compare), summary.json's values (summary), curves in one plot (curves).
    Analyse {
        #[command(subcommand)]
        what: analyse::AnalyseCommand,
    },
    /// Rebuild a run's reports from its saved data.
    Report {
        #[command(subcommand)]
        what: report::ReportCommand,
    },
}

impl Cli {
    /// Whether the command runs scenes, and so may be one of several MPI ranks: only these
    /// start MPI in a build with the `mpi` feature, the others run as plain processes.
    #[cfg_attr(not(feature = "mpi"), allow(dead_code))]
    pub fn uses_ranks(&self) -> bool {
        matches!(
            self.command,
            None | Some(Command::Run(_) | Command::Ablate(_) | Command::Reproduce(_))
        )
    }
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        None => run::default_job(),
        Some(Command::Library { action }) => library::run(action),
        Some(Command::Point(args)) => point::run(args),
        Some(Command::Aqs(args)) => aqs::run(args),
        Some(Command::Run(args)) => run::run(args),
        Some(Command::Ablate(args)) => ablate::run(args),
        Some(Command::Reproduce(args)) => reproduce::run(args),
        Some(Command::Report { what }) => report::run(what),
        Some(Command::Analyse { what }) => analyse::run(what),
        Some(Command::StressTest(args)) => stress_test::run(args),
        Some(Command::Mesh { action }) => inspect::mesh(action),
        Some(Command::Cache { action }) => inspect::cache(action),
    }
}

/// Options choosing the potential.
#[derive(Debug, Clone, clap::Args)]
pub struct PotentialArgs {
    /// Mixture: kob-andersen (default), paper-literal, or a TOML file of parameters.
    #[arg(long)]
    pub mixture: Option<String>,
    /// Cutoff treatment: smooth (lj/smooth/linear), shifted (lj/cut + shift), truncated (lj/cut).
    #[arg(long)]
    pub cutoff: Option<String>,
}

impl PotentialArgs {
    /// [`Self::potential`] for the cell `system` (read from `cell`): refused when its
    /// cutoff would give the cell's atoms more neighbours than fit in memory.
    pub fn potential_for(
        &self,
        system: &System,
        cell: &str,
        library: Option<&Library>,
    ) -> Result<LennardJones> {
        let potential = self.potential(library)?;
        system
            .check_range(potential.mixture().cutoff)
            .with_context(|| {
                format!(
                    "--cell {cell} with the mixture {}",
                    self.mixture.as_deref().unwrap_or("of the library")
                )
            })?;
        Ok(potential)
    }

    /// The potential, defaulting to the library's (if any) or Kob–Andersen smooth.
    pub fn potential(&self, library: Option<&Library>) -> Result<LennardJones> {
        let mixture = match (&self.mixture, library) {
            (Some(spec), _) => Mixture::from_name_or_file(spec)?,
            (None, Some(lib)) => lib.spec.mixture.clone(),
            (None, None) => Mixture::kob_andersen(),
        };
        let cutoff = match (&self.cutoff, library) {
            (Some(name), _) => CutoffKind::parse(name)?,
            (None, Some(lib)) => lib.spec.cutoff,
            (None, None) => CutoffKind::Smooth,
        };
        Ok(LennardJones::new(mixture, cutoff))
    }
}

/// Options of a relaxation.
#[derive(Debug, Clone, clap::Args)]
pub struct MinimiserArgs {
    /// Minimiser: newton (a kept Cholesky factor of the Hessian under L-BFGS steps; the
    /// fastest, ≈1.1 MB of memory at 250 atoms), lbfgs, cg (the paper's) or fire.
    #[arg(long, alias = "minimizer", default_value = "newton", value_parser = MinimiserKind::parse)]
    pub minimiser: MinimiserKind,
    /// Convergence tolerance on the largest atomic force (reduced units).
    #[arg(long, default_value = "1e-10")]
    pub ftol: f64,
    /// Iteration budget of one relaxation.
    #[arg(long, default_value_t = 20_000)]
    pub max_iterations: usize,
}

impl MinimiserArgs {
    pub fn kind(&self) -> Result<MinimiserKind> {
        Ok(self.minimiser)
    }

    pub fn settings(&self) -> Result<mstz::atomistic::minimise::MinimiseSettings> {
        mstz::atomistic::minimise::MinimiseSettings::for_tolerance(self.ftol, self.max_iterations)
            .map_err(|e| anyhow::anyhow!("--{}", e.to_string().replace('_', "-")))
    }
}

/// `FILE` (a LAMMPS data file) or `library:K` (cell K of the library at `library`).
pub fn load_cell(spec: &str, library: &std::path::Path) -> Result<(System, Option<Library>)> {
    if let Some(id) = spec.strip_prefix("library:") {
        let id: usize = id
            .parse()
            .with_context(|| format!("'{spec}': expected library:K with K a cell index"))?;
        let lib = Library::load(library).with_context(|| {
            format!("cannot load the library for '{spec}' (build it with `mstz library build`)")
        })?;
        let system = lib.cell(id)?.system();
        Ok((system, Some(lib)))
    } else {
        let system = read_data_file(std::path::Path::new(spec), 2)?;
        Ok((system, None))
    }
}

/// Default library location option.
pub fn library_path(opt: &Option<PathBuf>) -> PathBuf {
    opt.clone().unwrap_or_else(default_library_path)
}

/// Most worker threads per core a command accepts: more only thrash (and a typo such as
/// `--threads 100000` would exhaust the process table).
const MAX_THREADS_PER_CORE: usize = 64;

/// A pool of `threads` workers (all cores when none is given), refusing 0 and more than
/// [`MAX_THREADS_PER_CORE`] per core.
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let max = MAX_THREADS_PER_CORE * cores;
        anyhow::ensure!(t >= 1, "--threads must be >= 1");
        anyhow::ensure!(
            t <= max,
            "--threads {t}: at most {max} ({MAX_THREADS_PER_CORE} per core, {cores} cores here)"
        );
        b = b.num_threads(t);
    } else if let Some(share) = mstz::parallel::cores_per_local_rank() {
        // (ranks sharing a node share its cores, unless told otherwise)
        b = b.num_threads(share);
    }
    Ok(b.build()?)
}

/// Refuses an output path that is one of the command's inputs (the same file, also through
/// another path or a hard link), before anything is read or written: `flag` names the output
/// option in the message.
pub(crate) fn refuse_input_as_output<'a>(
    flag: &str,
    out: &Path,
    inputs: impl IntoIterator<Item = &'a Path>,
) -> Result<()> {
    use std::os::unix::fs::MetadataExt;
    let Ok(o) = std::fs::metadata(out) else {
        return Ok(()); // a file that does not exist yet is no input
    };
    for input in inputs {
        if let Ok(i) = std::fs::metadata(input)
            && (i.dev(), i.ino()) == (o.dev(), o.ino())
        {
            bail!(
                "{flag} {} is also an input ({}): refusing to overwrite it; choose another output",
                out.display(),
                input.display()
            );
        }
    }
    Ok(())
}
