//! `mstz analyse curve|bands RUN_DIR`: the quantities the paper's examples are judged by.

use std::path::PathBuf;

use anyhow::{Context, Result};

use mstz::output::plots::{Series, line_plot};
use mstz::scene::analysis::{band_geometry, leg_summaries, read_map, read_rows};

#[derive(Debug, clap::Subcommand)]
pub enum AnalyseCommand {
    /// Per leg of the loading program: modulus, 0.2 %-offset yield and peak stress of load
    /// legs, residual strain of unload legs (from stress_strain.csv).
    Curve {
        run_dir: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Angle between and width of the two shear bands in each X–Z map of the run
    /// (maps/*.csv): elements above a quantile of the equivalent shear strain, split at
    /// the notch, each fitted with a line.
    Bands {
        run_dir: PathBuf,
        /// Elements above this quantile of the field belong to the bands.
        #[arg(long, default_value_t = 0.9)]
        quantile: f64,
        /// x (m) splitting left and right band (default: the middle of the map).
        #[arg(long)]
        split_x: Option<f64>,
        #[arg(long)]
        json: bool,
    },
    /// Draw the stress–strain curves of several runs in one PNG (labelled by folder name).
    Curves {
        /// Run folders.
        #[arg(required = true)]
        run_dirs: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value = "")]
        title: String,
        /// Labels of the curves, in order (default: the folder names).
        #[arg(long, value_delimiter = ',')]
        labels: Vec<String>,
        /// Axis labels are for a shear (default: uniaxial).
        #[arg(long)]
        shear: bool,
    },
}

pub fn run(command: AnalyseCommand) -> Result<()> {
    match command {
        AnalyseCommand::Curves {
            run_dirs,
            out,
            title,
            labels,
            shear,
        } => {
            anyhow::ensure!(
                labels.is_empty() || labels.len() == run_dirs.len(),
                "--labels: {} labels for {} runs",
                labels.len(),
                run_dirs.len()
            );
            let mut series = Vec::new();
            for (i, dir) in run_dirs.iter().enumerate() {
                let rows = read_rows(dir).map_err(anyhow::Error::msg)?;
                let label = labels.get(i).cloned().unwrap_or_else(|| {
                    dir.file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default()
                });
                series.push(Series {
                    label,
                    points: rows.iter().map(|r| (r.strain, r.stress_mpa)).collect(),
                });
            }
            let (x, y) = if shear {
                ("nominal shear strain", "nominal shear stress (MPa)")
            } else {
                ("nominal strain", "nominal stress (MPa)")
            };
            line_plot(&out, &title, x, y, &series)?;
            println!("{}", out.display());
            Ok(())
        }
        AnalyseCommand::Curve { run_dir, json } => {
            let legs = leg_summaries(&read_rows(&run_dir).map_err(anyhow::Error::msg)?);
            if json {
                println!("{}", serde_json::to_string_pretty(&legs)?);
                return Ok(());
            }
            println!(
                "| leg | kind | strain from → to | modulus (GPa) | 0.2 % yield (MPa) | peak (MPa) | residual strain |"
            );
            println!("|---|---|---|---|---|---|---|");
            let opt = |v: Option<f64>, scale: f64, digits: usize| {
                v.map_or("—".to_string(), |x| format!("{:.*}", digits, x * scale))
            };
            for l in legs {
                println!(
                    "| {} | {} | {:.4} → {:.4} | {} | {} | {:.1} | {} |",
                    l.leg,
                    l.kind,
                    l.start_strain,
                    l.end_strain,
                    opt(l.modulus_mpa, 1e-3, 2),
                    opt(l.offset_yield_mpa, 1.0, 1),
                    l.peak_stress_mpa,
                    opt(l.residual_strain, 1.0, 4)
                );
            }
            Ok(())
        }
        AnalyseCommand::Bands {
            run_dir,
            quantile,
            split_x,
            json,
        } => {
            anyhow::ensure!(
                quantile > 0.0 && quantile < 1.0,
                "--quantile must lie in (0, 1), found {quantile}"
            );
            let dir = run_dir.join("maps");
            let mut maps: Vec<PathBuf> = std::fs::read_dir(&dir)
                .with_context(|| {
                    format!(
                        "{}: no maps (set output.maps_at in the scene)",
                        dir.display()
                    )
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "csv"))
                .collect();
            maps.sort();
            anyhow::ensure!(!maps.is_empty(), "{}: no map CSV files", dir.display());
            let mut rows = Vec::new();
            for m in &maps {
                let (points, size) = read_map(m).map_err(anyhow::Error::msg)?;
                let (lo, hi) = points
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                        (a.min(p.0), b.max(p.0))
                    });
                let split = split_x.unwrap_or(0.5 * (lo + hi));
                let name = m.file_name().unwrap().to_string_lossy().into_owned();
                rows.push((name, band_geometry(&points, split, quantile, size)));
            }
            if json {
                let v: Vec<serde_json::Value> = rows
                    .iter()
                    .map(|(n, b)| serde_json::json!({"map": n, "bands": b}))
                    .collect();
                println!("{}", serde_json::to_string_pretty(&v)?);
                return Ok(());
            }
            println!(
                "| map | band angles to x (°) | angle between (°) | widths (elements) | widths (µm) | elements |"
            );
            println!("|---|---|---|---|---|---|");
            for (n, b) in rows {
                match b {
                    Some(b) => println!(
                        "| {n} | {:.1}, {:.1} | {:.1} | {:.1}, {:.1} | {:.1}, {:.1} | {}, {} |",
                        b.angles_deg[0],
                        b.angles_deg[1],
                        b.angle_between_deg,
                        b.widths_elements[0],
                        b.widths_elements[1],
                        1e6 * b.widths[0],
                        1e6 * b.widths[1],
                        b.elements[0],
                        b.elements[1]
                    ),
                    None => println!("| {n} | no two bands found | | | | |"),
                }
            }
            Ok(())
        }
    }
}
