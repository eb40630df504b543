//! `mstz aqs`: athermal quasi-static homogeneous deformation of one cell.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Matrix3;

use super::{MinimiserArgs, PotentialArgs, library_path, load_cell};
use mstz::atomistic::voigt::voigt;
use mstz::stress::{ExactService, PointState, ServiceSettings, StressService};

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
    #[arg(long)]
    pub library: Option<PathBuf>,
}

/// The strain program of a path.
pub fn strains(path: Path, max: f64, step: f64) -> Vec<f64> {
    let n = (max / step).round() as i64;
    match path {
        Path::ShearXz | Path::UniaxialX => (0..=n).map(|k| k as f64 * step).collect(),
        Path::CyclicXz => {
            let mut v: Vec<f64> = (0..=n).map(|k| k as f64 * step).collect();
            v.extend((-n..n).rev().map(|k| k as f64 * step));
            v.extend((-n + 1..=0).map(|k| k as f64 * step));
            v
        }
    }
}

/// Deformation gradient at `strain` on `path`.
pub fn deformation(path: Path, strain: f64) -> Matrix3<f64> {
    let mut f = Matrix3::identity();
    match path {
        Path::ShearXz | Path::CyclicXz => f[(0, 2)] = strain,
        Path::UniaxialX => f[(0, 0)] = 1.0 + strain,
    }
    f
}

pub fn run(args: AqsArgs) -> Result<()> {
    if !(args.step.is_finite() && args.step > 0.0) {
        bail!("--step must be finite and > 0, found {}", args.step);
    }
    if !(args.max.is_finite() && args.max > 0.0) {
        bail!("--max must be finite and > 0, found {}", args.max);
    }
    let (system, lib) = load_cell(&args.cell, &library_path(&args.library))?;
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
    let program = strains(args.path, args.max, args.step);
    let bar = ProgressBar::new(program.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "aqs [{bar:40}] {pos}/{len} steps, strain {msg} ({elapsed}, eta {eta})",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    let mut rows = String::from(
        "step,strain,energy_per_atom,sxx,syy,szz,syz,sxz,sxy,force_evals,plastic_event\n",
    );
    let t0 = std::time::Instant::now();
    let mut total_evals = 0usize;
    let mut events = 0;
    let mut first: Vec<(f64, f64)> = Vec::new();
    for (k, &strain) in program.iter().enumerate() {
        let f = deformation(args.path, strain);
        let r = service
            .evaluate(&mut state, &f)
            .with_context(|| format!("step {k}, strain {strain}"))?;
        let s = voigt(&r.sigma);
        total_evals += r.relax.evaluations;
        events += usize::from(r.plastic_event);
        if k <= 5 {
            let component = if args.path == Path::UniaxialX {
                s[0]
            } else {
                s[4]
            };
            first.push((strain, component));
        }
        rows.push_str(&format!(
            "{k},{strain:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{},{}\n",
            r.energy_per_atom,
            s[0],
            s[1],
            s[2],
            s[3],
            s[4],
            s[5],
            r.relax.evaluations,
            u8::from(r.plastic_event)
        ));
        bar.set_message(format!("{strain:.4}"));
        bar.inc(1);
    }
    bar.finish_and_clear();
    mstz::io::write_atomically(&args.out, rows.as_bytes())
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    let secs = t0.elapsed().as_secs_f64();
    // modulus: least-squares slope of the first steps
    let slope = {
        let n = first.len() as f64;
        let (sx, sy) = first.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
        let (sxx, sxy) = first
            .iter()
            .fold((0.0, 0.0), |a, p| (a.0 + p.0 * p.0, a.1 + p.0 * p.1));
        (n * sxy - sx * sy) / (n * sxx - sx * sx)
    };
    let label = if args.path == Path::UniaxialX {
        "dsxx/deps (first steps)"
    } else {
        "shear modulus dsxz/dgamma (first steps)"
    };
    let mut err = std::io::stderr();
    let _ = writeln!(
        err,
        "wrote {} ({} steps, {} plastic events, {} force evaluations, {:.2} s); {label}: {:.6}",
        args.out.display(),
        program.len(),
        events,
        total_evals,
        secs,
        slope
    );
    Ok(())
}
