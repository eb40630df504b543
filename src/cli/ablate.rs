//! `mstz ablate FILE.toml`: one scene in several variants, with time against error.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use mstz::analysis::ablation::{AblationSpec, NoiseFloor, Role};
use mstz::analysis::compare::{Until, compare, read_curve};
use mstz::output::plots::{Band, Labelled, Series, line_plot_with_band, scatter_plot};
use mstz::output::summary::{EventCounts, RelaxationTimes, Summary};
use mstz::scene::Scene;
use mstz::stress::cost::FACTORISATION_WEIGHT;
use mstz::stress::{CacheReport, ExactCosts};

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
    /// The run's `relaxation_times`.
    times: RelaxationTimes,
    /// What its exact relaxations cost, by reason.
    costs: ExactCosts,
    /// Wall time of the run's relaxation phase.
    relaxation_phase: f64,
    /// The cache's report (none with the cache off).
    cache: Option<CacheReport>,
    /// Plastic events, and those found by each criterion.
    events: u64,
    events_by: EventCounts,
    /// The largest curve difference from the exact runs (other than itself), over the run
    /// and up to the peak.
    vs_exact: (f64, f64),
    /// When and by which build the run was made (its summary's start date and `written_by`).
    made: String,
}

/// The four relaxation times as CSV fields, in the header's order.
fn times_csv(t: &RelaxationTimes) -> String {
    format!(
        "{:.3},{:.3},{:.3},{:.3}",
        t.core_seconds,
        t.plastic_event_seconds,
        t.longest_per_step_seconds,
        t.schedule_bound_seconds
    )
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
    run_variants(&args, &spec, &out)?;
    // (under several ranks, rank 0 alone compares and writes)
    if !mstz::parallel::world().is_root() {
        return Ok(());
    }
    let reference = spec
        .variants
        .iter()
        .find(|v| v.role == Role::Reference)
        .expect("validated");
    let mut rows = compare_variants(&spec, &out, &out.join(&reference.name))?;
    let floor = sample_floor(&spec, &out);
    for r in &mut rows {
        if let Ok(curve) = read_curve(&out.join(&r.name)) {
            r.vs_exact = floor.largest_from_exact(&r.name, &curve);
        }
    }
    let title = if spec.title.is_empty() {
        stem.clone()
    } else {
        spec.title.clone()
    };
    let table = Table::new(&rows, &floor);
    std::fs::create_dir_all(&out)?;
    mstz::io::write_atomically(&out.join("ablation.csv"), table.csv().as_bytes())?;
    write_plots(&spec, &out, &title, &table)?;
    let made = provenance(&args.file, &rows);
    let md = table.markdown(&spec, &title, &made, &reference.name)?;
    mstz::io::write_atomically(&out.join("ablation.md"), md.as_bytes())?;
    println!("{md}");
    println!(
        "outputs: {0}/ablation.csv, {0}/ablation.md, {0}/pareto.png, {0}/curves.png",
        out.display()
    );
    Ok(())
}

/// Checks every variant's scene, then runs those asked for (all, or `--only`; none with
/// `--no-run`).
fn run_variants(args: &AblateArgs, spec: &AblationSpec, out: &Path) -> Result<()> {
    let scene_path = Scene::resolve(&args.file, &spec.scene);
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
        let root = mstz::parallel::world().is_root();
        root.then(|| {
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
            )
        });
        // (a variant run again replaces its earlier run)
        let start = super::run::Start::New { overwrite: true };
        match super::run::run_loaded(scene, &scene_path, &dir, args.threads, true, start, false) {
            Err(e) if super::run::interrupted(&e) => anyhow::bail!(
                "interrupted: variant '{}' kept its checkpoint; the variants after it were not run",
                v.name
            ),
            Err(e) if root => eprintln!("variant '{}' failed: {e:#}", v.name),
            _ => {}
        }
    }
    Ok(())
}

/// Every variant's row, compared with the reference run in `reference` (variants with no
/// readable summary are skipped, saying so).
fn compare_variants(spec: &AblationSpec, out: &Path, reference: &Path) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    for v in &spec.variants {
        let dir = out.join(&v.name);
        let summary = match Summary::read(&dir) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("variant '{}': {e}; skipped", v.name);
                continue;
            }
        };
        // (a run that left no curve, or a reference that did not, has no errors: NaN)
        let error = |until| match compare(reference, &dir, until) {
            Ok(c) => (c.curve_error, c.field_error.unwrap_or(f64::NAN)),
            Err(e) => {
                eprintln!("variant '{}': {e}", v.name);
                (f64::NAN, f64::NAN)
            }
        };
        let (curve, field) = error(Until::End);
        let (curve_to_peak, _) = error(Until::Peak);
        rows.push(Row {
            name: v.name.clone(),
            role: v.role,
            wall: summary.wall_seconds,
            exact: summary.exact_relaxations,
            hit_rate: summary.cache.as_ref().map_or(0.0, |c| c.hit_rate),
            curve,
            curve_to_peak,
            field,
            status: match &summary.message {
                Some(m) => format!("{}: {m}", summary.status),
                None => summary.status.to_string(),
            },
            force_evaluations: summary.force_evaluations,
            factorisations: summary.factorisations,
            times: summary.relaxation_times,
            costs: summary.exact_costs.clone(),
            relaxation_phase: summary.phases_seconds.relaxation,
            cache: summary.cache.clone(),
            events: summary.plastic_events,
            events_by: summary.plastic_events_by,
            vs_exact: (f64::NAN, f64::NAN),
            made: made(&summary),
        });
    }
    Ok(rows)
}

/// The noise floor sampled from the exact runs: the reference and every `noise-floor`
/// variant that left a curve.
fn sample_floor(spec: &AblationSpec, out: &Path) -> NoiseFloor {
    let mut exact: Vec<&str> = spec
        .variants
        .iter()
        .filter(|v| v.role == Role::Reference)
        .map(|v| v.name.as_str())
        .collect();
    exact.extend(
        spec.variants
            .iter()
            .filter(|v| v.role == Role::NoiseFloor)
            .map(|v| v.name.as_str()),
    );
    let runs = exact
        .into_iter()
        .filter_map(|name| {
            read_curve(&out.join(name))
                .ok()
                .map(|c| (name.to_string(), c))
        })
        .collect();
    NoiseFloor::sample(runs)
}

/// The rows with the reference's and the noise floor's figures.
struct Table<'a> {
    rows: &'a [Row],
    floor: &'a NoiseFloor,
    noise_curve: f64,
    noise_to_peak: f64,
    ref_wall: f64,
    ref_exact: u64,
    reference: Option<&'a Row>,
}

impl<'a> Table<'a> {
    fn new(rows: &'a [Row], floor: &'a NoiseFloor) -> Self {
        let reference = rows.iter().find(|r| r.role == Role::Reference);
        let (ref_wall, ref_exact) = reference.map_or((f64::NAN, 0), |r| (r.wall, r.exact));
        Self {
            noise_curve: floor.over_run.max,
            noise_to_peak: floor.to_peak.max,
            floor,
            rows,
            ref_wall,
            ref_exact,
            reference,
        }
    }

    fn csv(&self) -> String {
        let mut csv = String::from(
            "variant,role,wall_seconds,exact_relaxations,hit_rate,curve_error,field_error,noise_floor,speedup,exact_reduction,status,curve_error_to_peak,noise_floor_to_peak,force_evaluations,factorisations,relaxation_core_seconds,plastic_event_seconds,longest_per_step_seconds,schedule_bound_seconds,speedup_ceiling,largest_from_exact,largest_from_exact_to_peak,noise_floor_min,noise_floor_median,noise_floor_to_peak_min,noise_floor_to_peak_median,exact_runs,plastic_events,events_by_displacement,events_by_dissipation,events_by_stress_drop\n",
        );
        for r in self.rows {
            let _ = writeln!(
                csv,
                "{},{},{:.3},{},{:.4},{:.6e},{:.6e},{:.6e},{:.3},{:.3},{},{:.6e},{:.6e},{},{},{},{:.3},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{},{},{},{},{}",
                r.name,
                role_name(r.role),
                r.wall,
                r.exact,
                r.hit_rate,
                r.curve,
                r.field,
                self.noise_curve,
                self.ref_wall / r.wall,
                self.ref_exact as f64 / r.exact.max(1) as f64,
                r.status.replace(',', ";"),
                r.curve_to_peak,
                self.noise_to_peak,
                r.force_evaluations,
                r.factorisations,
                times_csv(&r.times),
                self.ref_wall / r.times.schedule_bound_seconds,
                r.vs_exact.0,
                r.vs_exact.1,
                self.floor.over_run.min,
                self.floor.over_run.median,
                self.floor.to_peak.min,
                self.floor.to_peak.median,
                self.floor.runs.len(),
                r.events,
                r.events_by.displacement,
                r.events_by.dissipation,
                r.events_by.stress_drop
            );
        }
        csv
    }

    fn markdown(
        &self,
        spec: &AblationSpec,
        title: &str,
        made: &str,
        reference: &str,
    ) -> Result<String> {
        let mut md = format!(
            "# Ablation: {title}\n\n{made}\n\nScene `{}`, common overrides `{}`. Reference: `{reference}`. Noise floor: {}.\n\n",
            spec.scene.display(),
            spec.set.join(" "),
            noise_floor_text(self.floor)
        );
        md.push_str("| variant | wall (s) | speed-up | exact relaxations | fewer exact | hit rate | curve error | to the peak | field error | largest difference from an exact run (run / to the peak) | within noise floor (run / to the peak) | force evaluations | factorisations |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
        for r in self.rows {
            let yes = |e: f64, floor: f64| match (floor.is_finite(), e <= floor) {
                (false, _) => "–",
                (true, true) => "yes",
                (true, false) => "no",
            };
            let within = format!(
                "{} / {}",
                yes(r.vs_exact.0, self.noise_curve),
                yes(r.vs_exact.1, self.noise_to_peak)
            );
            writeln!(
                md,
                "| {} | {:.1} | {:.2}× | {} | {:.1}× | {:.1} % | {:.3} % | {:.3} % | {:.3} % | {:.3} % / {:.3} % | {} | {} | {} |",
                r.name,
                r.wall,
                self.ref_wall / r.wall,
                r.exact,
                self.ref_exact as f64 / r.exact.max(1) as f64,
                100.0 * r.hit_rate,
                100.0 * r.curve,
                100.0 * r.curve_to_peak,
                100.0 * r.field,
                100.0 * r.vs_exact.0,
                100.0 * r.vs_exact.1,
                within,
                r.force_evaluations,
                r.factorisations
            )?;
        }
        md.push_str("\nCurve error: max |σ − σ_ref| / max |σ_ref| of the nominal stress over time; \"to the peak\": the same up to the time of the reference's peak stress (after it a band localises and trajectories diverge chaotically). Field error: ‖σ − σ_ref‖/‖σ_ref‖ of the final element stresses. Both as `mstz analyse compare` measures them. Largest difference from an exact run: the larger one-sided curve error against each exact run (the reference and the noise-floor runs, itself left out), the largest of these. `pareto.png`: wall time against curve error, the noise floor drawn; `curves.png`: all curves over the exact runs' band. Force evaluations and factorisations (of the `newton` minimiser's Hessian, ≈ 20 force evaluations' worth each): the work of all relaxations.\n");
        md.push_str("\n### Where the relaxation time went\n\n| variant | wall (s) | relaxation phase (s) | relaxations (core-s) | in plastic events (core-s) | longest per step (s) | schedule bound (s) | speed-up ceiling |\n|---|---|---|---|---|---|---|---|\n");
        for r in self.rows {
            let t = &r.times;
            writeln!(
                md,
                "| {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.2}× |",
                r.name,
                r.wall,
                r.relaxation_phase,
                t.core_seconds,
                t.plastic_event_seconds,
                t.longest_per_step_seconds,
                t.schedule_bound_seconds,
                self.ref_wall / t.schedule_bound_seconds
            )?;
        }
        md.push_str("\nWhere the time went: each exact relaxation's wall time on its thread, added up (core-s), the part in relaxations that found a plastic event, the longest relaxation of each step added up over the steps, and the schedule bound — over the steps, the larger of the longest relaxation and the step's total over the threads: no order of the same relaxations finishes sooner. Speed-up ceiling: the reference's wall time over the variant's schedule bound, the most that variant could reach by scheduling alone.\n");
        self.costs_markdown(&mut md)?;
        self.events_markdown(&mut md)?;
        Ok(md)
    }

    /// What an exact answer cost in each variant: the totals side by side, then each variant's
    /// relaxations by reason and outcome.
    fn costs_markdown(&self, md: &mut String) -> Result<()> {
        md.push_str("\n### What an exact answer costs\n\n| variant | exact relaxations | force evaluations each | solves each | factorisations each (failed) | list builds each | work each | ms each (core) |\n|---|---|---|---|---|---|---|---|\n");
        for r in self.rows {
            writeln!(md, "| {} | {}", r.name, r.costs.total().cells())?;
        }
        writeln!(
            md,
            "\nWork: force evaluations plus {FACTORISATION_WEIGHT} per Hessian factorisation (its assembly and Cholesky factorisation). ms each: the relaxations' own wall time on their threads (core-seconds) per relaxation. By reason (a cache's fallback, `exact` without a cache) and outcome:"
        )?;
        for r in self.rows.iter().filter(|r| !r.costs.is_empty()) {
            write!(md, "\n**{}**\n\n{}", r.name, r.costs.markdown())?;
        }
        Ok(())
    }

    /// The plastic events by criterion, and what the cache served across them.
    fn events_markdown(&self, md: &mut String) -> Result<()> {
        md.push_str("\n### Plastic events and the cache\n\n| variant | plastic events | by displacement | by dissipation | by stress drop | re-checks | their error median / p95 / max | re-checks at an event | their error max | events after served answers | answers served across them | strain gap median / max | served error at the event median / max |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
        for r in self.rows {
            let b = &r.events_by;
            write!(
                md,
                "| {} | {} | {} | {} | {} |",
                r.name, r.events, b.displacement, b.dissipation, b.stress_drop
            )?;
            match &r.cache {
                Some(c) => {
                    let a = &c.served_across_events;
                    writeln!(
                        md,
                        " {} | {:.2e} / {:.2e} / {:.2e} | {} | {:.2e} | {} | {} | {:.2e} / {:.2e} | {:.2e} / {:.2e} |",
                        c.rechecks,
                        c.recheck_error_median,
                        c.recheck_error_p95,
                        c.recheck_error_max,
                        c.rechecks_at_event,
                        c.recheck_event_error_max,
                        a.events,
                        a.answers,
                        a.strain_gap_median,
                        a.strain_gap_max,
                        a.stress_error_median,
                        a.stress_error_max
                    )?;
                }
                None => md.push_str(" – | – | – | – | – | – | – | – |\n"),
            }
        }
        md.push_str("\nAn event may count under several criteria (docs/model.md). Re-checks: exact relaxations drawn at random in place of a served answer, their error that of the answer they replaced, |ΔS'| in reduced stress (cell frame); those that found a plastic event are among them and also reported apart. Answers served across events: the answers a point was served between its last exact state and the exact relaxation that found its next event (the event lies somewhere in that gap, so this bounds from above those served past it), the gap |ΔE'|, and the error of the served prediction at the event's strain against the exact stress.\n");
        Ok(())
    }
}

/// `pareto.png` (wall time against curve error, the noise floor drawn) and `curves.png`
/// (every variant's nominal stress over time).
fn write_plots(spec: &AblationSpec, out: &Path, title: &str, table: &Table) -> Result<()> {
    let points: Vec<Labelled> = table
        .rows
        .iter()
        .filter(|r| r.role != Role::Reference)
        .map(|r| Labelled {
            label: r.name.clone(),
            x: r.wall,
            y: 100.0 * r.curve,
        })
        .chain(table.reference.map(|r| Labelled {
            label: format!("{} (reference)", r.name),
            x: r.wall,
            y: 0.0,
        }))
        .collect();
    scatter_plot(
        &out.join("pareto.png"),
        &format!("{title}: time against error"),
        "wall time (s)",
        "curve error max|Δσ|/max|σ_ref| (%)",
        &points,
        Some(("noise floor", 100.0 * table.noise_curve)),
    )?;
    let curves: Vec<Series> = table
        .rows
        .iter()
        .filter_map(|r| {
            let v = spec.variants.iter().find(|v| v.name == r.name)?;
            let curve = read_curve(&out.join(&v.name)).ok()?;
            Some(Series {
                label: r.name.clone(),
                points: curve.iter().map(|&(t, s)| (t * 1e9, s)).collect(),
            })
        })
        .collect();
    let band = (table.floor.runs.len() > 1).then(|| Band {
        label: format!("exact runs ({})", table.floor.runs.len()),
        points: table
            .floor
            .envelope()
            .into_iter()
            .map(|(t, lo, hi)| (t * 1e9, lo, hi))
            .collect(),
    });
    line_plot_with_band(
        &out.join("curves.png"),
        &format!("{title}: nominal stress of every variant"),
        ("time (ns)", "nominal stress (MPa)"),
        &curves,
        band.as_ref(),
    )?;
    Ok(())
}

/// "date, mstz version (commit …)" of a run, from its summary ("unknown" for what a
/// summary of an older build lacks).
fn made(s: &Summary) -> String {
    let date = s.started_utc.get(..10).unwrap_or("started unknown");
    let by = if s.written_by.is_empty() {
        "unknown"
    } else {
        &s.written_by
    };
    format!("{date}, mstz {by}")
}

/// The page's first line: the command, when and on what it was made, and when and by which
/// build each variant ran (variants read from earlier runs keep theirs).
fn provenance(file: &Path, rows: &[Row]) -> String {
    let mut groups: Vec<(&str, Vec<String>)> = Vec::new();
    for r in rows {
        let name = format!("`{}`", r.name);
        match groups.iter_mut().find(|g| g.0 == r.made) {
            Some(g) => g.1.push(name),
            None => groups.push((&r.made, vec![name])),
        }
    }
    let runs: Vec<String> = match groups.as_slice() {
        [] => vec!["none".into()],
        [(made, _)] => vec![format!("every variant {made}")],
        _ => groups
            .iter()
            .map(|(made, names)| format!("{} {made}", names.join(", ")))
            .collect(),
    };
    format!(
        "Made with `mstz ablate {}` on {} ({} cores), mstz {}. Runs: {}.",
        file.display(),
        mstz::reproduce::today_utc(),
        std::thread::available_parallelism().map_or(1, |n| n.get()),
        mstz::version::VERSION,
        runs.join("; ")
    )
}

/// The header's account of the noise floor: the exact runs it was sampled from, and the
/// spread of their pairwise differences.
fn noise_floor_text(floor: &NoiseFloor) -> String {
    let names: Vec<String> = floor.runs.iter().map(|r| format!("`{}`", r.0)).collect();
    if floor.pairs.is_empty() {
        return format!(
            "none (exact runs with a curve: {}; the floor needs two)",
            if names.is_empty() {
                "none".to_string()
            } else {
                names.join(", ")
            }
        );
    }
    let pct = |x: f64| format!("{:.3} %", 100.0 * x);
    format!(
        "sampled from {} exact runs ({}), {} pair{}: over the run the largest pairwise \
         difference is {} (smallest {}, median {}), up to the peak {} (smallest {}, median \
         {}). A variant is within the floor when its difference from every exact run is no \
         larger than the largest among them",
        floor.runs.len(),
        names.join(", "),
        floor.pairs.len(),
        if floor.pairs.len() == 1 { "" } else { "s" },
        pct(floor.over_run.max),
        pct(floor.over_run.min),
        pct(floor.over_run.median),
        pct(floor.to_peak.max),
        pct(floor.to_peak.min),
        pct(floor.to_peak.median)
    )
}

fn role_name(r: Role) -> &'static str {
    match r {
        Role::Reference => "reference",
        Role::NoiseFloor => "noise-floor",
        Role::Variant => "variant",
    }
}
