//! `mstz ablate FILE.toml`: one scene in several variants, with time against error.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use mstz::output::plots::{Labelled, Series, line_plot, scatter_plot};
use mstz::scene::Scene;
use mstz::scene::ablation::{
    AblationSpec, Role, curve_error, curve_error_until, field_error, peak_time, read_curve,
    read_final_stress,
};

#[derive(Debug, Clone, clap::Args)]
pub struct AblateArgs {
    /// Ablation file (TOML; see docs/cache.md and configs/ablation-*.toml).
    pub file: PathBuf,
    /// Output folder (default: runs/<ablation name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads for every run (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Run only these variants (by name, repeatable); the others are read from earlier runs
    /// in the output folder.
    #[arg(long = "only")]
    pub only: Vec<String>,
    /// Run nothing: compare the variants' earlier runs in the output folder.
    #[arg(long)]
    pub no_run: bool,
    /// Override for every variant, after the file's (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
}

struct Row {
    name: String,
    role: Role,
    wall: f64,
    exact: u64,
    hit_rate: f64,
    curve: f64,
    /// Curve error up to the reference's peak stress.
    curve_to_peak: f64,
    field: f64,
    status: String,
    /// Force evaluations and Hessian factorisations of all relaxations (the cost of a run).
    force_evaluations: u64,
    factorisations: u64,
    /// The run's `relaxation_times` (NaN where its summary has none).
    times: Times,
    /// Wall time of the run's relaxation phase.
    relaxation_phase: f64,
}

/// A run's `relaxation_times` from its summary (seconds).
struct Times {
    core: f64,
    plastic: f64,
    longest: f64,
    bound: f64,
}

impl Times {
    fn of(summary: &serde_json::Value) -> Self {
        let t = &summary["relaxation_times"];
        let get = |k: &str| t[k].as_f64().unwrap_or(f64::NAN);
        Self {
            core: get("core_seconds"),
            plastic: get("plastic_event_seconds"),
            longest: get("longest_per_step_seconds"),
            bound: get("schedule_bound_seconds"),
        }
    }

    /// The four times as CSV fields, in the header's order.
    fn csv_fields(&self) -> String {
        format!(
            "{:.3},{:.3},{:.3},{:.3}",
            self.core, self.plastic, self.longest, self.bound
        )
    }
}

pub fn run(args: AblateArgs) -> Result<()> {
    let spec = AblationSpec::load(&args.file)?;
    let stem = args
        .file
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "ablation".into());
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(&stem));
    let scene_path = Scene::resolve(&args.file, &spec.scene);
    // Check every variant's scene before running any.
    let mut scenes = Vec::new();
    for v in &spec.variants {
        let mut sets = spec.set.clone();
        sets.extend(v.set.iter().cloned());
        sets.extend(args.overrides.iter().cloned());
        let scene =
            Scene::load(&scene_path, &sets).with_context(|| format!("variant '{}'", v.name))?;
        scenes.push(scene);
    }
    for name in &args.only {
        anyhow::ensure!(
            spec.variants.iter().any(|v| &v.name == name),
            "--only {name}: no such variant in {}",
            args.file.display()
        );
    }
    for (i, (v, scene)) in spec.variants.iter().zip(&scenes).enumerate() {
        let dir = out.join(&v.name);
        if args.no_run || (!args.only.is_empty() && !args.only.contains(&v.name)) {
            continue;
        }
        eprintln!(
            "[{}/{}] variant '{}' ({})",
            i + 1,
            spec.variants.len(),
            v.name,
            if v.set.is_empty() {
                "no overrides".to_string()
            } else {
                v.set.join(" ")
            }
        );
        if let Err(e) = super::run::run_loaded(scene, &scene_path, &dir, args.threads, true, None) {
            eprintln!("variant '{}' failed: {e:#}", v.name);
        }
        if mstz::scene::run::stop_requested() {
            anyhow::bail!(
                "interrupted: variant '{}' kept its checkpoint; the variants after it were not run",
                v.name
            );
        }
    }
    // Compare.
    let reference = spec
        .variants
        .iter()
        .find(|v| v.role == Role::Reference)
        .expect("validated");
    let ref_dir = out.join(&reference.name);
    let ref_curve = read_curve(&ref_dir).map_err(anyhow::Error::msg)?;
    let ref_field = read_final_stress(&ref_dir).map_err(anyhow::Error::msg)?;
    let t_peak = peak_time(&ref_curve);
    let mut rows = Vec::new();
    let mut curves = Vec::new();
    for v in &spec.variants {
        let dir = out.join(&v.name);
        let summary: serde_json::Value = match std::fs::read(dir.join("summary.json")) {
            Ok(b) => serde_json::from_slice(&b).unwrap_or_default(),
            Err(_) => {
                eprintln!(
                    "variant '{}': no summary.json in {}, skipped",
                    v.name,
                    dir.display()
                );
                continue;
            }
        };
        let curve = read_curve(&dir).unwrap_or_default();
        let field = read_final_stress(&dir).unwrap_or_default();
        rows.push(Row {
            name: v.name.clone(),
            role: v.role,
            wall: summary["wall_seconds"].as_f64().unwrap_or(f64::NAN),
            exact: summary["exact_relaxations"].as_u64().unwrap_or(0),
            hit_rate: summary["cache"]["hit_rate"].as_f64().unwrap_or(0.0),
            curve: curve_error(&ref_curve, &curve),
            curve_to_peak: curve_error_until(&ref_curve, &curve, t_peak),
            field: field_error(&ref_field, &field),
            status: summary["status"].as_str().unwrap_or("?").to_string(),
            force_evaluations: summary["force_evaluations"].as_u64().unwrap_or(0),
            factorisations: summary["factorisations"].as_u64().unwrap_or(0),
            times: Times::of(&summary),
            relaxation_phase: summary["phases_seconds"]["relaxation"]
                .as_f64()
                .unwrap_or(f64::NAN),
        });
        curves.push(Series {
            label: v.name.clone(),
            points: curve.iter().map(|&(t, s)| (t * 1e9, s)).collect(),
        });
    }
    // The noise floor: the largest error of the noise-floor runs, measure by measure.
    let floors: Vec<&Row> = rows.iter().filter(|r| r.role == Role::NoiseFloor).collect();
    let largest = |f: fn(&Row) -> f64| {
        floors
            .iter()
            .map(|r| f(r))
            .reduce(f64::max)
            .unwrap_or(f64::NAN)
    };
    let noise_curve = largest(|r| r.curve);
    let noise_to_peak = largest(|r| r.curve_to_peak);
    let ref_row = rows.iter().find(|r| r.role == Role::Reference);
    let (ref_wall, ref_exact) = ref_row.map_or((f64::NAN, 0), |r| (r.wall, r.exact));

    let mut csv = String::from(
        "variant,role,wall_seconds,exact_relaxations,hit_rate,curve_error,field_error,noise_floor,speedup,exact_reduction,status,curve_error_to_peak,noise_floor_to_peak,force_evaluations,factorisations,relaxation_core_seconds,plastic_event_seconds,longest_per_step_seconds,schedule_bound_seconds,speedup_ceiling\n",
    );
    for r in &rows {
        writeln!(
            csv,
            "{},{},{:.3},{},{:.4},{:.6e},{:.6e},{:.6e},{:.3},{:.3},{},{:.6e},{:.6e},{},{},{},{:.3}",
            r.name,
            role_name(r.role),
            r.wall,
            r.exact,
            r.hit_rate,
            r.curve,
            r.field,
            noise_curve,
            ref_wall / r.wall,
            ref_exact as f64 / r.exact.max(1) as f64,
            r.status.replace(',', ";"),
            r.curve_to_peak,
            noise_to_peak,
            r.force_evaluations,
            r.factorisations,
            r.times.csv_fields(),
            ref_wall / r.times.bound
        )?;
    }
    std::fs::create_dir_all(&out)?;
    mstz::io::write_atomically(&out.join("ablation.csv"), csv.as_bytes())?;

    let points: Vec<Labelled> = rows
        .iter()
        .filter(|r| r.role != Role::Reference)
        .map(|r| Labelled {
            label: r.name.clone(),
            x: r.wall,
            y: 100.0 * r.curve,
        })
        .chain(ref_row.map(|r| Labelled {
            label: format!("{} (reference)", r.name),
            x: r.wall,
            y: 0.0,
        }))
        .collect();
    let title = if spec.title.is_empty() {
        stem.clone()
    } else {
        spec.title.clone()
    };
    scatter_plot(
        &out.join("pareto.png"),
        &format!("{title}: time against error"),
        "wall time (s)",
        "curve error max|Δσ|/max|σ_ref| (%)",
        &points,
        Some(("noise floor", 100.0 * noise_curve)),
    )?;
    line_plot(
        &out.join("curves.png"),
        &format!("{title}: nominal stress of every variant"),
        "time (ns)",
        "nominal stress (MPa)",
        &curves,
    )?;

    let mut md = format!(
        "# Ablation: {title}\n\nScene `{}`, common overrides `{}`. Reference: `{}`. Noise floor: {}.\n\n",
        spec.scene.display(),
        spec.set.join(" "),
        reference.name,
        noise_floor_text(&spec, &floors)
    );
    md.push_str("| variant | wall (s) | speed-up | exact relaxations | fewer exact | hit rate | curve error | to the peak | field error | within noise floor (curve / to the peak) | force evaluations | factorisations |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in &rows {
        let yes = |e: f64, floor: f64| match (floor.is_finite(), e <= floor) {
            (false, _) => "–",
            (true, true) => "yes",
            (true, false) => "no",
        };
        let within = format!(
            "{} / {}",
            yes(r.curve, noise_curve),
            yes(r.curve_to_peak, noise_to_peak)
        );
        writeln!(
            md,
            "| {} | {:.1} | {:.2}× | {} | {:.1}× | {:.1} % | {:.3} % | {:.3} % | {:.3} % | {} | {} | {} |",
            r.name,
            r.wall,
            ref_wall / r.wall,
            r.exact,
            ref_exact as f64 / r.exact.max(1) as f64,
            100.0 * r.hit_rate,
            100.0 * r.curve,
            100.0 * r.curve_to_peak,
            100.0 * r.field,
            within,
            r.force_evaluations,
            r.factorisations
        )?;
    }
    md.push_str("\nCurve error: max |σ − σ_ref| / max |σ_ref| of the nominal stress over time; \"to the peak\": the same up to the time of the reference's peak stress (after it a band localises and trajectories diverge chaotically). Field error: ‖σ − σ_ref‖/‖σ_ref‖ of the final element stresses. `pareto.png`: wall time against curve error, the noise floor drawn; `curves.png`: all curves. Force evaluations and factorisations (of the `newton` minimiser's Hessian, ≈ 20 force evaluations' worth each): the work of all relaxations.\n");
    md.push_str("\n### Where the relaxation time went\n\n| variant | wall (s) | relaxation phase (s) | relaxations (core-s) | in plastic events (core-s) | longest per step (s) | schedule bound (s) | speed-up ceiling |\n|---|---|---|---|---|---|---|---|\n");
    for r in &rows {
        writeln!(
            md,
            "| {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.2}× |",
            r.name,
            r.wall,
            r.relaxation_phase,
            r.times.core,
            r.times.plastic,
            r.times.longest,
            r.times.bound,
            ref_wall / r.times.bound
        )?;
    }
    md.push_str("\nWhere the time went: each exact relaxation's wall time on its thread, added up (core-s), the part in relaxations that found a plastic event, the longest relaxation of each step added up over the steps, and the schedule bound — over the steps, the larger of the longest relaxation and the step's total over the threads: no order of the same relaxations finishes sooner. Speed-up ceiling: the reference's wall time over the variant's schedule bound, the most that variant could reach by scheduling alone.\n");
    mstz::io::write_atomically(&out.join("ablation.md"), md.as_bytes())?;
    println!("{md}");
    println!(
        "outputs: {0}/ablation.csv, {0}/ablation.md, {0}/pareto.png, {0}/curves.png",
        out.display()
    );
    Ok(())
}

/// The header's account of the noise floor: each noise-floor run with its errors, the floor
/// being the largest of them.
fn noise_floor_text(spec: &AblationSpec, floors: &[&Row]) -> String {
    let named: Vec<&str> = spec
        .variants
        .iter()
        .filter(|v| v.role == Role::NoiseFloor)
        .map(|v| v.name.as_str())
        .collect();
    if named.is_empty() {
        return "none".to_string();
    }
    let parts: Vec<String> = named
        .iter()
        .map(|name| match floors.iter().find(|r| r.name == *name) {
            Some(r) => format!(
                "`{}` (curve {:.3} %, to the peak {:.3} %, field {:.3} %)",
                r.name,
                100.0 * r.curve,
                100.0 * r.curve_to_peak,
                100.0 * r.field
            ),
            None => format!("`{name}` (not run yet)"),
        })
        .collect();
    if named.len() == 1 {
        parts[0].clone()
    } else {
        format!(
            "{}; the floor is the largest of these, measure by measure",
            parts.join(", ")
        )
    }
}

fn role_name(r: Role) -> &'static str {
    match r {
        Role::Reference => "reference",
        Role::NoiseFloor => "noise-floor",
        Role::Variant => "variant",
    }
}
