//! `mstz aqs`: athermal quasi-static homogeneous deformation of one cell.

use std::io::Write;
use std::ops::ControlFlow;
use std::path::PathBuf;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};

use super::{MinimiserArgs, PotentialArgs, library_path, load_cell};
use mstz::stress::aqs::{AQS_COLUMNS, AqsPath, initial_slope, run_aqs};
use mstz::stress::{ExactService, PointState, ServiceSettings};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Path {
    /// Simple shear, F13 = gamma.
    ShearXz,
    /// Uniaxial strain, F11 = 1 + eps.
    UniaxialX,
    /// Simple shear 0 → +max → −max → 0.
    CyclicXz,
}

#[derive(Debug, clap::Args)]
pub struct AqsArgs {
    /// A LAMMPS data file or library:K.
    #[arg(long)]
    pub cell: String,
    /// Deformation path: the strain component and its program.
    #[arg(long, value_enum)]
    pub path: Path,
    /// Largest strain.
    #[arg(long)]
    pub max: f64,
    /// Strain increment per step.
    #[arg(long)]
    pub step: f64,
    #[command(flatten)]
    pub potential: PotentialArgs,
    #[command(flatten)]
    pub minimiser: MinimiserArgs,
    /// Output CSV.
    #[arg(long)]
    pub out: PathBuf,
    /// Library file for library:K (default: cache/library.mstzlib, built on first use).
    #[arg(long)]
    pub library: Option<PathBuf>,
}

impl From<Path> for AqsPath {
    fn from(p: Path) -> Self {
        match p {
            Path::ShearXz => Self::ShearXz,
            Path::UniaxialX => Self::UniaxialX,
            Path::CyclicXz => Self::CyclicXz,
        }
    }
}

pub fn run(args: AqsArgs) -> Result<()> {
    let path = AqsPath::from(args.path);
    let program = path
        .program(args.max, args.step)
        .map_err(|e| anyhow::anyhow!("--{e}"))?;
    let library = library_path(&args.library);
    let cell_file = std::path::Path::new(&args.cell);
    super::refuse_input_as_output("--out", &args.out, [library.as_path(), cell_file])?;
    let (system, lib) = load_cell(&args.cell, &library)?;
    let potential = args
        .potential
        .potential_for(&system, &args.cell, lib.as_ref())?;
    let settings = ServiceSettings {
        minimiser: args.minimiser.kind()?,
        minimise: args.minimiser.settings()?,
        // The user's --step is the path: no substeps.
        max_increment: 0.0,
        ..Default::default()
    };
    let service = ExactService::new(potential, settings);
    let mut state = PointState::from_system(0, 0, &system);
    let bar = ProgressBar::new(program.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "aqs [{bar:40}] {pos}/{len} steps, strain {msg} ({elapsed}, eta {eta})",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    let t0 = std::time::Instant::now();
    let rows = run_aqs(&service, &mut state, path, &program, |row| {
        bar.set_message(format!("{:.4}", row.strain));
        bar.inc(1);
        ControlFlow::Continue(())
    })?;
    bar.finish_and_clear();
    let mut csv = AQS_COLUMNS.join(",") + "\n";
    for row in &rows {
        csv.push_str(&row.csv_line());
    }
    mstz::io::write_atomically(&args.out, csv.as_bytes())
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    let secs = t0.elapsed().as_secs_f64();
    let label = if path == AqsPath::UniaxialX {
        "dsxx/deps (first steps)"
    } else {
        "shear modulus dsxz/dgamma (first steps)"
    };
    let events = rows.iter().filter(|r| r.plastic_event).count();
    let total_evals: usize = rows.iter().map(|r| r.force_evals).sum();
    let mut err = std::io::stderr();
    let _ = writeln!(
        err,
        "wrote {} ({} steps, {} plastic events, {} force evaluations, {:.2} s); {label}: {:.6}",
        args.out.display(),
        program.len(),
        events,
        total_evals,
        secs,
        initial_slope(path, &rows)
    );
    Ok(())
}
