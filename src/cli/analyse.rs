//! `mstz analyse curve|bands|compare|curves`: the quantities the paper's examples are judged
//! by, and the comparison of two runs.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use mstz::analysis::compare::{Until, compare};
use mstz::analysis::markdown::{bands_table, legs_table};
use mstz::analysis::{curve_series, leg_summaries, read_rows, run_bands};
use mstz::output::plots::stress_strain_plot;
use mstz::output::summary::Summary;

#[derive(Debug, clap::Subcommand)]
pub enum AnalyseCommand {
    /// Per leg of the loading program: modulus, 0.2 %-offset yield and peak stress of load
    /// legs, residual strain of unload legs (from stress_strain.csv).
    Curve {
        /// Run folder (holds stress_strain.csv and summary.json).
        run_dir: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Angle between and width of the two shear bands in each X–Z map of the run
    /// (maps/*.csv): elements above a quantile of the equivalent shear strain, split at
    /// the notch, each fitted with a line.
    Bands {
        /// Run folder (holds maps/*.csv).
        run_dir: PathBuf,
        /// Elements above this quantile of the field belong to the bands.
        #[arg(long, default_value_t = 0.9)]
        quantile: f64,
        /// x (m) splitting left and right band (default: the middle of the map).
        #[arg(long)]
        split_x: Option<f64>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Compare RUN with the reference run REFERENCE: the curve error (max |Δσ| / max |σ_ref|
    /// of the nominal stress over the time both cover, the reference interpolated), the
    /// field error of the final element stresses, and wall time and exact relaxations.
    Compare {
        /// The reference run folder.
        reference: PathBuf,
        /// The run folder compared with it.
        run: PathBuf,
        /// Compare up to the time the reference first reaches this nominal strain.
        #[arg(long, conflicts_with = "until_peak")]
        until_strain: Option<f64>,
        /// Compare up to the time of the reference's peak stress.
        #[arg(long)]
        until_peak: bool,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// A run's summary.json, read and checked: all of it (JSON), or one key (`--get status`,
    /// `--get cache.hit_rate`) printed bare, for scripts.
    Summary {
        /// Run folder (holds summary.json).
        run_dir: PathBuf,
        /// A key, dotted for nested ones.
        #[arg(long)]
        get: Option<String>,
    },
    /// Draw the stress–strain curves of several runs in one PNG (labelled by folder name).
    Curves {
        /// Run folders.
        #[arg(required = true)]
        run_dirs: Vec<PathBuf>,
        /// PNG file to write.
        #[arg(long)]
        out: PathBuf,
        /// Title above the plot (default: none).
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
        } => curves(&run_dirs, &out, &title, &labels, shear),
        AnalyseCommand::Curve { run_dir, json } => curve(&run_dir, json),
        AnalyseCommand::Bands {
            run_dir,
            quantile,
            split_x,
            json,
        } => bands(&run_dir, quantile, split_x, json),
        AnalyseCommand::Summary { run_dir, get } => summary(&run_dir, get.as_deref()),
        AnalyseCommand::Compare {
            reference,
            run,
            until_strain,
            until_peak,
            json,
        } => {
            let until = match (until_strain, until_peak) {
                (Some(x), _) => Until::Strain(x),
                (None, true) => Until::Peak,
                (None, false) => Until::End,
            };
            compare_runs(&reference, &run, until, json)
        }
    }
}

fn summary(run_dir: &Path, get: Option<&str>) -> Result<()> {
    let s = serde_json::to_value(Summary::read(run_dir)?)?;
    let Some(key) = get else {
        println!("{}", serde_json::to_string_pretty(&s)?);
        return Ok(());
    };
    let mut v = &s;
    for part in key.split('.') {
        v = v.get(part).with_context(|| {
            format!(
                "{}: the summary has no key '{key}' (at '{part}')",
                run_dir.join("summary.json").display()
            )
        })?;
    }
    match v {
        serde_json::Value::String(text) => println!("{text}"),
        other => println!("{other}"),
    }
    Ok(())
}

fn compare_runs(reference: &Path, run: &Path, until: Until, json: bool) -> Result<()> {
    if let Until::Strain(x) = until {
        anyhow::ensure!(x.is_finite(), "--until-strain must be finite, found {x}");
    }
    let c = compare(reference, run, until)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&c)?);
        return Ok(());
    }
    let (a, b) = (&c.reference, &c.run);
    println!("| | reference | run | reference / run |");
    println!("|---|---|---|---|");
    println!("| folder | {} | {} | |", a.run, b.run);
    println!("| status | {} | {} | |", a.status, b.status);
    println!("| steps | {} | {} | |", a.steps, b.steps);
    println!(
        "| wall time (s) | {:.1} | {:.1} | {:.2}× |",
        a.wall_seconds, b.wall_seconds, c.speedup
    );
    println!(
        "| exact relaxations | {} | {} | {:.1}× |",
        a.exact_relaxations, b.exact_relaxations, c.exact_reduction
    );
    println!(
        "| force evaluations | {} | {} | |",
        a.force_evaluations, b.force_evaluations
    );
    println!(
        "| peak nominal stress (MPa) | {:.2} | {:.2} | |",
        a.peak_nominal_stress_mpa, b.peak_nominal_stress_mpa
    );
    let reach = match c.until {
        Until::End => "over the time both runs cover".to_string(),
        Until::Peak => "up to the reference's peak stress".to_string(),
        Until::Strain(x) => format!("up to the reference's nominal strain {x}"),
    };
    println!();
    println!(
        "curve error {:.4} % {reach} (to t = {:.4e} s); field error of the final stresses {}",
        100.0 * c.curve_error,
        c.until_time_s,
        c.field_error.map_or(
            "– (no comparable final_stress.csv)".to_string(),
            |e| format!("{:.4} %", 100.0 * e)
        )
    );
    Ok(())
}

fn curves(
    run_dirs: &[PathBuf],
    out: &Path,
    title: &str,
    labels: &[String],
    shear: bool,
) -> Result<()> {
    anyhow::ensure!(
        labels.is_empty() || labels.len() == run_dirs.len(),
        "--labels: {} labels for {} runs",
        labels.len(),
        run_dirs.len()
    );
    let mut series = Vec::new();
    for (i, dir) in run_dirs.iter().enumerate() {
        let label = labels.get(i).cloned().unwrap_or_else(|| {
            dir.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default()
        });
        series.push(curve_series(label, dir)?);
    }
    stress_strain_plot(out, title, shear, &series)?;
    println!("{}", out.display());
    Ok(())
}

fn curve(run_dir: &Path, json: bool) -> Result<()> {
    let legs = leg_summaries(&read_rows(run_dir)?);
    if json {
        println!("{}", serde_json::to_string_pretty(&legs)?);
    } else {
        print!("{}", legs_table(&legs));
    }
    Ok(())
}

fn bands(run_dir: &Path, quantile: f64, split_x: Option<f64>, json: bool) -> Result<()> {
    anyhow::ensure!(
        quantile > 0.0 && quantile < 1.0,
        "--quantile must lie in (0, 1), found {quantile}"
    );
    let rows = run_bands(run_dir, quantile, split_x)?;
    if json {
        let v: Vec<serde_json::Value> = rows
            .iter()
            .map(|(n, b)| serde_json::json!({"map": n, "bands": b}))
            .collect();
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print!("{}", bands_table(&rows));
    }
    Ok(())
}
