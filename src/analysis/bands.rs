//! The geometry of shear bands in an equivalent-shear-strain map (`maps/*.csv`): the angle
//! between the two bands from a notch and their width in elements.

use std::path::Path;

use serde::Serialize;

use super::rows::{ReadError, read_map};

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

#[cfg(test)]
mod tests {
    use super::*;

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
