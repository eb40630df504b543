//! `mstz point`: one cell's energy, stress and forces, optionally deformed and relaxed.

use std::path::PathBuf;

use anyhow::{Result, bail};
use nalgebra::Matrix3;
use serde_json::json;

use super::{MinimiserArgs, PotentialArgs, library_path, load_cell};
use mstz::atomistic::minimise::MinimiseReport;
use mstz::atomistic::relax::relax_fixed_cell;
use mstz::atomistic::system::{DEFAULT_SKIN, max_atom_force};
use mstz::atomistic::voigt::voigt;
use mstz::atomistic::{LennardJones, Request, System, Workspace};
use mstz::stress::{MAX_DET_F, MIN_DET_F};

#[derive(Debug, clap::Args)]
pub struct PointArgs {
    /// A LAMMPS data file (atomic style) or library:K.
    #[arg(long)]
    pub cell: String,
    #[command(flatten)]
    pub potential: PotentialArgs,
    /// Deformation gradient, row-major F11,F12,F13,F21,F22,F23,F31,F32,F33: h = F·h0, r = F·r0.
    #[arg(long, allow_hyphen_values = true)]
    pub deform: Option<String>,
    /// Relax the atoms at fixed cell before reporting.
    #[arg(long)]
    pub relax: bool,
    #[command(flatten)]
    pub minimiser: MinimiserArgs,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Library file for library:K.
    #[arg(long)]
    pub library: Option<PathBuf>,
}

/// Parse nine comma-separated numbers as a row-major 3×3 matrix.
pub fn parse_matrix(text: &str, what: &str) -> Result<Matrix3<f64>> {
    let values: Vec<&str> = text.split(',').map(str::trim).collect();
    if values.len() != 9 {
        bail!(
            "{what}: expected 9 comma-separated numbers F11,...,F33, found {}",
            values.len()
        );
    }
    let mut m = [0.0; 9];
    for (k, v) in values.iter().enumerate() {
        m[k] = v
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| {
                anyhow::anyhow!("{what}: entry {} ('{v}') is not a finite number", k + 1)
            })?;
    }
    Ok(Matrix3::from_row_slice(&m))
}

/// `--deform`: F with a determinant `mstz run` would accept too.
fn deformation(text: &str) -> Result<Matrix3<f64>> {
    let f = parse_matrix(text, "--deform")?;
    let det = f.determinant();
    if !(det > 0.0) {
        bail!("--deform: det F = {det:e} <= 0 (an inverted or singular deformation)");
    }
    if det < MIN_DET_F {
        bail!(
            "--deform: det F = {det:e} is below {MIN_DET_F} (the cell would be crushed; `mstz run` refuses it too)"
        );
    }
    if det > MAX_DET_F {
        bail!(
            "--deform: det F = {det:e} is above {MAX_DET_F} (the cell would be torn apart; `mstz run` refuses it too)"
        );
    }
    Ok(f)
}

/// The relaxation `--relax` asks for, with its wall time; a relaxation that broke down has
/// no state to report.
fn relax(
    args: &MinimiserArgs,
    potential: &LennardJones,
    system: &mut System,
    ws: &mut Workspace,
) -> Result<(MinimiseReport, f64)> {
    let mut m = args.kind()?.build();
    let settings = args.settings()?;
    let t0 = std::time::Instant::now();
    let r = relax_fixed_cell(potential, system, ws, m.as_mut(), &settings);
    let seconds = t0.elapsed().as_secs_f64();
    if r.stop.is_broken() {
        bail!(
            "the relaxation broke down ({:?} after {} force evaluations): no state to report; try another --minimiser",
            r.stop,
            r.evaluations
        );
    }
    if !r.stop.is_converged() {
        eprintln!(
            "warning: relaxation stopped without converging ({:?}, max force {:.3e} > ftol {:.1e})",
            r.stop, r.max_force, settings.ftol
        );
    }
    Ok((r, seconds))
}

/// What `point` reports of the cell's state.
struct State {
    atoms: usize,
    energy: f64,
    stress: [f64; 6],
    max_force: f64,
}

fn print_json(state: &State, relaxed: Option<(MinimiseReport, f64)>) {
    let mut obj = json!({
        "natoms": state.atoms,
        "energy_per_atom": state.energy / state.atoms as f64,
        "stress": state.stress,
        "max_force": state.max_force,
    });
    if let Some((r, seconds)) = relaxed {
        obj["force_evals"] = json!(r.evaluations);
        obj["converged"] = json!(r.stop.is_converged());
        obj["stop"] = json!(r.stop);
        obj["iterations"] = json!(r.iterations);
        obj["relax_seconds"] = json!(seconds);
    }
    println!("{obj}");
}

fn print_table(state: &State, relaxed: Option<(MinimiseReport, f64)>) {
    println!("atoms            {}", state.atoms);
    println!("energy per atom  {:.12}", state.energy / state.atoms as f64);
    println!(
        "stress (xx yy zz yz xz xy, LJ units, tension +)\n                 {}",
        state.stress.map(|s| format!("{s:.6e}")).join(" ")
    );
    println!("max atomic force {:.3e}", state.max_force);
    if let Some((r, _)) = relaxed {
        println!(
            "relaxation       {:?} after {} iterations, {} force evaluations",
            r.stop, r.iterations, r.evaluations
        );
    }
}

pub fn run(args: PointArgs) -> Result<()> {
    let (mut system, lib) = load_cell(&args.cell, &library_path(&args.library))?;
    let potential = args
        .potential
        .potential_for(&system, &args.cell, lib.as_ref())?;
    if let Some(text) = &args.deform {
        system.deform(&deformation(text)?)?;
    }
    let mut ws = Workspace::new(
        mstz::atomistic::PairPotential::cutoff(&potential),
        DEFAULT_SKIN,
    );
    let relaxed = if args.relax {
        Some(relax(&args.minimiser, &potential, &mut system, &mut ws)?)
    } else {
        None
    };
    let mut forces = vec![[0.0; 3]; system.len()];
    let ev = ws.evaluate_system(&potential, &system, &mut forces, Request::ALL);
    let state = State {
        atoms: system.len(),
        energy: ev.energy,
        stress: voigt(&ev.cauchy_stress(&system.cell)),
        max_force: max_atom_force(&forces),
    };
    if !(state.energy.is_finite()
        && state.max_force.is_finite()
        && state.stress.iter().all(|v| v.is_finite()))
    {
        bail!(
            "the cell's energy, stress or forces are not finite (energy {:e}, max force {:e}): atoms overlap or the state is corrupt",
            state.energy,
            state.max_force
        );
    }
    if args.json {
        print_json(&state, relaxed);
    } else {
        print_table(&state, relaxed);
    }
    Ok(())
}
