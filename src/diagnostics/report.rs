//! The cluster-evolution report of a run: `clusters/index.html` (self-contained, images
//! embedded), `clusters.csv`, per-atom `clusters/img/*.png` and LAMMPS dumps under
//! `clusters/dumps/` that OVITO opens as they are. Everything is made from a
//! [`Snapshots`] file, so `mstz report clusters RUN_DIR` rebuilds it without rerunning.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use base64::Engine as _;
use rayon::prelude::*;

use super::snapshots::Snapshots;
use super::{CellResult, DiagnosticsError, analyse_cell};
use crate::io::lammps_dump::{DumpFrame, write_dump};
use crate::output::plots::{CLUSTER_NAMES, Series, cluster_projection, line_plot};

/// What a report wrote.
#[derive(Debug, Clone)]
pub struct ReportSummary {
    pub cells: usize,
    pub frames: usize,
    /// Paths relative to the run folder.
    pub files: Vec<String>,
}

/// Writes the report of `snapshots` into `run_dir/clusters/` and `run_dir/clusters.csv`.
pub fn write_report(
    snapshots: &Snapshots,
    run_dir: &Path,
) -> Result<ReportSummary, DiagnosticsError> {
    let dir = run_dir.join("clusters");
    for sub in ["img", "dumps"] {
        let sub = dir.join(sub);
        std::fs::create_dir_all(&sub).map_err(DiagnosticsError::io(&sub))?;
    }
    let results: Vec<CellResult> = snapshots
        .cells
        .par_iter()
        .map(|c| analyse_cell(c, &snapshots.spec, snapshots.sigma_angstrom))
        .collect::<Result<_, _>>()?;
    let mut files = Vec::new();
    let csv = run_dir.join("clusters.csv");
    crate::io::write_atomically(&csv, cluster_csv(&results).as_bytes())
        .map_err(DiagnosticsError::io(&csv))?;
    files.push("clusters.csv".to_string());
    let mut sections = String::new();
    for cell in &results {
        let images = cell_images(cell, snapshots, &dir)?;
        let dumps = cell_dumps(cell, &dir)?;
        sections.push_str(&cell_section(cell, &images, &dumps, &dir)?);
        files.extend(images.iter().chain(&dumps).map(|p| relative(p, run_dir)));
    }
    let all_f13 = dir.join("img").join("f13_all_cells.png");
    f13_histogram(
        &all_f13,
        "per-atom F13, all followed cells",
        &results.iter().collect::<Vec<_>>(),
        snapshots.spec.histogram_bins,
    )?;
    files.push(relative(&all_f13, run_dir));
    let html = page(snapshots, &results, &sections, &embed(&all_f13)?);
    let index = dir.join("index.html");
    crate::io::write_atomically(&index, html.as_bytes()).map_err(DiagnosticsError::io(&index))?;
    files.push(relative(&index, run_dir));
    Ok(ReportSummary {
        cells: results.len(),
        frames: results.iter().map(|c| c.frames.len()).sum(),
        files,
    })
}

fn relative(p: &Path, base: &Path) -> String {
    p.strip_prefix(base)
        .unwrap_or(p)
        .to_string_lossy()
        .into_owned()
}

/// One row per cell, recorded state and cluster.
fn cluster_csv(results: &[CellResult]) -> String {
    let mut out = String::from(
        "element,library_cell,frame,step,nominal_strain,cluster,colour,atoms,centroid_x,centroid_y,centroid_z,nonaffine_x,nonaffine_y,nonaffine_z,nonaffine_norm,gyration_1,gyration_2,gyration_3,ellipsoid_volume,neighbour_changes,mean_d2min\n",
    );
    for cell in results {
        for (i, frame) in cell.frames.iter().enumerate() {
            for c in &frame.clusters {
                let u = c.nonaffine_displacement;
                let _ = writeln!(
                    out,
                    "{},{},{i},{},{:e},{},{},{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{},{:e}",
                    cell.element,
                    cell.cell_id,
                    frame.step,
                    frame.nominal_strain,
                    c.cluster + 1,
                    CLUSTER_NAMES.get(c.cluster).copied().unwrap_or("extra"),
                    c.atoms,
                    c.centroid.x,
                    c.centroid.y,
                    c.centroid.z,
                    u.x,
                    u.y,
                    u.z,
                    u.norm(),
                    c.gyration[0],
                    c.gyration[1],
                    c.gyration[2],
                    c.ellipsoid_volume,
                    c.neighbour_changes,
                    c.mean_d2min
                );
            }
        }
    }
    out
}

/// Projections per frame, time series, and the cell's F13 histogram.
fn cell_images(
    cell: &CellResult,
    snapshots: &Snapshots,
    dir: &Path,
) -> Result<Vec<PathBuf>, DiagnosticsError> {
    let img = dir.join("img");
    let e = cell.element;
    let mut paths = frame_projections(cell, &img)?;
    paths.extend(cluster_series(cell, snapshots, &img)?);
    let path = img.join(format!("element_{e}_f13.png"));
    f13_histogram(
        &path,
        &format!("element {e}: per-atom F13"),
        &[cell],
        snapshots.spec.histogram_bins,
    )?;
    paths.push(path);
    Ok(paths)
}

/// Each frame's atoms, coloured by cluster, projected on x–z inside the cell's outline.
fn frame_projections(cell: &CellResult, img: &Path) -> Result<Vec<PathBuf>, DiagnosticsError> {
    let e = cell.element;
    let mut paths = Vec::new();
    for (i, frame) in cell.frames.iter().enumerate() {
        let path = img.join(format!("element_{e}_frame_{i:02}_xz.png"));
        let atoms: Vec<(f64, f64, usize)> = frame
            .atoms
            .iter()
            .zip(&cell.labels)
            .map(|(a, &l)| (a.position.x, a.position.z, l))
            .collect();
        cluster_projection(
            &path,
            &format!(
                "element {e}, step {}, strain {:.4}: x–z projection",
                frame.step, frame.nominal_strain
            ),
            ("x (σ)", "z (σ)"),
            &atoms,
            &cell_outline_xz(&frame.h),
        )?;
        paths.push(path);
    }
    Ok(paths)
}

/// Each cluster's measures against strain, one plot a measure.
fn cluster_series(
    cell: &CellResult,
    snapshots: &Snapshots,
    img: &Path,
) -> Result<Vec<PathBuf>, DiagnosticsError> {
    let e = cell.element;
    let strain_label = if snapshots.shear {
        "nominal shear strain"
    } else {
        "nominal strain"
    };
    let series = |f: &dyn Fn(&super::clusters::ClusterMeasures) -> f64| -> Vec<Series> {
        (0..snapshots.spec.k)
            .map(|c| Series {
                label: format!(
                    "cluster {} ({})",
                    c + 1,
                    CLUSTER_NAMES.get(c).copied().unwrap_or("extra")
                ),
                points: cell
                    .frames
                    .iter()
                    .map(|fr| (fr.nominal_strain, f(&fr.clusters[c])))
                    .collect(),
            })
            .collect()
    };
    let plots: [(&str, &str, Vec<Series>); 4] = [
        (
            "nonaffine",
            "|non-affine centroid displacement| (σ)",
            series(&|m| m.nonaffine_displacement.norm()),
        ),
        ("d2min", "mean D²min (σ²)", series(&|m| m.mean_d2min)),
        (
            "neighbours",
            "neighbour changes",
            series(&|m| m.neighbour_changes as f64),
        ),
        (
            "volume",
            "gyration-ellipsoid volume (σ³)",
            series(&|m| m.ellipsoid_volume),
        ),
    ];
    let mut paths = Vec::new();
    for (name, label, s) in plots {
        let path = img.join(format!("element_{e}_{name}.png"));
        line_plot(
            &path,
            &format!("element {e}: {label}"),
            strain_label,
            label,
            &s,
        )?;
        paths.push(path);
    }
    Ok(paths)
}

/// The 12 edges of the cell `h` projected on x–z.
fn cell_outline_xz(h: &nalgebra::Matrix3<f64>) -> Vec<Vec<(f64, f64)>> {
    let corner = |a: f64, b: f64, c: f64| {
        let p = h * nalgebra::Vector3::new(a, b, c);
        (p.x, p.z)
    };
    let mut edges = Vec::new();
    for (u, v) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
        edges.push(vec![corner(0.0, u, v), corner(1.0, u, v)]);
        edges.push(vec![corner(u, 0.0, v), corner(u, 1.0, v)]);
        edges.push(vec![corner(u, v, 0.0), corner(u, v, 1.0)]);
    }
    edges
}

/// Step-outline histograms (probability density) of the valid per-atom F13, one per
/// recorded state, pooled over `cells`.
fn f13_histogram(
    path: &Path,
    title: &str,
    cells: &[&CellResult],
    bins: usize,
) -> Result<(), DiagnosticsError> {
    let frames = cells.iter().map(|c| c.frames.len()).max().unwrap_or(0);
    let values: Vec<Vec<f64>> = (0..frames)
        .map(|i| {
            cells
                .iter()
                .filter_map(|c| c.frames.get(i))
                .flat_map(|f| f.atoms.iter().filter_map(|a| a.window.map(|w| w.f[(0, 2)])))
                .filter(|v| v.is_finite())
                .collect()
        })
        .collect();
    let (lo, hi) = values
        .iter()
        .flatten()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let (lo, hi) = if lo < hi {
        (lo, hi)
    } else {
        (lo - 0.01, lo + 0.01)
    };
    let width = (hi - lo) / bins as f64;
    let series: Vec<Series> = values
        .iter()
        .enumerate()
        .filter(|(_, v)| !v.is_empty())
        .map(|(i, v)| {
            let mut counts = vec![0usize; bins];
            for &x in v {
                counts[(((x - lo) / width) as usize).min(bins - 1)] += 1;
            }
            let density = |n: usize| n as f64 / (v.len() as f64 * width);
            let mut points = vec![(lo, 0.0)];
            for (b, &n) in counts.iter().enumerate() {
                let x0 = lo + b as f64 * width;
                points.push((x0, density(n)));
                points.push((x0 + width, density(n)));
            }
            points.push((hi, 0.0));
            let f = &cells[0].frames[i.min(cells[0].frames.len() - 1)];
            Series {
                label: format!("step {}, strain {:.4}", f.step, f.nominal_strain),
                points,
            }
        })
        .collect();
    line_plot(path, title, "per-atom F13", "probability density", &series)
        .map_err(DiagnosticsError::from)
}

/// One dump per recorded state: id, type, unwrapped position, cluster, D²_min, shear strain
/// of the D²_min fit, the windowed F (9 columns, run frame) and validity flags.
fn cell_dumps(cell: &CellResult, dir: &Path) -> Result<Vec<PathBuf>, DiagnosticsError> {
    let mut paths = Vec::new();
    for frame in &cell.frames {
        let path = dir.join("dumps").join(format!(
            "element_{}_step_{:07}.dump",
            cell.element, frame.step
        ));
        let pick = |f: &dyn Fn(&super::AtomResult) -> f64| -> Vec<f64> {
            frame.atoms.iter().map(f).collect()
        };
        let mut columns: Vec<(&str, Vec<f64>)> = vec![
            (
                "cluster",
                cell.labels.iter().map(|&l| (l + 1) as f64).collect(),
            ),
            ("d2min", pick(&|a| a.d2min.map_or(f64::NAN, |f| f.residual))),
            (
                "shear_strain",
                pick(&|a| a.d2min.map_or(f64::NAN, |f| f.shear_strain())),
            ),
        ];
        const NAMES: [&str; 9] = [
            "f11", "f12", "f13", "f21", "f22", "f23", "f31", "f32", "f33",
        ];
        for (k, name) in NAMES.iter().enumerate() {
            let (r, c) = (k / 3, k % 3);
            columns.push((name, pick(&|a| a.window.map_or(f64::NAN, |f| f.f[(r, c)]))));
        }
        columns.push((
            "valid",
            pick(&|a| (a.d2min.is_some() && a.window.is_some()) as u8 as f64),
        ));
        let positions: Vec<_> = frame.atoms.iter().map(|a| a.position).collect();
        write_dump(
            &path,
            &DumpFrame {
                timestep: frame.step,
                h: frame.h,
                types: &cell.types,
                positions: &positions,
                columns: &columns,
            },
        )
        .map_err(DiagnosticsError::io(&path))?;
        paths.push(path);
    }
    Ok(paths)
}

fn embed(path: &Path) -> Result<String, DiagnosticsError> {
    let bytes = std::fs::read(path).map_err(DiagnosticsError::io(path))?;
    Ok(format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytes)
    ))
}

fn cell_section(
    cell: &CellResult,
    images: &[PathBuf],
    dumps: &[PathBuf],
    dir: &Path,
) -> Result<String, DiagnosticsError> {
    let e = cell.element;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "<section><h2 id=\"element-{e}\">Element {e} (library cell {}, {} plastic events)</h2>",
        cell.cell_id, cell.plastic_events
    );
    let counts: Vec<String> = (0..cell.frames.first().map_or(0, |f| f.clusters.len()))
        .map(|c| {
            let n = cell.labels.iter().filter(|&&l| l == c).count();
            format!("{} {}", n, CLUSTER_NAMES.get(c).copied().unwrap_or("extra"))
        })
        .collect();
    let _ = writeln!(s, "<p>Cluster sizes (atoms): {}.</p>", counts.join(", "));
    let frames = cell.frames.len();
    let _ = writeln!(
        s,
        "<h3>Clusters at each recorded state</h3><div class=\"grid\">"
    );
    for img in &images[..frames] {
        let _ = writeln!(
            s,
            "<img src=\"{}\" alt=\"{}\">",
            embed(img)?,
            file_name(img)
        );
    }
    let _ = writeln!(s, "</div><h3>Cluster measures</h3><div class=\"grid\">");
    for img in &images[frames..] {
        let _ = writeln!(
            s,
            "<img src=\"{}\" alt=\"{}\">",
            embed(img)?,
            file_name(img)
        );
    }
    let _ = writeln!(s, "</div>");
    let last = cell.frames.last().expect("a cell has its reference frame");
    let _ = writeln!(
        s,
        "<h3>Last state (step {}, strain {:.4})</h3><table><tr><th>cluster</th><th>atoms</th><th>|non-affine centroid displacement| (σ)</th><th>gyration eigenvalues (σ²)</th><th>ellipsoid volume (σ³)</th><th>neighbour changes</th><th>mean D²min (σ²)</th></tr>",
        last.step, last.nominal_strain
    );
    for c in &last.clusters {
        let _ = writeln!(
            s,
            "<tr><td>{} ({})</td><td>{}</td><td>{:.4}</td><td>{:.3}, {:.3}, {:.3}</td><td>{:.2}</td><td>{}</td><td>{:.4}</td></tr>",
            c.cluster + 1,
            CLUSTER_NAMES.get(c.cluster).copied().unwrap_or("extra"),
            c.atoms,
            c.nonaffine_displacement.norm(),
            c.gyration[0],
            c.gyration[1],
            c.gyration[2],
            c.ellipsoid_volume,
            c.neighbour_changes,
            c.mean_d2min
        );
    }
    let _ = writeln!(s, "</table><p>LAMMPS dumps (open in OVITO):");
    for d in dumps {
        let rel = d
            .strip_prefix(dir)
            .unwrap_or(d)
            .to_string_lossy()
            .into_owned();
        let _ = write!(s, " <a href=\"{rel}\"><code>{rel}</code></a>");
    }
    let _ = writeln!(s, "</p></section>");
    Ok(s)
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn page(snapshots: &Snapshots, results: &[CellResult], sections: &str, all_f13: &str) -> String {
    let spec = &snapshots.spec;
    let mut toc = String::new();
    for c in results {
        let _ = write!(
            toc,
            "<li><a href=\"#element-{0}\">element {0}</a> ({1} plastic events)</li>",
            c.element, c.plastic_events
        );
    }
    format!(
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>mstz cluster report — {title}</title>
<style>
body {{ font-family: sans-serif; margin: 2em; max-width: 1700px; color: #222; }}
.grid {{ display: flex; flex-wrap: wrap; gap: 8px; }}
.grid img {{ width: 420px; border: 1px solid #ddd; }}
table {{ border-collapse: collapse; margin: 0.5em 0; }}
td, th {{ border: 1px solid #bbb; padding: 3px 8px; text-align: right; }}
code {{ font-size: 90%; }}
</style></head><body>
<h1>Cluster-evolution report: {title}</h1>
<p>{cells} followed RS-cells, recorded at the reference state and at nominal strains {at:?}.
Atoms are labelled once, in the reference state, by periodic k-means (k = {k}, seed {seed}; each
scaled coordinate embedded on a circle so clusters are not cut at box faces) and followed through
the deformation. D²min: Falk–Langer, unweighted, reference neighbours within {d2c} σ (periodic
images included), unnormalised, as OVITO's Atomic strain. Per-atom F: paper eqs. 27–30, Gaussian
window h = {win} Å = {winr:.3} σ over reference neighbours within 2.5 h. Bonds for neighbour
changes: pairs closer than {bond} σ. Lengths in σ = {sigma} Å. The LAMMPS dumps hold unwrapped
positions in LAMMPS's restricted-triclinic frame; their F columns are in the run's frame.</p>
<ul>{toc}</ul>
<h2>Per-atom F13 of all followed cells</h2>
<img src="{all_f13}" alt="f13_all_cells.png" style="width:640px">
{sections}
<script>
// Marks the page with how many of its images decoded (checked by the test suite in a
// headless browser).
window.addEventListener('load', () => {{
  const im = Array.from(document.images);
  document.body.dataset.imagesTotal = im.length;
  document.body.dataset.imagesLoaded = im.filter(i => i.complete && i.naturalWidth > 0).length;
}});
</script>
<p>Rebuild this page with <code>mstz report clusters RUN_DIR</code>; the data are in
<code>clusters/snapshots.mstzsnap</code> and <code>clusters.csv</code>.</p>
</body></html>
"#,
        title = html_escape(&snapshots.title),
        cells = results.len(),
        at = spec.at,
        k = spec.k,
        seed = spec.seed,
        d2c = spec.d2min_cutoff,
        win = spec.window_angstrom,
        winr = spec.window_angstrom / snapshots.sigma_angstrom,
        bond = spec.bond_cutoff,
        sigma = snapshots.sigma_angstrom,
    )
}
