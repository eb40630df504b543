//! Maps of an element field in the X–Z plane (averaged through the Y thickness), with a
//! viridis colour bar.

use std::ops::Range;
use std::path::Path;

use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::{DrawError, FAMILY, PlotError, padded_range_exact, render, text};

/// Target raster width of a field map (px) when the body is wider than tall; otherwise the
/// height.
const MAP_PIXELS: u32 = 1200;
/// Map layout (px): outer margin, axis label areas, colour bar part.
const MARGIN: u32 = 15;
const MAP_LEFT: u32 = 75;
const MAP_BOTTOM: u32 = 60;
const BAR_PART: u32 = 170;
const TITLE_SIZE: u32 = 24;

/// A map in the X–Z plane of the element field `values` (one per tetrahedron), averaged
/// through the Y thickness: every pixel whose centre lies in the projection (convex hull of
/// the 4 projected nodes) of some elements shows the mean of their values; other pixels
/// stay white. `nodes` are positions in metres (reference or deformed); axes are in mm.
/// Colours are viridis over `range` (default: the finite values' min..max), with a colour
/// bar labelled `colour_label`. Non-finite values are skipped.
pub fn field_map_xz(
    path: &Path,
    title: &str,
    colour_label: &str,
    nodes: &[Vector3<f64>],
    tets: &[[u32; 4]],
    values: &[f64],
    range: Option<(f64, f64)>,
) -> Result<(), PlotError> {
    let refuse = |message: String| PlotError::Invalid {
        path: path.display().to_string(),
        message,
    };
    if values.len() != tets.len() {
        return Err(refuse(format!(
            "{} values for {} elements",
            values.len(),
            tets.len()
        )));
    }
    if let Some((e, n)) = tets.iter().enumerate().find_map(|(e, t)| {
        t.iter()
            .find(|&&n| n as usize >= nodes.len())
            .map(|&n| (e, n))
    }) {
        return Err(refuse(format!(
            "element {e} refers to node {n}, but there are {} nodes",
            nodes.len()
        )));
    }
    // Projected positions in mm.
    let xz: Vec<(f64, f64)> = nodes.iter().map(|p| (p.x * 1e3, p.z * 1e3)).collect();
    let used = || tets.iter().flatten().map(|&n| xz[n as usize]);
    let bounds = |f: fn((f64, f64)) -> f64| {
        used()
            .map(f)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            })
    };
    let (x_lo, x_hi) = bounds(|p| p.0);
    let (z_lo, z_hi) = bounds(|p| p.1);
    let (dx, dz) = (x_hi - x_lo, z_hi - z_lo);
    if !(dx > 0.0 && dz > 0.0 && dx.is_finite() && dz.is_finite()) {
        return Err(refuse(format!(
            "the elements' projection onto X–Z has no area (X {x_lo}..{x_hi} mm, Z {z_lo}..{z_hi} mm)"
        )));
    }
    let (colour_lo, colour_hi) = match range {
        Some((lo, hi)) if lo.is_finite() && hi.is_finite() && hi > lo => (lo, hi),
        Some((lo, hi)) => {
            return Err(refuse(format!(
                "colour range {lo}..{hi} must be finite and increasing"
            )));
        }
        None => {
            let r = padded_range_exact(values.iter().copied().filter(|v| v.is_finite()));
            (r.start, r.end)
        }
    };
    // Planned raster size, aspect ratio kept.
    let (w, h) = if dx >= dz {
        (
            MAP_PIXELS,
            ((MAP_PIXELS as f64 * dz / dx).round() as u32).clamp(1, 4 * MAP_PIXELS),
        )
    } else {
        (
            ((MAP_PIXELS as f64 * dx / dz).round() as u32).clamp(1, 4 * MAP_PIXELS),
            MAP_PIXELS,
        )
    };
    let size = (
        w + 2 * MARGIN + MAP_LEFT + BAR_PART,
        h + 2 * MARGIN + MAP_BOTTOM + 2 * TITLE_SIZE + 10,
    );
    render(path, size, |root| {
        let body = root.titled(title, (FAMILY, TITLE_SIZE)).map_err(text)?;
        let (map_area, bar_area) = body.split_horizontally(w + 2 * MARGIN + MAP_LEFT);
        // Fit the data to the actual plotting area with square pixels, centred.
        let (pw, ph) = map_area.dim_in_pixel();
        let pw = pw.saturating_sub(2 * MARGIN + MAP_LEFT).max(1) as f64;
        let ph = ph.saturating_sub(2 * MARGIN + MAP_BOTTOM).max(1) as f64;
        let mm_per_px = (dx / pw).max(dz / ph);
        let (xc, zc) = (0.5 * (x_lo + x_hi), 0.5 * (z_lo + z_hi));
        let x_range = xc - 0.5 * pw * mm_per_px..xc + 0.5 * pw * mm_per_px;
        let z_range = zc - 0.5 * ph * mm_per_px..zc + 0.5 * ph * mm_per_px;
        let mut chart = ChartBuilder::on(&map_area)
            .margin(MARGIN)
            .x_label_area_size(MAP_BOTTOM)
            .y_label_area_size(MAP_LEFT)
            .build_cartesian_2d(x_range.clone(), z_range.clone())
            .map_err(text)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("X (mm)")
            .y_desc("Z (mm)")
            .label_style((FAMILY, 15))
            .axis_desc_style((FAMILY, 18))
            .draw()
            .map_err(text)?;
        let (px, pz) = chart.plotting_area().get_pixel_range();
        let grid = Grid {
            x0: px.start,
            y0: pz.start,
            width: px.len(),
            height: pz.len(),
            x_lo: x_range.start,
            z_hi: z_range.end,
            mm_per_px: (x_range.end - x_range.start) / px.len().max(1) as f64,
        };
        let mean = rasterise(&grid, &xz, tets, values);
        for (k, v) in mean.iter().enumerate() {
            if let Some(v) = v {
                let t = (v - colour_lo) / (colour_hi - colour_lo);
                let pixel = (
                    grid.x0 + (k % grid.width) as i32,
                    grid.y0 + (k / grid.width) as i32,
                );
                root.draw_pixel(pixel, &viridis(t)).map_err(text)?;
            }
        }
        colour_bar(&bar_area, colour_label, colour_lo..colour_hi)
    })
}

/// The plotting area's pixels and how they map to millimetres (row 0 is the top).
struct Grid {
    x0: i32,
    y0: i32,
    width: usize,
    height: usize,
    x_lo: f64,
    z_hi: f64,
    mm_per_px: f64,
}

/// Mean element value per pixel (row-major), `None` where no element covers the centre.
fn rasterise(
    grid: &Grid,
    xz: &[(f64, f64)],
    tets: &[[u32; 4]],
    values: &[f64],
) -> Vec<Option<f64>> {
    let mut sum = vec![0.0; grid.width * grid.height];
    let mut count = vec![0u32; grid.width * grid.height];
    let s = grid.mm_per_px;
    for (tet, &value) in tets.iter().zip(values) {
        if !value.is_finite() {
            continue;
        }
        let hull = convex_hull(tet.map(|n| xz[n as usize]));
        if hull.len() < 3 {
            continue;
        }
        // Pixel columns/rows whose centres may fall inside the hull.
        let (mut lo, mut hi) = (
            (f64::INFINITY, f64::INFINITY),
            (f64::NEG_INFINITY, f64::NEG_INFINITY),
        );
        for &(x, z) in &hull {
            lo = (lo.0.min(x), lo.1.min(z));
            hi = (hi.0.max(x), hi.1.max(z));
        }
        let cols = pixel_span((lo.0 - grid.x_lo) / s, (hi.0 - grid.x_lo) / s, grid.width);
        let rows = pixel_span((grid.z_hi - hi.1) / s, (grid.z_hi - lo.1) / s, grid.height);
        for r in rows {
            let z = grid.z_hi - (r as f64 + 0.5) * s;
            for c in cols.clone() {
                let x = grid.x_lo + (c as f64 + 0.5) * s;
                if inside_convex(&hull, (x, z)) {
                    sum[r * grid.width + c] += value;
                    count[r * grid.width + c] += 1;
                }
            }
        }
    }
    sum.iter()
        .zip(&count)
        .map(|(&s, &n)| (n > 0).then(|| s / n as f64))
        .collect()
}

/// Indices of the pixels whose centres `i + 0.5` lie in `[a, b]` (pixel units), clipped to
/// `0..n`.
pub(super) fn pixel_span(a: f64, b: f64, n: usize) -> Range<usize> {
    let first = (a - 0.5).ceil().max(0.0);
    let last = (b - 0.5).floor().min(n as f64 - 1.0);
    if !(first <= last) {
        return 0..0;
    }
    first as usize..last as usize + 1
}

/// Convex hull of up to four points, counter-clockwise, without collinear points (Andrew's
/// monotone chain).
pub(super) fn convex_hull(points: [(f64, f64); 4]) -> Vec<(f64, f64)> {
    let mut p = points.to_vec();
    p.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(8);
    for pass in 0..2 {
        let start = hull.len();
        let ordered: Vec<(f64, f64)> = if pass == 0 {
            p.clone()
        } else {
            p.iter().rev().copied().collect()
        };
        for q in ordered {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// `(b − a) × (c − a)`: positive when `a, b, c` turn counter-clockwise.
fn cross(a: (f64, f64), b: (f64, f64), c: (f64, f64)) -> f64 {
    (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0)
}

/// Whether `q` lies inside or on the counter-clockwise convex polygon `hull`.
pub(super) fn inside_convex(hull: &[(f64, f64)], q: (f64, f64)) -> bool {
    (0..hull.len()).all(|i| cross(hull[i], hull[(i + 1) % hull.len()], q) >= 0.0)
}

/// The colour bar: a vertical viridis strip over `range` with its axis and label, in
/// `area`, as tall as the map's plotting area beside it.
fn colour_bar(
    area: &DrawingArea<BitMapBackend, Shift>,
    label: &str,
    range: Range<f64>,
) -> Result<(), DrawError> {
    let mut bar = ChartBuilder::on(area)
        .margin_top(MARGIN)
        .margin_bottom(MARGIN + MAP_BOTTOM)
        .margin_left(10)
        .margin_right(10)
        .right_y_label_area_size(BAR_PART - 60)
        .build_cartesian_2d(0.0..1.0, range.clone())
        .map_err(text)?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(label)
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 16))
        .draw()
        .map_err(text)?;
    const STEPS: usize = 256;
    let step = (range.end - range.start) / STEPS as f64;
    bar.draw_series((0..STEPS).map(|k| {
        let v0 = range.start + k as f64 * step;
        Rectangle::new(
            [(0.0, v0), (1.0, v0 + step)],
            viridis((k as f64 + 0.5) / STEPS as f64).filled(),
        )
    }))
    .map_err(text)?;
    Ok(())
}

/// Viridis, sampled at nine points and interpolated linearly; `t` is clamped to `[0, 1]`.
pub(super) fn viridis(t: f64) -> RGBColor {
    const TABLE: [(f64, f64, f64); 9] = [
        (68.0, 1.0, 84.0),
        (71.0, 44.0, 122.0),
        (59.0, 81.0, 139.0),
        (44.0, 113.0, 142.0),
        (33.0, 144.0, 141.0),
        (39.0, 173.0, 129.0),
        (92.0, 200.0, 99.0),
        (170.0, 220.0, 50.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (TABLE.len() - 1) as f64;
    let i = (x.floor() as usize).min(TABLE.len() - 2);
    let f = x - i as f64;
    let (a, b) = (TABLE[i], TABLE[i + 1]);
    let mix = |p: f64, q: f64| (p + f * (q - p)).round().clamp(0.0, 255.0) as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}
