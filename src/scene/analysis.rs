//! Quantities the paper's examples are judged by, measured from a run folder: per loading leg
//! the modulus, 0.2 %-offset yield stress and peak stress, per unloading leg the residual
//! strain (`stress_strain.csv`); and the geometry of shear bands in an equivalent-shear-strain
//! map (`maps/*.csv`): the angle between the two bands from a notch and their width in
//! elements.

use std::path::Path;

use serde::Serialize;
use thiserror::Error;

/// Why a run folder's table could not be read; each names the file and line.
#[derive(Debug, Error)]
pub enum ReadError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}:{line}: bad column {column}")]
    Column {
        path: String,
        line: usize,
        column: usize,
    },
    #[error("{path}:{line}: column {column} is {value}, not a finite number")]
    NotFinite {
        path: String,
        line: usize,
        column: usize,
        value: f64,
    },
    #[error("{path}:{line}: time {time:e} s is before the previous row's {previous:e} s")]
    Backwards {
        path: String,
        line: usize,
        time: f64,
        previous: f64,
    },
    #[error("{path}: {rows} data rows; a curve needs at least two")]
    TooShort { path: String, rows: usize },
    #[error("{path}: no map CSV files (set output.maps_at in the scene)")]
    NoMaps { path: String },
    #[error("{path}:{line}: expected {expected}")]
    Shape {
        path: String,
        line: usize,
        expected: &'static str,
    },
}

fn read_text(path: &Path) -> Result<String, ReadError> {
    std::fs::read_to_string(path).map_err(|source| ReadError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// One row of `stress_strain.csv` that the analyses use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub time_s: f64,
    pub strain: f64,
    pub stress_mpa: f64,
    pub leg: usize,
}

/// The number in column `column` (0-based) of `line` (1-based) of `path`: it must parse and be
/// finite (a NaN, an infinity or a value beyond f64's range is a damaged table, not data).
fn finite_column(path: &Path, line: usize, c: &[&str], column: usize) -> Result<f64, ReadError> {
    let v: f64 = c
        .get(column)
        .and_then(|v| v.trim().parse().ok())
        .ok_or_else(|| ReadError::Column {
            path: path.display().to_string(),
            line,
            column: column + 1,
        })?;
    if !v.is_finite() {
        return Err(ReadError::NotFinite {
            path: path.display().to_string(),
            line,
            column: column + 1,
            value: v,
        });
    }
    Ok(v)
}

/// Reads the (time, strain, stress, leg) columns of a run's `stress_strain.csv`, refusing a
/// damaged table by file and line: a value that is not a finite number, time going
/// backwards, fewer than two rows.
pub fn read_rows(run: &Path) -> Result<Vec<Row>, ReadError> {
    let path = run.join("stress_strain.csv");
    let text = read_text(&path)?;
    let mut rows: Vec<Row> = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let c: Vec<&str> = line.split(',').collect();
        let f = |k: usize| finite_column(&path, i + 1, &c, k);
        let row = Row {
            time_s: f(1)?,
            strain: f(2)?,
            stress_mpa: f(3)?,
            leg: f(8)? as usize,
        };
        if let Some(last) = rows.last()
            && row.time_s < last.time_s
        {
            return Err(ReadError::Backwards {
                path: path.display().to_string(),
                line: i + 1,
                time: row.time_s,
                previous: last.time_s,
            });
        }
        rows.push(row);
    }
    if rows.len() < 2 {
        return Err(ReadError::TooShort {
            path: path.display().to_string(),
            rows: rows.len(),
        });
    }
    Ok(rows)
}

/// A run's nominal stress–strain curve, labelled, for a plot.
pub fn curve_series(label: String, run: &Path) -> Result<crate::output::plots::Series, ReadError> {
    Ok(crate::output::plots::Series {
        label,
        points: read_rows(run)?
            .iter()
            .map(|r| (r.strain, r.stress_mpa))
            .collect(),
    })
}

/// What one leg of the loading program did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LegSummary {
    pub leg: usize,
    /// `load` (moving away from zero stress) or `unload` (towards it).
    pub kind: &'static str,
    pub start_strain: f64,
    pub end_strain: f64,
    pub end_stress_mpa: f64,
    /// Stress of largest magnitude in the leg (signed).
    pub peak_stress_mpa: f64,
    /// Secant slope between 10 % and 40 % of the leg's peak stress change (MPa), for load
    /// legs (robust to the start-up transient of a dynamic run).
    pub modulus_mpa: Option<f64>,
    /// Stress where the strain first exceeds the elastic line by 0.2 % (load legs).
    pub offset_yield_mpa: Option<f64>,
    /// Strain at the end of an unload leg (the residual strain when it ends at zero stress).
    pub residual_strain: Option<f64>,
}

/// Stress window of the modulus fit (fractions of the peak stress change), and the offset of
/// the yield point.
const FIT_WINDOW: (f64, f64) = (0.1, 0.4);
const OFFSET: f64 = 0.002;

/// Summaries of every leg in `rows`, in order. The first row of a leg is the last row of the
/// previous one, so each leg starts where the program switched.
pub fn leg_summaries(rows: &[Row]) -> Vec<LegSummary> {
    let mut out = Vec::new();
    let mut start = 0;
    while start < rows.len() {
        let leg = rows[start].leg;
        let mut end = start;
        while end + 1 < rows.len() && rows[end + 1].leg == leg {
            end += 1;
        }
        // Include the switching row before the leg as its start point.
        let from = start.saturating_sub(1);
        let part = &rows[from..=end];
        // The row written after the program ends carries the next leg's number: skip it.
        if part.len() >= 3 {
            // A strain leg that reverses through zero stress (cyclic loading) is an unload
            // to the crossing, then a load in the other direction.
            let scale = part.iter().map(|r| r.stress_mpa.abs()).fold(0.0, f64::max);
            let s0 = part[0].stress_mpa;
            let cross = (s0.abs() > 0.05 * scale)
                .then(|| part.iter().position(|r| r.stress_mpa * s0 < 0.0))
                .flatten();
            match cross {
                Some(c) if c >= 2 && part.len() - c >= 2 => {
                    let mut unload = summarise(leg, &part[..=c]);
                    let (a, b) = (part[c - 1], part[c]);
                    let t = a.stress_mpa / (a.stress_mpa - b.stress_mpa);
                    unload.kind = "unload";
                    unload.residual_strain = Some(a.strain + t * (b.strain - a.strain));
                    unload.modulus_mpa = None;
                    unload.offset_yield_mpa = None;
                    out.push(unload);
                    out.push(summarise(leg, &part[c - 1..]));
                }
                _ => out.push(summarise(leg, part)),
            }
        }
        start = end + 1;
    }
    out
}

fn summarise(leg: usize, part: &[Row]) -> LegSummary {
    let first = part[0];
    let last = *part.last().expect("non-empty");
    let peak = part
        .iter()
        .map(|r| r.stress_mpa)
        .fold(0.0f64, |a, s| if s.abs() > a.abs() { s } else { a });
    let unloading = last.stress_mpa.abs() < first.stress_mpa.abs();
    let mut s = LegSummary {
        leg,
        kind: if unloading { "unload" } else { "load" },
        start_strain: first.strain,
        end_strain: last.strain,
        end_stress_mpa: last.stress_mpa,
        peak_stress_mpa: peak,
        modulus_mpa: None,
        offset_yield_mpa: None,
        residual_strain: None,
    };
    if unloading {
        s.residual_strain = Some(last.strain);
        return s;
    }
    // Least-squares slope through the rising part between 10 % and 40 % of the peak change,
    // before the peak (at least 3 points).
    let rise = peak - first.stress_mpa;
    let peak_at = part
        .iter()
        .position(|r| r.stress_mpa == peak)
        .unwrap_or(part.len() - 1);
    let fit: Vec<&Row> = part[..=peak_at]
        .iter()
        .filter(|r| {
            let t = (r.stress_mpa - first.stress_mpa) / rise;
            t >= FIT_WINDOW.0 && t <= FIT_WINDOW.1
        })
        .collect();
    if fit.len() >= 3 && rise != 0.0 {
        let n = fit.len() as f64;
        let mx = fit.iter().map(|r| r.strain).sum::<f64>() / n;
        let my = fit.iter().map(|r| r.stress_mpa).sum::<f64>() / n;
        let sxx: f64 = fit.iter().map(|r| (r.strain - mx).powi(2)).sum();
        let sxy: f64 = fit
            .iter()
            .map(|r| (r.strain - mx) * (r.stress_mpa - my))
            .sum();
        if sxx > 0.0 {
            let e = sxy / sxx;
            s.modulus_mpa = Some(e);
            // The elastic line through the fit window's centre (the start may lag).
            let dir = (last.strain - first.strain).signum();
            s.offset_yield_mpa = part
                .iter()
                .skip_while(|r| (r.stress_mpa - first.stress_mpa) / rise < FIT_WINDOW.1)
                .find(|r| {
                    let elastic = mx + (r.stress_mpa - my) / e;
                    dir * (r.strain - elastic) >= OFFSET
                })
                .map(|r| r.stress_mpa);
        }
    }
    s
}

/// Geometry of two shear bands in an X–Z map.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Bands {
    /// Angle of each band's axis to the x axis (degrees, in (−90, 90]), left then right of
    /// the split.
    pub angles_deg: [f64; 2],
    /// Angle between the two band lines (degrees, 0–90).
    pub angle_between_deg: f64,
    /// Band widths (full width of a uniform band with the same spread) in element sizes.
    pub widths_elements: [f64; 2],
    /// The same widths in the map's length unit (metres for mstz maps), for comparing meshes.
    pub widths: [f64; 2],
    /// Elements counted in each band.
    pub elements: [usize; 2],
}

/// Finds the two bands of the map `(x, z, value)`: the elements strictly above the `quantile` of the
/// values, split at `x = split_x`, each fitted with a line (principal axis). `element_size`
/// converts widths to elements. None when either side has fewer than 3 elements.
pub fn band_geometry(
    points: &[(f64, f64, f64)],
    split_x: f64,
    quantile: f64,
    element_size: f64,
) -> Option<Bands> {
    let mut values: Vec<f64> = points
        .iter()
        .map(|p| p.2)
        .filter(|v| v.is_finite())
        .collect();
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let threshold = values[((quantile * values.len() as f64) as usize).min(values.len() - 1)];
    let side = |left: bool| -> Vec<(f64, f64)> {
        points
            .iter()
            .filter(|p| p.2 > threshold && (p.0 < split_x) == left)
            .map(|p| (p.0, p.1))
            .collect()
    };
    let fit = |pts: &[(f64, f64)]| -> Option<(f64, f64)> {
        if pts.len() < 3 {
            return None;
        }
        let n = pts.len() as f64;
        let (mx, mz) = pts
            .iter()
            .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
        let (mut cxx, mut cxz, mut czz) = (0.0, 0.0, 0.0);
        for p in pts {
            let (dx, dz) = (p.0 - mx, p.1 - mz);
            cxx += dx * dx / n;
            cxz += dx * dz / n;
            czz += dz * dz / n;
        }
        // Principal axis of the 2×2 covariance; the minor eigenvalue is the spread across.
        let theta = 0.5 * (2.0 * cxz).atan2(cxx - czz);
        let mean = 0.5 * (cxx + czz);
        let diff = (0.25 * (cxx - czz).powi(2) + cxz * cxz).sqrt();
        let minor = (mean - diff).max(0.0);
        Some((theta, minor.sqrt() * 12f64.sqrt()))
    };
    let (left, right) = (side(true), side(false));
    let (a, b) = (fit(&left)?, fit(&right)?);
    let wrap = |t: f64| {
        let d = t.to_degrees();
        if d <= -90.0 {
            d + 180.0
        } else if d > 90.0 {
            d - 180.0
        } else {
            d
        }
    };
    let (da, db) = (wrap(a.0), wrap(b.0));
    let mut between = (da - db).abs();
    if between > 90.0 {
        between = 180.0 - between;
    }
    Some(Bands {
        angles_deg: [da, db],
        angle_between_deg: between,
        widths_elements: [a.1 / element_size, b.1 / element_size],
        widths: [a.1, b.1],
        elements: [left.len(), right.len()],
    })
}

/// The shear bands of each map of run folder `run` (`maps/*.csv`, in name order): the
/// elements above `quantile` of the field, split at `split_x` (default: the middle of each
/// map).
pub fn run_bands(
    run: &Path,
    quantile: f64,
    split_x: Option<f64>,
) -> Result<Vec<(String, Option<Bands>)>, ReadError> {
    let dir = run.join("maps");
    let no_maps = || ReadError::NoMaps {
        path: dir.display().to_string(),
    };
    let mut maps: Vec<std::path::PathBuf> = std::fs::read_dir(&dir)
        .map_err(|_| no_maps())?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    maps.sort();
    if maps.is_empty() {
        return Err(no_maps());
    }
    let mut rows = Vec::new();
    for m in &maps {
        let (points, size) = read_map(m)?;
        let (lo, hi) = points
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p.0), b.max(p.0))
            });
        let split = split_x.unwrap_or(0.5 * (lo + hi));
        let name = m
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        rows.push((name, band_geometry(&points, split, quantile, size)));
    }
    Ok(rows)
}

/// The nominal strain in a map's file name (`equivalent_shear_strain_0.040_step0001234.csv`
/// → `0.040`).
pub fn map_strain(name: &str) -> Option<&str> {
    let head = &name[..name.find("_step")?];
    let strain = &head[head.rfind('_')? + 1..];
    strain.parse::<f64>().ok().map(|_| strain)
}

/// A map's `(x, z, value)` points and its mean element size (m).
pub type MapData = (Vec<(f64, f64, f64)>, f64);

/// The rows of a CSV file after its header, as (1-based line number, the numbers of every
/// column after the first — an id column); a field that is not a finite number is refused,
/// naming its line and column.
pub fn numeric_rows(path: &Path) -> Result<Vec<(usize, Vec<f64>)>, ReadError> {
    let text = read_text(path)?;
    text.lines()
        .enumerate()
        .skip(1)
        .map(|(i, line)| {
            let c: Vec<&str> = line.split(',').collect();
            let v = (1..c.len())
                .map(|k| finite_column(path, i + 1, &c, k))
                .collect::<Result<Vec<f64>, ReadError>>()?;
            Ok((i + 1, v))
        })
        .collect()
}

/// Reads a map CSV (`element,x_m,z_m,value,volume_m3`) written next to each map PNG:
/// the points and the mean element size (cube root of the mean volume).
pub fn read_map(path: &Path) -> Result<MapData, ReadError> {
    numeric_rows(path)?
        .into_iter()
        .map(|(line, v)| match v[..] {
            [x, z, value, volume] => Ok(((x, z, value), volume)),
            _ => Err(ReadError::Shape {
                path: path.display().to_string(),
                line,
                expected: "element,x,z,value,volume",
            }),
        })
        .collect::<Result<Vec<_>, ReadError>>()
        .map(|rows| {
            let n = rows.len().max(1) as f64;
            let size = (rows.iter().map(|r| r.1).sum::<f64>() / n).cbrt();
            (rows.into_iter().map(|r| r.0).collect(), size)
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Leg 0: bilinear load to 0.05 in steps of 2.5e-4, modulus `e`, flat at 600 MPa.
    fn bilinear_load(e: f64) -> Vec<Row> {
        let mut rows = vec![];
        let mut strain = 0.0;
        while strain < 0.05 {
            rows.push(Row {
                time_s: 0.0,
                strain,
                stress_mpa: (e * strain).min(600.0),
                leg: 0,
            });
            strain += 2.5e-4;
        }
        rows
    }

    /// Bilinear load to 0.05 (E = 60 GPa, flat at 600 MPa after 0.01), unload elastically to
    /// zero stress.
    fn bilinear() -> Vec<Row> {
        let e = 60_000.0;
        let mut rows = bilinear_load(e);
        let top = *rows.last().unwrap();
        let mut s = top.stress_mpa;
        let mut k = 1.0;
        while s > 0.0 {
            s = top.stress_mpa - e * 2.5e-4 * k;
            rows.push(Row {
                time_s: 0.0,
                strain: top.strain - 2.5e-4 * k,
                stress_mpa: s.max(0.0),
                leg: 1,
            });
            k += 1.0;
        }
        rows
    }

    #[test]
    fn bilinear_curve_gives_its_modulus_yield_and_residual() {
        let legs = leg_summaries(&bilinear());
        assert_eq!(legs.len(), 2);
        let load = &legs[0];
        assert_eq!(load.kind, "load");
        assert!((load.modulus_mpa.unwrap() - 60_000.0).abs() < 1.0);
        assert_eq!(load.offset_yield_mpa, Some(600.0));
        assert_eq!(load.peak_stress_mpa, 600.0);
        let unload = &legs[1];
        assert_eq!(unload.kind, "unload");
        // plastic strain = 0.05 − 600/60000 = 0.04 (to one strain step)
        assert!(
            (unload.residual_strain.unwrap() - 0.04).abs() < 3e-4,
            "{unload:?}"
        );
    }

    #[test]
    fn a_reversal_through_zero_stress_is_an_unload_then_a_load() {
        // Strain leg 0 → 0.05, then one strain leg straight to −0.05 (no stress leg between).
        let e = 60_000.0;
        let mut rows = bilinear_load(e);
        let plastic = 0.05 - 600.0 / e;
        let top = rows.last().unwrap().strain;
        let mut k = 1.0;
        loop {
            let x = top - 2.5e-4 * k;
            if x < -0.05 {
                break;
            }
            rows.push(Row {
                time_s: 0.0,
                strain: x,
                stress_mpa: (e * (x - plastic)).clamp(-600.0, 600.0),
                leg: 1,
            });
            k += 1.0;
        }
        let legs = leg_summaries(&rows);
        let kinds: Vec<&str> = legs.iter().map(|l| l.kind).collect();
        assert_eq!(kinds, ["load", "unload", "load"], "{legs:?}");
        assert!(
            (legs[1].residual_strain.unwrap() - plastic).abs() < 3e-4,
            "{legs:?}"
        );
        assert!((legs[2].modulus_mpa.unwrap() - e).abs() < 1.0);
        assert_eq!(legs[2].offset_yield_mpa, Some(-600.0));
    }

    #[test]
    fn x_shaped_bands_give_their_angle_and_width() {
        // A 2-D grid of unit elements with two bands of width 3 at ±35° to x through (50, 0).
        let mut pts = vec![];
        for i in 0..100 {
            for k in 0..60 {
                let (x, z) = (i as f64 + 0.5, k as f64 + 0.5);
                let dist = |deg: f64| {
                    let t = deg.to_radians();
                    ((x - 50.0) * t.sin() - z * t.cos()).abs()
                };
                let v = if dist(35.0) < 1.5 || dist(-35.0) < 1.5 {
                    1.0
                } else {
                    0.01
                };
                pts.push((x, z, v));
            }
        }
        let b = band_geometry(&pts, 50.0, 0.9, 1.0).unwrap();
        assert!((b.angle_between_deg - 70.0).abs() < 2.0, "{b:?}");
        for w in b.widths_elements {
            assert!((w - 3.0).abs() < 0.8, "{b:?}");
        }
        // the same map in units where an element is 2e-6 long: widths in length scale, in
        // elements not
        let scaled: Vec<_> = pts.iter().map(|p| (2e-6 * p.0, 2e-6 * p.1, p.2)).collect();
        let c = band_geometry(&scaled, 1e-4, 0.9, 2e-6).unwrap();
        for k in 0..2 {
            assert!((c.widths[k] - 2e-6 * b.widths[k]).abs() < 1e-12, "{c:?}");
            assert!(
                (c.widths_elements[k] - b.widths_elements[k]).abs() < 1e-9,
                "{c:?}"
            );
        }
    }
}
