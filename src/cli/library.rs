//! `mstz library build | import | list | export`, and the default job.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};

use super::library_path;
use mstz::atomistic::{CutoffKind, Mixture};
use mstz::io::lammps_data::write_data_file;
use mstz::rs_cell::{ImportOptions, Library, LibrarySpec, import_library};

#[derive(Debug, Subcommand)]
pub enum LibraryCommand {
    /// Quench a library of glasses in parallel and store it (default cache/library.mstzlib).
    Build(BuildArgs),
    /// Build a library from LAMMPS data files (atomic style, two atom types), one glass per
    /// file: each is checked and relaxed; a bad file is named and nothing is written.
    Import(ImportArgs),
    /// Print each cell's energy per atom, residual stress and density.
    List {
        /// Library file (default: cache/library.mstzlib, built on first use).
        #[arg(long)]
        library: Option<PathBuf>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Write cell K as a LAMMPS data file (atomic style, triclinic).
    Export(ExportArgs),
}

/// A flag given on the command line replaces the config file's value, which replaces the
/// default shown.
#[derive(Debug, Args)]
pub struct BuildArgs {
    /// TOML file with library settings (cells, seed, mixture, cutoff, [protocol]).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Number of glasses [default: 16].
    #[arg(long)]
    cells: Option<usize>,
    /// Master seed; cell K's stream is derived from (seed, K) [default: 2018].
    #[arg(long)]
    seed: Option<u64>,
    /// Cooling rate dT/dt per tau (the paper's is 1.96e-4) [default: 5e-3].
    #[arg(long)]
    quench_rate: Option<f64>,
    /// MD time step (tau) [default: 0.002].
    #[arg(long)]
    dt: Option<f64>,
    /// Mixture: kob-andersen, paper-literal, or a TOML file [default: kob-andersen].
    #[arg(long)]
    mixture: Option<String>,
    /// Cutoff treatment: smooth, shifted, truncated [default: smooth].
    #[arg(long)]
    cutoff: Option<String>,
    /// Output file [default: cache/library.mstzlib].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Worker threads [default: all cores].
    #[arg(long)]
    threads: Option<usize>,
}

#[derive(Debug, Args)]
pub struct ImportArgs {
    /// LAMMPS data files, in the order of the library's cells.
    #[arg(required = true, value_name = "FILE.data")]
    files: Vec<PathBuf>,
    /// Relax atoms and cell to zero stress (default: the atoms only, at each file's cell).
    #[arg(long)]
    relax_to_zero_stress: bool,
    /// Mixture of the glasses: kob-andersen, paper-literal, or a TOML file [default:
    /// kob-andersen].
    #[arg(long)]
    mixture: Option<String>,
    /// Cutoff treatment: smooth, shifted, truncated [default: smooth].
    #[arg(long)]
    cutoff: Option<String>,
    /// Largest atomic force after relaxation (reduced units).
    #[arg(long, default_value = "1e-10")]
    ftol: f64,
    /// Output library file.
    #[arg(long)]
    out: PathBuf,
    /// Worker threads [default: all cores].
    #[arg(long)]
    threads: Option<usize>,
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Cell number, as `mstz library list` numbers them (from 0).
    #[arg(long)]
    id: usize,
    /// LAMMPS data file to write.
    #[arg(long)]
    out: PathBuf,
    /// Library file (default: cache/library.mstzlib, built on first use).
    #[arg(long)]
    library: Option<PathBuf>,
}

impl BuildArgs {
    /// The spec: defaults, then the config file, then the flags.
    fn spec(&self) -> Result<LibrarySpec> {
        let mut spec = match &self.config {
            Some(p) => read_spec(p)?,
            None => LibrarySpec::default(),
        };
        if let Some(c) = self.cells {
            spec.cells = c;
        }
        if let Some(s) = self.seed {
            spec.seed = s;
        }
        if let Some(r) = self.quench_rate {
            spec.protocol.quench_rate = r;
        }
        if let Some(d) = self.dt {
            spec.protocol.dt = d;
        }
        if let Some(m) = &self.mixture {
            spec.mixture = Mixture::from_name_or_file(m)?;
        }
        if let Some(c) = &self.cutoff {
            spec.cutoff = CutoffKind::parse(c)?;
        }
        if let Err(message) = spec.validate() {
            let origin = self
                .config
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_else(|| "command line".into());
            bail!("{origin}: {message}");
        }
        Ok(spec)
    }

    /// `mstz library build`.
    fn run(self) -> Result<()> {
        let spec = self.spec()?;
        let out = self.out.unwrap_or_else(mstz::rs_cell::default_library_path);
        super::refuse_input_as_output("--out", &out, self.config.as_deref())?;
        build_and_save(&spec, &out, self.threads)?;
        Ok(())
    }
}

impl ImportArgs {
    /// `mstz library import`: the LAMMPS data files as a library written to `--out`.
    fn run(self) -> Result<()> {
        let Self {
            files,
            relax_to_zero_stress,
            mixture,
            cutoff,
            ftol,
            out,
            threads,
        } = self;
        let out = out.as_path();
        if !(ftol.is_finite() && ftol > 0.0) {
            bail!("--ftol must be finite and > 0, found {ftol}");
        }
        super::refuse_input_as_output("--out", out, files.iter().map(PathBuf::as_path))?;
        if let Some(m) = &mixture {
            super::refuse_input_as_output("--out", out, [Path::new(m)])?;
        }
        let mixture = match mixture {
            Some(m) => Mixture::from_name_or_file(&m)?,
            None => Mixture::kob_andersen(),
        };
        let cutoff = match cutoff {
            Some(c) => CutoffKind::parse(&c)?,
            None => CutoffKind::Smooth,
        };
        let options = ImportOptions {
            relax_to_zero_stress,
            ftol,
            ..ImportOptions::default()
        };
        let pool = super::thread_pool(threads)?;
        let lib = pool.install(|| import_library(&files, mixture, cutoff, options, true))?;
        lib.save(out)?;
        for (c, file) in lib.cells.iter().zip(&files) {
            let worst = c.residual_stress.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if worst > 1e-4 {
                eprintln!(
                    "warning: {}: residual stress up to {worst:.3e} (LJ units) at the file's \
                     cell; --relax-to-zero-stress relaxes the cell too",
                    file.display()
                );
            }
        }
        eprintln!(
            "wrote {} ({} cells from {} files in {:.1} s; `mstz library list --library {}` shows them)",
            out.display(),
            lib.cells.len(),
            files.len(),
            lib.build_seconds,
            out.display()
        );
        Ok(())
    }
}

impl ExportArgs {
    /// `mstz library export`.
    fn run(self) -> Result<()> {
        let Self { id, out, library } = self;
        let path = library_path(&library);
        super::refuse_input_as_output("--out", &out, [path.as_path()])?;
        let lib = Library::load(&path)?;
        let cell = lib.cell(id)?;
        let title = format!(
            "mstz library cell {id} ({} {}, seed {}) — LJ units",
            lib.spec.mixture.name,
            lib.spec.cutoff.name(),
            cell.seed
        );
        write_data_file(&cell.system(), &out, &title, 2)?;
        println!("wrote {}", out.display());
        Ok(())
    }
}

fn read_spec(path: &Path) -> Result<LibrarySpec> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let spec: LibrarySpec =
        toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(spec)
}

pub fn run(cmd: LibraryCommand) -> Result<()> {
    match cmd {
        LibraryCommand::Build(args) => args.run(),
        LibraryCommand::Import(args) => args.run(),
        LibraryCommand::List { library, json } => {
            let path = library_path(&library);
            let lib = Library::load(&path)?;
            print_listing(&lib, &path, json)
        }
        LibraryCommand::Export(args) => args.run(),
    }
}

pub fn build_and_save(spec: &LibrarySpec, out: &Path, threads: Option<usize>) -> Result<Library> {
    let pool = super::thread_pool(threads)?;
    Ok(pool.install(|| Library::build_and_save(spec, out))?)
}

fn print_listing(lib: &Library, path: &Path, json: bool) -> Result<()> {
    if json {
        let cells: Vec<_> = lib
            .cells
            .iter()
            .map(|c| {
                let m = c.moduli.or_else(|| c.compute_moduli(&lib.potential()));
                serde_json::json!({
                    "shear_modulus": m.map(|m| m.shear),
                    "bulk_modulus": m.map(|m| m.bulk),
                    "longitudinal_wave_speed": m.map(|m| m.longitudinal_wave_speed),
                    "id": c.id,
                    "natoms": c.types.len(),
                    "energy_per_atom": c.energy_per_atom,
                    "residual_stress": c.residual_stress,
                    "density": c.density,
                    "max_force": c.max_force,
                    "source": lib.sources.get(c.id),
                })
            })
            .collect();
        println!(
            "{}",
            serde_json::json!({"library": path.display().to_string(), "cells": cells})
        );
        return Ok(());
    }
    let origin = if lib.sources.is_empty() {
        format!("quench rate {:.3e}/tau", lib.spec.protocol.quench_rate)
    } else {
        format!("imported from {} LAMMPS data files", lib.sources.len())
    };
    println!(
        "{}: {} cells, {} {}, {origin}, built in {:.1} s",
        path.display(),
        lib.cells.len(),
        lib.spec.mixture.name,
        lib.spec.cutoff.name(),
        lib.build_seconds
    );
    println!(
        "{:>4} {:>6} {:>14} {:>10} {:>12} {:>11} {:>8} {:>8} {:>8}",
        "id", "atoms", "energy/atom", "density", "max|stress|", "max force", "G", "K", "c_L"
    );
    let potential = lib.potential();
    for c in &lib.cells {
        let s = c.residual_stress.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let m = c.moduli.or_else(|| c.compute_moduli(&potential));
        let f = |v: Option<f64>| {
            v.map(|x| format!("{x:8.3}"))
                .unwrap_or_else(|| "       -".into())
        };
        println!(
            "{:>4} {:>6} {:>14.8} {:>10.6} {:>12.3e} {:>11.3e} {} {} {}",
            c.id,
            c.types.len(),
            c.energy_per_atom,
            c.density,
            s,
            c.max_force,
            f(m.map(|m| m.shear)),
            f(m.map(|m| m.bulk)),
            f(m.map(|m| m.longitudinal_wave_speed)),
        );
    }
    println!(
        "(LJ units; G, K: isotropic averages of the relaxed stiffness; c_L = sqrt((K + 4G/3)/rho))"
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[derive(clap::Parser)]
    struct Build {
        #[command(flatten)]
        args: BuildArgs,
    }

    #[test]
    fn the_build_help_states_the_spec_defaults() {
        let spec = LibrarySpec::default();
        let mut help = Vec::new();
        Build::command().write_long_help(&mut help).unwrap();
        let help = String::from_utf8(help).unwrap();
        for (flag, default) in [
            ("--cells", spec.cells.to_string()),
            ("--seed", spec.seed.to_string()),
            ("--quench-rate", format!("{:e}", spec.protocol.quench_rate)),
            ("--dt", spec.protocol.dt.to_string()),
            ("--mixture", spec.mixture.name.clone()),
            ("--cutoff", spec.cutoff.name().to_string()),
        ] {
            let at = help.find(flag).unwrap_or_else(|| panic!("{flag} missing"));
            let line = &help[at..];
            let entry = &line[..line.find("\n  -").unwrap_or(line.len())];
            assert!(
                entry.contains(&format!("[default: {default}]")),
                "{flag} should state [default: {default}]: {entry}"
            );
        }
    }
}
