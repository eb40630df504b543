//! The headline block: the table of the headline runs; the accuracy of their cache settings
//! measured by an ablation (`mstz ablate`), against its exact reference and noise floor; and,
//! for each headline run with an exact run of the same scene beside it, the two compared up
//! to the marks of the manifest (nominal strains and the exact run's peak), with a noise
//! floor where a second exact run was made. Every error is analysis/compare.rs's curve error.

use std::fmt::Write as _;
use std::path::Path;

use super::ReproduceError;
use super::manifest::{AblationRef, ExactRef, Headline, Mark};
use super::page::{Page, thousands};
use crate::analysis::ablation::{AblationSpec, Role};
use crate::analysis::compare::{Until, compare, curve_error_until, read_curve};
use crate::analysis::{Row, read_rows, run_bands};
use crate::output::summary::Summary;

/// The headline block `h` of `page`.
pub(super) fn render(h: &Headline, page: &Page) -> Result<String, ReproduceError> {
    let found = page.found(&h.runs)?;
    if found.is_empty() {
        return Ok(String::new());
    }
    let mut md = String::from(
        "| run | elements | atoms | steps | wall | exact relaxations | answers | fewer exact | hit rate | peak stress | final strain |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for (_, f) in &found {
        let s = &f.summary;
        let answers = s.exact_relaxations + s.cached_answers;
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} s ({:.1} min) | {} | {} | {:.1}x | {:.1} % | {:.1} MPa | {:.3} |",
            f.label,
            thousands(s.elements as u64),
            thousands(s.atoms_total as u64),
            thousands(s.steps as u64),
            thousands(s.wall_seconds.round() as u64),
            s.wall_seconds / 60.0,
            thousands(s.exact_relaxations),
            thousands(answers),
            answers as f64 / s.exact_relaxations.max(1) as f64,
            100.0 * s.cache.as_ref().map_or(0.0, |c| c.hit_rate),
            s.peak_nominal_stress_mpa,
            s.final_nominal_strain
        );
    }
    md.push('\n');
    if let Some(a) = &h.ablation {
        md.push_str(&ablation_text(page, a)?);
    }
    for e in &h.exact {
        if let Some((_, cached)) = found.iter().find(|(n, _)| *n == e.run) {
            md.push_str(&exact_text(h, page, e, &cached.dir)?);
        }
    }
    Ok(md)
}

/// The cached run in `cached` against its exact run.
fn exact_text(
    h: &Headline,
    page: &Page,
    e: &ExactRef,
    cached: &Path,
) -> Result<String, ReproduceError> {
    let exact = page.r.dir(&e.exact);
    if !exact.join("stress_strain.csv").is_file() {
        return Ok(format!(
            "The exact run of the {} (`{}`) has not been made ({}).\n\n",
            e.title,
            exact.display(),
            e.cost
        ));
    }
    let er = read_rows(&exact)?;
    let top = er.iter().map(|r| r.stress_mpa.abs()).fold(0.0, f64::max);
    let mut md = format!(
        "### The {}: cached against exact (`{}`)\n\nSame scene, same loading; the exact run relaxes every quadrature point at every step. Curve error (`mstz analyse compare`): max |Δσ| over the time both runs cover, the exact run interpolated in time, divided by its largest |σ| ({top:.1} MPa). The exact run is made separately, so the wall-time ratio compares runs made at different times and is not a paired measurement (docs/benchmarks.md).\n\n",
        e.title,
        exact.display()
    );
    md.push_str(&costs(&exact, cached, &er)?);
    let _ = writeln!(md, "Curve error: {}.\n", errors(h, &exact, cached)?);
    let floor = e
        .floor
        .as_ref()
        .map(|f| page.r.dir(f))
        .filter(|d| d.join("stress_strain.csv").is_file());
    if let Some(dir) = &floor {
        let about = super::read_if_there(dir)?.map_or("unfinished".to_string(), |s| {
            format!(
                "{}, {} s, {} plastic events, peak {:.1} MPa",
                s.status,
                thousands(s.wall_seconds.round() as u64),
                thousands(s.plastic_events),
                s.peak_nominal_stress_mpa
            )
        });
        let _ = writeln!(
            md,
            "Noise floor (`{}`: a second exact run that differs only in a harmless detail; {about}): {}.\n",
            dir.display(),
            errors(h, &exact, dir)?
        );
    }
    let mut series = vec![
        ("cached".to_string(), cached),
        ("exact".to_string(), exact.as_path()),
    ];
    if let Some(d) = &floor {
        series.push(("exact, second run (noise floor)".to_string(), d));
    }
    let title = format!("{}: cached against exact", e.title);
    md.push_str(&page.curves(&e.figure, &title, &series, false)?);
    if let Ok(bands) = run_bands(&exact, 0.9, None) {
        md.push_str("Bands of the exact run (same analysis as the cached run's):\n\n");
        md.push_str(&crate::analysis::markdown::bands_table(&bands));
        md.push('\n');
    }
    Ok(md)
}

/// The two runs' costs side by side (ratios only when both completed) and their peaks.
fn costs(exact: &Path, cached: &Path, er: &[Row]) -> Result<String, ReproduceError> {
    let se = super::read_if_there(exact)?;
    let sc = Summary::read(cached)?;
    let whole = se.as_ref().is_some_and(Summary::completed) && sc.completed();
    let mut md = String::from("| | exact | cached | exact / cached |\n|---|---|---|---|\n");
    if let Some(se) = &se {
        let rows: [(&str, f64, f64); 6] = [
            ("steps", se.steps as f64, sc.steps as f64),
            ("wall time (s)", se.wall_seconds, sc.wall_seconds),
            (
                "exact relaxations",
                se.exact_relaxations as f64,
                sc.exact_relaxations as f64,
            ),
            (
                "force evaluations",
                se.force_evaluations as f64,
                sc.force_evaluations as f64,
            ),
            (
                "Hessian factorisations",
                se.factorisations as f64,
                sc.factorisations as f64,
            ),
            (
                "plastic events",
                se.plastic_events as f64,
                sc.plastic_events as f64,
            ),
        ];
        for (name, a, b) in rows {
            let ratio = if whole && b > 0.0 {
                format!("{:.1}x", a / b)
            } else {
                "–".into()
            };
            let _ = writeln!(
                md,
                "| {name} | {} | {} | {ratio} |",
                thousands(a.round() as u64),
                thousands(b.round() as u64)
            );
        }
    }
    let peak = |rows: &[Row]| {
        rows.iter()
            .copied()
            .max_by(|a, b| a.stress_mpa.total_cmp(&b.stress_mpa))
    };
    if let (Some(p), Some(q)) = (peak(er), peak(&read_rows(cached)?)) {
        let _ = writeln!(
            md,
            "| peak nominal stress | {:.1} MPa at {:.2} % | {:.1} MPa at {:.2} % | – |",
            p.stress_mpa,
            100.0 * p.strain,
            q.stress_mpa,
            100.0 * q.strain
        );
    }
    md.push('\n');
    if !whole {
        let last = er.last().map_or(0.0, |r| r.strain);
        let status = se
            .as_ref()
            .map_or("no summary yet".to_string(), |s| s.status.to_string());
        let _ = writeln!(
            md,
            "The exact run stopped at {:.2} % strain ({status}), or the cached run did not complete: no whole-run ratios, and the exact run's largest stress so far stands in for its peak.\n",
            100.0 * last
        );
    }
    Ok(md)
}

/// The curve error of `run` against `reference` up to each mark the shared time passes, and
/// over all of it (analysis/compare.rs's definition; each file read once).
fn errors(h: &Headline, reference: &Path, run: &Path) -> Result<String, ReproduceError> {
    let rows = read_rows(reference)?;
    let ref_curve: Vec<(f64, f64)> = rows.iter().map(|r| (r.time_s, r.stress_mpa)).collect();
    let curve = read_curve(run)?;
    let last = |c: &[(f64, f64)]| c.last().map_or(f64::NAN, |p| p.0);
    let end = last(&ref_curve).min(last(&curve));
    let strain_at = |t: f64| {
        rows.iter()
            .take_while(|r| r.time_s <= t)
            .last()
            .map_or(0.0, |r| r.strain)
    };
    let mut cells = Vec::new();
    for mark in &h.marks {
        let (until, label) = match mark {
            Mark::Strain(x) => (Until::Strain(*x), format!("{} %", 100.0 * x)),
            Mark::Word(_) => (Until::Peak, "the exact peak".to_string()),
        };
        let limit = until.limit_time(&rows);
        if limit < end {
            cells.push(format!(
                "{:.2} % up to {label} ({:.2} %)",
                100.0 * curve_error_until(&ref_curve, &curve, limit),
                100.0 * strain_at(limit)
            ));
        }
    }
    cells.push(format!(
        "{:.2} % over the time both runs cover (to {:.2} %)",
        100.0 * curve_error_until(&ref_curve, &curve, f64::INFINITY),
        100.0 * strain_at(end)
    ));
    Ok(cells.join("; "))
}

/// The ablation's accuracy of the variant with the headline settings.
fn ablation_text(page: &Page, a: &AblationRef) -> Result<String, ReproduceError> {
    let file = crate::scene::Scene::resolve(page.r.path, &a.file);
    let spec = AblationSpec::load(&file)?;
    let dir = a.runs.clone().unwrap_or_else(|| {
        let stem = file.file_stem().map(|s| s.to_string_lossy().into_owned());
        Path::new("runs").join(stem.unwrap_or_default())
    });
    let variant = page.text("ablation.variant", &a.variant)?;
    let reference = spec
        .variants
        .iter()
        .find(|v| v.role == Role::Reference)
        .expect("an ablation has one reference");
    let (rd, vd) = (dir.join(&reference.name), dir.join(&variant));
    if !spec.variants.iter().any(|v| v.name == variant)
        || super::read_if_there(&rd)?.is_none()
        || super::read_if_there(&vd)?.is_none()
    {
        return Ok(format!(
            "No ablation run of the variant `{variant}` against `{}` in `{}` here (`mstz ablate {}` makes it).\n\n",
            reference.name,
            dir.display(),
            file.display()
        ));
    }
    let (to_peak, whole) = (
        compare(&rd, &vd, Until::Peak)?,
        compare(&rd, &vd, Until::End)?,
    );
    // The noise floor: the largest error of the ablation's noise-floor runs.
    let mut floor: Option<(f64, f64)> = None;
    for v in spec.variants.iter().filter(|v| v.role == Role::NoiseFloor) {
        let d = dir.join(&v.name);
        if super::read_if_there(&d)?.is_some() {
            let (p, w) = (
                compare(&rd, &d, Until::Peak)?,
                compare(&rd, &d, Until::End)?,
            );
            let (fp, fw) = floor.unwrap_or((0.0, 0.0));
            floor = Some((fp.max(p.curve_error), fw.max(w.curve_error)));
        }
    }
    let noise = |pick: fn((f64, f64)) -> f64| {
        floor.map_or(String::new(), |f| {
            format!(" (noise floor {:.2} %)", 100.0 * pick(f))
        })
    };
    Ok(format!(
        "Curve error of the same cache settings against an exact run, measured by the ablation `{}` (variant `{variant}`, runs in `{}`): {:.2} % up to the exact run's peak stress{}, {:.2} % over the whole run{}; {:.2}x less wall time and {:.1}x fewer exact relaxations than the exact run ({} s).\n\n",
        file.display(),
        dir.display(),
        100.0 * to_peak.curve_error,
        noise(|f| f.0),
        100.0 * whole.curve_error,
        noise(|f| f.1),
        whole.speedup,
        whole.exact_reduction,
        thousands(whole.reference.wall_seconds.round() as u64)
    ))
}
